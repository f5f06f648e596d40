//! The instances and rays the shared cases trace: a scene of instanced meshes (translated,
//! rotated, non-uniformly scaled and mirrored), a grid of quads, random rays about a centre.

use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::rng::Pcg32;
use caustics_core::scene::primitives::{cube, plane, sphere};
use caustics_trace::gpu_types::GpuRay;
use caustics_trace::{InstanceDesc, Ray};
use glam::{Affine3A, Quat, Vec3};

pub fn inst(mesh: &Arc<Mesh>, transform: Affine3A, mask: u32) -> InstanceDesc {
    InstanceDesc {
        mesh: mesh.clone(),
        transform,
        mask,
    }
}

pub fn random_dir(rng: &mut Pcg32) -> Vec3 {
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
pub fn rays_at(seed: u64, n: usize, centre: Vec3, radius: f32, target_radius: f32) -> Vec<GpuRay> {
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

pub fn instanced_scene() -> Vec<InstanceDesc> {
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

/// A `cells` x `cells` grid of unit quads in the xz plane at y = 0, two triangles each,
/// sharing vertices.
pub fn grid(cells: u32) -> Mesh {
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
