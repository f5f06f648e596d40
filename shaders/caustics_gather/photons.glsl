// The photon table of the world-space caustics gather (crates/caustics-raster/src/
// caustics_gather.rs, whose module header gives the estimator), shared by its two shaders:
// insert.comp writes it from the caustics maps' hit records, gather.comp reads it.
//
// * photons: two vec4 per record slot: (world position, footprint radius r) and (flux rgb in
//   W, the unit normal facing the incoming light, octahedral-packed into snorm16x2);
// * heads: one uint per bucket of a spatial hash of cells `cell` metres wide, the last slot
//   inserted there (PHOTON_NONE for none); next: per slot, the slot inserted before it in the
//   same bucket. Buckets may hold several cells: a reader checks each photon's own cell.
#ifndef PHOTONS_GLSL
#define PHOTONS_GLSL

// PHOTON_NONE, the list end.
#include "generated/caustics_gather.glsl"

layout(buffer_reference, std430, buffer_reference_align = 16) buffer PhotonArray {
    vec4 v[];
};

ivec3 photon_cell(vec3 p, float cell) {
    return ivec3(floor(p / cell));
}

uint photon_bucket(ivec3 c, uint table_mask) {
    uvec3 u = uvec3(c);
    return ((u.x * 73856093u) ^ (u.y * 19349663u) ^ (u.z * 83492791u)) & table_mask;
}

// Octahedral encoding of a unit vector (Cigolle et al. 2014) into [-1, 1]^2.
vec2 photon_oct_encode(vec3 n) {
    n /= abs(n.x) + abs(n.y) + abs(n.z);
    vec2 e = n.xy;
    if (n.z < 0.0) {
        e = (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    }
    return e;
}

vec3 photon_oct_decode(vec2 e) {
    vec3 n = vec3(e, 1.0 - abs(e.x) - abs(e.y));
    if (n.z < 0.0) {
        n.xy = (1.0 - abs(n.yx)) * vec2(n.x >= 0.0 ? 1.0 : -1.0, n.y >= 0.0 ? 1.0 : -1.0);
    }
    return normalize(n);
}

#endif
