// Sky-light probes: from the surface point of every pixel of a G-buffer (the straight
// half-resolution one), `per_pixel` cosine-distributed rays about its camera-facing normal,
// caustics-reference's sky probes (paths.rs: one cosine-sampled ray per camera sample that
// only looks for the sky, followed through the water's reflection and refraction). Probe k of
// pixel p is ray p * per_pixel + k; its sample is stratum k of a sqrt(per_pixel)^2 grid
// (per_pixel a square) shifted by a per-pixel hash of `seed` (Cranley-Patterson rotation),
// so one pixel's probes cover the hemisphere evenly and neighbours' differ.
//
// Inputs (push constants): the guide (position_depth, normal), its size, probes per pixel,
// the ray mask, the seed. Output: rays[p * per_pixel + k] (origin offset along the normal by
// the secondary-ray offset, t_min the same; background pixels get null rays).
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "optics.glsl"
#include "workload_buffers.glsl"
#include "generated/gbuffer.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { PROBES_PUSH } pc;

// PCG hash (Jarzynski and Olano 2020), a uniform u32 from a u32.
uint pcg_hash(uint v) {
    uint state = v * 747796405u + 2891336453u;
    uint word = ((state >> ((state >> 28u) + 4u)) ^ state) * 277803737u;
    return (word >> 22u) ^ word;
}

float unit_float(uint v) {
    return float(v >> 8) * (1.0 / 16777216.0);
}

// caustics-reference's orthonormal_basis and cosine_direction.
vec3 cosine_direction(vec3 n, vec2 u) {
    float s = n.z >= 0.0 ? 1.0 : -1.0;
    float a = -1.0 / (s + n.z);
    float b = n.x * n.y * a;
    vec3 t0 = vec3(1.0 + s * n.x * n.x * a, s * b, -s * n.x);
    vec3 t1 = vec3(b, s + n.y * n.y * a, -n.y);
    float r = sqrt(u.x);
    float phi = 6.28318530717958647692 * u.y;
    return normalize(t0 * (r * cos(phi)) + t1 * (r * sin(phi)) + n * sqrt(max(1.0 - u.x, 0.0)));
}

void main() {
    uint i = workload_index();
    uint pixels = pc.width * pc.height;
    if (i >= pixels * pc.per_pixel) {
        return;
    }
    uint p = i / pc.per_pixel;
    uint k = i % pc.per_pixel;
    vec4 pd = pc.position_depth.v[p];
    vec3 n = pc.normal.v[p].xyz;
    if (!(pd.w > 0.0) || isinf(pd.w) || dot(n, n) < 0.5) {
        pc.rays.rays[i] = null_ray(pd.xyz, pc.mask);
        return;
    }
    uint side = uint(sqrt(float(pc.per_pixel)) + 0.5);
    uint h0 = pcg_hash(p ^ pcg_hash(pc.seed));
    vec2 shift = vec2(unit_float(h0), unit_float(pcg_hash(h0)));
    vec2 u = fract((vec2(float(k % side), float(k / side)) + shift) / float(side));
    vec3 d = cosine_direction(n, u);
    float off = secondary_ray_offset(pd.xyz);
    pc.rays.rays[i] = GpuRay(pd.xyz + n * off, off, d, uintBitsToFloat(0x7F800000u), pc.mask,
                             0u, 0u, 0u);
}
