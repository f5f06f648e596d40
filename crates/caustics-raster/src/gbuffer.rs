//! The camera G-buffer by ray tracing: one pinhole camera ray per pixel centre, traced
//! through the [`Tracer`] trait (so it runs on every GPU trace backend) and resolved into the
//! denoise guide layout plus albedo and ids.
//!
//! Inputs ([`GBufferInputs`]): the camera ([`CameraBasis`], from a [`PinholeCamera`]), the
//! tracer and the [`SceneAttributes`] of the same instances (shading normals), a colour
//! table of `vec4` per instance (rgb base colour) and the camera rays' cull mask.
//!
//! Outputs ([`GBufferOutputs`]), device-local storage buffers owned by the pass, pixel
//! `(x, y)` at `x + width * y`, row 0 at the top (the layout of `caustics-denoise`'s
//! `gpu/mod.rs`):
//! - `position_depth`: `vec4` (xyz world position, w linear view depth `t * dot(dir,
//!   forward)`, for a surface seen through the water `dot(P - camera, forward)`; background
//!   xyz 0 and w +inf);
//! - `normal`: `vec4` (unit world shading normal turned toward the camera, w 0; background 0);
//! - `albedo`: `vec4` (rgb from the colour table, w 0; background and instances past the
//!   table 0);
//! - `ids`: `uvec2` (instance, primitive; [`NO_HIT`] for the background).
//!
//! Resolution: a pass traces exactly its own pixel centres. The half-resolution G-buffer the
//! splat and the denoiser use is a second `GBufferPass` made at `(width / 2, height / 2)`
//! with the same camera, not a subsample of the full one: its pixels' centres are where its
//! guide values are meant, and the splat's footprint division needs the surface at that
//! pixel's centre ray. The cost is a second, quarter-size trace.
//!
//! Two ways to trace:
//! - [`GBufferPass::record`]: straight camera rays (the water mesh left out of the traced
//!   scene or masked out with `mask`), the view the surface-caustics splat projects into.
//! - [`GBufferPass::record_through_water`] ([`GBufferWater`]): the camera rays see the water
//!   surface (its instance in the traced scene, with a live copy of its vertices for the
//!   normals) and follow it as caustics-reference's camera paths do: where a ray meets the
//!   water first it splits by Fresnel into the refracted ray (the main branch, whose first
//!   object gives the pixel's position, normal, albedo, ids and depth) and the mirror ray
//!   (under total internal reflection, seen from below outside Snell's window, the mirror ray
//!   is the main branch). Extra outputs ([`GBufferWaterOutputs`]): the view transmittance
//!   (Fresnel (1 - R) (n_i / n_t)^2 times exp(-sigma_t l) through the medium), the
//!   environment radiance of the branches that escape (the sky, caustics_core's
//!   `Environment::sky`), both branches' surface points for the sun visibility, the mirror
//!   branch's normal and throughput x albedo, and the water hit (point and R, mirror
//!   direction). One meeting with the water per camera path: the secondary rays trace the
//!   objects only. Shaders `interface.comp` between the primary and the secondary trace and
//!   `water_resolve.comp` (parameters in `shaders/common/gbuffer_water.glsl`).
//! - [`GBufferPass::record_sky_probes`] ([`SkyProbes`]): the same through the water, with
//!   cosine-distributed rays from a guide's surface points (`probes.comp`) in place of
//!   camera rays, averaged into each guide pixel's sky irradiance (`probe_average.comp`):
//!   caustics-reference's sky probes of `environment.lights_scene`.
//!
//! Shaders: `shaders/gbuffer/rays.comp` and `shaders/gbuffer/resolve.comp`, around
//! [`Tracer::record`], under the debug label "camera g-buffer". Synchronisation as the trace
//! workloads (`caustics_trace::workloads`): a compute (and ray-tracing for `rt-pipeline`)
//! shader barrier before and between the steps; the caller's reads wait for compute writes.
//!
//! [`NO_HIT`]: caustics_core::shader_types::NO_HIT

use std::sync::Arc;

use ash::vk;
use caustics_core::gpu_layout::{GpuStruct, Header, Item};
use caustics_core::scene::Environment;
use caustics_gpu::{
    Buffer, ComputePipeline, ComputePipelineDesc, Context, GpuError, MemoryLocation, TraceBackend,
};
use caustics_trace::gpu_types::{GpuHit, GpuRay};
use caustics_trace::workloads::SceneAttributes;
use caustics_trace::{Tracer, TracerError};
use glam::{Vec2, Vec3, Vec4};

const RAYS_SPV: &[u8] = include_bytes!("../../../shaders/spirv/gbuffer/rays.comp.spv");
const RESOLVE_SPV: &[u8] = include_bytes!("../../../shaders/spirv/gbuffer/resolve.comp.spv");
const INTERFACE_SPV: &[u8] = include_bytes!("../../../shaders/spirv/gbuffer/interface.comp.spv");
const WATER_RESOLVE_SPV: &[u8] =
    include_bytes!("../../../shaders/spirv/gbuffer/water_resolve.comp.spv");
const PROBES_SPV: &[u8] = include_bytes!("../../../shaders/spirv/gbuffer/probes.comp.spv");
const PROBE_AVERAGE_SPV: &[u8] =
    include_bytes!("../../../shaders/spirv/gbuffer/probe_average.comp.spv");

const NAME: &str = "camera g-buffer";

/// Invocations per workgroup of the pass shaders (`WORKLOAD_GROUP_SIZE`).
const GROUP_SIZE: u32 = 64;

/// Why the G-buffer pass refused its inputs or failed.
#[derive(Debug, thiserror::Error)]
pub enum GBufferError {
    #[error(
        "camera g-buffer: size {0}x{1} is not usable: both sides must be at least 1 and the pixel count at most 2^26"
    )]
    BadSize(u32, u32),
    #[error("camera g-buffer: {0}")]
    BadInput(String),
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    Tracer(#[from] TracerError),
}

pub type Result<T, E = GBufferError> = std::result::Result<T, E>;

/// A pinhole camera as a user places it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PinholeCamera {
    pub position: Vec3,
    pub look_at: Vec3,
    /// World up; must not be parallel to the view direction.
    pub up: Vec3,
    /// Full vertical field of view in degrees, in (0, 180).
    pub fov_y_deg: f32,
}

impl PinholeCamera {
    /// The orthonormal basis the shaders take, for an image `width / height` wide.
    pub fn basis(&self, width: u32, height: u32) -> Result<CameraBasis> {
        let forward = (self.look_at - self.position).normalize_or_zero();
        let right = forward.cross(self.up).normalize_or_zero();
        let ok = forward != Vec3::ZERO
            && right != Vec3::ZERO
            && self.position.is_finite()
            && self.fov_y_deg > 0.0
            && self.fov_y_deg < 180.0
            && width > 0
            && height > 0;
        if !ok {
            return Err(GBufferError::BadInput(format!(
                "camera {self:?} for a {width}x{height} image: needs distinct position and \
                 look_at, an up vector not along the view, a field of view in (0, 180) degrees \
                 and a non-empty image"
            )));
        }
        Ok(CameraBasis {
            origin: self.position,
            right,
            up: right.cross(forward),
            forward,
            tan_half_y: (0.5 * self.fov_y_deg.to_radians()).tan(),
            aspect: width as f32 / height as f32,
        })
    }
}

/// The camera as the shaders see it: unit `right`, `up`, `forward` (right-handed: `forward =
/// up x right`), tan of half the vertical field of view and the aspect width / height. Pixel
/// `(x, y)` of a `w x h` image looks along `forward + u right + v up` with `u = (2 (x + 0.5) /
/// w - 1) tan_half_y aspect`, `v = (1 - 2 (y + 0.5) / h) tan_half_y`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraBasis {
    pub origin: Vec3,
    pub right: Vec3,
    pub up: Vec3,
    pub forward: Vec3,
    pub tan_half_y: f32,
    pub aspect: f32,
}

impl CameraBasis {
    /// The unit direction of pixel `(x, y)`'s centre ray in a `width x height` image.
    pub fn pixel_direction(&self, x: u32, y: u32, width: u32, height: u32) -> Vec3 {
        let tan_x = self.tan_half_y * self.aspect;
        let u = (2.0 * (x as f32 + 0.5) / width as f32 - 1.0) * tan_x;
        let v = (1.0 - 2.0 * (y as f32 + 0.5) / height as f32) * self.tan_half_y;
        (self.forward + u * self.right + v * self.up).normalize()
    }

    /// The pixel that `p` projects into, `None` behind the camera or outside the image (the
    /// splat shader's projection).
    pub fn project(&self, p: Vec3, width: u32, height: u32) -> Option<(u32, u32)> {
        let v = p - self.origin;
        let z = v.dot(self.forward);
        if z <= 0.0 {
            return None;
        }
        let sx = v.dot(self.right) / (z * self.tan_half_y * self.aspect);
        let sy = v.dot(self.up) / (z * self.tan_half_y);
        if sx.abs() >= 1.0 || sy.abs() >= 1.0 {
            return None;
        }
        let px = (((sx + 1.0) * 0.5 * width as f32) as u32).min(width - 1);
        let py = (((1.0 - sy) * 0.5 * height as f32) as u32).min(height - 1);
        Some((px, py))
    }

    /// The vec4s of the push constants: origin (w tan_half_y), right (w aspect), up (w
    /// `up_w`), forward (w 0).
    pub(crate) fn push(&self, up_w: f32) -> [Vec4; 4] {
        [
            self.origin.extend(self.tan_half_y),
            self.right.extend(self.aspect),
            self.up.extend(up_w),
            self.forward.extend(0.0),
        ]
    }
}

/// What one G-buffer trace depends on.
#[derive(Clone, Copy)]
pub struct GBufferInputs<'a> {
    pub camera: CameraBasis,
    /// Shading attributes of the instances `tracer` traces, in the same order.
    pub attributes: &'a SceneAttributes,
    /// `colour_count` `vec4`: rgb base colour of instance `i` at `i` (w ignored).
    pub colours: &'a Buffer,
    pub colour_count: u32,
    /// Cull mask of the camera rays.
    pub mask: u32,
}

/// The pass's output buffers (see the module header), valid once the recording ran.
#[derive(Clone, Copy)]
pub struct GBufferOutputs<'a> {
    pub position_depth: &'a Buffer,
    pub normal: &'a Buffer,
    pub albedo: &'a Buffer,
    pub ids: &'a Buffer,
    pub width: u32,
    pub height: u32,
}

/// The water surface and what lies beyond it, for [`GBufferPass::record_through_water`].
#[derive(Clone, Copy)]
pub struct GBufferWater<'a> {
    /// The water's vertices as traced this frame (`WaterVertex`: vec4 position, vec4 unit
    /// normal, world space) and its u32 indices, in the traced mesh's triangle order.
    pub vertices: &'a Buffer,
    pub indices: &'a Buffer,
    pub triangle_count: u32,
    /// The water's instance index in the traced scene.
    pub instance: u32,
    /// Cull mask of the primary rays (objects and water); the secondary rays use
    /// [`GBufferInputs::mask`], which must leave the water out.
    pub primary_mask: u32,
    /// Index of refraction the camera rays follow (caustics-reference: channel 0's, or the
    /// green channel's main branch under dispersion).
    pub ior: f32,
    /// True when the camera is in the water body (its first stretch runs in the medium).
    pub camera_in_water: bool,
    /// Extinction of the medium (1/m, RGB).
    pub sigma_t: Vec3,
    /// The water rectangle in xz, min and max corners (the medium's slab).
    pub rect_min: Vec2,
    pub rect_max: Vec2,
    pub environment: Environment,
}

/// The extra outputs of [`GBufferPass::record_through_water`] (see the module header and
/// `shaders/gbuffer/water_resolve.comp`), pixel `i` of `count = width * height`:
/// `transmittance[i]`, `environment[i]` (rgb, w 0); `shade_points[i]` and
/// `shade_points[count + i]` (main and mirror surface points, w 1 where there is one);
/// `reflection[i]` (mirror surface normal) and `reflection[count + i]` (mirror throughput x
/// albedo); `water_hit[i]` (water point, w Fresnel R) and `water_hit[count + i]` (mirror
/// direction, w 1 where the camera ray met the water first, else all 0).
#[derive(Clone, Copy)]
pub struct GBufferWaterOutputs<'a> {
    pub transmittance: &'a Buffer,
    pub environment: &'a Buffer,
    pub shade_points: &'a Buffer,
    pub reflection: &'a Buffer,
    pub water_hit: &'a Buffer,
}

/// Sky-light probes for [`GBufferPass::record_sky_probes`]: `per_pixel` cosine-distributed
/// rays from each surface point of a guide (`vec4 position_depth`, `vec4` camera-facing
/// normal, `width x height`), caustics-reference's sky probes.
#[derive(Clone, Copy)]
pub struct SkyProbes<'a> {
    pub position_depth: &'a Buffer,
    pub normal: &'a Buffer,
    pub width: u32,
    pub height: u32,
    /// Probes per pixel, a square (1, 4, 9, ...): they are stratified on a square grid.
    pub per_pixel: u32,
    /// Seeds the per-pixel rotation of the strata.
    pub seed: u32,
}

caustics_core::gpu_push! {
    struct ProbesPush {
        position_depth: u64 as Vec4Array,
        normal: u64 as Vec4Array,
        rays: u64 as RayArray,
        width: u32,
        height: u32,
        per_pixel: u32,
        mask: u32,
        seed: u32,
        pad0: u32,
    }
}

caustics_core::gpu_push! {
    struct AveragePush {
        environment: u64 as Vec4Array,
        irradiance: u64 as Vec4Array,
        pixels: u32,
        per_pixel: u32,
    }
}

caustics_core::gpu_struct! {
    /// The parameter block both shaders of the trace through the water read (the
    /// buffer-reference block `WaterParams` of `shaders/common/gbuffer_water.glsl`), 272 bytes.
    struct WaterParams {
        /// xyz origin, w 1 when the camera is in the water.
        camera: Vec4,
        /// xyz unit view axis, w the index of refraction the camera rays follow.
        forward: Vec4,
        /// rgb extinction (1/m).
        sigma_t: Vec4,
        /// The water rectangle in xz (min x, min z, max x, max z).
        rect: Vec4,
        /// rgb sky radiance at the horizon.
        sky_horizon: Vec4,
        /// rgb sky radiance at the zenith.
        sky_zenith: Vec4,
        rays: u64 as RayArray,
        hits: u64 as HitArray,
        secondary_rays: u64 as RayArray,
        secondary_hits: u64 as HitArray,
        branch: u64 as Vec4Array,
        water_vertices: u64 as WaterVertexArray,
        water_indices: u64 as WaterIndexArray,
        attributes: u64 as InstanceAttributeArray,
        colours: u64 as Vec4Array,
        position_depth: u64 as Vec4Array,
        normal: u64 as Vec4Array,
        albedo: u64 as Vec4Array,
        ids: u64 as UintArray,
        transmittance: u64 as Vec4Array,
        environment: u64 as Vec4Array,
        shade_points: u64 as Vec4Array,
        reflection: u64 as Vec4Array,
        water_hit: u64 as Vec4Array,
        count: u32,
        water_instance: u32,
        water_triangles: u32,
        instance_count: u32,
        colour_count: u32,
        mask: u32,
        /// 1 for sky probes (probes.comp): rays leave surfaces, in the water exactly when their
        /// first hit is the water seen from below (camera.w is then 0).
        probe_mode: u32,
        pad1: u32,
    }
}

caustics_core::gpu_push! {
    /// The push constants of `interface.comp` and `water_resolve.comp`.
    struct WaterParamsPush {
        params: u64 as WaterParams,
    }
}

/// The GLSL of the pass's push constants and parameter block,
/// `shaders/common/generated/gbuffer.glsl`.
pub(crate) const GLSL: Header = Header {
    name: "gbuffer",
    doc: "The push constants and parameter block of the camera G-buffer (shaders/gbuffer/).",
    items: &[
        Item::Members(&WaterParams::LAYOUT),
        Item::Members(&WaterParamsPush::LAYOUT),
        Item::Members(&RaysPush::LAYOUT),
        Item::Members(&ResolvePush::LAYOUT),
        Item::Members(&ProbesPush::LAYOUT),
        Item::Members(&AveragePush::LAYOUT),
    ],
};

/// The buffers only a trace through the water uses.
struct WaterBuffers {
    params: Buffer,
    secondary_rays: Buffer,
    secondary_hits: Buffer,
    branch: Buffer,
    transmittance: Buffer,
    environment: Buffer,
    shade_points: Buffer,
    reflection: Buffer,
    water_hit: Buffer,
    /// The sky irradiance per guide pixel of [`GBufferPass::record_sky_probes`].
    probe_irradiance: Buffer,
}

caustics_core::gpu_push! {
    /// The push constants of `rays.comp`: the camera as [`CameraBasis::push`] gives it.
    struct RaysPush {
        origin: Vec4,
        right: Vec4,
        up: Vec4,
        forward: Vec4,
        rays: u64 as RayArray,
        width: u32,
        height: u32,
        mask: u32,
        pad: [u32; 3] as [uint; 3],
    }
}

caustics_core::gpu_push! {
    struct ResolvePush {
        forward: Vec4,
        rays: u64 as RayArray,
        hits: u64 as HitArray,
        attributes: u64 as InstanceAttributeArray,
        colours: u64 as Vec4Array,
        position_depth: u64 as Vec4Array,
        normal: u64 as Vec4Array,
        albedo: u64 as Vec4Array,
        ids: u64 as UintArray,
        count: u32,
        instance_count: u32,
        colour_count: u32,
        pad: u32,
    }
}

/// The camera G-buffer pass: pipelines, ray and hit scratch and the outputs, all sized for
/// `width x height` at creation.
pub struct GBufferPass {
    ctx: Arc<Context>,
    width: u32,
    height: u32,
    rays_pipeline: ComputePipeline,
    resolve_pipeline: ComputePipeline,
    rays: Buffer,
    hits: Buffer,
    position_depth: Buffer,
    normal: Buffer,
    albedo: Buffer,
    ids: Buffer,
    interface_pipeline: ComputePipeline,
    water_resolve_pipeline: ComputePipeline,
    probes_pipeline: ComputePipeline,
    probe_average_pipeline: ComputePipeline,
    /// Made by the first trace through the water.
    water: Option<WaterBuffers>,
}

impl GBufferPass {
    /// A pass for `width x height` pixels; `name` prefixes the buffers' debug names
    /// ("full", "half").
    pub fn new(ctx: &Arc<Context>, name: &str, width: u32, height: u32) -> Result<Self> {
        let pixels = u64::from(width) * u64::from(height);
        if width == 0 || height == 0 || pixels > 1 << 26 {
            return Err(GBufferError::BadSize(width, height));
        }
        let buffer = |bytes: u64, what: &str| {
            ctx.create_buffer(
                bytes,
                vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::GpuOnly,
                &format!("{name} g-buffer {what}"),
            )
        };
        Ok(GBufferPass {
            rays_pipeline: pipeline(ctx, "g-buffer rays", RAYS_SPV, size_of::<RaysPush>())?,
            resolve_pipeline: pipeline(
                ctx,
                "g-buffer resolve",
                RESOLVE_SPV,
                size_of::<ResolvePush>(),
            )?,
            rays: buffer(pixels * size_of::<GpuRay>() as u64, "rays")?,
            hits: buffer(pixels * size_of::<GpuHit>() as u64, "hits")?,
            position_depth: buffer(pixels * 16, "position_depth")?,
            normal: buffer(pixels * 16, "normal")?,
            albedo: buffer(pixels * 16, "albedo")?,
            ids: buffer(pixels * 8, "ids")?,
            interface_pipeline: pipeline(
                ctx,
                "g-buffer water interface",
                INTERFACE_SPV,
                size_of::<WaterParamsPush>(),
            )?,
            water_resolve_pipeline: pipeline(
                ctx,
                "g-buffer water resolve",
                WATER_RESOLVE_SPV,
                size_of::<WaterParamsPush>(),
            )?,
            probes_pipeline: pipeline(
                ctx,
                "g-buffer sky probes",
                PROBES_SPV,
                size_of::<ProbesPush>(),
            )?,
            probe_average_pipeline: pipeline(
                ctx,
                "g-buffer sky probe average",
                PROBE_AVERAGE_SPV,
                size_of::<AveragePush>(),
            )?,
            water: None,
            width,
            height,
            ctx: ctx.clone(),
        })
    }

    /// The extra outputs of the last [`GBufferPass::record_through_water`]; `None` before
    /// the first.
    pub fn water_outputs(&self) -> Option<GBufferWaterOutputs<'_>> {
        self.water.as_ref().map(|w| GBufferWaterOutputs {
            transmittance: &w.transmittance,
            environment: &w.environment,
            shade_points: &w.shade_points,
            reflection: &w.reflection,
            water_hit: &w.water_hit,
        })
    }

    /// The sky irradiance of the last [`GBufferPass::record_sky_probes`] (`vec4 rgb` per
    /// guide pixel); `None` before the first trace through the water.
    pub fn sky_irradiance(&self) -> Option<&Buffer> {
        self.water.as_ref().map(|w| &w.probe_irradiance)
    }

    fn water_buffers(&mut self) -> Result<&WaterBuffers> {
        if self.water.is_none() {
            let pixels = u64::from(self.width) * u64::from(self.height);
            let ctx = &self.ctx;
            let buffer = |bytes: u64, what: &str, usage: vk::BufferUsageFlags| {
                ctx.create_buffer(
                    bytes,
                    usage | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
                    MemoryLocation::GpuOnly,
                    &format!("g-buffer water {what} ({}x{})", self.width, self.height),
                )
            };
            let storage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC;
            self.water = Some(WaterBuffers {
                params: buffer(
                    size_of::<WaterParams>() as u64,
                    "params",
                    vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_DST,
                )?,
                secondary_rays: buffer(2 * pixels * size_of::<GpuRay>() as u64, "rays", storage)?,
                secondary_hits: buffer(2 * pixels * size_of::<GpuHit>() as u64, "hits", storage)?,
                branch: buffer(2 * pixels * 16, "branch throughput", storage)?,
                transmittance: buffer(pixels * 16, "transmittance", storage)?,
                environment: buffer(pixels * 16, "environment", storage)?,
                shade_points: buffer(2 * pixels * 16, "shade points", storage)?,
                reflection: buffer(2 * pixels * 16, "reflection", storage)?,
                water_hit: buffer(2 * pixels * 16, "hit", storage)?,
                probe_irradiance: buffer(pixels * 16, "probe irradiance", storage)?,
            });
        }
        Ok(self.water.as_ref().expect("made above"))
    }

    /// Records the G-buffer trace through the water surface into `cmd` (see the module
    /// header): primary rays with `water.primary_mask`, the water split, secondary rays with
    /// `inputs.mask`. `tracer` must trace the water as instance `water.instance`; its
    /// vertex buffer must hold the positions the tracer was last given. The parameter block
    /// is written into the command buffer (`vkCmdUpdateBuffer`), so a recording must execute
    /// before the next one of this pass.
    pub fn record_through_water(
        &mut self,
        cmd: vk::CommandBuffer,
        tracer: &dyn Tracer,
        inputs: &GBufferInputs<'_>,
        water: &GBufferWater<'_>,
    ) -> Result<GBufferOutputs<'_>> {
        self.record_water(cmd, tracer, inputs, water, None)?;
        Ok(self.outputs())
    }

    /// Records sky-light probes into `cmd`: instead of camera rays, `probes.per_pixel`
    /// cosine-distributed rays from each guide surface point (`shaders/gbuffer/probes.comp`),
    /// followed through the water as [`GBufferPass::record_through_water`] follows camera
    /// rays (a probe is in the water when its first hit is the water seen from below), and
    /// each guide pixel's sky irradiance `E = pi / K * sum_k L_k` over its `K` probes'
    /// escaping radiance (`probe_average.comp`). Returns that irradiance, `vec4 rgb[width *
    /// height]` of the guide's size. Sky light on a diffuse surface is then `albedo / pi * E`
    /// (the reference's `environment.lights_scene`). The pass must have been made with
    /// `per_pixel * width * height` pixels; `inputs.camera` is unused but for its origin.
    pub fn record_sky_probes(
        &mut self,
        cmd: vk::CommandBuffer,
        tracer: &dyn Tracer,
        inputs: &GBufferInputs<'_>,
        water: &GBufferWater<'_>,
        probes: &SkyProbes<'_>,
    ) -> Result<&Buffer> {
        let side = (probes.per_pixel as f32).sqrt().round() as u32;
        let pixels = u64::from(probes.width) * u64::from(probes.height);
        if probes.per_pixel == 0
            || side * side != probes.per_pixel
            || pixels * u64::from(probes.per_pixel) != u64::from(self.width * self.height)
            || probes.position_depth.size() < pixels * 16
            || probes.normal.size() < pixels * 16
        {
            return Err(GBufferError::BadInput(format!(
                "sky probes: {} per pixel (a square) over a {}x{} guide must fill the pass's \
                 {}x{} rays, and the guide buffers must hold its pixels",
                probes.per_pixel, probes.width, probes.height, self.width, self.height
            )));
        }
        self.record_water(cmd, tracer, inputs, water, Some(probes))?;
        let w = self.water.as_ref().expect("made by record_water");
        let push = AveragePush {
            environment: w.environment.device_address(),
            irradiance: w.probe_irradiance.device_address(),
            pixels: pixels as u32,
            per_pixel: probes.per_pixel,
        };
        let ctx = &*self.ctx;
        ctx.begin_label(cmd, "sky light probes average");
        shader_barrier(ctx, cmd, vk::PipelineStageFlags::COMPUTE_SHADER);
        let result = self
            .probe_average_pipeline
            .dispatch(cmd, &push, dispatch_grid(pixels as u32));
        shader_barrier(ctx, cmd, vk::PipelineStageFlags::COMPUTE_SHADER);
        ctx.end_label(cmd);
        result?;
        Ok(&w.probe_irradiance)
    }

    fn record_water(
        &mut self,
        cmd: vk::CommandBuffer,
        tracer: &dyn Tracer,
        inputs: &GBufferInputs<'_>,
        water: &GBufferWater<'_>,
        probes: Option<&SkyProbes<'_>>,
    ) -> Result<()> {
        self.check(tracer, inputs)?;
        let traced = tracer.summary().instances;
        if water.instance as usize >= traced
            || inputs.mask & water.primary_mask == water.primary_mask
        {
            return Err(GBufferError::BadInput(format!(
                "the water instance {} must be one of the {traced} traced instances, and the \
                 secondary mask {:#x} must leave out some bit of the primary mask {:#x}",
                water.instance, inputs.mask, water.primary_mask
            )));
        }
        if water.vertices.size() < 32 * 3
            || water.indices.size() < u64::from(water.triangle_count) * 12
        {
            return Err(GBufferError::BadInput(format!(
                "water buffers `{}` ({} bytes) and `{}` ({} bytes) are too small for {} \
                 triangles",
                water.vertices.name(),
                water.vertices.size(),
                water.indices.name(),
                water.indices.size(),
                water.triangle_count
            )));
        }
        let count = self.width * self.height;
        let camera = inputs.camera;
        self.water_buffers()?;
        let w = self.water.as_ref().expect("made above");
        let params = WaterParams {
            camera: camera
                .origin
                .extend(if water.camera_in_water && probes.is_none() {
                    1.0
                } else {
                    0.0
                }),
            forward: camera.forward.extend(water.ior),
            sigma_t: water.sigma_t.extend(0.0),
            rect: Vec4::new(
                water.rect_min.x,
                water.rect_min.y,
                water.rect_max.x,
                water.rect_max.y,
            ),
            sky_horizon: water.environment.sky_horizon.extend(0.0),
            sky_zenith: water.environment.sky_zenith.extend(0.0),
            rays: self.rays.device_address(),
            hits: self.hits.device_address(),
            secondary_rays: w.secondary_rays.device_address(),
            secondary_hits: w.secondary_hits.device_address(),
            branch: w.branch.device_address(),
            water_vertices: water.vertices.device_address(),
            water_indices: water.indices.device_address(),
            attributes: inputs.attributes.table().device_address(),
            colours: inputs.colours.device_address(),
            position_depth: self.position_depth.device_address(),
            normal: self.normal.device_address(),
            albedo: self.albedo.device_address(),
            ids: self.ids.device_address(),
            transmittance: w.transmittance.device_address(),
            environment: w.environment.device_address(),
            shade_points: w.shade_points.device_address(),
            reflection: w.reflection.device_address(),
            water_hit: w.water_hit.device_address(),
            count,
            water_instance: water.instance,
            water_triangles: water.triangle_count,
            instance_count: inputs.attributes.instance_count(),
            colour_count: inputs.colour_count,
            mask: inputs.mask,
            probe_mode: u32::from(probes.is_some()),
            pad1: 0,
        };
        let ctx = &*self.ctx;
        let stages = trace_stages(tracer.backend());
        let params_push = WaterParamsPush {
            params: w.params.device_address(),
        };
        ctx.begin_label(cmd, NAME);
        let result = (|| -> Result<()> {
            // SAFETY: `cmd` is recording outside a render pass; the params buffer is a
            // transfer destination of the struct's size, a multiple of 4 bytes.
            unsafe {
                ctx.device()
                    .cmd_update_buffer(cmd, w.params.raw(), 0, bytemuck::bytes_of(&params));
            }
            let update = vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
                .dst_access_mask(vk::AccessFlags::SHADER_READ);
            // SAFETY: as above.
            unsafe {
                ctx.device().cmd_pipeline_barrier(
                    cmd,
                    vk::PipelineStageFlags::TRANSFER,
                    vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::DependencyFlags::empty(),
                    &[update],
                    &[],
                    &[],
                )
            };
            shader_barrier(ctx, cmd, stages);
            match probes {
                None => {
                    let [origin, right, up, forward] = camera.push(0.0);
                    let rays_push = RaysPush {
                        origin,
                        right,
                        up,
                        forward,
                        rays: self.rays.device_address(),
                        width: self.width,
                        height: self.height,
                        mask: water.primary_mask,
                        pad: [0; 3],
                    };
                    self.rays_pipeline
                        .dispatch(cmd, &rays_push, dispatch_grid(count))?;
                }
                Some(p) => {
                    let probes_push = ProbesPush {
                        position_depth: p.position_depth.device_address(),
                        normal: p.normal.device_address(),
                        rays: self.rays.device_address(),
                        width: p.width,
                        height: p.height,
                        per_pixel: p.per_pixel,
                        mask: water.primary_mask,
                        seed: p.seed,
                        pad0: 0,
                    };
                    self.probes_pipeline
                        .dispatch(cmd, &probes_push, dispatch_grid(count))?;
                }
            }
            shader_barrier(ctx, cmd, stages);
            tracer.record(cmd, &self.rays, &self.hits, count)?;
            shader_barrier(ctx, cmd, stages);
            self.interface_pipeline
                .dispatch(cmd, &params_push, dispatch_grid(count))?;
            shader_barrier(ctx, cmd, stages);
            tracer.record(cmd, &w.secondary_rays, &w.secondary_hits, 2 * count)?;
            shader_barrier(ctx, cmd, stages);
            self.water_resolve_pipeline
                .dispatch(cmd, &params_push, dispatch_grid(count))?;
            Ok(())
        })();
        ctx.end_label(cmd);
        result
    }

    fn check(&self, tracer: &dyn Tracer, inputs: &GBufferInputs<'_>) -> Result<()> {
        if tracer.backend() == TraceBackend::Cpu {
            return Err(GBufferError::BadInput(
                "the cpu trace backend cannot record GPU work; use a GPU backend".to_string(),
            ));
        }
        let traced = tracer.summary().instances;
        if inputs.attributes.instance_count() as usize != traced {
            return Err(GBufferError::BadInput(format!(
                "the scene attributes describe {} instances but the tracer traces {traced}",
                inputs.attributes.instance_count()
            )));
        }
        if inputs.colours.size() < u64::from(inputs.colour_count) * 16 {
            return Err(GBufferError::BadInput(format!(
                "colour table `{}` holds {} bytes, too few for {} vec4 colours",
                inputs.colours.name(),
                inputs.colours.size(),
                inputs.colour_count
            )));
        }
        Ok(())
    }

    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// The output buffers (valid after a recorded trace has executed).
    pub fn outputs(&self) -> GBufferOutputs<'_> {
        GBufferOutputs {
            position_depth: &self.position_depth,
            normal: &self.normal,
            albedo: &self.albedo,
            ids: &self.ids,
            width: self.width,
            height: self.height,
        }
    }

    /// Records the G-buffer trace into `cmd`. `tracer` must be a GPU backend made for the
    /// same instances as `inputs.attributes` and must outlive the command buffer's execution.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        tracer: &dyn Tracer,
        inputs: &GBufferInputs<'_>,
    ) -> Result<GBufferOutputs<'_>> {
        self.check(tracer, inputs)?;
        let ctx = &*self.ctx;
        let count = self.width * self.height;
        let stages = trace_stages(tracer.backend());
        ctx.begin_label(cmd, NAME);
        let result = (|| -> Result<()> {
            shader_barrier(ctx, cmd, stages);
            let [origin, right, up, forward] = inputs.camera.push(0.0);
            let rays_push = RaysPush {
                origin,
                right,
                up,
                forward,
                rays: self.rays.device_address(),
                width: self.width,
                height: self.height,
                mask: inputs.mask,
                pad: [0; 3],
            };
            self.rays_pipeline
                .dispatch(cmd, &rays_push, dispatch_grid(count))?;
            shader_barrier(ctx, cmd, stages);
            tracer.record(cmd, &self.rays, &self.hits, count)?;
            shader_barrier(ctx, cmd, stages);
            let resolve_push = ResolvePush {
                forward: inputs.camera.forward.extend(0.0),
                rays: self.rays.device_address(),
                hits: self.hits.device_address(),
                attributes: inputs.attributes.table().device_address(),
                colours: inputs.colours.device_address(),
                position_depth: self.position_depth.device_address(),
                normal: self.normal.device_address(),
                albedo: self.albedo.device_address(),
                ids: self.ids.device_address(),
                count,
                instance_count: inputs.attributes.instance_count(),
                colour_count: inputs.colour_count,
                pad: 0,
            };
            self.resolve_pipeline
                .dispatch(cmd, &resolve_push, dispatch_grid(count))?;
            Ok(())
        })();
        ctx.end_label(cmd);
        result?;
        Ok(self.outputs())
    }
}

/// Workgroups for `count` items of 64-wide groups in a 2D grid (one dimension holds at most
/// 65535 groups; `workload_index()` in `workload_buffers.glsl` undoes it).
pub(crate) fn dispatch_grid(count: u32) -> [u32; 3] {
    let groups = count.div_ceil(GROUP_SIZE);
    let x = groups.clamp(1, 65535);
    [x, groups.div_ceil(x).max(1), 1]
}

/// The stages a trace by `backend` reads rays and writes hits in.
pub(crate) fn trace_stages(backend: TraceBackend) -> vk::PipelineStageFlags {
    match backend {
        TraceBackend::RtPipeline => {
            vk::PipelineStageFlags::COMPUTE_SHADER | vk::PipelineStageFlags::RAY_TRACING_SHADER_KHR
        }
        _ => vk::PipelineStageFlags::COMPUTE_SHADER,
    }
}

/// A global barrier from shader writes of `stages` to shader reads and writes of `stages`.
pub(crate) fn shader_barrier(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    stages: vk::PipelineStageFlags,
) {
    shader_barrier_on(ctx.device(), cmd, stages)
}

/// [`shader_barrier`] on a device.
pub(crate) fn shader_barrier_on(
    device: &ash::Device,
    cmd: vk::CommandBuffer,
    stages: vk::PipelineStageFlags,
) {
    let barrier = vk::MemoryBarrier::default()
        .src_access_mask(vk::AccessFlags::SHADER_WRITE)
        .dst_access_mask(vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE);
    // SAFETY: `cmd` is recording on this device, outside a render pass.
    unsafe {
        device.cmd_pipeline_barrier(
            cmd,
            stages,
            stages,
            vk::DependencyFlags::empty(),
            &[barrier],
            &[],
            &[],
        )
    };
}

/// Records `transfer` (fills and updates of buffers a compute pass reads and writes) between
/// a barrier from earlier compute reads and writes to transfer writes and one from transfer
/// writes to compute reads and writes.
pub(crate) fn transfer_for_compute(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    transfer: impl FnOnce(&ash::Device),
) {
    let compute = vk::PipelineStageFlags::COMPUTE_SHADER;
    let shader = vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE;
    let before = vk::MemoryBarrier::default()
        .src_access_mask(shader)
        .dst_access_mask(vk::AccessFlags::TRANSFER_WRITE);
    let after = vk::MemoryBarrier::default()
        .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
        .dst_access_mask(shader);
    let d = ctx.device();
    // SAFETY: `cmd` is recording on this device, outside a render pass; what `transfer`
    // records is the caller's to justify.
    unsafe {
        d.cmd_pipeline_barrier(
            cmd,
            compute,
            vk::PipelineStageFlags::TRANSFER,
            vk::DependencyFlags::empty(),
            &[before],
            &[],
            &[],
        );
    }
    transfer(d);
    // SAFETY: as above.
    unsafe {
        d.cmd_pipeline_barrier(
            cmd,
            vk::PipelineStageFlags::TRANSFER,
            compute,
            vk::DependencyFlags::empty(),
            &[after],
            &[],
            &[],
        );
    }
}

pub(crate) fn pipeline(
    ctx: &Context,
    name: &str,
    spirv: &[u8],
    push_bytes: usize,
) -> Result<ComputePipeline, GpuError> {
    ctx.create_compute_pipeline(&ComputePipelineDesc {
        name,
        spirv,
        push_constant_bytes: push_bytes as u32,
        set_layouts: &[],
    })
}
