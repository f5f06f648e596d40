//! What the GPU frame's end-to-end tests share: scene files by name, the GPU renderer and
//! the reference renderer at the same small settings (fixed seed, frame time 0), and the
//! block error metric.

#![allow(dead_code)]

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, OnceLock};

use caustics_core::image::ImageRgb;
use caustics_core::scene::{self, Camera, Scene};
use caustics_frame::{
    Breakage, FrameImages, GpuFrameError, GpuRenderSettings, GpuRenderer, Intermediate,
    UnderwaterBeams,
};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_reference::{Layers, RenderOptions};
use glam::Vec3;

/// Image size of every comparison: 16 x 9 blocks of 8 x 8 pixels.
pub const WIDTH: u32 = 128;
pub const HEIGHT: u32 = 72;
/// Side of the blocks the metric averages over.
pub const BLOCK: u32 = 8;
/// The caustics map of the comparisons unless a test says otherwise.
pub const MAP: u32 = 256;
/// Photons of the reference renders (see `tests/frame_reference.rs` for the noise this
/// leaves).
pub const PHOTONS: u64 = 1_000_000;
/// Seed of every reference render.
pub const SEED: u64 = 1;

/// The repository's root (two levels above this crate).
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .expect("the repository root exists")
}

/// `default` is the built-in scene; any other name is `tests/scenes/<name>.toml`.
pub fn load_scene(name: &str) -> Scene {
    if name == "default" {
        return Scene::builtin_default();
    }
    let path = repo_root()
        .join("tests/scenes")
        .join(format!("{name}.toml"));
    scene::load(&path).unwrap_or_else(|e| panic!("scene {}: {e}", path.display()))
}

/// The camera preset `camera` of `scene` (`default` is the `[camera]` table).
pub fn camera(scene: &Scene, name: &str) -> Camera {
    *scene
        .camera_named(name)
        .unwrap_or_else(|| panic!("the scene has no camera preset `{name}`"))
}

/// One GPU frame and the intermediates asked for.
pub struct GpuFrame {
    pub images: FrameImages,
    pub intermediates: Vec<ImageRgb>,
}

/// Renders `scene` from `camera` on a validated context at [`WIDTH`] x [`HEIGHT`], frame time
/// 0, denoise as the scene asks, the one-bounce map off, and reads back `capture`; fails the
/// test on any validation error or leak.
pub fn render_gpu(
    scene: &Scene,
    camera: &Camera,
    map: u32,
    breakage: Option<Breakage>,
    capture: &[Intermediate],
) -> Result<GpuFrame, GpuFrameError> {
    let mut scene = scene.clone();
    scene.render.bounce = false;
    render_gpu_as_given(&scene, camera, map, breakage, capture)
}

/// [`render_gpu`] with the scene's `[render] bounce` as it is.
pub fn render_gpu_as_given(
    scene: &Scene,
    camera: &Camera,
    map: u32,
    breakage: Option<Breakage>,
    capture: &[Intermediate],
) -> Result<GpuFrame, GpuFrameError> {
    render_gpu_underwater(scene, camera, map, breakage, capture, UnderwaterBeams::Auto)
}

/// [`render_gpu_as_given`] with a camera in the water's volumetrics made as `underwater`.
pub fn render_gpu_underwater(
    scene: &Scene,
    camera: &Camera,
    map: u32,
    breakage: Option<Breakage>,
    capture: &[Intermediate],
    underwater: UnderwaterBeams,
) -> Result<GpuFrame, GpuFrameError> {
    render_gpu_with(scene, camera, map, breakage, capture, |s| {
        s.underwater_beams = underwater;
    })
}

/// [`render_gpu_as_given`] with the renderer's settings changed by `adjust` first.
pub fn render_gpu_with(
    scene: &Scene,
    camera: &Camera,
    map: u32,
    breakage: Option<Breakage>,
    capture: &[Intermediate],
    adjust: impl FnOnce(&mut GpuRenderSettings),
) -> Result<GpuFrame, GpuFrameError> {
    let ctx = Arc::new(validated_context());
    let mut settings = GpuRenderSettings {
        caustics_map: map,
        breakage,
        ..GpuRenderSettings::for_scene(scene, WIDTH, HEIGHT)
    };
    adjust(&mut settings);
    let result = (|| {
        let mut renderer = GpuRenderer::new(ctx.clone(), scene, camera, &settings)?;
        let images = renderer.render_frame(0.0)?;
        let intermediates = capture
            .iter()
            .map(|&which| renderer.intermediate(which))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(GpuFrame {
            images,
            intermediates,
        })
    })();
    assert_clean(Arc::into_inner(ctx).expect("the renderer is dropped"));
    result
}

/// The reference render of `scene_name` from `camera_name` with `photons` photons, made once
/// per test process (several tests compare with the same one). Reflected caustics as the
/// scene's `[render] reflected` says (the GPU frame traces the reflected map then); the
/// diffuse bounce off, as [`render_gpu`] turns the GPU's mirror-direction one-bounce map off
/// (a different light path, docs/limitations.md); 4 camera samples per pixel (the
/// camera-path part of the compared layers is small for the views used).
pub fn reference(scene_name: &str, camera_name: &str, photons: u64) -> Arc<Layers> {
    type Cache = Mutex<HashMap<(String, String, u64), Arc<OnceLock<Arc<Layers>>>>>;
    static CACHE: OnceLock<Cache> = OnceLock::new();
    let slot = CACHE
        .get_or_init(Default::default)
        .lock()
        .unwrap()
        .entry((scene_name.to_string(), camera_name.to_string(), photons))
        .or_default()
        .clone();
    slot.get_or_init(|| {
        let scene = load_scene(scene_name);
        let camera = camera(&scene, camera_name);
        let mut options = RenderOptions::from_scene(&scene, 0.0);
        options.width = WIDTH;
        options.height = HEIGHT;
        options.photons = photons;
        options.samples_per_pixel = 4;
        options.seed = SEED;
        options.bounce = false;
        Arc::new(
            caustics_reference::render(&scene, &camera, &options, &|_| {})
                .unwrap_or_else(|e| panic!("reference render of {scene_name}: {e}")),
        )
    })
    .clone()
}

/// Pixels where both renderers see the same diffuse surface along the camera path (both
/// follow it through the water, refracted or mirrored): both hit something, at path lengths
/// within 5 % (the reference's depth is its first sample's path length, jittered within the
/// pixel filter, the GPU's that of the ray through the pixel centre) and with normals within
/// 25 degrees. Pixels where the renderers took different branches at the water (one
/// refracts, the other is totally reflected at a wave's slope) fail the distance or normal
/// test.
pub fn same_surface_mask(gpu: &FrameImages, reference: &Layers) -> Vec<bool> {
    let (width, height) = (gpu.beauty.width, gpu.beauty.height);
    (0..height)
        .flat_map(|y| (0..width).map(move |x| (x, y)))
        .map(|(x, y)| {
            let i = (x + width * y) as usize;
            let gpu_distance = gpu.depth[i];
            let ref_distance = reference.depth.pixels[i];
            gpu_distance.is_finite()
                && ref_distance.is_finite()
                && (gpu_distance - ref_distance).abs() < 0.05 * ref_distance
                && gpu.normal.pixels[i].dot(reference.normal.pixels[i]) > 0.9
        })
        .collect()
}

/// The comparison of one layer.
#[derive(Clone, Copy, Debug)]
pub struct BlockError {
    /// Mean over the compared blocks of the block relative error.
    pub mean: f32,
    /// The largest block relative error.
    pub worst: f32,
    /// Blocks compared.
    pub blocks: usize,
}

impl std::fmt::Display for BlockError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "mean {:.4}, worst {:.4} over {} blocks",
            self.mean, self.worst, self.blocks
        )
    }
}

/// Fraction of a block's pixels that must be in the mask for it to count.
const MIN_BLOCK_COVERAGE: f32 = 0.5;
/// Blocks darker than this fraction of the mean block are measured against it.
const DARK_FLOOR: f32 = 0.05;

/// 8x8-block mean relative error of `gpu` against `reference` over the `mask`ed pixels.
///
/// The image is cut into [`BLOCK`] x [`BLOCK`] blocks; a block counts when at least half its
/// pixels are in the mask, and its value is the mean RGB of those pixels, `G_b` and `R_b`.
/// Its error is `|G_b - R_b|_1 / max(|R_b|_1, 0.05 * mean_b |R_b|_1)`: relative, with the
/// denominator floored at 5 % of the mean compared block so that blocks where the
/// reference is (near) zero, such as shadows, count their absolute error on the scale of
/// the image instead of dividing by noise. The L1 norm over channels sees colour shifts
/// (dispersion) that a luminance would not. Averaging over blocks keeps the comparison
/// about the estimators (photon noise, map resolution, blur) rather than the pixel filter,
/// which differs: the reference tent-filters every sample, the GPU samples pixel centres.
/// Returns the mean and the worst block error; no compared block is an error of
/// `f32::INFINITY` (a view where nothing compares must not pass).
pub fn block_error(gpu: &ImageRgb, reference: &ImageRgb, mask: &[bool]) -> BlockError {
    let errors: Vec<f32> = block_error_grid(gpu, reference, mask)
        .into_iter()
        .flatten()
        .flatten()
        .collect();
    if errors.is_empty() {
        return BlockError {
            mean: f32::INFINITY,
            worst: f32::INFINITY,
            blocks: 0,
        };
    }
    BlockError {
        mean: errors.iter().sum::<f32>() / errors.len() as f32,
        worst: errors.iter().copied().fold(0.0, f32::max),
        blocks: errors.len(),
    }
}

/// How coloured `image` is over the `mask`ed pixels: `sum |R - B| / sum (R + B)`. Dispersion
/// fringes on a white floor under white light raise it from 0; blocks of 8x8 pixels are too
/// coarse to see them (the fringes are millimetres to centimetres wide), this is not.
pub fn chroma(image: &ImageRgb, mask: &[bool]) -> f32 {
    let (mut contrast, mut sum) = (0.0f64, 0.0f64);
    for (p, _) in image.pixels.iter().zip(mask).filter(|(_, m)| **m) {
        contrast += f64::from((p.x - p.z).abs());
        sum += f64::from(p.x + p.z);
    }
    if sum > 0.0 {
        (contrast / sum) as f32
    } else {
        0.0
    }
}

/// How differently the red and blue channels of an image are laid out over the compared
/// pixels, whatever their overall ratio ([`ChannelSplit::of`]).
#[derive(Clone, Debug)]
pub struct ChannelSplit {
    /// Per cell, `R / mean R - B / mean B`.
    pub differences: Vec<f32>,
    /// Per cell, `R / mean R + B / mean B`.
    pub sums: Vec<f32>,
}

impl ChannelSplit {
    /// The red and blue channels of `image`, each divided by its mean over the `cell` x
    /// `cell` cells wholly in the `mask`, compared cell by cell. Dispersion moves each
    /// channel's light by its own amount (fringes, light shafts shifted and focused per
    /// channel), which the differences show; a factor that scales one channel everywhere
    /// (the Fresnel weights and `(n_air / n_water)^2` of each channel's refraction) cancels.
    /// With one IOR for every channel, white light and a grey medium, every difference is 0.
    /// The cells are the same for two images under the same mask.
    pub fn of(image: &ImageRgb, mask: &[bool], cell: u32) -> ChannelSplit {
        let mut cells = Vec::new();
        for cy in 0..image.height / cell {
            for cx in 0..image.width / cell {
                let (mut sum, mut all) = (Vec3::ZERO, true);
                for y in cy * cell..(cy + 1) * cell {
                    for x in cx * cell..(cx + 1) * cell {
                        let i = (x + image.width * y) as usize;
                        all &= mask[i];
                        sum += image.pixels[i];
                    }
                }
                if all {
                    cells.push(sum / (cell * cell) as f32);
                }
            }
        }
        let n = cells.len().max(1) as f32;
        let mean = cells.iter().sum::<Vec3>() / n;
        let scale = |v: f32, m: f32| if m > 0.0 { v / m } else { 0.0 };
        let (r, b): (Vec<f32>, Vec<f32>) = cells
            .iter()
            .map(|c| (scale(c.x, mean.x), scale(c.z, mean.z)))
            .unzip();
        ChannelSplit {
            differences: r.iter().zip(&b).map(|(r, b)| r - b).collect(),
            sums: r.iter().zip(&b).map(|(r, b)| r + b).collect(),
        }
    }

    /// `sum |difference| / sum sum` over the cells: 0 when red and blue are laid out alike.
    pub fn chroma(&self) -> f32 {
        let sum: f64 = self.sums.iter().map(|&s| f64::from(s)).sum();
        let differences: f64 = self.differences.iter().map(|&d| f64::from(d.abs())).sum();
        if sum > 0.0 {
            (differences / sum) as f32
        } else {
            0.0
        }
    }

    /// The correlation (cosine) of the two splits' differences over the same cells: 1 when
    /// the colour fringes lie where the other image's do, 0 when either has none or they are
    /// unrelated (noise), negative when the channels are the other way round.
    pub fn correlation(&self, other: &ChannelSplit) -> f32 {
        assert_eq!(self.differences.len(), other.differences.len());
        let (mut ab, mut aa, mut bb) = (0.0f64, 0.0f64, 0.0f64);
        for (&a, &b) in self.differences.iter().zip(&other.differences) {
            let (a, b) = (f64::from(a), f64::from(b));
            ab += a * b;
            aa += a * a;
            bb += b * b;
        }
        if aa > 0.0 && bb > 0.0 {
            (ab / (aa * bb).sqrt()) as f32
        } else {
            0.0
        }
    }
}

/// Per-block relative errors of `gpu` against `reference` as [`block_error`] defines them,
/// row by row, `None` for blocks that do not count.
pub fn block_error_grid(
    gpu: &ImageRgb,
    reference: &ImageRgb,
    mask: &[bool],
) -> Vec<Vec<Option<f32>>> {
    assert_eq!((gpu.width, gpu.height), (reference.width, reference.height));
    let (bw, bh) = (gpu.width / BLOCK, gpu.height / BLOCK);
    let l1 = |v: Vec3| v.x.abs() + v.y.abs() + v.z.abs();
    let mut means = vec![vec![None; bw as usize]; bh as usize];
    for by in 0..bh {
        for bx in 0..bw {
            let (mut g, mut r, mut n) = (Vec3::ZERO, Vec3::ZERO, 0u32);
            for y in by * BLOCK..(by + 1) * BLOCK {
                for x in bx * BLOCK..(bx + 1) * BLOCK {
                    let i = (x + gpu.width * y) as usize;
                    if mask[i] {
                        g += gpu.pixels[i];
                        r += reference.pixels[i];
                        n += 1;
                    }
                }
            }
            if n as f32 >= MIN_BLOCK_COVERAGE * (BLOCK * BLOCK) as f32 {
                means[by as usize][bx as usize] = Some((g / n as f32, r / n as f32));
            }
        }
    }
    let counted: Vec<_> = means.iter().flatten().flatten().collect();
    let scale = counted.iter().map(|&&(_, r)| l1(r)).sum::<f32>() / counted.len().max(1) as f32;
    let floor = (DARK_FLOOR * scale).max(f32::MIN_POSITIVE);
    means
        .iter()
        .map(|row| {
            row.iter()
                .map(|m| m.map(|(g, r)| l1(g - r) / l1(r).max(floor)))
                .collect()
        })
        .collect()
}

/// When the environment variable `FRAME_REFERENCE_DUMP` names a folder: writes
/// `<name>.png` there (the GPU layer left, the reference right, the mask and the absolute
/// difference below them, all scaled by the same exposure, 4x enlarged), prints the
/// per-block errors and the six worst blocks' means, to see which pixels make a
/// comparison's error. Does nothing otherwise.
pub fn dump(name: &str, gpu: &ImageRgb, reference: &ImageRgb, mask: &[bool]) {
    let Some(dir) = std::env::var_os("FRAME_REFERENCE_DUMP") else {
        return;
    };
    let dir = PathBuf::from(dir);
    std::fs::create_dir_all(&dir).expect("the dump folder can be made");
    eprintln!("{name}: block errors (. = not compared)");
    for row in block_error_grid(gpu, reference, mask) {
        let line: Vec<String> = row
            .iter()
            .map(|e| e.map_or("    .".to_string(), |e| format!("{e:5.2}")))
            .collect();
        eprintln!("  {}", line.join(" "));
    }
    let mut worst: Vec<(f32, u32, u32)> = block_error_grid(gpu, reference, mask)
        .iter()
        .enumerate()
        .flat_map(|(by, row)| {
            row.iter()
                .enumerate()
                .filter_map(move |(bx, e)| e.map(|e| (e, bx as u32, by as u32)))
        })
        .collect();
    worst.sort_by(|a, b| b.0.total_cmp(&a.0));
    for &(e, bx, by) in worst.iter().take(6) {
        let (mut g, mut r, mut n) = (Vec3::ZERO, Vec3::ZERO, 0);
        for y in by * BLOCK..(by + 1) * BLOCK {
            for x in bx * BLOCK..(bx + 1) * BLOCK {
                let i = (x + gpu.width * y) as usize;
                if mask[i] {
                    g += gpu.pixels[i];
                    r += reference.pixels[i];
                    n += 1;
                }
            }
        }
        eprintln!(
            "  block ({bx}, {by}) from pixel ({}, {}): error {e:.2} over {n} pixels, GPU \
             mean {:.3?}, reference {:.3?}",
            bx * BLOCK,
            by * BLOCK,
            (g / n as f32).to_array(),
            (r / n as f32).to_array()
        );
    }
    let (w, h) = (gpu.width, gpu.height);
    let lum = |v: Vec3| v.x + v.y + v.z;
    let mean =
        reference.pixels.iter().map(|&p| lum(p)).sum::<f32>() / reference.pixels.len() as f32;
    let exposure = 1.0 / (3.0 * mean).max(1e-12);
    let tone = |v: Vec3| -> [u8; 3] {
        (v * exposure)
            .to_array()
            .map(|c| ((c / (1.0 + c)).clamp(0.0, 1.0).powf(1.0 / 2.2) * 255.0) as u8)
    };
    const ZOOM: u32 = 4;
    let (ow, oh) = (2 * ZOOM * w, 2 * ZOOM * h);
    let mut rgb = vec![0u8; (3 * ow * oh) as usize];
    for y in 0..h {
        for x in 0..w {
            let i = (x + w * y) as usize;
            let mut put = |px: u32, py: u32, c: [u8; 3]| {
                for sy in 0..ZOOM {
                    for sx in 0..ZOOM {
                        let o = 3 * (ZOOM * px + sx + ow * (ZOOM * py + sy)) as usize;
                        rgb[o..o + 3].copy_from_slice(&c);
                    }
                }
            };
            put(x, y, tone(gpu.pixels[i]));
            put(w + x, y, tone(reference.pixels[i]));
            let m = if mask[i] { 255 } else { 0 };
            put(x, h + y, [m; 3]);
            put(
                w + x,
                h + y,
                tone((gpu.pixels[i] - reference.pixels[i]).abs()),
            );
        }
    }
    let path = dir.join(format!("{name}.png"));
    let file = std::fs::File::create(&path)
        .unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
    let mut encoder = png::Encoder::new(std::io::BufWriter::new(file), ow, oh);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    encoder
        .write_header()
        .and_then(|mut w| w.write_image_data(&rgb))
        .unwrap_or_else(|e| panic!("cannot write {}: {e}", path.display()));
}

/// Contrast of `image` over the `mask`ed pixels: the standard deviation over the mean of
/// the `cell` x `cell` cell means of the channel sum, counting cells whose pixels are all in
/// the mask. Focused light (beams through the waves' foci, caustic lines) raises it; the
/// same light spread evenly lowers it while the 8x8 block means may stay.
pub fn contrast(image: &ImageRgb, mask: &[bool], cell: u32) -> f32 {
    let mut values = Vec::new();
    for cy in 0..image.height / cell {
        for cx in 0..image.width / cell {
            let (mut sum, mut all) = (0.0f64, true);
            for y in cy * cell..(cy + 1) * cell {
                for x in cx * cell..(cx + 1) * cell {
                    let i = (x + image.width * y) as usize;
                    all &= mask[i];
                    let p = image.pixels[i];
                    sum += f64::from(p.x + p.y + p.z);
                }
            }
            if all {
                values.push(sum / f64::from(cell * cell));
            }
        }
    }
    let n = values.len() as f64;
    let mean = values.iter().sum::<f64>() / n;
    let variance = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    if mean > 0.0 {
        (variance.sqrt() / mean) as f32
    } else {
        0.0
    }
}
