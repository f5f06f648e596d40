// Sky-light probes, average: the sky irradiance of each pixel from its probes' radiance
// (water_resolve.comp's environment of probes.comp's rays), E = pi / K * sum_k L_k for K
// cosine-distributed probes (the cosine-weighted mean of L over the hemisphere, times pi).
//
// Inputs (push constants): environment[p * per_pixel + k], the pixel count and probes per
// pixel. Output: irradiance[p] (rgb W/m^2, w 0), the denoise RGB layout.
#version 460
#extension GL_EXT_buffer_reference : require
#extension GL_GOOGLE_include_directive : require

#include "trace_records.glsl"
#include "shader_types.glsl"
#include "workload_buffers.glsl"

layout(local_size_x = WORKLOAD_GROUP_SIZE) in;

layout(push_constant) uniform Push {
    Vec4Array environment;
    Vec4Array irradiance;
    uint pixels;
    uint per_pixel;
} pc;

void main() {
    uint p = workload_index();
    if (p >= pc.pixels) {
        return;
    }
    vec3 sum = vec3(0.0);
    for (uint k = 0u; k < pc.per_pixel; k++) {
        sum += pc.environment.v[p * pc.per_pixel + k].rgb;
    }
    pc.irradiance.v[p] = vec4(sum * (3.14159265358979323846 / float(pc.per_pixel)), 0.0);
}
