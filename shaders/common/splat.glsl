// Step 3, surface caustics splat (crates/caustics-raster/src/splat.rs): the body shared by
// splat.comp (float atomics) and splat_fixed.comp (64-bit fixed point in pairs of u32 words
// with integer atomics). The including shader defines SPLAT_FIXED or not before including
// this file. Needs GL_EXT_buffer_reference, trace_records.glsl, generated/shader_types.glsl and
// workload_buffers.glsl.
//
// Every caustics-map hit record of one map adds its flux to the screen pixel it projects into,
// if that pixel's G-buffer sees the same surface.
//
// Flux of a record: record_flux of caustics_flux.glsl, all of it to channel c = record /
// texels under dispersion (channels == 3), to every channel otherwise.
//
// Projection: the pinhole camera of the G-buffer (origin, unit right and up; forward =
// cross(up, right); tan of half the vertical field of view in origin.w, aspect in right.w),
// pixel (x, y) of a width x height image, row 0 at the top. Acceptance (MODE_IDS): the
// pixel's (instance, primitive) equal the record's; (MODE_DEPTH): the record's view depth
// within up.w * depth of the pixel's.
#ifndef SPLAT_GLSL
#define SPLAT_GLSL

// The flux buffer's type: words of the fixed-point sums, or floats.
#ifdef SPLAT_FIXED
#define SplatFlux UintArray
#else
#define SplatFlux FloatArray
#endif

#include "caustics_flux.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { SPLAT_PUSH } pc;

#ifdef SPLAT_FIXED
// Adds `watts` (>= 0) to the 64-bit word pair at `base`, saturating the record at
// fixed_cap; the host's choice of scale and cap keeps the sum of every record below 2^62,
// so the high word never wraps (splat.rs, "Fixed point").
void splat_add(SplatMapParams m, uint base, float watts) {
    float x = min(max(watts * m.fixed_scale, 0.0), m.fixed_cap);
    float hi_f = floor(x * (1.0 / 4294967296.0));
    uint hi = uint(hi_f);
    // Exact: x and hi_f * 2^32 are multiples of x's ulp, and their difference is below 2^32.
    uint lo = uint(x - hi_f * 4294967296.0);
    uint old = atomicAdd(pc.flux.u[base], lo);
    uint carry = old + lo < old ? 1u : 0u;
    if (hi + carry != 0u) {
        atomicAdd(pc.flux.u[base + 1u], hi + carry);
    }
}
#endif

void main() {
    uint i = workload_index();
    SplatMapParams m = pc.params.m[pc.map];
    uint channels = m.channels;
    if (i >= m.texels * channels) {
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
    if (pc.mode == MODE_IDS) {
        accept = pc.ids.u[2u * p] == h.instance && pc.ids.u[2u * p + 1u] == h.primitive;
    } else {
        float depth = pc.position_depth.v[p].w;
        accept = depth > 0.0 && !isinf(depth) && abs(z - depth) <= pc.up.w * depth;
    }
    if (!accept) {
        return;
    }
    vec3 flux = record_flux(m, i, h);
    uint first = 0u;
    uint last = 3u;
    if (channels == 3u) {
        first = i / m.texels;
        last = first + 1u;
    }
    for (uint c = first; c < last; ++c) {
        if (!(flux[c] > 0.0)) {
            continue;
        }
#ifdef SPLAT_FIXED
        splat_add(m, 8u * p + 2u * c, flux[c]);
#else
        atomicAdd(pc.flux.f[4u * p + c], flux[c]);
#endif
    }
}

#endif
