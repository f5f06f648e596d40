// The water vertex of the GPU passes as vertex input. The struct itself is in
// shader_types.glsl (from crates/caustics-core/src/shader_types.rs, whose asserts guard the
// layout): 32 bytes, world-space position (w = 1) then world-space unit normal (w = 0).
#ifndef WATER_VERTEX_GLSL
#define WATER_VERTEX_GLSL

#include "shader_types.glsl"

// As vertex input: binding 0, stride 32, these locations (R32G32B32_SFLOAT each).
#define WATER_VERTEX_LOCATION_POSITION 0
#define WATER_VERTEX_LOCATION_NORMAL 1

#endif
