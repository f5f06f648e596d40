// World-space caustics gather, part 2 (crates/caustics-raster/src/caustics_gather.rs, whose
// module header gives the estimator): every full-resolution surface point the camera sees,
// on the main branch and on the water's mirror branch, sums the photons of the cells within
// reach of it with each photon's normalised 2D biweight kernel in the photon's tangent plane:
// its footprint's ellipse, each axis at least the pixel's kernel (at most max_kernel) wide,
// photons.glsl's photon_weight, over every level of the hash; a level's reach is the larger
// of its cell and the pixel's kernel.
//
// Inputs (push constants): the camera position and the pixel's angle, the photon table
// (photons.glsl), the surface points (shade_points: main [i], mirror [n + i], w 1 where there
// is one), their normals (main: the G-buffer's; mirror: reflection[i]), the water hits (for
// the path length). Output: irradiance[b n + i] (rgb W/m^2, w 1 where there is a point) and
// stats[b n + i] (photons counted, their luminance sum and its second moment) for branch b.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "photons.glsl"
#include "generated/caustics_gather.glsl"

layout(local_size_x = 8, local_size_y = 8) in;

layout(push_constant) uniform Push { GATHER_PUSH } pc;

const float PI = 3.14159265358979323846;

// The irradiance is summed in 64-bit fixed point, 2^32 units per W/m^2, so that the sum does
// not depend on the order of the photons in their lists (which the GPU's scheduling sets):
// the same frame gives the same bits. One photon adds at most 2^30 W/m^2 (2^62 units), and
// a pixel's sum stays below 2^63 units (2^31 W/m^2) for any real light.
const float FIXED_SCALE = 4294967296.0;
const float FIXED_MAX = 1073741824.0;

struct Sums {
    i64vec3 acc;
    float count;
    float lum;
    float lum2;
};

// Adds the photons of one level (photons.glsl, in cells of side `cell`) that reach p to
// `sums`.
void gather_level(vec3 p, vec3 nrm, float r_pixel, uint level, float cell, inout Sums sums) {
    // No kernel of this level that reaches the point is wider than this.
    float reach = max(r_pixel, cell);
    float reach2 = reach * reach;
    ivec3 lo = photon_cell(p - reach, cell);
    ivec3 hi = photon_cell(p + reach, cell);
    for (int cz = lo.z; cz <= hi.z; ++cz) {
        for (int cy = lo.y; cy <= hi.y; ++cy) {
            for (int cx = lo.x; cx <= hi.x; ++cx) {
                ivec3 c = ivec3(cx, cy, cz);
                uint slot = pc.heads.u[photon_bucket(c, level, pc.table_mask)];
                while (slot != PHOTON_NONE) {
                    vec4 pr = pc.photons.v[3u * slot];
                    uint following = pc.next.u[slot];
                    vec3 d = p - pr.xyz;
                    float d2 = dot(d, d);
                    bool own_level = photon_level(pr.w, pc.cell) == level;
                    // The kernel reaches at most max(R, r_pixel) from the photon.
                    if (d2 < reach2 && d2 < max(pr.w * pr.w, r_pixel * r_pixel) && own_level
                        && photon_cell(pr.xyz, cell) == c) {
                        vec4 fl = pc.photons.v[3u * slot + 1u];
                        vec3 pn = photon_oct_decode(unpackSnorm2x16(floatBitsToUint(fl.w)));
                        if (dot(pn, nrm) > pc.min_cos) {
                            float area;
                            float w = photon_weight(d, pn, pr.w, pc.photons.v[3u * slot + 2u],
                                                    pc.footprint_radius, r_pixel, area);
                            if (w > 0.0) {
                                float k = (pc.flags & FLAG_UNNORMALISED) != 0u ? w : w / area;
                                vec3 add = k * fl.rgb;
                                sums.acc += i64vec3(min(add, vec3(FIXED_MAX)) * FIXED_SCALE + 0.5);
                                float l = dot(add, vec3(0.2126, 0.7152, 0.0722));
                                sums.count += 1.0;
                                sums.lum += l;
                                sums.lum2 += l * l;
                            }
                        }
                    }
                    slot = following;
                }
            }
        }
    }
}

void main() {
    uvec3 g = gl_GlobalInvocationID;
    if (g.x >= pc.width || g.y >= pc.height) {
        return;
    }
    uint n = pc.width * pc.height;
    uint i = g.x + pc.width * g.y;
    uint branch = g.z;
    uint o = branch * n + i;
    vec4 point = pc.points.v[o];
    if (!(point.w > 0.5)) {
        pc.irradiance.v[o] = vec4(0.0);
        pc.stats.v[o] = vec4(0.0);
        return;
    }
    vec3 p = point.xyz;
    vec3 nrm = normalize(branch == 0u ? pc.main_normals.v[i].xyz : pc.mirror_normals.v[i].xyz);
    // The camera path's length to the point, through the water point where it met one.
    float path = length(p - pc.camera.xyz);
    if (pc.water_hit.v[n + i].w == 1.0) {
        vec3 w = pc.water_hit.v[i].xyz;
        path = length(w - pc.camera.xyz) + length(p - w);
    }
    float r_pixel = min(pc.pixel_radius * pc.camera.w * path, pc.max_kernel);
    Sums sums;
    sums.acc = i64vec3(0);
    sums.count = 0.0;
    sums.lum = 0.0;
    sums.lum2 = 0.0;
    for (uint level = 0u; level < PHOTON_LEVELS; ++level) {
        gather_level(p, nrm, r_pixel, level, pc.cell * float(1u << level), sums);
    }
    pc.irradiance.v[o] = vec4(vec3(sums.acc) * (1.0 / FIXED_SCALE), 1.0);
    pc.stats.v[o] = vec4(sums.count, sums.lum, sums.lum2, 0.0);
}
