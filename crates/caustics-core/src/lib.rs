//! `caustics-core`: the math and data of the renderer, with no GPU dependency.
//!
//! Inputs are plain values (vectors, scene descriptions, times); outputs are plain values
//! (directions, Fresnel factors, water grids, meshes). Every GPU stage in the higher crates
//! is checked against the formulas here, so each formula has tests that would catch a wrong
//! sign, a missing cosine or a wrong normalisation. [`shader_types`] holds the `#[repr(C)]`
//! structs the GPU passes share with their shaders (GLSL in `shaders/common/shader_types.glsl`).

pub mod beam;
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
