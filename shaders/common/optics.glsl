// The optics and beam formulas of caustics-core, ported line by line so that the GPU passes
// compute what the CPU oracle computes (same operations in the same order; only rounding of
// sqrt and division may differ): optics::reflect, optics::refract, optics::fresnel_dielectric,
// beam::compression_ratio and beam::compression_ratio_of_rays, LightDesc::incident and
// LightDesc::area_direction, and the secondary-ray offset of the trace workloads.
// Needs generated/shader_types.glsl included first.
#ifndef OPTICS_GLSL
#define OPTICS_GLSL

// beam::MAX_COMPRESSION and the relative degeneracy threshold of beam.rs.
#include "generated/beam.glsl"

bool all_finite(vec3 v) {
    return !any(isnan(v)) && !any(isinf(v));
}

// glam's normalize_or: v / |v|, or `fallback` when that is not finite.
vec3 normalize_or(vec3 v, vec3 fallback) {
    float rcp = 1.0 / length(v);
    if (isinf(rcp) || isnan(rcp) || rcp <= 0.0) {
        return fallback;
    }
    return v * rcp;
}

// optics::reflect: mirror the unit propagation direction about the unit normal.
vec3 optics_reflect(vec3 incident, vec3 normal) {
    return incident - 2.0 * dot(incident, normal) * normal;
}

// optics::refract: vector Snell's law with the normal turned to face the incident side.
// Returns false under total internal reflection, else writes the unit refracted direction.
bool optics_refract(vec3 incident, vec3 normal, float n_i, float n_t, out vec3 refracted) {
    vec3 n = dot(incident, normal) > 0.0 ? -normal : normal;
    float cos_i = clamp(-dot(incident, n), 0.0, 1.0);
    float eta = n_i / n_t;
    float sin2_i = max((1.0 - cos_i) * (1.0 + cos_i), 0.0);
    float sin2_t = eta * eta * sin2_i;
    refracted = vec3(0.0);
    if (sin2_t > 1.0) {
        return false;
    }
    float cos_t = sqrt(max(1.0 - sin2_t, 0.0));
    vec3 t = eta * incident + (eta * cos_i - cos_t) * n;
    refracted = normalize_or(t, incident);
    return true;
}

// optics::fresnel_dielectric: exact unpolarised reflectance, 1 under total internal reflection.
float fresnel_dielectric(float cos_theta_i, float n_i, float n_t) {
    if (n_i == n_t) {
        return 0.0;
    }
    float cos_i = min(abs(cos_theta_i), 1.0);
    float eta = n_i / n_t;
    float sin2_t = eta * eta * max((1.0 - cos_i) * (1.0 + cos_i), 0.0);
    if (sin2_t >= 1.0) {
        return 1.0;
    }
    float cos_t = sqrt(1.0 - sin2_t);
    float rs = (n_i * cos_i - n_t * cos_t) / (n_i * cos_i + n_t * cos_t);
    float rp = (n_t * cos_i - n_i * cos_t) / (n_t * cos_i + n_i * cos_t);
    return 0.5 * (min(rs * rs, 1.0) + min(rp * rp, 1.0));
}

float longest_edge_squared(vec3 a, vec3 b, vec3 c) {
    vec3 ab = b - a;
    vec3 bc = c - b;
    vec3 ca = a - c;
    return max(max(dot(ab, ab), dot(bc, bc)), dot(ca, ca));
}

// beam::compression_ratio: light-perpendicular area of the water triangle over the area of the
// landed triangle, 0 for broken or edge-on water triangles, MAX_COMPRESSION at a focus.
float compression_ratio(vec3 w0, vec3 w1, vec3 w2, vec3 r0, vec3 r1, vec3 r2, vec3 light_dir) {
    bool finite = all_finite(w0) && all_finite(w1) && all_finite(w2) && all_finite(r0)
        && all_finite(r1) && all_finite(r2) && all_finite(light_dir);
    if (!finite) {
        return 0.0;
    }
    vec3 l = normalize_or(light_dir, vec3(0.0));
    float water_area = 0.5 * abs(dot(cross(w1 - w0, w2 - w0), l));
    float water_floor = 0.5 * DEGENERATE_RELATIVE_AREA * longest_edge_squared(w0, w1, w2);
    if (isinf(water_area) || isnan(water_area) || water_area <= water_floor) {
        return 0.0;
    }
    float landed_area = 0.5 * length(cross(r1 - r0, r2 - r0));
    float landed_floor = 0.5 * DEGENERATE_RELATIVE_AREA * longest_edge_squared(r0, r1, r2);
    if (isnan(landed_area) || landed_area <= landed_floor) {
        return MAX_COMPRESSION;
    }
    return min(water_area / landed_area, MAX_COMPRESSION);
}

// beam::compression_ratio_of_rays: the landed triangle built relative to its first corner from
// the water corners, unit ray directions and distances, with the ray terms written as
// (t_k - t_0) d_k + t_0 (d_k - d_0) so that rounding stays proportional to the small landed
// edges near a focus and precision holds far from the world origin.
float compression_ratio_of_rays(vec3 w0, vec3 w1, vec3 w2, vec3 d0, vec3 d1, vec3 d2,
                                float t0, float t1, float t2, vec3 light_dir) {
    vec3 r1 = (w1 - w0) + ((t1 - t0) * d1 + t0 * (d1 - d0));
    vec3 r2 = (w2 - w0) + ((t2 - t0) * d2 + t0 * (d2 - d0));
    return compression_ratio(w0, w1, w2, vec3(0.0), r1, r2, light_dir);
}

// glam's normalize_or_zero.
vec3 normalize_or_zero(vec3 v) {
    return normalize_or(v, vec3(0.0));
}

// LightDesc::incident: the unit direction the light travels when it arrives at p (zero for a
// spot at p itself).
vec3 light_incident(LightDesc light, vec3 p) {
    if (light.kind == LIGHT_SPOT) {
        return normalize_or_zero(p - light.position);
    }
    return light.direction;
}

// LightDesc::area_direction: the sun's direction, or from a spot to the triangle's centroid.
vec3 light_area_direction(LightDesc light, vec3 a, vec3 b, vec3 c) {
    if (light.kind == LIGHT_SPOT) {
        vec3 mid = (a + b + c) / 3.0;
        return normalize_or_zero(mid - light.position);
    }
    return light.direction;
}

// workloads::secondary_ray_offset: where a ray leaving a surface hit at p starts counting
// hits, 1e-4 m or 1e-5 of the largest coordinate, whichever is larger (f32 positions are
// rounded to about 6e-8 of their magnitude, so this clears the rounding of the hit point).
float secondary_ray_offset(vec3 p) {
    vec3 a = abs(p);
    return max(1e-4, 1e-5 * max(max(a.x, a.y), a.z));
}

#endif
