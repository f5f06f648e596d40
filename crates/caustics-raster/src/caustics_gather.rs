//! Surface caustics by a world-space gather: step 3's traced hits become photons in a
//! spatial hash on the GPU, and every surface point the camera sees, on the main branch and
//! in the water's mirror image, sums the photons around it. Unlike the screen-space splat
//! ([`crate::splat`]) it needs no straight view of the point, and it is exact per pixel to
//! the kernel's width, so nothing has to be blurred afterwards.
//!
//! Inputs ([`CausticsGatherInputs`]): the maps of hit records as the splat takes them
//! ([`SplatMap`]; the flux of a record is the splat's), the caustics map's positions (the
//! rays' origins), the medium's extinction, the full-resolution surface points of both camera
//! branches with their normals and water hits (`GBufferWaterOutputs`), the camera.
//!
//! Outputs ([`CausticsGatherOutputs`]), `vec4` per pixel, branch `b` (0 main, 1 mirror) of
//! pixel `i` at `b * width * height + i`: `irradiance` (rgb W/m^2, w 1 where the branch has a
//! surface point, else all 0) and `stats` (the photons counted, the sum of their luminance
//! contributions and of its squares: the second moment, whose ratio to the squared sum is
//! the estimate's relative variance under Poisson statistics).
//!
//! The estimator: a record of texel `(x, y)` that hit the scene is a photon at its hit `x_j`
//! with flux `Phi_j`, normal `n_j` turned toward the light and footprint `(u_j, v_j)`: the
//! offsets to where its map neighbours hit on the same instance, in `n_j`'s tangent frame
//! ([`photon_basis`]). A surface point `p` with normal `n`, seen over a camera path of length
//! `L`, gathers
//!
//! ```text
//! E(p) = sum_j Phi_j * 3 / (pi sqrt(det S_j)) * (1 - q_j)^2,   q_j = s_j^T S_j^-1 s_j < 1,
//! S_j = c^2 (u_j u_j^T + v_j v_j^T), each eigenvalue raised to r_pixel^2,
//! r_pixel = min(k L alpha, 4 h)
//! ```
//!
//! over the photons with `n_j . n > cos_min`, `s_j` the offset `p - x_j` in the photon's
//! tangent plane (and `p` within the kernel's reach of that plane): each photon's biweight
//! kernel is the ellipse of `c` ([`FOOTPRINT_RADIUS`]) times the parallelogram its neighbours
//! span, each principal axis at least the pixel's kernel wide, normalised over the plane, so a lattice of photons gives its irradiance, stretched (light that
//! spread, a grazing surface) without stripes between its rows, and a caustic line stays as
//! narrow as the pixel across it. A photon without both neighbours has the disk of radius
//! `h`. `alpha` is the pixel's angle and `k` [`PIXEL_RADIUS`].
//!
//! Invariants: photons go into a hash of three levels of cubic cells, a list per bucket
//! built with atomic exchanges: cells of side `h` (the caller's), `2 h` and `4 h`, each photon
//! in the narrowest level that holds its kernel's reach before the pixel's (`R_j`, `c` times
//! the footprint's larger singular value; a footprint wider than [`COARSE_CELLS`] `h` is
//! scaled down to fit); a point visits the cells of each level within the larger of that
//! level's cell and the pixel kernel (27 of each for most) and skips photons of other cells
//! or levels sharing a bucket. The lists'
//! order depends on the GPU's scheduling, so the irradiance is summed in 64-bit fixed point
//! (2^32 units per W/m^2): a frame renders to the same bits every time (the statistics are
//! summed in floats and may differ in their last bits).
//!
//! Shaders: `shaders/caustics_gather/insert.comp` (one dispatch per map) and `gather.comp`,
//! under the debug label "gather surface caustics". CPU twin: [`gather_reference`], which
//! the GPU pass is tested against. Synchronisation: a compute barrier first (the trace's and
//! G-buffer's writes, earlier frames' reads); the caller's reads wait for compute writes.
//! Measurements are in BENCHMARKS.md ("Surface caustics gathered in world space").

use std::sync::Arc;

use ash::vk;
use caustics_core::gpu_layout::{GpuStruct, Header, Item};
use caustics_core::shader_types::{CausticsMapHit, Status};
use caustics_gpu::{
    Buffer, ComputePipeline, Context, GpuError, GpuTimer, MemoryLocation, PartTimer,
};
use glam::{Vec3, Vec4, Vec4Swizzles};

use crate::gbuffer::{dispatch_grid, pipeline, shader_barrier, transfer_for_compute};
use crate::splat::{MAX_MAPS, SplatMap, SplatMapParams, check_maps, map_params};

const INSERT_SPV: &[u8] = include_bytes!("../../../shaders/spirv/caustics_gather/insert.comp.spv");
const GATHER_SPV: &[u8] = include_bytes!("../../../shaders/spirv/caustics_gather/gather.comp.spv");

const NAME: &str = "gather surface caustics";

/// The timer scopes of [`CausticsGatherPass::record_timed`]: the photon table's
/// construction, then the gather.
pub const PART_NAMES: [&str; 2] = [
    "gather surface caustics: photon table",
    "gather surface caustics: gather",
];

/// The pixel's kernel radius in pixel spacings on the surface: the biweight kernel of this
/// radius weighs about the pixel's own area.
pub const PIXEL_RADIUS: f32 = 1.0;
/// A photon's kernel radius in units of its footprint's side: on a regular lattice of
/// photons the normalised biweight sums to its mean within 3 % from 1.5 spacings on (1.4 %
/// from 2), where the Epanechnikov kernel of one spacing is off by 30 %.
pub const FOOTPRINT_RADIUS: f32 = 1.5;

/// The widest photon kernel in cells: photons whose footprint is wider than a cell (where the
/// light spreads, or meets a surface at a grazing angle) go into the lists of cells two or
/// four times as wide (`PHOTON_LEVELS` levels in all), and every point searches the cells of each level
/// around it, so that a footprint may reach this many cells and the sparse rows of photons
/// still overlap; a wider footprint is scaled down to fit.
pub const COARSE_CELLS: f32 = 4.0;
/// The least cosine between a photon's normal and the gathering point's: photons on a
/// surface turned more than 60 degrees away (the other face of an edge) are not its light.
pub const MIN_COS: f32 = 0.5;
/// The widest pixel kernel in cells: a point that far from the camera that its pixel covers
/// more gathers as if it covered this much (fewer photons per pixel, the same mean).
pub const MAX_KERNEL_CELLS: f32 = 4.0;
caustics_core::gpu_consts! {
    /// The photon table's list end.
    const PHOTON_LISTS = [
        /// The empty list of a bucket (`heads`), the end of one (`next`).
        const PHOTON_NONE: u32 = u32::MAX;
        /// The levels of cells of the photon hash (`cell`, 2 `cell`, 4 `cell`).
        const PHOTON_LEVELS: u32 = 3;
    ];
}

/// Why the gather refused its inputs or failed.
#[derive(Debug, thiserror::Error)]
pub enum CausticsGatherError {
    #[error(
        "gather surface caustics: size {0}x{1} is not usable: both sides must be at least 1 \
         and the pixel count at most 2^26"
    )]
    BadSize(u32, u32),
    #[error("gather surface caustics: {0}")]
    BadInput(String),
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

pub type Result<T, E = CausticsGatherError> = std::result::Result<T, E>;

/// What one gather depends on.
#[derive(Clone, Copy)]
pub struct CausticsGatherInputs<'a> {
    /// At most [`MAX_MAPS`], each square (`texels` a square number).
    pub maps: &'a [SplatMap<'a>],
    /// The caustics map's `vec4` positions, texel `t` at `t` (the refracted and reflected
    /// records' ray origins).
    pub origins: &'a Buffer,
    /// Extinction of the medium the refracted records' rays travel through, 1/m.
    pub sigma_t: Vec3,
    /// `2 * width * height` `vec4`: the main branch's surface point of pixel `i` at `i`, the
    /// mirror branch's at `width * height + i`, w 1 where there is one.
    pub points: &'a Buffer,
    /// `width * height` `vec4`: the main points' unit normals.
    pub main_normals: &'a Buffer,
    /// `width * height` `vec4`: the mirror points' unit normals.
    pub mirror_normals: &'a Buffer,
    /// `2 * width * height` `vec4`: the water point of pixel `i` at `i`, and at
    /// `width * height + i` w 1 where the camera ray met the water.
    pub water_hit: &'a Buffer,
    /// The camera's position.
    pub camera: Vec3,
    /// The angle one pixel spans, `2 tan(fov_y / 2) / height`.
    pub pixel_angle: f32,
    /// The hash cell's side in metres: the widest photon footprint kernel, and a quarter of
    /// the widest pixel kernel ([`cell_size`] gives one).
    pub cell: f32,
    /// A deliberate fault for negative controls: the kernel's `3 / (pi r^2)` left out, so
    /// the output is flux-weighted, not irradiance. `false` for real use.
    #[doc(hidden)]
    pub unnormalised: bool,
}

/// The pass's outputs, valid once the recording ran.
#[derive(Clone, Copy)]
pub struct CausticsGatherOutputs<'a> {
    pub irradiance: &'a Buffer,
    pub stats: &'a Buffer,
    pub width: u32,
    pub height: u32,
}

caustics_core::gpu_push! {
    struct InsertPush {
        records: u64 as CausticsMapHitArray,
        params: u64 as SplatParamsArray,
        origins: u64 as Vec4Array,
        photons: u64 as PhotonArray,
        heads: u64 as UintArray,
        next: u64 as UintArray,
        map: u32,
        side: u32,
        base: u32,
        table_mask: u32,
        /// The fine cells' side: the widest footprint of a photon in the fine lists, and
        /// that of a photon without both neighbours.
        cell: f32,
        /// The coarse cells' side ([`COARSE_CELLS`] fine ones): the widest footprint.
        coarse_cell: f32,
        /// The radius in units of the footprint's longer side.
        footprint_radius: f32,
        pad: u32,
    }
}

caustics_core::gpu_push! {
    struct GatherPush {
        /// Xyz position, w the pixel's angle (2 tan(fov_y / 2) / height)
        camera: Vec4,
        photons: u64 as PhotonArray,
        heads: u64 as UintArray,
        next: u64 as UintArray,
        points: u64 as Vec4Array,
        main_normals: u64 as Vec4Array,
        mirror_normals: u64 as Vec4Array,
        water_hit: u64 as Vec4Array,
        irradiance: u64 as Vec4Array,
        stats: u64 as Vec4Array,
        width: u32,
        height: u32,
        table_mask: u32,
        cell: f32,
        /// The coarse cells' side ([`COARSE_CELLS`] fine ones).
        coarse_cell: f32,
        /// The pixel's kernel radius in pixel spacings.
        pixel_radius: f32,
        /// The least cosine between a photon's normal and the point's.
        min_cos: f32,
        flags: u32,
        /// The widest pixel kernel, metres.
        max_kernel: f32,
        /// [`FOOTPRINT_RADIUS`]: the kernel's ellipse in footprints.
        footprint_radius: f32,
    }
}

caustics_core::gpu_consts! {
    /// Bits of `GatherPush::flags`.
    const GATHER_PUSH_FLAGS = [
        /// `CausticsGatherInputs::unnormalised`, a negative control's fault: the kernel's
        /// `3 / (pi r^2)` left out.
        const FLAG_UNNORMALISED: u32 = 1;
    ];
}

/// The GLSL of the pass's push constants and constants,
/// `shaders/common/generated/caustics_gather.glsl`.
pub(crate) const GLSL: Header = Header {
    name: "caustics_gather",
    doc: "The push constants of the world-space caustics gather (shaders/caustics_gather/).",
    items: &[
        Item::Consts(&PHOTON_LISTS),
        Item::Consts(&GATHER_PUSH_FLAGS),
        Item::Members(&InsertPush::LAYOUT),
        Item::Members(&GatherPush::LAYOUT),
    ],
};

/// A hash cell side for a camera whose typical surface point is `distance` metres away,
/// `pixel_angle` per pixel, over photons whose footprints are about `photon_spacing` wide:
/// the larger of that pixel's kernel and the photons' ([`FOOTPRINT_RADIUS`] spacings), so
/// that most points search the 27 cells around their own and most photons' kernels fit in
/// a cell; kept between 1 mm and `max`.
pub fn cell_size(pixel_angle: f32, distance: f32, photon_spacing: f32, max: f32) -> f32 {
    (PIXEL_RADIUS * pixel_angle * distance)
        .max(FOOTPRINT_RADIUS * photon_spacing)
        .clamp(1e-3, max.max(1e-3))
}

/// The gather pass: pipelines, the photon table sized for `capacity` records and the
/// outputs of `width x height` (both branches).
pub struct CausticsGatherPass {
    ctx: Arc<Context>,
    width: u32,
    height: u32,
    capacity: u64,
    table_mask: u32,
    insert: ComputePipeline,
    gather: ComputePipeline,
    params: Buffer,
    photons: Buffer,
    heads: Buffer,
    next: Buffer,
    irradiance: Buffer,
    stats: Buffer,
}

impl CausticsGatherPass {
    /// A pass for `width x height` pixels and up to `capacity` records over all maps.
    pub fn new(ctx: &Arc<Context>, width: u32, height: u32, capacity: u64) -> Result<Self> {
        let pixels = u64::from(width) * u64::from(height);
        if width == 0 || height == 0 || pixels > 1 << 26 {
            return Err(CausticsGatherError::BadSize(width, height));
        }
        if capacity == 0 || capacity >= u64::from(PHOTON_NONE) {
            return Err(CausticsGatherError::BadInput(format!(
                "{capacity} records cannot be gathered: between 1 and 2^32 - 2 expected"
            )));
        }
        // About one bucket per record, as a power of two, within 2^12..=2^24.
        let buckets = capacity.next_power_of_two().clamp(1 << 12, 1 << 24);
        let buffer = |bytes: u64, what: &str| {
            ctx.create_buffer(
                bytes,
                vk::BufferUsageFlags::STORAGE_BUFFER
                    | vk::BufferUsageFlags::TRANSFER_DST
                    | vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::GpuOnly,
                &format!("caustics gather {what}"),
            )
        };
        Ok(Self {
            insert: pipeline(
                ctx,
                "caustics gather insert",
                INSERT_SPV,
                size_of::<InsertPush>(),
            )?,
            gather: pipeline(ctx, "caustics gather", GATHER_SPV, size_of::<GatherPush>())?,
            params: buffer(
                (MAX_MAPS * size_of::<SplatMapParams>()) as u64,
                "map parameters",
            )?,
            photons: buffer(capacity * PHOTON_BYTES, "photons")?,
            heads: buffer(buckets * 4, "buckets")?,
            next: buffer(capacity * 4, "lists")?,
            irradiance: buffer(2 * pixels * 16, "irradiance")?,
            stats: buffer(2 * pixels * 16, "statistics")?,
            table_mask: (buckets - 1) as u32,
            capacity,
            width,
            height,
            ctx: ctx.clone(),
        })
    }

    pub fn outputs(&self) -> CausticsGatherOutputs<'_> {
        CausticsGatherOutputs {
            irradiance: &self.irradiance,
            stats: &self.stats,
            width: self.width,
            height: self.height,
        }
    }

    /// Records the photon table's construction from every map and the gather into `cmd`.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &CausticsGatherInputs<'_>,
    ) -> Result<CausticsGatherOutputs<'_>> {
        self.record_parts(cmd, inputs, None)
    }

    /// As [`CausticsGatherPass::record`], with the photon table's construction and the
    /// gather each in a scope of `timer` ([`PART_NAMES`]) nested in the caller's.
    pub fn record_timed(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &CausticsGatherInputs<'_>,
        timer: &mut GpuTimer,
    ) -> Result<CausticsGatherOutputs<'_>> {
        self.record_parts(cmd, inputs, Some(timer))
    }

    fn record_parts(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &CausticsGatherInputs<'_>,
        timer: Option<&mut GpuTimer>,
    ) -> Result<CausticsGatherOutputs<'_>> {
        let sides = self.check(inputs)?;
        let mut part = PartTimer::new(timer);
        let ctx = &*self.ctx;
        let compute = vk::PipelineStageFlags::COMPUTE_SHADER;
        let params: Vec<SplatMapParams> = inputs
            .maps
            .iter()
            .map(|m| map_params(m, inputs.sigma_t, 1.0, 0.0))
            .collect();
        ctx.begin_label(cmd, NAME);
        let result = (|| -> Result<()> {
            part.begin(cmd, PART_NAMES[0]);
            transfer_for_compute(ctx, cmd, |d| {
                // SAFETY: `cmd` is recording on this device, outside a render pass; the
                // buckets and the parameters have TRANSFER_DST usage, sizes multiples of 4,
                // and the parameters (at most MAX_MAPS records, checked) fit theirs.
                unsafe {
                    d.cmd_fill_buffer(cmd, self.heads.raw(), 0, vk::WHOLE_SIZE, PHOTON_NONE);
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
            let mut base = 0u32;
            for (k, (map, side)) in inputs.maps.iter().zip(&sides).enumerate() {
                let records = map.texels * map.channels;
                if records == 0 {
                    continue;
                }
                let push = InsertPush {
                    records: map.records.device_address(),
                    params: self.params.device_address(),
                    origins: inputs.origins.device_address(),
                    photons: self.photons.device_address(),
                    heads: self.heads.device_address(),
                    next: self.next.device_address(),
                    map: k as u32,
                    side: *side,
                    base,
                    table_mask: self.table_mask,
                    cell: inputs.cell,
                    coarse_cell: COARSE_CELLS * inputs.cell,
                    footprint_radius: FOOTPRINT_RADIUS,
                    pad: 0,
                };
                self.insert.dispatch(cmd, &push, dispatch_grid(records))?;
                base += records;
            }
            part.end(cmd);
            shader_barrier(ctx, cmd, compute);
            part.begin(cmd, PART_NAMES[1]);
            let push = GatherPush {
                camera: inputs.camera.extend(inputs.pixel_angle),
                photons: self.photons.device_address(),
                heads: self.heads.device_address(),
                next: self.next.device_address(),
                points: inputs.points.device_address(),
                main_normals: inputs.main_normals.device_address(),
                mirror_normals: inputs.mirror_normals.device_address(),
                water_hit: inputs.water_hit.device_address(),
                irradiance: self.irradiance.device_address(),
                stats: self.stats.device_address(),
                width: self.width,
                height: self.height,
                table_mask: self.table_mask,
                cell: inputs.cell,
                coarse_cell: COARSE_CELLS * inputs.cell,
                pixel_radius: PIXEL_RADIUS,
                min_cos: MIN_COS,
                flags: if inputs.unnormalised {
                    FLAG_UNNORMALISED
                } else {
                    0
                },
                max_kernel: MAX_KERNEL_CELLS * inputs.cell,
                footprint_radius: FOOTPRINT_RADIUS,
            };
            // Both branches; pixels without a mirror point write zeros there.
            self.gather.dispatch(
                cmd,
                &push,
                [self.width.div_ceil(8), self.height.div_ceil(8), 2],
            )?;
            part.end(cmd);
            Ok(())
        })();
        ctx.end_label(cmd);
        result?;
        Ok(self.outputs())
    }

    /// Checks the inputs; returns each map's side.
    fn check(&self, inputs: &CausticsGatherInputs<'_>) -> Result<Vec<u32>> {
        let bad = |m: String| Err(CausticsGatherError::BadInput(m));
        check_maps(inputs.maps, inputs.sigma_t).map_err(CausticsGatherError::BadInput)?;
        if !(inputs.cell.is_finite() && inputs.cell > 0.0) {
            return bad(format!(
                "the cell size must be finite and > 0, got {}",
                inputs.cell
            ));
        }
        if !(inputs.pixel_angle.is_finite()
            && inputs.pixel_angle > 0.0
            && inputs.camera.is_finite())
        {
            return bad(format!(
                "the camera (at {}, pixel angle {}) must be finite with a positive angle",
                inputs.camera, inputs.pixel_angle
            ));
        }
        let pixels = u64::from(self.width) * u64::from(self.height);
        for (what, b, n) in [
            ("points", inputs.points, 2 * pixels),
            ("main normals", inputs.main_normals, pixels),
            ("mirror normals", inputs.mirror_normals, pixels),
            ("water hits", inputs.water_hit, 2 * pixels),
        ] {
            if b.size() < n * 16 {
                return bad(format!(
                    "the {what} buffer `{}` holds {} bytes, {} needed for {}x{}",
                    b.name(),
                    b.size(),
                    n * 16,
                    self.width,
                    self.height
                ));
            }
        }
        let mut total = 0u64;
        let mut sides = Vec::with_capacity(inputs.maps.len());
        for (k, map) in inputs.maps.iter().enumerate() {
            let side = map.texels.isqrt();
            if side * side != map.texels {
                return bad(format!(
                    "map {k} has {} texels, not a square number",
                    map.texels
                ));
            }
            let records = u64::from(map.texels) * u64::from(map.channels);
            if inputs.origins.size() < u64::from(map.texels) * 16 {
                return bad(format!(
                    "the origins buffer `{}` holds {} bytes, too few for map {k}'s {} texels",
                    inputs.origins.name(),
                    inputs.origins.size(),
                    map.texels
                ));
            }
            total += records;
            sides.push(side);
        }
        if total > self.capacity {
            return bad(format!(
                "the maps hold {total} records, but the pass was made for {}; make it with \
                 the maps' total",
                self.capacity
            ));
        }
        Ok(sides)
    }
}

/// One map of hit records on the host, for [`gather_reference`].
pub struct HostMap<'a> {
    /// `channels * texels` records, channel c of texel t at `t + c * texels`.
    pub records: &'a [CausticsMapHit],
    /// The ray origin of each texel (the caustics map's positions).
    pub origins: &'a [Vec3],
    pub texels: u32,
    pub channels: u32,
    pub texel_flux: crate::splat::TexelFlux,
    pub path: HostPath<'a>,
}

/// [`SplatPath`](crate::SplatPath) on the host.
pub enum HostPath<'a> {
    Refracted,
    Reflected,
    Bounce {
        parents: &'a [CausticsMapHit],
        albedo: &'a [Vec3],
    },
}

/// Bytes of one photon in the table (three `vec4`, `photons.glsl`).
pub const PHOTON_BYTES: u64 = 48;

/// A photon of [`gather_reference`]: position, footprint radius (the kernel's widest reach
/// before the pixel's), flux, unit normal toward the light, and the footprint `(u, v)` in
/// [`photon_basis`]`(normal)` (zero for a photon without both neighbours, whose kernel is the
/// disk of `radius`).
#[derive(Clone, Copy, Debug)]
pub struct Photon {
    pub position: Vec3,
    pub radius: f32,
    pub footprint: Vec4,
    pub flux: Vec3,
    pub normal: Vec3,
}

/// The photons of `map` as `insert.comp` makes them (module docs) for the gather's hash
/// cell `cell`.
pub fn photons(map: &HostMap<'_>, sigma_t: Vec3, cell: f32) -> Vec<Photon> {
    let r_max = COARSE_CELLS * cell;
    let side = map.texels.isqrt();
    let n = map.texels as usize;
    let hit = |j: usize, instance: u32| {
        let r = &map.records[j];
        (r.status == Status::Hit as u32 && r.instance == instance).then(|| Vec3::from(r.position))
    };
    let mut out = Vec::new();
    for (i, h) in map
        .records
        .iter()
        .enumerate()
        .take(n * map.channels as usize)
    {
        if h.status != Status::Hit as u32 {
            continue;
        }
        let t = i % n;
        let p = Vec3::from(h.position);
        let (sigma, bounce) = match &map.path {
            HostPath::Refracted => (sigma_t, None),
            HostPath::Reflected => (Vec3::ZERO, None),
            HostPath::Bounce { parents, albedo } => (sigma_t, Some((&parents[i], *albedo))),
        };
        let mut flux = map.texel_flux.at(t as u32) * h.fresnel * (-sigma * h.distance).exp();
        let origin = match bounce {
            Some((parent, albedo)) => {
                let a = albedo
                    .get(parent.instance as usize)
                    .copied()
                    .unwrap_or(Vec3::ZERO);
                flux *= a * (-sigma * parent.distance).exp();
                Vec3::from(parent.position)
            }
            None => map.origins[t],
        };
        if map.channels == 3 {
            let c = i / n;
            flux = Vec3::from_array(std::array::from_fn(|k| if k == c { flux[k] } else { 0.0 }));
        }
        let peak = flux.max_element();
        if peak.is_nan() || peak <= 0.0 {
            continue;
        }
        let (x, y) = (t as u32 % side, t as u32 / side);
        let mut dx = (x + 1 < side).then(|| hit(i + 1, h.instance)).flatten();
        if dx.is_none() && x > 0 {
            dx = hit(i - 1, h.instance);
        }
        let s = side as usize;
        let mut dy = (y + 1 < side).then(|| hit(i + s, h.instance)).flatten();
        if dy.is_none() && y > 0 {
            dy = hit(i - s, h.instance);
        }
        let mut normal = Vec3::from(h.normal).normalize();
        if normal.dot(p - origin) > 0.0 {
            normal = -normal;
        }
        let (radius, footprint) = match (dx, dy) {
            (Some(a), Some(b)) => {
                let (t1, t2) = photon_basis(normal);
                let (a, b) = (a - p, b - p);
                let mut uv = Vec4::new(a.dot(t1), a.dot(t2), b.dot(t1), b.dot(t2));
                // The ellipse's longer semi-axis, as insert.comp computes it.
                let (u, v) = (uv.xy(), uv.zw());
                let (uu, vv, uw) = (u.dot(u), v.dot(v), u.dot(v));
                let (tr, det) = (uu + vv, uu * vv - uw * uw);
                let mut r =
                    FOOTPRINT_RADIUS * (0.5 * (tr + (tr * tr - 4.0 * det).max(0.0).sqrt())).sqrt();
                if r > r_max {
                    uv *= r_max / r;
                    r = r_max;
                }
                (r, uv)
            }
            _ => (cell, Vec4::ZERO),
        };
        out.push(Photon {
            position: p,
            radius,
            footprint,
            flux,
            normal,
        });
    }
    out
}

/// The irradiance `gather.comp` gives a point `p` with unit normal `normal` seen over a camera
/// path of `path` metres, from `photons` (a brute-force sum over all of them; the GPU's cell
/// search finds the same ones: it visits every cell within the widest kernel that can reach
/// the point). Also returns the number of photons counted.
pub fn gather_reference(
    photons: &[Photon],
    p: Vec3,
    normal: Vec3,
    path: f32,
    pixel_angle: f32,
    cell: f32,
) -> (Vec3, u32) {
    let r_pixel = (PIXEL_RADIUS * pixel_angle * path).min(MAX_KERNEL_CELLS * cell);
    let mut e = Vec3::ZERO;
    let mut count = 0;
    for ph in photons {
        // The reach of the photon's level (its cell) and of its own kernel.
        let level_cell = cell * f32::from(1u8 << photon_level(ph.radius, cell));
        let d = p - ph.position;
        let d2 = d.length_squared();
        let reach2 = r_pixel.max(level_cell).powi(2);
        let own2 = (ph.radius * ph.radius).max(r_pixel * r_pixel);
        if d2 >= reach2 || d2 >= own2 || ph.normal.dot(normal) <= MIN_COS {
            continue;
        }
        if let Some((w, area)) = photon_weight(d, ph, r_pixel) {
            e += ph.flux * (w / area);
            count += 1;
        }
    }
    (e, count)
}

/// The level of a photon whose kernel reaches `radius` before the pixel's: the first of the
/// cells `cell`, 2 `cell` and 4 `cell` wide that holds it (`photons.glsl`).
pub fn photon_level(radius: f32, cell: f32) -> u32 {
    if radius <= cell {
        0
    } else if radius <= 2.0 * cell {
        1
    } else {
        2
    }
}

/// The orthonormal tangent frame of unit normal `n` that `photons.glsl` builds (Duff et al.
/// 2017, "Building an orthonormal basis, revisited").
pub fn photon_basis(n: Vec3) -> (Vec3, Vec3) {
    let s = if n.z >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (
        Vec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x),
        Vec3::new(b, s + n.y * n.y * a, -n.y),
    )
}

/// `photon_weight` of `photons.glsl`: the unnormalised biweight `(1 - q)^2` of the photon's
/// kernel at offset `d` (point - photon) and the kernel's normalising area `pi sqrt(det) /
/// 3`: the footprint's ellipse ([`FOOTPRINT_RADIUS`] times the parallelogram `(u, v)` spans,
/// or the disk of `radius`), each principal axis at least `r_pixel` wide, in the photon's
/// tangent plane. `None` outside it.
fn photon_weight(d: Vec3, ph: &Photon, r_pixel: f32) -> Option<(f32, f32)> {
    let reach2 = (ph.radius * ph.radius).max(r_pixel * r_pixel);
    let along = d.dot(ph.normal);
    if along * along >= reach2 {
        return None;
    }
    let (t1, t2) = photon_basis(ph.normal);
    let (sx, sy) = (d.dot(t1), d.dot(t2));
    let uv = ph.footprint;
    let (mut a, mut b, mut e) = if uv == Vec4::ZERO {
        let a = ph.radius * ph.radius;
        (a, 0.0, a)
    } else {
        let c2 = FOOTPRINT_RADIUS * FOOTPRINT_RADIUS;
        (
            c2 * (uv.x * uv.x + uv.z * uv.z),
            c2 * (uv.x * uv.y + uv.z * uv.w),
            c2 * (uv.y * uv.y + uv.w * uv.w),
        )
    };
    let rp2 = r_pixel * r_pixel;
    let mean = 0.5 * (a + e);
    let half_gap = (0.25 * (a - e) * (a - e) + b * b).sqrt();
    let (major, minor) = (mean + half_gap, mean - half_gap);
    if rp2 >= major {
        (a, b, e) = (rp2, 0.0, rp2);
    } else if rp2 > minor {
        let m1 = glam::Vec2::new(b, minor - a);
        let m2 = glam::Vec2::new(minor - e, b);
        let m = if m1.dot(m1) >= m2.dot(m2) { m1 } else { m2 };
        let len2 = m.dot(m);
        let m = if len2 > 0.0 {
            m * (1.0 / len2.sqrt())
        } else {
            glam::Vec2::X
        };
        let k = rp2 - minor;
        a += k * m.x * m.x;
        b += k * m.x * m.y;
        e += k * m.y * m.y;
    }
    let det = a * e - b * b;
    if det.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let q = (e * sx * sx - 2.0 * b * sx * sy + a * sy * sy) / det;
    if q >= 1.0 {
        return None;
    }
    let w = 1.0 - q;
    Some((w * w, std::f32::consts::PI / 3.0 * det.sqrt()))
}
