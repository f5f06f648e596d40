// Step 1, refracted water mesh, per-triangle compression ratio of the one-bounce beams:
// compression_ratio_of_rays (optics.glsl, caustics-core beam::compression_ratio_of_rays)
// with the triangle of refracted hits as the top and the bounce rays as the rays, the top's
// area measured perpendicular to the mean refracted direction of its corners
// (normalize(d0 + d1 + d2)): the light-perpendicular area of the refracted beam where it
// arrives over the area of the triangle the bounce lands on.
//
// Inputs: the water index buffer, the refracted rays of rays.comp (their directions), the
// bounce rays of bounce_rays.comp (origin = refracted hit, direction, pad0 = status) and
// their hits, `channels` sets of vertex_count. Output: ratios[t + c * triangle_count]; 0 when
// a corner index is out of range or a corner has no refracted or no bounce hit (a shadowed
// corner counts: its geometry is kept).
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"
#include "generated/refracted_mesh.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { BOUNCE_RATIO_PUSH } pc;

void main() {
    uint t = workload_index();
    if (t >= pc.triangle_count) {
        return;
    }
    uint corners[3];
    bool indexed = true;
    for (uint k = 0u; k < 3u; ++k) {
        corners[k] = pc.indices.u[3u * t + k];
        indexed = indexed && corners[k] < pc.vertex_count;
    }
    uint channels = min(pc.channels, 3u);
    for (uint c = 0u; c < channels; ++c) {
        vec3 top[3];
        vec3 d[3];
        float dist[3];
        vec3 incoming = vec3(0.0);
        bool valid = indexed;
        for (uint k = 0u; valid && k < 3u; ++k) {
            uint v = corners[k] + c * pc.vertex_count;
            GpuRay ray = pc.rays.rays[v];
            GpuHit hit = pc.hits.hits[v];
            bool traced = ray.pad0 == STATUS_HIT || ray.pad0 == STATUS_SHADOWED;
            if (!traced || hit.instance == TRACE_MISS) {
                valid = false;
                break;
            }
            top[k] = ray.origin;
            d[k] = ray.direction;
            dist[k] = hit.t;
            incoming += pc.refracted.rays[v].direction;
        }
        float ratio = 0.0;
        if (valid) {
            ratio = compression_ratio_of_rays(top[0], top[1], top[2], d[0], d[1], d[2],
                                              dist[0], dist[1], dist[2],
                                              normalize_or_zero(incoming));
        }
        pc.ratios.f[t + c * pc.triangle_count] = ratio;
    }
}
