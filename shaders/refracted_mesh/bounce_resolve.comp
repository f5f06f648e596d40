// Step 1, refracted water mesh, one-bounce results: the one-bounce mesh's positions and
// records from the rays of bounce_rays.comp and the tracer's hits of them.
//
// Inputs: bounce rays (origin = refracted hit or water vertex, pad0 = STATUS_HIT,
// STATUS_SHADOWED (traced) or STATUS_NO_BOUNCE, pad1 = transmittance bits) and their hits,
// `count` records (every channel's, channel c of vertex i at i + c * vertex_count). Outputs
// in the same layout: positions[j] = (bounce hit, 1) for a hit, (ray origin, 0) otherwise;
// vertices[j] = RefractedVertex (bounce direction, zero without a bounce; distance; ids;
// status: a traced ray that hit nothing becomes STATUS_MISS, a shadowed one that hit stays
// STATUS_SHADOWED; transmittance).
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"
#include "generated/refracted_mesh.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { BOUNCE_RESOLVE_PUSH } pc;

void main() {
    uint j = workload_index();
    if (j >= pc.count) {
        return;
    }
    GpuRay ray = pc.rays.rays[j];
    GpuHit hit = pc.hits.hits[j];
    RefractedVertex out_v = RefractedVertex(ray.direction, 0.0, NO_HIT, NO_HIT, ray.pad0,
                                            uintBitsToFloat(ray.pad1));
    vec4 position = vec4(ray.origin, 0.0);
    if (ray.pad0 == STATUS_HIT || ray.pad0 == STATUS_SHADOWED) {
        if (hit.instance == TRACE_MISS) {
            out_v.status = STATUS_MISS;
        } else {
            out_v.distance = hit.t;
            out_v.instance = hit.instance;
            out_v.primitive = hit.primitive;
            position = vec4(ray.origin + hit.t * ray.direction, 1.0);
        }
    }
    pc.positions.v[j] = position;
    pc.vertices.v[j] = out_v;
}
