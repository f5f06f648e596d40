// Camera G-buffer, rays: one pinhole camera ray per pixel through the pixel's centre.
//
// Inputs (push constants): the camera origin, its unit right, up and forward axes, tan of
// half the vertical field of view (origin.w) and the aspect width / height (right.w), the
// image size and the ray mask. Output: rays[x + width * y], row 0 at the top of the image.
// Straight rays only: no refraction at the water surface.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "generated/gbuffer.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { RAYS_PUSH } pc;

void main() {
    uint i = workload_index();
    if (i >= pc.width * pc.height) {
        return;
    }
    uint x = i % pc.width;
    uint y = i / pc.width;
    float tan_y = pc.origin.w;
    float tan_x = tan_y * pc.right.w;
    float u = (2.0 * (float(x) + 0.5) / float(pc.width) - 1.0) * tan_x;
    float v = (1.0 - 2.0 * (float(y) + 0.5) / float(pc.height)) * tan_y;
    GpuRay ray;
    ray.origin = pc.origin.xyz;
    ray.t_min = 0.0;
    ray.direction = normalize(pc.forward.xyz + u * pc.right.xyz + v * pc.up.xyz);
    ray.t_max = uintBitsToFloat(0x7F800000u);
    ray.mask = pc.mask;
    ray.flags = 0u;
    ray.pad0 = 0u;
    ray.pad1 = 0u;
    pc.rays.rays[i] = ray;
}
