// The structs the trace workloads share with the passes that read their outputs, std430, as
// declared in crates/caustics-core/src/shader_types.rs (keep the two in step: a unit test
// there checks these declarations and constants, the Rust asserts guard sizes and offsets).
#ifndef SHADER_TYPES_GLSL
#define SHADER_TYPES_GLSL

// LightDesc::kind.
#define LIGHT_DIRECTIONAL 0u
#define LIGHT_SPOT 1u

// instance and primitive of a record without a hit.
#define NO_HIT 0xFFFFFFFFu

// Record status (caustics_core::shader_types::Status).
#define STATUS_HIT 0u
#define STATUS_MISS 1u
#define STATUS_TIR 2u
#define STATUS_FROM_BELOW 3u
#define STATUS_NO_WATER 4u
#define STATUS_SHADOWED 5u
#define STATUS_NO_BOUNCE 6u

// A water vertex: world-space position.xyz and unit normal.xyz (up, into the air); w ignored.
struct WaterVertex { vec4 position; vec4 normal; };

// The light: kind LIGHT_DIRECTIONAL (direction = unit travel direction) or LIGHT_SPOT
// (position = the spot; direction = the cone axis, unused by the traces).
struct LightDesc { vec3 direction; uint kind; vec3 position; float pad; };

// A vertex of the refracted water mesh: unit refracted direction (zero when none), distance
// to the hit, the hit's ids, status and the Fresnel transmittance of the light entering there.
struct RefractedVertex { vec3 direction; float distance; uint instance; uint primitive;
    uint status; float transmittance; };

// A caustics-map trace record: hit position, distance, shading normal (world, unit), Fresnel
// factor carried (transmittance or reflectance), ids and status.
struct CausticsMapHit { vec3 position; float distance; vec3 normal; float fresnel;
    uint instance; uint primitive; uint status; uint pad; };

#endif
