//! The GPU frame's direct and environment layers against the CPU reference renderer's, on the
//! default scene seen from above and from below the water (lavapipe in CI, validation on).
//!
//! Both backends render through the `caustics` binary into EXRs; the layers are compared as
//! means over 8x8-pixel blocks (the reference jitters its camera samples over a tent pixel
//! filter, the GPU traces pixel centres, so only block means are expected to agree). The
//! scene is the built-in one with a 128^2 caustics map (these layers do not depend on it)
//! and few photons (nor do they), with the sky lighting the surfaces (its default: the
//! environment layer then holds the GPU's denoised sky probes against the reference's
//! cosine-sampled ones) and without (backdrop and mirror images of the sky alone). An ablation (IOR 1 for the GPU render: no refraction, no Fresnel split)
//! must fail the same bounds, which shows they see what the water does to the camera rays.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const DEFAULT_SCENE: &str = include_str!("../../caustics-core/src/scene/default.toml");
const W: usize = 64;
const H: usize = 40;
const BLOCK: usize = 8;
/// The GPU frame renders at this many times the size in each axis, and its blocks are that
/// much larger: the GPU traces one ray per pixel centre, the reference 64 per pixel, and
/// through a wavy surface seen from below the sparse sunlit bits need the samples.
const GPU_SCALE: usize = 2;
/// Block errors are relative to the larger of the reference block and 5 % of this: the sky's
/// horizon radiance summed over channels (the default scene's 70 + 80 + 95), the brightest
/// thing either layer shows. Dark blocks then count by their absolute error against the
/// image's scale, not by a ratio of small numbers: from below, the direct layer is a few
/// sunlit wall tops seen through Snell's window and nearly black elsewhere.
const SCALE: f32 = 245.0;
const RGB: [&str; 3] = ["R", "G", "B"];

fn caustics(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_caustics"))
        .args(args)
        .output()
        .expect("the caustics binary runs")
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("caustics-layers-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The default scene for this test, with the water's IOR replaced by `ior` and the sky
/// lighting the surfaces or not.
fn scene_text(ior: &str, lights_scene: bool) -> String {
    let text = DEFAULT_SCENE
        .replace("caustics_map = 2048", "caustics_map = 128")
        .replace("ior = 1.33", &format!("ior = {ior}"))
        .replace(
            "sky_zenith = [25.0, 45.0, 90.0]",
            &format!("sky_zenith = [25.0, 45.0, 90.0]\nlights_scene = {lights_scene}"),
        );
    assert!(text.contains("lights_scene =") && text.contains("caustics_map = 128"));
    text
}

/// Reads the three-channel layer `layer` of an EXR as pixels, row 0 first.
fn exr_layer(path: &Path, layer: &str, scale: usize) -> Vec<[f32; 3]> {
    use exr::prelude::*;
    let image = read_all_data_from_file(path).expect("the EXR reads back");
    let data = &image.layer_data[0];
    assert_eq!(
        (data.size.width(), data.size.height()),
        (W * scale, H * scale)
    );
    let mut out = vec![[0f32; 3]; W * H * scale * scale];
    for (k, c) in RGB.iter().enumerate() {
        let name = format!("{layer}.{c}");
        let channel = data
            .channel_data
            .list
            .iter()
            .find(|ch| ch.name.to_string() == name)
            .unwrap_or_else(|| panic!("{name} missing from {}", path.display()));
        for (i, v) in channel.sample_data.levels_as_slice()[0]
            .values_as_f32()
            .enumerate()
        {
            out[i][k] = v;
        }
    }
    out
}

/// Renders `scene` with `backend` from `camera` into `dir`; returns the EXR's path.
fn render(dir: &Path, scene: &str, backend: &str, camera: &str) -> PathBuf {
    let scene_path = dir.join(format!("{backend}-{camera}.toml"));
    std::fs::write(&scene_path, scene).unwrap();
    let exr = dir.join(format!("{backend}-{camera}.exr"));
    let png = dir.join(format!("{backend}-{camera}.png"));
    let scale = if backend == "gpu" { GPU_SCALE } else { 1 };
    let (w, h) = ((W * scale).to_string(), (H * scale).to_string());
    let mut args = vec![
        "render",
        "--backend",
        backend,
        "--scene",
        scene_path.to_str().unwrap(),
        "--camera",
        camera,
        "--width",
        &w,
        "--height",
        &h,
        "--out",
        png.to_str().unwrap(),
        "--exr",
        exr.to_str().unwrap(),
    ];
    if backend == "gpu" {
        args.push("--validate");
    } else {
        args.extend(["--photons", "2000", "--spp", "64"]);
    }
    let out = caustics(&args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{backend} {camera}: {stderr}");
    if backend == "gpu" {
        assert!(
            stderr.contains("validation: no errors, no leaks"),
            "{stderr}"
        );
    }
    exr
}

/// The mean of each block of an image `scale` times the size (8x8 pixels at scale 1),
/// channels summed, row-major.
fn block_means(img: &[[f32; 3]], scale: usize) -> Vec<f32> {
    let (b, w) = (BLOCK * scale, W * scale);
    (0..H / BLOCK)
        .flat_map(|by| (0..W / BLOCK).map(move |bx| (bx, by)))
        .map(|(bx, by)| {
            let mut sum = 0.0f64;
            for y in by * b..(by + 1) * b {
                for x in bx * b..(bx + 1) * b {
                    let p = img[x + w * y];
                    sum += f64::from(p[0] + p[1] + p[2]);
                }
            }
            (sum / (b * b) as f64) as f32
        })
        .collect()
}

/// Block-mean comparison of one layer: the mean and the largest relative error over the
/// blocks, each block's error |gpu - reference| / max(reference, 5 % of [`SCALE`]) on the
/// sum of its channels.
fn block_errors(gpu: &[[f32; 3]], reference: &[[f32; 3]]) -> (f32, f32) {
    let blocks: Vec<(f32, f32)> = block_means(gpu, GPU_SCALE)
        .into_iter()
        .zip(block_means(reference, 1))
        .collect();
    let floor = 0.05 * SCALE;
    let errors: Vec<f32> = blocks
        .iter()
        .map(|&(g, r)| (g - r).abs() / r.max(floor))
        .collect();
    let mean_error = errors.iter().sum::<f32>() / errors.len() as f32;
    (mean_error, errors.iter().copied().fold(0.0, f32::max))
}

struct Comparison {
    direct: (f32, f32),
    environment: (f32, f32),
}

fn compare(dir: &Path, camera: &str, gpu_ior: &str, lights_scene: bool) -> Comparison {
    compare_scenes(
        dir,
        camera,
        &scene_text("1.33", lights_scene),
        &scene_text(gpu_ior, lights_scene),
        &format!("GPU IOR {gpu_ior}, sky lights the scene {lights_scene}"),
    )
}

/// Renders `reference_scene` with the reference renderer and `gpu_scene` with the GPU frame
/// from `camera`, and compares their direct and environment layers.
fn compare_scenes(
    dir: &Path,
    camera: &str,
    reference_scene: &str,
    gpu_scene: &str,
    what: &str,
) -> Comparison {
    let reference = render(dir, reference_scene, "reference", camera);
    let gpu = render(dir, gpu_scene, "gpu", camera);
    let layer = |name| {
        block_errors(
            &exr_layer(&gpu, name, GPU_SCALE),
            &exr_layer(&reference, name, 1),
        )
    };
    let c = Comparison {
        direct: layer("direct"),
        environment: layer("environment"),
    };
    eprintln!(
        "{camera}, {what}: direct block error mean {:.4} max {:.4}; environment \
         mean {:.4} max {:.4}",
        c.direct.0, c.direct.1, c.environment.0, c.environment.1
    );
    c
}

/// Bounds on the (mean, max) block error of each layer. Measured on lavapipe: at most 0.013
/// mean and 0.12 max (direct, from above), the rest from pixel-centre against jittered tent
/// sampling at wall silhouettes, shadow edges and the rim of Snell's window; without
/// refraction the environment layer from above is 0.16 / 0.43 (0.08 / 0.60 with sky light)
/// and from below both layers are past 0.2 / 2.6, so the bounds sit between with a margin
/// either way.
const DIRECT_BOUND: (f32, f32) = (0.03, 0.2);
const ENVIRONMENT_BOUND: (f32, f32) = (0.03, 0.2);
/// With the sky lighting the surfaces the environment layer also holds the sky probes: four
/// per half-resolution pixel, denoised and gathered like the caustics, against the
/// reference's 64 cosine-sampled probes per pixel. Measured 0.042 mean, 0.16 max (from below,
/// where the sky light is a small signal: the blur's spreading of it across shadow edges,
/// the half resolution and both sides' noise); without refraction 0.08 / 0.60 from above.
const SKY_LIT_ENVIRONMENT_BOUND: (f32, f32) = (0.06, 0.25);

fn environment_bound(lights_scene: bool) -> (f32, f32) {
    if lights_scene {
        SKY_LIT_ENVIRONMENT_BOUND
    } else {
        ENVIRONMENT_BOUND
    }
}

fn within(e: (f32, f32), bound: (f32, f32)) -> bool {
    e.0 <= bound.0 && e.1 <= bound.1
}

#[test]
fn gpu_direct_and_environment_match_the_reference_from_above_and_below() {
    let dir = temp_dir("match");
    for (camera, lights_scene) in [
        ("above", false),
        ("below", false),
        ("above", true),
        ("below", true),
    ] {
        let c = compare(&dir, camera, "1.33", lights_scene);
        assert!(
            within(c.direct, DIRECT_BOUND),
            "{camera}: direct layer block errors {:?} past {DIRECT_BOUND:?}",
            c.direct
        );
        let bound = environment_bound(lights_scene);
        assert!(
            within(c.environment, bound),
            "{camera}: environment layer block errors {:?} past {bound:?}",
            c.environment
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_layer_bounds_fail_without_refraction() {
    let dir = temp_dir("ablation");
    for camera in ["above", "below"] {
        let c = compare(&dir, camera, "1.0", true);
        assert!(
            !within(c.direct, DIRECT_BOUND) || !within(c.environment, environment_bound(true)),
            "{camera}: the GPU frame without refraction still passes: {:?} {:?}",
            c.direct,
            c.environment
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The default scene lit by a spot instead of the sun: 36 kW/sr from 4 m above the water at
/// the pool's -z/+x corner, aimed at its middle with a 35 degree cone, so the walls' tops and
/// inner faces above the water get about the sun's 1000 W/m^2 at 6 m and fall off as 1/r^2,
/// and the cone's edge crosses the pool.
const SPOT_LIGHT: &str = r#"[light]
type = "spot"
position = [3.0, 4.0, -3.0]
direction = [-0.5145, -0.6860, 0.5145]
cone_angle = 35.0
intensity = [36000.0, 34000.0, 32000.0]
"#;

/// The default scene's text with [`SPOT_LIGHT`] for its sun, the sky not lighting the scene
/// and the water's IOR `ior`.
fn spot_scene_text(ior: &str) -> String {
    let text = scene_text(ior, false);
    let start = text.find("[light]").expect("the default scene has a light");
    let end = start
        + text[start..]
            .find("\n[water]")
            .expect("the light precedes the water");
    let spot = format!("{}{SPOT_LIGHT}{}", &text[..start], &text[end..]);
    assert!(spot.contains("type = \"spot\"") && !spot.contains("directional"));
    spot
}

/// The GPU direct-light pass under a spot (`I / r^2` inside the cone, nothing outside) matches
/// the reference's direct layer from above and below, within the sun's bounds: the error
/// sources (silhouettes, shadow edges, Snell's window's rim) are the same, plus the cone's
/// hard edge, a line like a shadow edge. The lit surfaces lie between about 3 and 9 m from
/// the spot, so its 1/r^2 falloff varies their irradiance about ninefold: lighting them as a
/// sun (one direction, no falloff) or ignoring the cone could not stay within 0.03; the
/// ablation renders the GPU frame with the default scene's sun against the reference's spot
/// and must fail the direct bound from above.
#[test]
fn gpu_direct_light_of_a_spot_matches_the_reference() {
    let dir = temp_dir("spot");
    for camera in ["above", "below"] {
        let c = compare_scenes(
            &dir,
            camera,
            &spot_scene_text("1.33"),
            &spot_scene_text("1.33"),
            "spot light",
        );
        assert!(
            within(c.direct, DIRECT_BOUND),
            "{camera}: direct layer under a spot, block errors {:?} past {DIRECT_BOUND:?}",
            c.direct
        );
        assert!(
            within(c.environment, ENVIRONMENT_BOUND),
            "{camera}: environment layer under a spot, block errors {:?} past \
             {ENVIRONMENT_BOUND:?}",
            c.environment
        );
    }
    let sun = compare_scenes(
        &dir,
        "above",
        &spot_scene_text("1.33"),
        &scene_text("1.33", false),
        "reference spot, GPU sun (ablation)",
    );
    assert!(
        !within(sun.direct, DIRECT_BOUND),
        "the direct bound does not tell the spot from the sun: {:?}",
        sun.direct
    );
    std::fs::remove_dir_all(&dir).ok();
}
