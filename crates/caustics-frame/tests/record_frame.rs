//! The GPU frame recorded into the caller's command buffer, as an engine embeds it
//! (`GpuRenderer::prepare_frame`, `record_frame`, `finish_frame`), on the machine's Vulkan
//! device (lavapipe in CI) with validation and synchronisation validation on.
//!
//! The caller records work of its own before the frame (a buffer filled) and after it (the
//! frame's beauty copied into its own buffer behind a barrier from compute writes), submits
//! once and waits. That copy must equal the beauty `run_frame` + `read_back` give for the same
//! frame on a second renderer, and a missing barrier anywhere in between is a validation
//! error. Misuse (recording an unprepared frame, finishing an unrecorded one, reading back
//! before a frame finished) is an error naming the call that was missing.
//!
//! Scene: the built-in default (FFT ocean, moving box) with a 16^2 water grid, 24x16 pixels,
//! a 64^2 caustics map; from above (the beams gathered by compute) and from below (the
//! hulls drawn by the graphics stages while compute passes run), at frame time 0.25 s.
//!
//! Also: on a device without tessellation and geometry shaders (withheld on lavapipe with
//! `ContextOptions::withhold_tessellation_and_geometry`, as MoltenVK lacks geometry shaders)
//! the frame makes a camera in the water's volumetrics with the compute gather.

use std::sync::Arc;

use caustics_core::scene::{Camera, Scene};
use caustics_frame::{
    Breakage, CausticsMapMethod, GpuRenderSettings, GpuRenderer, UnderwaterBeams,
};
use caustics_gpu::testing::{assert_clean, validated_context, validated_context_with};
use caustics_gpu::{Access, BufferBarrier, ContextOptions, MemoryLocation, vk};
use caustics_raster::MapMethod;
use glam::Vec4;

const T: f32 = 0.25;
/// Largest relative difference allowed per pixel between the two renderers' beauty: the
/// same commands on the same device, apart from the order of the splat's float atomic adds
/// (f32 sums of a few hundred records per pixel at this size differ by ~1e-6 relative).
const PIXEL_TOLERANCE: f32 = 1e-4;

fn settings(scene: &Scene) -> GpuRenderSettings {
    GpuRenderSettings {
        caustics_map: 64,
        ..GpuRenderSettings::for_scene(scene, 24, 16)
    }
}

fn scene_and_camera(preset: &str) -> (Scene, Camera) {
    let mut scene = Scene::builtin_default();
    scene.water.resolution = 16;
    let camera = scene
        .camera_named(preset)
        .copied()
        .unwrap_or_else(|| panic!("the default scene has no camera preset `{preset}`"));
    (scene, camera)
}

fn check_caller_recording(preset: &str) {
    let ctx = Arc::new(validated_context());
    let (scene, camera) = scene_and_camera(preset);
    let settings = settings(&scene);
    let mut reference = GpuRenderer::new(ctx.clone(), &scene, &camera, &settings)
        .unwrap_or_else(|e| panic!("{preset}: the GPU frame cannot be made: {e}"));
    reference.run_frame(T).expect("run_frame");
    let expected = reference.read_back().expect("read_back").beauty;
    drop(reference);

    let mut renderer = GpuRenderer::new(ctx.clone(), &scene, &camera, &settings)
        .unwrap_or_else(|e| panic!("{preset}: the GPU frame cannot be made: {e}"));
    let pixels = u64::from(settings.width * settings.height);
    let size = pixels * 16;
    let usage = vk::BufferUsageFlags::TRANSFER_DST | vk::BufferUsageFlags::TRANSFER_SRC;
    let before = ctx
        .create_buffer(size, usage, MemoryLocation::GpuOnly, "caller's own work")
        .expect("caller buffer");
    let copy = ctx
        .create_buffer(size, usage, MemoryLocation::GpuOnly, "caller's beauty copy")
        .expect("caller buffer");
    renderer.prepare_frame(T).expect("prepare_frame");
    let rec = ctx.recorder();
    ctx.submit_and_wait("caller's frame", |cmd| -> Result<(), String> {
        // SAFETY: `before` lives until the wait below; nothing else touches it.
        unsafe {
            ctx.device()
                .cmd_fill_buffer(cmd, before.raw(), 0, vk::WHOLE_SIZE, 0x3f80_0000)
        };
        renderer.record_frame(cmd).map_err(|e| e.to_string())?;
        let barrier = vk::MemoryBarrier::default()
            .src_access_mask(vk::AccessFlags::SHADER_WRITE)
            .dst_access_mask(vk::AccessFlags::TRANSFER_READ);
        // SAFETY: recording outside a rendering; the stages exist on every device.
        unsafe {
            ctx.device().cmd_pipeline_barrier(
                cmd,
                vk::PipelineStageFlags::COMPUTE_SHADER,
                vk::PipelineStageFlags::TRANSFER,
                vk::DependencyFlags::empty(),
                &[barrier],
                &[],
                &[],
            )
        };
        let region = vk::BufferCopy::default().size(size);
        // SAFETY: both buffers hold `size` bytes and live until the wait.
        unsafe {
            ctx.device()
                .cmd_copy_buffer(cmd, renderer.beauty().raw(), copy.raw(), &[region])
        };
        rec.barrier(
            cmd,
            &[],
            &[BufferBarrier::new(
                &copy,
                Access::TransferWrite,
                Access::TransferRead,
            )],
        )
        .map_err(|e| e.to_string())
    })
    .expect("submission")
    .unwrap_or_else(|e| panic!("{preset}: recording the frame: {e}"));
    let times = renderer.finish_frame().expect("finish_frame");
    assert!(
        times.iter().any(|p| p.name == "trace caustics maps"),
        "{preset}: the pass scopes are missing: {times:?}"
    );
    // The parts of step 3, the surface gather and the beam gather divide their passes: each
    // begins when the work before it is done, so together they fit in the pass's scope.
    let ms = |pred: &dyn Fn(&str) -> bool| -> f64 {
        times
            .iter()
            .filter(|p| pred(&p.name))
            .map(|p| p.milliseconds)
            .sum()
    };
    for (pass, parts) in [
        ("trace caustics maps", "trace caustics maps: "),
        ("gather surface caustics", "gather surface caustics: "),
        ("beams", "beam gather: "),
    ] {
        let whole = ms(&|n| n == pass || (pass == "beams" && n == "mirror beams"));
        let divided = ms(&|n| n.starts_with(parts));
        let named = times.iter().filter(|p| p.name.starts_with(parts)).count();
        assert!(
            named >= 2 && divided > 0.0 && divided <= whole * 1.001 + 1e-3,
            "{preset}: the {named} parts of `{pass}` take {divided} ms of its {whole}: {times:?}"
        );
    }
    let span = renderer.frame_milliseconds().expect("the frame's GPU span");
    assert!(
        span.is_finite() && span > 0.0,
        "{preset}: frame span {span} ms"
    );
    let got: Vec<Vec4> = ctx.read_back(&copy).expect("read the caller's copy");
    let filled: Vec<f32> = ctx.read_back(&before).expect("read the caller's buffer");
    assert!(
        filled.iter().all(|&v| v == 1.0),
        "{preset}: the caller's own work was lost"
    );
    let lit = expected
        .pixels
        .iter()
        .filter(|p| p.max_element() > 0.0)
        .count();
    assert!(
        lit * 2 > expected.pixels.len(),
        "{preset}: only {lit} lit pixels: the comparison would say little"
    );
    let mut worst = 0.0f32;
    for (g, e) in got.iter().zip(&expected.pixels) {
        let d = (g.truncate() - *e).abs().max_element() / e.max_element().max(1e-6);
        worst = worst.max(d);
    }
    eprintln!(
        "{preset}: caller-recorded frame vs run_frame, worst pixel {worst:.2e}, GPU span {span:.3} ms"
    );
    assert!(
        worst <= PIXEL_TOLERANCE,
        "{preset}: the frame recorded into the caller's command buffer differs from run_frame's \
         by {worst} relative (tolerance {PIXEL_TOLERANCE})"
    );
    drop(renderer);
    drop((before, copy));
    assert_clean(Arc::into_inner(ctx).expect("the renderers are gone"));
}

#[test]
fn the_frame_records_into_the_callers_command_buffer_from_above() {
    check_caller_recording("above");
}

#[test]
fn the_frame_records_into_the_callers_command_buffer_from_below() {
    check_caller_recording("below");
}

#[test]
fn misordered_frame_calls_are_errors_naming_the_missing_call() {
    let ctx = Arc::new(validated_context());
    let (scene, camera) = scene_and_camera("above");
    let mut renderer =
        GpuRenderer::new(ctx.clone(), &scene, &camera, &settings(&scene)).expect("renderer");
    let e = renderer
        .read_back()
        .err()
        .expect("read_back before a frame");
    assert!(e.to_string().contains("run_frame"), "{e}");
    let e = renderer
        .finish_frame()
        .expect_err("finish_frame before a frame");
    assert!(e.to_string().contains("record_frame"), "{e}");
    let e = ctx
        .submit_and_wait("unprepared", |cmd| renderer.record_frame(cmd))
        .expect("submission")
        .expect_err("record_frame before prepare_frame");
    assert!(e.to_string().contains("prepare_frame"), "{e}");
    drop(renderer);
    assert_clean(Arc::into_inner(ctx).expect("the renderer is gone"));
}

/// `UnderwaterBeams::Auto` on a device without the hulls' stages gathers a camera in the
/// water's volumetrics in compute shaders, bit for bit as `UnderwaterBeams::Gather` does on
/// the full device, and the view from above renders as ever; asking for the hulls there is
/// an error naming the missing feature and the way out.
#[test]
fn without_tessellation_and_geometry_shaders_the_gather_makes_the_volumetrics() {
    let (scene, camera) = scene_and_camera("below");
    let gather = GpuRenderSettings {
        underwater_beams: UnderwaterBeams::Gather,
        ..settings(&scene)
    };
    let full = Arc::new(validated_context());
    let expected = {
        let mut renderer = GpuRenderer::new(full.clone(), &scene, &camera, &gather)
            .expect("the gathered frame is made");
        assert_eq!(renderer.underwater_beams(), UnderwaterBeams::Gather);
        renderer
            .render_frame(T)
            .expect("the gathered frame renders")
    };
    assert_clean(Arc::into_inner(full).expect("the renderer is dropped"));
    assert!(
        expected.volumetric.mean().element_sum() > 0.0,
        "the gathered volumetric layer is black"
    );

    let lesser = Arc::new(validated_context_with(ContextOptions {
        withhold_tessellation_and_geometry: true,
        ..Default::default()
    }));
    let f = lesser.features();
    assert!(!f.tessellation_shader && !f.geometry_shader);
    {
        let mut renderer = GpuRenderer::new(lesser.clone(), &scene, &camera, &settings(&scene))
            .expect("without the hulls' stages the frame is made with the gather");
        assert_eq!(renderer.underwater_beams(), UnderwaterBeams::Gather);
        let images = renderer.render_frame(T).expect("the frame renders");
        assert!(
            images.volumetric.pixels == expected.volumetric.pixels,
            "the volumetrics differ from the gather's on the full device"
        );
        assert!(images.beauty.pixels == expected.beauty.pixels);
        assert!(renderer.warnings().is_empty(), "{:?}", renderer.warnings());
        let (scene, camera) = scene_and_camera("above");
        GpuRenderer::new(lesser.clone(), &scene, &camera, &settings(&scene))
            .and_then(|mut r| r.render_frame(T))
            .expect("the view from above renders without the hulls' stages");
    }
    // The one-bounce beams need the hulls: with `bounce` the gathered frame says so.
    let mut bounce = scene.clone();
    bounce.render.bounce = true;
    let warnings = GpuRenderer::new(lesser.clone(), &bounce, &camera, &settings(&bounce))
        .expect("the frame is made")
        .warnings();
    assert!(
        warnings.len() == 1 && warnings[0].contains("one-bounce beams"),
        "{warnings:?}"
    );
    let hulls = GpuRenderSettings {
        underwater_beams: UnderwaterBeams::Hulls,
        ..settings(&scene)
    };
    let error = match GpuRenderer::new(lesser.clone(), &scene, &camera, &hulls) {
        Ok(_) => panic!("the hulls were made on a device without their stages"),
        Err(e) => e.to_string(),
    };
    assert!(
        error.contains("tessellationShader") && error.contains("--underwater-beams gather"),
        "{error}"
    );
    assert_clean(Arc::into_inner(lesser).expect("the renderers are dropped"));
}

/// A mesh water surface has no grid for the gather to look beams up in: asked for the
/// gather, the renderer draws the hulls and says so, and a frame from below renders.
#[test]
fn a_mesh_water_surface_keeps_the_hulls_and_says_so() {
    let (mut scene, camera) = scene_and_camera("below");
    let grid = caustics_core::water::generate(&scene.water, 0.0);
    let mesh = caustics_core::mesh::Mesh::new(
        "flat water mesh",
        grid.positions.clone(),
        Some(grid.normals.clone()),
        Some(grid.indices.clone()),
    )
    .expect("the grid is a mesh");
    scene.water.surface = caustics_core::scene::SurfaceKind::Mesh {
        path: "water.gltf".into(),
        mesh: Arc::new(mesh),
    };
    let ctx = Arc::new(validated_context());
    {
        let gather = GpuRenderSettings {
            underwater_beams: UnderwaterBeams::Gather,
            ..settings(&scene)
        };
        let mut renderer =
            GpuRenderer::new(ctx.clone(), &scene, &camera, &gather).expect("the frame is made");
        assert_eq!(renderer.underwater_beams(), UnderwaterBeams::Hulls);
        let warnings = renderer.warnings();
        assert!(
            warnings.len() == 1 && warnings[0].contains("mesh"),
            "{warnings:?}"
        );
        let images = renderer.render_frame(T).expect("the frame renders");
        assert!(
            images.volumetric.mean().element_sum() > 0.0,
            "the hulls over the mesh water are black"
        );
    }
    assert_clean(Arc::into_inner(ctx).expect("the renderer is dropped"));
}

/// The frame graph places the barriers from the passes' declarations, and a validated frame
/// audits those declarations against the buffer addresses each pass pushes to its shaders:
/// a pass that reads a frame buffer it did not declare (`Breakage::UndeclaredRead`, the
/// direct light without its read of the light visibility) is an error naming the pass and
/// the buffer, and the renderer still works after it.
#[test]
fn a_pass_that_reads_a_buffer_it_did_not_declare_fails_the_validated_frame() {
    let ctx = Arc::new(validated_context());
    let (scene, camera) = scene_and_camera("above");
    let broken = GpuRenderSettings {
        breakage: Some(Breakage::UndeclaredRead),
        ..settings(&scene)
    };
    let mut renderer = GpuRenderer::new(ctx.clone(), &scene, &camera, &broken).expect("renderer");
    renderer.prepare_frame(T).expect("prepare_frame");
    let e = ctx
        .submit_and_wait("undeclared read", |cmd| renderer.record_frame(cmd))
        .expect("submission")
        .expect_err("the audit reports the undeclared read");
    let msg = e.to_string();
    eprintln!("{msg}");
    assert!(
        msg.contains("pass `direct light`") && msg.contains("visibility"),
        "the error names the pass and the buffer: {msg}"
    );
    drop(renderer);
    // The same frame declared in full passes the audit.
    let mut renderer =
        GpuRenderer::new(ctx.clone(), &scene, &camera, &settings(&scene)).expect("renderer");
    renderer.run_frame(T).expect("the declared frame");
    drop(renderer);
    assert_clean(Arc::into_inner(ctx).expect("the renderers are gone"));
}

/// `GpuRenderer::memory_estimate`, which `GpuRenderer::new` checks against the device's free
/// memory, against what the allocator holds once a renderer exists and ran a frame: within
/// 25 % over caustics maps of 128^2 to 1024^2, images of 32x18 to 256x144, and the bounce
/// and dispersion that add records. A frame that does not fit (`CAUSTICS_MEMORY_BUDGET`
/// capping the budget) is an error naming the caustics map and one that fits, and makes
/// nothing.
#[test]
fn the_memory_estimate_holds_and_a_frame_that_does_not_fit_is_refused() {
    let ctx = Arc::new(validated_context());
    let (scene, camera) = scene_and_camera("above");
    let mut bounce = scene.clone();
    bounce.render.bounce = true;
    bounce.water.ior = glam::Vec3::new(1.33, 1.335, 1.34);
    let (raster, traced) = (CausticsMapMethod::Raster, CausticsMapMethod::Traced);
    for (scene, map, w, h, method) in [
        (&scene, 128, 32, 18, raster),
        (&scene, 512, 32, 18, raster),
        (&scene, 128, 256, 144, raster),
        (&scene, 1024, 128, 72, raster),
        (&bounce, 256, 64, 36, raster),
        (&scene, 128, 32, 18, traced),
        (&scene, 1024, 128, 72, traced),
    ] {
        let settings = GpuRenderSettings {
            caustics_map: map,
            caustics_map_method: method,
            ..GpuRenderSettings::for_scene(scene, w, h)
        };
        let before = ctx.memory_usage().allocated_bytes;
        let mut renderer = GpuRenderer::new(ctx.clone(), scene, &camera, &settings).unwrap();
        renderer.run_frame(T).unwrap();
        let held = (ctx.memory_usage().allocated_bytes - before) as f64;
        let estimate = GpuRenderer::memory_estimate(scene, &settings) as f64;
        eprintln!(
            "map {map}^2 ({}) at {w}x{h}: estimate {estimate:.3e} bytes, held {held:.3e}",
            method.name()
        );
        assert!(
            (0.75..=1.25).contains(&(estimate / held)),
            "map {map}^2 at {w}x{h}: estimate {estimate} bytes for {held} held"
        );
        drop(renderer);
    }
    // SAFETY of the test: the variable is read by this process's context only.
    unsafe { std::env::set_var("CAUSTICS_MEMORY_BUDGET", "50000000") };
    let big = GpuRenderSettings {
        caustics_map: 1024,
        ..GpuRenderSettings::for_scene(&scene, 64, 36)
    };
    let live = ctx.memory_usage().live_buffers;
    let e = GpuRenderer::new(ctx.clone(), &scene, &camera, &big)
        .err()
        .expect("a 1024^2 map does not fit in 50 MB");
    unsafe { std::env::remove_var("CAUSTICS_MEMORY_BUDGET") };
    let msg = e.to_string();
    assert!(
        msg.contains("1024^2") && msg.contains("--caustics-map 256") && msg.contains("MiB"),
        "{msg}"
    );
    assert_eq!(
        ctx.memory_usage().live_buffers,
        live,
        "nothing is left allocated"
    );
    assert_clean(Arc::into_inner(ctx).expect("the renderers are gone"));
}

/// Step 2 traced instead of rasterised (`CausticsMapMethod::Traced`): the same frame, from
/// above and from below (with the one-bounce map, whose rays start on the map's hits), to
/// within what the two maps' texels differ by (a few 1e-5 of a texel against the oracle's
/// ray cast, `caustics-raster/tests/caustics_map.rs`), and no copy pass.
#[test]
fn a_traced_caustics_map_gives_the_rasterised_frame() {
    let ctx = Arc::new(validated_context());
    for preset in ["above", "below"] {
        let (mut scene, camera) = scene_and_camera(preset);
        scene.render.bounce = preset == "below";
        let frame = |method: CausticsMapMethod| {
            let s = GpuRenderSettings {
                caustics_map: 128,
                caustics_map_method: method,
                ..GpuRenderSettings::for_scene(&scene, 48, 32)
            };
            let mut renderer =
                GpuRenderer::new(ctx.clone(), &scene, &camera, &s).expect("the frame is made");
            let want = match method {
                CausticsMapMethod::Traced => MapMethod::Traced,
                _ => MapMethod::Raster,
            };
            assert_eq!(renderer.caustics_map_method(), want);
            let passes = renderer.run_frame(T).expect("the frame runs");
            let images = renderer.read_back().expect("the frame reads back");
            let copied = passes.iter().any(|p| p.name == "caustics map copy");
            assert_eq!(copied, want == MapMethod::Raster, "{passes:?}");
            images
        };
        let raster = frame(CausticsMapMethod::Raster);
        let traced = frame(CausticsMapMethod::Traced);
        for (layer, a, b) in [
            ("beauty", &raster.beauty, &traced.beauty),
            (
                "surface caustics",
                &raster.surface_caustics,
                &traced.surface_caustics,
            ),
            ("volumetric", &raster.volumetric, &traced.volumetric),
            ("direct", &raster.direct, &traced.direct),
        ] {
            let total: f32 = a.pixels.iter().map(|p| p.element_sum()).sum();
            let diff: f32 = a
                .pixels
                .iter()
                .zip(&b.pixels)
                .map(|(p, q)| (*p - *q).abs().element_sum())
                .sum();
            let worst = a
                .pixels
                .iter()
                .zip(&b.pixels)
                .map(|(p, q)| (*p - *q).abs().max_element() / p.max_element().max(1e-3))
                .fold(0.0f32, f32::max);
            eprintln!(
                "{preset} {layer}: relative L1 {:.2e}, worst pixel {worst:.2e}",
                diff / total
            );
            assert!(total > 0.0, "{preset}: the {layer} layer is black");
            assert!(
                diff <= TRACED_MAP_L1 * total,
                "{preset} {layer}: the traced map's frame differs by {:.2e} of the layer",
                diff / total
            );
        }
    }
    assert_clean(Arc::into_inner(ctx).expect("the renderers are dropped"));
}

/// How much a layer of the traced map's frame may differ from the rasterised map's, as a
/// fraction of the layer's sum.
const TRACED_MAP_L1: f32 = 1e-4;
