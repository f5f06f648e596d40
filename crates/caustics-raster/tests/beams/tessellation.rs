//! The geometry shader's triangle count follows the tessellation policy, and the flux through
//! the floor summed over the beams is the flux entering the water (flat and wavy).

use caustics_core::beam::{TessellationPolicy, projected_area, triangle_area};
use caustics_core::optics::fresnel_dielectric;
use caustics_core::scene::SurfaceKind;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_raster::BeamSettings;
use glam::Vec4;

use crate::draw::{mesh, render, upload, wavy};
use crate::{IOR, SIZE, medium, sun};

/// Triangles a triangle patch of integer level n (all levels equal, equal spacing) is cut
/// into: concentric rings of 3n + 3(n - 2) triangles down to a point (n = 2: 6) or a single
/// triangle (n = 1).
fn tessellated_triangles(n: u32) -> u32 {
    match n {
        0 => 0,
        1 => 1,
        2 => 6,
        n => 6 * n - 6 + tessellated_triangles(n - 2),
    }
}

#[test]
fn tessellation_follows_the_policy() {
    let ctx = validated_context();
    let m = mesh(SurfaceKind::Flat);
    let b = upload(&ctx, &m);
    for (max, reference) in [(16, 1.0), (16, 0.2), (16, 0.05), (3, 0.05), (64, 0.002)] {
        let policy = TessellationPolicy::new(max).with_reference_ratio(reference);
        let settings = BeamSettings {
            policy,
            ..BeamSettings::new(SIZE, SIZE)
        };
        let (_, counters) = render(&ctx, &m, &b, &settings, &medium(0.8));
        let want: u32 = m
            .refracted
            .ratios
            .iter()
            .map(|&r| tessellated_triangles(policy.factor(r)))
            .sum();
        assert_eq!(counters[0], want, "max {max}, reference ratio {reference}");
        // Every tessellated triangle gets a hull, except (at level 20, lavapipe) about 0.1 %
        // that are degenerate in f32 (zero light-perpendicular area) and carry no flux.
        assert!(counters[1] <= counters[0]);
        if max <= 16 {
            assert_eq!(counters[1], want, "max {max}, reference ratio {reference}");
        } else {
            assert!(counters[1] as f64 >= 0.99 * want as f64, "{counters:?}");
        }
        // Flat water under the sun: every beam is a prism, drawn as its hull.
        assert_eq!(counters[2], 0, "max {max}, reference ratio {reference}");
    }
    // A threshold above every ratio culls everything.
    let settings = BeamSettings {
        threshold: 10.0,
        ..BeamSettings::new(SIZE, SIZE)
    };
    let (image, counters) = render(&ctx, &m, &b, &settings, &medium(0.8));
    assert_eq!(counters, [0, 0, 0]);
    assert!(image.iter().all(|p| p[0] == 0.0));
    drop(b);
    assert_clean(ctx);
}

/// Flux through the floor summed over beams, E * T * r * a(refracted triangle), equals the
/// flux entering the water, E * T * a_perp(water triangle), summed (within 1 %), for flat
/// water (where it is also E * T * A * cos(theta_i)) and for a focusing wavy surface.
#[test]
fn beam_flux_is_conserved() {
    for surface in [SurfaceKind::Flat, wavy()] {
        let m = mesh(surface);
        let (mut through_floor, mut entering) = (0.0f64, 0.0f64);
        for (t, tri) in m.indices.chunks(3).enumerate() {
            let w = [0, 1, 2].map(|k| m.vertices[tri[k] as usize].position());
            let h =
                [0, 1, 2].map(|k| Vec4::from(m.refracted.positions[tri[k] as usize]).truncate());
            let tr = tri
                .iter()
                .map(|&i| m.refracted.vertices[i as usize].transmittance as f64)
                .sum::<f64>()
                / 3.0;
            through_floor += tr * m.refracted.ratios[t] as f64 * triangle_area(h) as f64;
            entering += tr * projected_area(w, sun()) as f64;
        }
        let rel = (through_floor - entering).abs() / entering;
        assert!(rel < 0.01, "flux through the floor off by {rel}");
    }
    let m = mesh(SurfaceKind::Flat);
    let t = 1.0 - fresnel_dielectric(-sun().y, 1.0, IOR) as f64;
    let expect = t * 400.0 * (-sun().y) as f64;
    let mut got = 0.0;
    for (k, tri) in m.indices.chunks(3).enumerate() {
        let h = [0, 1, 2].map(|k| Vec4::from(m.refracted.positions[tri[k] as usize]).truncate());
        got += t * m.refracted.ratios[k] as f64 * triangle_area(h) as f64;
    }
    assert!((got - expect).abs() / expect < 0.01, "{got} vs {expect}");
}
