// The ray and hit records every GPU trace backend reads and writes, std430, as documented in
// crates/caustics-trace/src/gpu_types.rs (keep the two in step; the Rust size asserts guard
// the layout): GpuRay is 48 bytes, GpuHit 32 bytes.
#ifndef TRACE_RECORDS_GLSL
#define TRACE_RECORDS_GLSL

// GpuRay::flags: stop at the first hit found (occlusion), reporting only hit or miss.
#define RAY_FLAG_ANY_HIT 1u
// GpuHit::instance and ::primitive of a ray that hit nothing.
#define TRACE_MISS 0xFFFFFFFFu

// Every backend ignores pad0 and pad1; callers may keep per-ray data there.
struct GpuRay {
    vec3 origin;
    float t_min;
    vec3 direction;
    float t_max;
    uint mask;
    uint flags;
    uint pad0;
    uint pad1;
};

struct GpuHit {
    float t;
    uint instance;
    uint primitive;
    uint pad;
    vec2 barycentrics;
    vec2 pad2;
};

GpuHit trace_miss() {
    return GpuHit(uintBitsToFloat(0x7F800000u), TRACE_MISS, TRACE_MISS, 0u, vec2(0.0), vec2(0.0));
}

// The CPU oracle's validity test: rays with a non-finite origin, a zero or non-finite
// direction, a NaN bound or an empty interval miss everything.
bool trace_ray_is_valid(GpuRay r) {
    bool finite_origin = !any(isnan(r.origin)) && !any(isinf(r.origin));
    bool finite_direction = !any(isnan(r.direction)) && !any(isinf(r.direction));
    return finite_origin && finite_direction && r.direction != vec3(0.0)
        && !isnan(r.t_min) && !isnan(r.t_max) && r.t_min < r.t_max;
}

#endif
