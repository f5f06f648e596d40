//! What the caller asks the GPU renderer for: [`GpuRenderSettings`] (size, caustics map,
//! trace backend, denoise) and how the surface caustics, the underwater volumetrics and the
//! volumetric gathers are made.

use caustics_core::scene::Scene;
use caustics_trace::TraceChoice;

use crate::breakage::Breakage;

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
    /// How step 2 finds the water nearest the light.
    pub caustics_map_method: CausticsMapMethod,
    /// Also leave the beauty and every layer in images an engine samples
    /// ([`GpuRenderer::layer_images`](crate::GpuRenderer::layer_images)): one more pass at
    /// the end of each frame, "layer images".
    pub layer_images: bool,
    /// A deliberate fault for the reference tests' negative controls; `None` for real use.
    #[cfg(feature = "negative-controls")]
    pub breakage: Option<Breakage>,
}

impl GpuRenderSettings {
    /// A `width` x `height` frame of `scene` as its `[render]` table sets it (caustics-map
    /// size, maximum tessellation, denoise), with the default choices for the rest: the
    /// trace backend and the underwater beams picked for the device by measurement
    /// ([`crate::autotune`]), and the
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
            caustics_map_method: CausticsMapMethod::Auto,
            layer_images: false,
            #[cfg(feature = "negative-controls")]
            breakage: None,
        }
    }

    /// Whether this frame breaks its pass `which` on purpose (always false without the
    /// `negative-controls` feature).
    pub(crate) fn broken(&self, which: Breakage) -> bool {
        #[cfg(feature = "negative-controls")]
        return self.breakage == Some(which);
        #[cfg(not(feature = "negative-controls"))]
        {
            let _ = which;
            false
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

/// How step 2, the caustics map, finds the water nearest the light at each texel.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CausticsMapMethod {
    /// [`CausticsMapMethod::Raster`] unless tracing measured clearly faster on the device
    /// ([`crate::autotune`]).
    #[default]
    Auto,
    /// The seed's: the water rasterised from the light, then copied into buffers
    /// (`caustics_raster::MapMethod::Raster`).
    Raster,
    /// Each texel's centre ray traced against the water by the frame's tracer
    /// (`caustics_raster::MapMethod::Traced`): no graphics stages, no copy.
    Traced,
}

impl CausticsMapMethod {
    /// The name `--caustics-map-method` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Raster => "raster",
            Self::Traced => "traced",
        }
    }
}

/// How the volumetrics of a camera in the water are made (a camera above the water always
/// gathers them along its refracted rays, `BeamGather`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum UnderwaterBeams {
    /// [`UnderwaterBeams::Hulls`] where the device has tessellation and geometry shaders
    /// (`BeamPass::missing_feature`) unless the gather measured clearly faster on the device
    /// ([`crate::autotune`]), and always with `[render] bounce`; else
    /// [`UnderwaterBeams::Gather`].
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
