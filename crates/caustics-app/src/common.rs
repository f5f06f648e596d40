//! What the subcommands share: the value enums of the frame's choices (`--underwater-beams`,
//! `--surface-caustics`, `--gather-resolution`, `--caustics-map-method`), the scene and camera lookups, the flag
//! checks, and the Vulkan context with its validation report.

use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use caustics_core::scene::{self, Scene};
use clap::ValueEnum;

/// `--underwater-beams`: how a camera in the water's volumetrics are made.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum UnderwaterArg {
    /// The hulls where the device has tessellation and geometry shaders, else the gather.
    Auto,
    /// The seed's rasterised beam hulls (tessellation, geometry shader, blending).
    Hulls,
    /// Compute shaders only: the beams gathered along each pixel's eye ray.
    Gather,
}

impl From<UnderwaterArg> for caustics_frame::UnderwaterBeams {
    fn from(a: UnderwaterArg) -> Self {
        match a {
            UnderwaterArg::Auto => Self::Auto,
            UnderwaterArg::Hulls => Self::Hulls,
            UnderwaterArg::Gather => Self::Gather,
        }
    }
}

/// `--caustics-map-method`: how step 2 finds the water nearest the light.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum MapMethodArg {
    /// Rasterised unless tracing measured clearly faster on the device (`caustics info`).
    Auto,
    /// The seed's: the water rasterised from the light, then copied into buffers.
    Raster,
    /// Each texel's ray traced against the water: no graphics stages, no copy.
    Traced,
}

impl From<MapMethodArg> for caustics_frame::CausticsMapMethod {
    fn from(a: MapMethodArg) -> Self {
        match a {
            MapMethodArg::Auto => Self::Auto,
            MapMethodArg::Raster => Self::Raster,
            MapMethodArg::Traced => Self::Traced,
        }
    }
}

/// `--surface-caustics`: how step 3's hits become the surface-caustics layer.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum SurfaceCausticsArg {
    /// Gathered in world space at every surface point the camera sees (the default).
    Gather,
    /// The seed's: splatted into the straight half-resolution view, blurred, reprojected.
    Splat,
}

impl From<SurfaceCausticsArg> for caustics_frame::SurfaceCaustics {
    fn from(a: SurfaceCausticsArg) -> Self {
        match a {
            SurfaceCausticsArg::Gather => Self::Gather,
            SurfaceCausticsArg::Splat => Self::Splat,
        }
    }
}

/// `--gather-resolution`: at which resolution the volumetric gathers run.
#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
pub(crate) enum GatherResolutionArg {
    /// One pixel per 2x2 block, the rest filled from those samples where their rays agree
    /// and gathered themselves where they do not.
    Half,
    /// Every pixel gathered.
    Full,
}

impl From<GatherResolutionArg> for caustics_frame::GatherResolution {
    fn from(a: GatherResolutionArg) -> Self {
        match a {
            GatherResolutionArg::Half => Self::Half,
            GatherResolutionArg::Full => Self::Full,
        }
    }
}

/// After a validated GPU run: fails on any validation error or anything left allocated once
/// every user of `ctx` is gone.
pub(crate) fn finish_validation(ctx: Arc<caustics_gpu::Context>) -> Result<()> {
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
pub(crate) fn gpu_context(validate: bool) -> Result<Arc<caustics_gpu::Context>> {
    let ctx = caustics_gpu::Context::new(&context_options(validate)).context(
        "the GPU backend (the default) needs a Vulkan device (use `--backend reference` to \
         render on the CPU without one)",
    )?;
    Ok(Arc::new(ctx))
}

/// The Vulkan context every subcommand makes: validation (core and synchronisation) when
/// asked for.
pub(crate) fn context_options(validate: bool) -> caustics_gpu::ContextOptions {
    caustics_gpu::ContextOptions {
        validation: validate,
        synchronization_validation: validate,
        ..Default::default()
    }
}

/// A caustics-map side from the command line: what the scene files allow
/// (`render.caustics_map`).
pub(crate) fn check_caustics_map(flag: &str, n: u32) -> Result<u32> {
    if !(16..=4096).contains(&n) || !n.is_power_of_two() {
        bail!("{flag} {n} is out of range: use a power of two from 16 to 4096");
    }
    Ok(n)
}

/// An output path given with `flag` must end in `.ext` (any case).
pub(crate) fn check_extension(flag: &str, path: &Path, ext: &str) -> Result<()> {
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
/// The scene's camera `name`, with the `[render]` settings its preset is shown with applied
/// to `scene` (`Scene::apply_preset`).
pub(crate) fn pick_camera(scene: &mut Scene, name: &str) -> Result<scene::Camera> {
    if let Some(camera) = scene.apply_preset(name) {
        return Ok(camera);
    }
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

pub(crate) fn load_scene(path: Option<&Path>) -> Result<Scene> {
    match path {
        None => Ok(Scene::builtin_default()),
        Some(p) => Ok(scene::load(p)?),
    }
}

/// A benchmark whose run the validation layers objected to fails, listing their messages.
pub(crate) fn fail_on_validation_errors(errors: &[String]) -> anyhow::Result<()> {
    if !errors.is_empty() {
        bail!(
            "validation reported {} error(s) during the benchmark:\n{}",
            errors.len(),
            errors.join("\n")
        );
    }
    Ok(())
}
