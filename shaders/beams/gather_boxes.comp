// The compute gather of the beams (beam_gather.rs), beam records: per water triangle, the
// beam its rays chord (BeamRecord: what beam_radiance needs of it, built as the geometry
// shader builds it, so that no ray rebuilds it from the corners), and the box in
// the water grid's plane that holds the preimage (water_preimage) of every point of its
// beam: the box of its corners' water points' and hits' preimages (gather_bounds.comp wrote
// them per vertex; the preimage keeps convex combinations), widened by 5 % of a cell for the
// slivers where the chord's cross-sections reach past the corners near tilted caps. A
// triangle that sends no beam (a compression ratio at or below the threshold, a corner
// without a hit or out of range, no light, no length) gets an empty box (lo > hi) and nothing
// else. The gather tests a ray's preimage segment against the box, then the ray against the
// sphere, before it loads the rest of the record.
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
    BeamParams p = g.beam;
    BeamRecord rec;
    rec.preimage_box = vec4(1e30, 1e30, -1e30, -1e30);
    float r = pc.ratios.f[tri];
    if (!(r > max(pc.threshold, 0.0))) {
        pc.boxes.v[tri].preimage_box = rec.preimage_box;
        return;
    }
    vec2 lo = vec2(1e30);
    vec2 hi = vec2(-1e30);
    vec3 w[3];
    vec3 a[3];
    vec3 b[3];
    float transmittance = 0.0;
    for (int k = 0; k < 3; ++k) {
        uint i = pc.indices.u[3u * tri + uint(k)];
        if (i >= pc.vertex_count) {
            pc.boxes.v[tri].preimage_box = rec.preimage_box;
            return;
        }
        vec4 pre = pc.preimages.v[i];
        vec4 hit = pc.refracted.v[i];
        w[k] = pc.water.v[i].position.xyz;
        vec3 seg = hit.xyz - w[k];
        a[k] = w[k] + BEAM_TOP * seg;
        b[k] = w[k] + BEAM_BOTTOM * seg;
        if (any(isnan(pre)) || !(hit.w > 0.5) || any(isnan(a[k])) || any(isinf(a[k]))
            || any(isnan(b[k])) || any(isinf(b[k]))) {
            pc.boxes.v[tri].preimage_box = rec.preimage_box;
            return;
        }
        lo = min(lo, min(pre.xy, pre.zw));
        hi = max(hi, max(pre.xy, pre.zw));
        transmittance += pc.records.v[i].transmittance / 3.0;
    }
    vec3 et;
    float water_area;
    if (!beam_light(p, w, transmittance, et, water_area)) {
        pc.boxes.v[tri].preimage_box = rec.preimage_box;
        return;
    }
    BeamShape shape = beam_shape(a, b);
    BeamFrame f = beam_frame(a, b, shape);
    if (!(shape.along > 0.0) || !f.valid) {
        pc.boxes.v[tri].preimage_box = rec.preimage_box;
        return;
    }
    // The integrand's parts that do not depend on the ray (beam_integrand).
    BeamIntegrand integrand = beam_integrand(shape, vec3(0.0), et, water_area,
                                             (pc.flags & BEAM_IGNORE_COMPRESSION) != 0u);
    vec2 slack = vec2(0.05 * max(g.grid.z, g.grid.w));
    rec.preimage_box = vec4(lo - slack, hi + slack);
    rec.sphere = vec4(f.mid, f.r2);
    rec.top0 = vec4(a[0], f.u_lo);
    rec.top1 = vec4(a[1], f.u_hi);
    rec.top2 = vec4(a[2], shape.along);
    rec.direction = vec4(shape.d, shape.mean_length);
    rec.top_centroid = vec4(shape.ca, 0.0);
    rec.top_normal = vec4(f.n_top, 0.0);
    rec.bottom_normal = vec4(f.n_bottom, 0.0);
    rec.unit_direction = vec4(f.d_unit, 0.0);
    rec.bottom_corner = vec4(f.b0, 0.0);
    rec.edge0 = vec4(f.e[0], 0.0);
    rec.edge1 = vec4(f.e[1], 0.0);
    rec.edge2 = vec4(f.e[2], 0.0);
    rec.section = vec4(integrand.section, 0.0);
    rec.light = vec4(integrand.et, 0.0);
    pc.boxes.v[tri] = rec;
}
