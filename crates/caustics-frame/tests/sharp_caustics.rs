//! The image users get, end to end: the GPU frame with the scene's own `[render]` settings
//! (denoise on, the default surface caustics and underwater beams), every pixel that both
//! renderers see as the same surface compared, on a scene whose caustics are sharp
//! (`tests/scenes/sharp_caustics.toml`: the floor near the waves' focal depth, caustic lines
//! one or two pixels wide), from above through the waves and from under the water, at the
//! CI size 128x72 and at 480x270.
//!
//! Each view is held to the 8x8-block mean relative error (`common::block_error`) of the
//! surface caustics (within [`SURFACE_TOLERANCE`]) and the volumetric light (within
//! [`VOLUMETRIC_TOLERANCE`]), and to a sharpness measure, [`sharpness`]: the high-pass
//! energy of the GPU's surface-caustics luminance over the reference's, which a blur drives
//! toward 0. The negative control is the frame as it was made before the world-space
//! gather: the hits splatted into the straight half-resolution view and blurred there with
//! a fixed world reach (`SurfaceCaustics::Splat`, denoise on): it must fail both the block
//! error and the sharpness bound.
//!
//! `FRAME_REFERENCE_DUMP=<folder>` writes each comparison's layers as PNGs there.

mod common;

use std::sync::Arc;

use caustics_core::image::ImageRgb;
use caustics_frame::{FrameImages, GpuRenderSettings, GpuRenderer, SurfaceCaustics};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_reference::{Layers, RenderOptions};
use common::{SEED, block_error, camera, dump, load_scene, same_surface_mask};

/// Largest 8x8-block mean relative error of the surface caustics.
const SURFACE_TOLERANCE: f32 = 0.05;
/// Largest 8x8-block mean relative error of the volumetric light.
const VOLUMETRIC_TOLERANCE: f32 = 0.10;
/// The range [`sharpness`] must lie in.
const SHARPNESS: std::ops::RangeInclusive<f32> = 0.8..=1.25;
/// The side of the blocks [`sharpness`] compares.
const SHARPNESS_SCALE: u32 = 3;

const SCENE: &str = "sharp_caustics";

/// One view at one size: the GPU frame as `adjust` leaves the scene's settings, and the
/// reference with `photons` photons.
struct View {
    camera: &'static str,
    width: u32,
    height: u32,
    photons: u64,
}

const ABOVE_CI: View = View {
    camera: "default",
    width: 128,
    height: 72,
    photons: 2_000_000,
};
const BELOW_CI: View = View {
    camera: "below",
    width: 128,
    height: 72,
    photons: 2_000_000,
};
const ABOVE_LARGE: View = View {
    camera: "default",
    width: 480,
    height: 270,
    photons: 8_000_000,
};

fn render_gpu(view: &View, adjust: impl FnOnce(&mut GpuRenderSettings)) -> FrameImages {
    let scene = load_scene(SCENE);
    let camera = camera(&scene, view.camera);
    let ctx = Arc::new(validated_context());
    let mut settings = GpuRenderSettings::for_scene(&scene, view.width, view.height);
    adjust(&mut settings);
    let images = {
        let mut renderer = GpuRenderer::new(ctx.clone(), &scene, &camera, &settings)
            .unwrap_or_else(|e| panic!("{SCENE}:{}: the GPU renderer: {e}", view.camera));
        renderer
            .render_frame(0.0)
            .unwrap_or_else(|e| panic!("{SCENE}:{}: the GPU frame: {e}", view.camera))
    };
    assert_clean(Arc::into_inner(ctx).expect("the renderer is dropped"));
    images
}

fn render_reference(view: &View) -> Layers {
    let scene = load_scene(SCENE);
    let camera = camera(&scene, view.camera);
    let mut options = RenderOptions::from_scene(&scene, 0.0);
    options.width = view.width;
    options.height = view.height;
    options.photons = view.photons;
    options.samples_per_pixel = 4;
    options.seed = SEED;
    options.bounce = false;
    caustics_reference::render(&scene, &camera, &options, &|_| {})
        .unwrap_or_else(|e| panic!("reference render of {SCENE}: {e}"))
}

/// Rec. 709 luminance.
fn luminance(p: glam::Vec3) -> f32 {
    p.dot(glam::Vec3::new(0.2126, 0.7152, 0.0722))
}

/// The high-pass energy of `image`'s luminance over the `mask`ed pixels whose 3x3
/// neighbourhood is masked too: the sum of squared differences between each pixel and the
/// mean of its eight neighbours, over the squared luminance summed (so that it measures
/// detail relative to the signal, whatever the exposure).
fn high_pass(image: &ImageRgb, mask: &[bool]) -> f64 {
    let (w, h) = (image.width as usize, image.height as usize);
    let l = |x: usize, y: usize| f64::from(luminance(image.pixels[x + w * y]));
    let (mut energy, mut total) = (0.0, 0.0);
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let all = (0..9).all(|k| mask[(x + k % 3 - 1) + w * (y + k / 3 - 1)]);
            if !all {
                continue;
            }
            let around: f64 = (0..9)
                .filter(|&k| k != 4)
                .map(|k| l(x + k % 3 - 1, y + k / 3 - 1))
                .sum::<f64>()
                / 8.0;
            energy += (l(x, y) - around).powi(2);
            total += l(x, y).powi(2);
        }
    }
    if total > 0.0 { energy / total } else { 0.0 }
}

/// How sharp the GPU's surface caustics are beside the reference's: the ratio of the
/// [`high_pass`] energies of their [`SHARPNESS_SCALE`]-pixel block means. 1 when the caustic
/// lines are as fine; a blur drives it toward 0.
///
/// At the pixels themselves the renderers' pixel filters differ: the reference tent-filters
/// its samples over two pixels and, seen through the waves, spreads its photons over a
/// kernel a few pixels wide at 480x270, where the GPU's kernel is one pixel's footprint, so
/// the GPU measures sharper (1.3 to 2.0 over these views) without being more right. Over
/// 3x3-pixel blocks both filters drop out and the caustic network (cells of 5 to 15 pixels at
/// these sizes) remains: measured 0.96 to 1.15 over the views (1.07 to 1.28 over 2x2
/// blocks, 0.98 to 1.09 over 4x4). The reference's photon noise adds high-pass energy of its
/// own, which the block means also reduce.
fn sharpness(gpu: &ImageRgb, reference: &ImageRgb, mask: &[bool]) -> f32 {
    let (g, m) = block_means(gpu, mask, SHARPNESS_SCALE);
    let (r, _) = block_means(reference, mask, SHARPNESS_SCALE);
    (high_pass(&g, &m) / high_pass(&r, &m)) as f32
}

/// `image` averaged over `scale x scale` blocks, and the blocks whose pixels are all masked.
fn block_means(image: &ImageRgb, mask: &[bool], scale: u32) -> (ImageRgb, Vec<bool>) {
    let (w, h) = (image.width / scale, image.height / scale);
    let mut out = ImageRgb::new(w, h, glam::Vec3::ZERO);
    let mut keep = vec![false; (w * h) as usize];
    for y in 0..h {
        for x in 0..w {
            let mut sum = glam::Vec3::ZERO;
            let mut all = true;
            for k in 0..scale * scale {
                let (px, py) = (x * scale + k % scale, y * scale + k / scale);
                let i = (px + image.width * py) as usize;
                sum += image.pixels[i];
                all &= mask[i];
            }
            out.pixels[(x + w * y) as usize] = sum / (scale * scale) as f32;
            keep[(x + w * y) as usize] = all;
        }
    }
    (out, keep)
}

/// The measured errors of one view.
struct Measured {
    surface: f32,
    volumetric: f32,
    sharpness: f32,
}

fn measure(view: &View, gpu: &FrameImages, reference: &Layers, what: &str) -> Measured {
    let mask = same_surface_mask(gpu, reference);
    let name = format!(
        "sharp-{}-{}x{}-{what}",
        view.camera, view.width, view.height
    );
    dump(
        &format!("{name}-surface"),
        &gpu.surface_caustics,
        &reference.surface_caustics,
        &mask,
    );
    dump(
        &format!("{name}-volumetric"),
        &gpu.volumetric,
        &reference.volumetric,
        &mask,
    );
    dump(
        &format!("{name}-beauty"),
        &gpu.beauty,
        &reference.beauty,
        &mask,
    );
    let surface = block_error(&gpu.surface_caustics, &reference.surface_caustics, &mask);
    let volumetric = block_error(&gpu.volumetric, &reference.volumetric, &mask);
    let sharpness = sharpness(&gpu.surface_caustics, &reference.surface_caustics, &mask);
    let compared = mask.iter().filter(|&&m| m).count();
    eprintln!(
        "{SCENE}:{} {}x{} {what}: surface {surface}, volumetric {volumetric}, sharpness \
         {sharpness:.3}, {compared} pixels compared",
        view.camera, view.width, view.height
    );
    assert!(
        compared * 2 > (view.width * view.height) as usize,
        "only {compared} pixels compare: the view should see the floor in most of them"
    );
    Measured {
        surface: surface.mean,
        volumetric: volumetric.mean,
        sharpness,
    }
}

/// The default frame of `view` within every bound; with `control`, the splat-and-blur frame
/// too, which must miss the surface bound and the sharpness bound.
fn check(view: &View, control: bool) {
    let reference = render_reference(view);
    let gpu = render_gpu(view, |_| {});
    let m = measure(view, &gpu, &reference, "default");
    let where_ = format!("{SCENE}:{} at {}x{}", view.camera, view.width, view.height);
    assert!(
        m.surface <= SURFACE_TOLERANCE,
        "{where_}: surface caustics block error {} (tolerance {SURFACE_TOLERANCE})",
        m.surface
    );
    assert!(
        m.volumetric <= VOLUMETRIC_TOLERANCE,
        "{where_}: volumetric block error {} (tolerance {VOLUMETRIC_TOLERANCE})",
        m.volumetric
    );
    assert!(
        SHARPNESS.contains(&m.sharpness),
        "{where_}: the surface caustics' sharpness is {} of the reference's (within \
         {SHARPNESS:?} expected)",
        m.sharpness
    );
    if control {
        let blurred = render_gpu(view, |s| s.surface_caustics = SurfaceCaustics::Splat);
        let b = measure(view, &blurred, &reference, "splat-and-blur");
        assert!(
            b.surface > SURFACE_TOLERANCE && !SHARPNESS.contains(&b.sharpness),
            "{where_}: the splat-and-blur frame passes the checks meant to catch it (surface \
             {}, sharpness {})",
            b.surface,
            b.sharpness
        );
    }
}

#[test]
fn sharp_caustics_from_above_match_the_reference_and_a_blur_does_not() {
    check(&ABOVE_CI, true);
}

#[test]
fn sharp_caustics_from_below_match_the_reference_and_a_blur_does_not() {
    check(&BELOW_CI, true);
}

#[test]
fn sharp_caustics_from_above_at_480x270_match_the_reference() {
    check(&ABOVE_LARGE, false);
}
