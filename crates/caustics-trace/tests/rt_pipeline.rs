//! Tests of the rt-pipeline backend against the CPU oracle, on the machine's Vulkan device
//! (lavapipe in CI) with validation on. The cases are shared with the ray-query backend and
//! described in `common/mod.rs`: instanced meshes, an empty scene, masks, grid vertices,
//! edges and grazing rays, rays from inside closed meshes, coordinates near 1e4 and 1e-3,
//! degenerate rays, transforms and triangles, moving objects, any-hit against closest-hit,
//! more rays than one launch row, throughput (`RTP_THROUGHPUT_RAYS`). Besides those: the
//! shader binding table's layout against the device's alignments, and the launch split.

#[macro_use]
mod common;

use caustics_gpu::testing::assert_clean;
use caustics_gpu::{Buffer, Context, Result, vk};
use caustics_trace::gpu_types::{GpuHit, GpuRay};
use caustics_trace::vulkan::rt_pipeline::MAX_LAUNCH_WIDTH;
use caustics_trace::vulkan::{GpuScene, RtPipelineTracer};
use common::HardwareTracer;

impl HardwareTracer for RtPipelineTracer {
    const NAME: &'static str = "rt-pipeline";
    const EXTENSIONS: [&'static str; 2] = [
        "VK_KHR_acceleration_structure",
        "VK_KHR_ray_tracing_pipeline",
    ];
    const STAGE: vk::PipelineStageFlags = vk::PipelineStageFlags::RAY_TRACING_SHADER_KHR;
    const THROUGHPUT_VARIABLE: &'static str = "RTP_THROUGHPUT_RAYS";

    fn create(ctx: &Context) -> Result<Self> {
        RtPipelineTracer::new(ctx)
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
        f.acceleration_structure && f.ray_tracing_pipeline
    }
}

hardware_tracer_tests!(RtPipelineTracer);

/// The table's regions on this device: each starts at a multiple of the base alignment, its
/// stride is the handle size rounded up to the handle alignment, the raygen region is one
/// record, and all of it lies inside the table's buffer.
#[test]
fn shader_binding_table_follows_the_device_alignments() {
    let (ctx, tracer) = common::setup::<RtPipelineTracer>();
    let props = ctx
        .ray_tracing_pipeline_properties()
        .expect("the tracer exists, so the device has ray-tracing pipelines");
    let (size, align, base) = (
        u64::from(props.shader_group_handle_size),
        u64::from(props.shader_group_handle_alignment),
        u64::from(props.shader_group_base_alignment),
    );
    eprintln!(
        "{}: handle size {size}, handle alignment {align}, base alignment {base}, max stride {}, \
         max launch {} invocations",
        ctx.device_info().name,
        props.max_shader_group_stride,
        props.max_ray_dispatch_invocation_count
    );
    let layout = tracer.sbt_layout();
    eprintln!("{layout:?}");
    for r in [layout.raygen, layout.miss, layout.hit] {
        assert_eq!(r.offset % base, 0, "{layout:?}");
        assert_eq!(r.stride % align, 0, "{layout:?}");
        assert!(r.stride >= size && r.stride <= u64::from(props.max_shader_group_stride));
        assert_eq!(r.size, r.stride, "one record per region");
    }
    assert!(layout.raygen.offset + layout.raygen.size <= layout.miss.offset);
    assert!(layout.miss.offset + layout.miss.size <= layout.hit.offset);
    // The buffer leaves room to align the table's start, which its own address may not be.
    assert!(tracer.sbt_buffer().size() >= layout.bytes + base - 1);
    // 4M + 4099 rays: rows of 65535 * 64, in as few launches as the device allows.
    let count = MAX_LAUNCH_WIDTH + 4099;
    let launches = tracer.launches(count);
    eprintln!("{count} rays: {launches:?}");
    assert!(launches.iter().all(|l| l.width <= MAX_LAUNCH_WIDTH));
    let covered: u64 = launches
        .iter()
        .map(|l| u64::from(l.width) * u64::from(l.height))
        .sum();
    assert!(covered >= u64::from(count));
    if u64::from(props.max_ray_dispatch_invocation_count) >= 2 * u64::from(MAX_LAUNCH_WIDTH) {
        assert_eq!(launches.len(), 1);
        assert_eq!(launches[0].height, 2);
    }
    drop(tracer);
    assert_clean(ctx);
}
