//! Steps 5 and 6 in compute shaders (the seed's compute-friendly variant): the beams'
//! in-scattered light gathered per pixel along rays that the rasterised hulls of
//! [`crate::BeamPass`] (straight eye rays from a pinhole) cannot follow. For a camera above
//! the water, along the camera ray refracted at the G-buffer's water point W (only its part
//! under the water is in the medium); for a camera in the water ([`GatherBranch::Mirror`]),
//! along the ray reflected at the water point it sees from below, added to a buffer the
//! caller gives (the upsampled hulls); and without the hulls ([`GatherBranch::Underwater`]: a
//! device without tessellation or geometry shaders, or the compute path chosen), along each
//! pixel's eye ray to the water or the surface it sees, and its mirror branch, in one pass.
//!
//! Inputs ([`BeamGatherInputs`]): [`BeamInputs`] (water mesh, step 1's outputs, light,
//! medium, camera position; the projection is unused), the water grid's layout
//! ([`WaterGridLayout`]; mesh water surfaces have none and cannot be gathered), the
//! G-buffer's `water_hit` and `position_depth` of the same pixels
//! ([`crate::GBufferWaterOutputs`]) and the IORs the camera rays and step 1 refract with.
//! Output ([`BeamGatherOutputs`]): `vec4 rgb[width * height]` in the denoise layout, rgb
//! the in-scattered radiance, w the chords added (summed over the channels' passes); and the
//! bounds (`uint[2]` per channel: margin and deepest hit below the water, f32 bits).
//!
//! Invariants:
//! - The beams are step 1's coarse water triangles (tessellation interpolates the corners
//!   linearly: its sub-beams have their coarse beam's compression and cross-sections), each
//!   built as the geometry shader builds it, its chord and integral `beam_radiance` of
//!   `shaders/common/beams.glsl`, so each beam adds its chord once, past a focus as well.
//! - Candidates come from the water grid ("Grid layout" of `caustics_core::water`): the ray's
//!   part in the water maps to the grid segment where its light crossed flat water, and the
//!   cells within a margin of it are tested. `gather_bounds.comp` measures the margin each
//!   frame; the map keeps the convex combinations a beam's points are of its corners', so no
//!   beam the ray crosses lies outside. A box per triangle of its corners' preimages
//!   (`gather_boxes.comp`, widened by 5 % of a cell, empty where no beam) is tested first.
//! - Extinction runs from W on the eye side, and the refracted branch is weighted by the
//!   camera ray's Fresnel transmittance `(1 - R) (n_air / n_water)^2`. The surface the pixel
//!   sees ends the ray; a pixel whose ray does not meet the water first gets zero.
//! - Half resolution ([`BeamGatherInputs::half_resolution`]): one pixel per 2x2 block is
//!   gathered; every pixel takes the mean of the samples around it whose rays run like its
//!   own (both meet the water, on the same side of total internal reflection, within 8
//!   degrees, water points and ends within 3 % of the path) and whose sums lie within 10 % of the
//!   brightest, and gathers itself elsewhere, so edges stay exact.
//! - Under dispersion ([`BeamInputs::channels`] = 3) the bounds and the gather run once per
//!   channel from its refracted mesh with its IORs, each adding only its channel: three
//!   dispatches keep the push constants within 128 bytes. One channel is one of each.
//!
//! Shaders: `shaders/beams/gather_bounds.comp`, `gather_boxes.comp` and `gather.comp`
//! (parameters in `shaders/common/beam_gather.glsl`), under the debug label [`PASS_NAME`].
//! Measurements are in BENCHMARKS.md ("The beam gather"), approximations in
//! docs/limitations.md.

use std::sync::Arc;

use caustics_core::gpu_layout::{GpuStruct, Header, Item};
use caustics_core::optics::{Refraction, refract};
use caustics_core::scene::Light;
use caustics_core::shader_types::RefractedVertex;
use caustics_gpu::{Buffer, ComputePipeline, Context, GpuTimer, MemoryLocation, PartTimer, vk};
use glam::{Vec2, Vec3, Vec4};

use crate::beams::{
    BEAM_BLEND_BACK_FACES, BEAM_IGNORE_COMPRESSION, BeamError, BeamInputs, BeamParams,
    BeamSettings, Result, check_inputs, light_params,
};
use crate::gbuffer::{CameraBasis, dispatch_grid, pipeline, shader_barrier};

const BOUNDS_SPV: &[u8] = include_bytes!("../../../shaders/spirv/beams/gather_bounds.comp.spv");
const BOXES_SPV: &[u8] = include_bytes!("../../../shaders/spirv/beams/gather_boxes.comp.spv");
const GATHER_SPV: &[u8] = include_bytes!("../../../shaders/spirv/beams/gather.comp.spv");

/// The name of the pass in debug labels.
pub const PASS_NAME: &str = "gather volumetric beams";

/// The timer scopes of [`BeamGather::record_timed`]: the bounds and boxes, the
/// half-resolution samples, the gather (the fill at half resolution), and the pixels the fill
/// could not fill.
pub const PART_NAMES: [&str; 4] = [
    "beam gather: bounds and boxes",
    "beam gather: samples",
    "beam gather: gather or fill",
    "beam gather: regather",
];

/// Most midpoint steps per chord.
pub const MAX_CHORD_STEPS: u32 = 8;

/// Largest compression ratio a beam's cross-section is given, by this pass and the hulls
/// (`crate::beams`). Where a beam's rays cross (a focus) its linearly interpolated
/// cross-section vanishes and `1 / section` is not integrable along a ray, so the estimate
/// would be dominated by the samples nearest the focus; the seed demo caps its beams'
/// intensity likewise (at 5). The value was chosen when this pass clipped pieces of the
/// beams cut at their foci by planes, which overlapped: measured on the default scene from
/// above, without the cap the interior blocks were about 15 % too bright, with 8 about 5 %,
/// with 4 within about 3 % (the reference's fluence grid spreads its foci over its cells).
/// With the chord through the swept volume, volumetric block error and GPU / reference sum
/// with caps 4, 16 and 64: from above (`tests/volumetric.rs`) 0.019 (1.003), 0.020
/// (1.016), 0.021 (1.020); `waves_below` from below (`frame_reference.rs`) 0.025 (0.981),
/// 0.015 (0.994), 0.013 (0.997), with its waves twice as high 0.095 (0.884), 0.040
/// (0.957), 0.026 (0.979); the default scene from below 0.059 (1.006) and 0.048 (1.026)
/// with 4 and 16 (before the hulls' eye rays ended at the surfaces seen; since, 0.040 and
/// 0.020). 16: it halves the block errors from below, where the views cross the waves'
/// sharper foci (the dispersion scene from above too, 0.025 to 0.0069), for an image 1.6 %
/// brighter from above; the cost is the same.
pub const MAX_COMPRESSION: f32 = 16.0;

/// Where the water grid's vertices rest (`caustics_core::water`, "Grid layout"): vertex
/// (i, j) at index `i + resolution * j`, rest position `origin + cell * (i, j)` in xz, mean
/// height `height`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WaterGridLayout {
    pub resolution: u32,
    pub origin: Vec2,
    pub cell: Vec2,
    pub height: f32,
}

impl WaterGridLayout {
    /// The layout of a generated surface of `water` (`None` for a mesh surface).
    pub fn of(
        water: &caustics_core::scene::Water,
        grid: &caustics_core::water::WaterGrid,
    ) -> Option<Self> {
        let n = grid.resolution;
        if n < 2 || grid.positions.len() != (n as usize) * (n as usize) {
            return None;
        }
        Some(Self {
            resolution: n,
            origin: water.center - water.size * 0.5,
            cell: water.size / (n - 1) as f32,
            height: water.height,
        })
    }
}

/// Which branch of each camera ray the gather follows from the water point W.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GatherBranch {
    /// A camera above the water: the ray refracted into the water at W, to the surface the
    /// pixel sees, weighted by the Fresnel transmittance `(1 - R) (n_air / n_water)^2`.
    Refracted,
    /// A camera in the water: the ray reflected at W seen from below (the main branch
    /// under total internal reflection, else the Fresnel-reflected one), to that branch's
    /// surface, weighted by R (1 under total internal reflection) and the extinction from
    /// the eye to W: the medium the camera sees in the water's mirror image, which the
    /// straight hulls leave out.
    Mirror,
    /// A camera in the water without the hulls (a device without tessellation or geometry
    /// shaders, or the compute path chosen): each pixel's eye ray itself, from the eye along
    /// `camera`'s pixel direction ([`crate::CameraBasis::pixel_direction`] of this pass's
    /// size) to the water point it meets from below or the surface it sees, attenuated
    /// from the eye; with `mirror`, the [`GatherBranch::Mirror`] part added, so that one pass
    /// makes the whole layer. `position_depth` holds the shade points, as for `Mirror`.
    Underwater { camera: CameraBasis, mirror: bool },
}

/// What the gather reads.
#[derive(Clone, Copy)]
pub struct BeamGatherInputs<'a> {
    pub beams: BeamInputs<'a>,
    pub grid: WaterGridLayout,
    pub branch: GatherBranch,
    /// `vec4[2 * width * height]`, `GBufferWaterOutputs::water_hit`.
    pub water_hit: &'a Buffer,
    /// [`GatherBranch::Refracted`]: `vec4[width * height]`, the through-water G-buffer's
    /// `position_depth`; [`GatherBranch::Mirror`] and [`GatherBranch::Underwater`]:
    /// `vec4[2 * width * height]`, its `GBufferWaterOutputs::shade_points` (main and mirror
    /// surfaces).
    pub position_depth: &'a Buffer,
    /// Radiance (`vec4[width * height]`) the result is added to, e.g. the upsampled hulls
    /// of the straight part of a camera in the water's rays; `None` for zero.
    pub add_to: Option<&'a Buffer>,
    /// n_water / n_air of the camera rays per channel (x alone when `beams.channels` is 1:
    /// the G-buffer's).
    pub camera_ior: Vec3,
    /// The IORs step 1 refracted the light with per channel (x alone for one channel), for
    /// the flat-water map of the lookup.
    pub light_ior: Vec3,
    /// Gather one pixel per 2x2 block, and fill each pixel from the samples around it where
    /// their rays run like its own, gathering it itself elsewhere (the module header,
    /// "Half resolution").
    pub half_resolution: bool,
}

/// The pass's results, valid once the recording ran.
#[derive(Clone, Copy)]
pub struct BeamGatherOutputs<'a> {
    /// `vec4[width * height]`: rgb in-scattered radiance, w chords added.
    pub radiance: &'a Buffer,
    /// `uint[2]` per channel: the lookup margin and the deepest hit below the water (f32
    /// bits).
    pub bounds: &'a Buffer,
}

caustics_core::gpu_struct! {
    /// The per-frame parameters the host writes, 304 bytes; one per channel under
    /// dispersion (its camera and light IORs).
    struct GatherParams {
        /// Light, medium; camera.xyz the eye.
        beam: BeamParams,
        /// xz rest position of vertex (0, 0), then the cell's x and z size.
        grid: [f32; 4],
        /// x: mean water height h, y: 1 / IOR of the camera rays (n_air / n_water), z: largest
        /// compression ratio.
        water: [f32; 4],
        /// w 0: xyz the sun's ray refracted by flat water; w 1: xyz a point.
        virtual_light: [f32; 4],
        /// x: vertices per grid side N, y: chord steps at most, zw: image size.
        sizes: [u32; 4],
        /// `GATHER_STRAIGHT`: pixel (x, y) looks along view_forward + u view_right + v view_up,
        /// u = 2 (x + 0.5) / w - 1, v = 1 - 2 (y + 0.5) / h (right and up scaled by the
        /// half-angles' tangents).
        view_right: [f32; 4],
        view_up: [f32; 4],
        view_forward: [f32; 4],
        /// `GATHER_SPARSE`, `GATHER_FILL`: xy the sample buffer's address (low, high word), zw
        /// the samples per row and column.
        sparse: [u32; 4],
        /// `GATHER_FILL`, `GATHER_REGATHER`: xy the regather list's address (low, high word):
        /// `REGATHER_HEADER` counts (one per channel's pass), then per entry a pixel in the
        /// low 30 bits and its parts to gather in the top two (`REGATHER_*`).
        regather: [u32; 4],
    }
}

caustics_core::gpu_struct! {
    /// Per water triangle, what the gather's rays need of its beam, built once a frame by
    /// `gather_boxes.comp` so that no ray rebuilds it from the corners (`BeamFrame` and
    /// `BeamIntegrand` of `shaders/common/beams.glsl`; 256 bytes).
    struct BeamRecord {
        /// xy lo, zw hi of the box in the grid's plane that holds the beam's preimage (lo > hi:
        /// no beam).
        preimage_box: [f32; 4],
        /// xyz the centre of the corners' bounding sphere, w its squared radius.
        sphere: [f32; 4],
        /// The top cap's corners; w: the corners' extent along the rays' mean direction (lo,
        /// hi), then the caps' centroids' distance along it.
        top0: [f32; 4],
        top1: [f32; 4],
        top2: [f32; 4],
        /// xyz the rays' unit mean direction, w their mean length between the caps.
        direction: [f32; 4],
        /// xyz the top cap's centroid.
        top_centroid: [f32; 4],
        /// xyz the unit normals of the top and bottom caps' planes, out of the beam (zero:
        /// degenerate), and the unit mean direction as the clipping planes normalise it.
        top_normal: [f32; 4],
        bottom_normal: [f32; 4],
        unit_direction: [f32; 4],
        /// xyz the bottom cap's first corner.
        bottom_corner: [f32; 4],
        /// Each side ray's direction per unit of advance along the mean direction.
        edge0: [f32; 4],
        edge1: [f32; 4],
        edge2: [f32; 4],
        /// xyz the cross-section's coefficients over the water triangle's lit area.
        section: [f32; 4],
        /// rgb the irradiance at the water times the corners' mean transmittance.
        light: [f32; 4],
    }
}

caustics_core::gpu_push! {
    /// The push constants of the gather's three shaders; 128 bytes, all that every Vulkan
    /// device offers.
    struct GatherPush {
        /// Water index buffer, 3 per triangle.
        indices: u64 as UintArray,
        /// Water vertices.
        water: u64 as WaterVertexArray,
        /// Step 1 positions: xyz hit, w = valid.
        refracted: u64 as Vec4Array,
        /// Step 1 records (transmittance)
        records: u64 as RefractedVertexIn,
        /// Step 1 per-triangle compression ratio.
        ratios: u64 as FloatArray,
        params: u64 as GatherParamsRef,
        /// [0] margin (float bits), [1] deepest hit below h (float bits)
        bounds: u64 as UintArray,
        /// G-buffer: [i] water point, w Fresnel R; [count + i] mirror dir, w met.
        water_hit: u64 as Vec4Array,
        /// G-buffer: the surface each pixel sees (GATHER_MIRROR: shade points)
        position_depth: u64 as Vec4Array,
        /// Rgb in-scattered radiance, w chords added.
        radiance: u64 as Vec4Rw,
        /// Pixels.
        count: u32,
        vertex_count: u32,
        triangle_count: u32,
        /// BEAM_IGNORE_COMPRESSION, BEAM_BLEND_BACK_FACES, GATHER_*.
        flags: u32,
        threshold: f32,
        /// GATHER_ALL_CHANNELS, or the one channel of this pass.
        channel: u32,
        /// Per vertex: xy water_preimage of the water point, zw of the hit.
        preimages: u64 as Vec4Rw,
        /// 0, or radiance the result is added to (the hulls' straight part)
        base: u64 as Vec4Array,
        /// Per triangle: its beam's record (gather_boxes.comp)
        boxes: u64 as BeamRecordArray,
    }
}

caustics_core::gpu_consts! {
    /// `GatherPush::channel` and the gather's bits of `GatherPush::flags` (beside the beams'
    /// `BEAM_*` bits 1, 2, 4-8 and 32).
    const GATHER_FLAGS = [
        /// `GatherPush::channel` of a pass that writes every channel (no dispersion); 0, 1 or
        /// 2 is a pass of one channel under dispersion, which keeps only that channel of its
        /// radiance and adds it to what the passes of the channels before it wrote (channel
        /// 0 writes alone).
        const GATHER_ALL_CHANNELS: u32 = 3;
        /// The mirror branch: a camera in the water gathers along its ray reflected at the
        /// water point it sees from below (total internal reflection, or the
        /// Fresnel-reflected branch inside Snell's window), position_depth holding the
        /// G-buffer's shade points (main [i] and mirror [count + i] surface, w 1 where there
        /// is one).
        const GATHER_MIRROR: u32 = 16;
        /// The straight branch: a camera in the water gathers along its eye rays themselves,
        /// each pixel's direction from the camera basis (`GatherParams::view_*`), to the
        /// water point or the main shade point (position_depth holds the shade points).
        const GATHER_STRAIGHT: u32 = 64;
        /// The half-resolution gather's pass over one sample pixel per 2x2 block into
        /// `GatherParams::sparse`'s buffer (gather.comp's header).
        const GATHER_SPARSE: u32 = 128;
        /// The half-resolution gather's pass that fills every pixel from those samples, and
        /// lists the pixels (and their parts) where they disagree for `GATHER_REGATHER`.
        const GATHER_FILL: u32 = 256;
        /// The pass after `GATHER_FILL` that gathers the listed pixels' parts themselves and
        /// adds them: one thread per entry, so the pixels that must be gathered run side by
        /// side instead of each holding up the pixels filled beside it.
        const GATHER_REGATHER: u32 = 512;
        /// The regather list's counts before its entries (uints).
        const REGATHER_HEADER: u32 = 4;
        /// An entry's part bit: the straight eye ray (`GATHER_STRAIGHT`).
        const REGATHER_STRAIGHT: u32 = 1;
        /// An entry's part bit: the refracted or mirror branch.
        const REGATHER_BRANCH: u32 = 2;
    ];
}

/// Bytes of one channel's bounds (`uint[2]`).
const BOUNDS_BYTES: u64 = 8;

/// The GLSL of the gather's parameters, push constants and flags,
/// `shaders/common/generated/beam_gather.glsl`.
pub(crate) const GLSL: Header = Header {
    name: "beam_gather",
    doc: "The parameters, push constants and flags of the compute beam gather (shaders/beams/).",
    items: &[
        Item::Consts(&GATHER_FLAGS),
        Item::Struct(&GatherParams::LAYOUT),
        Item::Struct(&BeamRecord::LAYOUT),
        Item::Members(&GatherPush::LAYOUT),
    ],
};

/// The compute gather: its pipelines, parameters, bounds and output.
pub struct BeamGather {
    ctx: Arc<Context>,
    bounds_pipeline: ComputePipeline,
    boxes_pipeline: ComputePipeline,
    gather: ComputePipeline,
    params: Buffer,
    bounds: Buffer,
    radiance: Buffer,
    /// Per water vertex and channel, the preimages of its water point and hit (`vec4`),
    /// grown to the largest grid and channel count recorded.
    preimages: Option<Buffer>,
    /// Per water triangle and channel, the box of its beam's preimage (`vec4`: lo, hi), grown
    /// likewise.
    boxes: Option<Buffer>,
    /// [`BeamGatherInputs::half_resolution`]'s samples (`vec4` per 2x2 block), made on first
    /// use.
    samples: Option<Buffer>,
    /// The half resolution's regather list (`GatherParams::regather`), made with the samples.
    regather: Option<Buffer>,
    settings: BeamSettings,
}

/// Where the lookup maps points from: the sun's ray refracted by flat water (w 0), or for a
/// spot a point above it `ior` times as high above the water (w 1), where refraction near
/// the vertical makes its light seem to come from.
fn virtual_light(light: &Light, ior: f32, height: f32) -> Vec4 {
    match *light {
        Light::Directional { direction, .. } => {
            match refract(direction.normalize_or_zero(), Vec3::Y, 1.0, ior) {
                Refraction::Refracted(t) if t.y < -1e-3 => t.extend(0.0),
                // Grazing or upward light: the vertical, and the margin covers the rest.
                _ => Vec4::new(0.0, -1.0, 0.0, 0.0),
            }
        }
        Light::Spot { position, .. } => {
            let above = (position.y - height).max(1e-3);
            Vec3::new(position.x, height + ior.max(1.0) * above, position.z).extend(1.0)
        }
    }
}

/// True for a positive number (false for NaN).
fn positive(x: f32) -> bool {
    x > 0.0
}

impl BeamGather {
    pub fn new(ctx: &Arc<Context>, settings: &BeamSettings) -> Result<Self> {
        if !ctx.features().shader_int64 {
            return Err(BeamError::MissingFeature("shaderInt64"));
        }
        let (w, h) = (settings.width, settings.height);
        if w == 0 || h == 0 || w > 16384 || h > 16384 {
            return Err(BeamError::BadSize(w, h));
        }
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::TRANSFER_DST
            | vk::BufferUsageFlags::TRANSFER_SRC
            | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS;
        let buffer =
            |bytes: u64, name: &str| ctx.create_buffer(bytes, usage, MemoryLocation::GpuOnly, name);
        Ok(Self {
            bounds_pipeline: pipeline(
                ctx,
                "gather volumetric beams bounds",
                BOUNDS_SPV,
                size_of::<GatherPush>(),
            )?,
            boxes_pipeline: pipeline(
                ctx,
                "gather volumetric beams boxes",
                BOXES_SPV,
                size_of::<GatherPush>(),
            )?,
            gather: pipeline(ctx, PASS_NAME, GATHER_SPV, size_of::<GatherPush>())?,
            params: buffer(
                3 * size_of::<GatherParams>() as u64,
                "beam gather parameters",
            )?,
            bounds: buffer(3 * BOUNDS_BYTES, "beam gather bounds")?,
            radiance: buffer(u64::from(w) * u64::from(h) * 16, "beam gather radiance")?,
            preimages: None,
            boxes: None,
            samples: None,
            regather: None,
            settings: *settings,
            ctx: ctx.clone(),
        })
    }

    /// The outputs as the last record left them.
    pub fn outputs(&self) -> BeamGatherOutputs<'_> {
        BeamGatherOutputs {
            radiance: &self.radiance,
            bounds: &self.bounds,
        }
    }

    /// Records the bounds and the gather into `cmd`; the inputs' writes must be visible to
    /// compute reads, and the caller's reads of the outputs wait for compute writes.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &BeamGatherInputs<'_>,
    ) -> Result<BeamGatherOutputs<'_>> {
        self.record_parts(cmd, inputs, None)
    }

    /// As [`BeamGather::record`], with each part in a scope of `timer` nested in the
    /// caller's ([`PART_NAMES`]: the bounds and boxes, the half-resolution samples, the
    /// gather or fill; a part recorded once per channel adds up under one name).
    pub fn record_timed(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &BeamGatherInputs<'_>,
        timer: &mut GpuTimer,
    ) -> Result<BeamGatherOutputs<'_>> {
        self.record_parts(cmd, inputs, Some(timer))
    }

    fn record_parts(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &BeamGatherInputs<'_>,
        timer: Option<&mut GpuTimer>,
    ) -> Result<BeamGatherOutputs<'_>> {
        let b = &inputs.beams;
        check_inputs(b)?;
        let s = &self.settings;
        let count = s.width * s.height;
        let g = &inputs.grid;
        let n = u64::from(g.resolution);
        if g.resolution < 2 || u64::from(b.vertex_count) != n * n {
            return Err(BeamError::BadInput(format!(
                "the gather needs a generated water grid: {} vertices is not {}^2",
                b.vertex_count, g.resolution
            )));
        }
        if !positive(g.cell.min_element()) || !g.origin.is_finite() || !g.height.is_finite() {
            return Err(BeamError::BadInput(format!("bad water grid layout {g:?}")));
        }
        let channels = b.channels as usize;
        let (camera_ior, light_ior) = (inputs.camera_ior, inputs.light_ior);
        if !(0..channels).all(|c| positive(camera_ior[c]) && positive(light_ior[c])) {
            return Err(BeamError::BadInput(format!(
                "indices of refraction {camera_ior} and {light_ior} must be positive in each \
                 of the {channels} channels"
            )));
        }
        let pixels = u64::from(count);
        let surfaces = match inputs.branch {
            GatherBranch::Refracted => 16 * pixels,
            GatherBranch::Mirror | GatherBranch::Underwater { .. } => 32 * pixels,
        };
        // The straight rays' directions, as the G-buffer's camera rays of this size.
        let view = match inputs.branch {
            GatherBranch::Underwater { camera, .. } => {
                let ok = camera.origin.is_finite()
                    && [camera.right, camera.up, camera.forward]
                        .iter()
                        .all(|v| v.is_finite() && v.length() > 0.0)
                    && positive(camera.tan_half_y)
                    && positive(camera.aspect)
                    && camera.tan_half_y.is_finite()
                    && camera.aspect.is_finite();
                if !ok {
                    return Err(BeamError::BadInput(format!(
                        "the underwater gather's camera basis {camera:?} is not a camera"
                    )));
                }
                let tan_x = camera.tan_half_y * camera.aspect;
                [
                    (camera.right * tan_x).extend(0.0).to_array(),
                    (camera.up * camera.tan_half_y).extend(0.0).to_array(),
                    camera.forward.extend(0.0).to_array(),
                ]
            }
            _ => [[0.0; 4]; 3],
        };
        let add_to = inputs
            .add_to
            .into_iter()
            .map(|b| ("radiance to add to", b, 16 * pixels));
        for (what, buffer, bytes) in [
            ("G-buffer water hits", inputs.water_hit, 32 * pixels),
            ("G-buffer surfaces", inputs.position_depth, surfaces),
        ]
        .into_iter()
        .chain(add_to)
        {
            if buffer.size() < bytes {
                return Err(BeamError::BadInput(format!(
                    "{what} `{}` holds {} bytes, fewer than the {bytes} of {}x{} pixels",
                    buffer.name(),
                    buffer.size(),
                    s.width,
                    s.height
                )));
            }
        }
        let (sample_w, sample_h) = (s.width.div_ceil(2), s.height.div_ceil(2));
        if inputs.half_resolution {
            if count >= 1 << 30 {
                return Err(BeamError::BadInput(format!(
                    "{}x{} pixels are too many for the half-resolution gather's list (2^30)",
                    s.width, s.height
                )));
            }
            if self.regather.is_none() {
                self.regather = Some(self.ctx.create_buffer(
                    4 * (u64::from(REGATHER_HEADER) + pixels),
                    vk::BufferUsageFlags::STORAGE_BUFFER
                        | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS
                        | vk::BufferUsageFlags::TRANSFER_DST,
                    MemoryLocation::GpuOnly,
                    "beam gather regather list",
                )?);
            }
            // Two parts per sample (the branch, then the straight eye rays).
            if self.samples.is_none() {
                self.samples = Some(self.ctx.create_buffer(
                    2 * u64::from(sample_w) * u64::from(sample_h) * 16,
                    vk::BufferUsageFlags::STORAGE_BUFFER
                        | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
                    MemoryLocation::GpuOnly,
                    "beam gather half-resolution samples",
                )?);
            }
        }
        let sample_address = self.samples.as_ref().map_or(0, |b| b.device_address());
        let regather_address = self.regather.as_ref().map_or(0, |b| b.device_address());
        let preimage_bytes = u64::from(b.channels) * u64::from(b.vertex_count) * 16;
        if self
            .preimages
            .as_ref()
            .is_none_or(|p| p.size() < preimage_bytes)
        {
            // Made once for a frame's grid; a renderer's grid keeps its size.
            self.preimages = Some(self.ctx.create_buffer(
                preimage_bytes,
                vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
                MemoryLocation::GpuOnly,
                "beam gather preimages",
            )?);
        }
        let record_bytes = size_of::<BeamRecord>() as u64;
        let box_bytes = u64::from(b.channels) * u64::from(b.triangle_count) * record_bytes;
        if self.boxes.as_ref().is_none_or(|p| p.size() < box_bytes) {
            self.boxes = Some(self.ctx.create_buffer(
                box_bytes.max(record_bytes),
                vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
                MemoryLocation::GpuOnly,
                "beam gather beam records",
            )?);
        }
        let preimages = self.preimages.as_ref().expect("made above");
        let boxes = self.boxes.as_ref().expect("made above");
        let m = b.medium;
        let params: Vec<GatherParams> = (0..channels)
            .map(|c| GatherParams {
                beam: BeamParams {
                    camera: b.camera.position.extend(1.0).to_array(),
                    sigma_s: m.scattering.extend(m.phase.mean_cosine()).to_array(),
                    sigma_t: m.extinction().extend(0.0).to_array(),
                    ..light_params(&b.light)
                },
                grid: [g.origin.x, g.origin.y, g.cell.x, g.cell.y],
                water: [g.height, 1.0 / camera_ior[c], MAX_COMPRESSION, 0.0],
                virtual_light: virtual_light(&b.light, light_ior[c], g.height).to_array(),
                sizes: [g.resolution, MAX_CHORD_STEPS, s.width, s.height],
                view_right: view[0],
                view_up: view[1],
                view_forward: view[2],
                sparse: [
                    sample_address as u32,
                    (sample_address >> 32) as u32,
                    sample_w,
                    sample_h,
                ],
                regather: [
                    regather_address as u32,
                    (regather_address >> 32) as u32,
                    0,
                    0,
                ],
            })
            .collect();
        let flags = if s.ignore_compression {
            BEAM_IGNORE_COMPRESSION
        } else {
            0
        } | if s.blend_back_faces {
            BEAM_BLEND_BACK_FACES
        } else {
            0
        } | match inputs.branch {
            GatherBranch::Refracted => 0,
            GatherBranch::Mirror => GATHER_MIRROR,
            GatherBranch::Underwater { mirror: true, .. } => GATHER_STRAIGHT | GATHER_MIRROR,
            GatherBranch::Underwater { mirror: false, .. } => GATHER_STRAIGHT,
        };
        let base = GatherPush {
            indices: b.indices.device_address(),
            water: b.water.device_address(),
            refracted: b.refracted_positions.device_address(),
            records: b.refracted_vertices.device_address(),
            ratios: b.ratios.device_address(),
            params: self.params.device_address(),
            bounds: self.bounds.device_address(),
            water_hit: inputs.water_hit.device_address(),
            position_depth: inputs.position_depth.device_address(),
            radiance: self.radiance.device_address(),
            count,
            vertex_count: b.vertex_count,
            triangle_count: b.triangle_count,
            flags,
            threshold: s.threshold,
            channel: GATHER_ALL_CHANNELS,
            preimages: preimages.device_address(),
            base: inputs.add_to.map_or(0, |b| b.device_address()),
            boxes: boxes.device_address(),
        };
        // Channel c's pass: its refracted mesh, parameters, bounds and preimages.
        let channel_push = |c: usize| {
            if channels == 1 {
                return base;
            }
            let (v, t) = (
                c as u64 * u64::from(b.vertex_count),
                c as u64 * u64::from(b.triangle_count),
            );
            GatherPush {
                refracted: base.refracted + 16 * v,
                records: base.records + size_of::<RefractedVertex>() as u64 * v,
                ratios: base.ratios + 4 * t,
                params: base.params + (c * size_of::<GatherParams>()) as u64,
                bounds: base.bounds + c as u64 * BOUNDS_BYTES,
                preimages: base.preimages + 16 * v,
                boxes: base.boxes + size_of::<BeamRecord>() as u64 * t,
                channel: c as u32,
                ..base
            }
        };
        let ctx = &*self.ctx;
        let d = ctx.device();
        ctx.begin_label(cmd, PASS_NAME);
        let transfer = |src: vk::AccessFlags,
                        dst: vk::AccessFlags,
                        src_stage: vk::PipelineStageFlags,
                        dst_stage: vk::PipelineStageFlags| {
            let barrier = vk::MemoryBarrier::default()
                .src_access_mask(src)
                .dst_access_mask(dst);
            // SAFETY: `cmd` is recording on this device, outside a rendering.
            unsafe {
                d.cmd_pipeline_barrier(
                    cmd,
                    src_stage,
                    dst_stage,
                    vk::DependencyFlags::empty(),
                    &[barrier],
                    &[],
                    &[],
                );
            }
        };
        // The previous frame's shaders may still read the parameters and bounds.
        transfer(
            vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE,
            vk::AccessFlags::TRANSFER_WRITE,
            vk::PipelineStageFlags::COMPUTE_SHADER,
            vk::PipelineStageFlags::TRANSFER,
        );
        // SAFETY: both buffers have TRANSFER_DST usage and the sizes written fit them (three
        // channels' parameters and bounds).
        unsafe {
            d.cmd_update_buffer(cmd, self.params.raw(), 0, bytemuck::cast_slice(&params));
            d.cmd_fill_buffer(cmd, self.bounds.raw(), 0, 3 * BOUNDS_BYTES, 0);
            if let Some(list) = self.regather.as_ref().filter(|_| inputs.half_resolution) {
                d.cmd_fill_buffer(cmd, list.raw(), 0, 4 * u64::from(REGATHER_HEADER), 0);
            }
        }
        transfer(
            vk::AccessFlags::TRANSFER_WRITE,
            vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE,
            vk::PipelineStageFlags::TRANSFER,
            vk::PipelineStageFlags::COMPUTE_SHADER,
        );
        shader_barrier(ctx, cmd, vk::PipelineStageFlags::COMPUTE_SHADER);
        // The channels' bounds and boxes passes write disjoint buffers (the boxes read the
        // bounds passes' preimages); each gather pass after the first adds to the radiance
        // the one before wrote, so a barrier separates them.
        let mut part = PartTimer::new(timer);
        let result = (|| -> Result<()> {
            part.begin(cmd, PART_NAMES[0]);
            for c in 0..channels {
                self.bounds_pipeline.dispatch(
                    cmd,
                    &channel_push(c),
                    dispatch_grid(b.vertex_count),
                )?;
            }
            shader_barrier(ctx, cmd, vk::PipelineStageFlags::COMPUTE_SHADER);
            for c in 0..channels {
                self.boxes_pipeline.dispatch(
                    cmd,
                    &channel_push(c),
                    dispatch_grid(b.triangle_count),
                )?;
            }
            part.end(cmd);
            for c in 0..channels {
                let push = channel_push(c);
                if inputs.half_resolution {
                    // This channel's samples, then its pass filling from them (the next
                    // channel's samples overwrite them after it).
                    shader_barrier(ctx, cmd, vk::PipelineStageFlags::COMPUTE_SHADER);
                    part.begin(cmd, PART_NAMES[1]);
                    let sparse = GatherPush {
                        flags: flags | GATHER_SPARSE,
                        ..push
                    };
                    self.gather
                        .dispatch(cmd, &sparse, dispatch_grid(sample_w * sample_h))?;
                    part.end(cmd);
                }
                shader_barrier(ctx, cmd, vk::PipelineStageFlags::COMPUTE_SHADER);
                part.begin(cmd, PART_NAMES[2]);
                let fill = if inputs.half_resolution {
                    GATHER_FILL
                } else {
                    0
                };
                let fill_push = GatherPush {
                    flags: flags | fill,
                    ..push
                };
                self.gather
                    .dispatch(cmd, &fill_push, dispatch_grid(count))?;
                part.end(cmd);
                if inputs.half_resolution {
                    // The pixels the fill listed, one thread each (the list's length is on
                    // the GPU: the threads past it return at once).
                    shader_barrier(ctx, cmd, vk::PipelineStageFlags::COMPUTE_SHADER);
                    part.begin(cmd, PART_NAMES[3]);
                    let regather = GatherPush {
                        flags: flags | GATHER_REGATHER,
                        ..push
                    };
                    self.gather.dispatch(cmd, &regather, dispatch_grid(count))?;
                    part.end(cmd);
                }
            }
            Ok(())
        })();
        shader_barrier(ctx, cmd, vk::PipelineStageFlags::COMPUTE_SHADER);
        ctx.end_label(cmd);
        result?;
        Ok(self.outputs())
    }
}
