//! Shared helpers for the end-to-end tests: scenes built in code for analytic checks, scene
//! files under `tests/scenes/`, and image statistics.

use std::path::PathBuf;
use std::sync::Arc;

use caustics_core::image::ImageRgb;
use caustics_core::medium::Medium;
use caustics_core::mesh::Mesh;
use caustics_core::phase::PhaseFunction;
use caustics_core::scene::{
    Camera, Environment, Light, Object, ObjectPart, RenderSettings, Scene, SurfaceKind, Transform,
    Water, Wave, primitives,
};
use caustics_reference::{RenderOptions, Sampler};
use glam::{Affine3A, Vec2, Vec3};

/// The folder of scene files.
pub fn scenes_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenes")
}

/// Loads `tests/scenes/NAME.toml`.
pub fn load_scene(name: &str) -> Scene {
    let path = scenes_dir().join(format!("{name}.toml"));
    caustics_core::scene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The sun's travel direction for an elevation in degrees, azimuth along +x.
pub fn sun(elevation_deg: f32) -> Vec3 {
    let e = elevation_deg.to_radians();
    Vec3::new(e.cos(), -e.sin(), 0.0)
}

/// An object made of one primitive mesh.
pub fn object(mesh: Mesh, translation: Vec3, scale: Vec3, albedo: Vec3) -> Object {
    Object {
        source: mesh.name.clone(),
        parts: vec![ObjectPart {
            mesh: Arc::new(mesh),
            local: Affine3A::IDENTITY,
            albedo,
        }],
        transform: Transform {
            translation,
            rotation_deg: Vec3::ZERO,
            scale,
        },
        animation: None,
    }
}

/// Flat water of `size` x `size` metres at y = 0 over a floor plane at `-depth` that is
/// wide enough to catch all refracted light, lit by a sun of irradiance `e`.
pub fn flat_water(size: f32, depth: f32, sun_dir: Vec3, e: Vec3, medium: Medium) -> Scene {
    Scene {
        camera: Camera {
            position: Vec3::new(0.0, 1.0, 0.0),
            look_at: Vec3::ZERO,
            fov_y_deg: 40.0,
        },
        camera_presets: Vec::new(),
        preset_render: Vec::new(),
        light: Light::Directional {
            direction: sun_dir.normalize(),
            irradiance: e,
        },
        water: Water {
            ripples: Vec::new(),
            height: 0.0,
            center: Vec2::ZERO,
            size: Vec2::splat(size),
            resolution: 8,
            ior: Vec3::splat(1.33),
            surface: SurfaceKind::Flat,
            time: 0.0,
        },
        medium,
        objects: vec![object(
            primitives::plane(),
            Vec3::new(0.0, -depth, 0.0),
            Vec3::splat(size * 4.0),
            Vec3::splat(0.5),
        )],
        render: RenderSettings {
            width: 32,
            height: 32,
            ..RenderSettings::default()
        },
        environment: Environment::default(),
        source: None,
    }
}

/// `water` with two small sine waves on a 64 x 64 grid: caustics with a known, smooth
/// structure for convergence and noise tests.
pub fn wavy_water(water: &Water) -> Water {
    Water {
        resolution: 64,
        surface: SurfaceKind::Waves(vec![
            Wave {
                amplitude: 0.02,
                wavelength: 0.9,
                direction_deg: 20.0,
                phase: 0.0,
                steepness: 0.0,
            },
            Wave {
                amplitude: 0.015,
                wavelength: 0.6,
                direction_deg: 110.0,
                phase: 1.0,
                steepness: 0.0,
            },
        ]),
        ..water.clone()
    }
}

/// An underwater camera looking down at the floor of [`flat_water`] (depth 1).
pub fn below_floor_camera() -> Camera {
    Camera {
        position: Vec3::new(0.5, -0.3, 0.0),
        look_at: Vec3::new(0.5, -1.0, 0.3),
        fov_y_deg: 50.0,
    }
}

/// A clear medium with RGB absorption, isotropic.
pub fn absorbing(absorption: Vec3) -> Medium {
    Medium {
        scattering: Vec3::ZERO,
        absorption,
        phase: PhaseFunction::Isotropic,
    }
}

/// Render options for a test: small, fixed seed, stratified photons.
pub fn options(width: u32, height: u32, photons: u64, seed: u64) -> RenderOptions {
    RenderOptions {
        width,
        height,
        photons,
        kernel_radius: 0.0,
        samples_per_pixel: 4,
        seed,
        time: 0.0,
        bounce: false,
        bounce_lobe: caustics_reference::BounceLobe::Diffuse,
        reflected: true,
        sampler: Sampler::Stratified,
        beam_stride: 1,
    }
}

/// Mean of the pixels in the window `[x0, x1) x [y0, y1)`.
pub fn window_mean(image: &ImageRgb, x0: u32, y0: u32, x1: u32, y1: u32) -> Vec3 {
    let mut sum = [0f64; 3];
    for y in y0..y1 {
        for x in x0..x1 {
            let p = image.get(x, y);
            sum[0] += p.x as f64;
            sum[1] += p.y as f64;
            sum[2] += p.z as f64;
        }
    }
    let n = ((x1 - x0) * (y1 - y0)) as f64;
    Vec3::new(
        (sum[0] / n) as f32,
        (sum[1] / n) as f32,
        (sum[2] / n) as f32,
    )
}

/// Root-mean-square of the per-pixel luminance difference of two images.
pub fn rms_difference(a: &ImageRgb, b: &ImageRgb) -> f64 {
    let n = a.pixels.len() as f64;
    let s: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| {
            let d = (*p - *q).dot(Vec3::splat(1.0 / 3.0)) as f64;
            d * d
        })
        .sum();
    (s / n).sqrt()
}

/// Exact unpolarised Fresnel reflectance, written out independently of caustics-core so the
/// tests check the renderer against a second implementation.
pub fn fresnel(cos_i: f64, n1: f64, n2: f64) -> f64 {
    let sin_t = n1 / n2 * (1.0 - cos_i * cos_i).max(0.0).sqrt();
    if sin_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin_t * sin_t).sqrt();
    let rs = (n1 * cos_i - n2 * cos_t) / (n1 * cos_i + n2 * cos_t);
    let rp = (n2 * cos_i - n1 * cos_t) / (n2 * cos_i + n1 * cos_t);
    0.5 * (rs * rs + rp * rp)
}
