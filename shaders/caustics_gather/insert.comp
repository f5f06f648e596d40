// World-space caustics gather, part 1 (crates/caustics-raster/src/caustics_gather.rs): every
// hit record of one caustics map becomes a photon (position, the flux it carries as the
// splat computes it, the normal facing the light, and its footprint radius from the
// positions its neighbouring texels hit, the map's ray differentials) and is pushed onto the
// list of its hash bucket.
//
// Inputs (push constants): the map's records, the per-map parameters (caustics_flux.glsl),
// the rays' origins (the caustics map's positions, or with FLAG_BOUNCE the parent records),
// the table. Output: photons[2 (base + i)] and [2 (base + i) + 1], heads, next.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "caustics_flux.glsl"
#include "photons.glsl"
#include "generated/caustics_gather.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { INSERT_PUSH } pc;

// The position record j hit, when it hit instance `instance`.
bool neighbour(uint j, uint instance, vec3 p, out vec3 d) {
    CausticsMapHit n = pc.records.h[j];
    d = n.position - p;
    return n.status == STATUS_HIT && n.instance == instance;
}

void main() {
    uint i = workload_index();
    SplatMapParams m = pc.params.m[pc.map];
    if (i >= m.texels * m.channels) {
        return;
    }
    CausticsMapHit h = pc.records.h[i];
    if (h.status != STATUS_HIT) {
        return;
    }
    vec3 flux = record_flux(m, i, h);
    if (m.channels == 3u) {
        uint c = i / m.texels;
        flux = vec3(c == 0u ? flux.r : 0.0, c == 1u ? flux.g : 0.0, c == 2u ? flux.b : 0.0);
    }
    if (!(max(flux.r, max(flux.g, flux.b)) > 0.0)) {
        return;
    }
    uint t = i % m.texels;
    uint block = i - t;
    uint x = t % pc.side;
    uint y = t / pc.side;
    vec3 dx;
    vec3 dy;
    bool has_x = x + 1u < pc.side && neighbour(i + 1u, h.instance, h.position, dx);
    if (!has_x && x > 0u) {
        has_x = neighbour(i - 1u, h.instance, h.position, dx);
    }
    bool has_y = y + 1u < pc.side && neighbour(i + pc.side, h.instance, h.position, dy);
    if (!has_y && y > 0u) {
        has_y = neighbour(i - pc.side, h.instance, h.position, dy);
    }
    vec3 origin = (m.flags & FLAG_BOUNCE) != 0u ? m.parents.h[i].position
                                                : pc.origins.v[t].xyz;
    vec3 n = normalize(h.normal);
    if (dot(n, h.position - origin) > 0.0) {
        n = -n;
    }
    // The photon's footprint: the parallelogram its neighbours' hits span, in its tangent
    // frame, its kernel the ellipse of footprint_radius times it (an isotropic kernel as wide
    // as the shorter side leaves the rows of a stretched lattice apart, stripes; one as wide
    // as the longer blurs a caustic line across), R the ellipse's widest reach, at most a
    // coarse cell (the footprint scaled down to fit). A photon without both neighbours on its
    // surface (an edge of the lit region) spreads over the disk of a fine cell.
    float r = pc.cell;
    vec4 uv = vec4(0.0);
    if (has_x && has_y) {
        vec3 t1;
        vec3 t2;
        photon_basis(n, t1, t2);
        uv = vec4(dot(dx, t1), dot(dx, t2), dot(dy, t1), dot(dy, t2));
        // The ellipse's longer semi-axis: c times the larger singular value of (u v).
        float uu = dot(uv.xy, uv.xy);
        float vv = dot(uv.zw, uv.zw);
        float uw = dot(uv.xy, uv.zw);
        float tr = uu + vv;
        float det = uu * vv - uw * uw;
        r = pc.footprint_radius * sqrt(0.5 * (tr + sqrt(max(tr * tr - 4.0 * det, 0.0))));
        if (r > pc.coarse_cell) {
            uv *= pc.coarse_cell / r;
            r = pc.coarse_cell;
        }
    }
    uint slot = pc.base + i;
    pc.photons.v[3u * slot] = vec4(h.position, r);
    pc.photons.v[3u * slot + 1u] = vec4(flux, uintBitsToFloat(packSnorm2x16(photon_oct_encode(n))));
    pc.photons.v[3u * slot + 2u] = uv;
    uint level = photon_level(r, pc.cell);
    float cell = pc.cell * float(1u << level);
    uint b = photon_bucket(photon_cell(h.position, cell), level, pc.table_mask);
    uint old = atomicExchange(pc.heads.u[b], slot);
    pc.next.u[slot] = old;
}
