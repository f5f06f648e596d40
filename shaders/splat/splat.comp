// Step 3, surface caustics splat: every caustics-map hit record (refracted, one-bounce or
// reflected map) adds its flux to the screen pixel it projects into, if that pixel's
// G-buffer sees the same surface.
//
// Flux of a record: texel_flux (E * A_texel, RGB) * fresnel * exp(-sigma_t * distance),
// all of it to channel c = record / texels under dispersion (channels == 3), to every
// channel otherwise. Projection: the pinhole camera of the G-buffer (origin, unit right and
// up; forward = cross(up, right); tan of half the vertical field of view in origin.w, aspect
// in right.w), pixel (x, y) of a width x height image, row 0 at the top. Acceptance
// (MODE_IDS): the pixel's (instance, primitive) equal the record's; (MODE_DEPTH): the
// record's view depth within up.w * depth of the pixel's. Output: float atomic adds into
// flux[4p + k], k < 3 (vec4 per pixel, w untouched). Needs shaderBufferFloat32AtomicAdd.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_atomic_float : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "shader_types.glsl"
#include "workload_buffers.glsl"

#define MODE_IDS 0u
#define MODE_DEPTH 1u

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push {
    vec4 origin;
    vec4 right;
    vec4 up;
    vec4 texel_flux;
    vec4 sigma_t;
    CausticsMapHitArray records;
    Vec4Array position_depth;
    UintArray ids;
    FloatArray flux;
    uint width;
    uint height;
    uint texels;
    uint channels_mode;
} pc;

void main() {
    uint i = workload_index();
    uint channels = pc.channels_mode & 0xFFFFu;
    uint mode = pc.channels_mode >> 16;
    if (i >= pc.texels * channels) {
        return;
    }
    CausticsMapHit h = pc.records.h[i];
    if (h.status != STATUS_HIT) {
        return;
    }
    vec3 forward = cross(pc.up.xyz, pc.right.xyz);
    vec3 v = h.position - pc.origin.xyz;
    float z = dot(v, forward);
    if (!(z > 0.0)) {
        return;
    }
    float tan_y = pc.origin.w;
    float tan_x = tan_y * pc.right.w;
    float sx = dot(v, pc.right.xyz) / (z * tan_x);
    float sy = dot(v, pc.up.xyz) / (z * tan_y);
    if (!(abs(sx) < 1.0 && abs(sy) < 1.0)) {
        return;
    }
    uint px = min(uint((sx + 1.0) * 0.5 * float(pc.width)), pc.width - 1u);
    uint py = min(uint((1.0 - sy) * 0.5 * float(pc.height)), pc.height - 1u);
    uint p = px + pc.width * py;
    bool accept;
    if (mode == MODE_IDS) {
        accept = pc.ids.u[2u * p] == h.instance && pc.ids.u[2u * p + 1u] == h.primitive;
    } else {
        float depth = pc.position_depth.v[p].w;
        accept = depth > 0.0 && !isinf(depth) && abs(z - depth) <= pc.up.w * depth;
    }
    if (!accept) {
        return;
    }
    vec3 flux = pc.texel_flux.rgb * h.fresnel * exp(-pc.sigma_t.rgb * h.distance);
    if (channels == 3u) {
        uint c = i / pc.texels;
        atomicAdd(pc.flux.f[4u * p + c], flux[c]);
    } else {
        atomicAdd(pc.flux.f[4u * p], flux.r);
        atomicAdd(pc.flux.f[4u * p + 1u], flux.g);
        atomicAdd(pc.flux.f[4u * p + 2u], flux.b);
    }
}
