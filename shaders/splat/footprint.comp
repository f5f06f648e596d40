// Step 3, surface caustics: splatted flux to irradiance. Each pixel's flux is divided by the
// pixel's world-space footprint at its G-buffer surface point P: the area of the pixel's
// cone of directions on the surface, d^2 * Omega_pixel / |cos(view ray, normal)|, with d
// the distance camera-P and Omega_pixel = A * cos^3(angle to the axis), A the pixel's area on
// the image plane at distance 1. Background pixels (depth +inf, NaN or <= 0) and grazing
// ones (|cos| below 1e-6) get 0. Output: irradiance[p] (rgb, w 0), the denoise RGB layout.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "generated/splat.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { FOOTPRINT_PUSH } pc;

void main() {
    uint i = workload_index();
    if (i >= pc.width * pc.height) {
        return;
    }
    vec4 pd = pc.position_depth.v[i];
    if (!(pd.w > 0.0) || isinf(pd.w)) {
        pc.irradiance.v[i] = vec4(0.0);
        return;
    }
    vec3 forward = cross(pc.up.xyz, pc.right.xyz);
    vec3 to_p = pd.xyz - pc.origin.xyz;
    float d = length(to_p);
    vec3 dir = to_p / d;
    float tan_y = pc.origin.w;
    float tan_x = tan_y * pc.right.w;
    float plane_area = (2.0 * tan_x / float(pc.width)) * (2.0 * tan_y / float(pc.height));
    float cos_axis = dot(dir, forward);
    float omega = plane_area * cos_axis * cos_axis * cos_axis;
    float cos_surface = abs(dot(dir, pc.normal.v[i].xyz));
    if (!(cos_surface > 1e-6)) {
        pc.irradiance.v[i] = vec4(0.0);
        return;
    }
    float footprint = d * d * omega / cos_surface;
    pc.irradiance.v[i] = vec4(pc.flux.v[i].rgb / footprint, 0.0);
}
