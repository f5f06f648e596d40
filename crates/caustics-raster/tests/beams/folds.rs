//! Beams that fold under a lens-shaped surface whose refracted rays cross above the floor: pixel
//! radiance against the quadrature of the beam model within FOLD_BOUND, coarse and tessellated,
//! with the planes of the folded hulls failing it.

use caustics_core::beam::TessellationPolicy;
use caustics_core::medium::Medium;
use caustics_core::scene::{Light, SurfaceKind};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_raster::BeamSettings;
use glam::{DVec3, Vec4};

use crate::draw::{Mesh, lit_mesh, render, upload};
use crate::{E, SIZE, medium, pixel_ray, sun};

/// A cylindrical lens: one sine wave of 0.3 m amplitude and 3 m wavelength, its crests 15
/// degrees off the z axis. Each crest focuses the sun's light to a line above the floor, so
/// that the beams under it fold there (their rays cross).
fn lens() -> SurfaceKind {
    SurfaceKind::Waves(vec![caustics_core::scene::Wave {
        amplitude: 0.3,
        wavelength: 3.0,
        direction_deg: 15.0,
        phase: 0.0,
        steepness: 0.0,
    }])
}

/// One coarse beam of the model `beam.geom` and `beam.frag` implement, on the CPU in f64:
/// caps at 0.1 % and 99.9 % of each water->hit segment, E_beam = E T min(a_perp,light /
/// a_perp,d(u), MAX_COMPRESSION) with u the fraction along the rays' mean direction d, the
/// light's path (0.001 / 0.998 + u) times the rays' mean length between the caps.
struct ModelBeam {
    a: [DVec3; 3],
    b: [DVec3; 3],
    d: DVec3,
    ca: DVec3,
    along: f64,
    mean_length: f64,
    water_area: f64,
    et: DVec3,
    /// The caps' planes' normals, away from the beam.
    n_top: DVec3,
    n_bottom: DVec3,
    lo: DVec3,
    hi: DVec3,
}

impl ModelBeam {
    fn of(m: &Mesh, tri: &[u32]) -> Option<Self> {
        let Light::Directional {
            direction,
            irradiance,
        } = m.light
        else {
            unreachable!("the lens is lit by the sun")
        };
        let mut a = [DVec3::ZERO; 3];
        let mut b = [DVec3::ZERO; 3];
        let mut w = [DVec3::ZERO; 3];
        let mut t = 0.0;
        for k in 0..3 {
            let i = tri[k] as usize;
            let hit = Vec4::from(m.refracted.positions[i]);
            if hit.w < 0.5 {
                return None;
            }
            w[k] = m.vertices[i].position().as_dvec3();
            let seg = hit.truncate().as_dvec3() - w[k];
            a[k] = w[k] + 0.001 * seg;
            b[k] = w[k] + 0.999 * seg;
            t += m.refracted.vertices[i].transmittance as f64 / 3.0;
        }
        let water_area = 0.5
            * (w[1] - w[0])
                .cross(w[2] - w[0])
                .dot(direction.as_dvec3())
                .abs();
        let d = ((b[0] - a[0]) + (b[1] - a[1]) + (b[2] - a[2])).normalize();
        let ca = (a[0] + a[1] + a[2]) / 3.0;
        let cb = (b[0] + b[1] + b[2]) / 3.0;
        let mut n_top = (a[1] - a[0]).cross(a[2] - a[0]);
        if n_top.dot(cb - ca) > 0.0 {
            n_top = -n_top;
        }
        let mut n_bottom = (b[1] - b[0]).cross(b[2] - b[0]);
        if n_bottom.dot(ca - cb) > 0.0 {
            n_bottom = -n_bottom;
        }
        let corners = a.iter().chain(&b);
        Some(Self {
            a,
            b,
            d,
            ca,
            along: (cb - ca).dot(d),
            mean_length: (0..3).map(|k| (b[k] - a[k]).length()).sum::<f64>() / 3.0,
            water_area,
            et: irradiance.as_dvec3() * t,
            n_top,
            n_bottom,
            lo: corners.clone().fold(DVec3::INFINITY, |l, &c| l.min(c)),
            hi: corners.fold(DVec3::NEG_INFINITY, |h, &c| h.max(c)),
        })
    }

    /// Whether x lies in the beam: between the caps' planes and inside the triangle where
    /// the three rays cross the plane through x normal to d (either way round, so a beam
    /// past its focus, whose triangle has turned over, is one volume without pieces).
    fn contains(&self, x: DVec3) -> bool {
        if self.n_top.dot(x - self.a[0]) > 0.0 || self.n_bottom.dot(x - self.b[0]) > 0.0 {
            return false;
        }
        let p = [0, 1, 2].map(|k| {
            let e = self.b[k] - self.a[k];
            self.a[k] + e * (self.d.dot(x - self.a[k]) / self.d.dot(e))
        });
        let s = [0, 1, 2].map(|k| self.d.dot((p[(k + 1) % 3] - x).cross(p[(k + 2) % 3] - x)));
        s.iter().all(|&s| s >= 0.0) || s.iter().all(|&s| s <= 0.0)
    }

    /// The in-scattered radiance per unit length at x = eye + v t.
    fn integrand(&self, x: DVec3, t: f64, v: DVec3, med: &Medium) -> DVec3 {
        let u = (self.d.dot(x - self.ca) / self.along).clamp(0.0, 1.0);
        let s = [0, 1, 2].map(|k| self.a[k].lerp(self.b[k], u));
        let section = 0.5 * (s[1] - s[0]).cross(s[2] - s[0]).dot(self.d).abs();
        let cap = caustics_raster::beam_gather::MAX_COMPRESSION as f64;
        let ratio = if section * cap > self.water_area {
            self.water_area / section
        } else {
            cap
        };
        let l_light = (0.001 / 0.998 + u) * self.mean_length;
        let (ss, st) = (med.scattering.as_dvec3(), med.extinction().as_dvec3());
        let phase = med.phase.eval(self.d.dot(-v) as f32) as f64;
        ss * phase * self.et * ratio * (-st * (l_light + t)).exp()
    }
}

/// The single-scattering integral of the beam model along pixel (x, y)'s eye ray: every beam
/// whose corners' box the ray crosses, by the midpoint rule on steps of at most 1 mm
/// (membership tested per step, so each beam edge crossed errs by at most half a step over
/// chords of tens of centimetres).
fn model_reference(beams: &[ModelBeam], x: u32, y: u32, med: &Medium) -> DVec3 {
    let (o, v) = pixel_ray(x, y);
    let mut sum = DVec3::ZERO;
    for beam in beams {
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for k in 0..3 {
            let (a, b) = ((beam.lo[k] - o[k]) / v[k], (beam.hi[k] - o[k]) / v[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        if t1 <= t0 {
            continue;
        }
        let steps = ((t1 - t0) / 1e-3).ceil().max(1.0);
        let h = (t1 - t0) / steps;
        for i in 0..steps as u32 {
            let t = t0 + (i as f64 + 0.5) * h;
            let p = o + v * t;
            if beam.contains(p) {
                sum += beam.integrand(p, t, v, med) * h;
            }
        }
    }
    sum
}

/// Relative agreement required of the focusing beams with their model's quadrature, per
/// pixel. The GPU evaluates the same model (the chord through the swept volume, exactly, by
/// the roots of its edge tests) with the midpoint rule on at most `MAX_CHORD_STEPS` steps
/// per interval and in f32; the quadrature's 1 mm steps err by less than 0.1 % over
/// chords of tens of centimetres. Measured 0.19 % (0.23 % with the default tessellation,
/// whose sub-beams have their own directions); 1 % leaves room for other drivers' rounding.
const FOLD_BOUND: f64 = 0.01;

/// Beams that fold: under the lens's crests the refracted rays cross above the floor, so a
/// third of the beams' cross-sections turn over on the way down (`BeamSections::folds`). The
/// pass must add the single-scattering integral of the beam model (`ModelBeam`: the volume
/// swept by the cross-section, whichever way round, the compression ratio capped at
/// `MAX_COMPRESSION`) within FOLD_BOUND per pixel, for the coarse beams and the tessellated
/// ones; the eye ray clipped by the planes of the folded hulls (`folded_hulls`, the pass
/// before) loses the light past the foci and must fail it. Every folding beam's hull is
/// not convex, so it is drawn as a box.
#[test]
fn focusing_beams_keep_the_light_past_their_foci() {
    let ctx = validated_context();
    let hg = medium(0.8);
    let light = Light::Directional {
        direction: sun(),
        irradiance: E,
    };
    let m = lit_mesh(lens(), light, 97);
    let b = upload(&ctx, &m);
    let beams: Vec<ModelBeam> = m
        .indices
        .chunks(3)
        .filter_map(|tri| ModelBeam::of(&m, tri))
        .collect();
    let folding = beams
        .iter()
        .filter(|beam| {
            let (a, b) = (beam.a.map(|v| v.as_vec3()), beam.b.map(|v| v.as_vec3()));
            !caustics_core::beam::BeamSections::of(a, b)
                .folds()
                .is_empty()
        })
        .count();
    eprintln!("{} beams, {folding} of them fold", beams.len());
    assert!(folding > beams.len() / 4, "too few beams fold to test them");

    // The coarse beams, as the model has them.
    let settings = BeamSettings {
        policy: TessellationPolicy::new(1),
        ..BeamSettings::new(SIZE, SIZE)
    };
    let (image, counters) = render(&ctx, &m, &b, &settings, &hg);
    let folded = BeamSettings {
        folded_hulls: true,
        ..settings
    };
    let (image_folded, counters_folded) = render(&ctx, &m, &b, &folded, &hg);
    let (image_tessellated, counters_tessellated) =
        render(&ctx, &m, &b, &BeamSettings::new(SIZE, SIZE), &hg);
    eprintln!(
        "counters: coarse {counters:?}, folded hulls {counters_folded:?}, tessellated \
         {counters_tessellated:?}"
    );
    assert_eq!(counters[1] as usize, beams.len());
    assert!(
        (counters[2] as f64 - folding as f64).abs() <= 0.01 * folding as f64,
        "{} beams drawn as boxes, {folding} fold",
        counters[2]
    );
    assert_eq!(counters_folded[2], 0);

    let (mut worst, mut worst_folded, mut worst_tessellated) = (0.0f64, 0.0f64, 0.0f64);
    let (mut sum, mut sum_gpu, mut sum_folded, mut sum_tessellated) = (0.0, 0.0, 0.0, 0.0);
    for y in (1..SIZE).step_by(3) {
        for x in (1..SIZE).step_by(3) {
            let want = model_reference(&beams, x, y, &hg).x;
            let at = |img: &[[f32; 4]]| img[(x + SIZE * y) as usize][0] as f64;
            let (got, got_folded, got_tessellated) =
                (at(&image), at(&image_folded), at(&image_tessellated));
            assert!(want > 0.0, "pixel ({x}, {y}) sees no beam");
            let rel = |g: f64| (g - want).abs() / want;
            worst = worst.max(rel(got));
            worst_folded = worst_folded.max(rel(got_folded));
            worst_tessellated = worst_tessellated.max(rel(got_tessellated));
            sum += want;
            sum_gpu += got;
            sum_folded += got_folded;
            sum_tessellated += got_tessellated;
        }
    }
    eprintln!(
        "worst relative error per pixel: {worst:.4}, tessellated {worst_tessellated:.4}, \
         folded hulls {worst_folded:.4}; sum over the model's: {:.4}, tessellated {:.4}, \
         folded hulls {:.4}",
        sum_gpu / sum,
        sum_tessellated / sum,
        sum_folded / sum
    );
    assert!(
        worst < FOLD_BOUND,
        "focusing beams off by {worst} (bound {FOLD_BOUND})"
    );
    assert!(
        worst_tessellated < FOLD_BOUND,
        "tessellated focusing beams off by {worst_tessellated} (bound {FOLD_BOUND})"
    );
    assert!(
        worst_folded > 3.0 * FOLD_BOUND,
        "the folded hulls went unnoticed ({worst_folded})"
    );
    drop(b);
    assert_clean(ctx);
}
