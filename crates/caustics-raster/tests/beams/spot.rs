//! Beams under a spot 6 m above the water: pixel radiance against the point source's
//! single-scattering integral within SPOT_BOUND, the sun's model failing it, cone culling, and
//! the per-triangle beam irradiance model against the point source's.

use caustics_core::beam::projected_area;
use caustics_core::medium::Medium;
use caustics_core::optics::fresnel_dielectric;
use caustics_core::scene::{Light, SurfaceKind};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_raster::BeamSettings;
use glam::{DVec3, Vec2, Vec3, Vec4};

use crate::draw::{Mesh, lit_mesh, render, upload};
use crate::{FLOOR_Y, IOR, PIXELS, SIZE, medium, pixel_ray};

/// Relative agreement required of the spot's in-scattering: its cells are small and nothing
/// is seen edge-on (see the test).
const SPOT_BOUND: f64 = 0.01;

const SPOT_Y: f64 = 6.0;
const SPOT_I: Vec3 = Vec3::new(40.0, 30.0, 20.0);

fn spot(cone_angle_deg: f32) -> Light {
    Light::Spot {
        position: Vec3::new(0.0, SPOT_Y as f32, 0.0),
        direction: -Vec3::Y,
        cone_angle_deg,
        intensity: SPOT_I,
    }
}

/// The flat-water path of the spot's light to a point at `depth` under the water and `rho`
/// from the spot's axis: (theta_i, theta_t, drho/dtheta_i), theta_i by bisection on
/// `rho = h tan(theta_i) + D tan(theta_t)`.
fn spot_path(rho: f64, depth: f64) -> (f64, f64, f64) {
    let n = IOR as f64;
    let rho_of = |ti: f64| SPOT_Y * ti.tan() + depth * ((ti.sin() / n).asin()).tan();
    let (mut lo, mut hi) = (0.0f64, 1.55f64);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if rho_of(mid) < rho {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let ti = 0.5 * (lo + hi);
    let tt = (ti.sin() / n).asin();
    let drho = SPOT_Y / ti.cos().powi(2) + depth * ti.cos() / (n * tt.cos().powi(3));
    (ti, tt, drho)
}

/// The single-scattering integral along pixel (x, y)'s eye ray under the spot, through flat
/// water, by the midpoint rule on 40 000 steps. At a point P at depth D and horizontal
/// distance rho from the spot's axis, the light arrived through the water point at
/// `h tan(theta_i)` from the axis, with theta_i solving `rho = h tan(theta_i) + D tan(theta_t)`
/// (bisection). The spot's flux `I T sin(theta_i) dtheta_i dphi` crosses the horizontal area
/// `rho drho dphi`, i.e. `cos(theta_t)` times that perpendicular to the ray, so
/// `E_perp = I T sin(theta_i) / (rho cos(theta_t) drho/dtheta_i)` with
/// `drho/dtheta_i = h / cos^2(theta_i) + D cos(theta_i) / (n cos^3(theta_t))`; the light's path
/// in the water is `D / cos(theta_t)`. The whole water square lies inside the cone, so its
/// edges bound the lit volume.
fn spot_reference(x: u32, y: u32, med: &Medium) -> DVec3 {
    let (o, v) = pixel_ray(x, y);
    let (ss, st) = (med.scattering.as_dvec3(), med.extinction().as_dvec3());
    let (steps, len) = (40_000, 60.0);
    let ds = len / steps as f64;
    let mut sum = DVec3::ZERO;
    for i in 0..steps {
        let s = (i as f64 + 0.5) * ds;
        let p = o + v * s;
        if p.y > 0.0 || p.y < FLOOR_Y as f64 {
            continue;
        }
        let depth = -p.y;
        let rho = (p.x * p.x + p.z * p.z).sqrt();
        let (ti, tt, drho) = spot_path(rho, depth);
        let radial = if rho > 0.0 {
            DVec3::new(p.x / rho, 0.0, p.z / rho)
        } else {
            DVec3::X
        };
        let w = radial * (SPOT_Y * ti.tan());
        if w.x.abs() > 10.0 || w.z.abs() > 10.0 {
            continue;
        }
        let geometry = if rho > 1e-9 {
            ti.sin() / (rho * drho)
        } else {
            1.0 / (drho * drho)
        } / tt.cos();
        let t = 1.0 - fresnel_dielectric(ti.cos() as f32, 1.0, IOR) as f64;
        let d = radial * tt.sin() - DVec3::Y * tt.cos();
        let phase = med.phase.eval((d.dot(-v)) as f32) as f64;
        let ext = (-st * (depth / tt.cos() + s)).exp();
        sum += ss * phase * SPOT_I.as_dvec3() * t * geometry * ext * ds;
    }
    sum
}

/// Beams under a spot light against the point source's single-scattering integral: the beam
/// irradiance `I / r^2` per triangle, its light-perpendicular area toward the spot and step 1's
/// rays from the spot's position (caustics_core::beam's compression ratio for a spot) must
/// reproduce it. The sun's model for the same beams (one direction, E = I / h^2 everywhere)
/// fails the bound, and a narrow cone culls the beams outside it.
#[test]
fn spot_in_scattering_matches_the_point_source_integral() {
    let ctx = validated_context();
    let hg = medium(0.8);
    // Every water triangle inside the 75-degree cone (the square's corners are 67 degrees
    // off the axis); 128^2 vertices, cells of 0.16 m, so that no pixel's eye ray runs along
    // a row of shared faces.
    let m = lit_mesh(SurfaceKind::Flat, spot(75.0), 128);
    let b = upload(&ctx, &m);
    let settings = BeamSettings::new(SIZE, SIZE);
    let (image, counters) = render(&ctx, &m, &b, &settings, &hg);
    let mut worst = 0.0f64;
    for (x, y) in PIXELS {
        let got = image[(x + SIZE * y) as usize];
        let want = spot_reference(x, y, &hg);
        for c in 0..3 {
            let rel = (got[c] as f64 - want[c]).abs() / want[c];
            eprintln!(
                "spot pixel ({x}, {y}) channel {c}: gpu {} reference {} rel {rel:.4}",
                got[c], want[c]
            );
            worst = worst.max(rel);
        }
    }
    // The beam irradiance model agrees with the point source to 1e-3 (the test below); the
    // midpoint rule over chords of a few cm adds far less. Under a point light the refracted
    // rays of a diagonal edge's two corners are not coplanar (their back-extensions cross the
    // axis at different heights), so the side quads twist by about 1.5 % of their width
    // whatever the cell size: clipped against the convex split's triangles, both beams sharing
    // a quad bulged into each other and this test measured 2.3-3.7 % too much light; clipped
    // against the quad's shared plane (beam.frag) it measures 0.03 %. SPOT_BOUND is 1 %.
    assert!(
        worst < SPOT_BOUND,
        "spot in-scattering off by {worst} (bound {SPOT_BOUND})"
    );

    // The same beams lit by the sun's model: straight down with the spot's on-axis E.
    let as_sun = Mesh {
        light: Light::Directional {
            direction: -Vec3::Y,
            irradiance: SPOT_I / (SPOT_Y * SPOT_Y) as f32,
        },
        ..lit_mesh(SurfaceKind::Flat, spot(75.0), 128)
    };
    let (image_sun, _) = render(&ctx, &as_sun, &b, &settings, &hg);
    let sun_err = PIXELS
        .iter()
        .map(|&(x, y)| {
            let got = image_sun[(x + SIZE * y) as usize][0] as f64;
            let want = spot_reference(x, y, &hg).x;
            (got - want).abs() / want
        })
        .fold(0.0, f64::max);
    eprintln!("the sun's model for the spot's beams: off by {sun_err:.4}");
    assert!(
        sun_err > 3.0 * SPOT_BOUND,
        "the sun's model went unnoticed ({sun_err})"
    );

    // A 10-degree cone lights only the triangles within 1.06 m of the axis.
    let narrow = lit_mesh(SurfaceKind::Flat, spot(10.0), 128);
    let nb = upload(&ctx, &narrow);
    let (image_narrow, counters_narrow) = render(&ctx, &narrow, &nb, &settings, &hg);
    eprintln!("hulls: 75-degree cone {counters:?}, 10-degree cone {counters_narrow:?}");
    assert_eq!(
        counters[1], counters[0],
        "every triangle is inside the wide cone"
    );
    assert!(
        counters_narrow[1] * 20 < counters[1],
        "the narrow cone culls the triangles outside it"
    );
    let (x, y) = (16, 16);
    let wide = image[(x + SIZE * y) as usize][0];
    let thin = image_narrow[(x + SIZE * y) as usize][0];
    assert!(thin > 0.0 && thin < 0.5 * wide, "{thin} vs {wide}");
    drop((b, nb));
    assert_clean(ctx);
}

/// The spot beam model of `beam.geom` and `beam.frag` on the CPU, per water triangle:
/// `E_beam = (I / r^2) * projected_area(water, l) / section` (caustics_core::beam's
/// light-perpendicular area toward the spot, at the triangle's centroid, over the beam's
/// cross-section perpendicular to its mean ray at 2 m depth) against the point source's
/// `E_perp` of `spot_reference` at the section's centroid, for every triangle within 8 m of
/// the axis: within 1e-3 (the centroid rule's (cell / r)^2 term, 7e-4 at 0.16 m and 6 m).
#[test]
fn spot_beam_irradiance_model_matches_the_point_source() {
    let m = lit_mesh(SurfaceKind::Flat, spot(75.0), 128);
    let (mut worst, mut count) = (0.0f64, 0);
    for tri in m.indices.chunks(3) {
        let w = [0, 1, 2].map(|k| m.vertices[tri[k] as usize].position());
        let h = [0, 1, 2].map(|k| Vec4::from(m.refracted.positions[tri[k] as usize]).truncate());
        let c = (w[0] + w[1] + w[2]) / 3.0;
        let l = c - Vec3::new(0.0, SPOT_Y as f32, 0.0);
        if Vec2::new(c.x, c.z).length() > 8.0 {
            continue;
        }
        let depth = 2.0f32;
        let u = depth / -FLOOR_Y;
        let s = [0, 1, 2].map(|k| w[k].lerp(h[k], u));
        let d = ((h[0] - w[0]) + (h[1] - w[1]) + (h[2] - w[2])).normalize();
        let section = 0.5 * (s[1] - s[0]).cross(s[2] - s[0]).dot(d).abs();
        let model = (projected_area(w, l.normalize()) / l.length_squared() / section) as f64;
        let p = (s[0] + s[1] + s[2]) / 3.0;
        let rho = (p.x as f64).hypot(p.z as f64);
        let (ti, tt, drho) = spot_path(rho, depth as f64);
        let exact = ti.sin() / (rho * drho) / tt.cos();
        worst = worst.max((model / exact - 1.0).abs());
        count += 1;
    }
    eprintln!("spot beam irradiance model: worst relative error {worst:.2e} over {count} beams");
    assert!(count > 10_000);
    assert!(worst < 1e-3, "the beam model is off by {worst}");
}
