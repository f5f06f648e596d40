// Camera G-buffer, resolve: the tracer's hits of rays.comp's camera rays into the denoise
// guide layout (caustics-denoise gpu/mod.rs) plus albedo and ids, one entry per pixel.
//
// Outputs: position_depth[p] (xyz world position, w linear view depth = t * dot(dir,
// forward); background xyz 0, w +inf), normal[p] (unit shading normal turned toward the
// camera, w 0; background 0), albedo[p] (rgb of the instance colour table, w 0; background
// 0; instances past the table's end get 0) and ids[2p], ids[2p + 1] (instance, primitive;
// NO_HIT for the background).
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"
#include "scene_attributes.glsl"
#include "generated/gbuffer.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { RESOLVE_PUSH } pc;

void main() {
    uint i = workload_index();
    if (i >= pc.count) {
        return;
    }
    GpuRay ray = pc.rays.rays[i];
    GpuHit hit = pc.hits.hits[i];
    if (hit.instance == TRACE_MISS) {
        pc.position_depth.v[i] = vec4(0.0, 0.0, 0.0, uintBitsToFloat(0x7F800000u));
        pc.normal.v[i] = vec4(0.0);
        pc.albedo.v[i] = vec4(0.0);
        pc.ids.u[2u * i] = NO_HIT;
        pc.ids.u[2u * i + 1u] = NO_HIT;
        return;
    }
    vec3 p = ray.origin + ray.direction * hit.t;
    float depth = hit.t * dot(ray.direction, pc.forward.xyz);
    vec3 n = scene_shading_normal(pc.attributes, pc.instance_count, hit.instance,
                                  hit.primitive, hit.barycentrics);
    // The guide's normal faces the camera, as the denoiser's normal weights and the splat's
    // footprint expect of a double-sided surface.
    if (dot(n, ray.direction) > 0.0) {
        n = -n;
    }
    vec3 colour = hit.instance < pc.colour_count ? pc.colours.v[hit.instance].rgb : vec3(0.0);
    pc.position_depth.v[i] = vec4(p, depth);
    pc.normal.v[i] = vec4(n, 0.0);
    pc.albedo.v[i] = vec4(colour, 0.0);
    pc.ids.u[2u * i] = hit.instance;
    pc.ids.u[2u * i + 1u] = hit.primitive;
}
