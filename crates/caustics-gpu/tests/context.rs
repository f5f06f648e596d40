//! Tests of the Vulkan context on the machine's device (lavapipe in CI): creation with
//! validation, the feature probe, buffer round trips, a compute dispatch with timestamps,
//! and the validation and leak checks themselves. Every test creates its own context and
//! ends with no validation error and no leaked allocation.

// Each test uses some of the shared declarations.
#[allow(dead_code)]
mod support;

use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{ComputePipelineDesc, Context, MemoryLocation, TraceBackend, vk};
use support::layouts::FillPush;

const FILL_SPV: &[u8] = include_bytes!("../../../shaders/spirv/gpu_tests/fill.comp.spv");

fn is_lavapipe(ctx: &Context) -> bool {
    ctx.device_info().name.contains("llvmpipe")
}

#[test]
fn context_creation_with_validation() {
    let ctx = validated_context();
    assert!(ctx.validation_enabled());
    let info = ctx.device_info();
    assert!(info.is_suitable(), "chosen device lacks {:?}", info.missing);
    assert!(!info.name.is_empty());
    assert!(ctx.devices().iter().any(|d| d.index == info.index));
    let api = ctx.api_version();
    assert!(
        (api.major, api.minor) >= (1, 2),
        "runs at Vulkan {api}, needs 1.2"
    );
    // A one-shot submission returns what the closure returned.
    let v = ctx
        .submit_and_wait("empty submission", |_cmd| 41 + 1)
        .expect("submit");
    assert_eq!(v, 42);
    assert_clean(ctx);
}

#[test]
fn feature_probe() {
    let ctx = validated_context();
    let f = *ctx.features();
    let backends = f.trace_backends();
    assert!(backends.contains(&TraceBackend::ComputeBvh));
    assert!(backends.contains(&TraceBackend::Cpu));
    assert_eq!(
        backends.contains(&TraceBackend::RayQuery),
        f.acceleration_structure && f.ray_query
    );
    assert_eq!(
        backends.contains(&TraceBackend::RtPipeline),
        f.acceleration_structure && f.ray_tracing_pipeline
    );
    if is_lavapipe(&ctx) {
        assert!(
            f.acceleration_structure,
            "lavapipe has acceleration structures"
        );
        assert!(
            f.ray_tracing_pipeline,
            "lavapipe has the ray-tracing pipeline"
        );
        assert!(f.ray_query, "lavapipe has ray query");
        assert!(f.mesh_shader, "lavapipe has mesh shaders");
        assert!(f.float_atomic_add, "lavapipe has float atomic add");
        assert!(f.tessellation_shader && f.geometry_shader);
        assert!(f.dynamic_rendering, "lavapipe has dynamic rendering");
        assert!(f.timestamps && f.timestamp_period_ns > 0.0);
        assert_eq!(backends, TraceBackend::ALL.to_vec());
        assert!(ctx.extensions().acceleration_structure.is_some());
        assert!(ctx.extensions().ray_tracing_pipeline.is_some());
    }
    let names: Vec<&str> = backends.iter().map(|b| b.name()).collect();
    assert!(names.ends_with(&["compute-bvh", "cpu"]), "{names:?}");
    assert_clean(ctx);
}

#[test]
fn buffer_upload_copy_read_back() {
    let ctx = validated_context();
    let data: Vec<u32> = (0..1000u32)
        .map(|i| i.wrapping_mul(2_654_435_761))
        .collect();
    let bytes = (data.len() * 4) as u64;
    // Device-local buffers take the staging path both ways.
    let src = ctx
        .create_buffer_with_data(
            &data,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "round trip source",
        )
        .expect("source");
    let dst = ctx
        .create_buffer(
            bytes,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "round trip destination",
        )
        .expect("destination");
    ctx.submit_and_wait("copy round trip", |cmd| unsafe {
        let region = vk::BufferCopy::default().size(bytes);
        ctx.device()
            .cmd_copy_buffer(cmd, src.raw(), dst.raw(), &[region]);
    })
    .expect("copy");
    let back: Vec<u32> = ctx.read_back(&dst).expect("read back");
    assert_eq!(back, data);
    // A host-visible buffer is written and read through its mapping.
    let mapped = ctx
        .create_buffer_with_data(
            &[1.5f32, -2.0, 3.25],
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::CpuToGpu,
            "mapped floats",
        )
        .expect("mapped");
    assert!(mapped.mapped().is_some());
    assert_eq!(
        ctx.read_back::<f32>(&mapped).unwrap(),
        vec![1.5, -2.0, 3.25]
    );
    // Bad requests are errors, not panics.
    assert!(
        ctx.create_buffer(
            0,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "empty"
        )
        .is_err()
    );
    let mut small = ctx
        .create_buffer(
            8,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "small",
        )
        .expect("small");
    assert!(ctx.upload_slice(&mut small, &[0u32; 3]).is_err());
    assert!(ctx.read_back::<[u8; 3]>(&small).is_err());
    drop((src, dst, mapped, small));
    assert_clean(ctx);
}

#[test]
fn compute_fill_with_timestamps() {
    let ctx = validated_context();
    let count = 1000u32;
    let out = ctx
        .create_buffer(
            count as u64 * 4,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "fill output",
        )
        .expect("buffer");
    let pipeline = ctx
        .create_compute_pipeline(&ComputePipelineDesc {
            name: "fill squares",
            spirv: FILL_SPV,
            push_constant_bytes: std::mem::size_of::<FillPush>() as u32,
            set_layouts: &[],
        })
        .expect("pipeline");
    let mut timer = ctx.create_timer("fill timer", 4).expect("timer");
    let push = FillPush {
        values: out.device_address(),
        count,
        pad: 0,
    };
    ctx.submit_and_wait("fill squares", |cmd| {
        timer.reset(cmd);
        timer.begin(cmd, "fill squares");
        let r = pipeline.dispatch(cmd, &push, [count.div_ceil(64), 1, 1]);
        timer.end(cmd);
        r
    })
    .expect("submit")
    .expect("dispatch");
    let values: Vec<u32> = ctx.read_back(&out).expect("read back");
    for (i, v) in values.iter().enumerate() {
        assert_eq!(*v, (i * i) as u32, "element {i}");
    }
    let times = timer.results().expect("timestamps");
    assert_eq!(times.len(), 1);
    assert_eq!(times[0].name, "fill squares");
    assert!(
        times[0].milliseconds.is_finite() && times[0].milliseconds >= 0.0,
        "{times:?}"
    );
    // A wrong push-constant size is refused before anything is recorded.
    let r = ctx
        .submit_and_wait("wrong push", |cmd| pipeline.dispatch(cmd, &0u32, [1, 1, 1]))
        .expect("submit");
    assert!(r.is_err());
    // Malformed SPIR-V is an error naming the fix.
    let e = ctx
        .create_compute_pipeline(&ComputePipelineDesc {
            name: "broken",
            spirv: &[1, 2, 3],
            push_constant_bytes: 0,
            set_layouts: &[],
        })
        .err()
        .expect("malformed SPIR-V must fail");
    assert!(e.to_string().contains("cargo xtask shaders"), "{e}");
    drop((out, pipeline, timer));
    assert_clean(ctx);
}

#[test]
fn leaks_are_reported() {
    let ctx = validated_context();
    let b = ctx
        .create_buffer(
            64,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "kept buffer",
        )
        .expect("buffer");
    let report = ctx.leak_report();
    assert_eq!(report.live_buffers, 1);
    assert!(
        report
            .allocations
            .iter()
            .any(|(name, _)| name == "kept buffer"),
        "{report}"
    );
    drop(b);
    assert_clean(ctx);
}

/// `memory_usage` counts live allocations and their bytes, and `created` keeps counting
/// buffers that were dropped, so a loop that allocates per iteration shows.
#[test]
fn memory_usage_counts_allocations_and_creations() {
    let ctx = validated_context();
    let before = ctx.memory_usage();
    let b = ctx
        .create_buffer(
            4096,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "counted buffer",
        )
        .expect("buffer");
    let during = ctx.memory_usage();
    assert_eq!(during.allocations, before.allocations + 1);
    assert!(during.allocated_bytes >= before.allocated_bytes + 4096);
    assert!(during.reserved_bytes >= during.allocated_bytes);
    assert!(during.blocks >= 1);
    assert_eq!(during.live_buffers, before.live_buffers + 1);
    assert_eq!(during.created, before.created + 1);
    drop(b);
    let after = ctx.memory_usage();
    assert_eq!(after.allocations, before.allocations);
    assert_eq!(after.allocated_bytes, before.allocated_bytes);
    assert_eq!(after.live_buffers, before.live_buffers);
    assert_eq!(after.created, before.created + 1);
    assert_clean(ctx);
}

#[test]
fn validation_errors_are_collected() {
    let ctx = validated_context();
    let info = vk::QueryPoolCreateInfo::default()
        .query_type(vk::QueryType::TIMESTAMP)
        .query_count(1);
    let pool = unsafe { ctx.device().create_query_pool(&info, None) }.expect("pool");
    ctx.set_name(pool, "never reset query pool");
    // Writing a timestamp into a query that was never reset is a validation error that is
    // harmless to the driver.
    ctx.submit_and_wait("timestamp without reset", |cmd| unsafe {
        ctx.device()
            .cmd_write_timestamp(cmd, vk::PipelineStageFlags::BOTTOM_OF_PIPE, pool, 0);
    })
    .expect("submit");
    unsafe { ctx.device().destroy_query_pool(pool, None) };
    let errors = ctx.validation_errors();
    assert!(!errors.is_empty(), "the validation layer reported nothing");
    assert!(
        errors.iter().any(|e| e.contains("never reset query pool")),
        "the error should name the object: {errors:?}"
    );
}
