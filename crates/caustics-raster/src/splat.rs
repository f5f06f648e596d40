//! Step 3's surface caustics (seed section 14.3.3): every caustics-map hit record is splatted
//! with a float atomic add into the half-resolution screen pixel it projects into, if the
//! G-buffer there sees the same surface; a second dispatch divides each pixel's flux by its
//! world-space footprint, giving irradiance.
//!
//! Inputs ([`SplatInputs`]): the G-buffer of the splat's resolution ([`GBufferOutputs`] of a
//! [`crate::gbuffer::GBufferPass`] made at that size) and its camera; one or more maps
//! ([`SplatMap`]): `CausticsMapHit` record buffers as `caustics_trace::workloads::
//! CausticsMapTrace` writes them (refracted, one-bounce and reflected maps all splat the
//! same way through the same shader), each with its texel count, channels and the flux one
//! texel carries before Fresnel and extinction (`LightView::texel_flux`: E * A_perp for the
//! sun); the medium's RGB extinction `sigma_t` (1/m); the acceptance test ([`Accept`]).
//!
//! Per hit record: flux = texel_flux * fresnel * exp(-sigma_t * distance) (RGB; under
//! dispersion, channel c's records add to channel c only), `distance` being the record's
//! ray length, the light's path through the medium from the water surface. Accepted when
//! the pixel's (instance, primitive) equal the record's ([`Accept::Ids`], the seed's
//! triangle-id match) or the record's view depth is within a relative tolerance of the
//! pixel's ([`Accept::Depth`], for surfaces whose triangles are smaller than a pixel).
//! The sun's texel flux is the same for every texel; a spot's varies per texel and is not
//! supported here yet (pass the sun).
//!
//! Irradiance (W/m^2): flux / (d^2 * Omega_pixel / |cos(view ray, normal)|) with d the
//! camera distance to the pixel's G-buffer point and Omega_pixel the pixel's solid angle
//! (`A cos^3` of its angle to the axis, A its area on the image plane at distance 1).
//!
//! Outputs ([`SplatOutputs`]), device-local, `vec4` per pixel `x + width * y`, row 0 at the
//! top, w 0 (the denoise RGB layout): `flux` (W) and `irradiance`.
//!
//! Float atomics: needs `shaderBufferFloat32AtomicAdd` (`Features::float_atomic_add`;
//! lavapipe and current desktop drivers have it); [`SplatPass::new`] refuses devices
//! without it ([`SplatError::NoFloatAtomics`]); a fixed-point uint fallback is not written.
//!
//! Shaders: `shaders/splat/splat.comp` (one dispatch per map) and
//! `shaders/splat/footprint.comp`, under the debug label "splat surface caustics", after a
//! fill of the flux buffer with zeros. Synchronisation: a compute barrier first (earlier
//! frames' reads of the outputs, the caustics-map trace's and G-buffer's writes), the caller's
//! reads wait for compute writes.

use std::sync::Arc;

use ash::vk;
use bytemuck::{Pod, Zeroable};
use caustics_core::shader_types::CausticsMapHit;
use caustics_gpu::{Buffer, ComputePipeline, Context, GpuError, MemoryLocation};
use glam::{Vec3, Vec4};

use crate::gbuffer::{CameraBasis, GBufferOutputs, dispatch_grid, pipeline, shader_barrier};

const SPLAT_SPV: &[u8] = include_bytes!("../../../shaders/spirv/splat/splat.comp.spv");
const FOOTPRINT_SPV: &[u8] = include_bytes!("../../../shaders/spirv/splat/footprint.comp.spv");

const NAME: &str = "splat surface caustics";

/// splat.comp's `MODE_*`.
const MODE_IDS: u32 = 0;
const MODE_DEPTH: u32 = 1;

/// Why the splat refused its inputs or failed.
#[derive(Debug, thiserror::Error)]
pub enum SplatError {
    #[error(
        "splat surface caustics: size {0}x{1} is not usable: both sides must be at least 1 and the pixel count at most 2^26"
    )]
    BadSize(u32, u32),
    #[error(
        "splat surface caustics: the device lacks shaderBufferFloat32AtomicAdd \
         (VK_EXT_shader_atomic_float), which the splat's atomic adds need"
    )]
    NoFloatAtomics,
    #[error("splat surface caustics: {0}")]
    BadInput(String),
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

pub type Result<T, E = SplatError> = std::result::Result<T, E>;

/// Which hits a pixel accepts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Accept {
    /// The pixel's G-buffer instance and primitive equal the hit's.
    Ids,
    /// The hit's view depth is within `relative_tolerance * depth` of the pixel's.
    Depth { relative_tolerance: f32 },
}

/// One map of hit records to splat.
#[derive(Clone, Copy)]
pub struct SplatMap<'a> {
    /// `channels * texels` `CausticsMapHit`, channel c of texel i at `i + c * texels`.
    pub records: &'a Buffer,
    pub texels: u32,
    /// 1, or 3 under dispersion.
    pub channels: u32,
    /// Flux of one texel before Fresnel and extinction (W per channel).
    pub texel_flux: Vec3,
}

/// What one splat depends on.
#[derive(Clone, Copy)]
pub struct SplatInputs<'a> {
    pub gbuffer: GBufferOutputs<'a>,
    /// The camera the G-buffer was traced with.
    pub camera: CameraBasis,
    pub maps: &'a [SplatMap<'a>],
    /// Extinction coefficient of the medium the records' rays travel through, 1/m.
    pub sigma_t: Vec3,
    pub accept: Accept,
}

/// The pass's outputs, valid once the recording ran.
#[derive(Clone, Copy)]
pub struct SplatOutputs<'a> {
    pub flux: &'a Buffer,
    pub irradiance: &'a Buffer,
    pub width: u32,
    pub height: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct SplatPush {
    origin: Vec4,
    right: Vec4,
    up: Vec4,
    texel_flux: Vec4,
    sigma_t: Vec4,
    records: u64,
    position_depth: u64,
    ids: u64,
    flux: u64,
    width: u32,
    height: u32,
    texels: u32,
    channels_mode: u32,
}

#[repr(C)]
#[derive(Clone, Copy, Pod, Zeroable)]
struct FootprintPush {
    origin: Vec4,
    right: Vec4,
    up: Vec4,
    flux: u64,
    position_depth: u64,
    normal: u64,
    irradiance: u64,
    width: u32,
    height: u32,
    pad: [u32; 2],
}

const _: () = {
    assert!(size_of::<SplatPush>() == 128);
    assert!(std::mem::offset_of!(SplatPush, records) == 80);
    assert!(size_of::<FootprintPush>() == 96);
    assert!(std::mem::offset_of!(FootprintPush, width) == 80);
};

/// The splat pass: pipelines and the flux and irradiance buffers of `width x height`.
pub struct SplatPass {
    ctx: Arc<Context>,
    width: u32,
    height: u32,
    splat: ComputePipeline,
    footprint: ComputePipeline,
    flux: Buffer,
    irradiance: Buffer,
}

impl SplatPass {
    /// A pass for a `width x height` (half-resolution) screen.
    pub fn new(ctx: &Arc<Context>, width: u32, height: u32) -> Result<Self> {
        let pixels = u64::from(width) * u64::from(height);
        if width == 0 || height == 0 || pixels > 1 << 26 {
            return Err(SplatError::BadSize(width, height));
        }
        if !ctx.features().float_atomic_add {
            return Err(SplatError::NoFloatAtomics);
        }
        let buffer = |what: &str| {
            ctx.create_buffer(
                pixels * 16,
                vk::BufferUsageFlags::STORAGE_BUFFER
                    | vk::BufferUsageFlags::TRANSFER_DST
                    | vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::GpuOnly,
                &format!("surface caustics {what}"),
            )
        };
        Ok(SplatPass {
            splat: pipeline(ctx, "splat", SPLAT_SPV, size_of::<SplatPush>())?,
            footprint: pipeline(
                ctx,
                "splat footprint",
                FOOTPRINT_SPV,
                size_of::<FootprintPush>(),
            )?,
            flux: buffer("flux")?,
            irradiance: buffer("irradiance")?,
            width,
            height,
            ctx: ctx.clone(),
        })
    }

    pub fn outputs(&self) -> SplatOutputs<'_> {
        SplatOutputs {
            flux: &self.flux,
            irradiance: &self.irradiance,
            width: self.width,
            height: self.height,
        }
    }

    /// Records the splat of every map and the footprint division into `cmd`.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &SplatInputs<'_>,
    ) -> Result<SplatOutputs<'_>> {
        self.check(inputs)?;
        let ctx = &*self.ctx;
        let compute = vk::PipelineStageFlags::COMPUTE_SHADER;
        let pixels = self.width * self.height;
        let (mode, tolerance) = match inputs.accept {
            Accept::Ids => (MODE_IDS, 0.0),
            Accept::Depth { relative_tolerance } => (MODE_DEPTH, relative_tolerance),
        };
        let [origin, right, up, _] = inputs.camera.push(tolerance);
        let g = &inputs.gbuffer;
        ctx.begin_label(cmd, NAME);
        let result = (|| -> Result<()> {
            // Earlier reads and writes of the flux buffer finish before the fill.
            let to_fill = vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::SHADER_WRITE)
                .dst_access_mask(vk::AccessFlags::TRANSFER_WRITE);
            let after_fill = vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
                .dst_access_mask(vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE);
            // SAFETY: `cmd` is recording on this device, outside a render pass; the flux
            // buffer has TRANSFER_DST usage and its size is a multiple of 4.
            unsafe {
                let d = ctx.device();
                d.cmd_pipeline_barrier(
                    cmd,
                    compute,
                    vk::PipelineStageFlags::TRANSFER,
                    vk::DependencyFlags::empty(),
                    &[to_fill],
                    &[],
                    &[],
                );
                d.cmd_fill_buffer(cmd, self.flux.raw(), 0, vk::WHOLE_SIZE, 0);
                d.cmd_pipeline_barrier(
                    cmd,
                    vk::PipelineStageFlags::TRANSFER,
                    compute,
                    vk::DependencyFlags::empty(),
                    &[after_fill],
                    &[],
                    &[],
                );
            }
            shader_barrier(ctx, cmd, compute);
            for map in inputs.maps {
                let records = map.texels * map.channels;
                if records == 0 {
                    continue;
                }
                let push = SplatPush {
                    origin,
                    right,
                    up,
                    texel_flux: map.texel_flux.extend(0.0),
                    sigma_t: inputs.sigma_t.extend(0.0),
                    records: map.records.device_address(),
                    position_depth: g.position_depth.device_address(),
                    ids: g.ids.device_address(),
                    flux: self.flux.device_address(),
                    width: self.width,
                    height: self.height,
                    texels: map.texels,
                    channels_mode: map.channels | (mode << 16),
                };
                self.splat.dispatch(cmd, &push, dispatch_grid(records))?;
            }
            shader_barrier(ctx, cmd, compute);
            let push = FootprintPush {
                origin,
                right,
                up,
                flux: self.flux.device_address(),
                position_depth: g.position_depth.device_address(),
                normal: g.normal.device_address(),
                irradiance: self.irradiance.device_address(),
                width: self.width,
                height: self.height,
                pad: [0; 2],
            };
            self.footprint.dispatch(cmd, &push, dispatch_grid(pixels))?;
            Ok(())
        })();
        ctx.end_label(cmd);
        result?;
        Ok(self.outputs())
    }

    fn check(&self, inputs: &SplatInputs<'_>) -> Result<()> {
        let g = &inputs.gbuffer;
        if (g.width, g.height) != (self.width, self.height) {
            return Err(SplatError::BadInput(format!(
                "the G-buffer is {}x{} but the splat is {}x{}; trace a G-buffer at the \
                 splat's resolution",
                g.width, g.height, self.width, self.height
            )));
        }
        if let Accept::Depth { relative_tolerance } = inputs.accept
            && !(relative_tolerance.is_finite() && relative_tolerance >= 0.0)
        {
            return Err(SplatError::BadInput(format!(
                "the depth tolerance must be finite and >= 0, got {relative_tolerance}"
            )));
        }
        if !inputs.sigma_t.is_finite() || inputs.sigma_t.min_element() < 0.0 {
            return Err(SplatError::BadInput(format!(
                "sigma_t must be finite and >= 0, got {}",
                inputs.sigma_t
            )));
        }
        for (k, map) in inputs.maps.iter().enumerate() {
            if map.channels != 1 && map.channels != 3 {
                return Err(SplatError::BadInput(format!(
                    "map {k} has {} channels; 1 or 3 expected",
                    map.channels
                )));
            }
            let needed = u64::from(map.texels)
                * u64::from(map.channels)
                * size_of::<CausticsMapHit>() as u64;
            if map.texels.checked_mul(map.channels).is_none() || map.records.size() < needed {
                return Err(SplatError::BadInput(format!(
                    "map {k}: buffer `{}` holds {} bytes, but {} texels x {} channels of \
                     48-byte records need {needed}",
                    map.records.name(),
                    map.records.size(),
                    map.texels,
                    map.channels
                )));
            }
            if !map.texel_flux.is_finite() {
                return Err(SplatError::BadInput(format!(
                    "map {k}: texel flux {} is not finite",
                    map.texel_flux
                )));
            }
        }
        Ok(())
    }
}
