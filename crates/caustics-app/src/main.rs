//! The `caustics` binary: `render` (headless, PNG + multi-layer EXR), `info` (scene,
//! device and trace-backend report, with `--trace` one backend's self-test) and
//! `bench --trace` (trace-backend throughput, `bench.rs`).
//!
//! Every failure prints one message naming the problem and what to do, and exits with
//! code 2; nothing the user types makes it panic.

mod bench;
mod output;
mod trace;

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
    /// Render a scene to a tone-mapped PNG and a multi-layer linear EXR.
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
    /// Benchmark: `--trace` measures the trace backends' throughput on caustic rays.
    Bench(BenchArgs),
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
    #[arg(long, value_enum, default_value_t = Backend::Reference)]
    backend: Backend,
    /// Image width in pixels (overrides `render.width`).
    #[arg(long)]
    width: Option<u32>,
    /// Image height in pixels (overrides `render.height`).
    #[arg(long)]
    height: Option<u32>,
    /// Frame time in seconds (water simulation and animation).
    #[arg(long, default_value_t = 0.0)]
    time: f32,
    /// Random seed (overrides `render.seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Photons traced from the light (overrides `render.photons`).
    #[arg(long)]
    photons: Option<u64>,
    /// Camera samples per pixel of the reference renderer (default 64).
    #[arg(long)]
    spp: Option<u32>,
    /// Output PNG (tone-mapped beauty).
    #[arg(long, default_value = "caustics.png")]
    out: PathBuf,
    /// Output EXR (linear radiance layers, depth, normal, albedo).
    #[arg(long, default_value = "caustics.exr")]
    exr: PathBuf,
    /// Exposure offset in stops for the PNG (overrides `render.exposure`).
    #[arg(long)]
    exposure: Option<f32>,
    /// Trace backend of the GPU renderer: auto, rt-pipeline, ray-query, compute-bvh or cpu.
    /// `auto` takes the first of the device kind's preference order that the device has and
    /// that passes a self-test against the CPU oracle.
    #[arg(long, value_name = "BACKEND", value_parser = trace::parse_choice, default_value = "auto")]
    trace: TraceChoice,
    /// GPU backend: enable the Vulkan validation layers; any validation error or leaked
    /// allocation makes the render fail.
    #[arg(long)]
    validate: bool,
}

#[derive(clap::Args)]
struct BenchArgs {
    /// Measure the trace backends (Mrays/s on caustic rays, checked against the CPU oracle).
    /// Required: the per-pass timings of the GPU renderer come with that renderer.
    #[arg(long)]
    trace: bool,
    /// Backends to measure, comma-separated (rt-pipeline, ray-query, compute-bvh, cpu);
    /// default every one this device can make. One that cannot be made is reported and left
    /// out.
    #[arg(long, value_name = "LIST", value_delimiter = ',', value_parser = trace::parse_backend)]
    backends: Option<Vec<TraceBackend>>,
    /// Ray-grid sides, comma-separated: N traces N x N rays from the water plane.
    #[arg(
        long,
        value_name = "LIST",
        value_delimiter = ',',
        value_parser = bench::parse_grid,
        default_values = ["64", "256", "1024", "2048"]
    )]
    rays: Vec<u32>,
    /// Floor triangles of each scene, comma-separated (k and M suffixes allowed).
    #[arg(
        long,
        value_name = "LIST",
        value_delimiter = ',',
        value_parser = bench::parse_triangles,
        default_values = ["10k", "100k", "1M"]
    )]
    triangles: Vec<usize>,
    /// Timed runs per measurement, after one warm-up run.
    #[arg(long, default_value_t = 9, value_parser = clap::value_parser!(u32).range(1..=1000))]
    repeat: u32,
    /// Also write the device, the driver and every row as JSON to this file.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
    /// Enable the Vulkan validation layer (slower; checks the benchmark's Vulkan use) and
    /// fail on any validation error.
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
        Command::Bench(args) => bench_trace(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

/// `render --backend gpu`: one frame of the GPU pipeline (`gpu_frame.rs`), written as the
/// reference backend writes its layers (PNG of the beauty, multi-layer EXR).
fn render_gpu(
    args: &RenderArgs,
    scene: &Scene,
    camera: &scene::Camera,
    options: &RenderOptions,
    exposure: f32,
) -> Result<()> {
    let ctx = caustics_gpu::Context::new(&caustics_gpu::ContextOptions {
        validation: args.validate,
        ..Default::default()
    })
    .context("the GPU backend needs a Vulkan device")?;
    let ctx = Arc::new(ctx);
    let settings = gpu_frame::GpuRenderSettings {
        width: options.width,
        height: options.height,
        caustics_map: scene.render.caustics_map,
        max_tessellation: scene.render.max_tessellation,
        denoise: scene.render.denoise,
        trace: args.trace,
        breakage: None,
    };
    let start = std::time::Instant::now();
    let images = {
        let mut renderer = gpu_frame::GpuRenderer::new(ctx.clone(), scene, camera, &settings)?;
        renderer.render_frame(args.time)?
    };
    let seconds = start.elapsed().as_secs_f64();
    output::write_png(&args.out, &images.beauty, exposure)?;
    output::write_gpu_exr(&args.exr, &images)?;
    eprintln!(
        "rendered {}x{} on the GPU ({}, caustics map {}^2) in {seconds:.2} s",
        options.width,
        options.height,
        ctx.device_info().name,
        settings.caustics_map
    );
    for t in &images.times {
        eprintln!("  {:<28} {:>9.3} ms", t.name, t.milliseconds);
    }
    eprintln!("wrote {} and {}", args.out.display(), args.exr.display());
    drop(images);
    if args.validate {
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
        Some(name) => *scene.camera_named(name).with_context(|| {
            let names: Vec<&str> = std::iter::once("default")
                .chain(scene.camera_presets.iter().map(|(n, _)| n.as_str()))
                .collect();
            format!(
                "the scene has no camera `{name}`: use one of {}",
                names.join(", ")
            )
        })?,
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
    for (flag, path, ext) in [("--out", &args.out, "png"), ("--exr", &args.exr, "exr")] {
        if path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref()
            != Some(ext)
        {
            bail!("{flag} `{}` must end in .{ext}", path.display());
        }
    }

    if args.backend == Backend::Gpu {
        return render_gpu(&args, &scene, &camera, &options, exposure);
    }
    let bar = indicatif::ProgressBar::new(1000);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} rendering [{bar:40}] {percent:>3}% {elapsed} (eta {eta})",
        )
        .expect("the progress template is valid")
        .progress_chars("=> "),
    );
    let report = |fraction: f64| bar.set_position((fraction * 1000.0) as u64);
    let layers = caustics_reference::render(&scene, &camera, &options, &report)?;
    bar.finish_and_clear();

    output::write_png(&args.out, &layers.beauty, exposure)?;
    output::write_exr(&args.exr, &layers)?;
    let s = &layers.stats;
    eprintln!(
        "rendered {}x{} with {} photons ({} reached the water) in {:.1} s; kernel radius {:.4} m",
        options.width,
        options.height,
        s.photons.emitted,
        s.photons.reached_water,
        s.seconds,
        s.kernel_radius
    );
    eprintln!("wrote {} and {}", args.out.display(), args.exr.display());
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
    println!(
        "  gpu (Vulkan): `render --backend gpu`, sun light only (spot lights: not yet); \
         `--backend reference` is the default"
    );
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

/// `bench --trace`: runs the trace benchmark, prints its table and writes the JSON.
fn bench_trace(args: BenchArgs) -> Result<()> {
    if !args.trace {
        bail!(
            "`caustics bench` needs --trace: the per-pass timings of the GPU renderer are not \
             part of this build yet; `caustics bench --trace` measures the trace backends"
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
    let config = bench::Config {
        backends: args.backends.clone(),
        triangles: dedup(&args.triangles),
        grids: dedup(&args.rays),
        repeat: args.repeat as usize,
        validate: args.validate,
    };
    let report = bench::run(&config)?;
    print!("{}", output::bench_table(&report));
    if let Some(path) = &args.json {
        let command = std::iter::once("caustics".to_string())
            .chain(std::env::args().skip(1))
            .collect::<Vec<_>>()
            .join(" ");
        output::write_bench_json(path, &report, &command)?;
        eprintln!("wrote {}", path.display());
    }
    if !report.validation_errors.is_empty() {
        bail!(
            "validation reported {} error(s) during the benchmark:\n{}",
            report.validation_errors.len(),
            report.validation_errors.join("\n")
        );
    }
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
