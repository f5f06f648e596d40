// The compute gather of the beams (crates/caustics-raster/src/beam_gather.rs): the push
// constants and parameters of shaders/beams/gather_bounds.comp and gather.comp, and the
// map from a point in the water to the water grid it is looked up in. Needs
// GL_EXT_buffer_reference, generated/shader_types.glsl and beams.glsl (included with
// BEAMS_OWN_PUSH).
#ifndef BEAM_GATHER_GLSL
#define BEAM_GATHER_GLSL

#define GATHER_GROUP_SIZE 64

// GatherParams, GATHER_PUSH and the GATHER_* values of GatherPush.channel and .flags.
#include "generated/beam_gather.glsl"

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer GatherParamsRef {
    GatherParams p;
};

layout(buffer_reference, std430, buffer_reference_align = 16) buffer Vec4Rw {
    vec4 v[];
};

// Per water triangle, its beam (gather_boxes.comp writes it, gather.comp reads it).
layout(buffer_reference, std430, buffer_reference_align = 16) buffer BeamRecordArray {
    BeamRecord v[];
};

layout(push_constant) uniform GatherPush { GATHER_PUSH } pc;

uint gather_index() {
    return gl_GlobalInvocationID.x + gl_GlobalInvocationID.y * gl_NumWorkGroups.x * GATHER_GROUP_SIZE;
}

// Where the light that reaches x crossed the plane y = h, were the water flat: along the
// sun's flat-water refracted direction (an affine map), or on the line from a virtual point
// above the water (a projective map, the spot's virtual source). Both map segments to
// segments and convex combinations to convex combinations, which the margin relies on.
vec2 water_preimage(GatherParams g, vec3 x) {
    vec3 l = g.virtual_light.xyz;
    float h = g.water.x;
    if (g.virtual_light.w < 0.5) {
        return x.xz - l.xz * ((x.y - h) / l.y);
    }
    return l.xz + (x.xz - l.xz) * ((l.y - h) / max(l.y - x.y, 1e-6));
}

// Rest xz position of grid vertex v (vertex (i, j) at v = i + N j).
vec2 grid_rest(GatherParams g, uint v) {
    uint n = g.sizes.x;
    return g.grid.xy + g.grid.zw * vec2(float(v % n), float(v / n));
}

#endif
