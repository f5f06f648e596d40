//! Tests of the compute-bvh backend against the CPU oracle on the machine's Vulkan device
//! (lavapipe in CI), with validation on. Every test traces a few thousand rays through
//! `ComputeBvhTracer` and `trace_cpu` on scenes built from the same instances and requires,
//! via `compare`: the same instance and primitive on at least 99.9 % of rays, no ray that
//! one backend hits and the other misses, and `t` within 1e-4 relative; it ends with no
//! validation error and no leaked buffer.

use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::rng::Pcg32;
use caustics_core::scene::primitives::{cube, plane, sphere};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Context, ContextOptions, MemoryLocation, vk};
use caustics_trace::compute_bvh::{ComputeBvhError, ComputeBvhScene, ComputeBvhTracer};
use caustics_trace::gpu_types::{Agreement, GpuHit, GpuRay, RAY_FLAG_ANY_HIT, compare, trace_cpu};
use caustics_trace::{CpuScene, InstanceDesc, Ray};
use glam::{Affine3A, Quat, Vec3};

/// Traces `rays` on both backends; returns the agreement, the GPU hits and the oracle's.
fn run(
    ctx: &Context,
    tracer: &ComputeBvhTracer,
    instances: &[InstanceDesc],
    rays: &[GpuRay],
) -> (Agreement, Vec<GpuHit>, Vec<GpuHit>) {
    let scene = ComputeBvhScene::new(ctx, instances).expect("gpu scene");
    let got = tracer.trace(ctx, &scene, rays).expect("trace");
    let want = trace_cpu(&CpuScene::new(instances.to_vec()), rays);
    (compare(rays, &got, &want), got, want)
}

/// The acceptance bar of the backend, plus barycentrics close where the ids agree.
fn assert_agrees(name: &str, rays: &[GpuRay], got: &[GpuHit], want: &[GpuHit]) -> Agreement {
    let a = compare(rays, got, want);
    let mut max_bary = 0.0f64;
    for ((r, g), w) in rays.iter().zip(got).zip(want) {
        if r.flags & RAY_FLAG_ANY_HIT == 0
            && !g.is_miss()
            && (g.instance, g.primitive) == (w.instance, w.primitive)
        {
            for k in 0..2 {
                max_bary = max_bary.max(f64::from((g.barycentrics[k] - w.barycentrics[k]).abs()));
            }
        }
    }
    let hits = want.iter().filter(|h| !h.is_miss()).count();
    if std::env::var_os("CB_DEBUG").is_some() {
        for ((r, g), w) in rays.iter().zip(got).zip(want) {
            if r.flags & RAY_FLAG_ANY_HIT == 0
                && (g.instance, g.primitive) != (w.instance, w.primitive)
            {
                eprintln!("{r:?}\n  gpu {g:?}\n  cpu {w:?}");
            }
        }
    }
    eprintln!(
        "{name}: {} rays, {hits} oracle hits, same ids {:.5}, hit/miss mismatches {}, max t rel err {:.3e}, max barycentric diff {max_bary:.3e}",
        a.rays,
        a.fraction_same_ids(),
        a.hit_miss_mismatches,
        a.max_t_relative_error
    );
    assert!(a.fraction_same_ids() >= 0.999, "{name}: {a:?}");
    assert_eq!(a.hit_miss_mismatches, 0, "{name}: {a:?}");
    assert!(a.max_t_relative_error <= 1e-4, "{name}: {a:?}");
    assert!(
        max_bary <= 1e-4,
        "{name}: barycentrics differ by {max_bary}"
    );
    a
}

fn instance(mesh: &Arc<Mesh>, transform: Affine3A, mask: u32) -> InstanceDesc {
    InstanceDesc {
        mesh: mesh.clone(),
        transform,
        mask,
    }
}

/// A grid of `n` x `n` quads over [-1, 1]^2 in the xz plane; corners at multiples of 2/n
/// are exact in f32 for powers of two.
fn grid(n: u32) -> Mesh {
    let mut positions = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            positions.push(Vec3::new(
                -1.0 + 2.0 * i as f32 / n as f32,
                0.0,
                -1.0 + 2.0 * j as f32 / n as f32,
            ));
        }
    }
    let mut indices = Vec::new();
    let v = |i: u32, j: u32| j * (n + 1) + i;
    for j in 0..n {
        for i in 0..n {
            indices.extend([v(i, j), v(i, j + 1), v(i + 1, j + 1)]);
            indices.extend([v(i, j), v(i + 1, j + 1), v(i + 1, j)]);
        }
    }
    Mesh::new("grid", positions, None, Some(indices)).unwrap()
}

fn random_unit(rng: &mut Pcg32) -> Vec3 {
    loop {
        let v = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.0 - 1.0;
        let l = v.length_squared();
        if l > 1e-4 && l <= 1.0 {
            return v / l.sqrt();
        }
    }
}

/// `count` rays from random points in a box of half-size `spread` about `center` toward
/// random points within `target` of it, with unnormalised directions.
fn rays_at(seed: u64, count: usize, center: Vec3, spread: f32, target: f32) -> Vec<GpuRay> {
    let mut rng = Pcg32::new(seed, 7);
    (0..count)
        .map(|_| {
            let o = center + random_unit(&mut rng) * spread * (0.5 + rng.next_f32());
            let t = center + random_unit(&mut rng) * target * rng.next_f32();
            GpuRay::closest(&Ray::new(o, (t - o) * (0.5 + rng.next_f32())))
        })
        .collect()
}

/// Several meshes, shared between instances, under translation, rotation, non-uniform
/// scale and a mirror.
fn showcase() -> Vec<InstanceDesc> {
    let cube = Arc::new(cube());
    let ball = Arc::new(sphere(12));
    let floor = Arc::new(plane());
    vec![
        instance(&floor, Affine3A::from_scale(Vec3::new(8.0, 1.0, 8.0)), 1),
        // Lifted off the floor: coincident faces would make the winner a coin toss.
        instance(
            &cube,
            Affine3A::from_translation(Vec3::new(1.0, 0.55, 0.0)),
            1,
        ),
        instance(
            &cube,
            Affine3A::from_scale_rotation_translation(
                Vec3::new(0.5, 2.0, 1.5),
                Quat::from_euler(glam::EulerRot::XYZ, 0.3, 0.9, -0.4),
                Vec3::new(-1.5, 1.0, 1.0),
            ),
            1,
        ),
        instance(
            &ball,
            Affine3A::from_scale_rotation_translation(
                Vec3::new(0.7, 0.4, 1.1),
                Quat::from_rotation_z(0.7),
                Vec3::new(0.5, 1.2, -1.5),
            ),
            1,
        ),
        // A mirror (negative determinant).
        instance(
            &ball,
            Affine3A::from_scale_rotation_translation(
                Vec3::new(-0.5, 0.5, 0.5),
                Quat::IDENTITY,
                Vec3::new(-1.0, 0.6, -1.0),
            ),
            1,
        ),
    ]
}

#[test]
fn instanced_meshes_match_the_oracle() {
    let ctx = validated_context();
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    let instances = showcase();
    let rays = rays_at(1, 4000, Vec3::new(0.0, 1.0, 0.0), 4.0, 2.5);
    let (_, got, want) = run(&ctx, &tracer, &instances, &rays);
    let a = assert_agrees("instanced", &rays, &got, &want);
    assert!(want.iter().filter(|h| !h.is_miss()).count() > 2000);
    // Every instance is hit by some ray, so transforms are exercised, not just the floor.
    for i in 0..instances.len() as u32 {
        assert!(
            got.iter().any(|h| h.instance == i),
            "instance {i} never hit"
        );
    }
    assert_eq!(a.rays, rays.len());
    drop(tracer);
    assert_clean(ctx);
}

#[test]
fn empty_and_unhittable_scenes_miss() {
    let ctx = validated_context();
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    let rays = rays_at(2, 500, Vec3::ZERO, 3.0, 1.0);
    let empty = ComputeBvhScene::new(&ctx, &[]).expect("empty scene");
    let hits = tracer.trace(&ctx, &empty, &rays).expect("trace");
    assert!(hits.iter().all(|h| *h == GpuHit::MISS));
    // Zero-area triangles only, and a cube squashed flat (not invertible): nothing to hit.
    let sliver = Arc::new(
        Mesh::new(
            "sliver",
            vec![Vec3::ZERO, Vec3::X, Vec3::X * 2.0, Vec3::Y],
            None,
            Some(vec![0, 1, 2, 3, 3, 3]),
        )
        .unwrap(),
    );
    let instances = [
        instance(&sliver, Affine3A::IDENTITY, 1),
        instance(
            &Arc::new(cube()),
            Affine3A::from_scale(Vec3::new(1.0, 0.0, 1.0)),
            1,
        ),
    ];
    let (_, got, want) = run(&ctx, &tracer, &instances, &rays);
    assert!(got.iter().all(|h| *h == GpuHit::MISS));
    assert_agrees("unhittable", &rays, &got, &want);
    assert!(tracer.trace(&ctx, &empty, &[]).expect("no rays").is_empty());
    drop((tracer, empty));
    assert_clean(ctx);
}

#[test]
fn masks_select_instances() {
    let ctx = validated_context();
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    let mut instances = showcase();
    for (i, inst) in instances.iter_mut().enumerate() {
        inst.mask = 1 << (i % 3);
    }
    let mut rays = rays_at(3, 3000, Vec3::new(0.0, 1.0, 0.0), 4.0, 2.5);
    for (i, r) in rays.iter_mut().enumerate() {
        r.mask = [0, 1, 2, 4, 3, 6, u32::MAX, 0x10][i % 8];
    }
    let (_, got, want) = run(&ctx, &tracer, &instances, &rays);
    assert_agrees("masks", &rays, &got, &want);
    for (r, h) in rays.iter().zip(&got) {
        if !h.is_miss() {
            assert_ne!(r.mask & instances[h.instance as usize].mask, 0);
        }
        if r.mask & 7 == 0 {
            assert!(h.is_miss());
        }
    }
    drop(tracer);
    assert_clean(ctx);
}

#[test]
fn grazing_vertex_edge_and_inside_rays() {
    let ctx = validated_context();
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    let n = 8;
    let floor = Arc::new(grid(n));
    let ball = Arc::new(sphere(10));
    let boxy = Arc::new(cube());
    let instances = [
        instance(&floor, Affine3A::IDENTITY, 1),
        instance(
            &ball,
            Affine3A::from_translation(Vec3::new(0.0, 2.0, 0.0)),
            1,
        ),
        instance(
            &boxy,
            Affine3A::from_rotation_translation(
                Quat::from_rotation_y(0.5),
                Vec3::new(0.0, -2.0, 0.0),
            ),
            1,
        ),
    ];
    let mut rng = Pcg32::new(4, 1);
    let mut rays = Vec::new();
    let step = 2.0 / n as f32;
    // Through every grid vertex and edge midpoint from above, at random slants: a
    // watertight test never lets these through.
    let mut through = Vec::new();
    for j in 0..=2 * n {
        for i in 0..=2 * n {
            let p = Vec3::new(
                -1.0 + 0.5 * step * i as f32,
                0.0,
                -1.0 + 0.5 * step * j as f32,
            );
            let d = Vec3::new(rng.next_f32() - 0.5, -1.0, rng.next_f32() - 0.5);
            // On the border the rounded origin may put the ray just outside the grid.
            if (1..2 * n).contains(&i) && (1..2 * n).contains(&j) {
                through.push(rays.len());
            }
            rays.push(GpuRay::closest(&Ray::new(p - d * 1.5, d)));
        }
    }
    // Starting exactly on vertices and edges, leaving up and down.
    for j in 0..=2 * n {
        for i in 0..=2 * n {
            let p = Vec3::new(
                -1.0 + 0.5 * step * i as f32,
                0.0,
                -1.0 + 0.5 * step * j as f32,
            );
            for sign in [1.0, -1.0] {
                let d = Vec3::new(rng.next_f32() - 0.5, sign, rng.next_f32() - 0.5);
                rays.push(GpuRay::closest(&Ray::new(p, d)));
            }
        }
    }
    // Grazing: in the plane (miss), and at tiny angles to it.
    for k in 0..400 {
        let o = Vec3::new(-3.0, 0.0, rng.next_f32() * 1.8 - 0.9);
        let dy = [0.0, 1e-7, -1e-7, 1e-4, -1e-4][k % 5];
        let d = Vec3::new(1.0, dy, rng.next_f32() * 0.2 - 0.1);
        rays.push(GpuRay::closest(&Ray::new(
            o + Vec3::new(0.0, -dy * 2.0, 0.0),
            d,
        )));
    }
    // From inside the closed sphere and box: every one must hit.
    let mut inside = Vec::new();
    for k in 0..1000 {
        let c = if k % 2 == 0 {
            Vec3::new(0.0, 2.0, 0.0)
        } else {
            Vec3::new(0.0, -2.0, 0.0)
        };
        let o = c + random_unit(&mut rng) * 0.3 * rng.next_f32();
        inside.push(rays.len());
        rays.push(GpuRay::closest(&Ray::new(o, random_unit(&mut rng))));
    }
    let (_, got, want) = run(&ctx, &tracer, &instances, &rays);
    assert_agrees("grazing/vertex/edge/inside", &rays, &got, &want);
    for &k in through.iter().chain(&inside) {
        assert!(!got[k].is_miss(), "ray {k} slipped through: {:?}", rays[k]);
    }
    drop(tracer);
    assert_clean(ctx);
}

#[test]
fn large_and_small_coordinates() {
    let ctx = validated_context();
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    let ball = Arc::new(sphere(12));
    let far = Vec3::new(1.0e4, -2.0e3, 1.0e4);
    let far_scene = [
        instance(&ball, Affine3A::from_translation(far), 1),
        instance(
            &Arc::new(cube()),
            Affine3A::from_scale_rotation_translation(
                Vec3::splat(2.0),
                Quat::from_rotation_x(0.4),
                far + Vec3::new(3.0, 0.0, 0.0),
            ),
            1,
        ),
    ];
    let rays = rays_at(5, 2000, far + Vec3::new(1.5, 0.0, 0.0), 6.0, 3.0);
    let (_, got, want) = run(&ctx, &tracer, &far_scene, &rays);
    assert_agrees("near 1e4", &rays, &got, &want);
    assert!(want.iter().filter(|h| !h.is_miss()).count() > 300);
    let tiny = [instance(
        &ball,
        Affine3A::from_scale_rotation_translation(
            Vec3::splat(1e-3),
            Quat::from_rotation_y(0.3),
            Vec3::new(1e-3, 2e-3, 0.0),
        ),
        1,
    )];
    let rays = rays_at(6, 2000, Vec3::new(1e-3, 2e-3, 0.0), 4e-3, 1.2e-3);
    let (_, got, want) = run(&ctx, &tracer, &tiny, &rays);
    assert_agrees("near 1e-3", &rays, &got, &want);
    assert!(want.iter().filter(|h| !h.is_miss()).count() > 300);
    drop(tracer);
    assert_clean(ctx);
}

#[test]
fn degenerate_triangles_are_skipped() {
    let ctx = validated_context();
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    // A grid with degenerate triangles woven in: repeated corners and collinear corners.
    let g = grid(4);
    let mut positions: Vec<Vec3> = (0..25)
        .map(|k| {
            let (i, j) = (k % 5, k / 5);
            Vec3::new(-1.0 + 0.5 * i as f32, 0.0, -1.0 + 0.5 * j as f32)
        })
        .collect();
    positions.push(Vec3::new(0.25, 0.0, -1.0));
    let mut indices = Vec::new();
    for t in 0..g.triangle_count() {
        indices.extend([0u32, 1, 26 - 1]); // collinear: (-1,-1), (-0.5,-1), (0.25,-1)
        let [a, b, c] = g.triangle(t);
        let find = |p: Vec3| positions.iter().position(|q| *q == p).unwrap() as u32;
        indices.extend([find(a), find(b), find(c)]);
        indices.extend([find(a), find(a), find(c)]);
    }
    let mesh = Arc::new(Mesh::new("degenerate grid", positions, None, Some(indices)).unwrap());
    let instances = [instance(&mesh, Affine3A::from_rotation_x(0.2), 1)];
    let rays = rays_at(7, 2000, Vec3::ZERO, 2.5, 1.2);
    let (_, got, want) = run(&ctx, &tracer, &instances, &rays);
    assert_agrees("degenerate", &rays, &got, &want);
    assert!(
        got.iter()
            .filter(|h| !h.is_miss())
            .all(|h| h.primitive % 3 == 1),
        "a degenerate triangle was hit"
    );
    assert!(got.iter().filter(|h| !h.is_miss()).count() > 300);
    drop(tracer);
    assert_clean(ctx);
}

#[test]
fn update_transforms_moves_hits() {
    let ctx = validated_context();
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    let mut instances = showcase();
    let mut gpu = ComputeBvhScene::new(&ctx, &instances).expect("gpu scene");
    let mut cpu = CpuScene::new(instances.clone());
    let rays = rays_at(8, 2000, Vec3::new(0.0, 1.0, 0.0), 4.0, 2.5);
    let before = tracer.trace(&ctx, &gpu, &rays).expect("trace");
    assert_agrees("before update", &rays, &before, &trace_cpu(&cpu, &rays));

    // Lift the floor out of the way, move the sphere, squash one cube flat (unhittable).
    let mut transforms: Vec<Affine3A> = instances.iter().map(|i| i.transform).collect();
    transforms[0] = Affine3A::from_translation(Vec3::new(0.0, 40.0, 0.0)) * transforms[0];
    transforms[3] = Affine3A::from_translation(Vec3::new(0.5, -0.8, 0.3)) * transforms[3];
    transforms[1] = Affine3A::from_scale(Vec3::new(1.0, 0.0, 1.0));
    gpu.update_transforms(&ctx, &transforms).expect("update");
    cpu.update_transforms(&transforms).unwrap();
    for (inst, t) in instances.iter_mut().zip(&transforms) {
        inst.transform = *t;
    }
    let after = tracer.trace(&ctx, &gpu, &rays).expect("trace");
    assert_agrees("after update", &rays, &after, &trace_cpu(&cpu, &rays));
    let changed = before.iter().zip(&after).filter(|(b, a)| b != a).count();
    assert!(changed > 200, "only {changed} hits changed");
    assert!(after.iter().all(|h| h.instance != 1));
    // A scene built from scratch with the new transforms answers the same.
    let rebuilt = ComputeBvhScene::new(&ctx, &instances).expect("rebuilt");
    assert_eq!(tracer.trace(&ctx, &rebuilt, &rays).expect("trace"), after);
    // A wrong number of transforms is an error and changes nothing.
    let e = gpu.update_transforms(&ctx, &transforms[..2]).unwrap_err();
    assert!(matches!(e, ComputeBvhError::Trace(_)), "{e}");
    assert_eq!(tracer.trace(&ctx, &gpu, &rays).expect("trace"), after);
    drop((tracer, gpu, rebuilt));
    assert_clean(ctx);
}

#[test]
fn any_hit_agrees_with_closest_hit() {
    let ctx = validated_context();
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    let instances = showcase();
    let closest = rays_at(9, 2000, Vec3::new(0.0, 1.0, 0.0), 4.0, 2.5);
    let mut rays = closest.clone();
    let mut rng = Pcg32::new(9, 2);
    for r in &closest {
        // Shadow-ray style: bounded intervals, some of which end before the first hit.
        let mut a = *r;
        a.flags = RAY_FLAG_ANY_HIT;
        a.t_max = rng.next_f32() * 2.0;
        rays.push(a);
        let mut b = *r;
        b.flags = RAY_FLAG_ANY_HIT;
        rays.push(b);
    }
    let (_, got, want) = run(&ctx, &tracer, &instances, &rays);
    assert_agrees("any hit", &rays, &got, &want);
    for (k, r) in closest.iter().enumerate() {
        let any = &got[closest.len() + 2 * k + 1];
        assert_eq!(any.is_miss(), got[k].is_miss(), "ray {k}: {r:?}");
        if !any.is_miss() {
            assert!(any.t >= got[k].t && any.t < r.t_max);
        }
    }
    drop(tracer);
    assert_clean(ctx);
}

#[test]
fn record_into_caller_buffers() {
    let ctx = validated_context();
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    let instances = showcase();
    let scene = ComputeBvhScene::new(&ctx, &instances).expect("scene");
    let rays = rays_at(10, 1000, Vec3::new(0.0, 1.0, 0.0), 4.0, 2.5);
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
    let ray_buffer = ctx
        .create_buffer_with_data(&rays, usage, MemoryLocation::CpuToGpu, "test rays")
        .unwrap();
    let hit_buffer = ctx
        .create_buffer(1000 * 32, usage, MemoryLocation::GpuToCpu, "test hits")
        .unwrap();
    ctx.submit_and_wait("record test", |cmd| {
        tracer.record(cmd, &scene, &ray_buffer, &hit_buffer, 1000)
    })
    .unwrap()
    .unwrap();
    let got: Vec<GpuHit> = ctx.read_back(&hit_buffer).unwrap();
    assert_eq!(got, tracer.trace(&ctx, &scene, &rays).unwrap());
    let e = ctx
        .submit_and_wait("too many rays", |cmd| {
            tracer.record(cmd, &scene, &ray_buffer, &hit_buffer, 1001)
        })
        .unwrap()
        .unwrap_err();
    assert!(matches!(e, ComputeBvhError::BufferTooSmall { .. }), "{e}");
    assert!(e.to_string().contains("test rays"), "{e}");
    drop((tracer, scene, ray_buffer, hit_buffer));
    assert_clean(ctx);
}

/// Throughput on a water-sized scene: a 256 x 256 grid (131k triangles) and a few spheres,
/// with incoherent rays. `CB_THROUGHPUT_RAYS` sets the ray count (default 4096, which keeps
/// lavapipe quick); timing runs set it and run without validation, which would distort the
/// timing. The oracle checks the first 4096 rays in any case.
#[test]
fn throughput() {
    let count: usize = std::env::var("CB_THROUGHPUT_RAYS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(4096);
    let ctx = Context::new(&ContextOptions {
        validation: std::env::var_os("CB_THROUGHPUT_RAYS").is_none(),
        ..Default::default()
    })
    .expect("context");
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    let water = Arc::new(grid(256));
    let ball = Arc::new(sphere(64));
    let mut instances = vec![instance(
        &water,
        Affine3A::from_scale(Vec3::new(8.0, 1.0, 8.0)),
        1,
    )];
    for k in 0..6 {
        let a = k as f32;
        instances.push(instance(
            &ball,
            Affine3A::from_translation(Vec3::new(3.0 * a.cos(), -1.5, 3.0 * a.sin())),
            2,
        ));
    }
    let scene = ComputeBvhScene::new(&ctx, &instances).expect("scene");
    let mut rays = rays_at(11, count, Vec3::ZERO, 6.0, 6.0);
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
    let mut timer = ctx
        .create_timer("compute-bvh throughput", 4)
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
                count as u64 * 32,
                usage,
                MemoryLocation::GpuOnly,
                "throughput hits",
            )
            .expect("hits");
        let n = count as u32;
        ctx.submit_and_wait("throughput", |cmd| {
            timer.reset(cmd);
            // A warm-up dispatch, then the timed one.
            tracer.record(cmd, &scene, &ray_buffer, &hit_buffer, n)?;
            let barrier = vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::SHADER_WRITE)
                .dst_access_mask(vk::AccessFlags::SHADER_WRITE);
            unsafe {
                ctx.device().cmd_pipeline_barrier(
                    cmd,
                    vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::DependencyFlags::empty(),
                    &[barrier],
                    &[],
                    &[],
                )
            };
            timer.begin(cmd, "trace");
            let r = tracer.record(cmd, &scene, &ray_buffer, &hit_buffer, n);
            timer.end(cmd);
            r
        })
        .expect("submit")
        .expect("record");
        let ms = timer.results().expect("timestamps")[0].milliseconds;
        let got: Vec<GpuHit> = ctx.read_back(&hit_buffer).expect("read back");
        let check = count.min(4096);
        let cpu = CpuScene::new(instances.clone());
        let want = trace_cpu(&cpu, &rays[..check]);
        let name = if any {
            "throughput any hit"
        } else {
            "throughput closest"
        };
        assert_agrees(name, &rays[..check], &got[..check], &want);
        report.push(format!(
            "{name}: {count} rays in {ms:.3} ms = {:.1} Mrays/s on {}",
            count as f64 / ms / 1e3,
            ctx.device_info().name
        ));
    }
    eprintln!("{}\nscene {:?}", report.join("\n"), scene.stats());
    drop((tracer, scene, timer));
    assert_clean(ctx);
}
