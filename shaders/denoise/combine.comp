// The final combine (crates/caustics-denoise/src/combine.rs): surface caustics from
// irradiance to radiance through the Lambertian BRDF albedo / pi, added to the direct light,
// dimmed by the eye-path transmittance, plus the volumetric in-scattering:
//
//     lit = T * (direct + albedo * caustics_irradiance / pi) + volumetric
//
// Inputs (push constants, buffer device addresses): five full-resolution RGB images (the
// transmittance only when has_transmittance is 1; else T = 1) and the size. Output: the lit
// image (w = 0). One invocation per pixel.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "denoise.glsl"
#include "generated/denoise.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push { COMBINE_PUSH } pc;

// std::f32::consts::PI, to which this literal rounds.
const float PI = 3.14159265358979323846;

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) {
        return;
    }
    uint i = p.x + pc.width * p.y;
    vec3 direct = pc.direct.v[i].xyz;
    vec3 albedo = pc.albedo.v[i].xyz;
    vec3 e = pc.caustics_irradiance.v[i].xyz;
    // An if, not ?:, so that no load from the null address is ever issued.
    vec3 t = vec3(1.0);
    if (pc.has_transmittance != 0u) {
        t = pc.view_transmittance.v[i].xyz;
    }
    // The CPU's order: (albedo * E) / pi, added to direct, times T, plus volumetric.
    precise vec3 surface = direct + albedo * e / PI;
    precise vec3 lit = t * surface + pc.volumetric.v[i].xyz;
    pc.dst.v[i] = vec4(lit, 0.0);
}
