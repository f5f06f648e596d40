//! The [`Tracer`] trait: one interface over the four trace backends, so the passes that
//! trace (steps 1 and 3 of the method, the shadow query) never name a backend.
//!
//! Inputs: the scene as `&[InstanceDesc]` (what the CPU oracle takes), a backend choice and,
//! for the GPU backends, a shared [`Context`]. Outputs: a `Box<dyn Tracer>` that traces
//! batches of [`GpuRay`] records into [`GpuHit`] records, either recorded into the caller's
//! command buffer ([`Tracer::record`], GPU backends) or now, on host slices
//! ([`Tracer::trace`], every backend; the CPU backend has only this one).
//!
//! Backends:
//! - `rt-pipeline`: the Vulkan ray-tracing pipeline (`vkCmdTraceRaysKHR`).
//! - `ray-query`: `rayQueryEXT` in a compute shader ([`crate::vulkan::RayQueryTracer`]).
//! - `compute-bvh`: a BVH traversed in a compute shader ([`crate::compute_bvh`]).
//! - `cpu`: the oracle ([`CpuScene`]), on host memory.
//!
//! [`create_tracer`] with [`TraceChoice::Auto`] takes the first backend of
//! [`preferred_backends`] that the device has and that passes a self-test against the oracle
//! on a small scene ([`self_test`]): a driver that advertises an extension it cannot run
//! (ray queries on some NVIDIA drivers) then falls through to the next backend with a
//! warning rather than rendering garbage. Asking for a backend by name never falls back: a
//! device that lacks it is an error naming the missing extension.

use std::fmt;
use std::sync::Arc;

use ash::vk;
use caustics_core::mesh::Mesh;
use caustics_gpu::{Buffer, Context, DeviceKind, GpuError, TraceBackend};
use glam::{Affine3A, Vec3};

use crate::compute_bvh::{ComputeBvhError, ComputeBvhScene, ComputeBvhTracer};
use crate::cpu::{CpuScene, InstanceDesc, Ray, SceneOptions, TraceError};
use crate::gpu_types::{GpuHit, GpuRay, compare, trace_cpu};
use crate::vulkan::{GpuScene, RayQueryTracer, RtPipelineTracer};

/// Why a tracer could not be made or could not trace.
#[derive(Debug, thiserror::Error)]
pub enum TracerError {
    #[error(transparent)]
    Gpu(#[from] GpuError),
    #[error(transparent)]
    ComputeBvh(#[from] ComputeBvhError),
    #[error(transparent)]
    Scene(#[from] TraceError),
    #[error(
        "the {0} trace backend needs a Vulkan device, and there is none: {1}; use `--trace cpu`"
    )]
    NoDevice(TraceBackend, String),
    #[error(
        "the cpu trace backend works on host memory and cannot record into a command buffer; \
         use `Tracer::trace` with host slices, or a GPU backend"
    )]
    HostOnly,
    #[error(
        "the {backend} trace backend failed its self-test against the CPU oracle on this \
         device ({details}); choose another with `--trace`"
    )]
    SelfTest {
        backend: TraceBackend,
        details: String,
    },
    #[error(
        "unknown trace backend `{0}`: expected auto, rt-pipeline, ray-query, compute-bvh or cpu"
    )]
    UnknownBackend(String),
}

pub type Result<T> = std::result::Result<T, TracerError>;

/// Sizes of the traced scene, for reports.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SceneSummary {
    pub instances: usize,
    pub meshes: usize,
    pub triangles: usize,
}

impl SceneSummary {
    fn of(instances: &[InstanceDesc]) -> SceneSummary {
        let mut meshes: Vec<*const Mesh> = instances.iter().map(|i| Arc::as_ptr(&i.mesh)).collect();
        meshes.sort();
        meshes.dedup();
        SceneSummary {
            instances: instances.len(),
            meshes: meshes.len(),
            triangles: instances.iter().map(|i| i.mesh.triangle_count()).sum(),
        }
    }
}

/// Ray tracing against one scene, by one backend.
///
/// Rays and hits are the std430 records of [`crate::gpu_types`]; every backend answers with
/// the oracle's conventions (exclusive `t` interval, double-sided triangles, instance index
/// and mesh triangle index, misses as [`GpuHit::MISS`], any-hit rays reporting some hit).
pub trait Tracer: Send + Sync {
    /// Which backend this is.
    fn backend(&self) -> TraceBackend;

    /// Sizes of the scene it traces.
    fn summary(&self) -> SceneSummary;

    /// Moves the instances: one transform per instance, in the order the scene was given.
    /// GPU backends finish the rebuild before returning (one submission), so the next
    /// `record` or `trace` sees the new positions.
    fn update_transforms(&mut self, transforms: &[Affine3A]) -> Result<()>;

    /// Gives distinct mesh `mesh_index` (numbered as [`crate::mesh_indices`] does) new
    /// object-space positions, same topology, and refits its BVH or BLAS in place; the mesh
    /// must be listed in [`SceneOptions::deformable_meshes`]. GPU backends finish the update
    /// before returning. Errors leave the scene unchanged.
    fn update_mesh_positions(&mut self, mesh_index: usize, positions: &[Vec3]) -> Result<()>;

    /// With `true`, every later update ([`Tracer::update_transforms`],
    /// [`Tracer::update_mesh_positions`]) does only its host part at the call (compute-bvh's
    /// refit on the host, the writes into host-visible staging) and leaves its GPU part (the
    /// uploads, the BLAS refit and the TLAS rebuild) to [`Tracer::record_updates`], which
    /// records it into the caller's command buffer: no submission and no host wait of the
    /// tracer's own. Update only once a command buffer holding the previous updates has
    /// completed. The CPU backend has no GPU part and ignores it.
    fn set_deferred_updates(&mut self, deferred: bool) {
        let _ = deferred;
    }

    /// Records the updates deferred since the last call into `cmd`, ending with a barrier
    /// that makes them visible to later traces; records nothing when none are pending.
    fn record_updates(&self, cmd: vk::CommandBuffer) -> Result<()> {
        let _ = cmd;
        Ok(())
    }

    /// Records the trace of the first `count` rays of `rays` (GpuRay records) into `hits`
    /// (GpuHit records) into `cmd`. The caller makes the rays' writes visible to
    /// shader reads before and waits for shader writes before reading the hits; the tracer
    /// and its scene must outlive the command buffer's execution. The CPU backend returns
    /// [`TracerError::HostOnly`].
    fn record(
        &self,
        cmd: vk::CommandBuffer,
        rays: &Buffer,
        hits: &Buffer,
        count: u32,
    ) -> Result<()>;

    /// Traces `rays` now and returns one hit per ray. GPU backends upload, submit, wait and
    /// read back, which suits tests and tools; frames should use [`Tracer::record`].
    fn trace(&self, rays: &[GpuRay]) -> Result<Vec<GpuHit>>;
}

/// What the caller asked for: a named backend, or the best one this device runs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum TraceChoice {
    #[default]
    Auto,
    Backend(TraceBackend),
}

impl std::str::FromStr for TraceChoice {
    type Err = TracerError;

    fn from_str(s: &str) -> Result<TraceChoice> {
        if s == "auto" {
            return Ok(TraceChoice::Auto);
        }
        TraceBackend::ALL
            .into_iter()
            .find(|b| b.name() == s)
            .map(TraceChoice::Backend)
            .ok_or_else(|| TracerError::UnknownBackend(s.to_string()))
    }
}

impl fmt::Display for TraceChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TraceChoice::Auto => f.write_str("auto"),
            TraceChoice::Backend(b) => b.fmt(f),
        }
    }
}

/// The order [`TraceChoice::Auto`] tries backends on a device of this kind, fastest first.
///
/// Discrete and integrated GPUs: the driver's ray-tracing pipeline, then ray queries (same
/// hardware units, and on NVIDIA the only hardware path), then the compute BVH. CPU devices
/// (lavapipe): the compute BVH first, since lavapipe runs it faster than its own
/// acceleration-structure traversal (BENCHMARKS.md, "Trace backends"); then ray queries and
/// the pipeline. The CPU backend is always last.
pub fn preferred_backends(kind: DeviceKind) -> [TraceBackend; 4] {
    use TraceBackend::*;
    match kind {
        DeviceKind::Cpu => [ComputeBvh, RayQuery, RtPipeline, Cpu],
        _ => [RtPipeline, RayQuery, ComputeBvh, Cpu],
    }
}

/// The tracer for `instances` by `choice`, with `options` (deformable meshes). `ctx` is
/// `None` where no Vulkan device exists: then only the CPU backend can be made (and `Auto`
/// makes it).
///
/// Each automatic candidate must pass [`self_test`]; one that fails is reported on stderr
/// and skipped. A named backend is made without the self-test, and one the device lacks is
/// an error naming the missing extension.
pub fn create_tracer(
    ctx: Option<&Arc<Context>>,
    choice: TraceChoice,
    instances: &[InstanceDesc],
    options: &SceneOptions,
) -> Result<Box<dyn Tracer>> {
    match choice {
        TraceChoice::Backend(backend) => make(ctx, backend, instances, options),
        TraceChoice::Auto => {
            let Some(ctx) = ctx else {
                return make(None, TraceBackend::Cpu, instances, options);
            };
            let features = ctx.features();
            for backend in preferred_backends(ctx.device_info().kind) {
                if !features.supports(backend) {
                    continue;
                }
                if backend != TraceBackend::Cpu
                    && let Err(e) = self_test(ctx, backend)
                {
                    eprintln!("warning: {e}; trying the next trace backend");
                    continue;
                }
                return make(Some(ctx), backend, instances, options);
            }
            make(Some(ctx), TraceBackend::Cpu, instances, options)
        }
    }
}

fn make(
    ctx: Option<&Arc<Context>>,
    backend: TraceBackend,
    instances: &[InstanceDesc],
    options: &SceneOptions,
) -> Result<Box<dyn Tracer>> {
    if backend == TraceBackend::Cpu {
        return Ok(Box::new(CpuTracer::with_options(instances, options)?));
    }
    let Some(ctx) = ctx else {
        return Err(TracerError::NoDevice(
            backend,
            "no Vulkan context was created".to_string(),
        ));
    };
    let summary = SceneSummary::of(instances);
    Ok(match backend {
        TraceBackend::RayQuery | TraceBackend::RtPipeline => {
            let tracer = if backend == TraceBackend::RayQuery {
                HardwareTracer::RayQuery(Box::new(RayQueryTracer::new(ctx)?))
            } else {
                HardwareTracer::RtPipeline(Box::new(RtPipelineTracer::new(ctx)?))
            };
            let scene = GpuScene::with_options(ctx, instances, options)?;
            Box::new(HardwareBackend {
                ctx: ctx.clone(),
                tracer,
                scene,
                summary,
                deferred: false,
                pending: std::sync::Mutex::new((Vec::new(), false)),
            })
        }
        TraceBackend::ComputeBvh => {
            let tracer = ComputeBvhTracer::new(ctx)?;
            let scene = ComputeBvhScene::with_options(ctx, instances, options)?;
            Box::new(ComputeBvhBackend {
                ctx: ctx.clone(),
                tracer,
                scene,
                summary,
            })
        }
        TraceBackend::Cpu => unreachable!("handled above"),
    })
}

/// Traces a small fixed scene (a floor, a rotated and scaled cube and a second cube) with
/// `backend` and with the oracle, and fails unless every ray agrees: same ids, the same
/// misses, `t` within 1e-4 relative. Takes milliseconds; it guards the automatic choice
/// against drivers that advertise what they cannot run.
pub fn self_test(ctx: &Arc<Context>, backend: TraceBackend) -> Result<()> {
    let instances = self_test_scene();
    let tracer = make(Some(ctx), backend, &instances, &SceneOptions::default())?;
    let oracle = CpuScene::new(instances);
    let mut rays = Vec::new();
    for j in 0..8 {
        for i in 0..8 {
            // Offsets off the half-unit lattice keep every ray clear of shared edges, where
            // drivers may break ties differently from the oracle and both are right.
            let origin = Vec3::new(
                -1.7318 + 0.4931 * i as f32,
                3.0,
                -1.7093 + 0.4877 * j as f32,
            );
            let direction = Vec3::new(0.1, -1.0, 0.05 * j as f32 - 0.2).normalize();
            rays.push(GpuRay::closest(&Ray::new(origin, direction)));
            rays.push(GpuRay::any(&Ray::new(origin, direction)));
        }
    }
    // Rays that miss everything, and one with a short interval that stops above the floor.
    rays.push(GpuRay::closest(&Ray::new(
        Vec3::new(0.0, 3.0, 0.0),
        Vec3::Y,
    )));
    let mut short = Ray::new(Vec3::new(1.9, 3.0, 1.9), Vec3::NEG_Y);
    short.t_max = 1.0;
    rays.push(GpuRay::closest(&short));
    let got = tracer.trace(&rays).map_err(|e| TracerError::SelfTest {
        backend,
        details: e.to_string(),
    })?;
    let want = trace_cpu(&oracle, &rays);
    let a = compare(&rays, &got, &want);
    if a.same_ids != a.rays || a.max_t_relative_error > 1e-4 {
        return Err(TracerError::SelfTest {
            backend,
            details: format!(
                "{} of {} rays agree, {} hit/miss mismatches, t off by up to {:.1e}",
                a.same_ids, a.rays, a.hit_miss_mismatches, a.max_t_relative_error
            ),
        });
    }
    Ok(())
}

fn self_test_scene() -> Vec<InstanceDesc> {
    use caustics_core::scene::primitives::{cube, plane};
    let floor = Arc::new(plane());
    let box_mesh = Arc::new(cube());
    vec![
        InstanceDesc {
            mesh: floor,
            transform: Affine3A::from_scale(Vec3::new(4.0, 1.0, 4.0)),
            mask: 0xff,
        },
        InstanceDesc {
            mesh: box_mesh.clone(),
            transform: Affine3A::from_scale_rotation_translation(
                Vec3::splat(0.6),
                glam::Quat::from_rotation_y(0.6),
                Vec3::new(0.4, 0.8, -0.3),
            ),
            mask: 0xff,
        },
        InstanceDesc {
            mesh: box_mesh,
            transform: Affine3A::from_translation(Vec3::new(-1.0, 0.5, 1.0)),
            mask: 0xff,
        },
    ]
}

/// The CPU oracle behind the trait.
pub struct CpuTracer {
    scene: CpuScene,
    summary: SceneSummary,
}

impl CpuTracer {
    pub fn new(instances: &[InstanceDesc]) -> CpuTracer {
        CpuTracer {
            summary: SceneSummary::of(instances),
            scene: CpuScene::new(instances.to_vec()),
        }
    }

    /// [`CpuTracer::new`] with options; errors for a deformable mesh index out of range.
    pub fn with_options(instances: &[InstanceDesc], options: &SceneOptions) -> Result<CpuTracer> {
        Ok(CpuTracer {
            summary: SceneSummary::of(instances),
            scene: CpuScene::with_options(instances.to_vec(), options)?,
        })
    }

    /// The oracle scene itself, for callers that want `Hit` records with normals.
    pub fn scene(&self) -> &CpuScene {
        &self.scene
    }
}

impl Tracer for CpuTracer {
    fn backend(&self) -> TraceBackend {
        TraceBackend::Cpu
    }

    fn summary(&self) -> SceneSummary {
        self.summary
    }

    fn update_transforms(&mut self, transforms: &[Affine3A]) -> Result<()> {
        Ok(self.scene.update_transforms(transforms)?)
    }

    fn update_mesh_positions(&mut self, mesh_index: usize, positions: &[Vec3]) -> Result<()> {
        Ok(self.scene.update_mesh_positions(mesh_index, positions)?)
    }

    fn record(&self, _: vk::CommandBuffer, _: &Buffer, _: &Buffer, _: u32) -> Result<()> {
        Err(TracerError::HostOnly)
    }

    fn trace(&self, rays: &[GpuRay]) -> Result<Vec<GpuHit>> {
        Ok(trace_cpu(&self.scene, rays))
    }
}

/// The two backends on hardware acceleration structures share the scene. Boxed: the
/// pipeline tracer carries its binding-table layout and is much larger than the other.
enum HardwareTracer {
    RayQuery(Box<RayQueryTracer>),
    RtPipeline(Box<RtPipelineTracer>),
}

/// The ray-query or rt-pipeline backend behind the trait.
struct HardwareBackend {
    ctx: Arc<Context>,
    tracer: HardwareTracer,
    scene: GpuScene,
    summary: SceneSummary,
    /// Updates recorded by `record_updates` rather than submitted at once.
    deferred: bool,
    /// The deferred updates: meshes to refit, and whether the TLAS must be rebuilt.
    pending: std::sync::Mutex<(Vec<usize>, bool)>,
}

impl Tracer for HardwareBackend {
    fn backend(&self) -> TraceBackend {
        match self.tracer {
            HardwareTracer::RayQuery(_) => TraceBackend::RayQuery,
            HardwareTracer::RtPipeline(_) => TraceBackend::RtPipeline,
        }
    }

    fn summary(&self) -> SceneSummary {
        self.summary
    }

    fn update_transforms(&mut self, transforms: &[Affine3A]) -> Result<()> {
        if !self.deferred {
            return Ok(self.scene.update_transforms(&self.ctx, transforms)?);
        }
        self.scene.write_transforms(&self.ctx, transforms)?;
        self.pending.get_mut().unwrap_or_else(|e| e.into_inner()).1 = true;
        Ok(())
    }

    fn update_mesh_positions(&mut self, mesh_index: usize, positions: &[Vec3]) -> Result<()> {
        if !self.deferred {
            return Ok(self
                .scene
                .update_mesh_positions(&self.ctx, mesh_index, positions)?);
        }
        self.scene
            .write_mesh_positions(&self.ctx, mesh_index, positions)?;
        let pending = self.pending.get_mut().unwrap_or_else(|e| e.into_inner());
        if !pending.0.contains(&mesh_index) {
            pending.0.push(mesh_index);
        }
        pending.1 = true;
        Ok(())
    }

    fn set_deferred_updates(&mut self, deferred: bool) {
        self.deferred = deferred;
    }

    fn record_updates(&self, cmd: vk::CommandBuffer) -> Result<()> {
        let mut pending = self.pending.lock().unwrap_or_else(|e| e.into_inner());
        for &m in &pending.0 {
            self.scene.record_mesh_refit(cmd, m)?;
        }
        if pending.1 {
            self.scene.record_rebuild(cmd);
        }
        *pending = (Vec::new(), false);
        Ok(())
    }

    fn record(
        &self,
        cmd: vk::CommandBuffer,
        rays: &Buffer,
        hits: &Buffer,
        count: u32,
    ) -> Result<()> {
        match &self.tracer {
            HardwareTracer::RayQuery(t) => t.record(cmd, &self.scene, rays, hits, count)?,
            HardwareTracer::RtPipeline(t) => t.record(cmd, &self.scene, rays, hits, count)?,
        }
        Ok(())
    }

    fn trace(&self, rays: &[GpuRay]) -> Result<Vec<GpuHit>> {
        Ok(match &self.tracer {
            HardwareTracer::RayQuery(t) => t.trace(&self.ctx, &self.scene, rays)?,
            HardwareTracer::RtPipeline(t) => t.trace(&self.ctx, &self.scene, rays)?,
        })
    }
}

/// The compute-BVH backend behind the trait.
struct ComputeBvhBackend {
    ctx: Arc<Context>,
    tracer: ComputeBvhTracer,
    scene: ComputeBvhScene,
    summary: SceneSummary,
}

impl Tracer for ComputeBvhBackend {
    fn backend(&self) -> TraceBackend {
        TraceBackend::ComputeBvh
    }

    fn summary(&self) -> SceneSummary {
        self.summary
    }

    fn update_transforms(&mut self, transforms: &[Affine3A]) -> Result<()> {
        Ok(self.scene.update_transforms(&self.ctx, transforms)?)
    }

    fn update_mesh_positions(&mut self, mesh_index: usize, positions: &[Vec3]) -> Result<()> {
        Ok(self
            .scene
            .update_mesh_positions(&self.ctx, mesh_index, positions)?)
    }

    fn set_deferred_updates(&mut self, deferred: bool) {
        self.scene.set_deferred_uploads(deferred);
    }

    fn record_updates(&self, cmd: vk::CommandBuffer) -> Result<()> {
        Ok(self.scene.record_uploads(&self.ctx, cmd)?)
    }

    fn record(
        &self,
        cmd: vk::CommandBuffer,
        rays: &Buffer,
        hits: &Buffer,
        count: u32,
    ) -> Result<()> {
        Ok(self.tracer.record(cmd, &self.scene, rays, hits, count)?)
    }

    fn trace(&self, rays: &[GpuRay]) -> Result<Vec<GpuHit>> {
        Ok(self.tracer.trace(&self.ctx, &self.scene, rays)?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn choice_parses_every_backend_name() {
        for b in TraceBackend::ALL {
            assert_eq!(
                b.name().parse::<TraceChoice>().unwrap(),
                TraceChoice::Backend(b)
            );
        }
        assert_eq!("auto".parse::<TraceChoice>().unwrap(), TraceChoice::Auto);
        let e = "optix".parse::<TraceChoice>().unwrap_err().to_string();
        assert!(e.contains("optix") && e.contains("compute-bvh"), "{e}");
    }

    #[test]
    fn without_a_device_only_the_cpu_backend_is_made() {
        let scene = self_test_scene();
        let auto =
            create_tracer(None, TraceChoice::Auto, &scene, &SceneOptions::default()).unwrap();
        assert_eq!(auto.backend(), TraceBackend::Cpu);
        assert_eq!(auto.summary().instances, 3);
        assert_eq!(auto.summary().meshes, 2);
        for b in [
            TraceBackend::RtPipeline,
            TraceBackend::RayQuery,
            TraceBackend::ComputeBvh,
        ] {
            let e = create_tracer(
                None,
                TraceChoice::Backend(b),
                &scene,
                &SceneOptions::default(),
            )
            .err()
            .unwrap()
            .to_string();
            assert!(e.contains(b.name()) && e.contains("--trace cpu"), "{e}");
        }
    }

    #[test]
    fn preference_always_ends_with_the_cpu() {
        for kind in [
            DeviceKind::Discrete,
            DeviceKind::Integrated,
            DeviceKind::Cpu,
        ] {
            let order = preferred_backends(kind);
            assert_eq!(order[3], TraceBackend::Cpu);
            let mut sorted = order.to_vec();
            sorted.sort_by_key(|b| b.name());
            sorted.dedup();
            assert_eq!(sorted.len(), 4);
        }
    }
}
