//! `caustics-reference`: the CPU reference renderer, the oracle the GPU pipeline is checked
//! against.
//!
//! Inputs: a validated [`Scene`], a [`Camera`], a frame time and [`RenderOptions`].
//! Output: [`Layers`], linear radiance (W m^-2 sr^-1) split by the light's path so that
//! `beauty = direct + surface_caustics + volumetric + environment`, plus depth, normal and
//! albedo.
//!
//! It estimates the same integrals as the GPU method independently:
//! - Photons are traced from the light through the water surface (Fresnel-split into
//!   reflected and refracted photons, TIR handled, per channel under dispersion) to the first
//!   diffuse surface, with an optional bounce. Their water segments are beams. The bounce is
//!   diffuse ([`BounceLobe::Diffuse`], the physical default for the scenes' Lambertian
//!   surfaces) or a mirror about the hit's shading normal ([`BounceLobe::Mirror`]), the
//!   seed paper's one-bounce caustics map, so that the GPU's one-bounce splat and beams can be
//!   checked against the reference at the same settings.
//! - Light tracing: where the camera sees a surface or a stretch of water along a straight
//!   line (no specular vertex on the camera side), each photon hit is connected to the
//!   camera, and each beam is splatted into the image with equiangular samples towards the
//!   camera, about one per pixel it crosses. For a delta light this is unbiased; the stretch
//!   of water within a small ball about the camera is left to the fluence grid, which keeps
//!   the variance bounded (see `near_camera_radius`).
//! - Photon density: where the camera path reaches a surface or the water through the water
//!   surface (a specular vertex), no unbiased connection exists, so surface irradiance is a
//!   kernel estimate from the stored photon hits ([`density::PhotonMap`]) and in-scattering
//!   is gathered from a fluence grid built from the beams ([`density::FluenceGrid`]).
//! - Camera paths follow specular reflection and refraction at the water deterministically
//!   (split, not sampled) and evaluate direct light with shadow rays and the sky.
//!
//! Every random decision comes from a PCG stream keyed by the seed and the work item, so a
//! render is reproducible bit for bit whatever the thread count.

mod camera;
pub mod density;
mod frame;
mod paths;
mod photons;

use std::sync::atomic::{AtomicU64, Ordering};

use caustics_core::image::{Image, ImageRgb};
use caustics_core::scene::{Camera, Scene};
use glam::Vec3;

pub use camera::PinholeCamera;
pub use frame::{FrameScene, MASK_OBJECTS, MASK_WATER};
pub use photons::{PhotonStats, SurfaceHit};

/// Quality and framing of one reference render.
#[derive(Clone, Copy, Debug)]
pub struct RenderOptions {
    pub width: u32,
    pub height: u32,
    /// Photons emitted from the light.
    pub photons: u64,
    /// Gather radius in metres for photon density; 0 picks one from the photon density.
    pub kernel_radius: f32,
    /// Camera samples per pixel (stratified) for the camera-path part.
    pub samples_per_pixel: u32,
    pub seed: u64,
    /// Frame time in seconds (water simulation and object animation).
    pub time: f32,
    /// One bounce of caustic light, with the lobe `bounce_lobe`.
    pub bounce: bool,
    /// How the bounced light leaves the surface it met.
    pub bounce_lobe: BounceLobe,
    /// Caustics from light reflected by the water surface.
    pub reflected: bool,
    /// How photon origins are sampled on the light.
    pub sampler: Sampler,
    /// Only every `beam_stride`-th photon splats its beams to an underwater camera and adds
    /// them to the fluence grid, with `beam_stride` times the weight. A beam costs a
    /// visibility ray per pixel it crosses, or a grid cell per few centimetres, while a
    /// surface hit costs one ray, so this balances the noise of the volumetric and surface
    /// layers for the time spent.
    pub beam_stride: u64,
}

/// The direction a bounced photon leaves in; either way it carries flux * albedo.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BounceLobe {
    /// Cosine-distributed about the geometric normal: a Lambertian surface, the physical
    /// default.
    #[default]
    Diffuse,
    /// The incoming direction mirrored about the hit's shading normal, as the GPU's
    /// one-bounce caustics map (the seed paper's) traces it: not physical for a diffuse
    /// surface, but the oracle for that map's splat and beams.
    Mirror,
}

/// Photon emission sampling.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sampler {
    /// Randomised quasi-Monte Carlo (a rotated R2 sequence): the default, errors fall faster
    /// than 1/sqrt(photons).
    Stratified,
    /// Independent uniform samples: plain Monte Carlo, errors fall as 1/sqrt(photons).
    Random,
}

impl RenderOptions {
    /// The options a scene's `[render]` table asks for, at frame time `time`.
    pub fn from_scene(scene: &Scene, time: f32) -> Self {
        let r = &scene.render;
        Self {
            width: r.width,
            height: r.height,
            photons: r.photons,
            kernel_radius: r.kernel_radius,
            samples_per_pixel: 64,
            seed: r.seed,
            time,
            bounce: r.bounce,
            bounce_lobe: BounceLobe::Diffuse,
            reflected: r.reflected,
            sampler: Sampler::Stratified,
            beam_stride: 4,
        }
    }
}

/// The output of a render: radiance layers and auxiliary buffers, all `width x height`.
#[derive(Clone, Debug)]
pub struct Layers {
    pub beauty: ImageRgb,
    /// Light that reached a surface from the light without meeting the water surface.
    pub direct: ImageRgb,
    /// Light refracted or reflected by the water surface onto a surface (with the optional
    /// bounce of that light).
    pub surface_caustics: ImageRgb,
    /// Light single-scattered in the underwater medium.
    pub volumetric: ImageRgb,
    /// The sky, seen directly or through the water surface.
    pub environment: ImageRgb,
    /// Path length in metres from the camera to the first diffuse surface along the camera
    /// ray (following refraction at the water); infinity where only sky is seen.
    pub depth: Image<f32>,
    /// World-space normal of that surface, facing the camera path; zero for sky.
    pub normal: ImageRgb,
    /// Diffuse albedo of that surface; zero for sky.
    pub albedo: ImageRgb,
    pub stats: RenderStats,
}

/// What a render did, for reports and tests.
#[derive(Clone, Copy, Debug, Default)]
pub struct RenderStats {
    pub photons: PhotonStats,
    pub kernel_radius: f32,
    pub seconds: f64,
}

/// Why a reference render cannot run.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error(
        "the light is below the water surface: the reference renderer needs the light above \
         the water; move `light.position` above `water.height`"
    )]
    LightUnderWater,
    #[error(
        "the sun shines upwards or along the horizon (light.direction y = {0}): give it a \
         downward direction, y < 0, the way its light travels"
    )]
    SunNotAbove(f32),
    #[error("image size {0}x{1} is empty: width and height must be at least 1")]
    EmptyImage(u32, u32),
    #[error("the camera `{0}` looks at its own position: move `look_at` away from `position`")]
    DegenerateCamera(String),
}

/// Progress of a render in [0, 1], reported from worker threads.
pub struct Progress<'a> {
    total: u64,
    done: AtomicU64,
    callback: &'a (dyn Fn(f64) + Sync),
}

impl<'a> Progress<'a> {
    pub fn new(total: u64, callback: &'a (dyn Fn(f64) + Sync)) -> Self {
        Self {
            total: total.max(1),
            done: AtomicU64::new(0),
            callback,
        }
    }

    pub fn advance(&self, amount: u64) {
        let done = self.done.fetch_add(amount, Ordering::Relaxed) + amount;
        (self.callback)((done as f64 / self.total as f64).min(1.0));
    }
}

/// Renders `scene` as `camera` sees it. `progress` receives the completed fraction.
pub fn render(
    scene: &Scene,
    camera: &Camera,
    options: &RenderOptions,
    progress: &(dyn Fn(f64) + Sync),
) -> Result<Layers, RenderError> {
    let start = std::time::Instant::now();
    if options.width == 0 || options.height == 0 {
        return Err(RenderError::EmptyImage(options.width, options.height));
    }
    let cam = PinholeCamera::new(camera, options.width, options.height)
        .ok_or_else(|| RenderError::DegenerateCamera(format!("{:?}", camera.position)))?;
    let frame = FrameScene::build(scene, options.time);
    if frame.light_under_water() {
        return Err(RenderError::LightUnderWater);
    }
    if let caustics_core::scene::Light::Directional { direction, .. } = frame.light
        && direction.y >= -1e-3
    {
        return Err(RenderError::SunNotAbove(direction.y));
    }
    // Photons dominate the cost; camera paths are weighted as a tenth of it.
    let camera_work = options.width as u64 * options.height as u64;
    let progress = Progress::new(options.photons + camera_work, progress);

    let traced = photons::trace(&frame, &cam, options, &progress);
    let kernel_radius = if options.kernel_radius > 0.0 {
        options.kernel_radius
    } else {
        density::auto_kernel_radius(&frame, options.photons)
    };
    let photon_map = density::PhotonMap::build(&traced.hits, kernel_radius);
    let fluence = frame.medium.scatters().then(|| {
        density::FluenceGrid::build(
            &frame,
            &traced.beams,
            options.beam_stride.max(1) as f32,
            kernel_radius,
        )
    });
    let gathered = paths::trace(
        &frame,
        &cam,
        options,
        &photon_map,
        fluence.as_ref(),
        &progress,
    );

    let mut surface_caustics = traced.surface_caustics;
    accumulate(&mut surface_caustics, &gathered.surface_caustics);
    let mut volumetric = traced.volumetric;
    accumulate(&mut volumetric, &gathered.volumetric);
    let mut beauty = gathered.direct.clone();
    for layer in [&surface_caustics, &volumetric, &gathered.environment] {
        accumulate(&mut beauty, layer);
    }
    Ok(Layers {
        beauty,
        direct: gathered.direct,
        surface_caustics,
        volumetric,
        environment: gathered.environment,
        depth: gathered.depth,
        normal: gathered.normal,
        albedo: gathered.albedo,
        stats: RenderStats {
            photons: traced.stats,
            kernel_radius,
            seconds: start.elapsed().as_secs_f64(),
        },
    })
}

/// Radius of the ball about the camera inside which in-scattering is gathered from the
/// fluence grid instead of light-traced.
///
/// A light tracer's variance for beams passing a pinhole camera grows like the integral of
/// ds/s over the distance s from the camera, which diverges at the camera. Handing the
/// innermost stretch of every eye ray to the (biased, but smooth) grid estimate bounds the
/// variance; the ball holds a few percent of a typical eye ray, so the bias it adds is small.
pub(crate) fn near_camera_radius(frame: &FrameScene) -> f32 {
    0.02 * frame.scene_radius()
}

/// Adds `b` into `a` pixel by pixel.
pub(crate) fn accumulate(a: &mut ImageRgb, b: &ImageRgb) {
    for (x, y) in a.pixels.iter_mut().zip(&b.pixels) {
        *x += *y;
    }
}

/// A black image of the render size.
pub(crate) fn black(options: &RenderOptions) -> ImageRgb {
    Image::new(options.width, options.height, Vec3::ZERO)
}
