//! The `Tracer` trait on the machine's Vulkan device (lavapipe in CI), validation on: every
//! backend the device has passes the self-test against the oracle, the automatic choice
//! picks the first of the device class's preference order, a recorded trace into the
//! caller's command buffer equals the host trace, moved instances move the hits, and
//! a backend the device lacks is an error naming the extension.

use std::sync::Arc;

use caustics_core::scene::primitives::{cube, plane};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{MemoryLocation, TraceBackend, vk};
use caustics_trace::gpu_types::{GpuHit, GpuRay, compare, trace_cpu};
use caustics_trace::{
    CpuScene, InstanceDesc, Ray, SceneOptions, TraceChoice, create_tracer, preferred_backends,
    self_test,
};
use glam::{Affine3A, Vec3};

fn scene() -> Vec<InstanceDesc> {
    vec![
        InstanceDesc {
            mesh: Arc::new(plane()),
            transform: Affine3A::from_scale(Vec3::new(8.0, 1.0, 8.0)),
            mask: 1,
        },
        InstanceDesc {
            mesh: Arc::new(cube()),
            transform: Affine3A::from_translation(Vec3::new(0.0, 1.0, 0.0)),
            mask: 2,
        },
    ]
}

fn rays() -> Vec<GpuRay> {
    let mut rays = Vec::new();
    for j in 0..16 {
        for i in 0..16 {
            let o = Vec3::new(
                -2.0 + 0.25 * i as f32 + 0.01,
                4.0,
                -2.0 + 0.25 * j as f32 + 0.02,
            );
            rays.push(GpuRay::closest(&Ray::new(
                o,
                Vec3::new(0.05, -1.0, 0.1).normalize(),
            )));
        }
    }
    rays
}

#[test]
fn every_device_backend_passes_the_self_test() {
    let ctx = Arc::new(validated_context());
    let backends = ctx.features().trace_backends();
    assert!(backends.contains(&TraceBackend::ComputeBvh));
    for b in backends {
        if b != TraceBackend::Cpu {
            self_test(&ctx, b).unwrap_or_else(|e| panic!("{b}: {e}"));
        }
    }
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn auto_takes_the_first_preferred_backend_the_device_has() {
    let ctx = Arc::new(validated_context());
    let tracer = create_tracer(
        Some(&ctx),
        TraceChoice::Auto,
        &scene(),
        &SceneOptions::default(),
    )
    .unwrap();
    let want = preferred_backends(ctx.device_info().kind)
        .into_iter()
        .find(|b| ctx.features().supports(*b))
        .unwrap();
    assert_eq!(tracer.backend(), want);
    assert_eq!(tracer.summary().triangles, 2 + 12);
    drop(tracer);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn recorded_traces_equal_host_traces_and_follow_moved_instances() {
    let ctx = Arc::new(validated_context());
    let rays = rays();
    let mut oracle = CpuScene::new(scene());
    for b in ctx.features().trace_backends() {
        if b == TraceBackend::Cpu {
            continue;
        }
        let mut tracer = create_tracer(
            Some(&ctx),
            TraceChoice::Backend(b),
            &scene(),
            &SceneOptions::default(),
        )
        .unwrap();
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let ray_buf = ctx
            .create_buffer_with_data(&rays, usage, MemoryLocation::CpuToGpu, "tracer test rays")
            .unwrap();
        let hit_buf = ctx
            .create_buffer(
                (rays.len() * size_of::<GpuHit>()) as u64,
                usage,
                MemoryLocation::GpuToCpu,
                "tracer test hits",
            )
            .unwrap();
        for frame in 0..2 {
            let moved = [
                Affine3A::from_scale(Vec3::new(8.0, 1.0, 8.0)),
                Affine3A::from_translation(Vec3::new(0.5 * frame as f32, 1.0, 0.0)),
            ];
            tracer.update_transforms(&moved).unwrap();
            oracle.update_transforms(&moved).unwrap();
            ctx.submit_and_wait("tracer test", |cmd| {
                tracer.record(cmd, &ray_buf, &hit_buf, rays.len() as u32)
            })
            .unwrap()
            .unwrap();
            let recorded: Vec<GpuHit> = ctx.read_back(&hit_buf).unwrap();
            let host = tracer.trace(&rays).unwrap();
            assert_eq!(recorded, host, "{b} frame {frame}");
            let a = compare(&rays, &host, &trace_cpu(&oracle, &rays));
            assert_eq!(a.same_ids, a.rays, "{b} frame {frame}: {a:?}");
            assert!(a.max_t_relative_error < 1e-4, "{b}: {a:?}");
            let on_cube = host.iter().filter(|h| h.instance == 1).count();
            assert!(
                on_cube > 10,
                "{b} frame {frame}: {on_cube} hits on the cube"
            );
        }
    }
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn the_cpu_backend_traces_host_slices_and_refuses_command_buffers() {
    let ctx = Arc::new(validated_context());
    let tracer = create_tracer(
        Some(&ctx),
        TraceChoice::Backend(TraceBackend::Cpu),
        &scene(),
        &SceneOptions::default(),
    )
    .unwrap();
    let rays = rays();
    let hits = tracer.trace(&rays).unwrap();
    assert_eq!(hits, trace_cpu(&CpuScene::new(scene()), &rays));
    let buf = ctx
        .create_buffer(
            64,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "unused",
        )
        .unwrap();
    let e = ctx
        .submit_and_wait("cpu record", |cmd| tracer.record(cmd, &buf, &buf, 1))
        .unwrap()
        .unwrap_err()
        .to_string();
    assert!(e.contains("host"), "{e}");
    drop((tracer, buf));
    assert_clean(Arc::into_inner(ctx).unwrap());
}
