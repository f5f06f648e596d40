// Step 5 of the method (beams.rs): the beam of one tessellated water triangle as the closed
// 8-triangle hull of caustics_core::beam::beam_hull (outward winding, convex split of the
// side quads). Top cap at 0.1 % and bottom cap at 99.9 % of each corner's water->hit segment.
// Every output vertex carries the oriented caps (flat), the face index and split bits, the
// beam's E * T and the light-perpendicular area of its water triangle (its flux is their
// product), and its world position. A spot lights the triangle from its position: E = I / r^2
// and the area perpendicular to the direction from the spot to the triangle's centroid at
// distance r (so the flux is I * solid angle * T); a centroid outside the cone emits nothing.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "shader_types.glsl"
#include "beams.glsl"

layout(triangles) in;
layout(triangle_strip, max_vertices = 24) out;

layout(location = 0) in vec3 e_water[];
layout(location = 1) in vec3 e_hit[];
layout(location = 2) in float e_transmittance[];

layout(location = 0) flat out vec3 g_top[3];
layout(location = 3) flat out vec3 g_bottom[3];
layout(location = 6) flat out vec3 g_et;
layout(location = 7) flat out float g_water_area;
layout(location = 8) flat out uint g_face;
layout(location = 9) out vec3 g_world;

float signed_volume(vec3 a[3], vec3 b[3], uint diag) {
    vec3 o = (a[0] + a[1] + a[2] + b[0] + b[1] + b[2]) / 6.0;
    float v = 0.0;
    for (uint f = 0u; f < 8u; ++f) {
        vec3 t0, t1, t2;
        hull_triangle(f, a, b, diag, t0, t1, t2);
        v += dot(t0 - o, cross(t1 - o, t2 - o));
    }
    return v / 6.0;
}

void main() {
    atomicAdd(pc.counters.u[0], 1u);
    BeamParams p = pc.params.p;
    vec3 a[3];
    vec3 b[3];
    for (int k = 0; k < 3; ++k) {
        vec3 seg = e_hit[k] - e_water[k];
        a[k] = e_water[k] + BEAM_TOP * seg;
        b[k] = e_water[k] + BEAM_BOTTOM * seg;
        if (any(isnan(a[k])) || any(isinf(a[k])) || any(isnan(b[k])) || any(isinf(b[k]))) {
            return;
        }
    }
    // Orient as beam_hull does: the hull in the given order (every quad split along ai-bj)
    // must enclose a positive volume, else the corner order is reversed.
    if (signed_volume(a, b, 7u) < 0.0) {
        vec3 t = a[1]; a[1] = a[2]; a[2] = t;
        t = b[1]; b[1] = b[2]; b[2] = t;
    }
    uint diag = 0u;
    for (uint i = 0u; i < 3u; ++i) {
        uint j = (i + 1u) % 3u;
        if (dot(cross(b[i] - a[i], b[j] - a[i]), a[j] - a[i]) <= 0.0) {
            diag |= 1u << i;
        }
    }
    vec3 wn = cross(e_water[1] - e_water[0], e_water[2] - e_water[0]);
    vec3 light_dir = p.light_dir.xyz;
    vec3 e = p.irradiance.rgb;
    if (p.light_position.w > 0.5) {
        vec3 to_centroid = (e_water[0] + e_water[1] + e_water[2]) / 3.0 - p.light_position.xyz;
        float r2 = dot(to_centroid, to_centroid);
        light_dir = to_centroid * inversesqrt(r2);
        if (!(r2 > 0.0) || !(dot(light_dir, p.light_dir.xyz) >= p.light_dir.w)) {
            return;
        }
        e /= r2;
    }
    float water_area = 0.5 * abs(dot(wn, light_dir));
    float transmittance = (e_transmittance[0] + e_transmittance[1] + e_transmittance[2]) / 3.0;
    if (!(water_area > 0.0) || !(transmittance > 0.0)) {
        return;
    }
    atomicAdd(pc.counters.u[1], 1u);
    vec3 et = e * transmittance;
    for (uint f = 0u; f < 8u; ++f) {
        vec3 t[3];
        hull_triangle(f, a, b, diag, t[0], t[1], t[2]);
        for (int k = 0; k < 3; ++k) {
            g_top = a;
            g_bottom = b;
            g_et = et;
            g_water_area = water_area;
            g_face = f | (diag << 4u);
            g_world = t[k];
            gl_Position = p.view_proj * vec4(t[k], 1.0);
            EmitVertex();
        }
        EndPrimitive();
    }
}
