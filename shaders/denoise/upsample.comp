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
#include "upsample_taps.glsl"
#include "generated/denoise.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push { UPSAMPLE_PUSH } pc;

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
    // Plain upsampling keeps w = 0 (the module header's image layout); only reprojection
    // reports whether a tap was blended.
    bool blended;
    vec3 result = upsample_taps(pc.low, pc.low_position_depth, pc.low_normal, pc.low_width,
                                pc.low_height, u, v, z_p, n_p, p_is_geometry,
                                pc.sigma_depth, pc.depth_edge, pc.normal_power, blended);
    pc.dst.v[i] = vec4(result, 0.0);
}
