//! Every weight is tested: the CPU reference without any one of them is far from the GPU's
//! result, so the comparisons would catch a pass that dropped it.

use caustics_core::image::{Image, ImageRgb};
use caustics_denoise::gpu::{
    self, BlurPass, CombinePass, CombinePassInputs, GuideBuffers, UpsampleInputs, UpsamplePass,
};
use caustics_denoise::{BlurParams, UpsampleParams, bilateral_upsample_with, cross_bilateral_blur};
use caustics_gpu::Buffer;
use caustics_gpu::testing::{assert_clean, validated_context};
use glam::Vec3;

use crate::blur::run_blur;
use crate::inputs::{combine_images, noisy, scene_guide};
use crate::{TOL, assert_close, max_relative_error, read, upload};

/// The largest relative difference, asserted to be far beyond `TOL`: proof that a test
/// comparing against the reference would catch the broken variant.
fn assert_caught(what: &str, gpu: &ImageRgb, broken_cpu: &ImageRgb) {
    let (err, x, y) = max_relative_error(gpu, broken_cpu);
    eprintln!("{what}: differs by up to {err:e} at ({x}, {y})");
    assert!(
        err > 100.0 * TOL,
        "{what}: the GPU result differs from the broken reference by only {err:e}, so the \
         comparison tests would not notice this weight missing"
    );
}

#[test]
fn weights_are_all_tested() {
    let ctx = validated_context();
    {
        let (w, h) = (64, 64);
        let guide = scene_guide(w, h, 1.0);
        let img = noisy(w, h, 80);
        let gpu_guide = GuideBuffers::upload(&ctx, &guide, "weights guide").unwrap();
        let input = upload(&ctx, &img, "weights input");
        let mut pass = BlurPass::new(&ctx, gpu::DENOISE_SURFACE_CAUSTICS, w, h).unwrap();
        let params = BlurParams::default();
        let got = run_blur(&ctx, &mut pass, &input, &gpu_guide, &params, 3);
        assert_close(
            "blur",
            &got,
            &cross_bilateral_blur(&img, &guide, &params, 3).unwrap(),
        );
        let broken = |what, p: BlurParams| {
            assert_caught(
                what,
                &got,
                &cross_bilateral_blur(&img, &guide, &p, 3).unwrap(),
            );
        };
        broken(
            "blur without the depth weight",
            BlurParams {
                sigma_depth: f32::INFINITY,
                depth_edge: f32::INFINITY,
                ..params
            },
        );
        broken(
            "blur without the depth edge",
            BlurParams {
                depth_edge: f32::INFINITY,
                ..params
            },
        );
        broken(
            "blur without the normal weight",
            BlurParams {
                normal_power: 0.0,
                ..params
            },
        );
        broken(
            "blur without the position weight",
            BlurParams {
                sigma_position: f32::INFINITY,
                ..params
            },
        );
        assert_caught(
            "blur with one iteration fewer",
            &got,
            &cross_bilateral_blur(&img, &guide, &params, 2).unwrap(),
        );

        // Upsampling.
        let low_guide = scene_guide(w, h, 2.0);
        let low = noisy(32, 32, 81);
        let gl = GuideBuffers::upload(&ctx, &low_guide, "weights low guide").unwrap();
        let low_buf = upload(&ctx, &low, "weights low");
        let mut up = UpsamplePass::new(&ctx, gpu::UPSAMPLE_VOLUMETRICS, w, h).unwrap();
        let params = UpsampleParams::default();
        ctx.submit_and_wait("weights upsample", |cmd| {
            up.record(
                cmd,
                &UpsampleInputs {
                    low: &low_buf,
                    low_guide: gl.view(),
                    high_guide: gpu_guide.view(),
                    params: &params,
                },
            )
            .map(|_| ())
        })
        .expect("submit")
        .expect("record");
        let got = read(&ctx, up.outputs().image, w, h);
        let upsample = |p| bilateral_upsample_with(&low, &low_guide, &guide, &p).unwrap();
        assert_close("upsample", &got, &upsample(params));
        assert_caught(
            "upsample without the depth weight",
            &got,
            &upsample(UpsampleParams {
                sigma_depth: f32::INFINITY,
                depth_edge: f32::INFINITY,
                ..params
            }),
        );
        assert_caught(
            "upsample without the normal weight",
            &got,
            &upsample(UpsampleParams {
                normal_power: 0.0,
                ..params
            }),
        );

        // Combine: the same sum without the 1/pi of the BRDF, and with the transmittance
        // wrongly applied to the volumetric term as well.
        let imgs = combine_images(w, h, 82);
        let bufs: Vec<Buffer> = imgs.iter().map(|i| upload(&ctx, i, "weights c")).collect();
        let mut comb = CombinePass::new(&ctx, w, h).unwrap();
        ctx.submit_and_wait("weights combine", |cmd| {
            comb.record(
                cmd,
                &CombinePassInputs {
                    direct: &bufs[0],
                    albedo: &bufs[1],
                    caustics_irradiance: &bufs[2],
                    view_transmittance: Some(&bufs[3]),
                    volumetric: &bufs[4],
                },
            )
            .map(|_| ())
        })
        .expect("submit")
        .expect("record");
        let got = read(&ctx, comb.outputs().image, w, h);
        let by_pixel = |f: &dyn Fn(usize) -> Vec3| Image {
            width: w,
            height: h,
            pixels: (0..(w * h) as usize).map(f).collect(),
        };
        let [d, a, e, t, v] = &imgs;
        let px = |img: &ImageRgb, i: usize| img.pixels[i];
        assert_caught(
            "combine without 1/pi",
            &got,
            &by_pixel(&|i| px(t, i) * (px(d, i) + px(a, i) * px(e, i)) + px(v, i)),
        );
        assert_caught(
            "combine attenuating the volumetrics twice",
            &got,
            &by_pixel(&|i| {
                px(t, i) * (px(d, i) + px(a, i) * px(e, i) / std::f32::consts::PI + px(v, i))
            }),
        );
    }
    assert_clean(ctx);
}
