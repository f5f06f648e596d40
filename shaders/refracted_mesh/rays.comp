// Step 1, refracted water mesh, ray generation: one refracted ray per water vertex and
// channel.
//
// Inputs (push constants): the water vertices (WaterVertex, world space), the light, the
// relative IOR n_water / n_air of each of the `channels` channels (1, or 3 under dispersion:
// ior.xyz) and the ray mask. Output: rays[i + c * count] for every vertex i < count and
// channel c < channels: from the vertex along the light direction refracted with ior[c],
// t in (0, inf); a vertex the light meets from below, with total internal reflection or
// without finite data gets a null ray (which every tracer misses without tracing). pad0
// holds the vertex's status (STATUS_HIT means "traced"), pad1 the bits of the Fresnel
// transmittance, for resolve.comp and ratio.comp. The shadow rays' start points (shadow
// culling) are one per vertex: whether the light sees the water point does not depend on
// the channel.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"
#include "generated/refracted_mesh.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { RAYS_PUSH } pc;

void main() {
    uint i = workload_index();
    if (i >= pc.count) {
        return;
    }
    WaterVertex v = pc.vertices.v[i];
    vec3 p = v.position.xyz;
    vec3 n = normalize_or_zero(v.normal.xyz);
    bool water = all_finite(p) && all_finite(v.normal.xyz) && n != vec3(0.0);
    vec3 d = light_incident(pc.light, p);
    float cos_i = dot(d, n);
    uint channels = min(pc.channels, 3u);
    bool traced = false;
    for (uint c = 0u; c < channels; ++c) {
        GpuRay ray = null_ray(p, pc.mask);
        uint status = STATUS_HIT;
        float transmittance = 0.0;
        vec3 refracted;
        if (!water) {
            status = STATUS_NO_WATER;
        } else if (!(cos_i < 0.0)) {
            status = STATUS_FROM_BELOW;
        } else if (!optics_refract(d, n, 1.0, pc.ior[c], refracted)) {
            status = STATUS_TIR;
        } else {
            transmittance = 1.0 - fresnel_dielectric(-cos_i, 1.0, pc.ior[c]);
            ray.direction = refracted;
            ray.t_max = uintBitsToFloat(0x7F800000u);
        }
        ray.pad0 = status;
        ray.pad1 = floatBitsToUint(transmittance);
        pc.rays.rays[i + c * pc.count] = ray;
        traced = traced || status == STATUS_HIT;
    }
    if ((pc.flags & FLAG_SHADOW_CULLING) != 0u) {
        // One shadow ray for every channel that traces the vertex.
        pc.points.v[i] = vec4(p, traced ? 1.0 : 0.0);
    }
}
