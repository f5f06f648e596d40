//! `caustics-trace`: ray tracing against the scene.
//!
//! The CPU backend, [`cpu::CpuScene`], is a two-level BVH (one obvhs BVH2 per mesh,
//! one over instances) with closest-hit and any-hit queries that report instance and
//! primitive ids. It is the oracle the GPU backends are checked against. [`gpu_types`] holds
//! the ray and hit records the GPU backends share, and the oracle's answers in that form.
//! [`vulkan`] holds the GPU scene (acceleration structures) and the ray-query tracer;
//! [`compute_bvh`] the compute-shader BVH tracer that runs on every Vulkan device.

pub mod compute_bvh;
pub mod cpu;
pub mod gpu_types;
pub mod tracer;
pub mod vulkan;
pub mod workloads;

pub use cpu::{CpuScene, Hit, InstanceDesc, Ray, TraceError, object_instances};
pub use tracer::{
    CpuTracer, SceneSummary, TraceChoice, Tracer, TracerError, create_tracer, preferred_backends,
    self_test,
};
