//! Golden images of the GPU frame's intermediate buffers (caustics map, refracted caustics
//! map, surface splat, gathered surface caustics, beams, denoised surface caustics, final
//! combine), compared with FLIP
//! (LDR-FLIP, Andersson et al. 2020, through the `nv-flip` crate) by its mean and 95th
//! percentile, as wgpu compares its goldens.
//!
//! One frame of `tests/scenes/waves_below.toml` (camera `default`, 128x72, caustics map
//! 128^2, denoise on, frame time 0) is rendered on a validated context and every
//! [`Intermediate`] read back (the splat's two from a second frame with
//! `SurfaceCaustics::Splat`, the rest from the default frame); each becomes an 8-bit sRGB image by a fixed mapping
//! ([`to_ldr`]) and is compared with `tests/goldens/<name>.png`. A failure writes
//! `<name>-actual.png` and `<name>-difference.png` (the FLIP error map in the magma colour
//! map) next to the golden. `cargo xtask golden --bless` (this test with
//! `CAUSTICS_BLESS=1`) rewrites the goldens instead; bless only after looking at the
//! actual images.

mod common;

use std::path::{Path, PathBuf};

use caustics_core::image::ImageRgb;
use caustics_frame::{Breakage, Intermediate, SurfaceCaustics};
use common::*;

/// The environment variable that switches the test to rewriting the goldens.
const BLESS: &str = "CAUSTICS_BLESS";
/// Caustics-map side of the golden frame (kept small: the two map goldens are this square).
const GOLDEN_MAP: u32 = 128;
/// Largest FLIP mean and 95th percentile accepted. Two renders on lavapipe give identical
/// 8-bit images (measured FLIP 0 for every intermediate; the splat's float atomic adds could
/// reorder, and did not change a pixel's 8-bit value); a broken pass moves whole regions
/// (the footprint breakage measures a mean of 0.63 and a 95th percentile of 0.97 on the
/// splat, see [`the_golden_comparison_catches_a_broken_splat`]). These bounds leave room for
/// another driver's rounding and transcendental functions.
const MAX_MEAN: f32 = 0.02;
const MAX_P95: f32 = 0.10;

/// `tests/goldens/` at the repository root.
fn goldens_dir() -> PathBuf {
    repo_root().join("tests/goldens")
}

/// The exposure that maps an intermediate's physical values to about 0.5 after the tone
/// map, chosen once for the golden scene (irradiance about 300 W/m^2, in-scattered radiance
/// about 6 W m^-2 sr^-1, combined radiance about 100).
fn exposure(which: Intermediate) -> f32 {
    match which {
        Intermediate::CausticsMap | Intermediate::RefractedCausticsMap => 1.0,
        Intermediate::SurfaceSplat | Intermediate::SurfaceGather | Intermediate::Denoised => {
            1.0 / 300.0
        }
        Intermediate::Beams => 1.0 / 6.0,
        Intermediate::Final => 1.0 / 100.0,
    }
}

/// The 8-bit sRGB image FLIP compares: unit normals as `0.5 + 0.5 n` (zero, no water, stays
/// black), fractions in [0, 1] as they are, radiometric values times [`exposure`] through
/// `x / (1 + x)`; then the sRGB transfer function (except for normals, which are data).
fn to_ldr(which: Intermediate, image: &ImageRgb) -> Vec<u8> {
    let srgb = |v: f32| {
        let v = v.clamp(0.0, 1.0);
        if v <= 0.003_130_8 {
            12.92 * v
        } else {
            1.055 * v.powf(1.0 / 2.4) - 0.055
        }
    };
    let scale = exposure(which);
    image
        .pixels
        .iter()
        .flat_map(|p| {
            let mapped: [f32; 3] = match which {
                Intermediate::CausticsMap if *p == glam::Vec3::ZERO => [0.0; 3],
                Intermediate::CausticsMap => (p.to_array()).map(|c| 0.5 + 0.5 * c),
                Intermediate::RefractedCausticsMap => p.to_array().map(srgb),
                _ => p.to_array().map(|c| {
                    let x = (c * scale).max(0.0);
                    srgb(x / (1.0 + x))
                }),
            };
            mapped.map(|c| (c * 255.0 + 0.5) as u8)
        })
        .collect()
}

fn write_png(path: &Path, width: u32, height: u32, rgb: &[u8]) {
    let file = std::fs::File::create(path)
        .unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), width, height);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder
        .write_header()
        .and_then(|mut w| w.write_image_data(rgb))
        .unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
}

/// The golden as 8-bit RGB, or `None` when there is no such file.
fn read_png(path: &Path) -> Option<(u32, u32, Vec<u8>)> {
    let file = std::fs::File::open(path).ok()?;
    let mut decoder = png::Decoder::new(std::io::BufReader::new(file));
    decoder.set_transformations(png::Transformations::EXPAND | png::Transformations::STRIP_16);
    let mut reader = decoder
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut buf = vec![0; reader.output_buffer_size().expect("a small image")];
    let info = reader
        .next_frame(&mut buf)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    buf.truncate(info.buffer_size());
    let rgb = match info.color_type {
        png::ColorType::Rgb => buf,
        png::ColorType::Rgba => buf.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
        other => panic!("{}: colour type {other:?}; goldens are RGB", path.display()),
    };
    Some((info.width, info.height, rgb))
}

/// FLIP of `test` against `reference` (same size, 8-bit RGB): mean, 95th percentile and the
/// error map in the magma colour map.
fn flip(width: u32, height: u32, reference: &[u8], test: &[u8]) -> (f32, f32, Vec<u8>) {
    let error = nv_flip::flip(
        nv_flip::FlipImageRgb8::with_data(width, height, reference),
        nv_flip::FlipImageRgb8::with_data(width, height, test),
        nv_flip::DEFAULT_PIXELS_PER_DEGREE,
    );
    let mut pool = nv_flip::FlipPool::from_image(&error);
    let colours = error.apply_color_lut(&nv_flip::magma_lut()).to_vec();
    (pool.mean(), pool.get_percentile(0.95, false), colours)
}

/// Renders the golden frame, with `breakage`, and reads back every intermediate: the
/// splat's from a frame that splats its surface caustics, the others from the default one.
fn golden_frame(breakage: Option<Breakage>) -> Vec<(Intermediate, ImageRgb)> {
    let mut scene = load_scene("waves_below");
    scene.render.bounce = false;
    let camera = camera(&scene, "default");
    let mut out = Vec::new();
    for mode in [SurfaceCaustics::Gather, SurfaceCaustics::Splat] {
        let which: Vec<Intermediate> = Intermediate::ALL
            .into_iter()
            .filter(|w| w.surface_caustics().unwrap_or(SurfaceCaustics::Gather) == mode)
            .collect();
        let frame = render_gpu_with(&scene, &camera, GOLDEN_MAP, breakage, &which, |s| {
            s.surface_caustics = mode
        })
        .expect("the golden frame renders");
        out.extend(which.into_iter().zip(frame.intermediates));
    }
    out
}

/// The outcome of comparing one intermediate with its golden.
enum Outcome {
    Pass { mean: f32, p95: f32 },
    Fail(String),
}

/// Compares `image` with the golden `name` (or writes it when blessing); on failure writes
/// `-actual.png` and `-difference.png` next to the golden when `write_failures`.
fn check_golden(which: Intermediate, image: &ImageRgb, write_failures: bool) -> Outcome {
    let dir = goldens_dir();
    let name = which.name();
    let golden = dir.join(format!("{name}.png"));
    let (w, h) = (image.width, image.height);
    let actual = to_ldr(which, image);
    if std::env::var_os(BLESS).is_some_and(|v| v != "0") {
        std::fs::create_dir_all(&dir).expect("tests/goldens can be made");
        write_png(&golden, w, h, &actual);
        return Outcome::Pass {
            mean: 0.0,
            p95: 0.0,
        };
    }
    let fail = |why: String, difference: Option<&[u8]>| {
        if write_failures {
            write_png(&dir.join(format!("{name}-actual.png")), w, h, &actual);
            if let Some(d) = difference {
                write_png(&dir.join(format!("{name}-difference.png")), w, h, d);
            }
        }
        Outcome::Fail(format!("{name}: {why}"))
    };
    let Some((gw, gh, expected)) = read_png(&golden) else {
        return fail(
            format!(
                "no golden {}; look at the actual image, then run `cargo xtask golden --bless`",
                golden.display()
            ),
            None,
        );
    };
    if (gw, gh) != (w, h) {
        return fail(
            format!("the golden is {gw}x{gh}, the intermediate {w}x{h}"),
            None,
        );
    }
    let (mean, p95, difference) = flip(w, h, &expected, &actual);
    if mean > MAX_MEAN || p95 > MAX_P95 {
        return fail(
            format!(
                "FLIP mean {mean:.4} (at most {MAX_MEAN}), 95th percentile {p95:.4} (at most \
                 {MAX_P95}); see {name}-actual.png and {name}-difference.png in {}",
                dir.display()
            ),
            Some(&difference),
        );
    }
    Outcome::Pass { mean, p95 }
}

#[test]
fn intermediates_match_their_goldens() {
    let mut failures = Vec::new();
    for (which, image) in golden_frame(None) {
        match check_golden(which, &image, true) {
            Outcome::Pass { mean, p95 } => {
                eprintln!(
                    "{}: FLIP mean {mean:.5}, 95th percentile {p95:.5}",
                    which.name()
                )
            }
            Outcome::Fail(why) => failures.push(why),
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// Negative control: with the splat's footprint division broken, the surface splat (and
/// what is computed from it) fails its golden.
#[test]
fn the_golden_comparison_catches_a_broken_splat() {
    if std::env::var_os(BLESS).is_some_and(|v| v != "0") {
        return;
    }
    for (which, image) in golden_frame(Some(Breakage::NoFootprint)) {
        let outcome = check_golden(which, &image, false);
        let broken = matches!(
            which,
            Intermediate::SurfaceSplat
                | Intermediate::SurfaceGather
                | Intermediate::Denoised
                | Intermediate::Final
        );
        match outcome {
            Outcome::Pass { mean, p95 } if broken => panic!(
                "{}: a splat without its footprint division passes its golden (FLIP mean \
                 {mean}, 95th percentile {p95})",
                which.name()
            ),
            Outcome::Fail(why) if !broken => {
                panic!("{}: unaffected by the splat, yet {why}", which.name())
            }
            Outcome::Fail(why) => eprintln!("caught as it should be: {why}"),
            Outcome::Pass { .. } => {}
        }
    }
}
