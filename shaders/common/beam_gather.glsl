// The compute gather of the beams (crates/caustics-raster/src/beam_gather.rs): the push
// constants and parameters of shaders/beams/gather_bounds.comp and gather.comp, and the
// map from a point in the water to the water grid it is looked up in. Needs
// GL_EXT_buffer_reference, generated/shader_types.glsl and beams.glsl (included with BEAMS_OWN_PUSH).
#ifndef BEAM_GATHER_GLSL
#define BEAM_GATHER_GLSL

#define GATHER_GROUP_SIZE 64

// GatherPush.channel of a pass that writes every channel (no dispersion); 0, 1 or 2 is a
// pass of one channel under dispersion, which keeps only that channel of its radiance and
// adds it to what the passes of the channels before it wrote (channel 0 writes alone).
#define GATHER_ALL_CHANNELS 3u

// GatherPush.flags bit of the mirror branch (beside beams.glsl's bits 1, 2, 4-8 and 32): a
// camera in the water gathers along its ray reflected at the water point it sees from below
// (total internal reflection, or the Fresnel-reflected branch inside Snell's window),
// position_depth holding the G-buffer's shade points (main [i] and mirror [count + i]
// surface, w 1 where there is one).
#define GATHER_MIRROR 16u

// GatherPush.flags bit of the straight branch: a camera in the water gathers along its eye
// rays themselves, each pixel's direction from the camera basis (GatherParams.view_*), to
// the water point or the main shade point (position_depth holds the shade points).
#define GATHER_STRAIGHT 64u

// GatherPush.flags bits of the half-resolution gather (gather.comp's header): the pass over
// one sample pixel per 2x2 block into GatherParams.sparse's buffer, and the pass that fills
// every pixel from those samples or gathers it where they disagree.
#define GATHER_SPARSE 128u
#define GATHER_FILL 256u

// The per-frame parameters the host writes (`GatherParams` in beam_gather.rs), 288 bytes;
// one per channel under dispersion (its camera and light IORs).
struct GatherParams {
    BeamParams beam;        // light, medium; camera.xyz the eye
    vec4 grid;              // xz rest position of vertex (0, 0), then the cell's x and z size
    vec4 water;             // x: mean water height h, y: 1 / IOR of the camera rays (n_air / n_water),
                            // z: largest compression ratio
    vec4 virtual_light;     // w 0: xyz the sun's ray refracted by flat water; w 1: xyz a point
    uvec4 sizes;            // x: vertices per grid side N, y: chord steps at most, zw: image size
    vec4 view_right;        // GATHER_STRAIGHT: pixel (x, y) looks along view_forward + u view_right
    vec4 view_up;           // + v view_up, u = 2 (x + 0.5) / w - 1, v = 1 - 2 (y + 0.5) / h
    vec4 view_forward;      // (right and up scaled by the half-angles' tangents)
    uvec4 sparse;           // GATHER_SPARSE, GATHER_FILL: xy the sample buffer's address (low,
                            // high word), zw the samples per row and column
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer GatherParamsRef {
    GatherParams p;
};

layout(buffer_reference, std430, buffer_reference_align = 16) buffer Vec4Rw {
    vec4 v[];
};

layout(push_constant) uniform GatherPush {
    UintArray indices;          // water index buffer, 3 per triangle
    WaterVertexArray water;     // water vertices
    Vec4Array refracted;        // step 1 positions: xyz hit, w = valid
    RefractedVertexIn records;  // step 1 records (transmittance)
    FloatArray ratios;          // step 1 per-triangle compression ratio
    GatherParamsRef params;
    UintArray bounds;           // [0] margin (float bits), [1] deepest hit below h (float bits)
    Vec4Array water_hit;        // G-buffer: [i] water point, w Fresnel R; [count + i] mirror dir, w met
    Vec4Array position_depth;   // G-buffer: the surface each pixel sees (GATHER_MIRROR: shade points)
    Vec4Rw radiance;            // rgb in-scattered radiance, w chords added
    uint count;                 // pixels
    uint vertex_count;
    uint triangle_count;
    uint flags;                 // BEAM_IGNORE_COMPRESSION, BEAM_BLEND_BACK_FACES, GATHER_*
    float threshold;
    uint channel;               // GATHER_ALL_CHANNELS, or the one channel of this pass
    Vec4Rw preimages;           // per vertex: xy water_preimage of the water point, zw of the hit
    Vec4Array base;             // 0, or radiance the result is added to (the hulls' straight part)
    Vec4Rw boxes;               // per triangle: xy lo, zw hi of its beam's preimage (gather_boxes.comp)
} pc;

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
