//! The water mesh of one frame on the GPU, as the raster passes read it.
//!
//! Input: a [`WaterGrid`] (world-space positions, unit normals, u32 triangle indices).
//! Output: [`WaterMeshBuffers`]: a device-local vertex buffer of [`WaterVertex`] (32 bytes
//! each, layout in `caustics_core::water::gpu`) and the index buffer unchanged, both usable
//! as vertex/index input and as storage buffers; and [`grid_bounds`], the box the light view
//! is fitted to.

use caustics_core::water::{WaterGrid, WaterVertex};
use caustics_gpu::{Buffer, Context, GpuError, MemoryLocation, vk};
use glam::Vec3;

/// The water mesh's vertex and index buffers.
pub struct WaterMeshBuffers {
    /// `WaterVertex[vertex_count]`.
    pub vertices: Buffer,
    /// `uint[index_count]`, three per triangle.
    pub indices: Buffer,
    pub vertex_count: u32,
    pub index_count: u32,
}

impl WaterMeshBuffers {
    /// Uploads `grid` (waited for), naming the buffers `"<name> vertices"` and `"<name> indices"`.
    pub fn upload(ctx: &Context, grid: &WaterGrid, name: &str) -> Result<Self, GpuError> {
        if grid.positions.len() != grid.normals.len() || grid.indices.is_empty() {
            return Err(GpuError::Invalid(format!(
                "water mesh `{name}` has {} positions, {} normals and {} indices: it needs one \
                 normal per position and at least one triangle",
                grid.positions.len(),
                grid.normals.len(),
                grid.indices.len()
            )));
        }
        let vertex_count = u32::try_from(grid.positions.len())
            .map_err(|_| GpuError::Invalid(format!("water mesh `{name}` has too many vertices")))?;
        let index_count = u32::try_from(grid.indices.len())
            .map_err(|_| GpuError::Invalid(format!("water mesh `{name}` has too many indices")))?;
        let vertices: Vec<WaterVertex> = grid.gpu_vertices();
        let vertices = ctx.create_buffer_with_data(
            &vertices,
            vk::BufferUsageFlags::VERTEX_BUFFER | vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            &format!("{name} vertices"),
        )?;
        let indices = ctx.create_buffer_with_data(
            &grid.indices,
            vk::BufferUsageFlags::INDEX_BUFFER | vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            &format!("{name} indices"),
        )?;
        Ok(Self {
            vertices,
            indices,
            vertex_count,
            index_count,
        })
    }
}

/// The axis-aligned box of the grid's positions, `None` for an empty grid. With the water's
/// mean height it gives the light view: `LightView::from_bounds(light, min, max, height)`.
pub fn grid_bounds(grid: &WaterGrid) -> Option<(Vec3, Vec3)> {
    let first = *grid.positions.first()?;
    Some(
        grid.positions
            .iter()
            .fold((first, first), |(lo, hi), p| (lo.min(*p), hi.max(*p))),
    )
}
