//! The scene's shading attributes on the GPU: what a hit record needs beyond the tracer's ids
//! and barycentrics to report the interpolated vertex normal in world space.
//!
//! Input: the same `&[InstanceDesc]` the tracer was made from. Outputs: three device-local
//! buffers: every distinct mesh's vertices (object-space `vec4 position, vec4 normal`,
//! 32 bytes each) and indices (u32), concatenated, and one [`InstanceAttributes`] record
//! (80 bytes) per instance with the columns of its normal matrix (inverse transpose of the
//! linear part, as the CPU oracle uses) and the device addresses of its mesh's vertices and
//! indices. Shaders reach the table by its device address ([`SceneAttributes::table`]) and
//! read it with `scene_normals` (shading and geometric normals; `scene_shading_normal` and
//! `scene_geometric_normal` give one each) of `shaders/common/scene_attributes.glsl`, whose
//! struct's members are generated from [`InstanceAttributes`].

use std::collections::HashMap;

use ash::vk;
use caustics_core::gpu_layout::{GpuStruct, Header, Item};
use caustics_core::mesh::Mesh;
use caustics_core::water::WaterVertex;
use caustics_gpu::{Buffer, Context, MemoryLocation};
use glam::Affine3A;

use super::{Result, WorkloadError};
use crate::cpu::InstanceDesc;

caustics_core::gpu_struct! {
    /// One instance's record: 80 bytes, std430 (GLSL `InstanceAttributes`).
    #[derive(Debug, Default, PartialEq)]
    pub struct InstanceAttributes {
        /// Columns of the inverse transpose of the instance's linear part (w unused).
        pub normal_to_world: [[f32; 4]; 3] as [vec4; 3],
        /// Device address of the mesh's first vertex (`vec4 position, vec4 normal`).
        pub vertices: u64 as AttributeVertices,
        /// Device address of the mesh's first index.
        pub indices: u64 as AttributeIndices,
        pub vertex_count: u32,
        pub triangle_count: u32,
        pub pad0: u32,
        pub pad1: u32,
    }
}

caustics_core::gpu_struct! {
    /// One mesh vertex in object space, 32 bytes (the layout of a [`WaterVertex`] too,
    /// whose buffers [`SceneAttributes::use_vertices`] puts in a mesh's place).
    #[derive(Debug, Default, PartialEq)]
    struct AttributeVertex {
        /// xyz position, w 1.
        position: [f32; 4],
        /// xyz unit normal, w 0.
        normal: [f32; 4],
    }
}

const _: () = assert!(size_of::<AttributeVertex>() == size_of::<WaterVertex>());

/// The records' GLSL, `shaders/common/generated/scene_attributes.glsl`: the vertex as a
/// struct, the instance record as a member list, as its members name the buffer-reference
/// types `scene_attributes.glsl` declares first.
pub(crate) const GLSL: Header = Header {
    name: "scene_attributes",
    doc: "The mesh vertices and per-instance shading attributes of the trace workloads (std430).",
    items: &[
        Item::Struct(&AttributeVertex::LAYOUT),
        Item::Members(&InstanceAttributes::LAYOUT),
    ],
};

/// Where one distinct mesh sits in the concatenated buffers.
#[derive(Clone, Copy, Debug)]
struct MeshSlot {
    first_vertex: u64,
    first_index: u64,
    vertex_count: u32,
    triangle_count: u32,
}

/// Per-instance shading attributes on the GPU; see the module header.
pub struct SceneAttributes {
    vertices: Buffer,
    indices: Buffer,
    table: Buffer,
    /// The mesh slot of each instance.
    instance_slots: Vec<MeshSlot>,
    /// Each instance's transform, as last given.
    transforms: Vec<Affine3A>,
    /// Per instance, the device address of vertices that replace its mesh slot's
    /// ([`SceneAttributes::use_vertices`]).
    vertex_overrides: Vec<Option<u64>>,
}

impl SceneAttributes {
    /// Uploads every distinct mesh once (instances sharing an `Arc<Mesh>` share it) and the
    /// instance table.
    pub fn new(ctx: &Context, instances: &[InstanceDesc]) -> Result<SceneAttributes> {
        let mut unique: HashMap<*const Mesh, MeshSlot> = HashMap::new();
        let mut vertex_data: Vec<AttributeVertex> = Vec::new();
        let mut index_data: Vec<u32> = Vec::new();
        let mut instance_slots = Vec::with_capacity(instances.len());
        for inst in instances {
            let mesh = &inst.mesh;
            let slot = *unique
                .entry(std::sync::Arc::as_ptr(mesh))
                .or_insert_with(|| {
                    let slot = MeshSlot {
                        first_vertex: vertex_data.len() as u64,
                        first_index: index_data.len() as u64,
                        vertex_count: mesh.positions.len() as u32,
                        triangle_count: mesh.triangle_count() as u32,
                    };
                    for (p, n) in mesh.positions.iter().zip(&mesh.normals) {
                        vertex_data.push(AttributeVertex {
                            position: p.extend(1.0).to_array(),
                            normal: n.extend(0.0).to_array(),
                        });
                    }
                    index_data.extend_from_slice(&mesh.indices);
                    slot
                });
            instance_slots.push(slot);
        }
        if vertex_data.len() > u32::MAX as usize || index_data.len() > u32::MAX as usize {
            return Err(WorkloadError::BadInput {
                workload: "scene attributes",
                problem: format!(
                    "{} vertices and {} indices exceed the 2^32 a shader can index; split the \
                     scene",
                    vertex_data.len(),
                    index_data.len()
                ),
            });
        }
        // Zero-length buffers do not exist; an empty scene gets one unused element.
        if vertex_data.is_empty() {
            vertex_data.push(AttributeVertex::default());
        }
        if index_data.is_empty() {
            index_data.push(0);
        }
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let vertices = ctx.create_buffer_with_data(
            &vertex_data,
            usage,
            MemoryLocation::GpuOnly,
            "scene attributes vertices",
        )?;
        let indices = ctx.create_buffer_with_data(
            &index_data,
            usage,
            MemoryLocation::GpuOnly,
            "scene attributes indices",
        )?;
        // Host-visible, so that moving the instances rewrites it in place: on a discrete GPU
        // a device-local table took a staging submission and a host wait every frame of a
        // scene with animated objects (measured on an H200, BENCHMARKS.md "GPU"). It is a few
        // hundred bytes, read through the caches.
        let table = ctx.create_buffer(
            (instances.len().max(1) * size_of::<InstanceAttributes>()) as u64,
            usage,
            MemoryLocation::CpuToGpu,
            "scene attributes instances",
        )?;
        let mut attributes = SceneAttributes {
            vertices,
            indices,
            table,
            vertex_overrides: vec![None; instance_slots.len()],
            instance_slots,
            transforms: Vec::new(),
        };
        let transforms: Vec<Affine3A> = instances.iter().map(|i| i.transform).collect();
        attributes.update_transforms(ctx, &transforms)?;
        Ok(attributes)
    }

    /// Rewrites the normal matrices after instances moved: one transform per instance, in
    /// the order they were given (as [`crate::Tracer::update_transforms`]). The table is
    /// host-visible and rewritten in place, with no submission, so the caller must not have
    /// pending work reading it.
    pub fn update_transforms(&mut self, ctx: &Context, transforms: &[Affine3A]) -> Result<()> {
        if transforms.len() != self.instance_slots.len() {
            return Err(WorkloadError::BadInput {
                workload: "scene attributes",
                problem: format!(
                    "update_transforms got {} transforms for {} instances; pass one per \
                     instance, in order",
                    transforms.len(),
                    self.instance_slots.len()
                ),
            });
        }
        self.transforms = transforms.to_vec();
        self.write_table(ctx)
    }

    /// Reads instance `instance`'s vertices from `vertices` from now on, instead of the copy
    /// made from its mesh: for a deforming mesh whose vertices a pass rewrites every frame
    /// (the water surface). `vertices` holds the mesh's vertices in order, 32 bytes each
    /// (`vec4 position, vec4 normal` in the instance's object space, as
    /// `caustics_core::water::WaterVertex`), with the mesh's triangles unchanged; it must
    /// stay alive while shaders read the table. Rewrites the table in place, as
    /// [`SceneAttributes::update_transforms`].
    pub fn use_vertices(&mut self, ctx: &Context, instance: u32, vertices: &Buffer) -> Result<()> {
        let Some(slot) = self.instance_slots.get(instance as usize) else {
            return Err(WorkloadError::BadInput {
                workload: "scene attributes",
                problem: format!(
                    "use_vertices names instance {instance} of {}",
                    self.instance_slots.len()
                ),
            });
        };
        let needed = u64::from(slot.vertex_count) * size_of::<AttributeVertex>() as u64;
        if vertices.size() < needed {
            return Err(WorkloadError::BadInput {
                workload: "scene attributes",
                problem: format!(
                    "`{}` has {} bytes, but instance {instance}'s {} vertices need {needed}",
                    vertices.name(),
                    vertices.size(),
                    slot.vertex_count
                ),
            });
        }
        self.vertex_overrides[instance as usize] = Some(vertices.device_address());
        self.write_table(ctx)
    }

    /// Uploads the instance table from the transforms and vertex sources.
    fn write_table(&mut self, ctx: &Context) -> Result<()> {
        let vertex_base = self.vertices.device_address();
        let index_base = self.indices.device_address();
        let mut records: Vec<InstanceAttributes> = self
            .transforms
            .iter()
            .zip(&self.instance_slots)
            .zip(&self.vertex_overrides)
            .map(|((t, slot), vertices)| {
                // As the oracle's Placement: the inverse transpose of the linear part. A
                // singular transform gives non-finite columns; such instances are never hit.
                let m = t.matrix3.inverse().transpose();
                InstanceAttributes {
                    normal_to_world: [m.x_axis, m.y_axis, m.z_axis]
                        .map(|c| glam::Vec3::from(c).extend(0.0).to_array()),
                    vertices: vertices.unwrap_or(
                        vertex_base + slot.first_vertex * size_of::<AttributeVertex>() as u64,
                    ),
                    indices: index_base + slot.first_index * 4,
                    vertex_count: slot.vertex_count,
                    triangle_count: slot.triangle_count,
                    pad0: 0,
                    pad1: 0,
                }
            })
            .collect();
        if records.is_empty() {
            records.push(InstanceAttributes::default());
        }
        Ok(ctx.upload_slice(&mut self.table, &records)?)
    }

    /// The instance table (an array of [`InstanceAttributes`]).
    pub fn table(&self) -> &Buffer {
        &self.table
    }

    pub fn instance_count(&self) -> u32 {
        self.instance_slots.len() as u32
    }
}
