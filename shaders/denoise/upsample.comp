// 2x joint-bilateral upsampling (crates/caustics-denoise/src/upsample.rs, whose module docs
// give the weights): each high-resolution pixel blends the 2x2 low texels around its centre
// with bilinear x depth x normal weights, falls back to the low texel of nearest depth when
// every weight vanishes, and background takes only background. One invocation per high pixel.
//
// Inputs (push constants, buffer device addresses): the low image, the low and high guides
// (position_depth and normal each), both sizes (low = ceil(high / 2) per axis, checked on the
// host) and the edge-stopping parameters. Output: the high-resolution image (w = 0).
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "denoise.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

// Keep in step with `UpsamplePush` in crates/caustics-denoise/src/gpu/upsample.rs (80 bytes).
layout(push_constant) uniform Push {
    DenoiseIn low;
    DenoiseIn low_position_depth;
    DenoiseIn low_normal;
    DenoiseIn high_position_depth;
    DenoiseIn high_normal;
    DenoiseOut dst;
    uint low_width;
    uint low_height;
    uint high_width;
    uint high_height;
    float sigma_depth;
    float depth_edge;
    float normal_power;
    uint pad;
} pc;

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.high_width || p.y >= pc.high_height) {
        return;
    }
    uint i = p.x + pc.high_width * p.y;
    float z_p = pc.high_position_depth.v[i].w;
    vec3 n_p = pc.high_normal.v[i].xyz;
    bool p_is_geometry = denoise_is_geometry(z_p);

    // The high pixel's centre in low texel coordinates; fx and fy are 0.25 or 0.75.
    precise float u = (float(p.x) + 0.5) * 0.5 - 0.5;
    precise float v = (float(p.y) + 0.5) * 0.5 - 0.5;
    int x0 = int(floor(u));
    int y0 = int(floor(v));
    precise float fx = u - float(x0);
    precise float fy = v - float(y0);

    precise vec3 sum = vec3(0.0);
    precise float weight_sum = 0.0;
    // The fallback: the tap of least depth mismatch, ties to the larger bilinear weight, then
    // to the earlier tap (the CPU's tuple order on (mismatch, -bilinear)).
    bool have_nearest = false;
    float nearest_mismatch = 0.0;
    float nearest_key = 0.0;
    uint nearest = 0u;
    for (int dy = 0; dy < 2; dy++) {
        int qy = y0 + dy;
        if (qy < 0 || qy >= int(pc.low_height)) {
            continue;
        }
        precise float wy = dy == 0 ? 1.0 - fy : fy;
        for (int dx = 0; dx < 2; dx++) {
            int qx = x0 + dx;
            if (qx < 0 || qx >= int(pc.low_width)) {
                continue;
            }
            precise float wx = dx == 0 ? 1.0 - fx : fx;
            uint q = uint(qx) + pc.low_width * uint(qy);
            float z_q = pc.low_position_depth.v[q].w;
            bool q_is_geometry = denoise_is_geometry(z_q);
            precise float bilinear = wx * wy;
            precise float w;
            float mismatch;
            if (p_is_geometry && q_is_geometry) {
                float g = denoise_geometry_weight(
                    z_p, n_p, z_q, pc.low_normal.v[q].xyz,
                    pc.sigma_depth, pc.depth_edge, pc.normal_power);
                w = bilinear * g;
                mismatch = abs(z_q - z_p);
            } else if (!p_is_geometry && !q_is_geometry) {
                w = bilinear;
                mismatch = 0.0;
            } else {
                w = 0.0;
                mismatch = DENOISE_INF;
            }
            sum += w * pc.low.v[q].xyz;
            weight_sum += w;
            float key = -bilinear;
            if (!have_nearest || mismatch < nearest_mismatch
                || (mismatch == nearest_mismatch && key < nearest_key)) {
                have_nearest = true;
                nearest_mismatch = mismatch;
                nearest_key = key;
                nearest = q;
            }
        }
    }
    vec3 result;
    if (weight_sum > 0.0) {
        precise vec3 mean = sum / weight_sum;
        result = mean;
    } else {
        // Some tap is always in bounds because ceil(high / 2) == low.
        result = pc.low.v[nearest].xyz;
    }
    pc.dst.v[i] = vec4(result, 0.0);
}
