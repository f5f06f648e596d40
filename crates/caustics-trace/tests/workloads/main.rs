//! The trace workloads of steps 1 and 3 (refracted water mesh, caustics-map traces) and the
//! visibility query on the machine's device (lavapipe in CI), validation on, on every GPU trace
//! backend it has, against their CPU twins; every test ends with no validation error or leak.

mod map_bar;
mod mesh_bar;
mod scenes;

mod adversarial;
mod errors;
mod flat_water;
mod map_bounce;
mod mesh_bounce;
mod recording;
mod visibility;
mod wavy;

use std::sync::Arc;

use caustics_gpu::{Context, TraceBackend};
use caustics_trace::{InstanceDesc, SceneOptions, TraceChoice, Tracer, create_tracer};
use glam::Vec3;

pub const MASK_OBJECTS: u32 = 2;
/// The water surface's bit where a test puts it in the traced scene (for bounce rays that
/// stop at it from below).
pub const MASK_WATER: u32 = 1;

/// A tracer for every GPU backend the device has, in preference order; a backend the
/// device advertises but cannot make fails the test.
pub fn gpu_tracers(ctx: &Arc<Context>, instances: &[InstanceDesc]) -> Vec<Box<dyn Tracer>> {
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

pub fn close(a: f32, b: f32, relative: f32) -> bool {
    (a - b).abs() <= relative * a.abs().max(b.abs()) || a == b
}

pub fn vec_close(a: [f32; 3], b: [f32; 3], tolerance: f32) -> bool {
    (Vec3::from(a) - Vec3::from(b)).abs().max_element() <= tolerance
}
