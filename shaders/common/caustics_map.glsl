// Push constants of the caustics-map pass (shaders/caustics_map/), as the Rust struct `Push`
// in crates/caustics-raster/src/caustics_map.rs lays them out (80 bytes; the Rust size
// assert guards it).
#ifndef CAUSTICS_MAP_GLSL
#define CAUSTICS_MAP_GLSL

layout(push_constant) uniform CausticsMapPush {
    // World to clip space of the light view (LightView::view_proj), column-major.
    mat4 view_proj;
    // Texels per side of the map.
    uint map_size;
    // 1 for a spot light: texels whose centre ray leaves the cone are discarded.
    uint cone_mask;
    uint pad0;
    uint pad1;
} pc;

#endif
