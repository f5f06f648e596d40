// Sky-light probes, average: the sky irradiance of each pixel from its probes' radiance
// (water_resolve.comp's environment of probes.comp's rays), E = pi / K * sum_k L_k for K
// cosine-distributed probes (the cosine-weighted mean of L over the hemisphere, times pi).
//
// Inputs (push constants): environment[p * per_pixel + k], the pixel count and probes per
// pixel. Output: irradiance[p] (rgb W/m^2, the denoise RGB layout; w the variance of its
// luminance, the probes' sample variance over K, which the variance-guided blur reads).
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "generated/shader_types.glsl"
#include "workload_buffers.glsl"
#include "generated/gbuffer.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push { AVERAGE_PUSH } pc;

void main() {
    uint p = workload_index();
    if (p >= pc.pixels) {
        return;
    }
    const float PI = 3.14159265358979323846;
    vec3 sum = vec3(0.0);
    float l_sum = 0.0;
    float l_sum2 = 0.0;
    for (uint k = 0u; k < pc.per_pixel; k++) {
        vec3 e = pc.environment.v[p * pc.per_pixel + k].rgb;
        sum += e;
        // Each probe alone estimates the irradiance pi L_k.
        float l = PI * dot(e, vec3(0.2126, 0.7152, 0.0722));
        l_sum += l;
        l_sum2 += l * l;
    }
    float n = float(pc.per_pixel);
    float variance = 0.0;
    if (pc.per_pixel > 1u) {
        float mean = l_sum / n;
        variance = max(l_sum2 / n - mean * mean, 0.0) * n / (n - 1.0) / n;
    }
    pc.irradiance.v[p] = vec4(sum * (PI / n), variance);
}
