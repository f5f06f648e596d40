//! `caustics-core`: the math and data of the renderer, with no GPU dependency.
//!
//! Inputs are plain values (vectors, scene descriptions, times); outputs are plain values
//! (directions, Fresnel factors, water grids, meshes). Every GPU stage in the higher crates
//! is checked against the formulas here, so each formula has tests that would catch a wrong
//! sign, a missing cosine or a wrong normalisation. [`shader_types`] holds the `#[repr(C)]`
//! structs the GPU passes share with their shaders, declared with [`gpu_layout`]'s macros,
//! which also give their GLSL (`shaders/common/generated/shader_types.glsl`).

pub mod beam;
pub mod gpu_layout;
pub mod image;
pub mod medium;
pub mod mesh;
pub mod optics;
pub mod phase;
pub mod rng;
pub mod scene;
pub mod shader_types;
pub mod water;

pub use glam;

/// The GLSL headers of this crate's shared structs and constants, which `cargo xtask codegen`
/// writes under `shaders/common/generated/`.
pub fn glsl_headers() -> Vec<gpu_layout::Header> {
    vec![shader_types::GLSL, beam::GLSL]
}
