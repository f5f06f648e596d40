//! `caustics info`: the scene summary, the Vulkan device and its features, and which trace
//! backends can run here (with `--trace`, one backend made for the scene and self-tested
//! against the CPU oracle).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::Result;
use caustics_core::scene::{Light, SurfaceKind};
use caustics_frame::UnderwaterBeams;
use caustics_gpu::TraceBackend;
use caustics_trace::{InstanceDesc, TraceChoice, preferred_backends, self_test};

use crate::common::*;
use crate::trace;

/// `caustics info`'s arguments.
#[derive(clap::Args)]
pub(crate) struct InfoArgs {
    /// Scene file (TOML); the built-in default scene when absent.
    #[arg(long)]
    pub(crate) scene: Option<PathBuf>,
    /// Enable the Vulkan validation layer and report its messages.
    #[arg(long)]
    pub(crate) validate: bool,
    /// Report only this trace backend (auto, rt-pipeline, ray-query, compute-bvh or cpu):
    /// which one would be used here, made for the scene's objects, and its self-test
    /// against the CPU oracle. Fails (exit code 2) when it cannot run here.
    #[arg(long, value_name = "BACKEND", value_parser = trace::parse_choice)]
    pub(crate) trace: Option<TraceChoice>,
}

pub(crate) fn info(path: Option<&Path>, validate: bool, trace: Option<TraceChoice>) -> Result<()> {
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
        "  gpu (Vulkan): the default of `render` where there is a Vulkan device (`--backend gpu` to require it), sun and spot lights"
    );
    vulkan_info(validate, trace, &trace::scene_instances(&scene))
}

/// Prints the Vulkan devices, the chosen one, its optional features and the trace backends
/// (every one, or with `trace` the one asked for). A machine without Vulkan is reported, not
/// an error: the reference renderer runs anyway. Asking for a trace backend that cannot run
/// here, or that fails its self-test, is an error.
pub(crate) fn vulkan_info(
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
    let ctx = match caustics_gpu::Context::new(&context_options(validate)) {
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
    // What `auto` resolves to, measured on this device (or read from the cache).
    let tune = caustics_frame::autotune::for_device(&ctx);
    println!("  auto (caustics_frame::autotune):");
    for line in tune.describe() {
        println!("    {line}");
    }
    let margin = caustics_frame::autotune::MARGIN;
    match (
        caustics_raster::BeamPass::missing_feature(&ctx),
        tune.underwater_beams,
    ) {
        (Some(missing), _) => println!(
            "  --underwater-beams auto: gather (the beam hulls need {missing}, which this \
             device lacks)"
        ),
        (None, Some(UnderwaterBeams::Gather)) => println!(
            "  --underwater-beams auto: gather (measured at least {margin}x faster than the \
             hulls; the hulls with `[render] bounce`)"
        ),
        (None, Some(_)) => println!(
            "  --underwater-beams auto: hulls (measured; the gather was not {margin}x faster)"
        ),
        (None, None) => println!(
            "  --underwater-beams auto: hulls (the device has tessellation and geometry shaders)"
        ),
    }
    match tune.caustics_map {
        Some(caustics_raster::MapMethod::Traced) => println!(
            "  --caustics-map-method auto: traced (its passes measured at least {margin}x \
             faster than the rasterised map's)"
        ),
        Some(caustics_raster::MapMethod::Raster) => println!(
            "  --caustics-map-method auto: raster (measured; tracing was not {margin}x faster)"
        ),
        None => println!("  --caustics-map-method auto: raster (the seed's; not measured)"),
    }
    if let Some(b) = tune.trace {
        println!(
            "  --trace auto (the frame): {b} (measured; another backend replaces the fixed \
             order's first only when {margin}x faster)"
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
pub(crate) fn trace_backends_report(ctx: &Arc<caustics_gpu::Context>) {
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
pub(crate) fn trace_choice_report(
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

pub(crate) fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
