//! The trace workloads of steps 1 and 3 (refracted water mesh, caustics-map traces) and the
//! visibility query on the machine's Vulkan device (lavapipe in CI), validation on, over
//! every GPU trace backend the device has, each against its CPU twin (the oracle):
//!
//! - same instance and primitive on >= 99.9 % of records, the same status (hit, miss, total
//!   internal reflection, light from below, no water, shadowed, no bounce) on every record;
//! - where the ids agree: distance within 1e-4 relative, hit position within 1e-4 of its
//!   magnitude (or of its chain of rays' length, for one-bounce records), shading normals
//!   within 1e-4, Fresnel factors within 1e-5 (1e-3 for one-bounce records that left the
//!   water, whose exit factor is steep near the critical angle), refracted directions within
//!   1e-5; compression ratios within 1e-4 relative on every triangle whose
//!   corners agree;
//!
//! on flat water over a floor (also against the analytic hit points, ratios and Fresnel
//! factors), wavy water over the default scene's geometry (sun and spot), and adversarial
//! inputs: total internal reflection everywhere, light from below, rays that miss
//! everything, one and zero valid texels, coordinates near 1e4. Step 1's one-bounce mesh is
//! held to the bar of `assert_bounces_agree` (directions 2e-4, twice the shading-normal bar)
//! under flat water with the water in the scene (against the analytic answer) and over the
//! default scene (default-like, and with dispersion, total internal reflection, shadowed
//! vertices and misses). Every test ends with no validation error and nothing leaked.

use std::sync::Arc;

use caustics_core::beam::compression_ratio_of_rays;
use caustics_core::mesh::Mesh;
use caustics_core::optics::{fresnel_dielectric, refract};
use caustics_core::scene::primitives::plane;
use caustics_core::scene::{Light, Scene, SurfaceKind, Water, Wave};
use caustics_core::shader_types::{
    CausticsMapHit, LightDesc, NO_HIT, RefractedVertex, Status, WaterVertex,
};
use caustics_core::water::{self, WaterGrid};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Context, MemoryLocation, TraceBackend, vk};
use caustics_raster::light_view::LightView;
use caustics_trace::workloads::{
    BounceParams, CausticsMapFlags, CausticsMapParams, CausticsMapResult, CausticsMapTrace,
    RefractedMesh, RefractedMeshInputs, RefractedMeshParams, RefractedMeshResult, SceneAttributes,
    Toward, Visibility, WaterCrossing, WorkloadError, caustics_map_cpu, refracted_mesh_cpu,
    visibility_cpu,
};
use caustics_trace::{
    CpuScene, InstanceDesc, SceneOptions, TraceChoice, Tracer, create_tracer, object_instances,
};
use glam::{Affine3A, DVec3, Vec2, Vec3, Vec4};

const MASK_OBJECTS: u32 = 2;
/// The water surface's bit where a test puts it in the traced scene (for bounce rays that
/// stop at it from below).
const MASK_WATER: u32 = 1;

/// A tracer for every GPU backend the device has, in preference order; a backend the
/// device advertises but cannot make fails the test.
fn gpu_tracers(ctx: &Arc<Context>, instances: &[InstanceDesc]) -> Vec<Box<dyn Tracer>> {
    let mut tracers = Vec::new();
    for backend in ctx.features().trace_backends() {
        if backend == TraceBackend::Cpu {
            continue;
        }
        match create_tracer(
            Some(ctx),
            TraceChoice::Backend(backend),
            instances,
            &SceneOptions::default(),
        ) {
            Ok(t) => tracers.push(t),
            Err(e) => panic!("{backend}: {e}"),
        }
    }
    assert!(
        tracers
            .iter()
            .any(|t| t.backend() == TraceBackend::ComputeBvh),
        "compute-bvh runs on every device"
    );
    tracers
}

fn close(a: f32, b: f32, relative: f32) -> bool {
    (a - b).abs() <= relative * a.abs().max(b.abs()) || a == b
}

fn vec_close(a: [f32; 3], b: [f32; 3], tolerance: f32) -> bool {
    (Vec3::from(a) - Vec3::from(b)).abs().max_element() <= tolerance
}

/// Counts of one comparison, printed for the record.
#[derive(Default, Debug)]
struct Tally {
    records: usize,
    hits: usize,
    id_mismatches: usize,
    max_distance_error: f32,
    max_normal_error: f32,
    max_fresnel_error: f32,
    /// Over one-bounce records that left the water (see `assert_records_agree`).
    max_exit_fresnel_error: f32,
}

/// The bar for two lists of caustics-map records (GPU `got`, twin `want`). For one-bounce
/// records `parents` are the twin's refracted records: a bounce starts where its refracted
/// ray landed, which the two sides place within their own distance error, so a bounce's
/// distance is held to 1e-4 of the whole path from the water (a bounce of millimetres onto a
/// nearby rock would otherwise inherit the parent's error as a large relative one).
fn assert_records_agree(
    name: &str,
    got: &[CausticsMapHit],
    want: &[CausticsMapHit],
    parents: Option<&[CausticsMapHit]>,
) -> Tally {
    assert_eq!(got.len(), want.len(), "{name}: record count");
    let mut t = Tally {
        records: got.len(),
        ..Tally::default()
    };
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert_eq!(
            g.status(),
            w.status(),
            "{name}: record {i} status\n gpu {g:?}\n cpu {w:?}"
        );
        // A one-bounce record whose Fresnel factor is not its parent's left the water: its
        // 1 - R is taken at an exit angle that the normal interpolated at the surface sets,
        // and near the critical angle 1 - R falls to 0 with an infinite slope, so normals
        // within the bar's 1e-5 move it by up to some 1e-4 there. 1e-3 still catches a
        // dropped or inverted factor (percents at every angle).
        let left_water = parents.is_some_and(|p| p[i].fresnel != w.fresnel);
        let fresnel_bar = if left_water { 1e-3 } else { 1e-5 };
        assert!(
            (g.fresnel - w.fresnel).abs() <= fresnel_bar,
            "{name}: record {i} Fresnel {} vs {}",
            g.fresnel,
            w.fresnel
        );
        let fresnel_error = (g.fresnel - w.fresnel).abs();
        if left_water {
            t.max_exit_fresnel_error = t.max_exit_fresnel_error.max(fresnel_error);
        } else {
            t.max_fresnel_error = t.max_fresnel_error.max(fresnel_error);
        }
        if !w.is_hit() {
            // The Fresnel factor was compared above (a bounce leaving the water computes
            // its own).
            let g = CausticsMapHit {
                fresnel: w.fresnel,
                ..*g
            };
            assert_eq!(g, *w, "{name}: record {i} without a hit");
            continue;
        }
        t.hits += 1;
        if (g.instance, g.primitive) != (w.instance, w.primitive) {
            t.id_mismatches += 1;
            continue;
        }
        let path = w.distance + parents.map_or(0.0, |p| p[i].distance);
        // A one-bounce record that left the water ends a chain of three rays, each
        // turned by a normal interpolated where the last one landed; its position's
        // error grows with the chain's length (at most its distance, its parent's and
        // the straight line between their ends).
        let chain = path + parents.map_or(0.0, |p| (w.position() - p[i].position()).length());
        let scale = w.position().abs().max_element().max(1.0).max(chain);
        assert!(
            (g.distance - w.distance).abs() <= 1e-4 * path,
            "{name}: record {i} distance {} vs {} (path {path})",
            g.distance,
            w.distance
        );
        assert!(
            vec_close(g.position, w.position, 1e-4 * scale),
            "{name}: record {i} position {:?} vs {:?}",
            g.position,
            w.position
        );
        assert!(
            vec_close(g.normal, w.normal, 1e-4),
            "{name}: record {i} normal {:?} vs {:?}",
            g.normal,
            w.normal
        );
        t.max_distance_error = t
            .max_distance_error
            .max((g.distance - w.distance).abs() / w.distance.abs().max(1e-6));
        t.max_normal_error = t
            .max_normal_error
            .max((g.normal() - w.normal()).abs().max_element());
    }
    eprintln!("{name}: {t:?}");
    assert!(
        t.id_mismatches as f64 <= 0.001 * t.records as f64,
        "{name}: {} of {} records hit other primitives",
        t.id_mismatches,
        t.records
    );
    t
}

fn assert_maps_agree(name: &str, got: &CausticsMapResult, want: &CausticsMapResult) {
    assert_eq!(got.channels, want.channels, "{name}: channels");
    assert_records_agree(
        &format!("{name} refracted"),
        &got.refracted,
        &want.refracted,
        None,
    );
    assert_records_agree(
        &format!("{name} one-bounce"),
        &got.one_bounce,
        &want.one_bounce,
        Some(&want.refracted),
    );
    assert_records_agree(
        &format!("{name} reflected"),
        &got.reflected,
        &want.reflected,
        None,
    );
}

/// How close to a line a triangle is: its longest squared edge over twice its area (about
/// 1.15 for an equilateral triangle, unbounded for slivers).
fn sliver(t: &[DVec3; 3]) -> f64 {
    let l2 = (t[1] - t[0])
        .length_squared()
        .max((t[2] - t[1]).length_squared())
        .max((t[0] - t[2]).length_squared());
    l2 / (t[1] - t[0]).cross(t[2] - t[0]).length()
}

/// The bar for the refracted water mesh.
/// A vertex whose refracted ray was traced and hit: a hit, or a hit the light does not see
/// under shadow culling (which keeps its geometry).
fn traced(r: &RefractedVertex) -> bool {
    r.is_hit() || r.status() == Some(Status::Shadowed)
}

fn assert_meshes_agree(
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
fn check_refracted_mesh(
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

/// Runs step 3 on every GPU backend and compares each with the twin; returns the twin's.
fn check_caustics_map(
    ctx: &Arc<Context>,
    name: &str,
    instances: &[InstanceDesc],
    positions: &[Vec4],
    normals: &[Vec4],
    params: &CausticsMapParams,
) -> CausticsMapResult {
    let want = caustics_map_cpu(
        &CpuScene::new(instances.to_vec()),
        positions,
        normals,
        params,
    );
    let attributes = SceneAttributes::new(ctx, instances).unwrap();
    assert_backends_match(
        ctx,
        name,
        instances,
        &attributes,
        (positions, normals),
        params,
        &want,
    );
    want
}

/// Step 3 of the caustics map `(positions, normals)` on every GPU backend made for
/// `instances`, with `attributes`, against `want`.
fn assert_backends_match(
    ctx: &Arc<Context>,
    name: &str,
    instances: &[InstanceDesc],
    attributes: &SceneAttributes,
    (positions, normals): (&[Vec4], &[Vec4]),
    params: &CausticsMapParams,
    want: &CausticsMapResult,
) {
    let mut workload = CausticsMapTrace::new(ctx).unwrap();
    for tracer in gpu_tracers(ctx, instances) {
        let got = workload
            .run(tracer.as_ref(), attributes, positions, normals, params)
            .unwrap_or_else(|e| panic!("{name} {}: {e}", tracer.backend()));
        assert_maps_agree(&format!("{name} [{}]", tracer.backend()), &got, want);
    }
}

/// A water grid as vertices and indices.
fn grid_mesh(grid: &WaterGrid) -> (Vec<WaterVertex>, Vec<u32>) {
    (WaterVertex::from_grid(grid), grid.indices.clone())
}

fn flat_water(center: Vec2, height: f32, size: f32, resolution: u32) -> Water {
    Water {
        height,
        center,
        size: Vec2::splat(size),
        resolution,
        ior: Vec3::splat(1.33),
        surface: SurfaceKind::Flat,
        time: 0.0,
    }
}

/// A wide floor at height `y` under the water, centred below `center`.
fn floor(center: Vec3, y: f32) -> Vec<InstanceDesc> {
    vec![InstanceDesc {
        mesh: Arc::new(plane()),
        transform: Affine3A::from_scale_rotation_translation(
            Vec3::new(40.0, 1.0, 40.0),
            glam::Quat::IDENTITY,
            Vec3::new(center.x, y, center.z),
        ),
        mask: MASK_OBJECTS,
    }]
}

/// The sun at `elevation` degrees, azimuth `azimuth` degrees from +x toward +z.
fn sun(elevation: f64, azimuth: f64) -> Vec3 {
    let (e, a) = (elevation.to_radians(), azimuth.to_radians());
    DVec3::new(e.cos() * a.cos(), -e.sin(), e.cos() * a.sin()).as_vec3()
}

/// A caustics map of `size` x `size` texels of the water grid seen from `light`: each texel's
/// light-view ray (caustics-raster's LightView) meets the water mesh at its position
/// (w = 1) with the interpolated water normal; texels whose ray misses the water are
/// invalid. This stands in for step 2's raster pass.
fn caustics_map(grid: &WaterGrid, light: &Light, size: u32) -> (Vec<Vec4>, Vec<Vec4>) {
    let mesh = Arc::new(grid.to_mesh("water"));
    let (lo, hi) = mesh.bounds();
    let mean = grid.positions.iter().map(|p| p.y).sum::<f32>() / grid.positions.len() as f32;
    let view = LightView::from_bounds(light, lo, hi, mean).unwrap();
    let scene = CpuScene::new(vec![InstanceDesc {
        mesh,
        transform: Affine3A::IDENTITY,
        mask: 1,
    }]);
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    for y in 0..size {
        for x in 0..size {
            let (o, d) = view.texel_to_ray(x, y, size);
            match scene.closest_hit(&caustics_trace::Ray::new(o - d * 1.0, d)) {
                Some(h) => {
                    positions.push(h.position.extend(1.0));
                    normals.push(h.shading_normal.extend(0.0));
                }
                None => {
                    positions.push(Vec4::ZERO);
                    normals.push(Vec4::ZERO);
                }
            }
        }
    }
    (positions, normals)
}

fn all_flags() -> CausticsMapFlags {
    CausticsMapFlags {
        one_bounce: true,
        reflected: true,
        dispersion: true,
        shadow_culling: true,
    }
}

fn count_status(records: &[CausticsMapHit], status: Status) -> usize {
    records
        .iter()
        .filter(|r| r.status() == Some(status))
        .count()
}

/// The refracted direction and Fresnel transmittance of `sun_dir` into flat water, in f64.
fn analytic_refraction(sun_dir: Vec3, ior: f64) -> (DVec3, f64) {
    let d = sun_dir.as_dvec3().normalize();
    let cos_i = -d.y;
    let sin_t = (1.0 - cos_i * cos_i).sqrt() / ior;
    let cos_t = (1.0 - sin_t * sin_t).sqrt();
    let horizontal = DVec3::new(d.x, 0.0, d.z).normalize_or_zero();
    let t = horizontal * sin_t - DVec3::Y * cos_t;
    let rs = (cos_i - ior * cos_t) / (cos_i + ior * cos_t);
    let rp = (ior * cos_i - cos_t) / (ior * cos_i + cos_t);
    (t, 1.0 - 0.5 * (rs * rs + rp * rp))
}

/// Flat water at height `h` over a floor at `h - depth`, at an offset from the origin:
/// steps 1 and 3 against the twin and against the analytic answers.
fn flat_water_over_a_floor(ctx: &Arc<Context>, name: &str, offset: Vec3) {
    let depth = 2.0;
    let water = flat_water(Vec2::new(offset.x, offset.z), offset.y, 4.0, 17);
    let grid = water::generate(&water, 0.0);
    let (vertices, indices) = grid_mesh(&grid);
    let instances = floor(offset, offset.y - depth);
    let sun_dir = sun(50.0, 30.0);
    let params = RefractedMeshParams {
        light: LightDesc::directional(sun_dir),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    let mesh = check_refracted_mesh(ctx, name, &instances, &vertices, &indices, &params);
    let (t_dir, transmittance) = analytic_refraction(sun_dir, 1.33);
    for (i, v) in mesh.vertices.iter().enumerate() {
        assert_eq!(v.status(), Some(Status::Hit), "{name}: vertex {i}");
        let p = vertices[i].position().as_dvec3();
        let expect = p + t_dir * (depth as f64 / -t_dir.y);
        let got = Vec4::from(mesh.positions[i]).truncate().as_dvec3();
        let scale = p.abs().max_element().max(1.0);
        assert!(
            (got - expect).abs().max_element() < 1e-5 * scale,
            "{name}: vertex {i} lands at {got}, expected {expect}"
        );
        assert!((v.transmittance as f64 - transmittance).abs() < 1e-5);
    }
    // Parallel rays onto a parallel floor: the landed triangle is a copy of the water
    // triangle, so r is the light-perpendicular share of its area, |sun.y|.
    for (t, r) in mesh.ratios.iter().enumerate() {
        assert!(
            (r - -sun_dir.y).abs() < 1e-4 * -sun_dir.y,
            "{name}: triangle {t} ratio {r}, expected {}",
            -sun_dir.y
        );
    }
    // Step 3 on a hand-made map of the same water: every texel valid, normal up.
    let size = 12u32;
    let mut positions = Vec::new();
    for y in 0..size {
        for x in 0..size {
            let u = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) / size as f32 - 0.5;
            positions.push((offset + Vec3::new(4.0 * u.x, 0.0, 4.0 * u.y)).extend(1.0));
        }
    }
    let normals = vec![Vec4::new(0.0, 1.0, 0.0, 0.0); positions.len()];
    let map_params = CausticsMapParams {
        width: size,
        height: size,
        light: LightDesc::directional(sun_dir),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        flags: all_flags(),
        water: None,
    };
    let maps = check_caustics_map(ctx, name, &instances, &positions, &normals, &map_params);
    assert_eq!(maps.channels, 1, "equal IORs give one channel");
    let reflectance = fresnel_dielectric(-sun_dir.y, 1.0, 1.33);
    for (i, r) in maps.refracted.iter().enumerate() {
        assert_eq!(r.status(), Some(Status::Hit));
        let p = positions[i].truncate().as_dvec3();
        let expect = p + t_dir * (depth as f64 / -t_dir.y);
        let scale = p.abs().max_element().max(1.0);
        assert!((r.position().as_dvec3() - expect).abs().max_element() < 1e-5 * scale);
        assert!((r.normal() - Vec3::Y).length() < 1e-6);
        assert!((r.fresnel as f64 - transmittance).abs() < 1e-5);
        // The bounce leaves the floor upward and meets nothing; the reflection too.
        assert_eq!(maps.one_bounce[i].status(), Some(Status::Miss));
        assert_eq!(maps.one_bounce[i].fresnel, r.fresnel);
        assert_eq!(maps.reflected[i].status(), Some(Status::Miss));
        assert!((maps.reflected[i].fresnel - reflectance).abs() < 1e-6);
    }
}

#[test]
fn flat_water_over_a_floor_matches_the_twin_and_the_analytic_answer() {
    let ctx = Arc::new(validated_context());
    flat_water_over_a_floor(&ctx, "flat water", Vec3::ZERO);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn coordinates_near_1e4_keep_their_precision() {
    let ctx = Arc::new(validated_context());
    flat_water_over_a_floor(&ctx, "flat water at 1e4", Vec3::new(1.0e4, 2.0e3, -1.0e4));
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// The default scene's geometry under wavy water (two sine waves on a 64 x 64 grid), the
/// water rectangle inset 5 cm from the pool walls so no ray starts on a wall.
fn wavy_default_scene() -> (Vec<InstanceDesc>, WaterGrid, Scene) {
    let scene = Scene::builtin_default();
    let water = Water {
        resolution: 64,
        size: scene.water.size - 0.1,
        surface: SurfaceKind::Waves(vec![
            Wave {
                amplitude: 0.05,
                wavelength: 1.3,
                direction_deg: 20.0,
                phase: 0.0,
                steepness: 0.0,
            },
            Wave {
                amplitude: 0.03,
                wavelength: 0.7,
                direction_deg: 110.0,
                phase: 1.0,
                steepness: 0.3,
            },
        ]),
        ..scene.water.clone()
    };
    let grid = water::generate(&water, 0.0);
    (object_instances(&scene, 0.0, MASK_OBJECTS), grid, scene)
}

#[test]
fn wavy_water_over_the_default_scene_refracts_like_the_twin() {
    let ctx = Arc::new(validated_context());
    let (instances, grid, scene) = wavy_default_scene();
    let (vertices, indices) = grid_mesh(&grid);
    let sun = RefractedMeshParams {
        light: LightDesc::from_light(&scene.light),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    let mesh = check_refracted_mesh(&ctx, "wavy sun", &instances, &vertices, &indices, &sun);
    // Waves focus and spread the light: ratios on both sides of the flat value |sun.y|.
    let flat = -sun.light.direction()[1];
    assert!(mesh.ratios.iter().any(|&r| r > 1.2 * flat));
    assert!(mesh.ratios.iter().any(|&r| r > 0.0 && r < 0.8 * flat));
    assert!(
        mesh.vertices.iter().all(|v| v.is_hit()),
        "the pool catches every ray"
    );
    let spot = RefractedMeshParams {
        light: LightDesc::spot(Vec3::new(0.5, 3.0, -0.4), Vec3::NEG_Y),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    check_refracted_mesh(&ctx, "wavy spot", &instances, &vertices, &indices, &spot);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn wavy_water_over_the_default_scene_traces_caustics_maps_like_the_twin() {
    let ctx = Arc::new(validated_context());
    let (instances, grid, scene) = wavy_default_scene();
    let (positions, normals) = caustics_map(&grid, &scene.light, 80);
    let params = CausticsMapParams {
        width: 80,
        height: 80,
        light: LightDesc::from_light(&scene.light),
        ior: Vec3::new(1.331, 1.336, 1.343),
        mask: MASK_OBJECTS,
        flags: all_flags(),
        water: None,
    };
    let maps = check_caustics_map(&ctx, "wavy sun", &instances, &positions, &normals, &params);
    assert_eq!(maps.channels, 3);
    // The walls above the water shade part of it, and reflected light lands on the walls.
    let shadowed = count_status(&maps.refracted, Status::Shadowed);
    let reflected_hits = count_status(&maps.reflected, Status::Hit);
    let bounce_hits = count_status(&maps.one_bounce, Status::Hit);
    eprintln!("shadowed {shadowed}, reflected hits {reflected_hits}, bounce hits {bounce_hits}");
    assert!(shadowed > 0 && reflected_hits > 0 && bounce_hits > 0);
    // Dispersion: the three channels land apart.
    let n = 80 * 80;
    let spread = (0..n)
        .filter(|&i| maps.refracted[i].is_hit() && maps.refracted[i + 2 * n].is_hit())
        .map(|i| (maps.refracted[i].position() - maps.refracted[i + 2 * n].position()).length())
        .fold(0.0f32, f32::max);
    assert!(spread > 1e-3, "red and blue land {spread} m apart");
    // Without culling and dispersion: one channel, nothing shadowed.
    let plain = CausticsMapParams {
        flags: CausticsMapFlags {
            one_bounce: false,
            reflected: true,
            dispersion: false,
            shadow_culling: false,
        },
        ..params
    };
    let maps = check_caustics_map(
        &ctx,
        "wavy sun plain",
        &instances,
        &positions,
        &normals,
        &plain,
    );
    assert_eq!(maps.channels, 1);
    assert!(maps.one_bounce.is_empty());
    assert_eq!(count_status(&maps.refracted, Status::Shadowed), 0);
    // A spot light above the pool.
    let spot_light = Light::Spot {
        position: Vec3::new(0.5, 3.0, -0.4),
        direction: Vec3::NEG_Y,
        cone_angle_deg: 50.0,
        intensity: Vec3::splat(100.0),
    };
    let (positions, normals) = caustics_map(&grid, &spot_light, 48);
    let spot = CausticsMapParams {
        width: 48,
        height: 48,
        light: LightDesc::from_light(&spot_light),
        ..params
    };
    check_caustics_map(&ctx, "wavy spot", &instances, &positions, &normals, &spot);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// Step 1's shadow culling on the default pool: the water next to the walls the sun comes
/// over (+x and -z, 0.6 m above the water) is shadowed; those vertices keep their hits and
/// ratios but carry no light, every other vertex is as without culling, and every backend
/// agrees with the twin vertex by vertex.
#[test]
fn shadow_culling_marks_the_water_the_walls_shade() {
    let ctx = Arc::new(validated_context());
    let (instances, grid, scene) = wavy_default_scene();
    let (vertices, indices) = grid_mesh(&grid);
    let params = RefractedMeshParams {
        light: LightDesc::from_light(&scene.light),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: true,
        bounce: None,
    };
    let culled = check_refracted_mesh(
        &ctx,
        "shadow culling",
        &instances,
        &vertices,
        &indices,
        &params,
    );
    let plain = refracted_mesh_cpu(
        &CpuScene::new(instances.clone()),
        &vertices,
        &indices,
        &RefractedMeshParams {
            shadow_culling: false,
            ..params
        },
    );
    assert_eq!(
        culled.positions, plain.positions,
        "culling keeps the refracted mesh"
    );
    assert_eq!(
        culled.ratios, plain.ratios,
        "culling keeps the compression ratios"
    );
    let mut shadowed = 0;
    for (i, (c, p)) in culled.vertices.iter().zip(&plain.vertices).enumerate() {
        if c.status() == Some(Status::Shadowed) {
            shadowed += 1;
            assert!(p.is_hit(), "vertex {i}: only hits are culled");
            assert_eq!(
                c.transmittance, 0.0,
                "vertex {i}: a shadowed vertex carries no light"
            );
            let at = vertices[i].position();
            // The walls' shadow on the water: 0.6 m x (0.30 / 0.77) = 0.23 m from the +x wall
            // and 0.6 m x (0.57 / 0.77) = 0.44 m from the -z wall, waves aside.
            assert!(
                at.x > 3.6 || at.z < -3.4,
                "vertex {i} at {at} is shadowed away from the walls"
            );
        } else {
            assert_eq!(c, p, "vertex {i}: a lit vertex is as without culling");
        }
    }
    let near_walls = vertices
        .iter()
        .filter(|v| v.position().x > 3.85 || v.position().z < -3.7)
        .count();
    assert!(
        shadowed >= near_walls,
        "{shadowed} shadowed vertices, fewer than the {near_walls} right next to the walls"
    );
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// Dispersion: step 1 refracts one mesh per RGB channel (GPU against the twin channel by
/// channel), each exactly the mesh a run with that channel's IOR alone gives, and the
/// channels land apart. Shadow culling is on (one shadow ray per vertex serves all three),
/// and a second light makes the channels' statuses differ: under a low sun with a red IOR
/// below 1, red meets total internal reflection where green and blue refract, so those
/// vertices must still get their shadow ray.
#[test]
fn dispersion_refracts_one_mesh_per_channel() {
    let ctx = Arc::new(validated_context());
    let (instances, grid, scene) = wavy_default_scene();
    let (vertices, indices) = grid_mesh(&grid);
    let oracle = CpuScene::new(instances.clone());
    let ior = Vec3::new(1.331, 1.336, 1.343);
    let params = RefractedMeshParams {
        light: LightDesc::from_light(&scene.light),
        ior,
        mask: MASK_OBJECTS,
        shadow_culling: true,
        bounce: None,
    };
    assert_eq!(params.channels(), 3);
    assert_eq!(
        RefractedMeshParams {
            ior: Vec3::splat(1.336),
            ..params
        }
        .channels(),
        1,
        "equal IORs are one channel"
    );
    let mesh = check_refracted_mesh(
        &ctx,
        "dispersive sun",
        &instances,
        &vertices,
        &indices,
        &params,
    );
    assert_eq!(mesh.channels, 3);
    let (v, t) = (vertices.len(), indices.len() / 3);
    assert_eq!((mesh.vertices.len(), mesh.ratios.len()), (3 * v, 3 * t));
    for c in 0..3 {
        let single = refracted_mesh_cpu(
            &oracle,
            &vertices,
            &indices,
            &RefractedMeshParams {
                ior: Vec3::splat(ior[c]),
                ..params
            },
        );
        assert_eq!(single.channels, 1);
        assert!(
            mesh.channel(c as u32) == single,
            "channel {c} is not the mesh of its IOR alone"
        );
    }
    // The channels land apart (about 3 mm at the pool's depth for this sun), and their
    // compression ratios differ where the waves focus.
    let (red, blue) = (mesh.channel(0), mesh.channel(2));
    let spread = red
        .positions
        .iter()
        .zip(&blue.positions)
        .filter(|(r, b)| r[3] == 1.0 && b[3] == 1.0)
        .map(|(r, b)| (Vec4::from(*r) - Vec4::from(*b)).truncate().length())
        .fold(0.0f32, f32::max);
    assert!(spread > 1e-3, "red and blue land at most {spread} m apart");
    assert!(
        red.ratios.iter().zip(&blue.ratios).any(|(r, b)| r != b),
        "red and blue have the same compression ratios"
    );
    let shadowed = |m: &RefractedMeshResult| {
        m.vertices
            .iter()
            .map(|r| r.status() == Some(Status::Shadowed))
            .collect::<Vec<_>>()
    };
    assert!(
        shadowed(&red).iter().any(|&s| s),
        "the walls shade some water"
    );
    assert_eq!(
        shadowed(&red),
        shadowed(&blue),
        "one shadow ray per vertex for every channel"
    );

    // A low sun (incidence about 60 degrees, the waves' slopes around it) with a red IOR
    // below 1 (critical angle 60.4 degrees): some vertices reflect red totally and refract
    // green and blue.
    let split = RefractedMeshParams {
        light: LightDesc::directional(sun(30.0, 40.0)),
        ior: Vec3::new(0.87, 1.336, 1.343),
        ..params
    };
    let mesh = check_refracted_mesh(
        &ctx,
        "red total internal reflection",
        &instances,
        &vertices,
        &indices,
        &split,
    );
    let tir = |c: u32| {
        mesh.channel(c)
            .vertices
            .iter()
            .filter(|r| r.status() == Some(Status::TotalInternalReflection))
            .count()
    };
    // Vertices where red reflects totally and blue refracts into light: their shadow ray
    // was traced for blue's sake.
    let (red, blue) = (mesh.channel(0), mesh.channel(2));
    let lit_blue_only = red
        .vertices
        .iter()
        .zip(&blue.vertices)
        .filter(|(r, b)| r.status() == Some(Status::TotalInternalReflection) && b.is_hit())
        .count();
    eprintln!(
        "red TIR at {} vertices, blue at {}; lit in blue alone {lit_blue_only}",
        tir(0),
        tir(2)
    );
    assert!(
        tir(0) > 0 && tir(0) < v,
        "red reflects totally at {} vertices",
        tir(0)
    );
    assert_eq!(tir(2), 0, "blue refracts everywhere");
    assert!(lit_blue_only > 0, "no vertex is lit in blue alone");
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// The water grid as a traced instance (bit [`MASK_WATER`]).
fn water_instance(grid: &WaterGrid) -> InstanceDesc {
    InstanceDesc {
        mesh: Arc::new(grid.to_mesh("water")),
        transform: Affine3A::IDENTITY,
        mask: MASK_WATER,
    }
}

fn bounce_count(mesh: &RefractedMeshResult, status: Status) -> usize {
    mesh.bounce
        .as_ref()
        .unwrap()
        .vertices
        .iter()
        .filter(|r| r.status() == Some(status))
        .count()
}

/// Step 1's one-bounce rays under flat water over a floor, the water in the traced scene:
/// each bounce leaves the floor along the refracted direction mirrored (upward) and meets the
/// water from below, at the mirror image of the refracted path, or leaves past the water's
/// edge and misses; where a triangle's corners all meet the water, the bounce beam's bottom
/// is a copy of its top, so its ratio is the top's share of area across the refracted light,
/// |t.y|. Without the water's bit every bounce misses. GPU against the twin on every backend.
#[test]
fn one_bounce_rays_off_the_floor_stop_at_the_water() {
    let ctx = Arc::new(validated_context());
    let depth = 2.0;
    let water = flat_water(Vec2::ZERO, 0.0, 4.0, 17);
    let grid = water::generate(&water, 0.0);
    let (vertices, indices) = grid_mesh(&grid);
    let mut instances = floor(Vec3::ZERO, -depth);
    instances.push(water_instance(&grid));
    let sun_dir = sun(50.0, 30.0);
    let params = RefractedMeshParams {
        light: LightDesc::directional(sun_dir),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: Some(BounceParams {
            mask: MASK_OBJECTS | MASK_WATER,
        }),
    };
    let mesh = check_refracted_mesh(
        &ctx,
        "bounce to the water",
        &instances,
        &vertices,
        &indices,
        &params,
    );
    let (t_dir, transmittance) = analytic_refraction(sun_dir, 1.33);
    let up = DVec3::new(t_dir.x, -t_dir.y, t_dir.z);
    let bounce = mesh.bounce.as_ref().unwrap();
    let mut hits = 0;
    for (i, b) in bounce.vertices.iter().enumerate() {
        let p = vertices[i].position().as_dvec3();
        let floor_hit = p + t_dir * (depth as f64 / -t_dir.y);
        let surfaced = floor_hit + up * (depth as f64 / up.y);
        let inside = surfaced.x.abs() < 2.0 - 1e-3 && surfaced.z.abs() < 2.0 - 1e-3;
        let outside = surfaced.x.abs() > 2.0 + 1e-3 || surfaced.z.abs() > 2.0 + 1e-3;
        assert!(
            (Vec3::from(b.direction).as_dvec3() - up)
                .abs()
                .max_element()
                < 1e-5
        );
        assert!((b.transmittance as f64 - transmittance).abs() < 1e-5);
        let at = Vec4::from(bounce.positions[i]);
        if inside {
            hits += 1;
            assert_eq!(b.status(), Some(Status::Hit), "vertex {i}");
            assert_eq!(b.instance, 1, "vertex {i} surfaces at the water");
            assert!(
                (at.truncate().as_dvec3() - surfaced).abs().max_element() < 1e-5,
                "vertex {i}: bounce at {at}, expected {surfaced}"
            );
        } else if outside {
            assert_eq!(b.status(), Some(Status::Miss), "vertex {i}");
            assert_eq!(at, Vec4::from(mesh.positions[i]).truncate().extend(0.0));
        }
    }
    assert!(hits > 0 && bounce_count(&mesh, Status::Miss) > 0);
    let cos_t = -t_dir.y as f32;
    let mut full = 0;
    for (t, r) in bounce.ratios.iter().enumerate() {
        let all_hit = indices[3 * t..3 * t + 3]
            .iter()
            .all(|&v| bounce.vertices[v as usize].is_hit());
        if all_hit {
            full += 1;
            assert!(
                (r - cos_t).abs() < 1e-4 * cos_t,
                "bounce triangle {t} ratio {r}, expected {cos_t}"
            );
        } else {
            assert_eq!(*r, 0.0, "bounce triangle {t} with a corner that missed");
        }
    }
    assert!(full > 0);
    // Without the water's bit the bounces rise into an empty sky.
    let sky = RefractedMeshParams {
        bounce: Some(BounceParams { mask: MASK_OBJECTS }),
        ..params
    };
    let mesh = check_refracted_mesh(
        &ctx,
        "bounce to the sky",
        &instances,
        &vertices,
        &indices,
        &sky,
    );
    assert_eq!(bounce_count(&mesh, Status::Miss), vertices.len());
    assert!(
        mesh.bounce
            .as_ref()
            .unwrap()
            .ratios
            .iter()
            .all(|&r| r == 0.0)
    );
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// Step 1's one-bounce rays over the default scene's geometry: the default-like frame (sun,
/// shadow culling, the wavy water in the scene so bounces stop at it from below) and an
/// adversarial one: a low sun with a red IOR below 1 (dispersion, 3 channels; red reflects
/// totally at some vertices: no bounce), one vertex without a normal, shadow culling (the
/// walls shade the water: shadowed vertices bounce all the same) and bounce rays without the
/// water's bit (those rising out of the pool miss). The bounces off the rocks and the
/// terrain mirror about interpolated normals that differ from the facets', so a bounce about
/// the geometric normal would fail the direction bar.
#[test]
fn one_bounce_rays_over_the_default_scene_match_the_twin() {
    let ctx = Arc::new(validated_context());
    let (objects, grid, scene) = wavy_default_scene();
    let (mut vertices, indices) = grid_mesh(&grid);
    let mut instances = objects.clone();
    instances.push(water_instance(&grid));
    let params = RefractedMeshParams {
        light: LightDesc::from_light(&scene.light),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: true,
        bounce: Some(BounceParams {
            mask: MASK_OBJECTS | MASK_WATER,
        }),
    };
    let mesh = check_refracted_mesh(
        &ctx,
        "default bounce",
        &instances,
        &vertices,
        &indices,
        &params,
    );
    let surfaced = mesh
        .bounce
        .as_ref()
        .unwrap()
        .vertices
        .iter()
        .filter(|b| b.is_hit() && b.instance == objects.len() as u32)
        .count();
    eprintln!(
        "default bounce: {} hits ({surfaced} at the water), {} shadowed, {} misses",
        bounce_count(&mesh, Status::Hit),
        bounce_count(&mesh, Status::Shadowed),
        bounce_count(&mesh, Status::Miss)
    );
    assert!(surfaced > 0 && bounce_count(&mesh, Status::Shadowed) > 0);

    vertices[100].normal = Vec4::ZERO;
    let adversarial = RefractedMeshParams {
        light: LightDesc::directional(sun(30.0, 40.0)),
        ior: Vec3::new(0.87, 1.336, 1.343),
        bounce: Some(BounceParams { mask: MASK_OBJECTS }),
        ..params
    };
    let mesh = check_refracted_mesh(
        &ctx,
        "adversarial bounce",
        &instances,
        &vertices,
        &indices,
        &adversarial,
    );
    assert_eq!(mesh.channels, 3);
    let counts = Status::ALL.map(|s| (s, bounce_count(&mesh, s)));
    eprintln!("adversarial bounce statuses: {counts:?}");
    for s in [
        Status::Hit,
        Status::Miss,
        Status::NoBounce,
        Status::Shadowed,
    ] {
        assert!(bounce_count(&mesh, s) > 0, "no bounce with status {s:?}");
    }
    let bounce = mesh.bounce.as_ref().unwrap();
    let n = vertices.len();
    assert_eq!(bounce.vertices[100].status(), Some(Status::NoBounce));
    assert_eq!(bounce.positions[100], mesh.positions[100]);
    let mut into_surface = 0;
    for (j, (b, r)) in bounce.vertices.iter().zip(&mesh.vertices).enumerate() {
        let traced = matches!(r.status(), Some(Status::Hit | Status::Shadowed));
        match r.status() {
            // A refracted hit whose mirror ray the interpolated normal sends into its
            // surface: no bounce, and no light carried.
            _ if traced && b.status() == Some(Status::NoBounce) => {
                into_surface += 1;
                assert_eq!(b.transmittance, 0.0, "record {j}: into the surface");
            }
            Some(Status::Shadowed) => {
                assert!(b.status() == Some(Status::Shadowed) || b.status() == Some(Status::Miss));
                assert_eq!(b.transmittance, 0.0, "record {j}: shadowed");
            }
            Some(Status::Hit) => {
                assert!(b.is_hit() || b.status() == Some(Status::Miss), "record {j}");
                assert_eq!(b.transmittance, r.transmittance, "record {j}: carried");
            }
            _ => assert_eq!(b.status(), Some(Status::NoBounce), "record {j}: {r:?}"),
        }
        if j < n && b.status() == Some(Status::NoBounce) {
            assert_eq!(b.direction, [0.0; 3]);
        }
    }
    // A few, at the spheres' and the terrain's grazing facets.
    eprintln!("adversarial bounce: {into_surface} into their surfaces");
    assert!(
        into_surface < mesh.vertices.len() / 100,
        "{into_surface} into their surfaces"
    );
    // The interpolated normals matter: bounces whose mirror about the facet's normal is
    // another direction by far more than the bar.
    let oracle = CpuScene::new(instances.clone());
    let curved = (0..mesh.vertices.len())
        .filter(|&j| {
            let r = &mesh.vertices[j];
            if !(r.is_hit() || r.status() == Some(Status::Shadowed)) {
                return false;
            }
            let ray = caustics_trace::Ray {
                origin: vertices[j % n].position(),
                direction: Vec3::from(r.direction),
                t_min: 0.0,
                t_max: f32::INFINITY,
                mask: MASK_OBJECTS,
            };
            let hit = oracle.closest_hit(&ray).unwrap();
            let d = Vec3::from(r.direction);
            let facet = caustics_core::optics::reflect(d, hit.geometric_normal);
            (facet - Vec3::from(bounce.vertices[j].direction))
                .abs()
                .max_element()
                > 1e-3
        })
        .count();
    eprintln!("adversarial bounce: {curved} bounces off interpolated normals");
    assert!(curved > 100);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// A wide plane at height `y` (normal +y), tilted `tilt_deg` about +z (toward -x), for the
/// one-bounce tests of step 3.
fn tilted_plane(y: f32, tilt_deg: f32) -> InstanceDesc {
    InstanceDesc {
        mesh: Arc::new(plane()),
        transform: Affine3A::from_scale_rotation_translation(
            Vec3::new(40.0, 1.0, 40.0),
            glam::Quat::from_rotation_z(tilt_deg.to_radians()),
            Vec3::new(0.0, y, 0.0),
        ),
        mask: MASK_OBJECTS,
    }
}

/// Where the ray `o + s d` (s > 0) meets the plane through `q` with normal `n`.
fn plane_hit(o: DVec3, d: DVec3, q: DVec3, n: DVec3) -> DVec3 {
    o + d * ((q - o).dot(n) / d.dot(n))
}

/// A 12 x 12 caustics map of flat water at y = 0 over the 4 x 4 m square at the origin:
/// every texel valid, normal up.
fn flat_map() -> (Vec<Vec4>, Vec<Vec4>) {
    let size = 12;
    let mut positions = Vec::new();
    for y in 0..size {
        for x in 0..size {
            let u = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) / size as f32 - 0.5;
            positions.push(Vec3::new(4.0 * u.x, 0.0, 4.0 * u.y).extend(1.0));
        }
    }
    let normals = vec![Vec4::new(0.0, 1.0, 0.0, 0.0); positions.len()];
    (positions, normals)
}

/// Step 3's one-bounce rays with the water surface in the traced scene
/// (`CausticsMapParams::water`): flat water at y = 0, 20 m wide, over a floor at y = -2 and
/// under a ceiling at y = 1.5. Each bounce leaves the floor along the refracted direction
/// mirrored, meets the water from below at the mirror image of the refracted path, refracts
/// out along the sun's direction mirrored and lands on the ceiling: position, distance (the
/// bounce's path in the water alone, depth / cos theta_t; the refracted ray's is its
/// parent's) and Fresnel factor (T_in T_out, which
/// reciprocity makes T_in^2) against the analytic answer. Without `water` the bounce runs
/// straight through to the ceiling with its whole length as distance. A floor tilted 30
/// degrees under a high sun sends every bounce past the critical angle: mirrored back into
/// the water, it lands on the floor again, its distance both legs, its Fresnel factor T_in.
/// GPU against the twin on every backend.
#[test]
fn one_bounce_caustics_map_rays_leave_the_water() {
    let ctx = Arc::new(validated_context());
    let (depth, ceiling) = (2.0, 1.5);
    let grid = water::generate(&flat_water(Vec2::ZERO, 0.0, 20.0, 9), 0.0);
    let mut instances = floor(Vec3::ZERO, -depth);
    instances.push(tilted_plane(ceiling, 0.0));
    instances.push(water_instance(&grid));
    let (positions, normals) = flat_map();
    let sun_dir = sun(50.0, 30.0);
    let flags = CausticsMapFlags {
        one_bounce: true,
        ..CausticsMapFlags::default()
    };
    let crossing = WaterCrossing {
        instance: 2,
        mask: MASK_WATER,
    };
    let params = CausticsMapParams {
        width: 12,
        height: 12,
        light: LightDesc::directional(sun_dir),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        flags,
        water: Some(crossing),
    };
    let maps = check_caustics_map(&ctx, "leaving", &instances, &positions, &normals, &params);
    let (t, t_in) = analytic_refraction(sun_dir, 1.33);
    let cos_t = -t.y;
    let t_out = 1.0 - fresnel_dielectric(cos_t as f32, 1.33, 1.0) as f64;
    assert!(
        (t_out - t_in).abs() < 1e-6,
        "reciprocity: {t_out} vs {t_in}"
    );
    let (d, depth64) = (sun_dir.as_dvec3().normalize(), depth as f64);
    let mirror = |v: DVec3| DVec3::new(v.x, -v.y, v.z);
    for (i, r) in maps.one_bounce.iter().enumerate() {
        let p = positions[i].truncate().as_dvec3();
        let f = p + t * (depth64 / cos_t);
        let w = f + mirror(t) * (depth64 / cos_t);
        let expect = w + mirror(d) * (ceiling as f64 / -d.y);
        assert_eq!(r.status(), Some(Status::Hit), "texel {i}");
        assert_eq!(r.instance, 1, "texel {i} lands on the ceiling");
        let err = (r.position().as_dvec3() - expect).abs().max_element();
        assert!(
            err < 1e-4,
            "texel {i} lands at {:?}, not {expect}",
            r.position
        );
        let length = depth64 / cos_t;
        assert!(
            (r.distance as f64 - length).abs() < 1e-4 * length,
            "texel {i}: distance {} vs the bounce's path in the water {length}",
            r.distance
        );
        assert!(
            (r.fresnel as f64 - t_in * t_out).abs() < 1e-5,
            "texel {i}: Fresnel {} vs T_in T_out {}",
            r.fresnel,
            t_in * t_out
        );
    }
    // Without the water crossing: straight on, the whole length, no second Fresnel factor.
    let through = CausticsMapParams {
        water: None,
        ..params
    };
    let maps = check_caustics_map(&ctx, "through", &instances, &positions, &normals, &through);
    for (i, r) in maps.one_bounce.iter().enumerate() {
        let p = positions[i].truncate().as_dvec3();
        let f = p + t * (depth64 / cos_t);
        let length = (depth64 + ceiling as f64) / cos_t;
        let expect = f + mirror(t) * length;
        assert_eq!(r.instance, 1, "texel {i}");
        assert!((r.position().as_dvec3() - expect).abs().max_element() < 1e-4);
        assert!((r.distance as f64 - length).abs() < 1e-4 * length);
        assert!((r.fresnel as f64 - t_in).abs() < 1e-5);
    }
    // Total internal reflection: a 5 m tile tilted 30 degrees toward -x under a sun at 80
    // degrees mirrors the refracted rays to 52 degrees from the vertical, past the critical
    // 48.8; the water mirrors them back down, past the tile, onto a floor at y = -4.
    let tilt = 30.0f32;
    let tile = InstanceDesc {
        mesh: Arc::new(plane()),
        transform: Affine3A::from_scale_rotation_translation(
            Vec3::new(5.0, 1.0, 5.0),
            glam::Quat::from_rotation_z(tilt.to_radians()),
            Vec3::new(0.0, -depth, 0.0),
        ),
        mask: MASK_OBJECTS,
    };
    let instances = vec![
        tile,
        tilted_plane(ceiling, 0.0),
        tilted_plane(-4.0, 0.0),
        water_instance(&grid),
    ];
    let high_sun = sun(80.0, 0.0);
    let tir = CausticsMapParams {
        light: LightDesc::directional(high_sun),
        water: Some(WaterCrossing {
            instance: 3,
            ..crossing
        }),
        ..params
    };
    let maps = check_caustics_map(
        &ctx,
        "mirrored back",
        &instances,
        &positions,
        &normals,
        &tir,
    );
    let (t, t_in) = analytic_refraction(high_sun, 1.33);
    let floor_q = DVec3::new(0.0, -depth64, 0.0);
    let floor_n = DVec3::new(
        -(tilt as f64).to_radians().sin(),
        (tilt as f64).to_radians().cos(),
        0.0,
    );
    for (i, r) in maps.one_bounce.iter().enumerate() {
        let p = positions[i].truncate().as_dvec3();
        let f = plane_hit(p, t, floor_q, floor_n);
        let up = t - floor_n * (2.0 * t.dot(floor_n));
        assert!(
            up.y < (1.0 - 1.0 / (1.33f64 * 1.33)).sqrt(),
            "past the critical angle"
        );
        let w = plane_hit(f, up, DVec3::ZERO, DVec3::Y);
        let down = mirror(up);
        let g = plane_hit(w, down, DVec3::new(0.0, -4.0, 0.0), DVec3::Y);
        assert_eq!(r.status(), Some(Status::Hit), "texel {i}");
        assert_eq!(r.instance, 2, "texel {i} lands on the floor");
        let scale = g.abs().max_element().max(1.0);
        assert!(
            (r.position().as_dvec3() - g).abs().max_element() < 1e-4 * scale,
            "texel {i} lands at {:?}, not {g}",
            r.position
        );
        let length = (w - f).length() + (g - w).length();
        assert!(
            (r.distance as f64 - length).abs() < 1e-4 * length,
            "texel {i}: distance {} vs both legs {length}",
            r.distance
        );
        assert!(
            (r.fresnel as f64 - t_in).abs() < 1e-5,
            "texel {i}: Fresnel {}",
            r.fresnel
        );
    }
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// The one-bounce rays over the default scene's pool under wavy water, the water in the
/// traced scene, with dispersion: each channel leaves the water with its own IOR, some
/// bounces land on the walls above the water and some are mirrored back in, all as the twin.
/// Then the water's shading normals come from a buffer of their own
/// (`SceneAttributes::use_vertices`, as the GPU frame reads each frame's water): with the
/// normals tilted 10 degrees there the records match the twin of a water mesh with those
/// normals, and differ from it without the buffer.
#[test]
fn one_bounce_caustics_map_leaves_wavy_water_like_the_twin() {
    let ctx = Arc::new(validated_context());
    let (mut instances, grid, scene) = wavy_default_scene();
    let water_index = instances.len() as u32;
    instances.push(water_instance(&grid));
    let (positions, normals) = caustics_map(&grid, &scene.light, 64);
    let params = CausticsMapParams {
        width: 64,
        height: 64,
        light: LightDesc::from_light(&scene.light),
        ior: Vec3::new(1.331, 1.336, 1.343),
        mask: MASK_OBJECTS,
        flags: all_flags(),
        water: Some(WaterCrossing {
            instance: water_index,
            mask: MASK_WATER,
        }),
    };
    let maps = check_caustics_map(
        &ctx,
        "wavy leaving",
        &instances,
        &positions,
        &normals,
        &params,
    );
    assert_eq!(maps.channels, 3);
    let height = scene.water.height;
    let above = maps
        .one_bounce
        .iter()
        .filter(|r| r.is_hit() && r.position[1] > height + 0.05)
        .count();
    let hits = count_status(&maps.one_bounce, Status::Hit);
    eprintln!("{hits} one-bounce hits, {above} above the water");
    assert!(
        above > 0 && hits > above,
        "{hits} hits, {above} above the water"
    );

    // The water's normals from a buffer of their own.
    let tilt = glam::Quat::from_rotation_z(10f32.to_radians());
    let mut tilted = grid.clone();
    for n in &mut tilted.normals {
        *n = tilt * *n;
    }
    let mut tilted_instances = instances.clone();
    *tilted_instances.last_mut().unwrap() = water_instance(&tilted);
    let plain = CausticsMapParams {
        flags: CausticsMapFlags {
            one_bounce: true,
            ..CausticsMapFlags::default()
        },
        ior: Vec3::splat(1.33),
        ..params
    };
    let want = caustics_map_cpu(
        &CpuScene::new(tilted_instances),
        &positions,
        &normals,
        &plain,
    );
    let untilted = caustics_map_cpu(
        &CpuScene::new(instances.clone()),
        &positions,
        &normals,
        &plain,
    );
    let moved = want
        .one_bounce
        .iter()
        .zip(&untilted.one_bounce)
        .filter(|(a, b)| a.status != b.status || a.position != b.position)
        .count();
    assert!(moved > 100, "the tilt moves {moved} bounce records");
    let mut attributes = SceneAttributes::new(&ctx, &instances).unwrap();
    let buffer = ctx
        .create_buffer_with_data(
            &WaterVertex::from_grid(&tilted),
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "tilted water vertices",
        )
        .unwrap();
    attributes.use_vertices(&ctx, water_index, &buffer).unwrap();
    assert_backends_match(
        &ctx,
        "tilted water",
        &instances,
        &attributes,
        (&positions, &normals),
        &plain,
        &want,
    );
    let mut workload = CausticsMapTrace::new(&ctx).unwrap();
    // Bad requests name the problem.
    let e = attributes
        .use_vertices(&ctx, water_index + 1, &buffer)
        .unwrap_err()
        .to_string();
    assert!(e.contains("instance"), "{e}");
    let small = ctx
        .create_buffer(
            64,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "two water vertices",
        )
        .unwrap();
    let e = attributes
        .use_vertices(&ctx, water_index, &small)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("64 bytes") && e.contains("two water vertices"),
        "{e}"
    );
    let tracer = gpu_tracers(&ctx, &instances).remove(0);
    for (water, needle) in [
        (
            WaterCrossing {
                instance: water_index,
                mask: MASK_OBJECTS,
            },
            "share no bit",
        ),
        (
            WaterCrossing {
                instance: water_index,
                mask: 0,
            },
            "non-zero",
        ),
        (
            WaterCrossing {
                instance: water_index + 1,
                mask: MASK_WATER,
            },
            "CausticsMapParams::water",
        ),
    ] {
        let e = workload
            .run(
                tracer.as_ref(),
                &attributes,
                &positions,
                &normals,
                &CausticsMapParams {
                    water: Some(water),
                    ..plain
                },
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "{e}");
    }
    drop((tracer, workload, attributes, buffer, small));
    assert_clean(Arc::into_inner(ctx).unwrap());
}

fn mesh_all_tir_but(mesh: &RefractedMeshResult, except: usize) {
    for (i, (v, p)) in mesh.vertices.iter().zip(&mesh.positions).enumerate() {
        if i != except {
            assert_eq!(v.status(), Some(Status::TotalInternalReflection));
        }
        assert_eq!((v.direction, v.transmittance, p[3]), ([0.0; 3], 0.0, 0.0));
    }
}

#[test]
fn total_internal_reflection_everywhere() {
    let ctx = Arc::new(validated_context());
    // From air into a medium of relative IOR 0.75 at a grazing 10 degree sun: sin_t = 1.31.
    let water = flat_water(Vec2::ZERO, 0.0, 4.0, 9);
    let (vertices, indices) = grid_mesh(&water::generate(&water, 0.0));
    let instances = floor(Vec3::ZERO, -2.0);
    let sun_dir = sun(10.0, 0.0);
    assert!(refract(sun_dir, Vec3::Y, 1.0, 0.75).direction().is_none());
    let params = RefractedMeshParams {
        light: LightDesc::directional(sun_dir),
        ior: Vec3::splat(0.75),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    // One vertex without a usable normal counts as no water.
    let mut vertices = vertices;
    vertices[40].normal = Vec4::ZERO;
    let mesh = check_refracted_mesh(&ctx, "tir", &instances, &vertices, &indices, &params);
    assert_eq!(mesh.vertices[40].status(), Some(Status::NoWater));
    mesh_all_tir_but(&mesh, 40);
    assert!(mesh.ratios.iter().all(|&r| r == 0.0));
    let positions: Vec<Vec4> = vertices.iter().map(|v| v.position().extend(1.0)).collect();
    let normals = vec![Vec4::Y; positions.len()];
    let map = CausticsMapParams {
        width: 9,
        height: 9,
        light: params.light,
        ior: Vec3::new(0.74, 0.75, 0.76),
        mask: MASK_OBJECTS,
        flags: all_flags(),
        water: None,
    };
    let maps = check_caustics_map(&ctx, "tir", &instances, &positions, &normals, &map);
    assert_eq!(
        count_status(&maps.refracted, Status::TotalInternalReflection),
        3 * 81
    );
    assert_eq!(
        count_status(&maps.one_bounce, Status::TotalInternalReflection),
        3 * 81
    );
    // Everything is reflected (and rises into an empty sky).
    assert!(
        maps.reflected
            .iter()
            .all(|r| r.status() == Some(Status::Miss) && r.fresnel == 1.0)
    );
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn light_from_below_the_surface_enters_nowhere() {
    let ctx = Arc::new(validated_context());
    let water = flat_water(Vec2::ZERO, 0.0, 4.0, 9);
    let (vertices, indices) = grid_mesh(&water::generate(&water, 0.0));
    let instances = floor(Vec3::ZERO, -2.0);
    let positions: Vec<Vec4> = vertices.iter().map(|v| v.position().extend(1.0)).collect();
    let normals = vec![Vec4::Y; positions.len()];
    for (name, light) in [
        (
            "sun from below",
            LightDesc::directional(Vec3::new(0.2, 1.0, 0.1)),
        ),
        (
            "spot below",
            LightDesc::spot(Vec3::new(0.3, -1.0, 0.2), Vec3::Y),
        ),
    ] {
        let params = RefractedMeshParams {
            light,
            ior: Vec3::splat(1.33),
            mask: MASK_OBJECTS,
            shadow_culling: false,
            bounce: None,
        };
        let mesh = check_refracted_mesh(&ctx, name, &instances, &vertices, &indices, &params);
        assert!(
            mesh.vertices
                .iter()
                .all(|v| v.status() == Some(Status::FromBelow))
        );
        assert!(mesh.ratios.iter().all(|&r| r == 0.0));
        let map = CausticsMapParams {
            width: 9,
            height: 9,
            light,
            ior: Vec3::splat(1.33),
            mask: MASK_OBJECTS,
            flags: all_flags(),
            water: None,
        };
        let maps = check_caustics_map(&ctx, name, &instances, &positions, &normals, &map);
        for records in [&maps.refracted, &maps.one_bounce, &maps.reflected] {
            assert!(
                records
                    .iter()
                    .all(|r| r.status() == Some(Status::FromBelow))
            );
        }
    }
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn rays_that_miss_everything() {
    let ctx = Arc::new(validated_context());
    let (instances, grid, scene) = wavy_default_scene();
    let (vertices, indices) = grid_mesh(&grid);
    // A mask no instance has.
    let params = RefractedMeshParams {
        light: LightDesc::from_light(&scene.light),
        ior: Vec3::splat(1.33),
        mask: 0x4,
        shadow_culling: false,
        bounce: None,
    };
    let mesh = check_refracted_mesh(&ctx, "masked out", &instances, &vertices, &indices, &params);
    assert!(
        mesh.vertices
            .iter()
            .all(|v| v.status() == Some(Status::Miss))
    );
    assert!(
        mesh.vertices
            .iter()
            .all(|v| v.distance == 0.0 && v.instance == NO_HIT)
    );
    assert!(mesh.positions.iter().all(|p| p[3] == 0.0));
    assert!(mesh.ratios.iter().all(|&r| r == 0.0));
    let (positions, normals) = caustics_map(&grid, &scene.light, 24);
    let map = CausticsMapParams {
        width: 24,
        height: 24,
        light: params.light,
        ior: Vec3::splat(1.33),
        mask: 0x4,
        flags: all_flags(),
        water: None,
    };
    let maps = check_caustics_map(&ctx, "masked out", &instances, &positions, &normals, &map);
    let valid = positions.iter().filter(|p| p.w == 1.0).count();
    assert_eq!(count_status(&maps.refracted, Status::Miss), valid);
    assert_eq!(count_status(&maps.one_bounce, Status::NoBounce), valid);
    assert_eq!(count_status(&maps.reflected, Status::Miss), valid);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn one_valid_texel_and_none() {
    let ctx = Arc::new(validated_context());
    let instances = floor(Vec3::ZERO, -2.0);
    let mut positions = vec![Vec4::new(0.1, 0.0, 0.2, 0.0); 7 * 5];
    let normals = vec![Vec4::Y; positions.len()];
    let mut params = CausticsMapParams {
        width: 7,
        height: 5,
        light: LightDesc::directional(sun(60.0, 10.0)),
        ior: Vec3::new(1.32, 1.33, 1.34),
        mask: MASK_OBJECTS,
        flags: all_flags(),
        water: None,
    };
    let maps = check_caustics_map(
        &ctx,
        "no valid texel",
        &instances,
        &positions,
        &normals,
        &params,
    );
    for records in [&maps.refracted, &maps.one_bounce, &maps.reflected] {
        assert_eq!(records.len(), 3 * 35);
        assert!(
            records
                .iter()
                .all(|r| *r == CausticsMapHit::empty(Status::NoWater, 0.0))
        );
    }
    positions[23].w = 1.0;
    let maps = check_caustics_map(
        &ctx,
        "one valid texel",
        &instances,
        &positions,
        &normals,
        &params,
    );
    for c in 0..3 {
        for i in 0..35 {
            let r = maps.refracted[i + 35 * c];
            assert_eq!(r.is_hit(), i == 23, "texel {i} channel {c}");
        }
    }
    // A 1 x 1 map.
    params.width = 1;
    params.height = 1;
    let one = [positions[23]];
    let maps = check_caustics_map(&ctx, "1x1 map", &instances, &one, &normals[..1], &params);
    assert_eq!(maps.refracted.len(), 3);
    assert!(maps.refracted.iter().all(|r| r.is_hit()));
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn moved_instances_move_hits_and_normals() {
    let ctx = Arc::new(validated_context());
    let place = |angle: f32, x: f32| {
        Affine3A::from_scale_rotation_translation(
            Vec3::splat(0.8),
            glam::Quat::from_euler(glam::EulerRot::XYZ, 0.4, angle, 0.2),
            Vec3::new(x, -1.0, 0.1),
        )
    };
    let mut instances = floor(Vec3::ZERO, -2.0);
    instances.push(InstanceDesc {
        mesh: Arc::new(caustics_core::scene::primitives::sphere(10)),
        transform: place(0.0, -0.6),
        mask: MASK_OBJECTS,
    });
    let water = flat_water(Vec2::ZERO, 0.0, 3.0, 24);
    let (vertices, indices) = grid_mesh(&water::generate(&water, 0.0));
    let positions: Vec<Vec4> = vertices.iter().map(|v| v.position().extend(1.0)).collect();
    let normals = vec![Vec4::Y; positions.len()];
    let light = LightDesc::directional(sun(55.0, 200.0));
    let mesh_params = RefractedMeshParams {
        light,
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    let map_params = CausticsMapParams {
        width: 24,
        height: 24,
        light,
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        flags: CausticsMapFlags {
            one_bounce: true,
            ..CausticsMapFlags::default()
        },
        water: None,
    };
    let mut mesh = RefractedMesh::new(&ctx).unwrap();
    let mut maps = CausticsMapTrace::new(&ctx).unwrap();
    for mut tracer in gpu_tracers(&ctx, &instances) {
        let b = tracer.backend();
        let mut oracle = CpuScene::new(instances.clone());
        let mut attributes = SceneAttributes::new(&ctx, &instances).unwrap();
        let mut before: Option<CausticsMapResult> = None;
        for (frame, transform) in [place(0.0, -0.6), place(1.1, 0.5)].into_iter().enumerate() {
            let moved = [instances[0].transform, transform];
            tracer.update_transforms(&moved).unwrap();
            attributes.update_transforms(&ctx, &moved).unwrap();
            oracle.update_transforms(&moved).unwrap();
            let name = format!("moved frame {frame} [{b}]");
            let got = mesh
                .run(tracer.as_ref(), None, &vertices, &indices, &mesh_params)
                .unwrap();
            let want = refracted_mesh_cpu(&oracle, &vertices, &indices, &mesh_params);
            assert_meshes_agree(&name, &vertices, &indices, &light, &got, &want);
            let got = maps
                .run(
                    tracer.as_ref(),
                    &attributes,
                    &positions,
                    &normals,
                    &map_params,
                )
                .unwrap();
            let want = caustics_map_cpu(&oracle, &positions, &normals, &map_params);
            assert_maps_agree(&name, &got, &want);
            let on_sphere = got.refracted.iter().filter(|r| r.instance == 1).count();
            assert!(
                on_sphere > 10,
                "{name}: {on_sphere} texels land on the sphere"
            );
            if let Some(before) = &before {
                let moved_normals = before
                    .refracted
                    .iter()
                    .zip(&got.refracted)
                    .filter(|(a, b)| a.instance == 1 && b.instance == 1)
                    .filter(|(a, b)| (a.normal() - b.normal()).length() > 0.1)
                    .count();
                assert!(moved_normals > 0, "{name}: the sphere's normals turned");
            }
            before = Some(got);
        }
    }
    drop((mesh, maps));
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn visibility_matches_the_twin() {
    let ctx = Arc::new(validated_context());
    let (instances, _, scene) = wavy_default_scene();
    let oracle = CpuScene::new(instances.clone());
    // Points over the pool floor and in mid-water, some invalid.
    let mut points = Vec::new();
    let mut targets = Vec::new();
    for j in 0..40 {
        for i in 0..40 {
            let x = -3.9 + 7.8 * i as f32 / 39.0;
            let z = -3.9 + 7.8 * j as f32 / 39.0;
            let w = if (i + j) % 17 == 0 { 0.0 } else { 1.0 };
            points.push(Vec4::new(x, -2.5 + 1e-3, z, w));
            targets.push(Vec4::new(-z, 0.3, x, 1.0));
        }
    }
    let light = LightDesc::from_light(&scene.light);
    let mut workload = Visibility::new(&ctx).unwrap();
    for tracer in gpu_tracers(&ctx, &instances) {
        for (name, toward) in [
            ("toward the sun", Toward::light(&light)),
            ("toward a point", Toward::Point(Vec3::new(0.3, -0.5, 0.2))),
            ("toward per-point targets", Toward::PerPoint),
        ] {
            let got = workload
                .run(
                    tracer.as_ref(),
                    &points,
                    &targets,
                    toward,
                    1e-3,
                    MASK_OBJECTS,
                )
                .unwrap();
            let want = visibility_cpu(&oracle, &points, &targets, toward, 1e-3, MASK_OBJECTS);
            let differ = got.iter().zip(&want).filter(|(g, w)| g != w).count();
            let visible = want.iter().filter(|&&v| v == 1).count();
            eprintln!(
                "visibility {name} [{}]: {visible} of {} visible, {differ} differ",
                tracer.backend(),
                want.len()
            );
            assert!(
                differ as f64 <= 0.001 * want.len() as f64,
                "{name}: {differ} differ"
            );
            assert!(
                visible > 0 && visible < want.len(),
                "{name}: a mix of lit and shaded"
            );
            for (k, p) in points.iter().enumerate() {
                if p.w == 0.0 {
                    assert_eq!(got[k], 0, "invalid points are not visible");
                }
            }
        }
    }
    drop(workload);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn outputs_grow_and_recording_into_a_caller_command_buffer_reads_device_buffers() {
    let ctx = Arc::new(validated_context());
    let instances = floor(Vec3::ZERO, -2.0);
    let tracer = create_tracer(
        Some(&ctx),
        TraceChoice::Backend(TraceBackend::ComputeBvh),
        &instances,
        &SceneOptions::default(),
    )
    .unwrap();
    let oracle = CpuScene::new(instances.clone());
    let mut workload = RefractedMesh::new(&ctx).unwrap();
    let params = RefractedMeshParams {
        light: LightDesc::directional(sun(40.0, 70.0)),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    // Small, then larger, then small again: the buffers grow and the prefix stays right.
    for resolution in [3, 12, 5] {
        let water = flat_water(Vec2::ZERO, 0.0, 3.0, resolution);
        let (vertices, indices) = grid_mesh(&water::generate(&water, 0.0));
        let got = workload
            .run(tracer.as_ref(), None, &vertices, &indices, &params)
            .unwrap();
        let want = refracted_mesh_cpu(&oracle, &vertices, &indices, &params);
        assert_meshes_agree(
            &format!("resolution {resolution}"),
            &vertices,
            &indices,
            &params.light,
            &got,
            &want,
        );
    }
    // The caller's own device-local buffers and command buffer.
    let water = flat_water(Vec2::ZERO, 0.0, 3.0, 6);
    let (vertices, indices) = grid_mesh(&water::generate(&water, 0.0));
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
    let vb = ctx
        .create_buffer_with_data(
            &vertices,
            usage,
            MemoryLocation::GpuOnly,
            "test water vertices",
        )
        .unwrap();
    let ib = ctx
        .create_buffer_with_data(
            &indices,
            usage,
            MemoryLocation::GpuOnly,
            "test water indices",
        )
        .unwrap();
    let inputs = RefractedMeshInputs {
        vertices: &vb,
        indices: &ib,
        vertex_count: vertices.len() as u32,
        triangle_count: (indices.len() / 3) as u32,
        params,
        attributes: None,
    };
    let ratios: Vec<f32> = {
        let w = &mut workload;
        let t = tracer.as_ref();
        let out = ctx
            .submit_and_wait("test frame", move |cmd| w.record(cmd, t, &inputs))
            .unwrap()
            .unwrap();
        assert_eq!(out.triangle_count, inputs.triangle_count);
        ctx.read_back::<f32>(out.ratios).unwrap()[..indices.len() / 3].to_vec()
    };
    let want = refracted_mesh_cpu(&oracle, &vertices, &indices, &params);
    assert_eq!(ratios.len(), want.ratios.len());
    for (g, w) in ratios.iter().zip(&want.ratios) {
        assert!(close(*g, *w, 1e-4));
    }
    drop((vb, ib, workload, tracer));
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn bad_inputs_are_clear_errors() {
    let ctx = Arc::new(validated_context());
    let instances = floor(Vec3::ZERO, -2.0);
    let water = flat_water(Vec2::ZERO, 0.0, 3.0, 4);
    let (vertices, indices) = grid_mesh(&water::generate(&water, 0.0));
    let gpu = create_tracer(
        Some(&ctx),
        TraceChoice::Backend(TraceBackend::ComputeBvh),
        &instances,
        &SceneOptions::default(),
    )
    .unwrap();
    let cpu = create_tracer(
        Some(&ctx),
        TraceChoice::Backend(TraceBackend::Cpu),
        &instances,
        &SceneOptions::default(),
    )
    .unwrap();
    let mut mesh = RefractedMesh::new(&ctx).unwrap();
    let good = RefractedMeshParams {
        light: LightDesc::directional(sun(40.0, 0.0)),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    let message = |e: WorkloadError| e.to_string();
    let e = message(
        mesh.run(cpu.as_ref(), None, &vertices, &indices, &good)
            .unwrap_err(),
    );
    assert!(e.contains("cpu") && e.contains("twin"), "{e}");
    for ior in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        let e = message(
            mesh.run(
                gpu.as_ref(),
                None,
                &vertices,
                &indices,
                &RefractedMeshParams {
                    ior: Vec3::splat(ior),
                    ..good
                },
            )
            .unwrap_err(),
        );
        assert!(e.contains("IOR"), "{e}");
    }
    let dark = RefractedMeshParams {
        light: LightDesc::directional(Vec3::ZERO),
        ..good
    };
    let e = message(
        mesh.run(gpu.as_ref(), None, &vertices, &indices, &dark)
            .unwrap_err(),
    );
    assert!(e.contains("light"), "{e}");
    let e = message(
        mesh.run(gpu.as_ref(), None, &vertices, &indices[..4], &good)
            .unwrap_err(),
    );
    assert!(e.contains("triangles"), "{e}");
    // A vertex buffer too small for the count.
    let small = ctx
        .create_buffer(
            64,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "small",
        )
        .unwrap();
    let inputs = RefractedMeshInputs {
        vertices: &small,
        indices: &small,
        vertex_count: 100,
        triangle_count: 1,
        params: good,
        attributes: None,
    };
    let e = ctx
        .submit_and_wait("bad", |cmd| {
            mesh.record(cmd, gpu.as_ref(), &inputs).map(|_| ())
        })
        .unwrap()
        .unwrap_err()
        .to_string();
    assert!(e.contains("small") && e.contains("3200"), "{e}");
    // Caustics maps: empty size, wrong slice lengths.
    let attributes = SceneAttributes::new(&ctx, &instances).unwrap();
    // One-bounce rays: a mask that culls everything, no attributes, the wrong attributes.
    let bounce = |mask| RefractedMeshParams {
        bounce: Some(BounceParams { mask }),
        ..good
    };
    let e = message(
        mesh.run(
            gpu.as_ref(),
            Some(&attributes),
            &vertices,
            &indices,
            &bounce(0),
        )
        .unwrap_err(),
    );
    assert!(
        e.contains("BounceParams::mask") && e.contains("is 0"),
        "{e}"
    );
    let e = message(
        mesh.run(
            gpu.as_ref(),
            None,
            &vertices,
            &indices,
            &bounce(MASK_OBJECTS),
        )
        .unwrap_err(),
    );
    assert!(
        e.contains("scene attributes") && e.contains("RefractedMeshInputs::attributes"),
        "{e}"
    );
    let empty = SceneAttributes::new(&ctx, &[]).unwrap();
    let e = message(
        mesh.run(
            gpu.as_ref(),
            Some(&empty),
            &vertices,
            &indices,
            &bounce(MASK_OBJECTS),
        )
        .unwrap_err(),
    );
    assert!(e.contains("same InstanceDesc list"), "{e}");
    drop(empty);
    let mut maps = CausticsMapTrace::new(&ctx).unwrap();
    let params = CausticsMapParams {
        width: 0,
        height: 4,
        light: good.light,
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        flags: CausticsMapFlags::default(),
        water: None,
    };
    let e = message(
        maps.run(gpu.as_ref(), &attributes, &[], &[], &params)
            .unwrap_err(),
    );
    assert!(e.contains("0x4"), "{e}");
    let params = CausticsMapParams { width: 2, ..params };
    let e = message(
        maps.run(
            gpu.as_ref(),
            &attributes,
            &[Vec4::ZERO; 3],
            &[Vec4::ZERO; 8],
            &params,
        )
        .unwrap_err(),
    );
    assert!(e.contains("8 positions"), "{e}");
    let empty = SceneAttributes::new(&ctx, &[]).unwrap();
    let e = message(
        maps.run(
            gpu.as_ref(),
            &empty,
            &[Vec4::ZERO; 8],
            &[Vec4::ZERO; 8],
            &params,
        )
        .unwrap_err(),
    );
    assert!(e.contains("same InstanceDesc list"), "{e}");
    drop(empty);
    let mut vis = Visibility::new(&ctx).unwrap();
    let e = message(
        vis.run(
            gpu.as_ref(),
            &[Vec4::ONE],
            &[],
            Toward::Direction(Vec3::ZERO),
            0.0,
            1,
        )
        .unwrap_err(),
    );
    assert!(e.contains("direction"), "{e}");
    let e = message(
        vis.run(gpu.as_ref(), &[Vec4::ONE], &[], Toward::PerPoint, 0.0, 1)
            .unwrap_err(),
    );
    assert!(e.contains("targets"), "{e}");
    drop((small, attributes, maps, vis, mesh, gpu, cpu));
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// A floor whose interpolated normals tilt `tilt_deg` about +z from its facets' (+y), as a
/// smooth low-poly mesh's do, 2 m under flat water at y = 0.
fn tilted_normal_floor(tilt_deg: f32) -> InstanceDesc {
    let n = glam::Quat::from_rotation_z(-tilt_deg.to_radians()) * Vec3::Y;
    let y = -2.0;
    let positions = vec![
        Vec3::new(-20.0, y, -20.0),
        Vec3::new(20.0, y, -20.0),
        Vec3::new(20.0, y, 20.0),
        Vec3::new(-20.0, y, 20.0),
    ];
    let mesh = Mesh::new(
        "tilted floor",
        positions,
        Some(vec![n; 4]),
        Some(vec![0, 2, 1, 0, 3, 2]),
    )
    .unwrap();
    InstanceDesc {
        mesh: Arc::new(mesh),
        transform: Affine3A::IDENTITY,
        mask: MASK_OBJECTS,
    }
}

/// Where a smooth mesh's interpolated normal tilts so far from its facet that the mirror of
/// the arriving light points into the surface, no bounce leaves (caustics-reference's
/// `mirror_direction` drops it; before, the ray started into the floor and passed through
/// it). Under a sun at 80 degrees the refracted light arrives 7.5 degrees off the vertical:
/// a normal tilted 50 degrees toward it mirrors that light 17 degrees below the floor, every
/// texel and vertex `NoBounce` in step 3's map and step 1's bounce mesh; tilted 10 degrees
/// it mirrors it 62 degrees above, and every bounce leaves (and misses: nothing is above).
/// GPU against the twin on every backend.
#[test]
fn a_bounce_into_its_surface_is_dropped() {
    let ctx = Arc::new(validated_context());
    let (positions, normals) = flat_map();
    let grid = water::generate(&flat_water(Vec2::ZERO, 0.0, 4.0, 9), 0.0);
    let (vertices, indices) = grid_mesh(&grid);
    let light = LightDesc::directional(sun(80.0, 0.0));
    for (tilt, into) in [(50.0, true), (10.0, false)] {
        let instances = vec![tilted_normal_floor(tilt)];
        let name = format!("normals tilted {tilt}");
        let map = CausticsMapParams {
            width: 12,
            height: 12,
            light,
            ior: Vec3::splat(1.33),
            mask: MASK_OBJECTS,
            flags: CausticsMapFlags {
                one_bounce: true,
                ..CausticsMapFlags::default()
            },
            water: None,
        };
        let maps = check_caustics_map(&ctx, &name, &instances, &positions, &normals, &map);
        let mesh = check_refracted_mesh(
            &ctx,
            &name,
            &instances,
            &vertices,
            &indices,
            &RefractedMeshParams {
                light,
                ior: Vec3::splat(1.33),
                mask: MASK_OBJECTS,
                shadow_culling: false,
                bounce: Some(BounceParams { mask: MASK_OBJECTS }),
            },
        );
        assert_eq!(count_status(&maps.refracted, Status::Hit), 144, "{name}");
        let want = if into { Status::NoBounce } else { Status::Miss };
        assert_eq!(count_status(&maps.one_bounce, want), 144, "{name}: map");
        let bounce = mesh.bounce.as_ref().unwrap();
        let dropped = bounce
            .vertices
            .iter()
            .filter(|r| r.status() == Some(want))
            .count();
        assert_eq!(dropped, vertices.len(), "{name}: step 1");
        if into {
            assert!(
                bounce.ratios.iter().all(|&r| r == 0.0),
                "{name}: no bounce beams"
            );
        }
    }
    assert_clean(Arc::into_inner(ctx).unwrap());
}
