//! The water surface generated on the GPU: the compute twin of `caustics_core::water::generate`
//! for flat water, sine/Gerstner waves and the Tessendorf FFT ocean.
//!
//! Input: a validated [`Water`], prepared once by [`WaterGenPass::new`] (the waves' parameters,
//! or the ocean's h0(k), conj(h0(-k)), wave vectors and w(k) and the FFT twiddles, computed on
//! the host in f64 and uploaded as f32), then a frame time per recording. Output: the
//! [`WaterVertex`] array of the surface at `water.time + frame_time` in the caller's vertex
//! buffer, in the CPU grid's vertex order (vertex (i, j) at i + N j), so the grid's index
//! buffer applies unchanged. The GPU works in f32 where the CPU evaluates in f64, except the
//! phases `omega t`, exact fractions of a turn in 64-bit fixed point ([`turn_rate`]), so the
//! surface is as accurate at any time as at the first second.
//! Mesh surfaces are uploaded, not generated, and refused.
//!
//! Shaders (`shaders/water_gen/`): `waves.comp` (flat water is the empty wave list),
//! `spectrum.comp` (h(k, t) and the eight field spectra, packed as four complex fields),
//! `fft.comp` (inverse FFT of one row, then one column, per workgroup in shared memory) and
//! `ocean.comp` (bilinear wrap-around sampling, choppy displacement, Jacobian normals), under
//! the label "generate water surface". The writes end visible to compute, ray-tracing,
//! acceleration-structure-build, vertex-input and transfer reads.

use std::f64::consts::TAU;
use std::sync::Arc;

use ash::vk;
use bytemuck::Zeroable;
use caustics_core::gpu_layout::{ConstGroup, GlslConst, GpuStruct, Header, Item};
use caustics_core::scene::{SurfaceKind, Water};
use caustics_core::water::{OceanTile, WaterVertex, WaveSet, fft_size_for};
use caustics_gpu::{Buffer, ComputePipeline, Context, GpuError, MemoryLocation};

use crate::gbuffer::{pipeline, shader_barrier};
use crate::water_mesh::WaterMeshBuffers;

const WAVES_SPV: &[u8] = include_bytes!("../../../shaders/spirv/water_gen/waves.comp.spv");
const SPECTRUM_SPV: &[u8] = include_bytes!("../../../shaders/spirv/water_gen/spectrum.comp.spv");
const FFT_SPV: &[u8] = include_bytes!("../../../shaders/spirv/water_gen/fft.comp.spv");
const OCEAN_SPV: &[u8] = include_bytes!("../../../shaders/spirv/water_gen/ocean.comp.spv");

/// The pass's debug label and timer scope name.
pub const PASS_NAME: &str = "generate water surface";

/// Invocations per workgroup (`WATER_GEN_GROUP_SIZE` in `shaders/water_gen/grid.glsl`).
const GROUP_SIZE: u32 = 64;

/// The largest FFT `fft.comp`'s shared memory holds (`MAX_FFT_SIZE` there); the CPU's
/// `caustics_core::water::MAX_FFT_SIZE` is the same.
const MAX_FFT: usize = 512;

/// [`MAX_FFT`] as `fft.comp` names it.
const MAX_FFT_GLSL: ConstGroup = ConstGroup {
    source: file!(),
    doc: &["The largest FFT size, the length of fft.comp's shared-memory lines (MAX_FFT)."],
    consts: &[GlslConst::uint("MAX_FFT_SIZE", MAX_FFT as u32)],
};

/// Why the pass refused its water or its target, or failed.
#[derive(Debug, thiserror::Error)]
pub enum WaterGenError {
    #[error("water generation: {0}")]
    BadInput(String),
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

pub type Result<T, E = WaterGenError> = std::result::Result<T, E>;

caustics_core::gpu_struct! {
    /// One wave as `waves.comp` reads it, 48 bytes.
    struct GpuWave {
        /// (k D.x, k D.z, omega, phase).
        phase: [f32; 4],
        /// (A, H, A k, H k).
        amplitude: [f32; 4],
        /// (D.x, D.z).
        direction: [f32; 2],
        /// omega in [`TIME_UNITS_PER_S`] fixed point ([`turn_rate`]), low word first.
        rate: [u32; 2],
    }
}

caustics_core::gpu_struct! {
    /// One FFT bin as `spectrum.comp` reads it, 48 bytes; all zero for k = 0.
    struct OceanBin {
        /// (h0(k), conj(h0(-k))) as (re, im, re, im).
        h0: [f32; 4],
        /// (kx, kz, kx / |k|, kz / |k|).
        k: [f32; 4],
        /// (kx^2 / |k|, kz^2 / |k|, kx kz / |k|, w).
        kk: [f32; 4],
        /// w in [`TIME_UNITS_PER_S`] fixed point ([`turn_rate`]), low word first.
        rate: [u32; 2],
        pad: [u32; 2],
    }
}

caustics_core::gpu_struct! {
    /// The eight real ocean fields of one FFT bin or sample, packed pairwise as complex
    /// numbers (re, im); only the shaders read and write them.
    struct OceanField {
        /// (h + i dh/dx, dh/dz + i Dx).
        a: [f32; 4],
        /// (Dz + i dDx/dx, dDz/dz + i dDx/dz).
        b: [f32; 4],
    }
}

/// Bytes of one [`OceanField`].
const FIELD_BYTES: u64 = size_of::<OceanField>() as u64;

caustics_core::gpu_push! {
    struct WavesPush {
        vertices: u64 as WaterVertexOut,
        waves: u64 as WaveArray,
        lo: [f32; 2],
        size: [f32; 2],
        height: f32,
        /// The time in [`TIME_UNITS_PER_S`] units, two's complement, low word first.
        time_lo: u32,
        time_hi: u32,
        resolution: u32,
        wave_count: u32,
        pad: u32,
    }
}

caustics_core::gpu_push! {
    struct SpectrumPush {
        bins: u64 as OceanBinArray,
        spectrum: u64 as OceanFieldArray,
        /// The time in [`TIME_UNITS_PER_S`] units, two's complement, low word first.
        time_lo: u32,
        time_hi: u32,
        size: u32,
        pitch: u32,
    }
}

caustics_core::gpu_push! {
    struct FftPush {
        data: u64 as OceanFieldArray,
        twiddles: u64 as Vec2Array,
        size: u32,
        log2_size: u32,
        line_stride: u32,
        element_stride: u32,
    }
}

caustics_core::gpu_push! {
    struct OceanPush {
        vertices: u64 as WaterVertexOut,
        fields: u64 as OceanFieldArray,
        lo: [f32; 2],
        size: [f32; 2],
        height: f32,
        choppiness: f32,
        per_metre: f32,
        resolution: u32,
        fft_size: u32,
        pitch: u32,
    }
}

/// The GLSL of the pass's records and push constants,
/// `shaders/common/generated/water_gen.glsl`.
pub(crate) const GLSL: Header = Header {
    name: "water_gen",
    doc: "The records and push constants of the water-generation pass (shaders/water_gen/).",
    items: &[
        Item::Consts(&MAX_FFT_GLSL),
        Item::Struct(&OceanField::LAYOUT),
        Item::Struct(&GpuWave::LAYOUT),
        Item::Struct(&OceanBin::LAYOUT),
        Item::Members(&WavesPush::LAYOUT),
        Item::Members(&SpectrumPush::LAYOUT),
        Item::Members(&FftPush::LAYOUT),
        Item::Members(&OceanPush::LAYOUT),
    ],
};

/// The phases' time unit: 2^24 per second. The shaders take the phase `omega t` as an
/// exact fraction of a turn: the wrapping 64-bit product of the time in these units and
/// [`turn_rate`], whose top bits are the turns' fraction, so the phase is as precise at an
/// hour or a day as at the first second (in f32 `omega t` lost a milliradian per 10 rad/s by
/// the first minute). The time is kept to 60 ns, the rate to 2^-64 turns per unit.
pub const TIME_UNITS_PER_S: f64 = 16_777_216.0;

/// `omega` (rad/s) as the fraction of a turn it advances per [`TIME_UNITS_PER_S`] unit, in
/// 0.64 fixed point (wrapping), as the pair of words the shaders read.
pub fn turn_rate(omega: f64) -> [u32; 2] {
    let turns = omega / TAU / TIME_UNITS_PER_S;
    let fixed = (turns.rem_euclid(1.0) * 18_446_744_073_709_551_616.0) as u64;
    [fixed as u32, (fixed >> 32) as u32]
}

/// `t` seconds in [`TIME_UNITS_PER_S`] units, two's complement, as (low, high) words.
pub fn time_units(t: f64) -> (u32, u32) {
    let units = (t * TIME_UNITS_PER_S).round() as i64 as u64;
    (units as u32, (units >> 32) as u32)
}

/// The grid every surface kind is evaluated on.
#[derive(Clone, Copy)]
struct Grid {
    lo: [f32; 2],
    size: [f32; 2],
    height: f32,
    resolution: u32,
}

enum Surface {
    /// Flat water is the empty wave list (no buffer).
    Waves {
        pipeline: ComputePipeline,
        waves: Option<Buffer>,
        count: u32,
    },
    Fft(Box<Ocean>),
}

struct Ocean {
    spectrum: ComputePipeline,
    fft: ComputePipeline,
    assemble: ComputePipeline,
    bins: Buffer,
    twiddles: Buffer,
    /// `OceanField[pitch * M]`: the spectra, then in place the fields, bin or sample (a, b)
    /// at `a + pitch b`.
    fields: Buffer,
    size: u32,
    /// Elements per row of `fields`, M + 1, so that the column pass does not stride by a power
    /// of two (M x 32 bytes), which would map a column's elements onto the same cache sets.
    pitch: u32,
    choppiness: f32,
    per_metre: f32,
}

/// The water-generation pass for one water surface.
pub struct WaterGenPass {
    ctx: Arc<Context>,
    grid: Grid,
    /// `water.time`, added to every recording's frame time.
    base_time: f64,
    surface: Surface,
}

impl WaterGenPass {
    /// Prepares the pipelines and the time-independent data of `water`'s surface; refuses a
    /// mesh surface.
    pub fn new(ctx: &Arc<Context>, water: &Water) -> Result<Self> {
        let resolution = water.resolution.max(2);
        if u64::from(resolution).pow(2) > u64::from(u32::MAX / GROUP_SIZE) {
            return Err(WaterGenError::BadInput(format!(
                "water.resolution = {resolution} gives too many vertices for one dispatch"
            )));
        }
        let lo = water.center.as_dvec2() - water.size.as_dvec2() * 0.5;
        let grid = Grid {
            lo: lo.as_vec2().to_array(),
            size: water.size.to_array(),
            height: water.height,
            resolution,
        };
        let surface = match &water.surface {
            SurfaceKind::Flat => Self::waves(ctx, &WaveSet::new(&[]))?,
            SurfaceKind::Waves(waves) => Self::waves(ctx, &WaveSet::new(waves))?,
            SurfaceKind::Fft(ocean) => {
                let tile = OceanTile::new(ocean, fft_size_for(water, ocean));
                Surface::Fft(Box::new(Self::ocean(ctx, &tile, ocean.choppiness)?))
            }
            SurfaceKind::Mesh { path, .. } => {
                return Err(WaterGenError::BadInput(format!(
                    "the water surface is a mesh (`{}`): a mesh water surface is uploaded \
                     (WaterMeshBuffers::upload), not generated; generate only flat, waves or \
                     fft surfaces",
                    path.display()
                )));
            }
        };
        Ok(Self {
            ctx: ctx.clone(),
            grid,
            base_time: f64::from(water.time),
            surface,
        })
    }

    fn waves(ctx: &Arc<Context>, set: &WaveSet) -> Result<Surface> {
        let waves: Vec<GpuWave> = set
            .waves()
            .iter()
            .map(|w| {
                let kd = w.dir * w.k;
                let f = |v: f64| v as f32;
                GpuWave {
                    phase: [f(kd.x), f(kd.y), f(w.omega), f(w.phase)],
                    amplitude: [
                        f(w.amplitude),
                        f(w.horizontal),
                        f(w.amplitude * w.k),
                        f(w.horizontal * w.k),
                    ],
                    direction: [f(w.dir.x), f(w.dir.y)],
                    rate: turn_rate(w.omega),
                }
            })
            .collect();
        let buffer = if waves.is_empty() {
            None
        } else {
            Some(ctx.create_buffer_with_data(
                &waves,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuOnly,
                "generate water waves",
            )?)
        };
        Ok(Surface::Waves {
            pipeline: pipeline(
                ctx,
                "generate water waves",
                WAVES_SPV,
                size_of::<WavesPush>(),
            )?,
            waves: buffer,
            count: waves.len() as u32,
        })
    }

    fn ocean(ctx: &Arc<Context>, tile: &OceanTile, choppiness: f32) -> Result<Ocean> {
        let m = tile.fft_size();
        if !m.is_power_of_two() || !(16..=MAX_FFT).contains(&m) {
            return Err(WaterGenError::BadInput(format!(
                "the FFT ocean's size {m} is not a power of two in [16, {MAX_FFT}]"
            )));
        }
        let dk = TAU / f64::from(tile.tile_size());
        let signed = |a: usize| {
            if a < m / 2 {
                a as f64
            } else {
                a as f64 - m as f64
            }
        };
        let (h0, omega) = (tile.h0(), tile.omega());
        let bins: Vec<OceanBin> = (0..m * m)
            .map(|idx| {
                let (a, b) = (idx % m, idx / m);
                let (kx, kz) = (signed(a) * dk, signed(b) * dk);
                let kk = (kx * kx + kz * kz).sqrt();
                if !(kk > 0.0 && kk.is_finite()) {
                    return OceanBin::zeroed();
                }
                let h = h0[idx];
                let hn = h0[(m - a) % m + m * ((m - b) % m)];
                let f = |v: f64| v as f32;
                OceanBin {
                    h0: [h.re, h.im, hn.re, -hn.im],
                    k: [f(kx), f(kz), f(kx / kk), f(kz / kk)],
                    kk: [
                        f(kx * kx / kk),
                        f(kz * kz / kk),
                        f(kx * kz / kk),
                        omega[idx],
                    ],
                    rate: turn_rate(f64::from(omega[idx])),
                    pad: [0; 2],
                }
            })
            .collect();
        let twiddles: Vec<[f32; 2]> = (0..m / 2)
            .map(|j| {
                let (s, c) = (TAU * j as f64 / m as f64).sin_cos();
                [c as f32, s as f32]
            })
            .collect();
        let storage = vk::BufferUsageFlags::STORAGE_BUFFER;
        Ok(Ocean {
            spectrum: pipeline(
                ctx,
                "generate water spectrum",
                SPECTRUM_SPV,
                size_of::<SpectrumPush>(),
            )?,
            fft: pipeline(ctx, "generate water fft", FFT_SPV, size_of::<FftPush>())?,
            assemble: pipeline(
                ctx,
                "generate water ocean",
                OCEAN_SPV,
                size_of::<OceanPush>(),
            )?,
            bins: ctx.create_buffer_with_data(
                &bins,
                storage,
                MemoryLocation::GpuOnly,
                "generate water bins",
            )?,
            twiddles: ctx.create_buffer_with_data(
                &twiddles,
                storage,
                MemoryLocation::GpuOnly,
                "generate water twiddles",
            )?,
            fields: ctx.create_buffer(
                ((m + 1) * m) as u64 * FIELD_BYTES,
                storage,
                MemoryLocation::GpuOnly,
                "generate water fields",
            )?,
            size: m as u32,
            pitch: m as u32 + 1,
            choppiness,
            per_metre: (m as f64 / f64::from(tile.tile_size())) as f32,
        })
    }

    /// Vertices per side of the generated grid, `max(water.resolution, 2)`.
    pub fn resolution(&self) -> u32 {
        self.grid.resolution
    }

    /// Vertices the pass writes, `resolution^2`.
    pub fn vertex_count(&self) -> u32 {
        self.grid.resolution * self.grid.resolution
    }

    /// Records into `mesh`'s vertex buffer, which must hold exactly this grid's vertices.
    pub fn record_mesh(
        &mut self,
        cmd: vk::CommandBuffer,
        frame_time: f32,
        mesh: &WaterMeshBuffers,
    ) -> Result<()> {
        if mesh.vertex_count != self.vertex_count() {
            return Err(WaterGenError::BadInput(format!(
                "the water mesh has {} vertices but the {n} x {n} grid has {}",
                mesh.vertex_count,
                self.vertex_count(),
                n = self.grid.resolution
            )));
        }
        self.record(cmd, frame_time, &mesh.vertices)
    }

    /// Records the dispatches writing the surface at `water.time + frame_time` as
    /// `WaterVertex[vertex_count]` at the start of `vertices`. Earlier compute,
    /// ray-tracing, vertex-input and transfer accesses of it are waited for first.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        frame_time: f32,
        vertices: &Buffer,
    ) -> Result<()> {
        let count = self.vertex_count();
        let bytes = u64::from(count) * size_of::<WaterVertex>() as u64;
        if vertices.size() < bytes {
            return Err(WaterGenError::BadInput(format!(
                "vertex buffer `{}` holds {} bytes, fewer than the {bytes} of {count} water \
                 vertices",
                vertices.name(),
                vertices.size()
            )));
        }
        let time = time_units(self.base_time + f64::from(frame_time));
        let ctx = &*self.ctx;
        let g = self.grid;
        ctx.begin_label(cmd, PASS_NAME);
        let (readers, _) = reader_stages(ctx);
        barrier(
            ctx,
            cmd,
            (
                readers,
                vk::AccessFlags::SHADER_WRITE | vk::AccessFlags::TRANSFER_WRITE,
            ),
            (
                vk::PipelineStageFlags::COMPUTE_SHADER,
                vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE,
            ),
        );
        let result = match &self.surface {
            Surface::Waves {
                pipeline,
                waves,
                count: wave_count,
            } => pipeline.dispatch(
                cmd,
                &WavesPush {
                    vertices: vertices.device_address(),
                    waves: waves.as_ref().map_or(0, |b| b.device_address()),
                    lo: g.lo,
                    size: g.size,
                    height: g.height,
                    time_lo: time.0,
                    time_hi: time.1,
                    resolution: g.resolution,
                    wave_count: *wave_count,
                    pad: 0,
                },
                dispatch_grid(count),
            ),
            Surface::Fft(ocean) => ocean.record(ctx, cmd, time, g, vertices),
        };
        let (readers, reads) = reader_stages(ctx);
        barrier(
            ctx,
            cmd,
            (
                vk::PipelineStageFlags::COMPUTE_SHADER,
                vk::AccessFlags::SHADER_WRITE,
            ),
            (readers, reads),
        );
        ctx.end_label(cmd);
        Ok(result?)
    }
}

impl Ocean {
    fn record(
        &self,
        ctx: &Context,
        cmd: vk::CommandBuffer,
        time: (u32, u32),
        g: Grid,
        vertices: &Buffer,
    ) -> Result<(), GpuError> {
        let m = self.size;
        let compute = vk::PipelineStageFlags::COMPUTE_SHADER;
        self.spectrum.dispatch(
            cmd,
            &SpectrumPush {
                bins: self.bins.device_address(),
                spectrum: self.fields.device_address(),
                time_lo: time.0,
                time_hi: time.1,
                size: m,
                pitch: self.pitch,
            },
            dispatch_grid(m * m),
        )?;
        // Rows (elements a + pitch b of row b), then columns (of column a).
        let pitch = self.pitch;
        for (line_stride, element_stride) in [(pitch, 1), (1, pitch)] {
            shader_barrier(ctx, cmd, compute);
            self.fft.dispatch(
                cmd,
                &FftPush {
                    data: self.fields.device_address(),
                    twiddles: self.twiddles.device_address(),
                    size: m,
                    log2_size: m.trailing_zeros(),
                    line_stride,
                    element_stride,
                },
                [m, 1, 1],
            )?;
        }
        shader_barrier(ctx, cmd, compute);
        let count = g.resolution * g.resolution;
        self.assemble.dispatch(
            cmd,
            &OceanPush {
                vertices: vertices.device_address(),
                fields: self.fields.device_address(),
                lo: g.lo,
                size: g.size,
                height: g.height,
                choppiness: self.choppiness,
                per_metre: self.per_metre,
                resolution: g.resolution,
                fft_size: m,
                pitch: self.pitch,
            },
            dispatch_grid(count),
        )
    }
}

/// The stages that may read a water vertex buffer on this device, and their read accesses:
/// compute, vertex input and transfer always, ray-tracing shaders and acceleration-structure
/// builds where the device has them.
fn reader_stages(ctx: &Context) -> (vk::PipelineStageFlags, vk::AccessFlags) {
    let f = ctx.features();
    let mut stages = vk::PipelineStageFlags::COMPUTE_SHADER
        | vk::PipelineStageFlags::VERTEX_INPUT
        | vk::PipelineStageFlags::TRANSFER;
    if f.acceleration_structure {
        stages |= vk::PipelineStageFlags::ACCELERATION_STRUCTURE_BUILD_KHR;
    }
    if f.acceleration_structure && f.ray_tracing_pipeline {
        stages |= vk::PipelineStageFlags::RAY_TRACING_SHADER_KHR;
    }
    let reads = vk::AccessFlags::SHADER_READ
        | vk::AccessFlags::VERTEX_ATTRIBUTE_READ
        | vk::AccessFlags::TRANSFER_READ;
    (stages, reads)
}

/// A global memory barrier from `src` (stages, accesses) to `dst`.
fn barrier(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    src: (vk::PipelineStageFlags, vk::AccessFlags),
    dst: (vk::PipelineStageFlags, vk::AccessFlags),
) {
    let barrier = vk::MemoryBarrier::default()
        .src_access_mask(src.1)
        .dst_access_mask(dst.1);
    // SAFETY: `cmd` is recording on this device, outside a render pass; the stages are
    // supported by the context's queue and enabled features.
    unsafe {
        ctx.device().cmd_pipeline_barrier(
            cmd,
            src.0,
            dst.0,
            vk::DependencyFlags::empty(),
            &[barrier],
            &[],
            &[],
        )
    };
}

/// Workgroups for a 1D job of `count` items, 64 per group, in a 2D grid
/// (`water_gen_index` in `grid.glsl`).
fn dispatch_grid(count: u32) -> [u32; 3] {
    let groups = count.div_ceil(GROUP_SIZE);
    let x = groups.clamp(1, 65535);
    [x, groups.div_ceil(x).max(1), 1]
}
