//! Tests of the CPU backend against closed-form answers and a brute-force f64 oracle that
//! flattens every instance to world space and tests every triangle.

use std::collections::HashMap;
use std::f32::consts::PI;
use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::rng::Pcg32;
use glam::{Affine3A, DVec3, Quat, Vec2, Vec3};

use super::*;

fn mesh(name: &str, positions: Vec<Vec3>, indices: Vec<u32>) -> Arc<Mesh> {
    Arc::new(Mesh::new(name, positions, None, Some(indices)).unwrap())
}

fn inst(mesh: &Arc<Mesh>, transform: Affine3A) -> InstanceDesc {
    InstanceDesc {
        mesh: mesh.clone(),
        transform,
        mask: u32::MAX,
    }
}

/// Indexes a triangle soup by merging bit-identical positions, so shared edges share vertices.
fn indexed(tris: &[[Vec3; 3]]) -> (Vec<Vec3>, Vec<u32>) {
    let mut map: HashMap<[u32; 3], u32> = HashMap::new();
    let mut positions = Vec::new();
    let mut indices = Vec::new();
    for tri in tris {
        for p in tri {
            let key = p.to_array().map(f32::to_bits);
            let i = *map.entry(key).or_insert_with(|| {
                positions.push(*p);
                positions.len() as u32 - 1
            });
            indices.push(i);
        }
    }
    (positions, indices)
}

/// The closed cube [-1, 1]^3 with outward counter-clockwise winding and shared vertices.
fn cube() -> Arc<Mesh> {
    let mut tris = Vec::new();
    for n in [
        Vec3::X,
        Vec3::NEG_X,
        Vec3::Y,
        Vec3::NEG_Y,
        Vec3::Z,
        Vec3::NEG_Z,
    ] {
        let s = n.any_orthonormal_vector();
        let t = n.cross(s);
        let q = [n - s - t, n + s - t, n + s + t, n - s + t];
        tris.push([q[0], q[1], q[2]]);
        tris.push([q[0], q[2], q[3]]);
    }
    let (p, i) = indexed(&tris);
    mesh("cube", p, i)
}

/// An `n` x `n`-quad grid over [0, 1]^2 in the xz plane, heights from `height`.
fn grid(n: u32, height: impl Fn(f32, f32) -> f32) -> Arc<Mesh> {
    let mut positions = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let (x, z) = (i as f32 / n as f32, j as f32 / n as f32);
            positions.push(Vec3::new(x, height(x, z), z));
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
    mesh("grid", positions, indices)
}

fn soup(rng: &mut Pcg32, count: usize) -> Arc<Mesh> {
    let mut positions = Vec::new();
    for _ in 0..count {
        let centre = rand_vec(rng) * 2.0 - 1.0;
        for _ in 0..3 {
            positions.push(centre + (rand_vec(rng) - 0.5) * 0.6);
        }
    }
    let indices = (0..positions.len() as u32).collect();
    mesh("soup", positions, indices)
}

fn rand_vec(rng: &mut Pcg32) -> Vec3 {
    Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32())
}

fn rand_dir(rng: &mut Pcg32) -> Vec3 {
    let z = 2.0 * rng.next_f32() - 1.0;
    let phi = 2.0 * PI * rng.next_f32();
    let r = (1.0 - z * z).max(0.0).sqrt();
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// A world-space triangle of the flattened scene.
struct WorldTri {
    instance: u32,
    primitive: u32,
    corners: [DVec3; 3],
    /// The unit normal of the object-space winding carried to world space.
    normal: DVec3,
}

fn flatten(instances: &[InstanceDesc]) -> Vec<WorldTri> {
    let mut out = Vec::new();
    for (i, inst) in instances.iter().enumerate() {
        // The transform is applied in f64 so that the oracle's world triangles (and normals)
        // are not themselves rounded to f32 far from the origin.
        let m = inst.transform;
        let cols = [m.matrix3.x_axis, m.matrix3.y_axis, m.matrix3.z_axis]
            .map(|c| Vec3::from(c).as_dvec3());
        let translation = Vec3::from(m.translation).as_dvec3();
        let apply = |p: Vec3| {
            let p = p.as_dvec3();
            cols[0] * p.x + cols[1] * p.y + cols[2] * p.z + translation
        };
        let flip = if m.matrix3.determinant() < 0.0 {
            -1.0
        } else {
            1.0
        };
        for t in 0..inst.mesh.triangle_count() {
            let corners = inst.mesh.triangle(t).map(apply);
            let [a, b, c] = corners;
            out.push(WorldTri {
                instance: i as u32,
                primitive: t as u32,
                corners,
                normal: (b - a).cross(c - a).normalize_or_zero() * flip,
            });
        }
    }
    out
}

/// f64 Moller-Trumbore without rejection: (t, u, v), or `None` for a parallel ray.
fn oracle_tri(o: DVec3, d: DVec3, [a, b, c]: [DVec3; 3]) -> Option<(f64, f64, f64)> {
    let e1 = b - a;
    let e2 = c - a;
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() < 1e-300 {
        return None;
    }
    let s = o - a;
    let u = s.dot(p) / det;
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    let t = e2.dot(q) / det;
    Some((t, u, v))
}

fn margin(u: f64, v: f64) -> f64 {
    u.min(v).min(1.0 - u - v)
}

/// The brute-force closest hit: (index into `tris`, t, margin inside the triangle).
fn oracle(tris: &[WorldTri], ray: &Ray) -> Option<(usize, f64, f64)> {
    let (o, d) = (ray.origin.as_dvec3(), ray.direction.as_dvec3());
    let mut best: Option<(usize, f64, f64)> = None;
    for (k, tri) in tris.iter().enumerate() {
        if ray.mask & 1 << (tri.instance % 32) == 0 && ray.mask != u32::MAX {
            continue;
        }
        if let Some((t, u, v)) = oracle_tri(o, d, tri.corners) {
            let m = margin(u, v);
            if m >= 0.0
                && t > ray.t_min as f64
                && t < ray.t_max as f64
                && best.is_none_or(|b| t < b.1)
            {
                best = Some((k, t, m));
            }
        }
    }
    best
}

/// Compares one ray with the oracle. Returns whether the ray was an edge case (ids differ on
/// a shared edge, or a grazing silhouette), which the caller counts; panics on a real error.
/// `t_tol` is the relative tolerance on t; barycentric slack for edge cases is the same,
/// since both come from the rounding of the inputs.
fn check(scene: &CpuScene, tris: &[WorldTri], ray: &Ray, t_tol: f64) -> bool {
    let slack = t_tol.max(1e-4);
    let got = scene.closest_hit(ray);
    let want = oracle(tris, ray);
    assert_eq!(
        got.is_some(),
        scene.any_hit(ray),
        "any_hit disagrees for {ray:?}"
    );
    let lookup = |h: &Hit| {
        tris.iter()
            .position(|w| w.instance == h.instance && w.primitive == h.primitive)
            .unwrap()
    };
    // How well the reported triangle contains the reported hit, per the oracle.
    let reported_margin = |h: &Hit| {
        let w = &tris[lookup(h)];
        oracle_tri(ray.origin.as_dvec3(), ray.direction.as_dvec3(), w.corners)
            .map(|(t, u, v)| (t, margin(u, v)))
    };
    match (got, want) {
        (None, None) => false,
        (Some(h), Some((k, t, _))) => {
            let w = &tris[k];
            assert!(
                (h.t as f64 - t).abs() <= t_tol * t.max(1.0),
                "t {} vs oracle {t} for {ray:?}",
                h.t
            );
            if (h.instance, h.primitive) == (w.instance, w.primitive) {
                let n = h.geometric_normal.as_dvec3();
                assert!((n - w.normal).length() < 1e-3, "normal {n} vs {}", w.normal);
                let p = ray.origin.as_dvec3() + t * ray.direction.as_dvec3();
                let pos_tol = 1e-4 * p.abs().max_element().max(t_tol * 1e4);
                assert!((h.position.as_dvec3() - p).length() <= pos_tol);
                false
            } else {
                let (t2, m2) = reported_margin(&h).expect("reported triangle is parallel");
                assert!(
                    m2 >= -slack && (t2 - t).abs() <= t_tol * t.max(1.0),
                    "{h:?} vs {k}: margin {m2} t {t2} vs {t}"
                );
                true
            }
        }
        (None, Some((_, _, m))) => {
            assert!(m < slack, "missed a hit {m} inside a triangle for {ray:?}");
            true
        }
        (Some(h), None) => {
            let (_, m2) = reported_margin(&h).unwrap();
            assert!(m2 >= -slack, "hit {h:?} outside its triangle for {ray:?}");
            true
        }
    }
}

/// Rays half aimed at random points of random triangles (so most hit), half random.
fn random_rays(
    rng: &mut Pcg32,
    tris: &[WorldTri],
    centre: Vec3,
    extent: f32,
    n: usize,
) -> Vec<Ray> {
    (0..n)
        .map(|i| {
            let origin = centre + (rand_vec(rng) * 2.0 - 1.0) * extent * 1.5;
            let direction = if i % 2 == 0 {
                let w = &tris[rng.next_u32() as usize % tris.len()];
                let (mut u, mut v) = (rng.next_f64(), rng.next_f64());
                if u + v > 1.0 {
                    (u, v) = (1.0 - u, 1.0 - v);
                }
                let [a, b, c] = w.corners;
                let target = a + (b - a) * u + (c - a) * v;
                (target - origin.as_dvec3()).as_vec3() * (0.5 + rng.next_f32())
            } else {
                rand_dir(rng) * extent
            };
            Ray::new(origin, direction)
        })
        .collect()
}

/// Instances with translation, rotation, non-uniform scale and a mirror, sharing meshes.
fn mixed_instances(rng: &mut Pcg32, scale: f32, offset: Vec3) -> Vec<InstanceDesc> {
    let cube = cube();
    let wavy = grid(12, |x, z| 0.2 * (6.0 * x).sin() * (4.0 * z).cos());
    let soup = soup(rng, 60);
    let place = |s: Vec3, axis: Vec3, angle: f32, t: Vec3| {
        Affine3A::from_scale_rotation_translation(
            s * scale,
            Quat::from_axis_angle(axis.normalize(), angle),
            (t * scale) + offset,
        )
    };
    vec![
        inst(
            &cube,
            place(
                Vec3::new(0.5, 0.3, 0.8),
                Vec3::Y,
                0.4,
                Vec3::new(1.0, 0.0, 0.0),
            ),
        ),
        inst(
            &cube,
            place(
                Vec3::new(0.2, 0.9, 0.4),
                Vec3::new(1.0, 1.0, 0.0),
                1.1,
                Vec3::new(-1.0, 0.5, 0.3),
            ),
        ),
        inst(
            &wavy,
            place(
                Vec3::new(3.0, 1.0, 2.0),
                Vec3::X,
                0.2,
                Vec3::new(-1.5, -1.0, -1.0),
            ),
        ),
        inst(
            &soup,
            place(
                Vec3::new(0.7, 0.7, 1.3),
                Vec3::new(0.2, 1.0, 0.5),
                2.3,
                Vec3::new(0.0, 1.0, -0.5),
            ),
        ),
        // A mirror (negative determinant): the normal must still face the object-space side.
        inst(
            &soup,
            place(
                Vec3::new(-0.5, 0.6, 0.6),
                Vec3::Z,
                0.7,
                Vec3::new(0.5, -0.5, 1.0),
            ),
        ),
    ]
}

fn check_many(instances: Vec<InstanceDesc>, centre: Vec3, extent: f32, n: usize, t_tol: f64) {
    let mut rng = Pcg32::new(11, 2);
    let tris = flatten(&instances);
    let scene = CpuScene::new(instances);
    let rays = random_rays(&mut rng, &tris, centre, extent, n);
    let mut edge_cases = 0;
    let mut hits = 0;
    for ray in &rays {
        edge_cases += check(&scene, &tris, ray, t_tol) as usize;
        hits += scene.closest_hit(ray).is_some() as usize;
    }
    assert!(hits > n / 2, "too few hits ({hits}) to test anything");
    assert!(edge_cases * 100 < n, "{edge_cases} edge cases out of {n}");
}

#[test]
fn known_triangle_gives_exact_hit() {
    let tri = mesh("tri", vec![Vec3::ZERO, Vec3::X, Vec3::Y], vec![0, 1, 2]);
    let scene = CpuScene::new(vec![inst(&tri, Affine3A::IDENTITY)]);
    let ray = Ray::new(Vec3::new(0.25, 0.5, 3.0), Vec3::new(0.0, 0.0, -2.0));
    let hit = scene.closest_hit(&ray).unwrap();
    // z goes 3 -> 0 at 2 units per t, so t = 1.5; (0.25, 0.5) = 0.25 X + 0.5 Y.
    assert_eq!(hit.t, 1.5);
    assert_eq!(hit.barycentrics, Vec2::new(0.25, 0.5));
    assert_eq!((hit.instance, hit.primitive), (0, 0));
    assert_eq!(hit.position, Vec3::new(0.25, 0.5, 0.0));
    // Counter-clockwise seen from +z: X x Y = +Z, reported even though the ray comes from
    // +z (not flipped toward the ray either way).
    assert_eq!(hit.geometric_normal, Vec3::Z);
    assert_eq!(hit.shading_normal, Vec3::Z);
    let from_below = Ray::new(Vec3::new(0.25, 0.5, -1.0), Vec3::Z);
    let hit = scene.closest_hit(&from_below).unwrap();
    assert_eq!((hit.t, hit.geometric_normal), (1.0, Vec3::Z));
}

#[test]
fn transformed_instances_match_brute_force() {
    let mut rng = Pcg32::new(5, 1);
    let instances = mixed_instances(&mut rng, 1.0, Vec3::ZERO);
    check_many(instances, Vec3::ZERO, 2.0, 3000, 1e-4);
}

#[test]
fn far_from_origin_and_tiny_scenes_match_brute_force() {
    let mut rng = Pcg32::new(6, 1);
    let far = Vec3::new(1.0e4, -2.0e4, 1.5e4);
    // At 1e4 an f32 ulp is ~1e-3; the ray enters each instance relative to the instance's
    // translation, so the full 1e-4 agreement still holds there.
    check_many(mixed_instances(&mut rng, 1.0, far), far, 2.0, 1500, 1e-4);
    let mut rng = Pcg32::new(6, 2);
    let tiny = mixed_instances(&mut rng, 1e-3, Vec3::ZERO);
    check_many(tiny, Vec3::ZERO, 2e-3, 1500, 1e-4);
}

#[test]
fn rays_through_shared_edges_and_vertices_never_leak() {
    let n = 8;
    let flat = grid(n, |_, _| 0.0);
    let twisted = Affine3A::from_scale_rotation_translation(
        Vec3::new(2.0, 1.0, 0.5),
        Quat::from_axis_angle(Vec3::new(0.3, 1.0, 0.1).normalize(), 0.9),
        Vec3::new(0.3, -0.2, 0.7),
    );
    for transform in [Affine3A::IDENTITY, twisted] {
        let scene = CpuScene::new(vec![inst(&flat, transform)]);
        let mut count = 0;
        // Every vertex and points along every axis-aligned and diagonal edge, hit by rays
        // from several directions.
        for j in 1..n {
            for s in 0..=400 {
                let f = s as f32 / 400.0 * 0.98 + 0.01;
                let k = j as f32 / n as f32;
                for p in [
                    Vec3::new(k, 0.0, f),
                    Vec3::new(f, 0.0, k),
                    Vec3::new(f, 0.0, f),
                ] {
                    let target = transform.transform_point3(p);
                    for d in [
                        Vec3::new(0.0, -1.0, 0.0),
                        Vec3::new(0.3, -1.0, 0.2),
                        Vec3::new(-0.7, -0.4, 0.5),
                    ] {
                        let d = transform.transform_vector3(d);
                        let ray = Ray::new(target - 2.0 * d, d);
                        let hit = scene.closest_hit(&ray);
                        assert!(hit.is_some(), "leak at {p} along {d}");
                        assert!(scene.any_hit(&ray));
                        assert!((hit.unwrap().t - 2.0).abs() < 1e-4);
                        count += 1;
                    }
                }
            }
        }
        assert!(count > 20_000);
    }
}

#[test]
fn rays_from_inside_a_closed_mesh_hit_its_inside() {
    let cube = cube();
    let mut rng = Pcg32::new(9, 9);
    for scale in [1.0e-3, 1.0, 1.0e4] {
        let transform = Affine3A::from_scale_rotation_translation(
            Vec3::new(1.0, 2.0, 0.5) * scale,
            Quat::from_rotation_y(0.3),
            Vec3::splat(scale * 3.0),
        );
        let scene = CpuScene::new(vec![inst(&cube, transform)]);
        for i in 0..4000 {
            let origin = transform.transform_point3((rand_vec(&mut rng) * 2.0 - 1.0) * 0.99);
            // Every other ray aims exactly at a cube corner or edge point.
            let direction = if i % 2 == 0 {
                rand_dir(&mut rng)
            } else {
                let c = Vec3::new(1.0, -1.0, 1.0) * (rng.next_u32() % 2) as f32;
                let target = Vec3::new(1.0, 1.0, rng.next_f32() * 2.0 - 1.0) - c;
                transform.transform_point3(target) - origin
            };
            let ray = Ray::new(origin, direction);
            let hit = scene
                .closest_hit(&ray)
                .unwrap_or_else(|| panic!("leak {ray:?}"));
            // Outward normals: from inside, the ray hits the back side.
            assert!(hit.geometric_normal.dot(direction) > 0.0);
            assert!(scene.any_hit(&ray));
        }
    }
}

#[test]
fn masks_select_instances() {
    let cube = cube();
    let near = InstanceDesc {
        mask: 0b01,
        ..inst(&cube, Affine3A::from_translation(Vec3::Z * -3.0))
    };
    let far = InstanceDesc {
        mask: 0b10,
        ..inst(&cube, Affine3A::from_translation(Vec3::Z * -6.0))
    };
    let scene = CpuScene::new(vec![near, far]);
    let ray = |mask| Ray {
        mask,
        ..Ray::new(Vec3::ZERO, Vec3::NEG_Z)
    };
    assert_eq!(scene.closest_hit(&ray(0b01)).unwrap().instance, 0);
    assert_eq!(scene.closest_hit(&ray(0b11)).unwrap().instance, 0);
    let hit = scene.closest_hit(&ray(0b10)).unwrap();
    assert_eq!((hit.instance, hit.t), (1, 5.0));
    assert!(scene.closest_hit(&ray(0b100)).is_none());
    assert!(!scene.any_hit(&ray(0)));
    assert!(scene.any_hit(&ray(0b10)));
}

#[test]
fn interval_bounds_are_exclusive() {
    // Two parallel planes (unit squares) at z = -1 and z = -2.
    let sq = mesh(
        "sq",
        vec![
            Vec3::new(-1.0, -1.0, 0.0),
            Vec3::new(1.0, -1.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(-1.0, 1.0, 0.0),
        ],
        vec![0, 1, 2, 0, 2, 3],
    );
    let scene = CpuScene::new(vec![
        inst(&sq, Affine3A::from_translation(Vec3::Z * -1.0)),
        inst(&sq, Affine3A::from_translation(Vec3::Z * -2.0)),
    ]);
    let ray = |t_min, t_max| Ray {
        t_min,
        t_max,
        ..Ray::new(Vec3::new(0.1, 0.2, 0.0), Vec3::NEG_Z)
    };
    let t = |r: Ray| scene.closest_hit(&r).map(|h| h.t);
    assert_eq!(t(ray(0.0, f32::INFINITY)), Some(1.0));
    assert_eq!(t(ray(0.0, 1.0)), None);
    assert_eq!(t(ray(0.0, 1.0001)), Some(1.0));
    assert_eq!(t(ray(1.0, 5.0)), Some(2.0));
    assert_eq!(t(ray(1.5, 2.0)), None);
    assert_eq!(t(ray(2.0, 9.0)), None);
    assert!(!scene.any_hit(&ray(0.0, 1.0)));
    assert!(!scene.any_hit(&ray(1.0, 2.0)));
    assert!(scene.any_hit(&ray(1.0, 2.5)));
    // Empty or NaN intervals and broken rays miss without panicking.
    assert_eq!(t(ray(3.0, 1.0)), None);
    assert_eq!(t(ray(f32::NAN, 9.0)), None);
    assert_eq!(t(Ray::new(Vec3::ZERO, Vec3::ZERO)), None);
    assert_eq!(t(Ray::new(Vec3::NAN, Vec3::Z)), None);
    assert!(!scene.any_hit(&Ray::new(Vec3::ZERO, Vec3::INFINITY)));
}

#[test]
fn any_hit_agrees_with_closest_hit() {
    let mut rng = Pcg32::new(21, 0);
    let instances = mixed_instances(&mut rng, 1.0, Vec3::ZERO);
    let tris = flatten(&instances);
    let scene = CpuScene::new(instances);
    let rays = random_rays(&mut rng, &tris, Vec3::ZERO, 2.0, 4000);
    let (mut yes, mut no) = (0, 0);
    for mut ray in rays {
        ray.t_max = rng.next_f32() * 2.0;
        ray.t_min = rng.next_f32() * 0.3;
        ray.mask = rng.next_u32() | 1;
        let closest = scene.closest_hit(&ray);
        assert_eq!(closest.is_some(), scene.any_hit(&ray), "{ray:?}");
        if closest.is_some() { yes += 1 } else { no += 1 }
    }
    assert!(yes > 500 && no > 500, "{yes} hits, {no} misses");
    let batch: Vec<Ray> = random_rays(&mut rng, &tris, Vec3::ZERO, 2.0, 500);
    let hits = scene.closest_hits(&batch);
    let any = scene.any_hits(&batch);
    for ((r, h), a) in batch.iter().zip(hits).zip(any) {
        assert_eq!(h, scene.closest_hit(r));
        assert_eq!(a, h.is_some());
    }
}

#[test]
fn empty_scene_misses_everything() {
    let mut scene = CpuScene::new(Vec::new());
    assert_eq!(scene.instance_count(), 0);
    assert!(scene.bounds().is_none());
    let ray = Ray::new(Vec3::ZERO, Vec3::X);
    assert!(scene.closest_hit(&ray).is_none());
    assert!(!scene.any_hit(&ray));
    assert_eq!(scene.update_transforms(&[]), Ok(()));
    assert_eq!(
        scene.update_transforms(&[Affine3A::IDENTITY]),
        Err(TraceError::TransformCount {
            expected: 0,
            got: 1
        })
    );
}

#[test]
fn degenerate_triangles_never_hit() {
    // Triangles 0 and 2 are degenerate (a repeated vertex, three collinear points), 1 is
    // a real triangle in the z = 0 plane.
    let p = vec![
        Vec3::ZERO,
        Vec3::X,
        Vec3::X,
        Vec3::new(-1.0, -1.0, 0.0),
        Vec3::new(1.0, -1.0, 0.0),
        Vec3::new(0.0, 1.0, 0.0),
        Vec3::new(-1.0, 0.0, 0.0),
        Vec3::new(0.0, 0.0, 0.0),
        Vec3::new(1.0, 0.0, 0.0),
    ];
    let m = mesh("mixed", p, (0..9).collect());
    let only_degenerate = mesh(
        "flat",
        vec![Vec3::ZERO, Vec3::X, Vec3::X * 2.0],
        vec![0, 1, 2],
    );
    let scene = CpuScene::new(vec![
        inst(&m, Affine3A::IDENTITY),
        inst(&only_degenerate, Affine3A::IDENTITY),
    ]);
    let mut rng = Pcg32::new(3, 3);
    for _ in 0..2000 {
        let target = Vec3::new(rng.next_f32() * 2.0 - 1.0, rng.next_f32() * 0.2 - 0.1, 0.0);
        let ray = Ray::new(target + rand_dir(&mut rng), -rand_dir(&mut rng));
        if let Some(h) = scene.closest_hit(&ray) {
            assert_eq!((h.instance, h.primitive), (0, 1));
        }
        // Rays aimed exactly at the degenerate segment y = 0, x in [-1, 1].
        let on_line = Vec3::new(target.x, 0.0, 0.0);
        let ray = Ray::new(
            on_line + Vec3::new(0.3, 0.2, 1.0),
            Vec3::new(-0.3, -0.2, -1.0),
        );
        let h = scene.closest_hit(&ray);
        if target.x.abs() < 0.45 {
            assert_eq!(h.map(|h| (h.instance, h.primitive)), Some((0, 1)));
        } else if target.x.abs() > 0.55 {
            assert!(h.is_none(), "{h:?}");
        }
    }
    assert!(
        scene
            .closest_hit(&Ray::new(Vec3::new(0.5, 0.0, 1.0), Vec3::NEG_Z))
            .is_some()
    );
}

#[test]
fn non_invertible_transforms_are_never_hit() {
    let cube = cube();
    let flat = Affine3A::from_scale(Vec3::new(1.0, 0.0, 1.0));
    let scene = CpuScene::new(vec![
        inst(&cube, flat),
        inst(&cube, Affine3A::from_translation(Vec3::X * 5.0)),
    ]);
    assert!(
        scene
            .closest_hit(&Ray::new(Vec3::Y * 3.0, Vec3::NEG_Y))
            .is_none()
    );
    assert_eq!(
        scene
            .closest_hit(&Ray::new(Vec3::ZERO, Vec3::X))
            .unwrap()
            .instance,
        1
    );
}

#[test]
fn update_transforms_moves_hits() {
    let cube = cube();
    let wavy = grid(4, |x, z| x * z);
    let mut scene = CpuScene::new(vec![
        inst(&cube, Affine3A::from_translation(Vec3::X * 5.0)),
        inst(&wavy, Affine3A::from_translation(Vec3::Y * -10.0)),
    ]);
    let ray = Ray::new(Vec3::ZERO, Vec3::X);
    assert_eq!(scene.closest_hit(&ray).unwrap().t, 4.0);
    let moved = [
        Affine3A::from_translation(Vec3::X * 8.0),
        Affine3A::from_rotation_z(PI / 2.0),
    ];
    scene.update_transforms(&moved).unwrap();
    assert_eq!(scene.instances()[0].transform, moved[0]);
    let hit = scene.closest_hit(&ray).unwrap();
    assert_eq!((hit.instance, hit.t), (0, 7.0));
    // The grid, rotated a quarter turn about z, now stands in the x = 0 plane... up to
    // rounding of the rotation, so the ray from +x toward -x hits it near t = 1.
    let hit = scene
        .closest_hit(&Ray::new(Vec3::new(1.0, 0.5, 0.5), Vec3::NEG_X))
        .unwrap();
    assert_eq!(hit.instance, 1);
    assert!((hit.t - (1.0 + 0.5 * 0.5)).abs() < 1e-5, "{}", hit.t);
    assert_eq!(
        scene.update_transforms(&moved[..1]),
        Err(TraceError::TransformCount {
            expected: 2,
            got: 1
        })
    );
}

#[test]
fn traversal_culls_for_axis_aligned_and_oblique_rays() {
    // A 128 x 128-quad grid (32k triangles): a well-culled traversal tests a few dozen
    // boxes per ray, brute force would test tens of thousands. Axis-aligned rays have
    // infinite reciprocal components, the case that once made every box look hit.
    let terrain = grid(128, |x, z| 0.05 * (9.0 * x).sin() * (7.0 * z).cos());
    let scene = CpuScene::new(vec![inst(&terrain, Affine3A::IDENTITY)]);
    let mut rng = Pcg32::new(1, 4);
    for d in [
        Vec3::NEG_Y,
        Vec3::new(0.0, -1.0, 0.3),
        Vec3::new(0.2, -1.0, 0.1),
        Vec3::NEG_X,
    ] {
        let before = super::bvh::BOX_TESTS.with(|c| c.get());
        let n = 200;
        for _ in 0..n {
            let o = Vec3::new(rng.next_f32(), 0.5, rng.next_f32());
            let o = if d == Vec3::NEG_X {
                Vec3::new(2.0, 0.0, o.z)
            } else {
                o
            };
            let ray = Ray::new(o, d);
            let _ = scene.closest_hit(&ray);
            let _ = scene.any_hit(&ray);
        }
        let per_ray = (super::bvh::BOX_TESTS.with(|c| c.get()) - before) / (2 * n);
        assert!(per_ray < 400, "{per_ray} box tests per ray along {d}");
    }
}

/// The positions of `grid(n, height)` (same vertex order), for deforming a grid in place.
fn grid_positions(n: u32, height: impl Fn(f32, f32) -> f32) -> Vec<Vec3> {
    grid(n, height).positions.clone()
}

/// A rolling wave at frame `frame`, amplitude 0.15.
fn wave(frame: u32) -> impl Fn(f32, f32) -> f32 {
    let phase = 0.9 * frame as f32;
    move |x, z| 0.15 * (7.0 * x + phase).sin() * (5.0 * z - 0.5 * phase).cos()
}

#[test]
fn deforming_mesh_follows_its_positions() {
    let n = 24;
    let water = grid(n, |_, _| 0.0);
    let cube = cube();
    let instances = vec![
        inst(
            &cube,
            Affine3A::from_scale_rotation_translation(
                Vec3::splat(0.2),
                Quat::from_rotation_y(0.3),
                Vec3::new(0.5, -0.5, 0.5),
            ),
        ),
        // Two instances of the deforming mesh: both follow it.
        inst(&water, Affine3A::from_scale(Vec3::new(2.0, 1.0, 2.0))),
        inst(
            &water,
            Affine3A::from_translation(Vec3::new(2.5, 0.3, 0.0)) * Affine3A::from_rotation_y(0.5),
        ),
    ];
    assert_eq!(mesh_indices(&instances), vec![0, 1, 1]);
    let mut scene =
        CpuScene::with_options(instances.clone(), &SceneOptions::deformable([1])).unwrap();
    assert_eq!(
        (scene.mesh_count(), scene.instance_meshes()),
        (2, &[0, 1, 1][..])
    );
    let mut rng = Pcg32::new(5, 9);
    for frame in 1..=3 {
        let positions = grid_positions(n, wave(frame));
        scene.update_mesh_positions(1, &positions).unwrap();
        assert_eq!(scene.instances()[1].mesh.positions, positions);
        assert!(Arc::ptr_eq(
            &scene.instances()[1].mesh,
            &scene.instances()[2].mesh
        ));
        // The refitted scene against brute force over the deformed triangles...
        let tris = flatten(scene.instances());
        let rays = random_rays(&mut rng, &tris, Vec3::new(1.5, 0.0, 1.0), 2.0, 3000);
        let mut edge_cases = 0;
        for ray in &rays {
            edge_cases += check(&scene, &tris, ray, 1e-4) as usize;
        }
        assert!(edge_cases * 100 < rays.len(), "{edge_cases} edge cases");
        // ...and against a scene built from scratch on the deformed mesh: the same
        // triangles, so the same closest t bit for bit (the trees differ, so only exact ties
        // may pick another triangle).
        let fresh = CpuScene::new(scene.instances().to_vec());
        let mut same_ids = 0;
        let mut hits = 0;
        for ray in &rays {
            let (a, b) = (scene.closest_hit(ray), fresh.closest_hit(ray));
            assert_eq!(a.map(|h| h.t), b.map(|h| h.t), "{ray:?}");
            let same = a.map(|h| (h.instance, h.primitive)) == b.map(|h| (h.instance, h.primitive));
            if same {
                // The normals come from the new positions in both.
                assert_eq!(a, b, "{ray:?}");
            }
            same_ids += same as usize;
            hits += a.is_some() as usize;
        }
        assert!(hits > rays.len() / 3, "{hits} hits");
        assert!(same_ids * 1000 >= rays.len() * 999, "{same_ids}");
    }
    // A ray straight down onto the wave's crest sees the new height (the grid spans
    // [0, 2]^2 under instance 1's scale).
    let (x, z) = (0.5f32, 0.5f32);
    let h = wave(3)(x, z);
    let hit = scene
        .closest_hit(&Ray::new(Vec3::new(2.0 * x, 1.0, 2.0 * z), Vec3::NEG_Y))
        .unwrap();
    assert_eq!(hit.instance, 1);
    assert!(
        (hit.position.y - h).abs() < 2e-3,
        "{} vs {h}",
        hit.position.y
    );
}

#[test]
fn deformable_mesh_keeps_triangles_that_gain_area() {
    // Triangle 1 starts collapsed to a point; a static build would drop it for good.
    let p = vec![
        Vec3::ZERO,
        Vec3::X,
        Vec3::Y,
        Vec3::new(3.0, 0.0, 0.0),
        Vec3::new(3.0, 0.0, 0.0),
        Vec3::new(3.0, 0.0, 0.0),
    ];
    let m = mesh("collapsing", p.clone(), (0..6).collect());
    let mut scene = CpuScene::with_options(
        vec![inst(&m, Affine3A::IDENTITY)],
        &SceneOptions::deformable([0]),
    )
    .unwrap();
    let ray = Ray::new(Vec3::new(3.2, 0.2, 1.0), Vec3::NEG_Z);
    assert!(scene.closest_hit(&ray).is_none());
    let mut q = p;
    q[4] = Vec3::new(4.0, 0.0, 0.0);
    q[5] = Vec3::new(3.0, 1.0, 0.0);
    scene.update_mesh_positions(0, &q).unwrap();
    let hit = scene.closest_hit(&ray).unwrap();
    assert_eq!((hit.primitive, hit.t), (1, 1.0));
    // And collapsing a triangle makes it unhittable again.
    q[1] = Vec3::ZERO;
    scene.update_mesh_positions(0, &q).unwrap();
    assert!(
        scene
            .closest_hit(&Ray::new(Vec3::new(0.2, 0.2, 1.0), Vec3::NEG_Z))
            .is_none()
    );
    assert!(scene.closest_hit(&ray).is_some());
}

#[test]
fn update_mesh_positions_refuses_bad_input() {
    let water = grid(4, |_, _| 0.0);
    let cube = cube();
    let instances = vec![
        inst(&cube, Affine3A::IDENTITY),
        inst(&water, Affine3A::IDENTITY),
    ];
    assert_eq!(
        CpuScene::with_options(instances.clone(), &SceneOptions::deformable([2])).err(),
        Some(TraceError::DeformableIndex { index: 2, count: 2 })
    );
    let mut scene = CpuScene::with_options(instances, &SceneOptions::deformable([1])).unwrap();
    let ray = Ray::new(Vec3::new(0.3, 5.0, 0.6), Vec3::NEG_Y);
    let before = scene.closest_hit(&ray);
    let good = grid_positions(4, |x, _| x);
    assert_eq!(
        scene.update_mesh_positions(2, &good),
        Err(TraceError::MeshIndex { index: 2, count: 2 })
    );
    let err = scene.update_mesh_positions(0, &good).unwrap_err();
    assert!(
        matches!(err, TraceError::NotDeformable { index: 0, .. }),
        "{err}"
    );
    assert!(
        err.to_string().contains("SceneOptions::deformable_meshes"),
        "{err}"
    );
    let err = scene.update_mesh_positions(1, &good[1..]).unwrap_err();
    assert_eq!(
        err,
        TraceError::VertexCount {
            index: 1,
            name: "grid".into(),
            expected: 25,
            got: 24
        }
    );
    assert!(err.to_string().contains("24 positions"), "{err}");
    let mut bad = good.clone();
    bad[7].y = f32::NAN;
    let err = scene.update_mesh_positions(1, &bad).unwrap_err();
    assert!(
        matches!(err, TraceError::NonFinitePosition { vertex: 7, .. }),
        "{err}"
    );
    bad[7].y = f32::INFINITY;
    assert!(scene.update_mesh_positions(1, &bad).is_err());
    // Nothing changed.
    assert_eq!(scene.closest_hit(&ray), before);
    assert_eq!(scene.instances()[1].mesh.positions, water.positions);
}
