// The RT-pipeline trace backend's closest-hit shader: records the committed hit (the closest
// one, or the first found for rays traced with gl_RayFlagsTerminateOnFirstHitEXT) in the
// payload of rt_pipeline.rgen. Triangles are opaque, so no any-hit shader exists.
#version 460
#extension GL_EXT_ray_tracing : require
#extension GL_GOOGLE_include_directive : require

#include "rt_payload.glsl"

layout(location = 0) rayPayloadInEXT TracePayload payload;

// The built-in triangle intersection's barycentrics of the second and third corners.
hitAttributeEXT vec2 attribs;

void main() {
    payload.t = gl_HitTEXT;
    payload.instance = uint(gl_InstanceCustomIndexEXT);
    payload.primitive = uint(gl_PrimitiveID);
    payload.barycentrics = attribs;
}
