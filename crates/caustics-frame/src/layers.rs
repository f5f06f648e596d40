//! The frame's layers as images an engine samples ([`LayerImages`], with
//! [`GpuRenderSettings::layer_images`](crate::GpuRenderSettings::layer_images)): the last
//! pass of a frame composes the beauty, direct, surface-caustics, volumetric and environment
//! layers on the GPU as [`GpuRenderer::read_back`](crate::GpuRenderer::read_back) composes
//! them on the host (`shaders/frame/layers.comp`), then copies each into an RGBA32F image.
//!
//! State after `record_frame`: every image is in `SHADER_READ_ONLY_OPTIMAL`, its copy made
//! visible to shader reads of every stage by a barrier at the end of the frame's commands,
//! so the engine's later commands in the same queue sample them without a barrier of their
//! own. The next frame's copy waits for those reads (a barrier from shader reads of every
//! stage), so the engine may sample them until it records the next frame.

use caustics_gpu::{
    Access, Buffer, BufferBarrier, ComputePipeline, ComputePipelineDesc, Context, GpuTimer, Image,
    ImageBarrier, ImageDesc, MemoryLocation, Recorder, vk,
};

use crate::error::{Result, pass_err};

const SPIRV: &[u8] = include_bytes!("../../../shaders/spirv/frame/layers.comp.spv");
/// The pass's debug label and timer scope.
pub(crate) const LAYER_IMAGES: &str = "layer images";
/// The shader's workgroup side.
const LOCAL_SIZE: u32 = 8;
caustics_core::gpu_consts! {
    /// Bits of `LayersPush::flags`.
    const LAYERS_FLAGS = [
        /// The sky lights the scene (`sky` is set).
        const FLAG_SKY: u32 = 1;
        /// The surface caustics were gathered on the mirror branch too (`irradiance` holds
        /// 2n texels).
        const FLAG_MIRROR: u32 = 2;
    ];
}

/// The images of the last recorded frame's layers, each `width x height`, RGBA32F (linear
/// radiance, W m^-2 sr^-1, alpha 1), row 0 at the top, usage `SAMPLED` (and transfer), in
/// `SHADER_READ_ONLY_OPTIMAL` after the frame (see the module header). They add up as the
/// read-back layers: `beauty = direct + surface_caustics + volumetric + environment`.
#[derive(Clone, Copy)]
pub struct LayerImages<'a> {
    pub beauty: &'a Image,
    pub direct: &'a Image,
    pub surface_caustics: &'a Image,
    pub volumetric: &'a Image,
    pub environment: &'a Image,
}

/// The full-resolution buffers the layers are composed from.
pub(crate) struct LayerInputs<'a> {
    pub(crate) beauty: &'a Buffer,
    pub(crate) direct: &'a Buffer,
    pub(crate) transmittance: &'a Buffer,
    pub(crate) albedo: &'a Buffer,
    /// The surface-caustics irradiance: the main branch's n texels, then (with `mirror`) the
    /// mirror branch's.
    pub(crate) irradiance: &'a Buffer,
    pub(crate) mirror: bool,
    pub(crate) shade_points: &'a Buffer,
    pub(crate) reflection: &'a Buffer,
    pub(crate) environment: &'a Buffer,
    /// The sky light's irradiance on the main surface, when the sky lights the scene.
    pub(crate) sky: Option<&'a Buffer>,
    pub(crate) volumetric: &'a Buffer,
}

caustics_core::gpu_push! {
    /// The push constants of `layers.comp`.
    struct LayersPush {
        beauty: u64 as DenoiseIn,
        direct: u64 as DenoiseIn,
        transmittance: u64 as DenoiseIn,
        albedo: u64 as DenoiseIn,
        irradiance: u64 as DenoiseIn,
        shade_points: u64 as DenoiseIn,
        reflection: u64 as DenoiseIn,
        environment: u64 as DenoiseIn,
        sky: u64 as DenoiseIn,
        volumetric: u64 as DenoiseIn,
        dst: u64 as DenoiseOut,
        width: u32,
        height: u32,
        /// `FLAG_SKY`, `FLAG_MIRROR`.
        flags: u32,
        pad: u32,
    }
}

impl LayerImages<'_> {
    /// The GLSL of the pass's push constants and flags, which `cargo xtask codegen` writes to
    /// `shaders/common/generated/frame.glsl` (here, as the crate's only public door to this
    /// private module).
    #[doc(hidden)]
    pub const GLSL: caustics_core::gpu_layout::Header = caustics_core::gpu_layout::Header {
        name: "frame",
        doc: "The push constants and flags of the frame's layer-images and debug-view passes (shaders/frame/).",
        items: &[
            caustics_core::gpu_layout::Item::Consts(&LAYERS_FLAGS),
            caustics_core::gpu_layout::Item::Members(
                &<LayersPush as caustics_core::gpu_layout::GpuStruct>::LAYOUT,
            ),
            caustics_core::gpu_layout::Item::Consts(&crate::debug_view::DEBUG_MODES),
            caustics_core::gpu_layout::Item::Members(
                &<crate::debug_view::DebugViewPush as caustics_core::gpu_layout::GpuStruct>::LAYOUT,
            ),
            caustics_core::gpu_layout::Item::Consts(&crate::debug_view::DEBUG_LINE_MODES),
            caustics_core::gpu_layout::Item::Members(
                &<crate::debug_view::DebugLinesPush as caustics_core::gpu_layout::GpuStruct>::LAYOUT,
            ),
        ],
    };
}

/// The pass: its pipeline, the composed layers' buffer and the five images.
pub(crate) struct LayersPass {
    rec: Recorder,
    pipeline: ComputePipeline,
    width: u32,
    height: u32,
    /// Five layers of `width * height` vec4 each, in [`LayerImages`]' order.
    composed: Buffer,
    images: [Image; 5],
}

impl LayersPass {
    pub(crate) fn new(ctx: &Context, width: u32, height: u32) -> Result<Self> {
        let err = |e: &dyn std::fmt::Display| pass_err("layer images")(e);
        let pipeline = ctx
            .create_compute_pipeline(&ComputePipelineDesc {
                name: LAYER_IMAGES,
                spirv: SPIRV,
                push_constant_bytes: size_of::<LayersPush>() as u32,
                set_layouts: &[],
            })
            .map_err(|e| err(&e))?;
        let n = u64::from(width) * u64::from(height);
        let composed = ctx
            .create_buffer(
                5 * n * 16,
                vk::BufferUsageFlags::STORAGE_BUFFER
                    | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS
                    | vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::GpuOnly,
                "gpu frame composed layers",
            )
            .map_err(|e| err(&e))?;
        let image = |name| {
            ctx.create_image(&ImageDesc {
                name,
                format: vk::Format::R32G32B32A32_SFLOAT,
                extent: vk::Extent2D { width, height },
                usage: vk::ImageUsageFlags::SAMPLED,
            })
            .map_err(|e| err(&e))
        };
        Ok(Self {
            rec: ctx.recorder(),
            pipeline,
            width,
            height,
            composed,
            images: [
                image("gpu frame beauty")?,
                image("gpu frame direct")?,
                image("gpu frame surface caustics")?,
                image("gpu frame volumetric")?,
                image("gpu frame environment")?,
            ],
        })
    }

    /// The images (their contents are the last recorded frame's).
    pub(crate) fn images(&self) -> LayerImages<'_> {
        let [beauty, direct, surface_caustics, volumetric, environment] = &self.images;
        LayerImages {
            beauty,
            direct,
            surface_caustics,
            volumetric,
            environment,
        }
    }

    /// Records the composition and the copies into `cmd`, timed as [`LAYER_IMAGES`]. The
    /// inputs must be written before it (the frame's barriers to shader reads).
    pub(crate) fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &LayerInputs<'_>,
        timer: &mut GpuTimer,
    ) -> Result<()> {
        let err = |e: &dyn std::fmt::Display| pass_err("layer images")(e);
        let n = u64::from(self.width) * u64::from(self.height) * 16;
        let checks = [
            ("beauty", inputs.beauty, n),
            ("direct", inputs.direct, n),
            ("transmittance", inputs.transmittance, n),
            ("albedo", inputs.albedo, n),
            (
                "irradiance",
                inputs.irradiance,
                if inputs.mirror { 2 * n } else { n },
            ),
            ("shade points", inputs.shade_points, 2 * n),
            ("reflection", inputs.reflection, 2 * n),
            ("environment", inputs.environment, n),
            ("volumetric", inputs.volumetric, n),
        ];
        for (what, buffer, bytes) in checks.into_iter().chain(inputs.sky.map(|s| ("sky", s, n))) {
            if buffer.size() < bytes {
                return Err(err(&format!(
                    "the {what} buffer `{}` holds {} bytes, fewer than the {bytes} of the frame",
                    buffer.name(),
                    buffer.size()
                )));
            }
        }
        let push = LayersPush {
            beauty: inputs.beauty.device_address(),
            direct: inputs.direct.device_address(),
            transmittance: inputs.transmittance.device_address(),
            albedo: inputs.albedo.device_address(),
            irradiance: inputs.irradiance.device_address(),
            shade_points: inputs.shade_points.device_address(),
            reflection: inputs.reflection.device_address(),
            environment: inputs.environment.device_address(),
            sky: inputs.sky.map_or(0, |s| s.device_address()),
            volumetric: inputs.volumetric.device_address(),
            dst: self.composed.device_address(),
            width: self.width,
            height: self.height,
            flags: if inputs.sky.is_some() { FLAG_SKY } else { 0 }
                | if inputs.mirror { FLAG_MIRROR } else { 0 },
            pad: 0,
        };
        let rec = &self.rec;
        timer.begin(cmd, LAYER_IMAGES);
        let recorded = (|| -> caustics_gpu::Result<()> {
            // The last frame's copies read the buffer; the engine's reads of the images.
            rec.barrier(
                cmd,
                &[],
                &[BufferBarrier::new(
                    &self.composed,
                    Access::TransferRead,
                    Access::ShaderReadWrite,
                )],
            )?;
            self.pipeline.dispatch(
                cmd,
                &push,
                [
                    self.width.div_ceil(LOCAL_SIZE),
                    self.height.div_ceil(LOCAL_SIZE),
                    1,
                ],
            )?;
            let to_copy: Vec<ImageBarrier> = self
                .images
                .iter()
                .map(|i| ImageBarrier::discard(i, Access::ShaderRead, Access::TransferWrite))
                .collect();
            rec.barrier(
                cmd,
                &to_copy,
                &[BufferBarrier::new(
                    &self.composed,
                    Access::ShaderReadWrite,
                    Access::TransferRead,
                )],
            )?;
            for (k, image) in self.images.iter().enumerate() {
                rec.copy_buffer_to_image(cmd, &self.composed, k as u64 * n, image)?;
            }
            let to_read: Vec<ImageBarrier> = self
                .images
                .iter()
                .map(|i| ImageBarrier::new(i, Access::TransferWrite, Access::ShaderRead))
                .collect();
            rec.barrier(cmd, &to_read, &[])
        })();
        timer.end(cmd);
        recorded.map_err(|e| err(&e))
    }
}
