//! The `caustics` binary: `render` (headless, PNG + multi-layer EXR) and `info` (scene and
//! backend report).
//!
//! Every failure prints one message naming the problem and what to do, and exits with
//! code 2; nothing the user types makes it panic.

mod output;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::{Context, Result, bail};
use caustics_core::scene::{self, Light, Scene, SurfaceKind};
use caustics_reference::RenderOptions;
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
    },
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
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) => render(args),
        Command::Info { scene, validate } => info(scene.as_deref(), validate),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn load_scene(path: Option<&Path>) -> Result<Scene> {
    match path {
        None => Ok(Scene::builtin_default()),
        Some(p) => Ok(scene::load(p)?),
    }
}

fn render(args: RenderArgs) -> Result<()> {
    if args.backend == Backend::Gpu {
        bail!(
            "the GPU backend is not part of this build yet: use `--backend reference` (the default)"
        );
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

    let bar = indicatif::ProgressBar::new(1000);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} rendering [{bar:40}] {percent:>3}% {elapsed} (eta {eta})",
        )
        .expect("the progress template is valid")
        .progress_chars("=> "),
    );
    let report = |fraction: f64| bar.set_position((fraction * 1000.0) as u64);
    // The GPU backend was turned away above, before any work.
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

fn info(path: Option<&Path>, validate: bool) -> Result<()> {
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
        "  gpu (Vulkan): the GPU renderer is not part of this build yet; `render --backend reference` is used"
    );
    vulkan_info(validate);
    Ok(())
}

/// Prints the Vulkan devices, the chosen one, its optional features and trace backends.
/// A machine without Vulkan is reported, not an error: the reference renderer runs anyway.
fn vulkan_info(validate: bool) {
    println!("vulkan:");
    match caustics_gpu::enumerate_devices() {
        Ok(devices) if devices.is_empty() => {}
        Ok(devices) => {
            println!("  devices:");
            for d in &devices {
                println!("    {d}");
            }
        }
        Err(e) => {
            println!("  not available: {e}");
            println!("  (the reference renderer does not need Vulkan)");
            return;
        }
    }
    let options = caustics_gpu::ContextOptions {
        validation: validate,
        ..Default::default()
    };
    let ctx = match caustics_gpu::Context::new(&options) {
        Ok(ctx) => ctx,
        Err(e) => {
            println!("  not available: {e}");
            println!("  (the reference renderer does not need Vulkan)");
            return;
        }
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
    let backends: Vec<&str> = f.trace_backends().iter().map(|b| b.name()).collect();
    println!("  trace backends: {}", backends.join(", "));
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
}

fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
