// The flux of a caustics-map hit record (crates/caustics-raster/src/splat.rs, "Per hit
// record"), shared by the surface-caustics splat (splat.glsl) and the world-space caustics
// gather (shaders/caustics_gather/). Needs GL_EXT_buffer_reference, trace_records.glsl,
// generated/shader_types.glsl and workload_buffers.glsl.
//
// Flux of a record: emission(texel) * fresnel * exp(-sigma_t * distance). emission: a uniform
// texel flux (the sun's E * A_perp; params.emission.w == 0), or for a spot
// (params.emission.w = tan(half-angle) > 0) intensity * Omega(texel) inside the cone and 0
// outside it, Omega = A cos^3 (A = (2 tan / n)^2 the texel's area on the image plane at
// distance 1, cos the centre ray's angle to the axis), the cone test being the caustics-map
// pass's (the centre's NDC in the unit disk). sigma_t is the map's extinction (zero for the
// reflected map, whose rays run in air). With FLAG_BOUNCE the record is a one-bounce hit: it
// also carries its parent refracted record's extinction exp(-sigma_t * parent.distance) and
// the albedo of the surface the parent hit (the bounce re-emits albedo times what arrived).
#ifndef CAUSTICS_FLUX_GLSL
#define CAUSTICS_FLUX_GLSL

// FLAG_BOUNCE, and one map's parameters (`SplatMapParams` in splat.rs), 80 bytes, std430.
#include "generated/splat.glsl"

struct SplatMapParams { SPLAT_MAP_PARAMS };

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer SplatParamsArray {
    SplatMapParams m[];
};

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

// The flux (W, RGB) record `i` (texel i % texels of channel i / texels) of map `m` carries
// to the surface it hit, before the channel mask.
vec3 record_flux(SplatMapParams m, uint i, CausticsMapHit h) {
    uint texel = i % m.texels;
    vec3 flux = texel_emission(m, texel) * h.fresnel * exp(-m.sigma_t.rgb * h.distance);
    if ((m.flags & FLAG_BOUNCE) != 0u) {
        CausticsMapHit parent = m.parents.h[i];
        vec3 albedo = parent.instance < m.albedo_count ? m.albedo.v[parent.instance].rgb : vec3(0.0);
        flux *= albedo * exp(-m.sigma_t.rgb * parent.distance);
    }
    return flux;
}

#endif
