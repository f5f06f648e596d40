//! The water mesh as the GPU passes read it: one [`WaterVertex`] per grid vertex.
//!
//! Input: a [`WaterGrid`]. Output: `Vec<WaterVertex>` (the struct lives in
//! [`crate::shader_types`] with the other shader-shared types) for a vertex (and storage) buffer; the
//! grid's `indices` are the index buffer unchanged (u32, three per triangle, triangle `t`
//! at indices `3t..3t + 3`). The GLSL side is `shaders/common/water_vertex.glsl`.
//!
//! Layout (std430 and vertex input alike, 32 bytes per vertex): `vec4 position` (world
//! space, w = 1) at byte 0, `vec4 normal` (world space, unit, w = 0) at byte 16. Using vec4
//! for both keeps the std430 array stride equal to the struct size with no hidden padding,
//! so the same buffer serves as vertex input (`R32G32B32_SFLOAT` attributes at offsets 0 and
//! 16, stride 32) and as a storage buffer for compute passes.

pub use crate::shader_types::WaterVertex;

use super::WaterGrid;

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

    use crate::scene::{SurfaceKind, Water};

    #[test]
    fn gpu_vertices_follow_the_grid() {
        let water = Water {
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
            assert_eq!(g.position, p.extend(1.0).to_array());
            assert_eq!(g.normal, [0.0, 1.0, 0.0, 0.0]);
        }
    }
}
