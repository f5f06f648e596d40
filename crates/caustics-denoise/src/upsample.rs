//! 2x joint-bilateral upsampling: half-resolution surface caustics and volumetrics to full
//! resolution, guided by the G-buffers of both resolutions.
//!
//! Inputs: the low-resolution image and its [`Guide`], the high-resolution [`Guide`] (its
//! size is twice the low one, rounded up: `ceil(high / 2) == low` per axis, so odd full
//! resolutions work). Output: a high-resolution image. GPU counterpart:
//! [`crate::gpu::UpsamplePass`] (`shaders/denoise/upsample.comp`), tested against this
//! function.
//!
//! High pixel `(x, y)` has its centre at low-resolution texel coordinate
//! `u = (x + 0.5) / 2 - 0.5` (likewise `v`), between the 2x2 low texels `q` around it. Each gets
//!
//! ```text
//! w(q) = bilinear(q)                                       (1-f)/f per axis
//!      * exp(-|z_q - z_p| / (sigma_depth * z_p))            depth, relative to the high z_p
//!      * max(0, n_p . n_q)^normal_power                     normal
//! ```
//!
//! with `w = 0` past the relative depth edge, and the result is `sum w c_q / sum w`. When
//! every weight vanishes (a thin feature only the high resolution sees), the low texel of
//! nearest depth is taken as it is ("nearest-depth upsampling"). Background high pixels take
//! only background low texels; taps outside the low image are skipped.

use caustics_core::image::{Image, ImageRgb};
use glam::Vec3;
use rayon::prelude::*;

use crate::guide::{Guide, geometry_weight, is_geometry_depth};
use crate::{DenoiseError, check_edge_params, check_size};

/// Edge-stopping parameters of [`bilateral_upsample_with`]; the weights are those of the
/// blur (see `crate::blur`) without the position term, which the 2x2 footprint makes moot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct UpsampleParams {
    /// Scale of the depth weight as a fraction of the high pixel's depth, > 0.
    pub sigma_depth: f32,
    /// Relative depth difference above which a low texel gets weight 0, >= 0.
    pub depth_edge: f32,
    /// Exponent of the normal weight, >= 0.
    pub normal_power: f32,
}

impl Default for UpsampleParams {
    fn default() -> Self {
        Self {
            sigma_depth: 0.02,
            depth_edge: 0.1,
            normal_power: 32.0,
        }
    }
}

/// [`bilateral_upsample_with`] with [`UpsampleParams::default`].
pub fn bilateral_upsample(
    low: &ImageRgb,
    low_guide: &Guide,
    high_guide: &Guide,
) -> Result<ImageRgb, DenoiseError> {
    bilateral_upsample_with(low, low_guide, high_guide, &UpsampleParams::default())
}

/// Upsamples `low` to the size of `high_guide` (see the module docs for the weights).
pub fn bilateral_upsample_with(
    low: &ImageRgb,
    low_guide: &Guide,
    high_guide: &Guide,
    params: &UpsampleParams,
) -> Result<ImageRgb, DenoiseError> {
    low_guide.validate()?;
    high_guide.validate()?;
    let (hw, hh) = (high_guide.width(), high_guide.height());
    let (lw, lh) = (hw.div_ceil(2), hh.div_ceil(2));
    check_size(
        "low guide",
        &low_guide.depth,
        "half the high guide (rounded up)",
        lw,
        lh,
    )?;
    check_size("low image", low, "the low guide", lw, lh)?;
    check_edge_params(params.sigma_depth, params.depth_edge, params.normal_power)?;

    let mut out = Image::new(hw, hh, Vec3::ZERO);
    if hw == 0 || hh == 0 {
        return Ok(out);
    }
    out.pixels
        .par_chunks_mut(hw as usize)
        .enumerate()
        .for_each(|(y, row)| {
            for (x, px) in row.iter_mut().enumerate() {
                *px = upsample_pixel(low, low_guide, high_guide, params, x as u32, y as u32);
            }
        });
    Ok(out)
}

fn upsample_pixel(
    low: &ImageRgb,
    lg: &Guide,
    hg: &Guide,
    params: &UpsampleParams,
    x: u32,
    y: u32,
) -> Vec3 {
    let p = (y * hg.width() + x) as usize;
    let z_p = hg.depth.pixels[p];
    let n_p = hg.normal.pixels[p];
    let p_is_geometry = is_geometry_depth(z_p);

    let u = (x as f32 + 0.5) * 0.5 - 0.5;
    let v = (y as f32 + 0.5) * 0.5 - 0.5;
    let (x0, y0) = (u.floor() as i64, v.floor() as i64);
    let (fx, fy) = (u - x0 as f32, v - y0 as f32);

    let mut sum = Vec3::ZERO;
    let mut weight_sum = 0.0f32;
    // The fallback: (depth mismatch, -bilinear weight, texel) of the best tap so far.
    let mut nearest: Option<(f32, f32, usize)> = None;
    for (dy, wy) in [(0, 1.0 - fy), (1, fy)] {
        let qy = y0 + dy;
        if qy < 0 || qy >= lg.height() as i64 {
            continue;
        }
        for (dx, wx) in [(0, 1.0 - fx), (1, fx)] {
            let qx = x0 + dx;
            if qx < 0 || qx >= lg.width() as i64 {
                continue;
            }
            let q = (qy * lg.width() as i64 + qx) as usize;
            let z_q = lg.depth.pixels[q];
            let q_is_geometry = is_geometry_depth(z_q);
            let bilinear = wx * wy;
            let (w, mismatch) = match (p_is_geometry, q_is_geometry) {
                (true, true) => {
                    let g = geometry_weight(
                        z_p,
                        n_p,
                        z_q,
                        lg.normal.pixels[q],
                        params.sigma_depth,
                        params.depth_edge,
                        params.normal_power,
                    );
                    (bilinear * g, (z_q - z_p).abs())
                }
                (false, false) => (bilinear, 0.0),
                _ => (0.0, f32::INFINITY),
            };
            sum += w * low.pixels[q];
            weight_sum += w;
            let key = (mismatch, -bilinear, q);
            if nearest.is_none_or(|n| (key.0, key.1) < (n.0, n.1)) {
                nearest = Some(key);
            }
        }
    }
    if weight_sum > 0.0 {
        sum / weight_sum
    } else {
        // Some tap is always in bounds because ceil(high / 2) == low.
        nearest.map_or(Vec3::ZERO, |(_, _, q)| low.pixels[q])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::blur::tests::planes_guide;

    const PITCH: f32 = 0.002;
    const A: Vec3 = Vec3::new(0.5, 0.25, 2.0);
    const B: Vec3 = Vec3::new(3.0, 6.0, 0.125);

    /// A low image that is `A` at depth 1 left of low column 4 and `B` at depth 5 right of
    /// it, with guides of both resolutions seeing the same edge.
    fn step_scene(hw: u32, hh: u32) -> (ImageRgb, Guide, Guide) {
        let (lw, lh) = (hw.div_ceil(2), hh.div_ceil(2));
        let low_guide = planes_guide(lw, lh, 2.0 * PITCH, |x, _| if x < 4 { 1.0 } else { 5.0 });
        let high_guide = planes_guide(hw, hh, PITCH, |x, _| if x < 8 { 1.0 } else { 5.0 });
        let mut low = Image::new(lw, lh, A);
        for y in 0..lh {
            for x in 4..lw {
                *low.get_mut(x, y) = B;
            }
        }
        (low, low_guide, high_guide)
    }

    #[test]
    fn piecewise_constant_with_depth_edge_is_reproduced_exactly() {
        for (hw, hh) in [(16, 12), (15, 11)] {
            let (low, lg, hg) = step_scene(hw, hh);
            let out = bilateral_upsample(&low, &lg, &hg).unwrap();
            for y in 0..hh {
                for x in 0..hw {
                    let want = if x < 8 { A } else { B };
                    assert_eq!(*out.get(x, y), want, "({x}, {y}) of {hw}x{hh}");
                }
            }
        }
    }

    #[test]
    fn smooth_signal_is_interpolated_bilinearly() {
        // A linear ramp on a flat plane: the result must be the ramp at each high pixel's
        // centre, u = (x + 0.5) / 2 - 0.5, clamped at the border where taps are skipped.
        let lg = planes_guide(8, 4, 2.0 * PITCH, |_, _| 2.0);
        let hg = planes_guide(16, 8, PITCH, |_, _| 2.0);
        let mut low = Image::new(8, 4, Vec3::ZERO);
        for y in 0..4 {
            for x in 0..8 {
                *low.get_mut(x, y) = Vec3::new(x as f32, y as f32, 1.0);
            }
        }
        let out = bilateral_upsample(&low, &lg, &hg).unwrap();
        for y in 0..8 {
            for x in 0..16 {
                let u = ((x as f32 + 0.5) / 2.0 - 0.5).clamp(0.0, 7.0);
                let v = ((y as f32 + 0.5) / 2.0 - 0.5).clamp(0.0, 3.0);
                let got = *out.get(x, y);
                assert!(
                    (got - Vec3::new(u, v, 1.0)).abs().max_element() < 1e-5,
                    "({x}, {y}): {got}"
                );
            }
        }
    }

    #[test]
    fn vanishing_weights_fall_back_to_nearest_depth() {
        let (low, lg, mut hg) = step_scene(16, 12);
        // High pixel (7, 5) straddles the edge (low columns 3 and 4) but sees depth 4, which
        // matches neither side within depth_edge: the nearest depth is 5, side B.
        *hg.depth.get_mut(7, 5) = 4.0;
        // High pixel (2, 2) is at the right depth but its normal faces away from every tap.
        *hg.normal.get_mut(2, 2) = -Vec3::Z;
        let out = bilateral_upsample(&low, &lg, &hg).unwrap();
        assert_eq!(*out.get(7, 5), B);
        assert_eq!(*out.get(2, 2), A);
    }

    #[test]
    fn background_takes_only_background() {
        let (mut low, mut lg, mut hg) = step_scene(16, 12);
        for y in 0..6 {
            *lg.depth.get_mut(0, y) = f32::INFINITY;
            *low.get_mut(0, y) = Vec3::splat(9.0);
        }
        for y in 0..12 {
            *hg.depth.get_mut(0, y) = f32::INFINITY;
        }
        let out = bilateral_upsample(&low, &lg, &hg).unwrap();
        for y in 0..12 {
            assert_eq!(*out.get(0, y), Vec3::splat(9.0));
            assert_eq!(
                *out.get(1, y),
                A,
                "geometry next to background takes no sky"
            );
        }
    }

    #[test]
    fn wrong_sizes_are_errors() {
        let (low, lg, _) = step_scene(16, 12);
        let hg = planes_guide(18, 12, PITCH, |_, _| 1.0);
        let err = bilateral_upsample(&low, &lg, &hg).unwrap_err();
        assert!(
            err.to_string().contains("low guide is 8x6 but must be 9x6"),
            "{err}"
        );
    }
}
