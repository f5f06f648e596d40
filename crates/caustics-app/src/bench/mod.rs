//! `caustics bench`: the GPU frame's per-pass times ([`frame`]), or with `--trace` the trace
//! backends' throughput on caustic rays ([`rays`]); tables on stdout, JSON with `--json`.

pub(crate) mod frame;
pub(crate) mod rays;

use std::path::PathBuf;

use anyhow::{Result, bail};
use caustics_gpu::TraceBackend;
use caustics_trace::TraceChoice;

use crate::common::*;
use crate::{output, trace};

#[derive(clap::Args)]
pub(crate) struct BenchArgs {
    /// Measure the trace backends (Mrays/s on caustic rays, checked against the CPU oracle)
    /// instead of the GPU frame.
    #[arg(long)]
    pub(crate) trace: bool,
    /// `--trace`: backends to measure, comma-separated (rt-pipeline, ray-query, compute-bvh,
    /// cpu); default every one this device can make. One that cannot be made is reported
    /// and left out.
    #[arg(long, value_name = "LIST", value_delimiter = ',', value_parser = trace::parse_backend)]
    pub(crate) backends: Option<Vec<TraceBackend>>,
    /// `--trace`: ray-grid sides, comma-separated: N traces N x N rays from the water plane
    /// (default 64,256,1024,2048).
    #[arg(long, value_name = "LIST", value_delimiter = ',', value_parser = rays::parse_grid)]
    pub(crate) rays: Option<Vec<u32>>,
    /// `--trace`: floor triangles of each scene, comma-separated, k and M suffixes allowed
    /// (default 10k,100k,1M).
    #[arg(long, value_name = "LIST", value_delimiter = ',', value_parser = rays::parse_triangles)]
    pub(crate) triangles: Option<Vec<usize>>,
    /// `--trace`: timed runs per measurement, after one warm-up run (default 9).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub(crate) repeat: Option<u32>,
    /// GPU frame: scene file (TOML); the built-in default scene when absent.
    #[arg(long)]
    pub(crate) scene: Option<PathBuf>,
    /// GPU frame: camera preset from the scene, or `default`.
    #[arg(long)]
    pub(crate) camera: Option<String>,
    /// GPU frame: image width in pixels (default 1920).
    #[arg(long)]
    pub(crate) width: Option<u32>,
    /// GPU frame: image height in pixels (default 1080).
    #[arg(long)]
    pub(crate) height: Option<u32>,
    /// GPU frame: caustics-map side, a power of two from 16 to 4096 (default the scene's
    /// `render.caustics_map`, 2048 in the default scene).
    #[arg(long, value_name = "N")]
    pub(crate) caustics_map: Option<u32>,
    /// GPU frame: timed frames (default 100); frame k is the scene at k/60 s.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub(crate) frames: Option<u32>,
    /// GPU frame: untimed frames before the timed ones (default 10).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(0..=10_000))]
    pub(crate) warmup: Option<u32>,
    /// GPU frame: trace backend of the renderer (auto, rt-pipeline, ray-query, compute-bvh),
    /// as `render --trace`; named differently because `--trace` picks the trace benchmark.
    #[arg(long, value_name = "BACKEND", value_parser = trace::parse_choice)]
    pub(crate) tracer: Option<TraceChoice>,
    /// GPU frame: how a camera in the water's volumetrics are made (auto, hulls, gather), as
    /// `render --underwater-beams`.
    #[arg(long, value_enum, value_name = "HOW")]
    pub(crate) underwater_beams: Option<UnderwaterArg>,
    /// GPU frame: the resolution of the volumetric gathers (half, full), as `render
    /// --gather-resolution`.
    #[arg(long, value_enum, value_name = "RES")]
    pub(crate) gather_resolution: Option<GatherResolutionArg>,
    /// GPU frame: how the surface caustics are made (gather, splat), as `render
    /// --surface-caustics`.
    #[arg(long, value_enum, value_name = "HOW")]
    pub(crate) surface_caustics: Option<SurfaceCausticsArg>,
    /// GPU frame: how step 2 finds the water (auto, raster, traced), as `render
    /// --caustics-map-method`.
    #[arg(long, value_enum, value_name = "HOW")]
    pub(crate) caustics_map_method: Option<MapMethodArg>,
    /// GPU frame: a soak test of N timed frames with the clock running and validation on
    /// (`--validate` implied, `--frames` left out), then the allocations, memory and
    /// frame-time drift; it fails when the frame loop leaks or makes buffers or images
    /// after the warm-up, or on any validation error.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    pub(crate) soak: Option<u32>,
    /// Also write the device, the driver, the settings and every row or pass as JSON to this
    /// file.
    #[arg(long, value_name = "FILE")]
    pub(crate) json: Option<PathBuf>,
    /// Enable the Vulkan validation layer (slower; checks the benchmark's Vulkan use) and
    /// fail on any validation error (and, for the GPU frame, any leaked allocation).
    #[arg(long)]
    pub(crate) validate: bool,
}

/// `bench`: the GPU-frame benchmark, or with `--trace` the trace benchmark. Options of the
/// other one are refused rather than ignored.
pub(crate) fn bench(args: BenchArgs) -> Result<()> {
    let trace_only = [
        ("--backends", args.backends.is_some()),
        ("--rays", args.rays.is_some()),
        ("--triangles", args.triangles.is_some()),
        ("--repeat", args.repeat.is_some()),
    ];
    let frame_only = [
        ("--scene", args.scene.is_some()),
        ("--camera", args.camera.is_some()),
        ("--width", args.width.is_some()),
        ("--height", args.height.is_some()),
        ("--caustics-map", args.caustics_map.is_some()),
        ("--frames", args.frames.is_some()),
        ("--warmup", args.warmup.is_some()),
        ("--tracer", args.tracer.is_some()),
        ("--soak", args.soak.is_some()),
    ];
    if args.soak.is_some() && args.frames.is_some() {
        bail!("--soak N runs N timed frames: leave --frames out");
    }
    if args.trace {
        if let Some((flag, _)) = frame_only.iter().find(|(_, given)| *given) {
            bail!(
                "{flag} applies to the GPU-frame benchmark (`caustics bench` without --trace), \
                 not to `bench --trace`"
            );
        }
    } else if let Some((flag, _)) = trace_only.iter().find(|(_, given)| *given) {
        bail!(
            "{flag} applies to the trace benchmark: add --trace (`caustics bench --trace \
             {flag} ...`)"
        );
    }
    if let Some(path) = &args.json
        && let Some(dir) = path.parent()
        && !dir.as_os_str().is_empty()
        && !dir.is_dir()
    {
        bail!(
            "--json `{}`: the folder `{}` does not exist",
            path.display(),
            dir.display()
        );
    }
    if args.trace {
        bench_trace(&args)
    } else {
        bench_frame(&args)
    }
}

/// The command line as typed, for the JSON reports.
pub(crate) fn command_line() -> String {
    std::iter::once("caustics".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ")
}

/// `bench` without `--trace`: the GPU frame's per-pass times, table and JSON.
pub(crate) fn bench_frame(args: &BenchArgs) -> Result<()> {
    let mut scene = load_scene(args.scene.as_deref())?;
    let (camera, camera_name) = match &args.camera {
        None => (scene.camera, "default".to_string()),
        Some(name) => (pick_camera(&mut scene, name)?, name.clone()),
    };
    let width = args.width.unwrap_or(frame::DEFAULT_WIDTH);
    let height = args.height.unwrap_or(frame::DEFAULT_HEIGHT);
    if !(2..=16384).contains(&width) || !(2..=16384).contains(&height) {
        bail!("image size {width}x{height} is out of range: width and height must be 2 to 16384");
    }
    let caustics_map = match args.caustics_map {
        Some(n) => check_caustics_map("--caustics-map", n)?,
        None => scene.render.caustics_map,
    };
    if args.tracer == Some(TraceChoice::Backend(TraceBackend::Cpu)) {
        bail!(
            "--tracer cpu cannot drive the GPU frame (the CPU oracle records no command \
             buffers): use auto, rt-pipeline, ray-query or compute-bvh"
        );
    }
    let config = frame::Config {
        scene: &scene,
        scene_name: match &scene.source {
            Some(p) => p.display().to_string(),
            None => "built-in default".to_string(),
        },
        camera,
        camera_name,
        width,
        height,
        caustics_map,
        frames: args.soak.or(args.frames).unwrap_or(frame::DEFAULT_FRAMES),
        warmup: args.warmup.unwrap_or(frame::DEFAULT_WARMUP),
        trace: args.tracer.unwrap_or(TraceChoice::Auto),
        underwater_beams: args.underwater_beams.map(Into::into).unwrap_or_default(),
        gather_resolution: args.gather_resolution.map(Into::into).unwrap_or_default(),
        surface_caustics: args.surface_caustics.map(Into::into).unwrap_or_default(),
        caustics_map_method: args.caustics_map_method.map(Into::into).unwrap_or_default(),
        validate: args.validate || args.soak.is_some(),
    };
    let report = frame::run(&config)?;
    print!("{}", output::frame_bench_table(&report));
    if args.soak.is_some() {
        print!("{}", output::soak_summary(&report));
    }
    if let Some(path) = &args.json {
        output::write_frame_bench_json(path, &report, &command_line())?;
        eprintln!("wrote {}", path.display());
    }
    fail_on_validation_errors(&report.validation_errors)?;
    if let Some(leaks) = &report.leaks {
        bail!("leaked GPU objects after the benchmark: {leaks}");
    }
    if args.soak.is_some() {
        let (a, b) = (&report.memory_after_warmup, &report.memory_after_last);
        if b.allocations > a.allocations
            || b.allocated_bytes > a.allocated_bytes
            || b.live_buffers > a.live_buffers
            || b.live_images > a.live_images
            || b.created > a.created
        {
            bail!(
                "the frame loop allocates: after the warm-up {} allocations ({} bytes), {} \
                 buffers and {} images live, {} made; after the last frame {} ({} bytes), {}, \
                 {}, {} made",
                a.allocations,
                a.allocated_bytes,
                a.live_buffers,
                a.live_images,
                a.created,
                b.allocations,
                b.allocated_bytes,
                b.live_buffers,
                b.live_images,
                b.created
            );
        }
    }
    if config.validate {
        eprintln!("validation: no errors, no leaks");
    }
    Ok(())
}

/// `bench --trace`: runs the trace benchmark, prints its table and writes the JSON.
pub(crate) fn bench_trace(args: &BenchArgs) -> Result<()> {
    let config = rays::Config {
        backends: args.backends.clone(),
        triangles: dedup(
            args.triangles
                .as_deref()
                .unwrap_or(&[10_000, 100_000, 1_000_000]),
        ),
        grids: dedup(args.rays.as_deref().unwrap_or(&[64, 256, 1024, 2048])),
        repeat: args.repeat.unwrap_or(9) as usize,
        validate: args.validate,
    };
    let report = rays::run(&config)?;
    print!("{}", output::bench_table(&report));
    if let Some(path) = &args.json {
        output::write_bench_json(path, &report, &command_line())?;
        eprintln!("wrote {}", path.display());
    }
    fail_on_validation_errors(&report.validation_errors)?;
    Ok(())
}

/// `v` without repeats, in first-seen order.
pub(crate) fn dedup<T: PartialEq + Copy>(v: &[T]) -> Vec<T> {
    let mut out = Vec::new();
    for x in v {
        if !out.contains(x) {
            out.push(*x);
        }
    }
    out
}
