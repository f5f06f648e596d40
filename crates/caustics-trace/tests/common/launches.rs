//! More rays than one launch row holds, and the throughput on a water-sized scene (the ray
//! count from `T::THROUGHPUT_VARIABLE`).

use std::sync::Arc;

use caustics_core::rng::Pcg32;
use caustics_core::scene::primitives::{plane, sphere};
use caustics_gpu::testing::assert_clean;
use caustics_gpu::{Context, ContextOptions, MemoryLocation, vk};
use caustics_trace::gpu_types::{GpuHit, GpuRay, RAY_FLAG_ANY_HIT, compare, trace_cpu};
use caustics_trace::vulkan::GpuScene;
use caustics_trace::{CpuScene, Ray};
use glam::{Affine3A, Quat, Vec3};

use super::scenes::{grid, inst, random_dir};
use super::{HardwareTracer, assert_agrees_exactly, setup, setup_with};

/// The rays of the ray-query dispatch's first row, and of the RT pipeline's widest launch
/// row: 65535 groups of 64.
const ONE_ROW: usize = 65535 * 64;

pub fn more_rays_than_one_launch_row<T: HardwareTracer>() {
    let (ctx, tracer) = setup::<T>();
    // One floor quad; each ray falls onto it from its own height, which encodes its index,
    // so a ray answered from the wrong record shows. Every fifth ray points up and misses.
    let floor = Arc::new(plane());
    let instances = vec![inst(&floor, Affine3A::from_scale(Vec3::splat(4.0)), 1)];
    let gpu = GpuScene::new(&ctx, &instances).expect("gpu scene");
    let count = ONE_ROW + 4099;
    let height = |i: usize| 1.0 + (i % 4093) as f32 / 4096.0;
    let rays: Vec<GpuRay> = (0..count)
        .map(|i| {
            let x = ((i * 37) % 1000) as f32 * 0.001 - 0.5;
            let z = ((i * 101) % 997) as f32 * 0.001 - 0.5;
            let dir = if i % 5 == 0 { Vec3::Y } else { Vec3::NEG_Y };
            GpuRay::closest(&Ray::new(Vec3::new(x, height(i), z), dir))
        })
        .collect();
    let got = tracer.trace_rays(&ctx, &gpu, &rays).expect("trace");
    assert_eq!(got.len(), count);
    let mut wrong = Vec::new();
    for (i, h) in got.iter().enumerate() {
        let ok = if i % 5 == 0 {
            h.is_miss()
        } else {
            h.instance == 0 && (h.t - height(i)).abs() <= 1e-5 * height(i)
        };
        if !ok && wrong.len() < 8 {
            wrong.push((i, *h));
        }
    }
    assert!(wrong.is_empty(), "wrong records (index, hit): {wrong:?}");
    // The oracle agrees across the row boundary.
    let cpu = CpuScene::new(instances);
    let edge = &rays[ONE_ROW - 2048..];
    let a = compare(edge, &got[ONE_ROW - 2048..], &trace_cpu(&cpu, edge));
    assert_agrees_exactly("across the first launch row", &a);
    drop((gpu, tracer));
    assert_clean(ctx);
}

/// Throughput on a water-sized scene, the compute-bvh throughput test's: a 256 x 256 grid
/// (131k triangles) over [-8, 8]^2 and six spheres, with the same incoherent rays.
/// `T::THROUGHPUT_VARIABLE` sets the ray count (default 4096, which keeps lavapipe quick);
/// timing runs set it and run without validation, which would distort the timing. The
/// oracle checks the first 4096 rays in any case.
pub fn throughput<T: HardwareTracer>() {
    let variable = std::env::var(T::THROUGHPUT_VARIABLE).ok();
    let count: usize = variable
        .as_deref()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4096);
    let ctx = Context::new(&ContextOptions {
        validation: variable.is_none(),
        ..Default::default()
    })
    .expect("context");
    let (ctx, tracer) = setup_with::<T>(ctx);
    let water = Arc::new(grid(256));
    let ball = Arc::new(sphere(64));
    let mut instances = vec![inst(
        &water,
        Affine3A::from_scale_rotation_translation(
            Vec3::new(1.0 / 16.0, 1.0, 1.0 / 16.0),
            Quat::IDENTITY,
            Vec3::new(-8.0, 0.0, -8.0),
        ),
        1,
    )];
    for k in 0..6 {
        let a = k as f32;
        instances.push(inst(
            &ball,
            Affine3A::from_translation(Vec3::new(3.0 * a.cos(), -1.5, 3.0 * a.sin())),
            2,
        ));
    }
    let scene = GpuScene::new(&ctx, &instances).expect("scene");
    let cpu = CpuScene::new(instances);
    // compute_bvh.rs's `rays_at(11, count, Vec3::ZERO, 6.0, 6.0)`: from a shell of radius
    // 3..9 toward a ball of radius 6, unnormalised directions.
    let mut rng = Pcg32::new(11, 7);
    let mut rays: Vec<GpuRay> = (0..count)
        .map(|_| {
            let o = random_dir(&mut rng) * 6.0 * (0.5 + rng.next_f32());
            let t = random_dir(&mut rng) * 6.0 * rng.next_f32();
            GpuRay::closest(&Ray::new(o, (t - o) * (0.5 + rng.next_f32())))
        })
        .collect();
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
    let mut timer = ctx
        .create_timer(&format!("{} throughput", T::NAME), 4)
        .expect("timer");
    let mut report = Vec::new();
    for any in [false, true] {
        for r in &mut rays {
            r.flags = if any { RAY_FLAG_ANY_HIT } else { 0 };
        }
        let ray_buffer = ctx
            .create_buffer_with_data(&rays, usage, MemoryLocation::GpuOnly, "throughput rays")
            .expect("rays");
        let hit_buffer = ctx
            .create_buffer(
                (count * std::mem::size_of::<GpuHit>()) as u64,
                usage,
                MemoryLocation::GpuOnly,
                "throughput hits",
            )
            .expect("hits");
        let n = count as u32;
        ctx.submit_and_wait("throughput", |cmd| {
            timer.reset(cmd);
            // A warm-up trace, then the timed one.
            tracer.record_rays(cmd, &scene, &ray_buffer, &hit_buffer, n)?;
            let barrier = vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::SHADER_WRITE)
                .dst_access_mask(vk::AccessFlags::SHADER_WRITE);
            // SAFETY: `cmd` is recording.
            unsafe {
                ctx.device().cmd_pipeline_barrier(
                    cmd,
                    T::STAGE,
                    T::STAGE,
                    vk::DependencyFlags::empty(),
                    &[barrier],
                    &[],
                    &[],
                )
            };
            timer.begin(cmd, "trace");
            let r = tracer.record_rays(cmd, &scene, &ray_buffer, &hit_buffer, n);
            timer.end(cmd);
            r
        })
        .expect("submit")
        .expect("record");
        let ms = timer.results().expect("timestamps")[0].milliseconds;
        let got: Vec<GpuHit> = ctx.read_back(&hit_buffer).expect("read back");
        let check = count.min(4096);
        let want = trace_cpu(&cpu, &rays[..check]);
        let name = if any {
            "throughput any hit"
        } else {
            "throughput closest"
        };
        assert_agrees_exactly(name, &compare(&rays[..check], &got[..check], &want));
        report.push(format!(
            "{name}: {count} rays in {ms:.3} ms = {:.1} Mrays/s on {} ({})",
            count as f64 / ms / 1e3,
            ctx.device_info().name,
            T::NAME
        ));
    }
    eprintln!("{}", report.join("\n"));
    drop((tracer, scene, timer));
    assert_clean(ctx);
}
