//! `caustics bench` (without `--trace`): GPU time of every pass of the GPU frame.
//!
//! Inputs: a [`Config`] (scene and camera, image size, caustics-map side, timed frames,
//! warm-up frames, trace backend, validation on or off). Outputs: a [`Report`] with the
//! device, the settings, every pass's GPU milliseconds per timed frame with their median,
//! p95, minimum and maximum, the same for the per-frame total (the frame's GPU span, its first
//! command to its last: passes that overlap make their scopes add up to more) and for the host's wall clock of a frame, and what the
//! allocator held after the warm-up and after the last frame. `output::frame_bench_table`
//! and `output::write_frame_bench_json` print it. Shaders: those of the GPU frame
//! (`caustics-frame`).
//!
//! One [`GpuRenderer`] renders every frame; frame k (warm-up frames first) is the scene at
//! time k / 60 s, so the water and the moving objects change from frame to frame as in an
//! animation. Frames are run with [`GpuRenderer::run_frame`] (one submission, waited for)
//! and never read back: the GPU times come from the renderer's timestamp queries, and the
//! host time is that of `run_frame` (water generation, uploads, recording, submission and
//! the wait).

use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context as _, Result};
use caustics_core::scene::{Camera, Scene};
use caustics_gpu::{ContextOptions, MemoryUsage, TraceBackend};
use caustics_trace::TraceChoice;

use crate::bench::rays::{self as bench, Device};
use caustics_frame::{
    CausticsMapMethod, GatherResolution, GpuRenderSettings, GpuRenderer, SurfaceCaustics,
    UnderwaterBeams,
};
use caustics_raster::MapMethod;

/// Seconds of animation time between two benchmark frames (60 frames per second).
pub const FRAME_STEP_S: f64 = 1.0 / 60.0;
/// Defaults of the command line.
pub const DEFAULT_WIDTH: u32 = 1920;
pub const DEFAULT_HEIGHT: u32 = 1080;
pub const DEFAULT_FRAMES: u32 = 100;
pub const DEFAULT_WARMUP: u32 = 10;

/// What to measure.
pub struct Config<'a> {
    pub scene: &'a Scene,
    /// How the scene was named on the command line ("built-in default" or the path).
    pub scene_name: String,
    pub camera: Camera,
    pub camera_name: String,
    pub width: u32,
    pub height: u32,
    pub caustics_map: u32,
    /// Timed frames.
    pub frames: u32,
    /// Untimed frames before them (pipelines warm, caches filled).
    pub warmup: u32,
    pub trace: TraceChoice,
    pub underwater_beams: UnderwaterBeams,
    pub gather_resolution: GatherResolution,
    pub surface_caustics: SurfaceCaustics,
    pub caustics_map_method: CausticsMapMethod,
    /// Vulkan validation on (slower; checks the frame's Vulkan use and its leaks).
    pub validate: bool,
}

/// Statistics of one series of per-frame milliseconds.
#[derive(Clone, Debug)]
pub struct Series {
    pub name: String,
    /// One value per timed frame, in order.
    pub samples_ms: Vec<f64>,
    pub median_ms: f64,
    /// `None` below `bench::P95_MIN_RUNS` frames.
    pub p95_ms: Option<f64>,
    pub min_ms: f64,
    pub max_ms: f64,
}

impl Series {
    fn new(name: &str, samples_ms: Vec<f64>) -> Series {
        let (median_ms, p95_ms, min_ms) = bench::statistics(&samples_ms);
        let max_ms = samples_ms.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        Series {
            name: name.to_string(),
            samples_ms,
            median_ms,
            p95_ms,
            min_ms,
            max_ms,
        }
    }
}

/// Everything a frame benchmark found.
#[derive(Clone, Debug)]
pub struct Report {
    pub device: Device,
    pub trace_backend: TraceBackend,
    /// How a camera in the water's volumetrics were made (`Hulls` or `Gather`).
    pub underwater_beams: UnderwaterBeams,
    pub gather_resolution: GatherResolution,
    pub surface_caustics: SurfaceCaustics,
    /// How step 2 found the water (`Raster` or `Traced`).
    pub caustics_map_method: MapMethod,
    pub scene: String,
    pub camera: String,
    pub width: u32,
    pub height: u32,
    pub caustics_map: u32,
    pub frames: u32,
    pub warmup: u32,
    pub validation: bool,
    /// Every pass scope in recording order.
    pub passes: Vec<Series>,
    /// Each frame's GPU span (`GpuRenderer::frame_milliseconds`).
    pub total: Series,
    /// The host's wall clock of each `run_frame`.
    pub host: Series,
    /// The allocator after the warm-up frames and after the last timed frame.
    pub memory_after_warmup: MemoryUsage,
    pub memory_after_last: MemoryUsage,
    /// Validation errors, and leaks found once the renderer was dropped (validation only).
    pub validation_errors: Vec<String>,
    pub leaks: Option<String>,
    /// Submissions per timed frame, each waited for on the host (the frame's own and the
    /// tracer's updates).
    pub submissions_per_frame: f64,
    /// The host process's CPU time (user and system, all threads) per timed frame, in ms;
    /// `None` where `/proc/self/stat` cannot be read.
    pub host_cpu_ms_per_frame: Option<f64>,
}

impl Report {
    /// Buffers and images made per timed frame (transient staging buffers included).
    pub fn objects_created_per_frame(&self) -> f64 {
        (self.memory_after_last.created - self.memory_after_warmup.created) as f64
            / f64::from(self.frames)
    }
}

/// Runs the benchmark; any pass failing fails it.
pub fn run(config: &Config<'_>) -> Result<Report> {
    let ctx = caustics_gpu::Context::new(&ContextOptions {
        validation: config.validate,
        ..Default::default()
    })
    .context(
        "`caustics bench` measures the GPU frame and needs a Vulkan device (`bench --trace \
         --backends cpu` measures the CPU trace backend without one)",
    )?;
    let ctx = Arc::new(ctx);
    let device = Device::of(&ctx);
    let settings = GpuRenderSettings {
        caustics_map: config.caustics_map,
        trace: config.trace,
        underwater_beams: config.underwater_beams,
        gather_resolution: config.gather_resolution,
        surface_caustics: config.surface_caustics,
        caustics_map_method: config.caustics_map_method,
        ..GpuRenderSettings::for_scene(config.scene, config.width, config.height)
    };
    let mut renderer = GpuRenderer::new(ctx.clone(), config.scene, &config.camera, &settings)
        .with_context(|| format!("the GPU frame cannot run on `{}`", device.name))?;
    for w in renderer.warnings() {
        eprintln!("warning: {w}");
    }
    let trace_backend = renderer.trace_backend();
    let underwater_beams = renderer.underwater_beams();
    let caustics_map_method = renderer.caustics_map_method();
    let time = |k: u32| (f64::from(k) * FRAME_STEP_S) as f32;
    for k in 0..config.warmup {
        renderer
            .run_frame(time(k))
            .with_context(|| format!("warm-up frame {k}"))?;
    }
    let memory_after_warmup = ctx.memory_usage();
    let submissions_before = ctx.submission_count();
    let cpu_before = process_cpu_ms();
    // Per pass in first-seen order: its milliseconds in each timed frame (a name recorded
    // more than once in a frame adds up).
    let mut passes: Vec<(String, Vec<f64>)> = Vec::new();
    let mut totals = Vec::new();
    let mut host = Vec::new();
    for i in 0..config.frames {
        let k = config.warmup + i;
        let start = Instant::now();
        let times = renderer
            .run_frame(time(k))
            .with_context(|| format!("frame {k}"))?;
        host.push(start.elapsed().as_secs_f64() * 1e3);
        for p in &times {
            let slot = match passes.iter().position(|(n, _)| *n == p.name) {
                Some(s) => s,
                None => {
                    passes.push((p.name.clone(), Vec::new()));
                    passes.len() - 1
                }
            };
            let samples = &mut passes[slot].1;
            // A pass missing from earlier frames counts zero there.
            samples.resize(i as usize + 1, 0.0);
            samples[i as usize] += p.milliseconds;
        }
        let span = renderer
            .frame_milliseconds()
            .with_context(|| format!("frame {k} has no GPU span"))?;
        totals.push(span);
    }
    let memory_after_last = ctx.memory_usage();
    let frames_f = f64::from(config.frames);
    let submissions_per_frame = (ctx.submission_count() - submissions_before) as f64 / frames_f;
    let host_cpu_ms_per_frame = cpu_before
        .zip(process_cpu_ms())
        .map(|(a, b)| (b - a) / frames_f);
    drop(renderer);
    let frames = config.frames as usize;
    let passes = passes
        .into_iter()
        .map(|(name, mut samples)| {
            samples.resize(frames, 0.0);
            Series::new(&name, samples)
        })
        .collect();
    let validation_errors = ctx.validation_errors();
    let leaks = if config.validate {
        let leaks = ctx.leak_report();
        (!leaks.is_empty()).then(|| leaks.to_string())
    } else {
        None
    };
    Ok(Report {
        device,
        trace_backend,
        underwater_beams,
        gather_resolution: config.gather_resolution,
        surface_caustics: config.surface_caustics,
        caustics_map_method,
        scene: config.scene_name.clone(),
        camera: config.camera_name.clone(),
        width: config.width,
        height: config.height,
        caustics_map: config.caustics_map,
        frames: config.frames,
        warmup: config.warmup,
        validation: config.validate,
        passes,
        total: Series::new("total", totals),
        host: Series::new("host frame", host),
        memory_after_warmup,
        memory_after_last,
        validation_errors,
        leaks,
        submissions_per_frame,
        host_cpu_ms_per_frame,
    })
}

/// The CPU time this process has used (user and system, every thread), in milliseconds, from
/// `/proc/self/stat` (Linux; clock ticks of 10 ms); `None` elsewhere.
fn process_cpu_ms() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The fields after the command name, which is in parentheses and may hold spaces.
    let fields: Vec<&str> = stat.rsplit_once(')')?.1.split_whitespace().collect();
    // utime and stime are fields 14 and 15 of the line, 12 and 13 after the name.
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks * 10.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn series_statistics() {
        let s = Series::new("x", (1..=20).map(f64::from).collect());
        assert_eq!(s.median_ms, 10.5);
        assert_eq!(s.min_ms, 1.0);
        assert_eq!(s.max_ms, 20.0);
        let p95 = s.p95_ms.unwrap();
        assert!((p95 - 19.05).abs() < 1e-9, "{p95}");
        assert!(Series::new("y", vec![1.0, 2.0]).p95_ms.is_none());
    }
}
