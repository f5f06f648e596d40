// One iteration of the edge-avoiding à-trous blur (crates/caustics-denoise/src/blur.rs, whose
// module docs give the weights): 5x5 B3-spline taps `step` pixels apart, weighed by depth,
// normal and world position, taps outside the image or on background skipped, background
// passed through. One invocation per pixel; the host dispatches one iteration per call,
// ping-ponging between buffers.
//
// Inputs (push constants, buffer device addresses): the source image, the guide
// (position_depth, normal), the size, the step and the edge-stopping parameters. A step of 0
// copies the source (the zero-iteration blur). Output: the filtered image (w = 0).
//
// With sigma_luminance > 0 it is the variance-guided blur (blur.rs variance_guided_blur): the
// source's w is each pixel's luminance variance, the taps are weighed by their luminance's
// distance from the centre's in units of sigma_luminance standard deviations (the variance's
// 3x3 binomial mean over geometry pixels), and the output's w is the filtered variance,
// sum w^2 v / (sum w)^2.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "denoise.glsl"
#include "generated/denoise.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push { BLUR_PUSH } pc;

// The B3-spline taps of one axis, for offsets -2..=2; exact in binary.
const float B3[5] = float[5](1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0);
// The variance prefilter's taps, -1..=1.
const float BINOMIAL[3] = float[3](0.25, 0.5, 0.25);

// Rec. 709 luminance in blur.rs's order.
float luminance(vec3 c) {
    precise float l = 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
    return l;
}

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.width || p.y >= pc.height) {
        return;
    }
    uint i = p.x + pc.width * p.y;
    vec4 src_p = pc.src.v[i];
    vec3 c_p = src_p.xyz;
    vec4 pd_p = pc.position_depth.v[i];
    float z_p = pd_p.w;
    bool guided = pc.sigma_luminance > 0.0;
    if (pc.step == 0 || !denoise_is_geometry(z_p)) {
        pc.dst.v[i] = vec4(c_p, guided ? src_p.w : 0.0);
        return;
    }
    float l_p = 0.0;
    float scale = 1.0;
    if (guided) {
        l_p = luminance(c_p);
        precise float vs = 0.0;
        precise float ws = 0.0;
        for (int ky = 0; ky < 3; ky++) {
            int qy = int(p.y) + ky - 1;
            if (qy < 0 || qy >= int(pc.height)) {
                continue;
            }
            for (int kx = 0; kx < 3; kx++) {
                int qx = int(p.x) + kx - 1;
                if (qx < 0 || qx >= int(pc.width)) {
                    continue;
                }
                uint q = uint(qx) + pc.width * uint(qy);
                if (!denoise_is_geometry(pc.position_depth.v[q].w)) {
                    continue;
                }
                precise float k = BINOMIAL[kx] * BINOMIAL[ky];
                vs += k * pc.src.v[q].w;
                ws += k;
            }
        }
        precise float s = pc.sigma_luminance * sqrt(max(vs / ws, 0.0)) + 1e-10;
        scale = s;
    }
    vec3 n_p = pc.normal.v[i].xyz;
    precise vec3 sum = vec3(0.0);
    precise float weight_sum = 0.0;
    precise float var_sum = 0.0;
    // The loops and the order of the sums are the CPU's (rows, then columns), so the
    // floating-point sums round alike.
    for (int ky = 0; ky < 5; ky++) {
        int qy = int(p.y) + (ky - 2) * pc.step;
        if (qy < 0 || qy >= int(pc.height)) {
            continue;
        }
        for (int kx = 0; kx < 5; kx++) {
            int qx = int(p.x) + (kx - 2) * pc.step;
            if (qx < 0 || qx >= int(pc.width)) {
                continue;
            }
            uint q = uint(qx) + pc.width * uint(qy);
            vec4 pd_q = pc.position_depth.v[q];
            if (!denoise_is_geometry(pd_q.w)) {
                continue;
            }
            float g = denoise_geometry_weight(
                z_p, n_p, pd_q.w, pc.normal.v[q].xyz,
                pc.sigma_depth, pc.depth_edge, pc.normal_power);
            if (g == 0.0) {
                continue;
            }
            precise vec3 d = pd_q.xyz - pd_p.xyz;
            precise float d2 = d.x * d.x + d.y * d.y + d.z * d.z;
            precise float wq = B3[kx] * B3[ky] * g * exp(-d2 * pc.inv_position2);
            vec4 src_q = pc.src.v[q];
            if (guided) {
                wq *= exp(-abs(luminance(src_q.xyz) - l_p) / scale);
                var_sum += wq * wq * src_q.w;
            }
            sum += wq * src_q.xyz;
            weight_sum += wq;
        }
    }
    // The centre tap has weight h(0)^2 > 0, so weight_sum > 0 here.
    precise vec3 result = sum / weight_sum;
    precise float variance = var_sum / (weight_sum * weight_sum);
    pc.dst.v[i] = vec4(result, guided ? variance : 0.0);
}
