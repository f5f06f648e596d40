//! The scene on the GPU: vertex and index buffers, one bottom-level acceleration structure
//! (BLAS) per distinct mesh and a top-level one (TLAS) over the instances.
//!
//! Inputs: a [`Context`] with VK_KHR_acceleration_structure and the same `&[InstanceDesc]`
//! a [`crate::CpuScene`] is built from. Output: a [`GpuScene`] whose TLAS any
//! hardware-traced backend (ray queries, ray-tracing pipelines) traces, bound through the
//! scene's descriptor set (binding 0, one `ACCELERATION_STRUCTURE_KHR`, compute stage and,
//! on devices with ray-tracing pipelines, ray generation stage) or by its device address.
//!
//! Conventions, matching the CPU oracle (`cpu.rs`):
//! * Instances that share an `Arc<Mesh>` share one BLAS and one pair of buffers.
//! * Instance `i` gets `instanceCustomIndex = i` (hits report the index into the slice given
//!   to [`GpuScene::new`]) and its affine as a row-major 3x4 `VkTransformMatrixKHR`.
//! * Triangles are double-sided (`TRIANGLE_FACING_CULL_DISABLE`) and opaque.
//! * Every `InstanceDesc::mask` fits Vulkan's 8 bits ([`GpuScene::new`] refuses others), so
//!   the cull mask `ray.mask & 0xff` passes exactly what the CPU's `ray.mask & mask != 0` does.
//! * An instance whose transform is not finite and invertible gets mask 0 and an identity
//!   transform (no NaN reaches the build): it is never hit, as on the CPU. An empty scene
//!   builds a TLAS of zero instances, which every ray misses.
//! * The TLAS lives in world space shifted by [`GpuScene::origin`] (the centre of the
//!   instances' translations at build): translations are stored as `translation - origin`,
//!   shaders trace `ray.origin - origin`, and `t` is unchanged. Drivers carry rays into
//!   object space by a full inverse affine, which at 1e4 cancels three decimal digits;
//!   shifted, a scene far from the origin keeps the precision of one near it (the oracle
//!   subtracts the translation first).
//!
//! Moving objects: [`GpuScene::update_transforms`] rewrites the instance records and rebuilds
//! the TLAS in place (same handle, same descriptor set), reusing the BLASes.
//!
//! Deforming meshes (same topology, moving vertices): a mesh in
//! [`SceneOptions::deformable_meshes`] gets an `ALLOW_UPDATE` BLAS, a host-visible staging
//! buffer for its positions (in object space, as at build) and a share of one update scratch
//! (the largest `updateScratchSize`). [`GpuScene::write_mesh_positions`] fills the staging,
//! [`GpuScene::record_mesh_refit`] records the copy and an in-place BLAS update (`mode =
//! UPDATE`), and [`GpuScene::record_rebuild`] the TLAS rebuild that must follow;
//! [`GpuScene::update_mesh_positions`] does all three in one submission. Only listed meshes
//! pay for `ALLOW_UPDATE` (drivers may build a larger BLAS that traces more slowly) and for
//! the staging; an update keeps the BLAS's topology, so a mesh whose shape changes
//! completely traces best after a fresh build (a new scene).

use std::collections::HashMap;
use std::sync::Arc;

use ash::{khr, vk};
use bytemuck::{Pod, Zeroable};
use caustics_core::mesh::Mesh;
use caustics_gpu::{Buffer, Context, GpuError, MemoryLocation, Result};
use glam::{Affine3A, Vec3};

use crate::InstanceDesc;
use crate::cpu::{
    MeshSlot, SceneOptions, TraceError, check_deformable, check_positions, deformable_flags,
};

/// The largest instance count: `instanceCustomIndex` has 24 bits.
pub const MAX_INSTANCES: usize = 1 << 24;

/// The largest instance mask Vulkan can hold (8 bits).
pub const MAX_MASK: u32 = 0xff;

/// `VkAccelerationStructureInstanceKHR` as plain bytes (64, no padding), so it can be
/// written into a mapped buffer without ash's bit-packed wrapper types.
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
struct InstanceRecord {
    /// Row-major 3x4 object-to-world matrix.
    transform: [f32; 12],
    /// `instanceCustomIndex` in bits 0..24, `mask` in bits 24..32.
    custom_index_and_mask: u32,
    /// `instanceShaderBindingTableRecordOffset` in bits 0..24, flags in bits 24..32.
    sbt_offset_and_flags: u32,
    /// Device address of the instance's BLAS.
    blas_address: u64,
}

const _: () = assert!(std::mem::size_of::<InstanceRecord>() == 64);
const _: () = assert!(
    std::mem::size_of::<InstanceRecord>()
        == std::mem::size_of::<vk::AccelerationStructureInstanceKHR>()
);

/// An acceleration structure and the buffer holding it, destroyed together.
struct AccelStructure {
    loader: khr::acceleration_structure::Device,
    raw: vk::AccelerationStructureKHR,
    address: vk::DeviceAddress,
    /// Declared after `raw` is destroyed (in `Drop`), so the storage outlives the handle.
    _storage: Buffer,
}

impl Drop for AccelStructure {
    fn drop(&mut self) {
        // SAFETY: every submission through the context is waited for, so no build or trace
        // uses the structure now; the storage buffer is freed after this, by field order.
        unsafe { self.loader.destroy_acceleration_structure(self.raw, None) };
    }
}

/// A scratch buffer whose device address is rounded up to
/// `minAccelerationStructureScratchOffsetAlignment`.
struct Scratch {
    _buffer: Buffer,
    address: vk::DeviceAddress,
}

/// One distinct mesh on the GPU.
struct GpuMesh {
    name: String,
    vertices: Buffer,
    indices: Buffer,
    vertex_count: u32,
    triangle_count: u32,
    blas: AccelStructure,
    /// Host-visible copy source for new positions; `Some` exactly for deformable meshes,
    /// whose BLAS is built with `ALLOW_UPDATE`.
    staging: Option<Buffer>,
}

impl GpuMesh {
    fn flags(&self) -> vk::BuildAccelerationStructureFlagsKHR {
        blas_flags(self.staging.is_some())
    }
}

/// The scene's geometry and acceleration structures on the GPU; see the module header.
pub struct GpuScene {
    device: ash::Device,
    /// The shader stages that trace the scene, for the build barriers.
    shader_stages: vk::PipelineStageFlags,
    loader: khr::acceleration_structure::Device,
    meshes: Vec<GpuMesh>,
    /// Which entry of `meshes` each instance uses.
    instance_mesh: Vec<u32>,
    masks: Vec<u8>,
    transforms: Vec<Affine3A>,
    /// World position of the TLAS's origin; see the module header.
    origin: Vec3,
    /// `max(instances, 1)` instance records, host-visible, rewritten by `write_transforms`.
    instance_buffer: Buffer,
    tlas: AccelStructure,
    /// Kept for TLAS rebuilds, so moving objects allocates nothing per frame.
    tlas_scratch: Scratch,
    /// Scratch for BLAS updates, sized for the largest deformable mesh; `None` when no mesh
    /// is deformable. Refits are separated by barriers, so they can share it.
    update_scratch: Option<Scratch>,
    set_layout: vk::DescriptorSetLayout,
    descriptor_pool: vk::DescriptorPool,
    descriptor_set: vk::DescriptorSet,
}

impl Drop for GpuScene {
    fn drop(&mut self) {
        // SAFETY: submissions are waited for, so the set is unused; freeing the pool frees
        // the set. The device outlives this because the buffers below still hold it.
        unsafe {
            self.device
                .destroy_descriptor_pool(self.descriptor_pool, None);
            self.device
                .destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

/// The acceleration-structure entry points, or an error naming the missing extension.
fn loader(ctx: &Context, what: &str) -> Result<khr::acceleration_structure::Device> {
    match (
        &ctx.extensions().acceleration_structure,
        ctx.features().acceleration_structure,
    ) {
        (Some(l), true) => Ok(l.clone()),
        _ => Err(GpuError::Unsupported {
            what: what.to_string(),
            hint: format!(
                "device `{}` lacks VK_KHR_acceleration_structure; use the compute-BVH or CPU \
                 trace backend, or a driver with acceleration structures (lavapipe from Mesa \
                 >= 24.2 has them)",
                ctx.device_info().name
            ),
        }),
    }
}

/// `minAccelerationStructureScratchOffsetAlignment` of the device.
fn scratch_alignment(ctx: &Context) -> u64 {
    let mut as_props = vk::PhysicalDeviceAccelerationStructurePropertiesKHR::default();
    let mut props = vk::PhysicalDeviceProperties2::default().push_next(&mut as_props);
    // SAFETY: the struct belongs to an enabled extension of this physical device.
    unsafe {
        ctx.instance()
            .get_physical_device_properties2(ctx.physical_device(), &mut props)
    };
    u64::from(as_props.min_acceleration_structure_scratch_offset_alignment).max(1)
}

fn align_up(x: u64, align: u64) -> u64 {
    x.div_ceil(align) * align
}

fn vk_error(what: String) -> impl FnOnce(vk::Result) -> GpuError {
    move |result| GpuError::Vulkan { what, result }
}

/// The shader stages that read the TLAS: compute (ray queries), and ray generation where
/// the device has ray-tracing pipelines (the stage bit is only valid there).
fn scene_shader_stages(ctx: &Context) -> vk::ShaderStageFlags {
    if ctx.features().ray_tracing_pipeline {
        vk::ShaderStageFlags::COMPUTE | vk::ShaderStageFlags::RAYGEN_KHR
    } else {
        vk::ShaderStageFlags::COMPUTE
    }
}

/// The pipeline stages that read the TLAS, for barriers; see [`scene_shader_stages`].
fn scene_pipeline_stages(ctx: &Context) -> vk::PipelineStageFlags {
    if ctx.features().ray_tracing_pipeline {
        vk::PipelineStageFlags::COMPUTE_SHADER | vk::PipelineStageFlags::RAY_TRACING_SHADER_KHR
    } else {
        vk::PipelineStageFlags::COMPUTE_SHADER
    }
}

caustics_core::gpu_consts! {
    /// Bindings of the scene's descriptor set (set 0 of the hardware trace backends).
    pub const SCENE_SET_BINDINGS = [
        /// The scene TLAS.
        pub const B_TLAS: u32 = 0;
    ];
}

/// The descriptor set layout every scene set has: binding [`B_TLAS`], one acceleration structure,
/// compute stage plus ray generation stage on devices with ray-tracing pipelines. Pipelines
/// built with a layout made here are compatible with every [`GpuScene::descriptor_set`] of
/// the same context (identically defined layouts are compatible).
pub fn create_scene_set_layout(ctx: &Context, name: &str) -> Result<vk::DescriptorSetLayout> {
    let bindings = [vk::DescriptorSetLayoutBinding::default()
        .binding(B_TLAS)
        .descriptor_type(vk::DescriptorType::ACCELERATION_STRUCTURE_KHR)
        .descriptor_count(1)
        .stage_flags(scene_shader_stages(ctx))];
    let info = vk::DescriptorSetLayoutCreateInfo::default().bindings(&bindings);
    // SAFETY: a valid create info; the caller destroys the layout.
    let layout = unsafe { ctx.device().create_descriptor_set_layout(&info, None) }
        .map_err(vk_error(format!("creating descriptor set layout `{name}`")))?;
    ctx.set_name(layout, name);
    Ok(layout)
}

fn create_accel(
    ctx: &Context,
    loader: &khr::acceleration_structure::Device,
    ty: vk::AccelerationStructureTypeKHR,
    size: u64,
    name: &str,
) -> Result<AccelStructure> {
    let storage = ctx.create_buffer(
        size.max(1),
        vk::BufferUsageFlags::ACCELERATION_STRUCTURE_STORAGE_KHR,
        MemoryLocation::GpuOnly,
        &format!("{name} storage"),
    )?;
    let info = vk::AccelerationStructureCreateInfoKHR::default()
        .buffer(storage.raw())
        .offset(0)
        .size(size)
        .ty(ty);
    // SAFETY: the buffer has acceleration-structure storage usage and `size` bytes.
    let raw = unsafe { loader.create_acceleration_structure(&info, None) }.map_err(vk_error(
        format!("creating acceleration structure `{name}`"),
    ))?;
    ctx.set_name(raw, name);
    let address_info =
        vk::AccelerationStructureDeviceAddressInfoKHR::default().acceleration_structure(raw);
    // SAFETY: `raw` was just created on this device.
    let address = unsafe { loader.get_acceleration_structure_device_address(&address_info) };
    Ok(AccelStructure {
        loader: loader.clone(),
        raw,
        address,
        _storage: storage,
    })
}

fn create_scratch(ctx: &Context, size: u64, align: u64, name: &str) -> Result<Scratch> {
    // Room for rounding the start up to the alignment.
    let buffer = ctx.create_buffer(
        size.max(1) + align,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::GpuOnly,
        name,
    )?;
    let address = align_up(buffer.device_address(), align);
    Ok(Scratch {
        _buffer: buffer,
        address,
    })
}

/// Whether the CPU oracle would ever hit an instance with this transform.
fn is_traceable(t: &Affine3A) -> bool {
    let det = t.matrix3.determinant();
    t.is_finite() && det != 0.0 && det.is_finite() && t.matrix3.inverse().is_finite()
}

fn instance_record(
    index: usize,
    mask: u8,
    t: &Affine3A,
    origin: Vec3,
    blas_address: u64,
) -> InstanceRecord {
    let (t, mask) = if is_traceable(t) {
        let mut shifted = *t;
        shifted.translation -= glam::Vec3A::from(origin);
        (shifted, mask)
    } else {
        (Affine3A::IDENTITY, 0)
    };
    let c = [t.matrix3.x_axis, t.matrix3.y_axis, t.matrix3.z_axis];
    let mut transform = [0.0f32; 12];
    for row in 0..3 {
        transform[row * 4] = c[0][row];
        transform[row * 4 + 1] = c[1][row];
        transform[row * 4 + 2] = c[2][row];
        transform[row * 4 + 3] = t.translation[row];
    }
    let flags = vk::GeometryInstanceFlagsKHR::TRIANGLE_FACING_CULL_DISABLE
        | vk::GeometryInstanceFlagsKHR::FORCE_OPAQUE;
    InstanceRecord {
        transform,
        custom_index_and_mask: (index as u32 & 0x00ff_ffff) | (u32::from(mask) << 24),
        sbt_offset_and_flags: (flags.as_raw() & 0xff) << 24,
        blas_address,
    }
}

/// The centre of the bounding box of the traceable instances' translations (zero for none).
fn scene_origin(transforms: &[Affine3A]) -> Vec3 {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for t in transforms.iter().filter(|t| is_traceable(t)) {
        lo = lo.min(t.translation.into());
        hi = hi.max(t.translation.into());
    }
    if lo.cmple(hi).all() {
        // Halving each bound first cannot overflow.
        lo * 0.5 + hi * 0.5
    } else {
        Vec3::ZERO
    }
}

fn triangles_geometry<'a>(
    vertices: &Buffer,
    indices: &Buffer,
    vertex_count: u32,
) -> vk::AccelerationStructureGeometryKHR<'a> {
    let triangles = vk::AccelerationStructureGeometryTrianglesDataKHR::default()
        .vertex_format(vk::Format::R32G32B32_SFLOAT)
        .vertex_data(vk::DeviceOrHostAddressConstKHR {
            device_address: vertices.device_address(),
        })
        .vertex_stride(12)
        .max_vertex(vertex_count.saturating_sub(1))
        .index_type(vk::IndexType::UINT32)
        .index_data(vk::DeviceOrHostAddressConstKHR {
            device_address: indices.device_address(),
        });
    vk::AccelerationStructureGeometryKHR::default()
        .geometry_type(vk::GeometryTypeKHR::TRIANGLES)
        .geometry(vk::AccelerationStructureGeometryDataKHR { triangles })
        .flags(vk::GeometryFlagsKHR::OPAQUE)
}

fn instances_geometry<'a>(instances: &Buffer) -> vk::AccelerationStructureGeometryKHR<'a> {
    let data = vk::AccelerationStructureGeometryInstancesDataKHR::default()
        .array_of_pointers(false)
        .data(vk::DeviceOrHostAddressConstKHR {
            device_address: instances.device_address(),
        });
    vk::AccelerationStructureGeometryKHR::default()
        .geometry_type(vk::GeometryTypeKHR::INSTANCES)
        .geometry(vk::AccelerationStructureGeometryDataKHR { instances: data })
        .flags(vk::GeometryFlagsKHR::OPAQUE)
}

const BUILD_FLAGS: vk::BuildAccelerationStructureFlagsKHR =
    vk::BuildAccelerationStructureFlagsKHR::PREFER_FAST_TRACE;

/// A BLAS's build flags: deformable meshes add `ALLOW_UPDATE`, which every later update
/// must repeat.
fn blas_flags(deformable: bool) -> vk::BuildAccelerationStructureFlagsKHR {
    if deformable {
        BUILD_FLAGS | vk::BuildAccelerationStructureFlagsKHR::ALLOW_UPDATE
    } else {
        BUILD_FLAGS
    }
}

fn build_sizes(
    loader: &khr::acceleration_structure::Device,
    ty: vk::AccelerationStructureTypeKHR,
    flags: vk::BuildAccelerationStructureFlagsKHR,
    geometry: &vk::AccelerationStructureGeometryKHR<'_>,
    primitives: u32,
) -> vk::AccelerationStructureBuildSizesInfoKHR<'static> {
    let geometries = std::slice::from_ref(geometry);
    let info = vk::AccelerationStructureBuildGeometryInfoKHR::default()
        .ty(ty)
        .flags(flags)
        .mode(vk::BuildAccelerationStructureModeKHR::BUILD)
        .geometries(geometries);
    let mut sizes = vk::AccelerationStructureBuildSizesInfoKHR::default();
    // SAFETY: one geometry, one primitive count.
    unsafe {
        loader.get_acceleration_structure_build_sizes(
            vk::AccelerationStructureBuildTypeKHR::DEVICE,
            &info,
            &[primitives],
            &mut sizes,
        )
    };
    sizes
}

/// A barrier between acceleration-structure builds and whatever reads or rebuilds them.
/// `shaders` are the stages that trace the scene ([`scene_pipeline_stages`]).
fn accel_barrier(device: &ash::Device, cmd: vk::CommandBuffer, shaders: vk::PipelineStageFlags) {
    let barrier = vk::MemoryBarrier::default()
        .src_access_mask(
            vk::AccessFlags::ACCELERATION_STRUCTURE_WRITE_KHR
                | vk::AccessFlags::ACCELERATION_STRUCTURE_READ_KHR,
        )
        .dst_access_mask(
            vk::AccessFlags::ACCELERATION_STRUCTURE_READ_KHR
                | vk::AccessFlags::ACCELERATION_STRUCTURE_WRITE_KHR,
        );
    // SAFETY: `cmd` is recording on this device.
    unsafe {
        device.cmd_pipeline_barrier(
            cmd,
            vk::PipelineStageFlags::ACCELERATION_STRUCTURE_BUILD_KHR | shaders,
            vk::PipelineStageFlags::ACCELERATION_STRUCTURE_BUILD_KHR | shaders,
            vk::DependencyFlags::empty(),
            &[barrier],
            &[],
            &[],
        )
    };
}

impl GpuScene {
    /// Uploads the meshes and builds the BLASes and the TLAS (one submission, waited for).
    /// No mesh is deformable; see [`GpuScene::with_options`].
    ///
    /// Errors: the device lacks acceleration structures; an instance mask does not fit in
    /// 8 bits; more than [`MAX_INSTANCES`] instances; a Vulkan or allocation failure.
    pub fn new(ctx: &Context, instances: &[InstanceDesc]) -> Result<GpuScene> {
        Self::with_options(ctx, instances, &SceneOptions::default())
    }

    /// [`GpuScene::new`] with options: the BLASes of [`SceneOptions::deformable_meshes`] are
    /// built updatable (see the module header). Errors also for a deformable index out of
    /// range.
    pub fn with_options(
        ctx: &Context,
        instances: &[InstanceDesc],
        options: &SceneOptions,
    ) -> Result<GpuScene> {
        let loader = loader(ctx, "building the GPU scene (acceleration structures)")?;
        if instances.len() > MAX_INSTANCES {
            return Err(GpuError::Invalid(format!(
                "the scene has {} instances, but Vulkan's instanceCustomIndex holds at most {}; \
                 merge instances or split the scene",
                instances.len(),
                MAX_INSTANCES
            )));
        }
        if let Some((i, inst)) = instances
            .iter()
            .enumerate()
            .find(|(_, inst)| inst.mask > MAX_MASK)
        {
            return Err(GpuError::Invalid(format!(
                "instance {i} (mesh `{}`) has mask {:#x}, but Vulkan instance masks have 8 bits: \
                 use masks of at most {MAX_MASK:#x}",
                inst.mesh.name, inst.mask
            )));
        }
        let align = scratch_alignment(ctx);

        // Distinct meshes, by `Arc` identity, as the CPU scene does.
        let mut unique: HashMap<*const Mesh, u32> = HashMap::new();
        let mut distinct: Vec<&Arc<Mesh>> = Vec::new();
        let instance_mesh: Vec<u32> = instances
            .iter()
            .map(|inst| {
                *unique.entry(Arc::as_ptr(&inst.mesh)).or_insert_with(|| {
                    distinct.push(&inst.mesh);
                    distinct.len() as u32 - 1
                })
            })
            .collect();
        let deformable = deformable_flags(options, distinct.len()).map_err(invalid)?;

        let input_usage = vk::BufferUsageFlags::ACCELERATION_STRUCTURE_BUILD_INPUT_READ_ONLY_KHR
            | vk::BufferUsageFlags::STORAGE_BUFFER;
        let mut meshes = Vec::with_capacity(distinct.len());
        let mut blas_scratch_offsets = Vec::with_capacity(distinct.len());
        let mut blas_scratch_size = 0u64;
        let mut update_scratch_size = None::<u64>;
        for (m, (mesh, &deformable)) in distinct.iter().zip(&deformable).enumerate() {
            let label = format!("scene mesh {m} `{}`", mesh.name);
            let vertices = ctx.create_buffer_with_data(
                &mesh.positions,
                input_usage,
                MemoryLocation::GpuOnly,
                &format!("{label} vertices"),
            )?;
            let indices = ctx.create_buffer_with_data(
                &mesh.indices,
                input_usage,
                MemoryLocation::GpuOnly,
                &format!("{label} indices"),
            )?;
            let geometry = triangles_geometry(&vertices, &indices, mesh.positions.len() as u32);
            let sizes = build_sizes(
                &loader,
                vk::AccelerationStructureTypeKHR::BOTTOM_LEVEL,
                blas_flags(deformable),
                &geometry,
                mesh.triangle_count() as u32,
            );
            let blas = create_accel(
                ctx,
                &loader,
                vk::AccelerationStructureTypeKHR::BOTTOM_LEVEL,
                sizes.acceleration_structure_size,
                &format!("{label} blas"),
            )?;
            blas_scratch_offsets.push(blas_scratch_size);
            blas_scratch_size += align_up(sizes.build_scratch_size.max(1), align);
            let staging = if deformable {
                update_scratch_size = Some(
                    update_scratch_size
                        .unwrap_or(0)
                        .max(sizes.update_scratch_size),
                );
                Some(ctx.create_buffer(
                    vertices.size(),
                    vk::BufferUsageFlags::TRANSFER_SRC,
                    MemoryLocation::CpuToGpu,
                    &format!("{label} vertex staging"),
                )?)
            } else {
                None
            };
            meshes.push(GpuMesh {
                name: mesh.name.clone(),
                vertices,
                indices,
                vertex_count: mesh.positions.len() as u32,
                triangle_count: mesh.triangle_count() as u32,
                blas,
                staging,
            });
        }

        let masks: Vec<u8> = instances.iter().map(|i| i.mask as u8).collect();
        let transforms: Vec<Affine3A> = instances.iter().map(|i| i.transform).collect();
        let origin = scene_origin(&transforms);
        let instance_buffer = ctx.create_buffer(
            (instances.len().max(1) * std::mem::size_of::<InstanceRecord>()) as u64,
            vk::BufferUsageFlags::ACCELERATION_STRUCTURE_BUILD_INPUT_READ_ONLY_KHR,
            MemoryLocation::CpuToGpu,
            "scene tlas instances",
        )?;
        let tlas_sizes = build_sizes(
            &loader,
            vk::AccelerationStructureTypeKHR::TOP_LEVEL,
            BUILD_FLAGS,
            &instances_geometry(&instance_buffer),
            instances.len() as u32,
        );
        let tlas = create_accel(
            ctx,
            &loader,
            vk::AccelerationStructureTypeKHR::TOP_LEVEL,
            tlas_sizes.acceleration_structure_size,
            "scene tlas",
        )?;
        let tlas_scratch = create_scratch(
            ctx,
            tlas_sizes.build_scratch_size,
            align,
            "scene tlas scratch",
        )?;
        let update_scratch = update_scratch_size
            .map(|size| create_scratch(ctx, size, align, "scene blas update scratch"))
            .transpose()?;

        let set_layout = create_scene_set_layout(ctx, "scene tlas set layout")?;
        let (descriptor_pool, descriptor_set) = match create_scene_set(ctx, set_layout, &tlas) {
            Ok(x) => x,
            Err(e) => {
                // SAFETY: not used by anything yet.
                unsafe { ctx.device().destroy_descriptor_set_layout(set_layout, None) };
                return Err(e);
            }
        };

        let mut scene = GpuScene {
            device: ctx.device().clone(),
            shader_stages: scene_pipeline_stages(ctx),
            loader,
            meshes,
            instance_mesh,
            masks,
            transforms,
            origin,
            instance_buffer,
            tlas,
            tlas_scratch,
            update_scratch,
            set_layout,
            descriptor_pool,
            descriptor_set,
        };
        scene.write_instance_records(ctx)?;

        // Every BLAS in one build command (disjoint scratch ranges), then the TLAS.
        let blas_scratch = if distinct.is_empty() {
            None
        } else {
            Some(create_scratch(
                ctx,
                blas_scratch_size,
                align,
                "scene blas scratch",
            )?)
        };
        let geometries: Vec<vk::AccelerationStructureGeometryKHR<'_>> = scene
            .meshes
            .iter()
            .zip(&distinct)
            .map(|(g, m)| triangles_geometry(&g.vertices, &g.indices, m.positions.len() as u32))
            .collect();
        let infos: Vec<vk::AccelerationStructureBuildGeometryInfoKHR<'_>> = geometries
            .iter()
            .zip(&scene.meshes)
            .zip(&blas_scratch_offsets)
            .map(|((geometry, g), &offset)| {
                vk::AccelerationStructureBuildGeometryInfoKHR::default()
                    .ty(vk::AccelerationStructureTypeKHR::BOTTOM_LEVEL)
                    .flags(g.flags())
                    .mode(vk::BuildAccelerationStructureModeKHR::BUILD)
                    .dst_acceleration_structure(g.blas.raw)
                    .geometries(std::slice::from_ref(geometry))
                    .scratch_data(vk::DeviceOrHostAddressKHR {
                        device_address: blas_scratch.as_ref().map_or(0, |s| s.address) + offset,
                    })
            })
            .collect();
        let ranges: Vec<[vk::AccelerationStructureBuildRangeInfoKHR; 1]> = distinct
            .iter()
            .map(|m| {
                [vk::AccelerationStructureBuildRangeInfoKHR::default()
                    .primitive_count(m.triangle_count() as u32)]
            })
            .collect();
        let range_refs: Vec<&[vk::AccelerationStructureBuildRangeInfoKHR]> =
            ranges.iter().map(|r| r.as_slice()).collect();
        ctx.submit_and_wait("build scene acceleration structures", |cmd| {
            if !infos.is_empty() {
                // SAFETY: every input buffer was uploaded (waited for) and every scratch
                // range is disjoint and aligned.
                unsafe {
                    scene
                        .loader
                        .cmd_build_acceleration_structures(cmd, &infos, &range_refs)
                };
            }
            accel_barrier(&scene.device, cmd, scene.shader_stages);
            scene.record_rebuild(cmd);
        })?;
        drop(blas_scratch);
        Ok(scene)
    }

    /// Number of instances (the length of the slice given to [`GpuScene::new`]).
    pub fn instance_count(&self) -> usize {
        self.transforms.len()
    }

    /// Number of distinct meshes (BLASes).
    pub fn mesh_count(&self) -> usize {
        self.meshes.len()
    }

    /// Which distinct mesh each instance uses.
    pub fn instance_meshes(&self) -> &[u32] {
        &self.instance_mesh
    }

    /// The vertex (tightly packed `vec3`) and index (`uint`) buffers of distinct mesh `m`,
    /// usable as storage buffers by hit shaders.
    pub fn mesh_buffers(&self, m: usize) -> Option<(&Buffer, &Buffer)> {
        self.meshes.get(m).map(|g| (&g.vertices, &g.indices))
    }

    /// The debug name of distinct mesh `m`.
    pub fn mesh_name(&self, m: usize) -> Option<&str> {
        self.meshes.get(m).map(|g| g.name.as_str())
    }

    /// The world position of the TLAS's origin, fixed when the scene is built: shaders
    /// trace rays from `ray.origin - origin()` (see the module header).
    pub fn origin(&self) -> Vec3 {
        self.origin
    }

    /// The instances' current transforms.
    pub fn transforms(&self) -> &[Affine3A] {
        &self.transforms
    }

    pub fn tlas(&self) -> vk::AccelerationStructureKHR {
        self.tlas.raw
    }

    /// The TLAS device address (for `accelerationStructureEXT(uint64_t)` in shaders).
    pub fn tlas_address(&self) -> vk::DeviceAddress {
        self.tlas.address
    }

    /// The layout of [`GpuScene::descriptor_set`]; see [`create_scene_set_layout`].
    pub fn descriptor_set_layout(&self) -> vk::DescriptorSetLayout {
        self.set_layout
    }

    /// A descriptor set with the TLAS at binding 0; stays valid across
    /// [`GpuScene::update_transforms`], which rebuilds the TLAS in place.
    pub fn descriptor_set(&self) -> vk::DescriptorSet {
        self.descriptor_set
    }

    /// Stores new transforms (one per instance, in order) and writes the instance records;
    /// the TLAS changes only when [`GpuScene::record_rebuild`] runs. The records are in
    /// host-visible memory, so the caller must not call this while a submitted rebuild may
    /// still read them.
    pub fn write_transforms(&mut self, ctx: &Context, transforms: &[Affine3A]) -> Result<()> {
        if transforms.len() != self.transforms.len() {
            return Err(GpuError::Invalid(format!(
                "update_transforms got {} transforms for a GPU scene of {} instances; pass \
                 exactly one per instance, in the order the instances were given to \
                 GpuScene::new",
                transforms.len(),
                self.transforms.len()
            )));
        }
        self.transforms.copy_from_slice(transforms);
        self.write_instance_records(ctx)
    }

    /// Records a TLAS rebuild from the current instance records into `cmd`, between
    /// barriers that order it after earlier traces (compute or ray-tracing shaders) and
    /// builds and before later ones.
    pub fn record_rebuild(&self, cmd: vk::CommandBuffer) {
        accel_barrier(&self.device, cmd, self.shader_stages);
        let geometry = instances_geometry(&self.instance_buffer);
        let info = vk::AccelerationStructureBuildGeometryInfoKHR::default()
            .ty(vk::AccelerationStructureTypeKHR::TOP_LEVEL)
            .flags(BUILD_FLAGS)
            .mode(vk::BuildAccelerationStructureModeKHR::BUILD)
            .dst_acceleration_structure(self.tlas.raw)
            .geometries(std::slice::from_ref(&geometry))
            .scratch_data(vk::DeviceOrHostAddressKHR {
                device_address: self.tlas_scratch.address,
            });
        let range = [vk::AccelerationStructureBuildRangeInfoKHR::default()
            .primitive_count(self.transforms.len() as u32)];
        // SAFETY: the TLAS and its scratch were sized for this many instances, and the BLASes
        // the records point to live as long as the scene.
        unsafe {
            self.loader
                .cmd_build_acceleration_structures(cmd, &[info], &[&range])
        };
        accel_barrier(&self.device, cmd, self.shader_stages);
    }

    /// Moves the instances and rebuilds the TLAS (one submission, waited for). The BLASes
    /// are reused, so this costs a TLAS build per frame.
    pub fn update_transforms(&mut self, ctx: &Context, transforms: &[Affine3A]) -> Result<()> {
        self.write_transforms(ctx, transforms)?;
        ctx.submit_and_wait("rebuild scene tlas", |cmd| self.record_rebuild(cmd))
    }

    /// Stores new object-space positions (one per vertex) of distinct mesh `mesh_index` (see
    /// [`crate::mesh_indices`]) in its staging buffer; the vertex buffer and the BLAS change
    /// only when [`GpuScene::record_mesh_refit`] runs. The staging buffer is host-visible, so
    /// the caller must not call this while a submitted refit of this mesh may still read it.
    ///
    /// Errors (nothing changes): the index is out of range, the mesh was not listed in
    /// [`SceneOptions::deformable_meshes`], the vertex count differs, a position is not
    /// finite.
    pub fn write_mesh_positions(
        &mut self,
        ctx: &Context,
        mesh_index: usize,
        positions: &[Vec3],
    ) -> Result<()> {
        self.check_deformable(mesh_index, Some(positions))?;
        let staging = self.meshes[mesh_index]
            .staging
            .as_mut()
            .expect("checked deformable");
        ctx.upload_slice(staging, positions)
    }

    /// Records the refit of distinct mesh `mesh_index` into `cmd`: the copy of the positions
    /// last written by [`GpuScene::write_mesh_positions`] into the vertex buffer and an
    /// in-place BLAS update, between barriers that order them after earlier builds, traces
    /// and vertex reads, and before later ones. Follow it (after all refits of the frame)
    /// with [`GpuScene::record_rebuild`]: the TLAS must be rebuilt after its BLASes change.
    ///
    /// Errors: the index is out of range or the mesh is not deformable.
    pub fn record_mesh_refit(&self, cmd: vk::CommandBuffer, mesh_index: usize) -> Result<()> {
        self.check_deformable(mesh_index, None)?;
        let g = &self.meshes[mesh_index];
        let staging = g.staging.as_ref().expect("checked deformable");
        let scratch = self
            .update_scratch
            .as_ref()
            .expect("a deformable mesh exists");
        // Earlier builds and shaders may still read the vertex buffer (write after read,
        // which needs only the execution dependency); the copy writes it.
        let before_copy =
            vk::MemoryBarrier::default().dst_access_mask(vk::AccessFlags::TRANSFER_WRITE);
        // The update reads the vertices as a build input (shader read in the build stage);
        // hit shaders read them as a storage buffer.
        let after_copy = vk::MemoryBarrier::default()
            .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
            .dst_access_mask(vk::AccessFlags::SHADER_READ);
        let region = vk::BufferCopy::default().size(staging.size());
        // SAFETY: `cmd` is recording on this device; both buffers are the mesh's own and
        // have the same size.
        unsafe {
            self.device.cmd_pipeline_barrier(
                cmd,
                vk::PipelineStageFlags::ACCELERATION_STRUCTURE_BUILD_KHR
                    | vk::PipelineStageFlags::COMPUTE_SHADER,
                vk::PipelineStageFlags::TRANSFER,
                vk::DependencyFlags::empty(),
                &[before_copy],
                &[],
                &[],
            );
            self.device
                .cmd_copy_buffer(cmd, staging.raw(), g.vertices.raw(), &[region]);
            self.device.cmd_pipeline_barrier(
                cmd,
                vk::PipelineStageFlags::TRANSFER,
                vk::PipelineStageFlags::ACCELERATION_STRUCTURE_BUILD_KHR
                    | vk::PipelineStageFlags::COMPUTE_SHADER,
                vk::DependencyFlags::empty(),
                &[after_copy],
                &[],
                &[],
            );
        }
        accel_barrier(&self.device, cmd, self.shader_stages);
        let geometry = triangles_geometry(&g.vertices, &g.indices, g.vertex_count);
        let info = vk::AccelerationStructureBuildGeometryInfoKHR::default()
            .ty(vk::AccelerationStructureTypeKHR::BOTTOM_LEVEL)
            .flags(g.flags())
            .mode(vk::BuildAccelerationStructureModeKHR::UPDATE)
            .src_acceleration_structure(g.blas.raw)
            .dst_acceleration_structure(g.blas.raw)
            .geometries(std::slice::from_ref(&geometry))
            .scratch_data(vk::DeviceOrHostAddressKHR {
                device_address: scratch.address,
            });
        let range =
            [vk::AccelerationStructureBuildRangeInfoKHR::default()
                .primitive_count(g.triangle_count)];
        // SAFETY: the BLAS was built with ALLOW_UPDATE from the same geometry description
        // and primitive count; the scratch holds the largest updateScratchSize, and the
        // barriers around order this update against every other build using it.
        unsafe {
            self.loader
                .cmd_build_acceleration_structures(cmd, &[info], &[&range])
        };
        accel_barrier(&self.device, cmd, self.shader_stages);
        Ok(())
    }

    /// Gives distinct mesh `mesh_index` new object-space positions, refits its BLAS and
    /// rebuilds the TLAS (one submission, waited for): [`GpuScene::write_mesh_positions`],
    /// [`GpuScene::record_mesh_refit`] and [`GpuScene::record_rebuild`] in one.
    pub fn update_mesh_positions(
        &mut self,
        ctx: &Context,
        mesh_index: usize,
        positions: &[Vec3],
    ) -> Result<()> {
        self.write_mesh_positions(ctx, mesh_index, positions)?;
        ctx.submit_and_wait("refit scene mesh", |cmd| {
            self.record_mesh_refit(cmd, mesh_index)?;
            self.record_rebuild(cmd);
            Ok(())
        })?
    }

    /// Whether distinct mesh `m` was built deformable (updatable).
    pub fn is_deformable(&self, m: usize) -> bool {
        self.meshes.get(m).is_some_and(|g| g.staging.is_some())
    }

    /// The error for an update of a mesh that is out of range, not deformable, or (with
    /// `positions`) given the wrong vertex count or a non-finite position.
    fn check_deformable(&self, mesh_index: usize, positions: Option<&[Vec3]>) -> Result<()> {
        let slots: Vec<MeshSlot<'_>> = self
            .meshes
            .iter()
            .map(|g| MeshSlot {
                name: &g.name,
                vertices: g.vertex_count as usize,
                deformable: g.staging.is_some(),
            })
            .collect();
        match positions {
            Some(p) => check_positions(mesh_index, &slots, p),
            None => check_deformable(mesh_index, &slots),
        }
        .map_err(invalid)
    }

    fn write_instance_records(&mut self, ctx: &Context) -> Result<()> {
        let records: Vec<InstanceRecord> = self
            .transforms
            .iter()
            .enumerate()
            .map(|(i, t)| {
                let mesh = &self.meshes[self.instance_mesh[i] as usize];
                instance_record(i, self.masks[i], t, self.origin, mesh.blas.address)
            })
            .collect();
        ctx.upload_slice(&mut self.instance_buffer, &records)
    }
}

/// A refused scene argument as the GPU error type.
fn invalid(e: TraceError) -> GpuError {
    GpuError::Invalid(e.to_string())
}

fn create_scene_set(
    ctx: &Context,
    layout: vk::DescriptorSetLayout,
    tlas: &AccelStructure,
) -> Result<(vk::DescriptorPool, vk::DescriptorSet)> {
    let d = ctx.device();
    let sizes = [vk::DescriptorPoolSize::default()
        .ty(vk::DescriptorType::ACCELERATION_STRUCTURE_KHR)
        .descriptor_count(1)];
    let info = vk::DescriptorPoolCreateInfo::default()
        .max_sets(1)
        .pool_sizes(&sizes);
    // SAFETY: a valid create info; the pool is destroyed with the scene or below.
    let pool = unsafe { d.create_descriptor_pool(&info, None) }
        .map_err(vk_error("creating the scene descriptor pool".to_string()))?;
    ctx.set_name(pool, "scene tlas descriptor pool");
    let layouts = [layout];
    let alloc = vk::DescriptorSetAllocateInfo::default()
        .descriptor_pool(pool)
        .set_layouts(&layouts);
    let set = match unsafe { d.allocate_descriptor_sets(&alloc) } {
        Ok(s) => s[0],
        Err(result) => {
            unsafe { d.destroy_descriptor_pool(pool, None) };
            return Err(GpuError::Vulkan {
                what: "allocating the scene descriptor set".to_string(),
                result,
            });
        }
    };
    ctx.set_name(set, "scene tlas descriptor set");
    let structures = [tlas.raw];
    let mut as_write = vk::WriteDescriptorSetAccelerationStructureKHR::default()
        .acceleration_structures(&structures);
    let write = vk::WriteDescriptorSet::default()
        .dst_set(set)
        .dst_binding(B_TLAS)
        .descriptor_type(vk::DescriptorType::ACCELERATION_STRUCTURE_KHR)
        .descriptor_count(1)
        .push_next(&mut as_write);
    // SAFETY: the set and the TLAS are alive; nothing uses the set yet.
    unsafe { d.update_descriptor_sets(&[write], &[]) };
    Ok((pool, set))
}
