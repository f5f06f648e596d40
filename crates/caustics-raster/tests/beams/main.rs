//! Steps 4-6 on the GPU (`caustics_raster::beams`), on lavapipe with validation on, against
//! quadratures of the single-scattering integral. The scene: water 20 m wide at y = 0, a floor at
//! y = -4, the sun 50 degrees high along +x, a camera 2 m under the water looking along +x.

mod draw;
mod flat;

mod bounce;
mod dispersion;
mod folds;
mod recording;
mod spot;
mod tessellation;

use caustics_core::medium::Medium;
use caustics_core::phase::PhaseFunction;
use caustics_raster::BeamCamera;
use glam::{DVec3, Mat4, Vec3, Vec4};

/// Relative agreement required of the flat water's in-scattering: the midpoint rule over
/// chords of about 1.4 m at sigma_t = 0.15 errs by (0.21)^2 / 24 < 0.2 %, and the pixel sees the
/// lit volume's lateral edge only at its far side, where the integrand is down by exp(-3). The
/// centre column's eye rays lie in the plane z = 0 of a row of side faces that two beams share,
/// where f32 rounding of the edge tests decides which beam holds a stretch of the ray (measured
/// 1.7 % there, at most 0.2 % elsewhere); 2 % leaves room for that.
pub const BOUND: f64 = 0.02;

pub const SIZE: u32 = 33;
pub const FLOOR_Y: f32 = -4.0;
pub const IOR: f32 = 1.33;
pub const E: Vec3 = Vec3::new(1.0, 0.8, 0.6);

/// Albedo of the floor (instance 0) for the one-bounce beams.
pub const FLOOR_ALBEDO: Vec3 = Vec3::new(0.5, 0.7, 0.9);

pub const PIXELS: [(u32, u32); 5] = [(16, 16), (16, 10), (16, 22), (10, 16), (22, 16)];

pub fn sun() -> Vec3 {
    let e = 50f32.to_radians();
    Vec3::new(e.cos(), -e.sin(), 0.0)
}

pub fn medium(g: f32) -> Medium {
    Medium {
        scattering: Vec3::new(0.05, 0.08, 0.1),
        absorption: Vec3::new(0.1, 0.07, 0.05),
        phase: PhaseFunction::HenyeyGreenstein { g },
    }
}

pub fn camera() -> BeamCamera {
    let eye = Vec3::new(-16.0, -2.0, 0.0);
    // Looking along +x with y up: right = +z, Vulkan clip space (y down, depth 0..1), a
    // 20-degree vertical field of view.
    let f = 1.0 / 10f32.to_radians().tan();
    let (near, far) = (0.1f32, 100.0f32);
    let a = far / (far - near);
    let rows = Mat4::from_cols(
        Vec4::new(0.0, 0.0, f, 0.0),
        Vec4::new(0.0, -f, 0.0, 0.0),
        Vec4::new(a, 0.0, 0.0, -a * near),
        Vec4::new(1.0, 0.0, 0.0, 0.0),
    );
    let view_proj = rows.transpose() * Mat4::from_translation(-eye);
    BeamCamera {
        position: eye,
        view_proj,
    }
}

/// The eye ray of pixel (x, y): origin and unit direction.
pub fn pixel_ray(x: u32, y: u32) -> (DVec3, DVec3) {
    let cam = camera();
    let inv = cam.view_proj.inverse().as_dmat4();
    let ndc = |p: f64| (p + 0.5) / SIZE as f64 * 2.0 - 1.0;
    let far = inv.project_point3(DVec3::new(ndc(x as f64), ndc(y as f64), 1.0));
    let o = cam.position.as_dvec3();
    (o, (far - o).normalize())
}
