// Step 4 of the method (beams.rs), tessellation evaluation: a vertex of the tessellated
// water triangle at barycentrics gl_TessCoord. The water point, its refracted hit and the
// Fresnel transmittance are interpolated linearly from the coarse triangle's corners (the
// refracted positions of step 1 at the same barycentrics, not a re-trace).
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "shader_types.glsl"
#include "beams.glsl"

layout(triangles, equal_spacing, ccw) in;

layout(location = 0) in uint c_vertex[];
layout(location = 0) out vec3 e_water;
layout(location = 1) out vec3 e_hit;
layout(location = 2) out float e_transmittance;

void main() {
    vec3 b = gl_TessCoord;
    e_water = vec3(0.0);
    e_hit = vec3(0.0);
    e_transmittance = 0.0;
    for (int k = 0; k < 3; ++k) {
        uint v = c_vertex[k];
        e_water += b[k] * pc.water.v[v].position.xyz;
        e_hit += b[k] * pc.refracted.v[v].xyz;
        e_transmittance += b[k] * pc.records.v[v].transmittance;
    }
    gl_Position = vec4(0.0);
}
