//! Shared helpers for the criterion benchmarks in `benches/`: deterministic mesh generators
//! (a noisy sphere of a chosen triangle count, a wavy water grid, a floor with boxes) and the
//! caustic-ray workload (rays from above refracted by the water toward the floor).
//!
//! Inputs: sizes and seeds. Outputs: `caustics_core::mesh::Mesh`es, `caustics_trace`
//! instances and rays. Everything is a pure function of its arguments so runs are comparable.

use std::f32::consts::{PI, TAU};
use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::optics::refract;
use caustics_trace::{CpuScene, InstanceDesc, Ray};
use glam::{Affine3A, Quat, Vec3};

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
    0.06 * (1.7 * x + 0.4 * z).sin()
        + 0.04 * (2.9 * z - 1.1 * x).sin()
        + 0.02 * (7.0 * x + 5.0 * z).sin()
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
