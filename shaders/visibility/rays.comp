// Visibility query, ray generation: one any-hit ray per point toward a direction, one
// target point, or a target per point (push constant `mode`).
//
// Inputs: points[i] (xyz world position, w = 1 valid / 0 skip), targets[i] (mode
// MODE_PER_POINT), `toward` (MODE_DIRECTION: the direction to look along; MODE_POINT: the
// target), `offset` (metres at both ends of the segment where hits do not count: the surface
// the point lies on and the target's own surface), the ray mask. Output: rays[i], any-hit,
// t in (offset, inf) along a direction or (offset, length - offset) toward a target. pad0:
// 0 traced, 1 visible without tracing (target within 2 offsets), 2 invalid point.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"
#include "generated/visibility.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { RAYS_PUSH } pc;

void main() {
    uint i = workload_index();
    if (i >= pc.count) {
        return;
    }
    vec4 pv = pc.points.v[i];
    vec3 p = pv.xyz;
    GpuRay ray = null_ray(p, pc.mask);
    ray.flags = RAY_FLAG_ANY_HIT;
    ray.pad0 = 0u;
    if (!(pv.w > 0.5) || !all_finite(p)) {
        ray.pad0 = 2u;
    } else if (pc.mode == MODE_DIRECTION) {
        ray.direction = normalize_or_zero(pc.toward);
        ray.t_min = pc.offset;
        ray.t_max = uintBitsToFloat(0x7F800000u);
    } else {
        vec3 target = pc.mode == MODE_POINT ? pc.toward : pc.targets.v[i].xyz;
        vec3 delta = target - p;
        float len = length(delta);
        if (!(len > 2.0 * pc.offset)) {
            ray.pad0 = 1u;
        } else {
            ray.direction = delta / len;
            ray.t_min = pc.offset;
            ray.t_max = len - pc.offset;
        }
    }
    pc.rays.rays[i] = ray;
}
