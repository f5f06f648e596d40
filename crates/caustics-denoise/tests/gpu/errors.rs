//! Bad sizes, guides, buffers and parameters are refused with errors that name them.

use caustics_core::image::Image;
use caustics_denoise::gpu::{
    self, BlurInputs, BlurPass, CombinePass, CombinePassInputs, GpuDenoiseError, GuideBuffers,
    MAX_ITERATIONS, MAX_SIDE, UpsampleInputs, UpsamplePass,
};
use caustics_denoise::{BlurParams, UpsampleParams};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{MemoryLocation, vk};
use glam::Vec3;

use crate::inputs::{noisy, scene_guide};
use crate::upload;

#[test]
fn bad_inputs_are_refused() {
    let ctx = validated_context();
    {
        // Sizes.
        for (w, h) in [(0, 5), (5, 0), (MAX_SIDE + 1, 1)] {
            let err = BlurPass::new(&ctx, gpu::DENOISE_SURFACE_CAUSTICS, w, h)
                .err()
                .expect("bad blur size");
            assert!(matches!(err, GpuDenoiseError::BadSize { .. }), "{err}");
            assert!(
                err.to_string()
                    .contains(&format!("is {w}x{h}: each side must be 1 to 16384 pixels")),
                "{err}"
            );
            assert!(UpsamplePass::new(&ctx, gpu::UPSAMPLE_VOLUMETRICS, w, h).is_err());
            assert!(CombinePass::new(&ctx, w, h).is_err());
        }
        let empty = Image::new(0, 0, Vec3::ZERO);
        assert!(matches!(
            gpu::upload_rgb(&ctx, &empty, "empty"),
            Err(GpuDenoiseError::BadSize { .. })
        ));

        let (w, h) = (8, 6);
        let guide = scene_guide(w, h, 1.0);
        let g = GuideBuffers::upload(&ctx, &guide, "bad guide").unwrap();
        let other = GuideBuffers::upload(&ctx, &scene_guide(9, 6, 1.0), "other guide").unwrap();
        let input = upload(&ctx, &noisy(w, h, 1), "bad input");
        let small = ctx
            .create_buffer(
                16 * 47,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuOnly,
                "too small",
            )
            .unwrap();
        let mut blur = BlurPass::new(&ctx, gpu::DENOISE_SURFACE_CAUSTICS, w, h).unwrap();
        let params = BlurParams::default();
        let nan = BlurParams {
            sigma_depth: f32::NAN,
            ..params
        };
        let record = |blur: &mut BlurPass, inputs: BlurInputs| -> String {
            ctx.submit_and_wait("bad blur", |cmd| blur.record(cmd, &inputs).map(|_| ()))
                .expect("submit")
                .expect_err("refused")
                .to_string()
        };
        let base = BlurInputs {
            image: &input,
            guide: g.view(),
            params: &params,
            iterations: 2,
        };
        let err = record(
            &mut blur,
            BlurInputs {
                guide: other.view(),
                ..base
            },
        );
        assert!(
            err.contains("blur guide is 9x6 but pass `denoise surface caustics` needs 8x6"),
            "{err}"
        );
        let err = record(
            &mut blur,
            BlurInputs {
                image: &small,
                ..base
            },
        );
        assert!(
            err.contains("blur input buffer `too small` holds 752 bytes but 8x6 pixels"),
            "{err}"
        );
        let err = record(
            &mut blur,
            BlurInputs {
                iterations: MAX_ITERATIONS + 1,
                ..base
            },
        );
        assert!(err.contains("17 blur iterations are more than 16"), "{err}");
        let err = record(
            &mut blur,
            BlurInputs {
                params: &nan,
                ..base
            },
        );
        assert!(err.contains("sigma_depth = NaN is invalid"), "{err}");
        // Upsampling: the low guide must be half the pass's size, rounded up.
        let mut up = UpsamplePass::new(&ctx, gpu::UPSAMPLE_SURFACE_CAUSTICS, 7, 5).unwrap();
        let low = GuideBuffers::upload(&ctx, &scene_guide(7, 5, 2.0), "low guide").unwrap();
        let high = GuideBuffers::upload(&ctx, &scene_guide(7, 5, 1.0), "high guide").unwrap();
        let up_params = UpsampleParams::default();
        let up_record = |up: &mut UpsamplePass, inputs: UpsampleInputs| -> String {
            ctx.submit_and_wait("bad upsample", |cmd| up.record(cmd, &inputs).map(|_| ()))
                .expect("submit")
                .expect_err("refused")
                .to_string()
        };
        let up_base = UpsampleInputs {
            low: &input,
            low_guide: low.view(),
            high_guide: high.view(),
            params: &up_params,
        };
        let err = up_record(
            &mut up,
            UpsampleInputs {
                low_guide: g.view(),
                ..up_base
            },
        );
        assert!(
            err.contains(
                "low guide is 8x6 but pass `upsample surface caustics` needs 4x3 (half its \
                 output size, rounded up)"
            ),
            "{err}"
        );
        let err = up_record(
            &mut up,
            UpsampleInputs {
                high_guide: low.view(),
                ..up_base
            },
        );
        assert!(err.contains("high guide is 4x3 but pass"), "{err}");
        let bad_up = UpsampleParams {
            depth_edge: -1.0,
            ..up_params
        };
        let err = up_record(
            &mut up,
            UpsampleInputs {
                params: &bad_up,
                ..up_base
            },
        );
        assert!(err.contains("depth_edge = -1 is invalid"), "{err}");

        // Combine: every buffer must hold the pass's pixels.
        let mut comb = CombinePass::new(&ctx, w, h).unwrap();
        let err = ctx
            .submit_and_wait("bad combine", |cmd| {
                comb.record(
                    cmd,
                    &CombinePassInputs {
                        direct: &input,
                        albedo: &input,
                        caustics_irradiance: &input,
                        view_transmittance: Some(&small),
                        volumetric: &input,
                    },
                )
                .map(|_| ())
            })
            .expect("submit")
            .expect_err("refused")
            .to_string();
        assert!(
            err.contains("view transmittance buffer `too small`"),
            "{err}"
        );
    }
    assert_clean(ctx);
}
