//! Ocean wave spectra for the FFT ocean: Phillips (Tessendorf 2001) and JONSWAP (Hasselmann
//! et al. 1973) with Donelan-Banner directional spreading (Donelan, Hamilton and Hui 1985, in
//! the form Horvath 2015, "Empirical directional wave spectra for computer graphics", uses).
//!
//! Input: an [`FftOcean`] and a wave vector `k` (rad/m in xz, pointing where the wave
//! travels). Output: the directional wavenumber variance spectrum Psi(k) in m^4, normalised
//! so that the integral of Psi over the k plane is the variance of the surface height in m^2.
//! That normalisation is what `FftOcean::amplitude_scale = 1` ("physical amplitude") means;
//! [`super::ocean`] turns Psi into the discrete Fourier amplitudes h0(k).

use std::f64::consts::{PI, TAU};

use glam::DVec2;

use crate::scene::{FftOcean, Spectrum};

/// Gravitational acceleration in m/s^2, used by the deep-water dispersion relation.
pub const GRAVITY: f64 = 9.81;

/// Phillips' saturation-range constant (Phillips 1958; the Pierson-Moskowitz value).
pub const PHILLIPS_ALPHA: f64 = 0.0081;

/// Deep-water dispersion: angular frequency omega = sqrt(g k) of a wave with wavenumber `k`.
pub fn deep_water_omega(k: f64) -> f64 {
    (GRAVITY * k).sqrt()
}

/// The unit xz direction of an angle in degrees measured from +x toward +z.
pub(crate) fn unit_direction(deg: f32) -> DVec2 {
    let r = (deg as f64).to_radians();
    DVec2::new(r.cos(), r.sin())
}

/// Psi(k) in m^4 for the ocean's spectrum at wave vector `k` (the direction the wave
/// travels); zero at k = 0 and for non-finite or non-positive inputs, so the caller never
/// sees a NaN from a degenerate ocean.
pub fn directional_spectrum(ocean: &FftOcean, k: DVec2) -> f64 {
    let kk = k.length();
    let wind = ocean.wind_speed as f64;
    if !(kk > 0.0 && kk.is_finite() && wind > 0.0 && wind.is_finite()) {
        return 0.0;
    }
    let wind_dir = unit_direction(ocean.wind_direction_deg);
    let value = match ocean.spectrum {
        Spectrum::Phillips => phillips(kk, wind_dir.dot(k) / kk, wind),
        Spectrum::Jonswap { gamma, fetch } => {
            let theta = wind_dir.perp_dot(k).atan2(wind_dir.dot(k));
            Jonswap::new(wind, fetch as f64, gamma as f64).directional(kk, theta)
        }
    };
    if value.is_finite() && value > 0.0 {
        value
    } else {
        0.0
    }
}

/// Phillips spectrum, Tessendorf's form
/// `A exp(-1/(k L)^2) / k^4 |k^ . w^|^2 exp(-k^2 l^2)` with L = U^2/g the largest wave of wind
/// speed U and the small-wave suppression length l = L/1000 (Tessendorf: "l << L").
///
/// Tessendorf leaves the constant A free. We take A = alpha/(2 pi) so that the
/// omnidirectional spectrum (the integral over directions of Psi k) is alpha/2 k^-3, Phillips'
/// saturation range in wavenumber form (the image of alpha g^2 omega^-5 under omega^2 = g k);
/// the cos^2 factor integrates to pi over the circle, hence the 1/pi inside A. The height
/// variance is then alpha L^2 / 4 (significant wave height 4 sigma = 0.18 U^2/g, close to
/// Pierson-Moskowitz). The cos^2 factor is even, so waves run both down- and upwind.
fn phillips(k: f64, cos_to_wind: f64, wind: f64) -> f64 {
    let l = wind * wind / GRAVITY;
    let small = l / 1000.0;
    let kl = k * l;
    PHILLIPS_ALPHA / TAU
        * k.powi(-4)
        * (-1.0 / (kl * kl)).exp()
        * cos_to_wind
        * cos_to_wind
        * (-(k * small) * (k * small)).exp()
}

/// Fetch-limited JONSWAP parameters (Hasselmann et al. 1973): with the dimensionless fetch
/// x = g F / U^2, alpha = 0.076 x^-0.22 and the peak frequency omega_p = 22 (g^2/(U F))^(1/3).
#[derive(Clone, Copy, Debug)]
pub(crate) struct Jonswap {
    pub alpha: f64,
    pub omega_p: f64,
    pub gamma: f64,
}

impl Jonswap {
    pub fn new(wind: f64, fetch: f64, gamma: f64) -> Self {
        let x = GRAVITY * fetch / (wind * wind);
        Self {
            alpha: 0.076 * x.powf(-0.22),
            omega_p: 22.0 * (GRAVITY * GRAVITY / (wind * fetch)).cbrt(),
            gamma,
        }
    }

    /// The frequency variance spectrum S(omega) in m^2 s:
    /// `alpha g^2 omega^-5 exp(-5/4 (omega_p/omega)^4) gamma^r`,
    /// `r = exp(-(omega - omega_p)^2 / (2 sigma^2 omega_p^2))`, sigma 0.07 below the peak and
    /// 0.09 above it.
    pub fn frequency(&self, omega: f64) -> f64 {
        if omega.is_nan() || omega <= 0.0 {
            return 0.0;
        }
        let wp = self.omega_p;
        let sigma = if omega <= wp { 0.07 } else { 0.09 };
        let r = (-(omega - wp) * (omega - wp) / (2.0 * sigma * sigma * wp * wp)).exp();
        self.alpha
            * GRAVITY
            * GRAVITY
            * omega.powi(-5)
            * (-1.25 * (wp / omega).powi(4)).exp()
            * self.gamma.powf(r)
    }

    /// Psi(k, theta) = S(omega(k)) (d omega / d k) / k D(theta, omega / omega_p), the change of
    /// variables from (omega, theta) to the k plane, whose area element is k dk dtheta.
    pub fn directional(&self, k: f64, theta: f64) -> f64 {
        let omega = deep_water_omega(k);
        let domega_dk = GRAVITY / (2.0 * omega);
        self.frequency(omega) * domega_dk / k * donelan_banner(theta, omega / self.omega_p)
    }
}

/// Donelan-Banner directional spreading `beta/2 sech^2(beta theta)` for the angle `theta`
/// (radians, in [-pi, pi]) between travel and wind direction, with
/// beta = 2.61 r^1.3 for r = omega/omega_p < 0.95, 2.28 r^-1.3 for r < 1.6 and
/// 10^(-0.4 + 0.8393 exp(-0.567 ln r^2)) above. We divide by tanh(beta pi), the integral of
/// the sech^2 lobe over the circle, so the spreading integrates to exactly 1 and conserves
/// the energy of S(omega) even for the broad lobes far from the peak.
pub fn donelan_banner(theta: f64, ratio: f64) -> f64 {
    let beta = if ratio < 0.95 {
        2.61 * ratio.powf(1.3)
    } else if ratio < 1.6 {
        2.28 * ratio.powf(-1.3)
    } else {
        10f64.powf(-0.4 + 0.8393 * (-0.567 * (ratio * ratio).ln()).exp())
    };
    if beta.is_nan() || beta <= 1e-9 {
        // The limit of the normalised lobe as beta -> 0 is the uniform spreading.
        return 1.0 / TAU;
    }
    let sech = 1.0 / (beta * theta).cosh();
    beta / (2.0 * (beta * PI).tanh()) * sech * sech
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ocean(spectrum: Spectrum, wind: f32) -> FftOcean {
        FftOcean {
            wind_speed: wind,
            wind_direction_deg: 25.0,
            seed: 1,
            choppiness: 0.0,
            spectrum,
            tile_size: 100.0,
            amplitude_scale: 1.0,
        }
    }

    /// Integral of `f(k, theta) k` over the k plane on a log-spaced radial grid (Simpson in
    /// ln k, whose measure adds another factor k) and a uniform angular grid (trapezoid,
    /// spectrally accurate for periodic integrands).
    fn integrate_k_plane(k_lo: f64, k_hi: f64, f: impl Fn(f64, f64) -> f64) -> f64 {
        let (nr, nt) = (2000, 256);
        let (a, b) = (k_lo.ln(), k_hi.ln());
        let h = (b - a) / nr as f64;
        let mut total = 0.0;
        for i in 0..=nr {
            let k = (a + i as f64 * h).exp();
            let w = if i == 0 || i == nr {
                1.0
            } else if i % 2 == 1 {
                4.0
            } else {
                2.0
            };
            let ring: f64 = (0..nt)
                .map(|j| f(k, TAU * j as f64 / nt as f64))
                .sum::<f64>()
                * (TAU / nt as f64);
            total += w * ring * k * k;
        }
        total * h / 3.0
    }

    #[test]
    fn phillips_variance_is_alpha_l_squared_over_four() {
        let o = ocean(Spectrum::Phillips, 7.0);
        let l = 49.0 / GRAVITY;
        let var = integrate_k_plane(1e-3 / l, 1e3 / l, |k, t| {
            directional_spectrum(&o, DVec2::new(t.cos(), t.sin()) * k)
        });
        let expected = PHILLIPS_ALPHA * l * l / 4.0;
        assert!((var / expected - 1.0).abs() < 2e-3, "{var} vs {expected}");
    }

    #[test]
    fn jonswap_k_plane_energy_equals_frequency_spectrum_energy() {
        let (wind, fetch, gamma) = (8.0, 20_000.0, 3.3);
        let o = ocean(
            Spectrum::Jonswap {
                gamma: gamma as f32,
                fetch: fetch as f32,
            },
            8.0,
        );
        let j = Jonswap::new(wind, fetch, gamma);
        // Peak of S(omega) at omega_p, with the enhancement gamma there.
        let s_p = j.frequency(j.omega_p);
        assert!(s_p > j.frequency(j.omega_p * 0.98) && s_p > j.frequency(j.omega_p * 1.02));
        let kp = j.omega_p * j.omega_p / GRAVITY;
        let var_k = integrate_k_plane(kp * 1e-2, kp * 1e4, |k, t| {
            directional_spectrum(&o, DVec2::new(t.cos(), t.sin()) * k)
        });
        // Integral of S(omega) d omega by Simpson in ln omega over the same range.
        let (a, b) = ((j.omega_p * 0.1).ln(), (j.omega_p * 100.0).ln());
        let n = 4000;
        let h = (b - a) / n as f64;
        let var_w: f64 = (0..=n)
            .map(|i| {
                let w = (a + i as f64 * h).exp();
                let c = if i == 0 || i == n {
                    1.0
                } else if i % 2 == 1 {
                    4.0
                } else {
                    2.0
                };
                c * j.frequency(w) * w
            })
            .sum::<f64>()
            * h
            / 3.0;
        assert!((var_k / var_w - 1.0).abs() < 2e-3, "{var_k} vs {var_w}");
    }

    #[test]
    fn donelan_banner_integrates_to_one_and_peaks_downwind() {
        for ratio in [0.3, 0.8, 1.0, 1.3, 2.5, 8.0] {
            let n = 4096;
            let sum: f64 = (0..n)
                .map(|j| donelan_banner(-PI + TAU * j as f64 / n as f64, ratio))
                .sum::<f64>()
                * (TAU / n as f64);
            assert!((sum - 1.0).abs() < 1e-6, "ratio {ratio}: {sum}");
            assert!(donelan_banner(0.0, ratio) > donelan_banner(1.0, ratio));
        }
    }

    #[test]
    fn phillips_follows_wind_axis() {
        let o = ocean(Spectrum::Phillips, 10.0);
        let w = unit_direction(25.0);
        let k = 0.2;
        let along = directional_spectrum(&o, w * k);
        assert!(along > 0.0);
        assert!((directional_spectrum(&o, -w * k) - along).abs() < 1e-12 * along);
        assert!(directional_spectrum(&o, w.perp() * k) < 1e-12 * along);
        assert_eq!(directional_spectrum(&o, DVec2::ZERO), 0.0);
    }
}
