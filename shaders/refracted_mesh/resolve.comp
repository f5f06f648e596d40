// Step 1, refracted water mesh, per-vertex results: the refracted mesh's positions and the
// refracted-vertex records.
//
// Inputs: the rays of rays.comp (origin = water vertex, pad0 = status, pad1 = transmittance)
// and the tracer's hits, `channels` sets of `count` (channel c of vertex i at i + c * count).
// Outputs in the same layout, for every vertex i < count and channel c: positions[j] = (hit
// point, 1) for a hit, (water vertex, 0) otherwise; vertices[j] = RefractedVertex (direction,
// distance, ids, final status: a traced ray that hit nothing becomes STATUS_MISS,
// transmittance), j = i + c * count.
// With shadow culling (flags bit 0), a hit whose water vertex the light does not see
// (visible[i] == 0, the visibility query from rays.comp's points, one per vertex for every
// channel) becomes STATUS_SHADOWED
// with transmittance 0: its position stays valid (w = 1), so the compression ratios and
// the beams' geometry are kept, and the beams interpolate no light from it.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"
#include "generated/refracted_mesh.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { RESOLVE_PUSH } pc;

void main() {
    uint i = workload_index();
    if (i >= pc.count) {
        return;
    }
    uint channels = min(pc.channels, 3u);
    for (uint c = 0u; c < channels; ++c) {
        uint j = i + c * pc.count;
        GpuRay ray = pc.rays.rays[j];
        GpuHit hit = pc.hits.hits[j];
        RefractedVertex out_v = RefractedVertex(ray.direction, 0.0, NO_HIT, NO_HIT, ray.pad0,
                                                uintBitsToFloat(ray.pad1));
        vec4 position = vec4(ray.origin, 0.0);
        if (ray.pad0 == STATUS_HIT) {
            if (hit.instance == TRACE_MISS) {
                out_v.status = STATUS_MISS;
            } else {
                out_v.distance = hit.t;
                out_v.instance = hit.instance;
                out_v.primitive = hit.primitive;
                position = vec4(ray.origin + hit.t * ray.direction, 1.0);
                if ((pc.flags & FLAG_SHADOW_CULLING) != 0u && pc.visible.u[i] == 0u) {
                    out_v.status = STATUS_SHADOWED;
                    out_v.transmittance = 0.0;
                }
            }
        }
        pc.positions.v[j] = position;
        pc.vertices.v[j] = out_v;
    }
}
