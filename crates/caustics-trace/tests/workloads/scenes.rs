//! The scenes the workload tests trace: flat water over a floor, wavy water over the default
//! scene's geometry, suns, hand-made and light-view caustics maps, the analytic refraction.

use std::sync::Arc;

use caustics_core::scene::primitives::plane;
use caustics_core::scene::{Light, Scene, SurfaceKind, Water, Wave};
use caustics_core::shader_types::{CausticsMapHit, Status, WaterVertex};
use caustics_core::water::{self, WaterGrid};
use caustics_raster::light_view::LightView;
use caustics_trace::workloads::CausticsMapFlags;
use caustics_trace::{CpuScene, InstanceDesc, object_instances};
use glam::{Affine3A, DVec3, Vec2, Vec3, Vec4};

use crate::{MASK_OBJECTS, MASK_WATER};

/// A water grid as vertices and indices.
pub fn grid_mesh(grid: &WaterGrid) -> (Vec<WaterVertex>, Vec<u32>) {
    (WaterVertex::from_grid(grid), grid.indices.clone())
}

pub fn flat_water(center: Vec2, height: f32, size: f32, resolution: u32) -> Water {
    Water {
        ripples: Vec::new(),
        height,
        center,
        size: Vec2::splat(size),
        resolution,
        ior: Vec3::splat(1.33),
        surface: SurfaceKind::Flat,
        time: 0.0,
    }
}

/// A wide floor at height `y` under the water, centred below `center`.
pub fn floor(center: Vec3, y: f32) -> Vec<InstanceDesc> {
    vec![InstanceDesc {
        mesh: Arc::new(plane()),
        transform: Affine3A::from_scale_rotation_translation(
            Vec3::new(40.0, 1.0, 40.0),
            glam::Quat::IDENTITY,
            Vec3::new(center.x, y, center.z),
        ),
        mask: MASK_OBJECTS,
    }]
}

/// The sun at `elevation` degrees, azimuth `azimuth` degrees from +x toward +z.
pub fn sun(elevation: f64, azimuth: f64) -> Vec3 {
    let (e, a) = (elevation.to_radians(), azimuth.to_radians());
    DVec3::new(e.cos() * a.cos(), -e.sin(), e.cos() * a.sin()).as_vec3()
}

/// A caustics map of `size` x `size` texels of the water grid seen from `light`: each texel's
/// light-view ray (caustics-raster's LightView) meets the water mesh at its position
/// (w = 1) with the interpolated water normal; texels whose ray misses the water are
/// invalid. This stands in for step 2's raster pass.
pub fn caustics_map(grid: &WaterGrid, light: &Light, size: u32) -> (Vec<Vec4>, Vec<Vec4>) {
    let mesh = Arc::new(grid.to_mesh("water"));
    let (lo, hi) = mesh.bounds();
    let mean = grid.positions.iter().map(|p| p.y).sum::<f32>() / grid.positions.len() as f32;
    let view = LightView::from_bounds(light, lo, hi, mean).unwrap();
    let scene = CpuScene::new(vec![InstanceDesc {
        mesh,
        transform: Affine3A::IDENTITY,
        mask: 1,
    }]);
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    for y in 0..size {
        for x in 0..size {
            let (o, d) = view.texel_to_ray(x, y, size);
            match scene.closest_hit(&caustics_trace::Ray::new(o - d * 1.0, d)) {
                Some(h) => {
                    positions.push(h.position.extend(1.0));
                    normals.push(h.shading_normal.extend(0.0));
                }
                None => {
                    positions.push(Vec4::ZERO);
                    normals.push(Vec4::ZERO);
                }
            }
        }
    }
    (positions, normals)
}

pub fn all_flags() -> CausticsMapFlags {
    CausticsMapFlags {
        one_bounce: true,
        reflected: true,
        dispersion: true,
        shadow_culling: true,
    }
}

pub fn count_status(records: &[CausticsMapHit], status: Status) -> usize {
    records
        .iter()
        .filter(|r| r.status() == Some(status))
        .count()
}

/// The refracted direction and Fresnel transmittance of `sun_dir` into flat water, in f64.
pub fn analytic_refraction(sun_dir: Vec3, ior: f64) -> (DVec3, f64) {
    let d = sun_dir.as_dvec3().normalize();
    let cos_i = -d.y;
    let sin_t = (1.0 - cos_i * cos_i).sqrt() / ior;
    let cos_t = (1.0 - sin_t * sin_t).sqrt();
    let horizontal = DVec3::new(d.x, 0.0, d.z).normalize_or_zero();
    let t = horizontal * sin_t - DVec3::Y * cos_t;
    let rs = (cos_i - ior * cos_t) / (cos_i + ior * cos_t);
    let rp = (ior * cos_i - cos_t) / (ior * cos_i + cos_t);
    (t, 1.0 - 0.5 * (rs * rs + rp * rp))
}

/// The default scene's geometry under wavy water (two sine waves on a 64 x 64 grid), the
/// water rectangle inset 5 cm from the pool walls so no ray starts on a wall.
pub fn wavy_default_scene() -> (Vec<InstanceDesc>, WaterGrid, Scene) {
    let scene = Scene::builtin_default();
    let water = Water {
        resolution: 64,
        size: scene.water.size - 0.1,
        surface: SurfaceKind::Waves(vec![
            Wave {
                amplitude: 0.05,
                wavelength: 1.3,
                direction_deg: 20.0,
                phase: 0.0,
                steepness: 0.0,
            },
            Wave {
                amplitude: 0.03,
                wavelength: 0.7,
                direction_deg: 110.0,
                phase: 1.0,
                steepness: 0.3,
            },
        ]),
        ..scene.water.clone()
    };
    let grid = water::generate(&water, 0.0);
    (object_instances(&scene, 0.0, MASK_OBJECTS), grid, scene)
}

/// The water grid as a traced instance (bit [`MASK_WATER`]).
pub fn water_instance(grid: &WaterGrid) -> InstanceDesc {
    InstanceDesc {
        mesh: Arc::new(grid.to_mesh("water")),
        transform: Affine3A::IDENTITY,
        mask: MASK_WATER,
    }
}

/// A 12 x 12 caustics map of flat water at y = 0 over the 4 x 4 m square at the origin:
/// every texel valid, normal up.
pub fn flat_map() -> (Vec<Vec4>, Vec<Vec4>) {
    let size = 12;
    let mut positions = Vec::new();
    for y in 0..size {
        for x in 0..size {
            let u = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) / size as f32 - 0.5;
            positions.push(Vec3::new(4.0 * u.x, 0.0, 4.0 * u.y).extend(1.0));
        }
    }
    let normals = vec![Vec4::new(0.0, 1.0, 0.0, 0.0); positions.len()];
    (positions, normals)
}
