//! `caustics-raster`: the rasterisation side of the caustics renderer.
//!
//! - [`light_view`]: the view of the water from the light that the caustics map (step 2 of
//!   seed section 14.3) is rendered with, and the flux each caustics-map texel carries (CPU
//!   math, shared with the shaders through `LightView::view_proj`).
//! - [`water_mesh`]: the frame's water mesh in GPU buffers.
//! - [`water_gen`]: the water surface (flat, sine/Gerstner waves, FFT ocean) generated in
//!   compute into those buffers, the GPU twin of `caustics_core::water::generate`.
//! - [`caustics_map`]: step 2 on the GPU, the water's positions and normals seen from the
//!   light, as render targets and as the storage buffers step 3 traces from.
//! - [`gbuffer`]: the camera G-buffer by ray tracing through the `Tracer` trait (denoise guide
//!   layout, albedo, instance and primitive ids): straight camera rays, or rays that
//!   refract and reflect at the water surface with the view transmittance and the sky.
//! - [`direct`]: direct light of the G-buffer's surfaces (both water branches) from a
//!   visibility query toward the light, into the combine's inputs and the direct layer.
//! - [`splat`]: step 3's surface caustics, caustics-map hit records (refracted, reflected,
//!   one-bounce; sun or spot) splatted with float atomics, or fixed point where the device
//!   lacks them, into the half-resolution screen and divided by the pixel footprint.
//! - [`beams`]: steps 4 to 6 on the GPU, adaptive tessellation of the water triangles,
//!   beam hulls in a geometry shader and additive in-scattering into a radiance target, under
//!   the sun or a spot; per RGB channel from its own refracted mesh under dispersion.
//! - [`beam_gather`]: steps 5 and 6 for a camera above the water, in compute: each pixel's
//!   camera ray refracted at the water intersected with the beams it can cross (per channel
//!   under dispersion).
//!
//! Passes follow one shape: created once with `new(ctx, ..)`, recorded every frame into the
//! caller's command buffer with `record(&mut self, cmd, &Inputs) -> Outputs`.

pub mod beam_gather;
pub mod beams;
pub mod caustics_gather;
pub mod caustics_map;
pub mod direct;
pub mod gbuffer;
pub mod light_view;
pub mod splat;
pub mod water_gen;
pub mod water_mesh;

pub use beam_gather::{
    BeamGather, BeamGatherInputs, BeamGatherOutputs, GatherBranch, WaterGridLayout,
};
pub use beams::{
    BeamCamera, BeamError, BeamInputs, BeamOutputs, BeamPass, BeamSettings, BounceBeams,
};
pub use caustics_gather::{
    CausticsGatherError, CausticsGatherInputs, CausticsGatherOutputs, CausticsGatherPass,
};
pub use caustics_map::{
    CausticsMapError, CausticsMapInputs, CausticsMapOutputs, CausticsMapPass, MapMethod,
};
pub use direct::{DirectError, DirectInputs, DirectOutputs, DirectPass};
pub use gbuffer::{
    CameraBasis, GBufferError, GBufferInputs, GBufferOutputs, GBufferPass, GBufferWater,
    GBufferWaterOutputs, PinholeCamera, SkyProbes,
};
pub use light_view::{LightView, LightViewError, Projection};
pub use splat::{
    Accept, Accumulation, SplatError, SplatInputs, SplatMap, SplatOutputs, SplatPass, SplatPath,
    TexelFlux,
};
pub use water_gen::{WaterGenError, WaterGenPass};
pub use water_mesh::{WaterMeshBuffers, grid_bounds};

/// The GLSL headers of this crate's shared structs and constants, which `cargo xtask codegen`
/// writes under `shaders/common/generated/`.
pub fn glsl_headers() -> Vec<caustics_core::gpu_layout::Header> {
    vec![
        beams::GLSL,
        beam_gather::GLSL,
        caustics_gather::GLSL,
        caustics_map::GLSL,
        direct::GLSL,
        gbuffer::GLSL,
        splat::GLSL,
        water_gen::GLSL,
    ]
}
