//! The debug views (`caustics_frame::debug_view`) on lavapipe, validation on: each is drawn
//! from the last frame's buffers and is not black, and each shows what its buffer holds
//! (the map's normals point up, its positions span the water, the traced hits land on
//! instances, the gather counted photons where the surface caustics are lit and nowhere
//! they are not, the water's compression is near 1 and its factor 1 over most of it); before a frame, and for the gather's views under the splat, the renderer
//! says what to do.

use std::sync::Arc;

use caustics_core::image::ImageRgb;
use caustics_core::scene::Scene;
use caustics_frame::{DebugView, GpuRenderSettings, GpuRenderer, SurfaceCaustics};
use caustics_gpu::testing::{assert_clean, validated_context};
use glam::Vec3;

fn setup() -> (Scene, caustics_core::scene::Camera, GpuRenderSettings) {
    let mut scene = Scene::builtin_default();
    scene.water.resolution = 16;
    let camera = *scene.camera_named("above").expect("the preset above");
    let settings = GpuRenderSettings {
        caustics_map: 64,
        ..GpuRenderSettings::for_scene(&scene, 48, 32)
    };
    (scene, camera, settings)
}

/// The pixels of the map's letterboxed square (the image's middle `h x h`).
fn square(image: &ImageRgb) -> Vec<Vec3> {
    let (w, h) = (image.width, image.height);
    let x0 = (w - h) / 2;
    (0..h)
        .flat_map(|y| (x0..x0 + h).map(move |x| (x, y)))
        .map(|(x, y)| image.pixels[(x + w * y) as usize])
        .collect()
}

fn lit(pixels: &[Vec3]) -> usize {
    pixels.iter().filter(|p| p.max_element() > 0.02).count()
}

#[test]
fn every_debug_view_draws_its_buffer() {
    let ctx = Arc::new(validated_context());
    let (scene, camera, settings) = setup();
    {
        let mut renderer = GpuRenderer::new(ctx.clone(), &scene, &camera, &settings)
            .expect("the renderer is made");
        let e = renderer
            .debug_view(DebugView::TracedHits)
            .expect_err("a debug view before a frame");
        assert!(e.to_string().contains("render a frame first"), "{e}");
        let images = renderer.render_frame(0.25).expect("the frame renders");
        for view in DebugView::ALL {
            let image = renderer
                .debug_view(view)
                .unwrap_or_else(|e| panic!("{}: {e}", view.name()));
            assert_eq!((image.width, image.height), (48, 32), "{}", view.name());
            assert!(
                image
                    .pixels
                    .iter()
                    .all(|p| p.is_finite() && p.min_element() >= 0.0 && p.max_element() <= 1.0),
                "{}: colours outside 0..1",
                view.name()
            );
            let n = image.pixels.len();
            let shown = lit(&image.pixels);
            assert!(
                shown > n / 10,
                "{}: {shown} of {n} pixels drawn",
                view.name()
            );
            match view {
                DebugView::CausticsMapNormals => {
                    // The water's normals are near +y: green above one half, where there is
                    // water (the default pool covers the map).
                    let s = square(&image);
                    let up = s.iter().filter(|p| p.y > 0.9).count();
                    assert!(up > s.len() / 2, "{up} of {} texels face up", s.len());
                }
                DebugView::CausticsMapPositions => {
                    // x runs red across the map and z blue down it.
                    let s = square(&image);
                    let side = image.height as usize;
                    let row = &s[side / 2 * side..(side / 2 + 1) * side];
                    let (left, right) = (row[side / 8], row[side - 1 - side / 8]);
                    let column = |y: usize| s[y * side + side / 2];
                    let (top, bottom) = (column(side / 8), column(side - 1 - side / 8));
                    assert!(
                        (right.x - left.x).abs() > 0.3 && (bottom.z - top.z).abs() > 0.3,
                        "positions do not run across the map: {left} {right} {top} {bottom}"
                    );
                }
                DebugView::TracedHits => {
                    let s = square(&image);
                    assert!(
                        lit(&s) > s.len() / 2,
                        "{} of {} texels hit",
                        lit(&s),
                        s.len()
                    );
                }
                DebugView::Compression | DebugView::Tessellation => {
                    // From above most of the image sees the pool; light spreads about as much
                    // as it focuses, so most triangles' ratios are near 1 (green), and
                    // the factor is 1 (dark blue) on most of them.
                    let water = image
                        .pixels
                        .iter()
                        .filter(|p| p.max_element() > 0.0)
                        .count();
                    assert!(
                        water * 10 >= n * 4,
                        "{}: {water} of {n} see water",
                        view.name()
                    );
                    let near_one = image
                        .pixels
                        .iter()
                        .filter(|p| {
                            if view == DebugView::Compression {
                                p.y > p.x && p.y > p.z
                            } else {
                                p.z > p.x && p.z > p.y
                            }
                        })
                        .count();
                    assert!(
                        near_one * 4 >= water,
                        "{}: {near_one} of {water} near a ratio of 1",
                        view.name()
                    );
                }
                DebugView::WaterWireframe | DebugView::BeamHulls => {
                    // Lines in their colours over the dimmed beauty (below 0.6).
                    let line = |p: &Vec3| {
                        if view == DebugView::WaterWireframe {
                            (*p - Vec3::new(0.85, 0.95, 1.0)).abs().max_element() < 1e-3
                        } else {
                            p.x >= 0.95 && p.z <= 0.3
                        }
                    };
                    let lines = image.pixels.iter().filter(|p| line(p)).count();
                    let background = image
                        .pixels
                        .iter()
                        .filter(|p| !line(p) && p.max_element() > 0.0)
                        .count();
                    assert!(
                        lines > n / 20 && background > n / 20,
                        "{}: {lines} line and {background} background pixels of {n}",
                        view.name()
                    );
                }
                DebugView::GatherCount | DebugView::GatherNoise => {
                    // Photons were counted where the surface caustics are lit, and not where
                    // they are black (the sky, the walls' shade).
                    let caustics = &images.surface_irradiance.pixels;
                    let (mut agree, mut total) = (0usize, 0usize);
                    for (p, e) in image.pixels.iter().zip(caustics) {
                        total += 1;
                        if (p.max_element() > 0.0) == (e.max_element() > 0.0) {
                            agree += 1;
                        }
                    }
                    assert!(
                        agree * 100 >= total * 95,
                        "{}: photons counted where the irradiance is not lit or the reverse: \
                         {agree} of {total} agree",
                        view.name()
                    );
                }
            }
        }
    }
    {
        let splat = GpuRenderSettings {
            surface_caustics: SurfaceCaustics::Splat,
            ..settings
        };
        let mut renderer =
            GpuRenderer::new(ctx.clone(), &scene, &camera, &splat).expect("the splat renderer");
        renderer
            .render_frame(0.25)
            .expect("the splat frame renders");
        let e = renderer
            .debug_view(DebugView::GatherCount)
            .expect_err("the gather's view under the splat");
        assert!(e.to_string().contains("surface caustics"), "{e}");
        renderer
            .debug_view(DebugView::CausticsMapNormals)
            .expect("the map's view under the splat");
    }
    assert_clean(Arc::into_inner(ctx).expect("the renderers are gone"));
}
