//! The BVH-layout comparison of `benches/bvh_layout.rs` on the compute-bvh backend: the
//! default scene's layout at 10k, 100k and 1M triangles as the backend's two-level BVH and
//! flattened into one world-space mesh (one instance). Prints, per size and layout, the
//! per-frame update (two-level: `update_transforms` of three moving instances; flattened:
//! flatten the moved scene and build and upload a new `ComputeBvhScene`), wall clock on the
//! host, and the trace time of 65k caustic rays and 65k camera rays from GPU timestamps
//! (one warm-up dispatch, then the median of three timed ones). Then, for a deforming water
//! grid of 32k and 524k triangles, the wall-clock cost of `update_mesh_positions` (refit)
//! against building the scene anew, on the compute-bvh backend and, where the device has
//! acceleration structures, on the GPU scene of the ray-query backend (BLAS update).
//!
//! Run: `cargo run --release -p caustics-benches --example bvh_layout_gpu` (validation off;
//! on lavapipe the "GPU" is the CPU, so the numbers compare layouts, not devices).

use std::sync::Arc;
use std::time::Instant;

use caustics_benches::{LayoutScene, flatten, height_grid, wave_height_at};
use caustics_gpu::{Context, ContextOptions, MemoryLocation, vk};
use caustics_trace::compute_bvh::{ComputeBvhScene, ComputeBvhTracer};
use caustics_trace::gpu_types::{GpuHit, GpuRay};
use caustics_trace::vulkan::GpuScene;
use caustics_trace::{InstanceDesc, Ray, SceneOptions};
use glam::Affine3A;

/// Median GPU milliseconds of three traces of `rays` (after a warm-up trace).
fn trace_ms(
    ctx: &Context,
    tracer: &ComputeBvhTracer,
    scene: &ComputeBvhScene,
    rays: &[Ray],
) -> (f64, usize) {
    let records: Vec<GpuRay> = rays.iter().map(GpuRay::closest).collect();
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
    let ray_buffer = ctx
        .create_buffer_with_data(&records, usage, MemoryLocation::GpuOnly, "layout rays")
        .expect("rays");
    let hit_buffer = ctx
        .create_buffer(
            (rays.len() * size_of::<GpuHit>()) as u64,
            usage,
            MemoryLocation::GpuOnly,
            "layout hits",
        )
        .expect("hits");
    let mut timer = ctx.create_timer("layout trace", 4).expect("timer");
    let n = rays.len() as u32;
    let barrier = vk::MemoryBarrier::default()
        .src_access_mask(vk::AccessFlags::SHADER_WRITE)
        .dst_access_mask(vk::AccessFlags::SHADER_WRITE);
    ctx.submit_and_wait("layout trace", |cmd| {
        timer.reset(cmd);
        tracer.record(cmd, scene, &ray_buffer, &hit_buffer, n)?;
        for k in 0..3 {
            // SAFETY: `cmd` is recording; the barrier orders the dispatches' hit writes.
            unsafe {
                ctx.device().cmd_pipeline_barrier(
                    cmd,
                    vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::DependencyFlags::empty(),
                    &[barrier],
                    &[],
                    &[],
                )
            };
            timer.begin(cmd, &format!("trace {k}"));
            tracer.record(cmd, scene, &ray_buffer, &hit_buffer, n)?;
            timer.end(cmd);
        }
        Ok::<(), caustics_trace::compute_bvh::ComputeBvhError>(())
    })
    .expect("submit")
    .expect("record");
    let mut ms: Vec<f64> = timer
        .results()
        .expect("timestamps")
        .iter()
        .map(|p| p.milliseconds)
        .collect();
    ms.sort_by(f64::total_cmp);
    let hits: Vec<GpuHit> = ctx.read_back(&hit_buffer).expect("read back");
    (ms[1], hits.iter().filter(|h| !h.is_miss()).count())
}

fn placed(pool: &LayoutScene, transforms: &[Affine3A]) -> Vec<InstanceDesc> {
    pool.instances
        .iter()
        .zip(transforms)
        .map(|(i, &transform)| InstanceDesc {
            transform,
            ..i.clone()
        })
        .collect()
}

fn main() {
    let ctx = Context::new(&ContextOptions::default()).expect("a Vulkan device");
    let tracer = ComputeBvhTracer::new(&ctx).expect("tracer");
    println!("device: {}", ctx.device_info().name);
    println!(
        "| triangles | layout | per-frame update (ms) | caustic rays (ms / Mrays/s) | camera rays (ms / Mrays/s) |"
    );
    println!("|---|---|---|---|---|");
    for (label, triangles) in [("10k", 10_000), ("100k", 100_000), ("1M", 1_000_000)] {
        let pool = LayoutScene::new(triangles);
        let caustic = pool.caustic_rays(256);
        let camera = pool.camera_rays(256);
        let frames: Vec<Vec<Affine3A>> = (1..=3).map(|f| pool.transforms(f)).collect();

        let mut two_level = ComputeBvhScene::new(&ctx, &pool.instances).expect("scene");
        let start = Instant::now();
        for t in &frames {
            two_level.update_transforms(&ctx, t).expect("update");
        }
        let two_level_update = start.elapsed().as_secs_f64() * 1e3 / frames.len() as f64;
        two_level
            .update_transforms(&ctx, &pool.transforms(0))
            .expect("update");

        let start = Instant::now();
        let mut flattened = None;
        for t in &frames {
            let world = flatten(&placed(&pool, t));
            let one = vec![InstanceDesc {
                mesh: world.into(),
                transform: Affine3A::IDENTITY,
                mask: 1,
            }];
            flattened = Some(ComputeBvhScene::new(&ctx, &one).expect("scene"));
        }
        let flattened_update = start.elapsed().as_secs_f64() * 1e3 / frames.len() as f64;
        drop(flattened);
        let one = vec![InstanceDesc {
            mesh: flatten(&pool.instances).into(),
            transform: Affine3A::IDENTITY,
            mask: 1,
        }];
        let flattened = ComputeBvhScene::new(&ctx, &one).expect("scene");

        for (name, scene, update) in [
            ("two-level", &two_level, two_level_update),
            ("flattened", &flattened, flattened_update),
        ] {
            let (caustic_ms, caustic_hits) = trace_ms(&ctx, &tracer, scene, &caustic);
            let (camera_ms, camera_hits) = trace_ms(&ctx, &tracer, scene, &camera);
            assert!(caustic_hits > caustic.len() / 2 && camera_hits > camera.len() / 2);
            println!(
                "| {label} ({}) | {name} | {update:.2} | {caustic_ms:.1} / {:.2} | {camera_ms:.1} / {:.2} |",
                pool.triangles(),
                caustic.len() as f64 / caustic_ms / 1e3,
                camera.len() as f64 / camera_ms / 1e3,
            );
        }
    }
    deforming(&ctx);
}

/// Milliseconds per call of `f`, averaged over `n` calls.
fn per_call_ms(n: u32, mut f: impl FnMut(u32)) -> f64 {
    let start = Instant::now();
    for k in 0..n {
        f(k);
    }
    start.elapsed().as_secs_f64() * 1e3 / f64::from(n)
}

fn deforming(ctx: &Context) {
    println!();
    println!("| water triangles | backend | refit (ms) | new scene (ms) |");
    println!("|---|---|---|---|");
    let options = SceneOptions::deformable([0]);
    for n in [128u32, 512] {
        let flat = height_grid("water", n, 10.0, |_, _| 0.0);
        let frames: Vec<Vec<glam::Vec3>> = (1..=4)
            .map(|k| height_grid("water", n, 10.0, |x, z| wave_height_at(k as f32, x, z)).positions)
            .collect();
        let meshes: Vec<Vec<InstanceDesc>> = frames
            .iter()
            .map(|p| {
                let mesh = caustics_core::mesh::Mesh::new(
                    "water",
                    p.clone(),
                    None,
                    Some(flat.indices.clone()),
                )
                .expect("valid mesh");
                vec![InstanceDesc {
                    mesh: Arc::new(mesh),
                    transform: Affine3A::IDENTITY,
                    mask: 1,
                }]
            })
            .collect();
        let instances = vec![InstanceDesc {
            mesh: Arc::new(flat.clone()),
            transform: Affine3A::IDENTITY,
            mask: 1,
        }];
        let triangles = flat.triangle_count();
        let mut cb = ComputeBvhScene::with_options(ctx, &instances, &options).expect("scene");
        let refit = per_call_ms(4, |k| {
            cb.update_mesh_positions(ctx, 0, &frames[k as usize])
                .expect("refit")
        });
        let rebuild = per_call_ms(4, |k| {
            ComputeBvhScene::new(ctx, &meshes[k as usize]).expect("scene");
        });
        println!("| {triangles} | compute-bvh | {refit:.1} | {rebuild:.1} |");
        if ctx.features().acceleration_structure {
            let mut gpu = GpuScene::with_options(ctx, &instances, &options).expect("scene");
            let refit = per_call_ms(4, |k| {
                gpu.update_mesh_positions(ctx, 0, &frames[k as usize])
                    .expect("refit")
            });
            let rebuild = per_call_ms(4, |k| {
                GpuScene::new(ctx, &meshes[k as usize]).expect("scene");
            });
            println!("| {triangles} | GPU scene (BLAS update) | {refit:.1} | {rebuild:.1} |");
        }
    }
}
