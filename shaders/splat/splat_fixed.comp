// Step 3, surface caustics splat in 64-bit fixed point, for devices without
// shaderBufferFloat32AtomicAdd: the body of splat.comp (shaders/common/splat.glsl), each
// record's flux scaled to integer units and added with 32-bit integer atomics into a low and
// a high word per channel, the carry of the low word added to the high one.
//
// Output: flux[8p + 2c] (low) and flux[8p + 2c + 1] (high) for channel c < 3 of pixel p;
// fixed_to_float.comp turns them back into watts.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#define SPLAT_FIXED 1

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "splat.glsl"
