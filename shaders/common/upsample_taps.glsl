// The taps of 2x joint-bilateral upsampling (crates/caustics-denoise/src/upsample.rs, whose
// module docs give the weights), shared by shaders/denoise/upsample.comp (the high pixel's
// centre at fixed low coordinates) and reproject.comp (the high pixel's surface point
// projected into the low camera): the 2x2 low texels around low coordinates (u, v) blended
// with bilinear x depth x normal weights against the high pixel's depth z_p and normal n_p,
// the low texel of nearest depth when every weight vanishes, background only from
// background. Some tap must lie inside the low image. `blended` tells which: true when some
// tap had a weight, false when the nearest-depth fallback gave the value (no low texel sees
// a surface like the high pixel's). Needs denoise.glsl.
#ifndef UPSAMPLE_TAPS_GLSL
#define UPSAMPLE_TAPS_GLSL

vec3 upsample_taps(DenoiseIn low, DenoiseIn low_position_depth, DenoiseIn low_normal,
                   uint low_width, uint low_height, float u, float v, float z_p, vec3 n_p,
                   bool p_is_geometry, float sigma_depth, float depth_edge,
                   float normal_power, out bool blended) {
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
        if (qy < 0 || qy >= int(low_height)) {
            continue;
        }
        precise float wy = dy == 0 ? 1.0 - fy : fy;
        for (int dx = 0; dx < 2; dx++) {
            int qx = x0 + dx;
            if (qx < 0 || qx >= int(low_width)) {
                continue;
            }
            precise float wx = dx == 0 ? 1.0 - fx : fx;
            uint q = uint(qx) + low_width * uint(qy);
            float z_q = low_position_depth.v[q].w;
            bool q_is_geometry = denoise_is_geometry(z_q);
            precise float bilinear = wx * wy;
            precise float w;
            float mismatch;
            if (p_is_geometry && q_is_geometry) {
                float g = denoise_geometry_weight(
                    z_p, n_p, z_q, low_normal.v[q].xyz,
                    sigma_depth, depth_edge, normal_power);
                w = bilinear * g;
                mismatch = abs(z_q - z_p);
            } else if (!p_is_geometry && !q_is_geometry) {
                w = bilinear;
                mismatch = 0.0;
            } else {
                w = 0.0;
                mismatch = DENOISE_INF;
            }
            sum += w * low.v[q].xyz;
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
    blended = weight_sum > 0.0;
    if (blended) {
        precise vec3 mean = sum / weight_sum;
        result = mean;
    } else {
        // Some tap is always in bounds because ceil(high / 2) == low.
        result = low.v[nearest].xyz;
    }
    return result;
}

#endif
