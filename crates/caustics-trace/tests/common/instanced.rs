//! Instanced meshes against the oracle: ids and barycentrics, an empty scene, records into the
//! caller's buffers, masks, moving objects, and any-hit rays against closest-hit ones.

use std::sync::Arc;

use caustics_core::rng::Pcg32;
use caustics_core::scene::primitives::plane;
use caustics_gpu::testing::assert_clean;
use caustics_gpu::{GpuError, MemoryLocation, vk};
use caustics_trace::gpu_types::{GpuHit, GpuRay, RAY_FLAG_ANY_HIT, compare, trace_cpu};
use caustics_trace::vulkan::GpuScene;
use caustics_trace::{CpuScene, InstanceDesc, Ray};
use glam::{Affine3A, Vec3};

use super::scenes::{inst, instanced_scene, random_dir, rays_at};
use super::{
    HardwareTracer, T_RELATIVE, assert_agrees, assert_agrees_exactly, both, hits,
    max_barycentric_error, setup,
};

pub fn instanced_meshes_match_the_oracle<T: HardwareTracer>() {
    let (ctx, tracer) = setup::<T>();
    let instances = instanced_scene();
    let gpu = GpuScene::new(&ctx, &instances).expect("gpu scene");
    assert_eq!(gpu.instance_count(), 5);
    assert_eq!(gpu.mesh_count(), 3, "instances sharing an Arc share a BLAS");
    assert_eq!(gpu.instance_meshes(), &[0, 1, 1, 2, 2]);
    let cpu = CpuScene::new(instances);
    let rays = rays_at(1, 4000, Vec3::new(0.0, 0.5, 0.0), 6.0, 2.5);
    let (got, want, a) = both(&ctx, &tracer, &gpu, &cpu, &rays);
    assert!(
        hits(&want) > rays.len() / 2,
        "too few hits to test: {}",
        hits(&want)
    );
    // Every instance is hit, so custom indices and transforms are all exercised.
    for i in 0..5 {
        assert!(
            got.iter().any(|h| h.instance == i),
            "instance {i} never hit"
        );
    }
    assert_agrees_exactly("instanced meshes", &a);
    let bary = max_barycentric_error(&rays, &got, &want);
    eprintln!("instanced meshes: max barycentric difference {bary:.2e}");
    assert!(bary < 1e-3, "barycentrics differ by {bary}");
    drop((gpu, tracer));
    assert_clean(ctx);
}

pub fn empty_scene_misses_everything<T: HardwareTracer>() {
    let (ctx, tracer) = setup::<T>();
    let gpu = GpuScene::new(&ctx, &[]).expect("empty gpu scene");
    assert_eq!((gpu.instance_count(), gpu.mesh_count()), (0, 0));
    let rays = rays_at(2, 256, Vec3::ZERO, 3.0, 1.0);
    let got = tracer.trace_rays(&ctx, &gpu, &rays).expect("trace");
    assert!(got.iter().all(|h| *h == GpuHit::MISS), "{:?}", &got[..4]);
    assert!(
        tracer
            .trace_rays(&ctx, &gpu, &[])
            .expect("no rays")
            .is_empty()
    );
    drop((gpu, tracer));
    assert_clean(ctx);
}

pub fn record_into_caller_buffers<T: HardwareTracer>() {
    let (ctx, tracer) = setup::<T>();
    let instances = instanced_scene();
    let gpu = GpuScene::new(&ctx, &instances).expect("gpu scene");
    let cpu = CpuScene::new(instances);
    let rays = rays_at(7, 1000, Vec3::new(0.0, 0.5, 0.0), 6.0, 2.5);
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
    let ray_buffer = ctx
        .create_buffer_with_data(&rays, usage, MemoryLocation::GpuOnly, "test rays")
        .expect("rays");
    let hit_bytes = (rays.len() * std::mem::size_of::<GpuHit>()) as u64;
    let hit_buffer = ctx
        .create_buffer(hit_bytes, usage, MemoryLocation::GpuOnly, "test hits")
        .expect("hits");
    let n = rays.len() as u32;
    ctx.submit_and_wait("test trace", |cmd| {
        tracer.record_rays(cmd, &gpu, &ray_buffer, &hit_buffer, n)
    })
    .expect("submit")
    .expect("record");
    let got: Vec<GpuHit> = ctx.read_back(&hit_buffer).expect("read back");
    let a = compare(&rays, &got, &trace_cpu(&cpu, &rays));
    assert_agrees("recorded into caller buffers", &a);
    // The one-shot path answers the same, record for record.
    assert_eq!(got, tracer.trace_rays(&ctx, &gpu, &rays).expect("trace"));
    // Buffers one record short are refused before anything is recorded.
    let err = ctx
        .submit_and_wait("test trace, short buffer", |cmd| {
            tracer.record_rays(cmd, &gpu, &ray_buffer, &hit_buffer, n + 1)
        })
        .expect("submit")
        .expect_err("too small");
    assert!(
        err.to_string().contains("too few for 1001 records")
            && err.to_string().contains("test rays"),
        "{err}"
    );
    drop((ray_buffer, hit_buffer, gpu, tracer));
    assert_clean(ctx);
}

pub fn masks_select_instances<T: HardwareTracer>() {
    let (ctx, tracer) = setup::<T>();
    let wall = Arc::new(plane());
    // Four walls facing +z one behind the other, with one mask bit each.
    let masks = [0x01, 0x02, 0x10, 0x80];
    let instances: Vec<InstanceDesc> = masks
        .iter()
        .enumerate()
        .map(|(k, &m)| {
            let t = Affine3A::from_translation(Vec3::new(0.0, 0.0, -(k as f32)))
                * Affine3A::from_rotation_x(std::f32::consts::FRAC_PI_2)
                * Affine3A::from_scale(Vec3::splat(4.0));
            inst(&wall, t, m)
        })
        .collect();
    let gpu = GpuScene::new(&ctx, &instances).expect("gpu scene");
    let cpu = CpuScene::new(instances.clone());
    let ray_masks = [
        0u32,
        0x01,
        0x02,
        0x12,
        0x80,
        0xff,
        0x100,
        0xffff_ff00,
        u32::MAX,
        0x90,
    ];
    let mut rng = Pcg32::new(3, 1);
    let rays: Vec<GpuRay> = (0..2000)
        .map(|i| {
            let origin = Vec3::new(rng.next_f32() * 2.0 - 1.0, rng.next_f32() * 2.0 - 1.0, 1.0);
            let mut ray = Ray::new(
                origin,
                Vec3::new(0.0, 0.0, -1.0) + random_dir(&mut rng) * 0.2,
            );
            ray.mask = ray_masks[i % ray_masks.len()];
            GpuRay::closest(&ray)
        })
        .collect();
    let (got, want, a) = both(&ctx, &tracer, &gpu, &cpu, &rays);
    assert_agrees_exactly("masks", &a);
    // The first wall the mask lets through is the one hit; masks beyond 8 bits see nothing.
    for (r, h) in rays.iter().zip(&got) {
        let first = masks.iter().position(|&m| m & r.mask != 0);
        match first {
            None => assert!(h.is_miss(), "mask {:#x} hit {h:?}", r.mask),
            Some(k) => assert_eq!(h.instance, k as u32, "mask {:#x}", r.mask),
        }
    }
    assert!(hits(&want) > 1000);
    // A mask of more than 8 bits is refused with a message naming the instance.
    let mut wide = instances;
    wide[2].mask = 0x100;
    match GpuScene::new(&ctx, &wide) {
        Err(GpuError::Invalid(text)) => assert!(text.contains("instance 2"), "{text}"),
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("a 9-bit mask was accepted"),
    }
    drop((gpu, tracer));
    assert_clean(ctx);
}

pub fn update_transforms_moves_hits<T: HardwareTracer>() {
    let (ctx, tracer) = setup::<T>();
    let instances = instanced_scene();
    let mut gpu = GpuScene::new(&ctx, &instances).expect("gpu scene");
    let mut cpu = CpuScene::new(instances.clone());
    let rays = rays_at(6, 3000, Vec3::new(0.0, 0.5, 0.0), 6.0, 2.5);
    let (before, _, a) = both(&ctx, &tracer, &gpu, &cpu, &rays);
    assert_agrees("before moving", &a);
    // Two frames of motion: every object but the floor moves and turns.
    for frame in 1..=2 {
        let moved: Vec<Affine3A> = instances
            .iter()
            .enumerate()
            .map(|(i, inst)| {
                if i == 0 {
                    inst.transform
                } else {
                    Affine3A::from_translation(Vec3::new(0.4, 0.3, -0.5) * frame as f32)
                        * Affine3A::from_rotation_y(0.6 * frame as f32)
                        * inst.transform
                }
            })
            .collect();
        gpu.update_transforms(&ctx, &moved).expect("gpu update");
        cpu.update_transforms(&moved).expect("cpu update");
        assert_eq!(gpu.transforms(), moved.as_slice());
        let (after, _, a) = both(&ctx, &tracer, &gpu, &cpu, &rays);
        assert_agrees_exactly(&format!("after moving, frame {frame}"), &a);
        let changed = before.iter().zip(&after).filter(|(b, a)| b != a).count();
        assert!(changed > rays.len() / 10, "only {changed} hits moved");
    }
    // A rebuild recorded into the same command buffer as the trace is ordered before it.
    let back: Vec<Affine3A> = instances.iter().map(|i| i.transform).collect();
    gpu.write_transforms(&ctx, &back).expect("write transforms");
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
    let ray_buffer = ctx
        .create_buffer_with_data(&rays, usage, MemoryLocation::CpuToGpu, "test rays")
        .expect("rays");
    let hit_buffer = ctx
        .create_buffer(
            (rays.len() * std::mem::size_of::<GpuHit>()) as u64,
            usage,
            MemoryLocation::GpuToCpu,
            "test hits",
        )
        .expect("hits");
    ctx.submit_and_wait("rebuild and trace", |cmd| {
        gpu.record_rebuild(cmd);
        tracer.record_rays(cmd, &gpu, &ray_buffer, &hit_buffer, rays.len() as u32)
    })
    .expect("submit")
    .expect("record");
    let again: Vec<GpuHit> = ctx.read_back(&hit_buffer).expect("read back");
    assert_eq!(again, before, "the rebuilt scene answers as the original");
    // The wrong number of transforms is refused and changes nothing.
    let err = gpu
        .update_transforms(&ctx, &[Affine3A::IDENTITY])
        .expect_err("one transform for five instances");
    assert!(err.to_string().contains("5 instances"), "{err}");
    drop((ray_buffer, hit_buffer, gpu, tracer));
    assert_clean(ctx);
}

pub fn any_hit_agrees_with_closest_hit<T: HardwareTracer>() {
    let (ctx, tracer) = setup::<T>();
    let instances = instanced_scene();
    let gpu = GpuScene::new(&ctx, &instances).expect("gpu scene");
    let cpu = CpuScene::new(instances);
    let closest: Vec<GpuRay> = rays_at(10, 2000, Vec3::new(0.0, 0.5, 0.0), 6.0, 2.5)
        .into_iter()
        .map(|mut r| {
            (r.flags, r.t_max) = (0, f32::INFINITY);
            r
        })
        .collect();
    let mut rays = closest.clone();
    let mut rng = Pcg32::new(10, 2);
    for r in &closest {
        // Shadow-ray style: bounded intervals, some of which end before the first hit, and
        // unbounded ones.
        let mut bounded = *r;
        bounded.flags = RAY_FLAG_ANY_HIT;
        bounded.t_max = rng.next_f32() * 2.0;
        rays.push(bounded);
        let mut open = *r;
        open.flags = RAY_FLAG_ANY_HIT;
        rays.push(open);
    }
    let (got, want, a) = both(&ctx, &tracer, &gpu, &cpu, &rays);
    assert_agrees_exactly("any hit", &a);
    let n = closest.len();
    for k in 0..n {
        let (c, bounded, open) = (&got[k], &got[n + 2 * k], &got[n + 2 * k + 1]);
        // An unbounded any-hit ray hits exactly when the closest-hit ray does, somewhere at
        // or beyond the closest hit; a bounded one within its interval.
        assert_eq!(open.is_miss(), c.is_miss(), "ray {k}: {:?}", closest[k]);
        if !open.is_miss() {
            assert!(
                open.t >= c.t * (1.0 - T_RELATIVE),
                "ray {k}: {open:?} {c:?}"
            );
            assert!((open.instance as usize) < 5 && open.primitive != u32::MAX);
        }
        if !bounded.is_miss() {
            assert!(bounded.t < rays[n + 2 * k].t_max, "ray {k}: {bounded:?}");
        }
    }
    assert!(hits(&want[n..]) > n / 2);
    drop((gpu, tracer));
    assert_clean(ctx);
}
