//! Rays through and from a grid's vertices and edges, grazing rays, and rays from inside closed
//! meshes: other triangles or misses only where shared edges, vertices or outlines explain them.

use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::rng::Pcg32;
use caustics_core::scene::primitives::{cube, sphere};
use caustics_gpu::testing::assert_clean;
use caustics_trace::gpu_types::{Agreement, GpuHit, GpuRay, compare};
use caustics_trace::vulkan::GpuScene;
use caustics_trace::{CpuScene, Ray};
use glam::{Affine3A, Quat, Vec3};

use super::scenes::{grid, inst, random_dir};
use super::{HardwareTracer, T_RELATIVE, assert_agrees, assert_agrees_exactly, both, setup};

/// Whether a mismatch is a tie on a shared edge or vertex: both hit the same instance at the
/// same `t`, the two triangles share a corner position (to 1e-5 relative: the cube repeats
/// positions under different indices, and the sphere's seam repeats them rounded apart), and
/// each backend's barycentrics put the point on the boundary of its own triangle. Watertight
/// tests must report such a ray on one of the triangles, but which one is up to the
/// implementation.
fn is_edge_tie(mesh: &Mesh, g: &GpuHit, w: &GpuHit) -> bool {
    let on_boundary = |h: &GpuHit| {
        let [u, v] = h.barycentrics;
        u.min(v).min(1.0 - u - v) < 1e-4
    };
    let corners = |p: u32| {
        mesh.indices[3 * p as usize..3 * p as usize + 3]
            .iter()
            .map(|&k| mesh.positions[k as usize])
            .collect::<Vec<Vec3>>()
    };
    !g.is_miss()
        && g.instance == w.instance
        && (g.t - w.t).abs() <= T_RELATIVE * w.t.abs()
        && corners(g.primitive).iter().any(|p| {
            corners(w.primitive)
                .iter()
                .any(|q| p.distance(*q) <= 1e-5 * q.length().max(1.0))
        })
        && on_boundary(g)
        && on_boundary(w)
}

pub fn grid_vertices_edges_and_grazing_rays<T: HardwareTracer>() {
    let (ctx, tracer) = setup::<T>();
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

/// Whether a hit lies on a corner of its triangle: two of its three barycentrics vanish.
fn on_vertex(h: &GpuHit) -> bool {
    let [u, v] = h.barycentrics;
    [u, v, 1.0 - u - v]
        .iter()
        .filter(|b| b.abs() < 1e-4)
        .count()
        >= 2
}

pub fn rays_from_inside_closed_meshes_hit<T: HardwareTracer>() {
    let (ctx, tracer) = setup::<T>();
    let ball = Arc::new(sphere(10));
    let boxy = Arc::new(cube());
    let centres = [Vec3::new(0.0, 2.0, 0.0), Vec3::new(0.0, -2.0, 0.0)];
    let turn = Quat::from_rotation_y(0.5);
    let instances = vec![
        inst(&ball, Affine3A::from_translation(centres[0]), 1),
        inst(
            &boxy,
            Affine3A::from_rotation_translation(turn, centres[1]),
            1,
        ),
    ];
    let gpu = GpuScene::new(&ctx, &instances).expect("gpu scene");
    let cpu = CpuScene::new(instances);
    let mut rng = Pcg32::new(8, 3);
    // From random points inside the closed sphere and box, in every direction: a watertight
    // test never lets one out, whichever shared edge it crosses.
    let random = 2000;
    let mut rays: Vec<GpuRay> = (0..random)
        .map(|k| {
            let o = centres[k % 2] + random_dir(&mut rng) * 0.3 * rng.next_f32();
            GpuRay::closest(&Ray::new(o, random_dir(&mut rng)))
        })
        .collect();
    // From the centres straight at the cube's corners, edge midpoints and face centres and
    // at the sphere's vertices, where several triangles meet.
    for k in 0..27 {
        let d = Vec3::new((k % 3) as f32, ((k / 3) % 3) as f32, (k / 9) as f32) - 1.0;
        if d != Vec3::ZERO {
            rays.push(GpuRay::closest(&Ray::new(centres[1], turn * d)));
        }
    }
    for p in &ball.positions {
        rays.push(GpuRay::closest(&Ray::new(centres[0], *p)));
    }
    let (got, want, _) = both(&ctx, &tracer, &gpu, &cpu, &rays);
    let a = compare(&rays[..random], &got[..random], &want[..random]);
    assert_agrees_exactly("random rays from inside closed meshes", &a);
    for (r, h) in rays.iter().zip(&got).take(random) {
        assert!(!h.is_miss(), "a ray escaped a closed mesh: {r:?}");
    }
    // The aimed rays meet shared edges and vertices exactly, so which triangle reports them
    // is each implementation's tie rule: a different triangle at the same point is a tie.
    // A vertex where triangles of rounded float corners meet is where lavapipe's test is not
    // watertight: a few rays aimed exactly at sphere vertices pass between the triangles
    // (the oracle's and compute-bvh's watertight tests let none out). Such escapes are
    // reported, allowed only at vertices, and bounded.
    let meshes = [&ball, &boxy];
    let (mut ties, mut escapes) = (0, Vec::new());
    for k in random..rays.len() {
        let (r, g, w) = (&rays[k], &got[k], &want[k]);
        assert!(!w.is_miss(), "the oracle let ray {k} out: {r:?}");
        if (g.instance, g.primitive) == (w.instance, w.primitive) {
            continue;
        }
        if g.is_miss() {
            assert!(
                on_vertex(w),
                "ray {k} escaped away from a vertex: {r:?}\n  cpu {w:?}"
            );
            escapes.push(k);
        } else {
            let mesh = meshes[w.instance as usize];
            assert!(
                is_edge_tie(mesh, g, w),
                "ray {k}: not a tie: {r:?}\n  gpu {g:?}\n  cpu {w:?}"
            );
            ties += 1;
        }
    }
    let aimed = rays.len() - random;
    eprintln!(
        "{aimed} rays aimed at shared edges and vertices: {ties} ties, {} escaped at a vertex \
         (rays {escapes:?})",
        escapes.len()
    );
    assert!(
        escapes.len() * 20 <= aimed,
        "{} of {aimed} aimed rays escaped",
        escapes.len()
    );
    drop((gpu, tracer));
    assert_clean(ctx);
}
