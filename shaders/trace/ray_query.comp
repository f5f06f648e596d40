// The ray-query trace backend: one invocation per GpuRay record, closest hit (or any hit for
// RAY_FLAG_ANY_HIT rays) against the scene TLAS, one GpuHit record out.
//
// Inputs: set 0 binding 0, the scene TLAS (instanceCustomIndex = instance index, 8-bit
// masks, double-sided opaque triangles); push constants with the device addresses of the
// ray and hit arrays and the ray count. Output: hits[i] for every i < count.
//
// The CPU oracle's interval is exclusive, t_min < t < t_max, while Vulkan's is inclusive,
// so the bounds move one float inward. Vulkan also needs t_min >= 0: a ray with a finite
// negative t_min starts at origin + t_min * direction with the interval shifted to begin at
// 0 (t is shifted back), and t_min = -inf behaves as t_min = 0. The TLAS is built relative
// to the scene origin in the push constants, which is subtracted from every ray origin.
#version 460
#extension GL_EXT_ray_query : require
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"

layout(local_size_x = 64) in;

layout(set = 0, binding = 0) uniform accelerationStructureEXT scene_tlas;

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer Rays {
    GpuRay rays[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) writeonly buffer Hits {
    GpuHit hits[];
};

layout(push_constant) uniform Push {
    Rays rays;
    Hits hits;
    // The world position of the TLAS's origin (GpuScene::origin): rays are traced from
    // origin - scene_origin, which keeps precision in scenes far from the world origin.
    vec3 scene_origin;
    uint count;
    // Invocations per row of the 2D dispatch (groups in x times 64), for counts above the
    // 65535-group limit of one dimension.
    uint row;
} pc;

// The smallest float above x (x >= 0 and finite). Zero maps to the smallest normal float,
// not a denormal, because shaders may flush denormals to zero.
float next_up(float x) {
    if (x == 0.0) {
        return uintBitsToFloat(0x00800000u);
    }
    return uintBitsToFloat(floatBitsToUint(x) + 1u);
}

// The largest float below x (x > 0; +inf stays +inf, as an unbounded ray).
float next_down(float x) {
    if (isinf(x)) {
        return x;
    }
    return uintBitsToFloat(floatBitsToUint(x) - 1u);
}

void main() {
    uint i = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * pc.row;
    if (i >= pc.count) {
        return;
    }
    GpuRay r = pc.rays.rays[i];
    GpuHit hit = trace_miss();
    if (trace_ray_is_valid(r)) {
        vec3 origin = r.origin - pc.scene_origin;
        float t_min = r.t_min;
        float t_max = r.t_max;
        float shift = 0.0;
        if (t_min < 0.0) {
            if (isinf(t_min)) {
                t_min = 0.0;
            } else {
                shift = t_min;
                origin += t_min * r.direction;
                t_max -= t_min;
                t_min = 0.0;
            }
        }
        float lo = next_up(t_min);
        float hi = next_down(t_max);
        if (lo <= hi) {
            uint flags = gl_RayFlagsOpaqueEXT;
            if ((r.flags & RAY_FLAG_ANY_HIT) != 0u) {
                flags |= gl_RayFlagsTerminateOnFirstHitEXT;
            }
            rayQueryEXT q;
            rayQueryInitializeEXT(q, scene_tlas, flags, r.mask & 0xFFu, origin, lo, r.direction, hi);
            while (rayQueryProceedEXT(q)) {
                // Opaque triangles commit without stopping here; anything else (which this
                // scene never holds) is accepted as a hit.
                if (rayQueryGetIntersectionTypeEXT(q, false) == gl_RayQueryCandidateIntersectionTriangleEXT) {
                    rayQueryConfirmIntersectionEXT(q);
                }
            }
            if (rayQueryGetIntersectionTypeEXT(q, true) == gl_RayQueryCommittedIntersectionTriangleEXT) {
                hit.t = rayQueryGetIntersectionTEXT(q, true) + shift;
                hit.instance = uint(rayQueryGetIntersectionInstanceCustomIndexEXT(q, true));
                hit.primitive = uint(rayQueryGetIntersectionPrimitiveIndexEXT(q, true));
                hit.barycentrics = rayQueryGetIntersectionBarycentricsEXT(q, true);
            }
        }
    }
    pc.hits.hits[i] = hit;
}
