// Step 6 of the method (beams.rs): the in-scattered radiance one beam adds to a pixel.
//
// The eye ray (camera -> this fragment) is clipped against the planes of the two caps and
// one plane per side quad (through its centroid, normal to both diagonals), giving its chord
// [t0, t1] through the beam; the rasterised hull (the convex split of beam_hull) only
// decides which fragment counts. A front face adds the chord from its entry
// (or the eye, when the eye is inside); a back face adds only when the eye is inside the
// beam (then no front face of it is seen), so every beam adds its chord once. The chord is
// integrated by the midpoint rule:
//   L += sigma_s * p_HG(dot(d, -v)) * E_beam(M) * exp(-sigma_t (l_light(M) + |M - eye|)) * (t1 - t0)
// with M the chord's midpoint, d the beam's mean ray direction, v the eye ray direction,
// E_beam(M) = E * T * a_perp,light(water triangle) / a_perp,d(cross-section at M): the beam's
// flux over its cross-section perpendicular to its rays, i.e. E * T * r with r the
// compression ratio measured at M, and l_light(M) the mean distance along the rays from the
// water to the cross-section through M.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "shader_types.glsl"
#include "beams.glsl"

layout(location = 0) flat in vec3 g_top[3];
layout(location = 3) flat in vec3 g_bottom[3];
layout(location = 6) flat in vec3 g_et;
layout(location = 7) flat in float g_water_area;
layout(location = 8) flat in uint g_face;
layout(location = 9) in vec3 g_world;

layout(location = 0) out vec4 o_color;

void main() {
    BeamParams p = pc.params.p;
    vec3 a[3] = g_top;
    vec3 b[3] = g_bottom;
    uint diag = g_face >> 4u;
    uint face = g_face & 15u;
    vec3 eye = p.camera.xyz;
    vec3 v = normalize(g_world - eye);

    // Which way the rasterised hull triangle faces decides whether this fragment counts.
    vec3 q0, q1, q2;
    hull_triangle(face, a, b, diag, q0, q1, q2);
    bool front = dot(cross(q1 - q0, q2 - q0), v) < 0.0;

    // Clip the eye ray against the caps' planes and one plane per side quad: the chord is
    // the interval where the ray is behind all five. A side quad twists where the beam's
    // rays are not coplanar (under a spot, behind refraction); its plane is the one through
    // the quad's centroid normal to both diagonals, which depends on the four corners alone,
    // so the two beams sharing the quad clip against the same plane and neither counts the
    // other's light (the convex split's two triangles, by contrast, bulge into both beams).
    float t0 = 0.0;
    float t1 = 1e30;
    for (uint f = 0u; f < 5u; ++f) {
        vec3 n;
        vec3 o;
        if (f == 0u) {
            n = cross(a[1] - a[0], a[2] - a[0]);
            o = a[0];
        } else if (f == 1u) {
            n = cross(b[2] - b[0], b[1] - b[0]);
            o = b[0];
        } else {
            uint i = f - 2u;
            uint j = (i + 1u) % 3u;
            // Outward for the hull's orientation: (b_i - a_i) x (a_j - a_i) on a planar quad.
            n = cross(b[j] - a[i], a[j] - b[i]);
            o = 0.25 * (a[i] + a[j] + b[i] + b[j]);
        }
        if (!(dot(n, n) > 0.0)) {
            continue;
        }
        float dn = dot(n, v);
        float t = dot(n, o - eye) / dn;
        if (dn < 0.0) {
            t0 = max(t0, t);
        } else if (dn > 0.0) {
            t1 = min(t1, t);
        }
    }
    bool eye_inside = t0 <= 0.0;
    bool counts = front || eye_inside || (pc.flags & BEAM_BLEND_BACK_FACES) != 0u;
    if (!counts || !(t1 > t0)) {
        discard;
    }

    vec3 m = eye + v * (0.5 * (t0 + t1));
    vec3 ca = (a[0] + a[1] + a[2]) / 3.0;
    vec3 cb = (b[0] + b[1] + b[2]) / 3.0;
    vec3 d = normalize((b[0] - a[0]) + (b[1] - a[1]) + (b[2] - a[2]));
    float u = clamp(dot(m - ca, d) / dot(cb - ca, d), 0.0, 1.0);
    vec3 s0 = mix(a[0], b[0], u);
    vec3 s1 = mix(a[1], b[1], u);
    vec3 s2 = mix(a[2], b[2], u);
    float section = 0.5 * abs(dot(cross(s1 - s0, s2 - s0), d));
    float ratio = (pc.flags & BEAM_IGNORE_COMPRESSION) != 0u ? 1.0 : g_water_area / section;
    vec3 e_beam = g_et * ratio;
    float k = BEAM_TOP / (BEAM_BOTTOM - BEAM_TOP) + u;
    float l_light = k * (length(b[0] - a[0]) + length(b[1] - a[1]) + length(b[2] - a[2])) / 3.0;
    float l_eye = length(m - eye);
    vec3 sigma_s = p.sigma_s.rgb;
    float phase = hg_phase(p.sigma_s.w, dot(d, -v));
    vec3 l = sigma_s * phase * e_beam * exp(-p.sigma_t.rgb * (l_light + l_eye)) * (t1 - t0);
    o_color = vec4(beam_channel(pc.flags, l), 1.0);
}
