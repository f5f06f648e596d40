//! Measures the reference renderer's per-pixel noise and time on the default scene: renders
//! each camera preset with two seeds and reports, per layer, the relative RMS noise of one
//! render, sqrt(mean((a - b)^2) / 2) / mean((a + b) / 2), over pixels whose mean is above 5 %
//! of the layer's mean.
//!
//! `cargo run --release -p caustics-reference --example noise -- [WIDTH HEIGHT PHOTONS [SPP]]`

use caustics_core::image::ImageRgb;
use caustics_core::scene::Scene;
use caustics_reference::{RenderOptions, render};

fn noise(a: &ImageRgb, b: &ImageRgb) -> f64 {
    let lum = |p: glam::Vec3| (0.2126 * p.x + 0.7152 * p.y + 0.0722 * p.z) as f64;
    let mean: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| 0.5 * (lum(*p) + lum(*q)))
        .sum::<f64>()
        / a.pixels.len() as f64;
    let (mut err, mut sig, mut n) = (0.0, 0.0, 0usize);
    for (p, q) in a.pixels.iter().zip(&b.pixels) {
        let m = 0.5 * (lum(*p) + lum(*q));
        if m > 0.05 * mean {
            let d = lum(*p) - lum(*q);
            err += d * d / 2.0;
            sig += m;
            n += 1;
        }
    }
    if n == 0 {
        0.0
    } else {
        (err / n as f64).sqrt() / (sig / n as f64)
    }
}

fn main() {
    let args: Vec<u64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().expect("numbers"))
        .collect();
    let scene = Scene::builtin_default();
    let mut options = RenderOptions::from_scene(&scene, 0.0);
    if let [w, h, photons, ..] = args[..] {
        options.width = w as u32;
        options.height = h as u32;
        options.photons = photons;
    }
    if let Some(&spp) = args.get(3) {
        options.samples_per_pixel = spp as u32;
    }
    println!(
        "{}x{}, {} photons, {} samples per pixel, {} threads",
        options.width,
        options.height,
        options.photons,
        options.samples_per_pixel,
        rayon::current_num_threads()
    );
    println!("| camera | seconds | beauty | surface caustics | volumetric |");
    println!("|---|---|---|---|---|");
    for preset in ["above", "below"] {
        let camera = *scene.camera_named(preset).expect("preset");
        let a = render(&scene, &camera, &options, &|_| {}).expect("render");
        let b = render(
            &scene,
            &camera,
            &RenderOptions {
                seed: options.seed + 1,
                ..options
            },
            &|_| {},
        )
        .expect("render");
        println!(
            "| {preset} | {:.1} | {:.2} % | {:.2} % | {:.2} % |",
            a.stats.seconds,
            100.0 * noise(&a.beauty, &b.beauty),
            100.0 * noise(&a.surface_caustics, &b.surface_caustics),
            100.0 * noise(&a.volumetric, &b.volumetric),
        );
    }
}
