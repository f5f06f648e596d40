//! The bar for step 1's refracted water mesh and its one-bounce mesh, GPU against the twin:
//! statuses, ids on >= 99.9 %, distances and positions within 1e-4, directions within 1e-5
//! (bounces 2e-4), compression ratios within 1e-4 plus what the corners' disagreement allows.

use std::sync::Arc;

use caustics_core::beam::compression_ratio_of_rays;
use caustics_core::shader_types::{LightDesc, NO_HIT, RefractedVertex, Status, WaterVertex};
use caustics_gpu::Context;
use caustics_trace::workloads::{
    RefractedMesh, RefractedMeshParams, RefractedMeshResult, SceneAttributes, refracted_mesh_cpu,
};
use caustics_trace::{CpuScene, InstanceDesc};
use glam::{DVec3, Vec3, Vec4};

use crate::{close, gpu_tracers, vec_close};

/// How close to a line a triangle is: its longest squared edge over twice its area (about
/// 1.15 for an equilateral triangle, unbounded for slivers).
fn sliver(t: &[DVec3; 3]) -> f64 {
    let l2 = (t[1] - t[0])
        .length_squared()
        .max((t[2] - t[1]).length_squared())
        .max((t[0] - t[2]).length_squared());
    l2 / (t[1] - t[0]).cross(t[2] - t[0]).length()
}

/// A vertex whose refracted ray was traced and hit: a hit, or a hit the light does not see
/// under shadow culling (which keeps its geometry).
fn traced(r: &RefractedVertex) -> bool {
    r.is_hit() || r.status() == Some(Status::Shadowed)
}

/// The bar for the refracted water mesh, one channel (GPU `got`, twin `want`): the same status
/// on every vertex, directions and transmittances within 1e-5; where the ids agree (on >= 99.9 %
/// of the vertices), distance within 1e-4 relative and position within 1e-4 of its magnitude;
/// compression ratios against their formula and against the twin, as the comments below say.
pub fn assert_meshes_agree(
    name: &str,
    vertices: &[WaterVertex],
    indices: &[u32],
    light: &LightDesc,
    got: &RefractedMeshResult,
    want: &RefractedMeshResult,
) {
    assert_eq!(got.vertices.len(), want.vertices.len(), "{name}: vertices");
    assert_eq!(got.ratios.len(), want.ratios.len(), "{name}: triangles");
    let mut mismatched = vec![false; want.vertices.len()];
    let mut id_mismatches = 0;
    for (i, (g, w)) in got.vertices.iter().zip(&want.vertices).enumerate() {
        let describe = || format!("{name}: vertex {i}\n gpu {g:?}\n cpu {w:?}");
        assert_eq!(g.status(), w.status(), "{}", describe());
        assert!(vec_close(g.direction, w.direction, 1e-5), "{}", describe());
        assert!(
            (g.transmittance - w.transmittance).abs() <= 1e-5,
            "{}",
            describe()
        );
        let (gp, wp) = (Vec4::from(got.positions[i]), Vec4::from(want.positions[i]));
        assert_eq!(gp.w, wp.w, "{}: validity", describe());
        if !traced(w) {
            assert_eq!(g, w, "{}", describe());
            assert_eq!(
                gp,
                wp,
                "{}: an invalid vertex keeps its water position",
                describe()
            );
            continue;
        }
        if (g.instance, g.primitive) != (w.instance, w.primitive) {
            id_mismatches += 1;
            mismatched[i] = true;
            continue;
        }
        assert!(close(g.distance, w.distance, 1e-4), "{}", describe());
        let scale = wp.truncate().abs().max_element().max(1.0);
        assert!(
            (gp - wp).abs().max_element() <= 1e-4 * scale,
            "{}: position {gp} vs {wp}",
            describe()
        );
    }
    // Ratios, two ways. (1) The shader's formula: the GPU ratio against caustics-core's
    // compression_ratio_of_rays of the GPU's own corners, 1e-4 relative on every triangle.
    // (2) End to end against the twin: 1e-4 relative, plus the change in the landed area
    // that the corners' measured disagreement can cause. Near a focus the landed triangle is
    // tiny and r = a_perp(Tw) / a(Tr) is ill-conditioned: moving a corner by delta changes
    // a(Tr) by up to perimeter * delta / 2, so the two sides' position differences, each
    // within the distance bar, legitimately move r by perimeter * delta / (2 a(Tr)) relative.
    let landed = |result: &RefractedMeshResult, corners: &[u32; 3]| {
        let c = corners.map(|v| {
            let rec = &result.vertices[v as usize];
            (
                vertices[v as usize].position().as_dvec3(),
                Vec3::from(rec.direction).as_dvec3() * rec.distance as f64,
            )
        });
        [
            DVec3::ZERO,
            (c[1].0 - c[0].0) + (c[1].1 - c[0].1),
            (c[2].0 - c[0].0) + (c[2].1 - c[0].1),
        ]
    };
    let mut max_formula_error = 0.0f32;
    let mut max_ratio_error = 0.0f32;
    let mut conditioned = 0;
    let mut skipped = 0;
    for (t, (g, w)) in got.ratios.iter().zip(&want.ratios).enumerate() {
        let corners: [u32; 3] = indices[3 * t..3 * t + 3].try_into().unwrap();
        let valid = corners.iter().all(|&v| traced(&got.vertices[v as usize]));
        let formula = if valid {
            let water = corners.map(|v| vertices[v as usize].position());
            let rec = corners.map(|v| got.vertices[v as usize]);
            compression_ratio_of_rays(
                water,
                rec.map(|r| Vec3::from(r.direction)),
                rec.map(|r| r.distance),
                light.area_direction(water),
            )
        } else {
            0.0
        };
        if valid {
            // Evaluated in f32 on both sides from the same inputs, the ratio of a sliver
            // (corners nearly on a line, as along a caustic) still differs by the rounding of
            // its cross product, about eps * L^2 / (2 a) relative.
            let allowed = 1e-4 + 8.0 * f64::from(f32::EPSILON) * sliver(&landed(got, &corners));
            let error = (*g as f64 - formula as f64).abs() / (formula as f64).max(1e-30);
            assert!(
                error <= allowed,
                "{name}: triangle {t} ratio {g}, formula {formula}: {error:.2e} > {allowed:.2e}"
            );
        } else {
            assert_eq!(*g, 0.0, "{name}: triangle {t} with an invalid corner");
        }
        max_formula_error = max_formula_error.max((g - formula).abs() / formula.abs().max(1e-12));
        if corners.iter().any(|&v| mismatched[v as usize]) {
            skipped += 1;
            continue;
        }
        assert_eq!(
            *g == 0.0,
            *w == 0.0,
            "{name}: triangle {t} ratio {g} vs {w}"
        );
        if *w == 0.0 {
            continue;
        }
        let tri = landed(want, &corners);
        let area = 0.5 * (tri[1] - tri[0]).cross(tri[2] - tri[0]).length();
        let perimeter =
            (tri[1] - tri[0]).length() + (tri[2] - tri[1]).length() + (tri[0] - tri[2]).length();
        // The corners' disagreement, measured from the water vertex (absolute hit points far
        // from the origin are rounded to more than it).
        let delta = corners
            .iter()
            .map(|&v| {
                let ray =
                    |r: &RefractedVertex| Vec3::from(r.direction).as_dvec3() * r.distance as f64;
                let (g, w) = (&got.vertices[v as usize], &want.vertices[v as usize]);
                (ray(g) - ray(w)).abs().max_element()
            })
            .fold(0.0, f64::max);
        // Both sides round the landed corners too (1e-7 of the path, 3 ulps).
        let rounding = 4e-7
            * corners
                .iter()
                .map(|&v| want.vertices[v as usize].distance as f64)
                .fold(0.0, f64::max);
        let allowed = 1e-4
            + perimeter * (delta + rounding) / (2.0 * area)
            + 8.0 * f64::from(f32::EPSILON) * sliver(&tri);
        let error = (*g as f64 - *w as f64).abs() / (*w as f64);
        assert!(
            error <= allowed,
            "{name}: triangle {t} ratio {g} vs {w}: {error:.2e} > {allowed:.2e} allowed"
        );
        if error > 1e-4 {
            conditioned += 1;
        }
        max_ratio_error = max_ratio_error.max(error as f32);
    }
    let hits = want.vertices.iter().filter(|v| v.is_hit()).count();
    eprintln!(
        "{name}: {} vertices, {hits} hits, {id_mismatches} id mismatches, {} triangles \
         ({skipped} with a mismatched corner), ratio vs formula {max_formula_error:.2e}, vs \
         twin {max_ratio_error:.2e} ({conditioned} triangles beyond 1e-4, all within their \
         conditioning)",
        want.vertices.len(),
        want.ratios.len()
    );
    assert!(
        id_mismatches as f64 <= 0.001 * want.vertices.len() as f64,
        "{name}: {id_mismatches} vertices hit other primitives"
    );
}

/// Runs step 1 on every GPU backend and compares each with the twin, channel by channel
/// under dispersion; returns the twin's.
pub fn check_refracted_mesh(
    ctx: &Arc<Context>,
    name: &str,
    instances: &[InstanceDesc],
    vertices: &[WaterVertex],
    indices: &[u32],
    params: &RefractedMeshParams,
) -> RefractedMeshResult {
    let want = refracted_mesh_cpu(
        &CpuScene::new(instances.to_vec()),
        vertices,
        indices,
        params,
    );
    assert_eq!(
        want.bounce.is_some(),
        params.bounce.is_some(),
        "{name}: twin bounce"
    );
    let attributes = SceneAttributes::new(ctx, instances).unwrap();
    let mut workload = RefractedMesh::new(ctx).unwrap();
    for tracer in gpu_tracers(ctx, instances) {
        let got = workload
            .run(
                tracer.as_ref(),
                Some(&attributes),
                vertices,
                indices,
                params,
            )
            .unwrap_or_else(|e| panic!("{name} {}: {e}", tracer.backend()));
        assert_eq!(got.channels, want.channels, "{name}: channels");
        assert_eq!(
            got.bounce.is_some(),
            want.bounce.is_some(),
            "{name}: bounce"
        );
        for c in 0..want.channels {
            let name = format!(
                "{name} [{}] channel {c} of {}",
                tracer.backend(),
                want.channels
            );
            let (got, want) = (got.channel(c), want.channel(c));
            assert_meshes_agree(&name, vertices, indices, &params.light, &got, &want);
            if want.bounce.is_some() {
                assert_bounces_agree(&name, indices, &got, &want);
            }
        }
    }
    want
}

/// A bounce record that was traced and hit: a hit, or a shadowed refracted vertex's bounce
/// hit (which keeps its geometry).
fn bounce_landed(r: &RefractedVertex) -> bool {
    r.is_hit() || r.status() == Some(Status::Shadowed)
}

/// The bottom triangle of a bounce beam relative to its first corner, from the top corners
/// (refracted hits) and the bounce rays, in f64.
fn bounce_landed_triangle(top: &[DVec3; 3], rays: &[DVec3; 3]) -> [DVec3; 3] {
    [
        DVec3::ZERO,
        (top[1] - top[0]) + (rays[1] - rays[0]),
        (top[2] - top[0]) + (rays[2] - rays[0]),
    ]
}

/// The bar for step 1's one-bounce mesh, one channel (GPU `got`, twin `want`), the same as
/// the refracted mesh's where it applies:
/// - the same status and transmittance (1e-5) on every vertex whose refracted ray hit the
///   same primitive on both sides (one that hit another primitive bounces elsewhere; those
///   are already held to 0.1 % by the refracted mesh's bar);
/// - bounce directions within 2e-4: the mirror turns by twice the turn of the shading normal,
///   which the one-bounce caustics map holds to 1e-4 (the two sides' refracted hits differ
///   along the ray by their distance error, and a rock's interpolated normal changes fast
///   across it: 3e-5 is seen); same ids on >= 99.9 % of the bounces; where they agree,
///   the distance within 1e-4 of the whole path from the water (as the one-bounce caustics
///   map: the bounce starts where each side's refracted ray landed) and the position within
///   1e-4 of its magnitude; a bounce without a hit keeps its origin (w = 0);
/// - ratios: the GPU's against caustics-core's compression_ratio_of_rays of its own corners
///   within 1e-4 (plus the f32 rounding of slivers), and against the twin within 1e-4 plus
///   the change the corners' measured disagreement can cause in the top and bottom areas.
fn assert_bounces_agree(
    name: &str,
    indices: &[u32],
    got: &RefractedMeshResult,
    want: &RefractedMeshResult,
) -> BounceTally {
    let (gb, wb) = (got.bounce.as_ref().unwrap(), want.bounce.as_ref().unwrap());
    assert_eq!(
        gb.vertices.len(),
        want.vertices.len(),
        "{name}: bounce vertices"
    );
    assert_eq!(
        gb.ratios.len(),
        want.ratios.len(),
        "{name}: bounce triangles"
    );
    let mut t = BounceTally::default();
    // Vertices whose bounce the two sides may place differently: another refracted primitive,
    // or another bounce primitive.
    let mut differ = vec![false; want.vertices.len()];
    for (i, (g, w)) in gb.vertices.iter().zip(&wb.vertices).enumerate() {
        let describe = || {
            format!(
                "{name}: bounce of vertex {i}\n gpu {g:?} at {:?}\n cpu {w:?} at {:?}\n refracted \
                 gpu {:?}\n refracted cpu {:?}",
                gb.positions[i], wb.positions[i], got.vertices[i], want.vertices[i]
            )
        };
        let (gr, wr) = (&got.vertices[i], &want.vertices[i]);
        if traced(wr) && (gr.instance, gr.primitive) != (wr.instance, wr.primitive) {
            differ[i] = true;
            t.inherited += 1;
            continue;
        }
        t.vertices += 1;
        assert_eq!(g.status(), w.status(), "{}", describe());
        assert!(
            (g.transmittance - w.transmittance).abs() <= 1e-5,
            "{}",
            describe()
        );
        if w.status() != Some(Status::NoBounce) {
            assert_eq!(g.transmittance, gr.transmittance, "{}: carried", describe());
        }
        t.max_direction_error = t.max_direction_error.max(
            (Vec3::from(g.direction) - Vec3::from(w.direction))
                .abs()
                .max_element(),
        );
        assert!(vec_close(g.direction, w.direction, 2e-4), "{}", describe());
        let (gp, wp) = (Vec4::from(gb.positions[i]), Vec4::from(wb.positions[i]));
        assert_eq!(gp.w, wp.w, "{}: validity", describe());
        let scale = wp.truncate().abs().max_element().max(1.0);
        if !bounce_landed(w) {
            // No bounce hit: the origin, which is the refracted hit (within its bar) or,
            // without one, the water vertex (exactly). A refracted hit whose mirror ray the
            // interpolated normal sends into its surface has no bounce either.
            if w.status() == Some(Status::NoBounce) {
                assert_eq!(g, w, "{}", describe());
                if wr.instance == NO_HIT {
                    assert_eq!(gp, wp, "{}: keeps the water vertex", describe());
                } else {
                    t.into_surface += 1;
                    assert!(
                        (gp - wp).abs().max_element() <= 1e-4 * scale,
                        "{}: keeps the refracted hit",
                        describe()
                    );
                }
            } else {
                assert_eq!((g.distance, g.instance, g.primitive), (0.0, NO_HIT, NO_HIT));
                assert!(
                    (gp - wp).abs().max_element() <= 1e-4 * scale,
                    "{}: keeps the refracted hit",
                    describe()
                );
            }
            continue;
        }
        t.hits += 1;
        if (g.instance, g.primitive) != (w.instance, w.primitive) {
            t.id_mismatches += 1;
            differ[i] = true;
            continue;
        }
        let path = w.distance + wr.distance;
        assert!(
            (g.distance - w.distance).abs() <= 1e-4 * path,
            "{}: distance (path {path})",
            describe()
        );
        t.max_distance_error = t
            .max_distance_error
            .max((g.distance - w.distance).abs() / path);
        assert!(
            (gp - wp).abs().max_element() <= 1e-4 * scale,
            "{}: position {gp} vs {wp}",
            describe()
        );
    }
    fn corner(r: &RefractedMeshResult, v: u32) -> (Vec3, Vec3, &RefractedVertex) {
        let b = r.bounce.as_ref().unwrap();
        (
            Vec4::from(r.positions[v as usize]).truncate(),
            Vec3::from(r.vertices[v as usize].direction),
            &b.vertices[v as usize],
        )
    }
    for (tri, (g, w)) in gb.ratios.iter().zip(&wb.ratios).enumerate() {
        let corners: [u32; 3] = indices[3 * tri..3 * tri + 3].try_into().unwrap();
        let gc = corners.map(|v| corner(got, v));
        let valid = gc.iter().all(|c| bounce_landed(c.2));
        // (1) The formula on the GPU's own corners.
        if valid {
            let incoming = gc[0].1 + gc[1].1 + gc[2].1;
            let formula = compression_ratio_of_rays(
                gc.map(|c| c.0),
                gc.map(|c| Vec3::from(c.2.direction)),
                gc.map(|c| c.2.distance),
                incoming.normalize_or_zero(),
            );
            let top = gc.map(|c| c.0.as_dvec3());
            let rays = gc.map(|c| Vec3::from(c.2.direction).as_dvec3() * c.2.distance as f64);
            let allowed = 1e-4
                + 8.0
                    * f64::from(f32::EPSILON)
                    * (sliver(&bounce_landed_triangle(&top, &rays)) + sliver(&top));
            let error = (*g as f64 - formula as f64).abs() / (formula as f64).max(1e-30);
            assert!(
                error <= allowed,
                "{name}: bounce triangle {tri} ratio {g}, formula {formula}: {error:.2e} > \
                 {allowed:.2e}"
            );
            t.max_formula_error = t.max_formula_error.max(error as f32);
        } else {
            assert_eq!(
                *g, 0.0,
                "{name}: bounce triangle {tri} with an invalid corner"
            );
        }
        // (2) Against the twin, where every corner agrees.
        if corners.iter().any(|&v| differ[v as usize]) {
            t.skipped += 1;
            continue;
        }
        assert_eq!(
            *g == 0.0,
            *w == 0.0,
            "{name}: bounce triangle {tri} ratio {g} vs {w}"
        );
        if *w == 0.0 {
            continue;
        }
        let wc = corners.map(|v| corner(want, v));
        let top = wc.map(|c| c.0.as_dvec3());
        let rays = wc.map(|c| Vec3::from(c.2.direction).as_dvec3() * c.2.distance as f64);
        let bottom = bounce_landed_triangle(&top, &rays);
        // Each area moves by up to perimeter * delta / 2 when its corners move by delta, and a
        // projected area by up to area * |dl| more when the direction it is measured across
        // turns by dl; relative to the (projected) area measured. A top that straddles a
        // corner of the scene (one corner on the floor, two on a pillar) is nearly edge-on
        // to the light it receives: its projected area is a tiny difference, r is
        // ill-conditioned there, and this says by how much.
        let conditioning = |tri: &[DVec3; 3], delta: f64, across: Option<(DVec3, f64)>| {
            let normal = 0.5 * (tri[1] - tri[0]).cross(tri[2] - tri[0]);
            let (area, turn) = (normal.length(), across.map_or(0.0, |(_, dl)| dl));
            let measured = across.map_or(area, |(l, _)| normal.dot(l).abs());
            let perimeter = (tri[1] - tri[0]).length()
                + (tri[2] - tri[1]).length()
                + (tri[0] - tri[2]).length();
            (perimeter * delta / 2.0 + area * turn) / measured
                + 8.0 * f64::from(f32::EPSILON) * sliver(tri) * area / measured
        };
        let incoming = |r: &RefractedMeshResult| {
            corners
                .iter()
                .map(|&v| Vec3::from(r.vertices[v as usize].direction))
                .sum::<Vec3>()
                .normalize()
                .as_dvec3()
        };
        let l = incoming(want);
        // The two sides' mean directions differ by their refracted directions' disagreement
        // and each is rounded (2 ulps).
        let turn = (incoming(got) - l).length() + 2.0 * f64::from(f32::EPSILON);
        let max_delta = |f: &dyn Fn(&RefractedMeshResult, u32) -> DVec3| {
            corners
                .iter()
                .map(|&v| (f(got, v) - f(want, v)).abs().max_element())
                .fold(0.0, f64::max)
        };
        let top_delta =
            max_delta(&|r, v| Vec4::from(r.positions[v as usize]).truncate().as_dvec3());
        let bottom_delta = max_delta(&|r, v| {
            let b = &r.bounce.as_ref().unwrap().vertices[v as usize];
            Vec4::from(r.positions[v as usize]).truncate().as_dvec3()
                + Vec3::from(b.direction).as_dvec3() * b.distance as f64
        });
        let scale = top
            .iter()
            .map(|p| p.abs().max_element())
            .fold(1.0, f64::max);
        let rounding = 4e-7 * scale;
        let allowed = 1e-4
            + conditioning(&top, top_delta + rounding, Some((l, turn)))
            + conditioning(&bottom, bottom_delta + rounding, None);
        let error = (*g as f64 - *w as f64).abs() / (*w as f64);
        assert!(
            error <= allowed,
            "{name}: bounce triangle {tri} ratio {g} vs {w}: {error:.2e} > {allowed:.2e} allowed"
        );
        if error > 1e-4 {
            t.conditioned += 1;
        }
        t.max_ratio_error = t.max_ratio_error.max(error as f32);
        t.ratios += 1;
    }
    eprintln!("{name} one-bounce: {t:?}");
    assert!(
        t.id_mismatches as f64 <= 0.001 * want.vertices.len() as f64,
        "{name}: {} bounces hit other primitives",
        t.id_mismatches
    );
    t
}

/// Counts of one bounce comparison, printed for the record.
#[derive(Default, Debug)]
struct BounceTally {
    /// Vertices compared (their refracted rays agree).
    vertices: usize,
    /// Vertices skipped because their refracted rays hit other primitives.
    inherited: usize,
    hits: usize,
    id_mismatches: usize,
    /// Refracted hits whose mirror ray the interpolated normal sends into their surface.
    into_surface: usize,
    max_direction_error: f32,
    max_distance_error: f32,
    /// Non-zero ratios compared with the twin, and those skipped for a differing corner.
    ratios: usize,
    skipped: usize,
    conditioned: usize,
    max_formula_error: f32,
    max_ratio_error: f32,
}
