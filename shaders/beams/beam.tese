// Step 4 of the method (beams.rs), tessellation evaluation: a vertex of the tessellated
// water triangle at barycentrics gl_TessCoord. The water point, its refracted hit and the
// Fresnel transmittance are interpolated linearly from the coarse triangle's corners (the
// refracted positions of step 1 at the same barycentrics, not a re-trace). For one-bounce
// beams (pc.tops set) the beam starts at the refracted hit and ends at the one-bounce hit,
// and carries the light that reaches the refracted hit times the albedo there: e_carry =
// albedo(instance hit) * exp(-sigma_t * distance from the water), interpolated likewise.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "generated/shader_types.glsl"
#include "beams.glsl"

layout(triangles, equal_spacing, ccw) in;

layout(location = 0) in uint c_vertex[];
layout(location = 0) out vec3 e_water;
layout(location = 1) out vec3 e_hit;
layout(location = 2) out float e_transmittance;
layout(location = 3) out vec3 e_top;
layout(location = 4) out vec3 e_carry;

void main() {
    vec3 b = gl_TessCoord;
    e_water = vec3(0.0);
    e_hit = vec3(0.0);
    e_transmittance = 0.0;
    e_top = vec3(0.0);
    e_carry = vec3(0.0);
    bool bounce = uint64_t(pc.tops) != 0ul;
    vec3 sigma_t = pc.params.p.sigma_t.rgb;
    for (int k = 0; k < 3; ++k) {
        uint v = c_vertex[k];
        vec3 water = pc.water.v[v].position.xyz;
        e_water += b[k] * water;
        e_hit += b[k] * pc.refracted.v[v].xyz;
        e_transmittance += b[k] * pc.records.v[v].transmittance;
        if (bounce) {
            RefractedVertex top = pc.top_records.v[v];
            uint instance = top.instance;
            vec3 albedo = instance < pc.albedo_count ? pc.albedo.v[instance].rgb : vec3(0.0);
            e_top += b[k] * pc.tops.v[v].xyz;
            e_carry += b[k] * albedo * exp(-sigma_t * top.distance);
        } else {
            e_top += b[k] * water;
            e_carry += b[k];
        }
    }
    gl_Position = vec4(0.0);
}
