//! Reference-renderer throughput: photons per second through the default scene, from above
//! (photon map and fluence grid) and from below (light-traced surface and beam splats).

use caustics_core::scene::Scene;
use caustics_reference::{RenderOptions, render};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};

fn photons_per_second(c: &mut Criterion) {
    let scene = Scene::builtin_default();
    let photons = 100_000;
    let mut group = c.benchmark_group("reference photons");
    group.sample_size(10);
    group.throughput(Throughput::Elements(photons));
    for preset in ["above", "below"] {
        let camera = *scene
            .camera_named(preset)
            .expect("the default scene has this preset");
        let mut options = RenderOptions::from_scene(&scene, 0.0);
        options.photons = photons;
        options.width = 160;
        options.height = 90;
        options.samples_per_pixel = 1;
        group.bench_function(preset, |b| {
            b.iter(|| {
                render(&scene, &camera, &options, &|_| {}).expect("the default scene renders")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, photons_per_second);
criterion_main!(benches);
