// The compute gather of the beams (beam_gather.rs), bounds: over every water vertex with a
// refracted hit, the largest distance (per axis, metres) between the grid preimage
// (water_preimage) of its water point or of its hit and the vertex's rest position, and the
// deepest hit below the mean water height. Every point of a beam is a convex combination of
// its corners' water points and hits, and the preimage keeps convex combinations, so the
// preimage of any point in the beam of a triangle lies within that margin of the triangle's
// rest position: the gather looks up no further. The host zeroes bounds first; the values
// are non-negative floats, whose bits order as unsigned integers. It also writes each
// vertex's two preimages (xy of the water point, zw of the hit; NaN without a hit), from
// which the gather bounds each beam's preimage before building it.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#define BEAMS_OWN_PUSH
#include "generated/shader_types.glsl"
#include "beams.glsl"
#include "beam_gather.glsl"

layout(local_size_x = GATHER_GROUP_SIZE) in;

void main() {
    uint v = gather_index();
    if (v >= pc.vertex_count) {
        return;
    }
    GatherParams g = pc.params.p;
    vec4 hit = pc.refracted.v[v];
    if (!(hit.w > 0.5)) {
        pc.preimages.v[v] = vec4(uintBitsToFloat(0x7FC00000u));
        return;
    }
    vec3 w = pc.water.v[v].position.xyz;
    vec2 rest = grid_rest(g, v);
    vec2 pw = water_preimage(g, w);
    vec2 ph = water_preimage(g, hit.xyz);
    pc.preimages.v[v] = vec4(pw, ph);
    vec2 dw = abs(pw - rest);
    vec2 dh = abs(ph - rest);
    float margin = max(max(dw.x, dw.y), max(dh.x, dh.y));
    float depth = max(g.water.x - hit.y, 0.0);
    // A non-finite value would widen the lookup to the whole grid: such a vertex's beams are
    // skipped by the gather anyway.
    if (margin < 1e30 && depth < 1e30) {
        atomicMax(pc.bounds.u[0], floatBitsToUint(margin));
        atomicMax(pc.bounds.u[1], floatBitsToUint(depth));
    }
}
