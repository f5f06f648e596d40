// Push constants of the caustics-map pass (shaders/caustics_map/), CausticsMapPush of
// crates/caustics-raster/src/caustics_map.rs (96 bytes, generated). The vertex shader pulls the water's vertices through its index buffer
// (buffer device addresses), so that the triangle's index reaches the fragment shader as a
// flat varying rather than as gl_PrimitiveID, which needs the Geometry capability.
#ifndef CAUSTICS_MAP_GLSL
#define CAUSTICS_MAP_GLSL

#extension GL_EXT_buffer_reference : require

#include "generated/shader_types.glsl"
#include "generated/caustics_map.glsl"
#include "generated/caustics_map.glsl"

layout(buffer_reference, std430, buffer_reference_align = 4) readonly buffer CausticsMapIndices {
    uint u[];
};

layout(buffer_reference, std430, buffer_reference_align = 16) readonly buffer CausticsMapVertices {
    WaterVertex v[];
};

layout(push_constant) uniform CausticsMapPush { CAUSTICS_MAP_PUSH } pc;

#endif
