//! Explicit wave trains: a sum of sine waves (steepness 0) or Gerstner waves (steepness > 0)
//! evaluated analytically, with exact normals.
//!
//! Input: the scene's list of [`Wave`]s, a rest position x0 on the mean plane (xz) and a
//! time. Output: a [`SurfaceSample`]: the displacement of that surface point from x0 and the
//! unit normal there.
//!
//! Each wave i has wavenumber k = 2 pi / wavelength, unit direction D (from `direction_deg`,
//! measured from +x toward +z), deep-water angular frequency omega = sqrt(g k) and phase
//! `theta = k D . x0 - omega t + phase`, so crests move along +D at the phase speed
//! sqrt(g / k). The surface is (GPU Gems 1, ch. 1, Finch and Worley, eq. 9)
//!
//! ```text
//! P(x0, t) = ( x0 + sum_i H_i D_i cos(theta_i),  sum_i A_i sin(theta_i) )   (xz, y)
//! ```
//!
//! with the horizontal amplitude H_i = Q_i A_i and GPU Gems' per-wave scaling
//! `Q_i = steepness_i / (k_i A_i n)`, n the number of waves with steepness > 0. Hence
//! `H_i = steepness_i / (k_i n)` and `sum_i Q_i k_i A_i = sum_i steepness_i / n <= 1` for
//! steepness in [0, 1]: the horizontal map never folds, so the surface never loops and every
//! normal has y >= 0. Steepness 1 on every wave is the sharpest loop-free crest, and the
//! horizontal motion moves points toward the crests (sharp crests, flat troughs). With every
//! steepness 0 this is the plain height field `y = sum_i A_i sin(theta_i)`.
//!
//! Normals are the exact cross product of the analytic tangents dP/dz0 x dP/dx0 (wound so that
//! flat water gets +y); for a plain height field that is (-dh/dx, 1, -dh/dz), the normal of the
//! analytic gradient.

use glam::{DVec2, DVec3};

use super::SurfaceSample;
use super::spectrum::{deep_water_omega, unit_direction};
use crate::scene::Wave;

/// A wave list prepared for evaluation (wavenumbers, frequencies and Gerstner amplitudes
/// computed once).
#[derive(Clone, Debug)]
pub struct WaveSet {
    waves: Vec<PreparedWave>,
}

/// One wave of a [`WaveSet`] as [`WaveSet::sample`] evaluates it (what a GPU twin uploads).
#[derive(Clone, Copy, Debug)]
pub struct PreparedWave {
    /// Vertical amplitude A in metres.
    pub amplitude: f64,
    /// Wavenumber k = 2 pi / wavelength in rad/m.
    pub k: f64,
    /// Angular frequency omega = sqrt(g k) in rad/s.
    pub omega: f64,
    /// Unit travel direction D in xz.
    pub dir: DVec2,
    /// Phase offset in radians.
    pub phase: f64,
    /// Horizontal (Gerstner) amplitude H = Q A.
    pub horizontal: f64,
}

impl WaveSet {
    /// Prepares `waves`. Waves with a zero amplitude or a non-positive or non-finite
    /// wavelength contribute nothing (the parser rejects them; this keeps the evaluation free
    /// of NaNs regardless). Steepness is clamped to [0, 1].
    pub fn new(waves: &[Wave]) -> Self {
        let valid =
            |w: &&Wave| w.wavelength > 0.0 && w.wavelength.is_finite() && w.amplitude != 0.0;
        let gerstner = waves
            .iter()
            .filter(valid)
            .filter(|w| w.steepness > 0.0)
            .count();
        let waves = waves
            .iter()
            .filter(valid)
            .map(|w| {
                let k = std::f64::consts::TAU / w.wavelength as f64;
                let q = (w.steepness as f64).clamp(0.0, 1.0);
                let horizontal = if q > 0.0 {
                    q / (k * gerstner as f64)
                } else {
                    0.0
                };
                PreparedWave {
                    amplitude: w.amplitude as f64,
                    k,
                    omega: deep_water_omega(k),
                    dir: unit_direction(w.direction_deg),
                    phase: w.phase as f64,
                    horizontal,
                }
            })
            .collect();
        Self { waves }
    }

    /// The prepared waves, degenerate ones left out, in the scene's order.
    pub fn waves(&self) -> &[PreparedWave] {
        &self.waves
    }

    /// Displacement of the surface point with rest position `x0` (xz) at time `t` seconds, and
    /// its unit normal.
    pub fn sample(&self, x0: DVec2, t: f64) -> SurfaceSample {
        let mut displacement = DVec3::ZERO;
        // Tangents dP/dx0 and dP/dz0, starting from the flat plane's.
        let mut tx = DVec3::X;
        let mut tz = DVec3::Z;
        for w in &self.waves {
            let theta = w.k * w.dir.dot(x0) - w.omega * t + w.phase;
            let (s, c) = theta.sin_cos();
            let (dx, dz) = (w.dir.x, w.dir.y);
            displacement += DVec3::new(
                w.horizontal * dx * c,
                w.amplitude * s,
                w.horizontal * dz * c,
            );
            // d theta / d x0 = k D, so d cos / d x0 = -k D sin and d sin / d x0 = k D cos.
            let hk = w.horizontal * w.k * s;
            let ak = w.amplitude * w.k * c;
            tx += DVec3::new(-hk * dx * dx, ak * dx, -hk * dx * dz);
            tz += DVec3::new(-hk * dz * dx, ak * dz, -hk * dz * dz);
        }
        SurfaceSample {
            displacement,
            normal: super::surface_normal(tx, tz),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::water::spectrum::GRAVITY;

    fn wave(
        amplitude: f32,
        wavelength: f32,
        direction_deg: f32,
        phase: f32,
        steepness: f32,
    ) -> Wave {
        Wave {
            amplitude,
            wavelength,
            direction_deg,
            phase,
            steepness,
        }
    }

    fn angle(a: DVec3, b: DVec3) -> f64 {
        a.normalize().dot(b.normalize()).clamp(-1.0, 1.0).acos()
    }

    fn mixed(steepness: f32) -> Vec<Wave> {
        vec![
            wave(0.20, 7.0, 10.0, 0.3, steepness),
            wave(0.08, 3.1, 75.0, 1.1, steepness * 0.7),
            wave(0.05, 1.7, -130.0, 2.0, steepness),
            wave(0.03, 0.9, 200.0, -0.4, 0.0),
        ]
    }

    /// Sample points spread over a few wavelengths, deterministic.
    fn points() -> impl Iterator<Item = DVec2> {
        (0..400).map(|i| {
            let f = i as f64;
            DVec2::new(
                (f * 0.618_034).fract() * 17.0 - 5.0,
                (f * 0.414_214).fract() * 13.0 - 2.0,
            )
        })
    }

    #[test]
    fn plain_height_value_and_direction() {
        let set = WaveSet::new(&[wave(0.3, 4.0, 90.0, 0.5, 0.0)]);
        let s = set.sample(DVec2::new(7.0, 1.0), 0.0);
        let expected = 0.3f32 as f64 * (std::f64::consts::TAU / 4.0 * 1.0 + 0.5).sin();
        assert!((s.displacement.y - expected).abs() < 1e-12);
        assert_eq!((s.displacement.x, s.displacement.z), (0.0, 0.0));
    }

    #[test]
    fn sine_sum_normals_match_finite_differences_of_height() {
        let set = WaveSet::new(&mixed(0.0));
        let t = 3.7;
        let h = |p: DVec2| set.sample(p, t).displacement.y;
        let e = 1e-5;
        for p in points() {
            let hx = (h(p + DVec2::X * e) - h(p - DVec2::X * e)) / (2.0 * e);
            let hz = (h(p + DVec2::Y * e) - h(p - DVec2::Y * e)) / (2.0 * e);
            let fd = DVec3::new(-hx, 1.0, -hz);
            let n = set.sample(p, t).normal;
            assert!((n.length() - 1.0).abs() < 1e-12);
            assert!(angle(n, fd) < 1e-6, "at {p}: {n} vs {fd}");
        }
    }

    #[test]
    fn gerstner_normals_match_finite_difference_tangents() {
        let set = WaveSet::new(&mixed(0.9));
        let t = 1.3;
        let pos = |p: DVec2| DVec3::new(p.x, 0.0, p.y) + set.sample(p, t).displacement;
        let e = 1e-5;
        let mut max_horizontal: f64 = 0.0;
        for p in points() {
            let tx = (pos(p + DVec2::X * e) - pos(p - DVec2::X * e)) / (2.0 * e);
            let tz = (pos(p + DVec2::Y * e) - pos(p - DVec2::Y * e)) / (2.0 * e);
            let fd = tz.cross(tx);
            let s = set.sample(p, t);
            assert!(angle(s.normal, fd) < 1e-6, "at {p}: {} vs {fd}", s.normal);
            max_horizontal = max_horizontal.max(s.displacement.x.abs() + s.displacement.z.abs());
        }
        assert!(
            max_horizontal > 0.1,
            "Gerstner waves must move points sideways"
        );
    }

    #[test]
    fn gerstner_crests_are_sharp_and_never_fold() {
        // One wave along +x: at its crest (theta = pi/2) points must bunch up,
        // dPx/dx0 = 1 - steepness, and in the trough spread out, 1 + steepness.
        let set = WaveSet::new(&[wave(0.3, 5.0, 0.0, 0.0, 0.8)]);
        let crest = 5.0 / 4.0;
        let e = 1e-5;
        let px = |x: f64| x + set.sample(DVec2::new(x, 0.0), 0.0).displacement.x;
        let stretch = |x: f64| (px(x + e) - px(x - e)) / (2.0 * e);
        assert!((stretch(crest) - 0.2).abs() < 1e-6, "{}", stretch(crest));
        assert!((stretch(crest + 2.5) - 1.8).abs() < 1e-6);
        assert!(set.sample(DVec2::new(crest, 0.0), 0.0).displacement.y > 0.2999);
        // Steepness 1 everywhere is the folding limit: normals stay on the upper side.
        let steep = WaveSet::new(
            &mixed(1.0)
                .into_iter()
                .map(|w| Wave {
                    steepness: 1.0,
                    ..w
                })
                .collect::<Vec<_>>(),
        );
        for i in 0..20_000 {
            let f = i as f64;
            let p = DVec2::new(
                (f * 0.618_034).fract() * 40.0,
                (f * 0.754_878).fract() * 40.0,
            );
            assert!(steep.sample(p, 0.4).normal.y >= -1e-12);
        }
    }

    #[test]
    fn crest_moves_at_phase_speed_along_direction() {
        let (wavelength, dir_deg) = (10.0, 30.0);
        let set = WaveSet::new(&[wave(0.5, wavelength, dir_deg, 0.7, 0.0)]);
        let d = unit_direction(dir_deg);
        let k = std::f64::consts::TAU / wavelength as f64;
        // Crest position along D in [0, wavelength), by a scan refined with a parabola.
        let crest = |t: f64| {
            let h = |s: f64| set.sample(d * s, t).displacement.y;
            let step = 0.01;
            let n = (wavelength as f64 / step) as usize;
            let i = (0..n)
                .max_by(|&a, &b| h(a as f64 * step).total_cmp(&h(b as f64 * step)))
                .unwrap();
            let s = i as f64 * step;
            let (l, c, r) = (h(s - step), h(s), h(s + step));
            s + 0.5 * step * (l - r) / (l - 2.0 * c + r)
        };
        let dt = 0.3;
        let moved = (crest(2.0 + dt) - crest(2.0)).rem_euclid(wavelength as f64);
        let c = (GRAVITY / k).sqrt();
        assert!(
            (moved - c * dt).abs() < 1e-4,
            "moved {moved}, expected {}",
            c * dt
        );
    }

    #[test]
    fn degenerate_waves_contribute_nothing() {
        let set = WaveSet::new(&[wave(0.0, 3.0, 0.0, 0.0, 1.0), wave(1.0, 0.0, 0.0, 0.0, 0.5)]);
        let s = set.sample(DVec2::new(1.0, 2.0), 5.0);
        assert_eq!(s.displacement, DVec3::ZERO);
        assert_eq!(s.normal, DVec3::Y);
    }
}
