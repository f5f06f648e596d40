//! Coordinates near 1e4 and 1e-3, and degenerate rays, transforms and triangles.

use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::scene::primitives::{cube, sphere};
use caustics_gpu::testing::assert_clean;
use caustics_trace::gpu_types::{GpuHit, GpuRay};
use caustics_trace::vulkan::GpuScene;
use caustics_trace::{CpuScene, Ray};
use glam::{Affine3A, Quat, Vec3};

use super::scenes::{inst, rays_at};
use super::{HardwareTracer, T_RELATIVE, assert_agrees_exactly, both, hits, setup};

pub fn large_and_small_coordinates<T: HardwareTracer>() {
    let (ctx, tracer) = setup::<T>();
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
        assert_agrees_exactly(what, &a);
    }
    drop(tracer);
    assert_clean(ctx);
}

pub fn degenerate_rays_and_transforms<T: HardwareTracer>() {
    let (ctx, tracer) = setup::<T>();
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

pub fn degenerate_triangles_are_never_hit<T: HardwareTracer>() {
    let (ctx, tracer) = setup::<T>();
    // A 4 x 4 grid over [-1, 1]^2 with two zero-area triangles woven in after each real one:
    // one with collinear corners, one with a repeated corner. Triangle 3k + 1 is real.
    let mut positions: Vec<Vec3> = (0..25)
        .map(|k| {
            Vec3::new(
                -1.0 + 0.5 * (k % 5) as f32,
                0.0,
                -1.0 + 0.5 * (k / 5) as f32,
            )
        })
        .collect();
    positions.push(Vec3::new(0.25, 0.0, -1.0));
    let v = |i: u32, j: u32| j * 5 + i;
    let mut indices = Vec::new();
    for j in 0..4 {
        for i in 0..4 {
            for real in [
                [v(i, j), v(i, j + 1), v(i + 1, j + 1)],
                [v(i, j), v(i + 1, j + 1), v(i + 1, j)],
            ] {
                // Collinear: (-1, -1), (-0.5, -1), (0.25, -1).
                indices.extend([0u32, 1, 25]);
                indices.extend(real);
                indices.extend([real[0], real[0], real[2]]);
            }
        }
    }
    let mesh = Arc::new(Mesh::new("degenerate grid", positions, None, Some(indices)).unwrap());
    let instances = vec![inst(&mesh, Affine3A::from_rotation_x(0.2), 1)];
    let gpu = GpuScene::new(&ctx, &instances).expect("gpu scene");
    let cpu = CpuScene::new(instances);
    let rays = rays_at(9, 2000, Vec3::ZERO, 2.5, 1.2);
    let (got, _, a) = both(&ctx, &tracer, &gpu, &cpu, &rays);
    assert_agrees_exactly("degenerate triangles", &a);
    assert!(
        got.iter()
            .filter(|h| !h.is_miss())
            .all(|h| h.primitive % 3 == 1),
        "a degenerate triangle was hit"
    );
    assert!(hits(&got) > 300, "too few hits to test: {}", hits(&got));
    drop((gpu, tracer));
    assert_clean(ctx);
}
