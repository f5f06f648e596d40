//! What every stage records with ([`FrameRecording`]: the command buffer, tracer and timer,
//! the frame's plan and parameters) and the barriers between passes ([`stage_barrier`]: from
//! the producers' pipeline stages to the consumer's, so that passes of other stages run on).

use caustics_core::scene::Scene;
use caustics_gpu::{Buffer, Context, GpuTimer, Recorder, vk};
use caustics_trace::Tracer;

use crate::error::{GpuFrameError, Result};
use crate::graph::{FrameGraph, Stage, Stages};
use crate::plan::*;
use crate::traced::*;

/// What every stage of a frame records with: the command buffer, the tracer, the timer and
/// the barriers between passes, and what the frame renders.
pub(crate) struct FrameRecording<'a> {
    pub(crate) cmd: vk::CommandBuffer,
    pub(crate) ctx: &'a Context,
    pub(crate) rec: &'a Recorder,
    pub(crate) tracer: &'a dyn Tracer,
    pub(crate) stages: FrameStages,
    pub(crate) timer: &'a mut GpuTimer,
    /// What the frame renders: the scene, its choices and plan, the traced scene's data.
    pub(crate) scene: &'a Scene,
    pub(crate) p: &'a FrameParams,
    pub(crate) plan: &'a FramePlan,
    pub(crate) data: &'a SceneData,
    /// The passes' declared reads and writes, which place the barriers.
    pub(crate) graph: FrameGraph,
}

impl FrameRecording<'_> {
    /// Declares the next pass and opens its timer scope `name`: the barrier its reads and
    /// writes need is recorded first ([`FrameGraph::declare`]). Close it with
    /// [`FrameRecording::end`].
    pub(crate) fn pass(
        &mut self,
        name: &'static str,
        stage: Stage,
        reads: &[&Buffer],
        writes: &[&Buffer],
    ) -> Result<()> {
        self.declare(name, stage, reads, writes)?;
        self.timer.begin(self.cmd, name);
        Ok(())
    }

    /// Declares the next pass without a timer scope (a pass that times itself).
    pub(crate) fn declare(
        &mut self,
        name: &'static str,
        stage: Stage,
        reads: &[&Buffer],
        writes: &[&Buffer],
    ) -> Result<()> {
        let log = match self.graph.is_audited() {
            true => self.ctx.take_push_log(),
            false => Vec::new(),
        };
        let wait = self
            .graph
            .declare(name, stage, reads, writes, &log)
            .map_err(|e| GpuFrameError::Pass(e.to_string()))?;
        if !wait.is_empty() {
            let trace = self.stages.trace;
            stage_barrier(
                self.rec,
                self.cmd,
                wait.flags(trace),
                Stages::of(stage).flags(trace),
            );
        }
        Ok(())
    }

    /// Registers writes of the current pass that are known only once it was recorded (its
    /// outputs), as their first access in the frame.
    pub(crate) fn produced(&mut self, stage: Stage, writes: &[&Buffer]) -> Result<()> {
        self.graph
            .produced(stage, writes)
            .map_err(GpuFrameError::Pass)
    }

    pub(crate) fn end(&mut self) {
        self.timer.end(self.cmd);
    }

    /// The audit of the frame's last pass.
    pub(crate) fn finish(&mut self) -> Result<()> {
        let log = match self.graph.is_audited() {
            true => self.ctx.take_push_log(),
            false => Vec::new(),
        };
        self.graph
            .audit(&log)
            .map_err(|e| GpuFrameError::Pass(e.to_string()))
    }
}

/// The pipeline stages the frame's passes run in, for the barriers between them.
pub(crate) struct FrameStages {
    /// The compute passes and trace workloads: compute shaders, and the ray-tracing stage
    /// when the tracer is the `rt-pipeline` backend.
    pub(crate) trace: vk::PipelineStageFlags,
}

impl FrameStages {
    pub(crate) fn of(backend: caustics_gpu::TraceBackend) -> Self {
        let mut trace = vk::PipelineStageFlags::COMPUTE_SHADER;
        if backend == caustics_gpu::TraceBackend::RtPipeline {
            trace |= vk::PipelineStageFlags::RAY_TRACING_SHADER_KHR;
        }
        Self { trace }
    }
}

/// A global memory barrier from the writes of the `src` stages to the reads and writes of
/// the `dst` stages: later passes of those stages see earlier passes' outputs, and later
/// passes of other stages do not wait.
pub(crate) fn stage_barrier(
    rec: &Recorder,
    cmd: vk::CommandBuffer,
    src: vk::PipelineStageFlags,
    dst: vk::PipelineStageFlags,
) {
    use vk::AccessFlags as A;
    use vk::PipelineStageFlags as S;
    let shaders = S::COMPUTE_SHADER | S::RAY_TRACING_SHADER_KHR | S::ALL_GRAPHICS;
    let mut writes = A::empty();
    let mut reads = A::empty();
    if src.intersects(S::TRANSFER) {
        writes |= A::TRANSFER_WRITE;
    }
    if src.intersects(shaders) {
        writes |= A::SHADER_WRITE;
    }
    if src.intersects(S::ALL_GRAPHICS) {
        writes |= A::COLOR_ATTACHMENT_WRITE | A::DEPTH_STENCIL_ATTACHMENT_WRITE;
    }
    if dst.intersects(S::TRANSFER) {
        reads |= A::TRANSFER_READ | A::TRANSFER_WRITE;
    }
    if dst.intersects(shaders) {
        reads |= A::SHADER_READ | A::SHADER_WRITE;
    }
    if dst.intersects(S::ALL_GRAPHICS) {
        reads |= A::VERTEX_ATTRIBUTE_READ
            | A::INDEX_READ
            | A::UNIFORM_READ
            | A::COLOR_ATTACHMENT_READ
            | A::COLOR_ATTACHMENT_WRITE
            | A::DEPTH_STENCIL_ATTACHMENT_READ
            | A::DEPTH_STENCIL_ATTACHMENT_WRITE;
    }
    let barrier = vk::MemoryBarrier::default()
        .src_access_mask(writes)
        .dst_access_mask(reads);
    // SAFETY: `cmd` is recording on this device, outside a rendering; the stages exist on
    // it (ray tracing only with the rt-pipeline backend, whose device enabled it).
    unsafe {
        rec.device().cmd_pipeline_barrier(
            cmd,
            src,
            dst,
            vk::DependencyFlags::empty(),
            &[barrier],
            &[],
            &[],
        );
    }
}
