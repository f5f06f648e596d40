//! The visibility query: is anything between each point and a direction, a point, or its own
//! target? One any-hit ray per point. Shadow culling of step 3 uses it, and so can the
//! shadow tests of later passes.
//!
//! Inputs ([`VisibilityInputs`]): points as a device buffer of `vec4` (xyz world position,
//! w = 1 valid / 0 skip; a caustics map's position buffer works as it is), what to look
//! toward ([`Toward`]: a direction, one point such as a spot light, or a `vec4` target per
//! point), an `offset` in metres at both ends where hits do not count (the surfaces the
//! point and the target lie on) and the ray mask. Along a direction the ray is
//! `t in (offset, inf)`; toward a target `(offset, length - offset)`, and a target within two
//! offsets is visible without tracing.
//!
//! Output: a device-local u32 per point, 1 visible, 0 blocked or invalid point.
//!
//! Shaders: `shaders/visibility/rays.comp`, the tracer, `shaders/visibility/resolve.comp`,
//! under the debug label "trace visibility". CPU twin: [`visibility_cpu`].

use std::sync::Arc;

use ash::vk;
use caustics_core::gpu_layout::{GpuStruct, Header, Item};
use caustics_core::shader_types::{LIGHT_SPOT, LightDesc};
use caustics_gpu::{Buffer, ComputePipeline, Context};
use glam::{Vec3, Vec4};
use rayon::prelude::*;

use super::{
    Grown, Result, Scratch, WorkloadError, check_recordable, check_size, dispatch, labelled,
    pipeline, read_prefix, shader_barrier, trace_stages, upload_padded,
};
use crate::cpu::{CpuScene, Ray};
use crate::tracer::Tracer;

const RAYS_SPV: &[u8] = include_bytes!("../../../../shaders/spirv/visibility/rays.comp.spv");
const RESOLVE_SPV: &[u8] = include_bytes!("../../../../shaders/spirv/visibility/resolve.comp.spv");

const NAME: &str = "trace visibility";

/// What each point looks toward.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Toward {
    /// Along this direction, unbounded (normalised by the shader).
    Direction(Vec3),
    /// To this one point, e.g. a spot light.
    Point(Vec3),
    /// To the point's own target (`VisibilityInputs::targets`, same index).
    PerPoint,
}

impl Toward {
    /// Toward the light: against the sun's travel direction, or to the spot.
    pub fn light(light: &LightDesc) -> Toward {
        if light.kind == LIGHT_SPOT {
            Toward::Point(light.position())
        } else {
            Toward::Direction(-light.direction())
        }
    }

    fn mode(self) -> (u32, Vec3) {
        match self {
            Toward::Direction(d) => (MODE_DIRECTION, d),
            Toward::Point(p) => (MODE_POINT, p),
            Toward::PerPoint => (MODE_PER_POINT, Vec3::ZERO),
        }
    }
}

/// One visibility query on the device.
#[derive(Clone, Copy)]
pub struct VisibilityInputs<'a> {
    /// `count` `vec4` points (w = 1 valid).
    pub points: &'a Buffer,
    /// `count` `vec4` targets, needed for [`Toward::PerPoint`] only.
    pub targets: Option<&'a Buffer>,
    pub count: u32,
    pub toward: Toward,
    /// Metres at both ends of each ray where hits do not count (>= 0).
    pub offset: f32,
    pub mask: u32,
}

caustics_core::gpu_push! {
    struct RaysPush {
        points: u64 as Vec4Array,
        targets: u64 as Vec4Array,
        rays: u64 as RayArray,
        mode: u32,
        count: u32,
        toward: [f32; 3],
        offset: f32,
        mask: u32,
        pad0: u32,
        pad1: u32,
        pad2: u32,
    }
}

caustics_core::gpu_push! {
    struct ResolvePush {
        rays: u64 as RayArray,
        hits: u64 as HitArray,
        visible: u64 as UintArray,
        count: u32,
        pad: u32,
    }
}

caustics_core::gpu_consts! {
    /// `mode` of the rays push: where each point's ray goes ([`Toward`]).
    const VISIBILITY_MODES = [
        const MODE_DIRECTION: u32 = 0;
        const MODE_POINT: u32 = 1;
        const MODE_PER_POINT: u32 = 2;
    ];
}

/// The GLSL of the workload's push constants, `shaders/common/generated/visibility.glsl`.
pub(crate) const GLSL: Header = Header {
    name: "visibility",
    doc: "The push constants of the visibility workload (shaders/visibility/).",
    items: &[
        Item::Consts(&VISIBILITY_MODES),
        Item::Members(&RaysPush::LAYOUT),
        Item::Members(&ResolvePush::LAYOUT),
    ],
};

/// The visibility workload: its pipelines, scratch and output buffer.
pub struct Visibility {
    ctx: Arc<Context>,
    rays: ComputePipeline,
    resolve: ComputePipeline,
    scratch: Scratch,
    visible: Grown,
}

impl Visibility {
    /// The flags of the last record (`None` before the first), for a caller that reads them
    /// back after the command buffer ran.
    pub fn output(&self) -> Option<&Buffer> {
        self.visible.buffer.as_ref()
    }

    pub fn new(ctx: &Arc<Context>) -> Result<Visibility> {
        Ok(Visibility {
            rays: pipeline(ctx, "visibility rays", RAYS_SPV, size_of::<RaysPush>())?,
            resolve: pipeline(
                ctx,
                "visibility resolve",
                RESOLVE_SPV,
                size_of::<ResolvePush>(),
            )?,
            scratch: Scratch::new("visibility"),
            visible: Grown::new("visibility flags"),
            ctx: ctx.clone(),
        })
    }

    /// Records the query into `cmd` and returns the flags buffer (u32 per point), written by
    /// a compute shader once the recording ran.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        tracer: &dyn Tracer,
        inputs: &VisibilityInputs<'_>,
    ) -> Result<&Buffer> {
        check_recordable(NAME, tracer)?;
        check_query(inputs.toward, inputs.offset)?;
        let n = inputs.count;
        check_size(NAME, "points", inputs.points, u64::from(n) * 16)?;
        let targets = match (inputs.toward, inputs.targets) {
            (Toward::PerPoint, None) => {
                return Err(WorkloadError::BadInput {
                    workload: NAME,
                    problem: "Toward::PerPoint needs a targets buffer".to_string(),
                });
            }
            (Toward::PerPoint, Some(t)) => {
                check_size(NAME, "targets", t, u64::from(n) * 16)?;
                t.device_address()
            }
            _ => 0,
        };
        let ctx = &*self.ctx;
        let (rays, hits) = self.scratch.get(ctx, n)?;
        let visible = self.visible.get(ctx, u64::from(n) * 4)?;
        let stages = trace_stages(tracer.backend());
        let (mode, toward) = inputs.toward.mode();
        labelled(ctx, cmd, NAME, || {
            shader_barrier(ctx, cmd, stages);
            let push = RaysPush {
                points: inputs.points.device_address(),
                targets,
                rays: rays.device_address(),
                mode,
                count: n,
                toward: toward.to_array(),
                offset: inputs.offset,
                mask: inputs.mask,
                pad0: 0,
                pad1: 0,
                pad2: 0,
            };
            dispatch(&self.rays, cmd, &push, n)?;
            shader_barrier(ctx, cmd, stages);
            tracer.record(cmd, rays, hits, n)?;
            shader_barrier(ctx, cmd, stages);
            let push = ResolvePush {
                rays: rays.device_address(),
                hits: hits.device_address(),
                visible: visible.device_address(),
                count: n,
                pad: 0,
            };
            dispatch(&self.resolve, cmd, &push, n)
        })?;
        Ok(visible)
    }

    /// One-shot: uploads the points (and targets, for [`Toward::PerPoint`]), records,
    /// submits, waits and reads the flags back.
    pub fn run(
        &mut self,
        tracer: &dyn Tracer,
        points: &[Vec4],
        targets: &[Vec4],
        toward: Toward,
        offset: f32,
        mask: u32,
    ) -> Result<Vec<u32>> {
        let ctx = self.ctx.clone();
        let point_buffer = upload_padded(&ctx, points, "visibility input points")?;
        let target_buffer = match toward {
            Toward::PerPoint => {
                if targets.len() < points.len() {
                    return Err(WorkloadError::BadInput {
                        workload: NAME,
                        problem: format!(
                            "{} targets for {} points; give one per point",
                            targets.len(),
                            points.len()
                        ),
                    });
                }
                Some(upload_padded(&ctx, targets, "visibility input targets")?)
            }
            _ => None,
        };
        let inputs = VisibilityInputs {
            points: &point_buffer,
            targets: target_buffer.as_ref(),
            count: points.len() as u32,
            toward,
            offset,
            mask,
        };
        ctx.submit_and_wait(NAME, |cmd| self.record(cmd, tracer, &inputs).map(|_| ()))??;
        read_prefix(
            &ctx,
            self.visible.buffer.as_ref().expect("record made it"),
            points.len(),
        )
    }
}

fn check_query(toward: Toward, offset: f32) -> Result<()> {
    let bad = |problem: String| {
        Err(WorkloadError::BadInput {
            workload: NAME,
            problem,
        })
    };
    if !(offset.is_finite() && offset >= 0.0) {
        return bad(format!("the offset must be finite and >= 0, got {offset}"));
    }
    match toward {
        Toward::Direction(d) if !d.is_finite() || d == Vec3::ZERO => bad(format!(
            "the direction must be finite and non-zero, got {d}"
        )),
        Toward::Point(p) if !p.is_finite() => bad(format!("the target must be finite, got {p}")),
        _ => Ok(()),
    }
}

/// The CPU twin of [`Visibility`]: the same rays, answered by the oracle's any-hit query.
pub fn visibility_cpu(
    scene: &CpuScene,
    points: &[Vec4],
    targets: &[Vec4],
    toward: Toward,
    offset: f32,
    mask: u32,
) -> Vec<u32> {
    points
        .par_iter()
        .enumerate()
        .with_min_len(256)
        .map(|(i, pv)| {
            let p = pv.truncate();
            let flagged_valid = pv.w > 0.5;
            if !flagged_valid || !p.is_finite() {
                return 0;
            }
            let ray = match toward {
                Toward::Direction(d) => Ray {
                    origin: p,
                    direction: d.normalize_or_zero(),
                    t_min: offset,
                    t_max: f32::INFINITY,
                    mask,
                },
                Toward::Point(_) | Toward::PerPoint => {
                    let target = match toward {
                        Toward::Point(t) => t,
                        _ => targets.get(i).map_or(Vec3::NAN, |t| t.truncate()),
                    };
                    let delta = target - p;
                    let len = delta.length();
                    // A NaN length (a non-finite target) counts as near, as in the shader.
                    let far = len > 2.0 * offset;
                    if !far {
                        return 1;
                    }
                    Ray {
                        origin: p,
                        direction: delta / len,
                        t_min: offset,
                        t_max: len - offset,
                        mask,
                    }
                }
            };
            u32::from(!scene.any_hit(&ray))
        })
        .collect()
}
