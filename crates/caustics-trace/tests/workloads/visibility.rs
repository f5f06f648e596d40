//! The visibility query toward the sun, a point and per-point targets, against its twin.

use std::sync::Arc;

use caustics_core::shader_types::LightDesc;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_trace::CpuScene;
use caustics_trace::workloads::{Toward, Visibility, visibility_cpu};
use glam::{Vec3, Vec4};

use crate::scenes::wavy_default_scene;
use crate::{MASK_OBJECTS, gpu_tracers};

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
