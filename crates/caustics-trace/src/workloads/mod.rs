//! The trace workloads of the method: what steps 1 and 3 (seed section 14.3) and the later
//! passes trace, built on the [`Tracer`] trait so that every GPU backend runs them.
//!
//! - [`RefractedMesh`] (`refracted_mesh.rs`, step 1): one refracted ray per water vertex
//!   (one per RGB channel under dispersion): the refracted water mesh (same index buffer),
//!   per-vertex refracted directions and per-triangle compression ratios, per channel;
//!   optionally the same for one bounce from each refracted hit (the one-bounce beams).
//! - [`CausticsMapTrace`] (`caustics_map.rs`, step 3): the refracted caustics map of every
//!   valid caustics-map texel (per channel under dispersion), the optional one-bounce and
//!   reflected maps, with shadow culling.
//! - [`Visibility`] (`visibility.rs`): any-hit visibility of points toward a direction, a
//!   point or per-point targets (shadow culling here, shadows in later passes).
//! - [`SceneAttributes`] (`attributes.rs`): per-instance normal matrices and mesh vertex and
//!   index data on the GPU, for the shading normals of hit records.
//!
//! Each workload is a compute shader writing [`GpuRay`] records from its inputs, a
//! [`Tracer::record`] of them into [`GpuHit`] records, and a compute shader resolving the
//! hits into its outputs (`shaders/refracted_mesh/`, `shaders/caustics_trace/`,
//! `shaders/visibility/`; shared GLSL in `shaders/common/`: `optics.glsl`,
//! `workload_buffers.glsl`, `scene_attributes.glsl` and the generated headers of the
//! workloads' push constants, [`crate::glsl_headers`]). Per-ray data (status, a Fresnel term)
//! rides in the rays' `pad0` and `pad1` words, which every tracer ignores. Slots with nothing
//! to trace get a null ray (empty interval), missed without traversal, so a trace's ray count
//! is fixed by the input size and needs no indirect dispatch or read-back.
//!
//! Synchronisation: a workload records into the caller's command buffer a global barrier
//! from shader writes to shader reads and writes of the compute stage (and the ray-tracing
//! stage for `rt-pipeline`) first, after earlier work such as a previous frame's record, and
//! between its dispatches. The caller makes its inputs visible to compute-shader reads (for a
//! caustics map drawn by fragment shaders, from colour-attachment or fragment-shader writes)
//! and waits for compute-shader writes before reading the outputs.
//!
//! Memory: a workload owns its pipelines, ray and hit scratch and outputs, device-local and
//! grown (never shrunk) to the largest input seen; growing drops the old buffers while
//! recording, so a caller with several frames in flight must have waited for earlier uses,
//! or size the workload for its largest input first.
//!
//! CPU twins ([`refracted_mesh_cpu`], [`caustics_map_cpu`], [`visibility_cpu`]) compute the
//! same records over [`CpuScene`] and caustics-core with the same formulas: the oracle of
//! the GPU tests and the path of the `cpu` backend, which has no command buffers.

mod attributes;
mod caustics_map;
mod refracted_mesh;
mod visibility;

use ash::vk;
use caustics_gpu::{
    Buffer, ComputePipeline, ComputePipelineDesc, Context, GpuError, MemoryLocation, TraceBackend,
};
use glam::Vec3;

use crate::gpu_types::{GpuHit, GpuRay};
use crate::tracer::{Tracer, TracerError};

pub use attributes::{InstanceAttributes, SceneAttributes};

/// The workloads' GLSL headers (see [`crate::glsl_headers`]).
pub(crate) const GLSL_HEADERS: [caustics_core::gpu_layout::Header; 4] = [
    attributes::GLSL,
    refracted_mesh::GLSL,
    visibility::GLSL,
    caustics_map::GLSL,
];
pub use caustics_map::{
    CausticsMapFlags, CausticsMapInputs, CausticsMapOutputs, CausticsMapParams, CausticsMapResult,
    CausticsMapTrace, WaterCrossing, caustics_map_cpu,
};
pub use refracted_mesh::{
    BounceOutputs, BounceParams, BounceResult, RefractedMesh, RefractedMeshInputs,
    RefractedMeshOutputs, RefractedMeshParams, RefractedMeshResult, refracted_mesh_cpu,
};
pub use visibility::{Toward, Visibility, VisibilityInputs, visibility_cpu};

#[cfg(doc)]
use crate::cpu::CpuScene;

/// Why a workload refused its inputs or failed.
#[derive(Debug, thiserror::Error)]
pub enum WorkloadError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    Tracer(#[from] TracerError),
    #[error(
        "{workload}: buffer `{name}` ({what}) holds {size} bytes, but {needed} are needed; \
         allocate at least that many"
    )]
    BufferTooSmall {
        workload: &'static str,
        what: &'static str,
        name: String,
        size: u64,
        needed: u64,
    },
    #[error("{workload}: {problem}")]
    BadInput {
        workload: &'static str,
        problem: String,
    },
}

pub type Result<T> = std::result::Result<T, WorkloadError>;

/// Invocations per workgroup of every workload shader (`WORKLOAD_GROUP_SIZE`).
const GROUP_SIZE: u32 = 64;

/// Where a ray leaving a surface hit at `p` starts counting hits (its `t_min`, for unit
/// directions): 1e-4 m, or 1e-5 of the largest coordinate where that is more. f32 positions
/// are rounded to about 6e-8 of their magnitude, so this clears the hit point's rounding by
/// a wide margin at any distance from the origin, while staying far below scene features.
/// The shaders' `secondary_ray_offset` is the same formula.
pub fn secondary_ray_offset(p: Vec3) -> f32 {
    (1e-5 * p.abs().max_element()).max(1e-4)
}

/// Whether the mirror direction `r` of a ray along `incoming` leaves a surface of geometric
/// normal `geometric` on the side the ray came from, as caustics-reference's
/// `mirror_direction` decides: a smooth mesh's interpolated normal, tilted far enough from
/// its facet, sends the mirror ray into the surface, where an opaque surface sends no light.
/// The shaders' `leaves_surface` (`scene_attributes.glsl`) is the same test.
pub fn leaves_surface(incoming: Vec3, r: Vec3, geometric: Vec3) -> bool {
    let facing = if geometric.dot(incoming) < 0.0 {
        geometric
    } else {
        -geometric
    };
    r.dot(facing) > 0.0
}

/// Workgroups for `count` items: a 2D grid, since one dimension holds at most 65535 groups
/// (`workload_index()` in `workload_buffers.glsl` undoes it).
fn dispatch_grid(count: u32) -> [u32; 3] {
    let groups = count.div_ceil(GROUP_SIZE);
    let x = groups.clamp(1, 65535);
    [x, groups.div_ceil(x), 1]
}

/// The pipeline stages a trace by `backend` reads rays and writes hits in.
fn trace_stages(backend: TraceBackend) -> vk::PipelineStageFlags {
    match backend {
        TraceBackend::RtPipeline => {
            vk::PipelineStageFlags::COMPUTE_SHADER | vk::PipelineStageFlags::RAY_TRACING_SHADER_KHR
        }
        _ => vk::PipelineStageFlags::COMPUTE_SHADER,
    }
}

/// A global barrier from shader writes of `stages` to shader reads and writes of `stages`:
/// between a workload's dispatches and traces, and before the first. Earlier reads need no
/// access bits: the execution dependency alone orders later writes after them.
fn shader_barrier(ctx: &Context, cmd: vk::CommandBuffer, stages: vk::PipelineStageFlags) {
    let barrier = vk::MemoryBarrier::default()
        .src_access_mask(vk::AccessFlags::SHADER_WRITE)
        .dst_access_mask(vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE);
    // SAFETY: `cmd` is recording on this device, outside a render pass.
    unsafe {
        ctx.device().cmd_pipeline_barrier(
            cmd,
            stages,
            stages,
            vk::DependencyFlags::empty(),
            &[barrier],
            &[],
            &[],
        )
    };
}

/// Runs `record` (which records commands into `cmd`) inside a debug label named `name`.
fn labelled<T>(
    ctx: &Context,
    cmd: vk::CommandBuffer,
    name: &str,
    record: impl FnOnce() -> Result<T>,
) -> Result<T> {
    ctx.begin_label(cmd, name);
    let out = record();
    ctx.end_label(cmd);
    out
}

/// Dispatches `pipeline` over `count` items with push constants `push`; nothing for 0.
fn dispatch<P: bytemuck::Pod>(
    pipeline: &ComputePipeline,
    cmd: vk::CommandBuffer,
    push: &P,
    count: u32,
) -> Result<()> {
    if count == 0 {
        return Ok(());
    }
    Ok(pipeline.dispatch(cmd, push, dispatch_grid(count))?)
}

fn pipeline(ctx: &Context, name: &str, spirv: &[u8], push_bytes: usize) -> Result<ComputePipeline> {
    Ok(ctx.create_compute_pipeline(&ComputePipelineDesc {
        name,
        spirv,
        push_constant_bytes: push_bytes as u32,
        set_layouts: &[],
    })?)
}

/// A device-local buffer that grows to the largest size asked for.
struct Grown {
    buffer: Option<Buffer>,
    name: String,
}

impl Grown {
    fn new(name: impl Into<String>) -> Grown {
        Grown {
            buffer: None,
            name: name.into(),
        }
    }

    /// The buffer, at least `bytes` long (and at least one byte). Growing drops the old
    /// buffer; see the module header.
    fn get(&mut self, ctx: &Context, bytes: u64) -> Result<&Buffer> {
        let bytes = bytes.max(16);
        if self.buffer.as_ref().is_none_or(|b| b.size() < bytes) {
            self.buffer = None;
            self.buffer = Some(ctx.create_buffer(
                bytes,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuOnly,
                &self.name,
            )?);
        }
        Ok(self.buffer.as_ref().expect("just made"))
    }
}

/// The ray and hit scratch buffers of one workload.
struct Scratch {
    rays: Grown,
    hits: Grown,
}

impl Scratch {
    fn new(workload: &str) -> Scratch {
        Scratch {
            rays: Grown::new(format!("{workload} rays")),
            hits: Grown::new(format!("{workload} hits")),
        }
    }

    /// Both buffers, large enough for `count` rays.
    fn get(&mut self, ctx: &Context, count: u32) -> Result<(&Buffer, &Buffer)> {
        let n = u64::from(count);
        self.rays.get(ctx, n * size_of::<GpuRay>() as u64)?;
        self.hits.get(ctx, n * size_of::<GpuHit>() as u64)?;
        Ok((
            self.rays.buffer.as_ref().expect("made above"),
            self.hits.buffer.as_ref().expect("made above"),
        ))
    }
}

/// A host-visible buffer holding `data`, padded to at least 16 bytes (no buffer is empty),
/// for the one-shot helpers.
fn upload_padded<T: bytemuck::Pod>(ctx: &Context, data: &[T], name: &str) -> Result<Buffer> {
    let mut bytes: Vec<u8> = bytemuck::cast_slice(data).to_vec();
    bytes.resize(bytes.len().max(16), 0);
    Ok(ctx.create_buffer_with_data(
        &bytes,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::CpuToGpu,
        name,
    )?)
}

/// The first `count` records of `buffer`, read back (the buffer may be larger: outputs grow).
fn read_prefix<T: bytemuck::Pod>(ctx: &Context, buffer: &Buffer, count: usize) -> Result<Vec<T>> {
    if count == 0 {
        return Ok(Vec::new());
    }
    let bytes: Vec<u8> = ctx.read_back(buffer)?;
    let needed = count * size_of::<T>();
    if bytes.len() < needed {
        return Err(WorkloadError::BufferTooSmall {
            workload: "read back",
            what: "records",
            name: buffer.name().to_string(),
            size: bytes.len() as u64,
            needed: needed as u64,
        });
    }
    Ok(bytemuck::pod_collect_to_vec(&bytes[..needed]))
}

/// Fails unless `buffer` holds `needed` bytes.
fn check_size(
    workload: &'static str,
    what: &'static str,
    buffer: &Buffer,
    needed: u64,
) -> Result<()> {
    if buffer.size() < needed {
        return Err(WorkloadError::BufferTooSmall {
            workload,
            what,
            name: buffer.name().to_string(),
            size: buffer.size(),
            needed,
        });
    }
    Ok(())
}

/// Fails unless the tracer can record into a command buffer.
fn check_recordable(workload: &'static str, tracer: &dyn Tracer) -> Result<()> {
    if tracer.backend() == TraceBackend::Cpu {
        return Err(WorkloadError::BadInput {
            workload,
            problem: "the cpu trace backend cannot record GPU work; use the workload's CPU \
                      twin (refracted_mesh_cpu, caustics_map_cpu, visibility_cpu) or a GPU \
                      backend"
                .to_string(),
        });
    }
    Ok(())
}

/// Fails unless `ior` is a usable relative index of refraction.
fn check_ior(workload: &'static str, ior: f32) -> Result<()> {
    if !(ior.is_finite() && ior > 0.0) {
        return Err(WorkloadError::BadInput {
            workload,
            problem: format!(
                "the relative IOR n_water / n_air must be positive and finite, got {ior}"
            ),
        });
    }
    Ok(())
}

/// Fails unless the light has a finite, non-zero direction (sun) or a finite position (spot).
fn check_light(
    workload: &'static str,
    light: &caustics_core::shader_types::LightDesc,
) -> Result<()> {
    use caustics_core::shader_types::{LIGHT_DIRECTIONAL, LIGHT_SPOT};
    let ok = match light.kind {
        LIGHT_DIRECTIONAL => light.direction().is_finite() && light.direction() != Vec3::ZERO,
        LIGHT_SPOT => light.position().is_finite(),
        _ => false,
    };
    if !ok {
        return Err(WorkloadError::BadInput {
            workload,
            problem: format!(
                "the light must be a sun with a finite non-zero direction or a spot at a \
                 finite position, got {light:?}"
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dispatch_grid_covers_every_item() {
        for count in [1u32, 63, 64, 65, 4_194_240, 4_194_241, 50_000_000] {
            let [x, y, z] = dispatch_grid(count);
            assert!(x <= 65535 && y <= 65535 && z == 1);
            let threads = x as u64 * y as u64 * GROUP_SIZE as u64;
            assert!(threads >= count as u64, "{count}");
        }
    }

    #[test]
    fn offsets_grow_with_distance_from_the_origin() {
        assert_eq!(secondary_ray_offset(Vec3::new(1.0, -2.0, 3.0)), 1e-4);
        assert!((secondary_ray_offset(Vec3::new(0.0, -2.0e4, 3.0)) - 0.2).abs() < 1e-6);
    }
}
