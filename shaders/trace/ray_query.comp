// The ray-query trace backend: one invocation per GpuRay record, closest hit (or any hit for
// RAY_FLAG_ANY_HIT rays) against the scene TLAS, one GpuHit record out.
//
// Inputs: set 0 binding B_TLAS, the scene TLAS (instanceCustomIndex = instance index, 8-bit
// masks, double-sided opaque triangles); push constants with the device addresses of the
// ray and hit arrays and the ray count. Output: hits[i] for every i < count.
//
// The oracle's exclusive interval becomes Vulkan's inclusive one, negative t_min and the
// scene origin handled, in trace_interval.glsl (shared with rt_pipeline.rgen).
#version 460
#extension GL_EXT_ray_query : require
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_interval.glsl"
#include "generated/trace.glsl"

layout(local_size_x = 64) in;

layout(set = 0, binding = B_TLAS) uniform accelerationStructureEXT scene_tlas;

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer Rays {
    GpuRay rays[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) writeonly buffer Hits {
    GpuHit hits[];
};

layout(push_constant) uniform Push { RAY_QUERY_PUSH } pc;

void main() {
    uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * pc.row;
    if (i >= pc.count) {
        return;
    }
    GpuRay r = pc.rays.rays[i];
    GpuHit hit = trace_miss();
    TraceInterval iv;
    if (trace_interval(r, pc.scene_origin, iv)) {
        uint flags = gl_RayFlagsOpaqueEXT;
        if ((r.flags & RAY_FLAG_ANY_HIT) != 0u) {
            flags |= gl_RayFlagsTerminateOnFirstHitEXT;
        }
        rayQueryEXT q;
        rayQueryInitializeEXT(q, scene_tlas, flags, r.mask & 0xFFu, iv.origin, iv.lo, r.direction, iv.hi);
        while (rayQueryProceedEXT(q)) {
            // Opaque triangles commit without stopping here; anything else (which this
            // scene never holds) is accepted as a hit.
            if (rayQueryGetIntersectionTypeEXT(q, false) == gl_RayQueryCandidateIntersectionTriangleEXT) {
                rayQueryConfirmIntersectionEXT(q);
            }
        }
        if (rayQueryGetIntersectionTypeEXT(q, true) == gl_RayQueryCommittedIntersectionTriangleEXT) {
            hit.t = rayQueryGetIntersectionTEXT(q, true) + iv.shift;
            hit.instance = uint(rayQueryGetIntersectionInstanceCustomIndexEXT(q, true));
            hit.primitive = uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, true));
            hit.barycentrics = rayQueryGetIntersectionBarycentricsEXT(q, true);
        }
    }
    pc.hits.hits[i] = hit;
}
