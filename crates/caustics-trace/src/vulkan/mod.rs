//! The Vulkan trace backends on `caustics-gpu`.
//!
//! - [`accel`]: [`GpuScene`], the scene's meshes, BLASes and TLAS (from the same
//!   `InstanceDesc`s as the CPU scene), with per-frame transform updates.
//! - [`ray_query`]: [`RayQueryTracer`], a compute shader that traces `GpuRay` records with
//!   `rayQueryEXT` and writes `GpuHit` records.

pub mod accel;
pub mod ray_query;

pub use accel::GpuScene;
pub use ray_query::RayQueryTracer;
