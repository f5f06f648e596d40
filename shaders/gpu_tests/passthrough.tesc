// Test shader of caustics-gpu's graphics pipelines: passes the triangle patch on and
// subdivides it uniformly by the push constant's level.
#version 460
#extension GL_GOOGLE_include_directive : require

#include "generated/gpu_tests.glsl"

layout(vertices = 3) out;

layout(push_constant) uniform Push { TRIANGLE_PUSH } pc;

void main() {
    gl_out[gl_InvocationID].gl_Position = gl_in[gl_InvocationID].gl_Position;
    if (gl_InvocationID == 0) {
        gl_TessLevelOuter[0] = pc.tess_level;
        gl_TessLevelOuter[1] = pc.tess_level;
        gl_TessLevelOuter[2] = pc.tess_level;
        gl_TessLevelInner[0] = pc.tess_level;
    }
}
