// Records of the compute-bvh trace backend, reached through buffer device addresses. Keep in
// step with crates/caustics-trace/src/compute_bvh/layout.rs (GpuNode, GpuInstance); the ray
// and hit records come from trace_records.glsl.
//
// Nodes: the BVH is stored as *pairs* of sibling children, 64 bytes per pair (4 vec4):
//   v[4p + 0] = (child 0 min.xyz, child 0 meta)   v[4p + 1] = (child 0 max.xyz, child 0 count)
//   v[4p + 2] = (child 1 min.xyz, child 1 meta)   v[4p + 3] = (child 1 max.xyz, child 1 count)
// meta and count are uint bit patterns. count == 0: an inner child whose own children are
// pair `meta`. count > 0: a leaf; in a mesh BVH it holds triangles meta .. meta + count - 1,
// in the instance BVH it holds instance `meta` (count is always 1 there).
// Triangles: 3 vec4 each, the corners in object space; the first corner's w is the triangle's
// index in its mesh (uint bits).
// Instances: 4 vec4 each: the columns of the world-to-object linear map with the
// object-to-world translation in w, then (root pair of the mesh BVH, mask, 0, 0) as uints.
#ifndef CB_LAYOUT_GLSL
#define CB_LAYOUT_GLSL

#include "trace_records.glsl"
// CB_STACK_SIZE, the traversal stack's entries (compute_bvh::STACK_SIZE).
#include "generated/trace.glsl"

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer CbVec4s {
    vec4 v[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer CbRays {
    GpuRay r[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) writeonly buffer CbHits {
    GpuHit h[];
};

// Node and instance sentinel, equal to the miss marker of the hit records.
const uint CB_MISS = TRACE_MISS;
// A stack entry with this bit set is an instance to enter, not a node pair.
const uint CB_INSTANCE_TAG = 0x80000000u;

#endif
