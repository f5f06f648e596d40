//! Step 3, the caustics-map traces: for every valid caustics-map texel, a ray along the
//! refracted light direction into the refracted caustics map; optionally one-bounce rays from
//! its hit into a one-bounce map, and rays mirrored by the water surface into a reflected
//! map; one refracted ray per RGB channel under dispersion; shadow culling of texels whose
//! water point is shadowed from the light.
//!
//! Inputs ([`CausticsMapInputs`]): step 2's map as two device buffers of `w * h` `vec4`,
//! texel `x + w * y`, `positions` (water position, w = 1 valid / 0 invalid) and `normals`
//! (water normal, pointing up; renormalised here); the traced scene's [`SceneAttributes`]
//! (shading normals of hits); [`CausticsMapParams`] (size, light, RGB relative IOR
//! `n_water / n_air`, a ray mask that should exclude the water surface, flags).
//!
//! Outputs ([`CausticsMapOutputs`]): device-local [`CausticsMapHit`] buffers owned by the
//! workload, `channels * w * h` records each, channel `c` of texel `i` at `i + c * w * h`
//! (`channels` is 3 under dispersion with differing IORs, else 1 with the red IOR):
//! - `refracted`: the refracted caustics map, Fresnel transmittance in `fresnel`;
//! - `one_bounce` (flag): the hit of the refracted direction mirrored about the hit's shading
//!   normal, from [`secondary_ray_offset`](super::secondary_ray_offset) off the surface,
//!   carrying its refracted ray's transmittance; [`Status::NoBounce`] where the refracted ray
//!   hit nothing or the mirror direction enters the surface
//!   ([`leaves_surface`](super::leaves_surface)). With [`CausticsMapParams::water`] a bounce
//!   that meets the surface from below leaves the water there, refracted out (times `1 - R`,
//!   the channel's IOR inside and 1 outside, about the surface's shading normal) or, under
//!   total internal reflection, mirrored back in, and is traced on through `mask`; `distance`
//!   is then its path in the water (to the surface, plus the leg back in), so that
//!   `exp(-sigma_t distance)` is its extinction, and without `water` the bounce ray's length.
//!   What this leaves out is in docs/limitations.md;
//! - `reflected` (flag): the hit of the light mirrored about the water normal, into the scene
//!   above the water, Fresnel reflectance per channel in `fresnel` (one ray serves them all).
//!
//! In every map a texel without water gives [`Status::NoWater`], one lit from below
//! [`Status::FromBelow`], a shadowed one (an any-hit ray toward the light through
//! [`Visibility`] hits the scene) [`Status::Shadowed`]; a refracted ray under total internal
//! reflection gives [`Status::TotalInternalReflection`].
//!
//! Shaders: `shaders/caustics_trace/rays.comp` and `resolve.comp` (a mode per map) around each
//! trace, one map and channel at a time through one scratch of `w * h` rays; debug labels
//! "trace caustics maps" around "trace visibility" (culling), "trace refracted caustics map",
//! "trace one-bounce caustics map" (with `water`, then "trace one-bounce rays leaving the
//! water", every texel's ray again, null where the bounce did not meet the water) and "trace
//! reflected caustics map". CPU twin: [`caustics_map_cpu`].

use std::sync::Arc;

use ash::vk;
use caustics_core::gpu_layout::{GpuStruct, Header, Item};
use caustics_core::optics::{Refraction, fresnel_dielectric, reflect, refract};
use caustics_core::shader_types::{CausticsMapHit, LightDesc, Status};
use caustics_gpu::{Buffer, ComputePipeline, Context, GpuTimer, PartTimer};
use glam::{Vec3, Vec4};
use rayon::prelude::*;

use super::visibility::{Toward, Visibility, VisibilityInputs, visibility_cpu};
use super::{
    Grown, Result, SceneAttributes, Scratch, WorkloadError, check_ior, check_light,
    check_recordable, check_size, dispatch, labelled, leaves_surface, pipeline, read_prefix,
    secondary_ray_offset, shader_barrier, trace_stages, upload_padded,
};
use crate::cpu::{CpuScene, Hit, Ray};
use crate::tracer::Tracer;

const RAYS_SPV: &[u8] = include_bytes!("../../../../shaders/spirv/caustics_trace/rays.comp.spv");
const RESOLVE_SPV: &[u8] =
    include_bytes!("../../../../shaders/spirv/caustics_trace/resolve.comp.spv");

const NAME: &str = "trace caustics maps";

/// The timer scopes of [`CausticsMapTrace::record_timed`]: the shadow rays toward the light,
/// the rays' setup, the traces and the records, each summed over the maps and channels.
pub const PART_NAMES: [&str; 4] = [
    "trace caustics maps: shadow rays",
    "trace caustics maps: rays",
    "trace caustics maps: trace",
    "trace caustics maps: records",
];

caustics_core::gpu_consts! {
    /// `mode` of both pushes: which map a dispatch traces.
    const CAUSTICS_TRACE_MODES = [
        const MODE_REFRACTED: u32 = 0;
        const MODE_REFLECTED: u32 = 1;
        const MODE_BOUNCE: u32 = 2;
        const MODE_BOUNCE_EXIT: u32 = 3;
    ];
}

caustics_core::gpu_consts! {
    /// `flags` bits of the rays push.
    const CAUSTICS_TRACE_FLAGS = [
        /// Shadow culling on.
        const FLAG_SHADOW_CULLING: u32 = 1;
    ];
}

/// rays.comp's `water_instance` when the traced scene has no water surface.
const NO_WATER_INSTANCE: u32 = u32::MAX;

const RECORD_BYTES: u64 = size_of::<CausticsMapHit>() as u64;

/// Which optional maps and features to trace.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CausticsMapFlags {
    pub one_bounce: bool,
    pub reflected: bool,
    /// One refracted ray per RGB channel when the channels' IORs differ.
    pub dispersion: bool,
    /// Cull texels whose water point is shadowed from the light.
    pub shadow_culling: bool,
}

/// What the traces depend on besides the map and the scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CausticsMapParams {
    pub width: u32,
    pub height: u32,
    pub light: LightDesc,
    /// n_water / n_air per RGB channel.
    pub ior: Vec3,
    /// Cull mask of every ray (refracted, one-bounce, reflected, shadow).
    pub mask: u32,
    pub flags: CausticsMapFlags,
    /// The water surface, where it is in the traced scene: one-bounce rays meet it from
    /// below and leave the water there (see the module header). `None` traces them through
    /// `mask` alone, as if the water were not there.
    pub water: Option<WaterCrossing>,
}

/// The water surface as an instance of the traced scene, for the one-bounce rays that rise
/// to it (see the module header).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct WaterCrossing {
    /// Its instance index in the tracer (and the scene attributes, whose shading normal at
    /// the hit is the surface's normal there).
    pub instance: u32,
    /// Its ray mask bits: non-zero, and none of them in [`CausticsMapParams::mask`] (the
    /// refracted and reflected rays start on the surface and must not meet it).
    pub mask: u32,
}

impl CausticsMapParams {
    /// `width * height` (saturating; the workload refuses maps whose records a shader
    /// cannot index).
    pub fn texels(&self) -> u32 {
        self.width.saturating_mul(self.height)
    }

    /// Records per texel in every output: 3 under dispersion with differing IORs, else 1.
    pub fn channels(&self) -> u32 {
        let differ = self.ior.x != self.ior.y || self.ior.y != self.ior.z;
        if self.flags.dispersion && differ {
            3
        } else {
            1
        }
    }
}

/// The caustics map of this frame, on the device.
#[derive(Clone, Copy)]
pub struct CausticsMapInputs<'a> {
    /// `w * h` `vec4`: xyz position, w = 1 valid.
    pub positions: &'a Buffer,
    /// `w * h` `vec4`: xyz water normal.
    pub normals: &'a Buffer,
    pub attributes: &'a SceneAttributes,
    pub params: CausticsMapParams,
}

/// The workload's output buffers (see the module header), valid once the recording ran.
#[derive(Clone, Copy)]
pub struct CausticsMapOutputs<'a> {
    pub refracted: &'a Buffer,
    pub one_bounce: Option<&'a Buffer>,
    pub reflected: Option<&'a Buffer>,
    pub channels: u32,
    pub texels: u32,
}

/// The outputs on the host, from [`CausticsMapTrace::run`] or the CPU twin; disabled maps
/// are empty.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CausticsMapResult {
    pub refracted: Vec<CausticsMapHit>,
    pub one_bounce: Vec<CausticsMapHit>,
    pub reflected: Vec<CausticsMapHit>,
    pub channels: u32,
}

caustics_core::gpu_push! {
    struct RaysPush {
        positions: u64 as Vec4Array,
        normals: u64 as Vec4Array,
        rays: u64 as RayArray,
        visible: u64 as UintArray,
        parents: u64 as CausticsMapHitArray,
        mode: u32,
        flags: u32,
        light: LightDesc,
        count: u32,
        mask: u32,
        ior: f32,
        /// MODE_BOUNCE_EXIT: the water surface's instance
        water_instance: u32,
        /// MODE_BOUNCE: the parents' geometric normals
        attributes: u64 as InstanceAttributeArray,
        instance_count: u32,
        pad: u32,
    }
}

caustics_core::gpu_push! {
    struct ResolvePush {
        rays: u64 as RayArray,
        hits: u64 as HitArray,
        records: u64 as CausticsMapHitArray,
        attributes: u64 as InstanceAttributeArray,
        ior: [f32; 3],
        mode: u32,
        count: u32,
        channels: u32,
        instance_count: u32,
        channel: u32,
    }
}

/// The GLSL of the workload's push constants, `shaders/common/generated/caustics_trace.glsl`.
pub(crate) const GLSL: Header = Header {
    name: "caustics_trace",
    doc: "The push constants of the caustics-map trace workload (shaders/caustics_trace/).",
    items: &[
        Item::Consts(&CAUSTICS_TRACE_MODES),
        Item::Consts(&CAUSTICS_TRACE_FLAGS),
        Item::Members(&RaysPush::LAYOUT),
        Item::Members(&ResolvePush::LAYOUT),
    ],
};

/// The step-3 workload: its pipelines, the visibility query for shadow culling, scratch and
/// output buffers.
pub struct CausticsMapTrace {
    ctx: Arc<Context>,
    rays: ComputePipeline,
    resolve: ComputePipeline,
    visibility: Visibility,
    scratch: Scratch,
    refracted: Grown,
    one_bounce: Grown,
    reflected: Grown,
}

impl CausticsMapTrace {
    pub fn new(ctx: &Arc<Context>) -> Result<CausticsMapTrace> {
        Ok(CausticsMapTrace {
            rays: pipeline(ctx, "caustics map rays", RAYS_SPV, size_of::<RaysPush>())?,
            resolve: pipeline(
                ctx,
                "caustics map resolve",
                RESOLVE_SPV,
                size_of::<ResolvePush>(),
            )?,
            visibility: Visibility::new(ctx)?,
            scratch: Scratch::new("caustics map"),
            refracted: Grown::new("refracted caustics map"),
            one_bounce: Grown::new("one-bounce caustics map"),
            reflected: Grown::new("reflected caustics map"),
            ctx: ctx.clone(),
        })
    }

    /// The refracted map's records as the last recording left them (`None` before the
    /// first), `channels * texels` records in [`CausticsMapOutputs::refracted`]'s layout;
    /// for debug read-back of the frame's intermediates.
    pub fn refracted_output(&self) -> Option<&Buffer> {
        self.refracted.buffer.as_ref()
    }

    /// Records the traces into `cmd` (see the module header of `workloads` for the barriers
    /// the caller owes). `tracer` must be a GPU backend made for the same instances as
    /// `inputs.attributes`, and must outlive the command buffer's execution.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        tracer: &dyn Tracer,
        inputs: &CausticsMapInputs<'_>,
    ) -> Result<CausticsMapOutputs<'_>> {
        self.record_parts(cmd, tracer, inputs, None)
    }

    /// As [`CausticsMapTrace::record`], with its parts in scopes of `timer` nested in the
    /// caller's (`PART_NAMES`: the shadow rays, the rays' setup, the traces, the records;
    /// each summed over the maps and channels).
    pub fn record_timed(
        &mut self,
        cmd: vk::CommandBuffer,
        tracer: &dyn Tracer,
        inputs: &CausticsMapInputs<'_>,
        timer: &mut GpuTimer,
    ) -> Result<CausticsMapOutputs<'_>> {
        self.record_parts(cmd, tracer, inputs, Some(timer))
    }

    fn record_parts(
        &mut self,
        cmd: vk::CommandBuffer,
        tracer: &dyn Tracer,
        inputs: &CausticsMapInputs<'_>,
        timer: Option<&mut GpuTimer>,
    ) -> Result<CausticsMapOutputs<'_>> {
        let mut part = PartTimer::new(timer);
        let params = &inputs.params;
        check_recordable(NAME, tracer)?;
        check_params(params)?;
        let n = params.texels();
        let channels = params.channels();
        check_size(
            NAME,
            "caustics-map positions",
            inputs.positions,
            u64::from(n) * 16,
        )?;
        check_size(
            NAME,
            "caustics-map normals",
            inputs.normals,
            u64::from(n) * 16,
        )?;
        let traced = tracer.summary().instances;
        if inputs.attributes.instance_count() as usize != traced {
            return Err(WorkloadError::BadInput {
                workload: NAME,
                problem: format!(
                    "the scene attributes describe {} instances but the tracer traces {traced}; \
                     build both from the same InstanceDesc list",
                    inputs.attributes.instance_count()
                ),
            });
        }
        if let Some(water) = params.water
            && water.instance >= inputs.attributes.instance_count()
        {
            return Err(WorkloadError::BadInput {
                workload: NAME,
                problem: format!(
                    "the water surface is instance {} but the scene has {}; name the water's \
                     instance in CausticsMapParams::water",
                    water.instance,
                    inputs.attributes.instance_count()
                ),
            });
        }
        let ctx = &*self.ctx;
        let map_bytes = u64::from(channels) * u64::from(n) * RECORD_BYTES;
        self.refracted.get(ctx, map_bytes)?;
        if params.flags.one_bounce {
            self.one_bounce.get(ctx, map_bytes)?;
        }
        if params.flags.reflected {
            self.reflected.get(ctx, map_bytes)?;
        }
        let (rays, hits) = self.scratch.get(ctx, n)?;
        let refracted = self.refracted.buffer.as_ref().expect("made above");
        let one_bounce = self
            .one_bounce
            .buffer
            .as_ref()
            .filter(|_| params.flags.one_bounce);
        let reflected = self
            .reflected
            .buffer
            .as_ref()
            .filter(|_| params.flags.reflected);
        let stages = trace_stages(tracer.backend());
        let visibility = &mut self.visibility;
        let (rays_pipeline, resolve_pipeline) = (&self.rays, &self.resolve);
        labelled(ctx, cmd, NAME, || {
            let visible = if params.flags.shadow_culling {
                part.begin(cmd, PART_NAMES[0]);
                let flags = visibility.record(
                    cmd,
                    tracer,
                    &VisibilityInputs {
                        points: inputs.positions,
                        targets: None,
                        count: n,
                        toward: Toward::light(&params.light),
                        offset: 0.0,
                        mask: params.mask,
                    },
                )?;
                part.end(cmd);
                flags.device_address()
            } else {
                0
            };
            let water_instance = params.water.map_or(NO_WATER_INSTANCE, |w| w.instance);
            let ray_push = |mode: u32, ior: f32, parents: u64, mask: u32| RaysPush {
                positions: inputs.positions.device_address(),
                normals: inputs.normals.device_address(),
                rays: rays.device_address(),
                visible,
                parents,
                mode,
                flags: if params.flags.shadow_culling {
                    FLAG_SHADOW_CULLING
                } else {
                    0
                },
                light: params.light,
                count: n,
                mask,
                ior,
                water_instance,
                attributes: inputs.attributes.table().device_address(),
                instance_count: inputs.attributes.instance_count(),
                pad: 0,
            };
            let resolve_push = |mode: u32, records: u64, channel: u32| ResolvePush {
                rays: rays.device_address(),
                hits: hits.device_address(),
                records,
                attributes: inputs.attributes.table().device_address(),
                ior: params.ior.to_array(),
                mode,
                count: n,
                channels,
                instance_count: inputs.attributes.instance_count(),
                channel,
            };
            // One map of one channel: rays, trace, records, each step after the last.
            let mut trace_map = |name: &str, rays_push: RaysPush, resolve: ResolvePush| {
                labelled(ctx, cmd, name, || {
                    shader_barrier(ctx, cmd, stages);
                    part.begin(cmd, PART_NAMES[1]);
                    dispatch(rays_pipeline, cmd, &rays_push, n)?;
                    part.end(cmd);
                    shader_barrier(ctx, cmd, stages);
                    part.begin(cmd, PART_NAMES[2]);
                    tracer.record(cmd, rays, hits, n)?;
                    part.end(cmd);
                    shader_barrier(ctx, cmd, stages);
                    part.begin(cmd, PART_NAMES[3]);
                    dispatch(resolve_pipeline, cmd, &resolve, n)?;
                    part.end(cmd);
                    Ok(())
                })
            };
            let slice = |buffer: &Buffer, c: u32| {
                buffer.device_address() + u64::from(c) * u64::from(n) * RECORD_BYTES
            };
            for c in 0..channels {
                let refracted_slice = slice(refracted, c);
                let ior = params.ior[c as usize];
                trace_map(
                    "trace refracted caustics map",
                    ray_push(MODE_REFRACTED, ior, 0, params.mask),
                    resolve_push(MODE_REFRACTED, refracted_slice, c),
                )?;
                if let Some(bounce) = one_bounce {
                    // The bounce rays read this channel's refracted records and rays, and
                    // stop at the water surface from below.
                    let bounce_slice = slice(bounce, c);
                    let water_mask = params.water.map_or(0, |w| w.mask);
                    trace_map(
                        "trace one-bounce caustics map",
                        ray_push(MODE_BOUNCE, ior, refracted_slice, params.mask | water_mask),
                        resolve_push(MODE_BOUNCE, bounce_slice, c),
                    )?;
                    if params.water.is_some() {
                        // Those that met it go on, out of the water or reflected back in,
                        // from their records and rays.
                        trace_map(
                            "trace one-bounce rays leaving the water",
                            ray_push(MODE_BOUNCE_EXIT, ior, bounce_slice, params.mask),
                            resolve_push(MODE_BOUNCE_EXIT, bounce_slice, c),
                        )?;
                    }
                }
            }
            if let Some(reflected) = reflected {
                trace_map(
                    "trace reflected caustics map",
                    ray_push(MODE_REFLECTED, params.ior.x, 0, params.mask),
                    resolve_push(MODE_REFLECTED, reflected.device_address(), 0),
                )?;
            }
            Ok(())
        })?;
        Ok(CausticsMapOutputs {
            refracted,
            one_bounce,
            reflected,
            channels,
            texels: n,
        })
    }

    /// One-shot: uploads the map, records, submits, waits and reads every enabled map back.
    /// For tests and tools; frames should use [`CausticsMapTrace::record`].
    pub fn run(
        &mut self,
        tracer: &dyn Tracer,
        attributes: &SceneAttributes,
        positions: &[Vec4],
        normals: &[Vec4],
        params: &CausticsMapParams,
    ) -> Result<CausticsMapResult> {
        check_params(params)?;
        let n = params.texels() as usize;
        if positions.len() != n || normals.len() != n {
            return Err(WorkloadError::BadInput {
                workload: NAME,
                problem: format!(
                    "a {}x{} map needs {n} positions and normals, got {} and {}",
                    params.width,
                    params.height,
                    positions.len(),
                    normals.len()
                ),
            });
        }
        let ctx = self.ctx.clone();
        let position_buffer = upload_padded(&ctx, positions, "caustics map input positions")?;
        let normal_buffer = upload_padded(&ctx, normals, "caustics map input normals")?;
        let inputs = CausticsMapInputs {
            positions: &position_buffer,
            normals: &normal_buffer,
            attributes,
            params: *params,
        };
        ctx.submit_and_wait(NAME, |cmd| self.record(cmd, tracer, &inputs).map(|_| ()))??;
        let records = n * params.channels() as usize;
        let read = |g: &Grown, on: bool| -> Result<Vec<CausticsMapHit>> {
            match (&g.buffer, on) {
                (Some(b), true) => read_prefix(&ctx, b, records),
                _ => Ok(Vec::new()),
            }
        };
        Ok(CausticsMapResult {
            refracted: read(&self.refracted, true)?,
            one_bounce: read(&self.one_bounce, params.flags.one_bounce)?,
            reflected: read(&self.reflected, params.flags.reflected)?,
            channels: params.channels(),
        })
    }
}

fn check_params(params: &CausticsMapParams) -> Result<()> {
    if params.width == 0 || params.height == 0 {
        return Err(WorkloadError::BadInput {
            workload: NAME,
            problem: format!(
                "the caustics map is {}x{}; it needs at least one texel",
                params.width, params.height
            ),
        });
    }
    if u64::from(params.width) * u64::from(params.height) * 3 > u64::from(u32::MAX) {
        return Err(WorkloadError::BadInput {
            workload: NAME,
            problem: format!(
                "a {}x{} caustics map has more records than a shader can index",
                params.width, params.height
            ),
        });
    }
    if let Some(water) = params.water
        && (water.mask == 0 || water.mask & params.mask != 0)
    {
        return Err(WorkloadError::BadInput {
            workload: NAME,
            problem: format!(
                "the water surface's mask {:#x} must be non-zero and share no bit with the \
                 rays' mask {:#x}: the refracted and reflected rays start on the surface",
                water.mask, params.mask
            ),
        });
    }
    for c in 0..3 {
        check_ior(NAME, params.ior[c])?;
    }
    check_light(NAME, &params.light)
}

/// The lit water point of a texel, or why there is none (the shaders' classification, in
/// the same order: no water, light from below, shadowed).
enum Texel {
    Dark(Status),
    Lit {
        p: Vec3,
        n: Vec3,
        d: Vec3,
        cos_i: f32,
    },
}

fn classify(position: Option<&Vec4>, normal: Option<&Vec4>, light: &LightDesc, lit: bool) -> Texel {
    let (Some(pv), Some(nv)) = (position, normal) else {
        return Texel::Dark(Status::NoWater);
    };
    let p = pv.truncate();
    let raw_normal = nv.truncate();
    let n = raw_normal.normalize_or_zero();
    // Written so that NaN flags and cosines fall on the dark side, as in the shader.
    let flagged_valid = pv.w > 0.5;
    if !flagged_valid || !p.is_finite() || !raw_normal.is_finite() || n == Vec3::ZERO {
        return Texel::Dark(Status::NoWater);
    }
    let d = light.incident(p);
    let c = d.dot(n);
    let from_above = c < 0.0;
    if !from_above {
        return Texel::Dark(Status::FromBelow);
    }
    if !lit {
        return Texel::Dark(Status::Shadowed);
    }
    Texel::Lit { p, n, d, cos_i: -c }
}

/// The record of a traced ray: its hit, or a miss carrying `fresnel`.
fn traced(hit: Option<Hit>, fresnel: f32) -> CausticsMapHit {
    match hit {
        None => CausticsMapHit::empty(Status::Miss, fresnel),
        Some(h) => CausticsMapHit {
            position: h.position.to_array(),
            distance: h.t,
            normal: h.shading_normal.to_array(),
            fresnel,
            instance: h.instance,
            primitive: h.primitive,
            status: Status::Hit as u32,
            pad: 0,
        },
    }
}

/// The one-bounce record of a bounce ray along `direction` that met the water surface from
/// below at `water` (see the module header): refracted out of the water with `1 - R` (the
/// channel's `ior` inside, 1 outside), or mirrored back in under total internal reflection,
/// then traced through `mask`. Its distance is the path's length in the water: up to the
/// surface, plus the second leg when that heads down (back into the water).
fn leave_water(
    scene: &CpuScene,
    water: &Hit,
    direction: Vec3,
    ior: f32,
    fresnel: f32,
    mask: u32,
) -> CausticsMapHit {
    let n = water.shading_normal;
    let (out, factor) = match refract(direction, n, ior, 1.0) {
        Refraction::Refracted(t) => (t, 1.0 - fresnel_dielectric(direction.dot(n), ior, 1.0)),
        Refraction::TotalInternalReflection => (reflect(direction, n), 1.0),
    };
    let origin = water.position;
    let hit = scene.closest_hit(&Ray {
        origin,
        direction: out,
        t_min: secondary_ray_offset(origin),
        t_max: f32::INFINITY,
        mask,
    });
    let mut record = traced(hit, fresnel * factor);
    if record.is_hit() {
        let in_water_after = if out.dot(n) < 0.0 {
            record.distance
        } else {
            0.0
        };
        record.distance = water.t + in_water_after;
    }
    record
}

/// The CPU twin of [`CausticsMapTrace`]: the same records from the same formulas, traced by
/// the oracle (shading normals from its hits). Texels missing from short slices count as
/// invalid.
pub fn caustics_map_cpu(
    scene: &CpuScene,
    positions: &[Vec4],
    normals: &[Vec4],
    params: &CausticsMapParams,
) -> CausticsMapResult {
    let n = params.texels() as usize;
    let channels = params.channels() as usize;
    let light = params.light;
    let mask = params.mask;
    let visible = if params.flags.shadow_culling {
        visibility_cpu(scene, positions, &[], Toward::light(&light), 0.0, mask)
    } else {
        Vec::new()
    };
    let texel = |i: usize| {
        let lit = !params.flags.shadow_culling || visible.get(i) == Some(&1);
        classify(positions.get(i), normals.get(i), &light, lit)
    };
    let ray = |origin: Vec3, direction: Vec3, t_min: f32| Ray {
        origin,
        direction,
        t_min,
        t_max: f32::INFINITY,
        mask,
    };
    // Per channel: the refracted record and, for the bounce, the refracted direction.
    // Per channel: the refracted record, the refracted direction and the hit's geometric
    // normal (zero without a hit), for the bounce.
    let refract_channel = |c: usize| -> Vec<(CausticsMapHit, Vec3, Vec3)> {
        let ior = params.ior[c];
        (0..n)
            .into_par_iter()
            .with_min_len(256)
            .map(|i| match texel(i) {
                Texel::Dark(s) => (CausticsMapHit::empty(s, 0.0), Vec3::ZERO, Vec3::ZERO),
                Texel::Lit { p, n, d, cos_i } => match refract(d, n, 1.0, ior) {
                    Refraction::TotalInternalReflection => (
                        CausticsMapHit::empty(Status::TotalInternalReflection, 0.0),
                        Vec3::ZERO,
                        Vec3::ZERO,
                    ),
                    Refraction::Refracted(t) => {
                        let transmittance = 1.0 - fresnel_dielectric(cos_i, 1.0, ior);
                        let hit = scene.closest_hit(&ray(p, t, 0.0));
                        let geometric = hit.map_or(Vec3::ZERO, |h| h.geometric_normal);
                        (traced(hit, transmittance), t, geometric)
                    }
                },
            })
            .collect()
    };
    let mut result = CausticsMapResult {
        channels: channels as u32,
        ..CausticsMapResult::default()
    };
    for c in 0..channels {
        let ior = params.ior[c];
        let records = refract_channel(c);
        if params.flags.one_bounce {
            let bounce: Vec<CausticsMapHit> = records
                .par_iter()
                .with_min_len(256)
                .map(|(parent, incoming, geometric)| {
                    if !parent.is_hit() {
                        let status = match parent.status() {
                            Some(Status::Miss) => Status::NoBounce,
                            Some(s) => s,
                            None => Status::NoBounce,
                        };
                        return CausticsMapHit::empty(status, parent.fresnel);
                    }
                    let origin = parent.position();
                    let direction = reflect(*incoming, parent.normal());
                    if !leaves_surface(*incoming, direction, *geometric) {
                        return CausticsMapHit::empty(Status::NoBounce, parent.fresnel);
                    }
                    let bounce = Ray {
                        mask: mask | params.water.map_or(0, |w| w.mask),
                        ..ray(origin, direction, secondary_ray_offset(origin))
                    };
                    match (scene.closest_hit(&bounce), params.water) {
                        (Some(h), Some(w)) if h.instance == w.instance => {
                            leave_water(scene, &h, direction, ior, parent.fresnel, mask)
                        }
                        (hit, _) => traced(hit, parent.fresnel),
                    }
                })
                .collect();
            result.one_bounce.extend(bounce);
        }
        result
            .refracted
            .extend(records.into_iter().map(|(r, _, _)| r));
    }
    if params.flags.reflected {
        let per_texel: Vec<Vec<CausticsMapHit>> = (0..n)
            .into_par_iter()
            .with_min_len(256)
            .map(|i| match texel(i) {
                Texel::Dark(s) => vec![CausticsMapHit::empty(s, 0.0); channels],
                Texel::Lit { p, n, d, cos_i } => {
                    let hit = scene.closest_hit(&ray(p, reflect(d, n), 0.0));
                    (0..channels)
                        .map(|k| traced(hit, fresnel_dielectric(cos_i, 1.0, params.ior[k])))
                        .collect()
                }
            })
            .collect();
        for k in 0..channels {
            result.reflected.extend(per_texel.iter().map(|r| r[k]));
        }
    }
    result
}
