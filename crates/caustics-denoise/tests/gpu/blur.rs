//! The cross-bilateral and variance-guided blurs against the CPU's over every size, parameter
//! set and iteration count, and two blurs recorded into one command buffer.

use caustics_core::image::ImageRgb;
use caustics_core::rng::Pcg32;
use caustics_denoise::gpu::{self, BlurInputs, BlurPass, GuideBuffers};
use caustics_denoise::{BlurParams, cross_bilateral_blur, variance_guided_blur};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Buffer, Context, MemoryLocation, vk};
use glam::Vec4;

use crate::inputs::{noisy, scene_guide, with_odd_background};
use crate::{SIZES, assert_close, read, upload};

/// A second set of blur parameters: wider depth tolerance, weak normal weight, no position
/// weight (sigma_position infinite, so the shader gets 1 / inf^2 = 0).
fn loose_blur() -> BlurParams {
    BlurParams {
        sigma_depth: 0.05,
        depth_edge: 0.3,
        normal_power: 8.0,
        sigma_position: f32::INFINITY,
    }
}

/// Parameters at the ends of their ranges: only exactly equal depths mix (depth_edge 0), the
/// normal weight is 1 (power 0), and a tight world-space reach.
fn extreme_blur() -> BlurParams {
    BlurParams {
        sigma_depth: 1e3,
        depth_edge: 0.0,
        normal_power: 0.0,
        sigma_position: 0.05,
    }
}

pub fn run_blur(
    ctx: &Context,
    pass: &mut BlurPass,
    input: &Buffer,
    guide: &GuideBuffers,
    params: &BlurParams,
    iterations: u32,
) -> ImageRgb {
    let inputs = BlurInputs {
        image: input,
        guide: guide.view(),
        params,
        iterations,
    };
    ctx.submit_and_wait("blur test", |cmd| pass.record(cmd, &inputs).map(|_| ()))
        .expect("submit")
        .expect("record");
    let out = pass.outputs();
    read(ctx, out.image, out.width, out.height)
}

#[test]
fn blur_matches_cpu_reference() {
    let ctx = validated_context();
    let mut worst = 0.0f32;
    for (k, &(w, h)) in SIZES.iter().enumerate() {
        let guide = with_odd_background(scene_guide(w, h, 1.0), k as u64);
        let img = noisy(w, h, 10 + k as u64);
        let gpu_guide = GuideBuffers::upload(&ctx, &guide, "blur test guide").expect("guide");
        let input = upload(&ctx, &img, "blur test input");
        let mut pass = BlurPass::new(&ctx, gpu::DENOISE_SURFACE_CAUSTICS, w, h).expect("blur pass");
        for params in [BlurParams::default(), loose_blur(), extreme_blur()] {
            for iterations in [0, 1, 2, 5] {
                let got = run_blur(&ctx, &mut pass, &input, &gpu_guide, &params, iterations);
                let want = cross_bilateral_blur(&img, &guide, &params, iterations).unwrap();
                let what = format!("blur {w}x{h}, {iterations} iterations, {params:?}");
                worst = worst.max(assert_close(&what, &got, &want));
                if iterations == 0 {
                    assert_eq!(got, img, "{what}: zero iterations copy the input");
                }
            }
        }
    }
    eprintln!("blur: largest relative error {worst:e}");
    assert_clean(ctx);
}

/// The variance-guided blur (`BlurPass::record_guided`, the variance in each texel's w)
/// against `variance_guided_blur`: the image and the filtered variance, over every size,
/// parameter set and iteration count, with variances from zero (converged: the pixel keeps
/// its value) to far above the pixel's own spread.
#[test]
fn variance_guided_blur_matches_cpu_reference() {
    let ctx = validated_context();
    let mut worst = 0.0f32;
    for (k, &(w, h)) in SIZES.iter().enumerate() {
        let guide = with_odd_background(scene_guide(w, h, 1.0), k as u64);
        let img = noisy(w, h, 20 + k as u64);
        let mut rng = Pcg32::new(30 + k as u64, 3);
        let variance: Vec<f32> = (0..w * h)
            .map(|i| match i % 4 {
                0 => 0.0,
                _ => rng.next_f32() * 4.0,
            })
            .collect();
        let texels: Vec<Vec4> = img
            .pixels
            .iter()
            .zip(&variance)
            .map(|(c, &v)| c.extend(v))
            .collect();
        let gpu_guide = GuideBuffers::upload(&ctx, &guide, "guided guide").expect("guide");
        let input = ctx
            .create_buffer_with_data(
                &texels,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuOnly,
                "guided input",
            )
            .expect("input");
        let mut pass = BlurPass::new(&ctx, "guided blur", w, h).expect("blur pass");
        for params in [BlurParams::default(), loose_blur()] {
            for iterations in [0, 1, 3] {
                let inputs = blur_inputs(&input, gpu_guide.view(), &params, iterations);
                ctx.submit_and_wait("guided blur test", |cmd| {
                    pass.record_guided(cmd, &inputs).map(|_| ())
                })
                .expect("submit")
                .expect("record");
                let out: Vec<Vec4> = ctx.read_back(pass.outputs().image).expect("read");
                let got = ImageRgb {
                    width: w,
                    height: h,
                    pixels: out
                        .iter()
                        .take((w * h) as usize)
                        .map(|t| t.truncate())
                        .collect(),
                };
                let (want, want_var) =
                    variance_guided_blur(&img, &variance, &guide, &params, iterations).unwrap();
                let what = format!("guided blur {w}x{h}, {iterations} iterations, {params:?}");
                worst = worst.max(assert_close(&what, &got, &want));
                for (i, (t, v)) in out.iter().zip(&want_var).enumerate() {
                    let err = (t.w - v).abs() / v.abs().max(1e-6);
                    assert!(
                        err <= 1e-3,
                        "{what}: variance of pixel {i}: GPU {}, CPU {v}",
                        t.w
                    );
                }
            }
        }
    }
    eprintln!("guided blur: largest relative error {worst:e}");
    assert_clean(ctx);
}

fn blur_inputs<'a>(
    image: &'a Buffer,
    guide: gpu::GuideView<'a>,
    params: &'a BlurParams,
    iterations: u32,
) -> BlurInputs<'a> {
    BlurInputs {
        image,
        guide,
        params,
        iterations,
    }
}

#[test]
fn blur_records_twice_in_one_command_buffer() {
    // The second record overwrites the ping-pong buffers the first left its result in; its
    // barriers must order that after the first's reads, and its output must be its own.
    let ctx = validated_context();
    {
        let (w, h) = (37, 23);
        let guide = scene_guide(w, h, 1.0);
        let (a, b) = (noisy(w, h, 1), noisy(w, h, 2));
        let gpu_guide = GuideBuffers::upload(&ctx, &guide, "twice guide").expect("guide");
        let (ga, gb) = (upload(&ctx, &a, "twice a"), upload(&ctx, &b, "twice b"));
        let mut first = BlurPass::new(&ctx, gpu::DENOISE_SURFACE_CAUSTICS, w, h).unwrap();
        let mut second = BlurPass::new(&ctx, gpu::DENOISE_VOLUMETRICS, w, h).unwrap();
        let params = BlurParams::default();
        let view = gpu_guide.view();
        ctx.submit_and_wait("blur twice", |cmd| -> gpu::Result<()> {
            first.record(cmd, &blur_inputs(&ga, view, &params, 3))?;
            // `second` reads `first`'s output; then `first` runs again on other data, which
            // must wait for that read.
            second.record(cmd, &blur_inputs(first.outputs().image, view, &params, 2))?;
            first.record(cmd, &blur_inputs(&gb, view, &params, 4))?;
            Ok(())
        })
        .expect("submit")
        .expect("record");
        let blur = |img: &ImageRgb, n| cross_bilateral_blur(img, &guide, &params, n).unwrap();
        let want_second = blur(&blur(&a, 3), 2);
        let want_first = blur(&b, 4);
        let got_second = read(&ctx, second.outputs().image, w, h);
        let got_first = read(&ctx, first.outputs().image, w, h);
        assert_close("blur of a blur", &got_second, &want_second);
        assert_close("second record", &got_first, &want_first);
    }
    assert_clean(ctx);
}
