//! `caustics-trace`: ray tracing against the scene.
//!
//! Today this is the CPU backend, [`cpu::CpuScene`]: a two-level BVH (one obvhs BVH2 per mesh,
//! one over instances) with closest-hit and any-hit queries that report instance and
//! primitive ids. It is the oracle the GPU backends are checked against. [`gpu_types`] holds
//! the ray and hit records the GPU backends share, and the oracle's answers in that form.

pub mod compute_bvh;
pub mod cpu;
pub mod gpu_types;

pub use cpu::{CpuScene, Hit, InstanceDesc, Ray, TraceError};
