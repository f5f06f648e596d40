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
//!
//! Also from below: the half-resolution hulls denoised and upsampled, the medium in the
//! water's mirror image (the mirror gather) and the one-bounce beams of `[render] bounce`
//! against the reference's mirror bounce (`BounceLobe::Mirror`), each with its own control.

mod common;

use caustics_core::scene::{Camera, Scene, SurfaceKind};
use caustics_frame::{Breakage, FrameImages, GatherResolution, UnderwaterBeams};
use caustics_reference::{BounceLobe, Layers, RenderOptions};
use common::*;

/// The reference render of `scene` (already modified) from `camera`, with the settings of
/// `common::reference`.
fn reference_of(scene: &Scene, camera: &Camera) -> Layers {
    let options = reference_options(scene);
    caustics_reference::render(scene, camera, &options, &|_| {}).expect("the reference renders")
}

/// `common::reference`'s settings for `scene`: reflected caustics and the bounce off.
fn reference_options(scene: &Scene) -> RenderOptions {
    let mut options = RenderOptions::from_scene(scene, 0.0);
    options.width = WIDTH;
    options.height = HEIGHT;
    options.photons = PHOTONS;
    options.samples_per_pixel = 4;
    options.seed = SEED;
    options.reflected = false;
    options.bounce = false;
    options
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

/// The GPU's volumetric layer of `scene` from `camera` (with `breakage`; `[render] bounce`
/// as the scene has it) against the reference's: the block error, the ratio of the image
/// sums, and the GPU frame's images.
fn compare(
    scene: &Scene,
    camera: &Camera,
    reference: &Layers,
    breakage: Option<Breakage>,
) -> (BlockError, f32, FrameImages) {
    compare_underwater(scene, camera, reference, breakage, UnderwaterBeams::Auto)
}

/// [`compare`] with a camera in the water's volumetrics made as `underwater`.
fn compare_underwater(
    scene: &Scene,
    camera: &Camera,
    reference: &Layers,
    breakage: Option<Breakage>,
    underwater: UnderwaterBeams,
) -> (BlockError, f32, FrameImages) {
    let gpu = render_gpu_underwater(scene, camera, MAP, breakage, &[], underwater)
        .expect("the GPU frame renders")
        .images;
    let error = block_error(
        &gpu.volumetric,
        &reference.volumetric,
        &vec![true; (WIDTH * HEIGHT) as usize],
    );
    let sum = |image: &caustics_core::image::ImageRgb| -> f32 {
        image.pixels.iter().map(|p| p.x + p.y + p.z).sum()
    };
    let ratio = sum(&gpu.volumetric) / sum(&reference.volumetric);
    eprintln!("{breakage:?} {underwater:?}: volumetric {error}, GPU / reference sum {ratio:.4}");
    (error, ratio, gpu)
}

/// Flat water, where every beam is a prism and the gather's estimator is exact up to the
/// midpoint rule: measured block error 0.0192 (worst 0.36, a corner block where both are
/// near zero), image sums 0.9994 of the reference's (0.0193 and 0.9998 with every pixel
/// gathered, `GatherResolution::Full`). The tolerances leave room for the
/// reference's noise (0.014-0.024) and no more.
const FLAT_TOLERANCE: f32 = 0.05;
const FLAT_SUM_TOLERANCE: f32 = 0.02;

/// The default FFT ocean: measured 0.0197 (worst block 0.20, at the pool's corners where
/// the reference's fluence grid blurs the walls' shadow edges), image sums 1.012 of the
/// reference's (0.0199 and 1.016 with every pixel gathered); beam foci are capped at `MAX_COMPRESSION` (16; with 4, 0.0185 and 1.003),
/// the reference spreads them over its grid cells. Before the gather (straight rays, no Fresnel weight, air attenuating) it
/// measured 0.45; while the gather clipped the pieces of beams cut at their foci by planes
/// (which overlapped), 0.0288 and sums 1.036. The negative controls measure: straight
/// beams 0.354 (sum 0.35), beams twice 0.568 (sum 2.03).
const WAVES_TOLERANCE: f32 = 0.08;
const WAVES_SUM_TOLERANCE: f32 = 0.08;

/// The `waves_below` view at half resolution and upsampled: measured 0.0147 with denoise
/// off and 0.0246 with it on (0.0247 and 0.0318 with the compression ratio capped at 4
/// rather than 16; 0.0729 and 0.0769 while the hulls lost the light past the waves' foci). The bound is two thirds of frame_reference.rs's 0.15 for this case, which
/// also covers the beams' own bias under stronger waves.
const BELOW_TOLERANCE: f32 = 0.10;

#[test]
fn flat_water_from_above_matches_the_reference() {
    let (scene, camera) = above(true);
    let reference = reference_of(&scene, &camera);
    let (error, ratio, _) = compare(&scene, &camera, &reference, None);
    assert!(
        error.mean <= FLAT_TOLERANCE && (ratio - 1.0).abs() <= FLAT_SUM_TOLERANCE,
        "flat water from above: volumetric {error} (tolerance {FLAT_TOLERANCE}), sum ratio {ratio}"
    );
}

#[test]
fn waves_from_above_match_the_reference_and_breakages_fail() {
    let (scene, camera) = above(false);
    let reference = reference_of(&scene, &camera);
    let (error, ratio, _) = compare(&scene, &camera, &reference, None);
    assert!(
        error.mean <= WAVES_TOLERANCE && (ratio - 1.0).abs() <= WAVES_SUM_TOLERANCE,
        "the default scene from above: volumetric {error} (tolerance {WAVES_TOLERANCE}), sum \
         ratio {ratio}"
    );
    for breakage in [Breakage::StraightBeamsAbove, Breakage::BeamsTwice] {
        let (error, _, _) = compare(&scene, &camera, &reference, Some(breakage));
        assert!(
            error.mean > WAVES_TOLERANCE,
            "{breakage:?} went unnoticed from above: volumetric {error} is within {WAVES_TOLERANCE}"
        );
    }
}

/// The hulls of a camera in the water are drawn at half resolution and upsampled ("upsample
/// volumetrics"), never blurred: each beam's in-scattering is integrated in closed form, so
/// the layer has no noise to filter, and it is the same bits with the scene's denoise on or
/// off. It matches the reference as `tests/frame_reference.rs`'s `waves_below` case
/// measures it at full resolution (0.145 before step 1 culled shadowed water, 0.074 since,
/// 0.025 since the hulls follow the rays past the waves' foci; 0.0246 while the hulls were
/// blurred with denoise on, 0.015 unblurred).
#[test]
fn half_resolution_volumetrics_are_upsampled_unblurred_from_below() {
    let scene_name = "waves_below";
    let reference = reference(scene_name, "default", PHOTONS);
    let mut layers = Vec::new();
    for denoise in [false, true] {
        let mut scene = load_scene(scene_name);
        scene.render.denoise = denoise;
        let camera = camera(&scene, "default");
        let gpu = render_gpu(&scene, &camera, MAP, None, &[])
            .expect("the GPU frame renders")
            .images;
        let mask = same_surface_mask(&gpu, &reference);
        let error = block_error(&gpu.volumetric, &reference.volumetric, &mask);
        let scopes: Vec<&str> = gpu.times.iter().map(|t| t.name.as_str()).collect();
        eprintln!("denoise {denoise}: volumetric {error}; scopes {scopes:?}");
        assert!(
            !scopes.contains(&"denoise volumetrics"),
            "denoise {denoise}: the hulls are blurred: scopes {scopes:?}"
        );
        assert!(
            scopes.contains(&"upsample volumetrics"),
            "scopes {scopes:?}"
        );
        assert!(
            error.mean <= BELOW_TOLERANCE,
            "denoise {denoise}: volumetric {error} (tolerance {BELOW_TOLERANCE})"
        );
        layers.push(gpu.volumetric);
    }
    assert!(
        layers[0].pixels == layers[1].pixels,
        "the volumetric layer depends on the denoise toggle"
    );
}

/// A camera in the water looking up past the critical angle, over flat water (every beam a
/// prism, so the hulls are exact): the upper half of the view is the water's mirror image
/// by total internal reflection, where the medium seen along the reflected rays is the
/// mirror gather's (`GatherBranch::Mirror`), added to the hulls along the straight rays.
fn mirror_view() -> (Scene, Camera) {
    let mut scene = load_scene("waves_below");
    scene.render.denoise = false;
    scene.water.surface = SurfaceKind::Flat;
    let camera = Camera {
        position: glam::Vec3::new(-2.2, -1.2, -2.2),
        look_at: glam::Vec3::new(1.5, 0.0, 1.5),
        fov_y_deg: 40.0,
    };
    (scene, camera)
}

/// Measured 0.0219 (worst block 0.070, image sums 0.980 of the reference's) with the mirror
/// gather; without it 0.0792 (worst 0.207, sums 0.908: the reflected rays' medium missing in
/// the upper half). The bound is the flat-water one from above, which the reference's noise
/// (0.014-0.024) needs.
const MIRROR_TOLERANCE: f32 = FLAT_TOLERANCE;

#[test]
fn the_medium_in_the_waters_mirror_image_matches_the_reference_from_below() {
    let (scene, camera) = mirror_view();
    let reference = reference_of(&scene, &camera);
    let (error, ratio, _) = compare(&scene, &camera, &reference, None);
    let (without, without_ratio, _) = compare(
        &scene,
        &camera,
        &reference,
        Some(Breakage::NoMirrorVolumetrics),
    );
    assert!(
        error.mean <= MIRROR_TOLERANCE,
        "the mirror image from below: volumetric {error} (tolerance {MIRROR_TOLERANCE}), sum \
         ratio {ratio}"
    );
    assert!(
        without.mean > MIRROR_TOLERANCE,
        "the hulls alone went unnoticed: volumetric {without} (sum ratio {without_ratio}) is \
         within {MIRROR_TOLERANCE}"
    );
}

/// The default scene from below with `[render] bounce`: the floor and walls send the light
/// they receive on along its mirror direction (the seed's one-bounce map), and the beams of
/// that light, from the refracted hits to the one-bounce hits (`BounceBeams`), join the
/// hulls. Against the reference with the same mirror bounce (`BounceLobe::Mirror`).
fn bounce_view() -> (Scene, Camera) {
    let mut scene = load_scene("default");
    scene.render.denoise = false;
    scene.render.bounce = true;
    let camera = camera(&scene, "below");
    (scene, camera)
}

/// Measured: volumetric 0.033 (worst block 0.16), image sums 0.986 of the reference's; the
/// reference's mirror bounce adds 17 % to its volumetric layer, and without the one-bounce
/// beams (`Breakage::NoBounceBeams`) the GPU measures 0.20 (sums 0.856). The bound is
/// `frame_reference.rs`'s default-below one (0.06: the measurement without the bounce,
/// 0.020, plus twice the seed-to-seed noise), the sums' the flat water's from above.
/// Surface layer 0.179 (0.242 without the one-bounce map's splat), within the default
/// below case's 0.25. Against the reference's physical, diffuse bounce the same GPU frame
/// measures volumetric 0.56 (sums 0.44: light scattered over the hemisphere travels much
/// farther in the water than its mirror image) and surface 0.39: the mirror lobe is the
/// seed's approximation, the gap docs/limitations.md states.
const BOUNCE_TOLERANCE: f32 = 0.06;
const BOUNCE_SUM_TOLERANCE: f32 = 0.05;
const BOUNCE_SURFACE_TOLERANCE: f32 = 0.25;

#[test]
fn one_bounce_beams_match_the_reference_from_below() {
    let (scene, camera) = bounce_view();
    let options = RenderOptions {
        bounce: true,
        bounce_lobe: BounceLobe::Mirror,
        ..reference_options(&scene)
    };
    let reference = caustics_reference::render(&scene, &camera, &options, &|_| {})
        .expect("the reference renders");
    let (error, ratio, gpu) = compare(&scene, &camera, &reference, None);
    let surface = block_error(
        &gpu.surface_caustics,
        &reference.surface_caustics,
        &gpu.caustics_gathered,
    );
    eprintln!("surface {surface}");
    assert!(
        error.mean <= BOUNCE_TOLERANCE && (ratio - 1.0).abs() <= BOUNCE_SUM_TOLERANCE,
        "one-bounce beams from below: volumetric {error} (tolerance {BOUNCE_TOLERANCE}), sum \
         ratio {ratio}"
    );
    assert!(
        surface.mean <= BOUNCE_SURFACE_TOLERANCE,
        "the one-bounce map's surface caustics from below: {surface} (tolerance \
         {BOUNCE_SURFACE_TOLERANCE})"
    );
    let (without, without_ratio, _) =
        compare(&scene, &camera, &reference, Some(Breakage::NoBounceBeams));
    assert!(
        without.mean > BOUNCE_TOLERANCE,
        "the one-bounce beams' absence went unnoticed: volumetric {without} (sum ratio \
         {without_ratio}) is within {BOUNCE_TOLERANCE}"
    );
}

/// The default scene from below and the mirror view with a camera in the water's
/// volumetrics gathered in compute shaders (`UnderwaterBeams::Gather`: the eye rays and their
/// mirror branch, `GatherBranch::Underwater`, at the default half resolution), as on a
/// device without tessellation or geometry shaders. Measured: default below 0.0204 (image
/// sums 1.003 of the reference's), mirror view 0.0208 (0.0195 and 0.0210 with every pixel
/// gathered); without the mirror branch (`Breakage::NoMirrorVolumetrics`) the mirror view
/// measures 0.078, the compression ratio ignored 0.194, beams counted twice 0.94. The bounds are the hulls': the default-below case's of
/// `frame_reference.rs` (0.06) and [`MIRROR_TOLERANCE`].
const GATHER_BELOW_TOLERANCE: f32 = 0.06;
const GATHER_SUM_TOLERANCE: f32 = 0.05;

#[test]
fn the_compute_gather_of_a_camera_in_the_water_matches_the_reference() {
    let mut scene = load_scene("default");
    scene.render.denoise = false;
    let camera = camera(&scene, "below");
    let reference = reference_of(&scene, &camera);
    let (error, ratio, gpu) =
        compare_underwater(&scene, &camera, &reference, None, UnderwaterBeams::Gather);
    let scopes: Vec<&str> = gpu.times.iter().map(|t| t.name.as_str()).collect();
    assert!(
        !scopes.contains(&"beams copy") && !scopes.contains(&"mirror beams"),
        "the gather draws no hulls and needs no mirror pass: scopes {scopes:?}"
    );
    assert!(
        error.mean <= GATHER_BELOW_TOLERANCE && (ratio - 1.0).abs() <= GATHER_SUM_TOLERANCE,
        "the default scene from below, gathered: volumetric {error} (tolerance \
         {GATHER_BELOW_TOLERANCE}), sum ratio {ratio}"
    );
    // The straight part's own controls: the compression ratio and the chords' count.
    for breakage in [Breakage::IgnoreCompression, Breakage::BeamsTwice] {
        let (broken, _, _) = compare_underwater(
            &scene,
            &camera,
            &reference,
            Some(breakage),
            UnderwaterBeams::Gather,
        );
        assert!(
            broken.mean > GATHER_BELOW_TOLERANCE,
            "{breakage:?} went unnoticed in the gather from below: volumetric {broken} is \
             within {GATHER_BELOW_TOLERANCE}"
        );
    }
    let (scene, camera) = mirror_view();
    let reference = reference_of(&scene, &camera);
    let (error, ratio, _) =
        compare_underwater(&scene, &camera, &reference, None, UnderwaterBeams::Gather);
    let (without, without_ratio, _) = compare_underwater(
        &scene,
        &camera,
        &reference,
        Some(Breakage::NoMirrorVolumetrics),
        UnderwaterBeams::Gather,
    );
    assert!(
        error.mean <= MIRROR_TOLERANCE,
        "the mirror image from below, gathered: volumetric {error} (tolerance \
         {MIRROR_TOLERANCE}), sum ratio {ratio}"
    );
    assert!(
        without.mean > MIRROR_TOLERANCE,
        "the gather without its mirror branch went unnoticed: volumetric {without} (sum ratio \
         {without_ratio}) is within {MIRROR_TOLERANCE}"
    );
}

/// The half-resolution gathers (`GatherResolution::Half`, the default: one pixel per 2x2
/// block gathered, the others filled from those samples where their rays run alike and
/// their sums agree, and gathered themselves where not) against every pixel gathered
/// (`Full`), GPU against GPU: the default ocean from above (the refracted branch), the mirror
/// view and the default scene from below (the mirror branch beside the hulls), and the
/// dispersion scene from above (one pass per channel, each with its own samples). Measured
/// (8x8-block mean relative error of the volumetric layer): above 0.0030 (worst block
/// 0.027), mirror view 0.00002 (0.0003), default below 0.0001 (0.001), dispersion above
/// 0.0015 (0.021). Without the test of
/// the samples' spread, from above 0.0082 (worst 0.11): the camera rays through the waves
/// cross the light shafts within a pixel or two at this size. The bound is a third of the
/// reference's own seed-to-seed noise (0.014-0.024), so that the half resolution adds
/// little that the reference checks could see; that the two differ at all shows the
/// samples were used.
const HALF_TOLERANCE: f32 = 0.005;

#[test]
fn half_resolution_gathers_match_the_full_ones() {
    let views = [
        ("above", above(false)),
        ("mirror view", mirror_view()),
        ("default below", {
            let mut scene = load_scene("default");
            scene.render.denoise = false;
            let camera = camera(&scene, "below");
            (scene, camera)
        }),
        ("default below, gathered", {
            let mut scene = load_scene("default");
            scene.render.denoise = false;
            let camera = camera(&scene, "below");
            (scene, camera)
        }),
        ("dispersion above", {
            let mut scene = load_scene("dispersion");
            scene.render.denoise = false;
            let camera = camera(&scene, "above");
            (scene, camera)
        }),
    ];
    for (name, (scene, camera)) in views {
        let render = |resolution| {
            render_gpu_with(&scene, &camera, MAP, None, &[], |s| {
                s.gather_resolution = resolution;
                if name.ends_with("gathered") {
                    s.underwater_beams = UnderwaterBeams::Gather;
                }
            })
            .expect("the GPU frame renders")
            .images
            .volumetric
        };
        let full = render(GatherResolution::Full);
        let half = render(GatherResolution::Half);
        let error = block_error(&half, &full, &vec![true; (WIDTH * HEIGHT) as usize]);
        eprintln!("{name}: half against full resolution {error}");
        assert!(
            half.pixels != full.pixels,
            "{name}: the samples went unused"
        );
        assert!(
            error.mean <= HALF_TOLERANCE,
            "{name}: the half-resolution gather is {error} off the full one (tolerance \
             {HALF_TOLERANCE})"
        );
    }
}
