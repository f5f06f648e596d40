//! CPU trace benchmarks: BVH build time for generated meshes of 10k, 100k and 1M triangles,
//! and closest-hit / any-hit throughput on caustic rays (sun rays refracted by a wavy water
//! surface onto a floor with boxes).
//!
//! Run: `cargo bench -p caustics-benches --bench trace` (add `-- --quick` for a short run, or
//! a filter such as `-- "bvh build/10k"`). Throughput is reported in elements: triangles per
//! second for builds, rays per second for tracing.

use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

use caustics_benches::{CausticScene, noisy_sphere};
use caustics_trace::{CpuScene, InstanceDesc};
use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use glam::Affine3A;

fn bvh_build(c: &mut Criterion) {
    let mut group = c.benchmark_group("bvh build");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    for (label, triangles) in [("10k", 10_000), ("100k", 100_000), ("1M", 1_000_000)] {
        let mesh = Arc::new(noisy_sphere(triangles));
        group.throughput(Throughput::Elements(mesh.triangle_count() as u64));
        group.bench_function(BenchmarkId::from_parameter(label), |b| {
            b.iter(|| {
                let instance = InstanceDesc {
                    mesh: mesh.clone(),
                    transform: Affine3A::IDENTITY,
                    mask: 1,
                };
                black_box(CpuScene::new(vec![instance]))
            })
        });
    }
    group.finish();
}

fn caustic_rays(c: &mut Criterion) {
    let mut group = c.benchmark_group("caustic rays");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2));
    // A 256 x 256-quad water surface (131k triangles) over a floor with boxes.
    let pool = CausticScene::new(256);
    let rays = pool.refracted_rays(256);
    group.throughput(Throughput::Elements(rays.len() as u64));
    group.bench_function("closest hit, 1 thread", |b| {
        b.iter(|| {
            rays.iter()
                .filter(|r| pool.scene.closest_hit(r).is_some())
                .count()
        })
    });
    group.bench_function("any hit, 1 thread", |b| {
        b.iter(|| rays.iter().filter(|r| pool.scene.any_hit(r)).count())
    });
    group.bench_function("closest hit, rayon", |b| {
        b.iter(|| black_box(pool.scene.closest_hits(&rays)))
    });
    // Primary rays hitting the water itself, the other half of the caustics-map workload.
    let down: Vec<_> = rays
        .iter()
        .map(|r| caustics_trace::Ray {
            mask: caustics_benches::MASK_WATER,
            ..caustics_trace::Ray::new(r.origin + glam::Vec3::Y * 3.0, glam::Vec3::NEG_Y)
        })
        .collect();
    group.bench_function("water primary hit, 1 thread", |b| {
        b.iter(|| {
            down.iter()
                .filter(|r| pool.scene.closest_hit(r).is_some())
                .count()
        })
    });
    group.finish();
}

criterion_group!(benches, bvh_build, caustic_rays);
criterion_main!(benches);
