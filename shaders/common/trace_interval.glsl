// The ray set-up shared by the hardware trace backends (ray_query.comp, rt_pipeline.rgen):
// the CPU oracle's ray interval carried over to Vulkan's.
//
// The oracle's interval is exclusive, t_min < t < t_max, while Vulkan's is inclusive, so the
// bounds move one float inward. Vulkan also needs t_min >= 0: a ray with a finite negative
// t_min starts at origin + t_min * direction with the interval shifted to begin at 0 (the
// hit's t is shifted back by adding `shift`), and t_min = -inf behaves as t_min = 0. The TLAS
// is built relative to the scene origin (GpuScene::origin), which is subtracted from every
// ray origin.
#ifndef TRACE_INTERVAL_GLSL
#define TRACE_INTERVAL_GLSL

#include "trace_records.glsl"

// The smallest float above x (x >= 0 and finite). Zero maps to the smallest normal float,
// not a denormal, because shaders may flush denormals to zero.
float next_up(float x) {
    if (x == 0.0) {
        return uintBitsToFloat(0x00800000u);
    }
    return uintBitsToFloat(floatBitsToUint(x) + 1u);
}

// The largest float below x (x > 0; +inf stays +inf, as an unbounded ray).
float next_down(float x) {
    if (isinf(x)) {
        return x;
    }
    return uintBitsToFloat(floatBitsToUint(x) - 1u);
}

// A ray ready for traceRayEXT or rayQueryInitializeEXT: origin relative to the TLAS,
// inclusive bounds lo <= t <= hi, and the amount to add to a hit's t to get the oracle's.
struct TraceInterval {
    vec3 origin;
    float lo;
    float hi;
    float shift;
};

// Sets up `iv` for ray `r` and returns whether there is anything to trace: false for a ray
// the oracle calls invalid and for an interval with no float strictly inside it.
bool trace_interval(GpuRay r, vec3 scene_origin, out TraceInterval iv) {
    iv.origin = r.origin - scene_origin;
    iv.shift = 0.0;
    iv.lo = 0.0;
    iv.hi = 0.0;
    if (!trace_ray_is_valid(r)) {
        return false;
    }
    float t_min = r.t_min;
    float t_max = r.t_max;
    if (t_min < 0.0) {
        if (isinf(t_min)) {
            t_min = 0.0;
        } else {
            iv.shift = t_min;
            iv.origin += t_min * r.direction;
            t_max -= t_min;
            t_min = 0.0;
        }
    }
    iv.lo = next_up(t_min);
    iv.hi = next_down(t_max);
    return iv.lo <= iv.hi;
}

#endif
