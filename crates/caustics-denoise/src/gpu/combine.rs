//! The final combine on the GPU: [`crate::combine()`] as a compute shader, labelled
//! [`super::COMBINE`]:
//!
//! ```text
//! lit = T * (direct + albedo * caustics_irradiance / pi) + volumetric
//! ```
//!
//! (the caustics irradiance becomes radiance through the Lambertian BRDF `albedo / pi`; see
//! `crate::combine` for the radiometry). Inputs ([`CombinePassInputs`]): full-resolution RGB
//! image buffers of the pass's size, the transmittance optional (`None` means 1). Output
//! ([`CombineOutputs`]): the lit image in the pass's buffer, valid until the next record.
//! Layouts: the module header of [`super`]. One dispatch of `shaders/denoise/combine.comp`.

use caustics_gpu::{Buffer, ComputePipeline, ComputePipelineDesc, Context, GpuTimer, Recorder, vk};

use super::{
    COMBINE, Result, Scope, check_buffer, check_side, dispatch_into, groups, output_buffer,
};

const SPIRV: &[u8] = include_bytes!("../../../../shaders/spirv/denoise/combine.comp.spv");

/// The buffers [`CombinePass`] adds up, the GPU counterpart of [`crate::CombineInputs`]; each
/// `vec4 rgb[width * height]` of the pass's size.
#[derive(Clone, Copy)]
pub struct CombinePassInputs<'a> {
    /// Radiance from every path other than the caustics, before the eye-path medium.
    pub direct: &'a Buffer,
    /// Diffuse albedo of the visible surface.
    pub albedo: &'a Buffer,
    /// Irradiance (W/m^2) of the surface caustics, denoised and upsampled.
    pub caustics_irradiance: &'a Buffer,
    /// Eye-path transmittance; `None` means 1.
    pub view_transmittance: Option<&'a Buffer>,
    /// In-scattered radiance along the eye ray (already attenuated), upsampled.
    pub volumetric: &'a Buffer,
}

/// The lit image: `vec4 rgb[width * height]` in [`Access::ShaderRead`](caustics_gpu::Access::ShaderRead).
#[derive(Clone, Copy)]
pub struct CombineOutputs<'a> {
    pub width: u32,
    pub height: u32,
    pub image: &'a Buffer,
}

caustics_core::gpu_push! {
    /// Push constants of `combine.comp`.
    pub(crate) struct CombinePush {
        direct: u64 as DenoiseIn,
        albedo: u64 as DenoiseIn,
        caustics_irradiance: u64 as DenoiseIn,
        view_transmittance: u64 as DenoiseIn,
        volumetric: u64 as DenoiseIn,
        dst: u64 as DenoiseOut,
        width: u32,
        height: u32,
        has_transmittance: u32,
        pad: u32,
    }
}

/// The combine pass: its pipeline and its output buffer.
pub struct CombinePass {
    rec: Recorder,
    pipeline: ComputePipeline,
    output: Buffer,
    width: u32,
    height: u32,
}

impl CombinePass {
    /// Builds the pipeline and a `width x height` output buffer.
    pub fn new(ctx: &Context, width: u32, height: u32) -> Result<Self> {
        check_side("combine pass", width, height)?;
        let pipeline = ctx.create_compute_pipeline(&ComputePipelineDesc {
            name: COMBINE,
            spirv: SPIRV,
            push_constant_bytes: size_of::<CombinePush>() as u32,
            set_layouts: &[],
        })?;
        Ok(Self {
            rec: ctx.recorder(),
            pipeline,
            output: output_buffer(ctx, width, height, "combine output")?,
            width,
            height,
        })
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }

    /// Records the combine into `cmd` under the debug label [`COMBINE`]. Bad inputs are
    /// refused before anything is recorded.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &CombinePassInputs<'_>,
    ) -> Result<CombineOutputs<'_>> {
        self.check(inputs)?;
        let rec = self.rec.clone();
        Scope::Label(&rec).run(cmd, COMBINE, || self.record_checked(cmd, inputs))?;
        Ok(self.outputs())
    }

    /// As [`CombinePass::record`], inside a scope of `timer` named [`COMBINE`] (which also
    /// labels it).
    pub fn record_timed(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &CombinePassInputs<'_>,
        timer: &mut GpuTimer,
    ) -> Result<CombineOutputs<'_>> {
        self.check(inputs)?;
        Scope::Timer(timer).run(cmd, COMBINE, || self.record_checked(cmd, inputs))?;
        Ok(self.outputs())
    }

    /// The result of the last record (unspecified before the first).
    pub fn outputs(&self) -> CombineOutputs<'_> {
        CombineOutputs {
            width: self.width,
            height: self.height,
            image: &self.output,
        }
    }

    fn check(&self, inputs: &CombinePassInputs<'_>) -> Result<()> {
        let (w, h) = (self.width, self.height);
        let named = [
            ("direct", Some(inputs.direct)),
            ("albedo", Some(inputs.albedo)),
            ("caustics irradiance", Some(inputs.caustics_irradiance)),
            ("view transmittance", inputs.view_transmittance),
            ("volumetric", Some(inputs.volumetric)),
        ];
        for (what, buffer) in named {
            if let Some(buffer) = buffer {
                check_buffer(what, buffer, w, h)?;
            }
        }
        Ok(())
    }

    fn record_checked(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &CombinePassInputs<'_>,
    ) -> Result<()> {
        let push = CombinePush {
            direct: inputs.direct.device_address(),
            albedo: inputs.albedo.device_address(),
            caustics_irradiance: inputs.caustics_irradiance.device_address(),
            view_transmittance: inputs.view_transmittance.map_or(0, |t| t.device_address()),
            volumetric: inputs.volumetric.device_address(),
            dst: self.output.device_address(),
            width: self.width,
            height: self.height,
            has_transmittance: inputs.view_transmittance.is_some() as u32,
            pad: 0,
        };
        dispatch_into(
            &self.rec,
            cmd,
            &self.pipeline,
            &push,
            &self.output,
            groups(self.width, self.height),
        )
    }
}
