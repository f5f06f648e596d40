//! The bar for step 3's caustics-map records, GPU against the twin: the same status on every
//! record, the same ids on >= 99.9 %; where the ids agree, distance, position and normal within
//! 1e-4, Fresnel factors within 1e-5 (1e-3 for one-bounce records that left the water).

use std::sync::Arc;

use caustics_core::shader_types::CausticsMapHit;
use caustics_gpu::Context;
use caustics_trace::workloads::{
    CausticsMapParams, CausticsMapResult, CausticsMapTrace, SceneAttributes, caustics_map_cpu,
};
use caustics_trace::{CpuScene, InstanceDesc};
use glam::Vec4;

use crate::{gpu_tracers, vec_close};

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

pub fn assert_maps_agree(name: &str, got: &CausticsMapResult, want: &CausticsMapResult) {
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

/// Runs step 3 on every GPU backend and compares each with the twin; returns the twin's.
pub fn check_caustics_map(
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
pub fn assert_backends_match(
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
