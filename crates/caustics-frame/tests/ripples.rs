//! Ripples (`[[water.ripple]]`) in the GPU frame, lavapipe, validation on: the drops of
//! `tests/scenes/ripples.toml` change the surface caustics on the floor where their rings
//! send the light, and nowhere far from them. Each pixel's floor point is found by
//! refracting its camera ray at the flat water (the ripples lie far from the pixels
//! compared), so "far" is measured in metres on the floor. (The same scene against the
//! reference renderer: `frame_reference.rs`.)

mod common;

use std::sync::Arc;

use caustics_core::optics::refract;
use caustics_frame::{GpuRenderSettings, GpuRenderer};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_raster::PinholeCamera;
use glam::Vec3;

/// The floor's height in the scene file.
const FLOOR: f32 = -2.0;

#[test]
fn a_ripple_changes_the_caustics_where_it_was_dropped_and_nowhere_far_from_it() {
    let scene = common::load_scene("ripples");
    assert_eq!(scene.water.ripples.len(), 2);
    let mut still = scene.clone();
    still.water.ripples.clear();
    let camera = scene.camera;
    let (w, h) = (160, 90);
    let settings = GpuRenderSettings {
        caustics_map: 256,
        ..GpuRenderSettings::for_scene(&scene, w, h)
    };
    let ctx = Arc::new(validated_context());
    let render = |s: &caustics_core::scene::Scene| {
        let mut r = GpuRenderer::new(ctx.clone(), s, &camera, &settings).expect("renderer");
        r.render_frame(0.0).expect("frame").surface_irradiance
    };
    let (rippled, flat) = (render(&scene), render(&still));
    // Each pixel's floor point, through flat water.
    let basis = PinholeCamera {
        position: camera.position,
        look_at: camera.look_at,
        up: Vec3::Y,
        fov_y_deg: camera.fov_y_deg,
    }
    .basis(w, h)
    .unwrap();
    let floor_x = |x: u32, y: u32| -> Option<f32> {
        let d = basis.pixel_direction(x, y, w, h);
        if d.y >= 0.0 {
            return None;
        }
        let at_water = basis.origin + d * ((scene.water.height - basis.origin.y) / d.y);
        let t = refract(d, Vec3::Y, 1.0, scene.water.ior.y).direction()?;
        let floor = at_water + t * ((FLOOR - at_water.y) / t.y);
        (floor.x.abs() < 4.0 && floor.z.abs() < 4.0).then_some(floor.x)
    };
    let (mut near, mut far) = ((0.0f64, 0.0f64, 0usize), (0.0f64, 0.0f64, 0usize));
    for y in 0..h {
        for x in 0..w {
            let Some(fx) = floor_x(x, y) else { continue };
            let i = (x + w * y) as usize;
            let (a, b) = (rippled.pixels[i].y as f64, flat.pixels[i].y as f64);
            // The drops at x = -1.5 and -1.2, their rings within 1.8 m, the light shifted
            // by at most 0.4 m on its way to the floor.
            let bin = if fx < -0.5 {
                &mut near
            } else if fx > 1.2 {
                &mut far
            } else {
                continue;
            };
            bin.0 += (a - b).abs();
            bin.1 += b;
            bin.2 += 1;
        }
    }
    let change = |bin: (f64, f64, usize)| bin.0 / bin.1.max(1e-30);
    eprintln!(
        "relative change: near {:.4} ({} px), far {:.6} ({} px)",
        change(near),
        near.2,
        change(far),
        far.2
    );
    assert!(near.2 > 500 && far.2 > 500, "{near:?} {far:?}");
    assert!(
        change(near) > 0.015,
        "the ripples barely changed the caustics near them"
    );
    assert!(
        change(far) < 0.1 * change(near) && change(far) < 0.005,
        "far from the ripples the caustics changed by {} against {} near them",
        change(far),
        change(near)
    );
    assert_clean(Arc::into_inner(ctx).expect("the renderers are gone"));
}
