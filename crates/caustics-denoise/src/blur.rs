//! Iterated cross-bilateral blur: the edge-avoiding à-trous wavelet filter of Dammertz et
//! al. 2010 ("Edge-Avoiding À-Trous Wavelet Transform for fast Global Illumination
//! Filtering"), guided by the G-buffer only, for the half-resolution surface caustics and the
//! volumetric in-scattering before they are upsampled and combined.
//!
//! Inputs: a noisy linear RGB image, a [`Guide`] of the same size, [`BlurParams`], an
//! iteration count. Output: a new filtered image (the input is untouched). GPU counterpart,
//! tested against it: [`crate::gpu::BlurPass`] (`shaders/denoise/blur.comp`, one dispatch per
//! iteration).
//!
//! Iteration `i` (from 0) convolves with the 5x5 B3-spline kernel `h = [1, 4, 6, 4, 1] / 16`
//! per axis, its taps `2^i` pixels apart, so `n` iterations reach `2 * (2^n - 1)` pixels at
//! 25 taps each. Every tap `q` of centre `p` is weighed
//!
//! ```text
//! w(p, q) = h(dx) h(dy)                                         spatial
//!         * exp(-|z_q - z_p| / (sigma_depth * z_p))              depth (relative)
//!         * max(0, n_p . n_q)^normal_power                       normal
//!         * exp(-|P_q - P_p|^2 / sigma_position^2)               world position
//! ```
//!
//! and `w = 0` outright when `|z_q - z_p| / z_p > depth_edge`, so no iteration mixes the two
//! sides of a depth edge. The result is `sum w(p,q) c_q / sum w(p,q)`; the centre tap's
//! weight is > 0, taps outside the image or on background are skipped (the weights
//! renormalise), and background pixels pass through unchanged.
//!
//! [`cross_bilateral_blur`] has no colour weight (in a noisy signal the noise *is* the colour
//! variation): the fixed world-space reach `sigma_position` bounds detail instead, and erases
//! a converged signal's detail (caustic lines) as readily as noise.
//!
//! [`variance_guided_blur`] filters a signal only as much as its own noise calls for, after
//! SVGF (Schied et al. 2017, "Spatiotemporal Variance-Guided Filtering"): each pixel carries
//! the variance `v` of its luminance estimate, and every tap is weighed also by
//!
//! ```text
//!         * exp(-|l_q - l_p| / (sigma_luminance * sqrt(g(v)_p) + 1e-10))    luminance
//! ```
//!
//! with `l` the Rec. 709 luminance and `g(v)_p` the 3x3 binomial mean of `v` around `p`
//! (geometry pixels only): noise is averaged, a converged pixel (variance 0) keeps its value.
//! Each iteration also filters the variance, `v'_p = sum w^2 v_q / (sum w)^2`, so the next,
//! wider one sees how much noise is left.

use caustics_core::image::ImageRgb;
use glam::Vec3;
use rayon::prelude::*;

use crate::guide::{Guide, geometry_weight, is_geometry_depth};
use crate::{DenoiseError, check_edge_params, check_size, require};

/// The B3-spline taps of one axis, for offsets -2..=2.
const B3: [f32; 5] = [1.0 / 16.0, 4.0 / 16.0, 6.0 / 16.0, 4.0 / 16.0, 1.0 / 16.0];

/// Edge-stopping parameters of [`cross_bilateral_blur`]; see the module docs for the
/// weights they enter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlurParams {
    /// Scale of the depth weight as a fraction of the centre's depth, > 0.
    pub sigma_depth: f32,
    /// Relative depth difference above which a tap gets weight 0, >= 0: the depth edges the
    /// blur never crosses.
    pub depth_edge: f32,
    /// Exponent of the normal weight `max(0, n_p . n_q)^p`, >= 0.
    pub normal_power: f32,
    /// World distance in metres over which detail is averaged away, > 0; `f32::INFINITY`
    /// turns the position weight off.
    pub sigma_position: f32,
}

impl Default for BlurParams {
    fn default() -> Self {
        Self {
            sigma_depth: 0.02,
            depth_edge: 0.1,
            normal_power: 64.0,
            sigma_position: 0.5,
        }
    }
}

/// How many standard deviations of the centre's luminance a tap may differ by and still mix
/// in [`variance_guided_blur`] (SVGF's `sigma_l`).
pub const SIGMA_LUMINANCE: f32 = 4.0;

/// The 3x3 binomial taps of the variance's prefilter, per axis.
const BINOMIAL: [f32; 3] = [0.25, 0.5, 0.25];

/// Rec. 709 luminance, summed in this order by the shader too.
pub(crate) fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

impl BlurParams {
    pub(crate) fn validate(&self) -> Result<(), DenoiseError> {
        check_edge_params(self.sigma_depth, self.depth_edge, self.normal_power)?;
        let s = self.sigma_position;
        require(
            "sigma_position",
            s,
            s > 0.0,
            "must be > 0 (infinity disables it)",
        )
    }
}

/// Runs `iterations` à-trous iterations (steps 1, 2, 4, ...) of the guided blur over
/// `input`. Zero iterations return a copy.
pub fn cross_bilateral_blur(
    input: &ImageRgb,
    guide: &Guide,
    params: &BlurParams,
    iterations: u32,
) -> Result<ImageRgb, DenoiseError> {
    check_inputs(input, guide, params)?;
    Ok(iterate(input, None, guide, params, iterations).0)
}

/// The checks both blurs make of their image, guide and parameters.
fn check_inputs(input: &ImageRgb, guide: &Guide, params: &BlurParams) -> Result<(), DenoiseError> {
    guide.validate()?;
    check_size(
        "blur input",
        input,
        "the guide",
        guide.width(),
        guide.height(),
    )?;
    params.validate()
}

/// Runs `iterations` variance-guided à-trous iterations over `input`, whose pixel `i` has
/// luminance variance `variance[i]` (module docs): the filtered image and its variance.
/// Zero iterations return copies.
pub fn variance_guided_blur(
    input: &ImageRgb,
    variance: &[f32],
    guide: &Guide,
    params: &BlurParams,
    iterations: u32,
) -> Result<(ImageRgb, Vec<f32>), DenoiseError> {
    check_inputs(input, guide, params)?;
    if variance.len() != input.pixels.len() {
        return Err(DenoiseError::BadPixelCount {
            what: "the blur's variance",
            width: input.width,
            height: input.height,
            len: variance.len(),
        });
    }
    let (image, variance) = iterate(input, Some(variance), guide, params, iterations);
    Ok((image, variance.unwrap_or_default()))
}

/// The iterations of both blurs: the variance-guided one when `variance` is given.
fn iterate(
    input: &ImageRgb,
    variance: Option<&[f32]>,
    guide: &Guide,
    params: &BlurParams,
    iterations: u32,
) -> (ImageRgb, Option<Vec<f32>>) {
    let mut src = input.clone();
    let mut dst = input.clone();
    let mut var_src = variance.map(<[f32]>::to_vec);
    let mut var_dst = var_src.clone();
    for i in 0..iterations {
        // Beyond 2^30 every tap but the centre is outside any image, so clamp the shift.
        let step = 1i64 << i.min(30);
        let var = var_src.as_deref().zip(var_dst.as_deref_mut());
        atrous_pass(&src, &mut dst, var, guide, params, step);
        std::mem::swap(&mut src, &mut dst);
        std::mem::swap(&mut var_src, &mut var_dst);
    }
    (src, var_src)
}

/// The luminance weight's scale at pixel `(x, y)`: `SIGMA_LUMINANCE` standard deviations of
/// the 3x3 binomial mean of the variance over its geometry neighbours.
fn luminance_scale(var: &[f32], guide: &Guide, x: i64, y: i64, w: i64, h: i64) -> f32 {
    let (mut sum, mut weights) = (0.0f32, 0.0f32);
    for (ky, by) in BINOMIAL.iter().enumerate() {
        let qy = y + ky as i64 - 1;
        if qy < 0 || qy >= h {
            continue;
        }
        for (kx, bx) in BINOMIAL.iter().enumerate() {
            let qx = x + kx as i64 - 1;
            if qx < 0 || qx >= w {
                continue;
            }
            let q = (qy * w + qx) as usize;
            if !is_geometry_depth(guide.depth.pixels[q]) {
                continue;
            }
            let k = bx * by;
            sum += k * var[q];
            weights += k;
        }
    }
    // The centre is geometry, so weights > 0.
    SIGMA_LUMINANCE * (sum / weights).max(0.0).sqrt() + 1e-10
}

/// One iteration with taps `step` pixels apart, rows in parallel; with `var` (the source's
/// variance and the destination's) the luminance weight too, and the variance filtered.
fn atrous_pass(
    src: &ImageRgb,
    dst: &mut ImageRgb,
    var: Option<(&[f32], &mut [f32])>,
    guide: &Guide,
    params: &BlurParams,
    step: i64,
) {
    let (w, h) = (src.width as i64, src.height as i64);
    if w == 0 || h == 0 {
        return;
    }
    let inv_pos2 = 1.0 / (params.sigma_position * params.sigma_position);
    let (var_src, var_dst) = match var {
        Some((s, d)) => (Some(s), Some(d)),
        None => (None, None),
    };
    let var_rows: Vec<Option<&mut [f32]>> = match var_dst {
        Some(d) => d.chunks_mut(w as usize).map(Some).collect(),
        None => (0..h).map(|_| None).collect(),
    };
    dst.pixels
        .par_chunks_mut(w as usize)
        .zip(var_rows)
        .enumerate()
        .for_each(|(y, (row, mut var_row))| {
            let y = y as i64;
            for (x, out) in row.iter_mut().enumerate() {
                let x = x as i64;
                let p = (y * w + x) as usize;
                let z_p = guide.depth.pixels[p];
                if !is_geometry_depth(z_p) {
                    *out = src.pixels[p];
                    if let (Some(r), Some(v)) = (var_row.as_deref_mut(), var_src) {
                        r[x as usize] = v[p];
                    }
                    continue;
                }
                let guided = var_src.map(|v| {
                    (
                        luminance(src.pixels[p]),
                        luminance_scale(v, guide, x, y, w, h),
                    )
                });
                let n_p = guide.normal.pixels[p];
                let pos_p = guide.position.pixels[p];
                let mut sum = Vec3::ZERO;
                let mut weight_sum = 0.0f32;
                let mut var_sum = 0.0f32;
                for (ky, hy) in B3.iter().enumerate() {
                    let qy = y + (ky as i64 - 2) * step;
                    if qy < 0 || qy >= h {
                        continue;
                    }
                    for (kx, hx) in B3.iter().enumerate() {
                        let qx = x + (kx as i64 - 2) * step;
                        if qx < 0 || qx >= w {
                            continue;
                        }
                        let q = (qy * w + qx) as usize;
                        let z_q = guide.depth.pixels[q];
                        if !is_geometry_depth(z_q) {
                            continue;
                        }
                        let g = geometry_weight(
                            z_p,
                            n_p,
                            z_q,
                            guide.normal.pixels[q],
                            params.sigma_depth,
                            params.depth_edge,
                            params.normal_power,
                        );
                        if g == 0.0 {
                            continue;
                        }
                        let d2 = (guide.position.pixels[q] - pos_p).length_squared();
                        let mut wq = hx * hy * g * (-d2 * inv_pos2).exp();
                        if let (Some((l_p, scale)), Some(v)) = (guided, var_src) {
                            wq *= (-(luminance(src.pixels[q]) - l_p).abs() / scale).exp();
                            var_sum += wq * wq * v[q];
                        }
                        sum += wq * src.pixels[q];
                        weight_sum += wq;
                    }
                }
                // The centre tap has weight h(0)^2 > 0 (its luminance weight is 1), so
                // weight_sum > 0 here.
                *out = sum / weight_sum;
                if let Some(r) = var_row.as_deref_mut() {
                    r[x as usize] = var_sum / (weight_sum * weight_sum);
                }
            }
        });
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use caustics_core::image::Image;
    use caustics_core::rng::Pcg32;

    /// Camera-facing planes: pixel (x, y) at depth `depth(x, y)` sits at world position
    /// `((x, y) - centre) * pitch * depth` on the plane `z = -depth`, normal +z, the geometry a
    /// pinhole camera looking down -z with angular pixel pitch `pitch` would see.
    pub(crate) fn planes_guide(
        w: u32,
        h: u32,
        pitch: f32,
        depth: impl Fn(u32, u32) -> f32,
    ) -> Guide {
        let mut g = Guide {
            depth: Image::new(w, h, 0.0),
            normal: Image::new(w, h, Vec3::Z),
            position: Image::new(w, h, Vec3::ZERO),
        };
        for y in 0..h {
            for x in 0..w {
                let z = depth(x, y);
                *g.depth.get_mut(x, y) = z;
                let px = (x as f32 + 0.5 - w as f32 / 2.0) * pitch * z;
                let py = (h as f32 / 2.0 - y as f32 - 0.5) * pitch * z;
                *g.position.get_mut(x, y) = Vec3::new(px, py, -z);
            }
        }
        g
    }

    /// Per-channel mean and standard deviation of the pixels `keep` selects, in f64.
    pub(crate) fn stats(img: &ImageRgb, keep: impl Fn(u32, u32) -> bool) -> (f64, f64) {
        let (mut n, mut s, mut s2) = (0f64, 0f64, 0f64);
        for y in 0..img.height {
            for x in 0..img.width {
                if keep(x, y) {
                    for c in img.get(x, y).to_array() {
                        n += 1.0;
                        s += c as f64;
                        s2 += c as f64 * c as f64;
                    }
                }
            }
        }
        let mean = s / n;
        (mean, (s2 / n - mean * mean).max(0.0).sqrt())
    }

    fn noisy(w: u32, h: u32, mean: f32, amplitude: f32, seed: u64) -> ImageRgb {
        let mut rng = Pcg32::new(seed, 7);
        let mut img = Image::new(w, h, Vec3::ZERO);
        for p in &mut img.pixels {
            *p = Vec3::new(
                mean + amplitude * (rng.next_f32() - 0.5),
                mean + amplitude * (rng.next_f32() - 0.5),
                mean + amplitude * (rng.next_f32() - 0.5),
            );
        }
        img
    }

    const PITCH: f32 = 0.002;

    #[test]
    fn constant_image_stays_constant() {
        // A guide with a depth edge, a tilted normal patch and background, to exercise every
        // weight; a normalised filter must still return the constant.
        let mut guide = planes_guide(40, 30, PITCH, |x, _| if x < 20 { 2.0 } else { 3.0 });
        for y in 10..20 {
            for x in 5..15 {
                *guide.normal.get_mut(x, y) = Vec3::new(0.0, 0.6, 0.8);
            }
        }
        *guide.depth.get_mut(0, 0) = f32::INFINITY;
        let c = Vec3::new(0.25, 1.5, 7.0);
        let out = cross_bilateral_blur(&Image::new(40, 30, c), &guide, &BlurParams::default(), 5)
            .unwrap();
        for p in &out.pixels {
            assert!(
                (*p - c).abs().max_element() <= 1e-5 * c.max_element(),
                "{p} != {c}"
            );
        }
    }

    #[test]
    fn depth_edge_is_preserved_and_flat_noise_is_reduced() {
        let (w, h) = (64, 48);
        let near = |x: u32, _y: u32| x < 32;
        let guide = planes_guide(w, h, PITCH, |x, y| if near(x, y) { 2.0 } else { 2.5 });
        // Noise on the near side, a clean bright value on the far side.
        let mut img = noisy(w, h, 1.0, 0.8, 3);
        for y in 0..h {
            for x in 32..w {
                *img.get_mut(x, y) = Vec3::splat(100.0);
            }
        }
        let params = BlurParams::default();
        let out = cross_bilateral_blur(&img, &guide, &params, 5).unwrap();

        // Nothing of the far side's 100 reaches the near side: the noisy values lie in
        // [0.6, 1.4] and a blur only averages them, so any leak would push a pixel above that.
        for y in 0..h {
            for x in 0..32 {
                let v = out.get(x, y).max_element();
                assert!(v <= 1.4 + 1e-5, "far side leaked into ({x}, {y}): {v}");
            }
            // Averaging equal values leaves only f32 rounding (~1e-5 here); the smallest
            // non-zero depth weight across this edge, exp(-0.2 / 0.02), would leak ~1e-3.
            for x in 32..w {
                let v = *out.get(x, y);
                let err = (v - Vec3::splat(100.0)).abs().max_element();
                assert!(err < 1e-4, "near noise leaked into ({x}, {y}): {v}");
            }
        }

        // Noise reduction on the near side, away from the image border (measured: std
        // 0.2328 -> 0.0083, a factor of 28 with the default parameters and 5 iterations).
        let interior = |x: u32, y: u32| (4..28).contains(&x) && (4..44).contains(&y);
        let (_, std_in) = stats(&img, interior);
        let (_, std_out) = stats(&out, interior);
        let factor = std_in / std_out;
        assert!(
            factor >= 20.0,
            "noise reduced by only {factor:.2} ({std_in:.4} -> {std_out:.4})"
        );
    }

    #[test]
    fn normal_crease_is_preserved() {
        // Same depth, perpendicular normals: the normal weight alone must stop the blur.
        let mut guide = planes_guide(32, 16, PITCH, |_, _| 2.0);
        for y in 0..16 {
            for x in 16..32 {
                *guide.normal.get_mut(x, y) = Vec3::X;
            }
        }
        let mut img = Image::new(32, 16, Vec3::ONE);
        for y in 0..16 {
            for x in 16..32 {
                *img.get_mut(x, y) = Vec3::splat(50.0);
            }
        }
        let out = cross_bilateral_blur(&img, &guide, &BlurParams::default(), 4).unwrap();
        for (o, i) in out.pixels.iter().zip(&img.pixels) {
            assert!(
                (*o - *i).abs().max_element() <= 1e-5 * i.max_element(),
                "{o} != {i}"
            );
        }
    }

    #[test]
    fn mean_is_preserved_on_a_flat_region() {
        let guide = planes_guide(64, 64, PITCH, |_, _| 3.0);
        let img = noisy(64, 64, 2.0, 1.5, 11);
        let out = cross_bilateral_blur(&img, &guide, &BlurParams::default(), 5).unwrap();
        let (m_in, _) = stats(&img, |_, _| true);
        let (m_out, _) = stats(&out, |_, _| true);
        assert!(
            ((m_out - m_in) / m_in).abs() < 0.01,
            "mean {m_in} -> {m_out}"
        );
    }

    #[test]
    fn position_weight_limits_world_reach() {
        // A single bright pixel on a flat plane: with a tiny world-space reach the blur may
        // not spread it, with the default reach it must.
        let guide = planes_guide(33, 33, PITCH, |_, _| 2.0);
        let mut img = Image::new(33, 33, Vec3::ZERO);
        *img.get_mut(16, 16) = Vec3::ONE;
        let tight = BlurParams {
            sigma_position: 1e-5,
            ..BlurParams::default()
        };
        assert_eq!(cross_bilateral_blur(&img, &guide, &tight, 3).unwrap(), img);
        let wide = cross_bilateral_blur(&img, &guide, &BlurParams::default(), 3).unwrap();
        assert!(wide.get(16, 16).x < 0.2 && wide.get(20, 16).x > 0.0);
    }

    /// A converged image (variance 0) keeps every pixel, sharp lines included, where the
    /// fixed-reach blur spreads them; a noisy flat region with its true variance is smoothed
    /// about as much as by the plain blur.
    #[test]
    fn the_variance_guided_blur_filters_only_the_noise() {
        let (w, h) = (64, 48);
        let guide = planes_guide(w, h, PITCH, |_, _| 2.0);
        // A caustic line one pixel wide on a dim floor, converged.
        let mut lines = Image::new(w, h, Vec3::splat(1.0));
        for y in 0..h {
            *lines.get_mut(20, y) = Vec3::splat(30.0);
        }
        let params = BlurParams::default();
        let zero = vec![0.0; (w * h) as usize];
        let (kept, var) = variance_guided_blur(&lines, &zero, &guide, &params, 4).unwrap();
        // Taps of equal value still mix (the line's own pixels above and below), which
        // leaves only rounding.
        let moved = kept
            .pixels
            .iter()
            .zip(&lines.pixels)
            .map(|(k, l)| ((*k - *l).abs() / *l).max_element())
            .fold(0.0f32, f32::max);
        assert!(
            moved < 1e-5,
            "a converged image moved by {moved} (relative)"
        );
        assert!(var.iter().all(|&v| v == 0.0));
        let blurred = cross_bilateral_blur(&lines, &guide, &params, 4).unwrap();
        assert!(
            blurred.get(20, 10).x < 10.0,
            "the fixed-reach blur keeps the line ({}), so this test shows nothing",
            blurred.get(20, 10).x
        );
        // Uniform noise of amplitude 0.8 about 1: variance 0.8^2 / 12 per channel.
        let img = noisy(w, h, 1.0, 0.8, 5);
        let variance = vec![0.8 * 0.8 / 12.0; (w * h) as usize];
        let no_reach = BlurParams {
            sigma_position: f32::INFINITY,
            ..params
        };
        let (out, var) = variance_guided_blur(&img, &variance, &guide, &no_reach, 4).unwrap();
        let interior = |x: u32, y: u32| (8..56).contains(&x) && (8..40).contains(&y);
        let (_, std_in) = stats(&img, interior);
        let (_, std_out) = stats(&out, interior);
        assert!(
            std_in / std_out > 5.0,
            "noise reduced by only {:.2} ({std_in:.4} -> {std_out:.4})",
            std_in / std_out
        );
        // The filtered variance says so too.
        let centre = var[(32 + w * 24) as usize];
        assert!(centre < 0.1 * variance[0], "filtered variance {centre}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        let guide = planes_guide(8, 8, PITCH, |_, _| 1.0);
        let small = Image::new(8, 7, Vec3::ZERO);
        assert!(matches!(
            cross_bilateral_blur(&small, &guide, &BlurParams::default(), 1),
            Err(DenoiseError::SizeMismatch { .. })
        ));
        let bad = BlurParams {
            sigma_depth: f32::NAN,
            ..BlurParams::default()
        };
        let err = cross_bilateral_blur(&Image::new(8, 8, Vec3::ZERO), &guide, &bad, 1).unwrap_err();
        assert!(err.to_string().contains("sigma_depth"), "{err}");
    }
}
