// The viewer's wireframe debug views (crates/caustics-frame/src/debug_view.rs), drawn over
// the image debug_view.comp wrote (the beauty, dimmed): one invocation per edge.
//   LINES_WATER: the water mesh's triangles (3 edges each, from the index buffer);
//   LINES_HULLS: each lit water triangle's beam hull as step 1 built it (caps at 0.1 % and
//     99.9 % of the water -> refracted hit segments, as the hulls' geometry shader): the top
//     and bottom caps' edges and the three side rays, 9 per triangle.
// Each edge is clipped to the camera's near plane, projected with the camera basis and
// stepped pixel by pixel (at most MAX_STEPS); lines are drawn over everything (no depth
// test), edges shared by two triangles twice, in the same colour.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "denoise.glsl"
#include "generated/shader_types.glsl"
#include "generated/frame.glsl"

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer LineIndices {
    uint u[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer LineWater {
    WaterVertex v[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) buffer LineImage {
    vec4 v[];
};

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer DebugFloats {
    float f[];
};

layout(local_size_x = 64) in;

layout(push_constant) uniform Push { DEBUG_LINES_PUSH } pc;

#define MAX_STEPS 4096u
#define BEAM_TOP 0.001
#define BEAM_BOTTOM 0.999

// Screen position (pixels) and depth along forward of world point p (right and up are the
// camera's, divided by the half-angles' tangents).
vec3 project(vec3 p) {
    vec3 d = p - pc.origin.xyz;
    float z = dot(d, pc.forward.xyz);
    float x = dot(d, pc.right.xyz) / z;
    float y = dot(d, pc.up.xyz) / z;
    return vec3((x + 1.0) * 0.5 * float(pc.width), (1.0 - y) * 0.5 * float(pc.height), z);
}

void draw(vec3 a, vec3 b, vec3 colour) {
    const float near = 1e-3;
    float za = dot(a - pc.origin.xyz, pc.forward.xyz);
    float zb = dot(b - pc.origin.xyz, pc.forward.xyz);
    if (za < near && zb < near) {
        return;
    }
    // Clip the part behind the near plane.
    if (za < near) {
        a = mix(a, b, (near - za) / (zb - za));
    } else if (zb < near) {
        b = mix(a, b, (near - za) / (zb - za));
    }
    vec2 p = project(a).xy;
    vec2 q = project(b).xy;
    if (any(isnan(vec4(p, q))) || any(isinf(vec4(p, q)))) {
        return;
    }
    // Only the part of the segment over the image (padded by a pixel).
    vec2 lo = vec2(-1.0);
    vec2 hi = vec2(pc.width, pc.height) + 1.0;
    vec2 d = q - p;
    float s0 = 0.0;
    float s1 = 1.0;
    for (int k = 0; k < 2; ++k) {
        if (abs(d[k]) < 1e-9) {
            if (p[k] < lo[k] || p[k] > hi[k]) {
                return;
            }
        } else {
            float ta = (lo[k] - p[k]) / d[k];
            float tb = (hi[k] - p[k]) / d[k];
            s0 = max(s0, min(ta, tb));
            s1 = min(s1, max(ta, tb));
        }
    }
    if (s1 < s0) {
        return;
    }
    vec2 from = p + s0 * d;
    vec2 to = p + s1 * d;
    uint steps = min(uint(ceil(max(abs(to.x - from.x), abs(to.y - from.y)))) + 1u, MAX_STEPS);
    for (uint s = 0u; s < steps; ++s) {
        vec2 x = mix(from, to, steps > 1u ? float(s) / float(steps - 1u) : 0.0);
        ivec2 px = ivec2(floor(x));
        if (px.x >= 0 && px.y >= 0 && px.x < int(pc.width) && px.y < int(pc.height)) {
            pc.dst.v[uint(px.x) + pc.width * uint(px.y)] = vec4(colour, 1.0);
        }
    }
}

void main() {
    uint e = gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * 64u;
    if (pc.mode == LINES_WATER) {
        if (e >= 3u * pc.triangle_count) {
            return;
        }
        uint t = e / 3u;
        uint k = e % 3u;
        uint i = pc.indices.u[3u * t + k];
        uint j = pc.indices.u[3u * t + (k + 1u) % 3u];
        if (i >= pc.vertex_count || j >= pc.vertex_count) {
            return;
        }
        draw(pc.water.v[i].position.xyz, pc.water.v[j].position.xyz, vec3(0.85, 0.95, 1.0));
        return;
    }
    if (e >= 9u * pc.triangle_count) {
        return;
    }
    uint t = e / 9u;
    uint k = e % 9u;
    if (!(pc.ratios.f[t] > pc.threshold)) {
        return;
    }
    vec3 a[3];
    vec3 b[3];
    for (uint c = 0u; c < 3u; ++c) {
        uint i = pc.indices.u[3u * t + c];
        if (i >= pc.vertex_count) {
            return;
        }
        vec4 hit = pc.refracted.v[i];
        if (!(hit.w > 0.5)) {
            return;
        }
        vec3 w = pc.water.v[i].position.xyz;
        a[c] = w + BEAM_TOP * (hit.xyz - w);
        b[c] = w + BEAM_BOTTOM * (hit.xyz - w);
    }
    uint c = k % 3u;
    uint n = (c + 1u) % 3u;
    if (k < 3u) {
        draw(a[c], a[n], vec3(1.0, 0.85, 0.3));
    } else if (k < 6u) {
        draw(b[c], b[n], vec3(1.0, 0.45, 0.1));
    } else {
        draw(a[c], b[c], vec3(0.95, 0.6, 0.2));
    }
}
