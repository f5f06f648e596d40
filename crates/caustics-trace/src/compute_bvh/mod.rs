//! The `compute-bvh` trace backend: BVH traversal in a compute shader, on any Vulkan device.
//!
//! Inputs: a [`Context`], the scene as `&[InstanceDesc]` (the same input as the CPU oracle)
//! and rays as [`GpuRay`]s. Outputs: one [`GpuHit`] per ray, closest hit or any hit
//! (`RAY_FLAG_ANY_HIT`), with the oracle's ids, `t` and barycentrics.
//!
//! Structure: two levels, as in the CPU oracle. Each distinct mesh (instances sharing an
//! `Arc<Mesh>` share it) gets an obvhs BVH2 built with the oracle's parameters, flattened
//! into 64-byte node pairs (`layout.rs`) with its triangles in BVH order; an instance BVH
//! over the instances' world bounds sits at the end of the same node buffer. The shader
//! (`shaders/trace/compute_bvh.comp`) carries the ray into an instance's object space by
//! the inverse affine map, exactly as the oracle does, so `t` means the same in both spaces.
//!
//! Why two levels rather than one world-space BVH rebuilt per frame: moving objects then
//! costs one instance-BVH build over a handful of boxes and two small uploads
//! ([`ComputeBvhScene::update_transforms`]), not a rebuild over every triangle; instanced
//! meshes are stored once; and the object-space triangle test is bit for bit the oracle's,
//! so ids agree on shared edges. The price is one ray transform per instance entered, which
//! is small for the scenes of this renderer (a water mesh and a few objects). BENCHMARKS.md
//! ("BVH layout") measures both layouts: a flattened BVH traces up to 39 % more rays per
//! second in this shader on lavapipe, but at this renderer's ray counts its per-frame
//! rebuild costs far more than the tracing it saves.
//!
//! Deforming meshes: a mesh listed in [`SceneOptions::deformable_meshes`] keeps a host copy
//! of its pairs and triangles; [`ComputeBvhScene::update_mesh_positions`] refits that copy
//! (same tree, exact boxes bottom-up, as the oracle's refit), uploads it over the mesh's
//! ranges and rebuilds the instance level, all in one submission. Layout and sizes never
//! change, so the buffers stay.
//!
//! Conventions are the oracle's (see `cpu.rs`): exclusive `(t_min, t_max)`, double-sided
//! watertight triangles, zero-area triangles and non-invertible instances never hit,
//! invalid rays miss, `ray.mask & instance.mask != 0`. The one intended difference: where an
//! edge function of the watertight test is exactly zero in f32, the oracle recomputes in
//! f64 and the shader (without 64-bit floats) in f32 with fma error terms, which gets the
//! signs right but can differ in the last bits of `t`.

mod layout;

use std::sync::Arc;

use ash::vk;
use caustics_core::gpu_layout::{ConstGroup, GlslConst};
use caustics_core::mesh::Mesh;
use caustics_gpu::{
    Buffer, ComputePipeline, ComputePipelineDesc, Context, GpuError, MemoryLocation,
};
use glam::{Affine3A, Vec3};
use obvhs::aabb::Aabb;

use crate::cpu::{
    InstanceDesc, MeshSlot, SceneOptions, TraceError, check_positions, deformable_flags,
    distinct_meshes,
};
use crate::gpu_types::{GpuHit, GpuRay};
use layout::{BlasInfo, append_blas, build_tlas, place_instance, refit_blas};
pub use layout::{GpuInstance, GpuNode, GpuPair, GpuTriangle};

const SPIRV: &[u8] = include_bytes!("../../../../shaders/spirv/trace/compute_bvh.comp.spv");

/// Invocations per workgroup (`local_size_x` of the shader).
pub const LOCAL_SIZE: u32 = 64;

/// Entries of the shader's traversal stack (`CB_STACK_SIZE`).
pub const STACK_SIZE: u32 = 64;

/// [`STACK_SIZE`] as the shader names it.
pub(crate) const STACK_GLSL: ConstGroup = ConstGroup {
    source: file!(),
    doc: &[
        "Entries of the compute-bvh traversal stack; the host refuses scenes whose instance BVH",
        "depth plus deepest mesh BVH depth exceeds it (compute_bvh::STACK_SIZE).",
    ],
    consts: &[GlslConst::uint("CB_STACK_SIZE", STACK_SIZE)],
};

/// Why the backend refused or failed.
#[derive(Debug, thiserror::Error)]
pub enum ComputeBvhError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    Trace(#[from] TraceError),
    #[error(
        "the compute-bvh scene is {depth} node levels deep (instance BVH {tlas} + deepest mesh \
         BVH {blas}), more than the shader's stack of {STACK_SIZE} entries; split the deepest \
         mesh into smaller meshes or use another trace backend"
    )]
    TooDeep { depth: u32, tlas: u32, blas: u32 },
    #[error(
        "the compute-bvh scene has {count} {what}, more than the 2^31 the GPU records can \
         index; split the scene"
    )]
    TooLarge { what: &'static str, count: usize },
    #[error(
        "buffer `{name}` holds {size} bytes but {rays} rays need {needed}; allocate at least \
         that many"
    )]
    BufferTooSmall {
        name: String,
        size: u64,
        needed: u64,
        rays: u32,
    },
}

pub type Result<T> = std::result::Result<T, ComputeBvhError>;

/// The scene on the GPU: node pairs (every mesh BVH, then the instance BVH), triangles and
/// instance records, each in a device-local buffer.
pub struct ComputeBvhScene {
    nodes: Buffer,
    tris: Buffer,
    instances: Buffer,
    blases: Vec<BlasInfo>,
    instance_blas: Vec<u32>,
    masks: Vec<u32>,
    /// Pairs of the mesh BVHs; the instance BVH starts at this pair index.
    blas_pairs: u32,
    max_blas_depth: u32,
    /// Root pair of the instance BVH, `u32::MAX` when nothing can be hit.
    tlas_root: u32,
    tlas_depth: u32,
    triangle_count: usize,
    /// The instances' current transforms (the instance level is rebuilt from them when a
    /// mesh deforms).
    transforms: Vec<Affine3A>,
    /// Name and vertex count of each distinct mesh, which updates are checked against.
    mesh_shapes: Vec<(String, usize)>,
    /// Host copies of the deformable meshes' BVHs, `None` for static meshes.
    host_blases: Vec<Option<HostBlas>>,
    /// The staging buffer of the uploads, kept and grown as needed, so that per-frame
    /// updates make no buffer.
    staging: std::sync::Mutex<Option<Buffer>>,
    /// With deferred uploads, the bytes and copies of the uploads since the last
    /// [`ComputeBvhScene::record_uploads`] (source offsets into the bytes).
    deferred: Option<std::sync::Mutex<PendingUploads>>,
}

/// Uploads kept for [`ComputeBvhScene::record_uploads`]: their bytes, and each copy into its
/// buffer (source offsets into the bytes).
type PendingUploads = (Vec<u8>, Vec<(vk::Buffer, vk::BufferCopy)>);

/// A deformable mesh's pairs and triangles as uploaded, with where they start in the
/// shared buffers; refitted on the host and uploaded over the same ranges.
struct HostBlas {
    /// The mesh as built, for its indices (an update keeps them).
    mesh: Arc<Mesh>,
    pair_base: u32,
    pairs: Vec<GpuPair>,
    tri_base: u32,
    tris: Vec<GpuTriangle>,
}

/// One copy into a device-local buffer, gathered so that one staging buffer and one
/// submission serve all of them.
struct Upload<'a> {
    dst: &'a Buffer,
    offset: u64,
    bytes: &'a [u8],
}

/// Sizes of a [`ComputeBvhScene`], for reports and benchmarks.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SceneStats {
    pub instances: usize,
    pub meshes: usize,
    pub triangles: usize,
    /// Node pairs of all mesh BVHs.
    pub blas_pairs: u32,
    pub max_blas_depth: u32,
    pub tlas_depth: u32,
}

impl ComputeBvhScene {
    /// Builds every distinct mesh's BVH and the instance BVH and uploads them. No mesh is
    /// deformable; see [`ComputeBvhScene::with_options`].
    pub fn new(ctx: &Context, instances: &[InstanceDesc]) -> Result<ComputeBvhScene> {
        Self::with_options(ctx, instances, &SceneOptions::default())
    }

    /// [`ComputeBvhScene::new`] with options: the meshes in
    /// [`SceneOptions::deformable_meshes`] keep a host copy of their BVH for
    /// [`ComputeBvhScene::update_mesh_positions`].
    pub fn with_options(
        ctx: &Context,
        instances: &[InstanceDesc],
        options: &SceneOptions,
    ) -> Result<ComputeBvhScene> {
        if instances.len() >= 1 << 31 {
            return Err(ComputeBvhError::TooLarge {
                what: "instances",
                count: instances.len(),
            });
        }
        let (instance_blas, meshes) = distinct_meshes(instances);
        let deformable = deformable_flags(options, meshes.len())?;
        let mut pairs = Vec::new();
        let mut tris = Vec::new();
        let mut host_blases = Vec::with_capacity(meshes.len());
        let mut blases = Vec::with_capacity(meshes.len());
        for (m, &d) in meshes.iter().zip(&deformable) {
            let (pair_base, tri_base) = (pairs.len(), tris.len());
            blases.push(append_blas(m, d, &mut pairs, &mut tris));
            host_blases.push(d.then(|| HostBlas {
                mesh: (*m).clone(),
                pair_base: pair_base as u32,
                pairs: pairs[pair_base..].to_vec(),
                tri_base: tri_base as u32,
                tris: tris[tri_base..].to_vec(),
            }));
        }
        let total_tris: usize = meshes.iter().map(|m| m.triangle_count()).sum();
        if total_tris >= 1 << 31 || pairs.len() >= 1 << 30 {
            return Err(ComputeBvhError::TooLarge {
                what: "triangles",
                count: total_tris,
            });
        }
        let blas_pairs = pairs.len() as u32;
        let max_blas_depth = blases.iter().map(|b| b.depth).max().unwrap_or(0);
        let masks: Vec<u32> = instances.iter().map(|i| i.mask).collect();
        let transforms: Vec<Affine3A> = instances.iter().map(|i| i.transform).collect();

        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        // Room for the largest instance BVH: n leaves of one instance need n - 1 pairs, a
        // lone leaf one.
        let capacity = blas_pairs as usize + instances.len().max(1);
        let nodes = ctx.create_buffer(
            (capacity * size_of::<GpuPair>()) as u64,
            usage,
            MemoryLocation::GpuOnly,
            "compute-bvh nodes",
        )?;
        if tris.is_empty() {
            tris.push(bytemuck::Zeroable::zeroed());
        }
        let tris_buffer = ctx.create_buffer_with_data(
            &tris,
            usage,
            MemoryLocation::GpuOnly,
            "compute-bvh triangles",
        )?;
        let instance_buffer = ctx.create_buffer(
            (instances.len().max(1) * size_of::<GpuInstance>()) as u64,
            usage,
            MemoryLocation::GpuOnly,
            "compute-bvh instances",
        )?;
        let mut scene = ComputeBvhScene {
            nodes,
            tris: tris_buffer,
            instances: instance_buffer,
            blases,
            instance_blas,
            masks,
            blas_pairs,
            max_blas_depth,
            tlas_root: u32::MAX,
            tlas_depth: 0,
            triangle_count: total_tris,
            transforms: Vec::new(),
            mesh_shapes: meshes
                .iter()
                .map(|m| (m.name.clone(), m.positions.len()))
                .collect(),
            host_blases,
            staging: std::sync::Mutex::new(None),
            deferred: None,
        };
        let top = scene.top_level(&transforms)?;
        let pair_bytes: &[u8] = bytemuck::cast_slice(&pairs);
        let tlas_bytes: &[u8] = bytemuck::cast_slice(&top.pairs);
        scene.upload(
            ctx,
            &[
                Upload {
                    dst: &scene.nodes,
                    offset: 0,
                    bytes: pair_bytes,
                },
                Upload {
                    dst: &scene.nodes,
                    offset: pair_bytes.len() as u64,
                    bytes: tlas_bytes,
                },
                Upload {
                    dst: &scene.instances,
                    offset: 0,
                    bytes: bytemuck::cast_slice(&top.records),
                },
            ],
        )?;
        scene.set_top_level(top, transforms);
        Ok(scene)
    }

    /// Gives distinct mesh `mesh_index` (see [`crate::mesh_indices`]) new object-space
    /// vertex positions, one per vertex, refits its BVH, and rebuilds the instance level
    /// (instance bounds change with the mesh); one submission, waited for. Work recorded
    /// with [`ComputeBvhTracer::record`] must have completed.
    ///
    /// Errors (nothing changes): the index is out of range, the mesh was not listed in
    /// [`SceneOptions::deformable_meshes`], the vertex count differs, a position is not
    /// finite.
    pub fn update_mesh_positions(
        &mut self,
        ctx: &Context,
        mesh_index: usize,
        positions: &[Vec3],
    ) -> Result<()> {
        let slots: Vec<MeshSlot<'_>> = self
            .mesh_shapes
            .iter()
            .zip(&self.host_blases)
            .map(|((name, vertices), host)| MeshSlot {
                name,
                vertices: *vertices,
                deformable: host.is_some(),
            })
            .collect();
        check_positions(mesh_index, &slots, positions)?;
        let host = self.host_blases[mesh_index]
            .as_ref()
            .expect("deformable meshes keep a host copy");
        let mesh = host.mesh.clone();
        // A deformable mesh's BVH holds every triangle, so its new bounds are those of the
        // vertices the triangles use. Building the instance level from them first means a
        // refusal (too deep) leaves everything as it was.
        let indices = &mesh.indices;
        let mut bounds = Aabb::empty();
        for &i in indices {
            bounds.extend(positions[i as usize].into());
        }
        let previous = self.blases[mesh_index].bounds;
        self.blases[mesh_index].bounds = Some(bounds);
        let top = match self.top_level(&self.transforms) {
            Ok(top) => top,
            Err(e) => {
                self.blases[mesh_index].bounds = previous;
                return Err(e);
            }
        };
        let host = self.host_blases[mesh_index]
            .as_mut()
            .expect("deformable meshes keep a host copy");
        let refitted = refit_blas(
            positions,
            indices,
            &mut host.pairs,
            host.pair_base,
            &mut host.tris,
            host.tri_base,
        );
        debug_assert_eq!(refitted, Some(bounds));
        let host = self.host_blases[mesh_index]
            .as_ref()
            .expect("checked above");
        self.upload(
            ctx,
            &[
                Upload {
                    dst: &self.nodes,
                    offset: u64::from(host.pair_base) * size_of::<GpuPair>() as u64,
                    bytes: bytemuck::cast_slice(&host.pairs),
                },
                Upload {
                    dst: &self.tris,
                    offset: u64::from(host.tri_base) * size_of::<GpuTriangle>() as u64,
                    bytes: bytemuck::cast_slice(&host.tris),
                },
                Upload {
                    dst: &self.nodes,
                    offset: u64::from(self.blas_pairs) * size_of::<GpuPair>() as u64,
                    bytes: bytemuck::cast_slice(&top.pairs),
                },
                Upload {
                    dst: &self.instances,
                    offset: 0,
                    bytes: bytemuck::cast_slice(&top.records),
                },
            ],
        )?;
        let transforms = std::mem::take(&mut self.transforms);
        self.set_top_level(top, transforms);
        Ok(())
    }

    /// Number of distinct meshes (one BVH each).
    pub fn mesh_count(&self) -> usize {
        self.mesh_shapes.len()
    }

    /// Which distinct mesh each instance uses (see [`crate::mesh_indices`]).
    pub fn instance_meshes(&self) -> &[u32] {
        &self.instance_blas
    }

    /// Moves the instances (one transform per instance, in the order given to
    /// [`ComputeBvhScene::new`]) and rebuilds only the instance BVH and records; the mesh
    /// BVHs stay. Work recorded with [`ComputeBvhTracer::record`] must have completed.
    pub fn update_transforms(&mut self, ctx: &Context, transforms: &[Affine3A]) -> Result<()> {
        if transforms.len() != self.masks.len() {
            return Err(TraceError::TransformCount {
                expected: self.masks.len(),
                got: transforms.len(),
            }
            .into());
        }
        let top = self.top_level(transforms)?;
        self.upload(
            ctx,
            &[
                Upload {
                    dst: &self.nodes,
                    offset: u64::from(self.blas_pairs) * size_of::<GpuPair>() as u64,
                    bytes: bytemuck::cast_slice(&top.pairs),
                },
                Upload {
                    dst: &self.instances,
                    offset: 0,
                    bytes: bytemuck::cast_slice(&top.records),
                },
            ],
        )?;
        self.set_top_level(top, transforms.to_vec());
        Ok(())
    }

    pub fn instance_count(&self) -> usize {
        self.masks.len()
    }

    pub fn stats(&self) -> SceneStats {
        SceneStats {
            instances: self.masks.len(),
            meshes: self.blases.len(),
            triangles: self.triangle_count,
            blas_pairs: self.blas_pairs,
            max_blas_depth: self.max_blas_depth,
            tlas_depth: self.tlas_depth,
        }
    }

    /// Builds the instance level for `transforms` from the meshes' current bounds; the
    /// error when the two levels together are deeper than the shader's stack.
    fn top_level(&self, transforms: &[Affine3A]) -> Result<TopLevel> {
        let (records, bounds): (Vec<GpuInstance>, Vec<Option<Aabb>>) = transforms
            .iter()
            .zip(&self.instance_blas)
            .zip(&self.masks)
            .map(|((&t, &b), &mask)| place_instance(t, mask, &self.blases[b as usize]))
            .unzip();
        let (pairs, root, depth) = match build_tlas(&bounds, self.blas_pairs) {
            Some(t) => (t.pairs, t.root_pair, t.depth),
            None => (Vec::new(), u32::MAX, 0),
        };
        if depth + self.max_blas_depth > STACK_SIZE {
            return Err(ComputeBvhError::TooDeep {
                depth: depth + self.max_blas_depth,
                tlas: depth,
                blas: self.max_blas_depth,
            });
        }
        Ok(TopLevel {
            records,
            pairs,
            root,
            depth,
        })
    }

    /// Records that `top` (built for `transforms`) is what the buffers now hold.
    fn set_top_level(&mut self, top: TopLevel, transforms: Vec<Affine3A>) {
        self.tlas_root = top.root;
        self.tlas_depth = top.depth;
        self.transforms = transforms;
    }

    /// Copies every non-empty upload into its buffer through one staging buffer, in one
    /// submission (waited for). The regions must lie inside their buffers: the node buffer
    /// is sized for the largest instance BVH and the others for every triangle and instance.
    /// With `true`, later uploads (the refits and transform updates) are kept for
    /// [`ComputeBvhScene::record_uploads`] instead of submitted at once.
    pub fn set_deferred_uploads(&mut self, deferred: bool) {
        self.deferred = deferred.then(|| std::sync::Mutex::new((Vec::new(), Vec::new())));
    }

    /// Records the uploads deferred since the last call into `cmd` (the bytes go into the
    /// staging buffer now, so no earlier recording of them may still run), then a barrier
    /// from the copies to shader reads; nothing when none are pending.
    pub fn record_uploads(&self, ctx: &Context, cmd: vk::CommandBuffer) -> Result<()> {
        let Some(deferred) = &self.deferred else {
            return Ok(());
        };
        let mut pending = deferred.lock().unwrap_or_else(|e| e.into_inner());
        if pending.1.is_empty() {
            return Ok(());
        }
        let mut slot = self.staging.lock().unwrap_or_else(|e| e.into_inner());
        let bytes = &pending.0;
        if slot.as_ref().is_none_or(|b| b.size() < bytes.len() as u64) {
            *slot = Some(ctx.create_buffer(
                (bytes.len() as u64).next_power_of_two(),
                vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::CpuToGpu,
                "compute-bvh upload staging",
            )?);
        }
        let staging = slot.as_mut().expect("made above");
        ctx.upload_slice(staging, bytes)?;
        // Earlier traces may still read the scene (write after read), and the copies' writes
        // must reach the traces after them.
        let before = vk::MemoryBarrier::default().dst_access_mask(vk::AccessFlags::TRANSFER_WRITE);
        let after = vk::MemoryBarrier::default()
            .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
            .dst_access_mask(vk::AccessFlags::SHADER_READ);
        let shaders = vk::PipelineStageFlags::COMPUTE_SHADER;
        // SAFETY: `cmd` is recording on this device; every region lies inside its buffer
        // (checked when it was queued) and inside the staging buffer (sized above).
        unsafe {
            let d = ctx.device();
            d.cmd_pipeline_barrier(
                cmd,
                shaders,
                vk::PipelineStageFlags::TRANSFER,
                vk::DependencyFlags::empty(),
                &[before],
                &[],
                &[],
            );
            // A later update may rewrite a range an earlier one wrote this frame (the instance
            // level after a refit and after the transforms): order such copies.
            let mut written: Vec<(vk::Buffer, u64, u64)> = Vec::new();
            for (dst, region) in &pending.1 {
                let (start, end) = (region.dst_offset, region.dst_offset + region.size);
                if written
                    .iter()
                    .any(|&(b, s, e)| b == *dst && s < end && start < e)
                {
                    let waw = vk::MemoryBarrier::default()
                        .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
                        .dst_access_mask(vk::AccessFlags::TRANSFER_WRITE);
                    d.cmd_pipeline_barrier(
                        cmd,
                        vk::PipelineStageFlags::TRANSFER,
                        vk::PipelineStageFlags::TRANSFER,
                        vk::DependencyFlags::empty(),
                        &[waw],
                        &[],
                        &[],
                    );
                    written.clear();
                }
                d.cmd_copy_buffer(cmd, staging.raw(), *dst, &[*region]);
                written.push((*dst, start, end));
            }
            d.cmd_pipeline_barrier(
                cmd,
                vk::PipelineStageFlags::TRANSFER,
                shaders,
                vk::DependencyFlags::empty(),
                &[after],
                &[],
                &[],
            );
        }
        pending.0.clear();
        pending.1.clear();
        Ok(())
    }

    fn upload(&self, ctx: &Context, uploads: &[Upload<'_>]) -> Result<()> {
        let staged: usize = uploads.iter().map(|u| u.bytes.len()).sum();
        if staged == 0 {
            return Ok(());
        }
        if let Some(deferred) = &self.deferred {
            let mut pending = deferred.lock().unwrap_or_else(|e| e.into_inner());
            for u in uploads.iter().filter(|u| !u.bytes.is_empty()) {
                debug_assert!(u.offset + u.bytes.len() as u64 <= u.dst.size());
                let src_offset = pending.0.len() as u64;
                pending.1.push((
                    u.dst.raw(),
                    vk::BufferCopy::default()
                        .src_offset(src_offset)
                        .dst_offset(u.offset)
                        .size(u.bytes.len() as u64),
                ));
                pending.0.extend_from_slice(u.bytes);
            }
            return Ok(());
        }
        let mut bytes = Vec::with_capacity(staged);
        let mut copies = Vec::new();
        for u in uploads.iter().filter(|u| !u.bytes.is_empty()) {
            debug_assert!(u.offset + u.bytes.len() as u64 <= u.dst.size());
            copies.push((
                u.dst,
                vk::BufferCopy::default()
                    .src_offset(bytes.len() as u64)
                    .dst_offset(u.offset)
                    .size(u.bytes.len() as u64),
            ));
            bytes.extend_from_slice(u.bytes);
        }
        // One staging buffer for every upload: each is waited for before the next.
        let mut slot = self.staging.lock().unwrap_or_else(|e| e.into_inner());
        if slot.as_ref().is_none_or(|b| b.size() < bytes.len() as u64) {
            *slot = Some(ctx.create_buffer(
                (bytes.len() as u64).next_power_of_two(),
                vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::CpuToGpu,
                "compute-bvh upload staging",
            )?);
        }
        let staging = slot.as_mut().expect("made above");
        ctx.upload_slice(staging, &bytes)?;
        ctx.submit_and_wait("compute-bvh upload", |cmd| {
            for (dst, region) in &copies {
                // SAFETY: each region lies inside its buffer (see above), and nothing else
                // uses the buffers now.
                unsafe {
                    ctx.device()
                        .cmd_copy_buffer(cmd, staging.raw(), dst.raw(), &[*region])
                };
            }
        })?;
        Ok(())
    }
}

/// The instance level, built on the host and not yet uploaded.
struct TopLevel {
    records: Vec<GpuInstance>,
    /// Pairs to store from pair index `blas_pairs` on.
    pairs: Vec<GpuPair>,
    /// Root pair, `u32::MAX` when nothing can be hit.
    root: u32,
    depth: u32,
}

caustics_core::gpu_push! {
    /// Push constants of `compute_bvh.comp`.
    pub(crate) struct ComputeBvhPush {
        nodes: u64 as CbVec4s,
        tris: u64 as CbVec4s,
        instances: u64 as CbVec4s,
        rays: u64 as CbRays,
        hits: u64 as CbHits,
        ray_count: u32,
        tlas_root: u32,
    }
}

/// The compute pipeline that traces rays through a [`ComputeBvhScene`].
pub struct ComputeBvhTracer {
    pipeline: ComputePipeline,
}

impl ComputeBvhTracer {
    pub fn new(ctx: &Context) -> Result<ComputeBvhTracer> {
        let pipeline = ctx.create_compute_pipeline(&ComputePipelineDesc {
            name: "compute-bvh trace",
            spirv: SPIRV,
            push_constant_bytes: size_of::<ComputeBvhPush>() as u32,
            set_layouts: &[],
        })?;
        Ok(ComputeBvhTracer { pipeline })
    }

    /// Uploads `rays`, traces them and reads the hits back (one submission for the trace,
    /// waited for). Convenient for tests and tools; frames should use
    /// [`ComputeBvhTracer::record`].
    pub fn trace(
        &self,
        ctx: &Context,
        scene: &ComputeBvhScene,
        rays: &[GpuRay],
    ) -> Result<Vec<GpuHit>> {
        if rays.is_empty() {
            return Ok(Vec::new());
        }
        let count = u32::try_from(rays.len()).map_err(|_| ComputeBvhError::TooLarge {
            what: "rays in one trace",
            count: rays.len(),
        })?;
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let ray_buffer =
            ctx.create_buffer_with_data(rays, usage, MemoryLocation::GpuOnly, "compute-bvh rays")?;
        let hit_buffer = ctx.create_buffer(
            rays.len() as u64 * size_of::<GpuHit>() as u64,
            usage,
            MemoryLocation::GpuOnly,
            "compute-bvh hits",
        )?;
        ctx.submit_and_wait("compute-bvh trace", |cmd| {
            self.record(cmd, scene, &ray_buffer, &hit_buffer, count)
        })??;
        Ok(ctx.read_back(&hit_buffer)?)
    }

    /// Records the trace of the first `count` rays of `rays` (GpuRay records) into `hits`
    /// (GpuHit records) into the caller's command buffer. The caller makes the rays'
    /// writes visible to compute-shader reads before, and synchronises on the hits after;
    /// `scene` must not change until the command buffer has completed.
    pub fn record(
        &self,
        cmd: vk::CommandBuffer,
        scene: &ComputeBvhScene,
        rays: &Buffer,
        hits: &Buffer,
        count: u32,
    ) -> Result<()> {
        for (buffer, record) in [(rays, size_of::<GpuRay>()), (hits, size_of::<GpuHit>())] {
            let needed = count as u64 * record as u64;
            if buffer.size() < needed {
                return Err(ComputeBvhError::BufferTooSmall {
                    name: buffer.name().to_string(),
                    size: buffer.size(),
                    needed,
                    rays: count,
                });
            }
        }
        if count == 0 {
            return Ok(());
        }
        let push = ComputeBvhPush {
            nodes: scene.nodes.device_address(),
            tris: scene.tris.device_address(),
            instances: scene.instances.device_address(),
            rays: rays.device_address(),
            hits: hits.device_address(),
            ray_count: count,
            tlas_root: scene.tlas_root,
        };
        Ok(self.pipeline.dispatch(cmd, &push, dispatch_grid(count))?)
    }
}

/// Workgroups for `count` rays: a 2D grid, since one dimension holds at most 65535 groups.
fn dispatch_grid(count: u32) -> [u32; 3] {
    let groups = count.div_ceil(LOCAL_SIZE);
    let x = groups.clamp(1, 65535);
    [x, groups.div_ceil(x), 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dispatch_grid_covers_every_ray() {
        for count in [1u32, 63, 64, 65, 4_194_240, 4_194_241, 50_000_000] {
            let [x, y, z] = dispatch_grid(count);
            assert!(x <= 65535 && y <= 65535 && z == 1);
            let threads = x as u64 * y as u64 * LOCAL_SIZE as u64;
            assert!(threads >= count as u64, "{count}");
            assert!(threads < count as u64 + (x as u64) * LOCAL_SIZE as u64);
        }
    }
}
