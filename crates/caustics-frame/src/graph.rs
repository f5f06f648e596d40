//! The frame graph: every pass declares the frame buffers it reads and writes, and the
//! barriers between passes follow from those declarations. It runs in recording order (the
//! stages record their passes in the order that lets the graphics passes overlap compute
//! work): before each pass, [`FrameGraph::declare`] finds which earlier writes the pass must
//! see (read after write, write after write) and which earlier reads must finish first
//! (write after read), and returns the pipeline stages a global memory barrier must wait for
//! ([`stage_barrier`](crate::recording::stage_barrier) from those stages to the pass's).
//! Passes of other stages run on: a barrier before a compute pass never waits for a draw
//! whose output it does not read.
//!
//! Invariants: a declared write is also a read (read-modify-write); a buffer's first
//! declaration registers it, so everything one pass hands the next is known to the graph;
//! buffers inside a pass (its scratch, its images) are the pass's own business. With the
//! audit on ([`FrameGraph::audited`], on whenever the context validates), the buffer device
//! addresses in every push-constant block a pass records are checked against its
//! declarations, and a pass that hands its shaders a registered buffer it did not declare
//! is an error naming both: a forgotten read cannot pass a validated test.

use std::collections::HashMap;

use caustics_gpu::{Buffer, PushRecord, vk};

/// Which pipeline stages a pass runs in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Stage {
    /// Copies.
    Transfer,
    /// Compute shaders, and the ray-tracing stage with the `rt-pipeline` backend.
    Trace,
    /// Draws: every graphics stage, vertex input included.
    Graphics,
}

impl Stage {
    const fn bit(self) -> u8 {
        match self {
            Stage::Transfer => 1,
            Stage::Trace => 2,
            Stage::Graphics => 4,
        }
    }
}

/// A set of [`Stage`]s.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Stages(u8);

impl Stages {
    pub(crate) const NONE: Stages = Stages(0);

    pub(crate) fn of(stage: Stage) -> Self {
        Stages(stage.bit())
    }

    pub(crate) fn contains(self, stage: Stage) -> bool {
        self.0 & stage.bit() != 0
    }

    pub(crate) fn is_empty(self) -> bool {
        self.0 == 0
    }

    fn with(self, stage: Stage) -> Self {
        Stages(self.0 | stage.bit())
    }

    fn union(self, other: Stages) -> Self {
        Stages(self.0 | other.0)
    }

    /// The stages in this set.
    pub(crate) fn iter(self) -> impl Iterator<Item = Stage> {
        [Stage::Transfer, Stage::Trace, Stage::Graphics]
            .into_iter()
            .filter(move |s| self.contains(*s))
    }

    /// The Vulkan stages, with `trace` for [`Stage::Trace`].
    pub(crate) fn flags(self, trace: vk::PipelineStageFlags) -> vk::PipelineStageFlags {
        self.iter().fold(vk::PipelineStageFlags::empty(), |f, s| {
            f | match s {
                Stage::Transfer => vk::PipelineStageFlags::TRANSFER,
                Stage::Trace => trace,
                Stage::Graphics => vk::PipelineStageFlags::ALL_GRAPHICS,
            }
        })
    }
}

/// A buffer the graph knows, and where its last accesses stand.
struct Resource {
    name: String,
    address: u64,
    size: u64,
    /// The stage of the last write, if any this frame.
    writer: Option<Stage>,
    /// The stages the last write is visible to (a barrier since the write).
    visible: Stages,
    /// The stages that read it since the last write.
    readers: Stages,
}

/// The pass being recorded, for the audit.
struct Current {
    name: &'static str,
    declared: Vec<usize>,
}

/// A declared pass that hands its shaders a buffer it did not declare (`pipeline` names the
/// pipeline), or that reads a buffer nothing wrote (`pipeline` empty).
#[derive(Debug)]
pub(crate) struct Undeclared {
    pub(crate) pass: &'static str,
    pub(crate) buffer: String,
    pub(crate) pipeline: String,
}

impl std::fmt::Display for Undeclared {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.pipeline.is_empty() {
            return write!(
                f,
                "pass `{}` reads buffer `{}`, which no earlier pass of the frame declared \
                 writing and which is not one of the frame's static inputs",
                self.pass, self.buffer
            );
        }
        write!(
            f,
            "pass `{}` hands buffer `{}` to its shaders (pipeline `{}`) without declaring \
             it: add it to the pass's reads or writes, so that the frame graph orders it \
             after its writer",
            self.pass, self.buffer, self.pipeline
        )
    }
}

/// The frame's buffers and their accesses so far (see the module header).
#[derive(Default)]
pub(crate) struct FrameGraph {
    resources: Vec<Resource>,
    by_handle: HashMap<vk::Buffer, usize>,
    current: Option<Current>,
    audited: bool,
    /// Buffers no pass writes during a frame (written once, or by the host before the
    /// submission): reading them needs no writer.
    statics: Vec<vk::Buffer>,
    /// Every barrier placed, as (before pass, from stages, to stage), in order.
    pub(crate) barriers: Vec<(&'static str, Stages, Stage)>,
}

impl FrameGraph {
    /// A graph whose passes' push constants are checked against their declarations.
    pub(crate) fn audited() -> Self {
        Self {
            audited: true,
            ..Self::default()
        }
    }

    pub(crate) fn is_audited(&self) -> bool {
        self.audited
    }

    /// Marks `buffers` as written by no pass of the frame (see [`FrameGraph::declare`]).
    pub(crate) fn statics(&mut self, buffers: &[&Buffer]) {
        self.statics.extend(buffers.iter().map(|b| b.raw()));
    }

    fn id(&mut self, buffer: &Buffer) -> usize {
        if let Some(&id) = self.by_handle.get(&buffer.raw()) {
            return id;
        }
        let id = self.resources.len();
        self.resources.push(Resource {
            name: buffer.name().to_string(),
            address: buffer.device_address(),
            size: buffer.size(),
            writer: None,
            visible: Stages::NONE,
            readers: Stages::NONE,
        });
        self.by_handle.insert(buffer.raw(), id);
        id
    }

    /// Declares the next pass `name`, of `stage`, reading `reads` and writing `writes`
    /// (after any of the same earlier in the frame), and returns the stages a barrier before
    /// it must wait for (empty: none). `log` is what the previous pass pushed, for the audit.
    pub(crate) fn declare(
        &mut self,
        name: &'static str,
        stage: Stage,
        reads: &[&Buffer],
        writes: &[&Buffer],
        log: &[PushRecord],
    ) -> Result<Stages, Undeclared> {
        self.audit(log)?;
        for b in reads {
            let written = self
                .by_handle
                .get(&b.raw())
                .is_some_and(|&id| self.resources[id].writer.is_some());
            if !written && !self.statics.contains(&b.raw()) {
                return Err(Undeclared {
                    pass: name,
                    buffer: b.name().to_string(),
                    pipeline: String::new(),
                });
            }
        }
        let reads: Vec<usize> = reads.iter().map(|b| self.id(b)).collect();
        let writes: Vec<usize> = writes.iter().map(|b| self.id(b)).collect();
        let mut wait = Stages::NONE;
        for &r in reads.iter().chain(&writes) {
            let res = &self.resources[r];
            if let Some(w) = res.writer
                && !res.visible.contains(stage)
            {
                wait = wait.with(w);
            }
        }
        for &w in &writes {
            wait = wait.union(self.resources[w].readers);
        }
        if !wait.is_empty() {
            // A global barrier: every write of the waited stages is now visible to `stage`.
            for res in &mut self.resources {
                if res.writer.is_some_and(|w| wait.contains(w)) {
                    res.visible = res.visible.with(stage);
                }
            }
            self.barriers.push((name, wait, stage));
        }
        for &r in &reads {
            let res = &mut self.resources[r];
            res.readers = res.readers.with(stage);
        }
        for &w in &writes {
            let res = &mut self.resources[w];
            res.writer = Some(stage);
            res.visible = Stages::NONE;
            res.readers = Stages::NONE;
        }
        self.current = Some(Current {
            name,
            declared: reads.into_iter().chain(writes).collect(),
        });
        Ok(wait)
    }

    /// Registers `writes` of the current pass whose buffers were known only once it was
    /// recorded: their first access in the frame (else the write had to be declared before).
    pub(crate) fn produced(&mut self, stage: Stage, writes: &[&Buffer]) -> Result<(), String> {
        for b in writes {
            let known = self.by_handle.contains_key(&b.raw());
            let id = self.id(b);
            let res = &mut self.resources[id];
            if known && (res.writer.is_some() || !res.readers.is_empty()) {
                return Err(format!(
                    "buffer `{}` was accessed earlier in the frame, so its write must be \
                     declared before the pass that writes it",
                    res.name
                ));
            }
            res.writer = Some(stage);
            res.visible = Stages::NONE;
            res.readers = Stages::NONE;
            if let Some(c) = &mut self.current {
                c.declared.push(id);
            }
        }
        Ok(())
    }

    /// Checks the current pass's push constants (`log`) against its declarations: every
    /// 8-byte word that points into a registered buffer must point into a declared one.
    pub(crate) fn audit(&mut self, log: &[PushRecord]) -> Result<(), Undeclared> {
        let Some(current) = &self.current else {
            return Ok(());
        };
        if !self.audited {
            return Ok(());
        }
        for record in log {
            for word in record.bytes.chunks_exact(8) {
                let v = u64::from_le_bytes(word.try_into().expect("8 bytes"));
                if v == 0 {
                    continue;
                }
                let hit = self
                    .resources
                    .iter()
                    .position(|r| v >= r.address && v < r.address + r.size.max(1));
                if let Some(id) = hit
                    && !current.declared.contains(&id)
                {
                    return Err(Undeclared {
                        pass: current.name,
                        buffer: self.resources[id].name.clone(),
                        pipeline: record.pipeline.clone(),
                    });
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use caustics_gpu::testing::{assert_clean, validated_context};
    use caustics_gpu::{Context, MemoryLocation};

    fn buffer(ctx: &Context, name: &str) -> Buffer {
        ctx.create_buffer(
            256,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
            MemoryLocation::GpuOnly,
            name,
        )
        .expect("buffer")
    }

    #[test]
    fn barriers_follow_the_declared_reads_and_writes_and_wait_for_nothing_else() {
        let ctx = validated_context();
        let [a, b, c, s] = ["a", "b", "c", "static"].map(|n| buffer(&ctx, n));
        let mut g = FrameGraph::default();
        g.statics(&[&s]);
        let wait = |g: &mut FrameGraph, stage, reads: &[&Buffer], writes: &[&Buffer]| {
            g.declare("pass", stage, reads, writes, &[])
                .expect("declared")
        };
        // A copy writes a; a draw reads it (waits for the copy), then a compute pass reads
        // it too (waits again, for its own stage).
        assert_eq!(wait(&mut g, Stage::Transfer, &[&s], &[&a]), Stages::NONE);
        assert_eq!(
            wait(&mut g, Stage::Graphics, &[&a], &[]),
            Stages::of(Stage::Transfer)
        );
        assert_eq!(
            wait(&mut g, Stage::Trace, &[&a], &[]),
            Stages::of(Stage::Transfer)
        );
        assert_eq!(
            wait(&mut g, Stage::Trace, &[&a], &[]),
            Stages::NONE,
            "already visible"
        );
        // A draw writes b; compute work that does not read b does not wait for the draw.
        assert_eq!(wait(&mut g, Stage::Graphics, &[], &[&b]), Stages::NONE);
        g.produced(Stage::Trace, &[&c]).expect("c's first access");
        assert_eq!(
            wait(&mut g, Stage::Trace, &[&c, &a], &[]),
            Stages::of(Stage::Trace)
        );
        // Its reader waits for it.
        assert_eq!(
            wait(&mut g, Stage::Trace, &[&b], &[]),
            Stages::of(Stage::Graphics)
        );
        // Write after read: a copy into a waits for the draw and compute passes that read it.
        let war = wait(&mut g, Stage::Transfer, &[], &[&a]);
        assert!(
            war.contains(Stage::Graphics) && war.contains(Stage::Trace),
            "{war:?}"
        );
        // Write after write of the same stage waits too (dispatches overlap).
        assert_eq!(
            wait(&mut g, Stage::Transfer, &[], &[&a]),
            Stages::of(Stage::Transfer)
        );
        assert_eq!(g.barriers.len(), 6);
        drop((a, b, c, s));
        assert_clean(ctx);
    }

    #[test]
    fn reading_what_nothing_wrote_or_producing_what_was_used_is_an_error() {
        let ctx = validated_context();
        let [a, b] = ["never written", "b"].map(|n| buffer(&ctx, n));
        let mut g = FrameGraph::default();
        let e = g
            .declare("reader", Stage::Trace, &[&a], &[], &[])
            .expect_err("a read of a buffer no pass wrote");
        assert!(e.to_string().contains("`never written`"), "{e}");
        g.declare("writer", Stage::Trace, &[], &[&b], &[])
            .expect("declared");
        g.declare("reader", Stage::Trace, &[&b], &[], &[])
            .expect("declared");
        let e = g
            .produced(Stage::Trace, &[&b])
            .expect_err("b was used before, its write must be declared first");
        assert!(e.contains("`b`"), "{e}");
        drop((a, b));
        assert_clean(ctx);
    }

    #[test]
    fn the_audit_finds_a_registered_buffer_a_pass_pushed_without_declaring() {
        let ctx = validated_context();
        let [a, b] = ["declared", "undeclared"].map(|n| buffer(&ctx, n));
        let mut g = FrameGraph::audited();
        g.declare("first", Stage::Trace, &[], &[&a, &b], &[])
            .expect("declared");
        g.declare("second", Stage::Trace, &[&a], &[], &[])
            .expect("declared");
        let push = |addresses: &[u64]| PushRecord {
            pipeline: "second's pipeline".to_string(),
            bytes: addresses.iter().flat_map(|v| v.to_le_bytes()).collect(),
        };
        // An address inside a declared buffer, an unknown one and zero are fine.
        g.audit(&[push(&[a.device_address() + 16, 0x10, 0])])
            .expect("declared");
        let e = g
            .audit(&[push(&[a.device_address(), b.device_address() + 8])])
            .expect_err("b is registered and undeclared");
        let msg = e.to_string();
        assert!(
            msg.contains("pass `second`") && msg.contains("`undeclared`"),
            "{msg}"
        );
        // Not audited: no check.
        let mut quiet = FrameGraph::default();
        quiet
            .declare("first", Stage::Trace, &[], &[&a, &b], &[])
            .expect("declared");
        quiet
            .declare("second", Stage::Trace, &[&a], &[], &[])
            .expect("declared");
        quiet
            .audit(&[push(&[b.device_address()])])
            .expect("no audit");
        drop((a, b));
        assert_clean(ctx);
    }
}
