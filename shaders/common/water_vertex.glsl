// The water vertex of the GPU passes, std430, as documented in
// crates/caustics-core/src/water/gpu.rs (keep the two in step; the Rust asserts guard the
// layout): 32 bytes, world-space position (w = 1) then world-space unit normal (w = 0).
#ifndef WATER_VERTEX_GLSL
#define WATER_VERTEX_GLSL

struct WaterVertex {
    vec4 position;
    vec4 normal;
};

// As vertex input: binding 0, stride 32, these locations (R32G32B32_SFLOAT each).
#define WATER_VERTEX_LOCATION_POSITION 0
#define WATER_VERTEX_LOCATION_NORMAL 1

#endif
