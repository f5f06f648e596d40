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
//! 2. one command buffer records, with a full memory barrier between passes (simple and
//!    correct; finer barriers are a later optimisation): "upload water" (the staging buffer
//!    copied into the vertex buffer), "trace refracted water mesh" (`RefractedMesh`),
//!    "caustics map" (`CausticsMapPass`), "trace caustics maps" (`CausticsMapTrace`: the
//!    refracted map, plus the one-bounce and reflected maps when toggled on), the camera
//!    G-buffers (inside the "surface splat" scope since they serve it), "surface splat"
//!    (`SplatPass`, half resolution, every traced map with its light path's weights), "beams"
//!    (for a camera in the water `BeamPass` at half resolution, copied into a buffer, then
//!    "denoise volumetrics" (`BlurPass` in the straight half view, skipped when denoise is
//!    off) and "upsample volumetrics" (`UpsamplePass`, half to full); for a camera above
//!    the water `BeamGather` at full resolution along each pixel's refracted ray, see
//!    below), "denoise surface
//!    caustics" (`BlurPass`, skipped when denoise is off), "upsample" (`UpsamplePass`, half
//!    to full by reprojection), when the sky lights the scene "sky light" (sky probes,
//!    `GBufferPass::record_sky_probes`), "denoise sky light" and "upsample sky light",
//!    then "light visibility" (`Visibility` toward the sun or the spot), "direct light"
//!    (`DirectPass`) and "combine" (`CombinePass`), whose output is the beauty. It is
//!    submitted and waited for, and returns the per-pass GPU milliseconds, so a benchmark
//!    can time frames without reading them back;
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
//!   branches that escape see the sky (the environment layer). The full-resolution surface
//!   caustics are the straight half-resolution ones gathered at each pixel's surface point
//!   (`UpsamplePass::record_reprojected`: the point projected into the half view, joint-
//!   bilateral weights), so that the caustics seen through the waves sit where the light
//!   landed (screen-space refraction of the caustics, with ray-traced hit points). Points
//!   the straight view does not see are the limit of this: outside its frustum they get no
//!   caustics, and where an object hides them (the floor just behind a pool wall that a
//!   camera outside the pool looks over: refraction bends the view down behind it) they get
//!   the nearest-depth tap's value, the occluder's.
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
//!   eye rays (`BeamPass`). Step 1 traces with shadow culling (`RefractedMeshParams::
//!   shadow_culling`), so water that geometry above it shadows (the default pool's walls)
//!   sends no beams, as the caustics-map trace sends no rays. Under dispersion step 1
//!   refracts one mesh per RGB channel, and each channel's beams (hulls or gather) are built
//!   from its own and add to that channel only, as the reference's photons split per
//!   channel at the water; without dispersion it is one mesh and one pass.
//! - Sky light on diffuse surfaces (`environment.lights_scene`, the reference's sky probes):
//!   four cosine-distributed probes per half-resolution pixel from the straight view's
//!   surfaces, followed through the water like camera rays (Snell's window from below),
//!   averaged into irradiance, denoised and gathered by reprojection like the caustics; the
//!   main surface's `T * albedo / pi * E_sky` joins the environment layer.
//!
//! Simplifications, each to be lifted by a later pass:
//! - Surface caustics on points hidden from the straight view (above); a splat into the
//!   view through the water would need each caustics-map hit's pixel found through the
//!   waves, where the view's mapping folds. [`FrameImages::caustics_gathered`] marks the
//!   pixels this leaves out: besides the floor behind a pool wall seen from above, from below
//!   the mirror image of the walls and floor (total internal reflection) that the pillars and
//!   the box hide from the straight view, which then show the occluder's caustics.
//! - One meeting with the water per camera path and per sky probe (the reference follows up
//!   to six), and neither surface caustics nor sky light on surfaces seen in the water's
//!   mirror image. A sky probe is taken to be in the water only when its first hit is the
//!   surface seen from below: one that leaves the water body sideways under the surface's
//!   edge (no pool walls) sees the sky unattenuated.
//! - The one-bounce map (`[render] bounce`) sends the albedo times the light a surface
//!   receives along the mirror direction (the seed's one-bounce map), where the reference
//!   renderer scatters it diffusely: the same flux, spread differently. Its rays are traced
//!   against the objects only (mask 2), so a bounce that leaves
//!   the water is neither refracted nor Fresnel-weighted there and keeps the medium's
//!   extinction over its whole length.
//! - The gather of a camera above the water runs at full resolution, undenoised: it needs
//!   the water point of each pixel's camera ray, which only the full G-buffer through the
//!   water has, and it is exact per pixel (no noise to blur, only the beams' edges).
//! - The half-resolution hulls are upsampled with the full G-buffer through the water as
//!   the high guide and the straight half view as the low one: where the camera in the
//!   water looks up through the surface the two see different surfaces and the upsample
//!   falls back to its nearest-depth tap.
//! - The gathered beams of a camera above the water (water surfaces generated on a grid; a
//!   mesh surface falls back to the straight hulls) follow the G-buffer's main branch only:
//!   no medium is seen in the water's mirror image. Under dispersion each channel's camera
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
use caustics_raster::{
    Accept, BeamCamera, BeamGather, BeamGatherInputs, BeamInputs, BeamPass, BeamSettings,
    CameraBasis, CausticsMapInputs, CausticsMapPass, DirectInputs, DirectPass, GBufferInputs,
    GBufferOutputs, GBufferPass, GBufferWater, LightView, PinholeCamera, SkyProbes, SplatInputs,
    SplatMap, SplatPass, SplatPath, TexelFlux, WaterGridLayout, WaterMeshBuffers, grid_bounds,
};
use caustics_trace::workloads::{
    CausticsMapFlags, CausticsMapParams, CausticsMapTrace, RefractedMesh, RefractedMeshInputs,
    RefractedMeshParams, SceneAttributes, Toward, Visibility, VisibilityInputs,
    secondary_ray_offset,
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
/// Cross-bilateral iterations of the surface-caustics denoise.
const BLUR_ITERATIONS: u32 = 3;
/// Cross-bilateral iterations of the volumetrics' denoise (the seed's is one 11-tap
/// depth-aware blur; in-scattering is smooth along the view, so fewer than the surface's).
const VOLUMETRIC_BLUR_ITERATIONS: u32 = 2;
/// Sky-light probes per half-resolution pixel (a square: they are stratified), about one
/// per full-resolution pixel before the blur.
const SKY_PROBES: u32 = 4;

/// The sky-light passes, made when the sky lights the scene (`environment.lights_scene`).
struct SkyLight {
    probes: GBufferPass,
    blur: BlurPass,
    upsample: UpsamplePass,
}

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
    /// Run the cross-bilateral blur on the surface caustics.
    pub denoise: bool,
    pub trace: TraceChoice,
    /// A deliberate fault for the reference tests' negative controls; `None` for real use.
    #[doc(hidden)]
    pub breakage: Option<Breakage>,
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
    /// Splat: the splatted flux (W) is passed on as irradiance, not divided by the pixel's
    /// world-space footprint.
    NoFootprint,
    /// Beams: a camera above the water gets the rasterised hulls along straight eye rays
    /// (attenuated over their whole length, no refraction, no Fresnel weight) instead of
    /// the gather along its refracted rays.
    StraightBeamsAbove,
    /// Beams under dispersion: step 1 refracts the green channel's mesh alone and every
    /// channel's beams use it (the camera rays of the gather too), so the volumetric layer
    /// shows no dispersion.
    MonochromeBeams,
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
    /// Step 3's splat at half resolution: surface-caustics irradiance (W/m^2) before denoise.
    SurfaceSplat,
    /// Steps 4-6 at full resolution: in-scattered radiance (W m^-2 sr^-1), the half-resolution
    /// hulls upsampled (and denoised when denoise is on) or the gather from above.
    Beams,
    /// Step 7's blur at half resolution: denoised irradiance (the splat when denoise is off).
    Denoised,
    /// Step 7's combine at full resolution: the beauty (every layer, as the camera sees it).
    Final,
}

impl Intermediate {
    pub const ALL: [Intermediate; 6] = [
        Intermediate::CausticsMap,
        Intermediate::RefractedCausticsMap,
        Intermediate::SurfaceSplat,
        Intermediate::Beams,
        Intermediate::Denoised,
        Intermediate::Final,
    ];

    /// A lowercase name for files and messages.
    pub fn name(self) -> &'static str {
        match self {
            Intermediate::CausticsMap => "caustics_map",
            Intermediate::RefractedCausticsMap => "refracted_caustics_map",
            Intermediate::SurfaceSplat => "surface_splat",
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
    /// Whether the straight half-resolution view, where the surface caustics are splatted,
    /// sees the pixel's surface point: its reprojected gather blended a tap of like depth and
    /// normal. Where false the pixel's surface caustics are 0 (outside that view) or the
    /// nearest-depth tap's, an occluder's (see the header's simplifications).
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
}

/// The GPU renderer: every pass, the tracer and the per-frame buffers of one scene.
pub struct GpuRenderer {
    ctx: Arc<Context>,
    /// Shared so a frame can hold it while the passes are borrowed mutably.
    scene: Arc<Scene>,
    settings: GpuRenderSettings,
    camera: PinholeCamera,
    tracer: Box<dyn Tracer>,
    attributes: SceneAttributes,
    colours: Buffer,
    instance_count: u32,
    refracted: RefractedMesh,
    caustics_map: CausticsMapPass,
    map_trace: CausticsMapTrace,
    gbuffer: GBufferPass,
    gbuffer_half: GBufferPass,
    splat: SplatPass,
    beams: BeamPass,
    /// The beams of a camera above the water, gathered along its refracted rays.
    beam_gather: BeamGather,
    /// The half-resolution beams of a camera in the water, copied out of their target, and
    /// their denoise and upsampling to full size.
    volumetric_half: Buffer,
    volumetric_blur: BlurPass,
    volumetric_upsample: UpsamplePass,
    blur: BlurPass,
    upsample: UpsamplePass,
    combine: CombinePass,
    visibility: Visibility,
    direct: DirectPass,
    sky: Option<SkyLight>,
    /// The water surface's instance index in the traced scene (after the objects) and its
    /// distinct-mesh index, deformable.
    water_instance: u32,
    water_mesh: usize,
    /// The beam radiance image copied into the denoise passes' buffer layout.
    volumetric: Buffer,
    timer: GpuTimer,
    rec: Recorder,
    /// The water mesh, made once and re-filled every frame from `water_staging`.
    water: WaterMeshBuffers,
    /// Host-visible copy of the water vertices, written by the host each frame and copied
    /// into `water.vertices` at the start of the frame's command buffer.
    water_staging: Buffer,
    /// The water grid's triangle indices, to check that later frames keep the topology the
    /// index buffer holds.
    water_indices: Vec<u32>,
    /// Whether a frame has run, so `read_back` has something to read.
    frame_ran: bool,
    /// Records per texel of the last frame's refracted caustics map (for read-back).
    map_channels: u32,
}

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
        let instances = scene_instances(scene, 0.0, &water::generate(&scene.water, 0.0));
        let water_instance = (instances.len() - 1) as u32;
        let water_mesh = mesh_indices(&instances)[water_instance as usize];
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
        // entry keeps the first frame's vertices, which nothing reads: the camera rays and
        // sky probes that meet the water take its normals from the frame's water buffers, and
        // the sun visibility asks only whether anything is hit.
        let attributes =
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
        let timer = ctx
            .create_timer("gpu frame timer", 24)
            .map_err(|e| pass_err("timer")(&e))?;
        let rec = ctx.recorder();
        let grid = water::generate(&scene.water, 0.0);
        let water = WaterMeshBuffers::upload(&ctx, &grid, "gpu frame water")
            .map_err(|e| pass_err("water buffers")(&e))?;
        let water_staging = ctx
            .create_buffer(
                water.vertices.size(),
                vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::CpuToGpu,
                "gpu frame water staging",
            )
            .map_err(|e| pass_err("water buffers")(&e))?;
        Ok(Self {
            refracted: RefractedMesh::new(&ctx).map_err(|e| pass_err("step 1")(&e))?,
            caustics_map: CausticsMapPass::new(&ctx, settings.caustics_map)
                .map_err(|e| pass_err("step 2")(&e))?,
            map_trace: CausticsMapTrace::new(&ctx).map_err(|e| pass_err("step 3")(&e))?,
            gbuffer: GBufferPass::new(&ctx, "full", w, h).map_err(|e| pass_err("G-buffer")(&e))?,
            gbuffer_half: GBufferPass::new(&ctx, "half", hw, hh)
                .map_err(|e| pass_err("G-buffer")(&e))?,
            splat: SplatPass::new(&ctx, hw, hh).map_err(|e| pass_err("splat")(&e))?,
            beams: BeamPass::new(&ctx, &beam_settings).map_err(|e| pass_err("beams")(&e))?,
            beam_gather: BeamGather::new(
                &ctx,
                &BeamSettings {
                    width: w,
                    height: h,
                    ..beam_settings
                },
            )
            .map_err(|e| pass_err("beams")(&e))?,
            volumetric_half,
            volumetric_blur: BlurPass::new(&ctx, "denoise volumetrics", hw, hh)
                .map_err(|e| pass_err("blur")(&e))?,
            volumetric_upsample: UpsamplePass::new(&ctx, "upsample volumetrics", w, h)
                .map_err(|e| pass_err("upsample")(&e))?,
            blur: BlurPass::new(&ctx, "denoise surface caustics", hw, hh)
                .map_err(|e| pass_err("blur")(&e))?,
            upsample: UpsamplePass::new(&ctx, "upsample", w, h)
                .map_err(|e| pass_err("upsample")(&e))?,
            combine: CombinePass::new(&ctx, w, h).map_err(|e| pass_err("combine")(&e))?,
            visibility: Visibility::new(&ctx).map_err(|e| pass_err("visibility")(&e))?,
            direct: DirectPass::new(&ctx, w, h).map_err(|e| pass_err("direct light")(&e))?,
            sky: if scene.environment.lights_scene {
                Some(SkyLight {
                    probes: GBufferPass::new(&ctx, "sky probes", SKY_PROBES * hw, hh)
                        .map_err(|e| pass_err("sky light")(&e))?,
                    blur: BlurPass::new(&ctx, "denoise sky light", hw, hh)
                        .map_err(|e| pass_err("sky light")(&e))?,
                    upsample: UpsamplePass::new(&ctx, "upsample sky light", w, h)
                        .map_err(|e| pass_err("sky light")(&e))?,
                })
            } else {
                None
            },
            water_instance,
            water_mesh: water_mesh as usize,
            camera: PinholeCamera {
                position: camera.position,
                look_at: camera.look_at,
                up: Vec3::Y,
                fov_y_deg: camera.fov_y_deg,
            },
            instance_count: colours.len() as u32,
            scene: Arc::new(scene.clone()),
            settings: *settings,
            tracer,
            attributes,
            colours: colour_buffer,
            volumetric,
            timer,
            rec,
            water,
            water_staging,
            water_indices: grid.indices,
            frame_ran: false,
            map_channels: 1,
            ctx,
        })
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
    /// [`GpuRenderer::read_back`].
    pub fn run_frame(&mut self, t: f32) -> Result<Vec<PassTime>> {
        // A frame that fails part-way leaves nothing whole to read back.
        self.frame_ran = false;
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
        ctx.upload_slice(&mut self.water_staging, &grid.gpu_vertices())
            .map_err(|e| pass_err("water upload")(&e))?;
        let (min, max) = grid_bounds(&grid)
            .ok_or_else(|| GpuFrameError::Pass("the water grid is empty".to_string()))?;
        let view = LightView::from_bounds(&scene.light, min, max, scene.water.height)
            .map_err(|e| pass_err("light view")(&e))?;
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
            self.attributes
                .update_transforms(&ctx, &transforms)
                .map_err(|e| pass_err("moving objects")(&e))?;
        }
        let basis = self
            .camera
            .basis(w, h)
            .map_err(|e| pass_err("camera")(&e))?;
        let (hw, hh) = self.gbuffer_half.size();
        let basis_half = self
            .camera
            .basis(hw, hh)
            .map_err(|e| pass_err("camera")(&e))?;
        let light = LightDesc::from_light(&scene.light);
        let map_size = self.caustics_map.size();
        let texel_flux = TexelFlux::from_view(&view, map_size);
        let medium = scene.medium;
        let sigma_t = medium.extinction();
        let beam_medium = match self.settings.breakage {
            Some(Breakage::ConstantPhase) => Medium {
                phase: PhaseFunction::Isotropic,
                ..medium
            },
            _ => medium,
        };
        let breakage = self.settings.breakage;
        let no_footprint = breakage == Some(Breakage::NoFootprint);
        let ior = scene.water.ior;
        let triangle_count = self.water.index_count / 3;
        let camera_in_water = point_in_water(&grid, &scene.water, basis.origin);
        let grid_layout = WaterGridLayout::of(&scene.water, &grid);
        // caustics-reference's camera paths: channel 0's IOR, or under dispersion the green
        // channel's, the branch its G-buffer follows.
        let dispersive = ior.x != ior.y || ior.y != ior.z;
        let camera_ior = if dispersive { ior.y } else { ior.x };
        // Step 1 and the beams: one refracted mesh per channel under dispersion.
        let beam_ior = match breakage {
            Some(Breakage::MonochromeBeams) => Vec3::splat(camera_ior),
            _ => ior,
        };
        let half_size = scene.water.size * 0.5;
        let low_camera = LowCamera {
            origin: basis_half.origin,
            right: basis_half.right,
            up: basis_half.up,
            tan_half_y: basis_half.tan_half_y,
            aspect: basis_half.aspect,
        };
        let denoise = self.settings.denoise;
        let beam_camera = beam_camera(&basis_half);
        let this = &mut *self;
        let tracer = &*this.tracer;
        let mesh = &this.water;
        let water_view = GBufferWater {
            vertices: &mesh.vertices,
            indices: &mesh.indices,
            triangle_count,
            instance: this.water_instance,
            primary_mask: MASK_ALL,
            ior: camera_ior,
            camera_in_water,
            sigma_t,
            rect_min: scene.water.center - half_size,
            rect_max: scene.water.center + half_size,
            environment: scene.environment,
        };
        ctx.submit_and_wait("gpu frame", |cmd| -> Result<()> {
            let full = |rec: &Recorder| full_barrier(rec, cmd);
            this.timer.reset(cmd);
            let timer = &mut this.timer;
            timer.begin(cmd, "upload water");
            let region = vk::BufferCopy::default().size(this.water_staging.size());
            // SAFETY: both buffers live in `self`; the previous frame that read the vertex
            // buffer was waited for, and the host wrote the staging buffer before submission.
            unsafe {
                ctx.device().cmd_copy_buffer(
                    cmd,
                    this.water_staging.raw(),
                    mesh.vertices.raw(),
                    &[region],
                )
            };
            full(&this.rec);
            timer.end(cmd);
            // Step 1.
            timer.begin(cmd, "trace refracted water mesh");
            let refr = this
                .refracted
                .record(
                    cmd,
                    tracer,
                    &RefractedMeshInputs {
                        vertices: &mesh.vertices,
                        indices: &mesh.indices,
                        vertex_count: mesh.vertex_count,
                        triangle_count,
                        params: RefractedMeshParams {
                            light,
                            ior: beam_ior,
                            mask: MASK_OBJECTS,
                            shadow_culling: true,
                        },
                    },
                )
                .map_err(|e| pass_err("step 1")(&e))?;
            timer.end(cmd);
            // Step 2.
            let map = this
                .caustics_map
                .record_timed(
                    cmd,
                    &CausticsMapInputs {
                        vertices: &mesh.vertices,
                        indices: &mesh.indices,
                        index_count: mesh.index_count,
                        view: &view,
                    },
                    timer,
                )
                .map_err(|e| pass_err("step 2")(&e))?;
            full(&this.rec);
            // Step 3.
            timer.begin(cmd, "trace caustics maps");
            let maps = this
                .map_trace
                .record(
                    cmd,
                    tracer,
                    &caustics_trace::workloads::CausticsMapInputs {
                        positions: map.position_buffer,
                        normals: map.normal_buffer,
                        attributes: &this.attributes,
                        params: CausticsMapParams {
                            width: map.size,
                            height: map.size,
                            light,
                            ior,
                            mask: MASK_OBJECTS,
                            // One ray per channel under dispersion, and no light from water
                            // that geometry above it shadows (the pool walls), as the
                            // reference renderer's photons see it.
                            flags: CausticsMapFlags {
                                dispersion: true,
                                shadow_culling: true,
                                one_bounce: scene.render.bounce,
                                reflected: scene.render.reflected,
                            },
                        },
                    },
                )
                .map_err(|e| pass_err("step 3")(&e))?;
            timer.end(cmd);
            // The camera G-buffers serve the splat, the denoise and the combine: the half one
            // is the straight view of the objects the splat projects into, the full one sees
            // through the water and gathers the caustics from it by reprojection.
            timer.begin(cmd, "surface splat");
            let g_inputs = |camera| GBufferInputs {
                camera,
                attributes: &this.attributes,
                colours: &this.colours,
                colour_count: this.instance_count,
                mask: MASK_OBJECTS,
            };
            this.gbuffer
                .record_through_water(cmd, tracer, &g_inputs(basis), &water_view)
                .map_err(|e| pass_err("G-buffer")(&e))?;
            let gh = this
                .gbuffer_half
                .record(cmd, tracer, &g_inputs(basis_half))
                .map_err(|e| pass_err("G-buffer")(&e))?;
            full(&this.rec);
            this.map_channels = maps.channels;
            let splat_map = |records, path| SplatMap {
                records,
                texels: maps.texels,
                channels: maps.channels,
                texel_flux,
                path,
            };
            let mut splat_maps = vec![splat_map(maps.refracted, SplatPath::Refracted)];
            if let Some(reflected) = maps.reflected {
                splat_maps.push(splat_map(reflected, SplatPath::Reflected));
            }
            if let Some(bounce) = maps.one_bounce {
                splat_maps.push(splat_map(
                    bounce,
                    SplatPath::Bounce {
                        parents: maps.refracted,
                        albedo: &this.colours,
                        albedo_count: this.instance_count,
                    },
                ));
            }
            let splat = this
                .splat
                .record(
                    cmd,
                    &SplatInputs {
                        gbuffer: gh,
                        camera: basis_half,
                        maps: &splat_maps,
                        sigma_t,
                        accept: SPLAT_ACCEPT,
                    },
                )
                .map_err(|e| pass_err("splat")(&e))?;
            let surface = if no_footprint {
                splat.flux
            } else {
                splat.irradiance
            };
            timer.end(cmd);
            full(&this.rec);
            // Steps 4-6: rasterised hulls for a camera in the water, where eye rays are
            // straight; from above, the compute gather along each pixel's refracted ray.
            timer.begin(cmd, "beams");
            let beam_inputs = BeamInputs {
                water: &mesh.vertices,
                indices: &mesh.indices,
                vertex_count: mesh.vertex_count,
                triangle_count,
                refracted_positions: refr.positions,
                refracted_vertices: refr.vertices,
                ratios: refr.ratios,
                channels: refr.channels,
                light: scene.light,
                medium: &beam_medium,
                camera: beam_camera,
            };
            let gather = !camera_in_water && breakage != Some(Breakage::StraightBeamsAbove);
            if let (true, Some(layout)) = (gather, grid_layout) {
                let water_hit = this
                    .gbuffer
                    .water_outputs()
                    .ok_or_else(|| GpuFrameError::Pass("the G-buffer has no water outputs".into()))?
                    .water_hit;
                let gathered = this
                    .beam_gather
                    .record(
                        cmd,
                        &BeamGatherInputs {
                            beams: beam_inputs,
                            grid: layout,
                            water_hit,
                            position_depth: this.gbuffer.outputs().position_depth,
                            camera_ior: beam_ior,
                            light_ior: beam_ior,
                        },
                    )
                    .map_err(|e| pass_err("beams")(&e))?;
                let region = vk::BufferCopy::default().size(this.volumetric.size());
                full(&this.rec);
                // SAFETY: both buffers live in `self` and hold `width * height` vec4s; the
                // barriers around order the copy after the gather and before the readers.
                unsafe {
                    ctx.device().cmd_copy_buffer(
                        cmd,
                        gathered.radiance.raw(),
                        this.volumetric.raw(),
                        &[region],
                    )
                };
                full(&this.rec);
                timer.end(cmd);
            } else {
                let beams = this
                    .beams
                    .record(cmd, &beam_inputs)
                    .map_err(|e| pass_err("beams")(&e))?;
                let radiance = beams.radiance;
                let half = &this.volumetric_half;
                this.rec
                    .barrier(
                        cmd,
                        &[ImageBarrier::new(
                            radiance,
                            Access::ShaderRead,
                            Access::TransferRead,
                        )],
                        &[BufferBarrier::new(
                            half,
                            Access::ShaderRead,
                            Access::TransferWrite,
                        )],
                    )
                    .map_err(|e| pass_err("beams")(&e))?;
                this.rec
                    .copy_image_to_buffer(cmd, radiance, half, 0)
                    .map_err(|e| pass_err("beams")(&e))?;
                this.rec
                    .barrier(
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
                    )
                    .map_err(|e| pass_err("beams")(&e))?;
                timer.end(cmd);
                // Step 7's part for the volumetrics: the half-resolution beams blurred in the
                // straight half view (whose eye rays they follow) and upsampled to full size.
                let low = blur_if(
                    denoise.then_some(&mut this.volumetric_blur),
                    cmd,
                    half,
                    guide(&gh),
                    VOLUMETRIC_BLUR_ITERATIONS,
                    timer,
                )
                .map_err(|e| pass_err("denoise volumetrics")(&e))?;
                full(&this.rec);
                let up_params = UpsampleParams::default();
                let up = this
                    .volumetric_upsample
                    .record_timed(
                        cmd,
                        &UpsampleInputs {
                            low,
                            low_guide: guide(&gh),
                            high_guide: guide(&this.gbuffer.outputs()),
                            params: &up_params,
                        },
                        timer,
                    )
                    .map_err(|e| pass_err("upsample volumetrics")(&e))?;
                full(&this.rec);
                let region = vk::BufferCopy::default().size(this.volumetric.size());
                // SAFETY: both buffers live in `self` and hold `width * height` vec4s; the
                // full barriers around order the copy after the upsample and before the
                // readers.
                unsafe {
                    ctx.device().cmd_copy_buffer(
                        cmd,
                        up.image.raw(),
                        this.volumetric.raw(),
                        &[region],
                    )
                };
                full(&this.rec);
            }
            // Step 7.
            let half_guide = guide(&gh);
            let full_guide = guide(&this.gbuffer.outputs());
            let low = blur_if(
                denoise.then_some(&mut this.blur),
                cmd,
                surface,
                half_guide,
                BLUR_ITERATIONS,
                timer,
            )
            .map_err(|e| pass_err("denoise")(&e))?;
            full(&this.rec);
            let up_params = UpsampleParams::default();
            let up = this
                .upsample
                .record_reprojected(
                    cmd,
                    &UpsampleInputs {
                        low,
                        low_guide: half_guide,
                        high_guide: full_guide,
                        params: &up_params,
                    },
                    &low_camera,
                    timer,
                )
                .map_err(|e| pass_err("upsample")(&e))?;
            full(&this.rec);
            // Sky light on diffuse surfaces (the reference's `lights_scene`): probes from the
            // straight half view's surfaces, denoised there and gathered as the caustics are.
            let seed = scene.render.seed as u32;
            let sky_irradiance = match this.sky.as_mut() {
                None => None,
                Some(sky) => {
                    timer.begin(cmd, "sky light");
                    let probes = SkyProbes {
                        position_depth: gh.position_depth,
                        normal: gh.normal,
                        width: hw,
                        height: hh,
                        per_pixel: SKY_PROBES,
                        seed,
                    };
                    let irradiance = sky
                        .probes
                        .record_sky_probes(cmd, tracer, &g_inputs(basis_half), &water_view, &probes)
                        .map_err(|e| pass_err("sky light")(&e))?;
                    timer.end(cmd);
                    full(&this.rec);
                    let low = blur_if(
                        denoise.then_some(&mut sky.blur),
                        cmd,
                        irradiance,
                        half_guide,
                        BLUR_ITERATIONS,
                        timer,
                    )
                    .map_err(|e| pass_err("sky light")(&e))?;
                    full(&this.rec);
                    let up = sky
                        .upsample
                        .record_reprojected(
                            cmd,
                            &UpsampleInputs {
                                low,
                                low_guide: half_guide,
                                high_guide: full_guide,
                                params: &up_params,
                            },
                            &low_camera,
                            timer,
                        )
                        .map_err(|e| pass_err("sky light")(&e))?;
                    full(&this.rec);
                    Some(up.image)
                }
            };
            let gw = this
                .gbuffer
                .water_outputs()
                .ok_or_else(|| GpuFrameError::Pass("the G-buffer has no water outputs".into()))?;
            timer.begin(cmd, "light visibility");
            let visible = this
                .visibility
                .record(
                    cmd,
                    tracer,
                    &VisibilityInputs {
                        points: gw.shade_points,
                        targets: None,
                        count: 2 * w * h,
                        toward: Toward::light(&light),
                        offset: secondary_ray_offset(scene.water.height * Vec3::Y + max),
                        mask: MASK_ALL,
                    },
                )
                .map_err(|e| pass_err("visibility")(&e))?;
            timer.end(cmd);
            full(&this.rec);
            timer.begin(cmd, "direct light");
            let g = this.gbuffer.outputs();
            let lit = this
                .direct
                .record(
                    cmd,
                    &DirectInputs {
                        gbuffer: g,
                        water: gw,
                        visible,
                        volumetric: &this.volumetric,
                        sky_irradiance,
                        light: scene.light,
                    },
                )
                .map_err(|e| pass_err("direct light")(&e))?;
            timer.end(cmd);
            full(&this.rec);
            this.combine
                .record_timed(
                    cmd,
                    &CombinePassInputs {
                        direct: lit.direct,
                        albedo: g.albedo,
                        caustics_irradiance: up.image,
                        view_transmittance: Some(gw.transmittance),
                        volumetric: lit.additive,
                    },
                    timer,
                )
                .map_err(|e| pass_err("combine")(&e))?;
            full(&this.rec);
            Ok(())
        })
        .map_err(|e| pass_err("submitting the frame")(&e))??;
        self.frame_ran = true;
        self.timer.results().map_err(|e| pass_err("timer")(&e))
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
        let g = self.gbuffer.outputs();
        let gw = self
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
        if let Some(sky) = &self.sky {
            let e_sky = read(sky.upsample.outputs().image)?;
            let visible_surface = read(gw.shade_points)?;
            for (i, env) in environment.iter_mut().enumerate() {
                if visible_surface[i].w > 0.5 {
                    let (t, a) = (transmittance[i].truncate(), albedo[i].truncate());
                    *env += (t * a * e_sky[i].truncate() / PI).extend(0.0);
                }
            }
        }
        let direct = read(self.direct.outputs().direct_layer)?;
        let irr = read(self.upsample.outputs().image)?;
        let combined = read(self.combine.outputs().image)?;
        let volumetric = read(&self.volumetric)?;
        let times = self.timer.results().map_err(|e| pass_err("timer")(&e))?;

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
        let (hw, hh) = self.gbuffer_half.size();
        let rgb = |v: Vec<Vec4>| v.into_iter().map(Vec4::truncate).collect::<Vec<_>>();
        Ok(match which {
            Intermediate::CausticsMap => {
                let map = self.caustics_map.outputs();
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
                let n = self.caustics_map.size();
                let texels = (n * n) as usize;
                let buffer = self.map_trace.refracted_output().ok_or_else(|| {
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
            Intermediate::SurfaceSplat => image(hw, hh, rgb(read(self.splat_result())?)),
            Intermediate::Beams => image(w, h, rgb(read(&self.volumetric)?)),
            Intermediate::Denoised => {
                let b = if self.settings.denoise {
                    self.blur.outputs().image
                } else {
                    self.splat_result()
                };
                image(hw, hh, rgb(read(b)?))
            }
            Intermediate::Final => image(w, h, rgb(read(self.combine.outputs().image)?)),
        })
    }

    /// The splat's buffer the frame passes on: its irradiance, or its flux under
    /// [`Breakage::NoFootprint`].
    fn splat_result(&self) -> &Buffer {
        let splat = self.splat.outputs();
        if self.settings.breakage == Some(Breakage::NoFootprint) {
            splat.flux
        } else {
            splat.irradiance
        }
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

/// `image` after `iterations` cross-bilateral passes of `blur` (timed under the pass's
/// name) on `guide`, or `image` itself when there is no blur (denoise off).
fn blur_if<'a>(
    blur: Option<&'a mut BlurPass>,
    cmd: vk::CommandBuffer,
    image: &'a Buffer,
    guide: GuideView<'a>,
    iterations: u32,
    timer: &mut GpuTimer,
) -> std::result::Result<&'a Buffer, caustics_denoise::gpu::GpuDenoiseError> {
    let Some(blur) = blur else {
        return Ok(image);
    };
    let params = BlurParams::default();
    let inputs = BlurInputs {
        image,
        guide,
        params: &params,
        iterations,
    };
    Ok(blur.record_timed(cmd, &inputs, timer)?.image)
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

/// A barrier from every earlier write to every later read or write: the passes hand each
/// other buffers and images in many ways, and one frame is short enough that exact
/// barriers can wait.
fn full_barrier(rec: &Recorder, cmd: vk::CommandBuffer) {
    let barrier = vk::MemoryBarrier::default()
        .src_access_mask(vk::AccessFlags::MEMORY_WRITE)
        .dst_access_mask(vk::AccessFlags::MEMORY_READ | vk::AccessFlags::MEMORY_WRITE);
    // SAFETY: `cmd` is recording on this device, outside a rendering.
    unsafe {
        rec.device().cmd_pipeline_barrier(
            cmd,
            vk::PipelineStageFlags::ALL_COMMANDS,
            vk::PipelineStageFlags::ALL_COMMANDS,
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
