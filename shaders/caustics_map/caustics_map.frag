// Caustics map (step 2): writes the world-space position (w = 1 marks a valid texel) and the
// unit world-space normal (w = the triangle's index in the draw) of the water nearest the
// light at each texel centre. The perspective interpolation of the rasteriser puts the
// position on the texel's centre ray, on the triangle's plane.
#version 460
#extension GL_GOOGLE_include_directive : require

#include "caustics_map.glsl"

layout(location = 0) in vec3 in_position;
layout(location = 1) in vec3 in_normal;
layout(location = 2) flat in uint in_triangle;

layout(location = 0) out vec4 out_position_valid;
layout(location = 1) out vec4 out_normal;

void main() {
    if (pc.cone_mask != 0u) {
        // The spot's frustum has the cone's half-angle, so the cone is the disk inscribed in
        // the map: a centre ray is inside it exactly when its NDC lies in the unit disk.
        vec2 ndc = gl_FragCoord.xy * (2.0 / float(pc.map_size)) - 1.0;
        if (dot(ndc, ndc) > 1.0) {
            discard;
        }
    }
    out_position_valid = vec4(in_position, 1.0);
    float len = length(in_normal);
    vec3 n = len > 0.0 ? in_normal / len : vec3(0.0, 1.0, 0.0);
    // Triangle indices stay exact in a float up to 2^24, which the pass checks.
    out_normal = vec4(n, float(in_triangle));
}
