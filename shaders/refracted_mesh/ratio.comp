// Step 1, refracted water mesh, per-triangle compression ratio r = a_perp(Tw) / a(Tr)
// (caustics-core beam::compression_ratio_of_rays, light-perpendicular area of the water
// triangle over the area of the refracted one).
//
// Inputs: the water index buffer (u32 triangles), the rays of rays.comp (origin = water
// vertex, unit refracted direction, pad0 = status) and the tracer's hits, `channels` sets of
// vertex_count (channel c of vertex v at v + c * vertex_count), the light. Output:
// ratios[t + c * triangle_count] for every triangle t < triangle_count and channel c, from
// that channel's rays; 0 when a corner index is out of range or a corner's ray did not hit.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"
#include "generated/refracted_mesh.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { RATIO_PUSH } pc;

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
        vec3 w[3];
        vec3 d[3];
        float dist[3];
        bool valid = indexed;
        for (uint k = 0u; valid && k < 3u; ++k) {
            uint v = corners[k] + c * pc.vertex_count;
            GpuRay ray = pc.rays.rays[v];
            GpuHit hit = pc.hits.hits[v];
            if (ray.pad0 != STATUS_HIT || hit.instance == TRACE_MISS) {
                valid = false;
                break;
            }
            w[k] = ray.origin;
            d[k] = ray.direction;
            dist[k] = hit.t;
        }
        float ratio = 0.0;
        if (valid) {
            vec3 l = light_area_direction(pc.light, w[0], w[1], w[2]);
            ratio = compression_ratio_of_rays(w[0], w[1], w[2], d[0], d[1], d[2],
                                              dist[0], dist[1], dist[2], l);
        }
        pc.ratios.f[t + c * pc.triangle_count] = ratio;
    }
}
