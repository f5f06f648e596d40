//! The CPU trace backend: a two-level obvhs BVH with closest-hit and any-hit queries.

use std::sync::Arc;

use caustics_core::mesh::Mesh;
use glam::{Affine3A, Vec2, Vec3};

/// One instance of a mesh in the scene.
#[derive(Clone, Debug)]
pub struct InstanceDesc {
    pub mesh: Arc<Mesh>,
    pub transform: Affine3A,
    /// Visibility mask: a ray sees this instance only when `ray.mask & mask != 0`
    /// (as Vulkan's cull mask).
    pub mask: u32,
}

/// A ray with its valid interval and cull mask.
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub origin: Vec3,
    /// Need not be normalised; `t` is measured in units of its length.
    pub direction: Vec3,
    pub t_min: f32,
    pub t_max: f32,
    pub mask: u32,
}

/// The closest hit of a ray.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    pub t: f32,
    /// Index into the `InstanceDesc` slice the scene was built from.
    pub instance: u32,
    /// Triangle index within the instance's mesh.
    pub primitive: u32,
    /// Barycentrics (u, v): weights of the triangle's second and third corners.
    pub barycentrics: Vec2,
    pub position: Vec3,
    /// World-space geometric normal, unit, on the side the triangle winds counter-clockwise.
    pub geometric_normal: Vec3,
    /// World-space interpolated vertex normal, unit.
    pub shading_normal: Vec3,
}

pub struct CpuScene {}
