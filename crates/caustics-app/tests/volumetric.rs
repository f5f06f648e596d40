//! The volumetric layer of a camera above the water against the reference renderer: the
//! GPU frame gathers the beams along each pixel's camera ray refracted at the water
//! (`caustics_raster::beam_gather`), with the Fresnel transmittance of that ray and
//! extinction over its part in the water only, as the reference's camera paths gather
//! in-scattering from their fluence grid.
//!
//! Metric: `common::block_error` (8x8-block mean relative error, every pixel), settings as
//! `tests/frame_reference.rs` (128x72, frame time 0, reference seed 1 with 10^6 photons and
//! 4 camera samples, GPU caustics map 256^2, denoise off). The reference's own noise on the
//! volumetric layer is 0.014-0.024 seed to seed (frame_reference.rs's measurements).
//!
//! Negative controls: the rasterised hulls along straight eye rays (the frame's beams for a
//! camera in the water, used from above before the gather existed) and beams counted twice
//! must fail the same bound.

mod common;

use caustics_app::gpu_frame::Breakage;
use caustics_core::scene::{Camera, Scene, SurfaceKind};
use caustics_reference::{Layers, RenderOptions};
use common::*;

/// The reference render of `scene` (already modified) from `camera`, with the settings of
/// `common::reference`.
fn reference_of(scene: &Scene, camera: &Camera) -> Layers {
    let mut options = RenderOptions::from_scene(scene, 0.0);
    options.width = WIDTH;
    options.height = HEIGHT;
    options.photons = PHOTONS;
    options.samples_per_pixel = 4;
    options.seed = SEED;
    options.reflected = false;
    options.bounce = false;
    caustics_reference::render(scene, camera, &options, &|_| {}).expect("the reference renders")
}

/// The default scene from its `above` preset, with flat water when `flat`.
fn above(flat: bool) -> (Scene, Camera) {
    let mut scene = load_scene("default");
    scene.render.denoise = false;
    if flat {
        scene.water.surface = SurfaceKind::Flat;
    }
    let camera = camera(&scene, "above");
    (scene, camera)
}

/// The GPU's volumetric layer of `scene` from `camera` (with `breakage`) against the
/// reference's: the block error and the ratio of the image sums.
fn compare(
    scene: &Scene,
    camera: &Camera,
    reference: &Layers,
    breakage: Option<Breakage>,
) -> (BlockError, f32) {
    let gpu = render_gpu(scene, camera, MAP, breakage, &[])
        .expect("the GPU frame renders")
        .images;
    let error = block_error(&gpu.volumetric, &reference.volumetric, &all_pixels());
    let sum = |image: &caustics_core::image::ImageRgb| -> f32 {
        image.pixels.iter().map(|p| p.x + p.y + p.z).sum()
    };
    let ratio = sum(&gpu.volumetric) / sum(&reference.volumetric);
    eprintln!("{breakage:?}: volumetric {error}, GPU / reference sum {ratio:.4}");
    (error, ratio)
}

/// Flat water, where every beam is a prism and the gather's estimator is exact up to the
/// midpoint rule: measured block error 0.0194 (worst 0.36, a corner block where both are
/// near zero), image sums 0.9998 of the reference's. The tolerances leave room for the
/// reference's noise (0.014-0.024) and no more.
const FLAT_TOLERANCE: f32 = 0.05;
const FLAT_SUM_TOLERANCE: f32 = 0.02;

/// The default FFT ocean: measured 0.0323 (worst block 0.27, at the pool's corners where
/// the reference's fluence grid blurs the walls' shadow edges); the interior blocks agree
/// within about 3 % except a few foci at +10-25 % (beam foci are capped at
/// `MAX_COMPRESSION`, the reference spreads them over its grid cells). Before the gather
/// (straight rays, no Fresnel weight, air attenuating) it measured 0.45. Image sums 1.0445
/// of the reference's (the foci). The negative controls measure: straight beams 0.395 (sum
/// 0.28), beams twice 0.598 (sum 2.09).
const WAVES_TOLERANCE: f32 = 0.08;
const WAVES_SUM_TOLERANCE: f32 = 0.08;

#[test]
fn flat_water_from_above_matches_the_reference() {
    let (scene, camera) = above(true);
    let reference = reference_of(&scene, &camera);
    let (error, ratio) = compare(&scene, &camera, &reference, None);
    assert!(
        error.mean <= FLAT_TOLERANCE && (ratio - 1.0).abs() <= FLAT_SUM_TOLERANCE,
        "flat water from above: volumetric {error} (tolerance {FLAT_TOLERANCE}), sum ratio {ratio}"
    );
}

#[test]
fn waves_from_above_match_the_reference_and_breakages_fail() {
    let (scene, camera) = above(false);
    let reference = reference_of(&scene, &camera);
    let (error, ratio) = compare(&scene, &camera, &reference, None);
    assert!(
        error.mean <= WAVES_TOLERANCE && (ratio - 1.0).abs() <= WAVES_SUM_TOLERANCE,
        "the default scene from above: volumetric {error} (tolerance {WAVES_TOLERANCE}), sum \
         ratio {ratio}"
    );
    for breakage in [Breakage::StraightBeamsAbove, Breakage::BeamsTwice] {
        let (error, _) = compare(&scene, &camera, &reference, Some(breakage));
        assert!(
            error.mean > WAVES_TOLERANCE,
            "{breakage:?} went unnoticed from above: volumetric {error} is within {WAVES_TOLERANCE}"
        );
    }
}
