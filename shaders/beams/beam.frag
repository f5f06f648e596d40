// Step 6 of the method (beams.rs): the in-scattered radiance one beam adds to a pixel.
//
// The geometry shader draws a convex surface around the beam such that each pixel whose eye
// ray can meet the beam gets one fragment of it; that fragment adds the beam's light along
// the whole ray from the eye (beam_radiance in beams.glsl): the ray's chord through the
// volume the beam's rays sweep between its caps, past a focus as well as before it,
// integrated by the midpoint rule on up to chord_steps steps per interval of
//   sigma_s * p_HG(dot(d, -v)) * E_beam(M) * exp(-sigma_t (l_light(M) + |M - eye|)) * h
// with d the rays' mean direction, v the eye ray direction, E_beam(M) = E * T *
// min(a_perp,light(water triangle) / a_perp,d(cross-section at M), max_compression): the
// beam's flux over its cross-section perpendicular to its rays, i.e. E * T * r with r the
// compression ratio measured at M, capped; and l_light(M) the mean distance along the rays
// from the water to the cross-section through M.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "generated/shader_types.glsl"
#include "beams.glsl"

layout(location = 0) flat in vec3 g_top[3];
layout(location = 3) flat in vec3 g_bottom[3];
layout(location = 6) flat in vec4 g_light;
layout(location = 7) in vec3 g_world;

layout(location = 0) out vec4 o_color;

// The chord as this shader clipped it before it followed the rays past a focus
// (BEAM_FOLDED_HULLS, a test's breakage): the eye ray clipped by the planes of the beam's
// caps and side quads (through each quad's centroid, normal to both diagonals), which loses
// the light past a focus, where the sides cross.
bool folded_hull_chord(vec3 a[3], vec3 b[3], vec3 eye, vec3 v, out float t0, out float t1) {
    if (beam_signed_volume(a, b, 7u) < 0.0) {
        vec3 t = a[1]; a[1] = a[2]; a[2] = t;
        t = b[1]; b[1] = b[2]; b[2] = t;
    }
    t0 = 0.0;
    t1 = 1e30;
    bool inside = beam_clip(beam_plane(cross(a[1] - a[0], a[2] - a[0]), a[0], eye), v, t0, t1)
        && beam_clip(beam_plane(cross(b[2] - b[0], b[1] - b[0]), b[0], eye), v, t0, t1);
    for (uint i = 0u; inside && i < 3u; ++i) {
        uint j = (i + 1u) % 3u;
        inside = beam_clip(beam_plane(cross(b[j] - a[i], a[j] - b[i]),
                                      0.25 * (a[i] + a[j] + b[i] + b[j]), eye), v, t0, t1);
    }
    return inside;
}

void main() {
    BeamParams p = pc.params.p;
    vec3 eye = p.camera.xyz;
    vec3 v = normalize(g_world - eye);
    vec3 a[3] = g_top;
    vec3 b[3] = g_bottom;
    BeamShape shape = beam_shape(a, b);
    BeamIntegrand integrand = beam_integrand(shape, eye, g_light.rgb, g_light.w,
                                             (pc.flags & BEAM_IGNORE_COMPRESSION) != 0u);
    // The surface this pixel sees ends its eye ray: nothing behind it scatters toward the eye.
    float t_end = 1e30;
    if (uint64_t(pc.occluders) != 0ul) {
        vec4 s = pc.occluders.v[uint(gl_FragCoord.x) + pc.width * uint(gl_FragCoord.y)];
        if (s.w > 0.0 && s.w < 1e30) {
            t_end = length(s.xyz - eye);
        }
    }
    vec4 l;
    if ((pc.flags & BEAM_FOLDED_HULLS) != 0u) {
        float t0, t1;
        bool inside = folded_hull_chord(a, b, eye, v, t0, t1);
        t1 = min(t1, t_end);
        inside = inside && t1 > t0;
        l = inside ? vec4(beam_chord_radiance(integrand, p, v, t0, t1, pc.chord_steps,
                                              pc.max_compression), 1.0)
                   : vec4(0.0);
    } else {
        l = beam_radiance(a, b, shape, integrand, p, eye, v, t_end, pc.chord_steps,
                          pc.max_compression);
    }
    if (!(l.w > 0.0)) {
        discard;
    }
    o_color = vec4(beam_channel(pc.flags, l.rgb), 1.0);
}
