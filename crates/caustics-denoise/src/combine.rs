//! The final combine: surface caustics from irradiance to radiance, plus direct light and
//! volumetric in-scattering.
//!
//! Inputs: full-resolution images of one size (see [`CombineInputs`]). Output: the lit
//! image, linear radiance in W m^-2 sr^-1 per channel. GPU counterpart:
//! [`crate::gpu::CombinePass`] (`shaders/denoise/combine.comp`), tested against this
//! function.
//!
//! Radiometry. The caustics passes splat flux into pixels and divide by each pixel's
//! world-space footprint, so the caustics image holds *irradiance* E (W/m^2) arriving at the
//! visible surface. A Lambertian surface of albedo `rho` has BRDF `rho / pi`, so the radiance
//! it reflects from that irradiance, in every direction, is `L = rho * E / pi`. With the
//! transmittance `T` of the medium between the surface and the camera (1 above water) and
//! the volumetric in-scattered radiance `L_vol` already integrated along the eye ray:
//!
//! ```text
//! lit = T * (direct + albedo * caustics_irradiance / pi) + volumetric
//! ```

use caustics_core::image::ImageRgb;
use std::f32::consts::PI;

use crate::{DenoiseError, check_pixels, check_size};

/// The images [`combine`] adds up; all of one size.
#[derive(Clone, Copy, Debug)]
pub struct CombineInputs<'a> {
    /// Radiance leaving the visible surface toward the camera from every light path other
    /// than the caustics (direct sun or spot light, ambient), before the eye-path medium.
    pub direct: &'a ImageRgb,
    /// Diffuse albedo of the visible surface, in [0, 1] per channel.
    pub albedo: &'a ImageRgb,
    /// Irradiance (W/m^2) of the surface caustics at the visible surface, denoised and
    /// upsampled.
    pub caustics_irradiance: &'a ImageRgb,
    /// Transmittance `exp(-sigma_t * l_eye)` from the surface to the camera; `None` means 1
    /// (no medium on the eye path, or already applied to `direct` and the caustics).
    pub view_transmittance: Option<&'a ImageRgb>,
    /// In-scattered radiance along the eye ray (already attenuated), upsampled.
    pub volumetric: &'a ImageRgb,
}

/// `lit = T * (direct + albedo * E / pi) + volumetric`, per pixel and channel.
pub fn combine(inputs: &CombineInputs<'_>) -> Result<ImageRgb, DenoiseError> {
    check_pixels("direct", inputs.direct)?;
    let (w, h) = (inputs.direct.width, inputs.direct.height);
    check_size("albedo", inputs.albedo, "direct", w, h)?;
    check_size(
        "caustics irradiance",
        inputs.caustics_irradiance,
        "direct",
        w,
        h,
    )?;
    check_size("volumetric", inputs.volumetric, "direct", w, h)?;
    if let Some(t) = inputs.view_transmittance {
        check_size("view transmittance", t, "direct", w, h)?;
    }
    let mut out = inputs.direct.clone();
    for (i, px) in out.pixels.iter_mut().enumerate() {
        let surface = *px + inputs.albedo.pixels[i] * inputs.caustics_irradiance.pixels[i] / PI;
        let t = inputs
            .view_transmittance
            .map_or(glam::Vec3::ONE, |t| t.pixels[i]);
        *px = t * surface + inputs.volumetric.pixels[i];
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use caustics_core::image::Image;
    use glam::Vec3;

    #[test]
    fn irradiance_becomes_radiance_through_albedo_over_pi() {
        // E = pi W/m^2 on albedo 0.5 reflects 0.5 W m^-2 sr^-1: a white Lambertian surface
        // under unit irradiance has radiance 1/pi, not 1.
        let direct = Image::new(2, 1, Vec3::new(0.1, 0.2, 0.3));
        let albedo = Image::new(2, 1, Vec3::new(0.5, 1.0, 0.0));
        let e = Image::new(2, 1, Vec3::splat(PI));
        let vol = Image::new(2, 1, Vec3::new(0.01, 0.02, 0.03));
        let inputs = CombineInputs {
            direct: &direct,
            albedo: &albedo,
            caustics_irradiance: &e,
            view_transmittance: None,
            volumetric: &vol,
        };
        let lit = combine(&inputs).unwrap();
        let want = Vec3::new(0.1 + 0.5 + 0.01, 0.2 + 1.0 + 0.02, 0.3 + 0.03);
        for p in &lit.pixels {
            assert!((*p - want).abs().max_element() < 1e-6, "{p} != {want}");
        }

        // The eye-path transmittance dims the surface but not the volumetric term, which is
        // already attenuated along the eye ray.
        let t = Image::new(2, 1, Vec3::new(0.5, 0.25, 0.0));
        let lit = combine(&CombineInputs {
            view_transmittance: Some(&t),
            ..inputs
        })
        .unwrap();
        let want = Vec3::new(0.5 * 0.6 + 0.01, 0.25 * 1.2 + 0.02, 0.03);
        assert!(
            (lit.pixels[1] - want).abs().max_element() < 1e-6,
            "{} != {want}",
            lit.pixels[1]
        );
    }

    #[test]
    fn mismatched_sizes_are_errors() {
        let a = Image::new(2, 2, Vec3::ZERO);
        let b = Image::new(2, 1, Vec3::ZERO);
        let inputs = CombineInputs {
            direct: &a,
            albedo: &a,
            caustics_irradiance: &b,
            view_transmittance: None,
            volumetric: &a,
        };
        let err = combine(&inputs).unwrap_err();
        assert!(
            err.to_string()
                .contains("caustics irradiance is 2x1 but must be 2x2"),
            "{err}"
        );
    }
}
