//! Phase functions of the underwater medium.
//!
//! Convention: `cos_theta` is the cosine between the direction the light travelled before
//! scattering and the direction after it, so forward scattering is `cos_theta = 1`. Every
//! function is normalised over the sphere (its integral over all directions is 1, units 1/sr).
//!
//! Inputs: a [`PhaseFunction`] (checked with [`PhaseFunction::validate`]), cosines, unit
//! travel directions and uniform random pairs `u` in [0, 1)^2. Outputs: densities in 1/sr
//! ([`PhaseFunction::eval`]), importance-sampled unit directions with their density
//! ([`PhaseFunction::sample`]) and the mean cosine (asymmetry) of each function. The beam
//! shaders (`beam.frag`, the compute beam path) evaluate the same formulas.
//!
//! Sampling is exact for every function: isotropic, Henyey-Greenstein, Schlick and Rayleigh
//! invert their cosine CDFs in closed form; Cornette-Shanks uses rejection against HG with the
//! same `g`, which is exact because the density ratio is bounded (see [`PhaseFunction::sample`]).

use std::f32::consts::PI;

use glam::{Vec2, Vec3};

use crate::rng::Pcg32;

const INV_4PI: f32 = 1.0 / (4.0 * PI);

/// The phase functions the renderer supports.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PhaseFunction {
    Isotropic,
    /// Henyey-Greenstein with asymmetry g in (-1, 1).
    HenyeyGreenstein {
        g: f32,
    },
    /// Schlick's approximation of HG with parameter k in (-1, 1).
    Schlick {
        k: f32,
    },
    Rayleigh,
    /// Cornette-Shanks with asymmetry g in (-1, 1).
    CornetteShanks {
        g: f32,
    },
}

/// A direction drawn from a phase function and the density it was drawn with.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PhaseSample {
    /// Unit travel direction after scattering.
    pub direction: Vec3,
    /// Density of `direction` in 1/sr; equal to `eval` of its cosine since sampling is exact.
    pub pdf: f32,
}

impl PhaseFunction {
    /// The phase function value in 1/sr for the cosine between the travel directions before
    /// and after scattering (forward = +1). Cosines outside [-1, 1] are clamped.
    ///
    /// - Henyey-Greenstein: `(1 - g^2) / (4 pi (1 + g^2 - 2 g cos)^(3/2))`.
    /// - Schlick: `(1 - k^2) / (4 pi (1 - k cos)^2)`, so `k > 0` scatters forward like HG.
    /// - Rayleigh: `3 / (16 pi) (1 + cos^2)`.
    /// - Cornette-Shanks (Cornette and Shanks 1992, eq. 4):
    ///   `3 / (8 pi) (1 - g^2) (1 + cos^2) / ((2 + g^2) (1 + g^2 - 2 g cos)^(3/2))`.
    ///   This constant is the one that normalises it over the sphere: the HG moments
    ///   `<1> = 1` and `<cos^2> = (1 + 2 g^2) / 3` give `<1 + cos^2>_HG = 2 (2 + g^2) / 3`.
    ///   Some published forms use `3 / (2 (2 + g^2))` without the `1 / (4 pi)`, normalised to
    ///   `4 pi` instead of 1; the test
    ///   `every_function_integrates_to_one` checks this one numerically.
    ///
    /// Call [`validate`](Self::validate) first: parameters outside (-1, 1) give meaningless
    /// values (never a panic).
    pub fn eval(&self, cos_theta: f32) -> f32 {
        let c = cos_theta.clamp(-1.0, 1.0);
        match *self {
            PhaseFunction::Isotropic => INV_4PI,
            PhaseFunction::HenyeyGreenstein { g } => henyey_greenstein(g, c),
            PhaseFunction::Schlick { k } => {
                let d = one_minus_product(k, c);
                (1.0 - k * k) * INV_4PI / (d * d)
            }
            PhaseFunction::Rayleigh => 3.0 / (16.0 * PI) * (1.0 + c * c),
            PhaseFunction::CornetteShanks { g } => {
                1.5 * (1.0 + c * c) / (2.0 + g * g) * henyey_greenstein(g, c)
            }
        }
    }

    /// Draws a scattered unit direction for the unit travel direction `incident` from the
    /// uniform pair `u` in [0, 1)^2, with `pdf = eval(cos)` of the returned direction.
    ///
    /// `u.x` picks the cosine (by inverting its CDF) and `u.y` the azimuth `2 pi u.y` around
    /// `incident`, so stratified or low-discrepancy `u` keeps its structure. Cornette-Shanks
    /// is `p_CS = 3 (1 + cos^2) / (2 (2 + g^2)) p_HG`, a ratio at most `3 / (2 + g^2)`, so an
    /// HG candidate accepted with probability `(1 + cos^2) / 2` is exactly CS-distributed
    /// (acceptance rate `(2 + g^2) / 3 >= 2/3`). The first candidate comes from `u.x`; the
    /// acceptance tests and any further candidates come from a PCG32 seeded by hashing the
    /// bits of `u`, so the result is a deterministic function of `u`. The loop stops after 32
    /// candidates (probability below `3^-32`, about 5e-16, far under f32 resolution).
    pub fn sample(&self, incident: Vec3, u: Vec2) -> PhaseSample {
        let cos_theta = match *self {
            PhaseFunction::Isotropic => 1.0 - 2.0 * u.x,
            PhaseFunction::HenyeyGreenstein { g } => sample_hg_cos(g, u.x),
            PhaseFunction::Schlick { k } => {
                // Inverting F(c) = (1 - k^2) / (2k) (1 / (1 - k c) - 1 / (1 + k)) gives
                // c = (a + k) / (1 + k a) with a = 2u - 1, free of the 1/k of the usual form.
                let a = 2.0 * u.x - 1.0;
                (a + k) / (1.0 + k * a)
            }
            PhaseFunction::Rayleigh => sample_rayleigh_cos(u.x),
            PhaseFunction::CornetteShanks { g } => sample_cornette_shanks_cos(g, u),
        }
        .clamp(-1.0, 1.0);
        let d = incident.normalize_or(Vec3::Z);
        let (t, b) = d.any_orthonormal_pair();
        let sin_theta = ((1.0 - cos_theta) * (1.0 + cos_theta)).max(0.0).sqrt();
        let (sin_phi, cos_phi) = (2.0 * PI * u.y).sin_cos();
        let direction =
            (sin_theta * cos_phi * t + sin_theta * sin_phi * b + cos_theta * d).normalize_or(d);
        PhaseSample {
            direction,
            pdf: self.eval(cos_theta),
        }
    }

    /// The mean cosine `<cos theta>` (the asymmetry parameter of radiative transfer).
    ///
    /// - Isotropic and Rayleigh: 0 (symmetric about 90 degrees).
    /// - Henyey-Greenstein: `g`.
    /// - Schlick: `1/k - (1 - k^2) / (2 k^2) ln((1 + k) / (1 - k))`, evaluated in f64 and,
    ///   for `|k| < 0.01` where that form cancels, by its series
    ///   `sum_n 2 k^(2n+1) / ((2n + 1)(2n + 3))`.
    /// - Cornette-Shanks: `3 g (4 + g^2) / (5 (2 + g^2))`, from the HG moments
    ///   `<cos> = g`, `<cos^3> = (3 g + 2 g^3) / 5` (Legendre coefficients `g^l`). Note this is
    ///   not `g`: Cornette-Shanks with `g = 0.9` has mean cosine about 0.924.
    pub fn mean_cosine(&self) -> f32 {
        match *self {
            PhaseFunction::Isotropic | PhaseFunction::Rayleigh => 0.0,
            PhaseFunction::HenyeyGreenstein { g } => g,
            PhaseFunction::Schlick { k } => {
                let k = k as f64;
                if k.abs() < 0.01 {
                    (0..6)
                        .map(|n| {
                            let m = (2 * n + 1) as f64;
                            2.0 * k.powi(2 * n + 1) / (m * (m + 2.0))
                        })
                        .sum::<f64>() as f32
                } else {
                    (1.0 / k - (1.0 - k * k) / (2.0 * k * k) * ((1.0 + k) / (1.0 - k)).ln()) as f32
                }
            }
            PhaseFunction::CornetteShanks { g } => 3.0 * g * (4.0 + g * g) / (5.0 * (2.0 + g * g)),
        }
    }

    /// Checks the parameter ranges: `g` and `k` must be finite and strictly inside (-1, 1);
    /// at +-1 the functions become Dirac deltas that no density can represent.
    pub fn validate(&self) -> Result<(), String> {
        let (name, symbol, value) = match *self {
            PhaseFunction::Isotropic | PhaseFunction::Rayleigh => return Ok(()),
            PhaseFunction::HenyeyGreenstein { g } => ("Henyey-Greenstein", "g", g),
            PhaseFunction::Schlick { k } => ("Schlick", "k", k),
            PhaseFunction::CornetteShanks { g } => ("Cornette-Shanks", "g", g),
        };
        if value.is_finite() && value.abs() < 1.0 {
            Ok(())
        } else {
            Err(format!(
                "{name} phase function parameter {symbol} = {value} must be finite and strictly \
                 between -1 and 1 (positive scatters forward; sea water is typically around 0.9)"
            ))
        }
    }
}

/// `1 - a c` written as a sum of two non-negative terms, so that it keeps full relative
/// precision when `a c` is close to 1 (the forward peak for `a > 0`, the backward one for
/// `a < 0`).
fn one_minus_product(a: f32, c: f32) -> f32 {
    if a >= 0.0 {
        (1.0 - a) + a * (1.0 - c)
    } else {
        (1.0 + a) - a * (1.0 + c)
    }
}

fn henyey_greenstein(g: f32, c: f32) -> f32 {
    // 1 + g^2 - 2 g c = (1 - g)^2 + 2 g (1 - c) = (1 + g)^2 - 2 g (1 + c): the sum of two
    // non-negative terms, exact near the peak where the plain form cancels.
    let d = if g >= 0.0 {
        (1.0 - g) * (1.0 - g) + 2.0 * g * (1.0 - c)
    } else {
        (1.0 + g) * (1.0 + g) - 2.0 * g * (1.0 + c)
    };
    (1.0 - g * g) * INV_4PI / (d * d.sqrt())
}

/// Exact HG cosine for uniform `u`. The textbook inversion
/// `(1 + g^2 - ((1 - g^2) / (1 - g + 2 g u))^2) / (2 g)` divides by `g`; multiplying out with
/// `a = 2u - 1` and `D = 1 + g a` gives the same value without it:
/// `(a (1 + g^2) + g (a^2 + 3) / 2 + g^3 (a^2 - 1) / 2) / D^2`, exact at `g = 0` too.
fn sample_hg_cos(g: f32, u: f32) -> f32 {
    let a = 2.0 * u - 1.0;
    let d = 1.0 + g * a;
    let num = a * (1.0 + g * g) + 0.5 * g * (a * a + 3.0) + 0.5 * g * g * g * (a * a - 1.0);
    num / (d * d)
}

/// Exact Rayleigh cosine: the CDF `(c^3 + 3c + 4) / 8 = u` is a depressed cubic with one real
/// root, `c = A - 1/A` with `A = cbrt(z + sqrt(z^2 + 1))`, `z = 4u - 2` (Cardano). It is odd
/// in `z`, so it is evaluated for `|z|` to avoid cancellation in `z + sqrt(z^2 + 1)`.
fn sample_rayleigh_cos(u: f32) -> f32 {
    let z = 4.0 * u - 2.0;
    let a = (z.abs() + (z * z + 1.0).sqrt()).cbrt();
    (a - 1.0 / a).copysign(z)
}

fn sample_cornette_shanks_cos(g: f32, u: Vec2) -> f32 {
    let seed = splitmix64(((u.x.to_bits() as u64) << 32) | u.y.to_bits() as u64);
    let mut rng = Pcg32::new(seed, 0x5eed_c0de);
    let mut c = sample_hg_cos(g, u.x).clamp(-1.0, 1.0);
    for _ in 1..32 {
        if 2.0 * rng.next_f32() < 1.0 + c * c {
            break;
        }
        c = sample_hg_cos(g, rng.next_f32()).clamp(-1.0, 1.0);
    }
    c
}

/// SplitMix64 finaliser (Steele et al. 2014): spreads nearby `u` values over the whole seed
/// space so that neighbouring samples get unrelated PCG streams.
fn splitmix64(x: u64) -> u64 {
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all_functions() -> Vec<PhaseFunction> {
        use PhaseFunction::*;
        vec![
            Isotropic,
            HenyeyGreenstein { g: 0.0 },
            HenyeyGreenstein { g: 0.3 },
            HenyeyGreenstein { g: 0.9 },
            HenyeyGreenstein { g: -0.5 },
            Schlick { k: 0.0 },
            Schlick { k: 0.8 },
            Schlick { k: -0.4 },
            Rayleigh,
            CornetteShanks { g: 0.0 },
            CornetteShanks { g: 0.8 },
            CornetteShanks { g: 0.9 },
            CornetteShanks { g: -0.5 },
        ]
    }

    /// 2 pi times the integral over [c0, c1] of f(c) p(c) dc, midpoint rule in f64.
    fn integrate(p: &PhaseFunction, c0: f64, c1: f64, n: usize, f: impl Fn(f64) -> f64) -> f64 {
        let h = (c1 - c0) / n as f64;
        let sum: f64 = (0..n)
            .map(|i| {
                let c = c0 + (i as f64 + 0.5) * h;
                f(c) * p.eval(c as f32) as f64
            })
            .sum();
        std::f64::consts::TAU * sum * h
    }

    fn random_unit(rng: &mut Pcg32) -> Vec3 {
        let z = 1.0 - 2.0 * rng.next_f32();
        let phi = 2.0 * PI * rng.next_f32();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new(r * phi.cos(), r * phi.sin(), z)
    }

    #[test]
    fn every_function_integrates_to_one() {
        for p in all_functions() {
            p.validate().unwrap();
            let total = integrate(&p, -1.0, 1.0, 200_000, |_| 1.0);
            assert!((total - 1.0).abs() < 1e-3, "{p:?}: integral {total}");
        }
    }

    #[test]
    fn known_values() {
        let iso = 1.0 / (4.0 * std::f64::consts::PI);
        let hg = PhaseFunction::HenyeyGreenstein { g: 0.5 };
        // (1 - 0.25) / (4 pi (0.5)^3) forward, (0.75) / (4 pi 1.5^3) backward.
        assert!((hg.eval(1.0) as f64 - 6.0 * iso).abs() < 1e-5);
        assert!((hg.eval(-1.0) as f64 - 0.75 / 3.375 * iso).abs() < 1e-6);
        // Forward is forward: a positive g peaks at cos = +1.
        assert!(hg.eval(1.0) > hg.eval(0.0) && hg.eval(0.0) > hg.eval(-1.0));
        let schlick = PhaseFunction::Schlick { k: 0.5 };
        assert!((schlick.eval(1.0) as f64 - 3.0 * iso).abs() < 1e-5);
        assert!((schlick.eval(-1.0) as f64 - 0.75 / 2.25 * iso).abs() < 1e-6);
        let r = PhaseFunction::Rayleigh;
        assert!((r.eval(1.0) as f64 - 6.0 / (16.0 * std::f64::consts::PI)).abs() < 1e-7);
        assert_eq!(r.eval(1.0), r.eval(-1.0));
        assert!((r.eval(0.0) * 2.0 - r.eval(1.0)).abs() < 1e-7);
        for c in [-1.0, -0.3, 0.0, 0.7, 1.0] {
            let cs0 = PhaseFunction::CornetteShanks { g: 0.0 }.eval(c);
            assert!((cs0 - r.eval(c)).abs() < 1e-7, "CS with g = 0 is Rayleigh");
            let hg0 = PhaseFunction::HenyeyGreenstein { g: 0.0 }.eval(c);
            assert!((hg0 as f64 - iso).abs() < 1e-8);
            assert!((PhaseFunction::Schlick { k: 0.0 }.eval(c) as f64 - iso).abs() < 1e-8);
        }
        // The stable denominators give full precision at a sharp peak: g = 0.999 forward is
        // (1 + g) / (4 pi (1 - g)^2).
        let sharp = PhaseFunction::HenyeyGreenstein { g: 0.999 }.eval(1.0) as f64;
        let expect = 1.999 / (1e-6 * 4.0 * std::f64::consts::PI);
        assert!((sharp / expect - 1.0).abs() < 1e-3, "{sharp} vs {expect}");
    }

    #[test]
    fn mean_cosine_matches_numeric_integral() {
        for p in all_functions() {
            let numeric = integrate(&p, -1.0, 1.0, 200_000, |c| c);
            let m = p.mean_cosine() as f64;
            assert!(
                (numeric - m).abs() < 1e-3,
                "{p:?}: {m} vs numeric {numeric}"
            );
        }
        for g in [-0.5f32, 0.2, 0.9] {
            let hg = PhaseFunction::HenyeyGreenstein { g };
            let numeric = integrate(&hg, -1.0, 1.0, 200_000, |c| c);
            assert!(
                (numeric - g as f64).abs() < 1e-3,
                "HG mean cosine {numeric} vs g {g}"
            );
        }
        // The small-k series and the closed form agree where they meet (the slope is 2/3).
        let below = PhaseFunction::Schlick { k: 0.009_999 }.mean_cosine();
        let above = PhaseFunction::Schlick { k: 0.010_001 }.mean_cosine();
        assert!((below - above).abs() < 2e-6 && below > 0.0066 && below < 0.0067);
        assert!((PhaseFunction::Schlick { k: 1e-6 }.mean_cosine() - 2e-6 / 3.0).abs() < 1e-12);
    }

    #[test]
    fn sampling_histogram_matches_eval() {
        const BINS: usize = 32;
        const N: usize = 200_000;
        let incident = Vec3::new(0.3, -0.5, 0.8).normalize();
        for (fi, p) in all_functions().into_iter().enumerate() {
            let mut rng = Pcg32::new(11, fi as u64);
            let mut counts = [0u64; BINS];
            for _ in 0..N {
                let s = p.sample(incident, rng.next_vec2());
                let c = s.direction.dot(incident);
                assert!((s.direction.length() - 1.0).abs() < 1e-5);
                let e = p.eval(c);
                assert!(
                    (s.pdf - e).abs() <= 2e-3 * e + 1e-6,
                    "{p:?}: pdf {} vs eval {e} at cos {c}",
                    s.pdf
                );
                let bin = (((c + 1.0) * 0.5 * BINS as f32) as usize).min(BINS - 1);
                counts[bin] += 1;
            }
            let mut chi2 = 0.0;
            for (b, &count) in counts.iter().enumerate() {
                let c0 = -1.0 + 2.0 * b as f64 / BINS as f64;
                let c1 = c0 + 2.0 / BINS as f64;
                let expected = N as f64 * integrate(&p, c0, c1, 4000, |_| 1.0);
                chi2 += (count as f64 - expected).powi(2) / expected;
            }
            // 31 degrees of freedom: mean 31, standard deviation 7.9.
            assert!(
                chi2 < 31.0 + 6.0 * 7.9,
                "{p:?}: chi-square {chi2}, counts {counts:?}"
            );
        }
    }

    #[test]
    fn sampled_directions_rotate_with_the_incident_direction() {
        const N: usize = 100_000;
        let mut dirs = vec![Vec3::Z, -Vec3::Z, Vec3::X];
        let mut rng = Pcg32::new(5, 5);
        dirs.extend((0..3).map(|_| random_unit(&mut rng)));
        for p in all_functions() {
            let cos2 = integrate(&p, -1.0, 1.0, 100_000, |c| c * c);
            for (di, &d) in dirs.iter().enumerate() {
                let mut rng = Pcg32::new(17, di as u64);
                // Two directions perpendicular to d that are not the sampler's own basis.
                let e1 = d.cross(Vec3::new(0.6, 0.64, 0.48)).normalize();
                let e2 = d.cross(e1);
                let (mut mean, mut m1, mut m2) = (glam::DVec3::ZERO, 0.0f64, 0.0f64);
                for _ in 0..N {
                    let s = p.sample(d, rng.next_vec2()).direction;
                    assert!((s.length() - 1.0).abs() < 1e-5);
                    mean += s.as_dvec3();
                    m1 += (s.dot(e1) as f64).powi(2);
                    m2 += (s.dot(e2) as f64).powi(2);
                }
                mean /= N as f64;
                let expect = d.as_dvec3() * p.mean_cosine() as f64;
                assert!(
                    (mean - expect).length() < 0.01,
                    "{p:?} around {d}: mean {mean} vs {expect}"
                );
                // A uniform azimuth shares the perpendicular energy equally.
                let perp = (1.0 - cos2) / 2.0;
                for m in [m1 / N as f64, m2 / N as f64] {
                    assert!((m - perp).abs() < 0.01, "{p:?} around {d}: {m} vs {perp}");
                }
            }
        }
    }

    #[test]
    fn closed_form_inversions_hit_the_ends() {
        for g in [-0.9f32, -0.5, 0.0, 1e-7, 0.3, 0.9] {
            assert!((sample_hg_cos(g, 0.0) + 1.0).abs() < 1e-5, "g {g}");
            assert!((sample_hg_cos(g, 1.0) - 1.0).abs() < 1e-5, "g {g}");
            // The median of HG: u = 0.5 gives g (3 - g^2) / 2.
            assert!((sample_hg_cos(g, 0.5) - g * (3.0 - g * g) / 2.0).abs() < 1e-6);
        }
        for u in [0.0f32, 0.1, 0.5, 0.77, 1.0] {
            let c = sample_rayleigh_cos(u);
            assert!(
                ((c * c * c + 3.0 * c + 4.0) / 8.0 - u).abs() < 1e-6,
                "u {u}: {c}"
            );
        }
    }

    #[test]
    fn cornette_shanks_sampling_is_deterministic_in_u() {
        let p = PhaseFunction::CornetteShanks { g: 0.7 };
        let u = Vec2::new(0.25, 0.75);
        assert_eq!(p.sample(Vec3::Z, u), p.sample(Vec3::Z, u));
    }

    #[test]
    fn validate_names_the_parameter() {
        use PhaseFunction::*;
        assert!(Isotropic.validate().is_ok() && Rayleigh.validate().is_ok());
        for (p, symbol, name) in [
            (HenyeyGreenstein { g: 1.0 }, "g", "Henyey-Greenstein"),
            (HenyeyGreenstein { g: f32::NAN }, "g", "Henyey-Greenstein"),
            (Schlick { k: -1.5 }, "k", "Schlick"),
            (CornetteShanks { g: f32::INFINITY }, "g", "Cornette-Shanks"),
        ] {
            let e = p.validate().unwrap_err();
            assert!(
                e.contains(name) && e.contains(&format!(" {symbol} = ")),
                "{e}"
            );
        }
        assert!(HenyeyGreenstein { g: -0.999 }.validate().is_ok());
    }
}
