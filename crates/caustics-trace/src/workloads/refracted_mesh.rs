//! Step 1, the refracted water mesh: one refracted ray per water vertex (and per RGB channel
//! under dispersion), from the current frame's water positions and normals.
//!
//! Inputs ([`RefractedMeshInputs`]): the water vertices ([`WaterVertex`], world space, `w`
//! ignored) and u32 triangles (as `caustics_core::water` lays them out), the light
//! ([`LightDesc`]: a sun's travel direction, or a spot shining from its position), the
//! relative IOR `n_water / n_air` per channel (below 1 provokes total internal reflection)
//! and the ray mask (exclude the water surface if it is in the traced scene).
//!
//! Outputs ([`RefractedMeshOutputs`]): device-local buffers owned by the workload, each of
//! [`RefractedMeshParams::channels`] sets: three when the IORs differ (channel c's vertex i
//! at `i + c * vertex_count`, triangle t at `t + c * triangle_count`), else one refracted
//! with the red IOR; one trace of `channels * vertex_count` rays makes them all, the shadow
//! ray shared (visibility from the water point does not depend on the IOR).
//! - `positions`: `vec4` per vertex, the refracted mesh (draw it with the water's indices):
//!   the hit and w = 1, or the water vertex and w = 0 where there is none (total internal
//!   reflection, light from below, a miss, no finite data).
//! - `vertices`: a [`RefractedVertex`] per vertex: unit direction (kept for misses), distance,
//!   instance and primitive, status, Fresnel transmittance. With
//!   [`RefractedMeshParams::shadow_culling`] a vertex hidden from the light ([`Visibility`])
//!   keeps its hit (w = 1: ratios and beam shapes stay) but gets [`Status::Shadowed`] and
//!   transmittance 0, so its beams carry no light.
//! - `ratios`: f32 per triangle, the compression ratio `a_perp(Tw) / a(Tr)`
//!   (`caustics_core::beam::compression_ratio_of_rays`); 0 when any corner has no hit.
//!
//! One bounce ([`RefractedMeshParams::bounce`], for the one-bounce beams; needs
//! [`RefractedMeshInputs::attributes`]): a ray from each refracted hit along the refracted
//! direction mirrored about its shading normal, [`secondary_ray_offset`] off the surface,
//! masked by [`BounceParams::mask`], as step 3's one-bounce map traces it, into
//! [`RefractedMeshOutputs::bounce`] ([`BounceOutputs`], the same layout):
//! - `positions`: the bounce hit and w = 1, else the ray's origin (the refracted hit, or the
//!   water vertex) and w = 0;
//! - `vertices`: bounce direction (zero without a bounce), distance from the refracted hit,
//!   ids, the refracted vertex's transmittance (0 when shadowed or without a bounce), status
//!   [`Status::Hit`], [`Status::Miss`], [`Status::NoBounce`] (no refracted hit, or a mirror
//!   direction into the surface: [`leaves_surface`]) or [`Status::Shadowed`] (a culled
//!   vertex's bounce that hit, traced all the same);
//! - `ratios`: `compression_ratio_of_rays` with the refracted hits as the top, measured across
//!   their mean direction `normalize(d0 + d1 + d2)`, and the bounce rays as the rays, so the
//!   bounce beam's irradiance is the refracted beam's times it; 0 when any corner lacks
//!   either hit (shadowed corners count as hits).
//!
//! Shaders (`shaders/refracted_mesh/`, label "trace refracted water mesh"): `rays.comp`, the
//! visibility query when culling, the trace, `resolve.comp`, `ratio.comp`; with the bounce,
//! inside "trace one-bounce water mesh", `bounce_rays.comp`, a trace through its own scratch,
//! `bounce_resolve.comp`, `bounce_ratio.comp` (none of it recorded or allocated without the
//! bounce). CPU twin: [`refracted_mesh_cpu`].

use std::sync::Arc;

use ash::vk;
use caustics_core::beam::compression_ratio_of_rays;
use caustics_core::gpu_layout::{GpuStruct, Header, Item};
use caustics_core::optics::{Refraction, fresnel_dielectric, reflect, refract};
use caustics_core::shader_types::{LightDesc, NO_HIT, RefractedVertex, Status, WaterVertex};
use caustics_gpu::{Buffer, ComputePipeline, Context};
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

const RAYS_SPV: &[u8] = include_bytes!("../../../../shaders/spirv/refracted_mesh/rays.comp.spv");
const RESOLVE_SPV: &[u8] =
    include_bytes!("../../../../shaders/spirv/refracted_mesh/resolve.comp.spv");
const RATIO_SPV: &[u8] = include_bytes!("../../../../shaders/spirv/refracted_mesh/ratio.comp.spv");
const BOUNCE_RAYS_SPV: &[u8] =
    include_bytes!("../../../../shaders/spirv/refracted_mesh/bounce_rays.comp.spv");
const BOUNCE_RESOLVE_SPV: &[u8] =
    include_bytes!("../../../../shaders/spirv/refracted_mesh/bounce_resolve.comp.spv");
const BOUNCE_RATIO_SPV: &[u8] =
    include_bytes!("../../../../shaders/spirv/refracted_mesh/bounce_ratio.comp.spv");

const NAME: &str = "trace refracted water mesh";
const BOUNCE_NAME: &str = "trace one-bounce water mesh";

/// What the refraction depends on besides the mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RefractedMeshParams {
    pub light: LightDesc,
    /// n_water / n_air per RGB channel; three sets of outputs when they differ
    /// ([`RefractedMeshParams::channels`]).
    pub ior: Vec3,
    /// Cull mask of the refracted rays (and of the shadow rays).
    pub mask: u32,
    /// Mark vertices the light does not see (an any-hit ray toward it, [`Visibility`]) as
    /// [`Status::Shadowed`] with transmittance 0, so their beams carry no light.
    pub shadow_culling: bool,
    /// Also trace one bounce from every refracted hit (see the module header); needs
    /// [`RefractedMeshInputs::attributes`].
    pub bounce: Option<BounceParams>,
}

/// The one-bounce rays of step 1: from each refracted hit along the refracted direction
/// mirrored about the hit's shading normal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BounceParams {
    /// Cull mask of the bounce rays (non-zero). Include the water surface's bit if the water
    /// is in the traced scene, so that a bounce rising through the water stops at it.
    pub mask: u32,
}

impl RefractedMeshParams {
    /// Output sets: 3 when the channels' IORs differ (dispersion), else 1 (refracted with
    /// the red IOR, which all channels share).
    pub fn channels(&self) -> u32 {
        let ior = self.ior;
        if ior.x != ior.y || ior.y != ior.z {
            3
        } else {
            1
        }
    }
}

/// The water mesh of this frame, on the device.
#[derive(Clone, Copy)]
pub struct RefractedMeshInputs<'a> {
    /// `vertex_count` [`WaterVertex`] records.
    pub vertices: &'a Buffer,
    /// `3 * triangle_count` u32 indices.
    pub indices: &'a Buffer,
    pub vertex_count: u32,
    pub triangle_count: u32,
    pub params: RefractedMeshParams,
    /// The traced scene's shading attributes (made from the tracer's `InstanceDesc` list):
    /// needed for [`RefractedMeshParams::bounce`], unused otherwise.
    pub attributes: Option<&'a SceneAttributes>,
}

/// The workload's output buffers (see the module header), valid once the recording ran.
#[derive(Clone, Copy)]
pub struct RefractedMeshOutputs<'a> {
    /// `vec4` per vertex and channel.
    pub positions: &'a Buffer,
    /// [`RefractedVertex`] per vertex and channel.
    pub vertices: &'a Buffer,
    /// f32 per triangle and channel.
    pub ratios: &'a Buffer,
    pub vertex_count: u32,
    pub triangle_count: u32,
    /// Sets in each buffer: 1, or 3 under dispersion (channel c's at `c * vertex_count`
    /// records, `c * triangle_count` ratios).
    pub channels: u32,
    /// The one-bounce mesh, with [`RefractedMeshParams::bounce`].
    pub bounce: Option<BounceOutputs<'a>>,
}

/// The one-bounce outputs (see the module header), in the layout of the refracted ones.
#[derive(Clone, Copy)]
pub struct BounceOutputs<'a> {
    /// `vec4` per vertex and channel.
    pub positions: &'a Buffer,
    /// [`RefractedVertex`] per vertex and channel.
    pub vertices: &'a Buffer,
    /// f32 per triangle and channel.
    pub ratios: &'a Buffer,
}

/// The outputs on the host, from [`RefractedMesh::run`] or the CPU twin: `channels` sets
/// one after the other, as the device buffers hold them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RefractedMeshResult {
    pub positions: Vec<[f32; 4]>,
    pub vertices: Vec<RefractedVertex>,
    pub ratios: Vec<f32>,
    pub channels: u32,
    /// The one-bounce mesh, with [`RefractedMeshParams::bounce`], in the same layout.
    pub bounce: Option<BounceResult>,
}

/// The one-bounce outputs on the host: `channels` sets, as [`BounceOutputs`] holds them.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BounceResult {
    pub positions: Vec<[f32; 4]>,
    pub vertices: Vec<RefractedVertex>,
    pub ratios: Vec<f32>,
}

impl BounceResult {
    /// Set `c` of `n` alone.
    fn channel(&self, c: usize, n: usize) -> BounceResult {
        let (v, t) = (self.vertices.len() / n, self.ratios.len() / n);
        BounceResult {
            positions: self.positions[c * v..(c + 1) * v].to_vec(),
            vertices: self.vertices[c * v..(c + 1) * v].to_vec(),
            ratios: self.ratios[c * t..(c + 1) * t].to_vec(),
        }
    }
}

impl RefractedMeshResult {
    /// Channel `c`'s set alone (a one-channel result), its bounce's too.
    pub fn channel(&self, c: u32) -> RefractedMeshResult {
        let n = self.channels.max(1) as usize;
        let (v, t) = (self.vertices.len() / n, self.ratios.len() / n);
        let c = c as usize;
        RefractedMeshResult {
            positions: self.positions[c * v..(c + 1) * v].to_vec(),
            vertices: self.vertices[c * v..(c + 1) * v].to_vec(),
            ratios: self.ratios[c * t..(c + 1) * t].to_vec(),
            channels: 1,
            bounce: self.bounce.as_ref().map(|b| b.channel(c, n)),
        }
    }
}

caustics_core::gpu_push! {
    struct RaysPush {
        vertices: u64 as WaterVertexArray,
        rays: u64 as RayArray,
        light: LightDesc,
        count: u32,
        mask: u32,
        flags: u32,
        channels: u32,
        points: u64 as Vec4Array,
        pad0: u32,
        pad1: u32,
        ior: [f32; 4],
    }
}

caustics_core::gpu_push! {
    struct ResolvePush {
        rays: u64 as RayArray,
        hits: u64 as HitArray,
        positions: u64 as Vec4Array,
        vertices: u64 as RefractedVertexArray,
        count: u32,
        flags: u32,
        visible: u64 as UintArray,
        channels: u32,
        pad0: u32,
    }
}

caustics_core::gpu_push! {
    struct RatioPush {
        indices: u64 as UintArray,
        rays: u64 as RayArray,
        hits: u64 as HitArray,
        ratios: u64 as FloatArray,
        light: LightDesc,
        triangle_count: u32,
        vertex_count: u32,
        channels: u32,
        pad0: u32,
    }
}

caustics_core::gpu_push! {
    struct BounceRaysPush {
        rays: u64 as RayArray,
        hits: u64 as HitArray,
        bounce: u64 as RayArray,
        visible: u64 as UintArray,
        attributes: u64 as InstanceAttributeArray,
        count: u32,
        flags: u32,
        channels: u32,
        instance_count: u32,
        mask: u32,
        pad0: u32,
    }
}

caustics_core::gpu_push! {
    struct BounceResolvePush {
        rays: u64 as RayArray,
        hits: u64 as HitArray,
        positions: u64 as Vec4Array,
        vertices: u64 as RefractedVertexArray,
        count: u32,
        pad0: u32,
        pad1: u32,
        pad2: u32,
    }
}

caustics_core::gpu_push! {
    struct BounceRatioPush {
        indices: u64 as UintArray,
        refracted: u64 as RayArray,
        rays: u64 as RayArray,
        hits: u64 as HitArray,
        ratios: u64 as FloatArray,
        triangle_count: u32,
        vertex_count: u32,
        channels: u32,
        pad0: u32,
    }
}

caustics_core::gpu_consts! {
    /// `flags` bits of the rays, resolve and one-bounce rays pushes.
    const REFRACTED_MESH_FLAGS = [
        /// Shadow culling on.
        const FLAG_SHADOW_CULLING: u32 = 1;
    ];
}

/// The GLSL of the pass's push constants and flags,
/// `shaders/common/generated/refracted_mesh.glsl`.
pub(crate) const GLSL: Header = Header {
    name: "refracted_mesh",
    doc: "The push constants of the refracted-mesh workload (shaders/refracted_mesh/).",
    items: &[
        Item::Consts(&REFRACTED_MESH_FLAGS),
        Item::Members(&RaysPush::LAYOUT),
        Item::Members(&ResolvePush::LAYOUT),
        Item::Members(&RatioPush::LAYOUT),
        Item::Members(&BounceRaysPush::LAYOUT),
        Item::Members(&BounceResolvePush::LAYOUT),
        Item::Members(&BounceRatioPush::LAYOUT),
    ],
};

/// The step-1 workload: its pipelines, scratch and output buffers.
pub struct RefractedMesh {
    ctx: Arc<Context>,
    rays: ComputePipeline,
    resolve: ComputePipeline,
    ratio: ComputePipeline,
    scratch: Scratch,
    positions: Grown,
    vertices: Grown,
    ratios: Grown,
    /// The shadow rays' start points (`vec4` per vertex) and their query.
    points: Grown,
    visibility: Visibility,
    /// The one-bounce rays' pipelines, scratch and outputs (allocated on first use).
    bounce_rays: ComputePipeline,
    bounce_resolve: ComputePipeline,
    bounce_ratio: ComputePipeline,
    bounce_scratch: Scratch,
    bounce_positions: Grown,
    bounce_vertices: Grown,
    bounce_ratios: Grown,
}

impl RefractedMesh {
    /// The per-triangle compression ratios as the last recording left them (`None` before
    /// the first): f32 per triangle and channel, [`RefractedMeshOutputs::ratios`]' layout;
    /// for debug views of the frame.
    pub fn ratios_output(&self) -> Option<&Buffer> {
        self.ratios.buffer.as_ref()
    }

    /// The refracted hits (`vec4` per vertex and channel: xyz the hit, w 1 where there is
    /// one) as the last recording left them; for debug views.
    pub fn positions_output(&self) -> Option<&Buffer> {
        self.positions.buffer.as_ref()
    }

    pub fn new(ctx: &Arc<Context>) -> Result<RefractedMesh> {
        Ok(RefractedMesh {
            rays: pipeline(
                ctx,
                "refracted water mesh rays",
                RAYS_SPV,
                size_of::<RaysPush>(),
            )?,
            resolve: pipeline(
                ctx,
                "refracted water mesh resolve",
                RESOLVE_SPV,
                size_of::<ResolvePush>(),
            )?,
            ratio: pipeline(
                ctx,
                "refracted water mesh compression ratios",
                RATIO_SPV,
                size_of::<RatioPush>(),
            )?,
            scratch: Scratch::new("refracted water mesh"),
            positions: Grown::new("refracted water mesh positions"),
            vertices: Grown::new("refracted water mesh vertices"),
            ratios: Grown::new("refracted water mesh compression ratios"),
            points: Grown::new("refracted water mesh shadow points"),
            visibility: Visibility::new(ctx)?,
            bounce_rays: pipeline(
                ctx,
                "one-bounce water mesh rays",
                BOUNCE_RAYS_SPV,
                size_of::<BounceRaysPush>(),
            )?,
            bounce_resolve: pipeline(
                ctx,
                "one-bounce water mesh resolve",
                BOUNCE_RESOLVE_SPV,
                size_of::<BounceResolvePush>(),
            )?,
            bounce_ratio: pipeline(
                ctx,
                "one-bounce water mesh compression ratios",
                BOUNCE_RATIO_SPV,
                size_of::<BounceRatioPush>(),
            )?,
            bounce_scratch: Scratch::new("one-bounce water mesh"),
            bounce_positions: Grown::new("one-bounce water mesh positions"),
            bounce_vertices: Grown::new("one-bounce water mesh vertices"),
            bounce_ratios: Grown::new("one-bounce water mesh compression ratios"),
            ctx: ctx.clone(),
        })
    }

    /// Records the workload into `cmd` (see the module header of `workloads` for the barriers
    /// the caller owes). `tracer` must be a GPU backend made for the scene to refract onto,
    /// and must outlive the command buffer's execution.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        tracer: &dyn Tracer,
        inputs: &RefractedMeshInputs<'_>,
    ) -> Result<RefractedMeshOutputs<'_>> {
        check_recordable(NAME, tracer)?;
        let channels = inputs.params.channels();
        for c in 0..channels as usize {
            check_ior(NAME, inputs.params.ior[c])?;
        }
        check_light(NAME, &inputs.params.light)?;
        let bounce = match inputs.params.bounce {
            Some(b) => Some((b, check_bounce(&b, inputs.attributes, tracer)?)),
            None => None,
        };
        let (v, t) = (inputs.vertex_count, inputs.triangle_count);
        let (Some(rays_count), Some(_)) = (v.checked_mul(channels), t.checked_mul(channels)) else {
            return Err(WorkloadError::BadInput {
                workload: NAME,
                problem: format!(
                    "{v} vertices and {t} triangles in {channels} channels are more records \
                     than a shader can index"
                ),
            });
        };
        check_size(
            NAME,
            "water vertices",
            inputs.vertices,
            u64::from(v) * size_of::<WaterVertex>() as u64,
        )?;
        check_size(NAME, "water indices", inputs.indices, u64::from(t) * 12)?;
        let ctx = &*self.ctx;
        let sets = u64::from(channels);
        let (rays, hits) = self.scratch.get(ctx, rays_count)?;
        let positions = self.positions.get(ctx, sets * u64::from(v) * 16)?;
        let vertices = self.vertices.get(ctx, sets * u64::from(v) * 32)?;
        let ratios = self.ratios.get(ctx, sets * u64::from(t) * 4)?;
        let culling = inputs.params.shadow_culling;
        let points = if culling {
            Some(self.points.get(ctx, u64::from(v) * 16)?)
        } else {
            None
        };
        let flags = if culling { FLAG_SHADOW_CULLING } else { 0 };
        let bounce = match bounce {
            Some((params, attributes)) => {
                let (rays, hits) = self.bounce_scratch.get(ctx, rays_count)?;
                Some(BounceRecording {
                    params,
                    attributes,
                    rays,
                    hits,
                    outputs: BounceOutputs {
                        positions: self.bounce_positions.get(ctx, sets * u64::from(v) * 16)?,
                        vertices: self.bounce_vertices.get(ctx, sets * u64::from(v) * 32)?,
                        ratios: self.bounce_ratios.get(ctx, sets * u64::from(t) * 4)?,
                    },
                })
            }
            None => None,
        };
        let stages = trace_stages(tracer.backend());
        let visibility = &mut self.visibility;
        let (rays_pipeline, resolve_pipeline, ratio_pipeline) =
            (&self.rays, &self.resolve, &self.ratio);
        let bounce_pipelines = (&self.bounce_rays, &self.bounce_resolve, &self.bounce_ratio);
        labelled(ctx, cmd, NAME, || {
            shader_barrier(ctx, cmd, stages);
            let push = RaysPush {
                vertices: inputs.vertices.device_address(),
                rays: rays.device_address(),
                light: inputs.params.light,
                count: v,
                mask: inputs.params.mask,
                flags,
                channels,
                points: points.map_or(0, |b| b.device_address()),
                pad0: 0,
                pad1: 0,
                ior: inputs.params.ior.extend(0.0).to_array(),
            };
            dispatch(rays_pipeline, cmd, &push, v)?;
            shader_barrier(ctx, cmd, stages);
            let visible = match points {
                Some(points) => visibility
                    .record(
                        cmd,
                        tracer,
                        &VisibilityInputs {
                            points,
                            targets: None,
                            count: v,
                            toward: Toward::light(&inputs.params.light),
                            offset: 0.0,
                            mask: inputs.params.mask,
                        },
                    )?
                    .device_address(),
                None => 0,
            };
            shader_barrier(ctx, cmd, stages);
            tracer.record(cmd, rays, hits, rays_count)?;
            shader_barrier(ctx, cmd, stages);
            let push = ResolvePush {
                rays: rays.device_address(),
                hits: hits.device_address(),
                positions: positions.device_address(),
                vertices: vertices.device_address(),
                count: v,
                flags,
                visible,
                channels,
                pad0: 0,
            };
            dispatch(resolve_pipeline, cmd, &push, v)?;
            let push = RatioPush {
                indices: inputs.indices.device_address(),
                rays: rays.device_address(),
                hits: hits.device_address(),
                ratios: ratios.device_address(),
                light: inputs.params.light,
                triangle_count: t,
                vertex_count: v,
                channels,
                pad0: 0,
            };
            dispatch(ratio_pipeline, cmd, &push, t)?;
            let Some(b) = &bounce else {
                return Ok(());
            };
            // The bounce rays read the refracted rays and hits, which the barrier after the
            // trace made visible, so they need no barrier of their own before.
            labelled(ctx, cmd, BOUNCE_NAME, || {
                let (rays_pipeline, resolve_pipeline, ratio_pipeline) = bounce_pipelines;
                let push = BounceRaysPush {
                    rays: rays.device_address(),
                    hits: hits.device_address(),
                    bounce: b.rays.device_address(),
                    visible,
                    attributes: b.attributes.table().device_address(),
                    count: v,
                    flags,
                    channels,
                    instance_count: b.attributes.instance_count(),
                    mask: b.params.mask,
                    pad0: 0,
                };
                dispatch(rays_pipeline, cmd, &push, v)?;
                shader_barrier(ctx, cmd, stages);
                tracer.record(cmd, b.rays, b.hits, rays_count)?;
                shader_barrier(ctx, cmd, stages);
                let push = BounceResolvePush {
                    rays: b.rays.device_address(),
                    hits: b.hits.device_address(),
                    positions: b.outputs.positions.device_address(),
                    vertices: b.outputs.vertices.device_address(),
                    count: rays_count,
                    pad0: 0,
                    pad1: 0,
                    pad2: 0,
                };
                dispatch(resolve_pipeline, cmd, &push, rays_count)?;
                let push = BounceRatioPush {
                    indices: inputs.indices.device_address(),
                    refracted: rays.device_address(),
                    rays: b.rays.device_address(),
                    hits: b.hits.device_address(),
                    ratios: b.outputs.ratios.device_address(),
                    triangle_count: t,
                    vertex_count: v,
                    channels,
                    pad0: 0,
                };
                dispatch(ratio_pipeline, cmd, &push, t)
            })
        })?;
        Ok(RefractedMeshOutputs {
            positions,
            vertices,
            ratios,
            vertex_count: v,
            triangle_count: t,
            channels,
            bounce: bounce.map(|b| b.outputs),
        })
    }

    /// One-shot: uploads `vertices` and `indices`, records, submits, waits and reads the
    /// outputs back. For tests and tools; frames should use [`RefractedMesh::record`].
    pub fn run(
        &mut self,
        tracer: &dyn Tracer,
        attributes: Option<&SceneAttributes>,
        vertices: &[WaterVertex],
        indices: &[u32],
        params: &RefractedMeshParams,
    ) -> Result<RefractedMeshResult> {
        if !indices.len().is_multiple_of(3) {
            return Err(WorkloadError::BadInput {
                workload: NAME,
                problem: format!(
                    "{} indices is not a whole number of triangles",
                    indices.len()
                ),
            });
        }
        let ctx = self.ctx.clone();
        let vertex_buffer = upload_padded(&ctx, vertices, "refracted water mesh input vertices")?;
        let index_buffer = upload_padded(&ctx, indices, "refracted water mesh input indices")?;
        let inputs = RefractedMeshInputs {
            vertices: &vertex_buffer,
            indices: &index_buffer,
            vertex_count: vertices.len() as u32,
            triangle_count: (indices.len() / 3) as u32,
            params: *params,
            attributes,
        };
        ctx.submit_and_wait(NAME, |cmd| self.record(cmd, tracer, &inputs).map(|_| ()))??;
        let channels = params.channels();
        let n = channels as usize;
        let (v, t) = (n * vertices.len(), n * (indices.len() / 3));
        fn buffer(g: &Grown) -> &Buffer {
            g.buffer.as_ref().expect("record made it")
        }
        let bounce = match params.bounce {
            Some(_) => Some(BounceResult {
                positions: read_prefix(&ctx, buffer(&self.bounce_positions), v)?,
                vertices: read_prefix(&ctx, buffer(&self.bounce_vertices), v)?,
                ratios: read_prefix(&ctx, buffer(&self.bounce_ratios), t)?,
            }),
            None => None,
        };
        Ok(RefractedMeshResult {
            positions: read_prefix(&ctx, buffer(&self.positions), v)?,
            vertices: read_prefix(&ctx, buffer(&self.vertices), v)?,
            ratios: read_prefix(&ctx, buffer(&self.ratios), t)?,
            channels,
            bounce,
        })
    }
}

/// What the recording of the bounce needs: its parameters, the scene's attributes, the
/// bounce rays' scratch and the outputs.
struct BounceRecording<'a, 's> {
    params: BounceParams,
    attributes: &'s SceneAttributes,
    rays: &'a Buffer,
    hits: &'a Buffer,
    outputs: BounceOutputs<'a>,
}

/// Fails unless the bounce can be traced: a non-zero mask and the scene attributes of the
/// tracer's instances. Returns the attributes.
fn check_bounce<'a>(
    bounce: &BounceParams,
    attributes: Option<&'a SceneAttributes>,
    tracer: &dyn Tracer,
) -> Result<&'a SceneAttributes> {
    if bounce.mask == 0 {
        return Err(WorkloadError::BadInput {
            workload: NAME,
            problem: "the one-bounce rays' cull mask (BounceParams::mask) is 0, so they would \
                      hit nothing; pass the object bits (and the water's)"
                .to_string(),
        });
    }
    let Some(attributes) = attributes else {
        return Err(WorkloadError::BadInput {
            workload: NAME,
            problem: "the one-bounce rays need the scene attributes for the shading normals of \
                      the refracted hits; pass RefractedMeshInputs::attributes (or \
                      RefractedMesh::run's) built from the tracer's InstanceDesc list"
                .to_string(),
        });
    };
    let traced = tracer.summary().instances;
    if attributes.instance_count() as usize != traced {
        return Err(WorkloadError::BadInput {
            workload: NAME,
            problem: format!(
                "the scene attributes describe {} instances but the tracer traces {traced}; \
                 build both from the same InstanceDesc list",
                attributes.instance_count()
            ),
        });
    }
    Ok(attributes)
}

/// The CPU twin of [`RefractedMesh`]: the same records from the same formulas, traced by
/// the oracle (the bounce's shading normals from its hits). Index values out of range give a
/// ratio of 0, as on the GPU.
pub fn refracted_mesh_cpu(
    scene: &CpuScene,
    vertices: &[WaterVertex],
    indices: &[u32],
    params: &RefractedMeshParams,
) -> RefractedMeshResult {
    // The shadow rays start at every finite vertex; only traced ones use the answer.
    let visible = if params.shadow_culling {
        let points: Vec<Vec4> = vertices
            .iter()
            .map(|v| {
                let p = v.position();
                p.extend(if p.is_finite() { 1.0 } else { 0.0 })
            })
            .collect();
        visibility_cpu(
            scene,
            &points,
            &[],
            Toward::light(&params.light),
            0.0,
            params.mask,
        )
    } else {
        Vec::new()
    };
    let channels = params.channels();
    let mut result = RefractedMeshResult {
        channels,
        bounce: params.bounce.map(|_| BounceResult::default()),
        ..RefractedMeshResult::default()
    };
    for c in 0..channels as usize {
        let ior = params.ior[c];
        let traced: Vec<([f32; 4], RefractedVertex, Option<Hit>)> = vertices
            .par_iter()
            .enumerate()
            .with_min_len(256)
            .map(|(i, v)| {
                let (position, mut record, hit) = refract_vertex(scene, v, params, ior);
                if params.shadow_culling && record.is_hit() && visible.get(i) != Some(&1) {
                    record.status = Status::Shadowed as u32;
                    record.transmittance = 0.0;
                }
                (position, record, hit)
            })
            .collect();
        if let (Some(bounce), Some(out)) = (&params.bounce, &mut result.bounce) {
            let (positions, records): (Vec<[f32; 4]>, Vec<RefractedVertex>) = traced
                .par_iter()
                .with_min_len(256)
                .map(|(position, record, hit)| bounce_vertex(scene, bounce, position, record, hit))
                .unzip();
            let ratios = bounce_ratios(indices, &traced, &records);
            out.positions.extend(positions);
            out.vertices.extend(records);
            out.ratios.extend(ratios);
        }
        let (positions, records): (Vec<[f32; 4]>, Vec<RefractedVertex>) =
            traced.into_iter().map(|(p, r, _)| (p, r)).unzip();
        let ratios: Vec<f32> = indices
            .par_chunks_exact(3)
            .with_min_len(256)
            .map(|tri| {
                let mut corners = [(Vec3::ZERO, Vec3::ZERO, 0.0f32); 3];
                for (k, &i) in tri.iter().enumerate() {
                    let Some(rec) = records
                        .get(i as usize)
                        .filter(|r| r.is_hit() || r.status == Status::Shadowed as u32)
                    else {
                        return 0.0;
                    };
                    corners[k] = (
                        vertices[i as usize].position(),
                        Vec3::from(rec.direction),
                        rec.distance,
                    );
                }
                let water = corners.map(|c| c.0);
                let light_dir = params.light.area_direction(water);
                compression_ratio_of_rays(
                    water,
                    corners.map(|c| c.1),
                    corners.map(|c| c.2),
                    light_dir,
                )
            })
            .collect();
        result.positions.extend(positions);
        result.vertices.extend(records);
        result.ratios.extend(ratios);
    }
    result
}

/// The bounce of one vertex in the twin from its refracted `position`, `record` (after shadow
/// culling) and `hit`: the one-bounce position and record.
fn bounce_vertex(
    scene: &CpuScene,
    bounce: &BounceParams,
    position: &[f32; 4],
    record: &RefractedVertex,
    hit: &Option<Hit>,
) -> ([f32; 4], RefractedVertex) {
    let origin = Vec4::from(*position).truncate();
    let mut out = RefractedVertex {
        direction: [0.0; 3],
        distance: 0.0,
        instance: NO_HIT,
        primitive: NO_HIT,
        status: Status::NoBounce as u32,
        transmittance: 0.0,
    };
    let Some(hit) = hit else {
        return (origin.extend(0.0).to_array(), out);
    };
    // A shadowed refracted hit keeps its geometry: its bounce is traced and keeps the status.
    out.status = record.status;
    out.transmittance = record.transmittance;
    let incoming = Vec3::from(record.direction);
    let direction = reflect(incoming, hit.shading_normal);
    if !leaves_surface(incoming, direction, hit.geometric_normal) {
        // The interpolated normal sends the mirror ray into the surface: no bounce.
        out.status = Status::NoBounce as u32;
        out.transmittance = 0.0;
        return (origin.extend(0.0).to_array(), out);
    }
    out.direction = direction.to_array();
    let ray = Ray {
        origin,
        direction,
        t_min: secondary_ray_offset(origin),
        t_max: f32::INFINITY,
        mask: bounce.mask,
    };
    match scene.closest_hit(&ray) {
        None => {
            out.status = Status::Miss as u32;
            (origin.extend(0.0).to_array(), out)
        }
        Some(h) => {
            out.distance = h.t;
            out.instance = h.instance;
            out.primitive = h.primitive;
            (h.position.extend(1.0).to_array(), out)
        }
    }
}

/// The bounce ratios of one channel in the twin: `compression_ratio_of_rays` with the
/// refracted hits as the top triangle, the bounce rays as the rays and the mean refracted
/// direction as the direction the top's area is measured across; 0 when a corner has no
/// refracted or no bounce hit.
fn bounce_ratios(
    indices: &[u32],
    refracted: &[([f32; 4], RefractedVertex, Option<Hit>)],
    records: &[RefractedVertex],
) -> Vec<f32> {
    indices
        .par_chunks_exact(3)
        .with_min_len(256)
        .map(|tri| {
            let mut top = [Vec3::ZERO; 3];
            let mut directions = [Vec3::ZERO; 3];
            let mut distances = [0.0f32; 3];
            let mut incoming = Vec3::ZERO;
            for (k, &i) in tri.iter().enumerate() {
                let (Some(parent), Some(rec)) =
                    (refracted.get(i as usize), records.get(i as usize))
                else {
                    return 0.0;
                };
                // A bounce hit implies a refracted one.
                if !(rec.is_hit() || rec.status == Status::Shadowed as u32) {
                    return 0.0;
                }
                top[k] = Vec4::from(parent.0).truncate();
                directions[k] = Vec3::from(rec.direction);
                distances[k] = rec.distance;
                incoming += Vec3::from(parent.1.direction);
            }
            compression_ratio_of_rays(top, directions, distances, incoming.normalize_or_zero())
        })
        .collect()
}

/// One vertex of the twin, refracted with `ior`: the refracted mesh position, the record and
/// the hit (`None` when the ray was not traced or missed).
fn refract_vertex(
    scene: &CpuScene,
    v: &WaterVertex,
    params: &RefractedMeshParams,
    ior: f32,
) -> ([f32; 4], RefractedVertex, Option<Hit>) {
    let p = v.position();
    let raw_normal = v.normal();
    let n = raw_normal.normalize_or_zero();
    let mut record = RefractedVertex {
        direction: [0.0; 3],
        distance: 0.0,
        instance: NO_HIT,
        primitive: NO_HIT,
        status: Status::Hit as u32,
        transmittance: 0.0,
    };
    let water_position = p.extend(0.0).to_array();
    if !p.is_finite() || !raw_normal.is_finite() || n == Vec3::ZERO {
        record.status = Status::NoWater as u32;
        return (water_position, record, None);
    }
    let d = params.light.incident(p);
    let cos_i = d.dot(n);
    // A NaN cosine counts as light from below, as in the shader.
    let from_above = cos_i < 0.0;
    if !from_above {
        record.status = Status::FromBelow as u32;
        return (water_position, record, None);
    }
    let Refraction::Refracted(t) = refract(d, n, 1.0, ior) else {
        record.status = Status::TotalInternalReflection as u32;
        return (water_position, record, None);
    };
    record.direction = t.to_array();
    record.transmittance = 1.0 - fresnel_dielectric(-cos_i, 1.0, ior);
    let ray = Ray {
        origin: p,
        direction: t,
        t_min: 0.0,
        t_max: f32::INFINITY,
        mask: params.mask,
    };
    match scene.closest_hit(&ray) {
        None => {
            record.status = Status::Miss as u32;
            (water_position, record, None)
        }
        Some(hit) => {
            record.distance = hit.t;
            record.instance = hit.instance;
            record.primitive = hit.primitive;
            (hit.position.extend(1.0).to_array(), record, Some(hit))
        }
    }
}
