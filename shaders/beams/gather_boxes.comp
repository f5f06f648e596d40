// The compute gather of the beams (beam_gather.rs), boxes: per water triangle, the box in
// the water grid's plane that holds the preimage (water_preimage) of every point of its
// beam: the box of its corners' water points' and hits' preimages (gather_bounds.comp wrote
// them per vertex; the preimage keeps convex combinations), widened by 5 % of a cell for the
// slivers where the chord's cross-sections reach past the corners near tilted caps. A
// triangle that sends no beam (a compression ratio at or below the threshold, a corner
// without a hit or out of range) gets an empty box (lo > hi). The gather tests a ray's
// preimage segment against this one box before it builds the beam, one load instead of the
// corners' six.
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
    uint tri = gather_index();
    if (tri >= pc.triangle_count) {
        return;
    }
    GatherParams g = pc.params.p;
    vec4 empty = vec4(1e30, 1e30, -1e30, -1e30);
    float r = pc.ratios.f[tri];
    if (!(r > max(pc.threshold, 0.0))) {
        pc.boxes.v[tri] = empty;
        return;
    }
    vec2 lo = vec2(1e30);
    vec2 hi = vec2(-1e30);
    for (int k = 0; k < 3; ++k) {
        uint i = pc.indices.u[3u * tri + uint(k)];
        if (i >= pc.vertex_count) {
            pc.boxes.v[tri] = empty;
            return;
        }
        vec4 pre = pc.preimages.v[i];
        if (any(isnan(pre))) {
            pc.boxes.v[tri] = empty;
            return;
        }
        lo = min(lo, min(pre.xy, pre.zw));
        hi = max(hi, max(pre.xy, pre.zw));
    }
    vec2 slack = vec2(0.05 * max(g.grid.z, g.grid.w));
    pc.boxes.v[tri] = vec4(lo - slack, hi + slack);
}
