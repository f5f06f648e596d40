// Camera G-buffer through the water, resolve: each pixel's main branch (the primary hit, or
// where the ray met the water first the traced main secondary ray of interface.comp) into
// the guide layout, plus what the direct-light pass and the combine need, as caustics-
// reference's camera paths (paths.rs) see it.
//
// Outputs, pixel i of count:
// - position_depth[i]: xyz world position of the surface seen (through the water where the
//   ray met it), w its linear view depth dot(P - camera, forward) (t dot(dir, forward) for a
//   straight ray); background xyz 0, w +inf. normal[i]: unit shading normal turned toward
//   the ray that arrives there; albedo[i]; ids[2i], ids[2i + 1] (as resolve.comp).
// - transmittance[i]: rgb throughput of the main branch from the camera to that surface:
//   Fresnel (1 - R) (n_i / n_t)^2 at the water (1 under total internal reflection) times
//   exp(-sigma_t l) over its stretches in the medium (w 0).
// - environment[i]: rgb sky radiance along the branches that escape (main and mirror), each
//   times its throughput (w 0).
// - shade_points[i], shade_points[count + i]: the main and mirror branches' surface points
//   (w 1; 0 where the branch sees no surface), for the sun visibility.
// - reflection[i]: the mirror branch's surface normal (toward its ray, w 0);
//   reflection[count + i]: its throughput times that surface's albedo (w 0); zero without.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"
#include "scene_attributes.glsl"
#include "gbuffer_water.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { WATER_PARAMS_PUSH } pc;

// caustics-reference's path length for rays that escape (paths.rs, `t_end`).
#define ESCAPE_LENGTH 1e4

vec3 facing_normal(WaterParams p, GpuHit hit, vec3 dir) {
    vec3 n = scene_shading_normal(p.attributes, p.instance_count, hit.instance, hit.primitive,
                                  hit.barycentrics);
    return dot(n, dir) > 0.0 ? -n : n;
}

vec3 colour_of(WaterParams p, uint instance) {
    return instance < p.colour_count ? p.colours.v[instance].rgb : vec3(0.0);
}

void main() {
    WaterParams p = pc.params;
    uint i = workload_index();
    if (i >= p.count) {
        return;
    }
    uint n = p.count;
    GpuRay ray = p.rays.rays[i];
    GpuHit hit = p.hits.hits[i];
    GpuRay second = p.secondary_rays.rays[i];
    bool crossed = second.pad0 == WATER_CROSSED;
    vec3 beta = vec3(1.0);
    bool in_water = p.camera.w > 0.5;
    if (crossed) {
        ray = second;
        hit = p.secondary_hits.hits[i];
        beta = p.branch.v[i].rgb;
        in_water = second.pad1 != 0u;
    }
    bool missed = hit.instance == TRACE_MISS;
    if (in_water) {
        beta *= water_transmittance(p, ray.origin, ray.direction, missed ? ESCAPE_LENGTH : hit.t);
    }
    vec3 environment = vec3(0.0);
    if (missed) {
        environment += beta * water_sky(p, ray.direction);
        p.position_depth.v[i] = vec4(0.0, 0.0, 0.0, uintBitsToFloat(0x7F800000u));
        p.normal.v[i] = vec4(0.0);
        p.albedo.v[i] = vec4(0.0);
        p.ids.u[2u * i] = NO_HIT;
        p.ids.u[2u * i + 1u] = NO_HIT;
        p.shade_points.v[i] = vec4(0.0);
    } else {
        vec3 hp = ray.origin + ray.direction * hit.t;
        float depth = crossed ? dot(hp - p.camera.xyz, p.forward.xyz)
                              : hit.t * dot(ray.direction, p.forward.xyz);
        p.position_depth.v[i] = vec4(hp, depth);
        p.normal.v[i] = vec4(facing_normal(p, hit, ray.direction), 0.0);
        p.albedo.v[i] = vec4(colour_of(p, hit.instance), 0.0);
        p.ids.u[2u * i] = hit.instance;
        p.ids.u[2u * i + 1u] = hit.primitive;
        p.shade_points.v[i] = vec4(hp, 1.0);
    }
    p.transmittance.v[i] = vec4(beta, 0.0);

    // The mirror branch, where the refracted one is the main branch.
    GpuRay mirror = p.secondary_rays.rays[n + i];
    vec4 reflection_normal = vec4(0.0);
    vec4 reflection_weight = vec4(0.0);
    vec4 reflection_point = vec4(0.0);
    if (mirror.pad0 == WATER_CROSSED) {
        GpuHit mh = p.secondary_hits.hits[n + i];
        vec3 mbeta = p.branch.v[n + i].rgb;
        bool mmissed = mh.instance == TRACE_MISS;
        if (mirror.pad1 != 0u) {
            mbeta *= water_transmittance(p, mirror.origin, mirror.direction,
                                         mmissed ? ESCAPE_LENGTH : mh.t);
        }
        if (mmissed) {
            environment += mbeta * water_sky(p, mirror.direction);
        } else {
            reflection_point = vec4(mirror.origin + mirror.direction * mh.t, 1.0);
            reflection_normal = vec4(facing_normal(p, mh, mirror.direction), 0.0);
            reflection_weight = vec4(mbeta * colour_of(p, mh.instance), 0.0);
        }
    }
    p.shade_points.v[n + i] = reflection_point;
    p.reflection.v[i] = reflection_normal;
    p.reflection.v[n + i] = reflection_weight;
    p.environment.v[i] = vec4(environment, 0.0);
}
