// Test shader of caustics-gpu's graphics pipelines: one flat colour from the push constants.
#version 460
#extension GL_GOOGLE_include_directive : require

#include "generated/gpu_tests.glsl"

layout(push_constant) uniform Push { TRIANGLE_PUSH } pc;

layout(location = 0) out vec4 out_color;

void main() {
    out_color = pc.color;
}
