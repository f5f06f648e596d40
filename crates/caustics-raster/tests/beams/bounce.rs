//! One-bounce beams: flat water's refracted beams mirrored by the floor up to the water, against
//! the mirrored light's single-scattering integral within BOUND, a white floor failing it.

use caustics_core::medium::Medium;
use caustics_core::scene::SurfaceKind;
use caustics_core::shader_types::{RefractedVertex, Status};
use caustics_gpu::Context;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_raster::BeamSettings;
use caustics_trace::workloads::BounceResult;
use glam::{DVec3, Vec3, Vec4};

use crate::draw::{Mesh, UploadedBounce, mesh, render, render_with, upload, upload_bounce};
use crate::flat::{FlatPath, flat_path, worst_against};
use crate::{BOUND, E, FLOOR_ALBEDO, FLOOR_Y, SIZE, medium, pixel_ray};

/// The one-bounce rays of flat water's refracted mesh, written out here rather than traced:
/// each refracted hit on the floor mirrors its ray about the floor's normal (+y) and the
/// mirrored ray rises to the water at y = 0. The beams it makes are parallel, so every
/// ratio is 1.
fn flat_bounce(ctx: &Context, m: &Mesh, albedo: Vec3) -> UploadedBounce {
    let mut positions = Vec::new();
    let mut records = Vec::new();
    for (p, r) in m.refracted.positions.iter().zip(&m.refracted.vertices) {
        let d = Vec3::from(r.direction);
        let mirrored = Vec3::new(d.x, -d.y, d.z);
        let distance = -FLOOR_Y / mirrored.y;
        let hit = Vec4::from(*p).truncate() + mirrored * distance;
        assert!(r.is_hit());
        positions.push(hit.extend(1.0).to_array());
        records.push(RefractedVertex {
            direction: mirrored.to_array(),
            distance,
            instance: 1,
            primitive: 0,
            status: Status::Hit as u32,
            transmittance: r.transmittance,
        });
    }
    let ratios = vec![1.0f32; m.refracted.ratios.len()];
    upload_bounce(
        ctx,
        &BounceResult {
            positions,
            vertices: records,
            ratios,
        },
        albedo,
    )
}

/// The single-scattering integral of the light the floor mirrors back up, along pixel (x,
/// y)'s eye ray: at a point P between the floor and the water the light rose along d' (the
/// refracted direction d mirrored about +y) from the floor point F, which the water point W
/// lit along d; it is sigma_s p(d' . -v) E T r albedo exp(-sigma_t (|W F| + |F P| + s)) ds
/// (the mirror keeps the beam's cross-section, so its compression is the refracted beam's r).
fn bounce_reference(x: u32, y: u32, med: &Medium, albedo: Vec3) -> DVec3 {
    let (o, v) = pixel_ray(x, y);
    let FlatPath { d, cos_t, t, r } = flat_path();
    let up = DVec3::new(d.x, -d.y, d.z);
    let phase = med.phase.eval((up.dot(-v)) as f32) as f64;
    let (ss, st) = (med.scattering.as_dvec3(), med.extinction().as_dvec3());
    let floor = FLOOR_Y as f64;
    let down = -floor / cos_t;
    let (steps, len) = (40_000, 60.0);
    let ds = len / steps as f64;
    let mut sum = DVec3::ZERO;
    for i in 0..steps {
        let s = (i as f64 + 0.5) * ds;
        let p = o + v * s;
        if p.y > 0.0 || p.y < floor {
            continue;
        }
        let rise = (p.y - floor) / cos_t;
        let w = p - up * rise - d * down;
        if w.x.abs() > 10.0 || w.z.abs() > 10.0 {
            continue;
        }
        let ext = (-st * (down + rise + s)).exp();
        sum += ss * phase * E.as_dvec3() * t * r * albedo.as_dvec3() * ext * ds;
    }
    sum
}

/// One-bounce beams (seed 14.3.5, step 4): flat water's refracted beams mirrored by the floor
/// back up to the water. The pixels' radiance with the bounce beams drawn, less without,
/// matches the single-scattering integral of the mirrored light within BOUND (the integral
/// includes the extinction on the way down, a factor of 0.45 to 0.6 per channel here, so a
/// beam lit at the floor by E T fails it); the bounce beams drawn with a white floor instead
/// of FLOOR_ALBEDO fail it.
#[test]
fn one_bounce_beams_match_the_mirrored_light_integral() {
    let ctx = validated_context();
    let m = mesh(SurfaceKind::Flat);
    let b = upload(&ctx, &m);
    let settings = BeamSettings::new(SIZE, SIZE);
    let hg = medium(0.8);
    let (refracted, _) = render(&ctx, &m, &b, &settings, &hg);
    let bounce_error = |albedo: Vec3| {
        let bounce = flat_bounce(&ctx, &m, albedo);
        let (both, counters) = render_with(&ctx, &m, &b, &settings, &hg, None, Some(&bounce));
        let worst = worst_against(
            &format!("albedo {albedo}: "),
            |i| std::array::from_fn(|c| both[i][c] - refracted[i][c]),
            |x, y| bounce_reference(x, y, &hg, FLOOR_ALBEDO),
        );
        (worst, counters)
    };
    let (err, counters) = bounce_error(FLOOR_ALBEDO);
    // Both draws count their beams: every coarse triangle twice, untessellated (ratio 1).
    let triangles = (m.indices.len() / 3) as u32;
    assert_eq!(counters[1], 2 * triangles, "beams drawn {counters:?}");
    assert!(
        err < BOUND,
        "one-bounce in-scattering off by {err} (bound {BOUND})"
    );
    let (err, _) = bounce_error(Vec3::ONE);
    assert!(err > 3.0 * BOUND, "a white floor went unnoticed ({err})");
    drop(b);
    assert_clean(ctx);
}
