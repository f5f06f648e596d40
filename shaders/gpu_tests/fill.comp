// Test shader of caustics-gpu: writes i * i into element i of a buffer reached through its
// device address, so a test can check a dispatch end to end.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "generated/gpu_tests.glsl"

layout(local_size_x = 64) in;

layout(buffer_reference, std430, buffer_reference_align = 4) buffer Values {
    uint v[];
};

layout(push_constant) uniform Push { FILL_PUSH } pc;

void main() {
    uint i = gl_GlobalInvocationID.x;
    if (i < pc.count) {
        pc.values.v[i] = i * i;
    }
}
