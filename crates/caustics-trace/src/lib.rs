//! `caustics-trace`: ray tracing against the scene.
//!
//! The CPU backend, [`cpu::CpuScene`], is a two-level BVH (one obvhs BVH2 per mesh,
//! one over instances) with closest-hit and any-hit queries that report instance and
//! primitive ids. It is the oracle the GPU backends are checked against. [`gpu_types`] holds
//! the ray and hit records the GPU backends share, and the oracle's answers in that form.
//! [`vulkan`] holds the GPU scene (acceleration structures) and the two hardware tracers on
//! it, ray query (compute shader) and ray-tracing pipeline (`vkCmdTraceRaysKHR`, for GPUs
//! without ray queries); [`compute_bvh`] the compute-shader BVH tracer that runs on every
//! Vulkan device; [`tracer`] the [`Tracer`] trait over all four and the automatic backend
//! choice. Every scene takes the same [`SceneOptions`]; meshes it declares deformable (water,
//! cloth) take new vertex positions each frame through `update_mesh_positions`, which refits
//! their BVH.
//!
//! [`workloads`] is what the method traces, through the trait on any GPU backend, recorded
//! into the caller's command buffer: step 1's refracted water mesh with compression ratios,
//! per channel under dispersion ([`workloads::RefractedMesh`]), step 3's refracted, one-bounce and reflected caustics maps
//! with dispersion and shadow culling ([`workloads::CausticsMapTrace`]), the any-hit
//! visibility query ([`workloads::Visibility`]) and the shading attributes hit records need
//! ([`workloads::SceneAttributes`]); each has a CPU twin over [`CpuScene`] that is its test
//! oracle. [`object_instances`] turns a scene's objects into the instances every backend
//! takes.

pub mod compute_bvh;
pub mod cpu;
pub mod gpu_types;
pub mod tracer;
pub mod vulkan;
pub mod workloads;

use caustics_core::gpu_layout::{GpuStruct, Header, Item};

pub use cpu::{
    CpuScene, Hit, InstanceDesc, Ray, SceneOptions, TraceError, mesh_indices, object_instances,
};
pub use tracer::{
    CpuTracer, SceneSummary, TraceChoice, Tracer, TracerError, create_tracer, preferred_backends,
    self_test,
};

/// The GLSL of the trace backends' push constants and bindings,
/// `shaders/common/generated/trace.glsl` (shaders/trace/).
const TRACE_GLSL: Header = Header {
    name: "trace",
    doc: "The push constants and bindings of the GPU trace backends (shaders/trace/).",
    items: &[
        Item::Consts(&vulkan::accel::SCENE_SET_BINDINGS),
        Item::Consts(&compute_bvh::STACK_GLSL),
        Item::Members(&vulkan::ray_query::RayQueryPush::LAYOUT),
        Item::Members(&vulkan::rt_pipeline::RtPipelinePush::LAYOUT),
        Item::Members(&compute_bvh::ComputeBvhPush::LAYOUT),
    ],
};

/// The GLSL headers of this crate's shared structs and constants, which `cargo xtask codegen`
/// writes under `shaders/common/generated/`.
pub fn glsl_headers() -> Vec<Header> {
    let mut headers = vec![gpu_types::GLSL, TRACE_GLSL];
    headers.extend(workloads::GLSL_HEADERS);
    headers
}
