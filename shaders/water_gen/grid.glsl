// The water grid of the water-generation pass (crates/caustics-raster/src/water_gen.rs), the
// GPU twin of caustics_core::water's grid layout: N vertices per side, vertex (i, j) at index
// i + N j, rest position lo + size * (i, j) / (N - 1) in xz at the water's height. The
// shaders are 1D jobs over the vertices (or FFT bins) in a 2D grid of 64-wide groups, as
// `dispatch_grid` in water_gen.rs sizes them.
#ifndef WATER_GEN_GRID_GLSL
#define WATER_GEN_GRID_GLSL

// The including shader enables GL_EXT_shader_explicit_arithmetic_types_int64 (phase_turns).

#include "generated/shader_types.glsl"
// OceanField, GpuWave, OceanBin and the pass's push constants.
#include "generated/water_gen.glsl"

#define WATER_GEN_GROUP_SIZE 64

layout(buffer_reference, std430, buffer_reference_align = 16) writeonly buffer WaterVertexOut {
    WaterVertex v[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) buffer OceanFieldArray {
    OceanField f[];
};

// 2 pi times the fraction of a turn the phase rate `rate` (turn_rate in water_gen.rs) has
// advanced by `time` units: the top 24 bits of their wrapping 64-bit product.
float phase_turns(uvec2 rate, uint time_lo, uint time_hi) {
    uint64_t turns = packUint2x32(rate) * packUint2x32(uvec2(time_lo, time_hi));
    return float(uint(turns >> 40)) * (6.28318530717958647692 / 16777216.0);
}

uint water_gen_index() {
    return gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * WATER_GEN_GROUP_SIZE;
}

// Rest position (xz) of vertex index v of an n x n grid.
vec2 rest_position(uint v, uint n, vec2 lo, vec2 size) {
    uvec2 ij = uvec2(v % n, v / n);
    return lo + size * (vec2(ij) / float(n - 1u));
}

// The unit normal dP/dz0 x dP/dx0 of tangents tx = dP/dx0 and tz = dP/dz0, +y where they
// are degenerate (the CPU's `surface_normal` and `normalize_or(Vec3::Y)`).
vec3 surface_normal(vec3 tx, vec3 tz) {
    vec3 n = cross(tz, tx);
    float len = length(n);
    return len > 0.0 && !isinf(1.0 / len) ? n / len : vec3(0.0, 1.0, 0.0);
}

#endif
