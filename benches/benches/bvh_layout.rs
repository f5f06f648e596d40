//! BVH layout and deforming-mesh benchmarks of the CPU backend (the layout the compute-bvh
//! backend shares).
//!
//! `deforming mesh`: a water grid whose heights change every frame, refitted in place
//! (`CpuScene::update_mesh_positions`) against rebuilt from scratch, and the closest-hit
//! throughput of the refitted BVH (built on a flat grid, refitted to waves) against a BVH
//! built on the waves.
//!
//! `bvh layout update` and `bvh layout trace`: the default scene's layout scaled to 10k, 100k
//! and 1M triangles (`LayoutScene`) with three moving instances, as the two-level BVH of
//! `CpuScene` (per frame: the instance level rebuilt) and flattened (every triangle in world
//! space in one BVH, rebuilt every frame something moves; built here as a `CpuScene` of one
//! identity instance, so it is traced by the same traversal). Per-frame cost of the flattened
//! layout = `flatten to world` + `flattened rebuild`; `flattened rebuild, obvhs fast_build`
//! is a lower bound on its rebuild (the fastest obvhs preset, BVH only, no triangle copy).
//!
//! Run: `cargo bench -p caustics-benches --bench bvh_layout` (a filter such as
//! `-- "bvh layout trace"` runs one group). Throughput: triangles per second for builds and
//! refits, rays per second for traces.

use std::hint::black_box;
use std::sync::Arc;
use std::time::Duration;

use caustics_benches::{LayoutScene, flatten, height_grid, wave_height_at};
use caustics_core::mesh::Mesh;
use caustics_trace::{CpuScene, InstanceDesc, Ray, SceneOptions};
use criterion::{BenchmarkGroup, Criterion, Throughput, criterion_group, criterion_main};
use glam::{Affine3A, Vec3};
use obvhs::{BvhBuildParams, aabb::Aabb, bvh2::builder::build_bvh2};

const SIZES: [(&str, usize); 3] = [("10k", 10_000), ("100k", 100_000), ("1M", 1_000_000)];

fn quick<M: criterion::measurement::Measurement>(group: &mut BenchmarkGroup<'_, M>) {
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2));
}

fn one(mesh: Mesh) -> Vec<InstanceDesc> {
    vec![InstanceDesc {
        mesh: Arc::new(mesh),
        transform: Affine3A::IDENTITY,
        mask: 1,
    }]
}

fn closest_hits(scene: &CpuScene, rays: &[Ray]) -> usize {
    rays.iter()
        .filter(|r| scene.closest_hit(r).is_some())
        .count()
}

fn deforming_mesh(c: &mut Criterion) {
    let mut group = c.benchmark_group("deforming mesh");
    quick(&mut group);
    for (label, n) in [("32k", 128u32), ("524k", 512)] {
        let flat = height_grid("water", n, 10.0, |_, _| 0.0);
        let frames: Vec<Vec<Vec3>> = (1..=2)
            .map(|k| height_grid("water", n, 10.0, |x, z| wave_height_at(k as f32, x, z)).positions)
            .collect();
        let triangles = flat.triangle_count() as u64;
        group.throughput(Throughput::Elements(triangles));
        let mut refitted =
            CpuScene::with_options(one(flat.clone()), &SceneOptions::deformable([0]))
                .expect("one mesh");
        let mut frame = 0;
        group.bench_function(format!("refit/{label}"), |b| {
            b.iter(|| {
                frame += 1;
                refitted
                    .update_mesh_positions(0, &frames[frame % 2])
                    .expect("same topology")
            })
        });
        group.bench_function(format!("rebuild/{label}"), |b| {
            b.iter(|| {
                frame += 1;
                let mesh = Mesh::new(
                    "water",
                    frames[frame % 2].clone(),
                    None,
                    Some(flat.indices.clone()),
                )
                .expect("valid mesh");
                black_box(CpuScene::new(one(mesh)))
            })
        });
        // Primary rays onto the waves of frame 1, through a BVH built flat and refitted to
        // them and through one built on them.
        refitted
            .update_mesh_positions(0, &frames[0])
            .expect("same topology");
        let rebuilt = CpuScene::new(refitted.instances().to_vec());
        let rays: Vec<Ray> = (0..256 * 256)
            .map(|k| {
                let (i, j) = (k % 256, k / 256);
                let x = (i as f32 + 0.5) / 256.0 * 9.0 - 4.5;
                let z = (j as f32 + 0.5) / 256.0 * 9.0 - 4.5;
                Ray::new(Vec3::new(x, 3.0, z), Vec3::new(0.15, -1.0, 0.1))
            })
            .collect();
        assert_eq!(
            closest_hits(&refitted, &rays),
            closest_hits(&rebuilt, &rays)
        );
        group.throughput(Throughput::Elements(rays.len() as u64));
        group.bench_function(format!("trace refitted, 1 thread/{label}"), |b| {
            b.iter(|| closest_hits(&refitted, &rays))
        });
        group.bench_function(format!("trace rebuilt, 1 thread/{label}"), |b| {
            b.iter(|| closest_hits(&rebuilt, &rays))
        });
    }
    group.finish();
}

/// The world-space boxes of a flattened mesh's triangles, as a flattened rebuild needs them.
fn triangle_boxes(mesh: &Mesh) -> Vec<Aabb> {
    (0..mesh.triangle_count())
        .map(|t| {
            let [a, b, c] = mesh.triangle(t);
            Aabb::new(a.min(b).min(c).into(), a.max(b).max(c).into())
        })
        .collect()
}

fn layout_update(c: &mut Criterion) {
    let mut group = c.benchmark_group("bvh layout update");
    quick(&mut group);
    for (label, triangles) in SIZES {
        let pool = LayoutScene::new(triangles);
        let frames = [pool.transforms(1), pool.transforms(2)];
        let placed = |f: usize| -> Vec<InstanceDesc> {
            pool.instances
                .iter()
                .zip(&frames[f])
                .map(|(i, &transform)| InstanceDesc {
                    transform,
                    ..i.clone()
                })
                .collect()
        };
        let world = [flatten(&placed(0)), flatten(&placed(1))];
        group.throughput(Throughput::Elements(pool.triangles() as u64));
        let mut two_level = CpuScene::new(pool.instances.clone());
        let mut frame = 0;
        group.bench_function(format!("two-level, instance level rebuilt/{label}"), |b| {
            b.iter(|| {
                frame += 1;
                two_level
                    .update_transforms(&frames[frame % 2])
                    .expect("one transform per instance")
            })
        });
        group.bench_function(format!("flatten to world/{label}"), |b| {
            b.iter(|| {
                frame += 1;
                black_box(flatten(&placed(frame % 2)))
            })
        });
        group.bench_function(format!("flattened rebuild/{label}"), |b| {
            b.iter(|| {
                frame += 1;
                black_box(CpuScene::new(one(world[frame % 2].clone())))
            })
        });
        let boxes = [triangle_boxes(&world[0]), triangle_boxes(&world[1])];
        group.bench_function(
            format!("flattened rebuild, obvhs fast_build/{label}"),
            |b| {
                b.iter(|| {
                    frame += 1;
                    let mut t = Duration::ZERO;
                    black_box(build_bvh2(
                        &boxes[frame % 2],
                        BvhBuildParams::fast_build(),
                        &mut t,
                    ))
                })
            },
        );
    }
    group.finish();
}

fn layout_trace(c: &mut Criterion) {
    let mut group = c.benchmark_group("bvh layout trace");
    quick(&mut group);
    for (label, triangles) in SIZES {
        let pool = LayoutScene::new(triangles);
        let two_level = CpuScene::new(pool.instances.clone());
        let flattened = CpuScene::new(one(flatten(&pool.instances)));
        for (workload, rays) in [
            ("caustic rays", pool.caustic_rays(256)),
            ("camera rays", pool.camera_rays(256)),
        ] {
            // Both layouts hold the same triangles (up to the rounding of the world-space
            // copy), so they must agree on what is hit.
            let hits = closest_hits(&two_level, &rays);
            let flat_hits = closest_hits(&flattened, &rays);
            assert!(
                hits.abs_diff(flat_hits) * 1000 <= rays.len(),
                "{workload} {label}: {hits} vs {flat_hits} hits"
            );
            assert!(hits > rays.len() / 2, "{workload} {label}: {hits} hits");
            group.throughput(Throughput::Elements(rays.len() as u64));
            group.bench_function(format!("two-level, {workload}, 1 thread/{label}"), |b| {
                b.iter(|| closest_hits(&two_level, &rays))
            });
            group.bench_function(format!("flattened, {workload}, 1 thread/{label}"), |b| {
                b.iter(|| closest_hits(&flattened, &rays))
            });
        }
    }
    group.finish();
}

criterion_group!(benches, deforming_mesh, layout_update, layout_trace);
criterion_main!(benches);
