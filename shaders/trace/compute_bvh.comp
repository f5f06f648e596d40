// The compute-bvh trace backend: one invocation per ray, closest hit or any hit, through a
// two-level BVH (an instance BVH over mesh BVHs) in storage buffers.
//
// Inputs (push constants, buffer device addresses): node pairs, triangles, instances (see
// cb_layout.glsl), the rays (GpuRay) and their count, and the root pair of the instance BVH
// (CB_MISS for an empty scene). Output: one GpuHit per ray.
//
// Traversal follows the CPU oracle (cpu/bvh.rs): the two children of a pair are tested
// together and visited nearest first; a mesh leaf is tested at once, an inner child is
// descended into or pushed. One stack of pair indices serves both levels: entering an
// instance remembers the stack height, and popping back to it returns the ray to world
// space. Instances are stack entries tagged CB_INSTANCE_TAG, so leaving one instance
// continues with the next-nearest node of the instance BVH. Pushed entries carry no
// distance: a popped pair's children are tested against the current t_max anyway.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "cb_layout.glsl"
#include "cb_watertight.glsl"
#include "generated/trace.glsl"

layout(local_size_x = 64) in;

layout(push_constant) uniform Push { COMPUTE_BVH_PUSH } pc;

void main() {
    // A 2D grid of workgroups lifts the 65535-group limit of one dimension.
    uint index = (gl_WorkGroupID.y * gl_NumWorkGroups.x + gl_WorkGroupID.x) * gl_WorkGroupSize.x
        + gl_LocalInvocationID.x;
    if (index >= pc.ray_count) {
        return;
    }
    GpuRay ray = pc.rays.r[index];
    GpuHit hit;
    hit.t = CB_INF;
    hit.instance = CB_MISS;
    hit.primitive = CB_MISS;
    hit.pad = 0u;
    hit.barycentrics = vec2(0.0);
    hit.pad2 = vec2(0.0);

    if (pc.tlas_root != CB_MISS && trace_ray_is_valid(ray)) {
        bool any_hit = (ray.flags & RAY_FLAG_ANY_HIT) != 0u;
        CbRaySpace rs = cb_ray_space(ray.origin, ray.direction, ray.t_min);
        float t_max = ray.t_max;
        uint stack[CB_STACK_SIZE];
        uint sp = 0u;
        // Stack height when the current instance was entered.
        uint base = 0u;
        bool in_blas = false;
        uint instance = 0u;
        uint best_instance = CB_MISS;
        uint best_tri = 0u;
        vec2 best_uv = vec2(0.0);
        uint cur = pc.tlas_root;
        bool found = false;

        while (!found) {
            if (cur == CB_MISS) {
                if (in_blas && sp == base) {
                    in_blas = false;
                    rs = cb_ray_space(ray.origin, ray.direction, ray.t_min);
                }
                if (sp == 0u) {
                    break;
                }
                sp -= 1u;
                cur = stack[sp];
                continue;
            }
            if ((cur & CB_INSTANCE_TAG) != 0u) {
                uint inst = cur & ~CB_INSTANCE_TAG;
                cur = CB_MISS;
                vec4 c0 = pc.instances.v[4u * inst];
                vec4 c1 = pc.instances.v[4u * inst + 1u];
                vec4 c2 = pc.instances.v[4u * inst + 2u];
                uvec4 meta = floatBitsToUint(pc.instances.v[4u * inst + 3u]);
                if ((meta.y & ray.mask) != 0u) {
                    // Same operation order as the oracle: subtract the translation first
                    // (exact near the instance), then the column-wise linear map.
                    precise vec3 d = ray.origin - vec3(c0.w, c1.w, c2.w);
                    precise vec3 o = (c0.xyz * d.x + c1.xyz * d.y) + c2.xyz * d.z;
                    precise vec3 dir = (c0.xyz * ray.direction.x + c1.xyz * ray.direction.y)
                        + c2.xyz * ray.direction.z;
                    if (dir != vec3(0.0) && cb_finite(dir) && cb_finite(o)) {
                        rs = cb_ray_space(o, dir, ray.t_min);
                        in_blas = true;
                        base = sp;
                        instance = inst;
                        cur = meta.x;
                    }
                }
                continue;
            }

            vec4 n0 = pc.nodes.v[4u * cur];
            vec4 n1 = pc.nodes.v[4u * cur + 1u];
            vec4 n2 = pc.nodes.v[4u * cur + 2u];
            vec4 n3 = pc.nodes.v[4u * cur + 3u];
            float e_near;
            float e_far;
            bool h_near = cb_box(n0.xyz, n1.xyz, rs, t_max, e_near);
            bool h_far = cb_box(n2.xyz, n3.xyz, rs, t_max, e_far);
            uint m_near = floatBitsToUint(n0.w);
            uint k_near = floatBitsToUint(n1.w);
            uint m_far = floatBitsToUint(n2.w);
            uint k_far = floatBitsToUint(n3.w);
            // Nearest first; a missed child counts as infinitely far, ties keep child 0 first.
            if ((h_far ? e_far : CB_INF) < (h_near ? e_near : CB_INF)) {
                bool hb = h_near; h_near = h_far; h_far = hb;
                float eb = e_near; e_near = e_far; e_far = eb;
                uint mb = m_near; m_near = m_far; m_far = mb;
                uint kb = k_near; k_near = k_far; k_far = kb;
            }
            uint next = CB_MISS;
            if (in_blas) {
                for (int side = 0; side < 2 && !found; side++) {
                    bool h = side == 0 ? h_near : h_far;
                    uint m = side == 0 ? m_near : m_far;
                    uint k = side == 0 ? k_near : k_far;
                    if (!h) {
                        continue;
                    }
                    if (k == 0u) {
                        if (next == CB_MISS) {
                            next = m;
                        } else if (sp < CB_STACK_SIZE) {
                            stack[sp] = m;
                            sp += 1u;
                        }
                        continue;
                    }
                    // The near leaf may have moved t_max in front of the far box.
                    if (side == 1 && !(e_far <= t_max)) {
                        continue;
                    }
                    for (uint tri = m; tri < m + k; tri++) {
                        vec3 a = pc.tris.v[3u * tri].xyz;
                        vec3 b = pc.tris.v[3u * tri + 1u].xyz;
                        vec3 c = pc.tris.v[3u * tri + 2u].xyz;
                        float t;
                        float u;
                        float v;
                        if (cb_intersect(rs, a, b, c, t_max, t, u, v)) {
                            t_max = t;
                            best_instance = instance;
                            best_tri = tri;
                            best_uv = vec2(u, v);
                            if (any_hit) {
                                found = true;
                                break;
                            }
                        }
                    }
                }
            } else {
                // Instance leaves are entered like inner nodes, nearest first.
                uint c_near = k_near != 0u ? (m_near | CB_INSTANCE_TAG) : m_near;
                uint c_far = k_far != 0u ? (m_far | CB_INSTANCE_TAG) : m_far;
                if (h_near) {
                    next = c_near;
                }
                if (h_far) {
                    if (next == CB_MISS) {
                        next = c_far;
                    } else if (sp < CB_STACK_SIZE) {
                        stack[sp] = c_far;
                        sp += 1u;
                    }
                }
            }
            cur = next;
        }

        if (best_instance != CB_MISS) {
            hit.t = t_max;
            hit.instance = best_instance;
            hit.primitive = floatBitsToUint(pc.tris.v[3u * best_tri].w);
            hit.barycentrics = best_uv;
        }
    }
    pc.hits.h[index] = hit;
}
