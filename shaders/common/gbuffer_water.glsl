// The camera G-buffer through the water surface (crates/caustics-raster/src/gbuffer.rs,
// GBufferPass::record_through_water): the parameter block both of its shaders read
// (shaders/gbuffer/interface.comp and water_resolve.comp; its 272-byte layout is generated
// from `WaterParams` there), the medium's slab and the sky, ported from caustics-reference's
// frame.rs and caustics_core::scene::Environment. Needs GL_EXT_buffer_reference,
// GL_GOOGLE_include_directive, trace_records.glsl, generated/shader_types.glsl,
// workload_buffers.glsl and scene_attributes.glsl.
#ifndef GBUFFER_WATER_GLSL
#define GBUFFER_WATER_GLSL

#include "generated/gbuffer.glsl"

// Written into GpuRay::pad0 of a main secondary ray: the camera ray met the water first and
// this ray carries on from there (else pad0 = 0 and the primary hit is the pixel's).
#define WATER_CROSSED 1u

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer WaterIndexArray {
    uint i[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) buffer WaterParams {
    WATER_PARAMS
};

// FrameScene::water_interval: the part [t0, t1] of origin + t dir, t in [0, t_end], inside
// the water rectangle's vertical slab; false when empty.
bool water_interval(WaterParams p, vec3 origin, vec3 dir, float t_end, out float t0, out float t1) {
    t0 = 0.0;
    t1 = t_end;
    vec2 o = origin.xz;
    vec2 d = dir.xz;
    vec2 lo = p.rect.xy;
    vec2 hi = p.rect.zw;
    for (int k = 0; k < 2; k++) {
        if (abs(d[k]) < 1e-12) {
            if (o[k] < lo[k] || o[k] > hi[k]) {
                return false;
            }
        } else {
            float a = (lo[k] - o[k]) / d[k];
            float b = (hi[k] - o[k]) / d[k];
            t0 = max(t0, min(a, b));
            t1 = min(t1, max(a, b));
        }
    }
    return t1 > t0;
}

// Beer-Lambert over the stretch of a ray below the surface that runs through the medium
// (FrameScene::medium_length, Medium::transmittance).
vec3 water_transmittance(WaterParams p, vec3 origin, vec3 dir, float t_end) {
    float t0;
    float t1;
    if (!water_interval(p, origin, dir, t_end, t0, t1)) {
        return vec3(1.0);
    }
    return exp(-p.sigma_t.rgb * (t1 - t0));
}

// Environment::sky: horizon to zenith by the square root of the elevation's sine; below the
// horizon it stays at the horizon value.
vec3 water_sky(WaterParams p, vec3 dir) {
    float t = sqrt(clamp(dir.y, 0.0, 1.0));
    // glam's lerp: a + (b - a) * t.
    return p.sky_horizon.rgb + (p.sky_zenith.rgb - p.sky_horizon.rgb) * t;
}

#endif
