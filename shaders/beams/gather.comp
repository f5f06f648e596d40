// The compute gather of the beams (beam_gather.rs): the in-scattered radiance a camera
// above the water sees through the surface, per pixel along its refracted ray.
//
// Per pixel whose camera ray met the water first (the G-buffer's water_hit): the ray
// refracted at the water point W (the normal recovered from the mirror direction the
// G-buffer wrote, the refraction at 1 / IOR) runs to the surface the pixel sees, or to the
// deepest refracted hit. Its preimage on the water grid (water_preimage: a segment), widened
// by the margin gather_bounds.comp measured, gives the grid cells whose beams it can cross,
// row by row. Each such water triangle's beam is built as the geometry shader builds it
// (caps at 0.1 % and 99.9 % of the water->hit segments, lit by the sun or from the spot's
// position) and the ray's chord through it found as beam.frag finds the eye ray's
// (beam_radiance: the volume its rays sweep, past a focus as well as before it); each beam
// is met once, so every chord counts once. The chord adds, by the midpoint rule on up to
// sizes.y equal steps per interval,
//   sigma_s * p_HG(d . -v) * E_beam(M) * exp(-sigma_t (l_light(M) + |M - W|)) * h
// with the same E_beam and l_light as beam.frag, but only the in-water part |M - W| of the
// eye path attenuating. The sum is weighted by the Fresnel transmittance of the camera ray,
// (1 - R) (n_air / n_water)^2, as the reference's camera paths weight a refracted branch.
//
// With GATHER_MIRROR (a camera in the water) the ray is the camera ray reflected at W, the
// water point seen from below: the main branch where total internal reflection holds,
// else the Fresnel-reflected one; it ends at that branch's surface (the shade points), and
// the sum is weighted by R (1 under total internal reflection) and exp(-sigma_t |W - eye|).
// A nonzero `base` is added to every pixel's result (the hulls' straight part).
//
// With GATHER_STRAIGHT (a camera in the water, without the hulls) the eye ray itself is
// gathered too: from the eye along the pixel's direction (the camera basis in the
// parameters) to the water surface it meets from below or the surface it sees (the shade
// points' main one), attenuated from the eye, unweighted; with GATHER_MIRROR as well, the
// mirror branch adds to it, so that one pass makes a camera in the water's whole layer.
//
// With GATHER_SPARSE the pass runs over one pixel per 2x2 block, pixel (2x, 2y), and writes
// its branch's unweighted sum to the sample buffer (GatherParams.sparse), and with
// GATHER_STRAIGHT its straight eye ray's after all those; the GATHER_FILL pass after it
// gives each pixel, per part, the mean of the samples of the blocks around it (one, two or
// four, with the same weights on a pixel's own and its neighbours') where each sample's
// ray runs like the pixel's and their sums agree (fill_from_samples), and weights the branch
// by the pixel's own Fresnel factor; a part whose samples disagree it lists (the regather
// list, GatherParams.regather), and the GATHER_REGATHER pass after it gathers each listed
// part, one thread per entry, and adds it to what the fill wrote. So the pixels that must
// be gathered run side by side rather than each holding up the filled pixels around it. Under dispersion
// each channel's pass has its own sparse pass before it, and the spread is that channel's.
//
// Under dispersion the host dispatches this once per channel (push constant `channel`), each
// pass with that channel's refracted mesh, bounds, preimages and parameters (the camera ray
// refracted with the channel's IOR, the lookup's flat-water map with the light's), and each
// keeps only its channel, added to the earlier passes' (GATHER_ALL_CHANNELS otherwise).
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#define BEAMS_OWN_PUSH
#include "generated/shader_types.glsl"
#include "beams.glsl"
#include "beam_gather.glsl"

layout(local_size_x = GATHER_GROUP_SIZE) in;

// The radiance the beam of water triangle `tri` adds along eye + v t, t in [0, t_end]
// (eye the water point W); w counts the chords. The beam is the record gather_boxes.comp
// built (BeamRecord).
//
// Triangles whose compression ratio is at or below the threshold send no beam (their box is
// empty). The chord is that of beam_radiance (beams.glsl), the volume the beam's rays sweep, past a
// focus (where they cross) as well as before it, as beam.frag has it; at a focus the
// cross-section vanishes and 1 / section is not integrable along a ray (linear
// interpolation focuses a beam onto a line, where real foci spread), so the compression
// ratio is capped at water.z, as the seed demo caps its beams' intensity.
vec4 beam_chord(GatherParams g, uint tri, vec3 eye, vec3 v, float t_end, vec2 q0, vec2 q1) {
    BeamParams p = g.beam;
    // Quick rejection: the beam's preimage lies in the box of its corners' preimages (the
    // preimage keeps convex combinations), widened for the slivers near tilted caps
    // (gather_boxes.comp; empty for a triangle that sends no beam); a ray whose preimage
    // segment q0 -> q1 misses the box misses the beam.
    vec4 box = pc.boxes.v[tri].preimage_box;
    vec2 lo = box.xy;
    vec2 hi = box.zw;
    if (any(greaterThan(lo, hi))) {
        return vec4(0.0);
    }
    {
        vec2 dq = q1 - q0;
        float s0 = 0.0;
        float s1 = 1.0;
        for (int k = 0; k < 2; ++k) {
            if (abs(dq[k]) < 1e-12) {
                if (q0[k] < lo[k] || q0[k] > hi[k]) {
                    return vec4(0.0);
                }
            } else {
                float sa = (lo[k] - q0[k]) / dq[k];
                float sb = (hi[k] - q0[k]) / dq[k];
                s0 = max(s0, min(sa, sb));
                s1 = min(s1, max(sa, sb));
            }
        }
        if (s1 < s0) {
            return vec4(0.0);
        }
    }
    // Then the corners' bounding sphere, as beam_radiance_framed tests it first.
    vec4 sphere = pc.boxes.v[tri].sphere;
    {
        float tm = dot(sphere.xyz - eye, v);
        vec3 off = eye + v * tm - sphere.xyz;
        if (!(sphere.w * 1.0001 - dot(off, off) > 0.0)) {
            return vec4(0.0);
        }
    }
    BeamRecord r = pc.boxes.v[tri];
    vec3 a[3] = vec3[3](r.top0.xyz, r.top1.xyz, r.top2.xyz);
    BeamFrame f;
    f.mid = r.sphere.xyz;
    f.r2 = r.sphere.w;
    f.u_lo = r.top0.w;
    f.u_hi = r.top1.w;
    f.n_top = r.top_normal.xyz;
    f.n_bottom = r.bottom_normal.xyz;
    f.d_unit = r.unit_direction.xyz;
    f.b0 = r.bottom_corner.xyz;
    f.e = vec3[3](r.edge0.xyz, r.edge1.xyz, r.edge2.xyz);
    f.valid = true;
    BeamIntegrand integrand;
    integrand.d = r.direction.xyz;
    integrand.along = r.top2.w;
    integrand.u_eye = dot(eye - r.top_centroid.xyz, integrand.d);
    integrand.mean_length = r.direction.w;
    integrand.section = r.section.xyz;
    integrand.et = r.light.xyz;
    return beam_radiance_framed(a, f, r.top_centroid.xyz, integrand, p, eye, v, t_end,
                                g.sizes.y, g.water.z);
}

// The radiance of every beam the segment start + v t, t in [0, t_end], crosses (rgb; w the
// chords added): the water grid's cells along the segment's preimage, widened by the
// margin, row by row, each cell's two beams chorded. The segment stops at the deepest beam.
vec4 gather_segment(GatherParams g, vec3 start, vec3 v, float t_end) {
    float floor_y = g.water.x - uintBitsToFloat(pc.bounds.u[1]);
    if (v.y < 0.0) {
        t_end = min(t_end, max(start.y - floor_y, 0.0) / -v.y);
    }
    float margin = uintBitsToFloat(pc.bounds.u[0]) + 0.05 * max(g.grid.z, g.grid.w);
    vec2 q0 = water_preimage(g, start);
    vec2 q1 = water_preimage(g, start + v * t_end);
    int cells = int(g.sizes.x) - 1;
    vec2 origin = g.grid.xy;
    vec2 cell = g.grid.zw;
    vec4 sum = vec4(0.0);
    if (!(t_end > 0.0) || cells <= 0 || any(isnan(vec4(q0, q1)))) {
        return sum;
    }
    float zlo = min(q0.y, q1.y) - margin;
    float zhi = max(q0.y, q1.y) + margin;
    int j0 = max(int(floor((zlo - origin.y) / cell.y)), 0);
    int j1 = min(int(floor((zhi - origin.y) / cell.y)), cells - 1);
    for (int j = j0; j <= j1; ++j) {
        // The segment's x range inside row j's slab, widened by the margin.
        float za = origin.y + float(j) * cell.y - margin;
        float zb = za + cell.y + 2.0 * margin;
        float s0 = 0.0;
        float s1 = 1.0;
        float dz = q1.y - q0.y;
        if (abs(dz) > 1e-12) {
            float sa = (za - q0.y) / dz;
            float sb = (zb - q0.y) / dz;
            s0 = max(s0, min(sa, sb));
            s1 = min(s1, max(sa, sb));
        } else if (q0.y < za || q0.y > zb) {
            continue;
        }
        if (s1 < s0) {
            continue;
        }
        float xa = mix(q0.x, q1.x, s0);
        float xb = mix(q0.x, q1.x, s1);
        float xlo = min(xa, xb) - margin;
        float xhi = max(xa, xb) + margin;
        int i0 = max(int(floor((xlo - origin.x) / cell.x)), 0);
        int i1 = min(int(floor((xhi - origin.x) / cell.x)), cells - 1);
        for (int c = i0; c <= i1; ++c) {
            uint cell_index = uint(c + cells * j);
            for (uint t = 0u; t < 2u; ++t) {
                uint tri = 2u * cell_index + t;
                if (tri < pc.triangle_count) {
                    sum += beam_chord(g, tri, start, v, t_end, q0, q1);
                }
            }
        }
    }
    return sum;
}

// The refracted or mirror branch of pixel i from its water point W (see the header):
// whether the ray crossed there, the segment W + v t, t in [0, t_end], and the weight of its
// sum; tir where total internal reflection made the mirror ray the main branch.
struct Branch {
    bool crossed;
    bool tir;
    vec3 start;
    vec3 v;
    float t_end;
    vec3 weight;
};

Branch pixel_branch(GatherParams g, uint i) {
    vec4 water_hit = pc.water_hit.v[i];
    vec4 mirror = pc.water_hit.v[pc.count + i];
    vec3 eye = g.beam.camera.xyz;
    vec3 wp = water_hit.xyz;
    bool met_water = mirror.w == 1.0;
    Branch b = Branch(false, false, wp, vec3(0.0), 0.0, vec3(0.0));
    vec3 dir = normalize(wp - eye);
    // The mirror direction is dir - 2 (dir . n) n, so n is along it minus dir.
    vec3 n = normalize(mirror.xyz - dir);
    float eta = g.water.y;
    float cos_i = -dot(dir, n);
    bool mirror_branch = (pc.flags & GATHER_MIRROR) != 0u;
    bool refracted_branch = (pc.flags & (GATHER_MIRROR | GATHER_STRAIGHT)) == 0u;
    // Refracted (a camera above): from air into the water at n_air / n_water. Mirror (a
    // camera in the water): the reflected ray, which total internal reflection makes the
    // main branch where the ray out of the water (n_water / n_air) does not exist.
    float eta_out = mirror_branch ? 1.0 / eta : eta;
    float k = 1.0 - eta_out * eta_out * (1.0 - cos_i * cos_i);
    bool valid = met_water && cos_i > 0.0 && all(equal(isnan(n), bvec3(false)));
    b.crossed = valid && (mirror_branch || (refracted_branch && k >= 0.0));
    if (!b.crossed) {
        return b;
    }
    b.tir = k < 0.0;
    b.v = mirror_branch ? normalize(mirror.xyz)
                        : normalize(eta * dir + (eta * cos_i - sqrt(k)) * n);
    // To the surface the pixel sees, and no deeper than the deepest beam.
    b.t_end = 1e4;
    if (mirror_branch) {
        vec4 surface = pc.position_depth.v[b.tir ? i : pc.count + i];
        if (surface.w > 0.5) {
            b.t_end = max(dot(surface.xyz - wp, b.v), 0.0);
        }
    } else {
        vec4 surface = pc.position_depth.v[i];
        if (surface.w > 0.0 && surface.w < 1e30) {
            b.t_end = max(dot(surface.xyz - wp, b.v), 0.0);
        }
    }
    // Refracted: the Fresnel transmittance (1 - R) (n_air / n_water)^2. Mirror: R (1 under
    // total internal reflection) and the extinction from the eye to W, which the chords
    // (attenuated from W on) leave out.
    b.weight = mirror_branch
        ? (b.tir ? 1.0 : water_hit.w) * exp(-g.beam.sigma_t.rgb * length(wp - eye))
        : vec3((1.0 - water_hit.w) * eta * eta);
    return b;
}

// GATHER_FILL: the largest spread of the samples' sums (over the brightest) that a pixel is
// interpolated across.
#define SAMPLE_SPREAD 0.1

// GATHER_FILL: whether the branch of a sample's pixel `o` runs like pixel i's `b` (both
// crossed, the same side of total internal reflection, directions within 2.6 degrees, ends
// and water points within 3 % of the path), so that its sum stands in for i's.
bool alike(GatherParams g, Branch b, uint o) {
    Branch c = pixel_branch(g, o);
    float scale = 0.03 * (length(b.start - g.beam.camera.xyz) + b.t_end);
    return c.crossed && c.tir == b.tir && dot(c.v, b.v) > 0.99
        && abs(c.t_end - b.t_end) <= scale && distance(c.start, b.start) <= scale;
}

// GATHER_STRAIGHT: the eye ray of a camera in the water itself, from the eye along pixel
// i's direction to the water surface it meets from below, or to the surface it sees.
struct Straight {
    bool met_water;
    vec3 d;
    float t_end;
};

Straight pixel_straight(GatherParams g, uint i) {
    uint width = g.sizes.z;
    vec3 eye = g.beam.camera.xyz;
    vec2 ndc = vec2(2.0 * (float(i % width) + 0.5) / float(width) - 1.0,
                    1.0 - 2.0 * (float(i / width) + 0.5) / float(g.sizes.w));
    Straight s;
    s.d = normalize(g.view_forward.xyz + ndc.x * g.view_right.xyz + ndc.y * g.view_up.xyz);
    s.met_water = pc.water_hit.v[pc.count + i].w == 1.0;
    s.t_end = 1e4;
    if (s.met_water) {
        s.t_end = max(dot(pc.water_hit.v[i].xyz - eye, s.d), 0.0);
    } else {
        vec4 surface = pc.position_depth.v[i];
        if (surface.w > 0.5) {
            s.t_end = max(dot(surface.xyz - eye, s.d), 0.0);
        }
    }
    return s;
}

// GATHER_FILL: the samples of the 2x2 blocks around pixel i (itself where it is one; two
// along an even row or column, else four) of one part (PART_BRANCH: the refracted or mirror
// branch `b`; PART_STRAIGHT: the straight eye ray `s`, stored after the branch's samples),
// averaged into `sum` where every sample's ray runs like the pixel's and their sums lie
// within SAMPLE_SPREAD of the brightest; false (an edge, a shaft) where the pixel must be
// gathered itself.
#define PART_BRANCH 0u
#define PART_STRAIGHT 1u

bool fill_from_samples(GatherParams g, uint i, uint part, Branch b, Straight s, out vec4 sum) {
    uint width = g.sizes.z;
    uint height = g.sizes.w;
    uint x = i % width;
    uint y = i / width;
    uint sw = g.sparse.z;
    uint sh = g.sparse.w;
    uint x0 = x / 2u;
    uint y0 = y / 2u;
    uint x1 = min(x0 + (x & 1u), sw - 1u);
    uint y1 = min(y0 + (y & 1u), sh - 1u);
    Vec4Rw samples = Vec4Rw(packUint2x32(g.sparse.xy));
    uint offset = part == PART_STRAIGHT ? sw * sh : 0u;
    sum = vec4(0.0);
    float lo = 1e38;
    float hi = 0.0;
    for (uint k = 0u; k < 4u; ++k) {
        uint sx = (k & 1u) == 0u ? x0 : x1;
        uint sy = (k & 2u) == 0u ? y0 : y1;
        uint o = min(2u * sx, width - 1u) + width * min(2u * sy, height - 1u);
        if (part == PART_BRANCH) {
            if (!alike(g, b, o)) {
                return false;
            }
        } else {
            Straight c = pixel_straight(g, o);
            if (c.met_water != s.met_water || abs(c.t_end - s.t_end) > 0.03 * s.t_end) {
                return false;
            }
        }
        vec4 sample_sum = samples.v[offset + sx + sw * sy];
        // A pass of one channel keeps only that channel of its sums.
        float level = pc.channel < GATHER_ALL_CHANNELS
            ? sample_sum[pc.channel]
            : sample_sum.r + sample_sum.g + sample_sum.b;
        lo = min(lo, level);
        hi = max(hi, level);
        sum += 0.25 * sample_sum;
    }
    return hi - lo <= SAMPLE_SPREAD * hi;
}

void main() {
    uint i = gather_index();
    GatherParams g = pc.params.p;
    uint width = g.sizes.z;
    uint height = g.sizes.w;
    vec3 eye = g.beam.camera.xyz;
    bool straight = (pc.flags & GATHER_STRAIGHT) != 0u;
    if ((pc.flags & GATHER_SPARSE) != 0u) {
        // One sample per 2x2 block, pixel (2x, 2y): its branch's unweighted sum, and after
        // all those (GATHER_STRAIGHT) its straight eye ray's, for GATHER_FILL.
        uint sw = g.sparse.z;
        uint n = sw * g.sparse.w;
        if (i >= n) {
            return;
        }
        uint o = min(2u * (i % sw), width - 1u) + width * min(2u * (i / sw), height - 1u);
        Vec4Rw samples = Vec4Rw(packUint2x32(g.sparse.xy));
        Branch b = pixel_branch(g, o);
        samples.v[i] = b.crossed ? gather_segment(g, b.start, b.v, b.t_end) : vec4(0.0);
        if (straight) {
            Straight s = pixel_straight(g, o);
            samples.v[n + i] = gather_segment(g, eye, s.d, s.t_end);
        }
        return;
    }
    bool fill = (pc.flags & GATHER_FILL) != 0u;
    bool regather = (pc.flags & GATHER_REGATHER) != 0u;
    UintArray list = UintArray(packUint2x32(g.regather.xy));
    uint counter = pc.channel < GATHER_ALL_CHANNELS ? pc.channel : 0u;
    uint parts = REGATHER_STRAIGHT | REGATHER_BRANCH;
    if (regather) {
        // Entry i of the list the fill pass wrote: a pixel and the parts it left.
        if (i >= list.u[counter]) {
            return;
        }
        uint entry = list.u[REGATHER_HEADER + i];
        i = entry & 0x3FFFFFFFu;
        parts = entry >> 30;
    } else if (i >= pc.count) {
        return;
    }
    vec4 result = vec4(0.0);
    uint left = 0u;
    float twice = (pc.flags & BEAM_BLEND_BACK_FACES) != 0u ? 2.0 : 1.0;
    Branch b = pixel_branch(g, i);
    if (straight && (parts & REGATHER_STRAIGHT) != 0u) {
        // The eye ray of a camera in the water itself, attenuated from the eye.
        Straight s = pixel_straight(g, i);
        vec4 sum = vec4(0.0);
        if (!fill) {
            sum = gather_segment(g, eye, s.d, s.t_end);
        } else if (!fill_from_samples(g, i, PART_STRAIGHT, b, s, sum)) {
            sum = vec4(0.0);
            left |= REGATHER_STRAIGHT;
        }
        result += vec4(sum.rgb * twice, sum.w);
    }
    if (b.crossed && (parts & REGATHER_BRANCH) != 0u) {
        vec4 sum = vec4(0.0);
        Straight none = Straight(false, vec3(0.0), 0.0);
        if (!fill) {
            sum = gather_segment(g, b.start, b.v, b.t_end);
        } else if (!fill_from_samples(g, i, PART_BRANCH, b, none, sum)) {
            sum = vec4(0.0);
            left |= REGATHER_BRANCH;
        }
        result += vec4(sum.rgb * b.weight * twice, sum.w);
    }
    vec3 only = pc.channel < GATHER_ALL_CHANNELS
        ? vec3(equal(uvec3(0u, 1u, 2u), uvec3(pc.channel)))
        : vec3(1.0);
    if (regather) {
        // Added to what the fill pass wrote for this pixel (its base and filled parts).
        vec4 filled = pc.radiance.v[i];
        pc.radiance.v[i] = vec4(filled.rgb + only * result.rgb, filled.w + result.w);
        return;
    }
    if (left != 0u) {
        uint k = atomicAdd(list.u[counter], 1u);
        list.u[REGATHER_HEADER + k] = i | (left << 30);
    }
    vec4 base = uint64_t(pc.base) != 0ul ? pc.base.v[i] : vec4(0.0);
    if (pc.channel < GATHER_ALL_CHANNELS) {
        vec4 earlier = pc.channel == 0u ? base : pc.radiance.v[i];
        result = vec4(earlier.rgb + only * result.rgb, earlier.w + result.w);
    } else {
        result += base;
    }
    pc.radiance.v[i] = result;
}
