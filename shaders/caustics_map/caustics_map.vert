// Caustics map (step 2): carries each water vertex into the light's clip space and passes its
// world-space position and normal on for interpolation.
#version 460
#extension GL_GOOGLE_include_directive : require

#include "caustics_map.glsl"
#include "water_vertex.glsl"

layout(location = WATER_VERTEX_LOCATION_POSITION) in vec3 in_position;
layout(location = WATER_VERTEX_LOCATION_NORMAL) in vec3 in_normal;

layout(location = 0) out vec3 out_position;
layout(location = 1) out vec3 out_normal;

void main() {
    out_position = in_position;
    out_normal = in_normal;
    gl_Position = pc.view_proj * vec4(in_position, 1.0);
}
