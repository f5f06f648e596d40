//! The frame's three recording stages, in the order they record: the geometry (water, step
//! 1, step 2, the camera G-buffers), the lighting (beams, step 3, the surface caustics, sky
//! probes, light visibility) and the image (denoise, upsampling, direct light, combine).
//! Each owns its passes and returns the views of its outputs that the later stages read.

pub(crate) mod geometry;
pub(crate) mod image;
pub(crate) mod lighting;
