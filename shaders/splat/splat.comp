// Step 3, surface caustics splat with float atomics: every caustics-map hit record
// (refracted, one-bounce or reflected map) adds its flux to the screen pixel it projects
// into, if that pixel's G-buffer sees the same surface (shaders/common/splat.glsl has the
// body and says what each term is).
//
// Output: float atomic adds into flux[4p + k], k < 3 (vec4 per pixel, w untouched). Needs
// shaderBufferFloat32AtomicAdd; splat_fixed.comp is the same splat without it.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_atomic_float : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "splat.glsl"
