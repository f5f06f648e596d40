//! The `caustics` binary: `render` (headless, PNG + multi-layer EXR, one frame or an
//! animation sequence, on the GPU frame of `gpu_frame.rs` or the CPU reference renderer),
//! `info` (scene, device and trace-backend report, with `--trace` one backend's self-test),
//! `bench` (per-pass GPU times of the GPU frame, `frame_bench.rs`) and `bench --trace`
//! (trace-backend throughput, `bench.rs`).
//!
//! Every failure prints one message naming the problem and what to do, and exits with
//! code 2; nothing the user types makes it panic.

mod bench;
mod frame_bench;
#[cfg(test)]
mod frame_loop_tests;
mod output;
mod trace;
mod view;

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use caustics_app::gpu_frame;
use caustics_core::scene::{self, Light, Scene, SurfaceKind};
use caustics_gpu::TraceBackend;
use caustics_reference::RenderOptions;
use caustics_trace::{InstanceDesc, TraceChoice, preferred_backends, self_test};
use clap::{Parser, Subcommand, ValueEnum};

#[derive(Parser)]
#[command(
    name = "caustics",
    version,
    about = "Surface and volumetric water caustics renderer"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene (or an animation sequence) to tone-mapped PNGs and multi-layer linear
    /// EXRs.
    Render(RenderArgs),
    /// Print the scene summary and which backends can run here.
    Info {
        /// Scene file (TOML); the built-in default scene when absent.
        #[arg(long)]
        scene: Option<PathBuf>,
        /// Enable the Vulkan validation layer and report its messages.
        #[arg(long)]
        validate: bool,
        /// Report only this trace backend (auto, rt-pipeline, ray-query, compute-bvh or cpu):
        /// which one would be used here, made for the scene's objects, and its self-test
        /// against the CPU oracle. Fails (exit code 2) when it cannot run here.
        #[arg(long, value_name = "BACKEND", value_parser = trace::parse_choice)]
        trace: Option<TraceChoice>,
    },
    /// Benchmark: per-pass GPU times of the GPU frame; with `--trace`, the trace backends'
    /// throughput on caustic rays.
    Bench(BenchArgs),
    /// Interactive viewer: the GPU frame in a window, with an orbit camera, the clock
    /// running, the `[render]` toggles and per-pass GPU times (needs a display).
    View(ViewArgs),
}

#[derive(clap::Args)]
struct ViewArgs {
    /// Scene file (TOML); the built-in default scene when absent.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Camera preset from the scene (`[camera.presets.NAME]`), or `default`, to start from.
    #[arg(long)]
    camera: Option<String>,
    /// Image width in pixels (overrides `render.width`).
    #[arg(long)]
    width: Option<u32>,
    /// Image height in pixels (overrides `render.height`).
    #[arg(long)]
    height: Option<u32>,
    /// Scene time of the first frame, in seconds.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    time: f32,
    /// Start with the clock stopped.
    #[arg(long)]
    paused: bool,
    /// Caustics-map side in texels, a power of two from 16 to 4096 (overrides
    /// `render.caustics_map`).
    #[arg(long, value_name = "N")]
    caustics_map: Option<u32>,
    /// Exposure offset in stops (overrides `render.exposure`).
    #[arg(long)]
    exposure: Option<f32>,
    /// Trace backend: auto, rt-pipeline, ray-query, compute-bvh.
    #[arg(long, value_name = "BACKEND", value_parser = trace::parse_choice, default_value = "auto")]
    trace: TraceChoice,
    /// How a camera in the water's volumetrics are made: `hulls`, `gather` or `auto`.
    #[arg(long, value_enum, value_name = "HOW")]
    underwater_beams: Option<UnderwaterArg>,
    /// The resolution of the volumetric gathers: `half` (default) or `full`.
    #[arg(long, value_enum, value_name = "RES")]
    gather_resolution: Option<GatherResolutionArg>,
    /// Close after this many rendered frames have been shown (for scripts and tests); a
    /// paused view, which renders no more, closes after its first.
    #[arg(long, value_name = "N")]
    frames: Option<u32>,
    /// At exit, write the last rendered frame (the layer shown, tone-mapped as shown) to
    /// this PNG.
    #[arg(long, value_name = "FILE")]
    save: Option<PathBuf>,
    /// Enable the Vulkan validation layers on the renderer's device; any validation error
    /// or leaked allocation makes the viewer fail at exit.
    #[arg(long)]
    validate: bool,
}

/// `--underwater-beams`: how a camera in the water's volumetrics are made.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum UnderwaterArg {
    /// The hulls where the device has tessellation and geometry shaders, else the gather.
    Auto,
    /// The seed's rasterised beam hulls (tessellation, geometry shader, blending).
    Hulls,
    /// Compute shaders only: the beams gathered along each pixel's eye ray.
    Gather,
}

/// `--surface-caustics`: how step 3's hits become the surface-caustics layer.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum SurfaceCausticsArg {
    /// Gathered in world space at every surface point the camera sees (the default).
    Gather,
    /// The seed's: splatted into the straight half-resolution view, blurred, reprojected.
    Splat,
}

impl From<SurfaceCausticsArg> for gpu_frame::SurfaceCaustics {
    fn from(a: SurfaceCausticsArg) -> Self {
        match a {
            SurfaceCausticsArg::Gather => Self::Gather,
            SurfaceCausticsArg::Splat => Self::Splat,
        }
    }
}

/// `--gather-resolution`: at which resolution the volumetric gathers run.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum GatherResolutionArg {
    /// One pixel per 2x2 block, the rest filled from those samples where their rays agree
    /// and gathered themselves where they do not.
    Half,
    /// Every pixel gathered.
    Full,
}

impl From<GatherResolutionArg> for gpu_frame::GatherResolution {
    fn from(a: GatherResolutionArg) -> Self {
        match a {
            GatherResolutionArg::Half => Self::Half,
            GatherResolutionArg::Full => Self::Full,
        }
    }
}

impl From<UnderwaterArg> for gpu_frame::UnderwaterBeams {
    fn from(a: UnderwaterArg) -> Self {
        match a {
            UnderwaterArg::Auto => Self::Auto,
            UnderwaterArg::Hulls => Self::Hulls,
            UnderwaterArg::Gather => Self::Gather,
        }
    }
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Backend {
    /// The CPU reference renderer (light tracing and photon density).
    Reference,
    /// The Vulkan pipeline of the seed's seven steps.
    Gpu,
}

#[derive(clap::Args)]
struct RenderArgs {
    /// Scene file (TOML); the built-in default scene when absent.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// Camera preset from the scene (`[camera.presets.NAME]`), or `default`.
    #[arg(long)]
    camera: Option<String>,
    /// Renderer: `gpu` (the Vulkan pipeline; needs a Vulkan device, lavapipe works) or
    /// `reference` (the CPU reference renderer).
    #[arg(long, value_enum, default_value_t = Backend::Gpu)]
    backend: Backend,
    /// Image width in pixels (overrides `render.width`).
    #[arg(long)]
    width: Option<u32>,
    /// Image height in pixels (overrides `render.height`).
    #[arg(long)]
    height: Option<u32>,
    /// Frame time in seconds (water simulation and animation); of the first frame of a
    /// sequence.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    time: f32,
    /// Frames to render. More than one writes an animation sequence, frame i at
    /// --time + i / --fps, to numbered files: `--out caustics.png` becomes
    /// `caustics_0000.png`, `caustics_0001.png`, ... (the same for --exr).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 1,
        allow_negative_numbers = true
    )]
    frames: u32,
    /// Frames per second of a sequence (--frames).
    #[arg(
        long,
        value_name = "F",
        default_value_t = 30.0,
        allow_negative_numbers = true
    )]
    fps: f32,
    /// GPU backend: caustics-map side in texels, a power of two from 16 to 4096 (overrides
    /// `render.caustics_map`).
    #[arg(long, value_name = "N")]
    caustics_map: Option<u32>,
    /// Reference backend: random seed (overrides `render.seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Reference backend: photons traced from the light (overrides `render.photons`).
    #[arg(long)]
    photons: Option<u64>,
    /// Reference backend: camera samples per pixel (default 64).
    #[arg(long)]
    spp: Option<u32>,
    /// Output PNG (tone-mapped beauty).
    #[arg(long, default_value = "caustics.png")]
    out: PathBuf,
    /// Output EXR (linear radiance layers, depth, normal, albedo); by default the PNG's path
    /// with `.exr` for `.png` (`--out shots/a.png` writes `shots/a.exr`).
    #[arg(long)]
    exr: Option<PathBuf>,
    /// Exposure offset in stops for the PNG (overrides `render.exposure`).
    #[arg(long)]
    exposure: Option<f32>,
    /// Trace backend of the GPU renderer: auto, rt-pipeline, ray-query, compute-bvh or cpu.
    /// `auto` takes the first of the device kind's preference order that the device has and
    /// that passes a self-test against the CPU oracle.
    #[arg(long, value_name = "BACKEND", value_parser = trace::parse_choice, default_value = "auto")]
    trace: TraceChoice,
    /// GPU backend: how a camera in the water's volumetrics are made: `hulls` (the seed's
    /// rasterised beams; needs tessellation and geometry shaders), `gather` (compute shaders
    /// only; no one-bounce beams) or `auto` (hulls where the device has them).
    #[arg(long, value_enum, value_name = "HOW")]
    underwater_beams: Option<UnderwaterArg>,
    /// GPU backend: the resolution of the volumetric gathers (a camera above the water; the
    /// mirror image for one in the water, and its eye rays with `--underwater-beams
    /// gather`): `half` (default; one pixel per 2x2 block, the others filled from those
    /// where their rays and sums agree, gathered themselves at edges) or `full`.
    #[arg(long, value_enum, value_name = "RES")]
    gather_resolution: Option<GatherResolutionArg>,
    /// GPU backend: how the surface caustics are made: `gather` (default; the traced hits
    /// gathered in world space at every surface point the camera sees) or `splat` (the
    /// seed's: splatted into the straight half-resolution view, blurred, reprojected).
    #[arg(long, value_enum, value_name = "HOW")]
    surface_caustics: Option<SurfaceCausticsArg>,
    /// GPU backend: enable the Vulkan validation layers; any validation error or leaked
    /// allocation makes the render fail.
    #[arg(long)]
    validate: bool,
}

impl RenderArgs {
    /// The EXR's path: `--exr`, or the PNG's with the extension `exr`.
    fn exr_path(&self) -> PathBuf {
        self.exr
            .clone()
            .unwrap_or_else(|| self.out.with_extension("exr"))
    }
}

#[derive(clap::Args)]
struct BenchArgs {
    /// Measure the trace backends (Mrays/s on caustic rays, checked against the CPU oracle)
    /// instead of the GPU frame.
    #[arg(long)]
    trace: bool,
    /// `--trace`: backends to measure, comma-separated (rt-pipeline, ray-query, compute-bvh,
    /// cpu); default every one this device can make. One that cannot be made is reported
    /// and left out.
    #[arg(long, value_name = "LIST", value_delimiter = ',', value_parser = trace::parse_backend)]
    backends: Option<Vec<TraceBackend>>,
    /// `--trace`: ray-grid sides, comma-separated: N traces N x N rays from the water plane
    /// (default 64,256,1024,2048).
    #[arg(long, value_name = "LIST", value_delimiter = ',', value_parser = bench::parse_grid)]
    rays: Option<Vec<u32>>,
    /// `--trace`: floor triangles of each scene, comma-separated, k and M suffixes allowed
    /// (default 10k,100k,1M).
    #[arg(long, value_name = "LIST", value_delimiter = ',', value_parser = bench::parse_triangles)]
    triangles: Option<Vec<usize>>,
    /// `--trace`: timed runs per measurement, after one warm-up run (default 9).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1000))]
    repeat: Option<u32>,
    /// GPU frame: scene file (TOML); the built-in default scene when absent.
    #[arg(long)]
    scene: Option<PathBuf>,
    /// GPU frame: camera preset from the scene, or `default`.
    #[arg(long)]
    camera: Option<String>,
    /// GPU frame: image width in pixels (default 1920).
    #[arg(long)]
    width: Option<u32>,
    /// GPU frame: image height in pixels (default 1080).
    #[arg(long)]
    height: Option<u32>,
    /// GPU frame: caustics-map side, a power of two from 16 to 4096 (default the scene's
    /// `render.caustics_map`, 2048 in the default scene).
    #[arg(long, value_name = "N")]
    caustics_map: Option<u32>,
    /// GPU frame: timed frames (default 100); frame k is the scene at k/60 s.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=100_000))]
    frames: Option<u32>,
    /// GPU frame: untimed frames before the timed ones (default 10).
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(0..=10_000))]
    warmup: Option<u32>,
    /// GPU frame: trace backend of the renderer (auto, rt-pipeline, ray-query, compute-bvh),
    /// as `render --trace`; named differently because `--trace` picks the trace benchmark.
    #[arg(long, value_name = "BACKEND", value_parser = trace::parse_choice)]
    tracer: Option<TraceChoice>,
    /// GPU frame: how a camera in the water's volumetrics are made (auto, hulls, gather), as
    /// `render --underwater-beams`.
    #[arg(long, value_enum, value_name = "HOW")]
    underwater_beams: Option<UnderwaterArg>,
    /// GPU frame: the resolution of the volumetric gathers (half, full), as `render
    /// --gather-resolution`.
    #[arg(long, value_enum, value_name = "RES")]
    gather_resolution: Option<GatherResolutionArg>,
    /// GPU frame: how the surface caustics are made (gather, splat), as `render
    /// --surface-caustics`.
    #[arg(long, value_enum, value_name = "HOW")]
    surface_caustics: Option<SurfaceCausticsArg>,
    /// Also write the device, the driver, the settings and every row or pass as JSON to this
    /// file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Enable the Vulkan validation layer (slower; checks the benchmark's Vulkan use) and
    /// fail on any validation error (and, for the GPU frame, any leaked allocation).
    #[arg(long)]
    validate: bool,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) => render(args),
        Command::Info {
            scene,
            validate,
            trace,
        } => info(scene.as_deref(), validate, trace),
        Command::Bench(args) => bench(args),
        Command::View(args) => view(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// The output files of frame `index` of a render of `frames` frames: the names given, or
/// numbered ones for a sequence.
fn frame_files(args: &RenderArgs, index: u32) -> (PathBuf, PathBuf) {
    if args.frames == 1 {
        return (args.out.clone(), args.exr_path());
    }
    let digits = output::frame_digits(args.frames);
    (
        output::frame_path(&args.out, index, digits),
        output::frame_path(&args.exr_path(), index, digits),
    )
}

/// A progress bar over `len` steps on stderr (drawn only when stderr is a terminal).
fn progress_bar(len: u64, template: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(template)
            .expect("the progress template is valid")
            .progress_chars("=> "),
    );
    bar
}

/// "wrote A and B", or the first and last files of a sequence.
fn wrote_message(args: &RenderArgs) -> String {
    if args.frames == 1 {
        return format!(
            "wrote {} and {}",
            args.out.display(),
            args.exr_path().display()
        );
    }
    let (first_png, first_exr) = frame_files(args, 0);
    let (last_png, last_exr) = frame_files(args, args.frames - 1);
    format!(
        "wrote {} frames: {} .. {} and {} .. {}",
        args.frames,
        first_png.display(),
        last_png.display(),
        first_exr.display(),
        last_exr.display()
    )
}

/// After a validated GPU run: fails on any validation error or anything left allocated once
/// every user of `ctx` is gone.
fn finish_validation(ctx: Arc<caustics_gpu::Context>) -> Result<()> {
    let ctx = Arc::into_inner(ctx).context("the GPU context is still shared")?;
    let errors = ctx.validation_errors();
    if !errors.is_empty() {
        bail!("validation errors:\n{}", errors.join("\n"));
    }
    let leaks = ctx.leak_report();
    if !leaks.is_empty() {
        bail!("leaked GPU objects: {leaks}");
    }
    eprintln!("validation: no errors, no leaks");
    Ok(())
}

/// The GPU context of `render`, saying what to do when there is none.
fn gpu_context(validate: bool) -> Result<Arc<caustics_gpu::Context>> {
    let ctx = caustics_gpu::Context::new(&caustics_gpu::ContextOptions {
        validation: validate,
        synchronization_validation: validate,
        ..Default::default()
    })
    .context(
        "the GPU backend (the default) needs a Vulkan device (use `--backend reference` to \
         render on the CPU without one)",
    )?;
    Ok(Arc::new(ctx))
}

/// `render --backend gpu` (the default): the frames of the GPU pipeline (`gpu_frame.rs`), one
/// renderer for the whole sequence, written as the reference backend writes its layers (PNG
/// of the beauty, multi-layer EXR).
fn render_gpu(
    args: &RenderArgs,
    scene: &Scene,
    camera: &scene::Camera,
    options: &RenderOptions,
    exposure: f32,
    caustics_map: u32,
    times: &[f32],
) -> Result<()> {
    let ctx = gpu_context(args.validate)?;
    let settings = gpu_frame::GpuRenderSettings {
        caustics_map,
        trace: args.trace,
        underwater_beams: args.underwater_beams.map(Into::into).unwrap_or_default(),
        gather_resolution: args.gather_resolution.map(Into::into).unwrap_or_default(),
        surface_caustics: args.surface_caustics.map(Into::into).unwrap_or_default(),
        ..gpu_frame::GpuRenderSettings::for_scene(scene, options.width, options.height)
    };
    let start = std::time::Instant::now();
    let mut renderer = match gpu_frame::GpuRenderer::new(ctx.clone(), scene, camera, &settings) {
        Ok(r) => r,
        // Those name the way out or the argument to change already.
        Err(e @ (gpu_frame::GpuFrameError::BadSize(..) | gpu_frame::GpuFrameError::CpuTracer)) => {
            return Err(e.into());
        }
        // A pass or the tracer that cannot be made: a feature the device lacks.
        Err(e) => {
            return Err(anyhow::Error::new(e).context(format!(
                "the GPU path cannot run on `{}` (`--backend reference` renders with the CPU \
                 reference renderer)",
                ctx.device_info().name
            )));
        }
    };
    for w in renderer.warnings() {
        eprintln!("warning: {w}");
    }
    let backend = renderer.trace_backend();
    let bar = if times.len() > 1 {
        progress_bar(
            times.len() as u64,
            "{spinner} rendering [{bar:40}] {pos}/{len} frames {elapsed} (eta {eta})",
        )
    } else {
        indicatif::ProgressBar::hidden()
    };
    let mut frame_times = Vec::with_capacity(times.len());
    let mut frame_spans = Vec::with_capacity(times.len());
    for (i, &t) in times.iter().enumerate() {
        let images = renderer
            .render_frame(t)
            .with_context(|| format!("frame {i} (t = {t} s)"))?;
        let (png, exr) = frame_files(args, i as u32);
        output::write_png(&png, &images.beauty, exposure)?;
        output::write_gpu_exr(&exr, &images)?;
        frame_times.push(images.times);
        frame_spans.push(images.frame_milliseconds);
        bar.inc(1);
    }
    bar.finish_and_clear();
    drop(renderer);
    let seconds = start.elapsed().as_secs_f64();
    let device = &ctx.device_info().name;
    if let [times] = frame_times.as_slice() {
        eprintln!(
            "rendered {}x{} on the GPU ({device}, caustics map {caustics_map}^2, --trace \
             {backend}) in {seconds:.2} s",
            options.width, options.height,
        );
        for t in times {
            eprintln!("  {:<28} {:>9.3} ms", t.name, t.milliseconds);
        }
        if let Some(span) = frame_spans.first() {
            eprintln!("  {:<28} {:>9.3} ms", "frame (GPU span)", span);
        }
    } else {
        eprintln!(
            "rendered {} frames of {}x{} on the GPU ({device}, caustics map {caustics_map}^2, \
             --trace {backend}) at {} fps (t = {} to {} s) in {seconds:.2} s ({:.3} s per \
             frame); median GPU ms per pass:",
            times.len(),
            options.width,
            options.height,
            args.fps,
            times[0],
            times[times.len() - 1],
            seconds / times.len() as f64,
        );
        let names: Vec<&str> = frame_times[0].iter().map(|p| p.name.as_str()).collect();
        for name in names {
            let samples: Vec<f64> = frame_times
                .iter()
                .map(|f| {
                    f.iter()
                        .filter(|p| p.name == name)
                        .map(|p| p.milliseconds)
                        .sum()
                })
                .collect();
            let (median, _, _) = bench::statistics(&samples);
            eprintln!("  {name:<28} {median:>9.3} ms");
        }
    }
    eprintln!("{}", wrote_message(args));
    if args.validate {
        finish_validation(ctx)?;
    }
    Ok(())
}

/// A caustics-map side from the command line: what the scene files allow
/// (`render.caustics_map`).
fn check_caustics_map(flag: &str, n: u32) -> Result<u32> {
    if !(16..=4096).contains(&n) || !n.is_power_of_two() {
        bail!("{flag} {n} is out of range: use a power of two from 16 to 4096");
    }
    Ok(n)
}

/// An output path given with `flag` must end in `.ext` (any case).
fn check_extension(flag: &str, path: &Path, ext: &str) -> Result<()> {
    if path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .as_deref()
        != Some(ext)
    {
        bail!("{flag} `{}` must end in .{ext}", path.display());
    }
    Ok(())
}

/// The scene's camera `name` (a preset or `default`), or an error listing them.
fn pick_camera(scene: &Scene, name: &str) -> Result<scene::Camera> {
    scene.camera_named(name).copied().with_context(|| {
        let names: Vec<&str> = std::iter::once("default")
            .chain(scene.camera_presets.iter().map(|(n, _)| n.as_str()))
            .collect();
        format!(
            "the scene has no camera `{name}`: use one of {}",
            names.join(", ")
        )
    })
}

/// `caustics view`: checks the arguments, makes the renderer, then opens the window.
fn view(args: ViewArgs) -> Result<()> {
    let caustics_map = args
        .caustics_map
        .map(|n| check_caustics_map("--caustics-map", n))
        .transpose()?;
    if args.trace == TraceChoice::Backend(TraceBackend::Cpu) {
        bail!("{}", gpu_frame::GpuFrameError::CpuTracer);
    }
    if args.frames == Some(0) {
        bail!("--frames must be at least 1, got 0");
    }
    if !args.time.is_finite() {
        bail!(
            "--time must be a finite number of seconds, got {}",
            args.time
        );
    }
    if let Some(path) = &args.save {
        check_extension("--save", path, "png")?;
    }
    let scene = load_scene(args.scene.as_deref())?;
    let camera = match &args.camera {
        None => scene.camera,
        Some(name) => pick_camera(&scene, name)?,
    };
    let (width, height) = (
        args.width.unwrap_or(scene.render.width),
        args.height.unwrap_or(scene.render.height),
    );
    if !(2..=16384).contains(&width) || !(2..=16384).contains(&height) {
        bail!("image size {width}x{height} is out of range: width and height must be 2 to 16384");
    }
    let exposure = args.exposure.unwrap_or(scene.render.exposure);
    if !exposure.is_finite() {
        bail!("--exposure must be a finite number of stops, got {exposure}");
    }
    let event_loop = view::window::connect()?;
    let ctx = gpu_context(args.validate)?;
    if let TraceChoice::Backend(b) = args.trace
        && let Some(reason) = trace::lacks(&ctx, b)
    {
        return Err(trace::unavailable(b, &reason));
    }
    let settings = gpu_frame::GpuRenderSettings {
        caustics_map: caustics_map.unwrap_or(scene.render.caustics_map),
        trace: args.trace,
        underwater_beams: args.underwater_beams.map(Into::into).unwrap_or_default(),
        gather_resolution: args.gather_resolution.map(Into::into).unwrap_or_default(),
        ..gpu_frame::GpuRenderSettings::for_scene(&scene, width, height)
    };
    let mut session =
        view::session::ViewerSession::new(ctx.clone(), &scene, &camera, &settings, exposure)?;
    session.time = args.time;
    session.paused = args.paused;
    for w in session.warnings() {
        eprintln!("warning: {w}");
    }
    view::window::run(
        event_loop,
        session,
        view::window::WindowOptions {
            frames: args.frames,
            save: args.save,
        },
    )?;
    if args.validate {
        finish_validation(ctx)?;
    }
    Ok(())
}

fn load_scene(path: Option<&Path>) -> Result<Scene> {
    match path {
        None => Ok(Scene::builtin_default()),
        Some(p) => Ok(scene::load(p)?),
    }
}

fn render(args: RenderArgs) -> Result<()> {
    if args.backend == Backend::Reference && args.trace != TraceChoice::Auto {
        bail!(
            "--trace {} applies to the GPU backend (`--backend gpu`): the reference renderer \
             always traces with its own CPU BVH, so leave --trace out",
            args.trace
        );
    }
    if args.backend == Backend::Reference && args.underwater_beams.is_some() {
        bail!(
            "--underwater-beams applies to the GPU backend (`--backend gpu`): the reference \
             renderer traces its beams as photons, so leave it out"
        );
    }
    if args.backend == Backend::Reference && args.surface_caustics.is_some() {
        bail!(
            "--surface-caustics applies to the GPU backend (`--backend gpu`): the reference \
             renderer estimates its surface caustics from photons, so leave it out"
        );
    }
    if args.backend == Backend::Reference && args.gather_resolution.is_some() {
        bail!(
            "--gather-resolution applies to the GPU backend (`--backend gpu`): the reference \
             renderer has no gather pass, so leave it out"
        );
    }
    if args.backend == Backend::Reference && args.caustics_map.is_some() {
        bail!(
            "--caustics-map applies to the GPU backend (`--backend gpu`): the reference \
             renderer has no caustics map, so leave it out"
        );
    }
    if args.backend == Backend::Gpu {
        for (flag, given) in [
            ("--photons", args.photons.is_some()),
            ("--spp", args.spp.is_some()),
            ("--seed", args.seed.is_some()),
        ] {
            if given {
                bail!(
                    "{flag} applies to the reference renderer (`--backend reference`); the GPU \
                     backend, the default, does not use it"
                );
            }
        }
    }
    if args.frames == 0 {
        bail!("--frames must be at least 1, got 0");
    }
    if !(args.fps.is_finite() && args.fps > 0.0) {
        bail!(
            "--fps must be a positive number of frames per second, got {}",
            args.fps
        );
    }
    let caustics_map = args
        .caustics_map
        .map(|n| check_caustics_map("--caustics-map", n))
        .transpose()?;
    if args.backend == Backend::Gpu
        && let TraceChoice::Backend(b) = args.trace
        && b != TraceBackend::Cpu
    {
        // A device that lacks the named trace backend is reported before any work.
        let ctx = caustics_gpu::Context::new(&caustics_gpu::ContextOptions::default())
            .with_context(|| format!("--trace {b} needs a Vulkan device"))?;
        if let Some(reason) = trace::lacks(&ctx, b) {
            return Err(trace::unavailable(b, &reason));
        }
    }
    let scene = load_scene(args.scene.as_deref())?;
    let camera = match &args.camera {
        None => scene.camera,
        Some(name) => pick_camera(&scene, name)?,
    };
    if !args.time.is_finite() {
        bail!(
            "--time must be a finite number of seconds, got {}",
            args.time
        );
    }
    let mut options = RenderOptions::from_scene(&scene, args.time);
    if let Some(w) = args.width {
        options.width = w;
    }
    if let Some(h) = args.height {
        options.height = h;
    }
    if options.width == 0 || options.height == 0 || options.width > 16384 || options.height > 16384
    {
        bail!(
            "image size {}x{} is out of range: width and height must be 1 to 16384",
            options.width,
            options.height
        );
    }
    if let Some(s) = args.seed {
        options.seed = s;
    }
    if let Some(n) = args.photons {
        if n == 0 {
            bail!("--photons must be at least 1");
        }
        options.photons = n;
    }
    if let Some(spp) = args.spp {
        if spp == 0 || spp > 4096 {
            bail!("--spp must be from 1 to 4096, got {spp}");
        }
        options.samples_per_pixel = spp;
    }
    let exposure = args.exposure.unwrap_or(scene.render.exposure);
    if !exposure.is_finite() {
        bail!("--exposure must be a finite number of stops, got {exposure}");
    }
    check_extension("--out", &args.out, "png")?;
    check_extension("--exr", &args.exr_path(), "exr")?;

    // Frame i of a sequence is at t0 + i / fps; a sum in f64 keeps late frames on the grid.
    let times: Vec<f32> = (0..args.frames)
        .map(|i| (f64::from(args.time) + f64::from(i) / f64::from(args.fps)) as f32)
        .collect();
    if let Some(t) = times.iter().find(|t| !t.is_finite()) {
        bail!("--time, --frames and --fps give a frame time of {t} s, which is not finite");
    }

    if args.backend == Backend::Gpu {
        let map = caustics_map.unwrap_or(scene.render.caustics_map);
        return render_gpu(&args, &scene, &camera, &options, exposure, map, &times);
    }
    let frames = u64::from(args.frames);
    let bar = progress_bar(
        frames * 1000,
        if frames == 1 {
            "{spinner} rendering [{bar:40}] {percent:>3}% {elapsed} (eta {eta})"
        } else {
            "{spinner} rendering [{bar:40}] {percent:>3}% frame {msg} {elapsed} (eta {eta})"
        },
    );
    let mut seconds = 0.0;
    for (i, &t) in times.iter().enumerate() {
        options.time = t;
        bar.set_message(format!("{}/{frames}", i + 1));
        let base = i as u64 * 1000;
        let report = |fraction: f64| bar.set_position(base + (fraction * 1000.0) as u64);
        let layers = caustics_reference::render(&scene, &camera, &options, &report)?;
        let (png, exr) = frame_files(&args, i as u32);
        output::write_png(&png, &layers.beauty, exposure)?;
        output::write_exr(&exr, &layers)?;
        let s = &layers.stats;
        seconds += s.seconds;
        if frames == 1 {
            bar.finish_and_clear();
            eprintln!(
                "rendered {}x{} with {} photons ({} reached the water) in {:.1} s; kernel \
                 radius {:.4} m",
                options.width,
                options.height,
                s.photons.emitted,
                s.photons.reached_water,
                s.seconds,
                s.kernel_radius
            );
        }
    }
    bar.finish_and_clear();
    if frames > 1 {
        eprintln!(
            "rendered {frames} frames of {}x{} with {} photons each at {} fps (t = {} to {} s) \
             in {seconds:.1} s",
            options.width,
            options.height,
            options.photons,
            args.fps,
            times[0],
            times[times.len() - 1]
        );
    }
    eprintln!("{}", wrote_message(&args));
    Ok(())
}

fn info(path: Option<&Path>, validate: bool, trace: Option<TraceChoice>) -> Result<()> {
    let scene = load_scene(path)?;
    match &scene.source {
        Some(p) => println!("scene: {}", p.display()),
        None => println!("scene: built-in default"),
    }
    let c = &scene.camera;
    println!(
        "camera: position {} look_at {} fov_y {} deg",
        c.position, c.look_at, c.fov_y_deg
    );
    for (name, c) in &scene.camera_presets {
        println!(
            "  preset {name}: position {} look_at {} fov_y {} deg",
            c.position, c.look_at, c.fov_y_deg
        );
    }
    match scene.light {
        Light::Directional {
            direction,
            irradiance,
        } => {
            let elevation = (-direction.y).asin().to_degrees();
            println!(
                "light: directional, {elevation:.1} deg above the horizon, irradiance {irradiance} W/m^2"
            );
        }
        Light::Spot {
            position,
            direction,
            cone_angle_deg,
            intensity,
        } => println!(
            "light: spot at {position} towards {direction}, cone {cone_angle_deg} deg, intensity {intensity} W/sr"
        ),
    }
    let w = &scene.water;
    let surface = match &w.surface {
        SurfaceKind::Flat => "flat".to_string(),
        SurfaceKind::Waves(waves) => format!("{} waves", waves.len()),
        SurfaceKind::Fft(f) => format!(
            "FFT ocean, wind {} m/s, choppiness {}",
            f.wind_speed, f.choppiness
        ),
        SurfaceKind::Mesh { path, .. } => format!("mesh {}", path.display()),
    };
    println!(
        "water: {surface}; height {} m, {} x {} m, {}^2 vertices, ior {}",
        w.height, w.size.x, w.size.y, w.resolution, w.ior
    );
    let m = &scene.medium;
    println!(
        "medium: scattering {} /m, absorption {} /m, phase {:?}",
        m.scattering, m.absorption, m.phase
    );
    let triangles: usize = scene
        .objects
        .iter()
        .flat_map(|o| &o.parts)
        .map(|p| p.mesh.triangle_count())
        .sum();
    println!("objects: {} ({} triangles)", scene.objects.len(), triangles);
    let r = &scene.render;
    println!(
        "render: {}x{}, caustics map {}^2, max tessellation {}, bounce {}, reflected {}, denoise {}, {} photons",
        r.width,
        r.height,
        r.caustics_map,
        r.max_tessellation,
        r.bounce,
        r.reflected,
        r.denoise,
        r.photons
    );
    println!("backends:");
    println!(
        "  reference (CPU light tracing + photon density): available, {} threads",
        rayon_threads()
    );
    println!("  gpu (Vulkan): the default of `render` (`--backend gpu`), sun and spot lights");
    vulkan_info(validate, trace, &trace::scene_instances(&scene))
}

/// Prints the Vulkan devices, the chosen one, its optional features and the trace backends
/// (every one, or with `trace` the one asked for). A machine without Vulkan is reported, not
/// an error: the reference renderer runs anyway. Asking for a trace backend that cannot run
/// here, or that fails its self-test, is an error.
fn vulkan_info(
    validate: bool,
    trace: Option<TraceChoice>,
    instances: &[InstanceDesc],
) -> Result<()> {
    println!("vulkan:");
    let no_vulkan = |e: &dyn std::fmt::Display| -> Result<()> {
        println!("  not available: {e}");
        println!("  (the reference renderer does not need Vulkan)");
        match trace {
            Some(choice) => trace_choice_report(None, choice, instances),
            None => Ok(()),
        }
    };
    match caustics_gpu::enumerate_devices() {
        Ok(devices) if devices.is_empty() => {}
        Ok(devices) => {
            println!("  devices:");
            for d in &devices {
                println!("    {d}");
            }
        }
        Err(e) => return no_vulkan(&e),
    }
    let options = caustics_gpu::ContextOptions {
        validation: validate,
        synchronization_validation: validate,
        ..Default::default()
    };
    let ctx = match caustics_gpu::Context::new(&options) {
        Ok(ctx) => Arc::new(ctx),
        Err(e) => return no_vulkan(&e),
    };
    let d = ctx.device_info();
    let how = match std::env::var(caustics_gpu::DEVICE_VARIABLE) {
        Ok(v) if !v.trim().is_empty() => format!("{}={v}", caustics_gpu::DEVICE_VARIABLE),
        _ => format!(
            "automatic: discrete, integrated, then CPU; set {}=<index> to choose",
            caustics_gpu::DEVICE_VARIABLE
        ),
    };
    println!("  chosen: [{}] {} ({how})", d.index, d.name);
    println!("  kind: {}", d.kind.as_str());
    println!(
        "  driver: {} {} ({})",
        d.driver_name, d.driver_version, d.driver_info
    );
    println!(
        "  api: Vulkan {} (device {})",
        ctx.api_version(),
        d.api_version
    );
    let f = ctx.features();
    println!("  optional features:");
    for (name, present) in f.list() {
        println!("    {name}: {}", if present { "yes" } else { "no" });
    }
    if f.timestamps {
        println!(
            "    timestamp period: {} ns, {} valid bits",
            f.timestamp_period_ns, f.timestamp_valid_bits
        );
    }
    match caustics_raster::BeamPass::missing_feature(&ctx) {
        None => println!(
            "  --underwater-beams auto: hulls (the device has tessellation and geometry shaders)"
        ),
        Some(missing) => println!(
            "  --underwater-beams auto: gather (the beam hulls need {missing}, which this \
             device lacks)"
        ),
    }
    let traced = match trace {
        None => {
            trace_backends_report(&ctx);
            Ok(())
        }
        Some(choice) => trace_choice_report(Some(&ctx), choice, instances),
    };
    if validate {
        let errors = ctx.validation_errors();
        let warnings = ctx.validation_warnings();
        println!(
            "  validation: on, {} error(s), {} warning(s)",
            errors.len(),
            warnings.len()
        );
        for e in errors.iter().chain(&warnings) {
            println!("    {e}");
        }
    }
    traced
}

/// Every trace backend on this device: whether it can be made and its self-test against the
/// CPU oracle, then the ones usable and the one `--trace auto` takes.
fn trace_backends_report(ctx: &Arc<caustics_gpu::Context>) {
    println!("  trace backends:");
    let mut usable = Vec::new();
    for b in TraceBackend::ALL {
        match trace::probe(ctx, b) {
            trace::Status::Available(Ok(())) if b == TraceBackend::Cpu => {
                println!("    cpu: available (the CPU oracle the others are tested against)");
                usable.push(b);
            }
            trace::Status::Available(Ok(())) => {
                println!("    {b}: available, self-test passed");
                usable.push(b);
            }
            trace::Status::Available(Err(details)) => {
                println!("    {b}: available, self-test FAILED ({details})");
            }
            trace::Status::Unavailable(reason) => println!("    {b}: not available: {reason}"),
        }
    }
    let names: Vec<&str> = usable.iter().map(|b| b.name()).collect();
    println!("  usable trace backends: {}", names.join(", "));
    let order = preferred_backends(ctx.device_info().kind);
    // `create_tracer` takes the first of the order that the device has and that passes the
    // self-test, which is the first usable one.
    if let Some(auto) = order.iter().find(|b| usable.contains(b)) {
        let order: Vec<&str> = order.iter().map(|b| b.name()).collect();
        println!(
            "  --trace auto: {auto} (the first usable of {} on a {})",
            order.join(", "),
            ctx.device_info().kind.as_str()
        );
    }
}

/// `info --trace CHOICE`: the backend that would be used, made for the scene's objects, and
/// its self-test. Errors when it cannot be made or fails the self-test.
fn trace_choice_report(
    ctx: Option<&Arc<caustics_gpu::Context>>,
    choice: TraceChoice,
    instances: &[InstanceDesc],
) -> Result<()> {
    let tracer = trace::make(ctx, choice, instances)?;
    let backend = tracer.backend();
    let s = tracer.summary();
    drop(tracer);
    let place = match ctx {
        Some(ctx) => format!("on device `{}`", ctx.device_info().name),
        None => "without a Vulkan device".to_string(),
    };
    match choice {
        TraceChoice::Auto => println!("  trace: --trace auto uses {backend} {place}"),
        TraceChoice::Backend(_) => println!("  trace: {backend} {place}"),
    }
    println!(
        "    made for the scene's objects: {} instances of {} meshes, {} triangles",
        s.instances, s.meshes, s.triangles
    );
    let Some(ctx) = ctx.filter(|_| backend != TraceBackend::Cpu) else {
        println!(
            "    self-test: none (cpu is the CPU oracle the other backends are tested against)"
        );
        return Ok(());
    };
    match self_test(ctx, backend) {
        Ok(()) => {
            println!("    self-test against the CPU oracle: passed");
            Ok(())
        }
        Err(e) => {
            println!("    self-test against the CPU oracle: FAILED");
            Err(e.into())
        }
    }
}

/// `bench`: the GPU-frame benchmark, or with `--trace` the trace benchmark. Options of the
/// other one are refused rather than ignored.
fn bench(args: BenchArgs) -> Result<()> {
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
    ];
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
fn command_line() -> String {
    std::iter::once("caustics".to_string())
        .chain(std::env::args().skip(1))
        .collect::<Vec<_>>()
        .join(" ")
}

/// `bench` without `--trace`: the GPU frame's per-pass times, table and JSON.
fn bench_frame(args: &BenchArgs) -> Result<()> {
    let scene = load_scene(args.scene.as_deref())?;
    let (camera, camera_name) = match &args.camera {
        None => (scene.camera, "default".to_string()),
        Some(name) => (pick_camera(&scene, name)?, name.clone()),
    };
    let width = args.width.unwrap_or(frame_bench::DEFAULT_WIDTH);
    let height = args.height.unwrap_or(frame_bench::DEFAULT_HEIGHT);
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
    let config = frame_bench::Config {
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
        frames: args.frames.unwrap_or(frame_bench::DEFAULT_FRAMES),
        warmup: args.warmup.unwrap_or(frame_bench::DEFAULT_WARMUP),
        trace: args.tracer.unwrap_or(TraceChoice::Auto),
        underwater_beams: args.underwater_beams.map(Into::into).unwrap_or_default(),
        gather_resolution: args.gather_resolution.map(Into::into).unwrap_or_default(),
        surface_caustics: args.surface_caustics.map(Into::into).unwrap_or_default(),
        validate: args.validate,
    };
    let report = frame_bench::run(&config)?;
    print!("{}", output::frame_bench_table(&report));
    if let Some(path) = &args.json {
        output::write_frame_bench_json(path, &report, &command_line())?;
        eprintln!("wrote {}", path.display());
    }
    fail_on_validation_errors(&report.validation_errors)?;
    if let Some(leaks) = &report.leaks {
        bail!("leaked GPU objects after the benchmark: {leaks}");
    }
    if args.validate {
        eprintln!("validation: no errors, no leaks");
    }
    Ok(())
}

/// `bench --trace`: runs the trace benchmark, prints its table and writes the JSON.
fn bench_trace(args: &BenchArgs) -> Result<()> {
    let config = bench::Config {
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
    let report = bench::run(&config)?;
    print!("{}", output::bench_table(&report));
    if let Some(path) = &args.json {
        output::write_bench_json(path, &report, &command_line())?;
        eprintln!("wrote {}", path.display());
    }
    fail_on_validation_errors(&report.validation_errors)?;
    Ok(())
}

/// `v` without repeats, in first-seen order.
fn dedup<T: PartialEq + Copy>(v: &[T]) -> Vec<T> {
    let mut out = Vec::new();
    for x in v {
        if !out.contains(x) {
            out.push(*x);
        }
    }
    out
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// A benchmark whose run the validation layers objected to fails, listing their messages.
fn fail_on_validation_errors(errors: &[String]) -> anyhow::Result<()> {
    if !errors.is_empty() {
        bail!(
            "validation reported {} error(s) during the benchmark:\n{}",
            errors.len(),
            errors.join("\n")
        );
    }
    Ok(())
}
