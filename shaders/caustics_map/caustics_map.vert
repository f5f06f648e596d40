// Caustics map (step 2): carries each water vertex into the light's clip space and passes its
// world-space position and normal on for interpolation, and its triangle's index (flat).
// The draw is not indexed: vertex k of the draw is corner k % 3 of triangle k / 3, read
// through the index buffer.
#version 460
#extension GL_GOOGLE_include_directive : require

#include "caustics_map.glsl"

layout(location = 0) out vec3 out_position;
layout(location = 1) out vec3 out_normal;
layout(location = 2) flat out uint out_triangle;

void main() {
    WaterVertex v = pc.vertices.v[pc.indices.u[gl_VertexIndex]];
    out_position = v.position.xyz;
    out_normal = v.normal.xyz;
    out_triangle = uint(gl_VertexIndex) / 3u;
    gl_Position = pc.view_proj * vec4(v.position.xyz, 1.0);
}
