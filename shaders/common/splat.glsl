// Step 3, surface caustics splat (crates/caustics-raster/src/splat.rs): the body shared by
// splat.comp (float atomics) and splat_fixed.comp (64-bit fixed point in pairs of u32 words
// with integer atomics). The including shader defines SPLAT_FIXED or not before including
// this file. Needs GL_EXT_buffer_reference, trace_records.glsl, shader_types.glsl and
// workload_buffers.glsl.
//
// Every caustics-map hit record of one map adds its flux to the screen pixel it projects into,
// if that pixel's G-buffer sees the same surface.
//
// Flux of a record: emission(texel) * fresnel * exp(-sigma_t * distance), all of it to
// channel c = record / texels under dispersion (channels == 3), to every channel otherwise.
// emission: a uniform texel flux (the sun's E * A_perp; params.emission.w == 0), or for a spot
// (params.emission.w = tan(half-angle) > 0) intensity * Omega(texel) inside the cone and 0
// outside it, Omega = A cos^3 (A = (2 tan / n)^2 the texel's area on the image plane at
// distance 1, cos the centre ray's angle to the axis), the cone test being the caustics-map
// pass's (the centre's NDC in the unit disk). sigma_t is the map's extinction (zero for the
// reflected map, whose rays run in air). With FLAG_BOUNCE the record is a one-bounce hit: it
// also carries its parent refracted record's extinction exp(-sigma_t * parent.distance) and
// the albedo of the surface the parent hit (the bounce re-emits albedo times what arrived).
//
// Projection: the pinhole camera of the G-buffer (origin, unit right and up; forward =
// cross(up, right); tan of half the vertical field of view in origin.w, aspect in right.w),
// pixel (x, y) of a width x height image, row 0 at the top. Acceptance (MODE_IDS): the
// pixel's (instance, primitive) equal the record's; (MODE_DEPTH): the record's view depth
// within up.w * depth of the pixel's.
#ifndef SPLAT_GLSL
#define SPLAT_GLSL

#define MODE_IDS 0u
#define MODE_DEPTH 1u
#define FLAG_BOUNCE 1u

// One map's parameters (`MapParams` in splat.rs), 80 bytes, std430.
struct SplatMapParams {
    vec4 emission;          // rgb uniform texel flux or spot intensity; w = tan(half-angle) or 0
    vec4 sigma_t;           // rgb extinction along the record's ray
    CausticsMapHitArray parents;  // FLAG_BOUNCE: the refracted records, same layout
    Vec4Array albedo;       // FLAG_BOUNCE: rgb albedo per instance
    uint texels;
    uint channels;
    uint map_size;          // spot: the map's side (texel = x + map_size * y)
    uint albedo_count;
    uint flags;
    float fixed_scale;      // SPLAT_FIXED: units per watt
    float fixed_cap;        // SPLAT_FIXED: the largest value one record may add
    uint pad;
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer SplatParamsArray {
    SplatMapParams m[];
};

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push {
    vec4 origin;
    vec4 right;
    vec4 up;
    CausticsMapHitArray records;
    Vec4Array position_depth;
    UintArray ids;
    // Float: vec4 flux per pixel (w untouched). Fixed: 8 words per pixel, channel c's low and
    // high words at 8p + 2c and 8p + 2c + 1.
#ifdef SPLAT_FIXED
    UintArray flux_u;
#else
    FloatArray flux;
#endif
    SplatParamsArray params;
    uint width;
    uint height;
    uint map;
    uint mode;
    uvec2 pad;
} pc;

// The flux texel `texel` of the map carries before Fresnel and extinction.
vec3 texel_emission(SplatMapParams m, uint texel) {
    float t = m.emission.w;
    if (!(t > 0.0)) {
        return m.emission.rgb;
    }
    uint n = m.map_size;
    vec2 xy = vec2(float(texel % n), float(texel / n));
    float inv = 2.0 / float(n);
    vec2 ndc = (xy + 0.5) * inv - 1.0;
    if (dot(ndc, ndc) > 1.0) {
        return vec3(0.0);
    }
    float r2 = 1.0 + t * t * dot(ndc, ndc);
    float side = inv * t;
    return m.emission.rgb * (side * side / (r2 * sqrt(r2)));
}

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
    uint old = atomicAdd(pc.flux_u.u[base], lo);
    uint carry = old + lo < old ? 1u : 0u;
    if (hi + carry != 0u) {
        atomicAdd(pc.flux_u.u[base + 1u], hi + carry);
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
    uint texel = i % m.texels;
    vec3 flux = texel_emission(m, texel) * h.fresnel * exp(-m.sigma_t.rgb * h.distance);
    if ((m.flags & FLAG_BOUNCE) != 0u) {
        CausticsMapHit parent = m.parents.h[i];
        vec3 albedo = parent.instance < m.albedo_count ? m.albedo.v[parent.instance].rgb : vec3(0.0);
        flux *= albedo * exp(-m.sigma_t.rgb * parent.distance);
    }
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
