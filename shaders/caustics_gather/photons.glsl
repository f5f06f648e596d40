// The photon table of the world-space caustics gather (crates/caustics-raster/src/
// caustics_gather.rs, whose module header gives the estimator), shared by its two shaders:
// insert.comp writes it from the caustics maps' hit records, gather.comp reads it.
//
// * photons: three vec4 per record slot: (world position, footprint radius R), (flux rgb in
//   W, the unit normal facing the incoming light, octahedral-packed into snorm16x2) and the
//   footprint (u, v): the offsets to the neighbouring texels' hits in the photon's tangent
//   frame (photon_basis), all 0 for a photon without both neighbours, whose footprint is the
//   disk of radius R;
// * heads: one uint per bucket of a spatial hash of three levels of cells, `cell`, 2 `cell`
//   and 4 `cell` metres wide, each photon in the narrowest that its radius fits
//   (photon_level), the last slot inserted there (PHOTON_NONE for none); next: per slot, the
//   slot inserted before it in the same bucket. Buckets may hold several cells of any level:
//   a reader checks each photon's own cell and level (its radius).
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

// The level of a photon whose kernel reaches `radius` before the pixel's: the first of the
// cells `cell`, 2 `cell` and 4 `cell` wide (PHOTON_LEVELS) that holds it.
uint photon_level(float radius, float cell) {
    return radius <= cell ? 0u : (radius <= 2.0 * cell ? 1u : 2u);
}

// The bucket of cell c of the cells of level `level`.
uint photon_bucket(ivec3 c, uint level, uint table_mask) {
    uvec3 u = uvec3(c);
    return ((u.x * 73856093u) ^ (u.y * 19349663u) ^ (u.z * 83492791u) ^ (level * 2654435761u))
        & table_mask;
}

// An orthonormal tangent frame of unit normal n (Duff et al. 2017), the same on the CPU
// (caustics_gather::photon_basis).
void photon_basis(vec3 n, out vec3 t1, out vec3 t2) {
    float s = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + n.z);
    float b = n.x * n.y * a;
    t1 = vec3(1.0 + s * n.x * n.x * a, s * b, -s * n.x);
    t2 = vec3(b, s + n.y * n.y * a, -n.y);
}

// The photon's unnormalised biweight weight (1 - q)^2 at offset d from it (d = point -
// photon), or 0 outside its kernel, and in `area` the kernel's normalising area pi sqrt(det)
// / 3: the footprint's ellipse, c times the parallelogram (u, v) spans (or the disk of radius
// R for a photon without one), each axis at least the pixel's kernel r_pixel wide, in the
// photon's tangent plane; the point must lie within the kernel's reach max(R, r_pixel) of it.
float photon_weight(vec3 d, vec3 pn, float radius, vec4 uv, float c, float r_pixel,
                    out float area) {
    area = 0.0;
    float reach2 = max(radius * radius, r_pixel * r_pixel);
    float along = dot(d, pn);
    if (along * along >= reach2) {
        return 0.0;
    }
    vec3 t1;
    vec3 t2;
    photon_basis(pn, t1, t2);
    vec2 s = vec2(dot(d, t1), dot(d, t2));
    // The footprint's second moments (a b; b e).
    float a;
    float b;
    float e;
    if (uv == vec4(0.0)) {
        a = radius * radius;
        b = 0.0;
        e = a;
    } else {
        float c2 = c * c;
        a = c2 * (uv.x * uv.x + uv.z * uv.z);
        b = c2 * (uv.x * uv.y + uv.z * uv.w);
        e = c2 * (uv.y * uv.y + uv.w * uv.w);
    }
    // Each principal axis widened to the pixel's kernel where it is narrower.
    float rp2 = r_pixel * r_pixel;
    float mean = 0.5 * (a + e);
    float half_gap = sqrt(0.25 * (a - e) * (a - e) + b * b);
    float major = mean + half_gap;
    float minor = mean - half_gap;
    if (rp2 >= major) {
        a = rp2;
        b = 0.0;
        e = rp2;
    } else if (rp2 > minor) {
        // The minor axis: the longer of the two expressions of its eigenvector.
        vec2 m1 = vec2(b, minor - a);
        vec2 m2 = vec2(minor - e, b);
        vec2 m = dot(m1, m1) >= dot(m2, m2) ? m1 : m2;
        float len2 = dot(m, m);
        m = len2 > 0.0 ? m * inversesqrt(len2) : vec2(1.0, 0.0);
        float k = rp2 - minor;
        a += k * m.x * m.x;
        b += k * m.x * m.y;
        e += k * m.y * m.y;
    }
    float det = a * e - b * b;
    if (!(det > 0.0)) {
        return 0.0;
    }
    float q = (e * s.x * s.x - 2.0 * b * s.x * s.y + a * s.y * s.y) / det;
    if (q >= 1.0) {
        return 0.0;
    }
    area = (3.14159265358979323846 / 3.0) * sqrt(det);
    float w = 1.0 - q;
    return w * w;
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
