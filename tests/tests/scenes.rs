//! Every scene file under tests/scenes, and the built-in default scene, renders with the
//! reference renderer into finite, non-negative layers that show what the scene is for.

use caustics_core::image::ImageRgb;
use caustics_core::scene::Scene;
use caustics_reference::{Layers, PinholeCamera, render};
use caustics_tests::*;
use glam::Vec3;

/// Renders `scene` from camera `preset` small and fast, and checks the layers are sane.
fn check_scene(scene: &Scene, preset: &str) -> Layers {
    let camera = *scene
        .camera_named(preset)
        .unwrap_or_else(|| panic!("no camera {preset}"));
    let mut o = options(64, 36, 100_000, 1);
    o.bounce = scene.render.bounce;
    o.reflected = scene.render.reflected;
    let layers = render(scene, &camera, &o, &|_| {}).expect("the scene renders");
    for (name, image) in [
        ("beauty", &layers.beauty),
        ("direct", &layers.direct),
        ("surface_caustics", &layers.surface_caustics),
        ("volumetric", &layers.volumetric),
        ("environment", &layers.environment),
    ] {
        assert!(
            image
                .pixels
                .iter()
                .all(|p| p.is_finite() && p.min_element() >= 0.0),
            "{preset}: {name} has a negative or non-finite pixel"
        );
    }
    layers
}

fn lit(image: &ImageRgb) -> f32 {
    image.mean().max_element()
}

#[test]
fn default_scene_shows_both_caustic_kinds_from_above_and_below() {
    let scene = Scene::builtin_default();
    for preset in ["above", "below"] {
        let l = check_scene(&scene, preset);
        assert!(
            lit(&l.surface_caustics) > 0.0,
            "{preset}: no surface caustics"
        );
        assert!(lit(&l.volumetric) > 0.0, "{preset}: no light shafts");
        assert!(
            lit(&l.environment) > 0.0,
            "{preset}: no sky or Snell's window"
        );
    }
    let above = check_scene(&scene, "above");
    assert!(lit(&above.direct) > 0.0, "the sunlit pool deck is missing");
}

#[test]
fn every_scene_file_renders() {
    for name in [
        "flat_pool",
        "spot",
        "dispersion",
        "thin_occluder",
        "gltf_objects",
    ] {
        let scene = load_scene(name);
        let l = check_scene(&scene, "default");
        assert!(lit(&l.beauty) > 0.0, "{name} is black");
        assert!(lit(&l.surface_caustics) > 0.0, "{name} shows no caustics");
    }
}

#[test]
fn dispersion_separates_the_colours() {
    // With per-channel IOR the caustic pattern differs per channel; without, a white sun on
    // grey surfaces gives equal channels wherever the medium does not tint.
    let scene = load_scene("dispersion");
    let l = check_scene(&scene, "default");
    let mut grey = scene.clone();
    grey.water.ior = Vec3::splat(scene.water.ior.y);
    let g = check_scene(&grey, "default");
    let spread = |img: &ImageRgb| {
        img.pixels
            .iter()
            .map(|p| (p.x - p.z).abs() as f64)
            .sum::<f64>()
            / img.pixels.len() as f64
    };
    assert!(
        spread(&l.surface_caustics) > 1.5 * spread(&g.surface_caustics),
        "dispersion does not change the colour structure"
    );
}

#[test]
fn a_thin_occluder_casts_a_complete_shadow() {
    let scene = load_scene("thin_occluder");
    let camera = *scene.camera_named("below").unwrap();
    let (w, h) = (96, 54);
    let layers = render(&scene, &camera, &options(w, h, 400_000, 1), &|_| {}).unwrap();
    let cam = PinholeCamera::new(&camera, w, h).unwrap();
    let at = |p: Vec3| {
        let (q, _) = cam.project(p).expect("the floor point is in view");
        let c = q.floor();
        window_mean(
            &layers.surface_caustics,
            c.x as u32 - 1,
            c.y as u32 - 1,
            c.x as u32 + 2,
            c.y as u32 + 2,
        )
    };
    // The plank spans |x| < 0.75, |z| < 0.2 half a metre above the 1.5 m deep floor.
    let shadow = at(Vec3::new(0.0, -1.5, 0.05));
    let light = at(Vec3::new(0.0, -1.5, -0.5));
    assert!(light.x > 0.0, "the open floor is lit");
    assert!(
        shadow.x < 0.01 * light.x,
        "light leaks under the plank: {shadow} vs {light}"
    );
}
