// Step 3, caustics-map traces, ray generation: one ray per caustics-map texel for one of the
// three maps (push constant `mode`).
//
// Inputs: the caustics map as positions[texel] (xyz world position, w = 1 valid / 0 invalid)
// and normals[texel] (xyz water normal, need not be unit), texel = x + width * y; the light;
// the channel's relative IOR n_water / n_air; the ray mask; with shadow culling (flags bit 0)
// the Visibility pass's flags toward the light, visible[texel] (1 lit, 0 shadowed).
// MODE_REFRACTED: from the water point along the refracted light direction.
// MODE_REFLECTED: from the water point along the light mirrored about the water normal.
// MODE_BOUNCE:    from this channel's refracted hit (parents[texel]) along the refracted
//                 direction (still in rays[texel] from MODE_REFRACTED) mirrored about the hit's
//                 shading normal, starting secondary_ray_offset away from the surface; the
//                 mask should include the water surface's bits (the host adds them). Where
//                 the interpolated normal sends that ray into the surface (past the hit
//                 triangle's plane, the scene attributes' geometric normal), a null ray
//                 with STATUS_NO_BOUNCE, as the reference drops such a bounce.
// MODE_BOUNCE_EXIT: for each one-bounce record (parents[texel]) that hit the water surface
//                 (instance water_instance) from below: the bounce direction (still in
//                 rays[texel]) refracted out of the water (ior inside, 1 outside) or, under
//                 total internal reflection, mirrored back in, about the record's normal,
//                 from the record's point; pad1 = the record's Fresnel factor times 1 - R
//                 (1 under total internal reflection). Other records get a null ray with
//                 pad0 = STATUS_NO_BOUNCE, which resolve.comp leaves as they are.
// Output: rays[texel]. Texels with nothing to trace get a null ray (no water, light from
// below, shadowed, total internal reflection, a bounce without a refracted hit). pad0 holds
// the record's status (STATUS_HIT means "traced"), pad1 the bits of cos(incidence) at the
// water (refracted, reflected) or of the parent's Fresnel factor (bounce), for resolve.comp.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"
#include "scene_attributes.glsl"
#include "generated/caustics_trace.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { RAYS_PUSH } pc;

#define INFINITY uintBitsToFloat(0x7F800000u)

void main() {
    uint i = workload_index();
    if (i >= pc.count) {
        return;
    }
    if (pc.mode == MODE_BOUNCE) {
        CausticsMapHit parent = pc.parents.h[i];
        vec3 incoming = pc.rays.rays[i].direction;
        GpuRay ray = null_ray(parent.position, pc.mask);
        if (parent.status == STATUS_HIT) {
            vec3 r = optics_reflect(incoming, parent.normal);
            vec3 geometric = scene_geometric_normal(pc.attributes, pc.instance_count,
                                                    parent.instance, parent.primitive);
            if (leaves_surface(incoming, r, geometric)) {
                ray.direction = r;
                ray.t_min = secondary_ray_offset(parent.position);
                ray.t_max = INFINITY;
                ray.pad0 = STATUS_HIT;
            } else {
                // The interpolated normal sends the mirror ray into the surface: no bounce.
                ray.pad0 = STATUS_NO_BOUNCE;
            }
        } else {
            ray.pad0 = parent.status == STATUS_MISS ? STATUS_NO_BOUNCE : parent.status;
        }
        ray.pad1 = floatBitsToUint(parent.fresnel);
        pc.rays.rays[i] = ray;
        return;
    }
    if (pc.mode == MODE_BOUNCE_EXIT) {
        CausticsMapHit first = pc.parents.h[i];
        GpuRay ray = null_ray(first.position, pc.mask);
        ray.pad0 = STATUS_NO_BOUNCE;
        if (first.status == STATUS_HIT && first.instance == pc.water_instance) {
            vec3 d = pc.rays.rays[i].direction;
            vec3 n = first.normal;
            vec3 out_dir;
            float factor = 1.0;
            if (optics_refract(d, n, pc.ior, 1.0, out_dir)) {
                factor = 1.0 - fresnel_dielectric(dot(d, n), pc.ior, 1.0);
            } else {
                out_dir = optics_reflect(d, n);
            }
            ray.direction = out_dir;
            ray.t_min = secondary_ray_offset(first.position);
            ray.t_max = INFINITY;
            ray.pad0 = STATUS_HIT;
            ray.pad1 = floatBitsToUint(first.fresnel * factor);
        }
        pc.rays.rays[i] = ray;
        return;
    }
    vec4 pv = pc.positions.v[i];
    vec3 p = pv.xyz;
    vec3 raw_normal = pc.normals.v[i].xyz;
    vec3 n = normalize_or_zero(raw_normal);
    GpuRay ray = null_ray(p, pc.mask);
    uint status = STATUS_HIT;
    float cos_i = 0.0;
    if (!(pv.w > 0.5) || !all_finite(p) || !all_finite(raw_normal) || n == vec3(0.0)) {
        status = STATUS_NO_WATER;
        ray.origin = vec3(0.0);
    } else {
        vec3 d = light_incident(pc.light, p);
        float c = dot(d, n);
        if (!(c < 0.0)) {
            status = STATUS_FROM_BELOW;
        } else if ((pc.flags & FLAG_SHADOW_CULLING) != 0u && pc.visible.u[i] == 0u) {
            status = STATUS_SHADOWED;
        } else {
            cos_i = -c;
            if (pc.mode == MODE_REFLECTED) {
                ray.direction = optics_reflect(d, n);
                ray.t_max = INFINITY;
            } else {
                vec3 refracted;
                if (optics_refract(d, n, 1.0, pc.ior, refracted)) {
                    ray.direction = refracted;
                    ray.t_max = INFINITY;
                } else {
                    status = STATUS_TIR;
                }
            }
        }
    }
    ray.pad0 = status;
    ray.pad1 = floatBitsToUint(cos_i);
    pc.rays.rays[i] = ray;
}
