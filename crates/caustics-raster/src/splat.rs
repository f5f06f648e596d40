//! Step 3's surface caustics (seed section 14.3.3): every caustics-map hit record is splatted
//! with an atomic add into the half-resolution screen pixel it projects into, if the
//! G-buffer there sees the same surface; a second dispatch divides each pixel's flux by its
//! world-space footprint, giving irradiance.
//!
//! Inputs ([`SplatInputs`]): the G-buffer of the splat's resolution ([`GBufferOutputs`] of a
//! [`crate::gbuffer::GBufferPass`] made at that size) and its camera; one or more maps
//! ([`SplatMap`]): `CausticsMapHit` record buffers as `caustics_trace::workloads::
//! CausticsMapTrace` writes them (refracted, one-bounce and reflected maps all splat through
//! the same shader), each with its texel count, channels, the flux its texels carry before
//! Fresnel and extinction ([`TexelFlux`], from the [`LightView`]) and the light path it
//! stands for ([`SplatPath`]); the medium's RGB extinction `sigma_t` (1/m); the acceptance
//! test ([`Accept`]).
//!
//! Per hit record of texel `(x, y)`: flux = `Phi(x, y) * fresnel * exp(-sigma_t * distance)`
//! (RGB; under dispersion, channel c's records add to channel c only), `distance` being the
//! record's ray length. `Phi` is DESIGN.md's texel flux: `E * A_perp` for the sun (the same
//! for every texel), `I * Omega(x, y)` inside a spot's cone and 0 outside it, `Omega`
//! evaluated as `A cos^3` at the texel centre (see [`TexelFlux`]); the spot emits uniformly
//! inside its cone, as `caustics_core::scene::Light::Spot` and the reference renderer's
//! emitter define it (photons uniform over the cone's solid angle, each `I * Omega_cone / N`).
//! The paths: [`SplatPath::Refracted`], `fresnel` the transmittance and the extinction along
//! the refracted ray; [`SplatPath::Reflected`], `fresnel` the reflectance and no extinction
//! (the rays run in air above the water); [`SplatPath::Bounce`], the one-bounce map, whose
//! records carry their refracted parent's transmittance, times the parent's extinction and the
//! albedo of the surface the parent hit (a diffuse surface sends on albedo times the flux it
//! receives; the seed's one-bounce map sends all of it along the mirror direction).
//! Accepted when the pixel's (instance, primitive) equal the record's ([`Accept::Ids`], the
//! seed's triangle-id match) or the record's view depth is within a relative tolerance of the
//! pixel's ([`Accept::Depth`], for surfaces whose triangles are smaller than a pixel).
//!
//! Irradiance (W/m^2): flux / (d^2 * Omega_pixel / |cos(view ray, normal)|) with d the
//! camera distance to the pixel's G-buffer point and Omega_pixel the pixel's solid angle
//! (`A cos^3` of its angle to the axis, A its area on the image plane at distance 1).
//!
//! Outputs ([`SplatOutputs`]), device-local, `vec4` per pixel `x + width * y`, row 0 at the
//! top, w 0 (the denoise RGB layout): `flux` (W) and `irradiance`.
//!
//! Accumulation ([`Accumulation`]): float atomic adds where the device has
//! `shaderBufferFloat32AtomicAdd` (`Features::float_atomic_add`; lavapipe and current desktop
//! drivers have it), else 64-bit fixed point kept as two u32 words per channel and added with
//! 32-bit integer atomics (the low word's carry goes to the high word), then converted back
//! to watts; chosen from the device's features by [`Accumulation::Auto`], or forced.
//!
//! Fixed point: with `R` the records of all maps splatted in one record and `B` an upper
//! bound on one record's flux in any channel (the largest texel flux of any map: Fresnel
//! factors, extinction and albedo are at most 1), the scale is `2^62 / (R * B)` units per
//! watt and each record adds at most `2^62 / R` units (a larger or non-finite value
//! saturates there). So even if every record of every map landed in one pixel, a channel's
//! sum stays at or below 2^62 < 2^64: it cannot wrap, whatever the map size. At three maps
//! of three channels of 4096^2 texels (R = 1.5e8 = 2^27.2) one unit is `B * 2^-34.8 =
//! 3.3e-11 B`. The quantisation error of a pixel of `n` records is then under `n` units
//! (truncation) plus the f32 rounding of each scaled record and of the conversion back (four
//! roundings of 2^-24 of the pixel's flux `S` in all), while the float path's `n` additions
//! each round by up to 2^-24 of `S`: the two agree within `(n + 4) 2^-24 S + n` units, about
//! `1e-5 S` for a pixel of 100 records (tests/splat_paths.rs checks that bound).
//!
//! Shaders: `shaders/splat/splat.comp` or `splat_fixed.comp` (one dispatch per map; body in
//! `shaders/common/splat.glsl`), `fixed_to_float.comp` (fixed point only) and
//! `shaders/splat/footprint.comp`, under the debug label "splat surface caustics", after the
//! per-map parameters are written (`vkCmdUpdateBuffer`) and the accumulator filled with zeros.
//! Synchronisation: a compute barrier first (earlier frames' reads of the outputs, the
//! caustics-map trace's and G-buffer's writes), the caller's reads wait for compute writes.

use std::sync::Arc;

use ash::vk;
use caustics_core::gpu_layout::{GpuStruct, Header, Item};
use caustics_core::shader_types::CausticsMapHit;
use caustics_gpu::{Buffer, ComputePipeline, Context, GpuError, MemoryLocation};
use glam::{Vec3, Vec4};

use crate::gbuffer::{
    CameraBasis, GBufferOutputs, dispatch_grid, pipeline, shader_barrier, transfer_for_compute,
};
use crate::light_view::{LightView, Projection};

const SPLAT_SPV: &[u8] = include_bytes!("../../../shaders/spirv/splat/splat.comp.spv");
const SPLAT_FIXED_SPV: &[u8] = include_bytes!("../../../shaders/spirv/splat/splat_fixed.comp.spv");
const FIXED_TO_FLOAT_SPV: &[u8] =
    include_bytes!("../../../shaders/spirv/splat/fixed_to_float.comp.spv");
const FOOTPRINT_SPV: &[u8] = include_bytes!("../../../shaders/spirv/splat/footprint.comp.spv");

const NAME: &str = "splat surface caustics";

caustics_core::gpu_consts! {
    /// `SplatPush::mode`: how a record's pixel accepts it ([`Accept`]).
    const SPLAT_MODES = [
        /// The pixel's (instance, primitive) equal the record's.
        const MODE_IDS: u32 = 0;
        /// The record's view depth is within up.w * depth of the pixel's.
        const MODE_DEPTH: u32 = 1;
    ];
}

caustics_core::gpu_consts! {
    /// Bits of `SplatMapParams::flags`.
    pub(crate) const MAP_FLAGS = [
        /// The records are one-bounce hits: each also carries its parent refracted record's
        /// extinction and the albedo of the surface the parent hit.
        pub(crate) const FLAG_BOUNCE: u32 = 1;
    ];
}

/// The most maps one record can splat (the size of the per-map parameter buffer).
pub const MAX_MAPS: usize = 8;

/// Bytes of the fixed-point accumulator per pixel: a low and a high u32 per channel, padded
/// to 32.
const FIXED_PIXEL_BYTES: u64 = 32;
/// The fixed-point sums' ceiling, 2^62 units (module docs, "Fixed point").
const FIXED_CEILING: f64 = 4_611_686_018_427_387_904.0;

/// Why the splat refused its inputs or failed.
#[derive(Debug, thiserror::Error)]
pub enum SplatError {
    #[error(
        "splat surface caustics: size {0}x{1} is not usable: both sides must be at least 1 and the pixel count at most 2^26"
    )]
    BadSize(u32, u32),
    #[error(
        "splat surface caustics: float accumulation was asked for, but the device lacks \
         shaderBufferFloat32AtomicAdd (VK_EXT_shader_atomic_float); use \
         Accumulation::Auto or Accumulation::FixedPoint"
    )]
    NoFloatAtomics,
    #[error("splat surface caustics: {0}")]
    BadInput(String),
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

pub type Result<T, E = SplatError> = std::result::Result<T, E>;

/// How the splat adds flux into pixels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Accumulation {
    /// Float atomics where the device has them, else fixed point.
    #[default]
    Auto,
    /// Float atomic adds (`shaderBufferFloat32AtomicAdd`).
    Float,
    /// 64-bit fixed point with 32-bit integer atomics (module docs, "Fixed point").
    FixedPoint,
}

/// Which hits a pixel accepts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Accept {
    /// The pixel's G-buffer instance and primitive equal the hit's.
    Ids,
    /// The hit's view depth is within `relative_tolerance * depth` of the pixel's.
    Depth { relative_tolerance: f32 },
}

/// The flux (W per channel) each texel of a map carries before Fresnel and extinction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TexelFlux {
    /// Every texel the same: the sun's `E * A_perp` (`LightView::texel_flux`).
    Uniform(Vec3),
    /// A spot light's map of `map_size^2` texels in its square frustum of half-angle
    /// `atan(tan_half_angle)`: `intensity * Omega` inside the cone (the texel centre's NDC in
    /// the unit disk, the caustics-map pass's test), 0 outside, with `Omega = A cos^3`,
    /// `A = (2 tan_half_angle / map_size)^2` and `cos` the centre ray's angle to the axis.
    /// The centre-point rule differs from the exact solid angle
    /// (`LightView::texel_solid_angle`) by a relative `O(A)`, below 3e-4 at 64^2 and 45
    /// degrees; unlike the exact difference of four `atan`s it keeps its f32 precision at
    /// 4096^2, where a texel's solid angle is 1e-7 of the terms.
    Spot {
        intensity: Vec3,
        tan_half_angle: f32,
        map_size: u32,
    },
}

impl TexelFlux {
    /// The texel flux of an `map_size x map_size` caustics map of `view`.
    pub fn from_view(view: &LightView, map_size: u32) -> TexelFlux {
        match view.projection {
            Projection::Parallel { .. } => TexelFlux::Uniform(view.texel_flux(0, 0, map_size)),
            Projection::Perspective {
                half_angle,
                intensity,
                ..
            } => TexelFlux::Spot {
                intensity,
                tan_half_angle: half_angle.tan(),
                map_size,
            },
        }
    }

    /// Texel `texel`'s (`x + map_size * y`) flux, by the shader's formula.
    pub fn at(&self, texel: u32) -> Vec3 {
        match *self {
            TexelFlux::Uniform(phi) => phi,
            TexelFlux::Spot {
                intensity,
                tan_half_angle: t,
                map_size: n,
            } => {
                let n = n.max(1);
                let inv = 2.0 / n as f32;
                let ndc = glam::Vec2::new((texel % n) as f32, (texel / n) as f32)
                    .map(|c| (c + 0.5) * inv - 1.0);
                let q = ndc.dot(ndc);
                if q > 1.0 {
                    return Vec3::ZERO;
                }
                let r2 = 1.0 + t * t * q;
                let side = inv * t;
                intensity * (side * side / (r2 * r2.sqrt()))
            }
        }
    }

    /// An upper bound on any texel's flux in any channel: the uniform flux, or the spot's
    /// axial texel (`cos = 1`).
    pub fn bound(&self) -> f32 {
        match *self {
            TexelFlux::Uniform(phi) => phi.max_element(),
            TexelFlux::Spot {
                intensity,
                tan_half_angle,
                map_size,
            } => {
                let side = 2.0 * tan_half_angle / map_size.max(1) as f32;
                intensity.max_element() * side * side
            }
        }
    }
}

/// The light path a map's records stand for, which sets their extinction and weights.
#[derive(Clone, Copy)]
pub enum SplatPath<'a> {
    /// Refracted into the water: `fresnel` is the transmittance, extinction along the ray.
    Refracted,
    /// Reflected by the water into the air above: `fresnel` is the reflectance, no extinction.
    Reflected,
    /// The one-bounce map: the record's refracted parent (`parents`, the refracted map's
    /// records in the same layout) adds its extinction and the albedo of the surface it hit,
    /// `albedo[instance]` (rgb, `albedo_count` entries; instances beyond it bounce nothing).
    Bounce {
        parents: &'a Buffer,
        albedo: &'a Buffer,
        albedo_count: u32,
    },
}

/// One map of hit records to splat.
#[derive(Clone, Copy)]
pub struct SplatMap<'a> {
    /// `channels * texels` `CausticsMapHit`, channel c of texel i at `i + c * texels`.
    pub records: &'a Buffer,
    pub texels: u32,
    /// 1, or 3 under dispersion.
    pub channels: u32,
    /// Flux of each texel before Fresnel and extinction.
    pub texel_flux: TexelFlux,
    pub path: SplatPath<'a>,
}

/// What one splat depends on.
#[derive(Clone, Copy)]
pub struct SplatInputs<'a> {
    pub gbuffer: GBufferOutputs<'a>,
    /// The camera the G-buffer was traced with.
    pub camera: CameraBasis,
    /// At most [`MAX_MAPS`].
    pub maps: &'a [SplatMap<'a>],
    /// Extinction coefficient of the medium the refracted records' rays travel through, 1/m.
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

caustics_core::gpu_struct! {
    /// One map's parameters as the splat and the caustics gather read them
    /// (`shaders/common/caustics_flux.glsl`), 80 bytes.
    pub(crate) struct SplatMapParams {
        /// rgb uniform texel flux or spot intensity; w = tan(half-angle) or 0.
        emission: Vec4,
        /// rgb extinction along the record's ray.
        sigma_t: Vec4,
        /// `FLAG_BOUNCE`: the refracted records, same layout.
        parents: u64 as CausticsMapHitArray,
        /// `FLAG_BOUNCE`: rgb albedo per instance.
        albedo: u64 as Vec4Array,
        texels: u32,
        channels: u32,
        /// Spot: the map's side (texel = x + map_size * y).
        map_size: u32,
        albedo_count: u32,
        flags: u32,
        /// `SPLAT_FIXED`: units per watt.
        fixed_scale: f32,
        /// `SPLAT_FIXED`: the largest value one record may add.
        fixed_cap: f32,
        pad: u32,
    }
}

caustics_core::gpu_push! {
    /// The push constants of `splat.comp` and `splat_fixed.comp` (`shaders/common/splat.glsl`).
    struct SplatPush {
        origin: Vec4,
        right: Vec4,
        up: Vec4,
        records: u64 as CausticsMapHitArray,
        position_depth: u64 as Vec4Array,
        ids: u64 as UintArray,
        /// Float (`SplatFlux` is `FloatArray`): vec4 flux per pixel (w untouched). Fixed
        /// (`UintArray`): 8 words per pixel, channel c's low and high words at 8p + 2c and
        /// 8p + 2c + 1.
        flux: u64 as SplatFlux,
        params: u64 as SplatParamsArray,
        width: u32,
        height: u32,
        map: u32,
        mode: u32,
        pad: [u32; 2],
    }
}

caustics_core::gpu_push! {
    struct FixedToFloatPush {
        words: u64 as UintArray,
        flux: u64 as Vec4Array,
        count: u32,
        inv_scale: f32,
        pad0: u32,
        pad1: u32,
    }
}

caustics_core::gpu_push! {
    struct FootprintPush {
        origin: Vec4,
        right: Vec4,
        up: Vec4,
        flux: u64 as Vec4Array,
        position_depth: u64 as Vec4Array,
        normal: u64 as Vec4Array,
        irradiance: u64 as Vec4Array,
        width: u32,
        height: u32,
        pad0: u32,
        pad1: u32,
    }
}

/// The GLSL of the pass's map parameters, push constants and flags,
/// `shaders/common/generated/splat.glsl`.
pub(crate) const GLSL: Header = Header {
    name: "splat",
    doc: "The map parameters, push constants and flags of the surface-caustics splat \
          (shaders/splat/).",
    items: &[
        Item::Consts(&SPLAT_MODES),
        Item::Consts(&MAP_FLAGS),
        Item::Members(&SplatMapParams::LAYOUT),
        Item::Members(&SplatPush::LAYOUT),
        Item::Members(&FixedToFloatPush::LAYOUT),
        Item::Members(&FootprintPush::LAYOUT),
    ],
};

/// The fixed-point accumulator and its conversion pipeline.
struct Fixed {
    to_float: ComputePipeline,
    words: Buffer,
}

/// The splat pass: pipelines, the per-map parameters and the flux and irradiance buffers of
/// `width x height`.
pub struct SplatPass {
    ctx: Arc<Context>,
    width: u32,
    height: u32,
    /// The float-atomic splat, or the fixed-point one.
    splat: ComputePipeline,
    fixed: Option<Fixed>,
    footprint: ComputePipeline,
    params: Buffer,
    flux: Buffer,
    irradiance: Buffer,
}

impl SplatPass {
    /// A pass for a `width x height` (half-resolution) screen, accumulating as the device
    /// allows ([`Accumulation::Auto`]).
    pub fn new(ctx: &Arc<Context>, width: u32, height: u32) -> Result<Self> {
        Self::with_accumulation(ctx, width, height, Accumulation::Auto)
    }

    /// A pass that accumulates as `accumulation` says; [`Accumulation::Float`] on a device
    /// without float atomics is [`SplatError::NoFloatAtomics`].
    pub fn with_accumulation(
        ctx: &Arc<Context>,
        width: u32,
        height: u32,
        accumulation: Accumulation,
    ) -> Result<Self> {
        let pixels = u64::from(width) * u64::from(height);
        if width == 0 || height == 0 || pixels > 1 << 26 {
            return Err(SplatError::BadSize(width, height));
        }
        let float = ctx.features().float_atomic_add;
        let use_fixed = match accumulation {
            Accumulation::Auto => !float,
            Accumulation::Float if !float => return Err(SplatError::NoFloatAtomics),
            Accumulation::Float => false,
            Accumulation::FixedPoint => true,
        };
        let buffer = |bytes: u64, what: &str| {
            ctx.create_buffer(
                bytes,
                vk::BufferUsageFlags::STORAGE_BUFFER
                    | vk::BufferUsageFlags::TRANSFER_DST
                    | vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::GpuOnly,
                &format!("surface caustics {what}"),
            )
        };
        let push = size_of::<SplatPush>();
        // The float pipeline is not made on the fixed-point path: without the feature its
        // SPIR-V capability would be refused.
        let (splat, fixed) = if use_fixed {
            let fixed = Fixed {
                to_float: pipeline(
                    ctx,
                    "splat fixed point to float",
                    FIXED_TO_FLOAT_SPV,
                    size_of::<FixedToFloatPush>(),
                )?,
                words: buffer(pixels * FIXED_PIXEL_BYTES, "fixed-point flux")?,
            };
            (
                pipeline(ctx, "splat fixed point", SPLAT_FIXED_SPV, push)?,
                Some(fixed),
            )
        } else {
            (pipeline(ctx, "splat", SPLAT_SPV, push)?, None)
        };
        Ok(SplatPass {
            splat,
            fixed,
            footprint: pipeline(
                ctx,
                "splat footprint",
                FOOTPRINT_SPV,
                size_of::<FootprintPush>(),
            )?,
            params: buffer(
                (MAX_MAPS * size_of::<SplatMapParams>()) as u64,
                "splat map parameters",
            )?,
            flux: buffer(pixels * 16, "flux")?,
            irradiance: buffer(pixels * 16, "irradiance")?,
            width,
            height,
            ctx: ctx.clone(),
        })
    }

    /// How this pass accumulates: [`Accumulation::Float`] or [`Accumulation::FixedPoint`].
    pub fn accumulation(&self) -> Accumulation {
        if self.fixed.is_some() {
            Accumulation::FixedPoint
        } else {
            Accumulation::Float
        }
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
        let (scale, cap) = fixed_scale(inputs.maps);
        let params: Vec<SplatMapParams> = inputs
            .maps
            .iter()
            .map(|m| map_params(m, inputs.sigma_t, scale, cap))
            .collect();
        let accumulator = self.fixed.as_ref().map_or(&self.flux, |f| &f.words);
        ctx.begin_label(cmd, NAME);
        let result = (|| -> Result<()> {
            // Earlier reads and writes of the accumulator and the parameters finish before
            // they are written again.
            transfer_for_compute(ctx, cmd, |d| {
                // SAFETY: `cmd` is recording on this device, outside a render pass; both
                // buffers have TRANSFER_DST usage, their sizes are multiples of 4, and the
                // parameters (at most MAX_MAPS * 80 bytes, checked) fit theirs.
                unsafe {
                    d.cmd_fill_buffer(cmd, accumulator.raw(), 0, vk::WHOLE_SIZE, 0);
                    if !params.is_empty() {
                        d.cmd_update_buffer(
                            cmd,
                            self.params.raw(),
                            0,
                            bytemuck::cast_slice(&params),
                        );
                    }
                }
            });
            shader_barrier(ctx, cmd, compute);
            for (k, map) in inputs.maps.iter().enumerate() {
                let records = map.texels * map.channels;
                if records == 0 {
                    continue;
                }
                let push = SplatPush {
                    origin,
                    right,
                    up,
                    records: map.records.device_address(),
                    position_depth: g.position_depth.device_address(),
                    ids: g.ids.device_address(),
                    flux: accumulator.device_address(),
                    params: self.params.device_address(),
                    width: self.width,
                    height: self.height,
                    map: k as u32,
                    mode,
                    pad: [0; 2],
                };
                self.splat.dispatch(cmd, &push, dispatch_grid(records))?;
            }
            shader_barrier(ctx, cmd, compute);
            if let Some(fixed) = &self.fixed {
                let push = FixedToFloatPush {
                    words: fixed.words.device_address(),
                    flux: self.flux.device_address(),
                    count: pixels,
                    inv_scale: (1.0 / scale) as f32,
                    pad0: 0,
                    pad1: 0,
                };
                fixed.to_float.dispatch(cmd, &push, dispatch_grid(pixels))?;
                shader_barrier(ctx, cmd, compute);
            }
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
                pad0: 0,
                pad1: 0,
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
        check_maps(inputs.maps, inputs.sigma_t).map_err(SplatError::BadInput)
    }
}

/// The checks the splat and the world-space gather make of their maps and extinction: at
/// most [`MAX_MAPS`] maps of 1 or 3 channels whose record buffers hold them, finite texel
/// fluxes (a spot's over its square map), a bounce map's parents and albedo table, and a
/// finite non-negative `sigma_t`. The reason when not.
pub(crate) fn check_maps(maps: &[SplatMap<'_>], sigma_t: Vec3) -> std::result::Result<(), String> {
    if !sigma_t.is_finite() || sigma_t.min_element() < 0.0 {
        return Err(format!("sigma_t must be finite and >= 0, got {}", sigma_t));
    }
    if maps.len() > MAX_MAPS {
        return Err(format!(
            "{} maps given; at most {MAX_MAPS} are taken",
            maps.len()
        ));
    }
    let record_bytes = size_of::<CausticsMapHit>() as u64;
    for (k, map) in maps.iter().enumerate() {
        if map.channels != 1 && map.channels != 3 {
            return Err(format!(
                "map {k} has {} channels; 1 or 3 expected",
                map.channels
            ));
        }
        let needed = u64::from(map.texels) * u64::from(map.channels) * record_bytes;
        if map.texels.checked_mul(map.channels).is_none() || map.records.size() < needed {
            return Err(format!(
                "map {k}: buffer `{}` holds {} bytes, but {} texels x {} channels of \
                 48-byte records need {needed}",
                map.records.name(),
                map.records.size(),
                map.texels,
                map.channels
            ));
        }
        match map.texel_flux {
            TexelFlux::Uniform(phi) => {
                if !phi.is_finite() {
                    return Err(format!("map {k}: texel flux {phi} is not finite"));
                }
            }
            TexelFlux::Spot {
                intensity,
                tan_half_angle,
                map_size,
            } => {
                if !(intensity.is_finite() && tan_half_angle.is_finite() && tan_half_angle > 0.0) {
                    return Err(format!(
                        "map {k}: spot intensity {intensity} or tan(half-angle) \
                         {tan_half_angle} is not finite and positive"
                    ));
                }
                if u64::from(map_size) * u64::from(map_size) != u64::from(map.texels) {
                    return Err(format!(
                        "map {k}: a spot map of side {map_size} has {} texels, not {}",
                        u64::from(map_size) * u64::from(map_size),
                        map.texels
                    ));
                }
            }
        }
        if let SplatPath::Bounce {
            parents,
            albedo,
            albedo_count,
        } = map.path
        {
            if parents.size() < needed {
                return Err(format!(
                    "map {k}: the bounce's parent records `{}` hold {} bytes, {needed} \
                     needed",
                    parents.name(),
                    parents.size()
                ));
            }
            if albedo.size() < u64::from(albedo_count) * 16 {
                return Err(format!(
                    "map {k}: the albedo table `{}` holds {} bytes, {albedo_count} vec4 \
                     need {}",
                    albedo.name(),
                    albedo.size(),
                    u64::from(albedo_count) * 16
                ));
            }
        }
    }
    Ok(())
}

/// The fixed-point scale (units per watt) and per-record cap (units) for `maps` (module docs,
/// "Fixed point"): the sum of every record's cap is 2^62.
fn fixed_scale(maps: &[SplatMap<'_>]) -> (f64, f64) {
    let records: f64 = maps
        .iter()
        .map(|m| f64::from(m.texels) * f64::from(m.channels))
        .sum::<f64>()
        .max(1.0);
    let bound = maps
        .iter()
        .map(|m| f64::from(m.texel_flux.bound()))
        .fold(0.0f64, f64::max);
    let cap = FIXED_CEILING / records;
    let scale = if bound > 0.0 && bound.is_finite() {
        cap / bound
    } else {
        1.0
    };
    (scale, cap)
}

pub(crate) fn map_params(m: &SplatMap<'_>, sigma_t: Vec3, scale: f64, cap: f64) -> SplatMapParams {
    let (emission, map_size) = match m.texel_flux {
        TexelFlux::Uniform(phi) => (phi.extend(0.0), 0),
        TexelFlux::Spot {
            intensity,
            tan_half_angle,
            map_size,
        } => (intensity.extend(tan_half_angle), map_size),
    };
    let (sigma_t, parents, albedo, albedo_count, flags) = match m.path {
        SplatPath::Refracted => (sigma_t, 0, 0, 0, 0),
        SplatPath::Reflected => (Vec3::ZERO, 0, 0, 0, 0),
        SplatPath::Bounce {
            parents,
            albedo,
            albedo_count,
        } => (
            sigma_t,
            parents.device_address(),
            albedo.device_address(),
            albedo_count,
            FLAG_BOUNCE,
        ),
    };
    SplatMapParams {
        emission,
        sigma_t: sigma_t.extend(0.0),
        parents,
        albedo,
        texels: m.texels,
        channels: m.channels,
        map_size,
        albedo_count,
        flags,
        fixed_scale: scale as f32,
        fixed_cap: cap as f32,
        pad: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use caustics_core::scene::{Light, SurfaceKind, Water};
    use glam::Vec2;

    #[test]
    fn spot_texel_flux_matches_the_exact_solid_angle() {
        let water = Water {
            ripples: Vec::new(),
            height: 0.0,
            center: Vec2::ZERO,
            size: Vec2::splat(6.0),
            resolution: 8,
            ior: Vec3::splat(1.33),
            surface: SurfaceKind::Flat,
            time: 0.0,
        };
        for cone in [25.0f32, 45.0] {
            let light = Light::Spot {
                position: Vec3::new(0.0, 3.0, 0.0),
                direction: -Vec3::Y,
                cone_angle_deg: cone,
                intensity: Vec3::new(40.0, 20.0, 10.0),
            };
            let view = LightView::new(&light, &water, 0.0).unwrap();
            let n = 64;
            let flux = TexelFlux::from_view(&view, n);
            let (mut total, mut exact_total) = (0.0f64, 0.0f64);
            for t in 0..n * n {
                let (x, y) = (t % n, t / n);
                let got = flux.at(t);
                let want = view.texel_flux(x, y, n);
                total += got.x as f64;
                exact_total += want.x as f64;
                if want == Vec3::ZERO || got == Vec3::ZERO {
                    // Only the cone's rim may differ, by the two tests' rounding.
                    continue;
                }
                let rel = ((got - want).abs() / want).max_element();
                assert!(rel < 3e-4, "{cone} deg texel ({x}, {y}): {got} vs {want}");
                assert!(got.x <= flux.bound());
            }
            assert!(
                (total / exact_total - 1.0).abs() < 1e-3,
                "{total} {exact_total}"
            );
            // And the cone's flux is I * 2 pi (1 - cos): what the reference's emitter sends.
            let cone_flux = 40.0 * std::f64::consts::TAU * (1.0 - (cone as f64).to_radians().cos());
            assert!(
                (total / cone_flux - 1.0).abs() < 0.01,
                "{total} vs {cone_flux}"
            );
        }
    }
}
