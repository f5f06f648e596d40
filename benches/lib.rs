//! Shared helpers for the criterion benchmarks in `benches/`: deterministic mesh generators
//! (a noisy sphere of a chosen triangle count, a wavy water grid, a floor with boxes), the
//! caustic-ray workload (rays from above refracted by the water toward the floor), and for
//! the BVH-layout comparison a pool like the built-in default scene scaled to a triangle
//! budget ([`LayoutScene`]) with its world-space flattening ([`flatten`]).
//!
//! Inputs: sizes and seeds. Outputs: `caustics_core::mesh::Mesh`es, `caustics_trace`
//! instances and rays. Everything is a pure function of its arguments so runs are comparable.

use std::f32::consts::{PI, TAU};
use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::optics::refract;
use caustics_core::scene::primitives;
use caustics_trace::{CpuScene, InstanceDesc, Ray};
use glam::{Affine3A, Quat, Vec3, Vec3A};

/// Mask bit of the water surface in [`CausticScene`].
pub const MASK_WATER: u32 = 1;
/// Mask bit of the floor and boxes under the water.
pub const MASK_POOL: u32 = 2;

/// A cheap deterministic hash noise in [-1, 1] (no rng state, so meshes are reproducible).
fn hash_noise(i: u32, j: u32) -> f32 {
    let mut h = i.wrapping_mul(0x9E37_79B9) ^ j.wrapping_mul(0x85EB_CA6B);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    (h as f32 / u32::MAX as f32) * 2.0 - 1.0
}

/// A unit sphere with a few percent of radial noise, tessellated as a latitude-longitude grid
/// with about `triangles` triangles (the poles' slivers included, as real meshes have some).
pub fn noisy_sphere(triangles: usize) -> Mesh {
    let rings = ((triangles as f32 / 4.0).sqrt().round() as u32).max(2);
    let segments = (triangles as u32 / (2 * rings)).max(3);
    let mut positions = Vec::with_capacity(((rings + 1) * (segments + 1)) as usize);
    for r in 0..=rings {
        let theta = PI * r as f32 / rings as f32;
        for s in 0..=segments {
            let phi = TAU * s as f32 / segments as f32;
            // The seam column repeats column 0 so the sphere stays closed.
            let radius = 1.0 + 0.03 * hash_noise(r, s % segments);
            let dir = Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            );
            positions.push(dir * radius);
        }
    }
    let v = |r: u32, s: u32| r * (segments + 1) + s;
    let mut indices = Vec::with_capacity(6 * (rings * segments) as usize);
    for r in 0..rings {
        for s in 0..segments {
            indices.extend([v(r, s), v(r, s + 1), v(r + 1, s + 1)]);
            indices.extend([v(r, s), v(r + 1, s + 1), v(r + 1, s)]);
        }
    }
    Mesh::new("noisy sphere", positions, None, Some(indices)).expect("generated mesh is valid")
}

/// An `n` x `n`-quad height field over `[-size/2, size/2]^2` in the xz plane.
pub fn height_grid(name: &str, n: u32, size: f32, height: impl Fn(f32, f32) -> f32) -> Mesh {
    let mut positions = Vec::with_capacity(((n + 1) * (n + 1)) as usize);
    for j in 0..=n {
        for i in 0..=n {
            let x = (i as f32 / n as f32 - 0.5) * size;
            let z = (j as f32 / n as f32 - 0.5) * size;
            positions.push(Vec3::new(x, height(x, z), z));
        }
    }
    let v = |i: u32, j: u32| j * (n + 1) + i;
    let mut indices = Vec::with_capacity(6 * (n * n) as usize);
    for j in 0..n {
        for i in 0..n {
            indices.extend([v(i, j), v(i, j + 1), v(i + 1, j + 1)]);
            indices.extend([v(i, j), v(i + 1, j + 1), v(i + 1, j)]);
        }
    }
    Mesh::new(name, positions, None, Some(indices)).expect("generated mesh is valid")
}

/// A few summed sine waves, amplitude ~0.1: the water surface height at (x, z).
pub fn wave_height(x: f32, z: f32) -> f32 {
    wave_height_at(0.0, x, z)
}

/// [`wave_height`] at time `t` (seconds): the same waves travelling.
pub fn wave_height_at(t: f32, x: f32, z: f32) -> f32 {
    0.06 * (1.7 * x + 0.4 * z + 1.1 * t).sin()
        + 0.04 * (2.9 * z - 1.1 * x - 1.7 * t).sin()
        + 0.02 * (7.0 * x + 5.0 * z + 3.1 * t).sin()
}

/// The closed unit cube [-1, 1]^3, outward winding.
pub fn cube() -> Mesh {
    let corners: Vec<Vec3> = (0..8)
        .map(|k| {
            Vec3::new(
                if k & 1 != 0 { 1.0 } else { -1.0 },
                if k & 2 != 0 { 1.0 } else { -1.0 },
                if k & 4 != 0 { 1.0 } else { -1.0 },
            )
        })
        .collect();
    let indices = vec![
        0, 2, 3, 0, 3, 1, // -z
        4, 5, 7, 4, 7, 6, // +z
        0, 4, 6, 0, 6, 2, // -x
        1, 3, 7, 1, 7, 5, // +x
        0, 1, 5, 0, 5, 4, // -y
        2, 6, 7, 2, 7, 3, // +y
    ];
    Mesh::new("cube", corners, None, Some(indices)).expect("generated mesh is valid")
}

/// A pool: a 10 x 10 floor at y = -2 (a 64 x 64 terrain grid), a handful of boxes on it, and
/// a `water_n` x `water_n`-quad wavy water surface at y = 0.
pub struct CausticScene {
    pub scene: CpuScene,
    pub water_triangles: usize,
}

impl CausticScene {
    pub fn new(water_n: u32) -> Self {
        let water = Arc::new(height_grid("water", water_n, 10.0, wave_height));
        let floor = Arc::new(height_grid("floor", 64, 10.0, |x, z| {
            -2.0 + 0.05 * (x * 0.7).sin() * (z * 0.9).cos()
        }));
        let cube = Arc::new(cube());
        let mut instances = vec![
            InstanceDesc {
                mesh: water.clone(),
                transform: Affine3A::IDENTITY,
                mask: MASK_WATER,
            },
            InstanceDesc {
                mesh: floor,
                transform: Affine3A::IDENTITY,
                mask: MASK_POOL,
            },
        ];
        for k in 0..8u32 {
            let x = -3.5 + k as f32;
            let size = Vec3::new(0.3, 0.2 + 0.1 * (k % 3) as f32, 0.4);
            instances.push(InstanceDesc {
                mesh: cube.clone(),
                transform: Affine3A::from_scale_rotation_translation(
                    size,
                    Quat::from_rotation_y(0.4 * k as f32),
                    Vec3::new(x, -2.0 + size.y, 1.5 * hash_noise(k, 7)),
                ),
                mask: MASK_POOL,
            });
        }
        let water_triangles = water.triangle_count();
        Self {
            scene: CpuScene::new(instances),
            water_triangles,
        }
    }

    /// `n` x `n` rays from a grid at y = 3 going straight down (with a slight sun tilt),
    /// refracted by the water into rays that start on the water and head for the pool
    /// (mask [`MASK_POOL`]). Rays that miss the water or totally reflect are dropped.
    pub fn refracted_rays(&self, n: u32) -> Vec<Ray> {
        let sun = Vec3::new(0.15, -1.0, 0.1).normalize();
        let mut rays = Vec::with_capacity((n * n) as usize);
        for j in 0..n {
            for i in 0..n {
                let x = (i as f32 + 0.5) / n as f32 * 9.0 - 4.5;
                let z = (j as f32 + 0.5) / n as f32 * 9.0 - 4.5;
                let down = Ray {
                    mask: MASK_WATER,
                    ..Ray::new(Vec3::new(x, 3.0, z), sun)
                };
                let Some(hit) = self.scene.closest_hit(&down) else {
                    continue;
                };
                let normal = if hit.shading_normal.dot(sun) < 0.0 {
                    hit.shading_normal
                } else {
                    -hit.shading_normal
                };
                if let Some(dir) = refract(sun, normal, 1.0, 1.333).direction() {
                    rays.push(Ray {
                        mask: MASK_POOL,
                        ..Ray::new(hit.position, dir)
                    });
                }
            }
        }
        rays
    }
}

/// The built-in default scene's layout (an 8 m pool 2.5 m deep: floor, four walls, four
/// pillars, rocks, a sand ridge, a bobbing box, the water) scaled to about `triangles`
/// triangles: 60 % in the water grid, 20 % in the ridge (a terrain grid covering the floor)
/// and 20 % in one sphere mesh shared by three rocks and two floating balls. Three instances
/// move every frame (the box and the two balls), as in an animated scene.
pub struct LayoutScene {
    pub instances: Vec<InstanceDesc>,
    /// Indices of the instances that move.
    pub moving: Vec<usize>,
}

impl LayoutScene {
    pub fn new(triangles: usize) -> Self {
        let t = triangles as f32;
        let water_n = ((0.3 * t).sqrt().round() as u32).max(2);
        let ridge_n = ((0.1 * t).sqrt().round() as u32).max(1) + 1;
        let sphere_s = ((0.01 * t).sqrt().round() as u32).max(3);
        let water = Arc::new(height_grid("water", water_n, 8.0, wave_height));
        let ridge = Arc::new(primitives::terrain(ridge_n, 3));
        let rock = Arc::new(primitives::sphere(sphere_s));
        let cube = Arc::new(primitives::cube());
        let floor = Arc::new(primitives::plane());
        let srt = |s: Vec3, r: Quat, t: Vec3| Affine3A::from_scale_rotation_translation(s, r, t);
        let inst = |mesh: &Arc<Mesh>, transform: Affine3A| InstanceDesc {
            mesh: mesh.clone(),
            transform,
            mask: 1,
        };
        let mut instances = vec![
            inst(&water, Affine3A::IDENTITY),
            inst(
                &floor,
                srt(Vec3::new(8.0, 1.0, 8.0), Quat::IDENTITY, Vec3::Y * -2.5),
            ),
            inst(
                &ridge,
                srt(Vec3::new(8.0, 1.5, 8.0), Quat::IDENTITY, Vec3::Y * -2.45),
            ),
        ];
        for (t, s) in [
            (Vec3::new(4.15, -0.95, 0.0), Vec3::new(0.3, 3.1, 8.6)),
            (Vec3::new(-4.15, -0.95, 0.0), Vec3::new(0.3, 3.1, 8.6)),
            (Vec3::new(0.0, -0.95, 4.15), Vec3::new(8.0, 3.1, 0.3)),
            (Vec3::new(0.0, -0.95, -4.15), Vec3::new(8.0, 3.1, 0.3)),
        ] {
            instances.push(inst(&cube, srt(s, Quat::IDENTITY, t)));
        }
        for (x, z) in [(1.5, 1.5), (-1.5, 1.5), (1.5, -1.5), (-1.5, -1.5)] {
            let t = Vec3::new(x, -1.45, z);
            instances.push(inst(
                &cube,
                srt(Vec3::new(0.15, 2.1, 0.15), Quat::IDENTITY, t),
            ));
        }
        for (t, s, yaw) in [
            (Vec3::new(-2.3, -2.5, 1.2), Vec3::new(0.6, 0.35, 0.45), 0.6),
            (Vec3::new(2.6, -2.5, -2.2), Vec3::new(0.8, 0.4, 0.6), -0.35),
            (Vec3::new(0.4, -2.5, 2.8), Vec3::new(0.35, 0.25, 0.3), 0.0),
        ] {
            instances.push(inst(&rock, srt(s, Quat::from_rotation_y(yaw), t)));
        }
        let moving = (instances.len()..instances.len() + 3).collect();
        instances.push(inst(&cube, Affine3A::IDENTITY));
        instances.push(inst(&rock, Affine3A::IDENTITY));
        instances.push(inst(&rock, Affine3A::IDENTITY));
        let mut scene = Self { instances, moving };
        let transforms = scene.transforms(0);
        for (inst, t) in scene.instances.iter_mut().zip(transforms) {
            inst.transform = t;
        }
        scene
    }

    /// Every instance's transform at frame `frame` (60 frames a second): the box bobs and
    /// spins, the balls drift in circles under the water; the rest stays.
    pub fn transforms(&self, frame: u32) -> Vec<Affine3A> {
        let time = frame as f32 / 60.0;
        let mut out: Vec<Affine3A> = self.instances.iter().map(|i| i.transform).collect();
        let [cube, ball_a, ball_b] = [self.moving[0], self.moving[1], self.moving[2]];
        out[cube] = Affine3A::from_scale_rotation_translation(
            Vec3::splat(0.5),
            Quat::from_rotation_y(0.35 * time) * Quat::from_rotation_x(0.35),
            Vec3::new(0.0, -1.2 + 0.15 * (TAU * time / 4.0).sin(), 0.0),
        );
        for (k, i) in [ball_a, ball_b].into_iter().enumerate() {
            let a = 0.5 * time + PI * k as f32;
            out[i] = Affine3A::from_scale_rotation_translation(
                Vec3::splat(0.3),
                Quat::from_rotation_y(a),
                Vec3::new(2.0 * a.cos(), -0.8 - 0.4 * k as f32, 2.0 * a.sin()),
            );
        }
        out
    }

    pub fn triangles(&self) -> usize {
        self.instances.iter().map(|i| i.mesh.triangle_count()).sum()
    }

    /// `n` x `n` caustic rays: from just under the water (below its lowest point) toward the
    /// pool, in directions spread like sun light refracted by waves. They see every instance.
    pub fn caustic_rays(&self, n: u32) -> Vec<Ray> {
        let sun = Vec3::new(-0.3018, -0.7660, 0.5676);
        let refracted = refract(sun, Vec3::Y, 1.0, 1.33)
            .direction()
            .expect("the sun is above the horizon");
        let mut rays = Vec::with_capacity((n * n) as usize);
        for j in 0..n {
            for i in 0..n {
                let x = (i as f32 + 0.5) / n as f32 * 7.8 - 3.9;
                let z = (j as f32 + 0.5) / n as f32 * 7.8 - 3.9;
                let tilt = Vec3::new(hash_noise(i, j), 0.0, hash_noise(j, i + 7)) * 0.15;
                rays.push(Ray::new(Vec3::new(x, -0.15, z), refracted + tilt));
            }
        }
        rays
    }

    /// `n` x `n` camera rays from the default scene's `above` camera over a 60-degree view
    /// of the pool: most hit the water, some the walls.
    pub fn camera_rays(&self, n: u32) -> Vec<Ray> {
        let eye = Vec3::new(2.6, 5.5, -2.6);
        let forward = (Vec3::new(-1.2, -2.5, 1.2) - eye).normalize();
        let right = forward.cross(Vec3::Y).normalize();
        let up = right.cross(forward);
        let half = (30.0f32).to_radians().tan();
        let mut rays = Vec::with_capacity((n * n) as usize);
        for j in 0..n {
            for i in 0..n {
                let u = ((i as f32 + 0.5) / n as f32 * 2.0 - 1.0) * half;
                let v = ((j as f32 + 0.5) / n as f32 * 2.0 - 1.0) * half;
                rays.push(Ray::new(eye, forward + right * u + up * v));
            }
        }
        rays
    }
}

/// Every instance's triangles carried to world space in one mesh (positions by the
/// transform, normals by its inverse transpose), instance after instance: the geometry of a
/// flattened, single-level BVH. Instances that share a mesh are copied once each.
pub fn flatten(instances: &[InstanceDesc]) -> Mesh {
    let vertices: usize = instances.iter().map(|i| i.mesh.positions.len()).sum();
    let mut positions = Vec::with_capacity(vertices);
    let mut normals = Vec::with_capacity(vertices);
    let mut indices = Vec::new();
    for inst in instances {
        let base = positions.len() as u32;
        let normal_matrix = inst.transform.matrix3.inverse().transpose();
        positions.extend(
            inst.mesh
                .positions
                .iter()
                .map(|&p| inst.transform.transform_point3(p)),
        );
        normals.extend(
            inst.mesh
                .normals
                .iter()
                .map(|&n| Vec3::from(normal_matrix * Vec3A::from(n))),
        );
        indices.extend(inst.mesh.indices.iter().map(|&i| base + i));
    }
    Mesh::new("flattened scene", positions, Some(normals), Some(indices))
        .expect("flattening valid meshes gives a valid mesh")
}
