//! 2x joint-bilateral upsampling on the GPU: [`crate::bilateral_upsample_with`] as a compute
//! shader, for the surface caustics ([`super::UPSAMPLE_SURFACE_CAUSTICS`]) and the
//! volumetrics ([`super::UPSAMPLE_VOLUMETRICS`]).
//!
//! Inputs ([`UpsampleInputs`]): the low-resolution RGB image buffer, the low and high
//! [`GuideView`]s (the high one of the pass's size, the low one `ceil(high / 2)` per axis, as
//! the CPU requires) and [`UpsampleParams`]. Output ([`UpsampleOutputs`]): the
//! high-resolution image in the pass's buffer, valid until the next record. Layouts: the
//! module header of [`super`]. One dispatch of `shaders/denoise/upsample.comp`, one
//! invocation per high pixel.
//!
//! [`UpsamplePass::record_reprojected`] is the same blend with the low coordinates and
//! depth of each high pixel found by projecting its guide position into the low image's
//! pinhole camera ([`LowCamera`]; `shaders/denoise/reproject.comp`), for a high guide that
//! sees other surface points than its pixel positions would say: the full-resolution
//! G-buffer seen through the water surface, gathering the surface caustics splatted and
//! denoised in the straight half-resolution view. Points behind that camera or outside its
//! image get 0; points another surface hides in the low view blend no tap and take the
//! nearest-depth fallback, the occluder's value; the output's w says which pixels blended
//! taps (1) and which did not (0: outside, behind, or the fallback), so that a caller can tell
//! the points the low view sees from the rest. For the same camera seen straight at an even
//! size it is plain upsampling up to the projection's rounding (`tests/gpu.rs`).

use caustics_gpu::{Buffer, ComputePipeline, ComputePipelineDesc, Context, GpuTimer, Recorder, vk};

use super::{
    GuideView, Result, Scope, check_buffer, check_guide, check_side, dispatch_into, groups,
    output_buffer,
};
use crate::{UpsampleParams, check_edge_params};

const SPIRV: &[u8] = include_bytes!("../../../../shaders/spirv/denoise/upsample.comp.spv");
const REPROJECT_SPIRV: &[u8] =
    include_bytes!("../../../../shaders/spirv/denoise/reproject.comp.spv");

/// The pinhole camera of the low image, for [`UpsamplePass::record_reprojected`]: pixel
/// `(x, y)` of a `w x h` image looks along `forward + u right + v up`, `u = (2 (x + 0.5) / w
/// - 1) tan_half_y aspect`, `v = (1 - 2 (y + 0.5) / h) tan_half_y`, `forward = up x right`
/// (caustics-raster's `CameraBasis`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LowCamera {
    pub origin: glam::Vec3,
    pub right: glam::Vec3,
    pub up: glam::Vec3,
    pub tan_half_y: f32,
    pub aspect: f32,
}

caustics_core::gpu_push! {
    /// Push constants of `reproject.comp`: the upsampling's, then the low camera's basis.
    pub(crate) struct ReprojectPush {
        upsample: UpsamplePush as ..,
        /// xyz the eye, w tan(fov_y / 2).
        origin: [f32; 4],
        /// xyz the unit right vector, w the aspect ratio.
        right: [f32; 4],
        /// xyz the unit up vector.
        up: [f32; 4],
    }
}

/// What one upsampling reads.
#[derive(Clone, Copy)]
pub struct UpsampleInputs<'a> {
    /// The low-resolution image, `vec4 rgb[low_width * low_height]`.
    pub low: &'a Buffer,
    /// The guide at the low resolution, `ceil(high / 2)` per axis.
    pub low_guide: GuideView<'a>,
    /// The guide at the pass's (high) resolution.
    pub high_guide: GuideView<'a>,
    pub params: &'a UpsampleParams,
}

/// The upsampled image: `vec4 rgb[width * height]` in [`Access::ShaderRead`](caustics_gpu::Access::ShaderRead).
#[derive(Clone, Copy)]
pub struct UpsampleOutputs<'a> {
    pub width: u32,
    pub height: u32,
    pub image: &'a Buffer,
}

caustics_core::gpu_push! {
    /// Push constants of `upsample.comp`.
    pub(crate) struct UpsamplePush {
        low: u64 as DenoiseIn,
        low_position_depth: u64 as DenoiseIn,
        low_normal: u64 as DenoiseIn,
        high_position_depth: u64 as DenoiseIn,
        high_normal: u64 as DenoiseIn,
        dst: u64 as DenoiseOut,
        low_width: u32,
        low_height: u32,
        high_width: u32,
        high_height: u32,
        sigma_depth: f32,
        depth_edge: f32,
        normal_power: f32,
        pad: u32,
    }
}

/// The upsampling pass: its pipeline and its full-resolution output buffer.
pub struct UpsamplePass {
    rec: Recorder,
    pipeline: ComputePipeline,
    reproject_pipeline: ComputePipeline,
    output: Buffer,
    width: u32,
    height: u32,
    name: String,
}

impl UpsamplePass {
    /// Builds the pipeline and a `width x height` (full-resolution) output buffer, named
    /// after `name` (the debug label and timer name:
    /// [`super::UPSAMPLE_SURFACE_CAUSTICS`] or [`super::UPSAMPLE_VOLUMETRICS`]).
    pub fn new(ctx: &Context, name: &str, width: u32, height: u32) -> Result<Self> {
        check_side(&format!("upsample pass `{name}`"), width, height)?;
        let pipeline = ctx.create_compute_pipeline(&ComputePipelineDesc {
            name,
            spirv: SPIRV,
            push_constant_bytes: size_of::<UpsamplePush>() as u32,
            set_layouts: &[],
        })?;
        let reproject_pipeline = ctx.create_compute_pipeline(&ComputePipelineDesc {
            name: &format!("{name} (reprojected)"),
            spirv: REPROJECT_SPIRV,
            push_constant_bytes: size_of::<ReprojectPush>() as u32,
            set_layouts: &[],
        })?;
        Ok(Self {
            rec: ctx.recorder(),
            pipeline,
            reproject_pipeline,
            output: output_buffer(ctx, width, height, &format!("{name} output"))?,
            width,
            height,
            name: name.to_string(),
        })
    }

    /// Width of the output (high resolution).
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Height of the output (high resolution).
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The low resolution the input must have: half the output's, rounded up.
    pub fn low_size(&self) -> (u32, u32) {
        (self.width.div_ceil(2), self.height.div_ceil(2))
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Records the upsampling into `cmd` under the debug label of the pass's name. Bad inputs
    /// are refused before anything is recorded.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &UpsampleInputs<'_>,
    ) -> Result<UpsampleOutputs<'_>> {
        self.check(inputs)?;
        let rec = self.rec.clone();
        let name = self.name.clone();
        Scope::Label(&rec).run(cmd, &name, || self.record_checked(cmd, inputs))?;
        Ok(self.outputs())
    }

    /// As [`UpsamplePass::record`], inside a scope of `timer` of the pass's name (which also
    /// labels it).
    pub fn record_timed(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &UpsampleInputs<'_>,
        timer: &mut GpuTimer,
    ) -> Result<UpsampleOutputs<'_>> {
        self.check(inputs)?;
        let name = self.name.clone();
        Scope::Timer(timer).run(cmd, &name, || self.record_checked(cmd, inputs))?;
        Ok(self.outputs())
    }

    /// As [`UpsamplePass::record_timed`], but each high pixel's low coordinates and depth
    /// come from projecting its guide position into `camera`, the low image's camera (see
    /// the module header). The output's w is 1 where the pixel blended low texels that see a
    /// surface like its own, 0 elsewhere.
    pub fn record_reprojected(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &UpsampleInputs<'_>,
        camera: &LowCamera,
        timer: &mut GpuTimer,
    ) -> Result<UpsampleOutputs<'_>> {
        self.check(inputs)?;
        let name = self.name.clone();
        let push = ReprojectPush {
            upsample: self.push(inputs),
            origin: camera.origin.extend(camera.tan_half_y).to_array(),
            right: camera.right.extend(camera.aspect).to_array(),
            up: camera.up.extend(0.0).to_array(),
        };
        Scope::Timer(timer).run(cmd, &name, || {
            dispatch_into(
                &self.rec,
                cmd,
                &self.reproject_pipeline,
                &push,
                &self.output,
                groups(self.width, self.height),
            )
        })?;
        Ok(self.outputs())
    }

    /// The result of the last record (unspecified before the first).
    pub fn outputs(&self) -> UpsampleOutputs<'_> {
        UpsampleOutputs {
            width: self.width,
            height: self.height,
            image: &self.output,
        }
    }

    fn check(&self, inputs: &UpsampleInputs<'_>) -> Result<()> {
        let p = inputs.params;
        check_edge_params(p.sigma_depth, p.depth_edge, p.normal_power)?;
        let (w, h) = (self.width, self.height);
        let (lw, lh) = self.low_size();
        check_guide("high guide", &inputs.high_guide, &self.name, w, h, "")?;
        check_guide(
            "low guide",
            &inputs.low_guide,
            &self.name,
            lw,
            lh,
            " (half its output size, rounded up)",
        )?;
        check_buffer("low image", inputs.low, lw, lh)
    }

    fn record_checked(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &UpsampleInputs<'_>,
    ) -> Result<()> {
        let push = self.push(inputs);
        dispatch_into(
            &self.rec,
            cmd,
            &self.pipeline,
            &push,
            &self.output,
            groups(self.width, self.height),
        )
    }

    fn push(&self, inputs: &UpsampleInputs<'_>) -> UpsamplePush {
        let (lw, lh) = self.low_size();
        let p = inputs.params;
        UpsamplePush {
            low: inputs.low.device_address(),
            low_position_depth: inputs.low_guide.position_depth.device_address(),
            low_normal: inputs.low_guide.normal.device_address(),
            high_position_depth: inputs.high_guide.position_depth.device_address(),
            high_normal: inputs.high_guide.normal.device_address(),
            dst: self.output.device_address(),
            low_width: lw,
            low_height: lh,
            high_width: self.width,
            high_height: self.height,
            sigma_depth: p.sigma_depth,
            depth_edge: p.depth_edge,
            normal_power: p.normal_power,
            pad: 0,
        }
    }
}
