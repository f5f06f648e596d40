// Step 3, surface caustics: the fixed-point splat's 64-bit sums (splat_fixed.comp) back to
// watts. Input: words[8p + 2c] (low) and words[8p + 2c + 1] (high) of channel c < 3; output:
// flux[p] = (hi * 2^32 + lo) / scale per channel, w 0, the float splat's layout. The sums
// stay below 2^62 by the host's choice of scale (splat.rs), so a high word at or above 2^30
// can only come from a broken bound and saturates at 2^62 units.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "generated/splat.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { FIXED_TO_FLOAT_PUSH } pc;

void main() {
    uint p = workload_index();
    if (p >= pc.count) {
        return;
    }
    vec3 f = vec3(0.0);
    for (uint c = 0u; c < 3u; ++c) {
        uint lo = pc.words.u[8u * p + 2u * c];
        uint hi = pc.words.u[8u * p + 2u * c + 1u];
        float units = hi >= 0x40000000u ? 4611686018427387904.0
                                        : float(hi) * 4294967296.0 + float(lo);
        f[c] = units * pc.inv_scale;
    }
    pc.flux.v[p] = vec4(f, 0.0);
}
