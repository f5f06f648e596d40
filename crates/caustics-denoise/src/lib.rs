//! `caustics-denoise`: the denoising passes of step 7 (seed section 14.3): iterated
//! cross-bilateral blur of the surface caustics and volumetrics, bilateral upsampling from
//! half resolution, and the final combine, each as a CPU reference and as a GPU pass.
//!
//! CPU references: inputs are [`caustics_core::image::Image`]s plus a G-buffer [`Guide`]
//! (linear view depth, world normal and world position per pixel); outputs are new images.
//! Every weight is spelled out in the module docs, and the GPU passes implement the same
//! formulas and are tested against these functions (`tests/gpu.rs`).
//!
//! - [`blur`]: [`cross_bilateral_blur`], edge-avoiding à-trous iterations.
//! - [`upsample`]: [`bilateral_upsample`], 2x joint-bilateral upsampling.
//! - [`combine`](mod@combine): [`combine()`], surface irradiance to radiance and the volumetric sum.
//! - [`gpu`]: the same three as compute passes on storage buffers reached by device address
//!   (`shaders/denoise/{blur,upsample,combine}.comp`), recorded into the caller's command
//!   buffer; [`gpu`]'s header documents the buffer layouts other passes write them in.

pub mod blur;
pub mod combine;
pub mod gpu;
pub mod guide;
pub mod upsample;

pub use blur::{BlurParams, SIGMA_LUMINANCE, cross_bilateral_blur, variance_guided_blur};
pub use combine::{CombineInputs, combine};
pub use guide::Guide;
pub use upsample::{UpsampleParams, bilateral_upsample, bilateral_upsample_with};

/// Why a denoise function refused its inputs.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DenoiseError {
    /// Two images that must cover the same pixels do not.
    #[error("{what} is {got_w}x{got_h} but must be {want_w}x{want_h} to match {reference}")]
    SizeMismatch {
        what: &'static str,
        got_w: u32,
        got_h: u32,
        reference: &'static str,
        want_w: u32,
        want_h: u32,
    },
    /// An image's pixel vector does not hold width x height pixels.
    #[error("{what} claims {width}x{height} pixels but holds {len}; build it with Image::new")]
    BadPixelCount {
        what: &'static str,
        width: u32,
        height: u32,
        len: usize,
    },
    /// A parameter is outside its valid range.
    #[error("{name} = {value} is invalid: {expected}")]
    BadParam {
        name: &'static str,
        value: f32,
        expected: &'static str,
    },
}

/// Checks that `img` holds exactly `width * height` pixels.
pub(crate) fn check_pixels<T>(
    what: &'static str,
    img: &caustics_core::image::Image<T>,
) -> Result<(), DenoiseError> {
    if img.pixels.len() == img.width as usize * img.height as usize {
        Ok(())
    } else {
        Err(DenoiseError::BadPixelCount {
            what,
            width: img.width,
            height: img.height,
            len: img.pixels.len(),
        })
    }
}

/// Checks that `img` is `w` x `h` and holds that many pixels.
pub(crate) fn check_size<T>(
    what: &'static str,
    img: &caustics_core::image::Image<T>,
    reference: &'static str,
    w: u32,
    h: u32,
) -> Result<(), DenoiseError> {
    check_pixels(what, img)?;
    if img.width == w && img.height == h {
        Ok(())
    } else {
        Err(DenoiseError::SizeMismatch {
            what,
            got_w: img.width,
            got_h: img.height,
            reference,
            want_w: w,
            want_h: h,
        })
    }
}

/// `Ok` when `ok` holds, else the error naming the parameter. Callers write the condition in
/// the positive form (`v > 0.0`) so that NaN fails it.
pub(crate) fn require(
    name: &'static str,
    value: f32,
    ok: bool,
    expected: &'static str,
) -> Result<(), DenoiseError> {
    if ok {
        Ok(())
    } else {
        Err(DenoiseError::BadParam {
            name,
            value,
            expected,
        })
    }
}

/// Checks the edge-stopping parameters that blur and upsampling share.
pub(crate) fn check_edge_params(
    sigma_depth: f32,
    depth_edge: f32,
    normal_power: f32,
) -> Result<(), DenoiseError> {
    require("sigma_depth", sigma_depth, sigma_depth > 0.0, "must be > 0")?;
    require("depth_edge", depth_edge, depth_edge >= 0.0, "must be >= 0")?;
    let finite = normal_power.is_finite() && normal_power >= 0.0;
    require(
        "normal_power",
        normal_power,
        finite,
        "must be finite and >= 0",
    )
}

/// The GLSL of the GPU passes' push constants, `shaders/common/generated/denoise.glsl`
/// (shaders/denoise/).
const GLSL: caustics_core::gpu_layout::Header = {
    use caustics_core::gpu_layout::{GpuStruct, Header, Item};
    Header {
        name: "denoise",
        doc: "The push constants of the denoise passes (shaders/denoise/).",
        items: &[
            Item::Members(&gpu::blur::BlurPush::LAYOUT),
            Item::Members(&gpu::upsample::UpsamplePush::LAYOUT),
            Item::Members(&gpu::upsample::ReprojectPush::LAYOUT),
            Item::Members(&gpu::combine::CombinePush::LAYOUT),
        ],
    }
};

/// The GLSL headers of this crate's shared structs, which `cargo xtask codegen` writes under
/// `shaders/common/generated/`.
pub fn glsl_headers() -> Vec<caustics_core::gpu_layout::Header> {
    vec![GLSL]
}
