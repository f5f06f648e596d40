// Step 5 of the method (beams.rs): the beam of one tessellated water triangle, caps at 0.1 %
// and 99.9 % of each corner's water->hit segment, drawn as a closed convex surface around it
// that decides which pixels get its light (beam.frag computes the light itself, the chord
// through the volume the beam's rays sweep, past a focus as well as before it).
//
// The surface is the 8-triangle hull of caustics_core::beam::beam_hull (oriented by its
// signed volume, side quads split so that they fold outward) where that hull is convex, else
// the box around the six corners along the rays' mean direction d and two axes perpendicular
// to it: where the rays cross (a focus), the hull folds through itself, and strongly twisted
// quads dent it. Around a convex surface a ray from an eye outside crosses exactly one face
// turned toward the eye, so those faces are drawn and each beam counts once per pixel; when
// the eye is inside, one triangle covering the screen is drawn instead (every pixel's ray
// starts inside). With back faces blended (a test's breakage) every face is drawn, counting
// each beam twice. With folded hulls (another) the hull is drawn whether convex or not, its
// faces toward the eye or, with the eye inside it, away from it, as before beam.frag
// followed the rays past a focus.
//
// Every output vertex carries, flat, the beam's caps, E * T and the light-perpendicular area
// of its water triangle (beam_light: the sun, or a spot from its position), and its world
// position (interpolated with perspective, so that the fragment shader has its eye ray).
// A one-bounce beam (pc.tops set) runs from the refracted hits to the one-bounce hits, its
// E * T times the mean of its corners' carry (albedo and extinction from the water to the
// top): its flux over the water triangle's light-perpendicular area, as for any beam.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "generated/shader_types.glsl"
#include "beams.glsl"

// 24 vertices (the hull's 8 triangles, or the box's 6 faces as strips) of 8 locations and
// the position stay within the 1024 output components every device with geometry shaders
// offers.
layout(triangles) in;
layout(triangle_strip, max_vertices = 24) out;

layout(location = 0) in vec3 e_water[];
layout(location = 1) in vec3 e_hit[];
layout(location = 2) in float e_transmittance[];
layout(location = 3) in vec3 e_top[];
layout(location = 4) in vec3 e_carry[];

layout(location = 0) flat out vec3 g_top[3];
layout(location = 3) flat out vec3 g_bottom[3];
layout(location = 6) flat out vec4 g_light;    // rgb E * T, w light-perpendicular water area
layout(location = 7) out vec3 g_world;

vec3 out_top[3];
vec3 out_bottom[3];
vec4 out_light;

void emit(vec3 world, mat4 view_proj) {
    g_top = out_top;
    g_bottom = out_bottom;
    g_light = out_light;
    g_world = world;
    gl_Position = view_proj * vec4(world, 1.0);
    EmitVertex();
}

void main() {
    atomicAdd(pc.counters.u[0], 1u);
    BeamParams p = pc.params.p;
    vec3 a[3];
    vec3 b[3];
    vec3 w[3];
    for (int k = 0; k < 3; ++k) {
        vec3 seg = e_hit[k] - e_top[k];
        w[k] = e_water[k];
        a[k] = e_top[k] + BEAM_TOP * seg;
        b[k] = e_top[k] + BEAM_BOTTOM * seg;
        if (any(isnan(a[k])) || any(isinf(a[k])) || any(isnan(b[k])) || any(isinf(b[k]))) {
            return;
        }
    }
    vec3 et;
    float water_area;
    float transmittance = (e_transmittance[0] + e_transmittance[1] + e_transmittance[2]) / 3.0;
    if (!beam_light(p, w, transmittance, et, water_area)) {
        return;
    }
    // A one-bounce beam carries what reaches its top and the surface there sends back.
    et *= (e_carry[0] + e_carry[1] + e_carry[2]) / 3.0;
    if (!(max(et.r, max(et.g, et.b)) > 0.0)) {
        return;
    }
    BeamShape shape = beam_shape(a, b);
    if (!(shape.along > 0.0)) {
        return;
    }
    atomicAdd(pc.counters.u[1], 1u);
    // Orient as beam_hull does: the hull in the given order (every quad split along ai-bj)
    // must enclose a positive volume, else the corner order is reversed.
    if (beam_signed_volume(a, b, 7u) < 0.0) {
        vec3 t = a[1]; a[1] = a[2]; a[2] = t;
        t = b[1]; b[1] = b[2]; b[2] = t;
    }
    out_top = a;
    out_bottom = b;
    out_light = vec4(et, water_area);
    uint diag = 0u;
    for (uint i = 0u; i < 3u; ++i) {
        uint j = (i + 1u) % 3u;
        if (dot(cross(b[i] - a[i], b[j] - a[i]), a[j] - a[i]) <= 0.0) {
            diag |= 1u << i;
        }
    }
    vec3 corners[6] = vec3[6](a[0], a[1], a[2], b[0], b[1], b[2]);
    vec3 lo_c = min(min(a[0], a[1]), min(min(a[2], b[0]), min(b[1], b[2])));
    vec3 hi_c = max(max(a[0], a[1]), max(max(a[2], b[0]), max(b[1], b[2])));
    float size = length(hi_c - lo_c);
    // Convex when no corner lies in front of a face's plane (beyond rounding).
    bool convex = true;
    bool hull_eye_inside = true;
    vec3 eye = p.camera.xyz;
    for (uint f = 0u; f < 8u; ++f) {
        vec3 t0, t1, t2;
        hull_triangle(f, a, b, diag, t0, t1, t2);
        vec3 n = cross(t1 - t0, t2 - t0);
        float tol = 1e-4 * size * length(n);
        for (int k = 0; k < 6; ++k) {
            convex = convex && dot(n, corners[k] - t0) <= tol;
        }
        hull_eye_inside = hull_eye_inside && dot(n, eye - t0) <= 0.0;
    }
    // The box along d and two axes perpendicular to it.
    vec3 d = shape.d;
    vec3 e1 = a[1] - a[0] - d * dot(a[1] - a[0], d);
    if (!(dot(e1, e1) > 1e-12 * size * size)) {
        e1 = abs(d.x) < 0.9 ? vec3(1.0, 0.0, 0.0) : vec3(0.0, 1.0, 0.0);
        e1 -= d * dot(e1, d);
    }
    e1 = normalize(e1);
    vec3 e2 = cross(d, e1);
    mat3 axes = mat3(e1, e2, d);
    vec3 lo = vec3(1e30);
    vec3 hi = vec3(-1e30);
    for (int k = 0; k < 6; ++k) {
        vec3 q = transpose(axes) * (corners[k] - a[0]);
        lo = min(lo, q);
        hi = max(hi, q);
    }
    vec3 eye_q = transpose(axes) * (eye - a[0]);
    bool box_eye_inside = all(greaterThanEqual(eye_q, lo)) && all(lessThanEqual(eye_q, hi));
    bool folded = (pc.flags & BEAM_FOLDED_HULLS) != 0u;
    convex = convex || folded;
    if (!convex) {
        atomicAdd(pc.counters.u[2], 1u);
    }
    bool eye_inside = convex ? hull_eye_inside : box_eye_inside;
    bool both = (pc.flags & BEAM_BLEND_BACK_FACES) != 0u;

    if (eye_inside && !both && !folded) {
        // A triangle covering the screen, at world points so that g_world interpolates to
        // each pixel's eye ray.
        mat4 inv = inverse(p.view_proj);
        vec2 clip[3] = vec2[3](vec2(-1.0, -1.0), vec2(3.0, -1.0), vec2(-1.0, 3.0));
        for (int k = 0; k < 3; ++k) {
            vec4 h = inv * vec4(clip[k], 0.5, 1.0);
            emit(h.xyz / h.w, p.view_proj);
        }
        EndPrimitive();
        return;
    }
    if (convex) {
        for (uint f = 0u; f < 8u; ++f) {
            vec3 t[3];
            hull_triangle(f, a, b, diag, t[0], t[1], t[2]);
            // A plane triangle faces the eye wherever it is seen from.
            bool front = dot(cross(t[1] - t[0], t[2] - t[0]), t[0] - eye) < 0.0;
            if (front != (folded && eye_inside) || both) {
                for (int k = 0; k < 3; ++k) {
                    emit(t[k], p.view_proj);
                }
                EndPrimitive();
            }
        }
        return;
    }
    for (int axis = 0; axis < 3; ++axis) {
        int u = (axis + 1) % 3;
        int v = (axis + 2) % 3;
        for (int side = 0; side < 2; ++side) {
            vec3 q0 = lo;
            q0[axis] = side == 0 ? lo[axis] : hi[axis];
            vec3 outward = side == 0 ? -axes[axis] : axes[axis];
            vec3 c0 = a[0] + axes * q0;
            bool front = dot(outward, c0 - eye) < 0.0;
            if (front || both) {
                vec3 q = q0;
                // A strip of the face's four corners: (lo, lo), (hi, lo), (lo, hi), (hi, hi).
                for (int k = 0; k < 4; ++k) {
                    q[u] = (k & 1) == 0 ? lo[u] : hi[u];
                    q[v] = (k & 2) == 0 ? lo[v] : hi[v];
                    emit(a[0] + axes * q, p.view_proj);
                }
                EndPrimitive();
            }
        }
    }
}
