//! The validated scene model: what a scene file means once parsed, with every path resolved,
//! every mesh loaded and every number checked. Renderers consume only this.

use std::path::PathBuf;
use std::sync::Arc;

use glam::{Affine3A, EulerRot, Quat, Vec2, Vec3};

pub use crate::medium::Medium;
use crate::mesh::Mesh;

/// A complete, validated scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The camera used when no preset is asked for.
    pub camera: Camera,
    /// Named camera presets (`[camera.presets.NAME]`), e.g. `above` and `below`.
    pub camera_presets: Vec<(String, Camera)>,
    /// The `[render]` settings a preset is shown with, where it changes any
    /// ([`Scene::apply_preset`]), by preset name.
    pub preset_render: Vec<(String, PresetRender)>,
    pub light: Light,
    pub water: Water,
    pub medium: Medium,
    pub objects: Vec<Object>,
    pub render: RenderSettings,
    pub environment: Environment,
    /// The file the scene came from (`None` for the built-in scene); relative paths in it
    /// were resolved against its folder.
    pub source: Option<PathBuf>,
}

impl Scene {
    /// The camera named `name` with the `[render]` settings its preset is shown with applied
    /// to this scene (`bounce`, `max_tessellation`); `None` when there is no such camera.
    /// `"default"` is the `[camera]` table itself, which changes nothing.
    pub fn apply_preset(&mut self, name: &str) -> Option<Camera> {
        let camera = *self.camera_named(name)?;
        if let Some((_, r)) = self.preset_render.iter().find(|(n, _)| n == name) {
            if let Some(bounce) = r.bounce {
                self.render.bounce = bounce;
            }
            if let Some(t) = r.max_tessellation {
                self.render.max_tessellation = t;
            }
        }
        Some(camera)
    }

    /// The camera named `name`; `"default"` is the `[camera]` table itself.
    pub fn camera_named(&self, name: &str) -> Option<&Camera> {
        if name == "default" {
            return Some(&self.camera);
        }
        self.camera_presets
            .iter()
            .find(|(n, _)| n == name)
            .map(|(_, c)| c)
    }
}

/// The `[render]` settings a camera preset changes when it is shown (the chapter's views
/// from below render with the one-bounce beams and their own tessellation limit).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PresetRender {
    pub bounce: Option<bool>,
    pub max_tessellation: Option<u32>,
}

/// A pinhole camera, y up.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub position: Vec3,
    pub look_at: Vec3,
    /// Vertical field of view in degrees, in (0, 180).
    pub fov_y_deg: f32,
}

/// The one light of the scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    /// The sun: `direction` is the unit direction light travels (pointing away from the sun,
    /// so downwards for a sun above the horizon); `irradiance` is W/m^2 on a plane
    /// perpendicular to it.
    Directional { direction: Vec3, irradiance: Vec3 },
    /// A spot light at `position` shining along unit `direction`, with half-angle
    /// `cone_angle_deg` and radiant `intensity` (W/sr), uniform inside the cone.
    Spot {
        position: Vec3,
        direction: Vec3,
        cone_angle_deg: f32,
        intensity: Vec3,
    },
}

/// The water surface and its optical properties.
#[derive(Clone, Debug)]
pub struct Water {
    /// Mean height (y) of the surface.
    pub height: f32,
    /// Centre of the water rectangle in xz.
    pub center: Vec2,
    /// Extent of the water rectangle in x and z (metres, > 0).
    pub size: Vec2,
    /// Vertices per side of the simulation grid (>= 2).
    pub resolution: u32,
    /// Index of refraction per RGB channel (equal channels mean no dispersion).
    pub ior: Vec3,
    pub surface: SurfaceKind,
    /// Simulation time offset in seconds, added to the frame time.
    pub time: f32,
    /// Disturbances dropped on a generated surface (`[[water.ripple]]`), spreading as
    /// damped waves over the pool (`water::ripples`).
    pub ripples: Vec<Ripple>,
}

/// A disturbance dropped on the water: a bump of height `amplitude` (metres, negative for a
/// dip) and Gaussian radius `radius` (metres) at xz `position`, released at rest at `time`
/// on the clock the waves run on (`Water::time` plus the frame time, seconds); it spreads
/// as a damped wave (`water::ripples`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ripple {
    pub position: Vec2,
    pub time: f32,
    pub amplitude: f32,
    pub radius: f32,
}

impl Water {
    /// True when the IOR differs per channel, so light must be traced per channel.
    pub fn has_dispersion(&self) -> bool {
        self.ior.x != self.ior.y || self.ior.y != self.ior.z
    }
}

/// How the water surface is generated.
#[derive(Clone, Debug)]
pub enum SurfaceKind {
    Flat,
    /// A sum of explicitly listed waves.
    Waves(Vec<Wave>),
    /// A Tessendorf FFT ocean.
    Fft(FftOcean),
    /// A triangle mesh loaded from a file, placed as-is in world space.
    Mesh {
        path: PathBuf,
        mesh: Arc<Mesh>,
    },
}

/// One sinusoidal (or Gerstner, with `steepness > 0`) wave.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Wave {
    /// Metres.
    pub amplitude: f32,
    /// Metres, > 0.
    pub wavelength: f32,
    /// Degrees in the xz plane, from +x toward +z.
    pub direction_deg: f32,
    /// Radians.
    pub phase: f32,
    /// Gerstner steepness Q in [0, 1]; 0 gives a plain sine wave.
    pub steepness: f32,
}

/// Which ocean spectrum the FFT ocean uses.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Spectrum {
    Phillips,
    /// JONSWAP with peak enhancement `gamma` (3.3 typical) and `fetch` in metres.
    Jonswap {
        gamma: f32,
        fetch: f32,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FftOcean {
    /// m/s at 10 m, > 0.
    pub wind_speed: f32,
    /// Degrees in the xz plane, from +x toward +z.
    pub wind_direction_deg: f32,
    pub seed: u64,
    /// Horizontal displacement scale (0 = none, ~1 typical).
    pub choppiness: f32,
    pub spectrum: Spectrum,
    /// Side of the periodic simulation tile in metres; the tile repeats over the water.
    pub tile_size: f32,
    /// Overall height scale applied to the spectrum (1 = physical amplitude).
    pub amplitude_scale: f32,
}

/// A scene object: one or more mesh parts under one transform and animation.
#[derive(Clone, Debug)]
pub struct Object {
    /// What the scene file named (`plane`, `box`, `sphere`, `terrain` or a file path).
    pub source: String,
    pub parts: Vec<ObjectPart>,
    pub transform: Transform,
    pub animation: Option<Animation>,
}

impl Object {
    /// The object-to-world transform at frame time `t` seconds (animation included).
    pub fn world_transform(&self, t: f32) -> Affine3A {
        let base = self.transform.matrix();
        match &self.animation {
            None => base,
            Some(a) => a.matrix(t) * base,
        }
    }
}

/// One mesh of an object, with the transform from its glTF node (identity for primitives).
#[derive(Clone, Debug)]
pub struct ObjectPart {
    pub mesh: Arc<Mesh>,
    pub local: Affine3A,
    /// Diffuse albedo per RGB channel in [0, 1].
    pub albedo: Vec3,
}

/// Translation, rotation (Euler degrees, applied x then y then z) and per-axis scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    pub translation: Vec3,
    pub rotation_deg: Vec3,
    pub scale: Vec3,
}

impl Default for Transform {
    fn default() -> Self {
        Self {
            translation: Vec3::ZERO,
            rotation_deg: Vec3::ZERO,
            scale: Vec3::ONE,
        }
    }
}

impl Transform {
    pub fn matrix(&self) -> Affine3A {
        let r = self.rotation_deg * (std::f32::consts::PI / 180.0);
        // Extrinsic x, then y, then z equals intrinsic ZYX composition.
        let q = Quat::from_euler(EulerRot::ZYX, r.z, r.y, r.x);
        Affine3A::from_scale_rotation_translation(self.scale, q, self.translation)
    }
}

/// Rigid animation: a spin about an axis through the object's origin and a vertical bob.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Animation {
    pub spin_axis: Vec3,
    pub spin_deg_per_s: f32,
    pub bob_amplitude: f32,
    /// Seconds, > 0.
    pub bob_period: f32,
}

impl Animation {
    /// The animation's own motion at time `t`: applied after the object's transform, with the
    /// spin about the object's translated origin.
    pub fn matrix(&self, t: f32) -> Affine3A {
        let angle = (self.spin_deg_per_s * t).to_radians();
        let spin = Quat::from_axis_angle(self.spin_axis.normalize_or(Vec3::Y), angle);
        let bob = self.bob_amplitude * (std::f32::consts::TAU * t / self.bob_period).sin();
        Affine3A::from_translation(Vec3::new(0.0, bob, 0.0)) * Affine3A::from_quat(spin)
    }
}

/// `[render]`: sizes and toggles shared by every backend, plus the reference renderer's
/// quality knobs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    /// Caustics map side in texels (GPU path), 16..=4096.
    pub caustics_map: u32,
    /// Maximum hardware tessellation factor (GPU path), 1..=64.
    pub max_tessellation: u32,
    /// One diffuse bounce of caustic light.
    pub bounce: bool,
    /// Caustics from light reflected by the water onto geometry above it.
    pub reflected: bool,
    pub denoise: bool,
    /// Reference renderer: photons traced from the light per frame.
    pub photons: u64,
    /// Reference renderer: gather radius for photon density, in metres (0 = automatic).
    pub kernel_radius: f32,
    pub seed: u64,
    /// Exposure in stops applied before tone mapping.
    pub exposure: f32,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            width: 480,
            height: 270,
            caustics_map: 2048,
            max_tessellation: 16,
            bounce: false,
            reflected: true,
            denoise: true,
            photons: 2_000_000,
            kernel_radius: 0.0,
            seed: 1,
            exposure: 0.0,
        }
    }
}

/// The sky: what the camera sees where no geometry is, and, when `lights_scene` is set, a
/// source of light on diffuse surfaces (shadowed, and through the water surface too). The
/// defaults suit a sun of about 1000 W/m^2.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Environment {
    /// Sky radiance at the horizon and at the zenith, W m^-2 sr^-1, blended by elevation.
    pub sky_horizon: Vec3,
    pub sky_zenith: Vec3,
    /// The sky lights diffuse surfaces (in the environment layer), not only the backdrop.
    pub lights_scene: bool,
}

impl Default for Environment {
    fn default() -> Self {
        Self {
            sky_horizon: Vec3::new(70.0, 80.0, 95.0),
            sky_zenith: Vec3::new(25.0, 45.0, 90.0),
            lights_scene: true,
        }
    }
}

impl Environment {
    /// Sky radiance seen along unit direction `dir`; below the horizon it stays at the
    /// horizon value.
    pub fn sky(&self, dir: Vec3) -> Vec3 {
        let t = dir.y.clamp(0.0, 1.0).sqrt();
        self.sky_horizon.lerp(self.sky_zenith, t)
    }
}
