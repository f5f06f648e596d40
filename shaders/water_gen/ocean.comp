// The FFT ocean's water grid (crates/caustics-raster/src/water_gen.rs), the GPU twin of
// caustics_core::water::ocean::{OceanFields::sample, FieldSample::surface}: each vertex takes
// the eight fields at its rest position x0 by bilinear interpolation of the periodic M x M
// samples (sample (a, b) at world (a, b) L / M, the tile anchored at the origin), moves to
// (x0 - lambda Dx, height + h, z0 - lambda Dz) and gets the Jacobian-correct normal
// dP/dz0 x dP/dx0 of the interpolated derivatives.
//
// Inputs (push constants): the transformed fields (sample (a, b) at a + pitch b), the grid,
// choppiness lambda, M / L and M.
// Output: vertices[v] for every grid vertex v.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "grid.glsl"
#include "generated/water_gen.glsl"

layout(local_size_x = WATER_GEN_GROUP_SIZE) in;

layout(push_constant) uniform Push { OCEAN_PUSH };

OceanField at(uint a, uint b) {
    return fields.f[a + pitch * b];
}

void main() {
    uint v = water_gen_index();
    if (v >= resolution * resolution) {
        return;
    }
    vec2 x0 = rest_position(v, resolution, lo, size);
    vec2 u = x0 * per_metre;
    vec2 f = floor(u);
    // M is a power of two, so masking the two's-complement index wraps negative ones too.
    uvec2 s0 = uvec2(ivec2(f) & int(fft_size - 1u));
    uvec2 s1 = (s0 + 1u) & (fft_size - 1u);
    vec2 t = u - f;
    OceanField f00 = at(s0.x, s0.y);
    OceanField f10 = at(s1.x, s0.y);
    OceanField f01 = at(s0.x, s1.y);
    OceanField f11 = at(s1.x, s1.y);
    vec4 lo_a = f00.a + (f10.a - f00.a) * t.x;
    vec4 hi_a = f01.a + (f11.a - f01.a) * t.x;
    vec4 lo_b = f00.b + (f10.b - f00.b) * t.x;
    vec4 hi_b = f01.b + (f11.b - f01.b) * t.x;
    vec4 a = lo_a + (hi_a - lo_a) * t.y;
    vec4 b = lo_b + (hi_b - lo_b) * t.y;
    // a = (h, dh/dx, dh/dz, Dx), b = (Dz, dDx/dx, dDz/dz, dDx/dz).
    float l = choppiness;
    vec3 tx = vec3(1.0 - l * b.y, a.y, -l * b.w);
    vec3 tz = vec3(-l * b.w, a.z, 1.0 - l * b.z);
    vec3 p = vec3(x0.x - l * a.w, height + a.x, x0.y - l * b.x);
    vertices.v[v] = WaterVertex(vec4(p, 1.0), vec4(surface_normal(tx, tz), 0.0));
}
