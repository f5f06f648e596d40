//! `caustics render`: one frame or an animation sequence of a scene, on the GPU frame
//! (`caustics-frame`) or the CPU reference renderer, to tone-mapped PNGs and multi-layer
//! linear EXRs.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use caustics_core::scene::{self, Scene};
use caustics_gpu::TraceBackend;
use caustics_reference::RenderOptions;
use caustics_trace::TraceChoice;
use clap::ValueEnum;

use crate::common::*;
use crate::{output, trace};

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum Backend {
    /// The Vulkan pipeline where this machine has a Vulkan device, else the CPU reference
    /// renderer, with one line saying so and how to get the GPU path.
    Auto,
    /// The CPU reference renderer (light tracing and photon density).
    Reference,
    /// The Vulkan pipeline of the seed's seven steps; without a Vulkan device an error.
    Gpu,
}

#[derive(clap::Args, Clone)]
pub(crate) struct RenderArgs {
    /// Scene file (TOML); the built-in default scene when absent.
    #[arg(long)]
    pub(crate) scene: Option<PathBuf>,
    /// Camera preset from the scene (`[camera.presets.NAME]`, rendered with the `[render]`
    /// settings it sets), `default`, or `all`: every preset, each to its own files
    /// (`caustics_NAME.png`, ...).
    #[arg(long)]
    pub(crate) camera: Option<String>,
    /// Renderer: `auto` (the Vulkan pipeline where there is a Vulkan device, else the CPU
    /// reference renderer), `gpu` (the Vulkan pipeline; lavapipe works) or `reference` (the
    /// CPU reference renderer).
    #[arg(long, value_enum, default_value_t = Backend::Auto)]
    pub(crate) backend: Backend,
    /// Image width in pixels (overrides `render.width`).
    #[arg(long)]
    pub(crate) width: Option<u32>,
    /// Image height in pixels (overrides `render.height`).
    #[arg(long)]
    pub(crate) height: Option<u32>,
    /// Frame time in seconds (water simulation and animation); of the first frame of a
    /// sequence.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub(crate) time: f32,
    /// Frames to render. More than one writes an animation sequence, frame i at
    /// --time + i / --fps, to numbered files: `--out caustics.png` becomes
    /// `caustics_0000.png`, `caustics_0001.png`, ... (the same for --exr).
    #[arg(
        long,
        value_name = "N",
        default_value_t = 1,
        allow_negative_numbers = true
    )]
    pub(crate) frames: u32,
    /// Frames per second of a sequence (--frames).
    #[arg(
        long,
        value_name = "F",
        default_value_t = 30.0,
        allow_negative_numbers = true
    )]
    pub(crate) fps: f32,
    /// GPU backend: caustics-map side in texels, a power of two from 16 to 4096 (overrides
    /// `render.caustics_map`).
    #[arg(long, value_name = "N")]
    pub(crate) caustics_map: Option<u32>,
    /// Reference backend: random seed (overrides `render.seed`).
    #[arg(long)]
    pub(crate) seed: Option<u64>,
    /// Reference backend: photons traced from the light (overrides `render.photons`).
    #[arg(long)]
    pub(crate) photons: Option<u64>,
    /// Reference backend: camera samples per pixel (default 64).
    #[arg(long)]
    pub(crate) spp: Option<u32>,
    /// Output PNG (tone-mapped beauty).
    #[arg(long, default_value = "caustics.png")]
    pub(crate) out: PathBuf,
    /// Output EXR (linear radiance layers, depth, normal, albedo); by default the PNG's path
    /// with `.exr` for `.png` (`--out shots/a.png` writes `shots/a.exr`).
    #[arg(long)]
    pub(crate) exr: Option<PathBuf>,
    /// Exposure offset in stops for the PNG (overrides `render.exposure`).
    #[arg(long)]
    pub(crate) exposure: Option<f32>,
    /// Trace backend of the GPU renderer: auto, rt-pipeline, ray-query, compute-bvh or cpu.
    /// `auto` takes the first of the device kind's preference order that the device has and
    /// that passes a self-test against the CPU oracle.
    #[arg(long, value_name = "BACKEND", value_parser = trace::parse_choice, default_value = "auto")]
    pub(crate) trace: TraceChoice,
    /// GPU backend: how a camera in the water's volumetrics are made: `hulls` (the seed's
    /// rasterised beams; needs tessellation and geometry shaders), `gather` (compute shaders
    /// only; no one-bounce beams) or `auto` (hulls where the device has them).
    #[arg(long, value_enum, value_name = "HOW")]
    pub(crate) underwater_beams: Option<UnderwaterArg>,
    /// GPU backend: the resolution of the volumetric gathers (a camera above the water; the
    /// mirror image for one in the water, and its eye rays with `--underwater-beams
    /// gather`): `half` (default; one pixel per 2x2 block, the others filled from those
    /// where their rays and sums agree, gathered themselves at edges) or `full`.
    #[arg(long, value_enum, value_name = "RES")]
    pub(crate) gather_resolution: Option<GatherResolutionArg>,
    /// GPU backend: how the surface caustics are made: `gather` (default; the traced hits
    /// gathered in world space at every surface point the camera sees) or `splat` (the
    /// seed's: splatted into the straight half-resolution view, blurred, reprojected).
    #[arg(long, value_enum, value_name = "HOW")]
    pub(crate) surface_caustics: Option<SurfaceCausticsArg>,
    /// GPU backend: how step 2 finds the water nearest the light: `raster` (the seed's,
    /// rasterised from the light), `traced` (each texel's ray traced against the water) or
    /// `auto` (rasterised unless tracing measured clearly faster on the device).
    #[arg(long, value_enum, value_name = "HOW")]
    pub(crate) caustics_map_method: Option<MapMethodArg>,
    /// GPU backend: enable the Vulkan validation layers; any validation error or leaked
    /// allocation makes the render fail.
    #[arg(long)]
    pub(crate) validate: bool,
}

impl RenderArgs {
    /// The EXR's path: `--exr`, or the PNG's with the extension `exr`.
    fn exr_path(&self) -> PathBuf {
        self.exr
            .clone()
            .unwrap_or_else(|| self.out.with_extension("exr"))
    }
}

/// The output files of frame `index` of a render of `frames` frames: the names given, or
/// numbered ones for a sequence.
pub(crate) fn frame_files(args: &RenderArgs, index: u32) -> (PathBuf, PathBuf) {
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
pub(crate) fn progress_bar(len: u64, template: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    bar.set_style(
        indicatif::ProgressStyle::with_template(template)
            .expect("the progress template is valid")
            .progress_chars("=> "),
    );
    bar
}

/// "wrote A and B", or the first and last files of a sequence.
pub(crate) fn wrote_message(args: &RenderArgs) -> String {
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

/// `render --backend gpu` (the default): the frames of the GPU pipeline (`caustics-frame`), one
/// renderer for the whole sequence, written as the reference backend writes its layers (PNG
/// of the beauty, multi-layer EXR).
#[allow(clippy::too_many_arguments)] // the render's resolved pieces, each checked by `render`
pub(crate) fn render_gpu(
    args: &RenderArgs,
    scene: &Scene,
    camera: &scene::Camera,
    options: &RenderOptions,
    exposure: f32,
    caustics_map: u32,
    times: &[f32],
    ctx: Arc<caustics_gpu::Context>,
) -> Result<()> {
    let settings = caustics_frame::GpuRenderSettings {
        caustics_map,
        trace: args.trace,
        underwater_beams: args.underwater_beams.map(Into::into).unwrap_or_default(),
        gather_resolution: args.gather_resolution.map(Into::into).unwrap_or_default(),
        surface_caustics: args.surface_caustics.map(Into::into).unwrap_or_default(),
        caustics_map_method: args.caustics_map_method.map(Into::into).unwrap_or_default(),
        ..caustics_frame::GpuRenderSettings::for_scene(scene, options.width, options.height)
    };
    let start = std::time::Instant::now();
    let mut renderer = match caustics_frame::GpuRenderer::new(ctx.clone(), scene, camera, &settings)
    {
        Ok(r) => r,
        // Those name the way out or the argument to change already.
        Err(
            e @ (caustics_frame::GpuFrameError::BadSize(..)
            | caustics_frame::GpuFrameError::CpuTracer),
        ) => {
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
            let (median, _, _) = crate::bench::rays::statistics(&samples);
            eprintln!("  {name:<28} {median:>9.3} ms");
        }
    }
    eprintln!("{}", wrote_message(args));
    if args.validate {
        finish_validation(ctx)?;
    }
    Ok(())
}

/// `--backend auto`: a context on this machine's Vulkan device, or `None` (the reference
/// renderer) where there is none, said in one line with the way to the GPU path. Options
/// that only the GPU path uses are an error then, as they would go unused.
fn auto_context(args: &RenderArgs) -> Result<Option<Arc<caustics_gpu::Context>>> {
    use caustics_gpu::GpuError;
    let why = match caustics_gpu::Context::new(&context_options(args.validate)) {
        Ok(ctx) => return Ok(Some(Arc::new(ctx))),
        Err(GpuError::LoaderMissing { reason }) => format!("no Vulkan loader ({reason})"),
        Err(GpuError::NoDevice) => "the Vulkan loader found no device".to_string(),
        Err(GpuError::NoSuitableDevice { details }) => {
            format!("no usable Vulkan device ({details})")
        }
        Err(GpuError::InstanceTooOld { found }) => {
            format!("a Vulkan {found} loader, older than 1.2")
        }
        Err(e) => {
            return Err(anyhow::Error::new(e).context(
                "the GPU backend (the default where there is a Vulkan device) could not start \
                 (use `--backend reference` to render on the CPU)",
            ));
        }
    };
    for (flag, given) in [
        ("--validate", args.validate),
        ("--underwater-beams", args.underwater_beams.is_some()),
        ("--surface-caustics", args.surface_caustics.is_some()),
        ("--gather-resolution", args.gather_resolution.is_some()),
        ("--caustics-map-method", args.caustics_map_method.is_some()),
        ("--caustics-map", args.caustics_map.is_some()),
    ] {
        if given {
            bail!(
                "{flag} applies to the GPU backend, and this machine has no Vulkan device: \
                 {why}; install `{}` (lavapipe, a CPU Vulkan driver, from bookworm-backports) \
                 and `{}`, or leave {flag} out to render on the CPU",
                caustics_gpu::CPU_DRIVER_PACKAGE,
                caustics_gpu::LOADER_PACKAGE
            );
        }
    }
    eprintln!(
        "no Vulkan device here ({why}): rendering with the CPU reference renderer instead \
         (`--backend reference`); for the GPU path install `{}` (lavapipe, from \
         bookworm-backports) and `{}`, or a GPU driver",
        caustics_gpu::CPU_DRIVER_PACKAGE,
        caustics_gpu::LOADER_PACKAGE
    );
    Ok(None)
}

/// `name`'s variant of `path`: `caustics.png` becomes `caustics_above.png`.
fn suffixed(path: &std::path::Path, name: &str) -> PathBuf {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy())
        .unwrap_or_default();
    let mut file = format!("{stem}_{name}");
    if let Some(ext) = path.extension() {
        file.push('.');
        file.push_str(&ext.to_string_lossy());
    }
    path.with_file_name(file)
}

pub(crate) fn render(args: RenderArgs) -> Result<()> {
    // `--camera all`: every preset of the scene (the `[camera]` table when it has none),
    // each into its own files, with the `[render]` settings it is shown with.
    if args.camera.as_deref() == Some("all") {
        let scene = load_scene(args.scene.as_deref())?;
        let names: Vec<String> = match scene.camera_presets.is_empty() {
            true => vec!["default".to_string()],
            false => scene
                .camera_presets
                .iter()
                .map(|(n, _)| n.clone())
                .collect(),
        };
        for name in names {
            eprintln!("camera `{name}`:");
            let mut one = args.clone();
            one.camera = Some(name.clone());
            one.out = suffixed(&args.out, &name);
            one.exr = Some(suffixed(&args.exr_path(), &name));
            render(one)?;
        }
        return Ok(());
    }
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
    if args.backend == Backend::Reference && args.caustics_map_method.is_some() {
        bail!(
            "--caustics-map-method applies to the GPU backend (`--backend gpu`): the \
             reference renderer traces its photons from the light itself, so leave it out"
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
    if args.backend != Backend::Reference {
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
    if args.backend != Backend::Reference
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
    let mut scene = load_scene(args.scene.as_deref())?;
    let camera = match &args.camera {
        None => scene.camera,
        Some(name) => pick_camera(&mut scene, name)?,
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

    let gpu = match args.backend {
        Backend::Reference => None,
        Backend::Gpu => Some(gpu_context(args.validate)?),
        Backend::Auto => auto_context(&args)?,
    };
    if let Some(ctx) = gpu {
        let map = caustics_map.unwrap_or(scene.render.caustics_map);
        return render_gpu(&args, &scene, &camera, &options, exposure, map, &times, ctx);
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
