//! The GPU passes of step 7 against the CPU references of this crate, on the machine's
//! device (lavapipe in CI) with validation on; every test ends with no validation error and
//! nothing left allocated.
//!
//! Inputs are seeded random images (noise with fireflies, as splatted caustics look) over a
//! realistic guide: a pinhole camera sees a ground plane and a sphere standing on it, so
//! there are depth edges (sphere against plane and sky), smoothly turning normals, a plane
//! receding to the horizon, background (sky) pixels, and a few odd background pixels (NaN,
//! zero and negative depth). Sizes are odd (37x23) to catch edge handling, even (64x64),
//! and tiny (1x1, 2x2, 3x1).
//!
//! The bound: every channel of every pixel within `TOL` = 1e-5 relative of the CPU's. The
//! shaders evaluate the CPU's expressions in its order without contraction, so only `exp`,
//! `pow` and division round differently (a few ulp, ~1e-7 relative in a weight); a weighted
//! mean moves by at most its weights' relative error, and iterations and chained passes add
//! up a handful of those. `weights_are_all_tested` shows that dropping any one weight from
//! the CPU reference moves it from the GPU by far more than `TOL`.
//!
//! Upsampling by reprojection (`UpsamplePass::record_reprojected`) has no CPU twin of its
//! own: for a high guide seen straight by the low image's camera at an even size it must be
//! the plain upsampling, up to the projection's rounding of the tap coordinates.

use caustics_core::image::{Image, ImageRgb};
use caustics_core::rng::Pcg32;
use caustics_denoise::gpu::{
    self, BlurInputs, BlurPass, CombinePass, CombinePassInputs, GpuDenoiseError, GuideBuffers,
    LowCamera, MAX_ITERATIONS, MAX_SIDE, UpsampleInputs, UpsamplePass,
};
use caustics_denoise::{
    BlurParams, CombineInputs, Guide, UpsampleParams, bilateral_upsample_with, combine,
    cross_bilateral_blur, variance_guided_blur,
};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Buffer, Context, MemoryLocation, vk};
use glam::{Vec3, Vec4};

/// Relative bound per channel between GPU and CPU.
const TOL: f32 = 1e-5;

/// Vertical field of view of the test camera.
const FOV_Y_DEG: f32 = 50.0;
const PLANE_Y: f32 = -1.0;
const SPHERE_CENTRE: Vec3 = Vec3::new(0.35, -0.2, -3.2);
const SPHERE_RADIUS: f32 = 0.8;

/// The guide a pinhole camera at the origin looking down -z sees of the plane `y = PLANE_Y`
/// and the sphere, `width x height` pixels whose centres sit at `((x + 0.5) * scale,
/// (y + 0.5) * scale)` in an image of `full_width x full_height` pixels: scale 1 for the full
/// resolution, 2 for the half resolution (whose last texel may reach past an odd border).
fn scene_guide(full_width: u32, full_height: u32, scale: f32) -> Guide {
    let width = (full_width as f32 / scale).ceil() as u32;
    let height = (full_height as f32 / scale).ceil() as u32;
    let tan = (FOV_Y_DEG.to_radians() / 2.0).tan();
    let aspect = full_width as f32 / full_height as f32;
    let mut g = Guide {
        depth: Image::new(width, height, f32::INFINITY),
        normal: Image::new(width, height, Vec3::Z),
        position: Image::new(width, height, Vec3::ZERO),
    };
    for y in 0..height {
        for x in 0..width {
            let sx = (x as f32 + 0.5) * scale / full_width as f32;
            let sy = (y as f32 + 0.5) * scale / full_height as f32;
            let d = Vec3::new(
                (2.0 * sx - 1.0) * aspect * tan,
                (1.0 - 2.0 * sy) * tan,
                -1.0,
            )
            .normalize();
            let mut best: Option<(f32, Vec3)> = None;
            if d.y < 0.0 {
                best = Some(((PLANE_Y / d.y), Vec3::Y));
            }
            // Ray-sphere, nearest root.
            let b = d.dot(SPHERE_CENTRE);
            let disc = b * b - SPHERE_CENTRE.length_squared() + SPHERE_RADIUS * SPHERE_RADIUS;
            if disc >= 0.0 {
                let t = b - disc.sqrt();
                if t > 0.0 && best.is_none_or(|(tb, _)| t < tb) {
                    best = Some((t, ((d * t - SPHERE_CENTRE) / SPHERE_RADIUS).normalize()));
                }
            }
            if let Some((t, n)) = best {
                let p = d * t;
                *g.depth.get_mut(x, y) = -p.z;
                *g.position.get_mut(x, y) = p;
                *g.normal.get_mut(x, y) = n;
            }
        }
    }
    g
}

/// Marks a few pixels background in the other ways the CPU accepts (NaN, zero and negative
/// depth), on images large enough to spare them.
fn with_odd_background(mut g: Guide, seed: u64) -> Guide {
    if g.width() * g.height() < 16 {
        return g;
    }
    let mut rng = Pcg32::new(seed, 99);
    for z in [f32::NAN, 0.0, -2.0, f32::NEG_INFINITY] {
        let i = rng.next_u32() as usize % g.depth.pixels.len();
        g.depth.pixels[i] = z;
    }
    g
}

#[test]
fn test_guide_has_every_feature() {
    // The comparisons below are only as good as the guide: it must have background, both
    // surfaces, and depth edges that stop the default blur.
    for (w, h) in [(37, 23), (64, 64)] {
        let g = with_odd_background(scene_guide(w, h, 1.0), 0);
        let n = g.depth.pixels.len();
        let background = (0..n).filter(|&i| !g.is_geometry(i)).count();
        let plane = (0..n)
            .filter(|&i| g.is_geometry(i) && g.normal.pixels[i] == Vec3::Y)
            .count();
        let sphere = n - background - plane;
        let mut edges = 0;
        for y in 0..h {
            for x in 1..w {
                let (a, b) = (*g.depth.get(x - 1, y), *g.depth.get(x, y));
                if a.is_finite() && b.is_finite() && a > 0.0 && (b - a).abs() / a > 0.1 {
                    edges += 1;
                }
            }
        }
        assert!(
            background >= n / 10 && plane >= n / 10 && sphere >= n / 20 && edges >= 4,
            "{w}x{h}: {background} background, {plane} plane, {sphere} sphere pixels, {edges} \
             depth edges"
        );
    }
}

/// Seeded noise in [0.05, 2.05) per channel, with fireflies (x40) on 3 % of the pixels.
fn noisy(width: u32, height: u32, seed: u64) -> ImageRgb {
    let mut rng = Pcg32::new(seed, 1);
    let mut img = Image::new(width, height, Vec3::ZERO);
    for p in &mut img.pixels {
        let mut c = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 2.0 + 0.05;
        if rng.next_f32() < 0.03 {
            c *= 40.0;
        }
        *p = c;
    }
    img
}

/// Seeded uniform values in [lo, hi) per channel.
fn uniform(width: u32, height: u32, lo: f32, hi: f32, seed: u64) -> ImageRgb {
    let mut rng = Pcg32::new(seed, 2);
    let mut img = Image::new(width, height, Vec3::ZERO);
    for p in &mut img.pixels {
        *p = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * (hi - lo) + lo;
    }
    img
}

/// The largest per-channel relative difference of `a` from the reference `b`, and where.
fn max_relative_error(a: &ImageRgb, b: &ImageRgb) -> (f32, u32, u32) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let mut worst = (0.0f32, 0, 0);
    for y in 0..a.height {
        for x in 0..a.width {
            let (p, q) = (*a.get(x, y), *b.get(x, y));
            for c in 0..3 {
                let err = if p[c] == q[c] {
                    0.0
                } else {
                    (p[c] - q[c]).abs() / q[c].abs().max(1e-20)
                };
                // NaN errors (a NaN pixel) must count as the worst.
                if err.is_nan() || err > worst.0 {
                    worst = (if err.is_nan() { f32::INFINITY } else { err }, x, y);
                }
            }
        }
    }
    worst
}

/// Asserts that the GPU's image is the CPU's within `TOL`; returns the largest error.
fn assert_close(what: &str, gpu: &ImageRgb, cpu: &ImageRgb) -> f32 {
    let (err, x, y) = max_relative_error(gpu, cpu);
    assert!(
        err <= TOL,
        "{what}: pixel ({x}, {y}) is {} on the GPU and {} on the CPU: relative error {err:e} \
         > {TOL:e}",
        gpu.get(x, y),
        cpu.get(x, y)
    );
    err
}

fn upload(ctx: &Context, img: &ImageRgb, name: &str) -> Buffer {
    gpu::upload_rgb(ctx, img, name).expect("upload image")
}

fn read(ctx: &Context, buffer: &Buffer, width: u32, height: u32) -> ImageRgb {
    gpu::read_back_rgb(ctx, buffer, width, height).expect("read back")
}

const SIZES: [(u32, u32); 5] = [(37, 23), (64, 64), (1, 1), (2, 2), (3, 1)];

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

fn run_blur(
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

/// The five combine inputs of one size, seeded.
fn combine_images(w: u32, h: u32, seed: u64) -> [ImageRgb; 5] {
    [
        uniform(w, h, 0.0, 3.0, seed),       // direct
        uniform(w, h, 0.02, 0.95, seed + 1), // albedo
        noisy(w, h, seed + 2),               // caustics irradiance
        uniform(w, h, 0.05, 1.0, seed + 3),  // view transmittance
        uniform(w, h, 0.001, 0.2, seed + 4), // volumetric
    ]
}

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
