//! `caustics bench --trace`: throughput of the trace backends on caustic-style rays.
//!
//! Inputs: a [`Config`] (backends, scene sizes in triangles, ray-grid sides, timed runs per
//! measurement, validation on or off). Outputs: a [`Report`] with one [`Row`] per backend,
//! scene and ray count (every run's time, median, p95, Mrays/s, and the agreement with the
//! CPU oracle on a subsample of the rays), the backends that could not be made and why, and
//! the failures of single measurements. `output::bench_table` and `output::write_bench_json`
//! print it. Shaders: those of the backends measured.
//!
//! The workload is deterministic. Scene: a terrain-like displaced grid of the requested
//! number of triangles as the floor (20 x 20 m, +-0.5 m of relief) with nine instances of one
//! box (six pillars, three blocks) standing on it. Rays: an N x N grid on a water plane
//! 3 m above the floor, each the sun's direction (50 degrees up) refracted into water
//! (IOR 1.33) through a gently wavy normal, so neighbouring rays stay coherent as a caustics
//! map's texels do. The rays are made on the host once per grid and uploaded once.
//!
//! Timing: GPU backends run one submission per run, `Tracer::record` between two GPU
//! timestamps (`caustics_gpu::GpuTimer`), after one untimed warm-up run; devices without
//! timestamp queries fall back to the host wall clock of the submission, and the report says
//! so. The CPU backend is timed by the host wall clock of `Tracer::trace` (all rayon threads).

use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context as _, Result, bail};
use caustics_core::mesh::Mesh;
use caustics_core::optics::refract;
use caustics_core::scene::primitives::{cube, terrain};
use caustics_gpu::{Buffer, Context, ContextOptions, MemoryLocation, TraceBackend, vk};
use caustics_trace::gpu_types::{Agreement, GpuHit, GpuRay, compare, trace_cpu};
use caustics_trace::{CpuScene, InstanceDesc, Ray, SceneSummary, TraceChoice, Tracer};
use glam::{Affine3A, Quat, Vec3};

use crate::trace;

/// Rays checked against the CPU oracle per measurement (all of them when there are fewer).
pub const ORACLE_SAMPLE: usize = 4096;
/// Same ids on at least this fraction of the checked rays, and no hit/miss disagreement,
/// counts as agreeing with the oracle; anything less is flagged in the report.
pub const AGREEMENT_BAR: f64 = 0.999;
/// Runs below which no p95 is reported: with fewer, it says little beyond the maximum.
pub const P95_MIN_RUNS: usize = 5;
/// Bounds on the sizes, so a typo cannot ask for terabytes.
pub const MAX_GRID: u32 = 4096;
pub const MAX_TRIANGLES: usize = 16_000_000;
pub const MIN_TRIANGLES: usize = 2;

/// The workload in one sentence, for reports.
pub const WORKLOAD: &str = "closest-hit caustic rays: an N x N grid on a water plane 3 m above \
    the floor, the sun (50 degrees up, 30 degrees azimuth) refracted with IOR 1.33 through a \
    wavy normal; scene: a displaced terrain grid of the given triangles (20 x 20 m, +-0.5 m) \
    and nine instances of one box";

/// Side of the square floor in metres.
const FLOOR_SIZE: f32 = 20.0;
/// Height of the water plane the rays start on, above the floor's mean level.
const WATER_HEIGHT: f32 = 3.0;
/// Half the side of the square of ray origins; refraction moves rays about 1.7 m sideways
/// on the way down, so every ray still lands on the floor.
const RAY_HALF_SIZE: f32 = 7.0;
const SUN_ELEVATION_DEG: f32 = 50.0;
const SUN_AZIMUTH_DEG: f32 = 30.0;
const WATER_IOR: f32 = 1.33;
const TERRAIN_SEED: u64 = 7;

/// What to measure.
#[derive(Clone, Debug)]
pub struct Config {
    /// Backends by name; `None` means every backend this device can make, CPU included.
    pub backends: Option<Vec<TraceBackend>>,
    /// Floor triangles of each scene.
    pub triangles: Vec<usize>,
    /// Ray-grid sides: a side N traces N x N rays.
    pub grids: Vec<u32>,
    /// Timed runs per measurement (after one warm-up).
    pub repeat: usize,
    /// Vulkan validation on (slower; for checking the benchmark's own Vulkan use).
    pub validate: bool,
}

/// How a row was timed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Clock {
    /// GPU timestamps around the recorded trace.
    GpuTimestamps,
    /// Host wall clock: of `Tracer::trace` for the CPU backend, of the whole submission for a
    /// GPU backend on a device without timestamp queries.
    Host,
}

impl Clock {
    pub fn name(self) -> &'static str {
        match self {
            Clock::GpuTimestamps => "gpu timestamps",
            Clock::Host => "host wall clock",
        }
    }
}

/// One measurement: a backend on one scene with one ray count.
#[derive(Clone, Debug)]
pub struct Row {
    pub backend: TraceBackend,
    pub clock: Clock,
    pub scene: SceneSummary,
    /// Host wall clock of making the tracer for this scene (BVH or acceleration-structure
    /// builds and uploads).
    pub build_ms: f64,
    pub grid: u32,
    pub rays: usize,
    /// Every timed run, in order.
    pub times_ms: Vec<f64>,
    pub median_ms: f64,
    pub p95_ms: Option<f64>,
    pub min_ms: f64,
    pub mrays_per_s: f64,
    /// The backend's hits against the oracle's on [`ORACLE_SAMPLE`] evenly spaced rays.
    pub agreement: Agreement,
    /// Fraction of the checked rays the oracle says hit something.
    pub oracle_hit_fraction: f64,
}

impl Row {
    /// Whether the backend meets [`AGREEMENT_BAR`] with no hit/miss disagreement.
    pub fn agrees(&self) -> bool {
        self.agreement.fraction_same_ids() >= AGREEMENT_BAR
            && self.agreement.hit_miss_mismatches == 0
    }
}

/// A backend left out, and why.
#[derive(Clone, Debug)]
pub struct Skipped {
    pub backend: TraceBackend,
    /// `Some` when it failed on one scene only (e.g. out of memory at the largest size).
    pub triangles: Option<usize>,
    pub grid: Option<u32>,
    pub reason: String,
}

/// The device the GPU rows ran on.
#[derive(Clone, Debug)]
pub struct Device {
    pub name: String,
    pub kind: String,
    pub driver: String,
    pub api: String,
}

impl Device {
    /// The context's device as reports name it.
    pub fn of(ctx: &Context) -> Device {
        let d = ctx.device_info();
        Device {
            name: d.name.clone(),
            kind: d.kind.as_str().to_string(),
            driver: format!("{} {} ({})", d.driver_name, d.driver_version, d.driver_info),
            api: ctx.api_version().to_string(),
        }
    }
}

/// Everything a bench run found.
#[derive(Clone, Debug)]
pub struct Report {
    /// `None` when no Vulkan device was opened (only the CPU backend ran).
    pub device: Option<Device>,
    /// Why there is no device, when there is none.
    pub no_device: Option<String>,
    pub host_threads: usize,
    pub repeat: usize,
    pub rows: Vec<Row>,
    pub skipped: Vec<Skipped>,
    /// Validation messages when validation was on.
    pub validation_errors: Vec<String>,
    pub validation: bool,
}

/// Parses a triangle count: digits with an optional `k` (thousand) or `M` (million) suffix,
/// e.g. `10k`, `1M`, `2500`.
pub fn parse_triangles(s: &str) -> std::result::Result<usize, String> {
    let t = s.trim();
    let (digits, scale) = match t.as_bytes().last() {
        Some(b'k' | b'K') => (&t[..t.len() - 1], 1_000.0),
        Some(b'm' | b'M') => (&t[..t.len() - 1], 1_000_000.0),
        _ => (t, 1.0),
    };
    let value: f64 = digits
        .parse()
        .map_err(|_| format!("`{s}` is not a triangle count such as 10000, 10k or 1M"))?;
    let n = value * scale;
    if !n.is_finite() || n < MIN_TRIANGLES as f64 || n > MAX_TRIANGLES as f64 {
        return Err(format!(
            "{s} triangles is out of range: use {MIN_TRIANGLES} to {MAX_TRIANGLES}"
        ));
    }
    Ok(n.round() as usize)
}

/// Parses a ray-grid side: `N` (or `N^2`) traces N x N rays.
pub fn parse_grid(s: &str) -> std::result::Result<u32, String> {
    let t = s.trim();
    let t = t.strip_suffix("^2").unwrap_or(t);
    let n: u32 = t
        .parse()
        .map_err(|_| format!("`{s}` is not a ray-grid side such as 64 (64 x 64 rays)"))?;
    if n == 0 || n > MAX_GRID {
        return Err(format!(
            "ray-grid side {n} is out of range: use 1 to {MAX_GRID} (N traces N x N rays)"
        ));
    }
    Ok(n)
}

/// The benchmark scene: the floor (a displaced grid of about `triangles` triangles) and nine
/// box instances. Deterministic.
pub fn scene(triangles: usize) -> Vec<InstanceDesc> {
    // terrain(r) has 2 (r - 1)^2 triangles.
    let quads = ((triangles as f64 / 2.0).sqrt().round() as u32).max(1);
    let floor = Arc::new(terrain(quads + 1, TERRAIN_SEED));
    // terrain's heights lie within +-0.1 of the unit square; this gives +-0.5 m.
    let relief = 5.0;
    let mut instances = vec![InstanceDesc {
        mesh: floor,
        transform: Affine3A::from_scale(Vec3::new(FLOOR_SIZE, relief, FLOOR_SIZE)),
        mask: 0xff,
    }];
    let block: Arc<Mesh> = Arc::new(cube());
    // Pillars on a ring, from below the floor's lowest point (-0.5 m) up to 1.4-2.0 m.
    for k in 0..6 {
        let a = k as f32 * std::f32::consts::TAU / 6.0 + 0.3;
        let height = 2.0 + 0.3 * (k % 3) as f32;
        instances.push(InstanceDesc {
            mesh: block.clone(),
            transform: Affine3A::from_scale_rotation_translation(
                Vec3::new(0.4, height, 0.4),
                Quat::from_rotation_y(0.5 * a),
                Vec3::new(4.5 * a.cos(), height / 2.0 - 0.6, 4.5 * a.sin()),
            ),
            mask: 0xff,
        });
    }
    for (k, (x, z)) in [(-1.5f32, 1.0f32), (2.0, -2.5), (0.5, 6.0)]
        .into_iter()
        .enumerate()
    {
        instances.push(InstanceDesc {
            mesh: block.clone(),
            transform: Affine3A::from_scale_rotation_translation(
                Vec3::new(1.6, 0.9, 1.1),
                Quat::from_rotation_y(0.7 * k as f32 + 0.2),
                Vec3::new(x, 0.0, z),
            ),
            mask: 0xff,
        });
    }
    instances
}

/// The sun's direction of travel: `SUN_ELEVATION_DEG` above the horizon.
fn sun_direction() -> Vec3 {
    let (e, a) = (SUN_ELEVATION_DEG.to_radians(), SUN_AZIMUTH_DEG.to_radians());
    Vec3::new(e.cos() * a.cos(), -e.sin(), e.cos() * a.sin())
}

/// The water's normal at (x, z): three summed sines of slope at most about 0.1.
fn water_normal(x: f32, z: f32) -> Vec3 {
    // Gradient of h = 0.03 sin(1.3x + 0.4z) + 0.02 sin(2.1z - 0.7x + 1) + 0.005 sin(4.3x + 3.1z).
    let (c1, c2, c3) = (
        (1.3 * x + 0.4 * z).cos(),
        (2.1 * z - 0.7 * x + 1.0).cos(),
        (4.3 * x + 3.1 * z).cos(),
    );
    let hx = 0.03 * 1.3 * c1 - 0.02 * 0.7 * c2 + 0.005 * 4.3 * c3;
    let hz = 0.03 * 0.4 * c1 + 0.02 * 2.1 * c2 + 0.005 * 3.1 * c3;
    Vec3::new(-hx, 1.0, -hz).normalize()
}

/// `n` x `n` caustic rays: origins at the centres of a grid of cells on the water plane,
/// directions the sun's refracted into the water. Closest-hit rays, every mask bit.
pub fn rays(n: u32) -> Vec<GpuRay> {
    let sun = sun_direction();
    let mut rays = Vec::with_capacity(n as usize * n as usize);
    for j in 0..n {
        for i in 0..n {
            let x = ((i as f32 + 0.5) / n as f32 * 2.0 - 1.0) * RAY_HALF_SIZE;
            let z = ((j as f32 + 0.5) / n as f32 * 2.0 - 1.0) * RAY_HALF_SIZE;
            // Into the denser medium there is no total internal reflection.
            let direction = refract(sun, water_normal(x, z), 1.0, WATER_IOR)
                .direction()
                .unwrap_or(sun);
            let ray = Ray {
                mask: 0xff,
                ..Ray::new(Vec3::new(x, WATER_HEIGHT, z), direction)
            };
            rays.push(GpuRay::closest(&ray));
        }
    }
    rays
}

/// Indices of the rays checked against the oracle: evenly spaced over all of them.
fn sample_indices(count: usize) -> Vec<usize> {
    let k = count.min(ORACLE_SAMPLE);
    (0..k).map(|i| i * count / k).collect()
}

/// Median, p95 (linear interpolation between order statistics, as numpy's default) and
/// minimum of `times`; no p95 below [`P95_MIN_RUNS`] runs.
pub fn statistics(times: &[f64]) -> (f64, Option<f64>, f64) {
    let mut sorted = times.to_vec();
    sorted.sort_by(f64::total_cmp);
    let quantile = |q: f64| {
        let pos = q * (sorted.len() - 1) as f64;
        let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
        sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
    };
    let p95 = (sorted.len() >= P95_MIN_RUNS).then(|| quantile(0.95));
    (quantile(0.5), p95, sorted[0])
}

/// GPU-side state shared by every GPU measurement: one ray buffer and one hit buffer per
/// grid (uploaded once), and the timer.
struct GpuRig {
    rays: Vec<Buffer>,
    hits: Vec<Buffer>,
    timer: Option<caustics_gpu::GpuTimer>,
}

impl GpuRig {
    fn new(ctx: &Context, ray_sets: &[(u32, Vec<GpuRay>)]) -> Result<GpuRig> {
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        let mut rays = Vec::new();
        let mut hits = Vec::new();
        for (n, set) in ray_sets {
            rays.push(ctx.create_buffer_with_data(
                set,
                usage,
                MemoryLocation::GpuOnly,
                &format!("bench rays {n}x{n}"),
            )?);
            hits.push(ctx.create_buffer(
                (set.len() * size_of::<GpuHit>()) as u64,
                usage,
                MemoryLocation::GpuOnly,
                &format!("bench hits {n}x{n}"),
            )?);
        }
        let timer = if ctx.features().timestamps {
            Some(ctx.create_timer("bench trace", 1)?)
        } else {
            None
        };
        Ok(GpuRig { rays, hits, timer })
    }

    /// One run: one submission recording the trace of grid `g`; its time in milliseconds.
    fn run(&mut self, ctx: &Context, tracer: &dyn Tracer, g: usize) -> Result<(f64, Clock)> {
        let (rays, hits) = (&self.rays[g], &self.hits[g]);
        let count = (rays.size() / size_of::<GpuRay>() as u64) as u32;
        let start = Instant::now();
        let timer = self.timer.as_mut();
        let timed = ctx.submit_and_wait("bench trace run", |cmd| {
            // The previous run wrote the same hit buffer; order this run's writes after it.
            let barrier = vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::MEMORY_WRITE)
                .dst_access_mask(vk::AccessFlags::MEMORY_READ | vk::AccessFlags::MEMORY_WRITE);
            // SAFETY: `cmd` is recording on this context's device.
            unsafe {
                ctx.device().cmd_pipeline_barrier(
                    cmd,
                    vk::PipelineStageFlags::ALL_COMMANDS,
                    vk::PipelineStageFlags::ALL_COMMANDS,
                    vk::DependencyFlags::empty(),
                    &[barrier],
                    &[],
                    &[],
                )
            };
            match timer {
                Some(timer) => {
                    timer.reset(cmd);
                    timer.begin(cmd, "trace rays");
                    let r = tracer.record(cmd, rays, hits, count);
                    timer.end(cmd);
                    r
                }
                None => tracer.record(cmd, rays, hits, count),
            }
        })?;
        let wall_ms = start.elapsed().as_secs_f64() * 1e3;
        timed?;
        match &self.timer {
            Some(timer) => {
                let ms = timer
                    .results()?
                    .first()
                    .map(|p| p.milliseconds)
                    .context("the timer returned no scope")?;
                Ok((ms, Clock::GpuTimestamps))
            }
            None => Ok((wall_ms, Clock::Host)),
        }
    }
}

/// Times `tracer` on grid `g`: one warm-up run, then `repeat` timed runs; returns the times,
/// the clock and the hits of the last run at the sampled rays.
fn measure(
    ctx: Option<&Context>,
    rig: Option<&mut GpuRig>,
    tracer: &dyn Tracer,
    g: usize,
    rays: &[GpuRay],
    sample: &[usize],
    repeat: usize,
) -> Result<(Vec<f64>, Clock, Vec<GpuHit>)> {
    let mut times = Vec::with_capacity(repeat);
    if tracer.backend() == TraceBackend::Cpu {
        let mut hits = Vec::new();
        for run in 0..=repeat {
            let start = Instant::now();
            hits = tracer.trace(rays)?;
            if run > 0 {
                times.push(start.elapsed().as_secs_f64() * 1e3);
            }
        }
        let picked = sample.iter().map(|&i| hits[i]).collect();
        return Ok((times, Clock::Host, picked));
    }
    let (Some(ctx), Some(rig)) = (ctx, rig) else {
        bail!("the {} backend needs a Vulkan device", tracer.backend());
    };
    let mut clock = Clock::GpuTimestamps;
    for run in 0..=repeat {
        let (ms, c) = rig.run(ctx, tracer, g)?;
        clock = c;
        if run > 0 {
            times.push(ms);
        }
    }
    let hits: Vec<GpuHit> = ctx.read_back(&rig.hits[g])?;
    let picked = sample.iter().map(|&i| hits[i]).collect();
    Ok((times, clock, picked))
}

/// Which backends to run, and the skipped ones with their reasons. Every GPU backend is made
/// once on a small scene first, so one that cannot be made here is reported as unavailable
/// with `create_tracer`'s own words.
fn choose_backends(
    ctx: Option<&Arc<Context>>,
    asked: Option<&[TraceBackend]>,
    no_device: Option<&str>,
) -> (Vec<TraceBackend>, Vec<Skipped>) {
    let candidates: Vec<TraceBackend> = match asked {
        Some(list) => {
            let mut v = Vec::new();
            for b in list {
                if !v.contains(b) {
                    v.push(*b);
                }
            }
            v
        }
        None => TraceBackend::ALL.to_vec(),
    };
    let probe_scene = scene(200);
    let mut run = Vec::new();
    let mut skipped = Vec::new();
    for b in candidates {
        let reason = if b == TraceBackend::Cpu {
            None
        } else if let Some(ctx) = ctx {
            match trace::lacks(ctx, b) {
                Some(r) => Some(r),
                None => caustics_trace::create_tracer(
                    Some(ctx),
                    TraceChoice::Backend(b),
                    &probe_scene,
                    &caustics_trace::SceneOptions::default(),
                )
                .err()
                .map(|e| e.to_string()),
            }
        } else {
            Some(format!(
                "there is no Vulkan device ({})",
                no_device.unwrap_or("none was opened")
            ))
        };
        match reason {
            None => run.push(b),
            Some(reason) => skipped.push(Skipped {
                backend: b,
                triangles: None,
                grid: None,
                reason,
            }),
        }
    }
    (run, skipped)
}

/// Runs the benchmark. Progress goes to stderr, one line per measurement.
pub fn run(config: &Config) -> Result<Report> {
    let wants_gpu = config
        .backends
        .as_ref()
        .is_none_or(|list| list.iter().any(|b| *b != TraceBackend::Cpu));
    let (ctx, no_device) = if wants_gpu {
        match Context::new(&ContextOptions {
            validation: config.validate,
            ..Default::default()
        }) {
            Ok(ctx) => (Some(Arc::new(ctx)), None),
            Err(e) => (None, Some(e.to_string())),
        }
    } else {
        (None, None)
    };
    let (backends, mut skipped) = choose_backends(
        ctx.as_ref(),
        config.backends.as_deref(),
        no_device.as_deref(),
    );
    for s in &skipped {
        eprintln!("bench: {} is not available: {}", s.backend, s.reason);
    }
    if backends.is_empty() {
        bail!(
            "none of the requested trace backends can run here: {}",
            skipped
                .iter()
                .map(|s| format!("{}: {}", s.backend, s.reason))
                .collect::<Vec<_>>()
                .join("; ")
        );
    }

    let ray_sets: Vec<(u32, Vec<GpuRay>)> = config.grids.iter().map(|&n| (n, rays(n))).collect();
    let samples: Vec<Vec<usize>> = ray_sets
        .iter()
        .map(|(_, r)| sample_indices(r.len()))
        .collect();
    let any_gpu = backends.iter().any(|b| *b != TraceBackend::Cpu);
    let mut rig = match (&ctx, any_gpu) {
        (Some(ctx), true) => Some(GpuRig::new(ctx, &ray_sets)?),
        _ => None,
    };

    let mut rows = Vec::new();
    for &triangles in &config.triangles {
        let instances = scene(triangles);
        let oracle = CpuScene::new(instances.clone());
        let oracle_hits: Vec<Vec<GpuHit>> = ray_sets
            .iter()
            .zip(&samples)
            .map(|((_, r), s)| {
                let picked: Vec<GpuRay> = s.iter().map(|&i| r[i]).collect();
                trace_cpu(&oracle, &picked)
            })
            .collect();
        for &backend in &backends {
            let start = Instant::now();
            let tracer = match caustics_trace::create_tracer(
                ctx.as_ref(),
                TraceChoice::Backend(backend),
                &instances,
                &caustics_trace::SceneOptions::default(),
            ) {
                Ok(t) => t,
                Err(e) => {
                    eprintln!("bench: {backend} on {triangles} triangles failed: {e}");
                    skipped.push(Skipped {
                        backend,
                        triangles: Some(triangles),
                        grid: None,
                        reason: e.to_string(),
                    });
                    continue;
                }
            };
            let build_ms = start.elapsed().as_secs_f64() * 1e3;
            let summary = tracer.summary();
            for (g, (n, set)) in ray_sets.iter().enumerate() {
                let measured = measure(
                    ctx.as_deref(),
                    rig.as_mut(),
                    tracer.as_ref(),
                    g,
                    set,
                    &samples[g],
                    config.repeat,
                );
                let (times, clock, got) = match measured {
                    Ok(m) => m,
                    Err(e) => {
                        eprintln!(
                            "bench: {backend}, {} triangles, {n}^2 rays failed: {e:#}",
                            summary.triangles
                        );
                        skipped.push(Skipped {
                            backend,
                            triangles: Some(triangles),
                            grid: Some(*n),
                            reason: format!("{e:#}"),
                        });
                        continue;
                    }
                };
                let checked: Vec<GpuRay> = samples[g].iter().map(|&i| set[i]).collect();
                let want = &oracle_hits[g];
                let agreement = compare(&checked, &got, want);
                let (median_ms, p95_ms, min_ms) = statistics(&times);
                let row = Row {
                    backend,
                    clock,
                    scene: summary,
                    build_ms,
                    grid: *n,
                    rays: set.len(),
                    mrays_per_s: set.len() as f64 / median_ms.max(1e-9) / 1e3,
                    times_ms: times,
                    median_ms,
                    p95_ms,
                    min_ms,
                    agreement,
                    oracle_hit_fraction: want.iter().filter(|h| !h.is_miss()).count() as f64
                        / want.len().max(1) as f64,
                };
                eprintln!(
                    "bench: {backend}, {} triangles, {n}^2 rays: median {:.3} ms, {:.2} Mrays/s, \
                     same hits as the oracle on {}/{} rays{}",
                    summary.triangles,
                    row.median_ms,
                    row.mrays_per_s,
                    agreement.same_ids,
                    agreement.rays,
                    if row.agrees() { "" } else { " (DISAGREES)" }
                );
                rows.push(row);
            }
        }
    }
    drop(rig);

    let device = ctx.as_ref().map(|ctx| Device::of(ctx));
    let validation_errors = ctx
        .as_ref()
        .map(|c| c.validation_errors())
        .unwrap_or_default();
    Ok(Report {
        device,
        no_device,
        host_threads: std::thread::available_parallelism().map_or(1, |n| n.get()),
        repeat: config.repeat,
        rows,
        skipped,
        validation_errors,
        validation: config.validate && ctx.is_some(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_parse_with_suffixes_and_bounds() {
        assert_eq!(parse_triangles("10k"), Ok(10_000));
        assert_eq!(parse_triangles("1M"), Ok(1_000_000));
        assert_eq!(parse_triangles("2.5k"), Ok(2_500));
        assert_eq!(parse_triangles("1000"), Ok(1_000));
        assert!(parse_triangles("x").is_err());
        assert!(parse_triangles("1").is_err());
        assert!(parse_triangles("1G").is_err());
        assert_eq!(parse_grid("64"), Ok(64));
        assert_eq!(parse_grid("256^2"), Ok(256));
        assert!(parse_grid("0").is_err());
        assert!(parse_grid("9000").is_err());
    }

    #[test]
    fn scenes_have_the_asked_triangles_and_rays_land_on_them() {
        for want in [1_000usize, 10_000, 100_000] {
            let s = scene(want);
            let floor = s[0].mesh.triangle_count();
            assert!(
                (floor as f64 - want as f64).abs() / (want as f64) < 0.05,
                "{want}: {floor}"
            );
            assert_eq!(s.len(), 10);
        }
        let oracle = CpuScene::new(scene(1_000));
        let rays = rays(32);
        assert_eq!(rays.len(), 1024);
        assert_eq!(rays, super::rays(32), "rays are deterministic");
        let hits = trace_cpu(&oracle, &rays);
        let hit = hits.iter().filter(|h| !h.is_miss()).count();
        assert_eq!(
            hit,
            rays.len(),
            "every caustic ray lands on the floor or a box"
        );
        let on_boxes = hits.iter().filter(|h| h.instance > 0).count();
        assert!(on_boxes > 10, "{on_boxes} rays on the boxes");
        // Refraction bends the 40 degree incidence to about 29 degrees from the vertical.
        let d = Vec3::from(rays[0].direction);
        let angle = d.dot(Vec3::NEG_Y).acos().to_degrees();
        assert!((angle - 28.9).abs() < 3.0, "{angle}");
    }

    #[test]
    fn statistics_of_runs() {
        let (median, p95, min) = statistics(&[3.0, 1.0, 2.0]);
        assert_eq!((median, p95, min), (2.0, None, 1.0));
        let runs: Vec<f64> = (1..=21).map(f64::from).collect();
        let (median, p95, _) = statistics(&runs);
        assert_eq!(median, 11.0);
        assert!((p95.unwrap() - 20.0).abs() < 1e-9);
        assert_eq!(statistics(&[1.0, 2.0]).0, 1.5);
    }

    #[test]
    fn samples_spread_over_all_rays() {
        assert_eq!(sample_indices(10), (0..10).collect::<Vec<_>>());
        let s = sample_indices(1 << 20);
        assert_eq!(s.len(), ORACLE_SAMPLE);
        assert_eq!(s[1], 256);
        assert!(*s.last().unwrap() > (1 << 20) - 300);
    }
}
