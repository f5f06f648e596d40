//! Measures how the light tracer's error falls with the photon count: the RMS difference of
//! two seeds (pure noise for an unbiased estimator) on the surface-caustics layer of a wavy
//! pool seen from under water, for independent and for stratified photons.
//!
//! `cargo run --release -p caustics-tests --example convergence`

use caustics_core::medium::Medium;
use caustics_reference::{Sampler, render};
use caustics_tests::*;
use glam::Vec3;

fn main() {
    let mut scene = flat_water(
        4.0,
        1.0,
        sun(50.0),
        Vec3::new(1000.0, 800.0, 600.0),
        Medium::VACUUM,
    );
    scene.water = wavy_water(&scene.water);
    let camera = below_floor_camera();
    println!("| sampler | photons | RMS noise (W m^-2 sr^-1) | ratio to 1/4 the photons |");
    println!("|---|---|---|---|");
    for sampler in [Sampler::Random, Sampler::Stratified] {
        let mut last = None;
        for photons in [50_000u64, 200_000, 800_000, 3_200_000] {
            let mut o = options(48, 48, photons, 1);
            o.sampler = sampler;
            let a = render(&scene, &camera, &o, &|_| {}).unwrap();
            o.seed = 2;
            let b = render(&scene, &camera, &o, &|_| {}).unwrap();
            let noise = rms_difference(&a.surface_caustics, &b.surface_caustics) / 2f64.sqrt();
            let ratio = last.map_or("".to_string(), |l: f64| format!("{:.3}", noise / l));
            println!("| {sampler:?} | {photons} | {noise:.4} | {ratio} |");
            last = Some(noise);
        }
    }
}
