//! `caustics-trace`: ray tracing against the scene.
//!
//! Today this is the CPU backend, [`cpu::CpuScene`]: a two-level BVH (one obvhs BVH2 per mesh,
//! one over instances) with closest-hit and any-hit queries that report instance and
//! primitive ids. It is the oracle the GPU backends are checked against.

pub mod cpu;

pub use cpu::{CpuScene, Hit, InstanceDesc, Ray, TraceError};
