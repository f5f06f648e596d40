//! Choosing and checking trace backends for `render --trace`, `info [--trace]` and
//! `bench --trace`.
//!
//! Inputs: a `--trace` or `--backends` value, the Vulkan context when there is one, and the
//! scene's objects. Outputs: a tracer from `caustics_trace::create_tracer`, or an error that
//! names what is missing: the Vulkan extension a device lacks, or the reason a backend could
//! not be made (whatever `create_tracer` says, so a backend that is not built yet reads as
//! unavailable with its own words and needs no change here when it lands). Shaders: none
//! of its own; the backends' self-tests run theirs.

use std::sync::Arc;

use anyhow::{Result, anyhow};
use caustics_core::scene::Scene;
use caustics_gpu::{Context, Features, TraceBackend};
use caustics_trace::{
    InstanceDesc, SceneOptions, TraceChoice, Tracer, TracerError, create_tracer, self_test,
};

/// Parses a `--trace` value (`auto` or a backend name) for clap.
pub fn parse_choice(s: &str) -> std::result::Result<TraceChoice, String> {
    s.parse::<TraceChoice>().map_err(|e| e.to_string())
}

/// Parses one backend name of a `--backends` list for clap; `auto` is not a backend.
pub fn parse_backend(s: &str) -> std::result::Result<TraceBackend, String> {
    match s.parse::<TraceChoice>() {
        Ok(TraceChoice::Backend(b)) => Ok(b),
        Ok(TraceChoice::Auto) => Err(
            "`auto` is not a backend here: name backends (rt-pipeline, ray-query, compute-bvh, \
             cpu), or leave --backends out to run every one this device has"
                .to_string(),
        ),
        Err(e) => Err(e.to_string()),
    }
}

/// The Vulkan extensions `backend` needs that the device lacks; empty when it has them all
/// (compute-bvh and cpu need none).
pub fn missing_extensions(features: &Features, backend: TraceBackend) -> Vec<&'static str> {
    let needs: &[(&'static str, bool)] = match backend {
        TraceBackend::RtPipeline => &[
            (
                "VK_KHR_acceleration_structure",
                features.acceleration_structure,
            ),
            ("VK_KHR_ray_tracing_pipeline", features.ray_tracing_pipeline),
        ],
        TraceBackend::RayQuery => &[
            (
                "VK_KHR_acceleration_structure",
                features.acceleration_structure,
            ),
            ("VK_KHR_ray_query", features.ray_query),
        ],
        TraceBackend::ComputeBvh | TraceBackend::Cpu => &[],
    };
    needs
        .iter()
        .filter(|(_, present)| !present)
        .map(|(name, _)| *name)
        .collect()
}

/// Why `backend` cannot run on this device for want of extensions, or `None` when the
/// device has what it needs. Checked before `create_tracer` so the message names the
/// extension whatever the backend's own error says.
pub fn lacks(ctx: &Context, backend: TraceBackend) -> Option<String> {
    let missing = missing_extensions(ctx.features(), backend);
    if missing.is_empty() {
        return None;
    }
    Some(format!(
        "device `{}` lacks {}, which the {backend} trace backend needs",
        ctx.device_info().name,
        missing.join(" and ")
    ))
}

/// The error for asking by name for a backend this device cannot run.
pub fn unavailable(backend: TraceBackend, reason: &str) -> anyhow::Error {
    anyhow!(
        "--trace {backend} cannot run here: {reason}; choose another (`caustics info` lists \
         the trace backends this device runs)"
    )
}

/// The tracer for `instances` by `choice`: `create_tracer`, with a named backend the device
/// lacks turned into an error naming the missing extension first.
pub fn make(
    ctx: Option<&Arc<Context>>,
    choice: TraceChoice,
    instances: &[InstanceDesc],
) -> Result<Box<dyn Tracer>> {
    if let (Some(ctx), TraceChoice::Backend(b)) = (ctx, choice)
        && let Some(reason) = lacks(ctx, b)
    {
        return Err(unavailable(b, &reason));
    }
    create_tracer(ctx, choice, instances, &SceneOptions::default()).map_err(|e| match (choice, e) {
        // A self-test failure already says what to do; other errors get the backend named.
        (_, e @ TracerError::SelfTest { .. }) => e.into(),
        (TraceChoice::Backend(b), e) => unavailable(b, &e.to_string()),
        (TraceChoice::Auto, e) => e.into(),
    })
}

/// What `caustics info` says about one backend on this device.
pub enum Status {
    /// It can be made; the self-test against the oracle passed (`Ok`) or failed (`Err`,
    /// with the details). The CPU backend is the oracle and has no self-test.
    Available(std::result::Result<(), String>),
    /// It cannot be made here, and why.
    Unavailable(String),
}

/// Probes `backend` on `ctx`: the extension check, then the self-test, which makes the
/// backend first, so a backend that cannot be made reports that error as unavailable.
pub fn probe(ctx: &Arc<Context>, backend: TraceBackend) -> Status {
    if backend == TraceBackend::Cpu {
        return Status::Available(Ok(()));
    }
    if let Some(reason) = lacks(ctx, backend) {
        return Status::Unavailable(reason);
    }
    match self_test(ctx, backend) {
        Ok(()) => Status::Available(Ok(())),
        Err(TracerError::SelfTest { details, .. }) => Status::Available(Err(details)),
        Err(e) => Status::Unavailable(e.to_string()),
    }
}

/// The scene's objects at time 0 as trace instances: what the GPU renderer's caustic rays
/// are traced against (the water surface is where those rays start, so it is not included).
pub fn scene_instances(scene: &Scene) -> Vec<InstanceDesc> {
    scene
        .objects
        .iter()
        .flat_map(|object| {
            let world = object.world_transform(0.0);
            object.parts.iter().map(move |part| InstanceDesc {
                mesh: part.mesh.clone(),
                transform: world * part.local,
                mask: 0xff,
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missing_extensions_are_named() {
        let none = Features::default();
        assert_eq!(
            missing_extensions(&none, TraceBackend::RtPipeline),
            [
                "VK_KHR_acceleration_structure",
                "VK_KHR_ray_tracing_pipeline"
            ]
        );
        // The H100's case: acceleration structures and the pipeline, no ray queries.
        let rt_only = Features {
            acceleration_structure: true,
            ray_tracing_pipeline: true,
            ..Features::default()
        };
        assert_eq!(
            missing_extensions(&rt_only, TraceBackend::RayQuery),
            ["VK_KHR_ray_query"]
        );
        assert!(missing_extensions(&rt_only, TraceBackend::RtPipeline).is_empty());
        for b in [TraceBackend::ComputeBvh, TraceBackend::Cpu] {
            assert!(missing_extensions(&none, b).is_empty());
        }
        // The names agree with the feature probe's own notion of support.
        for f in [none, rt_only] {
            for b in TraceBackend::ALL {
                assert_eq!(missing_extensions(&f, b).is_empty(), f.supports(b), "{b}");
            }
        }
    }

    #[test]
    fn backend_lists_refuse_auto_and_unknown_names() {
        assert_eq!(parse_backend("compute-bvh"), Ok(TraceBackend::ComputeBvh));
        assert!(parse_backend("auto").unwrap_err().contains("not a backend"));
        assert!(parse_backend("optix").unwrap_err().contains("optix"));
        assert_eq!(parse_choice("auto"), Ok(TraceChoice::Auto));
    }
}
