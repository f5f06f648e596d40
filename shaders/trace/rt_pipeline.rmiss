// The RT-pipeline trace backend's miss shader: marks the payload of rt_pipeline.rgen as a
// miss.
#version 460
#extension GL_EXT_ray_tracing : require
#extension GL_GOOGLE_include_directive : require

#include "rt_payload.glsl"

layout(location = 0) rayPayloadInEXT TracePayload payload;

void main() {
    payload.instance = TRACE_MISS;
}
