//! Flat water under the sun: pixel radiance against the single-scattering integral within
//! BOUND, failing it when an ablation drops a term, and ended at the occluders' surface.

use caustics_core::medium::Medium;
use caustics_core::optics::fresnel_dielectric;
use caustics_core::scene::SurfaceKind;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{MemoryLocation, vk};
use caustics_raster::BeamSettings;
use glam::{DVec3, Vec4};

use crate::draw::{mesh, render, render_occluded, upload};
use crate::{BOUND, E, FLOOR_Y, IOR, PIXELS, SIZE, camera, medium, pixel_ray, sun};

/// The single-scattering integral along pixel (x, y)'s eye ray through the lit volume of
/// flat water: sigma_s p(theta) E T r exp(-sigma_t (l_light + s)) ds, r = cos(theta_i) /
/// cos(theta_t) the beam's perpendicular compression, by the midpoint rule on 40 000 steps.
pub fn reference(x: u32, y: u32, med: &Medium) -> DVec3 {
    reference_until(x, y, med, f64::INFINITY)
}

/// [`reference`] over the eye ray's first `t_max` metres.
pub fn reference_until(x: u32, y: u32, med: &Medium, t_max: f64) -> DVec3 {
    let (o, v) = pixel_ray(x, y);
    let FlatPath { d, t, r, .. } = flat_path();
    let phase = med.phase.eval((d.dot(-v)) as f32) as f64;
    let (ss, st) = (med.scattering.as_dvec3(), med.extinction().as_dvec3());
    let (steps, len) = (40_000, 60.0);
    let ds = len / steps as f64;
    let mut sum = DVec3::ZERO;
    for i in 0..steps {
        let s = (i as f64 + 0.5) * ds;
        let p = o + v * s;
        if s > t_max || p.y > 0.0 || p.y < FLOOR_Y as f64 {
            continue;
        }
        let back = p.y / d.y;
        let w = p - d * back;
        if w.x.abs() > 10.0 || w.z.abs() > 10.0 {
            continue;
        }
        let ext = (-st * (back + s)).exp();
        sum += ss * phase * E.as_dvec3() * t * r * ext * ds;
    }
    sum
}

/// The sun's light in flat water: its refracted direction `d`, the cosine of the refraction
/// angle, the Fresnel transmittance `t` and the beam's perpendicular compression `r =
/// cos(theta_i) / cos(theta_t)`.
pub struct FlatPath {
    pub d: DVec3,
    pub cos_t: f64,
    pub t: f64,
    pub r: f64,
}

pub fn flat_path() -> FlatPath {
    let cos_i = -sun().as_dvec3().y;
    let sin_t = (1.0 - cos_i * cos_i).sqrt() / IOR as f64;
    let cos_t = (1.0 - sin_t * sin_t).sqrt();
    FlatPath {
        d: DVec3::new(sin_t, -cos_t, 0.0),
        cos_t,
        t: 1.0 - fresnel_dielectric(cos_i as f32, 1.0, IOR) as f64,
        r: cos_i / cos_t,
    }
}

/// The largest relative error over PIXELS and channels.
pub fn worst(image: &[[f32; 4]], med: &Medium) -> f64 {
    worst_against("", |i| image[i], |x, y| reference(x, y, med))
}

/// The largest relative error over PIXELS and channels of `got` (by pixel index) against
/// `want` (by pixel), each logged after `label`.
pub fn worst_against(
    label: &str,
    got: impl Fn(usize) -> [f32; 4],
    want: impl Fn(u32, u32) -> DVec3,
) -> f64 {
    let mut worst = 0.0f64;
    for (x, y) in PIXELS {
        let got = got((x + SIZE * y) as usize);
        let want = want(x, y);
        for c in 0..3 {
            let rel = (got[c] as f64 - want[c]).abs() / want[c];
            eprintln!(
                "{label}pixel ({x}, {y}) channel {c}: gpu {} reference {} rel {rel:.4}",
                got[c], want[c]
            );
            worst = worst.max(rel);
        }
    }
    worst
}

#[test]
fn flat_water_in_scattering_matches_the_single_scattering_integral_and_ablations_fail() {
    let ctx = validated_context();
    let m = mesh(SurfaceKind::Flat);
    let b = upload(&ctx, &m);
    let settings = BeamSettings::new(SIZE, SIZE);
    let hg = medium(0.8);
    let (image, _) = render(&ctx, &m, &b, &settings, &hg);
    let err = worst(&image, &hg);
    assert!(err < BOUND, "in-scattering off by {err} (bound {BOUND})");

    let ignore = BeamSettings {
        ignore_compression: true,
        ..settings
    };
    let (image, _) = render(&ctx, &m, &b, &ignore, &hg);
    let err = worst(&image, &hg);
    assert!(
        err > 3.0 * BOUND,
        "ignoring the compression ratio went unnoticed ({err})"
    );

    let (image, _) = render(&ctx, &m, &b, &settings, &medium(0.0));
    let err = worst(&image, &hg);
    assert!(
        err > 3.0 * BOUND,
        "an isotropic phase function went unnoticed ({err})"
    );

    let back = BeamSettings {
        blend_back_faces: true,
        ..settings
    };
    let (image, _) = render(&ctx, &m, &b, &back, &hg);
    let err = worst(&image, &hg);
    assert!(
        err > 3.0 * BOUND,
        "blending back faces went unnoticed ({err})"
    );
    drop(b);
    assert_clean(ctx);
}

/// The hulls end each eye ray at the surface its pixel sees (`BeamInputs::occluders`): with
/// a surface 12 m along every eye ray (the rays enter the lit volume about 7 m out, and the
/// first 12 m hold about 55 % of their light), the pixels match the single-scattering
/// integral over those 12 m within BOUND, and differ from the unoccluded ones by far more.
#[test]
fn occluders_end_the_eye_rays() {
    const T_MAX: f64 = 12.0;
    let ctx = validated_context();
    let m = mesh(SurfaceKind::Flat);
    let b = upload(&ctx, &m);
    let settings = BeamSettings::new(SIZE, SIZE);
    let hg = medium(0.8);
    let cam = camera();
    let forward = (cam.view_proj.row(3).truncate()).normalize();
    let surfaces: Vec<Vec4> = (0..SIZE * SIZE)
        .map(|k| {
            let (o, v) = pixel_ray(k % SIZE, k / SIZE);
            let p = (o + v * T_MAX).as_vec3();
            p.extend((p - cam.position).dot(forward))
        })
        .collect();
    let occluders = ctx
        .create_buffer_with_data(
            &surfaces,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
            MemoryLocation::GpuOnly,
            "test occluders",
        )
        .unwrap();
    let (open, _) = render(&ctx, &m, &b, &settings, &hg);
    let (occluded, _) = render_occluded(&ctx, &m, &b, &settings, &hg, Some(&occluders));
    let mut worst = 0.0f64;
    let mut least_cut = f64::INFINITY;
    for (x, y) in PIXELS {
        let k = (x + SIZE * y) as usize;
        let want = reference_until(x, y, &hg, T_MAX);
        let full = reference(x, y, &hg);
        assert!(
            want.min_element() > 0.0,
            "pixel ({x}, {y}) sees no light before the occluder: the test would say nothing"
        );
        for c in 0..3 {
            let rel = (occluded[k][c] as f64 - want[c]).abs() / want[c];
            eprintln!(
                "pixel ({x}, {y}) channel {c}: occluded {} reference {} (unoccluded {} / {})",
                occluded[k][c], want[c], open[k][c], full[c]
            );
            worst = worst.max(rel);
            least_cut = least_cut.min(open[k][c] as f64 / occluded[k][c] as f64 - 1.0);
        }
    }
    assert!(
        worst < BOUND,
        "occluded in-scattering off by {worst} (bound {BOUND})"
    );
    assert!(
        least_cut > 3.0 * BOUND,
        "the occluders cut only {least_cut} of the light: the test would miss a pass ignoring them"
    );
    drop((b, occluders));
    assert_clean(ctx);
}
