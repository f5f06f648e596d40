//! The viewer's session on the machine's Vulkan device (lavapipe in CI), validation on: a
//! still frame is the PNG `caustics render` writes, the camera moves between frames (across
//! the water surface too) as a renderer made for the new camera renders, the toggles make a
//! new renderer and refuse bad values, and the layers are the frame's layers.
//!
//! The scene is the built-in default with its water grid cut to 32^2 vertices, at 48x28
//! pixels with a 64^2 caustics map, so each frame takes well under a second on lavapipe.

use std::sync::Arc;

use caustics_core::scene::{Camera, LiveControls, Scene};
use caustics_gpu::testing::{assert_clean, validated_context};

use super::session::{Layer, Shown, Toggles, ViewerSession};
use crate::output;
use caustics_frame::{GpuRenderSettings, GpuRenderer};

fn scene() -> Scene {
    let mut scene = Scene::builtin_default();
    scene.water.resolution = 32;
    scene
}

fn settings(scene: &Scene) -> GpuRenderSettings {
    GpuRenderSettings {
        caustics_map: 64,
        ..GpuRenderSettings::for_scene(scene, 48, 28)
    }
}

/// The PNG bytes `caustics render` writes for `camera` at `t` (RGB, before the PNG encoder),
/// as RGBA.
fn render_png_bytes(
    ctx: &Arc<caustics_gpu::Context>,
    scene: &Scene,
    camera: &Camera,
    settings: &GpuRenderSettings,
    t: f32,
    layer: Layer,
) -> Vec<u8> {
    let mut renderer = GpuRenderer::new(ctx.clone(), scene, camera, settings)
        .unwrap_or_else(|e| panic!("the GPU frame cannot be made: {e}"));
    let images = renderer.render_frame(t).unwrap();
    let image = match layer {
        Layer::Beauty => images.beauty,
        Layer::Direct => images.direct,
        Layer::SurfaceCaustics => images.surface_caustics,
        Layer::Volumetric => images.volumetric,
        Layer::Environment => images.environment,
        Layer::Debug(view) => panic!("{} is not a radiance layer", view.name()),
    };
    let scale = output::exposure_scale(&image, scene.render.exposure);
    output::tonemap(&image, scale)
        .chunks_exact(3)
        .flat_map(|p| [p[0], p[1], p[2], 255])
        .collect()
}

/// Largest byte difference and the fraction of bytes that differ.
fn difference(a: &[u8], b: &[u8]) -> (u8, f32) {
    assert_eq!(a.len(), b.len());
    let worst = a
        .iter()
        .zip(b)
        .map(|(x, y)| x.abs_diff(*y))
        .max()
        .unwrap_or(0);
    let differ = a.iter().zip(b).filter(|(x, y)| x != y).count();
    (worst, differ as f32 / a.len() as f32)
}

/// The same image up to the float atomics' order of addition in the splat, which can move
/// a tone-mapped byte by one.
fn assert_same_image(shown: &[u8], expected: &[u8], what: &str) {
    let (worst, differ) = difference(shown, expected);
    eprintln!(
        "{what}: largest byte difference {worst}, {:.2} % of bytes differ",
        100.0 * differ
    );
    assert!(
        worst <= 1 && differ <= 0.02,
        "{what}: the viewer's frame is not the renderer's (largest byte difference {worst}, \
         {:.1} % of bytes differ)",
        100.0 * differ
    );
}

fn paused_session(ctx: &Arc<caustics_gpu::Context>, scene: &Scene) -> ViewerSession {
    let mut session = ViewerSession::new(
        ctx.clone(),
        scene,
        &scene.camera,
        &settings(scene),
        scene.render.exposure,
    )
    .unwrap_or_else(|e| panic!("the viewer's renderer cannot be made: {e:#}"));
    session.paused = true;
    session
}

#[test]
fn a_still_frame_is_the_png_that_render_writes() {
    let ctx = Arc::new(validated_context());
    let scene = scene();
    let mut session = paused_session(&ctx, &scene);
    session.time = 1.25;
    let shown: Shown = session.render().unwrap();
    assert_eq!((shown.width, shown.height), (48, 28));
    assert_eq!(shown.rgba.len(), 48 * 28 * 4);
    assert!(!shown.camera_in_water);
    assert!(
        shown.times.iter().any(|t| t.name == "combine"),
        "{:?}",
        shown.times
    );
    let expected = render_png_bytes(
        &ctx,
        &scene,
        &scene.camera,
        &settings(&scene),
        1.25,
        Layer::Beauty,
    );
    assert_same_image(&shown.rgba, &expected, "beauty at t = 1.25 s");
    drop(session);
    assert_clean(Arc::into_inner(ctx).expect("nothing else holds the context"));
}

#[test]
fn the_camera_moves_between_frames_and_crosses_the_water() {
    let ctx = Arc::new(validated_context());
    let scene = scene();
    let below = *scene
        .camera_named("below")
        .expect("the default scene has a `below` camera");
    let mut session = paused_session(&ctx, &scene);
    let above = session.render().unwrap();
    assert!(!above.camera_in_water);
    // The same renderer, moved under the water: the frame of a renderer made there.
    session.set_camera(&below);
    let moved = session.render().unwrap();
    assert!(
        moved.camera_in_water,
        "the `below` camera should be in the water"
    );
    let expected = render_png_bytes(&ctx, &scene, &below, &settings(&scene), 0.0, Layer::Beauty);
    assert_same_image(&moved.rgba, &expected, "moved below the water");
    let (_, differ) = difference(&above.rgba, &moved.rgba);
    assert!(
        differ > 0.5,
        "the view from below should differ from the one above"
    );
    // An orbit step, and back up.
    session.set_camera(&scene.camera);
    session.orbit.orbit(0.4, 0.1);
    assert_ne!(session.camera(), scene.camera);
    let turned = session.render().unwrap();
    let expected = render_png_bytes(
        &ctx,
        &scene,
        &session.camera(),
        &settings(&scene),
        0.0,
        Layer::Beauty,
    );
    assert_same_image(&turned.rgba, &expected, "orbited");
    drop(session);
    assert_clean(Arc::into_inner(ctx).expect("nothing else holds the context"));
}

#[test]
fn toggles_make_a_new_renderer_and_bad_ones_are_refused() {
    let ctx = Arc::new(validated_context());
    let scene = scene();
    let mut session = paused_session(&ctx, &scene);
    let first = session.render().unwrap();
    let toggles = session.toggles();
    assert_eq!(
        toggles,
        Toggles {
            bounce: scene.render.bounce,
            reflected: scene.render.reflected,
            denoise: scene.render.denoise,
            caustics_map: 64,
            max_tessellation: scene.render.max_tessellation,
        }
    );
    for bad in [
        Toggles {
            caustics_map: 100,
            ..toggles
        },
        Toggles {
            caustics_map: 8192,
            ..toggles
        },
        Toggles {
            max_tessellation: 0,
            ..toggles
        },
    ] {
        let e = session.set_toggles(bad).unwrap_err().to_string();
        assert!(
            e.contains("power of two") || e.contains("from 1 to 64"),
            "{bad:?}: {e}"
        );
        assert_eq!(
            session.toggles(),
            toggles,
            "a refused change keeps the toggles"
        );
    }
    let again = session.render().unwrap();
    assert_same_image(&again.rgba, &first.rgba, "after refused toggles");
    // Denoise off and one-bounce on: the frame of a renderer made with them.
    let changed = Toggles {
        denoise: false,
        bounce: true,
        caustics_map: 128,
        ..toggles
    };
    session.set_toggles(changed).unwrap();
    assert_eq!(session.toggles(), changed);
    let shown = session.render().unwrap();
    let mut changed_scene = scene.clone();
    changed_scene.render.bounce = true;
    let expected = render_png_bytes(
        &ctx,
        &changed_scene,
        &scene.camera,
        &GpuRenderSettings {
            denoise: false,
            caustics_map: 128,
            ..settings(&scene)
        },
        0.0,
        Layer::Beauty,
    );
    assert_same_image(&shown.rgba, &expected, "denoise off, bounce on, 128^2 map");
    let (_, differ) = difference(&first.rgba, &shown.rgba);
    assert!(
        differ > 0.05,
        "the toggles should change the image ({:.3})",
        differ
    );
    drop(session);
    assert_clean(Arc::into_inner(ctx).expect("nothing else holds the context"));
}

#[test]
fn each_layer_is_the_frames_layer() {
    let ctx = Arc::new(validated_context());
    let scene = scene();
    let mut session = paused_session(&ctx, &scene);
    for layer in [Layer::SurfaceCaustics, Layer::Volumetric, Layer::Direct] {
        session.layer = layer;
        let shown = session.render().unwrap();
        let expected = render_png_bytes(&ctx, &scene, &scene.camera, &settings(&scene), 0.0, layer);
        assert_same_image(&shown.rgba, &expected, layer.name());
    }
    drop(session);
    assert_clean(Arc::into_inner(ctx).expect("nothing else holds the context"));
}

/// A right-click on the water drops a ripple there at the clock's time: the frame changes,
/// the scene holds the drop, and "reset ripples" brings back the same bytes as before it.
#[test]
fn a_dropped_ripple_changes_the_frame_and_reset_takes_it_back() {
    let ctx = Arc::new(validated_context());
    let scene = scene();
    let mut session = paused_session(&ctx, &scene);
    session.time = 0.5;
    let before = session.render().unwrap().rgba;
    let (w, h) = session.size();
    let at = session
        .water_point(w as f32 / 2.0, h as f32 / 2.0)
        .expect("the view's centre looks at the water");
    assert!(
        session.water_point(w as f32 / 2.0, -1000.0).is_none(),
        "above the view"
    );
    session.drop_ripples(&[at]).unwrap();
    let ripples = &session.scene().water.ripples;
    assert_eq!(ripples.len(), 1);
    assert_eq!((ripples[0].position, ripples[0].time), (at, 0.5));
    session.time = 1.0;
    let rippled = session.render().unwrap().rgba;
    session.clear_ripples().unwrap();
    assert!(session.scene().water.ripples.is_empty());
    let cleared = session.render().unwrap().rgba;
    session.time = 0.5;
    assert_eq!(
        session.render().unwrap().rgba,
        before,
        "the reset frame differs"
    );
    let differ = rippled.iter().zip(&cleared).filter(|(a, b)| a != b).count();
    assert!(
        differ > 20,
        "the ripple changed {differ} bytes of the frame"
    );
    drop(session);
    assert_clean(Arc::into_inner(ctx).expect("nothing else holds the context"));
}

/// Each debug view of the panel is drawn from the frame's buffers (on the GPU) and is not
/// black.
#[test]
fn each_debug_view_is_drawn_and_not_black() {
    let ctx = Arc::new(validated_context());
    let scene = scene();
    let mut session = paused_session(&ctx, &scene);
    let views: Vec<Layer> = Layer::ALL
        .into_iter()
        .filter(|l| matches!(l, Layer::Debug(_)))
        .collect();
    assert_eq!(views.len(), caustics_frame::DebugView::ALL.len());
    for layer in views {
        session.layer = layer;
        let shown = session.render().unwrap();
        let pixels = (shown.width * shown.height) as usize;
        assert_eq!(shown.rgba.len(), 4 * pixels);
        let drawn = shown
            .rgba
            .chunks_exact(4)
            .filter(|p| p[..3].iter().any(|&c| c > 8))
            .count();
        assert!(
            drawn > pixels / 10,
            "{}: {drawn} of {pixels} pixels drawn",
            layer.name()
        );
    }
    drop(session);
    assert_clean(Arc::into_inner(ctx).expect("nothing else holds the context"));
}

/// The live scene controls change the frame as the same change made in the scene file does:
/// a session whose controls moved the sun, thickened the medium, raised the IOR with
/// dispersion, changed the wind and stopped the box renders the same bytes as a session of
/// the scene file it saves; with `--watch` an edit of the file on disk is reloaded and the
/// camera kept, and a file that does not parse keeps the scene shown.
#[test]
fn live_controls_render_as_the_scene_they_save_and_watch_reloads_the_file() {
    let ctx = Arc::new(validated_context());
    let dir = std::env::temp_dir().join(format!("caustics-view-live-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("pool.toml");
    let text =
        caustics_core::scene::DEFAULT_SCENE_TOML.replacen("resolution = 128", "resolution = 32", 1);
    std::fs::write(&path, &text).unwrap();
    let scene = caustics_core::scene::load(&path).expect("the scene file loads");
    let camera = *scene.camera_named("below").expect("a below preset");
    let start = |scene: &Scene| {
        let mut s = ViewerSession::new(ctx.clone(), scene, &camera, &settings(scene), 0.0)
            .expect("the session starts");
        s.time = 0.5;
        s.paused = true;
        s
    };
    let mut live = start(&scene);
    let before = live.render().expect("renders").rgba;
    let mut c = live.controls();
    c.light_azimuth_deg += 30.0;
    c.light_elevation_deg = 38.0;
    c.scattering *= 2.0;
    c.phase_g = Some(0.5);
    c.ior = 1.34;
    c.dispersion = true;
    if let Some(w) = &mut c.wind {
        w.speed = 6.0;
        w.choppiness = 0.4;
    }
    c.animation = false;
    live.set_controls(c).expect("the controls apply");
    assert_eq!(live.controls(), c);
    let shown = live.render().expect("renders").rgba;
    let (_, differ) = difference(&shown, &before);
    assert!(
        differ > 0.2,
        "the controls changed only {differ} of the bytes"
    );
    // A value out of range is refused and changes nothing.
    assert!(live.set_controls(LiveControls { ior: 0.5, ..c }).is_err());
    assert_eq!(live.controls(), c);
    let saved = dir.join("pool.saved.toml");
    live.save_scene(&saved).expect("the scene saves");
    let reread = caustics_core::scene::load(&saved).expect("the saved scene loads");
    let from_file = start(&reread).render().expect("renders").rgba;
    assert!(
        from_file == shown,
        "the saved scene renders other bytes than the live one"
    );
    // --watch: the file edited on disk (here: replaced by the saved one) is reloaded with
    // its values, the camera as it was.
    let mut watched = start(&scene);
    watched.watch().expect("a scene file is watched");
    assert!(watched.reload_if_changed().is_none(), "nothing changed yet");
    let camera_before = watched.camera();
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::copy(&saved, &path).unwrap();
    let said = watched.reload_if_changed().expect("the edit is seen");
    assert!(said.starts_with("reloaded"), "{said}");
    assert_eq!(watched.camera(), camera_before);
    assert_eq!(watched.controls(), LiveControls::of(&reread));
    assert!(watched.render().expect("renders").rgba == shown);
    // A file that does not parse keeps the scene shown.
    std::thread::sleep(std::time::Duration::from_millis(20));
    std::fs::write(&path, "[water\n").unwrap();
    let said = watched.reload_if_changed().expect("the edit is seen");
    assert!(said.contains("not reloaded"), "{said}");
    assert_eq!(watched.controls(), LiveControls::of(&reread));
    drop((live, watched));
    std::fs::remove_dir_all(&dir).ok();
    assert_clean(Arc::into_inner(ctx).expect("the sessions are gone"));
}
