// Visibility query, flags: visible[i] = 1 when nothing blocks point i (its any-hit ray
// missed, or its target was within two offsets), 0 when something does or the point is
// invalid. Inputs: the rays of rays.comp (pad0 = 0 traced, 1 visible untraced, 2 invalid)
// and the tracer's hits.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "generated/visibility.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { RESOLVE_PUSH } pc;

void main() {
    uint i = workload_index();
    if (i >= pc.count) {
        return;
    }
    uint state = pc.rays.rays[i].pad0;
    uint v = 0u;
    if (state == 0u) {
        v = pc.hits.hits[i].instance == TRACE_MISS ? 1u : 0u;
    } else if (state == 1u) {
        v = 1u;
    }
    pc.visible.u[i] = v;
}
