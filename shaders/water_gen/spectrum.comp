// The FFT ocean's spectra at time t (crates/caustics-raster/src/water_gen.rs), the GPU twin of
// caustics_core::water::ocean::OceanTile::{spectrum, fields} before the transform:
// h~(k, t) = h0(k) e^{i w t} + conj(h0(-k)) e^{-i w t}, then the eight field spectra h~,
// i k h~ (slopes), -i k/|k| h~ (Tessendorf's D) and k k^T/|k| h~ (its derivatives), packed
// pairwise as f_a + i f_b (both fields are real, so the inverse FFT returns f_a in the real
// and f_b in the imaginary part).
//
// Inputs (push constants): bins[idx] for every bin idx = a + M b (h0, conj(h0(-k)), k and its
// ratios, w; all zero for k = 0), the time. Output: spectrum[a + pitch b], rows padded to
// `pitch` elements so that the FFT's column pass does not stride by a power of two.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "grid.glsl"
#include "generated/water_gen.glsl"

layout(local_size_x = WATER_GEN_GROUP_SIZE) in;

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer OceanBinArray {
    OceanBin b[];
};

layout(push_constant) uniform Push { SPECTRUM_PUSH };

vec2 cmul(vec2 a, vec2 b) {
    return vec2(a.x * b.x - a.y * b.y, a.x * b.y + a.y * b.x);
}

// f_a + i f_b for complex f_a, f_b.
vec2 pack(vec2 fa, vec2 fb) {
    return fa + vec2(-fb.y, fb.x);
}

void main() {
    uint idx = water_gen_index();
    if (idx >= size * size) {
        return;
    }
    OceanBin bin = bins.b[idx];
    float wt = phase_turns(bin.rate, time_lo, time_hi);
    vec2 e = vec2(cos(wt), sin(wt));
    vec2 h = cmul(bin.h0.xy, e) + cmul(bin.h0.zw, vec2(e.x, -e.y));
    vec2 ih = vec2(-h.y, h.x);
    vec2 slope_x = ih * bin.k.x;
    vec2 slope_z = ih * bin.k.y;
    vec2 dx = -ih * bin.k.z;
    vec2 dz = -ih * bin.k.w;
    vec2 dxx = h * bin.kk.x;
    vec2 dzz = h * bin.kk.y;
    vec2 dxz = h * bin.kk.z;
    spectrum.f[idx % size + pitch * (idx / size)] = OceanField(
        vec4(pack(h, slope_x), pack(slope_z, dx)),
        vec4(pack(dz, dxx), pack(dzz, dxz)));
}
