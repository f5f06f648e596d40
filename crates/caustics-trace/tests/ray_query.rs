//! Tests of the ray-query backend against the CPU oracle, on the machine's Vulkan device
//! (lavapipe in CI) with validation on. The cases are shared with the rt-pipeline backend
//! and described in `common/mod.rs`: instanced meshes, an empty scene, masks, grid vertices,
//! edges and grazing rays, rays from inside closed meshes, coordinates near 1e4 and 1e-3,
//! degenerate rays, transforms and triangles, moving objects, any-hit against closest-hit,
//! more rays than one dispatch row, throughput (`RQ_THROUGHPUT_RAYS`).

#[macro_use]
mod common;

use caustics_gpu::{Buffer, Context, Result, vk};
use caustics_trace::gpu_types::{GpuHit, GpuRay};
use caustics_trace::vulkan::{GpuScene, RayQueryTracer};
use common::HardwareTracer;

impl HardwareTracer for RayQueryTracer {
    const NAME: &'static str = "ray-query";
    const EXTENSIONS: [&'static str; 2] = ["VK_KHR_acceleration_structure", "VK_KHR_ray_query"];
    const STAGE: vk::PipelineStageFlags = vk::PipelineStageFlags::COMPUTE_SHADER;
    const THROUGHPUT_VARIABLE: &'static str = "RQ_THROUGHPUT_RAYS";

    fn create(ctx: &Context) -> Result<Self> {
        RayQueryTracer::new(ctx)
    }

    fn trace_rays(&self, ctx: &Context, scene: &GpuScene, rays: &[GpuRay]) -> Result<Vec<GpuHit>> {
        self.trace(ctx, scene, rays)
    }

    fn record_rays(
        &self,
        cmd: vk::CommandBuffer,
        scene: &GpuScene,
        rays: &Buffer,
        hits: &Buffer,
        count: u32,
    ) -> Result<()> {
        self.record(cmd, scene, rays, hits, count)
    }

    fn supported(ctx: &Context) -> bool {
        let f = ctx.features();
        f.acceleration_structure && f.ray_query
    }
}

hardware_tracer_tests!(RayQueryTracer);
