// The frame's layers as images an engine samples (crates/caustics-frame/src/layers.rs): the
// same composition `GpuRenderer::read_back` makes on the host, per pixel i of n:
//
//     surface_caustics = T * (albedo * E / pi) + [mirror] R_mirror * E_mirror / pi
//     environment      = environment + [sky] T * albedo * E_sky / pi
//
// where the main surface's point is seen (shade_points[i].w = 1), and the mirror point's
// (shade_points[n + i].w = 1) for the mirror caustics. Inputs (push constants, buffer device
// addresses): the full-resolution buffers of the frame. Output: five layers of n texels each
// in `dst` (beauty, direct, surface caustics, volumetric, environment), w = 1, which the
// pass then copies into its images. One invocation per pixel.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "denoise.glsl"
#include "generated/frame.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push { LAYERS_PUSH } pc;

// std::f32::consts::PI, to which this literal rounds.
const float PI = 3.14159265358979323846;

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) {
        return;
    }
    uint n = pc.width * pc.height;
    uint i = p.x + pc.width * p.y;
    vec3 t = pc.transmittance.v[i].xyz;
    vec3 a = pc.albedo.v[i].xyz;
    precise vec3 surface = t * (a * pc.irradiance.v[i].xyz / PI);
    // Ifs, not ?:, so that no load from a null address is ever issued.
    if ((pc.flags & FLAG_MIRROR) != 0u && pc.shade_points.v[n + i].w > 0.5) {
        precise vec3 mirror = pc.reflection.v[n + i].xyz * pc.irradiance.v[n + i].xyz / PI;
        surface += mirror;
    }
    precise vec3 environment = pc.environment.v[i].xyz;
    if ((pc.flags & FLAG_SKY) != 0u && pc.shade_points.v[i].w > 0.5) {
        precise vec3 sky = t * a * pc.sky.v[i].xyz / PI;
        environment += sky;
    }
    pc.dst.v[i] = vec4(pc.beauty.v[i].xyz, 1.0);
    pc.dst.v[n + i] = vec4(pc.direct.v[i].xyz, 1.0);
    pc.dst.v[2u * n + i] = vec4(surface, 1.0);
    pc.dst.v[3u * n + i] = vec4(pc.volumetric.v[i].xyz, 1.0);
    pc.dst.v[4u * n + i] = vec4(environment, 1.0);
}
