//! Tests of the ray-query backend against the CPU oracle, on the machine's Vulkan device
//! (lavapipe in CI) with validation on: instanced meshes under translation, rotation and
//! non-uniform scale; an empty scene; masks; grazing rays and rays through and from the
//! vertices and edges of a grid; coordinates near 1e4 and 1e-3; moving objects. Each test
//! builds a `GpuScene` and a `CpuScene` from the same instances, traces the same rays with
//! both and checks `compare`'s agreement: the same instance and primitive on >= 99.9 % of
//! rays, `t` within 1e-4 relative where they agree, and the same misses. Each test ends with
//! no validation error and nothing left allocated.

use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::rng::Pcg32;
use caustics_core::scene::primitives::{cube, plane, sphere};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Context, GpuError, MemoryLocation, vk};
use caustics_trace::gpu_types::{Agreement, GpuHit, GpuRay, compare, trace_cpu};
use caustics_trace::vulkan::{GpuScene, RayQueryTracer};
use caustics_trace::{CpuScene, InstanceDesc, Ray};
use glam::{Affine3A, Quat, Vec3};

/// The bar of the issue: share of rays with the same instance and primitive.
const SAME_IDS: f64 = 0.999;
/// Largest relative difference of `t` where the ids agree.
const T_RELATIVE: f32 = 1e-4;

/// The tracer, or `None` on a device without ray queries, after checking that the error
/// names both extensions.
fn tracer(ctx: &Context) -> Option<RayQueryTracer> {
    match RayQueryTracer::new(ctx) {
        Ok(t) => Some(t),
        Err(e) => {
            let f = ctx.features();
            assert!(!(f.acceleration_structure && f.ray_query), "{e}");
            let text = e.to_string();
            assert!(
                text.contains("VK_KHR_ray_query") && text.contains("VK_KHR_acceleration_structure"),
                "{text}"
            );
            eprintln!("skipping: {text}");
            None
        }
    }
}

/// Traces `rays` with both backends and returns (gpu, cpu, agreement).
fn both(
    ctx: &Context,
    tracer: &RayQueryTracer,
    gpu: &GpuScene,
    cpu: &CpuScene,
    rays: &[GpuRay],
) -> (Vec<GpuHit>, Vec<GpuHit>, Agreement) {
    let got = tracer.trace(ctx, gpu, rays).expect("ray-query trace");
    assert_eq!(got.len(), rays.len());
    let want = trace_cpu(cpu, rays);
    let a = compare(rays, &got, &want);
    (got, want, a)
}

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

/// Largest barycentric difference where both hit the same primitive (closest-hit rays).
fn max_barycentric_error(rays: &[GpuRay], got: &[GpuHit], want: &[GpuHit]) -> f32 {
    let mut worst = 0.0f32;
    for ((r, g), w) in rays.iter().zip(got).zip(want) {
        if r.flags == 0 && !g.is_miss() && g.instance == w.instance && g.primitive == w.primitive {
            for k in 0..2 {
                worst = worst.max((g.barycentrics[k] - w.barycentrics[k]).abs());
            }
        }
    }
    worst
}

fn hits(hits: &[GpuHit]) -> usize {
    hits.iter().filter(|h| !h.is_miss()).count()
}

fn inst(mesh: &Arc<Mesh>, transform: Affine3A, mask: u32) -> InstanceDesc {
    InstanceDesc {
        mesh: mesh.clone(),
        transform,
        mask,
    }
}

fn random_dir(rng: &mut Pcg32) -> Vec3 {
    loop {
        let v = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.0 - 1.0;
        let l = v.length_squared();
        if l > 1e-4 && l <= 1.0 {
            return v / l.sqrt();
        }
    }
}

/// Rays from random points in a ball of `radius` about `centre` toward random points in a
/// ball of `target_radius` about the same centre; every eighth ray is an any-hit ray with a
/// bounded interval.
fn rays_at(seed: u64, n: usize, centre: Vec3, radius: f32, target_radius: f32) -> Vec<GpuRay> {
    let mut rng = Pcg32::new(seed, 7);
    (0..n)
        .map(|i| {
            let origin = centre + random_dir(&mut rng) * radius * (0.5 + 0.5 * rng.next_f32());
            let target = centre + random_dir(&mut rng) * target_radius * rng.next_f32();
            let mut ray = Ray::new(origin, target - origin);
            // Unnormalised directions of several lengths: t is in units of their length.
            ray.direction *= 0.5 + rng.next_f32();
            if i % 8 == 7 {
                ray.t_max = 0.3 + rng.next_f32();
                GpuRay::any(&ray)
            } else {
                GpuRay::closest(&ray)
            }
        })
        .collect()
}

fn instanced_scene() -> Vec<InstanceDesc> {
    let cube = Arc::new(cube());
    let ball = Arc::new(sphere(12));
    let floor = Arc::new(plane());
    vec![
        inst(
            &floor,
            Affine3A::from_scale_rotation_translation(
                Vec3::new(8.0, 1.0, 6.0),
                Quat::IDENTITY,
                Vec3::new(0.0, -1.0, 0.0),
            ),
            1,
        ),
        inst(
            &cube,
            Affine3A::from_scale_rotation_translation(
                Vec3::new(1.0, 2.0, 0.5),
                Quat::from_euler(glam::EulerRot::YXZ, 0.7, 0.3, -0.2),
                Vec3::new(-1.5, 0.0, 0.5),
            ),
            1,
        ),
        inst(
            &cube,
            Affine3A::from_scale_rotation_translation(
                Vec3::new(0.3, 0.3, 2.5),
                Quat::from_rotation_x(1.1),
                Vec3::new(1.5, 0.5, -1.0),
            ),
            1,
        ),
        inst(
            &ball,
            Affine3A::from_scale_rotation_translation(
                Vec3::new(0.8, 1.3, 0.6),
                Quat::from_rotation_z(0.4),
                Vec3::new(0.5, 0.2, 1.5),
            ),
            1,
        ),
        // A mirroring transform (negative determinant): still double-sided, same ids.
        inst(
            &ball,
            Affine3A::from_scale_rotation_translation(
                Vec3::new(-0.5, 0.5, 0.5),
                Quat::IDENTITY,
                Vec3::new(-0.5, 1.5, -1.5),
            ),
            1,
        ),
    ]
}

#[test]
fn instanced_meshes_match_the_oracle() {
    let ctx = validated_context();
    let Some(tracer) = tracer(&ctx) else {
        return assert_clean(ctx);
    };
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
    assert_eq!(a.hit_miss_mismatches, 0, "{a:?}");
    assert_agrees("instanced meshes", &a);
    let bary = max_barycentric_error(&rays, &got, &want);
    eprintln!("instanced meshes: max barycentric difference {bary:.2e}");
    assert!(bary < 1e-3, "barycentrics differ by {bary}");
    drop((gpu, tracer));
    assert_clean(ctx);
}

#[test]
fn empty_scene_misses_everything() {
    let ctx = validated_context();
    let Some(tracer) = tracer(&ctx) else {
        return assert_clean(ctx);
    };
    let gpu = GpuScene::new(&ctx, &[]).expect("empty gpu scene");
    assert_eq!((gpu.instance_count(), gpu.mesh_count()), (0, 0));
    let rays = rays_at(2, 256, Vec3::ZERO, 3.0, 1.0);
    let got = tracer.trace(&ctx, &gpu, &rays).expect("trace");
    assert!(got.iter().all(|h| *h == GpuHit::MISS), "{:?}", &got[..4]);
    assert!(tracer.trace(&ctx, &gpu, &[]).expect("no rays").is_empty());
    drop((gpu, tracer));
    assert_clean(ctx);
}

#[test]
fn record_into_caller_buffers() {
    let ctx = validated_context();
    let Some(tracer) = tracer(&ctx) else {
        return assert_clean(ctx);
    };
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
        tracer.record(cmd, &gpu, &ray_buffer, &hit_buffer, n)
    })
    .expect("submit")
    .expect("record");
    let got: Vec<GpuHit> = ctx.read_back(&hit_buffer).expect("read back");
    let a = compare(&rays, &got, &trace_cpu(&cpu, &rays));
    assert_agrees("recorded into caller buffers", &a);
    // Buffers one record short are refused before anything is recorded.
    let err = ctx
        .submit_and_wait("test trace, short buffer", |cmd| {
            tracer.record(cmd, &gpu, &ray_buffer, &hit_buffer, n + 1)
        })
        .expect("submit")
        .expect_err("too small");
    assert!(
        err.to_string().contains("too few for 1001 records"),
        "{err}"
    );
    drop((ray_buffer, hit_buffer, gpu, tracer));
    assert_clean(ctx);
}

#[test]
fn masks_select_instances() {
    let ctx = validated_context();
    let Some(tracer) = tracer(&ctx) else {
        return assert_clean(ctx);
    };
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
    assert_eq!(a.hit_miss_mismatches, 0, "{a:?}");
    assert_agrees("masks", &a);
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

/// A `cells` x `cells` grid of unit quads in the xz plane at y = 0, two triangles each,
/// sharing vertices.
fn grid(cells: u32) -> Mesh {
    let n = cells + 1;
    let mut positions = Vec::new();
    for j in 0..n {
        for i in 0..n {
            positions.push(Vec3::new(i as f32, 0.0, j as f32));
        }
    }
    let mut indices = Vec::new();
    for j in 0..cells {
        for i in 0..cells {
            let a = j * n + i;
            let (b, c, d) = (a + 1, a + n + 1, a + n);
            indices.extend_from_slice(&[a, c, b, a, d, c]);
        }
    }
    Mesh::new("grid", positions, None, Some(indices)).expect("grid mesh")
}

/// Whether a mismatch is a tie on a shared edge or vertex: both hit the same instance at the
/// same `t`, the two triangles share a vertex, and each backend's barycentrics put the point
/// on the boundary of its own triangle. Watertight tests must report such a ray on one of
/// the triangles, but which one is up to the implementation.
fn is_edge_tie(mesh: &Mesh, g: &GpuHit, w: &GpuHit) -> bool {
    let on_boundary = |h: &GpuHit| {
        let [u, v] = h.barycentrics;
        u.min(v).min(1.0 - u - v) < 1e-4
    };
    let tri = |p: u32| &mesh.indices[3 * p as usize..3 * p as usize + 3];
    !g.is_miss()
        && g.instance == w.instance
        && (g.t - w.t).abs() <= T_RELATIVE * w.t.abs()
        && tri(g.primitive)
            .iter()
            .any(|k| tri(w.primitive).contains(k))
        && on_boundary(g)
        && on_boundary(w)
}

#[test]
fn grid_vertices_edges_and_grazing_rays() {
    let ctx = validated_context();
    let Some(tracer) = tracer(&ctx) else {
        return assert_clean(ctx);
    };
    let cells = 8;
    let mesh = Arc::new(grid(cells));
    let transform = Affine3A::from_translation(Vec3::new(-4.0, 0.0, -4.0));
    let instances = vec![inst(&mesh, transform, 1)];
    let gpu = GpuScene::new(&ctx, &instances).expect("gpu scene");
    let cpu = CpuScene::new(instances);
    let mut rng = Pcg32::new(4, 2);
    let mut rays = Vec::new();
    // Straight down and slanted through every vertex and every edge midpoint (axis edges and
    // diagonals), from above and below.
    for j in 0..=2 * cells {
        for i in 0..=2 * cells {
            let p = Vec3::new(i as f32 * 0.5 - 4.0, 0.0, j as f32 * 0.5 - 4.0);
            for dir in [
                Vec3::NEG_Y,
                Vec3::new(0.3, -1.0, 0.2),
                Vec3::new(-0.25, 1.0, 0.5),
            ] {
                rays.push(GpuRay::closest(&Ray::new(p - 2.0 * dir, dir)));
            }
            // Rays leaving the surface from its vertices and edges: the interval is
            // exclusive, so they must not hit the surface at t = 0.
            for dir in [Vec3::Y, Vec3::new(0.5, -1.0, 0.1)] {
                rays.push(GpuRay::closest(&Ray::new(p, dir)));
            }
        }
    }
    // Grazing rays: a few milliradians above or below the plane, from outside the grid.
    for _ in 0..1500 {
        let angle = (rng.next_f32() * 2.0 - 1.0) * 3e-3;
        let heading = rng.next_f32() * std::f32::consts::TAU;
        let dir = Vec3::new(heading.cos(), angle, heading.sin());
        let target = Vec3::new(rng.next_f32() * 8.0 - 4.0, 0.0, rng.next_f32() * 8.0 - 4.0);
        let dist = 2.0 + 4.0 * rng.next_f32();
        rays.push(GpuRay::closest(&Ray::new(target - dist * dir, dir)));
    }
    let (got, want, a) = both(&ctx, &tracer, &gpu, &cpu, &rays);
    let ties = got
        .iter()
        .zip(&want)
        .filter(|(g, w)| (g.instance, g.primitive) != (w.instance, w.primitive))
        .filter(|(g, w)| is_edge_tie(&mesh, g, w))
        .count();
    // A point exactly on the outline of an open mesh lies on an edge that no other triangle
    // shares; whether such a point counts is each implementation's edge rule (lavapipe's is
    // half-open, the oracle's closed), so a hit/miss difference there is explained.
    let on_outline = |r: &GpuRay, h: &GpuHit| {
        let p = Vec3::from(r.origin) + h.t * Vec3::from(r.direction);
        !h.is_miss() && (p.x.abs() - 4.0).abs().min((p.z.abs() - 4.0).abs()) < 1e-5
    };
    let mut outline = 0;
    for ((r, g), w) in rays.iter().zip(&got).zip(&want) {
        if g.is_miss() != w.is_miss() {
            assert!(
                on_outline(r, g) || on_outline(r, w),
                "hit/miss mismatch inside the grid: {r:?}\n  gpu {g:?}\n  cpu {w:?}"
            );
            outline += 1;
        }
    }
    eprintln!(
        "grid: {} id mismatches, of which {ties} shared-edge ties and {outline} hit/miss on \
         the open outline",
        a.rays - a.same_ids
    );
    // Ties and outline points are explained above, so they count as agreement.
    let explained = Agreement {
        same_ids: a.same_ids + ties + outline,
        hit_miss_mismatches: 0,
        ..a
    };
    eprintln!(
        "grid raw: same ids {:.4} %, max t rel err {:.2e}",
        100.0 * a.fraction_same_ids(),
        a.max_t_relative_error
    );
    assert_agrees("grid, ties and outline explained", &explained);
    // Rays leaving the surface upward from it never hit it.
    for (r, h) in rays.iter().zip(&got) {
        if r.origin[1] == 0.0 && r.direction[1] > 0.0 {
            assert!(h.is_miss(), "a ray leaving the surface hit it: {r:?} {h:?}");
        }
    }
    drop((gpu, tracer));
    assert_clean(ctx);
}

#[test]
fn large_and_small_coordinates() {
    let ctx = validated_context();
    let Some(tracer) = tracer(&ctx) else {
        return assert_clean(ctx);
    };
    let cube = Arc::new(cube());
    let ball = Arc::new(sphere(10));
    for (what, centre, scale) in [
        (
            "far from the origin (1e4)",
            Vec3::new(1.0e4, 2.0e3, -1.0e4),
            1.0f32,
        ),
        ("tiny (1e-3)", Vec3::new(1.0e-3, -2.0e-3, 0.5e-3), 1.0e-3),
    ] {
        let instances = vec![
            inst(
                &cube,
                Affine3A::from_scale_rotation_translation(
                    Vec3::new(1.0, 0.5, 2.0) * scale,
                    Quat::from_rotation_y(0.5),
                    centre,
                ),
                1,
            ),
            inst(
                &ball,
                Affine3A::from_scale_rotation_translation(
                    Vec3::splat(0.7 * scale),
                    Quat::IDENTITY,
                    centre + Vec3::new(1.5, 0.0, 0.0) * scale,
                ),
                1,
            ),
        ];
        let gpu = GpuScene::new(&ctx, &instances).expect("gpu scene");
        let cpu = CpuScene::new(instances);
        let rays = rays_at(5, 2000, centre, 5.0 * scale, 2.0 * scale);
        let (_, want, a) = both(&ctx, &tracer, &gpu, &cpu, &rays);
        assert!(hits(&want) > 500, "{what}: too few hits");
        assert_eq!(a.hit_miss_mismatches, 0, "{what}: {a:?}");
        assert_agrees(what, &a);
    }
    drop(tracer);
    assert_clean(ctx);
}

#[test]
fn update_transforms_moves_hits() {
    let ctx = validated_context();
    let Some(tracer) = tracer(&ctx) else {
        return assert_clean(ctx);
    };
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
        assert_eq!(a.hit_miss_mismatches, 0, "frame {frame}: {a:?}");
        assert_agrees(&format!("after moving, frame {frame}"), &a);
        let changed = before.iter().zip(&after).filter(|(b, a)| b != a).count();
        assert!(changed > rays.len() / 10, "only {changed} hits moved");
    }
    // The wrong number of transforms is refused and changes nothing.
    let err = gpu
        .update_transforms(&ctx, &[Affine3A::IDENTITY])
        .expect_err("one transform for five instances");
    assert!(err.to_string().contains("5 instances"), "{err}");
    drop((gpu, tracer));
    assert_clean(ctx);
}

#[test]
fn degenerate_rays_and_transforms() {
    let ctx = validated_context();
    let Some(tracer) = tracer(&ctx) else {
        return assert_clean(ctx);
    };
    let cube = Arc::new(cube());
    let instances = vec![
        inst(&cube, Affine3A::IDENTITY, 1),
        // Not invertible: never hit, as on the CPU.
        inst(
            &cube,
            Affine3A::from_scale(Vec3::new(1.0, 0.0, 1.0))
                * Affine3A::from_translation(Vec3::X * 3.0),
            1,
        ),
    ];
    let gpu = GpuScene::new(&ctx, &instances).expect("gpu scene");
    let cpu = CpuScene::new(instances);
    let base = Ray::new(Vec3::new(0.1, 0.2, 3.0), Vec3::NEG_Z);
    let with = |f: &dyn Fn(&mut Ray)| {
        let mut r = base;
        f(&mut r);
        GpuRay::closest(&r)
    };
    let rays = vec![
        with(&|_| {}),
        with(&|r| r.direction = Vec3::ZERO),
        with(&|r| r.origin.x = f32::NAN),
        with(&|r| r.direction.y = f32::INFINITY),
        with(&|r| r.t_max = f32::NAN),
        with(&|r| (r.t_min, r.t_max) = (3.0, 3.0)),
        // The front face is at t = 2.5: an exclusive bound there misses it and finds the back.
        with(&|r| r.t_min = 2.5),
        with(&|r| r.t_max = 2.5),
        // A negative t_min finds the face behind the origin.
        with(&|r| {
            r.origin.z = 0.0;
            r.t_min = -1.0
        }),
        // Through the collapsed instance.
        with(&|r| r.origin = Vec3::new(3.0, 0.0, 3.0)),
    ];
    let (got, want, a) = both(&ctx, &tracer, &gpu, &cpu, &rays);
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        eprintln!("ray {k}: gpu {g:?} cpu {w:?}");
    }
    assert_eq!(a.same_ids, rays.len(), "{a:?}");
    assert!(a.max_t_relative_error <= T_RELATIVE, "{a:?}");
    assert!((got[0].t - 2.5).abs() < 1e-5);
    assert!(got[1..6].iter().all(GpuHit::is_miss));
    assert!((got[6].t - 3.5).abs() < 1e-5, "{:?}", got[6]);
    assert!(got[7].is_miss());
    assert!((got[8].t + 0.5).abs() < 1e-5, "{:?}", got[8]);
    assert!(got[9].is_miss());
    drop((gpu, tracer));
    assert_clean(ctx);
}
