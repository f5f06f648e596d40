//! The ray-query trace backend: a compute shader (`shaders/trace/ray_query.comp`) that
//! traces [`GpuRay`] records against a [`GpuScene`]'s TLAS with `rayQueryEXT` and writes
//! [`GpuHit`] records.
//!
//! Inputs: a [`Context`] with VK_KHR_acceleration_structure and VK_KHR_ray_query (lavapipe
//! and most desktop GPUs; not the NVIDIA H100, which has only ray-tracing pipelines: use
//! [`super::RtPipelineTracer`] there), a
//! [`GpuScene`] and rays. Outputs: one hit record per ray, with the conventions of the CPU
//! oracle (`cpu.rs`): exclusive `t` interval, double-sided triangles, instance index and
//! mesh triangle index, barycentrics of the second and third corners, misses as
//! [`GpuHit::MISS`]. Any-hit rays ([`crate::gpu_types::RAY_FLAG_ANY_HIT`]) stop at the first
//! hit found and report that one.
//!
//! Two ways in: [`RayQueryTracer::trace`] uploads, dispatches and reads back (tests, tools);
//! [`RayQueryTracer::record`] records the dispatch into the caller's command buffer with
//! caller-owned buffers reached by device address (the renderer).

use ash::vk;
use caustics_gpu::{Buffer, ComputePipeline, ComputePipelineDesc, Context, GpuError, Result};

use super::accel::{GpuScene, create_scene_set_layout};
use super::{check_record_buffers, trace_once};
use crate::gpu_types::{GpuHit, GpuRay};

const RAY_QUERY_SPV: &[u8] = include_bytes!("../../../../shaders/spirv/trace/ray_query.comp.spv");

/// Invocations per workgroup (`local_size_x` of the shader).
const GROUP_SIZE: u32 = 64;

/// The most workgroups in one dimension every Vulkan device allows (`maxComputeWorkGroupCount`
/// is at least 65535); larger counts spill into the second dimension.
const MAX_GROUPS_X: u32 = 65535;

caustics_core::gpu_push! {
    /// The push constants of `ray_query.comp`.
    #[derive(Debug)]
    pub(crate) struct RayQueryPush {
        rays: u64 as Rays,
        hits: u64 as Hits,
        /// [`GpuScene::origin`], subtracted from ray origins: rays are traced from
        /// `origin - scene_origin`, which keeps precision far from the world origin.
        scene_origin: [f32; 3],
        count: u32,
        /// Invocations per row of the 2D dispatch (groups in x times 64), for counts above the
        /// 65535-group limit of one dimension.
        row: u32,
        pad: u32,
    }
}

/// The ray-query compute pipeline. Build once per context; `trace` and `record` take
/// `&self`.
pub struct RayQueryTracer {
    pipeline: ComputePipeline,
    device: ash::Device,
    /// Identical to every scene's set layout, so scenes' sets bind to this pipeline.
    set_layout: vk::DescriptorSetLayout,
}

impl Drop for RayQueryTracer {
    fn drop(&mut self) {
        // SAFETY: the pipeline layout made from it is only used by waited-for submissions;
        // the pipeline (a field) keeps the device alive until after this.
        unsafe {
            self.device
                .destroy_descriptor_set_layout(self.set_layout, None)
        };
    }
}

/// The error for a device without ray queries, naming both extensions.
fn unsupported(ctx: &Context) -> GpuError {
    let f = ctx.features();
    let mut missing = Vec::new();
    if !f.acceleration_structure {
        missing.push("VK_KHR_acceleration_structure");
    }
    if !f.ray_query {
        missing.push("VK_KHR_ray_query");
    }
    GpuError::Unsupported {
        what: "the ray-query trace backend".to_string(),
        hint: format!(
            "device `{}` lacks {} (it needs VK_KHR_acceleration_structure and \
             VK_KHR_ray_query); use the RT-pipeline, compute-BVH or CPU trace backend",
            ctx.device_info().name,
            missing.join(" and ")
        ),
    }
}

impl RayQueryTracer {
    /// Builds the pipeline, or says which of VK_KHR_acceleration_structure and
    /// VK_KHR_ray_query the device lacks.
    pub fn new(ctx: &Context) -> Result<RayQueryTracer> {
        let f = ctx.features();
        if !(f.acceleration_structure && f.ray_query) {
            return Err(unsupported(ctx));
        }
        let set_layout = create_scene_set_layout(ctx, "ray query scene set layout")?;
        let pipeline = ctx.create_compute_pipeline(&ComputePipelineDesc {
            name: "trace ray query",
            spirv: RAY_QUERY_SPV,
            push_constant_bytes: std::mem::size_of::<RayQueryPush>() as u32,
            set_layouts: &[set_layout],
        });
        match pipeline {
            Ok(pipeline) => Ok(RayQueryTracer {
                pipeline,
                device: ctx.device().clone(),
                set_layout,
            }),
            Err(e) => {
                // SAFETY: nothing uses the layout.
                unsafe { ctx.device().destroy_descriptor_set_layout(set_layout, None) };
                Err(e)
            }
        }
    }

    /// Traces `rays` against `scene` and returns one hit per ray (one submission, waited
    /// for). Allocates its buffers per call; the renderer should use [`RayQueryTracer::record`].
    pub fn trace(&self, ctx: &Context, scene: &GpuScene, rays: &[GpuRay]) -> Result<Vec<GpuHit>> {
        trace_once(ctx, "ray query", "trace ray query", rays, |cmd, r, h, n| {
            self.record(cmd, scene, r, h, n)
        })
    }

    /// Records the trace of `count` rays from `rays` into `hits` (both caller-owned, with
    /// `SHADER_DEVICE_ADDRESS` usage, which every [`Buffer`] has). The caller orders it
    /// after the writes of the rays and the scene's last build (builds end with a barrier)
    /// and before the reads of the hits (a compute-shader write to be made visible).
    /// Records nothing and returns an error when a buffer is too small.
    pub fn record(
        &self,
        cmd: vk::CommandBuffer,
        scene: &GpuScene,
        rays: &Buffer,
        hits: &Buffer,
        count: u32,
    ) -> Result<()> {
        check_record_buffers(rays, hits, count)?;
        if count == 0 {
            return Ok(());
        }
        let groups = count.div_ceil(GROUP_SIZE);
        let groups_x = groups.min(MAX_GROUPS_X);
        let groups_y = groups.div_ceil(groups_x);
        let push = RayQueryPush {
            rays: rays.device_address(),
            hits: hits.device_address(),
            scene_origin: scene.origin().to_array(),
            count,
            row: groups_x * GROUP_SIZE,
            pad: 0,
        };
        // SAFETY: `cmd` is recording; the scene's set matches this pipeline's set 0 layout.
        unsafe {
            self.device.cmd_bind_descriptor_sets(
                cmd,
                vk::PipelineBindPoint::COMPUTE,
                self.pipeline.layout(),
                0,
                &[scene.descriptor_set()],
                &[],
            )
        };
        self.pipeline.dispatch(cmd, &push, [groups_x, groups_y, 1])
    }
}
