//! Bilateral upsampling against the CPU's; upsampling by reprojection, which has no CPU twin of
//! its own, is the plain upsampling for a guide seen straight by the low image's camera, and its
//! w marks the points the low view sees.

use caustics_core::rng::Pcg32;
use caustics_denoise::gpu::{self, GuideBuffers, LowCamera, UpsampleInputs, UpsamplePass};
use caustics_denoise::{UpsampleParams, bilateral_upsample_with};
use caustics_gpu::testing::{assert_clean, validated_context};
use glam::Vec3;

use crate::inputs::{FOV_Y_DEG, noisy, scene_guide, with_odd_background};
use crate::{SIZES, assert_close, read, upload};

#[test]
fn upsample_matches_cpu_reference() {
    let ctx = validated_context();
    let mut worst = 0.0f32;
    for (k, &(w, h)) in SIZES.iter().enumerate() {
        let mut high = with_odd_background(scene_guide(w, h, 1.0), 20 + k as u64);
        let low_guide = with_odd_background(scene_guide(w, h, 2.0), 30 + k as u64);
        let (lw, lh) = (low_guide.width(), low_guide.height());
        assert_eq!((lw, lh), (w.div_ceil(2), h.div_ceil(2)));
        // Force the nearest-depth fallback on a few high pixels: a normal facing away from
        // every tap, and a depth between the two sides of an edge that matches neither.
        let mut rng = Pcg32::new(40 + k as u64, 3);
        for _ in 0..(w * h / 40) {
            let i = rng.next_u32() as usize % high.depth.pixels.len();
            if high.is_geometry(i) {
                high.normal.pixels[i] = -high.normal.pixels[i];
            }
            let j = rng.next_u32() as usize % high.depth.pixels.len();
            if high.is_geometry(j) {
                high.depth.pixels[j] *= 1.5;
            }
        }
        let low = noisy(lw, lh, 50 + k as u64);
        let gl = GuideBuffers::upload(&ctx, &low_guide, "upsample test low guide").unwrap();
        let gh = GuideBuffers::upload(&ctx, &high, "upsample test high guide").unwrap();
        let low_buffer = upload(&ctx, &low, "upsample test low image");
        let mut pass = UpsamplePass::new(&ctx, gpu::UPSAMPLE_SURFACE_CAUSTICS, w, h).unwrap();
        assert_eq!(pass.low_size(), (lw, lh));
        let loose = UpsampleParams {
            sigma_depth: 0.1,
            depth_edge: 0.5,
            normal_power: 4.0,
        };
        // depth_edge 0 sends nearly every geometry pixel to the nearest-depth fallback.
        let extreme = UpsampleParams {
            sigma_depth: 1.0,
            depth_edge: 0.0,
            normal_power: 0.0,
        };
        for params in [UpsampleParams::default(), loose, extreme] {
            let inputs = UpsampleInputs {
                low: &low_buffer,
                low_guide: gl.view(),
                high_guide: gh.view(),
                params: &params,
            };
            ctx.submit_and_wait("upsample test", |cmd| pass.record(cmd, &inputs).map(|_| ()))
                .expect("submit")
                .expect("record");
            let got = read(&ctx, pass.outputs().image, w, h);
            let want = bilateral_upsample_with(&low, &low_guide, &high, &params).unwrap();
            let what = format!("upsample to {w}x{h}, {params:?}");
            worst = worst.max(assert_close(&what, &got, &want));
        }
    }
    eprintln!("upsample: largest relative error {worst:e}");
    assert_clean(ctx);
}

#[test]
fn reprojected_upsampling_of_a_straight_view_is_the_plain_upsampling() {
    let ctx = validated_context();
    let mut timer = ctx.create_timer("reproject test timer", 4).unwrap();
    let mut worst = 0.0f32;
    for (w, h) in [(64, 48), (38, 24)] {
        let mut high = scene_guide(w, h, 1.0);
        let low_guide = scene_guide(w, h, 2.0);
        let (lw, lh) = (low_guide.width(), low_guide.height());
        // One geometry pixel moved behind the camera: it has no low texel and gets 0.
        let behind = high
            .depth
            .pixels
            .iter()
            .position(|z| z.is_finite())
            .unwrap();
        high.position.pixels[behind] = Vec3::new(0.0, 0.0, 1.0);
        let low = noisy(lw, lh, 77);
        let gl = GuideBuffers::upload(&ctx, &low_guide, "reproject test low guide").unwrap();
        let gh = GuideBuffers::upload(&ctx, &high, "reproject test high guide").unwrap();
        let low_buffer = upload(&ctx, &low, "reproject test low image");
        let mut pass = UpsamplePass::new(&ctx, gpu::UPSAMPLE_SURFACE_CAUSTICS, w, h).unwrap();
        let params = UpsampleParams::default();
        let inputs = UpsampleInputs {
            low: &low_buffer,
            low_guide: gl.view(),
            high_guide: gh.view(),
            params: &params,
        };
        // The camera of scene_guide: at the origin looking down -z, y up.
        let camera = LowCamera {
            origin: Vec3::ZERO,
            right: Vec3::X,
            up: Vec3::Y,
            tan_half_y: (FOV_Y_DEG.to_radians() / 2.0).tan(),
            aspect: lw as f32 / lh as f32,
        };
        ctx.submit_and_wait("reproject test", |cmd| {
            timer.reset(cmd);
            pass.record_reprojected(cmd, &inputs, &camera, &mut timer)
                .map(|_| ())
        })
        .expect("submit")
        .expect("record");
        let got = read(&ctx, pass.outputs().image, w, h);
        let want = bilateral_upsample_with(&low, &low_guide, &high, &params).unwrap();
        for (i, (g, c)) in got.pixels.iter().zip(&want.pixels).enumerate() {
            if i == behind || !high.is_geometry(i) {
                assert_eq!(
                    *g,
                    Vec3::ZERO,
                    "pixel {i}: no surface seen by the low camera"
                );
                continue;
            }
            let e = ((*g - *c).abs() / c.abs().max(Vec3::splat(1e-3))).max_element();
            worst = worst.max(e);
        }
    }
    eprintln!("reprojected against plain upsampling: largest relative error {worst:e}");
    assert!(
        worst < 1e-4,
        "reprojection is off the upsampling by {worst}"
    );
    drop(timer);
    assert_clean(ctx);
}

/// The reprojected output's w tells the pixels whose point the low view sees (1: taps
/// blended) from those it does not (0): a point pushed behind the ground along its pixel's
/// ray is hidden by the ground there and takes the nearest-depth fallback, and a point
/// behind the camera gets nothing, while the straight pixels blend taps except where the low
/// texels' depths jump by more than `depth_edge` (10 %) from pixel to pixel: the sphere's
/// outline and the ground near the horizon (measured: 0.89 of the straight geometry pixels
/// blend taps).
#[test]
fn reprojected_upsampling_marks_the_points_the_low_view_sees() {
    let ctx = validated_context();
    let mut timer = ctx.create_timer("reproject flag test timer", 4).unwrap();
    let (w, h) = (64, 48);
    let mut high = scene_guide(w, h, 1.0);
    let low_guide = scene_guide(w, h, 2.0);
    let (lw, lh) = (low_guide.width(), low_guide.height());
    let geometry: Vec<usize> = (0..(w * h) as usize)
        .filter(|&i| high.is_geometry(i))
        .collect();
    let behind = geometry[0];
    high.position.pixels[behind] = Vec3::new(0.0, 0.0, 1.0);
    // A ground pixel (normal +y) of the bottom rows, moved to twice its distance along its
    // own ray (the camera is at the origin): below the ground, so the ground hides it.
    let hidden = *geometry
        .iter()
        .rev()
        .find(|&&i| high.normal.pixels[i] == Vec3::Y)
        .expect("the guide sees the ground");
    high.position.pixels[hidden] *= 2.0;
    high.depth.pixels[hidden] *= 2.0;
    let low = noisy(lw, lh, 78);
    let gl = GuideBuffers::upload(&ctx, &low_guide, "reproject flag test low guide").unwrap();
    let gh = GuideBuffers::upload(&ctx, &high, "reproject flag test high guide").unwrap();
    let low_buffer = upload(&ctx, &low, "reproject flag test low image");
    let mut pass = UpsamplePass::new(&ctx, gpu::UPSAMPLE_SURFACE_CAUSTICS, w, h).unwrap();
    let params = UpsampleParams::default();
    let inputs = UpsampleInputs {
        low: &low_buffer,
        low_guide: gl.view(),
        high_guide: gh.view(),
        params: &params,
    };
    let camera = LowCamera {
        origin: Vec3::ZERO,
        right: Vec3::X,
        up: Vec3::Y,
        tan_half_y: (FOV_Y_DEG.to_radians() / 2.0).tan(),
        aspect: lw as f32 / lh as f32,
    };
    ctx.submit_and_wait("reproject flag test", |cmd| {
        timer.reset(cmd);
        pass.record_reprojected(cmd, &inputs, &camera, &mut timer)
            .map(|_| ())
    })
    .expect("submit")
    .expect("record");
    let texels: Vec<glam::Vec4> = ctx.read_back(pass.outputs().image).expect("read back");
    assert_eq!(
        texels[behind].w, 0.0,
        "a point behind the low camera is not seen"
    );
    assert_eq!(
        texels[hidden].w, 0.0,
        "a point under the ground is not seen"
    );
    assert_ne!(
        texels[hidden].truncate(),
        Vec3::ZERO,
        "the hidden point takes the nearest-depth fallback"
    );
    for (i, t) in texels.iter().enumerate() {
        if !high.is_geometry(i) {
            assert_eq!(t.w, 0.0, "pixel {i}: background is not a seen point");
        }
    }
    let seen = geometry
        .iter()
        .filter(|&&i| i != behind && i != hidden && texels[i].w == 1.0)
        .count();
    let fraction = seen as f32 / (geometry.len() - 2) as f32;
    eprintln!("straight geometry pixels marked seen: {fraction}");
    assert!(
        fraction > 0.8,
        "only {fraction} of the straight geometry pixels blended taps"
    );
    drop((pass, gl, gh, low_buffer, timer));
    assert_clean(ctx);
}
