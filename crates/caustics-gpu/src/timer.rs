//! GPU timing of named pass scopes with timestamp queries.
//!
//! Inputs: a command buffer and pass names (lowercase phrases, which also become debug
//! labels). Outputs: per-pass GPU milliseconds once the command buffer has completed.
//! Usage: `timer.reset(cmd)` once per recording, then `timer.begin(cmd, "name")` /
//! `timer.end(cmd)` around each pass (scopes may nest; `timer.begin_part` for the parts of
//! a pass), submit and wait, `timer.results()`.

use std::sync::Arc;

use ash::vk;

use crate::context::{Context, Shared};
use crate::error::{GpuError, Result, VkContext};

/// GPU time of one pass.
#[derive(Clone, Debug, PartialEq)]
pub struct PassTime {
    pub name: String,
    pub milliseconds: f64,
}

/// A timestamp query pool for up to `capacity` pass scopes per recording.
pub struct GpuTimer {
    shared: Arc<Shared>,
    pool: vk::QueryPool,
    capacity: u32,
    period_ns: f64,
    valid_mask: u64,
    /// Names of the scopes in the order they began; scope k uses queries 2k and 2k+1.
    scopes: Vec<String>,
    /// Scopes begun and not yet ended, innermost last.
    open: Vec<u32>,
    /// Scopes that did not fit; `results` reports them as an error.
    overflow: usize,
}

impl GpuTimer {
    /// Resets the queries; record it before any scope, outside a render pass.
    pub fn reset(&mut self, cmd: vk::CommandBuffer) {
        // SAFETY: `cmd` is recording on this device; the pool has 2 * capacity queries.
        unsafe {
            self.shared
                .device
                .cmd_reset_query_pool(cmd, self.pool, 0, 2 * self.capacity)
        };
        self.scopes.clear();
        self.open.clear();
        self.overflow = 0;
    }

    /// Opens scope `name`: a debug label and a timestamp when the GPU reaches it (the
    /// scope also holds whatever earlier work is still running then).
    pub fn begin(&mut self, cmd: vk::CommandBuffer, name: &str) {
        self.open_scope(cmd, name, vk::PipelineStageFlags::TOP_OF_PIPE);
    }

    /// Opens scope `name` with its timestamp written once every earlier command is done: for
    /// the parts of a pass, nested in its scope, so that they divide it without overlap.
    pub fn begin_part(&mut self, cmd: vk::CommandBuffer, name: &str) {
        self.open_scope(cmd, name, vk::PipelineStageFlags::BOTTOM_OF_PIPE);
    }

    fn open_scope(&mut self, cmd: vk::CommandBuffer, name: &str, stage: vk::PipelineStageFlags) {
        self.shared.begin_label(cmd, name);
        if self.scopes.len() as u32 >= self.capacity {
            self.overflow += 1;
            self.open.push(u32::MAX);
            return;
        }
        let k = self.scopes.len() as u32;
        self.scopes.push(name.to_string());
        self.open.push(k);
        // SAFETY: query 2k was reset by `reset` in this recording.
        unsafe {
            self.shared
                .device
                .cmd_write_timestamp(cmd, stage, self.pool, 2 * k)
        };
    }

    /// Closes the innermost open scope; does nothing when none is open.
    pub fn end(&mut self, cmd: vk::CommandBuffer) {
        let Some(k) = self.open.pop() else {
            return;
        };
        if k != u32::MAX {
            // SAFETY: as in `begin`; BOTTOM_OF_PIPE waits for all work of the scope.
            unsafe {
                self.shared.device.cmd_write_timestamp(
                    cmd,
                    vk::PipelineStageFlags::BOTTOM_OF_PIPE,
                    self.pool,
                    2 * k + 1,
                )
            };
        }
        self.shared.end_label(cmd);
    }

    /// Per-pass milliseconds of the last recording, in the order the scopes began. Call after
    /// the command buffer completed (e.g. after `submit_and_wait`).
    pub fn results(&self) -> Result<Vec<PassTime>> {
        if self.overflow > 0 {
            return Err(GpuError::Invalid(format!(
                "{} pass scope(s) did not fit in a timer of {} scopes: create it with more",
                self.overflow, self.capacity
            )));
        }
        if !self.open.is_empty() {
            return Err(GpuError::Invalid(format!(
                "{} timer scope(s) were begun and never ended",
                self.open.len()
            )));
        }
        if self.scopes.is_empty() {
            return Ok(Vec::new());
        }
        let mut ticks = vec![0u64; 2 * self.scopes.len()];
        // SAFETY: those queries were written in the completed recording; WAIT makes it block
        // until they are available rather than return stale data.
        unsafe {
            self.shared.device.get_query_pool_results(
                self.pool,
                0,
                &mut ticks,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
        }
        .what("reading timestamp queries")?;
        Ok(self
            .scopes
            .iter()
            .zip(ticks.chunks_exact(2))
            .map(|(name, t)| {
                let delta = t[1].wrapping_sub(t[0]) & self.valid_mask;
                PassTime {
                    name: name.clone(),
                    milliseconds: delta as f64 * self.period_ns * 1e-6,
                }
            })
            .collect())
    }
}

/// The parts of one pass timed in nested scopes when a timer is given, else nothing: what a
/// pass's `record_timed` records with, and its `record` without a timer.
pub struct PartTimer<'a> {
    timer: Option<&'a mut GpuTimer>,
}

impl<'a> PartTimer<'a> {
    pub fn new(timer: Option<&'a mut GpuTimer>) -> Self {
        Self { timer }
    }

    /// Opens part `name` ([`GpuTimer::begin_part`]).
    pub fn begin(&mut self, cmd: vk::CommandBuffer, name: &str) {
        if let Some(t) = self.timer.as_deref_mut() {
            t.begin_part(cmd, name);
        }
    }

    /// Closes the part opened last.
    pub fn end(&mut self, cmd: vk::CommandBuffer) {
        if let Some(t) = self.timer.as_deref_mut() {
            t.end(cmd);
        }
    }
}

impl Drop for GpuTimer {
    fn drop(&mut self) {
        // SAFETY: every submission through the context is waited for, so it is unused.
        unsafe { self.shared.device.destroy_query_pool(self.pool, None) };
    }
}

impl Context {
    /// A timer for up to `capacity` pass scopes per recording, named `name`.
    pub fn create_timer(&self, name: &str, capacity: u32) -> Result<GpuTimer> {
        let f = self.features();
        if !f.timestamps {
            return Err(GpuError::Unsupported {
                what: "timestamp queries".to_string(),
                hint: "its queue family reports no valid timestamp bits; time passes on the CPU instead".to_string(),
            });
        }
        if capacity == 0 {
            return Err(GpuError::Invalid(format!(
                "timer `{name}` needs room for at least one scope"
            )));
        }
        let info = vk::QueryPoolCreateInfo::default()
            .query_type(vk::QueryType::TIMESTAMP)
            .query_count(2 * capacity);
        // SAFETY: a valid create info; destroyed in `Drop`.
        let pool = unsafe { self.device().create_query_pool(&info, None) }
            .what(format!("creating timer `{name}`"))?;
        self.set_name(pool, name);
        let bits = f.timestamp_valid_bits;
        Ok(GpuTimer {
            shared: self.shared.clone(),
            pool,
            capacity,
            period_ns: f.timestamp_period_ns as f64,
            valid_mask: if bits >= 64 {
                u64::MAX
            } else {
                (1u64 << bits) - 1
            },
            scopes: Vec::new(),
            open: Vec::new(),
            overflow: 0,
        })
    }
}
