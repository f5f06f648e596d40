//! A long frame loop through one [`GpuRenderer`] on the machine's Vulkan device (lavapipe in
//! CI), validation on: 1000 frames of the animated default scene leak nothing and leave the
//! allocator exactly as it was after frame 10, so a sequence or a benchmark can run for as
//! long as it likes.
//!
//! The scene is the built-in default (FFT ocean, a bobbing and spinning box) with its water
//! grid cut from 128^2 to 16^2 vertices, at 16x16 pixels with a 64^2 caustics map: the beams
//! of the full grid take about 1.7 s a frame on lavapipe, the small grid about 10 ms, so the
//! 1000 frames take about 10 s on the 2-core CI machine.

use std::sync::Arc;
use std::time::Instant;

use caustics_core::scene::Scene;
use caustics_gpu::testing::{assert_clean, validated_context};

use caustics_frame::{GpuRenderSettings, GpuRenderer};

const FRAMES: u32 = 1000;
/// The frame after which the allocator's state is the reference for the last one.
const SETTLED: u32 = 10;

#[test]
fn a_thousand_frames_leak_nothing_and_keep_the_allocator_steady() {
    let ctx = Arc::new(validated_context());
    let mut scene = Scene::builtin_default();
    scene.water.resolution = 16;
    assert!(
        scene.objects.iter().any(|o| o.animation.is_some()),
        "the default scene should have a moving object"
    );
    let settings = GpuRenderSettings {
        caustics_map: 64,
        ..GpuRenderSettings::for_scene(&scene, 16, 16)
    };
    let mut renderer = GpuRenderer::new(ctx.clone(), &scene, &scene.camera, &settings)
        .unwrap_or_else(|e| panic!("the GPU frame cannot be made: {e}"));
    let start = Instant::now();
    let mut settled = None;
    for k in 0..FRAMES {
        let times = renderer
            .run_frame(k as f32 / 60.0)
            .unwrap_or_else(|e| panic!("frame {k}: {e}"));
        assert!(
            !times.is_empty()
                && times
                    .iter()
                    .all(|p| p.milliseconds.is_finite() && p.milliseconds >= 0.0),
            "frame {k}: {times:?}"
        );
        if k + 1 == SETTLED {
            let usage = ctx.memory_usage();
            let images = renderer.read_back().expect("frame 10 reads back");
            settled = Some((usage, images.beauty));
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    let last = ctx.memory_usage();
    let (settled, settled_beauty) = settled.expect("frame 10 ran");
    let created_per_frame = (last.created - settled.created) as f64 / f64::from(FRAMES - SETTLED);
    eprintln!(
        "{FRAMES} frames on {} with --trace {} in {seconds:.1} s; after frame {SETTLED}: \
         {settled:?}; after frame {FRAMES}: {last:?}; {created_per_frame:.2} transient \
         buffers/images made per frame",
        ctx.device_info().name,
        renderer.trace_backend()
    );
    assert_eq!(
        (
            last.allocations,
            last.allocated_bytes,
            last.live_buffers,
            last.live_images
        ),
        (
            settled.allocations,
            settled.allocated_bytes,
            settled.live_buffers,
            settled.live_images
        ),
        "the allocator grew between frame {SETTLED} and frame {FRAMES}"
    );
    assert_eq!(
        (last.blocks, last.reserved_bytes),
        (settled.blocks, settled.reserved_bytes),
        "the allocator's memory blocks changed between frame {SETTLED} and frame {FRAMES}"
    );
    // The last frame is still a frame: finite, and another one than frame 10 (the water and
    // the box moved).
    let beauty = renderer
        .read_back()
        .expect("the last frame reads back")
        .beauty;
    assert!(
        beauty.pixels.iter().all(|p| p.is_finite()),
        "the last frame is not finite"
    );
    assert_ne!(
        beauty.pixels, settled_beauty.pixels,
        "frame {FRAMES} is the same image as frame {SETTLED}"
    );
    drop(renderer);
    let ctx = Arc::into_inner(ctx).expect("the renderer was the context's only other user");
    assert_clean(ctx);
}
