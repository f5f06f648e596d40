// The world-space caustics gather (caustics_gather.rs), the photon table's allocation: per
// bucket with photons (insert.comp's INSERT_COUNT pass counted them), its range of the
// photon array, taken from the running total counts[buckets]; ends[b] becomes the range's
// start, the cursor the INSERT_PLACE pass advances to one past its last photon. The ranges'
// order depends on the GPU's scheduling; each bucket's photons lie in a row.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "photons.glsl"
#include "generated/caustics_gather.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { ALLOCATE_PUSH } pc;

void main() {
    uint b = workload_index();
    if (b >= pc.buckets) {
        return;
    }
    uint n = pc.counts.u[b];
    pc.ends.u[b] = n > 0u ? atomicAdd(pc.counts.u[pc.buckets], n) : 0u;
}
