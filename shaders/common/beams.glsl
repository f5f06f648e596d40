// Steps 4-6 of the method (crates/caustics-raster/src/beams.rs): the push constants and
// buffers every stage of the beam pipeline reads, and what the geometry and fragment
// shaders and the compute gather (gather.comp) share of a beam: its hull, light, shape and
// the in-scattered light along a ray through it (beam_radiance). Needs
// GL_EXT_buffer_reference, GL_GOOGLE_include_directive and generated/shader_types.glsl.
#ifndef BEAMS_GLSL
#define BEAMS_GLSL

// BeamParams, BEAM_PUSH and the BEAM_* flags of BeamPush.flags.
#include "generated/beams.glsl"

// Fractions of the water->hit segment where the caps sit (the seed demo's 0.1 % and 99.9 %).
#define BEAM_TOP 0.001
#define BEAM_BOTTOM 0.999

// The radiance of the channels the flags select.
vec3 beam_channel(uint flags, vec3 l) {
    uint only = (flags >> BEAM_CHANNEL_SHIFT) & 3u;
    return only == 0u ? l : l * vec3(equal(uvec3(0u, 1u, 2u), uvec3(only - 1u)));
}

layout(buffer_reference, std430, buffer_reference_align = 4) buffer UintArray {
    uint u[];
};

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer FloatArray {
    float f[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer Vec4Array {
    vec4 v[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer WaterVertexArray {
    WaterVertex v[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer BeamParamsRef {
    BeamParams p;
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer RefractedVertexIn {
    RefractedVertex v[];
};

// The graphics pipeline's push constants; the compute gather (beam_gather.glsl) defines
// BEAMS_OWN_PUSH and declares its own.
#ifndef BEAMS_OWN_PUSH
layout(push_constant) uniform BeamPush { BEAM_PUSH } pc;
#endif

// Triangle `face` (0..7) of the hull of caps a (top) and b (bottom), in the order and
// orientation of caustics_core::beam::beam_hull once the caps are oriented (the geometry
// shader orients them): 0 top cap, 1 bottom cap, 2 + 2i and 3 + 2i the side quad i -> i+1,
// split along ai-bj when bit i of `diag` is set, else along bi-aj.
void hull_triangle(uint face, vec3 a[3], vec3 b[3], uint diag, out vec3 t0, out vec3 t1, out vec3 t2) {
    if (face == 0u) {
        t0 = a[0]; t1 = a[1]; t2 = a[2];
        return;
    }
    if (face == 1u) {
        t0 = b[0]; t1 = b[2]; t2 = b[1];
        return;
    }
    uint i = (face - 2u) / 2u;
    uint j = (i + 1u) % 3u;
    bool second = ((face - 2u) & 1u) == 1u;
    if ((diag & (1u << i)) != 0u) {
        if (!second) { t0 = a[i]; t1 = b[i]; t2 = b[j]; }
        else { t0 = a[i]; t1 = b[j]; t2 = a[j]; }
    } else {
        if (!second) { t0 = a[i]; t1 = b[i]; t2 = a[j]; }
        else { t0 = b[i]; t1 = b[j]; t2 = a[j]; }
    }
}

// The signed volume of the hull of caps a and b split as `diag` says (divergence theorem,
// about the corners' mean): positive when the hull's triangles wind outward.
float beam_signed_volume(vec3 a[3], vec3 b[3], uint diag) {
    vec3 o = (a[0] + a[1] + a[2] + b[0] + b[1] + b[2]) / 6.0;
    float v = 0.0;
    for (uint f = 0u; f < 8u; ++f) {
        vec3 t0, t1, t2;
        hull_triangle(f, a, b, diag, t0, t1, t2);
        v += dot(t0 - o, cross(t1 - o, t2 - o));
    }
    return v / 6.0;
}

// The light entering the beam of water triangle w with mean Fresnel transmittance T: the
// sun's E, or for a spot (light_position.w = 1) I / r^2 from its position to the triangle's
// centroid at distance r, times T (et), and the triangle's area perpendicular to the light's
// direction there (water_area), so the beam's flux is et * water_area. False when the beam
// carries no light (a centroid outside the spot's cone, no area, no transmittance).
bool beam_light(BeamParams p, vec3 w[3], float transmittance, out vec3 et, out float water_area) {
    vec3 wn = cross(w[1] - w[0], w[2] - w[0]);
    vec3 light_dir = p.light_dir.xyz;
    vec3 e = p.irradiance.rgb;
    et = vec3(0.0);
    water_area = 0.0;
    if (p.light_position.w > 0.5) {
        vec3 to_centroid = (w[0] + w[1] + w[2]) / 3.0 - p.light_position.xyz;
        float r2 = dot(to_centroid, to_centroid);
        light_dir = to_centroid * inversesqrt(r2);
        if (!(r2 > 0.0) || !(dot(light_dir, p.light_dir.xyz) >= p.light_dir.w)) {
            return false;
        }
        e /= r2;
    }
    water_area = 0.5 * abs(dot(wn, light_dir));
    et = e * transmittance;
    return water_area > 0.0 && transmittance > 0.0;
}

// The shape of the beam between caps a (top) and b (bottom), corner k of both on ray k.
// Depth along the beam is the fraction u = dot(x - ca, d) / along of the way from the top
// cap's centroid ca to the bottom's along the rays' mean direction d. The cross-section at
// fraction u is the triangle mix(a, b, u); its area perpendicular to d, signed, is
// 0.5 (k.x + k.y u + k.z u^2): quadratic, because each corner moves linearly.
struct BeamShape {
    vec3 d;             // unit mean direction of the rays
    vec3 ca;            // the top cap's centroid
    float along;        // dot(cb - ca, d): the caps' centroids' distance along d
    float mean_length;  // the rays' mean length between the caps
    vec3 k;             // the signed cross-section's coefficients (above)
};

BeamShape beam_shape(vec3 a[3], vec3 b[3]) {
    BeamShape s;
    s.ca = (a[0] + a[1] + a[2]) / 3.0;
    vec3 cb = (b[0] + b[1] + b[2]) / 3.0;
    s.d = normalize((b[0] - a[0]) + (b[1] - a[1]) + (b[2] - a[2]));
    s.along = dot(cb - s.ca, s.d);
    s.mean_length = (length(b[0] - a[0]) + length(b[1] - a[1]) + length(b[2] - a[2])) / 3.0;
    vec3 pa = a[1] - a[0];
    vec3 qa = a[2] - a[0];
    vec3 pe = (b[1] - a[1]) - (b[0] - a[0]);
    vec3 qe = (b[2] - a[2]) - (b[0] - a[0]);
    s.k = vec3(dot(cross(pa, qa), s.d), dot(cross(pa, qe) + cross(pe, qa), s.d),
               dot(cross(pe, qe), s.d));
    return s;
}

// A clipping plane relative to the eye: xyz the unit normal n (zero: no plane), w = dot(n,
// o - eye) for a point o on it; the inside is behind it (dot(n, x - o) <= 0).
vec4 beam_plane(vec3 n, vec3 o, vec3 eye) {
    float n2 = dot(n, n);
    if (!(n2 > 0.0) || isinf(n2)) {
        return vec4(0.0);
    }
    n *= inversesqrt(n2);
    return vec4(n, dot(n, o - eye));
}

// Narrows the chord [t0, t1] of eye + v t to the plane's inside; false when nothing is left.
bool beam_clip(vec4 plane, vec3 v, inout float t0, inout float t1) {
    if (plane.xyz == vec3(0.0)) {
        return t1 > t0;
    }
    float dn = dot(plane.xyz, v);
    float t = plane.w / dn;
    if (dn < 0.0) {
        t0 = max(t0, t);
    } else if (dn > 0.0) {
        t1 = min(t1, t);
    } else if (plane.w < 0.0) {
        return false;
    }
    return t1 > t0;
}

// What the in-scattering along a chord needs of a beam: its direction, where the eye ray
// starts along it, and its irradiance at fraction u,
//   E_beam(u) = et * min(1 / |section.x + section.y u + section.z u^2|, max_compression),
// with section the signed cross-section over twice the light-perpendicular water area
// (0.5 k / water_area, or (1, 0, 0) when the compression ratio is ignored), so 1 / |...| is
// the compression ratio at u.
struct BeamIntegrand {
    vec3 d;             // unit mean direction of the rays
    float along;        // BeamShape.along
    float u_eye;        // dot(eye - ca, d): where the eye is along the beam
    float mean_length;  // BeamShape.mean_length
    vec3 section;       // above
    vec3 et;            // E * T
};

BeamIntegrand beam_integrand(BeamShape s, vec3 eye, vec3 et, float water_area, bool ignore_compression) {
    BeamIntegrand b;
    b.d = s.d;
    b.along = s.along;
    b.u_eye = dot(eye - s.ca, s.d);
    b.mean_length = s.mean_length;
    b.section = ignore_compression ? vec3(1.0, 0.0, 0.0) : 0.5 * s.k / water_area;
    b.et = et;
    return b;
}

// Henyey-Greenstein phase function (caustics_core::phase), cos_theta between the light's
// travel direction and the scattered direction.
float hg_phase(float g, float cos_theta) {
    float g2 = g * g;
    float denom = 1.0 + g2 - 2.0 * g * cos_theta;
    return (1.0 - g2) / (4.0 * 3.14159265358979 * denom * sqrt(denom));
}

// The in-scattered radiance of beam b along the chord [t0, t1] of eye + v t (v unit), by the
// midpoint rule on equal steps of at most an eighth of the beam's length (so that a ray
// running along a focusing beam samples its compression more than once), at most max_steps:
//   sigma_s * p_HG(g, d . -v) * E_beam(u(M)) * exp(-sigma_t (l_light(M) + t_M)) * h
// with u(M) the fraction of M along the beam and l_light(M) the mean distance from the beam's
// start (the water; a one-bounce beam's refracted hits, whose extinction from the water is
// in b.et) to the cross-section through M along the rays. At a fold the cross-section vanishes and
// 1 / section is not integrable along a ray (linear interpolation focuses a beam onto a
// line, where real foci spread), hence max_compression, as the seed demo caps its beams'
// intensity.
vec3 beam_chord_radiance(BeamIntegrand b, BeamParams p, vec3 v, float t0, float t1, uint max_steps,
                         float max_compression) {
    float chord = t1 - t0;
    uint steps = uint(clamp(ceil(8.0 * chord / max(b.mean_length, 1e-6)), 1.0,
                            float(max(max_steps, 1u))));
    float h = chord / float(steps);
    float u_rate = dot(v, b.d);
    vec3 sum = vec3(0.0);
    for (uint s = 0u; s < steps; ++s) {
        float tm = t0 + (float(s) + 0.5) * h;
        float u = clamp((b.u_eye + u_rate * tm) / b.along, 0.0, 1.0);
        float q = abs(b.section.x + u * (b.section.y + u * b.section.z));
        float ratio = q * max_compression > 1.0 ? 1.0 / q : max_compression;
        float l_light = (BEAM_TOP / (BEAM_BOTTOM - BEAM_TOP) + u) * b.mean_length;
        sum += ratio * exp(-p.sigma_t.rgb * (l_light + tm));
    }
    return p.sigma_s.rgb * hg_phase(p.sigma_s.w, dot(b.d, -v)) * b.et * sum * h;
}

// The real roots of c.x + c.y s + c.z s^2 inside (lo, hi), in r0 and r1; hi where there is
// none (so that they sort after every root and make empty intervals).
void beam_quadratic_roots(vec3 c, float lo, float hi, out float r0, out float r1) {
    r0 = hi;
    r1 = hi;
    float m2 = max(lo * lo, hi * hi);
    float scale = abs(c.x) + abs(c.y) * sqrt(m2) + abs(c.z) * m2;
    if (abs(c.z) * m2 > 1e-6 * scale) {
        float disc = c.y * c.y - 4.0 * c.z * c.x;
        if (disc > 0.0) {
            float sq = sqrt(disc);
            float q = -0.5 * (c.y + (c.y >= 0.0 ? sq : -sq));
            float a = q / c.z;
            float b = q != 0.0 ? c.x / q : a;
            r0 = a > lo && a < hi ? a : hi;
            r1 = b > lo && b < hi ? b : hi;
        }
    } else if (abs(c.y) > 0.0) {
        float a = -c.x / c.y;
        r0 = a > lo && a < hi ? a : hi;
    }
}

void beam_sort2(inout float a, inout float b) {
    float lo = min(a, b);
    b = max(a, b);
    a = lo;
}

// What beam_radiance needs of a beam besides its top cap a and its shape, whatever the ray:
// the bounding sphere of its corners (mid, r2), the extent [u_lo, u_hi] of its corners
// along d, the unit normals of its caps' planes pointing out of it (zero where degenerate),
// the unit d, the bottom cap's first corner b0, and each side ray's direction scaled to unit rate along d (e[k]). Not valid
// where a side ray does not advance along d: such a beam adds nothing. The compute gather
// stores it per triangle (gather_boxes.comp) so that its rays do not rebuild it.
struct BeamFrame {
    vec3 mid;
    float r2;
    float u_lo;
    float u_hi;
    vec3 n_top;
    vec3 n_bottom;
    vec3 d_unit;
    vec3 b0;
    vec3 e[3];
    bool valid;
};

// n scaled to unit length, or zero where it has none (beam_plane's "no plane").
vec3 beam_unit_normal(vec3 n) {
    float n2 = dot(n, n);
    if (!(n2 > 0.0) || isinf(n2)) {
        return vec3(0.0);
    }
    return n * inversesqrt(n2);
}

BeamFrame beam_frame(vec3 a[3], vec3 b[3], BeamShape s) {
    BeamFrame f;
    vec3 d = s.d;
    vec3 cb = (b[0] + b[1] + b[2]) / 3.0;
    f.mid = 0.5 * (s.ca + cb);
    f.r2 = 0.0;
    f.u_lo = 1e30;
    f.u_hi = -1e30;
    for (int k = 0; k < 3; ++k) {
        f.r2 = max(f.r2, max(dot(a[k] - f.mid, a[k] - f.mid), dot(b[k] - f.mid, b[k] - f.mid)));
        float ua_k = dot(a[k] - s.ca, d);
        float ub_k = dot(b[k] - s.ca, d);
        f.u_lo = min(f.u_lo, min(ua_k, ub_k));
        f.u_hi = max(f.u_hi, max(ua_k, ub_k));
    }
    vec3 n_top = cross(a[1] - a[0], a[2] - a[0]);
    n_top = dot(n_top, cb - s.ca) > 0.0 ? -n_top : n_top;
    vec3 n_bottom = cross(b[1] - b[0], b[2] - b[0]);
    n_bottom = dot(n_bottom, s.ca - cb) > 0.0 ? -n_bottom : n_bottom;
    f.n_top = beam_unit_normal(n_top);
    f.n_bottom = beam_unit_normal(n_bottom);
    f.d_unit = beam_unit_normal(d);
    f.b0 = b[0];
    f.valid = true;
    for (int k = 0; k < 3; ++k) {
        vec3 e = b[k] - a[k];
        float rate = dot(e, d);
        f.valid = f.valid && rate > 1e-6 * length(e);
        f.e[k] = e / rate;
    }
    return f;
}

// The plane of unit normal n (zero: no plane) through o, relative to the eye (beam_plane).
vec4 beam_unit_plane(vec3 n, vec3 o, vec3 eye) {
    return n == vec3(0.0) ? vec4(0.0) : vec4(n, dot(n, o - eye));
}

// beam_radiance of a beam given by its top cap a, its frame f (valid), the top cap's
// centroid ca and its integrand bi.
vec4 beam_radiance_framed(vec3 a[3], BeamFrame f, vec3 ca, BeamIntegrand bi, BeamParams p,
                          vec3 eye, vec3 v, float t_end, uint max_steps, float max_compression) {
    vec3 d = bi.d;
    float t0 = 0.0;
    float t1 = t_end;
    {
        float tm = dot(f.mid - eye, v);
        vec3 off = eye + v * tm - f.mid;
        float h2 = f.r2 * 1.0001 - dot(off, off);
        if (!(h2 > 0.0)) {
            return vec4(0.0);
        }
        float h = sqrt(h2);
        t0 = max(t0, tm - h);
        t1 = min(t1, tm + h);
    }
    if (!(t1 > t0)
        || !beam_clip(beam_unit_plane(f.n_top, a[0], eye), v, t0, t1)
        || !beam_clip(beam_unit_plane(f.n_bottom, f.b0, eye), v, t0, t1)
        || !beam_clip(beam_unit_plane(-f.d_unit, ca + d * f.u_lo, eye), v, t0, t1)
        || !beam_clip(beam_unit_plane(f.d_unit, ca + d * f.u_hi, eye), v, t0, t1)) {
        return vec4(0.0);
    }
    float tc = 0.5 * (t0 + t1);
    vec3 xc = eye + v * tc;
    float vd = dot(v, d);
    vec3 pa[3];
    vec3 pb[3];
    for (int k = 0; k < 3; ++k) {
        pa[k] = a[k] + f.e[k] * dot(xc - a[k], d) - xc;
        pb[k] = f.e[k] * vd - v;
    }
    vec3 c[3];
    for (int k = 0; k < 3; ++k) {
        int i = (k + 1) % 3;
        int j = (k + 2) % 3;
        c[k] = vec3(dot(cross(pa[i], pa[j]), d),
                    dot(cross(pa[i], pb[j]) + cross(pb[i], pa[j]), d),
                    dot(cross(pb[i], pb[j]), d));
    }
    float lo = t0 - tc;
    float hi = t1 - tc;
    // The edge tests' roots, sorted by a sorting network (no data-dependent indexing).
    float r[8];
    r[0] = lo;
    r[7] = hi;
    beam_quadratic_roots(c[0], lo, hi, r[1], r[2]);
    beam_quadratic_roots(c[1], lo, hi, r[3], r[4]);
    beam_quadratic_roots(c[2], lo, hi, r[5], r[6]);
    beam_sort2(r[2], r[3]); beam_sort2(r[1], r[3]); beam_sort2(r[1], r[2]);
    beam_sort2(r[5], r[6]); beam_sort2(r[4], r[6]); beam_sort2(r[4], r[5]);
    beam_sort2(r[1], r[4]); beam_sort2(r[2], r[5]); beam_sort2(r[3], r[6]);
    beam_sort2(r[3], r[5]); beam_sort2(r[2], r[4]); beam_sort2(r[3], r[4]);
    // Between consecutive roots the tests keep their signs: each run of intervals where all
    // three agree is a stretch of the chord.
    vec3 sum = vec3(0.0);
    bool crossed = false;
    float run = lo;
    bool in_run = false;
    for (int i = 0; i < 7; ++i) {
        float sm = 0.5 * (r[i] + r[i + 1]);
        vec3 e = vec3(c[0].x + sm * (c[0].y + sm * c[0].z),
                      c[1].x + sm * (c[1].y + sm * c[1].z),
                      c[2].x + sm * (c[2].y + sm * c[2].z));
        bool member = r[i + 1] > r[i]
            && (all(greaterThanEqual(e, vec3(0.0))) || all(lessThanEqual(e, vec3(0.0))));
        if (member && !in_run) {
            run = r[i];
        }
        bool ends = in_run && !member && r[i + 1] > r[i];
        if (ends) {
            sum += beam_chord_radiance(bi, p, v, tc + run, tc + r[i], max_steps, max_compression);
            crossed = true;
        }
        in_run = member || (in_run && !(r[i + 1] > r[i]));
    }
    if (in_run) {
        sum += beam_chord_radiance(bi, p, v, tc + run, tc + hi, max_steps, max_compression);
        crossed = true;
    }
    return vec4(sum, crossed ? 1.0 : 0.0);
}

// The in-scattered radiance that the beam between caps a and b (shape s, integrand bi) adds
// along eye + v t, t in [0, t_end]; w = 1 when the ray crossed it: beam_frame, then
// beam_radiance_framed.
//
// The beam is the volume its rays sweep: a point x lies in it when it is between the caps'
// planes and inside the triangle where the three rays cross the plane through x normal to d
// (the cross-section perpendicular to the beam), whichever way round that triangle is, so
// that the part past a focus, where the rays have crossed and the triangle turned over,
// belongs to the beam as much as the part before it. Two beams sharing two rays share the
// boundary between them up to the difference of their directions, so they tile the volume
// whatever their rays' twist. Planes fitted to the side quads do not, where the rays fold:
// a quad turns by up to a right angle between its ends there. Cut at the folds into pieces
// with a plane per side (the gather before), neighbours' pieces overlap, and the folding
// beams of tests/beams.rs's lens measured 15 % too bright; one plane per quad for the whole
// beam, either way round, misses the turned sides by up to 12 % per pixel there. Along the
// ray each of the three edge tests is quadratic in t, so the chord is the set of intervals
// between their roots where all three agree, each run of them integrated by
// beam_chord_radiance.
vec4 beam_radiance(vec3 a[3], vec3 b[3], BeamShape s, BeamIntegrand bi, BeamParams p, vec3 eye,
                   vec3 v, float t_end, uint max_steps, float max_compression) {
    BeamFrame f = beam_frame(a, b, s);
    if (!f.valid) {
        return vec4(0.0);
    }
    return beam_radiance_framed(a, f, s.ca, bi, p, eye, v, t_end, max_steps, max_compression);
}

#endif
