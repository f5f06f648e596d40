//! Reflection, refraction with total internal reflection, and dielectric Fresnel.
//!
//! Inputs: unit propagation directions (the way the light travels), unit surface normals on
//! either side of the interface, and indices of refraction (IOR) as positive finite numbers,
//! one per side or one per RGB channel for chromatic dispersion. Outputs: unit reflected and
//! refracted directions (or a total-internal-reflection flag) and unpolarised Fresnel
//! reflectances in [0, 1]. The transmittance of an interface is `1 - R`; radiance crossing it
//! is additionally scaled by `(n_t / n_i)^2`, which callers apply where they need radiance
//! rather than flux.
//!
//! These formulas are the reference for the GPU refraction shaders (`refract.rgen` and
//! friends), so every one is tested against Snell's law and hand-computed values for water.

use glam::Vec3;

/// The outcome of refracting a direction at a dielectric interface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Refraction {
    /// The unit transmitted propagation direction.
    Refracted(Vec3),
    /// No transmitted ray exists: the light is reflected completely (use [`reflect`]).
    TotalInternalReflection,
}

impl Refraction {
    /// The refracted direction, or `None` under total internal reflection.
    pub fn direction(self) -> Option<Vec3> {
        match self {
            Refraction::Refracted(d) => Some(d),
            Refraction::TotalInternalReflection => None,
        }
    }
}

/// Mirror reflection of the unit propagation direction `incident` about the unit `normal`.
///
/// The normal may face either way: reflection about `n` and `-n` is the same. The result is
/// unit up to rounding and travels away from the surface on the incident side.
pub fn reflect(incident: Vec3, normal: Vec3) -> Vec3 {
    incident - 2.0 * incident.dot(normal) * normal
}

/// Refraction of the unit propagation direction `incident` by vector Snell's law.
///
/// `normal` is the unit surface normal on either side; it is turned internally to face the
/// incident side. `n_i` is the IOR of the medium the light comes from and `n_t` that of the
/// medium it enters. Beyond the critical angle (only possible when `n_i > n_t`) the result is
/// [`Refraction::TotalInternalReflection`]; it is never clamped to a grazing ray, because a
/// clamped ray would carry light that physically stays on the incident side. At exactly the
/// critical angle the transmitted ray is grazing (tangent to the surface).
///
/// Both IORs must be positive and finite; the scene loader checks this.
pub fn refract(incident: Vec3, normal: Vec3, n_i: f32, n_t: f32) -> Refraction {
    // Orient the normal against the incident direction so that cos_i >= 0.
    let n = if incident.dot(normal) > 0.0 {
        -normal
    } else {
        normal
    };
    let cos_i = (-incident.dot(n)).clamp(0.0, 1.0);
    let eta = n_i / n_t;
    let sin2_i = ((1.0 - cos_i) * (1.0 + cos_i)).max(0.0);
    let sin2_t = eta * eta * sin2_i;
    if sin2_t > 1.0 {
        return Refraction::TotalInternalReflection;
    }
    let cos_t = (1.0 - sin2_t).max(0.0).sqrt();
    let t = eta * incident + (eta * cos_i - cos_t) * n;
    Refraction::Refracted(t.normalize_or(incident))
}

/// The s- and p-polarised dielectric Fresnel reflectances `(R_s, R_p)`.
///
/// `cos_theta_i` is the cosine of the incident angle (its absolute value is used, and it is
/// clamped to [0, 1]). Under total internal reflection both are 1. Equal IORs give 0: there
/// is no interface. At grazing incidence both tend to 1 without any division by zero, since
/// the only case where both Fresnel denominators vanish (cos_i = cos_t = 0) is caught as total
/// reflection or as equal IORs first.
pub fn fresnel_dielectric_sp(cos_theta_i: f32, n_i: f32, n_t: f32) -> (f32, f32) {
    if n_i == n_t {
        return (0.0, 0.0);
    }
    let cos_i = cos_theta_i.abs().min(1.0);
    let eta = n_i / n_t;
    let sin2_t = eta * eta * ((1.0 - cos_i) * (1.0 + cos_i)).max(0.0);
    if sin2_t >= 1.0 {
        return (1.0, 1.0);
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let rs = (n_i * cos_i - n_t * cos_t) / (n_i * cos_i + n_t * cos_t);
    let rp = (n_t * cos_i - n_i * cos_t) / (n_t * cos_i + n_i * cos_t);
    ((rs * rs).min(1.0), (rp * rp).min(1.0))
}

/// Exact unpolarised dielectric Fresnel reflectance, the mean of the s and p reflectances.
///
/// `cos_theta_i` is |cos| of the incident angle, `n_i` the IOR on the incident side and
/// `n_t` on the transmitted side. Returns 1 under total internal reflection; the
/// transmitted fraction of the flux is `1 - R`. Sunlight is unpolarised, which is why the
/// average is the right quantity for the caustics map.
pub fn fresnel_dielectric(cos_theta_i: f32, n_i: f32, n_t: f32) -> f32 {
    let (rs, rp) = fresnel_dielectric_sp(cos_theta_i, n_i, n_t);
    0.5 * (rs + rp)
}

/// Per-channel Fresnel reflectance for chromatic dispersion: channel c uses `n_i[c]` and
/// `n_t[c]`.
pub fn fresnel_dielectric_rgb(cos_theta_i: f32, n_i: Vec3, n_t: Vec3) -> Vec3 {
    Vec3::new(
        fresnel_dielectric(cos_theta_i, n_i.x, n_t.x),
        fresnel_dielectric(cos_theta_i, n_i.y, n_t.y),
        fresnel_dielectric(cos_theta_i, n_i.z, n_t.z),
    )
}

/// Per-channel refraction for chromatic dispersion: element c refracts with `n_i[c]` and
/// `n_t[c]`. Channels may differ in whether they are totally reflected.
pub fn refract_rgb(incident: Vec3, normal: Vec3, n_i: Vec3, n_t: Vec3) -> [Refraction; 3] {
    [
        refract(incident, normal, n_i.x, n_t.x),
        refract(incident, normal, n_i.y, n_t.y),
        refract(incident, normal, n_i.z, n_t.z),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Pcg32;

    const WATER: f32 = 1.33;

    fn random_unit(rng: &mut Pcg32) -> Vec3 {
        let z = 1.0 - 2.0 * rng.next_f64();
        let phi = std::f64::consts::TAU * rng.next_f64();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32)
    }

    /// A unit direction making angle `theta` with `-normal` (travelling into the surface),
    /// in the x-z plane, for the normal +z.
    fn dir_at(theta: f32) -> Vec3 {
        Vec3::new(theta.sin(), 0.0, -theta.cos())
    }

    #[test]
    fn reflection_mirrors_the_normal_component() {
        let d = Vec3::new(1.0, 0.0, -1.0).normalize();
        let r = reflect(d, Vec3::Z);
        assert!((r - Vec3::new(1.0, 0.0, 1.0).normalize()).length() < 1e-6);
        assert_eq!(reflect(d, -Vec3::Z), r);
        let mut rng = Pcg32::new(1, 1);
        for _ in 0..1000 {
            let d = random_unit(&mut rng);
            let n = random_unit(&mut rng);
            let r = reflect(d, n);
            assert!((r.length() - 1.0).abs() < 1e-5);
            assert!((r.dot(n) + d.dot(n)).abs() < 1e-5, "normal component flips");
            assert!(((r - r.dot(n) * n) - (d - d.dot(n) * n)).length() < 1e-5);
        }
    }

    #[test]
    fn snell_law_and_coplanarity_over_random_directions() {
        let mut rng = Pcg32::new(2, 7);
        let pairs = [
            (1.0, WATER),
            (WATER, 1.0),
            (1.0, 1.5),
            (1.5, 1.33),
            (1.2, 1.2),
        ];
        let mut refracted = 0;
        for _ in 0..4000 {
            let d = random_unit(&mut rng);
            let n = random_unit(&mut rng);
            let (n_i, n_t) = pairs[(rng.next_u32() % pairs.len() as u32) as usize];
            let sin_i = d.cross(n).length();
            match refract(d, n, n_i, n_t) {
                Refraction::Refracted(t) => {
                    refracted += 1;
                    assert!((t.length() - 1.0).abs() < 1e-5);
                    let sin_t = t.cross(n).length();
                    assert!(
                        (n_i * sin_i - n_t * sin_t).abs() < 2e-5,
                        "Snell: {n_i} {sin_i} vs {n_t} {sin_t}"
                    );
                    // Coplanar with incident and normal.
                    assert!(t.dot(d.cross(n)).abs() < 1e-4);
                    // Continues through the surface: same side of the normal as d.
                    assert!(t.dot(n) * d.dot(n) >= -1e-6);
                    // The tangential component keeps its direction.
                    let tan_d = d - d.dot(n) * n;
                    let tan_t = t - t.dot(n) * n;
                    assert!(tan_d.dot(tan_t) >= -1e-6);
                }
                Refraction::TotalInternalReflection => {
                    assert!(n_i > n_t && n_i * sin_i > n_t * 0.999, "spurious TIR");
                }
            }
        }
        assert!(refracted > 3000);
    }

    #[test]
    fn normal_on_either_side_gives_the_same_result() {
        let mut rng = Pcg32::new(3, 1);
        for _ in 0..1000 {
            let d = random_unit(&mut rng);
            let n = random_unit(&mut rng);
            assert_eq!(refract(d, n, 1.0, WATER), refract(d, -n, 1.0, WATER));
            assert_eq!(refract(d, n, WATER, 1.0), refract(d, -n, WATER, 1.0));
        }
    }

    #[test]
    fn known_refraction_into_water() {
        // 45 degrees into water: sin_t = sin(45)/1.33 = 0.531659.
        let t = refract(dir_at(std::f32::consts::FRAC_PI_4), Vec3::Z, 1.0, WATER)
            .direction()
            .unwrap();
        assert!((t.x - 0.531_659).abs() < 1e-5, "{t}");
        assert!((t.z + 0.846_958).abs() < 1e-5, "{t}");
        // Normal incidence goes straight through; equal IORs do not bend at all.
        assert!(
            (refract(-Vec3::Z, Vec3::Z, 1.0, WATER).direction().unwrap() + Vec3::Z).length() < 1e-6
        );
        let d = Vec3::new(0.3, -0.4, 0.5).normalize();
        let n = Vec3::new(0.1, 0.9, -0.2).normalize();
        assert!((refract(d, n, 1.4, 1.4).direction().unwrap() - d).length() < 1e-6);
    }

    #[test]
    fn total_internal_reflection_exactly_beyond_the_critical_angle() {
        let critical = (1.0f64 / WATER as f64).asin();
        for (eps, expect_tir) in [(-1e-3, false), (-1e-5, false), (1e-5, true), (1e-3, true)] {
            let theta = (critical + eps) as f32;
            let r = refract(dir_at(theta), Vec3::Z, WATER, 1.0);
            assert_eq!(
                matches!(r, Refraction::TotalInternalReflection),
                expect_tir,
                "theta {theta} critical {critical}: {r:?}"
            );
            if let Refraction::Refracted(t) = r {
                // Just below the critical angle the transmitted ray is nearly grazing.
                assert!(t.z.abs() < 0.1 && t.x > 0.99);
            }
            let f = fresnel_dielectric(theta.cos(), WATER, 1.0);
            if expect_tir {
                assert_eq!(f, 1.0);
            } else {
                assert!(f < 1.0);
            }
        }
        // Going into the denser medium never reflects totally, even at grazing.
        assert!(
            refract(
                dir_at(std::f32::consts::FRAC_PI_2 - 1e-4),
                Vec3::Z,
                1.0,
                WATER
            )
            .direction()
            .is_some()
        );
    }

    #[test]
    fn fresnel_normal_incidence_and_grazing() {
        for (n1, n2) in [(1.0f32, WATER), (WATER, 1.0), (1.0, 1.5), (1.5, 1.33)] {
            let expect = ((n1 - n2) / (n1 + n2)).powi(2);
            let f = fresnel_dielectric(1.0, n1, n2);
            assert!((f - expect).abs() < 1e-6, "{n1}->{n2}: {f} vs {expect}");
            let (rs, rp) = fresnel_dielectric_sp(1.0, n1, n2);
            assert!((rs - rp).abs() < 1e-6, "s and p agree at normal incidence");
        }
        // Grazing: the limit is 1, reached smoothly from below, and cos = 0 itself is finite.
        assert_eq!(fresnel_dielectric(0.0, 1.0, WATER), 1.0);
        let near = fresnel_dielectric(1e-4, 1.0, WATER);
        assert!(near > 0.999 && near <= 1.0, "{near}");
        // Monotone non-decreasing towards grazing from air into water.
        let mut prev = 0.0;
        for i in 0..=1000 {
            let c = 1.0 - i as f32 / 1000.0;
            let f = fresnel_dielectric(c, 1.0, WATER);
            assert!(
                f.is_finite() && f >= prev - 1e-6,
                "at cos {c}: {f} < {prev}"
            );
            prev = f;
        }
        assert_eq!(fresnel_dielectric(0.3, 1.33, 1.33), 0.0);
    }

    #[test]
    fn fresnel_brewster_angle_kills_p_polarisation() {
        for (n1, n2) in [(1.0f32, WATER), (WATER, 1.0), (1.0, 1.5)] {
            let brewster = (n2 / n1).atan();
            let (rs, rp) = fresnel_dielectric_sp(brewster.cos(), n1, n2);
            assert!(rp < 1e-8, "{n1}->{n2}: Rp {rp}");
            assert!(rs > 0.01, "s stays reflective: {rs}");
            // Away from Brewster, p reflects.
            let (_, rp_off) = fresnel_dielectric_sp((brewster - 0.2).cos(), n1, n2);
            assert!(rp_off > 1e-4);
        }
    }

    #[test]
    fn fresnel_reciprocity() {
        let mut rng = Pcg32::new(4, 2);
        for _ in 0..2000 {
            // Near grazing on one side the other side is near its critical angle, where R
            // has a square-root singularity in cos; stay where the comparison is well
            // conditioned in f32 and compute the transmitted cosine in f64.
            let cos_i = 0.02 + 0.98 * rng.next_f32();
            let (n1, n2) = (1.0 + rng.next_f32(), 1.0 + rng.next_f32());
            let c = cos_i as f64;
            let sin_t = n1 as f64 / n2 as f64 * (1.0 - c * c).sqrt();
            if sin_t >= 0.999 {
                continue;
            }
            let cos_t = (1.0 - sin_t * sin_t).sqrt() as f32;
            let a = fresnel_dielectric(cos_i, n1, n2);
            let b = fresnel_dielectric(cos_t, n2, n1);
            assert!((a - b).abs() < 2e-4, "{n1}->{n2} cos {cos_i}: {a} vs {b}");
        }
    }

    #[test]
    fn fresnel_water_hand_computed_values() {
        // (angle in degrees, n_i, n_t, R_s, R_p, R) from the Fresnel equations, evaluated by
        // hand (see the 45-degree case: cos_t = 0.846958, r_s = -0.228707, r_p = 0.052306).
        let cases = [
            (
                45.0f32,
                1.0,
                WATER,
                0.052_306_77,
                0.002_736_00,
                0.027_521_38,
            ),
            (60.0, 1.0, WATER, 0.113_897_9, 0.004_353_30, 0.059_125_6),
            (80.0, 1.0, WATER, 0.455_190_3, 0.238_641_9, 0.346_916_1),
            (30.0, WATER, 1.0, 0.045_493_94, 0.004_685_79, 0.025_089_87),
            (45.0, WATER, 1.0, 0.219_981_5, 0.048_391_88, 0.134_186_7),
        ];
        for (deg, n1, n2, rs_e, rp_e, r_e) in cases {
            let c = deg.to_radians().cos();
            let (rs, rp) = fresnel_dielectric_sp(c, n1, n2);
            let r = fresnel_dielectric(c, n1, n2);
            assert!(
                (rs - rs_e).abs() < 2e-6,
                "{deg} {n1}->{n2}: Rs {rs} vs {rs_e}"
            );
            assert!(
                (rp - rp_e).abs() < 2e-6,
                "{deg} {n1}->{n2}: Rp {rp} vs {rp_e}"
            );
            assert!((r - r_e).abs() < 2e-6, "{deg} {n1}->{n2}: R {r} vs {r_e}");
        }
        // Water-to-air critical angle 48.7535 degrees.
        assert_eq!(
            fresnel_dielectric(48.76f32.to_radians().cos(), WATER, 1.0),
            1.0
        );
        assert!(fresnel_dielectric(48.74f32.to_radians().cos(), WATER, 1.0) < 1.0);
    }

    #[test]
    fn rgb_helpers_match_per_channel_calls() {
        let n_t = Vec3::new(1.331, 1.336, 1.343);
        let f = fresnel_dielectric_rgb(0.4, Vec3::ONE, n_t);
        for c in 0..3 {
            assert_eq!(f[c], fresnel_dielectric(0.4, 1.0, n_t[c]));
        }
        // Dispersion: blue (higher IOR) reflects more and bends more.
        assert!(f.z > f.x);
        let d = dir_at(1.0);
        let ts = refract_rgb(d, Vec3::Z, Vec3::ONE, n_t);
        let bend = |r: Refraction| r.direction().unwrap().x;
        assert!(bend(ts[2]) < bend(ts[1]) && bend(ts[1]) < bend(ts[0]));
        // From below, one channel can be totally reflected while another is not.
        let n_i = Vec3::new(1.30, 1.33, 1.36);
        let theta = (1.0f32 / 1.33).asin() + 0.001;
        let ts = refract_rgb(dir_at(theta), Vec3::Z, n_i, Vec3::ONE);
        assert!(ts[0].direction().is_some());
        assert_eq!(ts[1], Refraction::TotalInternalReflection);
        assert_eq!(ts[2], Refraction::TotalInternalReflection);
    }
}
