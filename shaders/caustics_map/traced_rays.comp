// Caustics map by tracing (step 2 without the rasteriser): the centre ray of every texel of
// one chunk of the map, as `LightView::texel_to_ray` makes it (crates/caustics-raster/src/
// light_view.rs): for the sun from the near plane of the light's box along its direction, for
// a spot from its position toward the texel's point on the far plane. A spot's texel outside
// the cone's disk gets an empty ray (mask 0, t_max 0), which hits nothing.
//
// Inputs (push constants, TracedRaysPush of crates/caustics-raster/src/caustics_map.rs): the
// light view's clip-to-world matrix, the spot's position (w 1) or w 0 for the sun, the sun's
// direction, the chunk (texels first .. first +
// count of the map, texel x + size * y) and the ray mask. Output: rays[i] for texel first + i.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "generated/caustics_map.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { TRACED_RAYS_PUSH } pc;

// glam's Mat4::project_point3: the homogeneous product divided by w.
vec3 project(vec3 p) {
    vec4 h = pc.inv_view_proj * vec4(p, 1.0);
    return h.xyz / h.w;
}

void main() {
    uint i = workload_index();
    if (i >= pc.count) {
        return;
    }
    uint texel = pc.first + i;
    uint x = texel % pc.map_size;
    uint y = texel / pc.map_size;
    vec2 ndc = (vec2(float(x), float(y)) + 0.5) * (2.0 / float(pc.map_size)) - 1.0;
    GpuRay ray;
    ray.t_min = 0.0;
    ray.t_max = uintBitsToFloat(0x7F800000u);
    ray.mask = pc.mask;
    if (pc.spot.w > 0.5) {
        vec3 far_point = project(vec3(ndc, 1.0));
        ray.origin = pc.spot.xyz;
        ray.direction = normalize(far_point - pc.spot.xyz);
        // The rasteriser's test (caustics_map.frag): the spot's frustum has the cone's
        // half-angle, so the cone is the disk inscribed in the map.
        if (dot(ndc, ndc) > 1.0) {
            ray.mask = 0u;
            ray.t_max = 0.0;
        }
    } else {
        ray.origin = project(vec3(ndc, 0.0));
        ray.direction = pc.direction.xyz;
    }
    ray.flags = 0u;
    ray.pad0 = 0u;
    ray.pad1 = 0u;
    pc.rays.rays[i] = ray;
}
