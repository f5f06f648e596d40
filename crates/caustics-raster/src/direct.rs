//! Direct light of the camera G-buffer on the GPU, the direct layer of caustics-reference's
//! camera paths: at the surface each camera branch reaches (the main branch of
//! [`GBufferPass::record_through_water`] and its mirror branch), `albedo / pi * E * max(0,
//! n . -d)` for the sun, or `albedo / pi * I * max(0, n . -d) / r^2` inside a spot's cone
//! (`d` the unit direction from the spot to the point at distance r; the cone's edge is hard,
//! as `Light::Spot` defines it), where the light sees the point, times the branch's
//! throughput. The visibility comes from a `Visibility` query of the G-buffer's
//! `shade_points` toward the light with the objects' and the water's masks, as the reference's
//! shadow rays: light reaching a point under the water came through the surface and belongs
//! to the surface-caustics layer.
//!
//! Inputs ([`DirectInputs`]): the G-buffer's outputs and water outputs, the visibility
//! (`u32` per shade point, 1 visible), the volumetric radiance and the scene's light (written
//! per recording into a small host-visible buffer the shader reads, since the push constants'
//! 128 bytes hold only the buffer addresses). Outputs
//! ([`DirectOutputs`], `vec4 rgb[width * height]`, w 0, the denoise layout): `direct` (the
//! main surface's radiance before the eye path: the combine's `direct`, which it multiplies
//! by the view transmittance), `direct_layer` (transmittance x that plus the mirror branch's
//! direct light: the direct layer the camera receives) and `additive` (volumetric +
//! environment + sky light + the mirror branch's direct light and, given their irradiance,
//! its surface caustics: the combine's `volumetric` input, added after the transmittance), so the combine's output is the beauty. With a sky
//! irradiance input (sky probes, `GBufferPass::record_sky_probes`, denoised and gathered at
//! full resolution) the sky light of the main surface, transmittance x albedo / pi x E_sky,
//! joins the additive radiance: the reference's sky-lit part of the environment layer.
//!
//! Shader: `shaders/direct/direct.comp`, one invocation per pixel, under the debug label
//! "direct light"; the caller's reads wait for compute writes.
//!
//! [`GBufferPass::record_through_water`]: crate::GBufferPass::record_through_water

use std::sync::Arc;

use ash::vk;
use caustics_core::gpu_layout::{GpuStruct, Header, Item};
use caustics_core::scene::Light;
use caustics_gpu::{Buffer, ComputePipeline, Context, GpuError, MemoryLocation};

use crate::gbuffer::{
    GBufferOutputs, GBufferWaterOutputs, dispatch_grid, pipeline, shader_barrier,
};

const SPV: &[u8] = include_bytes!("../../../shaders/spirv/direct/direct.comp.spv");

const NAME: &str = "direct light";

/// Why the direct-light pass refused its inputs or failed.
#[derive(Debug, thiserror::Error)]
pub enum DirectError {
    #[error("direct light: {0}")]
    BadInput(String),
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

pub type Result<T, E = DirectError> = std::result::Result<T, E>;

/// What the pass reads.
#[derive(Clone, Copy)]
pub struct DirectInputs<'a> {
    pub gbuffer: GBufferOutputs<'a>,
    pub water: GBufferWaterOutputs<'a>,
    /// `2 * width * height` u32: the sun visibility of `water.shade_points`.
    pub visible: &'a Buffer,
    /// `vec4 rgb[width * height]` in-scattered radiance.
    pub volumetric: &'a Buffer,
    /// `vec4 rgb[width * height]` sky irradiance (W/m^2) at the main surface, or `None`
    /// where the sky lights no surface.
    pub sky_irradiance: Option<&'a Buffer>,
    /// `vec4 rgb[2 * width * height]` surface-caustics irradiance (W/m^2), the mirror
    /// branch's point of pixel `i` at `width * height + i` (the world-space gather's layout),
    /// or `None`: the mirror image's caustics, `reflection[count + i] * E / pi`, join the
    /// additive radiance.
    pub mirror_caustics: Option<&'a Buffer>,
    /// The scene's light: the sun (unit travel direction, irradiance in W/m^2) or a spot
    /// (position, cone axis and half-angle, intensity in W/sr).
    pub light: Light,
}

/// The pass's images (see the module header), valid once the recording ran.
#[derive(Clone, Copy)]
pub struct DirectOutputs<'a> {
    pub direct: &'a Buffer,
    pub direct_layer: &'a Buffer,
    pub additive: &'a Buffer,
}

caustics_core::gpu_push! {
    struct DirectPush {
        shade_points: u64 as Vec4Array,
        normal: u64 as Vec4Array,
        albedo: u64 as Vec4Array,
        transmittance: u64 as Vec4Array,
        environment: u64 as Vec4Array,
        reflection: u64 as Vec4Array,
        visible: u64 as UintArray,
        volumetric: u64 as Vec4Array,
        direct: u64 as Vec4Array,
        direct_layer: u64 as Vec4Array,
        additive: u64 as Vec4Array,
        sky_irradiance: u64 as Vec4Array,
        mirror_caustics: u64 as Vec4Array,
        light: u64 as DirectLight,
        count: u32,
        flags: u32,
    }
}

caustics_core::gpu_consts! {
    /// Bits of `DirectPush::flags`.
    const DIRECT_FLAGS = [
        /// The sky lights the scene (`sky_irradiance` is set).
        const FLAG_SKY: u32 = 1;
        /// The mirror branch's caustics are added (`mirror_caustics` is set).
        const FLAG_MIRROR_CAUSTICS: u32 = 2;
    ];
}

caustics_core::gpu_struct! {
    /// The light as `shaders/direct/direct.comp` reads it (the buffer-reference block
    /// `DirectLight`): `position_kind` is the sun's unit travel direction with w 0, or the
    /// spot's position with w 1; `axis_cos` the spot's unit cone axis and the cosine of its
    /// half-angle; `radiant` the sun's irradiance or the spot's intensity.
    struct DirectLight {
        position_kind: [f32; 4],
        axis_cos: [f32; 4],
        radiant: [f32; 4],
    }
}

/// The GLSL of the pass's light record, push constants and flags,
/// `shaders/common/generated/direct.glsl`.
pub(crate) const GLSL: Header = Header {
    name: "direct",
    doc: "The light record, push constants and flags of the direct-light pass (shaders/direct/).",
    items: &[
        Item::Consts(&DIRECT_FLAGS),
        Item::Members(&DirectLight::LAYOUT),
        Item::Members(&DirectPush::LAYOUT),
    ],
};

impl DirectLight {
    fn new(light: &Light) -> Self {
        match *light {
            Light::Directional {
                direction,
                irradiance,
            } => DirectLight {
                position_kind: direction.normalize_or_zero().extend(0.0).to_array(),
                axis_cos: [0.0; 4],
                radiant: irradiance.extend(0.0).to_array(),
            },
            Light::Spot {
                position,
                direction,
                cone_angle_deg,
                intensity,
            } => DirectLight {
                position_kind: position.extend(1.0).to_array(),
                axis_cos: direction
                    .normalize_or_zero()
                    .extend(cone_angle_deg.to_radians().cos())
                    .to_array(),
                radiant: intensity.extend(0.0).to_array(),
            },
        }
    }
}

/// The direct-light pass: its pipeline and output images for one size.
pub struct DirectPass {
    ctx: Arc<Context>,
    width: u32,
    height: u32,
    pipeline: ComputePipeline,
    direct: Buffer,
    direct_layer: Buffer,
    additive: Buffer,
    /// The light of the last recording ([`DirectLight`]), host-visible: the renderer waits
    /// for each frame before recording the next, so rewriting it never races the GPU.
    light: Buffer,
}

impl DirectPass {
    pub fn new(ctx: &Arc<Context>, width: u32, height: u32) -> Result<Self> {
        let pixels = u64::from(width) * u64::from(height);
        if pixels == 0 || pixels > 1 << 26 {
            return Err(DirectError::BadInput(format!(
                "size {width}x{height}: both sides must be at least 1 and the pixel count at most 2^26"
            )));
        }
        let buffer = |what: &str| {
            ctx.create_buffer(
                pixels * 16,
                vk::BufferUsageFlags::STORAGE_BUFFER
                    | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS
                    | vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::GpuOnly,
                &format!("direct light {what}"),
            )
        };
        Ok(Self {
            pipeline: pipeline(ctx, NAME, SPV, size_of::<DirectPush>())?,
            direct: buffer("direct")?,
            direct_layer: buffer("direct layer")?,
            additive: buffer("additive")?,
            light: ctx.create_buffer(
                size_of::<DirectLight>() as u64,
                vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
                MemoryLocation::CpuToGpu,
                "direct light light",
            )?,
            width,
            height,
            ctx: ctx.clone(),
        })
    }

    pub fn outputs(&self) -> DirectOutputs<'_> {
        DirectOutputs {
            direct: &self.direct,
            direct_layer: &self.direct_layer,
            additive: &self.additive,
        }
    }

    /// Records the pass into `cmd`; the inputs' writes must be visible to compute reads.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &DirectInputs<'_>,
    ) -> Result<DirectOutputs<'_>> {
        let g = &inputs.gbuffer;
        if (g.width, g.height) != (self.width, self.height) {
            return Err(DirectError::BadInput(format!(
                "the G-buffer is {}x{} but the pass is {}x{}",
                g.width, g.height, self.width, self.height
            )));
        }
        let count = self.width * self.height;
        let pixels = u64::from(count);
        for (what, b, bytes) in [
            ("visibility", inputs.visible, 8 * pixels),
            ("volumetric", inputs.volumetric, 16 * pixels),
            ("shade points", inputs.water.shade_points, 32 * pixels),
            ("reflection", inputs.water.reflection, 32 * pixels),
            (
                "sky irradiance",
                inputs.sky_irradiance.unwrap_or(inputs.volumetric),
                16 * pixels,
            ),
            (
                "mirror caustics",
                inputs.mirror_caustics.unwrap_or(inputs.water.shade_points),
                32 * pixels,
            ),
        ] {
            if b.size() < bytes {
                return Err(DirectError::BadInput(format!(
                    "{what} buffer `{}` holds {} bytes, fewer than the {bytes} of {}x{} pixels",
                    b.name(),
                    b.size(),
                    self.width,
                    self.height
                )));
            }
        }
        self.ctx
            .upload_slice(&mut self.light, &[DirectLight::new(&inputs.light)])?;
        let push = DirectPush {
            shade_points: inputs.water.shade_points.device_address(),
            normal: g.normal.device_address(),
            albedo: g.albedo.device_address(),
            transmittance: inputs.water.transmittance.device_address(),
            environment: inputs.water.environment.device_address(),
            reflection: inputs.water.reflection.device_address(),
            visible: inputs.visible.device_address(),
            volumetric: inputs.volumetric.device_address(),
            direct: self.direct.device_address(),
            direct_layer: self.direct_layer.device_address(),
            additive: self.additive.device_address(),
            sky_irradiance: inputs.sky_irradiance.map_or(0, |b| b.device_address()),
            mirror_caustics: inputs.mirror_caustics.map_or(0, |b| b.device_address()),
            light: self.light.device_address(),
            count,
            flags: if inputs.sky_irradiance.is_some() {
                FLAG_SKY
            } else {
                0
            } | if inputs.mirror_caustics.is_some() {
                FLAG_MIRROR_CAUSTICS
            } else {
                0
            },
        };
        let ctx = &*self.ctx;
        ctx.begin_label(cmd, NAME);
        shader_barrier(ctx, cmd, vk::PipelineStageFlags::COMPUTE_SHADER);
        let result = self.pipeline.dispatch(cmd, &push, dispatch_grid(count));
        shader_barrier(ctx, cmd, vk::PipelineStageFlags::COMPUTE_SHADER);
        ctx.end_label(cmd);
        result?;
        Ok(self.outputs())
    }
}
