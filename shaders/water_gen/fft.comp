// One pass of the FFT ocean's unnormalised inverse 2D FFT (crates/caustics-raster/src/
// water_gen.rs), f(x) = sum_k f~(k) e^{i k . x} as rustfft's inverse transform: each
// workgroup transforms one line (a row, or a column) of the M x M field array in place, all
// four packed complex fields at once, by a radix-2 decimation-in-time FFT in shared memory
// (bit-reversed load, log2 M butterfly stages). The host records it for the rows, then for
// the columns.
//
// Inputs (push constants): data (OceanField per element), twiddles[j] = e^{2 pi i j / M} for
// j < M/2, M = 2^log2_size <= 512, element p of line l at l * line_stride + p * element_stride
// (rows: line_stride = pitch, element_stride = 1; columns the other way round).
// Output: data, transformed along the lines.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "grid.glsl"
#include "generated/water_gen.glsl"

layout(local_size_x = WATER_GEN_GROUP_SIZE) in;

layout(buffer_reference, std430, buffer_reference_align = 8) readonly buffer Vec2Array {
    vec2 v[];
};

layout(push_constant) uniform Push { FFT_PUSH };

// Fields a and b of the line's elements (16 KiB at M = 512).
shared vec4 line_a[MAX_FFT_SIZE];
shared vec4 line_b[MAX_FFT_SIZE];

// w times both complex numbers of v.
vec4 cmul2(vec2 w, vec4 v) {
    return vec4(w.x * v.x - w.y * v.y, w.x * v.y + w.y * v.x,
                w.x * v.z - w.y * v.w, w.x * v.w + w.y * v.z);
}

void main() {
    uint base = gl_WorkGroupID.x * line_stride;
    uint tid = gl_LocalInvocationID.x;
    for (uint p = tid; p < size; p += WATER_GEN_GROUP_SIZE) {
        uint q = bitfieldReverse(p) >> (32u - log2_size);
        OceanField f = data.f[base + q * element_stride];
        line_a[p] = f.a;
        line_b[p] = f.b;
    }
    memoryBarrierShared();
    barrier();
    for (uint s = 0u; s < log2_size; s++) {
        uint half_span = 1u << s;
        uint twiddle_step = size >> (s + 1u);
        for (uint j = tid; j < size / 2u; j += WATER_GEN_GROUP_SIZE) {
            uint pos = j & (half_span - 1u);
            uint i0 = ((j >> s) << (s + 1u)) + pos;
            uint i1 = i0 + half_span;
            vec2 w = twiddles.v[pos * twiddle_step];
            vec4 ta = cmul2(w, line_a[i1]);
            vec4 tb = cmul2(w, line_b[i1]);
            vec4 a0 = line_a[i0];
            vec4 b0 = line_b[i0];
            line_a[i0] = a0 + ta;
            line_b[i0] = b0 + tb;
            line_a[i1] = a0 - ta;
            line_b[i1] = b0 - tb;
        }
        memoryBarrierShared();
        barrier();
    }
    for (uint p = tid; p < size; p += WATER_GEN_GROUP_SIZE) {
        data.f[base + p * element_stride] = OceanField(line_a[p], line_b[p]);
    }
}
