//! The homogeneous participating medium below the water: RGB scattering and absorption
//! coefficients, a phase function, and Beer-Lambert transmittance.

use glam::Vec3;

use crate::phase::PhaseFunction;

/// A homogeneous medium with per-channel coefficients in 1/m.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Medium {
    /// sigma_s per RGB channel, 1/m, >= 0.
    pub scattering: Vec3,
    /// sigma_a per RGB channel, 1/m, >= 0.
    pub absorption: Vec3,
    pub phase: PhaseFunction,
}

impl Medium {
    /// A medium that neither scatters nor absorbs.
    pub const VACUUM: Medium = Medium {
        scattering: Vec3::ZERO,
        absorption: Vec3::ZERO,
        phase: PhaseFunction::Isotropic,
    };

    /// sigma_t = sigma_s + sigma_a.
    pub fn extinction(&self) -> Vec3 {
        self.scattering + self.absorption
    }

    /// Beer-Lambert transmittance over `distance` metres.
    pub fn transmittance(&self, distance: f32) -> Vec3 {
        transmittance(self.extinction(), distance)
    }

    /// True when the medium scatters in any channel.
    pub fn scatters(&self) -> bool {
        self.scattering.max_element() > 0.0
    }
}

/// Beer-Lambert transmittance exp(-sigma_t * distance) per channel; a zero coefficient gives
/// exactly 1 and an infinite distance through a non-zero coefficient gives exactly 0.
pub fn transmittance(sigma_t: Vec3, distance: f32) -> Vec3 {
    let d = distance.max(0.0);
    Vec3::new(
        attenuate(sigma_t.x, d),
        attenuate(sigma_t.y, d),
        attenuate(sigma_t.z, d),
    )
}

fn attenuate(sigma: f32, d: f32) -> f32 {
    if sigma == 0.0 {
        1.0
    } else {
        (-sigma * d).exp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beer_lambert_per_channel() {
        let s = Vec3::new(0.0, 0.5, 2.0);
        let t = transmittance(s, 2.0);
        assert_eq!(t.x, 1.0);
        assert!((t.y - (-1.0f32).exp()).abs() < 1e-7);
        assert!((t.z - (-4.0f32).exp()).abs() < 1e-7);
        // Multiplicative over consecutive segments.
        let t12 = transmittance(s, 0.7) * transmittance(s, 1.3);
        assert!((t12 - t).abs().max_element() < 1e-6);
        assert_eq!(transmittance(s, f32::INFINITY), Vec3::new(1.0, 0.0, 0.0));
        assert_eq!(transmittance(s, -1.0), Vec3::ONE);
    }
}
