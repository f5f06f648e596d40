//! The water mesh as the GPU passes read it: one [`WaterVertex`] per grid vertex.
//!
//! Input: a [`WaterGrid`]. Output: `Vec<WaterVertex>` for a vertex (and storage) buffer; the
//! grid's `indices` are the index buffer unchanged (u32, three per triangle, triangle `t`
//! at indices `3t..3t + 3`). The GLSL side is `struct WaterVertex` in
//! `shaders/common/generated/shader_types.glsl` ([`crate::shader_types::GLSL`]).
//!
//! Layout (std430 and vertex input alike, 32 bytes per vertex): `vec4 position` (world
//! space, w = 1) at byte 0, `vec4 normal` (world space, unit, w = 0) at byte 16. Using vec4
//! for both keeps the std430 array stride equal to the struct size with no hidden padding,
//! so the same buffer serves as vertex input (`R32G32B32_SFLOAT` attributes at offsets 0 and
//! 16, stride 32) and as a storage buffer for compute passes.

use glam::{Vec3, Vec4};

use super::WaterGrid;

crate::gpu_struct! {
    /// One water vertex (32 bytes): world-space position (w = 1), then world-space unit
    /// normal up into the air (w = 0).
    #[derive(Debug, Default, PartialEq)]
    pub struct WaterVertex {
        /// World-space position, w = 1.
        pub position: Vec4,
        /// World-space unit normal, w = 0.
        pub normal: Vec4,
    }
}

impl WaterVertex {
    /// The vertex at `position` with unit `normal`.
    pub fn new(position: Vec3, normal: Vec3) -> WaterVertex {
        WaterVertex {
            position: position.extend(1.0),
            normal: normal.extend(0.0),
        }
    }

    /// The world-space position.
    pub fn position(&self) -> Vec3 {
        self.position.truncate()
    }

    /// The world-space normal.
    pub fn normal(&self) -> Vec3 {
        self.normal.truncate()
    }

    /// The grid's vertices in this layout (its index buffer is used as it is); the same as
    /// [`WaterGrid::gpu_vertices`].
    pub fn from_grid(grid: &WaterGrid) -> Vec<WaterVertex> {
        grid.gpu_vertices()
    }
}

impl WaterGrid {
    /// The vertices in the GPU layout, in vertex order.
    pub fn gpu_vertices(&self) -> Vec<WaterVertex> {
        self.positions
            .iter()
            .zip(&self.normals)
            .map(|(&p, &n)| WaterVertex::new(p, n))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use glam::{Vec2, Vec3};

    use super::*;
    use crate::scene::{SurfaceKind, Water};

    #[test]
    fn gpu_vertices_follow_the_grid() {
        let water = Water {
            ripples: Vec::new(),
            height: 0.5,
            center: Vec2::ZERO,
            size: Vec2::new(2.0, 4.0),
            resolution: 3,
            ior: Vec3::splat(1.33),
            surface: SurfaceKind::Flat,
            time: 0.0,
        };
        let grid = super::super::generate(&water, 0.0);
        let v = grid.gpu_vertices();
        assert_eq!(v.len(), 9);
        assert_eq!(bytemuck::cast_slice::<_, u8>(&v).len(), 9 * 32);
        for (g, p) in v.iter().zip(&grid.positions) {
            assert_eq!(g.position, p.extend(1.0));
            assert_eq!(g.normal, Vec4::new(0.0, 1.0, 0.0, 0.0));
        }
    }
}
