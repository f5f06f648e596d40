// Steps 4-6 of the method (crates/caustics-raster/src/beams.rs): the push constants and
// buffers every stage of the beam pipeline reads, and the beam hull shared by the geometry
// and fragment shaders. Needs GL_EXT_buffer_reference and shader_types.glsl.
#ifndef BEAMS_GLSL
#define BEAMS_GLSL

// Fractions of the water->hit segment where the caps sit (the seed demo's 0.1 % and 99.9 %).
#define BEAM_TOP 0.001
#define BEAM_BOTTOM 0.999

// Flags of BeamPush.flags.
#define BEAM_IGNORE_COMPRESSION 1u
#define BEAM_BLEND_BACK_FACES 2u
// Bits 2-3 of BeamPush.flags: 0 every channel, 1 + c only channel c (dispersion: one draw
// per channel, each from its own refracted mesh).
#define BEAM_CHANNEL_SHIFT 2u

// The radiance of the channels the flags select.
vec3 beam_channel(uint flags, vec3 l) {
    uint only = (flags >> BEAM_CHANNEL_SHIFT) & 3u;
    return only == 0u ? l : l * vec3(equal(uvec3(0u, 1u, 2u), uvec3(only - 1u)));
}

// The per-frame parameters the host writes (`Params` in beams.rs), 160 bytes.
struct BeamParams {
    mat4 view_proj;
    vec4 camera;          // xyz eye position
    vec4 light_dir;       // xyz sun: unit travel direction; spot: unit cone axis, w = cos(half-angle)
    vec4 irradiance;      // rgb sun: irradiance E perpendicular to light_dir; spot: intensity I
    vec4 sigma_s;         // rgb scattering coefficient, w = HG g
    vec4 sigma_t;         // rgb extinction coefficient
    vec4 light_position;  // xyz spot position, w = 1 for a spot, 0 for the sun
};

layout(buffer_reference, std430, buffer_reference_align = 4) buffer UintArray {
    uint u[];
};

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer FloatArray {
    float f[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer Vec4Array {
    vec4 v[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer WaterVertexArray {
    WaterVertex v[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer BeamParamsRef {
    BeamParams p;
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer RefractedVertexIn {
    RefractedVertex v[];
};

// The graphics pipeline's push constants; the compute gather (beam_gather.glsl) defines
// BEAMS_OWN_PUSH and declares its own.
#ifndef BEAMS_OWN_PUSH
layout(push_constant) uniform BeamPush {
    UintArray indices;          // water index buffer, 3 per triangle
    WaterVertexArray water;     // water vertices
    Vec4Array refracted;        // step 1 positions: xyz hit, w = valid
    RefractedVertexIn records;  // step 1 records (transmittance)
    FloatArray ratios;          // step 1 per-triangle compression ratio
    UintArray counters;         // [0] tessellated triangles, [1] hulls emitted
    BeamParamsRef params;
    uint triangle_count;
    uint vertex_count;
    uint max_factor;
    float reference_ratio;
    float threshold;
    uint flags;
} pc;
#endif

// Triangle `face` (0..7) of the hull of caps a (top) and b (bottom), in the order and
// orientation of caustics_core::beam::beam_hull once the caps are oriented (the geometry
// shader orients them): 0 top cap, 1 bottom cap, 2 + 2i and 3 + 2i the side quad i -> i+1,
// split along ai-bj when bit i of `diag` is set, else along bi-aj.
void hull_triangle(uint face, vec3 a[3], vec3 b[3], uint diag, out vec3 t0, out vec3 t1, out vec3 t2) {
    if (face == 0u) {
        t0 = a[0]; t1 = a[1]; t2 = a[2];
        return;
    }
    if (face == 1u) {
        t0 = b[0]; t1 = b[2]; t2 = b[1];
        return;
    }
    uint i = (face - 2u) / 2u;
    uint j = (i + 1u) % 3u;
    bool second = ((face - 2u) & 1u) == 1u;
    if ((diag & (1u << i)) != 0u) {
        if (!second) { t0 = a[i]; t1 = b[i]; t2 = b[j]; }
        else { t0 = a[i]; t1 = b[j]; t2 = a[j]; }
    } else {
        if (!second) { t0 = a[i]; t1 = b[i]; t2 = a[j]; }
        else { t0 = b[i]; t1 = b[j]; t2 = a[j]; }
    }
}

// Henyey-Greenstein phase function (caustics_core::phase), cos_theta between the light's
// travel direction and the scattered direction.
float hg_phase(float g, float cos_theta) {
    float g2 = g * g;
    float denom = 1.0 + g2 - 2.0 * g * cos_theta;
    return (1.0 - g2) / (4.0 * 3.14159265358979 * denom * sqrt(denom));
}

#endif
