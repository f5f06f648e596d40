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

use caustics_gpu::{Buffer, GpuError, Result};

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
