// Camera G-buffer through the water, interface: where a camera ray's first hit is the water
// surface, split it as caustics-reference's camera paths do (paths.rs Paths::interface with
// frame.rs FrameScene::interface): Fresnel reflectance R at the smooth normal turned toward
// the ray (the geometric normal where interpolation tilts it past the ray), the refracted ray
// with throughput (1 - R) (n_i / n_t)^2 as the main branch and the mirror ray with R as the
// second; under total internal reflection the mirror ray is the main branch with throughput
// 1 and there is no second. A camera in the water loses exp(-sigma_t l) over its first
// stretch in the medium.
//
// Inputs: the parameter block of gbuffer_water.glsl (primary rays and hits, the water's
// vertices and indices, its instance index, the IOR followed, whether the camera is in the
// water; for sky probes, probe_mode, whether each ray comes from below). Outputs:
// secondary_rays[i] (main branch; pad0 = WATER_CROSSED, pad1 = 1 when it
// runs in the water; pixels whose ray did not meet the water first get a null ray with
// pad0 = 0) and secondary_rays[count + i] (the mirror branch, or a null ray), traced with
// `mask` (objects only: a second meeting with the water is not followed); branch[i] and
// branch[count + i] (rgb throughput of each, w 0); water_hit[i] (water point, w = R) and
// water_hit[count + i] (mirror direction, w 1 where the ray met the water, else all 0).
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

void main() {
    WaterParams p = pc.params;
    uint i = workload_index();
    if (i >= p.count) {
        return;
    }
    uint n = p.count;
    GpuRay ray = p.rays.rays[i];
    GpuHit hit = p.hits.hits[i];
    GpuRay main_ray = null_ray(ray.origin, p.mask);
    GpuRay mirror_ray = null_ray(ray.origin, p.mask);
    vec4 main_beta = vec4(0.0);
    vec4 mirror_beta = vec4(0.0);
    vec4 water_point = vec4(0.0);
    vec4 water_mirror = vec4(0.0);
    if (hit.instance == p.water_instance && hit.primitive < p.water_triangles) {
        vec3 d = ray.direction;
        vec3 hp = ray.origin + d * hit.t;
        uint i0 = p.water_indices.i[3u * hit.primitive];
        uint i1 = p.water_indices.i[3u * hit.primitive + 1u];
        uint i2 = p.water_indices.i[3u * hit.primitive + 2u];
        WaterVertex a = p.water_vertices.v[i0];
        WaterVertex b = p.water_vertices.v[i1];
        WaterVertex c = p.water_vertices.v[i2];
        vec3 geometric = normalize_or(cross(b.position.xyz - a.position.xyz,
                                            c.position.xyz - a.position.xyz), vec3(0.0, 1.0, 0.0));
        vec2 bary = hit.barycentrics;
        vec3 shading = a.normal.xyz * (1.0 - bary.x - bary.y) + b.normal.xyz * bary.x
            + c.normal.xyz * bary.y;
        vec3 nrm = normalize_or(shading, geometric);
        if (dot(nrm, d) > 0.0) {
            nrm = -nrm;
        }
        if (dot(nrm, d) > -1e-4) {
            nrm = geometric * -sign(dot(geometric, d));
        }
        // The grid's geometric normals face up: a ray meeting it along them comes from below.
        bool in_water = p.probe_mode != 0u ? dot(geometric, d) > 0.0 : p.camera.w > 0.5;
        vec3 beta = vec3(1.0);
        if (in_water) {
            beta *= water_transmittance(p, ray.origin, d, hit.t);
        }
        float ior = p.forward.w;
        float n_i = in_water ? ior : 1.0;
        float n_t = in_water ? 1.0 : ior;
        float cos_i = clamp(-dot(d, nrm), 0.0, 1.0);
        vec3 refracted;
        bool passes = optics_refract(d, nrm, n_i, n_t, refracted);
        float reflectance = passes ? fresnel_dielectric(cos_i, n_i, n_t) : 1.0;
        vec3 mirror = optics_reflect(d, nrm);
        float eta = n_i / n_t;
        float off = secondary_ray_offset(hp);
        if (passes) {
            main_ray = GpuRay(hp + refracted * off, off, refracted, uintBitsToFloat(0x7F800000u),
                              p.mask, 0u, WATER_CROSSED, in_water ? 0u : 1u);
            main_beta = vec4(beta * (1.0 - reflectance) * eta * eta, 0.0);
            mirror_ray = GpuRay(hp + mirror * off, off, mirror, uintBitsToFloat(0x7F800000u),
                                p.mask, 0u, WATER_CROSSED, in_water ? 1u : 0u);
            mirror_beta = vec4(beta * reflectance, 0.0);
        } else {
            main_ray = GpuRay(hp + mirror * off, off, mirror, uintBitsToFloat(0x7F800000u),
                              p.mask, 0u, WATER_CROSSED, in_water ? 1u : 0u);
            main_beta = vec4(beta, 0.0);
        }
        water_point = vec4(hp, reflectance);
        water_mirror = vec4(mirror, 1.0);
    }
    p.secondary_rays.rays[i] = main_ray;
    p.secondary_rays.rays[n + i] = mirror_ray;
    p.branch.v[i] = main_beta;
    p.branch.v[n + i] = mirror_beta;
    p.water_hit.v[i] = water_point;
    p.water_hit.v[n + i] = water_mirror;
}
