// Step 1, refracted water mesh, per-triangle compression ratio r = a_perp(Tw) / a(Tr)
// (caustics-core beam::compression_ratio_of_rays, light-perpendicular area of the water
// triangle over the area of the refracted one).
//
// Inputs: the water index buffer (u32 triangles), the rays of rays.comp (origin = water
// vertex, unit refracted direction, pad0 = status) and the tracer's hits, the light.
// Output: ratios[t] for every triangle t < triangle_count; 0 when a corner index is out of
// range or a corner's ray did not hit.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push {
    UintArray indices;
    RayArray rays;
    HitArray hits;
    FloatArray ratios;
    LightDesc light;
    uint triangle_count;
    uint vertex_count;
    uint pad0;
    uint pad1;
} pc;

void main() {
    uint t = workload_index();
    if (t >= pc.triangle_count) {
        return;
    }
    vec3 w[3];
    vec3 d[3];
    float dist[3];
    bool valid = true;
    for (uint k = 0u; k < 3u; ++k) {
        uint v = pc.indices.u[3u * t + k];
        if (v >= pc.vertex_count) {
            valid = false;
            break;
        }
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
    pc.ratios.f[t] = ratio;
}
