// Caustics map by tracing (step 2 without the rasteriser): the closest water hit of each ray
// of traced_rays.comp into the map's two buffers, as the rasteriser's fragment shader writes
// its targets: position_valid = (position, 1) and normal = (unit normal, triangle index),
// both interpolated from the triangle's vertices at the hit's barycentrics; (0, 0, 0, 0) in
// both where the ray hit nothing.
//
// Inputs (push constants, TracedResolvePush of crates/caustics-raster/src/caustics_map.rs):
// the chunk's hits, the water's triangle-list indices and WaterVertex records (world space),
// the chunk (texels first .. first + count) and the triangle count. Outputs: positions[texel],
// normals[texel].
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "generated/caustics_map.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { TRACED_RESOLVE_PUSH } pc;

void main() {
    uint i = workload_index();
    if (i >= pc.count) {
        return;
    }
    uint texel = pc.first + i;
    GpuHit hit = pc.hits.hits[i];
    if (hit.instance == TRACE_MISS || hit.primitive >= pc.triangle_count) {
        pc.positions.v[texel] = vec4(0.0);
        pc.normals.v[texel] = vec4(0.0);
        return;
    }
    uint t = hit.primitive;
    WaterVertex a = pc.vertices.v[pc.indices.u[3u * t]];
    WaterVertex b = pc.vertices.v[pc.indices.u[3u * t + 1u]];
    WaterVertex c = pc.vertices.v[pc.indices.u[3u * t + 2u]];
    float u = hit.barycentrics.x;
    float v = hit.barycentrics.y;
    float w = 1.0 - u - v;
    vec3 p = w * a.position.xyz + u * b.position.xyz + v * c.position.xyz;
    vec3 n = w * a.normal.xyz + u * b.normal.xyz + v * c.normal.xyz;
    float len = length(n);
    n = len > 0.0 ? n / len : vec3(0.0, 1.0, 0.0);
    pc.positions.v[texel] = vec4(p, 1.0);
    // Triangle indices stay exact in a float up to 2^24, which the pass checks.
    pc.normals.v[texel] = vec4(n, float(t));
}
