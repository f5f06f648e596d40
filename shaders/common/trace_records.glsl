// The ray and hit records every GPU trace backend reads and writes, declared in
// crates/caustics-trace/src/gpu_types.rs and generated into generated/trace_records.glsl
// (GpuRay is 48 bytes, GpuHit 32), and the helpers the backends share.
#ifndef TRACE_RECORDS_GLSL
#define TRACE_RECORDS_GLSL

// Every backend ignores GpuRay's pad0 and pad1; callers may keep per-ray data there.
#include "generated/trace_records.glsl"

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
