// Joint-bilateral upsampling by reprojection (crates/caustics-denoise/src/gpu/reproject.rs):
// as upsample.comp, except that the high pixel's low coordinates and depth come from
// projecting its surface point into the low image's pinhole camera rather than from its
// pixel position. The low image is then free to be a view of the surfaces other than the
// high one's: the surface caustics are splatted and denoised in the straight half-resolution
// view, while the full-resolution G-buffer sees surfaces through the water surface. For a
// straight high view of the same camera and an even size it reduces to upsample.comp (up to
// the rounding of the projection).
//
// Inputs (push constants, buffer device addresses): the low image and guide, the high
// guide, both sizes, the edge-stopping parameters and the low camera (origin, tan of half
// the vertical field of view in origin.w; unit right, aspect in right.w; unit up; forward =
// cross(up, right)). A high pixel whose point is background, behind the low camera or
// outside its image gets 0. Output: the high-resolution image, w = 1 where the value was
// blended from low texels that see a surface like the high pixel's (its point is seen by the
// low view), w = 0 where it is 0 or the nearest-depth fallback's (the point is hidden in the
// low view, as the floor behind a pool wall, or on a silhouette finer than the low pixels).
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "denoise.glsl"
#include "upsample_taps.glsl"
#include "generated/denoise.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push { REPROJECT_PUSH } pc;

void main() {
    uvec2 p = gl_GlobalInvocationID.xy;
    if (p.x >= pc.high_width || p.y >= pc.high_height) {
        return;
    }
    uint i = p.x + pc.high_width * p.y;
    vec4 pd = pc.high_position_depth.v[i];
    vec3 n_p = pc.high_normal.v[i].xyz;
    vec3 result = vec3(0.0);
    bool blended = false;
    if (denoise_is_geometry(pd.w)) {
        vec3 forward = cross(pc.up.xyz, pc.right.xyz);
        vec3 to_p = pd.xyz - pc.origin.xyz;
        float z_p = dot(to_p, forward);
        float tan_y = pc.origin.w;
        float tan_x = tan_y * pc.right.w;
        float sx = dot(to_p, pc.right.xyz) / (z_p * tan_x);
        float sy = dot(to_p, pc.up.xyz) / (z_p * tan_y);
        if (z_p > 0.0 && abs(sx) < 1.0 && abs(sy) < 1.0) {
            // The CameraBasis pixel convention: x + 0.5 = (sx + 1) w / 2, y + 0.5 = (1 - sy) h / 2.
            float u = (sx + 1.0) * 0.5 * float(pc.low_width) - 0.5;
            float v = (1.0 - sy) * 0.5 * float(pc.low_height) - 0.5;
            result = upsample_taps(pc.low, pc.low_position_depth, pc.low_normal, pc.low_width,
                                   pc.low_height, u, v, z_p, n_p, true,
                                   pc.sigma_depth, pc.depth_edge, pc.normal_power, blended);
        }
    }
    pc.dst.v[i] = vec4(result, blended ? 1.0 : 0.0);
}
