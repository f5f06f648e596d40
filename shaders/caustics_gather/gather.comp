// World-space caustics gather, part 2 (crates/caustics-raster/src/caustics_gather.rs, whose
// module header gives the estimator): every full-resolution surface point the camera sees,
// on the main branch and on the water's mirror branch, sums the photons of the cells within
// reach of it with a normalised 2D biweight kernel in its tangent plane, the kernel's radius
// the larger of the photon's footprint (at most a cell) and the pixel's (at most
// max_kernel); the reach is the larger of the cell and the pixel's kernel.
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
    // No kernel that reaches the point is wider than this.
    float reach = max(r_pixel, pc.cell);
    float reach2 = reach * reach;
    ivec3 lo = photon_cell(p - reach, pc.cell);
    ivec3 hi = photon_cell(p + reach, pc.cell);
    i64vec3 acc = i64vec3(0);
    float count = 0.0;
    float lum = 0.0;
    float lum2 = 0.0;
    for (int cz = lo.z; cz <= hi.z; ++cz) {
        for (int cy = lo.y; cy <= hi.y; ++cy) {
            for (int cx = lo.x; cx <= hi.x; ++cx) {
                ivec3 c = ivec3(cx, cy, cz);
                uint slot = pc.heads.u[photon_bucket(c, pc.table_mask)];
                while (slot != PHOTON_NONE) {
                    vec4 pr = pc.photons.v[2u * slot];
                    uint following = pc.next.u[slot];
                    vec3 d = pr.xyz - p;
                    float d2 = dot(d, d);
                    if (d2 < reach2 && photon_cell(pr.xyz, pc.cell) == c) {
                        float r = max(pr.w, r_pixel);
                        float along = dot(d, nrm);
                        float s2 = d2 - along * along;
                        float r2 = r * r;
                        if (s2 < r2 && abs(along) < r) {
                            vec4 fl = pc.photons.v[2u * slot + 1u];
                            vec3 pn = photon_oct_decode(unpackSnorm2x16(floatBitsToUint(fl.w)));
                            if (dot(pn, nrm) > pc.min_cos) {
                                float q = 1.0 - s2 / r2;
                                float k = (pc.flags & FLAG_UNNORMALISED) != 0u
                                    ? q * q
                                    : 3.0 / (PI * r2) * (q * q);
                                vec3 add = k * fl.rgb;
                                acc += i64vec3(min(add, vec3(FIXED_MAX)) * FIXED_SCALE + 0.5);
                                float l = dot(add, vec3(0.2126, 0.7152, 0.0722));
                                count += 1.0;
                                lum += l;
                                lum2 += l * l;
                            }
                        }
                    }
                    slot = following;
                }
            }
        }
    }
    pc.irradiance.v[o] = vec4(vec3(acc) * (1.0 / FIXED_SCALE), 1.0);
    pc.stats.v[o] = vec4(count, lum, lum2, 0.0);
}
