//! The CPU reference renderer against analytic values, energy conservation and its own
//! convergence. These are the checks that make it an oracle for the GPU pipeline.

use caustics_core::medium::Medium;
use caustics_core::phase::PhaseFunction;
use caustics_core::scene::Camera;
use caustics_reference::{PinholeCamera, Sampler, render};
use caustics_tests::*;
use glam::{Vec2, Vec3};

const E: Vec3 = Vec3::new(1000.0, 800.0, 600.0);
const N_WATER: f64 = 1.33;

fn no_progress(_: f64) {}

/// Sun at 50 degrees elevation: incidence 40 degrees on flat water.
fn incidence() -> (f64, f64) {
    let cos_i = 40f64.to_radians().cos();
    let sin_t = 40f64.to_radians().sin() / N_WATER;
    (cos_i, (1.0 - sin_t * sin_t).sqrt())
}

fn assert_close(got: Vec3, want: Vec3, tolerance: f32, what: &str) {
    let rel = ((got - want) / want).abs().max_element();
    assert!(
        rel < tolerance,
        "{what}: got {got}, want {want} (relative error {rel:.4})"
    );
}

#[test]
fn flat_floor_irradiance_light_traced_from_below() {
    let scene = flat_water(4.0, 1.0, sun(50.0), E, Medium::VACUUM);
    // Refraction shifts the lit patch by tan(theta_t) = 0.55 m along +x; look at its middle.
    let camera = Camera {
        position: Vec3::new(0.5, -0.6, 0.0),
        look_at: Vec3::new(0.5, -1.0, 0.01),
        fov_y_deg: 40.0,
    };
    let layers = render(&scene, &camera, &options(32, 32, 400_000, 1), &no_progress).unwrap();
    let (cos_i, _) = incidence();
    let t = 1.0 - fresnel(cos_i, 1.0, N_WATER);
    // Floor irradiance E T cos(theta_i); diffuse radiance albedo/pi times that.
    let want = E * (0.5 / std::f64::consts::PI * t * cos_i) as f32;
    assert_close(layers.surface_caustics.mean(), want, 0.01, "floor radiance");
    assert_eq!(
        layers.direct.mean(),
        Vec3::ZERO,
        "no direct sun reaches under flat water"
    );
    assert_eq!(
        layers.volumetric.mean(),
        Vec3::ZERO,
        "vacuum scatters nothing"
    );
}

#[test]
fn flat_floor_irradiance_by_photon_density_from_above() {
    let scene = flat_water(4.0, 1.0, sun(50.0), E, Medium::VACUUM);
    // Looking straight down through the water at the middle of the lit patch.
    let camera = Camera {
        position: Vec3::new(0.5, 1.0, 0.0),
        look_at: Vec3::new(0.5, -1.0, 0.01),
        fov_y_deg: 20.0,
    };
    let layers = render(&scene, &camera, &options(32, 32, 400_000, 1), &no_progress).unwrap();
    let (cos_i, _) = incidence();
    let floor = 0.5 / std::f64::consts::PI * (1.0 - fresnel(cos_i, 1.0, N_WATER)) * cos_i;
    // Leaving the water the radiance keeps (1 - F) and is divided by n^2.
    let view = (1.0 - fresnel(1.0, 1.0, N_WATER)) / (N_WATER * N_WATER);
    let want = E * (floor * view) as f32;
    let got = window_mean(&layers.surface_caustics, 8, 8, 24, 24);
    assert_close(got, want, 0.02, "floor radiance seen through the water");
}

/// Single-scattered radiance along an underwater eye ray `c + t w`, by midpoint quadrature
/// of sigma_s p E_perp exp(-sigma_t (l_light + t)) over the part inside the water rectangle,
/// for flat water at y = 0 of half-size `half` and a sun at 50 degrees along +x.
fn in_scatter_quadrature(medium: &Medium, c: Vec3, w: Vec3, t_max: f64, half: f64) -> Vec3 {
    let (cos_i, cos_t) = incidence();
    let sin_t = (1.0 - cos_t * cos_t).sqrt();
    let d_t = Vec3::new(sin_t as f32, -cos_t as f32, 0.0);
    let e_perp = (1.0 - fresnel(cos_i, 1.0, N_WATER)) * cos_i / cos_t;
    let phase = medium.phase.eval(d_t.dot(-w)) as f64;
    let sigma_t = medium.extinction();
    let steps = 20_000;
    let h = t_max / steps as f64;
    let mut sum = [0f64; 3];
    for k in 0..steps {
        let t = (k as f64 + 0.5) * h;
        let x = c + w * t as f32;
        if x.x.abs() as f64 > half || x.z.abs() as f64 > half || x.y >= 0.0 {
            continue;
        }
        let l_light = -x.y as f64 / cos_t;
        let entry = x - d_t * l_light as f32;
        if entry.x.abs() as f64 > half || entry.z.abs() as f64 > half {
            continue;
        }
        for ch in 0..3 {
            let s = medium.scattering[ch] as f64;
            let st = sigma_t[ch] as f64;
            sum[ch] += s * phase * E[ch] as f64 * e_perp * (-st * (l_light + t)).exp() * h;
        }
    }
    Vec3::new(sum[0] as f32, sum[1] as f32, sum[2] as f32)
}

fn murky() -> Medium {
    Medium {
        scattering: Vec3::new(0.30, 0.20, 0.10),
        absorption: Vec3::new(0.15, 0.05, 0.02),
        phase: PhaseFunction::HenyeyGreenstein { g: 0.5 },
    }
}

#[test]
fn in_scattering_light_traced_matches_quadrature() {
    let medium = murky();
    let scene = flat_water(6.0, 3.0, sun(50.0), E, medium);
    let camera = Camera {
        position: Vec3::new(-1.5, -0.6, 0.0),
        look_at: Vec3::new(2.0, -0.6, 0.0),
        fov_y_deg: 8.0,
    };
    let (w, h) = (16, 16);
    let cam = PinholeCamera::new(&camera, w, h).unwrap();
    let mut want = Vec3::ZERO;
    for y in 4..12 {
        for x in 4..12 {
            let dir = cam.ray_direction(Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
            // The eye ray leaves the water rectangle at x = 3 (or through its side in z).
            want += in_scatter_quadrature(&medium, camera.position, dir, 6.0, 3.0) / 64.0;
        }
    }
    // Every beam splatted, and every fourth one at four times the weight (the default).
    for (photons, beam_stride) in [(1_000_000, 1), (2_000_000, 4)] {
        let mut o = options(w, h, photons, 1);
        o.beam_stride = beam_stride;
        let layers = render(&scene, &camera, &o, &no_progress).unwrap();
        let got = window_mean(&layers.volumetric, 4, 4, 12, 12);
        // Measured: 0.2 % error at 2M photons over four seeds, so 1 % leaves room for noise
        // while a constant phase function (3x too bright here) or a missing extinction term
        // fails.
        assert_close(
            got,
            want,
            0.01,
            &format!("in-scattered radiance (light traced, stride {beam_stride})"),
        );
    }
}

#[test]
fn in_scattering_by_fluence_grid_matches_quadrature() {
    let medium = murky();
    let depth = 2.0;
    let scene = flat_water(6.0, depth, sun(50.0), E, medium);
    // Looking down at 60 degrees from the horizontal, away from the sun.
    let camera = Camera {
        position: Vec3::new(0.0, 0.5, 0.0),
        look_at: Vec3::new(-0.5774, -0.5, 0.0),
        fov_y_deg: 6.0,
    };
    let (w, h) = (16, 16);
    let layers = render(&scene, &camera, &options(w, h, 1_000_000, 1), &no_progress).unwrap();
    let cam = PinholeCamera::new(&camera, w, h).unwrap();
    let mut want = Vec3::ZERO;
    for y in 4..12 {
        for x in 4..12 {
            let v = cam.ray_direction(Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
            // Refract the eye ray at y = 0.
            let hit = camera.position + v * (camera.position.y / -v.y);
            let cos_v = -v.y as f64;
            let eta = 1.0 / N_WATER;
            let cos_r = (1.0 - eta * eta * (1.0 - cos_v * cos_v)).sqrt();
            let r = (v * eta as f32 + Vec3::Y * (eta * cos_v - cos_r) as f32).normalize();
            let to_floor = depth as f64 / cos_r;
            let view = (1.0 - fresnel(cos_v, 1.0, N_WATER)) / (N_WATER * N_WATER);
            want += in_scatter_quadrature(&medium, hit, r, to_floor, 3.0) * (view / 64.0) as f32;
        }
    }
    let got = window_mean(&layers.volumetric, 4, 4, 12, 12);
    assert_close(got, want, 0.03, "in-scattered radiance (fluence grid)");
}

/// A closed pool: flat water filling a 4 x 4 m basin 1 m deep, walls rising above it.
fn closed_pool(sun_dir: Vec3, medium: Medium) -> caustics_core::scene::Scene {
    let mut scene = flat_water(4.0, 1.0, sun_dir, E, medium);
    scene.objects[0].transform.scale = Vec3::splat(4.0);
    let wall = |x: f32, z: f32, sx: f32, sz: f32| {
        object(
            caustics_core::scene::primitives::cube(),
            Vec3::new(x, -0.25, z),
            Vec3::new(sx, 1.5, sz),
            Vec3::splat(0.5),
        )
    };
    scene.objects.push(wall(2.1, 0.0, 0.2, 4.4));
    scene.objects.push(wall(-2.1, 0.0, 0.2, 4.4));
    scene.objects.push(wall(0.0, 2.1, 4.4, 0.2));
    scene.objects.push(wall(0.0, -2.1, 4.4, 0.2));
    scene
}

#[test]
fn energy_in_a_closed_pool() {
    // Overhead sun: every photon enters the water and travels exactly 1 m to the floor.
    let absorption = Vec3::new(0.1, 0.2, 0.4);
    let scene = closed_pool(Vec3::NEG_Y, absorbing(absorption));
    let camera = scene.camera;
    let layers = render(&scene, &camera, &options(8, 8, 200_000, 3), &no_progress).unwrap();
    let s = layers.stats.photons;
    let t0 = 1.0 - fresnel(1.0, 1.0, N_WATER);
    let incident = E * 16.0;
    assert_close(
        s.flux_into_water,
        incident * t0 as f32,
        0.01,
        "flux through the surface",
    );
    let attenuation = Vec3::new((-0.1f32).exp(), (-0.2f32).exp(), (-0.4f32).exp());
    assert_close(
        s.flux_on_wet_surfaces,
        incident * t0 as f32 * attenuation,
        0.01,
        "flux on the floor",
    );

    // Oblique sun, no extinction: all flux that enters lands on the floor or the walls.
    let scene = closed_pool(sun(35.0), Medium::VACUUM);
    let layers = render(&scene, &camera, &options(8, 8, 200_000, 3), &no_progress).unwrap();
    let s = layers.stats.photons;
    assert!(
        s.flux_into_water.x > 0.3 * incident.x * t0 as f32,
        "walls shadow only part of the water"
    );
    assert_close(
        s.flux_on_wet_surfaces,
        s.flux_into_water,
        0.001,
        "flux is conserved under water",
    );
}

#[test]
fn light_tracing_error_falls_as_one_over_sqrt_photons() {
    let mut scene = flat_water(4.0, 1.0, sun(50.0), E, Medium::VACUUM);
    scene.water = wavy_water(&scene.water);
    let camera = below_floor_camera();
    let noise = |photons: u64, sampler: Sampler| {
        let mut o = options(24, 24, photons, 1);
        o.sampler = sampler;
        let a = render(&scene, &camera, &o, &no_progress).unwrap();
        o.seed = 2;
        let b = render(&scene, &camera, &o, &no_progress).unwrap();
        rms_difference(&a.surface_caustics, &b.surface_caustics)
    };
    // Independent photons: the difference of two seeds is pure noise, 1/sqrt(N).
    let ratio = noise(200_000, Sampler::Random) / noise(50_000, Sampler::Random);
    assert!(
        (0.4..0.62).contains(&ratio),
        "4x photons changed the noise by {ratio:.3}, expected ~0.5"
    );
    // The default stratified photons converge at least as fast.
    let ratio = noise(200_000, Sampler::Stratified) / noise(50_000, Sampler::Stratified);
    assert!(
        ratio < 0.6,
        "stratified: 4x photons changed the noise by {ratio:.3}"
    );
}

#[test]
fn two_seeds_agree_within_their_noise() {
    let mut scene = flat_water(4.0, 1.0, sun(50.0), E, murky());
    scene.water = wavy_water(&scene.water);
    let camera = below_floor_camera();
    let a = render(&scene, &camera, &options(32, 32, 200_000, 1), &no_progress).unwrap();
    let b = render(&scene, &camera, &options(32, 32, 200_000, 2), &no_progress).unwrap();
    for (name, x, y) in [
        ("surface caustics", &a.surface_caustics, &b.surface_caustics),
        ("volumetric", &a.volumetric, &b.volumetric),
    ] {
        let n = x.pixels.len() as f64;
        let diff: Vec<f64> = x
            .pixels
            .iter()
            .zip(&y.pixels)
            .map(|(p, q)| (p.x - q.x) as f64)
            .collect();
        let mean = diff.iter().sum::<f64>() / n;
        let sd = (diff.iter().map(|d| (d - mean) * (d - mean)).sum::<f64>() / (n - 1.0)).sqrt();
        assert!(
            sd > 0.0,
            "{name}: different seeds must give different noise"
        );
        assert!(
            mean.abs() < 4.0 * sd / n.sqrt(),
            "{name}: seeds disagree by {mean} (noise {sd})"
        );
        assert!(x.mean().x > 0.0, "{name} is black");
    }
}

#[test]
fn layers_add_up_and_renders_repeat_bit_for_bit() {
    let mut scene = flat_water(4.0, 1.0, sun(50.0), E, murky());
    scene.water = wavy_water(&scene.water);
    let camera = Camera {
        position: Vec3::new(-2.5, 1.0, 0.3),
        look_at: Vec3::new(0.5, -1.0, 0.0),
        fov_y_deg: 50.0,
    };
    let o = options(24, 16, 50_000, 5);
    let a = render(&scene, &camera, &o, &no_progress).unwrap();
    let b = render(&scene, &camera, &o, &no_progress).unwrap();
    assert_eq!(a.beauty.pixels, b.beauty.pixels, "same seed, same image");
    for i in 0..a.beauty.pixels.len() {
        let sum = a.direct.pixels[i]
            + a.surface_caustics.pixels[i]
            + a.volumetric.pixels[i]
            + a.environment.pixels[i];
        assert!(
            (sum - a.beauty.pixels[i]).abs().max_element() <= 1e-4 * sum.max_element().max(1.0)
        );
    }
    assert!(
        a.environment.mean().max_element() > 0.0,
        "the sky reflects in the water"
    );
    assert!(a.surface_caustics.mean().max_element() > 0.0);
    assert!(a.volumetric.mean().max_element() > 0.0);
}

#[test]
fn one_diffuse_bounce_lights_what_direct_caustics_cannot() {
    // Overhead sun: the pool walls are parallel to the light, so only bounced light from the
    // floor can reach them.
    let scene = closed_pool(Vec3::NEG_Y, Medium::VACUUM);
    let camera = Camera {
        position: Vec3::new(-1.5, -0.5, 0.0),
        look_at: Vec3::new(2.0, -0.5, 0.0),
        fov_y_deg: 10.0,
    };
    let mut o = options(16, 16, 200_000, 1);
    let plain = render(&scene, &camera, &o, &no_progress).unwrap();
    o.bounce = true;
    let bounced = render(&scene, &camera, &o, &no_progress).unwrap();
    // The camera looks at the +x wall under water.
    assert_eq!(
        plain.surface_caustics.mean(),
        Vec3::ZERO,
        "no first-order caustics on the walls"
    );
    assert!(
        bounced.surface_caustics.mean().x > 0.0,
        "the bounce lights the wall"
    );
    let floor = plain.stats.photons.flux_on_wet_surfaces;
    let extra = bounced.stats.photons.flux_on_wet_surfaces - floor;
    // The floor (albedo 0.5) re-emits half its flux; part of it escapes through the water.
    assert!(
        extra.x > 0.1 * floor.x && extra.x < 0.5 * floor.x,
        "bounced flux {extra} of {floor}"
    );
}

#[test]
fn reflected_caustics_land_above_the_water_and_can_be_switched_off() {
    let scene = closed_pool(sun(30.0), Medium::VACUUM);
    let camera = scene.camera;
    let mut o = options(8, 8, 200_000, 1);
    let on = render(&scene, &camera, &o, &no_progress)
        .unwrap()
        .stats
        .photons;
    o.reflected = false;
    let off = render(&scene, &camera, &o, &no_progress)
        .unwrap()
        .stats
        .photons;
    assert!(
        on.flux_on_dry_surfaces.x > 0.0,
        "the far wall catches the reflection"
    );
    assert_eq!(off.flux_on_dry_surfaces, Vec3::ZERO);
    // The reflected flux is F(60 deg) of what reached the water, at most.
    let f = fresnel(60f64.to_radians().cos(), 1.0, N_WATER) as f32;
    let reaching = on.flux_into_water / (1.0 - f);
    assert!(
        on.flux_on_dry_surfaces.x <= f * reaching.x * 1.001,
        "{} > {}",
        on.flux_on_dry_surfaces,
        f * reaching
    );
    assert_eq!(
        on.flux_on_wet_surfaces, off.flux_on_wet_surfaces,
        "the toggle leaves the refracted light alone"
    );
}

#[test]
fn animated_objects_move_between_frames() {
    let scene = caustics_core::scene::Scene::builtin_default();
    let camera = *scene.camera_named("below").unwrap();
    let mut o = options(48, 27, 50_000, 1);
    let a = render(&scene, &camera, &o, &no_progress).unwrap();
    o.time = 1.0;
    let b = render(&scene, &camera, &o, &no_progress).unwrap();
    // The bobbing box and the ocean both change the image.
    assert!(rms_difference(&a.beauty, &b.beauty) > 0.01 * a.beauty.mean().x as f64);
    let moving = scene
        .objects
        .iter()
        .find(|o| o.animation.is_some())
        .expect("an animated object");
    let p0 = moving.world_transform(0.0).translation;
    let p1 = moving.world_transform(1.0).translation;
    assert!((p1 - p0).length() > 0.05, "the box bobs: {p0} -> {p1}");
}

#[test]
fn the_sky_lights_surfaces_only_when_asked() {
    // Overhead sun: the underwater walls get neither direct sun nor first-order caustics, so
    // all their light in the environment layer is skylight through the water.
    let mut scene = closed_pool(Vec3::NEG_Y, murky());
    let camera = Camera {
        position: Vec3::new(-1.5, -0.5, 0.0),
        look_at: Vec3::new(2.0, -0.5, 0.0),
        fov_y_deg: 10.0,
    };
    let o = options(16, 16, 50_000, 1);
    scene.environment.lights_scene = true;
    let lit = render(&scene, &camera, &o, &no_progress).unwrap();
    scene.environment.lights_scene = false;
    let dark = render(&scene, &camera, &o, &no_progress).unwrap();
    assert_eq!(
        dark.environment.mean(),
        Vec3::ZERO,
        "a backdrop sky lights nothing"
    );
    let sky = lit.environment.mean();
    assert!(
        sky.min_element() > 0.0,
        "skylight reaches the walls through the water"
    );
    // Below the zenith sky's radiance times the wall albedo: the wall sees half the sky at
    // most, through the water's transmission and the medium's extinction.
    let zenith = scene
        .environment
        .sky_zenith
        .max(scene.environment.sky_horizon);
    assert!(
        sky.x < 0.5 * 0.5 * zenith.x,
        "skylight {sky} is brighter than physically possible"
    );
    assert_eq!(
        lit.surface_caustics.mean(),
        dark.surface_caustics.mean(),
        "skylight stays out of the caustics layer"
    );
}
