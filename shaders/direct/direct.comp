// Direct light of the camera G-buffer (crates/caustics-raster/src/direct.rs), the direct
// layer of caustics-reference's camera paths (paths.rs): at each surface a camera branch
// reaches, albedo / pi * E * max(0, n . -d) for the sun, or albedo / pi * I * max(0, n . -d) /
// r^2 inside a spot's hard-edged cone, where the light sees the point past every object and
// the water surface (visible[] of a Visibility query with both masks: light under the water
// came through the surface and is the surface-caustics layer), times the branch's throughput.
//
// Inputs (push constants, buffer device addresses), pixel i of count: shade_points[i] and
// [count + i] (main and mirror branch points, w 1 where there is one), normal[i] and
// albedo[i] (main surface), transmittance[i] (main throughput), environment[i], reflection[i]
// (mirror surface normal) and reflection[count + i] (mirror throughput x albedo), visible[i]
// and [count + i] (1 when the light sees the point), volumetric[i], sky_irradiance[i] (the
// sky's irradiance at the main surface, W/m^2, when flags has FLAG_SKY),
// mirror_caustics[count + i] (the surface-caustics irradiance at the mirror point, W/m^2, when
// flags has FLAG_MIRROR_CAUSTICS; its radiance reflection[count + i] * E / pi joins the
// additive output); the light (DirectLight:
// the sun's unit travel direction and irradiance, or the spot's position, axis, cone cosine
// and intensity). Sky light on the main surface, transmittance[i] * albedo[i] *
// sky_irradiance[i] / pi, is the reference's sky-probe part of the environment layer.
// Outputs (w 0):
// - direct[i]: the main surface's direct radiance before the eye path (the combine's
//   `direct`, which it multiplies by the transmittance);
// - direct_layer[i]: what the camera receives of direct light, transmittance[i] * direct[i]
//   plus the mirror branch's;
// - additive[i]: volumetric[i] + environment[i] + sky light + the mirror branch's direct
//   light and caustics, the radiance the combine adds after the transmittance (its
//   `volumetric` input).
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "generated/direct.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

// position_kind.w is 0 for the sun (xyz its travel direction) and 1 for a spot (xyz its
// position).
layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer DirectLight {
    DIRECT_LIGHT
};

layout(push_constant) uniform Push { DIRECT_PUSH } pc;

// std::f32::consts::FRAC_1_PI, to which this literal rounds.
const float FRAC_1_PI = 0.318309886183790671538;

// The irradiance the light gives a surface at p with unit normal nrm (before visibility).
vec3 irradiance_at(vec3 p, vec3 nrm) {
    vec4 pk = pc.light.position_kind;
    vec3 radiant = pc.light.radiant.rgb;
    if (pk.w < 0.5) {
        return radiant * max(dot(nrm, -pk.xyz), 0.0);
    }
    vec3 v = p - pk.xyz;
    float r2 = dot(v, v);
    if (!(r2 > 0.0)) {
        return vec3(0.0);
    }
    vec3 d = v * inversesqrt(r2);
    if (dot(d, pc.light.axis_cos.xyz) < pc.light.axis_cos.w) {
        return vec3(0.0);
    }
    return radiant * (max(dot(nrm, -d), 0.0) / r2);
}

void main() {
    uint i = workload_index();
    if (i >= pc.count) {
        return;
    }
    uint n = pc.count;
    vec3 main_direct = vec3(0.0);
    vec4 main_point = pc.shade_points.v[i];
    if (main_point.w > 0.5 && pc.visible.u[i] != 0u) {
        main_direct = pc.albedo.v[i].rgb * FRAC_1_PI
            * irradiance_at(main_point.xyz, pc.normal.v[i].xyz);
    }
    vec3 mirror_direct = vec3(0.0);
    vec4 mirror_point = pc.shade_points.v[n + i];
    if (mirror_point.w > 0.5 && pc.visible.u[n + i] != 0u) {
        mirror_direct = pc.reflection.v[n + i].rgb * FRAC_1_PI
            * irradiance_at(mirror_point.xyz, pc.reflection.v[i].xyz);
    }
    vec3 mirror_caustic = vec3(0.0);
    if ((pc.flags & FLAG_MIRROR_CAUSTICS) != 0u && mirror_point.w > 0.5) {
        mirror_caustic = pc.reflection.v[n + i].rgb * FRAC_1_PI * pc.mirror_caustics.v[n + i].rgb;
    }
    vec3 t = pc.transmittance.v[i].rgb;
    vec3 sky = vec3(0.0);
    // An if, not ?:, so that no load from the null address is ever issued.
    if ((pc.flags & FLAG_SKY) != 0u && pc.shade_points.v[i].w > 0.5) {
        sky = t * (pc.albedo.v[i].rgb * pc.sky_irradiance.v[i].rgb * FRAC_1_PI);
    }
    pc.direct.v[i] = vec4(main_direct, 0.0);
    pc.direct_layer.v[i] = vec4(t * main_direct + mirror_direct, 0.0);
    pc.additive.v[i] = vec4(pc.volumetric.v[i].rgb + pc.environment.v[i].rgb + sky
                            + mirror_direct + mirror_caustic, 0.0);
}
