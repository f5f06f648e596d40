//! The test cases the two hardware trace backends share (`tests/ray_query.rs`,
//! `tests/rt_pipeline.rs`), run on the machine's Vulkan device (lavapipe in CI) with
//! validation on: instanced meshes under translation, rotation, non-uniform scale and a
//! mirror; an empty scene; masks; rays through and from the vertices and edges of a grid and
//! grazing it; rays from inside closed meshes; coordinates near 1e4 and 1e-3; degenerate
//! rays, transforms and triangles; moving objects; any-hit against closest-hit; more rays
//! than one launch row holds; and a throughput measurement.
//!
//! Each case builds a `GpuScene` and a `CpuScene` from the same instances, traces the same
//! rays with the backend and the oracle and checks `compare`'s agreement: the same instance
//! and primitive on >= 99.9 % of rays, `t` within 1e-4 relative where they agree, and the
//! same misses. Each ends with no validation error and nothing left allocated.
//!
//! A backend plugs in through [`HardwareTracer`]; [`hardware_tracer_tests!`] expands to one
//! `#[test]` per case.

use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::rng::Pcg32;
use caustics_core::scene::primitives::{cube, plane, sphere};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Buffer, Context, ContextOptions, GpuError, MemoryLocation, Result, vk};
use caustics_trace::gpu_types::{Agreement, GpuHit, GpuRay, RAY_FLAG_ANY_HIT, compare, trace_cpu};
use caustics_trace::vulkan::GpuScene;
use caustics_trace::{CpuScene, InstanceDesc, Ray};
use glam::{Affine3A, Quat, Vec3};

/// The bar of the issue: share of rays with the same instance and primitive.
pub const SAME_IDS: f64 = 0.999;
/// Largest relative difference of `t` where the ids agree.
pub const T_RELATIVE: f32 = 1e-4;

/// What the shared cases need of a backend.
pub trait HardwareTracer: Sized {
    /// The backend's name in messages ("ray-query").
    const NAME: &'static str;
    /// The extensions the backend needs; its error on a device without them names them.
    const EXTENSIONS: [&'static str; 2];
    /// The pipeline stage whose shaders write the hits, for barriers between traces.
    const STAGE: vk::PipelineStageFlags;
    /// The environment variable that sets the throughput case's ray count (and turns
    /// validation off for timing).
    const THROUGHPUT_VARIABLE: &'static str;

    fn create(ctx: &Context) -> Result<Self>;
    fn trace_rays(&self, ctx: &Context, scene: &GpuScene, rays: &[GpuRay]) -> Result<Vec<GpuHit>>;
    fn record_rays(
        &self,
        cmd: vk::CommandBuffer,
        scene: &GpuScene,
        rays: &Buffer,
        hits: &Buffer,
        count: u32,
    ) -> Result<()>;
    /// Whether the device has what the backend needs.
    fn supported(ctx: &Context) -> bool;
}

/// One `#[test]` per shared case for backend `$t` (include this module with
/// `#[macro_use] mod common;`).
macro_rules! hardware_tracer_tests {
    ($t:ty) => {
        hardware_tracer_tests!(
            $t;
            instanced_meshes_match_the_oracle,
            empty_scene_misses_everything,
            record_into_caller_buffers,
            masks_select_instances,
            grid_vertices_edges_and_grazing_rays,
            rays_from_inside_closed_meshes_hit,
            large_and_small_coordinates,
            update_transforms_moves_hits,
            degenerate_rays_and_transforms,
            degenerate_triangles_are_never_hit,
            any_hit_agrees_with_closest_hit,
            more_rays_than_one_launch_row,
            throughput
        );
    };
    ($t:ty; $($case:ident),+) => {
        $(
            #[test]
            fn $case() {
                common::$case::<$t>();
            }
        )+
    };
}

/// The tracer on a validated context. A device without the backend's extensions fails the
/// test with the backend's own error, after checking that it names both extensions.
pub fn setup<T: HardwareTracer>() -> (Context, T) {
    setup_with(validated_context())
}

fn setup_with<T: HardwareTracer>(ctx: Context) -> (Context, T) {
    match T::create(&ctx) {
        Ok(t) => (ctx, t),
        Err(e) => {
            assert!(!T::supported(&ctx), "{}: {e}", T::NAME);
            let text = e.to_string();
            for ext in T::EXTENSIONS {
                assert!(text.contains(ext), "the error does not name {ext}: {text}");
            }
            panic!(
                "the {} backend cannot run on this device, so its tests cannot: {text}",
                T::NAME
            );
        }
    }
}

/// Traces `rays` with both backends and returns (gpu, cpu, agreement).
fn both<T: HardwareTracer>(
    ctx: &Context,
    tracer: &T,
    gpu: &GpuScene,
    cpu: &CpuScene,
    rays: &[GpuRay],
) -> (Vec<GpuHit>, Vec<GpuHit>, Agreement) {
    let got = tracer
        .trace_rays(ctx, gpu, rays)
        .unwrap_or_else(|e| panic!("{} trace: {e}", T::NAME));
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

/// [`assert_agrees`] with no hit/miss mismatch allowed.
fn assert_agrees_exactly(what: &str, a: &Agreement) {
    assert_agrees(what, a);
    assert_eq!(a.hit_miss_mismatches, 0, "{what}: {a:?}");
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
/// same `t`, the two triangles share a corner position (to 1e-5 relative: the cube repeats
/// positions under different indices, and the sphere's seam repeats them rounded apart), and
/// each backend's barycentrics put the point on the boundary of its own triangle. Watertight tests must report such a ray on one of the
/// triangles, but which one is up to the implementation.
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
