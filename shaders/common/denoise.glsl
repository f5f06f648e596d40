// Buffers and weights shared by the denoise passes (shaders/denoise/), the GPU side of
// crates/caustics-denoise/src/gpu/mod.rs, whose module header documents the layouts:
//
// * an RGB image is `vec4 texel[width * height]`, pixel (x, y) at x + width * y (row 0 at the
//   top, as caustics_core::image::Image), rgb in xyz; w is ignored on reading and written 0;
// * a guide is two such buffers: `position_depth` (world position in xyz, linear view depth
//   in w; a depth that is not finite or not > 0 marks background) and `normal` (unit world
//   normal in xyz, w ignored).
//
// The arithmetic mirrors the CPU references (crates/caustics-denoise/src/guide.rs, blur.rs,
// upsample.rs, combine.rs) operation for operation, and results that the CPU computes
// without fused multiply-adds are declared `precise` so that no compiler contracts them:
// then only exp, pow and division can differ from the CPU's, by a few ulp.
#ifndef DENOISE_GLSL
#define DENOISE_GLSL

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer DenoiseIn {
    vec4 v[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) writeonly buffer DenoiseOut {
    vec4 v[];
};

// +infinity, the mismatch of a tap that may never be the nearest-depth fallback's choice
// while a better one exists.
#define DENOISE_INF uintBitsToFloat(0x7f800000u)

// True for the depth of a pixel that sees geometry rather than background
// (guide.rs is_geometry_depth).
bool denoise_is_geometry(float z) {
    return !isnan(z) && !isinf(z) && z > 0.0;
}

// The geometric edge-stopping weight of blur and upsampling (guide.rs geometry_weight):
// exp(-|z_q - z_p| / (sigma_depth * z_p)) * max(0, n_p . n_q)^normal_power, and exactly 0
// past the relative depth edge or between back-to-back normals.
float denoise_geometry_weight(
    float z_p, vec3 n_p, float z_q, vec3 n_q,
    float sigma_depth, float depth_edge, float normal_power
) {
    precise float rel = abs(z_q - z_p) / z_p;
    // A NaN difference (from a NaN depth) counts as an edge too.
    if (isnan(rel) || rel > depth_edge) {
        return 0.0;
    }
    // Summed in glam's order, unfused, so the sign test below agrees with the CPU's.
    precise float c = n_p.x * n_q.x + n_p.y * n_q.y + n_p.z * n_q.z;
    if (c <= 0.0) {
        return 0.0;
    }
    precise float w = exp(-rel / sigma_depth) * pow(c, normal_power);
    return w;
}

#endif
