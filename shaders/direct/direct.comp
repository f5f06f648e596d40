// Direct sunlight of the camera G-buffer (crates/caustics-raster/src/direct.rs), the direct
// layer of caustics-reference's camera paths (paths.rs): at each surface a camera branch
// reaches, albedo / pi * E * max(0, n . -d) where the sun sees the point past every object and
// the water surface (visible[] of a Visibility query with both masks: light under the water
// came through the surface and is the surface-caustics layer), times the branch's throughput.
//
// Inputs (push constants, buffer device addresses), pixel i of count: shade_points[i] and
// [count + i] (main and mirror branch points, w 1 where there is one), normal[i] and
// albedo[i] (main surface), transmittance[i] (main throughput), environment[i], reflection[i]
// (mirror surface normal) and reflection[count + i] (mirror throughput x albedo), visible[i]
// and [count + i] (1 when the sun sees the point), volumetric[i], sky_irradiance[i] (the
// sky's irradiance at the main surface, W/m^2, when has_sky is 1); the sun's unit travel
// direction and irradiance. Sky light on the main surface, transmittance[i] * albedo[i] *
// sky_irradiance[i] / pi, is the reference's sky-probe part of the environment layer.
// Outputs (w 0):
// - direct[i]: the main surface's direct radiance before the eye path (the combine's
//   `direct`, which it multiplies by the transmittance);
// - direct_layer[i]: what the camera receives of direct light, transmittance[i] * direct[i]
//   plus the mirror branch's;
// - additive[i]: volumetric[i] + environment[i] + sky light + the mirror branch's direct
//   light, the radiance the combine adds after the transmittance (its `volumetric` input).
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "shader_types.glsl"
#include "workload_buffers.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

// Keep in step with `DirectPush` in crates/caustics-raster/src/direct.rs (128 bytes).
layout(push_constant) uniform Push {
    Vec4Array shade_points;
    Vec4Array normal;
    Vec4Array albedo;
    Vec4Array transmittance;
    Vec4Array environment;
    Vec4Array reflection;
    UintArray visible;
    Vec4Array volumetric;
    Vec4Array direct;
    Vec4Array direct_layer;
    Vec4Array additive;
    Vec4Array sky_irradiance;
    vec3 sun_direction;
    uint count;
    vec3 irradiance;
    uint has_sky;
} pc;

// std::f32::consts::FRAC_1_PI, to which this literal rounds.
const float FRAC_1_PI = 0.318309886183790671538;

void main() {
    uint i = workload_index();
    if (i >= pc.count) {
        return;
    }
    uint n = pc.count;
    vec3 to_sun = -pc.sun_direction;
    vec3 main_direct = vec3(0.0);
    if (pc.shade_points.v[i].w > 0.5 && pc.visible.u[i] != 0u) {
        float cos_n = max(dot(pc.normal.v[i].xyz, to_sun), 0.0);
        main_direct = pc.albedo.v[i].rgb * FRAC_1_PI * (pc.irradiance * cos_n);
    }
    vec3 mirror_direct = vec3(0.0);
    if (pc.shade_points.v[n + i].w > 0.5 && pc.visible.u[n + i] != 0u) {
        float cos_n = max(dot(pc.reflection.v[i].xyz, to_sun), 0.0);
        mirror_direct = pc.reflection.v[n + i].rgb * FRAC_1_PI * (pc.irradiance * cos_n);
    }
    vec3 t = pc.transmittance.v[i].rgb;
    vec3 sky = vec3(0.0);
    // An if, not ?:, so that no load from the null address is ever issued.
    if (pc.has_sky != 0u && pc.shade_points.v[i].w > 0.5) {
        sky = t * (pc.albedo.v[i].rgb * pc.sky_irradiance.v[i].rgb * FRAC_1_PI);
    }
    pc.direct.v[i] = vec4(main_direct, 0.0);
    pc.direct_layer.v[i] = vec4(t * main_direct + mirror_direct, 0.0);
    pc.additive.v[i] = vec4(pc.volumetric.v[i].rgb + pc.environment.v[i].rgb + sky
                            + mirror_direct, 0.0);
}
