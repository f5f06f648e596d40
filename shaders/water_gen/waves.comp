// Sine and Gerstner waves on the water grid (crates/caustics-raster/src/water_gen.rs), the GPU
// twin of caustics_core::water::waves::WaveSet::sample: for each wave, theta = k D . x0 -
// omega t + phase, displacement (H D cos theta, A sin theta) and the analytic tangents, whose
// cross product is the normal. With no waves it is the flat surface (normals +y).
//
// Inputs (push constants): the prepared waves, the grid (lo, size, height, resolution) and the
// time t in fixed point. Output: vertices[v] for every grid vertex v.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_EXT_shader_explicit_arithmetic_types_int64 : require
#extension GL_GOOGLE_include_directive : require

#include "grid.glsl"
#include "generated/water_gen.glsl"

layout(local_size_x = WATER_GEN_GROUP_SIZE) in;

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer WaveArray {
    GpuWave w[];
};

layout(push_constant) uniform Push { WAVES_PUSH };

void main() {
    uint v = water_gen_index();
    if (v >= resolution * resolution) {
        return;
    }
    vec2 x0 = rest_position(v, resolution, lo, size);
    vec3 displacement = vec3(0.0);
    vec3 tx = vec3(1.0, 0.0, 0.0);
    vec3 tz = vec3(0.0, 0.0, 1.0);
    for (uint i = 0u; i < wave_count; i++) {
        GpuWave w = waves.w[i];
        // omega t exactly, as a fraction of a turn (the rest in f32 stays small).
        float theta = dot(w.phase.xy, x0) - phase_turns(w.rate, time_lo, time_hi) + w.phase.w;
        float s = sin(theta);
        float c = cos(theta);
        vec2 d = w.direction.xy;
        displacement += vec3(w.amplitude.y * d.x * c, w.amplitude.x * s, w.amplitude.y * d.y * c);
        float hk = w.amplitude.w * s;
        float ak = w.amplitude.z * c;
        tx += vec3(-hk * d.x * d.x, ak * d.x, -hk * d.x * d.y);
        tz += vec3(-hk * d.y * d.x, ak * d.y, -hk * d.y * d.y);
    }
    vec3 p = vec3(x0.x + displacement.x, height + displacement.y, x0.y + displacement.z);
    vertices.v[v] = WaterVertex(vec4(p, 1.0), vec4(surface_normal(tx, tz), 0.0));
}
