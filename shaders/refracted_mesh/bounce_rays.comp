// Step 1, refracted water mesh, one-bounce rays: from each refracted hit along the refracted
// direction mirrored about the hit's shading normal, as step 3's one-bounce caustics map
// (shaders/caustics_trace/rays.comp MODE_BOUNCE) does it.
//
// Inputs: the rays of rays.comp (origin = water vertex, unit refracted direction, pad0 =
// status, pad1 = Fresnel transmittance) and the tracer's hits of them, `channels` sets of
// `count` (channel c of vertex i at i + c * count); the scene's shading attributes
// (SceneAttributes) for the hits' shading normals; with shadow culling (flags bit 0) the
// visibility flags toward the light, visible[i] (one per vertex for every channel); the
// bounce rays' mask. Output: bounce[j], j = i + c * count: origin = the refracted hit
// (ray.origin + t * ray.direction, as resolve.comp places it), direction = the refracted
// direction mirrored about the shading normal (the normal's sign does not matter for a
// mirror), t in (secondary_ray_offset(origin), inf). A refracted ray without a hit gives a
// null ray from its origin (the water vertex) with pad0 = STATUS_NO_BOUNCE; one whose mirror
// direction the interpolated normal sends into the hit's surface (leaves_surface) a null ray
// from the hit with pad0 = STATUS_NO_BOUNCE, as the reference drops such a bounce. pad0 of a traced
// bounce is STATUS_HIT, or STATUS_SHADOWED where the shadow culling marked the refracted
// hit (its bounce is traced all the same, so the beams keep their shape); pad1 holds the
// bits of the refracted vertex's transmittance (0 when shadowed or without a bounce).
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"
#include "scene_attributes.glsl"
#include "generated/refracted_mesh.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { BOUNCE_RAYS_PUSH } pc;

#define INFINITY uintBitsToFloat(0x7F800000u)

void main() {
    uint i = workload_index();
    if (i >= pc.count) {
        return;
    }
    bool shadowed = (pc.flags & FLAG_SHADOW_CULLING) != 0u && pc.visible.u[i] == 0u;
    uint channels = min(pc.channels, 3u);
    for (uint c = 0u; c < channels; ++c) {
        uint j = i + c * pc.count;
        GpuRay ray = pc.rays.rays[j];
        GpuHit hit = pc.hits.hits[j];
        GpuRay bounce;
        if (ray.pad0 == STATUS_HIT && hit.instance != TRACE_MISS) {
            vec3 origin = ray.origin + hit.t * ray.direction;
            vec3 n;
            vec3 geometric;
            scene_normals(pc.attributes, pc.instance_count, hit.instance, hit.primitive,
                          hit.barycentrics, n, geometric);
            vec3 r = optics_reflect(ray.direction, n);
            bounce = null_ray(origin, pc.mask);
            if (leaves_surface(ray.direction, r, geometric)) {
                bounce.direction = r;
                bounce.t_min = secondary_ray_offset(origin);
                bounce.t_max = INFINITY;
                bounce.pad0 = shadowed ? STATUS_SHADOWED : STATUS_HIT;
                bounce.pad1 = shadowed ? floatBitsToUint(0.0) : ray.pad1;
            } else {
                // The interpolated normal sends the mirror ray into the surface: no bounce.
                bounce.pad0 = STATUS_NO_BOUNCE;
                bounce.pad1 = floatBitsToUint(0.0);
            }
        } else {
            bounce = null_ray(ray.origin, pc.mask);
            bounce.pad0 = STATUS_NO_BOUNCE;
            bounce.pad1 = floatBitsToUint(0.0);
        }
        pc.bounce.rays[j] = bounce;
    }
}
