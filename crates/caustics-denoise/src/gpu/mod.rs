//! The GPU passes of step 7 (seed section 14.3): compute shaders that implement this crate's
//! CPU references formula for formula, tested against them (`tests/gpu.rs`):
//!
//! - [`blur`]: [`BlurPass`], [`crate::cross_bilateral_blur`], one dispatch per iteration
//!   between two ping-pong buffers (`shaders/denoise/blur.comp`), labelled
//!   [`DENOISE_SURFACE_CAUSTICS`] or [`DENOISE_VOLUMETRICS`];
//! - [`upsample`]: [`UpsamplePass`], the 2x joint-bilateral upsampling of
//!   [`crate::bilateral_upsample_with`] (`shaders/denoise/upsample.comp`), labelled
//!   [`UPSAMPLE_SURFACE_CAUSTICS`] or [`UPSAMPLE_VOLUMETRICS`];
//! - [`combine`]: [`CombinePass`], [`crate::combine()`] (`shaders/denoise/combine.comp`),
//!   labelled [`COMBINE`].
//!
//! Shared GLSL (buffer types, background test, geometric weight): `shaders/common/denoise.glsl`.
//! Each pass is built once for one size (`new(ctx, name, width, height)`), owns its pipeline
//! and output buffers, checks its inputs (sizes, capacities, parameters) before recording
//! anything, and records into the caller's command buffer with `record(&mut self, cmd,
//! &Inputs) -> Outputs` (or `record_timed`, in a [`GpuTimer`] scope of the pass's name).
//!
//! Buffers: storage buffers reached by device address (no descriptor sets, so any pass can
//! feed them), each an array of `vec4` ([`TEXEL_BYTES`] a pixel), pixel `(x, y)` at
//! `x + width * y`, row 0 at the top, as in [`caustics_core::image::Image`]; texels past
//! `width * height` are neither read nor written.
//! - **RGB image**: linear RGB in `xyz` (irradiance W/m^2, radiance W m^-2 sr^-1, albedo and
//!   transmittance unitless); `w` ignored on reading, written 0 by every pass but
//!   [`UpsamplePass::record_reprojected`] (1 where its taps saw the pixel's point). A splat
//!   may `atomicAdd` into `x`, `y` and `z`.
//! - **Guide** ([`GuideView`], two buffers): `position_depth`, world position (metres) and
//!   linear view depth along the camera's forward axis (not a depth-buffer value), where a
//!   depth that is NaN, infinite or not > 0 marks background (use `+inf`, as [`crate::Guide`]
//!   does); `normal`, the unit world normal, `w` ignored.
//!
//! [`pack_rgb`], [`pack_guide`], [`upload_rgb`], [`GuideBuffers::upload`] and
//! [`read_back_rgb`] convert between these buffers and the CPU images.
//!
//! Synchronisation: the caller makes its input writes visible to [`Access::ShaderRead`];
//! after `record` the output is visible to shader reads of any later stage, and a pass waits
//! for earlier readers of its own buffers before overwriting them, so it may be recorded
//! again (next frame, or twice in one command buffer) without further barriers. An output
//! cannot feed its own pass: it borrows the pass, which `record` takes mutably.
//!
//! The shaders evaluate the CPU's expressions in its order, `precise` where the CPU has no
//! fused multiply-add, so only `exp`, `pow` and division differ, by a few ulp: the tests bound
//! the difference at 1e-5 relative per channel (on lavapipe at most 5e-6, in the blur with
//! `normal_power` 64 beside a firefly). Where that can still tell: docs/limitations.md.
//!
//! [`Access::ShaderRead`]: caustics_gpu::Access::ShaderRead

pub mod blur;
pub mod combine;
pub mod upsample;

pub use blur::{BlurInputs, BlurOutputs, BlurPass, MAX_ITERATIONS};
pub use combine::{CombineOutputs, CombinePass, CombinePassInputs};
pub use upsample::{LowCamera, UpsampleInputs, UpsampleOutputs, UpsamplePass};

use caustics_core::image::{Image, ImageRgb};
use caustics_gpu::{
    Access, Buffer, BufferBarrier, ComputePipeline, Context, GpuError, GpuTimer, MemoryLocation,
    Recorder, vk,
};
use glam::Vec4;

use crate::{DenoiseError, Guide};

/// Debug label and timer name of the surface-caustics blur.
pub const DENOISE_SURFACE_CAUSTICS: &str = "denoise surface caustics";
/// Debug label and timer name of the volumetrics blur.
pub const DENOISE_VOLUMETRICS: &str = "denoise volumetrics";
/// Debug label and timer name of the surface-caustics upsampling.
pub const UPSAMPLE_SURFACE_CAUSTICS: &str = "upsample surface caustics";
/// Debug label and timer name of the volumetrics upsampling.
pub const UPSAMPLE_VOLUMETRICS: &str = "upsample volumetrics";
/// Debug label and timer name of the combine.
pub const COMBINE: &str = "combine";

/// Bytes of one pixel of every buffer (a `vec4`).
pub const TEXEL_BYTES: u64 = 16;

/// The largest image side a pass accepts: the common `maxImageDimension2D`, and small enough
/// that the shaders' `int` tap offsets and `uint` indices cannot overflow.
pub const MAX_SIDE: u32 = 16384;

/// Workgroup side of every denoise shader (`local_size_x = local_size_y = 8`).
pub const LOCAL_SIZE: u32 = 8;

/// Why a GPU denoise pass refused its inputs or failed.
#[derive(Debug, thiserror::Error)]
pub enum GpuDenoiseError {
    /// A pass or image size outside 1..=[`MAX_SIDE`].
    #[error("{what} is {width}x{height}: each side must be 1 to {MAX_SIDE} pixels")]
    BadSize {
        what: String,
        width: u32,
        height: u32,
    },
    /// An input whose size differs from the one the pass was built for.
    #[error("{what} is {got_w}x{got_h} but pass `{pass}` needs {want_w}x{want_h}{why}")]
    SizeMismatch {
        what: &'static str,
        got_w: u32,
        got_h: u32,
        pass: String,
        want_w: u32,
        want_h: u32,
        /// Empty, or a clause saying where the wanted size comes from.
        why: &'static str,
    },
    /// A buffer too small for the pixels it must hold.
    #[error(
        "{what} buffer `{name}` holds {size} bytes but {width}x{height} pixels of \
         {TEXEL_BYTES} bytes need {needed}"
    )]
    BufferTooSmall {
        what: &'static str,
        name: String,
        size: u64,
        needed: u64,
        width: u32,
        height: u32,
    },
    /// More blur iterations than the pass records.
    #[error(
        "{0} blur iterations are more than {MAX_ITERATIONS}: beyond that the taps of an \
         image of at most {MAX_SIDE} pixels a side all fall outside it"
    )]
    TooManyIterations(u32),
    /// A parameter the CPU reference refuses too.
    #[error(transparent)]
    Params(#[from] DenoiseError),
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

pub type Result<T, E = GpuDenoiseError> = std::result::Result<T, E>;

/// The G-buffer guide on the GPU, borrowed: two buffers in the layout of the module header.
#[derive(Clone, Copy)]
pub struct GuideView<'a> {
    pub width: u32,
    pub height: u32,
    /// `vec4(world position, linear view depth)` per pixel; background depth `+inf`.
    pub position_depth: &'a Buffer,
    /// `vec4(unit world normal, unused)` per pixel.
    pub normal: &'a Buffer,
}

/// A guide uploaded from a CPU [`Guide`], owning its two buffers.
pub struct GuideBuffers {
    width: u32,
    height: u32,
    position_depth: Buffer,
    normal: Buffer,
}

impl GuideBuffers {
    /// Uploads `guide` into two device-local buffers named `"{name} position depth"` and
    /// `"{name} normal"` (one submission each, waited for).
    pub fn upload(ctx: &Context, guide: &Guide, name: &str) -> Result<Self> {
        guide.validate()?;
        check_side(&format!("guide `{name}`"), guide.width(), guide.height())?;
        let (position_depth, normal) = pack_guide(guide);
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        Ok(Self {
            width: guide.width(),
            height: guide.height(),
            position_depth: ctx.create_buffer_with_data(
                &position_depth,
                usage,
                MemoryLocation::GpuOnly,
                &format!("{name} position depth"),
            )?,
            normal: ctx.create_buffer_with_data(
                &normal,
                usage,
                MemoryLocation::GpuOnly,
                &format!("{name} normal"),
            )?,
        })
    }

    pub fn view(&self) -> GuideView<'_> {
        GuideView {
            width: self.width,
            height: self.height,
            position_depth: &self.position_depth,
            normal: &self.normal,
        }
    }
}

/// An RGB image as the `vec4` texels of the module header (w = 0).
pub fn pack_rgb(image: &ImageRgb) -> Vec<Vec4> {
    image.pixels.iter().map(|c| c.extend(0.0)).collect()
}

/// A guide as its `position_depth` and `normal` texels (normal w = 0).
pub fn pack_guide(guide: &Guide) -> (Vec<Vec4>, Vec<Vec4>) {
    let position_depth = guide
        .position
        .pixels
        .iter()
        .zip(&guide.depth.pixels)
        .map(|(p, z)| p.extend(*z))
        .collect();
    let normal = guide.normal.pixels.iter().map(|n| n.extend(0.0)).collect();
    (position_depth, normal)
}

/// Uploads `image` into a new device-local buffer (one submission, waited for).
pub fn upload_rgb(ctx: &Context, image: &ImageRgb, name: &str) -> Result<Buffer> {
    crate::check_pixels("uploaded image", image)?;
    check_side(&format!("image `{name}`"), image.width, image.height)?;
    Ok(ctx.create_buffer_with_data(
        &pack_rgb(image),
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::GpuOnly,
        name,
    )?)
}

/// Reads the first `width * height` texels of `buffer` back as an image (through a staging
/// copy when it is not mapped; the work writing it must have completed).
pub fn read_back_rgb(ctx: &Context, buffer: &Buffer, width: u32, height: u32) -> Result<ImageRgb> {
    check_buffer("read-back", buffer, width, height)?;
    let texels: Vec<Vec4> = ctx.read_back(buffer)?;
    let n = width as usize * height as usize;
    Ok(Image {
        width,
        height,
        pixels: texels[..n].iter().map(|t| t.truncate()).collect(),
    })
}

/// Refuses sizes outside 1..=[`MAX_SIDE`].
pub(crate) fn check_side(what: &str, width: u32, height: u32) -> Result<()> {
    if (1..=MAX_SIDE).contains(&width) && (1..=MAX_SIDE).contains(&height) {
        Ok(())
    } else {
        Err(GpuDenoiseError::BadSize {
            what: what.to_string(),
            width,
            height,
        })
    }
}

/// Refuses a buffer with room for fewer than `width * height` texels.
pub(crate) fn check_buffer(
    what: &'static str,
    buffer: &Buffer,
    width: u32,
    height: u32,
) -> Result<()> {
    let needed = width as u64 * height as u64 * TEXEL_BYTES;
    if buffer.size() >= needed {
        Ok(())
    } else {
        Err(GpuDenoiseError::BufferTooSmall {
            what,
            name: buffer.name().to_string(),
            size: buffer.size(),
            needed,
            width,
            height,
        })
    }
}

/// Refuses a guide whose size is not `width x height` or whose buffers are too small.
pub(crate) fn check_guide(
    what: &'static str,
    guide: &GuideView<'_>,
    pass: &str,
    width: u32,
    height: u32,
    why: &'static str,
) -> Result<()> {
    if guide.width != width || guide.height != height {
        return Err(GpuDenoiseError::SizeMismatch {
            what,
            got_w: guide.width,
            got_h: guide.height,
            pass: pass.to_string(),
            want_w: width,
            want_h: height,
            why,
        });
    }
    check_buffer(what, guide.position_depth, width, height)?;
    check_buffer(what, guide.normal, width, height)
}

/// A device-local output buffer of `width * height` texels.
pub(crate) fn output_buffer(ctx: &Context, width: u32, height: u32, name: &str) -> Result<Buffer> {
    Ok(ctx.create_buffer(
        width as u64 * height as u64 * TEXEL_BYTES,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::GpuOnly,
        name,
    )?)
}

/// One dispatch of `pipeline` writing `out`: the previous record's readers of `out` finish
/// before it is overwritten, and after the dispatch `out` is readable by any later shader.
/// The shape of every single-output pass (upsample, combine).
pub(crate) fn dispatch_into<P: bytemuck::Pod>(
    rec: &Recorder,
    cmd: vk::CommandBuffer,
    pipeline: &ComputePipeline,
    push: &P,
    out: &Buffer,
    groups: [u32; 3],
) -> Result<()> {
    rec.barrier(
        cmd,
        &[],
        &[BufferBarrier::new(
            out,
            Access::ShaderRead,
            Access::ShaderReadWrite,
        )],
    )?;
    pipeline.dispatch(cmd, push, groups)?;
    rec.barrier(
        cmd,
        &[],
        &[BufferBarrier::new(
            out,
            Access::ShaderReadWrite,
            Access::ShaderRead,
        )],
    )?;
    Ok(())
}

/// Workgroups covering `width x height` pixels.
pub(crate) fn groups(width: u32, height: u32) -> [u32; 3] {
    [width.div_ceil(LOCAL_SIZE), height.div_ceil(LOCAL_SIZE), 1]
}

/// Where a pass's commands go: under a debug label, or a timer scope (which labels too).
pub(crate) enum Scope<'t> {
    Label(&'t Recorder),
    Timer(&'t mut GpuTimer),
}

impl Scope<'_> {
    /// Runs `body` between the scope's begin and end, which are recorded even when `body`
    /// fails part-way, so labels and timer scopes stay balanced.
    pub(crate) fn run<T>(
        self,
        cmd: vk::CommandBuffer,
        name: &str,
        body: impl FnOnce() -> Result<T>,
    ) -> Result<T> {
        match self {
            Scope::Label(rec) => {
                rec.begin_label(cmd, name);
                let out = body();
                rec.end_label(cmd);
                out
            }
            Scope::Timer(timer) => {
                timer.begin(cmd, name);
                let out = body();
                timer.end(cmd);
                out
            }
        }
    }
}
