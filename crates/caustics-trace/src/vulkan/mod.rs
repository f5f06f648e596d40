//! The Vulkan trace backends on `caustics-gpu`.
//!
//! - [`accel`]: [`GpuScene`], the scene's meshes, BLASes and TLAS (from the same
//!   `InstanceDesc`s as the CPU scene), with per-frame transform updates.
//! - [`ray_query`]: [`RayQueryTracer`], the `ray-query` backend: a compute shader that
//!   traces `GpuRay` records with `rayQueryEXT` and writes `GpuHit` records.
//! - [`rt_pipeline`]: [`RtPipelineTracer`], the `rt-pipeline` backend: the same records
//!   traced by a ray-tracing pipeline (`vkCmdTraceRaysKHR`; raygen, miss and closest-hit
//!   shaders and a shader binding table), for devices such as the NVIDIA H100 that have
//!   ray-tracing pipelines but no ray queries.
//!
//! Both tracers share the scene's descriptor set layout, the ray set-up of
//! `shaders/common/trace_interval.glsl` and the buffer checks of `record`, so they answer
//! alike.

pub mod accel;
pub mod ray_query;
pub mod rt_pipeline;

pub use accel::GpuScene;
pub use ray_query::RayQueryTracer;
pub use rt_pipeline::RtPipelineTracer;

use ash::vk;
use caustics_gpu::{Buffer, Context, GpuError, MemoryLocation, Result};

use crate::gpu_types::{GpuHit, GpuRay};

/// The check both tracers' `record` make before recording anything: `rays` and `hits` hold
/// at least `count` records each.
pub(crate) fn check_record_buffers(rays: &Buffer, hits: &Buffer, count: u32) -> Result<()> {
    let need = |bytes: usize| u64::from(count) * bytes as u64;
    for (buffer, bytes) in [
        (rays, std::mem::size_of::<GpuRay>()),
        (hits, std::mem::size_of::<GpuHit>()),
    ] {
        if buffer.size() < need(bytes) {
            return Err(GpuError::Invalid(format!(
                "buffer `{}` holds {} bytes, too few for {count} records of {bytes} bytes",
                buffer.name(),
                buffer.size()
            )));
        }
    }
    Ok(())
}

/// The host path both tracers' `trace` take: uploads `rays`, records the trace with
/// `record(cmd, rays, hits, count)` in one submission named `label`, waits and reads the
/// hits back. Buffers are named "`name` rays" and "`name` hits".
pub(crate) fn trace_once(
    ctx: &Context,
    name: &str,
    label: &str,
    rays: &[GpuRay],
    record: impl FnOnce(vk::CommandBuffer, &Buffer, &Buffer, u32) -> Result<()>,
) -> Result<Vec<GpuHit>> {
    if rays.is_empty() {
        return Ok(Vec::new());
    }
    let ray_buffer = ctx.create_buffer_with_data(
        rays,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::CpuToGpu,
        &format!("{name} rays"),
    )?;
    let hit_buffer = ctx.create_buffer(
        (rays.len() * std::mem::size_of::<GpuHit>()) as u64,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::GpuToCpu,
        &format!("{name} hits"),
    )?;
    ctx.submit_and_wait(label, |cmd| {
        record(cmd, &ray_buffer, &hit_buffer, rays.len() as u32)
    })??;
    ctx.read_back(&hit_buffer)
}
