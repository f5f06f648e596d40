// Push constants of the caustics-map pass (shaders/caustics_map/), as the Rust struct `Push`
// in crates/caustics-raster/src/caustics_map.rs lays them out (96 bytes; the Rust size
// assert guards it). The vertex shader pulls the water's vertices through its index buffer
// (buffer device addresses), so that the triangle's index reaches the fragment shader as a
// flat varying rather than as gl_PrimitiveID, which needs the Geometry capability.
#ifndef CAUSTICS_MAP_GLSL
#define CAUSTICS_MAP_GLSL

#extension GL_EXT_buffer_reference : require

#include "generated/shader_types.glsl"

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer CausticsMapIndices {
    uint u[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer CausticsMapVertices {
    WaterVertex v[];
};

layout(push_constant) uniform CausticsMapPush {
    // World to clip space of the light view (LightView::view_proj), column-major.
    mat4 view_proj;
    // Texels per side of the map.
    uint map_size;
    // 1 for a spot light: texels whose centre ray leaves the cone are discarded.
    uint cone_mask;
    uint pad0;
    uint pad1;
    // The water's triangle-list indices and vertices.
    CausticsMapIndices indices;
    CausticsMapVertices vertices;
} pc;

#endif
