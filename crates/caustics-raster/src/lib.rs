//! `caustics-raster`: the rasterisation side of the caustics renderer.
//!
//! This milestone holds the CPU math the GPU passes will use: [`light_view`], the view of the
//! water from the light that the caustics map (step 2 of seed section 14.3) is rendered
//! with, and the flux each caustics-map texel carries.

pub mod light_view;

pub use light_view::{LightView, LightViewError, Projection};
