//! Deforming meshes on the GPU backends, against the CPU oracle, on the machine's Vulkan
//! device (lavapipe in CI) with validation on. A displaced grid (a water surface: same
//! topology, new heights every frame) deforms over several frames next to static and moving
//! objects; after every `update_mesh_positions` the ray-query backend (BLAS refit with
//! `mode = UPDATE`) and the compute-bvh backend (host refit of its BVH) trace the same rays
//! as a `CpuScene` given the same positions, and must agree: the same instance and primitive
//! on >= 99.9 % of rays, `t` within 1e-4 relative, and hits that follow the surface. A
//! triangle that starts with zero area and gains one is hit after the update on every
//! backend. Bad updates (index out of range, static mesh, wrong vertex count, NaN) are
//! refused with a message. Each test ends with no validation error and nothing left
//! allocated.

use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::rng::Pcg32;
use caustics_core::scene::primitives::{cube, sphere};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Context, MemoryLocation, vk};
use caustics_trace::compute_bvh::{ComputeBvhError, ComputeBvhScene, ComputeBvhTracer};
use caustics_trace::gpu_types::{Agreement, GpuHit, GpuRay, compare, trace_cpu};
use caustics_trace::vulkan::{GpuScene, RayQueryTracer};
use caustics_trace::{CpuScene, InstanceDesc, Ray, SceneOptions, TraceError, mesh_indices};
use glam::{Affine3A, Quat, Vec3};

/// The bar of the issue: share of rays with the same instance and primitive.
const SAME_IDS: f64 = 0.999;
/// Largest relative difference of `t` where the ids agree.
const T_RELATIVE: f32 = 1e-4;
/// Quads per side of the water grid.
const CELLS: u32 = 48;
/// Where the pool sits: away from the world origin, so the GPU scene's origin shift is used.
const POOL: Vec3 = Vec3::new(120.0, 4.0, -80.0);

fn assert_agrees(what: &str, a: &Agreement) {
    eprintln!(
        "{what}: {} rays, same ids {:.4} %, hit/miss mismatches {}, max t rel err {:.2e}",
        a.rays,
        100.0 * a.fraction_same_ids(),
        a.hit_miss_mismatches,
        a.max_t_relative_error
    );
    assert!(
        a.fraction_same_ids() >= SAME_IDS,
        "{what}: same ids on only {:.4} % of rays: {a:?}",
        100.0 * a.fraction_same_ids()
    );
    assert!(
        a.max_t_relative_error <= T_RELATIVE,
        "{what}: t differs by {:.3e} relative: {a:?}",
        a.max_t_relative_error
    );
}

/// The height of the water at frame `frame`: two travelling waves, amplitude about 0.25.
fn height(frame: u32, x: f32, z: f32) -> f32 {
    let t = 0.7 * frame as f32;
    0.15 * (2.3 * x + 1.1 * z + t).sin() + 0.1 * (3.7 * z - 0.6 * x - 1.3 * t).cos()
}

/// The water grid's positions at `frame`: `CELLS` x `CELLS` quads over [-4, 4]^2.
fn water_positions(frame: u32) -> Vec<Vec3> {
    let n = CELLS + 1;
    let mut positions = Vec::with_capacity((n * n) as usize);
    for j in 0..n {
        for i in 0..n {
            let x = 8.0 * i as f32 / CELLS as f32 - 4.0;
            let z = 8.0 * j as f32 / CELLS as f32 - 4.0;
            positions.push(Vec3::new(x, height(frame, x, z), z));
        }
    }
    positions
}

/// The water grid at `frame`, triangles wound so the normal points up.
fn water(frame: u32) -> Mesh {
    let n = CELLS + 1;
    let mut indices = Vec::new();
    for j in 0..CELLS {
        for i in 0..CELLS {
            let a = j * n + i;
            let (b, c, d) = (a + 1, a + n + 1, a + n);
            indices.extend_from_slice(&[a, c, b, a, d, c]);
        }
    }
    Mesh::new("water", water_positions(frame), None, Some(indices)).expect("water mesh")
}

fn inst(mesh: &Arc<Mesh>, transform: Affine3A, mask: u32) -> InstanceDesc {
    InstanceDesc {
        mesh: mesh.clone(),
        transform,
        mask,
    }
}

/// A pool: the deforming water (mesh 0, mask 1) with a tilted, scaled second instance of the
/// same mesh (a neighbouring pool), a floor and a box under the water (mask 2) and a ball
/// floating in it (mask 2), which moves in the tests that move things.
fn pool() -> Vec<InstanceDesc> {
    let water = Arc::new(water(0));
    let cube = Arc::new(cube());
    let ball = Arc::new(sphere(16));
    let at = |p: Vec3| Affine3A::from_translation(POOL + p);
    vec![
        inst(&water, at(Vec3::ZERO), 1),
        inst(
            &cube,
            at(Vec3::new(0.0, -2.5, 0.0)) * Affine3A::from_scale(Vec3::new(4.0, 0.1, 4.0)),
            2,
        ),
        inst(
            &cube,
            at(Vec3::new(1.0, -1.8, -0.5))
                * Affine3A::from_rotation_y(0.6)
                * Affine3A::from_scale(Vec3::splat(0.6)),
            2,
        ),
        inst(&ball, ball_at(0), 2),
        inst(
            &water,
            at(Vec3::new(9.0, 0.5, 0.0))
                * Affine3A::from_rotation_z(0.2)
                * Affine3A::from_scale(Vec3::new(0.5, 1.5, 0.5)),
            1,
        ),
    ]
}

/// The floating ball's transform at `frame`.
fn ball_at(frame: u32) -> Affine3A {
    let f = frame as f32;
    Affine3A::from_scale_rotation_translation(
        Vec3::splat(0.5),
        Quat::from_rotation_y(0.4 * f),
        POOL + Vec3::new(-1.5 + 0.3 * f, 0.1 * f.sin(), 1.0),
    )
}

/// Rays over both pools: sun rays straight down at random points (most hit the water, mask
/// 1), refracted-like rays from just under the water down to the floor (mask 2), random rays
/// through the volume (every mask), every eighth an any-hit ray.
fn rays(seed: u64, n: usize) -> Vec<GpuRay> {
    let mut rng = Pcg32::new(seed, 3);
    let mut f = move || rng.next_f32();
    (0..n)
        .map(|i| {
            let p = Vec3::new(9.5 * f() - 4.75, 0.0, 8.0 * f() - 4.0);
            let mut ray = match i % 3 {
                0 => {
                    let x = if i % 6 == 0 { p.x } else { p.x * 0.4 + 9.0 };
                    Ray {
                        mask: 1,
                        ..Ray::new(POOL + Vec3::new(x, 3.0, p.z), Vec3::new(0.05, -1.0, 0.02))
                    }
                }
                1 => Ray {
                    mask: 2,
                    ..Ray::new(
                        POOL + Vec3::new(p.x, -0.3, p.z),
                        Vec3::new(f() - 0.5, -2.0, f() - 0.5),
                    )
                },
                _ => {
                    let target = POOL + Vec3::new(8.0 * f() - 4.0, -2.0 * f(), 8.0 * f() - 4.0);
                    let origin = POOL + Vec3::new(10.0 * f() - 5.0, 3.0, 10.0 * f() - 5.0);
                    Ray::new(origin, target - origin)
                }
            };
            if i % 8 == 7 {
                ray.t_max = 2.0 + 3.0 * f();
                GpuRay::any(&ray)
            } else {
                GpuRay::closest(&ray)
            }
        })
        .collect()
}

/// Checks that the water hits of down rays (every sixth ray: straight onto pool 0) lie on
/// the surface of `frame`.
fn assert_on_surface(rays: &[GpuRay], hits: &[GpuHit], frame: u32) {
    let mut checked = 0;
    for (r, h) in rays.iter().zip(hits).step_by(6) {
        if h.is_miss() || h.instance != 0 || r.flags != 0 {
            continue;
        }
        let p = Vec3::from(r.origin) + h.t * Vec3::from(r.direction) - POOL;
        // Linear interpolation of the wave over a 1/6 m cell stays within about 2e-2 of it.
        assert!(
            (p.y - height(frame, p.x, p.z)).abs() < 3e-2,
            "frame {frame}: hit at {p} is off the surface {}",
            height(frame, p.x, p.z)
        );
        checked += 1;
    }
    assert!(checked > 100, "only {checked} water hits checked");
}

/// The ray-query tracer, or `None` (after checking the message) on a device without ray
/// queries.
fn ray_query_tracer(ctx: &Context) -> Option<RayQueryTracer> {
    match RayQueryTracer::new(ctx) {
        Ok(t) => Some(t),
        Err(e) => {
            let f = ctx.features();
            assert!(!(f.acceleration_structure && f.ray_query), "{e}");
            assert!(e.to_string().contains("VK_KHR_ray_query"), "{e}");
            eprintln!("skipping: {e}");
            None
        }
    }
}

#[test]
fn ray_query_follows_a_deforming_mesh() {
    let ctx = validated_context();
    let Some(tracer) = ray_query_tracer(&ctx) else {
        return assert_clean(ctx);
    };
    let instances = pool();
    assert_eq!(mesh_indices(&instances), vec![0, 1, 1, 2, 0]);
    let options = SceneOptions::deformable([0]);
    let mut gpu = GpuScene::with_options(&ctx, &instances, &options).expect("gpu scene");
    let mut cpu = CpuScene::with_options(instances.clone(), &options).expect("cpu scene");
    assert!(gpu.is_deformable(0) && !gpu.is_deformable(1));
    let rays = rays(1, 6000);
    let mut previous = tracer.trace(&ctx, &gpu, &rays).expect("trace");
    assert_agrees(
        "frame 0",
        &compare(&rays, &previous, &trace_cpu(&cpu, &rays)),
    );
    // Frames 1..=3 through the one-shot call.
    for frame in 1..=3 {
        let positions = water_positions(frame);
        gpu.update_mesh_positions(&ctx, 0, &positions)
            .expect("gpu update");
        cpu.update_mesh_positions(0, &positions)
            .expect("cpu update");
        let got = tracer.trace(&ctx, &gpu, &rays).expect("trace");
        let a = compare(&rays, &got, &trace_cpu(&cpu, &rays));
        assert_agrees(&format!("frame {frame}"), &a);
        assert_on_surface(&rays, &got, frame);
        let changed = got.iter().zip(&previous).filter(|(a, b)| a != b).count();
        assert!(
            changed > rays.len() / 4,
            "frame {frame}: only {changed} hits moved"
        );
        previous = got;
    }
    // Frames 4 and 5 as a renderer records them: new positions and a moving ball written on
    // the host, then refit, TLAS rebuild and trace in one command buffer of the caller.
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
    let ray_buffer = ctx
        .create_buffer_with_data(&rays, usage, MemoryLocation::GpuOnly, "deforming rays")
        .expect("rays");
    let hit_buffer = ctx
        .create_buffer(
            (rays.len() * size_of::<GpuHit>()) as u64,
            usage,
            MemoryLocation::GpuOnly,
            "deforming hits",
        )
        .expect("hits");
    for frame in 4..=5 {
        let positions = water_positions(frame);
        let mut transforms = gpu.transforms().to_vec();
        transforms[3] = ball_at(frame);
        gpu.write_mesh_positions(&ctx, 0, &positions)
            .expect("write positions");
        gpu.write_transforms(&ctx, &transforms)
            .expect("write transforms");
        ctx.submit_and_wait("deforming frame", |cmd| {
            gpu.record_mesh_refit(cmd, 0)?;
            gpu.record_rebuild(cmd);
            tracer.record(cmd, &gpu, &ray_buffer, &hit_buffer, rays.len() as u32)
        })
        .expect("submit")
        .expect("record");
        cpu.update_mesh_positions(0, &positions)
            .expect("cpu update");
        cpu.update_transforms(&transforms).expect("cpu move");
        let got: Vec<GpuHit> = ctx.read_back(&hit_buffer).expect("read back");
        let a = compare(&rays, &got, &trace_cpu(&cpu, &rays));
        assert_agrees(&format!("recorded frame {frame}"), &a);
        assert_on_surface(&rays, &got, frame);
    }
    // Refits are refused for static meshes before anything is recorded.
    let err = ctx
        .submit_and_wait("refit a static mesh", |cmd| gpu.record_mesh_refit(cmd, 1))
        .expect("submit")
        .expect_err("static mesh");
    assert!(err.to_string().contains("not built deformable"), "{err}");
    drop((ray_buffer, hit_buffer, gpu, tracer));
    assert_clean(ctx);
}

#[test]
fn compute_bvh_follows_a_deforming_mesh() {
    let ctx = validated_context();
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    let instances = pool();
    let options = SceneOptions::deformable([0]);
    let mut gpu = ComputeBvhScene::with_options(&ctx, &instances, &options).expect("gpu scene");
    let mut cpu = CpuScene::with_options(instances.clone(), &options).expect("cpu scene");
    assert_eq!(
        (gpu.mesh_count(), gpu.instance_meshes()),
        (3, &[0, 1, 1, 2, 0][..])
    );
    let rays = rays(2, 6000);
    let mut previous = tracer.trace(&ctx, &gpu, &rays).expect("trace");
    assert_agrees(
        "frame 0",
        &compare(&rays, &previous, &trace_cpu(&cpu, &rays)),
    );
    for frame in 1..=4 {
        let positions = water_positions(frame);
        gpu.update_mesh_positions(&ctx, 0, &positions)
            .expect("gpu update");
        cpu.update_mesh_positions(0, &positions)
            .expect("cpu update");
        if frame % 2 == 0 {
            // Moving an object between deformations rebuilds the instance level from the
            // refitted mesh bounds.
            let mut transforms = cpu
                .instances()
                .iter()
                .map(|i| i.transform)
                .collect::<Vec<_>>();
            transforms[3] = ball_at(frame);
            gpu.update_transforms(&ctx, &transforms).expect("gpu move");
            cpu.update_transforms(&transforms).expect("cpu move");
        }
        let got = tracer.trace(&ctx, &gpu, &rays).expect("trace");
        let a = compare(&rays, &got, &trace_cpu(&cpu, &rays));
        assert_agrees(&format!("frame {frame}"), &a);
        // The same tree refitted the same way as the oracle's: no ray differs in hit or miss.
        assert_eq!(a.hit_miss_mismatches, 0, "frame {frame}: {a:?}");
        assert_on_surface(&rays, &got, frame);
        let changed = got.iter().zip(&previous).filter(|(a, b)| a != b).count();
        assert!(
            changed > rays.len() / 4,
            "frame {frame}: only {changed} hits moved"
        );
        previous = got;
    }
    drop((gpu, tracer));
    assert_clean(ctx);
}

#[test]
fn bad_updates_are_refused() {
    let ctx = validated_context();
    let instances = pool();
    let options = SceneOptions::deformable([0]);
    let good = water_positions(1);
    let mut short = good.clone();
    short.pop();
    let mut nan = good.clone();
    nan[17].x = f32::NAN;

    // The compute-bvh scene: the CPU scene's errors, wrapped.
    let mut cb = ComputeBvhScene::with_options(&ctx, &instances, &options).expect("scene");
    let trace_err = |r: Result<(), ComputeBvhError>| match r {
        Err(ComputeBvhError::Trace(e)) => e,
        Err(e) => panic!("wrong error: {e}"),
        Ok(()) => panic!("accepted"),
    };
    assert_eq!(
        trace_err(cb.update_mesh_positions(&ctx, 3, &good)),
        TraceError::MeshIndex { index: 3, count: 3 }
    );
    assert!(matches!(
        trace_err(cb.update_mesh_positions(&ctx, 1, &good)),
        TraceError::NotDeformable { index: 1, .. }
    ));
    assert!(matches!(
        trace_err(cb.update_mesh_positions(&ctx, 0, &short)),
        TraceError::VertexCount {
            expected: 2401,
            got: 2400,
            ..
        }
    ));
    assert!(matches!(
        trace_err(cb.update_mesh_positions(&ctx, 0, &nan)),
        TraceError::NonFinitePosition { vertex: 17, .. }
    ));
    match ComputeBvhScene::with_options(&ctx, &instances, &SceneOptions::deformable([5])) {
        Err(ComputeBvhError::Trace(TraceError::DeformableIndex { index: 5, count: 3 })) => {}
        Err(e) => panic!("wrong error: {e}"),
        Ok(_) => panic!("an out-of-range deformable mesh was accepted"),
    }
    // A refused update changed nothing: the scene still traces frame 0's water.
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    let cpu = CpuScene::new(instances.clone());
    let rays = rays(3, 1200);
    let got = tracer.trace(&ctx, &cb, &rays).expect("trace");
    assert_agrees(
        "after refusals",
        &compare(&rays, &got, &trace_cpu(&cpu, &rays)),
    );
    drop((cb, tracer));

    // The GPU scene, where the device has acceleration structures.
    if ctx.features().acceleration_structure {
        let mut gpu = GpuScene::with_options(&ctx, &instances, &options).expect("gpu scene");
        for (mesh, positions, needle) in [
            (3, &good, "mesh index 3"),
            (1, &good, "not built deformable"),
            (0, &short, "2400 positions"),
            (0, &nan, "non-finite position for vertex 17"),
        ] {
            let err = gpu
                .update_mesh_positions(&ctx, mesh, positions)
                .expect_err("bad update");
            assert!(err.to_string().contains(needle), "{err}");
        }
        let err = GpuScene::with_options(&ctx, &instances, &SceneOptions::deformable([3]))
            .err()
            .expect("out-of-range deformable mesh");
        assert!(err.to_string().contains("names mesh 3"), "{err}");
        drop(gpu);
    } else {
        eprintln!("skipping the GPU-scene part: no VK_KHR_acceleration_structure");
    }
    assert_clean(ctx);
}

#[test]
fn triangles_that_gain_area_are_hit() {
    let ctx = validated_context();
    // Triangle 1 starts collapsed to a point; after the update it covers (3..4, 0..1).
    let start = vec![
        Vec3::ZERO,
        Vec3::X,
        Vec3::Y,
        Vec3::new(3.0, 0.0, 0.0),
        Vec3::new(3.0, 0.0, 0.0),
        Vec3::new(3.0, 0.0, 0.0),
    ];
    let mut grown = start.clone();
    grown[4] = Vec3::new(4.0, 0.0, 0.0);
    grown[5] = Vec3::new(3.0, 1.0, 0.0);
    let mesh = Arc::new(Mesh::new("collapsed", start, None, None).expect("mesh"));
    let instances = vec![inst(&mesh, Affine3A::from_translation(POOL), 1)];
    let options = SceneOptions::deformable([0]);
    let rays: Vec<GpuRay> = [0.2f32, 3.2]
        .iter()
        .map(|&x| GpuRay::closest(&Ray::new(POOL + Vec3::new(x, 0.2, 1.0), Vec3::NEG_Z)))
        .collect();
    let ids = |hits: &[GpuHit]| hits.iter().map(|h| h.primitive).collect::<Vec<_>>();
    let mut cpu = CpuScene::with_options(instances.clone(), &options).expect("cpu");
    assert_eq!(ids(&trace_cpu(&cpu, &rays)), [0, u32::MAX]);
    cpu.update_mesh_positions(0, &grown).expect("cpu update");
    assert_eq!(ids(&trace_cpu(&cpu, &rays)), [0, 1]);

    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    let mut cb = ComputeBvhScene::with_options(&ctx, &instances, &options).expect("scene");
    assert_eq!(
        ids(&tracer.trace(&ctx, &cb, &rays).expect("trace")),
        [0, u32::MAX]
    );
    cb.update_mesh_positions(&ctx, 0, &grown).expect("update");
    assert_eq!(ids(&tracer.trace(&ctx, &cb, &rays).expect("trace")), [0, 1]);
    drop((cb, tracer));

    if let Some(tracer) = ray_query_tracer(&ctx) {
        let mut gpu = GpuScene::with_options(&ctx, &instances, &options).expect("gpu scene");
        assert_eq!(
            ids(&tracer.trace(&ctx, &gpu, &rays).expect("trace")),
            [0, u32::MAX]
        );
        gpu.update_mesh_positions(&ctx, 0, &grown).expect("update");
        let hits = tracer.trace(&ctx, &gpu, &rays).expect("trace");
        assert_eq!(ids(&hits), [0, 1]);
        assert!((hits[1].t - 1.0).abs() < 1e-6, "{hits:?}");
        drop((gpu, tracer));
    }
    assert_clean(ctx);
}
