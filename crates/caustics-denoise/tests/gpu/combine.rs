//! The combine pass against the CPU's, and the whole of step 7 (blur, upsample, combine) as a
//! frame records it, timed, in one command buffer.

use caustics_denoise::gpu::{
    self, BlurInputs, BlurPass, CombinePass, CombinePassInputs, GuideBuffers, UpsampleInputs,
    UpsamplePass,
};
use caustics_denoise::{
    BlurParams, CombineInputs, UpsampleParams, bilateral_upsample_with, combine,
    cross_bilateral_blur,
};
use caustics_gpu::Buffer;
use caustics_gpu::testing::{assert_clean, validated_context};

use crate::inputs::{combine_images, noisy, scene_guide, uniform, with_odd_background};
use crate::{SIZES, assert_close, read, upload};

#[test]
fn combine_matches_cpu_reference() {
    let ctx = validated_context();
    let mut worst = 0.0f32;
    for (k, &(w, h)) in SIZES.iter().enumerate() {
        let imgs = combine_images(w, h, 60 + 10 * k as u64);
        let bufs: Vec<Buffer> = imgs
            .iter()
            .map(|i| upload(&ctx, i, "combine test input"))
            .collect();
        let mut pass = CombinePass::new(&ctx, w, h).unwrap();
        for with_t in [false, true] {
            let inputs = CombinePassInputs {
                direct: &bufs[0],
                albedo: &bufs[1],
                caustics_irradiance: &bufs[2],
                view_transmittance: with_t.then_some(&bufs[3]),
                volumetric: &bufs[4],
            };
            ctx.submit_and_wait("combine test", |cmd| pass.record(cmd, &inputs).map(|_| ()))
                .expect("submit")
                .expect("record");
            let got = read(&ctx, pass.outputs().image, w, h);
            let want = combine(&CombineInputs {
                direct: &imgs[0],
                albedo: &imgs[1],
                caustics_irradiance: &imgs[2],
                view_transmittance: with_t.then_some(&imgs[3]),
                volumetric: &imgs[4],
            })
            .unwrap();
            let what = format!("combine {w}x{h}, transmittance {with_t}");
            worst = worst.max(assert_close(&what, &got, &want));
        }
    }
    eprintln!("combine: largest relative error {worst:e}");
    assert_clean(ctx);
}

#[test]
fn step_seven_chain_matches_cpu_in_one_command_buffer() {
    // The whole of step 7 as a frame records it: blur the half-resolution surface caustics
    // and volumetrics, upsample both, combine, timed, in one command buffer.
    let ctx = validated_context();
    {
        let (w, h) = (37, 23);
        let high = with_odd_background(scene_guide(w, h, 1.0), 70);
        let low_guide = scene_guide(w, h, 2.0);
        let (lw, lh) = (low_guide.width(), low_guide.height());
        let caustics = noisy(lw, lh, 71);
        let volumetric = uniform(lw, lh, 0.001, 0.3, 72);
        let [direct, albedo, _, transmittance, _] = combine_images(w, h, 73);

        let gl = GuideBuffers::upload(&ctx, &low_guide, "chain low guide").unwrap();
        let gh = GuideBuffers::upload(&ctx, &high, "chain high guide").unwrap();
        let caustics_buf = upload(&ctx, &caustics, "chain caustics");
        let volumetric_buf = upload(&ctx, &volumetric, "chain volumetric");
        let direct_buf = upload(&ctx, &direct, "chain direct");
        let albedo_buf = upload(&ctx, &albedo, "chain albedo");
        let t_buf = upload(&ctx, &transmittance, "chain transmittance");

        let mut blur_c = BlurPass::new(&ctx, gpu::DENOISE_SURFACE_CAUSTICS, lw, lh).unwrap();
        let mut blur_v = BlurPass::new(&ctx, gpu::DENOISE_VOLUMETRICS, lw, lh).unwrap();
        let mut up_c = UpsamplePass::new(&ctx, gpu::UPSAMPLE_SURFACE_CAUSTICS, w, h).unwrap();
        let mut up_v = UpsamplePass::new(&ctx, gpu::UPSAMPLE_VOLUMETRICS, w, h).unwrap();
        let mut comb = CombinePass::new(&ctx, w, h).unwrap();
        let mut timer = ctx
            .create_timer("denoise test timer", 8)
            .expect("timestamp queries (Features::timestamps)");
        let blur_params = BlurParams::default();
        let up_params = UpsampleParams::default();
        ctx.submit_and_wait("step 7", |cmd| -> gpu::Result<()> {
            timer.reset(cmd);
            let c = blur_c.record_timed(
                cmd,
                &BlurInputs {
                    image: &caustics_buf,
                    guide: gl.view(),
                    params: &blur_params,
                    iterations: 4,
                },
                &mut timer,
            )?;
            let v = blur_v.record_timed(
                cmd,
                &BlurInputs {
                    image: &volumetric_buf,
                    guide: gl.view(),
                    params: &blur_params,
                    iterations: 2,
                },
                &mut timer,
            )?;
            let up = |low| UpsampleInputs {
                low,
                low_guide: gl.view(),
                high_guide: gh.view(),
                params: &up_params,
            };
            let e = up_c.record_timed(cmd, &up(c.image), &mut timer)?;
            let l_vol = up_v.record_timed(cmd, &up(v.image), &mut timer)?;
            comb.record_timed(
                cmd,
                &CombinePassInputs {
                    direct: &direct_buf,
                    albedo: &albedo_buf,
                    caustics_irradiance: e.image,
                    view_transmittance: Some(&t_buf),
                    volumetric: l_vol.image,
                },
                &mut timer,
            )?;
            Ok(())
        })
        .expect("submit")
        .expect("record");

        let times = timer.results().expect("timestamps");
        let names: Vec<&str> = times.iter().map(|t| t.name.as_str()).collect();
        assert_eq!(
            names,
            [
                "denoise surface caustics",
                "denoise volumetrics",
                "upsample surface caustics",
                "upsample volumetrics",
                "combine"
            ]
        );
        for t in &times {
            eprintln!("{}: {:.3} ms", t.name, t.milliseconds);
        }

        let e = cross_bilateral_blur(&caustics, &low_guide, &blur_params, 4).unwrap();
        let e = bilateral_upsample_with(&e, &low_guide, &high, &up_params).unwrap();
        let v = cross_bilateral_blur(&volumetric, &low_guide, &blur_params, 2).unwrap();
        let v = bilateral_upsample_with(&v, &low_guide, &high, &up_params).unwrap();
        let want = combine(&CombineInputs {
            direct: &direct,
            albedo: &albedo,
            caustics_irradiance: &e,
            view_transmittance: Some(&transmittance),
            volumetric: &v,
        })
        .unwrap();
        let got = read(&ctx, comb.outputs().image, w, h);
        let err = assert_close("step 7 chain", &got, &want);
        eprintln!("chain: largest relative error {err:e}");
        // The intermediate results are still there to check too.
        assert_close(
            "chain caustics",
            &read(&ctx, up_c.outputs().image, w, h),
            &e,
        );
        assert_close(
            "chain volumetrics",
            &read(&ctx, up_v.outputs().image, w, h),
            &v,
        );
    }
    assert_clean(ctx);
}
