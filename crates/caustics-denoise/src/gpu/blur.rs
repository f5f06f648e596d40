//! The iterated cross-bilateral (à-trous) blur on the GPU: [`crate::cross_bilateral_blur`]
//! as a compute shader, for the half-resolution surface caustics
//! ([`super::DENOISE_SURFACE_CAUSTICS`]) and volumetrics ([`super::DENOISE_VOLUMETRICS`]).
//!
//! Inputs ([`BlurInputs`]): a noisy RGB image buffer and a [`GuideView`] of the pass's size
//! (layouts in the module header of [`super`]), [`BlurParams`] and an iteration count (0 to
//! [`MAX_ITERATIONS`]). Output ([`BlurOutputs`]): the filtered image in one of the pass's two
//! ping-pong buffers, valid until the next record. The input buffer is only read.
//!
//! Iteration `i` is one dispatch of `shaders/denoise/blur.comp` with taps `2^i` pixels apart
//! (clamped to the image's larger side, past which only the centre tap is inside anyway),
//! reading the input or the previous iteration's buffer and writing the other; zero iterations
//! are one copying dispatch. A barrier between dispatches makes each iteration's writes
//! visible to the next and keeps its writes from overtaking the previous iteration's reads.
//!
//! [`BlurPass::record_guided_timed`] is [`crate::variance_guided_blur`] instead: the input's
//! `w` holds each pixel's luminance variance, every iteration weighs the taps by it and
//! writes the filtered variance into its output's `w`.

use caustics_gpu::{
    Access, Buffer, BufferBarrier, ComputePipeline, ComputePipelineDesc, Context, GpuTimer,
    Recorder, vk,
};

use super::{
    GuideView, Result, Scope, check_buffer, check_guide, check_side, groups, output_buffer,
};
use crate::BlurParams;

const SPIRV: &[u8] = include_bytes!("../../../../shaders/spirv/denoise/blur.comp.spv");

/// The most iterations [`BlurPass::record`] accepts: at [`super::MAX_SIDE`] = 2^14 pixels,
/// iteration 15 already has only its centre tap inside the image.
pub const MAX_ITERATIONS: u32 = 16;

/// What one blur reads.
#[derive(Clone, Copy)]
pub struct BlurInputs<'a> {
    /// The noisy image, `vec4 rgb[width * height]`.
    pub image: &'a Buffer,
    /// The guide of the same size.
    pub guide: GuideView<'a>,
    pub params: &'a BlurParams,
    /// À-trous iterations, steps 1, 2, 4, ...; 0 copies the image.
    pub iterations: u32,
}

/// The filtered image: `vec4 rgb[width * height]` in [`Access::ShaderRead`].
#[derive(Clone, Copy)]
pub struct BlurOutputs<'a> {
    pub width: u32,
    pub height: u32,
    pub image: &'a Buffer,
}

caustics_core::gpu_push! {
    /// Push constants of `blur.comp`.
    pub(crate) struct BlurPush {
        src: u64 as DenoiseIn,
        dst: u64 as DenoiseOut,
        position_depth: u64 as DenoiseIn,
        normal: u64 as DenoiseIn,
        width: u32,
        height: u32,
        /// Pixels between taps; the host clamps it to max(width, height), past which only the
        /// centre tap is inside the image anyway, so that tap offsets never overflow.
        step: i32,
        sigma_depth: f32,
        depth_edge: f32,
        normal_power: f32,
        /// 1 / sigma_position^2 as the CPU computes it (0 when sigma_position is infinite).
        inv_position2: f32,
        /// [`crate::SIGMA_LUMINANCE`] for the variance-guided blur, 0 for the plain one.
        sigma_luminance: f32,
    }
}

/// The blur pass: its pipeline and two ping-pong buffers of one size.
pub struct BlurPass {
    rec: Recorder,
    pipeline: ComputePipeline,
    buffers: [Buffer; 2],
    /// Which of `buffers` the last record left the result in.
    current: usize,
    width: u32,
    height: u32,
    name: String,
}

impl BlurPass {
    /// Builds the pipeline and two `width x height` buffers, named after `name` (the debug
    /// label and timer name: [`super::DENOISE_SURFACE_CAUSTICS`] or
    /// [`super::DENOISE_VOLUMETRICS`]).
    pub fn new(ctx: &Context, name: &str, width: u32, height: u32) -> Result<Self> {
        check_side(&format!("blur pass `{name}`"), width, height)?;
        let pipeline = ctx.create_compute_pipeline(&ComputePipelineDesc {
            name,
            spirv: SPIRV,
            push_constant_bytes: size_of::<BlurPush>() as u32,
            set_layouts: &[],
        })?;
        let buffers = [
            output_buffer(ctx, width, height, &format!("{name} ping"))?,
            output_buffer(ctx, width, height, &format!("{name} pong"))?,
        ];
        Ok(Self {
            rec: ctx.recorder(),
            pipeline,
            buffers,
            current: 0,
            width,
            height,
            name: name.to_string(),
        })
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Records the blur into `cmd` under the debug label of the pass's name. Bad inputs are
    /// refused before anything is recorded.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &BlurInputs<'_>,
    ) -> Result<BlurOutputs<'_>> {
        self.record_scoped(cmd, inputs, None, false)
    }

    /// As [`BlurPass::record`], inside a scope of `timer` of the pass's name (which also
    /// labels it).
    pub fn record_timed(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &BlurInputs<'_>,
        timer: &mut GpuTimer,
    ) -> Result<BlurOutputs<'_>> {
        self.record_scoped(cmd, inputs, Some(timer), false)
    }

    /// As [`BlurPass::record`], variance-guided: the input image's `w` is each pixel's
    /// luminance variance (module docs).
    pub fn record_guided(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &BlurInputs<'_>,
    ) -> Result<BlurOutputs<'_>> {
        self.record_scoped(cmd, inputs, None, true)
    }

    /// As [`BlurPass::record_guided`], inside a scope of `timer` of the pass's name.
    pub fn record_guided_timed(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &BlurInputs<'_>,
        timer: &mut GpuTimer,
    ) -> Result<BlurOutputs<'_>> {
        self.record_scoped(cmd, inputs, Some(timer), true)
    }

    /// The four records: checked, then recorded in a scope of `timer` or under a label.
    fn record_scoped(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &BlurInputs<'_>,
        timer: Option<&mut GpuTimer>,
        guided: bool,
    ) -> Result<BlurOutputs<'_>> {
        self.check(inputs)?;
        let rec = self.rec.clone();
        let name = self.name.clone();
        let scope = match timer {
            Some(timer) => Scope::Timer(timer),
            None => Scope::Label(&rec),
        };
        scope.run(cmd, &name, || self.record_checked(cmd, inputs, guided))?;
        Ok(self.outputs())
    }

    /// The result of the last record (unspecified before the first).
    pub fn outputs(&self) -> BlurOutputs<'_> {
        BlurOutputs {
            width: self.width,
            height: self.height,
            image: &self.buffers[self.current],
        }
    }

    fn check(&self, inputs: &BlurInputs<'_>) -> Result<()> {
        inputs.params.validate()?;
        if inputs.iterations > MAX_ITERATIONS {
            return Err(super::GpuDenoiseError::TooManyIterations(inputs.iterations));
        }
        let (w, h) = (self.width, self.height);
        check_guide("blur guide", &inputs.guide, &self.name, w, h, "")?;
        check_buffer("blur input", inputs.image, w, h)
    }

    fn record_checked(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &BlurInputs<'_>,
        guided: bool,
    ) -> Result<()> {
        let (w, h) = (self.width, self.height);
        let p = inputs.params;
        let mut push = BlurPush {
            src: inputs.image.device_address(),
            dst: 0,
            position_depth: inputs.guide.position_depth.device_address(),
            normal: inputs.guide.normal.device_address(),
            width: w,
            height: h,
            step: 0,
            sigma_depth: p.sigma_depth,
            depth_edge: p.depth_edge,
            normal_power: p.normal_power,
            // The CPU's expression, so the position weight agrees bit for bit.
            inv_position2: 1.0 / (p.sigma_position * p.sigma_position),
            sigma_luminance: if guided { crate::SIGMA_LUMINANCE } else { 0.0 },
        };
        let [a, b] = &self.buffers;
        // Earlier readers of both buffers (the previous record's consumers) finish before
        // they are overwritten.
        self.rec.barrier(
            cmd,
            &[],
            &[
                BufferBarrier::new(a, Access::ShaderRead, Access::ShaderReadWrite),
                BufferBarrier::new(b, Access::ShaderRead, Access::ShaderReadWrite),
            ],
        )?;
        let dispatches = inputs.iterations.max(1);
        let max_step = w.max(h) as u64;
        for i in 0..dispatches {
            let (dst, other) = if i % 2 == 0 { (a, b) } else { (b, a) };
            push.dst = dst.device_address();
            push.step = if inputs.iterations == 0 {
                0
            } else {
                (1u64 << i).min(max_step) as i32
            };
            self.pipeline.dispatch(cmd, &push, groups(w, h))?;
            // This iteration's output becomes readable; the other buffer, which this
            // iteration read, becomes writable by the next.
            self.rec.barrier(
                cmd,
                &[],
                &[
                    BufferBarrier::new(dst, Access::ShaderReadWrite, Access::ShaderRead),
                    BufferBarrier::new(other, Access::ShaderRead, Access::ShaderReadWrite),
                ],
            )?;
            push.src = dst.device_address();
        }
        self.current = ((dispatches - 1) % 2) as usize;
        Ok(())
    }
}
