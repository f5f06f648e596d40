// The ray payload of the RT-pipeline trace backend (shaders/trace/rt_pipeline.*), written by
// the closest-hit shader on a hit and by the miss shader (instance = TRACE_MISS) otherwise.
#ifndef RT_PAYLOAD_GLSL
#define RT_PAYLOAD_GLSL

#include "trace_records.glsl"

struct TracePayload {
    // The hit's t in the traced ray's units (before the shift of trace_interval.glsl).
    float t;
    // gl_InstanceCustomIndexEXT: the index of the instance in the slice GpuScene was built
    // from, or TRACE_MISS.
    uint instance;
    // gl_PrimitiveID: the triangle's index in its mesh.
    uint primitive;
    // Barycentrics of the triangle's second and third corners.
    vec2 barycentrics;
};

#endif
