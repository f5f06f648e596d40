//! The GPU frame of the ray-guided water caustics, as a library: [`GpuRenderer`] makes every
//! pass of the seven steps for one [`Scene`](caustics_core::scene::Scene), records a frame
//! into a command buffer and reads back its layers.
//!
//! - **Inputs**: a validated scene, a camera, [`GpuRenderSettings`] (size, caustics map,
//!   trace backend, which way the volumetrics and surface caustics are made) and a frame
//!   time per frame.
//! - **Outputs**: [`FrameImages`] (the beauty and its layers, which add up to it as the
//!   reference renderer's: `beauty = direct + surface_caustics + volumetric + environment`),
//!   each pass's GPU time, and any pass's output on request ([`Intermediate`]).
//! - **Per frame**: [`GpuRenderer::prepare_frame`] (host: the water of time t, the traced
//!   scene's refit and transforms, the frame's plan, `plan.rs`), [`GpuRenderer::record_frame`]
//!   (into the caller's command buffer), [`GpuRenderer::finish_frame`] once it completed,
//!   then [`GpuRenderer::read_back`]; [`GpuRenderer::render_frame`] does all four.
//! - **Invariants**: the layers follow caustics-reference's camera paths (docs/frame.md says
//!   how each layer is made), so every layer is checked against the reference renderer on
//!   lavapipe (`tests/frame_reference.rs`); one frame is in flight at a time (the passes'
//!   buffers are reused); every error is a [`GpuFrameError`], never a panic.
//!
//! What the frame leaves out or approximates is in docs/limitations.md. The crate joins
//! `caustics-raster` and `caustics-denoise`, which never name each other (ARCHITECTURE.md,
//! "Invariants"); the `caustics` binary (`caustics-app`) sits on it.
//!
//! With the `negative-controls` feature, `GpuRenderSettings::breakage` breaks one pass on
//! purpose, for the negative controls of the reference tests; it is not part of the API.

pub mod autotune;
mod breakage;
pub mod debug_view;
mod error;
mod graph;
mod layers;
mod plan;
mod readback;
mod recording;
mod renderer;
mod settings;
mod stages;
mod traced;

pub use autotune::AutoTune;
#[cfg(feature = "negative-controls")]
pub use breakage::Breakage;
pub use debug_view::DebugView;
pub use error::GpuFrameError;
pub use layers::LayerImages;
pub use readback::{FrameImages, Intermediate};
pub use renderer::GpuRenderer;
pub use settings::{
    CausticsMapMethod, GatherResolution, GpuRenderSettings, SurfaceCaustics, UnderwaterBeams,
};
