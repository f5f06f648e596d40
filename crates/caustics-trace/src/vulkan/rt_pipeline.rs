//! The RT-pipeline trace backend: a Vulkan ray-tracing pipeline (`vkCmdTraceRaysKHR`, the
//! DispatchRays of the seed) that traces [`GpuRay`] records against a [`GpuScene`]'s TLAS
//! and writes [`GpuHit`] records.
//!
//! Inputs: a [`Context`] with VK_KHR_acceleration_structure and VK_KHR_ray_tracing_pipeline
//! (lavapipe, and GPUs such as the NVIDIA H100 that have ray-tracing pipelines but no ray
//! queries), a [`GpuScene`] and rays. Outputs: one hit record per ray, exactly as the
//! ray-query backend ([`super::RayQueryTracer`]) writes them, with the conventions of the CPU
//! oracle (`cpu.rs`): exclusive `t` interval, double-sided triangles, instance index and
//! mesh triangle index, barycentrics of the second and third corners, misses as
//! [`GpuHit::MISS`]. Any-hit rays ([`crate::gpu_types::RAY_FLAG_ANY_HIT`]) stop at the first
//! hit found and report that one.
//!
//! Shaders: `shaders/trace/rt_pipeline.rgen` (one launch invocation per ray; the interval
//! set-up of `shaders/common/trace_interval.glsl`, shared with the ray-query shader),
//! `rt_pipeline.rchit` (records the hit in the payload) and `rt_pipeline.rmiss` (marks a
//! miss). The pipeline has three shader groups, raygen, miss and one triangle hit group, and
//! every instance of the scene uses hit group 0 (its SBT record offset is 0).
//!
//! Shader binding table: one device-local buffer holding the three group handles, each
//! region starting at a multiple of `shaderGroupBaseAlignment` with a stride of the handle
//! size rounded up to `shaderGroupHandleAlignment` (see [`SbtLayout`]).
//!
//! Launches: rays are laid out as a `width x height` launch, ray `first + x + y * width`.
//! Rows are at most 65535 * 64 rays wide (the row of the ray-query dispatch) and at most the
//! device's `maxComputeWorkGroupCount[0] * maxComputeWorkGroupSize[0]`, which bounds launch
//! widths; counts beyond `maxRayDispatchInvocationCount` or the height limit are split into
//! several launches (see [`launches`]).
//!
//! Two ways in: [`RtPipelineTracer::trace`] uploads, launches and reads back (tests, tools);
//! [`RtPipelineTracer::record`] records the launches into the caller's command buffer with
//! caller-owned buffers reached by device address (the renderer).

use std::ffi::CStr;

use ash::{khr, vk};
use caustics_gpu::{Buffer, Context, GpuError, MemoryLocation, Result};

use super::accel::{GpuScene, create_scene_set_layout};
use super::{check_record_buffers, trace_once};
use crate::gpu_types::{GpuHit, GpuRay};

const RGEN_SPV: &[u8] = include_bytes!("../../../../shaders/spirv/trace/rt_pipeline.rgen.spv");
const RCHIT_SPV: &[u8] = include_bytes!("../../../../shaders/spirv/trace/rt_pipeline.rchit.spv");
const RMISS_SPV: &[u8] = include_bytes!("../../../../shaders/spirv/trace/rt_pipeline.rmiss.spv");

/// The widest launch row: 65535 workgroups of 64, the row of the ray-query backend's 2D
/// dispatch. Wider rows gain nothing, and some drivers map launch widths onto compute
/// workgroup counts, so staying within the spec's minimum of 65535 groups is the safe side.
pub const MAX_LAUNCH_WIDTH: u32 = 65535 * 64;

caustics_core::gpu_push! {
    /// The push constants of `rt_pipeline.rgen`.
    #[derive(Debug)]
    pub(crate) struct RtPipelinePush {
        rays: u64 as Rays,
        hits: u64 as Hits,
        /// [`GpuScene::origin`], subtracted from ray origins: rays are traced from
        /// `origin - scene_origin`, which keeps precision far from the world origin.
        scene_origin: [f32; 3],
        count: u32,
        /// The ray at launch index (0, 0).
        first: u32,
        pad: u32,
    }
}

/// One region of the shader binding table, in bytes from the table's (aligned) start.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SbtRegion {
    pub offset: u64,
    pub stride: u64,
    pub size: u64,
}

/// Where the raygen, miss and hit group handles lie in the shader binding table.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SbtLayout {
    pub raygen: SbtRegion,
    pub miss: SbtRegion,
    pub hit: SbtRegion,
    /// Bytes from the table's start to the end of the last region.
    pub bytes: u64,
}

fn align_up(x: u64, align: u64) -> u64 {
    x.div_ceil(align.max(1)) * align.max(1)
}

impl SbtLayout {
    /// One record per region. Every record's stride is the handle size rounded up to the
    /// handle alignment; every region starts at a multiple of the base alignment (the table
    /// itself must too); the raygen region's size equals its stride, as Vulkan requires.
    pub fn new(handle_size: u32, handle_alignment: u32, base_alignment: u32) -> SbtLayout {
        let stride = align_up(u64::from(handle_size), u64::from(handle_alignment));
        let base = u64::from(base_alignment);
        let region = |offset: u64| SbtRegion {
            offset,
            stride,
            size: stride,
        };
        let raygen = region(0);
        let miss = region(align_up(raygen.offset + raygen.size, base));
        let hit = region(align_up(miss.offset + miss.size, base));
        SbtLayout {
            raygen,
            miss,
            hit,
            bytes: hit.offset + hit.size,
        }
    }
}

/// One `vkCmdTraceRaysKHR`: rays `first ..` laid out `width x height` (invocations past the
/// ray count return at once).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Launch {
    pub first: u32,
    pub width: u32,
    pub height: u32,
}

/// The launches that cover `count` rays under the device limits: rows of at most
/// `max_width`, launches of at most `max_height` rows and `max_invocations` invocations.
/// One launch unless `count` exceeds what one can hold. Limits of 0 are treated as 1.
pub fn launches(count: u32, max_width: u32, max_height: u32, max_invocations: u32) -> Vec<Launch> {
    if count == 0 {
        return Vec::new();
    }
    let max_invocations = max_invocations.max(1);
    let width = count.min(max_width.max(1)).min(max_invocations);
    let rows = (max_invocations / width).min(max_height.max(1));
    let per_launch = u64::from(width) * u64::from(rows);
    let mut out = Vec::new();
    let mut first = 0u64;
    while first < u64::from(count) {
        let left = u64::from(count) - first;
        let height = left.div_ceil(u64::from(width)).min(u64::from(rows)) as u32;
        out.push(Launch {
            first: first as u32,
            width,
            height,
        });
        first += per_launch;
    }
    out
}

/// The launch size limits of a device: see [`launches`].
#[derive(Clone, Copy, Debug)]
struct LaunchLimits {
    max_width: u32,
    max_height: u32,
    max_invocations: u32,
}

/// The Vulkan handles the tracer owns, destroyed in `Drop` (null handles are skipped by
/// Vulkan), so a half-built tracer cleans up on every error path of
/// [`RtPipelineTracer::new`].
struct Handles {
    device: ash::Device,
    set_layout: vk::DescriptorSetLayout,
    layout: vk::PipelineLayout,
    pipeline: vk::Pipeline,
}

impl Drop for Handles {
    fn drop(&mut self) {
        // SAFETY: every submission through the context is waited for, so nothing uses them;
        // the device outlives this because the tracer's SBT buffer (dropped after its
        // `handles` field) or, during `new`, the caller's context holds it.
        unsafe {
            self.device.destroy_pipeline(self.pipeline, None);
            self.device.destroy_pipeline_layout(self.layout, None);
            self.device
                .destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

/// The ray-tracing pipeline and its shader binding table. Build once per context; `trace`
/// and `record` take `&self`.
pub struct RtPipelineTracer {
    /// Declared before `sbt`, so it is destroyed while the buffer still keeps the device.
    handles: Handles,
    loader: khr::ray_tracing_pipeline::Device,
    /// Raygen, miss and hit regions of the table, by device address.
    regions: [vk::StridedDeviceAddressRegionKHR; 3],
    layout: SbtLayout,
    limits: LaunchLimits,
    sbt: Buffer,
}

/// The error for a device without ray-tracing pipelines, naming the missing extensions.
fn unsupported(ctx: &Context) -> GpuError {
    let f = ctx.features();
    let mut missing = Vec::new();
    if !f.acceleration_structure {
        missing.push("VK_KHR_acceleration_structure");
    }
    if !f.ray_tracing_pipeline {
        missing.push("VK_KHR_ray_tracing_pipeline");
    }
    GpuError::Unsupported {
        what: "the rt-pipeline trace backend".to_string(),
        hint: format!(
            "device `{}` lacks {} (it needs VK_KHR_acceleration_structure and \
             VK_KHR_ray_tracing_pipeline); use the ray-query, compute-BVH or CPU trace backend",
            ctx.device_info().name,
            missing.join(" and ")
        ),
    }
}

fn vk_error(what: String) -> impl FnOnce(vk::Result) -> GpuError {
    move |result| GpuError::Vulkan { what, result }
}

/// Shader modules destroyed once the pipeline is made (or creation failed).
struct Modules<'a> {
    device: &'a ash::Device,
    modules: Vec<vk::ShaderModule>,
}

impl Drop for Modules<'_> {
    fn drop(&mut self) {
        for m in &self.modules {
            // SAFETY: modules are only needed while the pipeline is created.
            unsafe { self.device.destroy_shader_module(*m, None) };
        }
    }
}

impl Modules<'_> {
    fn add(&mut self, ctx: &Context, spirv: &[u8], name: &str) -> Result<vk::ShaderModule> {
        let code = ash::util::read_spv(&mut std::io::Cursor::new(spirv)).map_err(|e| {
            GpuError::Invalid(format!(
                "the SPIR-V of `{name}` is malformed ({e}): rerun `cargo xtask shaders`"
            ))
        })?;
        // SAFETY: `code` is SPIR-V words; `Drop` destroys the module.
        let module = unsafe {
            self.device
                .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&code), None)
        }
        .map_err(vk_error(format!("creating shader module `{name}`")))?;
        ctx.set_name(module, name);
        self.modules.push(module);
        Ok(module)
    }
}

const NAME: &str = "trace rt pipeline";
const ENTRY: &CStr = c"main";

impl RtPipelineTracer {
    /// Builds the pipeline and its shader binding table, or says which of
    /// VK_KHR_acceleration_structure and VK_KHR_ray_tracing_pipeline the device lacks.
    pub fn new(ctx: &Context) -> Result<RtPipelineTracer> {
        let f = ctx.features();
        let (Some(loader), Some(props), true) = (
            ctx.extensions().ray_tracing_pipeline.clone(),
            ctx.ray_tracing_pipeline_properties(),
            f.acceleration_structure && f.ray_tracing_pipeline,
        ) else {
            return Err(unsupported(ctx));
        };
        let d = ctx.device();
        let mut handles = Handles {
            device: d.clone(),
            set_layout: vk::DescriptorSetLayout::null(),
            layout: vk::PipelineLayout::null(),
            pipeline: vk::Pipeline::null(),
        };
        handles.set_layout = create_scene_set_layout(ctx, "rt pipeline scene set layout")?;
        let ranges = [vk::PushConstantRange::default()
            .stage_flags(vk::ShaderStageFlags::RAYGEN_KHR)
            .size(std::mem::size_of::<RtPipelinePush>() as u32)];
        let set_layouts = [handles.set_layout];
        let layout_info = vk::PipelineLayoutCreateInfo::default()
            .set_layouts(&set_layouts)
            .push_constant_ranges(&ranges);
        // SAFETY: a valid create info; `handles` destroys the layout.
        handles.layout = unsafe { d.create_pipeline_layout(&layout_info, None) }.map_err(
            vk_error(format!("creating the pipeline layout of `{NAME}`")),
        )?;
        ctx.set_name(handles.layout, &format!("{NAME} layout"));

        let mut modules = Modules {
            device: d,
            modules: Vec::new(),
        };
        let rgen = modules.add(ctx, RGEN_SPV, &format!("{NAME} raygen shader"))?;
        let rmiss = modules.add(ctx, RMISS_SPV, &format!("{NAME} miss shader"))?;
        let rchit = modules.add(ctx, RCHIT_SPV, &format!("{NAME} closest-hit shader"))?;
        let stage = |stage, module| {
            vk::PipelineShaderStageCreateInfo::default()
                .stage(stage)
                .module(module)
                .name(ENTRY)
        };
        let stages = [
            stage(vk::ShaderStageFlags::RAYGEN_KHR, rgen),
            stage(vk::ShaderStageFlags::MISS_KHR, rmiss),
            stage(vk::ShaderStageFlags::CLOSEST_HIT_KHR, rchit),
        ];
        let group = |ty, general, closest_hit| {
            vk::RayTracingShaderGroupCreateInfoKHR::default()
                .ty(ty)
                .general_shader(general)
                .closest_hit_shader(closest_hit)
                .any_hit_shader(vk::SHADER_UNUSED_KHR)
                .intersection_shader(vk::SHADER_UNUSED_KHR)
        };
        // Group order is the table's order: raygen, miss, hit (stage indices as above).
        let groups = [
            group(
                vk::RayTracingShaderGroupTypeKHR::GENERAL,
                0,
                vk::SHADER_UNUSED_KHR,
            ),
            group(
                vk::RayTracingShaderGroupTypeKHR::GENERAL,
                1,
                vk::SHADER_UNUSED_KHR,
            ),
            group(
                vk::RayTracingShaderGroupTypeKHR::TRIANGLES_HIT_GROUP,
                vk::SHADER_UNUSED_KHR,
                2,
            ),
        ];
        // Recursion depth 1: only the raygen shader traces.
        let info = vk::RayTracingPipelineCreateInfoKHR::default()
            .stages(&stages)
            .groups(&groups)
            .max_pipeline_ray_recursion_depth(1)
            .layout(handles.layout);
        // SAFETY: the modules and the layout are alive; no deferred operation.
        let created = unsafe {
            loader.create_ray_tracing_pipelines(
                vk::DeferredOperationKHR::null(),
                ctx.pipeline_cache(),
                &[info],
                None,
            )
        };
        drop(modules);
        handles.pipeline = match created {
            Ok(p) => p[0],
            Err((p, result)) => {
                // A failed batch may still hold null handles; destroying those is a no-op.
                handles.pipeline = p.first().copied().unwrap_or_default();
                return Err(GpuError::Vulkan {
                    what: format!("creating ray-tracing pipeline `{NAME}`"),
                    result,
                });
            }
        };
        ctx.set_name(handles.pipeline, NAME);

        let layout = SbtLayout::new(
            props.shader_group_handle_size,
            props.shader_group_handle_alignment,
            props.shader_group_base_alignment,
        );
        let handle_size = props.shader_group_handle_size as usize;
        // SAFETY: the pipeline has 3 groups; the data holds 3 handles.
        let group_handles = unsafe {
            loader.get_ray_tracing_shader_group_handles(handles.pipeline, 0, 3, 3 * handle_size)
        }
        .map_err(vk_error(format!(
            "reading the shader group handles of `{NAME}`"
        )))?;
        let base = u64::from(props.shader_group_base_alignment).max(1);
        // Room to move the table's start up to the base alignment, which the buffer's own
        // address need not have.
        let mut sbt = ctx.create_buffer(
            layout.bytes + base,
            vk::BufferUsageFlags::SHADER_BINDING_TABLE_KHR,
            MemoryLocation::GpuOnly,
            &format!("{NAME} shader binding table"),
        )?;
        let start = align_up(sbt.device_address(), base);
        let pad = start - sbt.device_address();
        let mut bytes = vec![0u8; sbt.size() as usize];
        for (k, region) in [layout.raygen, layout.miss, layout.hit].iter().enumerate() {
            let at = (pad + region.offset) as usize;
            bytes[at..at + handle_size]
                .copy_from_slice(&group_handles[k * handle_size..(k + 1) * handle_size]);
        }
        ctx.upload_slice(&mut sbt, &bytes)?;
        let region = |r: SbtRegion| {
            vk::StridedDeviceAddressRegionKHR::default()
                .device_address(start + r.offset)
                .stride(r.stride)
                .size(r.size)
        };
        let regions = [
            region(layout.raygen),
            region(layout.miss),
            region(layout.hit),
        ];

        // SAFETY: a plain query of this context's physical device.
        let limits = unsafe {
            ctx.instance()
                .get_physical_device_properties(ctx.physical_device())
        }
        .limits;
        let dim = |k: usize| {
            let n = u64::from(limits.max_compute_work_group_count[k])
                * u64::from(limits.max_compute_work_group_size[k]);
            n.min(u64::from(u32::MAX)) as u32
        };
        let limits = LaunchLimits {
            max_width: dim(0).min(MAX_LAUNCH_WIDTH),
            max_height: dim(1),
            max_invocations: props.max_ray_dispatch_invocation_count,
        };
        Ok(RtPipelineTracer {
            handles,
            loader,
            regions,
            layout,
            limits,
            sbt,
        })
    }

    /// The shader binding table's layout (for reports and tests).
    pub fn sbt_layout(&self) -> SbtLayout {
        self.layout
    }

    /// The shader binding table buffer.
    pub fn sbt_buffer(&self) -> &Buffer {
        &self.sbt
    }

    /// The launches [`RtPipelineTracer::record`] makes for `count` rays on this device.
    pub fn launches(&self, count: u32) -> Vec<Launch> {
        let l = self.limits;
        launches(count, l.max_width, l.max_height, l.max_invocations)
    }

    /// Traces `rays` against `scene` and returns one hit per ray (one submission, waited
    /// for). Allocates its buffers per call; the renderer should use
    /// [`RtPipelineTracer::record`].
    pub fn trace(&self, ctx: &Context, scene: &GpuScene, rays: &[GpuRay]) -> Result<Vec<GpuHit>> {
        trace_once(ctx, "rt pipeline", NAME, rays, |cmd, r, h, n| {
            self.record(cmd, scene, r, h, n)
        })
    }

    /// Records the trace of `count` rays from `rays` into `hits` (both caller-owned, with
    /// `SHADER_DEVICE_ADDRESS` usage, which every [`Buffer`] has). The caller orders it
    /// after the writes of the rays and the scene's last build (builds end with a barrier)
    /// and before the reads of the hits (a write of the `RAY_TRACING_SHADER_KHR` stage to be
    /// made visible). Records nothing and returns an error when a buffer is too small.
    pub fn record(
        &self,
        cmd: vk::CommandBuffer,
        scene: &GpuScene,
        rays: &Buffer,
        hits: &Buffer,
        count: u32,
    ) -> Result<()> {
        check_record_buffers(rays, hits, count)?;
        if count == 0 {
            return Ok(());
        }
        let d = &self.handles.device;
        let [raygen, miss, hit] = &self.regions;
        let callable = vk::StridedDeviceAddressRegionKHR::default();
        // SAFETY: `cmd` is recording; the scene's set matches this pipeline's set 0 layout;
        // the table's regions were laid out for this device's alignments.
        unsafe {
            d.cmd_bind_pipeline(
                cmd,
                vk::PipelineBindPoint::RAY_TRACING_KHR,
                self.handles.pipeline,
            );
            d.cmd_bind_descriptor_sets(
                cmd,
                vk::PipelineBindPoint::RAY_TRACING_KHR,
                self.handles.layout,
                0,
                &[scene.descriptor_set()],
                &[],
            );
        }
        for launch in self.launches(count) {
            let push = RtPipelinePush {
                rays: rays.device_address(),
                hits: hits.device_address(),
                scene_origin: scene.origin().to_array(),
                count,
                first: launch.first,
                pad: 0,
            };
            // SAFETY: as above; the push range is the raygen stage's, of this size.
            unsafe {
                d.cmd_push_constants(
                    cmd,
                    self.handles.layout,
                    vk::ShaderStageFlags::RAYGEN_KHR,
                    0,
                    bytemuck::bytes_of(&push),
                );
                self.loader.cmd_trace_rays(
                    cmd,
                    raygen,
                    miss,
                    hit,
                    &callable,
                    launch.width,
                    launch.height,
                    1,
                );
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sbt_regions_are_aligned() {
        // lavapipe: 32-byte handles, 16-byte handle and 32-byte base alignment.
        let l = SbtLayout::new(32, 16, 32);
        assert_eq!(
            (l.raygen.offset, l.miss.offset, l.hit.offset, l.bytes),
            (0, 32, 64, 96)
        );
        // NVIDIA: 32-byte handles, 32-byte handle and 64-byte base alignment.
        let l = SbtLayout::new(32, 32, 64);
        assert_eq!(
            (l.raygen.offset, l.miss.offset, l.hit.offset, l.bytes),
            (0, 64, 128, 160)
        );
        // A handle smaller than its alignment gets a rounded-up stride.
        let l = SbtLayout::new(20, 16, 64);
        for r in [l.raygen, l.miss, l.hit] {
            assert_eq!((r.stride, r.size), (32, 32));
            assert_eq!(r.offset % 64, 0);
        }
    }

    #[test]
    fn launches_cover_every_ray_once() {
        assert!(launches(0, 100, 100, 1000).is_empty());
        assert_eq!(
            launches(50, 100, 100, 1000),
            vec![Launch {
                first: 0,
                width: 50,
                height: 1
            }]
        );
        // Rows of 100, ten rows per launch (1000 invocations): 2500 rays in three launches.
        let l = launches(2500, 100, 100, 1000);
        assert_eq!(
            l,
            vec![
                Launch {
                    first: 0,
                    width: 100,
                    height: 10
                },
                Launch {
                    first: 1000,
                    width: 100,
                    height: 10
                },
                Launch {
                    first: 2000,
                    width: 100,
                    height: 5
                },
            ]
        );
        // The height limit splits too, and every ray is covered exactly once.
        for (count, w, h, inv) in [
            (10_007u32, 64, 3, 1 << 20),
            (4_194_304 + 17, MAX_LAUNCH_WIDTH, 65535 * 1024, 1 << 26),
            (u32::MAX, MAX_LAUNCH_WIDTH, 65535 * 1024, 1 << 30),
        ] {
            let l = launches(count, w, h, inv);
            let mut next = 0u64;
            for x in &l {
                assert_eq!(u64::from(x.first), next);
                assert!(x.width <= w && x.height <= h);
                assert!(u64::from(x.width) * u64::from(x.height) <= u64::from(inv));
                next += u64::from(x.width) * u64::from(x.height);
            }
            let last = l.last().unwrap();
            let end = u64::from(last.first) + u64::from(last.width) * u64::from(last.height);
            assert!(end >= u64::from(count) && end - u64::from(count) < u64::from(last.width));
        }
        // 4M + 17 rays on lavapipe's limits: one launch of two rows.
        let l = launches(4_194_304 + 17, MAX_LAUNCH_WIDTH, 65535 * 1024, 1 << 26);
        assert_eq!(l.len(), 1);
        assert_eq!((l[0].width, l[0].height), (MAX_LAUNCH_WIDTH, 2));
    }
}
