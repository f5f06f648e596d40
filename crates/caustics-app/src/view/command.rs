//! The `caustics view` subcommand: its arguments, and the window opened on a
//! [`ViewerSession`](super::session::ViewerSession) of the scene.

use std::path::PathBuf;

use anyhow::{Result, bail};
use caustics_gpu::TraceBackend;
use caustics_trace::TraceChoice;

use crate::common::*;
use crate::trace;

use super::session::Layer;

#[derive(clap::Args)]
pub(crate) struct ViewArgs {
    /// Scene file (TOML); the built-in default scene when absent.
    #[arg(long)]
    pub(crate) scene: Option<PathBuf>,
    /// Camera preset from the scene (`[camera.presets.NAME]`), or `default`, to start from.
    #[arg(long)]
    pub(crate) camera: Option<String>,
    /// Image width in pixels (overrides `render.width`).
    #[arg(long)]
    pub(crate) width: Option<u32>,
    /// Image height in pixels (overrides `render.height`).
    #[arg(long)]
    pub(crate) height: Option<u32>,
    /// Scene time of the first frame, in seconds.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub(crate) time: f32,
    /// Start with the clock stopped.
    #[arg(long)]
    pub(crate) paused: bool,
    /// Caustics-map side in texels, a power of two from 16 to 4096 (overrides
    /// `render.caustics_map`).
    #[arg(long, value_name = "N")]
    pub(crate) caustics_map: Option<u32>,
    /// Exposure offset in stops (overrides `render.exposure`).
    #[arg(long)]
    pub(crate) exposure: Option<f32>,
    /// Trace backend: auto, rt-pipeline, ray-query, compute-bvh.
    #[arg(long, value_name = "BACKEND", value_parser = trace::parse_choice, default_value = "auto")]
    pub(crate) trace: TraceChoice,
    /// How a camera in the water's volumetrics are made: `hulls`, `gather` or `auto`.
    #[arg(long, value_enum, value_name = "HOW")]
    pub(crate) underwater_beams: Option<UnderwaterArg>,
    /// The resolution of the volumetric gathers: `half` (default) or `full`.
    #[arg(long, value_enum, value_name = "RES")]
    pub(crate) gather_resolution: Option<GatherResolutionArg>,
    /// Close after this many rendered frames have been shown (for scripts and tests); a
    /// paused view, which renders no more, closes after its first.
    #[arg(long, value_name = "N")]
    pub(crate) frames: Option<u32>,
    /// At exit, write the last rendered frame (the layer shown, tone-mapped as shown) to
    /// this PNG.
    #[arg(long, value_name = "FILE")]
    pub(crate) save: Option<PathBuf>,
    /// Enable the Vulkan validation layers on the renderer's device; any validation error
    /// or leaked allocation makes the viewer fail at exit.
    #[arg(long)]
    pub(crate) validate: bool,
    /// The layer shown first: beauty, direct, surface-caustics, volumetric, environment, or
    /// a debug view (caustics-map-positions, caustics-map-normals, step-3-traced-hits,
    /// gather-photon-count, gather-relative-noise, water-compression-ratio,
    /// beam-tessellation-factor, water-mesh-wireframe, beam-hulls-wireframe).
    #[arg(long, value_name = "LAYER", value_parser = parse_layer)]
    pub(crate) layer: Option<Layer>,
    /// Reload the scene file (`--scene`) whenever it changes on disk, keeping the camera,
    /// clock and layer; a file that does not parse keeps the scene shown and says why.
    #[arg(long)]
    pub(crate) watch: bool,
}

/// A layer by its name in the panel, spaces written as dashes.
fn parse_layer(name: &str) -> std::result::Result<Layer, String> {
    let wanted = name.trim().to_lowercase().replace(' ', "-");
    Layer::ALL
        .into_iter()
        .find(|l| l.name().replace(' ', "-") == wanted)
        .ok_or_else(|| {
            let names: Vec<String> = Layer::ALL
                .iter()
                .map(|l| l.name().replace(' ', "-"))
                .collect();
            format!("unknown layer `{name}`: one of {}", names.join(", "))
        })
}

/// `caustics view`: checks the arguments, makes the renderer, then opens the window.
pub(crate) fn view(args: ViewArgs) -> Result<()> {
    let caustics_map = args
        .caustics_map
        .map(|n| check_caustics_map("--caustics-map", n))
        .transpose()?;
    if args.trace == TraceChoice::Backend(TraceBackend::Cpu) {
        bail!("{}", caustics_frame::GpuFrameError::CpuTracer);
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
    if args.watch && args.scene.is_none() {
        bail!("--watch needs a scene file (`--scene FILE`): the built-in scene has none to watch");
    }
    let mut scene = load_scene(args.scene.as_deref())?;
    let camera = match &args.camera {
        None => scene.camera,
        Some(name) => pick_camera(&mut scene, name)?,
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
    let event_loop = super::window::connect()?;
    let ctx = gpu_context(args.validate)?;
    if let TraceChoice::Backend(b) = args.trace
        && let Some(reason) = trace::lacks(&ctx, b)
    {
        return Err(trace::unavailable(b, &reason));
    }
    let settings = caustics_frame::GpuRenderSettings {
        caustics_map: caustics_map.unwrap_or(scene.render.caustics_map),
        trace: args.trace,
        underwater_beams: args.underwater_beams.map(Into::into).unwrap_or_default(),
        gather_resolution: args.gather_resolution.map(Into::into).unwrap_or_default(),
        ..caustics_frame::GpuRenderSettings::for_scene(&scene, width, height)
    };
    let mut session =
        super::session::ViewerSession::new(ctx.clone(), &scene, &camera, &settings, exposure)?;
    session.time = args.time;
    session.paused = args.paused;
    if let Some(layer) = args.layer {
        session.layer = layer;
    }
    if args.watch {
        session.watch()?;
    }
    for w in session.warnings() {
        eprintln!("warning: {w}");
    }
    super::window::run(
        event_loop,
        session,
        super::window::WindowOptions {
            frames: args.frames,
            save: args.save,
            watch: args.watch,
        },
    )?;
    if args.validate {
        finish_validation(ctx)?;
    }
    Ok(())
}
