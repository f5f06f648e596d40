//! The first end-to-end GPU frame: every GPU pass of the method recorded into one command
//! buffer, each in a `GpuTimer` scope, then read back into the layers `render --backend gpu`
//! writes.
//!
//! It lives in the app because it joins `caustics-raster` and `caustics-denoise`, and the
//! lower layers never name each other (ARCHITECTURE.md, "Invariants").
//!
//! Inputs: a validated [`Scene`] (sun or spot light; its `[render]` toggles `bounce` and
//! `reflected` add the one-bounce and reflected caustics maps), [`GpuRenderSettings`], a frame
//! time. The traced scene is
//! the objects (mask 2, caustics-reference's `MASK_OBJECTS`) and, as the last instance, the
//! water surface (mask 1, `MASK_WATER`), a deformable mesh. Per frame:
//! 1. the water grid of time t (`caustics_core::water::generate`) is uploaded and given to
//!    the tracer (`Tracer::update_mesh_positions`, a refit), moved objects' transforms go to
//!    the tracer and the scene attributes (all wait on the host, before recording), and
//!    whether the camera is in the water is decided on the host from the grid;
//! 2. one command buffer records ([`GpuRenderer::record_frame`], into the caller's command
//!    buffer; [`GpuRenderer::run_frame`] submits one of its own and waits), each pass in a
//!    `GpuTimer` scope inside one around the whole frame, with a barrier wherever a pass
//!    needs an earlier one's output, from the producers' stages to the consumer's (compute,
//!    plus ray tracing for the `rt-pipeline` backend; all graphics stages; transfer):
//!    "upload water" (the staging buffer copied into the vertex buffer), "trace refracted
//!    water mesh" (`RefractedMesh`), "caustics map" (`CausticsMapPass::record_draw`),
//!    "camera g-buffers" (the straight half-resolution view and the full one through the
//!    water), "caustics map copy" (`record_resolve`, the map's images into buffers), for a
//!    camera in the water "beams" (`BeamPass::record_draw` at half resolution; with
//!    `[render] bounce` the one-bounce beams too, from step 1's one-bounce rays), "trace
//!    caustics maps" (`CausticsMapTrace`: the refracted map, plus the one-bounce and
//!    reflected maps when toggled on), "gather surface caustics" (`CausticsGatherPass`:
//!    every traced map's hits as photons, gathered at both camera branches' full-resolution
//!    points; with [`SurfaceCaustics::Splat`] "surface splat", `SplatPass` at half
//!    resolution), for a camera above the water "beams"
//!    (`BeamGather` at full resolution along each pixel's refracted ray, see below), when the
//!    sky lights the scene "sky light" (sky probes, `GBufferPass::record_sky_probes`), "light
//!    visibility" (`Visibility` toward the sun or the spot), for a camera in the water
//!    "beams copy" (`BeamPass::finish` and the hulls' target into a buffer), then the
//!    denoise of the signals that are noisy ("denoise sky light", variance-guided; with the
//!    splat "denoise surface caustics"; skipped when denoise is off), the upsamples to full
//!    resolution ("upsample volumetrics", and by reprojection "upsample sky light" and with
//!    the splat "upsample"), for a camera in
//!    the water "mirror beams" (the gather along the reflected rays, added to the upsampled
//!    hulls), "direct light"
//!    (`DirectPass`) and "combine" (`CombinePass`), whose output is the beauty. The two
//!    graphics passes are recorded in two parts so that compute work overlaps them: nothing
//!    recorded between a draw and its copy waits for graphics work (the G-buffers' and the
//!    compute passes' barriers name compute and ray-tracing stages only), while a pass's own
//!    barrier from [`Access::ShaderRead`] waits for every earlier stage; so the caustics map
//!    draws while the G-buffers trace, and the hulls while step 3, the splat, the sky probes
//!    and the visibility run, each waited for only by its copy. [`GpuRenderer::finish_frame`] (inside `run_frame`) returns the per-pass GPU
//!    milliseconds, so a benchmark can time frames without reading them back; the scopes
//!    of passes that overlap add up to more than the frame's span
//!    ([`GpuRenderer::frame_milliseconds`]). The tests run with synchronisation validation,
//!    which sees vertex, index, copy and descriptor accesses (a missing barrier after the
//!    water upload fails them) but not the buffer-device-address loads and stores most
//!    passes use;
//! 3. read-back ([`GpuRenderer::read_back`], or both steps as
//!    [`GpuRenderer::render_frame`]): [`FrameImages`] with beauty, direct, surface caustics
//!    (radiance, and the irradiance), volumetric and environment layers, the view
//!    transmittance, whether the straight view sees each pixel's point (the caustics'
//!    reprojection found it), the G-buffer's depth (path length), normal and albedo, and the
//!    per-pass GPU milliseconds; [`GpuRenderer::intermediate`] reads back any pass's output
//!    of that frame on request ([`Intermediate`], for golden-image tests).
//!
//! [`GpuRenderSettings::breakage`] (hidden) breaks one pass on purpose, for the negative
//! controls of `tests/frame_reference.rs`.
//!
//! The camera and the layers follow caustics-reference's camera paths (paths.rs):
//! - Steps 1 and 3, step 3's shadow culling and the half-resolution G-buffer trace the
//!   objects alone (mask 2). The half G-buffer is the straight view the splat projects the
//!   caustics-map hits into and the blur denoises in; it is the camera's view of the
//!   surfaces themselves, not of their image through the water.
//! - The full G-buffer's camera rays see the water (`GBufferPass::record_through_water`):
//!   at the water a ray splits by Fresnel into the refracted ray (the IOR of channel 0, or
//!   the green one under dispersion, as the reference's main branch) and the mirror ray;
//!   outside Snell's window seen from below, total internal reflection makes the mirror ray
//!   the main one. The main branch's first object is the pixel's surface, with the view
//!   transmittance (Fresnel (1 - R) (n_i / n_t)^2 and exp(-sigma_t l) through the medium);
//!   branches that escape see the sky (the environment layer). The surface caustics are
//!   gathered in world space at each full-resolution pixel's main and mirror surface points
//!   (`caustics_raster::caustics_gather`: step 3's hits as photons in a spatial hash, a
//!   kernel as wide as the pixel's or the photon's footprint), so the caustics seen through
//!   the waves, behind a pool wall and in the water's mirror image sit where the light
//!   landed; the mirror image's join the direct pass's additive radiance. With
//!   [`SurfaceCaustics::Splat`] (the seed's path) they are splatted into the straight half
//!   view instead and gathered at each pixel by reprojection
//!   (`UpsamplePass::record_reprojected`), which gives points the straight view does not see
//!   the nearest tap's value or none ([`FrameImages::caustics_gathered`]).
//! - Direct light (`DirectPass`): `albedo / pi * E * max(0, n . -d)` for the sun, or
//!   `albedo / pi * I * max(0, n . -d) / r^2` inside a spot's cone, at the main and the
//!   mirror surfaces where the light sees them past the objects and the water (the sun
//!   visibility traces both masks, as the reference's shadow rays: light under the surface
//!   came through it and is the surface-caustics layer), times each branch's throughput.
//!   The combine takes the main surface's direct light and the view transmittance, and adds
//!   the volumetric, environment and mirror-image direct radiance after it: beauty = direct
//!   + surface caustics + volumetric + environment.
//! - Volumetrics (`BeamGather`, `caustics_raster::beam_gather`): for a camera above the
//!   water, the in-scattered light is gathered per pixel along the camera ray refracted at
//!   the G-buffer's water point, intersected with every beam it can cross, over its part in
//!   the water only (extinction from the water point), times the Fresnel transmittance
//!   `(1 - R) (n_air / n_water)^2`, as the reference's camera paths gather their fluence
//!   grid after a refraction; for a camera in the water the rasterised hulls along straight
//!   eye rays (`BeamPass`), upsampled, plus "mirror beams" (`BeamGather` with
//!   `GatherBranch::Mirror`, over a generated water grid): the medium seen in the water's
//!   mirror image, gathered along the camera ray reflected at the water point (the main
//!   branch under total internal reflection, else the Fresnel-reflected one) weighted by R
//!   and the extinction from the eye, and added to the hulls. With
//!   [`UnderwaterBeams::Gather`] (and by default on a device without tessellation or
//!   geometry shaders) a camera in the water's layer is one compute pass instead
//!   (`GatherBranch::Underwater`): each pixel's eye ray from the eye to the water point or
//!   the surface it sees, plus the mirror branch, at full resolution and undenoised like the
//!   gather from above, without the one-bounce beams. Step 1 traces with shadow culling (`RefractedMeshParams::
//!   shadow_culling`), so water that geometry above it shadows (the default pool's walls)
//!   sends no beams, as the caustics-map trace sends no rays. Under dispersion step 1
//!   refracts one mesh per RGB channel, and each channel's beams (hulls or gather) are built
//!   from its own and add to that channel only, as the reference's photons split per
//!   channel at the water; without dispersion it is one mesh and one pass.
//! - Sky light on diffuse surfaces (`environment.lights_scene`, the reference's sky probes):
//!   four cosine-distributed probes per half-resolution pixel from the straight view's
//!   surfaces, followed through the water like camera rays (Snell's window from below),
//!   averaged into irradiance with their sample variance, denoised by it (the only noisy
//!   signal of the frame) and gathered by reprojection; the main surface's `T * albedo / pi
//!   * E_sky` joins the environment layer.
//!
//! Simplifications, each to be lifted by a later pass:
//! - One meeting with the water per camera path and per sky probe (the reference follows up
//!   to six), and no sky light on surfaces seen in the water's mirror image. A sky probe is taken to be in the water only when its first hit is the
//!   surface seen from below: one that leaves the water body sideways under the surface's
//!   edge (no pool walls) sees the sky unattenuated.
//! - The one-bounce map (`[render] bounce`) sends the albedo times the light a surface
//!   receives along the mirror direction (the seed's one-bounce map), where the reference
//!   renderer scatters it diffusely: the same flux, spread differently. Its rays see the
//!   water surface (`CausticsMapParams::water`, the water's shading normals read from the
//!   frame's water buffer): one that rises to it leaves the water refracted, times 1 - R, or
//!   past the critical angle is mirrored back in, with extinction over its path in the water
//!   only; the part that the surface reflects back down from a bounce that leaves is dropped
//!   (the reference keeps it), and a second meeting with the surface is not followed.
//!   Where a smooth mesh's interpolated normal tilts so far that the mirror direction points
//!   into the surface, no bounce leaves, as the reference drops it (`leaves_surface` of
//!   `caustics_trace::workloads`; one vertex in 4096 of the default scene's step 1). Its beams (step 1's one-bounce rays,
//!   `BounceParams`,
//!   drawn by the hulls as `BounceBeams`: from each refracted hit to where the mirrored ray
//!   meets an object or the water surface from below) light the medium for a camera in the
//!   water only: the gather of a camera above the water and the mirror gather find their
//!   candidate beams through the water grid, which a beam rising off the floor does not map
//!   to. Against the reference's mirror bounce (`caustics_reference::BounceLobe::Mirror`,
//!   `tests/volumetric.rs`) the default scene from below measures 0.033; against its
//!   diffuse one the volumetric layer is 0.44 of the reference's, since light scattered
//!   over the hemisphere travels much farther in the water than its mirror image.
//! - The gathers (of a camera above the water, and the mirror and underwater gathers of
//!   one in the water) run at the full G-buffer's resolution, undenoised: they need the
//!   water point of each pixel's camera ray, which only the full G-buffer through the water
//!   has, and they are exact per pixel (no noise to blur, only the beams' edges). With
//!   [`GatherResolution::Half`] (the default) they gather one pixel per 2x2 block and fill
//!   the rest from those samples where their rays and sums agree, gathering the edges
//!   themselves (`caustics_raster::beam_gather`, "Half resolution").
//! - The half-resolution hulls are upsampled with the full G-buffer through the water as
//!   the high guide and the straight half view as the low one: where the camera in the
//!   water looks up through the surface the two see different surfaces and the upsample
//!   falls back to its nearest-depth tap.
//! - The gathered beams of a camera above the water (water surfaces generated on a grid; a
//!   mesh surface falls back to the straight hulls) follow the G-buffer's main branch only:
//!   no medium is seen in the water's mirror image from above (it is air there). Under
//!   dispersion each channel's camera
//!   ray refracts with its own IOR in the gather, but the Fresnel reflectance and the
//!   surface that ends the ray are the G-buffer's green branch's.

use std::f32::consts::PI;
use std::sync::Arc;

use caustics_core::image::ImageRgb;
use caustics_core::medium::Medium;
use caustics_core::mesh::Mesh;
use caustics_core::phase::PhaseFunction;
use caustics_core::scene::Scene;
use caustics_core::shader_types::{CausticsMapHit, LightDesc, Status};
use caustics_core::water;
use caustics_denoise::gpu::{
    BlurInputs, BlurPass, CombinePass, CombinePassInputs, GuideView, LowCamera, UpsampleInputs,
    UpsamplePass,
};
use caustics_denoise::{BlurParams, UpsampleParams};
use caustics_gpu::{
    Access, Buffer, BufferBarrier, Context, GpuTimer, ImageBarrier, MemoryLocation, PassTime,
    Recorder, vk,
};
use caustics_raster::caustics_gather;
use caustics_raster::{
    Accept, BeamCamera, BeamGather, BeamGatherInputs, BeamInputs, BeamPass, BeamSettings,
    BounceBeams, CameraBasis, CausticsGatherInputs, CausticsGatherPass, CausticsMapInputs,
    CausticsMapOutputs, CausticsMapPass, DirectInputs, DirectPass, GBufferInputs, GBufferOutputs,
    GBufferPass, GBufferWater, GBufferWaterOutputs, GatherBranch, LightView, PinholeCamera,
    SkyProbes, SplatInputs, SplatMap, SplatPass, SplatPath, TexelFlux, WaterGridLayout,
    WaterMeshBuffers, grid_bounds,
};
use caustics_trace::workloads::{
    BounceParams, CausticsMapFlags, CausticsMapParams, CausticsMapTrace, RefractedMesh,
    RefractedMeshInputs, RefractedMeshOutputs, RefractedMeshParams, SceneAttributes, Toward,
    Visibility, VisibilityInputs, WaterCrossing, secondary_ray_offset,
};
use caustics_trace::{
    InstanceDesc, SceneOptions, TraceChoice, Tracer, create_tracer, mesh_indices, object_instances,
};
use glam::{Affine3A, Mat4, Vec2, Vec3, Vec4};

/// Ray mask bit of the water surface instance (caustics-reference's `MASK_WATER`).
const MASK_WATER: u32 = 1;
/// Ray mask of every scene object (caustics-reference's `MASK_OBJECTS`). Steps 1 and 3, their
/// shadow culling and the splat's straight G-buffer trace the objects alone.
const MASK_OBJECTS: u32 = 2;
/// Both: the camera's primary rays and the sun visibility of the direct light, which the
/// water surface blocks as in the reference (light under the water is surface caustics).
const MASK_ALL: u32 = MASK_WATER | MASK_OBJECTS;
/// Which splatted hits a pixel keeps: a relative depth tolerance rather than the
/// instance+primitive id match, because with ids every triangle edge inside a pixel rejects
/// the hits on the far side of it (all of them on meshes finer than the pixels), and the blur
/// then spreads that loss; 5 % covers the depth spread of a half-resolution pixel on a floor
/// seen at 45 degrees from a few metres.
const SPLAT_ACCEPT: Accept = Accept::Depth {
    relative_tolerance: 0.05,
};
/// Cross-bilateral iterations of the splatted surface caustics' denoise
/// (`SurfaceCaustics::Splat`, the seed's path).
const BLUR_ITERATIONS: u32 = 3;
/// Variance-guided iterations of the sky light's denoise (SVGF's five reach 62 pixels; the
/// sky light at half resolution is smooth where it is not shadowed).
const SKY_BLUR_ITERATIONS: u32 = 4;
/// The widest cell of the surface-caustics gather, in metres (its pixel kernels reach four
/// cells at most: farther pixels whose footprint is wider gather within that, fewer photons,
/// the same mean).
const MAX_CAUSTICS_CELL: f32 = 0.25;
/// Sky-light probes per half-resolution pixel (a square: they are stratified), about one
/// per full-resolution pixel before the blur.
const SKY_PROBES: u32 = 4;

/// Why the GPU frame could not be made or rendered.
#[derive(Debug, thiserror::Error)]
pub enum GpuFrameError {
    #[error(
        "image size {0}x{1} is too small for the GPU path: width and height must be at least 2"
    )]
    BadSize(u32, u32),
    #[error("the GPU frame needs a GPU trace backend; `--trace cpu` has no command buffers")]
    CpuTracer,
    #[error("{0}")]
    Pass(String),
}

type Result<T> = std::result::Result<T, GpuFrameError>;

fn pass_err(what: &str) -> impl Fn(&dyn std::fmt::Display) -> GpuFrameError + '_ {
    move |e| GpuFrameError::Pass(format!("{what}: {e}"))
}

/// What the GPU renderer is asked for.
#[derive(Clone, Copy, Debug)]
pub struct GpuRenderSettings {
    pub width: u32,
    pub height: u32,
    /// Caustics-map side in texels.
    pub caustics_map: u32,
    /// Largest tessellation factor of the beams.
    pub max_tessellation: u32,
    /// Denoise the signals that are noisy (the sky light, variance-guided; with
    /// [`SurfaceCaustics::Splat`] the splatted surface caustics, the seed's blur).
    pub denoise: bool,
    pub trace: TraceChoice,
    /// How a camera in the water's volumetrics are made.
    pub underwater_beams: UnderwaterBeams,
    /// At which resolution the gathers run (a camera above the water's refracted rays; a
    /// camera in the water's mirror branch beside the hulls, or its eye rays and their
    /// mirror branch without them).
    pub gather_resolution: GatherResolution,
    /// How the surface caustics reach the image.
    pub surface_caustics: SurfaceCaustics,
    /// A deliberate fault for the reference tests' negative controls; `None` for real use.
    #[doc(hidden)]
    pub breakage: Option<Breakage>,
}

impl GpuRenderSettings {
    /// A `width` x `height` frame of `scene` as its `[render]` table sets it (caustics-map
    /// size, maximum tessellation, denoise), with the default choices for the rest: the
    /// trace backend picked for the device, the underwater beams for the device, and the
    /// gathers at half resolution. Change a field with struct update syntax.
    pub fn for_scene(scene: &Scene, width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            caustics_map: scene.render.caustics_map,
            max_tessellation: scene.render.max_tessellation,
            denoise: scene.render.denoise,
            trace: TraceChoice::Auto,
            underwater_beams: UnderwaterBeams::Auto,
            gather_resolution: GatherResolution::Half,
            surface_caustics: SurfaceCaustics::Gather,
            breakage: None,
        }
    }
}

/// How step 3's traced hits become the surface-caustics layer.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum SurfaceCaustics {
    /// A world-space gather (`caustics_raster::caustics_gather`): the hits as photons in a
    /// spatial hash, gathered at every full-resolution surface point the camera sees, through
    /// the waves and in the water's mirror image, with a kernel as wide as the pixel or the
    /// photon's own footprint; nothing is blurred afterwards.
    #[default]
    Gather,
    /// The seed's: the hits splatted into the straight half-resolution view, blurred there
    /// (with `denoise`) and reprojected to the full view through the water; points the
    /// straight view does not see get the nearest tap's caustics or none.
    Splat,
}

impl SurfaceCaustics {
    /// The name `--surface-caustics` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Gather => "gather",
            Self::Splat => "splat",
        }
    }
}

/// How the volumetrics of a camera in the water are made (a camera above the water always
/// gathers them along its refracted rays, `BeamGather`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UnderwaterBeams {
    /// [`UnderwaterBeams::Hulls`] where the device has tessellation and geometry shaders
    /// (`BeamPass::missing_feature`), else [`UnderwaterBeams::Gather`].
    #[default]
    Auto,
    /// The seed's steps 4-6: the beam hulls rasterised at half resolution (tessellation,
    /// geometry shader, additive blending), denoised and upsampled, plus the mirror gather;
    /// with `[render] bounce` the one-bounce beams too.
    Hulls,
    /// Compute only: the beams gathered at full resolution along each pixel's eye ray and
    /// its mirror branch (`GatherBranch::Underwater`), for devices without the hulls'
    /// stages and where compute is the faster path; it does not see the one-bounce beams.
    /// Mesh water surfaces (no grid to look beams up in) need the hulls.
    Gather,
}

impl UnderwaterBeams {
    /// The name `--underwater-beams` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Hulls => "hulls",
            Self::Gather => "gather",
        }
    }
}

/// At which resolution the volumetric gathers (`BeamGather`) run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum GatherResolution {
    /// One pixel per 2x2 block gathered, every pixel filled from the samples around it
    /// where their rays run like its own, and gathered itself where they do not (edges of
    /// objects, of Snell's window, steep waves): `BeamGatherInputs::half_resolution`.
    #[default]
    Half,
    /// Every pixel gathered.
    Full,
}

impl GatherResolution {
    /// The name `--gather-resolution` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Half => "half",
            Self::Full => "full",
        }
    }
}

/// A deliberate fault in one pass, for the negative controls of `tests/frame_reference.rs`:
/// each must make the comparison with the reference renderer fail, which shows that its
/// tolerances can catch a broken pass.
#[doc(hidden)]
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Breakage {
    /// Beams: `E_beam = E * T`, the compression ratio ignored (`BeamSettings::ignore_compression`).
    IgnoreCompression,
    /// Beams: an isotropic (constant) phase function whatever the medium's.
    ConstantPhase,
    /// Beams: the chord added on back faces too, so every beam counts twice
    /// (`BeamSettings::blend_back_faces`).
    BeamsTwice,
    /// Surface caustics: the splatted flux (W) is passed on as irradiance, not divided by
    /// the pixel's world-space footprint; the gather's kernel is not divided by its area.
    NoFootprint,
    /// Beams: a camera above the water gets the rasterised hulls along straight eye rays
    /// (attenuated over their whole length, no refraction, no Fresnel weight) instead of
    /// the gather along its refracted rays.
    StraightBeamsAbove,
    /// Beams under dispersion: step 1 refracts the green channel's mesh alone and every
    /// channel's beams use it (the camera rays of the gather too), so the volumetric layer
    /// shows no dispersion.
    MonochromeBeams,
    /// Beams of a camera in the water: the hulls along the straight eye rays alone, without
    /// the medium seen in the water's mirror image (`GatherBranch::Mirror`).
    NoMirrorVolumetrics,
    /// Beams of a camera in the water with `[render] bounce`: no one-bounce beams (the
    /// surfaces' mirrored light lights no medium).
    NoBounceBeams,
}

/// An intermediate buffer of the last frame, for debug read-back
/// ([`GpuRenderer::intermediate`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Intermediate {
    /// Step 2, `map x map`: the water's unit normal seen from the light, zero where no water.
    CausticsMap,
    /// Step 3, `map x map`: the fraction of each texel's flux that reaches the scene,
    /// `fresnel * exp(-sigma_t * distance)` per channel, zero without a hit.
    RefractedCausticsMap,
    /// Step 3's splat at half resolution: surface-caustics irradiance (W/m^2) before denoise
    /// ([`SurfaceCaustics::Splat`] only).
    SurfaceSplat,
    /// The world-space gather at full resolution: the main branch's surface-caustics
    /// irradiance (W/m^2) ([`SurfaceCaustics::Gather`] only).
    SurfaceGather,
    /// Steps 4-6 at full resolution: in-scattered radiance (W m^-2 sr^-1), the half-resolution
    /// hulls upsampled, or gathered (from above, and from
    /// below with `UnderwaterBeams::Gather`).
    Beams,
    /// Step 7's blur at half resolution: denoised irradiance (the splat when denoise is off;
    /// [`SurfaceCaustics::Splat`] only).
    Denoised,
    /// Step 7's combine at full resolution: the beauty (every layer, as the camera sees it).
    Final,
}

impl Intermediate {
    pub const ALL: [Intermediate; 7] = [
        Intermediate::CausticsMap,
        Intermediate::RefractedCausticsMap,
        Intermediate::SurfaceSplat,
        Intermediate::SurfaceGather,
        Intermediate::Beams,
        Intermediate::Denoised,
        Intermediate::Final,
    ];

    /// The surface caustics a renderer must make to have this intermediate; `None` for
    /// both.
    pub fn surface_caustics(self) -> Option<SurfaceCaustics> {
        match self {
            Intermediate::SurfaceSplat | Intermediate::Denoised => Some(SurfaceCaustics::Splat),
            Intermediate::SurfaceGather => Some(SurfaceCaustics::Gather),
            _ => None,
        }
    }

    /// A lowercase name for files and messages.
    pub fn name(self) -> &'static str {
        match self {
            Intermediate::CausticsMap => "caustics_map",
            Intermediate::RefractedCausticsMap => "refracted_caustics_map",
            Intermediate::SurfaceSplat => "surface_splat",
            Intermediate::SurfaceGather => "surface_gather",
            Intermediate::Beams => "beams",
            Intermediate::Denoised => "denoised",
            Intermediate::Final => "final",
        }
    }
}

/// One frame's read-back results, all `width x height`, row 0 at the top. The radiance
/// layers add up to the beauty: `beauty = direct + surface_caustics + volumetric +
/// environment`, as the reference renderer's.
pub struct FrameImages {
    pub beauty: ImageRgb,
    /// Direct sunlight the camera receives: at the surface seen (times the view
    /// transmittance) and in the water's mirror image.
    pub direct: ImageRgb,
    /// Surface-caustics irradiance (W/m^2) on the surface each pixel sees.
    pub surface_irradiance: ImageRgb,
    /// Surface-caustics radiance the camera receives: view transmittance x albedo / pi x
    /// the irradiance.
    pub surface_caustics: ImageRgb,
    pub volumetric: ImageRgb,
    /// The sky seen directly, through the water surface or in its mirror image, and (when
    /// the scene's sky lights it) the sky light on the surface seen.
    pub environment: ImageRgb,
    /// Whether the pixel's surface caustics were gathered at its own surface point: every
    /// surface pixel with the world-space gather; with [`SurfaceCaustics::Splat`] only where
    /// the straight half-resolution view, where the splat lands them, sees the point (its
    /// reprojected gather blended a tap of like depth and normal), elsewhere 0 (outside that
    /// view) or the nearest-depth tap's, an occluder's.
    pub caustics_gathered: Vec<bool>,
    /// RGB throughput from the camera to the surface seen: Fresnel transmittance and
    /// exp(-sigma_t l) through the water.
    pub view_transmittance: ImageRgb,
    /// Path length in metres from the camera to the surface seen, through the water where
    /// the ray met it (the reference renderer's depth); infinity where only sky is seen.
    pub depth: Vec<f32>,
    pub normal: ImageRgb,
    pub albedo: ImageRgb,
    /// GPU time of each pass scope, in recording order.
    pub times: Vec<PassTime>,
    /// The frame's GPU span, first command to last ([`GpuRenderer::frame_milliseconds`]).
    pub frame_milliseconds: f64,
}

/// The GPU renderer: every pass, the tracer and the per-frame buffers of one scene, the
/// passes grouped by the stage of the frame that records them.
pub struct GpuRenderer {
    ctx: Arc<Context>,
    /// Shared so a frame can hold it while the passes are borrowed mutably.
    scene: Arc<Scene>,
    settings: GpuRenderSettings,
    camera: PinholeCamera,
    tracer: Box<dyn Tracer>,
    data: SceneData,
    geometry: GeometryStage,
    lighting: LightingStage,
    image: ImageStage,
    /// The beams gathered along the rays of a camera above the water (lighting stage) or
    /// along its mirror rays in the water (image stage).
    beam_gather: BeamGather,
    /// The water surface's distinct-mesh index in the traced scene, deformable.
    water_mesh: usize,
    /// Whether a camera in the water gets the hulls (`UnderwaterBeams` resolved for the
    /// device) rather than the compute gather.
    hulls_below: bool,
    /// The traced objects' world bounds at time 0, whose middle sets the typical camera
    /// distance of the caustics gather's cells.
    scene_bounds: (Vec3, Vec3),
    timer: GpuTimer,
    rec: Recorder,
    /// The water grid's triangle indices, to check that later frames keep the topology the
    /// index buffer holds.
    water_indices: Vec<u32>,
    /// Whether a frame has run, so `read_back` has something to read.
    frame_ran: bool,
    /// Whether the camera of the last prepared frame was in the water.
    camera_in_water: bool,
    /// Records per texel of the last frame's refracted caustics map (for read-back).
    map_channels: u32,
    /// What `prepare_frame` set up for `record_frame`.
    plan: Option<FramePlan>,
    /// Whether `record_frame` recorded a whole frame that `finish_frame` has not ended.
    recorded: bool,
    /// The last finished frame's GPU span and pass scopes.
    frame_ms: Option<f64>,
    last_times: Vec<PassTime>,
}

/// The per-frame state `prepare_frame` hands to `record_frame`.
struct FramePlan {
    view: LightView,
    basis: CameraBasis,
    basis_half: CameraBasis,
    camera_in_water: bool,
    grid_layout: Option<WaterGridLayout>,
    /// The water grid's upper bounds corner, for the visibility rays' offset.
    water_top: Vec3,
    /// The angle of one full-resolution pixel.
    pixel_angle: f32,
    /// The surface-caustics gather's hash cell: the pixel kernel at the scene's middle, or
    /// the caustics map's texel on the water, whichever is wider.
    caustics_cell: f32,
}

impl FramePlan {
    /// The plan of a frame whose water is `grid`, seen through `camera` at `size` and
    /// `half_size`.
    fn new(
        scene: &Scene,
        camera: &PinholeCamera,
        size: (u32, u32),
        half_size: (u32, u32),
        grid: &water::WaterGrid,
        scene_bounds: (Vec3, Vec3),
        map_size: u32,
    ) -> Result<Self> {
        let (min, max) = grid_bounds(grid)
            .ok_or_else(|| GpuFrameError::Pass("the water grid is empty".to_string()))?;
        let view = LightView::from_bounds(&scene.light, min, max, scene.water.height)
            .map_err(|e| pass_err("light view")(&e))?;
        let basis = camera
            .basis(size.0, size.1)
            .map_err(|e| pass_err("camera")(&e))?;
        let basis_half = camera
            .basis(half_size.0, half_size.1)
            .map_err(|e| pass_err("camera")(&e))?;
        let pixel_angle = 2.0 * basis.tan_half_y / size.1 as f32;
        // The gather's cell: the pixel kernel at the distance of the middle of everything
        // traced, or the caustics map's texel on the water, whichever is wider.
        let (lo, hi) = (scene_bounds.0.min(min), scene_bounds.1.max(max));
        let distance = (0.5 * (lo + hi)).distance(basis.origin);
        let spacing = view.texel_side(map_size, scene.water.height);
        Ok(Self {
            pixel_angle,
            caustics_cell: caustics_gather::cell_size(
                pixel_angle,
                distance,
                spacing,
                MAX_CAUSTICS_CELL,
            ),
            view,
            basis,
            basis_half,
            camera_in_water: point_in_water(grid, &scene.water, basis.origin),
            grid_layout: WaterGridLayout::of(&scene.water, grid),
            water_top: max,
        })
    }
}

/// The G-buffers' camera of a scene camera (y up).
fn pinhole(camera: &caustics_core::scene::Camera) -> PinholeCamera {
    PinholeCamera {
        position: camera.position,
        look_at: camera.look_at,
        up: Vec3::Y,
        fov_y_deg: camera.fov_y_deg,
    }
}

/// The timer scope around the whole frame.
const FRAME_SCOPE: &str = "frame";

impl GpuRenderer {
    /// Makes every pass for `scene` seen through `camera` at `settings`' size.
    pub fn new(
        ctx: Arc<Context>,
        scene: &Scene,
        camera: &caustics_core::scene::Camera,
        settings: &GpuRenderSettings,
    ) -> Result<Self> {
        let (w, h) = (settings.width, settings.height);
        if w < 2 || h < 2 {
            return Err(GpuFrameError::BadSize(w, h));
        }
        let (hw, hh) = (w.div_ceil(2), h.div_ceil(2));
        // The first frame's water, for the traced scene, the layout and the water buffers.
        let grid = water::generate(&scene.water, 0.0);
        let instances = scene_instances(scene, 0.0, &grid);
        let water_instance = (instances.len() - 1) as u32;
        let water_mesh = mesh_indices(&instances)[water_instance as usize];
        let scene_bounds = instances_bounds(&instances);
        let tracer = create_tracer(
            Some(&ctx),
            settings.trace,
            &instances,
            &SceneOptions::deformable([water_mesh]),
        )
        .map_err(|e| pass_err("making the tracer")(&e))?;
        if tracer.backend() == caustics_gpu::TraceBackend::Cpu {
            return Err(GpuFrameError::CpuTracer);
        }
        // The attributes describe every traced instance, as the passes check; the water's
        // entry reads the frame's water buffer (below), for the one-bounce rays of step 3
        // that meet it. The camera rays and sky probes that meet the water read that buffer
        // themselves, and the sun visibility asks only whether anything is hit.
        let mut attributes =
            SceneAttributes::new(&ctx, &instances).map_err(|e| pass_err("scene attributes")(&e))?;
        // The water instance comes after the table, so the G-buffer gives it no albedo.
        let colours: Vec<Vec4> = scene
            .objects
            .iter()
            .flat_map(|o| o.parts.iter().map(|p| p.albedo.extend(0.0)))
            .collect();
        let colours = if colours.is_empty() {
            vec![Vec4::ZERO]
        } else {
            colours
        };
        let colour_buffer = ctx
            .create_buffer_with_data(
                &colours,
                vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
                MemoryLocation::GpuOnly,
                "gpu frame instance colours",
            )
            .map_err(|e| pass_err("instance colours")(&e))?;
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS
            | vk::BufferUsageFlags::TRANSFER_DST;
        let pixels = u64::from(w) * u64::from(h) * 16;
        let volumetric = ctx
            .create_buffer(
                pixels,
                usage,
                MemoryLocation::GpuOnly,
                "gpu frame volumetric",
            )
            .map_err(|e| pass_err("volumetric buffer")(&e))?;
        let volumetric_half = ctx
            .create_buffer(
                u64::from(hw) * u64::from(hh) * 16,
                usage,
                MemoryLocation::GpuOnly,
                "gpu frame half-resolution volumetric",
            )
            .map_err(|e| pass_err("volumetric buffer")(&e))?;
        // The hulls are drawn at half resolution (the seed's), the gather at full.
        let mut beam_settings = BeamSettings::new(hw, hh);
        beam_settings.policy.max_factor = settings.max_tessellation.max(1);
        beam_settings.ignore_compression = settings.breakage == Some(Breakage::IgnoreCompression);
        beam_settings.blend_back_faces = settings.breakage == Some(Breakage::BeamsTwice);
        // The hulls where asked for (or, by default, where the device has their stages), and
        // always over a mesh water surface, which the gather cannot look beams up in.
        let mesh_water = WaterGridLayout::of(&scene.water, &grid).is_none();
        let missing = BeamPass::missing_feature(&ctx);
        let hulls_below = match settings.underwater_beams {
            UnderwaterBeams::Auto => missing.is_none(),
            UnderwaterBeams::Hulls => true,
            UnderwaterBeams::Gather => false,
        } || mesh_water;
        if let (true, Some(missing)) = (hulls_below, missing) {
            return Err(GpuFrameError::Pass(match mesh_water {
                true => format!(
                    "the beams over a mesh water surface are rasterised hulls, which need \
                     {missing}, and this device lacks it; a generated water surface (flat, \
                     waves or ocean) is gathered in compute shaders instead"
                ),
                false => format!(
                    "the beam hulls need {missing}, which this device lacks; \
                     `UnderwaterBeams::Gather` (`--underwater-beams gather`, or `auto`) makes \
                     the volumetrics in compute shaders"
                ),
            }));
        }
        let timer = ctx
            .create_timer("gpu frame timer", 24)
            .map_err(|e| pass_err("timer")(&e))?;
        let rec = ctx.recorder();
        let water = WaterMeshBuffers::upload(&ctx, &grid, "gpu frame water")
            .map_err(|e| pass_err("water buffers")(&e))?;
        // The one-bounce rays that meet the water take its normal from the frame's water.
        attributes
            .use_vertices(&ctx, water_instance, &water.vertices)
            .map_err(|e| pass_err("scene attributes")(&e))?;
        let water_staging = ctx
            .create_buffer(
                water.vertices.size(),
                vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::CpuToGpu,
                "gpu frame water staging",
            )
            .map_err(|e| pass_err("water buffers")(&e))?;
        let hw_pass = |name| GBufferPass::new(&ctx, name, hw, hh);
        let geometry = GeometryStage {
            water,
            water_staging,
            refracted: RefractedMesh::new(&ctx).map_err(|e| pass_err("step 1")(&e))?,
            caustics_map: CausticsMapPass::new(&ctx, settings.caustics_map)
                .map_err(|e| pass_err("step 2")(&e))?,
            gbuffer: GBufferPass::new(&ctx, "full", w, h).map_err(|e| pass_err("G-buffer")(&e))?,
            gbuffer_half: hw_pass("half").map_err(|e| pass_err("G-buffer")(&e))?,
        };
        let sky = scene.environment.lights_scene;
        let lighting = LightingStage {
            beams: match hulls_below {
                true => {
                    Some(BeamPass::new(&ctx, &beam_settings).map_err(|e| pass_err("beams")(&e))?)
                }
                false => None,
            },
            map_trace: CausticsMapTrace::new(&ctx).map_err(|e| pass_err("step 3")(&e))?,
            surface: match settings.surface_caustics {
                SurfaceCaustics::Gather => {
                    // Every record of every map this scene traces: the refracted one, and
                    // the reflected and one-bounce ones when toggled, a record per channel
                    // under dispersion.
                    let ior = scene.water.ior;
                    let channels = if ior.x != ior.y || ior.y != ior.z {
                        3
                    } else {
                        1
                    };
                    let maps =
                        1 + u64::from(scene.render.reflected) + u64::from(scene.render.bounce);
                    let side = u64::from(settings.caustics_map);
                    SurfacePass::Gather(Box::new(
                        CausticsGatherPass::new(&ctx, w, h, maps * channels * side * side)
                            .map_err(|e| pass_err("surface caustics")(&e))?,
                    ))
                }
                SurfaceCaustics::Splat => SurfacePass::Splat(Box::new(
                    SplatPass::new(&ctx, hw, hh).map_err(|e| pass_err("splat")(&e))?,
                )),
            },
            sky_probes: match sky {
                true => Some(
                    GBufferPass::new(&ctx, "sky probes", SKY_PROBES * hw, hh)
                        .map_err(|e| pass_err("sky light")(&e))?,
                ),
                false => None,
            },
            visibility: Visibility::new(&ctx).map_err(|e| pass_err("visibility")(&e))?,
            volumetric_half,
        };
        let image = ImageStage {
            volumetric_upsample: UpsamplePass::new(&ctx, "upsample volumetrics", w, h)
                .map_err(|e| pass_err("upsample")(&e))?,
            surface: match settings.surface_caustics {
                SurfaceCaustics::Splat => Some(HalfLayer {
                    blur: BlurPass::new(&ctx, "denoise surface caustics", hw, hh)
                        .map_err(|e| pass_err("blur")(&e))?,
                    upsample: UpsamplePass::new(&ctx, "upsample", w, h)
                        .map_err(|e| pass_err("upsample")(&e))?,
                }),
                SurfaceCaustics::Gather => None,
            },
            sky: match sky {
                true => Some(HalfLayer {
                    blur: BlurPass::new(&ctx, "denoise sky light", hw, hh)
                        .map_err(|e| pass_err("sky light")(&e))?,
                    upsample: UpsamplePass::new(&ctx, "upsample sky light", w, h)
                        .map_err(|e| pass_err("sky light")(&e))?,
                }),
                false => None,
            },
            volumetric,
            direct: DirectPass::new(&ctx, w, h).map_err(|e| pass_err("direct light")(&e))?,
            combine: CombinePass::new(&ctx, w, h).map_err(|e| pass_err("combine")(&e))?,
        };
        Ok(Self {
            beam_gather: BeamGather::new(
                &ctx,
                &BeamSettings {
                    width: w,
                    height: h,
                    ..beam_settings
                },
            )
            .map_err(|e| pass_err("beams")(&e))?,
            geometry,
            lighting,
            image,
            data: SceneData {
                attributes,
                instance_count: colours.len() as u32,
                colours: colour_buffer,
                water_instance,
            },
            water_mesh: water_mesh as usize,
            hulls_below,
            scene_bounds,
            camera: pinhole(camera),
            scene: Arc::new(scene.clone()),
            settings: *settings,
            tracer,
            timer,
            rec,
            water_indices: grid.indices,
            frame_ran: false,
            camera_in_water: false,
            map_channels: 1,
            plan: None,
            recorded: false,
            frame_ms: None,
            last_times: Vec::new(),
            ctx,
        })
    }

    /// How a camera in the water's volumetrics are made ([`UnderwaterBeams::Auto`]
    /// resolved for the device: `Hulls` or `Gather`).
    pub fn underwater_beams(&self) -> UnderwaterBeams {
        match self.hulls_below {
            true => UnderwaterBeams::Hulls,
            false => UnderwaterBeams::Gather,
        }
    }

    /// What this renderer leaves out of the scene as given, one sentence each, for the
    /// caller to show (empty when nothing).
    pub fn warnings(&self) -> Vec<String> {
        let mut warnings = Vec::new();
        if self.settings.underwater_beams == UnderwaterBeams::Gather && self.hulls_below {
            warnings.push(
                "underwater beams: gather was asked for, but the water surface is a mesh, \
                 which has no grid to look beams up in, so its beams are the hulls"
                    .to_string(),
            );
        }
        if self.scene.render.bounce && !self.hulls_below {
            warnings.push(
                "`[render] bounce`: the one-bounce beams are drawn by the beam hulls, and a \
                 camera in the water's volumetrics are gathered in compute shaders here \
                 (underwater beams: gather), so under water the bounced light lights \
                 surfaces but not the medium"
                    .to_string(),
            );
        }
        warnings
    }

    /// The camera the next [`GpuRenderer::prepare_frame`] renders through: a viewer moves
    /// it between frames. Every pass keeps its buffers; whether the camera is in the water
    /// is decided per frame, so a camera may cross the surface. A camera whose position
    /// and look-at coincide, or that is not finite, or whose field of view is outside (0,
    /// 180) degrees, is an error and leaves the camera as it was.
    pub fn set_camera(&mut self, camera: &caustics_core::scene::Camera) -> Result<()> {
        let pinhole = pinhole(camera);
        // The basis refuses a non-finite camera too (its forward vector is then zero).
        pinhole
            .basis(self.settings.width, self.settings.height)
            .map_err(|e| pass_err("camera")(&e))?;
        self.camera = pinhole;
        Ok(())
    }

    /// The trace backend the passes use (`--trace auto` resolved).
    pub fn trace_backend(&self) -> caustics_gpu::TraceBackend {
        self.tracer.backend()
    }

    /// Renders the frame at time `t` seconds (water and animation) and reads it back.
    pub fn render_frame(&mut self, t: f32) -> Result<FrameImages> {
        self.run_frame(t)?;
        self.read_back()
    }

    /// Records, submits and waits for the frame at time `t` seconds (water and animation),
    /// and returns each pass scope's GPU time; the images stay on the GPU until
    /// [`GpuRenderer::read_back`]. It is [`GpuRenderer::prepare_frame`], then
    /// [`GpuRenderer::record_frame`] into a command buffer of the context, submitted and
    /// waited for, then [`GpuRenderer::finish_frame`].
    pub fn run_frame(&mut self, t: f32) -> Result<Vec<PassTime>> {
        self.prepare_frame(t)?;
        let ctx = self.ctx.clone();
        ctx.submit_and_wait("gpu frame", |cmd| self.record_frame(cmd))
            .map_err(|e| pass_err("submitting the frame")(&e))??;
        self.finish_frame()
    }

    /// The host's part of the frame at time `t` seconds: the water grid of time t is written
    /// into the staging buffer, the traced scene's water refitted and moved objects'
    /// transforms updated (the tracers do that on submissions of their own and wait for
    /// them), and the frame's light view and cameras are set. Call it only when no earlier
    /// frame of this renderer is still running on the GPU (one frame in flight: the passes'
    /// buffers are reused), then [`GpuRenderer::record_frame`].
    pub fn prepare_frame(&mut self, t: f32) -> Result<()> {
        // A frame that fails part-way leaves nothing whole to read back.
        self.frame_ran = false;
        self.plan = None;
        self.recorded = false;
        let ctx = self.ctx.clone();
        let scene = self.scene.clone();
        let scene = &scene;
        let (w, h) = (self.settings.width, self.settings.height);
        // The water's own time offset plus the frame time, as the reference renderer.
        let grid = water::generate(&scene.water, t);
        if grid.indices != self.water_indices {
            return Err(GpuFrameError::Pass(format!(
                "the water grid of time {t} s has other triangles than the one the water \
                 buffers were made for ({} indices, then {})",
                self.water_indices.len(),
                grid.indices.len()
            )));
        }
        ctx.upload_slice(&mut self.geometry.water_staging, &grid.gpu_vertices())
            .map_err(|e| pass_err("water upload")(&e))?;
        let plan = FramePlan::new(
            scene,
            &self.camera,
            (w, h),
            self.geometry.gbuffer_half.size(),
            &grid,
            self.scene_bounds,
            self.geometry.caustics_map.size(),
        )?;
        // The water is deformable in the traced scene: its positions of time t, refitted.
        self.tracer
            .update_mesh_positions(self.water_mesh, &grid.positions)
            .map_err(|e| pass_err("water surface")(&e))?;
        if scene.objects.iter().any(|o| o.animation.is_some()) {
            let transforms: Vec<Affine3A> = scene_instances(scene, t, &grid)
                .iter()
                .map(|i: &InstanceDesc| i.transform)
                .collect();
            self.tracer
                .update_transforms(&transforms)
                .map_err(|e| pass_err("moving objects")(&e))?;
            self.data
                .attributes
                .update_transforms(&ctx, &transforms)
                .map_err(|e| pass_err("moving objects")(&e))?;
        }
        self.camera_in_water = plan.camera_in_water;
        self.plan = Some(plan);
        Ok(())
    }

    /// Whether the camera of the last prepared frame was in the water (decided on the host
    /// from that frame's water grid).
    pub fn camera_in_water(&self) -> bool {
        self.camera_in_water
    }

    /// Records the frame [`GpuRenderer::prepare_frame`] prepared into `cmd`: a command
    /// buffer of this renderer's context in the recording state, outside any rendering, for
    /// the context's queue (graphics and compute). Every pass is recorded in its timer scope
    /// with the barriers between passes that their inputs need; nothing is submitted. The
    /// frame's buffers and images belong to the renderer, so the caller's earlier commands
    /// need no barrier toward it; a later command of the caller that reads the beauty
    /// ([`GpuRenderer::beauty`]) waits for compute-shader writes. After the caller's
    /// submission has completed, [`GpuRenderer::finish_frame`]. On an error the command
    /// buffer holds part of a frame and must not be submitted.
    ///
    /// Three stages record in turn, each owning its passes: the geometry (water upload, step
    /// 1, step 2's draw, the camera G-buffers, step 2's copy), the lighting (a camera in the
    /// water's hulls, step 3, the splat, the gather of a camera above the water, the sky
    /// probes, the light visibility, the hulls' copy) and the image (step 7's denoise and
    /// upsampling, the mirror gather, the direct light and the combine). The order lets the
    /// graphics passes overlap compute work that does not need them: the caustics map is
    /// drawn while the camera G-buffers are traced, and a camera in the water's beam hulls
    /// while the caustics maps are traced, splatted and the sky and light visibility are
    /// traced; each consumer waits at one barrier from the producers' stages to its own
    /// (compute, and ray tracing for the `rt-pipeline` backend; all graphics stages;
    /// transfer).
    pub fn record_frame(&mut self, cmd: vk::CommandBuffer) -> Result<()> {
        let plan = self.plan.take().ok_or_else(|| {
            GpuFrameError::Pass(
                "record_frame without a prepared frame: call prepare_frame(t) first".to_string(),
            )
        })?;
        let scene = self.scene.clone();
        let p = FrameParams::new(
            &scene,
            &self.settings,
            &plan,
            self.geometry.caustics_map.size(),
            self.hulls_below,
        );
        let Self {
            ctx,
            tracer,
            timer,
            rec,
            data,
            geometry,
            lighting,
            image,
            beam_gather,
            map_channels,
            recorded,
            ..
        } = self;
        let data: &SceneData = data;
        let mut f = FrameRecording {
            cmd,
            ctx,
            rec,
            tracer: &**tracer,
            stages: FrameStages::of(tracer.backend()),
            timer,
            scene: &scene,
            p: &p,
            plan: &plan,
            data,
        };
        f.timer.reset(cmd);
        f.begin(FRAME_SCOPE);
        let geo = geometry.record(&mut f)?;
        let beams = beam_inputs(&geo, &scene, &p, data);
        let lit = lighting.record(&mut f, &geo, beams, beam_gather)?;
        *map_channels = lit.map_channels;
        image.record(&mut f, &geo, &lit, beams, beam_gather)?;
        f.end();
        *recorded = true;
        Ok(())
    }

    /// Ends the frame [`GpuRenderer::record_frame`] recorded, once its submission has
    /// completed: the frame can be read back, and each pass scope's GPU time is returned
    /// (the whole frame's is [`GpuRenderer::frame_milliseconds`]).
    pub fn finish_frame(&mut self) -> Result<Vec<PassTime>> {
        if !self.recorded {
            return Err(GpuFrameError::Pass(
                "finish_frame without a recorded frame: call prepare_frame and record_frame, \
                 and submit, first"
                    .to_string(),
            ));
        }
        self.recorded = false;
        let mut times = self.timer.results().map_err(|e| pass_err("timer")(&e))?;
        if times.first().is_none_or(|f| f.name != FRAME_SCOPE) {
            return Err(GpuFrameError::Pass(
                "the frame's timer scopes do not start with the whole frame".to_string(),
            ));
        }
        self.frame_ms = Some(times.remove(0).milliseconds);
        self.last_times = times.clone();
        self.frame_ran = true;
        Ok(times)
    }

    /// GPU milliseconds of the last finished frame, from its first command to its last. The
    /// passes may overlap (see [`GpuRenderer::record_frame`]), so their scopes can add up to
    /// more.
    pub fn frame_milliseconds(&self) -> Option<f64> {
        self.frame_ms.filter(|_| self.frame_ran)
    }

    /// The beauty of the last recorded frame: `vec4 rgb[width * height]` (linear radiance,
    /// row 0 at the top), written by a compute shader; an engine's commands after
    /// [`GpuRenderer::record_frame`] read it after a barrier from compute-shader writes.
    pub fn beauty(&self) -> &Buffer {
        self.image.combine.outputs().image
    }

    /// Reads the last frame [`GpuRenderer::run_frame`] ran back into its layers, with its
    /// pass times.
    pub fn read_back(&self) -> Result<FrameImages> {
        if !self.frame_ran {
            return Err(GpuFrameError::Pass(
                "read_back before any frame ran: call run_frame first".to_string(),
            ));
        }
        let ctx = &self.ctx;
        let (w, h) = (self.settings.width, self.settings.height);
        let read = |b: &Buffer| -> Result<Vec<Vec4>> {
            ctx.read_back(b).map_err(|e| pass_err("read-back")(&e))
        };
        let g = self.geometry.gbuffer.outputs();
        let gw = self
            .geometry
            .gbuffer
            .water_outputs()
            .ok_or_else(|| GpuFrameError::Pass("the G-buffer has no water outputs".into()))?;
        let position_depth = read(g.position_depth)?;
        let normal = read(g.normal)?;
        let albedo = read(g.albedo)?;
        let transmittance = read(gw.transmittance)?;
        let water_hit = read(gw.water_hit)?;
        let mut environment = read(gw.environment)?;
        // The sky light of the main surface belongs to the environment layer, as in the
        // reference (the GPU adds it into the beauty in the direct-light pass).
        if let Some(sky) = &self.image.sky {
            let e_sky = read(sky.upsample.outputs().image)?;
            let visible_surface = read(gw.shade_points)?;
            for (i, env) in environment.iter_mut().enumerate() {
                if visible_surface[i].w > 0.5 {
                    let (t, a) = (transmittance[i].truncate(), albedo[i].truncate());
                    *env += (t * a * e_sky[i].truncate() / PI).extend(0.0);
                }
            }
        }
        let direct = read(self.image.direct.outputs().direct_layer)?;
        let irr = read(self.surface_irradiance()?)?;
        // The surface caustics seen in the water's mirror image, when gathered there: the
        // mirror throughput x albedo / pi times the mirror point's irradiance.
        let mirror_caustics: Vec<Vec3> = match self.lighting.surface {
            SurfacePass::Gather(_) => {
                let (points, reflection) = (read(gw.shade_points)?, read(gw.reflection)?);
                let n = (w * h) as usize;
                (0..n)
                    .map(|i| {
                        if points[n + i].w > 0.5 {
                            reflection[n + i].truncate() * irr[n + i].truncate() / PI
                        } else {
                            Vec3::ZERO
                        }
                    })
                    .collect()
            }
            SurfacePass::Splat(_) => vec![Vec3::ZERO; (w * h) as usize],
        };
        let combined = read(self.image.combine.outputs().image)?;
        let volumetric = read(&self.image.volumetric)?;
        let times = self.last_times.clone();

        let n = (w * h) as usize;
        let to_rgb = |f: &dyn Fn(usize) -> Vec3| -> ImageRgb {
            let mut img = ImageRgb::new(w, h, Vec3::ZERO);
            for (i, p) in img.pixels.iter_mut().enumerate().take(n) {
                *p = f(i);
            }
            img
        };
        let rgb = |v: &[Vec4]| to_rgb(&|i| v[i].truncate());
        Ok(FrameImages {
            beauty: rgb(&combined),
            surface_irradiance: rgb(&irr),
            caustics_gathered: irr.iter().take(n).map(|p| p.w > 0.5).collect(),
            surface_caustics: to_rgb(&|i| {
                transmittance[i].truncate() * (albedo[i].truncate() * irr[i].truncate() / PI)
                    + mirror_caustics[i]
            }),
            volumetric: rgb(&volumetric),
            direct: rgb(&direct),
            environment: rgb(&environment),
            view_transmittance: rgb(&transmittance),
            depth: (0..n)
                .map(|i| {
                    let (p, cam) = (position_depth[i], self.camera.position);
                    if !(p.w.is_finite() && p.w > 0.0) {
                        f32::INFINITY
                    } else if water_hit[n + i].w == 1.0 {
                        let at = water_hit[i].truncate();
                        (at - cam).length() + (p.truncate() - at).length()
                    } else {
                        (p.truncate() - cam).length()
                    }
                })
                .collect(),
            normal: rgb(&normal),
            albedo: rgb(&albedo),
            times,
            frame_milliseconds: self.frame_ms.unwrap_or(0.0),
        })
    }

    /// Reads back one intermediate buffer of the last [`GpuRenderer::render_frame`] (see
    /// [`Intermediate`] for sizes and contents), row 0 first as the buffers store it. The
    /// passes keep their outputs between frames, so this costs nothing unless called.
    pub fn intermediate(&self, which: Intermediate) -> Result<ImageRgb> {
        let ctx = &self.ctx;
        let read = |b: &Buffer| -> Result<Vec<Vec4>> {
            ctx.read_back(b).map_err(|e| pass_err("read-back")(&e))
        };
        let image = |w: u32, h: u32, data: Vec<Vec3>| -> ImageRgb {
            let mut img = ImageRgb::new(w, h, Vec3::ZERO);
            for (p, v) in img.pixels.iter_mut().zip(data) {
                *p = v;
            }
            img
        };
        let (w, h) = (self.settings.width, self.settings.height);
        let (hw, hh) = self.geometry.gbuffer_half.size();
        let rgb = |v: Vec<Vec4>| v.into_iter().map(Vec4::truncate).collect::<Vec<_>>();
        Ok(match which {
            Intermediate::CausticsMap => {
                let map = self.geometry.caustics_map.outputs();
                let n = map.size;
                let valid = read(map.position_buffer)?;
                let normal = read(map.normal_buffer)?;
                let texels = (n * n) as usize;
                let data = (0..texels)
                    .map(|i| {
                        if valid[i].w > 0.5 {
                            normal[i].truncate()
                        } else {
                            Vec3::ZERO
                        }
                    })
                    .collect();
                image(n, n, data)
            }
            Intermediate::RefractedCausticsMap => {
                let n = self.geometry.caustics_map.size();
                let texels = (n * n) as usize;
                let buffer = self.lighting.map_trace.refracted_output().ok_or_else(|| {
                    GpuFrameError::Pass("no frame has been rendered yet".to_string())
                })?;
                let records: Vec<CausticsMapHit> = ctx
                    .read_back(buffer)
                    .map_err(|e| pass_err("read-back")(&e))?;
                let channels = self.map_channels as usize;
                let sigma_t = self.scene.medium.extinction();
                let data = (0..texels)
                    .map(|i| {
                        Vec3::from_array(std::array::from_fn(|c| {
                            let r = &records[i + texels * c.min(channels - 1)];
                            if r.status == Status::Hit as u32 {
                                r.fresnel * (-sigma_t[c] * r.distance).exp()
                            } else {
                                0.0
                            }
                        }))
                    })
                    .collect();
                image(n, n, data)
            }
            Intermediate::SurfaceSplat => image(hw, hh, rgb(read(self.splat_result()?)?)),
            Intermediate::SurfaceGather => match &self.lighting.surface {
                SurfacePass::Gather(pass) => {
                    let mut main = rgb(read(pass.outputs().irradiance)?);
                    main.truncate((w * h) as usize);
                    image(w, h, main)
                }
                SurfacePass::Splat(_) => return Err(not_made(which, "gather")),
            },
            Intermediate::Beams => image(w, h, rgb(read(&self.image.volumetric)?)),
            Intermediate::Denoised => {
                let splat = self.splat_result()?;
                let b = match (&self.image.surface, self.settings.denoise) {
                    (Some(layer), true) => layer.blur.outputs().image,
                    _ => splat,
                };
                image(hw, hh, rgb(read(b)?))
            }
            Intermediate::Final => image(w, h, rgb(read(self.image.combine.outputs().image)?)),
        })
    }

    /// The splat's buffer the frame passes on: its irradiance, or its flux under
    /// [`Breakage::NoFootprint`].
    fn splat_result(&self) -> Result<&Buffer> {
        let SurfacePass::Splat(splat) = &self.lighting.surface else {
            return Err(not_made(Intermediate::SurfaceSplat, "splat"));
        };
        let splat = splat.outputs();
        Ok(if self.settings.breakage == Some(Breakage::NoFootprint) {
            splat.flux
        } else {
            splat.irradiance
        })
    }

    /// The full-resolution surface-caustics irradiance the combine took: the gather's (the
    /// main branch first, then the mirror branch) or the splat's reprojection.
    fn surface_irradiance(&self) -> Result<&Buffer> {
        match (&self.lighting.surface, &self.image.surface) {
            (SurfacePass::Gather(pass), _) => Ok(pass.outputs().irradiance),
            (SurfacePass::Splat(_), Some(layer)) => Ok(layer.upsample.outputs().image),
            (SurfacePass::Splat(_), None) => Err(GpuFrameError::Pass(
                "the splat's surface caustics have no upsample pass".to_string(),
            )),
        }
    }
}

/// The frame's settings that follow from the scene, the render settings and the frame's
/// plan: which way each layer is made, the IORs and media the passes use.
struct FrameParams {
    light: LightDesc,
    texel_flux: TexelFlux,
    sigma_t: Vec3,
    /// The medium the beams scatter in: the scene's (a constant phase when broken).
    beam_medium: Medium,
    /// The splat's flux, not divided by the pixel footprint (a breakage).
    no_footprint: bool,
    /// The water's IOR per channel, which step 3 refracts with.
    ior: Vec3,
    /// caustics-reference's camera paths: channel 0's IOR, or under dispersion the green
    /// channel's, the branch its G-buffer follows.
    camera_ior: f32,
    /// Step 1 and the beams: one refracted mesh per channel under dispersion.
    beam_ior: Vec3,
    denoise: bool,
    beam_camera: BeamCamera,
    /// The straight half view, which the upsamples reproject into.
    low_camera: LowCamera,
    /// Steps 4-6 in compute over a generated grid, and the branch: a camera above the
    /// water's refracted rays, or (`UnderwaterBeams::Gather`) a camera in the water's eye
    /// rays and their mirror branch; `None` draws the hulls along straight eye rays.
    gather: Option<(WaterGridLayout, GatherBranch)>,
    /// With the hulls, a camera in the water over a generated grid also sees the medium in
    /// the water's mirror image, gathered along the reflected rays.
    mirror: Option<WaterGridLayout>,
    /// Step 5's one-bounce beams, with `[render] bounce`, for the hulls only (the gather's
    /// candidate beams come from the water grid, which a beam off the floor does not map
    /// to).
    bounce_beams: bool,
    /// The gathers at half resolution (`GatherResolution::Half`).
    half_gather: bool,
}

impl FrameParams {
    fn new(
        scene: &Scene,
        settings: &GpuRenderSettings,
        plan: &FramePlan,
        map_size: u32,
        hulls_below: bool,
    ) -> Self {
        let breakage = settings.breakage;
        let medium = scene.medium;
        let ior = scene.water.ior;
        let dispersive = ior.x != ior.y || ior.y != ior.z;
        let camera_ior = if dispersive { ior.y } else { ior.x };
        let half = &plan.basis_half;
        let in_water = plan.camera_in_water;
        let no_mirror = breakage == Some(Breakage::NoMirrorVolumetrics);
        let gather = match (plan.grid_layout, in_water) {
            (Some(layout), false) if breakage != Some(Breakage::StraightBeamsAbove) => {
                Some((layout, GatherBranch::Refracted))
            }
            (Some(layout), true) if !hulls_below => Some((
                layout,
                GatherBranch::Underwater {
                    camera: plan.basis,
                    mirror: !no_mirror,
                },
            )),
            _ => None,
        };
        Self {
            light: LightDesc::from_light(&scene.light),
            texel_flux: TexelFlux::from_view(&plan.view, map_size),
            sigma_t: medium.extinction(),
            beam_medium: match breakage {
                Some(Breakage::ConstantPhase) => Medium {
                    phase: PhaseFunction::Isotropic,
                    ..medium
                },
                _ => medium,
            },
            no_footprint: breakage == Some(Breakage::NoFootprint),
            ior,
            camera_ior,
            beam_ior: match breakage {
                Some(Breakage::MonochromeBeams) => Vec3::splat(camera_ior),
                _ => ior,
            },
            denoise: settings.denoise,
            beam_camera: beam_camera(half),
            low_camera: LowCamera {
                origin: half.origin,
                right: half.right,
                up: half.up,
                tan_half_y: half.tan_half_y,
                aspect: half.aspect,
            },
            gather,
            mirror: plan
                .grid_layout
                .filter(|_| in_water && gather.is_none() && !no_mirror),
            bounce_beams: scene.render.bounce
                && gather.is_none()
                && breakage != Some(Breakage::NoBounceBeams),
            half_gather: settings.gather_resolution == GatherResolution::Half,
        }
    }
}

/// What every stage of a frame records with: the command buffer, the tracer, the timer and
/// the barriers between passes, and what the frame renders.
struct FrameRecording<'a> {
    cmd: vk::CommandBuffer,
    ctx: &'a Context,
    rec: &'a Recorder,
    tracer: &'a dyn Tracer,
    stages: FrameStages,
    timer: &'a mut GpuTimer,
    /// What the frame renders: the scene, its choices and plan, the traced scene's data.
    scene: &'a Scene,
    p: &'a FrameParams,
    plan: &'a FramePlan,
    data: &'a SceneData,
}

impl FrameRecording<'_> {
    /// A barrier from the writes of the `src` stages to the `dst` stages ([`stage_barrier`]).
    fn handoff(&self, src: vk::PipelineStageFlags, dst: vk::PipelineStageFlags) {
        stage_barrier(self.rec, self.cmd, src, dst);
    }

    fn begin(&mut self, scope: &str) {
        self.timer.begin(self.cmd, scope);
    }

    fn end(&mut self) {
        self.timer.end(self.cmd);
    }
}

/// The traced scene's per-instance data, which every stage reads.
struct SceneData {
    attributes: SceneAttributes,
    /// Albedo per object part (instance), for the G-buffers and the one-bounce light.
    colours: Buffer,
    instance_count: u32,
    /// The water surface's instance index in the traced scene (after the objects).
    water_instance: u32,
}

/// The frame's first stage: the water upload, step 1, step 2's draw, the camera G-buffers
/// and step 2's copy, whose outputs the later stages read.
struct GeometryStage {
    /// The water mesh, made once and re-filled every frame from `water_staging`.
    water: WaterMeshBuffers,
    /// Host-visible copy of the water vertices, written by the host each frame and copied
    /// into `water.vertices` at the start of the frame's command buffer.
    water_staging: Buffer,
    refracted: RefractedMesh,
    caustics_map: CausticsMapPass,
    /// The full-resolution view through the water.
    gbuffer: GBufferPass,
    /// The straight half-resolution view of the objects.
    gbuffer_half: GBufferPass,
}

/// What the geometry stage recorded.
struct Geometry<'a> {
    mesh: &'a WaterMeshBuffers,
    refracted: RefractedMeshOutputs<'a>,
    map: CausticsMapOutputs<'a>,
    half: GBufferOutputs<'a>,
    full: GBufferOutputs<'a>,
    water: GBufferWaterOutputs<'a>,
}

impl GeometryStage {
    fn record<'a>(&'a mut self, f: &mut FrameRecording<'_>) -> Result<Geometry<'a>> {
        let (scene, p, plan, data) = (f.scene, f.p, f.plan, f.data);
        let Self {
            water,
            water_staging,
            refracted,
            caustics_map,
            gbuffer,
            gbuffer_half,
        } = self;
        let mesh: &WaterMeshBuffers = water;
        let (cmd, trace) = (f.cmd, f.stages.trace);
        let (graphics, transfer) = (FrameStages::GRAPHICS, FrameStages::TRANSFER);
        f.begin("upload water");
        let region = vk::BufferCopy::default().size(water_staging.size());
        // SAFETY: both buffers live in the renderer; the previous frame that read the vertex
        // buffer has completed (one frame in flight), and the host wrote the staging buffer
        // in `prepare_frame`, before the submission.
        unsafe {
            f.ctx
                .device()
                .cmd_copy_buffer(cmd, water_staging.raw(), mesh.vertices.raw(), &[region])
        };
        f.handoff(transfer, trace | graphics);
        f.end();
        // Step 1.
        f.begin("trace refracted water mesh");
        let refr = refracted
            .record(
                cmd,
                f.tracer,
                &RefractedMeshInputs {
                    vertices: &mesh.vertices,
                    indices: &mesh.indices,
                    vertex_count: mesh.vertex_count,
                    triangle_count: mesh.index_count / 3,
                    params: RefractedMeshParams {
                        light: p.light,
                        ior: p.beam_ior,
                        mask: MASK_OBJECTS,
                        shadow_culling: true,
                        // The one-bounce beams' rays, which the hulls of a camera in the
                        // water draw; they stop at the water surface (mask 1) seen from below
                        // as at the objects.
                        bounce: p.bounce_beams.then_some(BounceParams { mask: MASK_ALL }),
                    },
                    attributes: Some(&data.attributes),
                },
            )
            .map_err(|e| pass_err("step 1")(&e))?;
        f.end();
        // Step 2, drawn while the G-buffers below are traced: nothing waits for the draw
        // until its copy into buffers after them.
        f.begin("caustics map");
        caustics_map
            .record_draw(
                cmd,
                &CausticsMapInputs {
                    vertices: &mesh.vertices,
                    indices: &mesh.indices,
                    index_count: mesh.index_count,
                    view: &plan.view,
                },
            )
            .map_err(|e| pass_err("step 2")(&e))?;
        f.end();
        // The camera G-buffers serve the splat, the beams, the denoise and the combine: the
        // half one is the straight view of the objects the splat projects into, the full one
        // sees through the water and gathers the caustics from it by reprojection.
        f.begin("camera g-buffers");
        let water_view = water_view(mesh, scene, p, plan, data);
        gbuffer
            .record_through_water(cmd, f.tracer, &g_inputs(data, plan.basis), &water_view)
            .map_err(|e| pass_err("G-buffer")(&e))?;
        let half = gbuffer_half
            .record(cmd, f.tracer, &g_inputs(data, plan.basis_half))
            .map_err(|e| pass_err("G-buffer")(&e))?;
        f.end();
        f.begin("caustics map copy");
        let map = caustics_map
            .record_resolve(cmd)
            .map_err(|e| pass_err("step 2")(&e))?;
        f.end();
        // The caustics map, step 1's refracted mesh and the G-buffers, for everything after.
        f.handoff(trace | graphics, trace | graphics);
        let gbuffer: &GBufferPass = gbuffer;
        // The through-water G-buffer's extra outputs, for the gather, the visibility, the
        // direct light and the combine.
        let water = gbuffer
            .water_outputs()
            .ok_or_else(|| GpuFrameError::Pass("the G-buffer has no water outputs".into()))?;
        Ok(Geometry {
            mesh,
            refracted: refr,
            map,
            half,
            full: gbuffer.outputs(),
            water,
        })
    }
}

/// The second stage, the light's paths: a camera in the water's hulls (drawn first, copied
/// last, so that the compute passes between overlap them), step 3, the surface splat, the
/// gather of a camera above the water, the sky probes and the light visibility. The gather
/// (`BeamGather`) is the frame's, since the image stage's mirror gather uses it too.
struct LightingStage {
    /// The hulls, on devices with their stages unless the gather is chosen.
    beams: Option<BeamPass>,
    map_trace: CausticsMapTrace,
    /// The surface caustics: the world-space gather, or the splat into the straight view.
    surface: SurfacePass,
    /// The sky-light probes, when the sky lights the scene (`environment.lights_scene`).
    sky_probes: Option<GBufferPass>,
    visibility: Visibility,
    /// The half-resolution hulls of a camera in the water, copied out of their target.
    volumetric_half: Buffer,
}

/// How the lighting stage makes the surface caustics ([`SurfaceCaustics`]).
enum SurfacePass {
    Gather(Box<CausticsGatherPass>),
    Splat(Box<SplatPass>),
}

/// The surface caustics the lighting stage recorded.
#[derive(Clone, Copy)]
enum SurfaceLight<'a> {
    /// Gathered at full resolution: `2 * width * height` `vec4` irradiance, the main branch's
    /// then the mirror branch's.
    Gathered(&'a Buffer),
    /// Splatted into the straight half view (irradiance, or flux when broken), for step 7.
    Splatted(&'a Buffer),
}

/// What the lighting stage recorded: the half-resolution layers step 7 denoises, and the
/// light's visibility from the full view's points.
struct Lighting<'a> {
    surface: SurfaceLight<'a>,
    /// The sky probes' irradiance.
    sky: Option<&'a Buffer>,
    visible: &'a Buffer,
    /// The hulls, when drawn.
    hulls: Option<&'a Buffer>,
    /// Records per texel of the refracted caustics map.
    map_channels: u32,
}

impl LightingStage {
    fn record<'a>(
        &'a mut self,
        f: &mut FrameRecording<'_>,
        geo: &Geometry<'_>,
        beams: BeamInputs<'_>,
        gather: &mut BeamGather,
    ) -> Result<Lighting<'a>> {
        let (scene, p, plan, data) = (f.scene, f.p, f.plan, f.data);
        let Self {
            beams: hull_pass,
            map_trace,
            surface,
            sky_probes,
            visibility,
            volumetric_half,
        } = self;
        let volumetric_half: &Buffer = volumetric_half;
        let (cmd, trace) = (f.cmd, f.stages.trace);
        // Steps 4-6 for a camera in the water: the hulls along straight eye rays, at half
        // resolution, copied into a buffer for the denoise; the compute passes after them
        // do not wait for them.
        let mut hull_pass = match p.gather {
            Some(_) => None,
            None => Some(hull_pass.as_mut().ok_or_else(|| {
                GpuFrameError::Pass(
                    "the frame needs the beam hulls, which this renderer was made without"
                        .to_string(),
                )
            })?),
        };
        if let Some(hull_pass) = hull_pass.as_deref_mut() {
            f.begin("beams");
            hull_pass
                .record_draw(cmd, &beams)
                .map_err(|e| pass_err("beams")(&e))?;
            f.end();
        }
        // Step 3.
        f.begin("trace caustics maps");
        let maps = map_trace
            .record(
                cmd,
                f.tracer,
                &caustics_trace::workloads::CausticsMapInputs {
                    positions: geo.map.position_buffer,
                    normals: geo.map.normal_buffer,
                    attributes: &data.attributes,
                    params: CausticsMapParams {
                        width: geo.map.size,
                        height: geo.map.size,
                        light: p.light,
                        ior: p.ior,
                        mask: MASK_OBJECTS,
                        // One ray per channel under dispersion, and no light from water that
                        // geometry above it shadows (the pool walls), as the reference
                        // renderer's photons see it.
                        flags: CausticsMapFlags {
                            dispersion: true,
                            shadow_culling: true,
                            one_bounce: scene.render.bounce,
                            reflected: scene.render.reflected,
                        },
                        // Bounces that rise to the surface leave the water there.
                        water: Some(WaterCrossing {
                            instance: data.water_instance,
                            mask: MASK_WATER,
                        }),
                    },
                },
            )
            .map_err(|e| pass_err("step 3")(&e))?;
        f.end();
        f.handoff(trace, trace);
        let map_channels = maps.channels;
        let surface = match surface {
            SurfacePass::Gather(pass) => {
                f.begin("gather surface caustics");
                let out = pass
                    .record(
                        cmd,
                        &CausticsGatherInputs {
                            maps: &splat_maps(&maps, p.texel_flux, data),
                            origins: geo.map.position_buffer,
                            sigma_t: p.sigma_t,
                            points: geo.water.shade_points,
                            main_normals: geo.full.normal,
                            mirror_normals: geo.water.reflection,
                            water_hit: geo.water.water_hit,
                            camera: plan.basis.origin,
                            pixel_angle: plan.pixel_angle,
                            cell: plan.caustics_cell,
                            unnormalised: p.no_footprint,
                        },
                    )
                    .map_err(|e| pass_err("surface caustics")(&e))?;
                f.end();
                SurfaceLight::Gathered(out.irradiance)
            }
            SurfacePass::Splat(splat) => {
                f.begin("surface splat");
                let splatted = splat
                    .record(
                        cmd,
                        &SplatInputs {
                            gbuffer: geo.half,
                            camera: plan.basis_half,
                            maps: &splat_maps(&maps, p.texel_flux, data),
                            sigma_t: p.sigma_t,
                            accept: SPLAT_ACCEPT,
                        },
                    )
                    .map_err(|e| pass_err("splat")(&e))?;
                f.end();
                SurfaceLight::Splatted(if p.no_footprint {
                    splatted.flux
                } else {
                    splatted.irradiance
                })
            }
        };
        // Steps 4-6 in compute: a camera above the water's refracted rays, or a camera in the
        // water's eye rays and their mirror branch (step 1 and the G-buffer are visible since
        // the geometry's handoff).
        if let Some((layout, branch)) = p.gather {
            f.begin("beams");
            gather
                .record(
                    cmd,
                    &BeamGatherInputs {
                        beams,
                        grid: layout,
                        branch,
                        water_hit: geo.water.water_hit,
                        position_depth: match branch {
                            GatherBranch::Refracted => geo.full.position_depth,
                            _ => geo.water.shade_points,
                        },
                        add_to: None,
                        camera_ior: p.beam_ior,
                        light_ior: p.beam_ior,
                        half_resolution: p.half_gather,
                    },
                )
                .map_err(|e| pass_err("beams")(&e))?;
            f.end();
        }
        // Sky light on diffuse surfaces (the reference's `lights_scene`): probes from the
        // straight half view's surfaces, denoised there and gathered as the caustics are.
        let sky = match sky_probes {
            None => None,
            Some(sky_probes) => {
                f.begin("sky light");
                let probes = SkyProbes {
                    position_depth: geo.half.position_depth,
                    normal: geo.half.normal,
                    width: geo.half.width,
                    height: geo.half.height,
                    per_pixel: SKY_PROBES,
                    seed: scene.render.seed as u32,
                };
                let water_view = water_view(geo.mesh, scene, p, plan, data);
                let irradiance = sky_probes
                    .record_sky_probes(
                        cmd,
                        f.tracer,
                        &g_inputs(data, plan.basis_half),
                        &water_view,
                        &probes,
                    )
                    .map_err(|e| pass_err("sky light")(&e))?;
                f.end();
                Some(irradiance)
            }
        };
        f.begin("light visibility");
        let visible = visibility
            .record(
                cmd,
                f.tracer,
                &VisibilityInputs {
                    points: geo.water.shade_points,
                    targets: None,
                    count: 2 * geo.full.width * geo.full.height,
                    toward: Toward::light(&p.light),
                    offset: secondary_ray_offset(scene.water.height * Vec3::Y + plan.water_top),
                    mask: MASK_ALL,
                },
            )
            .map_err(|e| pass_err("visibility")(&e))?;
        f.end();
        // The hulls, drawn while the compute passes above ran, into a buffer for the
        // denoise: the first command since the draw that waits for it.
        let hulls = match hull_pass {
            None => None,
            Some(hull_pass) => {
                f.begin("beams copy");
                copy_hulls(f.rec, cmd, hull_pass, volumetric_half)
                    .map_err(|e| pass_err("beams")(&e))?;
                f.end();
                Some(volumetric_half)
            }
        };
        Ok(Lighting {
            surface,
            sky,
            visible,
            hulls,
            map_channels,
        })
    }
}

/// The third stage, step 7 and the image: every half-resolution layer blurred, then
/// upsampled to full size; a camera in the water's mirror gather; the direct light and the
/// combine.
struct ImageStage {
    volumetric_upsample: UpsamplePass,
    /// The splatted surface caustics' denoise and upsample (`SurfaceCaustics::Splat` only).
    surface: Option<HalfLayer>,
    /// The sky light's denoise and upsample, when the sky lights the scene.
    sky: Option<HalfLayer>,
    /// The full-resolution volumetrics (gathered, or the hulls upsampled) in the denoise
    /// passes' buffer layout.
    volumetric: Buffer,
    direct: DirectPass,
    combine: CombinePass,
}

/// The denoise and upsample of a layer made at half resolution in the straight view.
struct HalfLayer {
    blur: BlurPass,
    upsample: UpsamplePass,
}

impl ImageStage {
    fn record(
        &mut self,
        f: &mut FrameRecording<'_>,
        geo: &Geometry<'_>,
        lit: &Lighting<'_>,
        beams: BeamInputs<'_>,
        gather: &mut BeamGather,
    ) -> Result<()> {
        let (scene, p) = (f.scene, f.p);
        let Self {
            volumetric_upsample,
            surface,
            sky,
            volumetric,
            direct,
            combine,
        } = self;
        let (cmd, trace, transfer) = (f.cmd, f.stages.trace, FrameStages::TRANSFER);
        // The splat, gather, sky probes, visibility and the hulls' copy are done here.
        f.handoff(trace | transfer, trace | transfer);
        let half_guide = guide(&geo.half);
        let full_guide = guide(&geo.full);
        // The half-resolution hulls are exact per pixel (each beam's in-scattering is
        // integrated in closed form along the eye ray): nothing to denoise.
        let volumetric_low = lit.hulls;
        let surface_low = match (lit.surface, surface) {
            (SurfaceLight::Splatted(splatted), Some(HalfLayer { blur, upsample })) => {
                let low = blur_if(
                    p.denoise.then_some(blur),
                    cmd,
                    splatted,
                    half_guide,
                    (Filter::FixedReach, BLUR_ITERATIONS),
                    f.timer,
                )
                .map_err(|e| pass_err("denoise")(&e))?;
                Some((low, upsample))
            }
            _ => None,
        };
        let (sky_low, sky_up) = match (sky, lit.sky) {
            (Some(HalfLayer { blur, upsample }), Some(irradiance)) => {
                // Four probes a pixel: noisy, and filtered by their own variance.
                let low = blur_if(
                    p.denoise.then_some(blur),
                    cmd,
                    irradiance,
                    half_guide,
                    (Filter::VarianceGuided, SKY_BLUR_ITERATIONS),
                    f.timer,
                )
                .map_err(|e| pass_err("sky light")(&e))?;
                (Some(low), Some(upsample))
            }
            _ => (None, None),
        };
        f.handoff(trace, trace);
        let up_params = UpsampleParams::default();
        let upsample_inputs = |low| UpsampleInputs {
            low,
            low_guide: half_guide,
            high_guide: full_guide,
            params: &up_params,
        };
        let volumetric_up = match volumetric_low {
            None => None,
            Some(low) => Some(
                volumetric_upsample
                    .record_timed(cmd, &upsample_inputs(low), f.timer)
                    .map_err(|e| pass_err("upsample volumetrics")(&e))?
                    .image,
            ),
        };
        // The full-resolution surface caustics: gathered there, or the splat reprojected.
        let (surface_irradiance, mirror_caustics) = match (lit.surface, surface_low) {
            (SurfaceLight::Gathered(irradiance), _) => (irradiance, Some(irradiance)),
            (_, Some((low, upsample))) => (
                upsample
                    .record_reprojected(cmd, &upsample_inputs(low), &p.low_camera, f.timer)
                    .map_err(|e| pass_err("upsample")(&e))?
                    .image,
                None,
            ),
            (_, None) => {
                return Err(GpuFrameError::Pass(
                    "the frame made no surface caustics".to_string(),
                ));
            }
        };
        let sky_irradiance = match (sky_up, sky_low) {
            (Some(upsample), Some(low)) => Some(
                upsample
                    .record_reprojected(cmd, &upsample_inputs(low), &p.low_camera, f.timer)
                    .map_err(|e| pass_err("sky light")(&e))?
                    .image,
            ),
            _ => None,
        };
        // A camera in the water over a generated grid also sees the medium in the water's
        // mirror image: gathered along the reflected rays and added to the upsampled hulls.
        let mirror_gathered = match (volumetric_up, p.mirror) {
            (Some(up), Some(layout)) => {
                f.handoff(trace, trace);
                f.begin("mirror beams");
                gather
                    .record(
                        cmd,
                        &BeamGatherInputs {
                            beams,
                            grid: layout,
                            branch: GatherBranch::Mirror,
                            water_hit: geo.water.water_hit,
                            position_depth: geo.water.shade_points,
                            add_to: Some(up),
                            camera_ior: p.beam_ior,
                            light_ior: p.beam_ior,
                            half_resolution: p.half_gather,
                        },
                    )
                    .map_err(|e| pass_err("mirror beams")(&e))?;
                f.end();
                true
            }
            _ => false,
        };
        // The full-resolution volumetrics (gathered, or the hulls upsampled) into the buffer
        // the direct-light pass and the read-back take.
        f.handoff(trace, transfer);
        let volumetric_full = if p.gather.is_some() || mirror_gathered {
            gather.outputs().radiance
        } else {
            volumetric_up.ok_or_else(|| {
                GpuFrameError::Pass("the frame made no volumetric layer".to_string())
            })?
        };
        let region = vk::BufferCopy::default().size(volumetric.size());
        // SAFETY: both buffers live in the renderer and hold `width * height` vec4s; the
        // handoffs around order the copy after their writer and before their readers.
        unsafe {
            f.ctx
                .device()
                .cmd_copy_buffer(cmd, volumetric_full.raw(), volumetric.raw(), &[region])
        };
        f.handoff(trace | transfer, trace);
        f.begin("direct light");
        let lit_layers = direct
            .record(
                cmd,
                &DirectInputs {
                    gbuffer: geo.full,
                    water: geo.water,
                    visible: lit.visible,
                    volumetric,
                    sky_irradiance,
                    mirror_caustics,
                    light: scene.light,
                },
            )
            .map_err(|e| pass_err("direct light")(&e))?;
        f.end();
        f.handoff(trace, trace);
        combine
            .record_timed(
                cmd,
                &CombinePassInputs {
                    direct: lit_layers.direct,
                    albedo: geo.full.albedo,
                    caustics_irradiance: surface_irradiance,
                    view_transmittance: Some(geo.water.transmittance),
                    volumetric: lit_layers.additive,
                },
                f.timer,
            )
            .map_err(|e| pass_err("combine")(&e))?;
        Ok(())
    }
}

/// Steps 4-6's inputs, for the hulls and both gathers: step 1's refracted (and one-bounce)
/// mesh over the frame's water, and the straight half view, whose surfaces end the hulls'
/// rays.
fn beam_inputs<'a>(
    geo: &Geometry<'a>,
    scene: &Scene,
    p: &'a FrameParams,
    data: &'a SceneData,
) -> BeamInputs<'a> {
    let (mesh, refr) = (geo.mesh, &geo.refracted);
    BeamInputs {
        water: &mesh.vertices,
        indices: &mesh.indices,
        vertex_count: mesh.vertex_count,
        triangle_count: mesh.index_count / 3,
        refracted_positions: refr.positions,
        refracted_vertices: refr.vertices,
        ratios: refr.ratios,
        channels: refr.channels,
        light: scene.light,
        medium: &p.beam_medium,
        camera: p.beam_camera,
        occluders: Some(geo.half.position_depth),
        bounce: refr.bounce.map(|b| BounceBeams {
            positions: b.positions,
            vertices: b.vertices,
            ratios: b.ratios,
            albedo: &data.colours,
            albedo_count: data.instance_count,
        }),
    }
}

/// Every traced caustics map with its light path's weights, for the splat.
fn splat_maps<'a>(
    maps: &caustics_trace::workloads::CausticsMapOutputs<'a>,
    texel_flux: TexelFlux,
    data: &'a SceneData,
) -> Vec<SplatMap<'a>> {
    let map = |records, path| SplatMap {
        records,
        texels: maps.texels,
        channels: maps.channels,
        texel_flux,
        path,
    };
    let mut all = vec![map(maps.refracted, SplatPath::Refracted)];
    if let Some(reflected) = maps.reflected {
        all.push(map(reflected, SplatPath::Reflected));
    }
    if let Some(bounce) = maps.one_bounce {
        all.push(map(
            bounce,
            SplatPath::Bounce {
                parents: maps.refracted,
                albedo: &data.colours,
                albedo_count: data.instance_count,
            },
        ));
    }
    all
}

/// The water as the camera rays and sky probes meet it: the frame's mesh, the camera rays'
/// IOR, and which side of it the camera is on.
fn water_view<'a>(
    mesh: &'a WaterMeshBuffers,
    scene: &Scene,
    p: &FrameParams,
    plan: &FramePlan,
    data: &SceneData,
) -> GBufferWater<'a> {
    let half_size = scene.water.size * 0.5;
    GBufferWater {
        vertices: &mesh.vertices,
        indices: &mesh.indices,
        triangle_count: mesh.index_count / 3,
        instance: data.water_instance,
        primary_mask: MASK_ALL,
        ior: p.camera_ior,
        camera_in_water: plan.camera_in_water,
        sigma_t: p.sigma_t,
        rect_min: scene.water.center - half_size,
        rect_max: scene.water.center + half_size,
        environment: scene.environment,
    }
}

/// The G-buffers' view of the objects (mask 2) through `camera`.
fn g_inputs(data: &SceneData, camera: CameraBasis) -> GBufferInputs<'_> {
    GBufferInputs {
        camera,
        attributes: &data.attributes,
        colours: &data.colours,
        colour_count: data.instance_count,
        mask: MASK_OBJECTS,
    }
}

/// The traced scene at time `t`: the objects (mask [`MASK_OBJECTS`]) and then the water
/// surface of `grid` (mask [`MASK_WATER`], world space), its last instance.
fn scene_instances(scene: &Scene, t: f32, grid: &water::WaterGrid) -> Vec<InstanceDesc> {
    let mut instances = object_instances(scene, t, MASK_OBJECTS);
    instances.push(InstanceDesc {
        mesh: Arc::new(Mesh {
            name: "water surface".to_string(),
            positions: grid.positions.clone(),
            normals: grid.normals.clone(),
            indices: grid.indices.clone(),
        }),
        transform: Affine3A::IDENTITY,
        mask: MASK_WATER,
    });
    instances
}

/// The error of an intermediate that this renderer's [`SurfaceCaustics`] does not make.
fn not_made(which: Intermediate, needs: &str) -> GpuFrameError {
    GpuFrameError::Pass(format!(
        "the {} intermediate exists only with the surface caustics made by the {needs} \
         (`SurfaceCaustics::{}`)",
        which.name(),
        if needs == "gather" { "Gather" } else { "Splat" }
    ))
}

/// The world bounds of `instances` (each mesh's box, transformed); a point at the origin
/// when there are none.
fn instances_bounds(instances: &[InstanceDesc]) -> (Vec3, Vec3) {
    let mut lo = Vec3::splat(f32::INFINITY);
    let mut hi = Vec3::splat(f32::NEG_INFINITY);
    for inst in instances {
        if inst.mesh.positions.is_empty() {
            continue;
        }
        let (a, b) = inst.mesh.bounds();
        for k in 0..8 {
            let corner = Vec3::new(
                if k & 1 == 0 { a.x } else { b.x },
                if k & 2 == 0 { a.y } else { b.y },
                if k & 4 == 0 { a.z } else { b.z },
            );
            let w = inst.transform.transform_point3(corner);
            lo = lo.min(w);
            hi = hi.max(w);
        }
    }
    if lo.is_finite() && hi.is_finite() {
        (lo, hi)
    } else {
        (Vec3::ZERO, Vec3::ZERO)
    }
}

/// True when `p` is in the water body, as caustics-reference's `FrameScene::in_water`
/// decides: inside the water rectangle and below the surface straight above it (the first
/// water triangle over `p` in xz, found by a scan: once per frame, for the camera).
fn point_in_water(grid: &water::WaterGrid, desc: &caustics_core::scene::Water, p: Vec3) -> bool {
    let half = desc.size * 0.5;
    let (lo, hi) = (desc.center - half, desc.center + half);
    let q = Vec2::new(p.x, p.z);
    if q.x < lo.x || q.x > hi.x || q.y < lo.y || q.y > hi.y {
        return false;
    }
    let mut above = f32::INFINITY;
    for t in 0..grid.triangle_count() {
        let [a, b, c] = grid.triangle(t);
        let (a2, b2, c2) = (
            Vec2::new(a.x, a.z),
            Vec2::new(b.x, b.z),
            Vec2::new(c.x, c.z),
        );
        let cross = |u: Vec2, v: Vec2| u.x * v.y - u.y * v.x;
        let area = cross(b2 - a2, c2 - a2);
        if area.abs() < 1e-12 {
            continue;
        }
        let u = cross(q - a2, c2 - a2) / area;
        let v = cross(b2 - a2, q - a2) / area;
        if u < 0.0 || v < 0.0 || u + v > 1.0 {
            continue;
        }
        let y = a.y + u * (b.y - a.y) + v * (c.y - a.y);
        if y >= p.y {
            above = above.min(y);
        }
    }
    above.is_finite()
}

/// How a signal is denoised.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Filter {
    /// The seed's: a fixed world reach (`BlurParams::default`), whatever the signal's noise.
    FixedReach,
    /// As much as the signal's own variance (in each pixel's `w`) calls for
    /// (`caustics_denoise::variance_guided_blur`), without a world reach.
    VarianceGuided,
}

/// `image` after `iterations` à-trous passes of `blur` (timed under the pass's name) on
/// `guide` as `filter` says, or `image` itself when there is no blur (denoise off).
fn blur_if<'a>(
    blur: Option<&'a mut BlurPass>,
    cmd: vk::CommandBuffer,
    image: &'a Buffer,
    guide: GuideView<'a>,
    (filter, iterations): (Filter, u32),
    timer: &mut GpuTimer,
) -> std::result::Result<&'a Buffer, caustics_denoise::gpu::GpuDenoiseError> {
    let Some(blur) = blur else {
        return Ok(image);
    };
    let params = match filter {
        Filter::FixedReach => BlurParams::default(),
        Filter::VarianceGuided => BlurParams {
            sigma_position: f32::INFINITY,
            ..BlurParams::default()
        },
    };
    let inputs = BlurInputs {
        image,
        guide,
        params: &params,
        iterations,
    };
    Ok(match filter {
        Filter::FixedReach => blur.record_timed(cmd, &inputs, timer)?.image,
        Filter::VarianceGuided => blur.record_guided_timed(cmd, &inputs, timer)?.image,
    })
}

/// The denoise passes' view of a G-buffer.
fn guide<'a>(g: &GBufferOutputs<'a>) -> GuideView<'a> {
    GuideView {
        width: g.width,
        height: g.height,
        position_depth: g.position_depth,
        normal: g.normal,
    }
}

/// The pipeline stages the frame's passes run in, for the barriers between them.
struct FrameStages {
    /// The compute passes and trace workloads: compute shaders, and the ray-tracing stage
    /// when the tracer is the `rt-pipeline` backend.
    trace: vk::PipelineStageFlags,
}

impl FrameStages {
    /// The rasterising passes (caustics map, beam hulls).
    const GRAPHICS: vk::PipelineStageFlags = vk::PipelineStageFlags::ALL_GRAPHICS;
    /// Buffer copies.
    const TRANSFER: vk::PipelineStageFlags = vk::PipelineStageFlags::TRANSFER;

    fn of(backend: caustics_gpu::TraceBackend) -> Self {
        let mut trace = vk::PipelineStageFlags::COMPUTE_SHADER;
        if backend == caustics_gpu::TraceBackend::RtPipeline {
            trace |= vk::PipelineStageFlags::RAY_TRACING_SHADER_KHR;
        }
        Self { trace }
    }
}

/// The hulls' target (drawn by [`BeamPass::record_draw`]) copied into `half`, both then
/// readable by shaders (the target where the next draw expects it).
fn copy_hulls(
    rec: &Recorder,
    cmd: vk::CommandBuffer,
    beams: &mut BeamPass,
    half: &Buffer,
) -> std::result::Result<(), caustics_raster::BeamError> {
    let radiance = beams.finish(cmd, Access::TransferRead)?.radiance;
    rec.barrier(
        cmd,
        &[],
        &[BufferBarrier::new(
            half,
            Access::ShaderRead,
            Access::TransferWrite,
        )],
    )?;
    rec.copy_image_to_buffer(cmd, radiance, half, 0)?;
    rec.barrier(
        cmd,
        &[ImageBarrier::new(
            radiance,
            Access::TransferRead,
            Access::ShaderRead,
        )],
        &[BufferBarrier::new(
            half,
            Access::TransferWrite,
            Access::ShaderRead,
        )],
    )?;
    Ok(())
}

/// A global memory barrier from the writes of the `src` stages to the reads and writes of
/// the `dst` stages: later passes of those stages see earlier passes' outputs, and later
/// passes of other stages do not wait.
fn stage_barrier(
    rec: &Recorder,
    cmd: vk::CommandBuffer,
    src: vk::PipelineStageFlags,
    dst: vk::PipelineStageFlags,
) {
    use vk::AccessFlags as A;
    use vk::PipelineStageFlags as S;
    let shaders = S::COMPUTE_SHADER | S::RAY_TRACING_SHADER_KHR | S::ALL_GRAPHICS;
    let mut writes = A::empty();
    let mut reads = A::empty();
    if src.intersects(S::TRANSFER) {
        writes |= A::TRANSFER_WRITE;
    }
    if src.intersects(shaders) {
        writes |= A::SHADER_WRITE;
    }
    if src.intersects(S::ALL_GRAPHICS) {
        writes |= A::COLOR_ATTACHMENT_WRITE | A::DEPTH_STENCIL_ATTACHMENT_WRITE;
    }
    if dst.intersects(S::TRANSFER) {
        reads |= A::TRANSFER_READ | A::TRANSFER_WRITE;
    }
    if dst.intersects(shaders) {
        reads |= A::SHADER_READ | A::SHADER_WRITE;
    }
    if dst.intersects(S::ALL_GRAPHICS) {
        reads |= A::VERTEX_ATTRIBUTE_READ
            | A::INDEX_READ
            | A::UNIFORM_READ
            | A::COLOR_ATTACHMENT_READ
            | A::COLOR_ATTACHMENT_WRITE
            | A::DEPTH_STENCIL_ATTACHMENT_READ
            | A::DEPTH_STENCIL_ATTACHMENT_WRITE;
    }
    let barrier = vk::MemoryBarrier::default()
        .src_access_mask(writes)
        .dst_access_mask(reads);
    // SAFETY: `cmd` is recording on this device, outside a rendering; the stages exist on
    // it (ray tracing only with the rt-pipeline backend, whose device enabled it).
    unsafe {
        rec.device().cmd_pipeline_barrier(
            cmd,
            src,
            dst,
            vk::DependencyFlags::empty(),
            &[barrier],
            &[],
            &[],
        );
    }
}

/// The beam pass's camera: a Vulkan perspective of the G-buffer's pinhole (depth 0..1,
/// pixel row 0 at NDC y = -1 looking along the basis' `up`, as `CameraBasis::pixel_direction`).
fn beam_camera(b: &CameraBasis) -> BeamCamera {
    let (near, far) = (0.01f32, 1.0e4f32);
    let a = far / (far - near);
    let sx = b.right / (b.tan_half_y * b.aspect);
    let sy = -b.up / b.tan_half_y;
    // Rows of the projection times the rotation into the camera frame.
    let rows = Mat4::from_cols(
        sx.extend(0.0),
        sy.extend(0.0),
        (b.forward * a).extend(-a * near),
        b.forward.extend(0.0),
    );
    BeamCamera {
        position: b.origin,
        view_proj: rows.transpose() * Mat4::from_translation(-b.origin),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(scene: &Scene, camera: &str, breakage: Option<Breakage>) -> (bool, FrameParams) {
        params_with(scene, camera, breakage, true)
    }

    fn params_with(
        scene: &Scene,
        camera: &str,
        breakage: Option<Breakage>,
        hulls_below: bool,
    ) -> (bool, FrameParams) {
        let c = scene
            .camera_named(camera)
            .expect("the default scene has the preset");
        let camera = PinholeCamera {
            position: c.position,
            look_at: c.look_at,
            up: Vec3::Y,
            fov_y_deg: c.fov_y_deg,
        };
        let settings = GpuRenderSettings {
            width: 32,
            height: 18,
            caustics_map: 64,
            max_tessellation: 8,
            denoise: true,
            trace: TraceChoice::Auto,
            underwater_beams: UnderwaterBeams::Auto,
            gather_resolution: GatherResolution::Half,
            surface_caustics: SurfaceCaustics::Gather,
            breakage,
        };
        let grid = water::generate(&scene.water, 0.0);
        let plan = FramePlan::new(
            scene,
            &camera,
            (32, 18),
            (16, 9),
            &grid,
            (Vec3::ZERO, Vec3::ONE),
            64,
        )
        .expect("a plan");
        (
            plan.camera_in_water,
            FrameParams::new(scene, &settings, &plan, 64, hulls_below),
        )
    }

    #[test]
    fn each_view_makes_its_volumetrics_its_own_way() {
        let mut scene = Scene::builtin_default();
        scene.render.bounce = true;
        // Above the water: the gather along the refracted rays, which cannot see one-bounce
        // beams, and no mirror gather (air in the mirror image).
        let (in_water, above) = params(&scene, "above", None);
        assert!(!in_water);
        assert!(above.gather.is_some() && above.mirror.is_none() && !above.bounce_beams);
        // In the water: the hulls with their one-bounce beams, plus the mirror gather.
        let (in_water, below) = params(&scene, "below", None);
        assert!(in_water);
        assert!(below.gather.is_none() && below.mirror.is_some() && below.bounce_beams);
        // Each breakage takes away the part it names, and only that.
        let (_, straight) = params(&scene, "above", Some(Breakage::StraightBeamsAbove));
        assert!(straight.gather.is_none() && straight.mirror.is_none() && straight.bounce_beams);
        let (_, no_mirror) = params(&scene, "below", Some(Breakage::NoMirrorVolumetrics));
        assert!(no_mirror.mirror.is_none() && no_mirror.bounce_beams);
        let (_, no_bounce) = params(&scene, "below", Some(Breakage::NoBounceBeams));
        assert!(no_bounce.mirror.is_some() && !no_bounce.bounce_beams);
        // In the water without the hulls: one gather of the eye rays and their mirror branch,
        // no separate mirror pass, no one-bounce beams.
        let (_, gathered) = params_with(&scene, "below", None, false);
        let Some((_, GatherBranch::Underwater { camera, mirror })) = gathered.gather else {
            panic!("a camera in the water without the hulls gathers its eye rays");
        };
        assert!(mirror && gathered.mirror.is_none() && !gathered.bounce_beams);
        assert_eq!(camera.forward, {
            let c = scene.camera_named("below").unwrap();
            (c.look_at - c.position).normalize()
        });
        let (_, gathered) =
            params_with(&scene, "below", Some(Breakage::NoMirrorVolumetrics), false);
        assert!(matches!(
            gathered.gather,
            Some((_, GatherBranch::Underwater { mirror: false, .. }))
        ));
        // Above the water the choice changes nothing.
        let (_, above_gathered) = params_with(&scene, "above", None, false);
        assert!(matches!(
            above_gathered.gather,
            Some((_, GatherBranch::Refracted))
        ));
        scene.render.bounce = false;
        assert!(!params(&scene, "below", None).1.bounce_beams);
    }

    #[test]
    fn dispersion_refracts_the_beams_per_channel_and_the_camera_in_green() {
        let mut scene = Scene::builtin_default();
        let (_, plain) = params(&scene, "above", None);
        assert_eq!(plain.camera_ior, scene.water.ior.x);
        scene.water.ior = Vec3::new(1.33, 1.34, 1.35);
        let (_, split) = params(&scene, "above", None);
        assert_eq!(split.camera_ior, 1.34);
        assert_eq!(split.beam_ior, scene.water.ior);
        assert_eq!(split.ior, scene.water.ior);
        let (_, mono) = params(&scene, "above", Some(Breakage::MonochromeBeams));
        assert_eq!(mono.beam_ior, Vec3::splat(1.34));
        assert_eq!(
            mono.ior, scene.water.ior,
            "step 3 still splits the channels"
        );
    }
}
