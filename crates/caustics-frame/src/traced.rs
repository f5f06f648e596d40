//! The traced scene: the objects (ray mask [`MASK_OBJECTS`]) then the water surface (mask
//! [`MASK_WATER`], the last instance, deformable), their world bounds, and the per-instance
//! data every stage reads ([`SceneData`]).

use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::scene::Scene;
use caustics_core::water;
use caustics_gpu::Buffer;
use caustics_trace::workloads::SceneAttributes;
use caustics_trace::{InstanceDesc, object_instances};
use glam::{Affine3A, Vec3};

/// Ray mask bit of the water surface instance (caustics-reference's `MASK_WATER`).
pub(crate) const MASK_WATER: u32 = 1;
/// Ray mask of every scene object (caustics-reference's `MASK_OBJECTS`). Steps 1 and 3, their
/// shadow culling and the splat's straight G-buffer trace the objects alone.
pub(crate) const MASK_OBJECTS: u32 = 2;
/// Both: the camera's primary rays and the sun visibility of the direct light, which the
/// water surface blocks as in the reference (light under the water is surface caustics).
pub(crate) const MASK_ALL: u32 = MASK_WATER | MASK_OBJECTS;
/// The traced scene's per-instance data, which every stage reads.
pub(crate) struct SceneData {
    pub(crate) attributes: SceneAttributes,
    /// Albedo per object part (instance), for the G-buffers and the one-bounce light.
    pub(crate) colours: Buffer,
    pub(crate) instance_count: u32,
    /// The water surface's instance index in the traced scene (after the objects).
    pub(crate) water_instance: u32,
}

/// The traced scene at time `t`: the objects (mask [`MASK_OBJECTS`]) and then the water
/// surface of `grid` (mask [`MASK_WATER`], world space), its last instance.
pub(crate) fn scene_instances(scene: &Scene, t: f32, grid: &water::WaterGrid) -> Vec<InstanceDesc> {
    let mut instances = object_instances(scene, t, MASK_OBJECTS);
    instances.push(InstanceDesc {
        mesh: Arc::new(Mesh {
            name: "water surface".to_string(),
            positions: grid.positions.clone(),
            normals: grid.normals.clone(),
            indices: grid.indices.clone(),
        }),
        transform: Affine3A::IDENTITY,
        mask: MASK_WATER,
    });
    instances
}

/// The world bounds of `instances` (each mesh's box, transformed); a point at the origin
/// when there are none.
pub(crate) fn instances_bounds(instances: &[InstanceDesc]) -> (Vec3, Vec3) {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for inst in instances {
        if inst.mesh.positions.is_empty() {
            continue;
        }
        let (a, b) = inst.mesh.bounds();
        for k in 0..8 {
            let corner = Vec3::new(
                if k & 1 == 0 { a.x } else { b.x },
                if k & 2 == 0 { a.y } else { b.y },
                if k & 4 == 0 { a.z } else { b.z },
            );
            let w = inst.transform.transform_point3(corner);
            lo = lo.min(w);
            hi = hi.max(w);
        }
    }
    if lo.is_finite() && hi.is_finite() {
        (lo, hi)
    } else {
        (Vec3::ZERO, Vec3::ZERO)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_traced_scene_is_the_objects_then_the_water_and_its_bounds_hold_both() {
        let scene = Scene::builtin_default();
        let grid = water::generate(&scene.water, 0.0);
        let instances = scene_instances(&scene, 0.0, &grid);
        let (water, objects) = instances.split_last().expect("instances");
        assert_eq!(water.mask, MASK_WATER);
        assert_eq!(water.mesh.positions.len(), grid.positions.len());
        assert!(objects.iter().all(|i| i.mask == MASK_OBJECTS));
        // The pool: walls 4.3 m out, rising 0.6 m above the water; the rocks sunk into the
        // floor at -2.5 m reach below it.
        let (lo, hi) = instances_bounds(&instances);
        for (got, want) in [
            (glam::Vec2::new(lo.x, lo.z), -4.3),
            (glam::Vec2::new(hi.x, hi.z), 4.3),
        ] {
            assert!(
                (got - glam::Vec2::splat(want)).abs().max_element() < 1e-4,
                "{got}"
            );
        }
        assert!(
            (hi.y - 0.6).abs() < 1e-4 && lo.y < -2.5 && lo.y > -3.0,
            "{lo} {hi}"
        );
        // A rotated box's bounds are those of its transformed corners; none gives a point.
        let cube = InstanceDesc {
            transform: Affine3A::from_rotation_y(std::f32::consts::FRAC_PI_4),
            ..objects[0].clone()
        };
        let (a, b) = instances_bounds(std::slice::from_ref(&cube));
        let (ma, mb) = cube.mesh.bounds();
        let half = 0.5 * (mb - ma);
        let reach = (half.x * half.x + half.z * half.z).sqrt();
        assert!(b.x - a.x > 2.0 * reach * 0.99 || b.z - a.z > 2.0 * reach * 0.99);
        assert_eq!(instances_bounds(&[]), (Vec3::ZERO, Vec3::ZERO));
    }
}
