//! What the viewer shows, without a window: a [`GpuRenderer`] for the scene as the viewer's
//! controls set it, the orbit camera, the frame time, and each frame tone-mapped to 8-bit sRGB
//! RGBA for the window's texture, with its per-pass GPU times.
//!
//! Changing the camera or the clock costs nothing (the renderer takes a new camera per
//! frame, a camera crossing the water surface included). Changing a `[render]` toggle or
//! the caustics-map size makes a new renderer, since those decide which passes exist and the
//! size of their buffers; the old one is dropped first, so the GPU holds one at a time.
//!
//! The image is tone-mapped on the host exactly as `caustics render` writes its PNG
//! (`output::exposure_scale` and `output::tonemap`), so a still frame of the viewer and the
//! PNG of the same settings are the same bytes (`tests`). While the clock runs, the exposure
//! follows the image's log-average luminance smoothly, so the waves do not make it flicker.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::SystemTime;

use anyhow::{Context as _, Result, anyhow, bail};
use caustics_core::image::ImageRgb;
use caustics_core::scene::{self, Camera, LiveControls, Scene, write_live_values};
use caustics_gpu::{Context, PassTime};
use glam::{Vec2, Vec3, Vec4};

use super::orbit::OrbitCamera;
use crate::output;
use caustics_frame::{DebugView, FrameImages, GpuRenderSettings, GpuRenderer};

/// The radiance layer the viewer shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layer {
    Beauty,
    Direct,
    SurfaceCaustics,
    Volumetric,
    Environment,
    /// A debug view of the frame's buffers, drawn on the GPU (display colours, shown
    /// without exposure or tone curve).
    Debug(DebugView),
}

impl Layer {
    pub const ALL: [Layer; 14] = [
        Layer::Beauty,
        Layer::Direct,
        Layer::SurfaceCaustics,
        Layer::Volumetric,
        Layer::Environment,
        Layer::Debug(DebugView::CausticsMapPositions),
        Layer::Debug(DebugView::CausticsMapNormals),
        Layer::Debug(DebugView::TracedHits),
        Layer::Debug(DebugView::GatherCount),
        Layer::Debug(DebugView::GatherNoise),
        Layer::Debug(DebugView::Compression),
        Layer::Debug(DebugView::Tessellation),
        Layer::Debug(DebugView::WaterWireframe),
        Layer::Debug(DebugView::BeamHulls),
    ];

    /// This radiance layer of a frame's images (`None` for a debug view).
    pub fn of(self, images: FrameImages) -> Option<ImageRgb> {
        Some(match self {
            Layer::Beauty => images.beauty,
            Layer::Direct => images.direct,
            Layer::SurfaceCaustics => images.surface_caustics,
            Layer::Volumetric => images.volumetric,
            Layer::Environment => images.environment,
            Layer::Debug(_) => return None,
        })
    }

    pub fn name(self) -> &'static str {
        match self {
            Layer::Beauty => "beauty",
            Layer::Direct => "direct",
            Layer::SurfaceCaustics => "surface caustics",
            Layer::Volumetric => "volumetric",
            Layer::Environment => "environment",
            Layer::Debug(view) => view.name(),
        }
    }
}

/// What needs a new renderer when it changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Toggles {
    /// `[render] bounce`: the one-bounce caustics map and beams.
    pub bounce: bool,
    /// `[render] reflected`: caustics of light the water reflects upwards.
    pub reflected: bool,
    /// `[render] denoise`.
    pub denoise: bool,
    /// Caustics-map side, a power of two from 16 to 4096.
    pub caustics_map: u32,
    /// `[render] max_tessellation`, 1 to 64.
    pub max_tessellation: u32,
}

/// One frame as the window shows it.
pub struct Shown {
    pub width: u32,
    pub height: u32,
    /// `width * height` RGBA8 pixels, sRGB, row 0 at the top, alpha 255.
    pub rgba: Vec<u8>,
    /// Per-pass GPU milliseconds of the frame.
    pub times: Vec<PassTime>,
    /// The frame's GPU span (first command to last), ms.
    pub frame_milliseconds: f64,
    /// Scene time the frame shows, s.
    pub time: f32,
    /// Whether the camera was in the water.
    pub camera_in_water: bool,
}

/// The viewer's state and its renderer.
pub struct ViewerSession {
    ctx: Arc<Context>,
    /// The scene as loaded; `toggles` are applied to a copy for the renderer.
    scene: Scene,
    settings: GpuRenderSettings,
    toggles: Toggles,
    /// The scene values the panel changes live, applied to a copy of `scene`.
    controls: LiveControls,
    /// The scene file's text (the built-in scene's for it), which a save writes the live
    /// values into.
    text: String,
    /// The scene file and its modification time when last read, with `--watch`.
    watched: Option<(PathBuf, Option<SystemTime>)>,
    renderer: Option<GpuRenderer>,
    /// The camera the viewer looks through.
    pub orbit: OrbitCamera,
    /// The camera last set, with its orbit: while the orbit is unmoved, frames render
    /// through this camera itself (the orbit's round trip moves it by a rounding, which
    /// moves silhouettes).
    exact: (OrbitCamera, Camera),
    /// Scene time of the next frame, s (the window's clock sets it).
    pub time: f32,
    /// Whether the clock is stopped: the automatic exposure then follows each frame at
    /// once rather than smoothly.
    pub paused: bool,
    pub layer: Layer,
    /// Exposure offset in stops, on top of the automatic exposure.
    pub exposure_ev: f32,
    /// The smoothed automatic exposure scale of the frames shown so far.
    auto_scale: Option<f32>,
    warnings: Vec<String>,
}

impl ViewerSession {
    /// Makes the renderer for `scene` through `camera` at `settings` (whose `denoise`, map
    /// size and tessellation become the first [`Toggles`], with the scene's bounce and
    /// reflected).
    pub fn new(
        ctx: Arc<Context>,
        scene: &Scene,
        camera: &Camera,
        settings: &GpuRenderSettings,
        exposure_ev: f32,
    ) -> Result<Self> {
        let toggles = Toggles {
            bounce: scene.render.bounce,
            reflected: scene.render.reflected,
            denoise: settings.denoise,
            caustics_map: settings.caustics_map,
            max_tessellation: settings.max_tessellation,
        };
        let text = match &scene.source {
            Some(path) => std::fs::read_to_string(path)
                .with_context(|| format!("reading the scene file `{}`", path.display()))?,
            None => scene::DEFAULT_SCENE_TOML.to_string(),
        };
        let mut session = Self {
            ctx,
            scene: scene.clone(),
            settings: *settings,
            toggles,
            controls: LiveControls::of(scene),
            text,
            watched: None,
            renderer: None,
            orbit: OrbitCamera::from_camera(camera),
            exact: (OrbitCamera::from_camera(camera), *camera),
            time: 0.0,
            paused: false,
            layer: Layer::Beauty,
            exposure_ev,
            auto_scale: None,
            warnings: Vec::new(),
        };
        session.rebuild()?;
        Ok(session)
    }

    /// Looks through `camera` (a preset, say): the orbit becomes its orbit.
    pub fn set_camera(&mut self, camera: &Camera) {
        self.orbit = OrbitCamera::from_camera(camera);
        self.exact = (self.orbit, *camera);
    }

    /// The camera of the next frame: the one last set while the orbit has not moved since,
    /// else the orbit's.
    pub fn camera(&self) -> Camera {
        if self.orbit == self.exact.0 {
            self.exact.1
        } else {
            self.orbit.camera()
        }
    }

    /// The GPU context the frames render on.
    pub fn context(&self) -> &Arc<Context> {
        &self.ctx
    }

    /// The scene as loaded.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn toggles(&self) -> Toggles {
        self.toggles
    }

    /// The renderer's warnings (what it leaves out of the scene as set).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The trace backend the frames use.
    pub fn trace_backend(&self) -> Option<caustics_gpu::TraceBackend> {
        self.renderer.as_ref().map(GpuRenderer::trace_backend)
    }

    /// Image size of the frames.
    pub fn size(&self) -> (u32, u32) {
        (self.settings.width, self.settings.height)
    }

    /// Sets the toggles; a change makes a new renderer. On an error (a map size that is not
    /// a power of two from 16 to 4096, a tessellation outside 1 to 64, or a renderer that
    /// cannot be made) the toggles stay as they were and the old renderer is made again.
    pub fn set_toggles(&mut self, toggles: Toggles) -> Result<()> {
        if toggles == self.toggles && self.renderer.is_some() {
            return Ok(());
        }
        if !(16..=4096).contains(&toggles.caustics_map) || !toggles.caustics_map.is_power_of_two() {
            anyhow::bail!(
                "caustics map {}: must be a power of two from 16 to 4096",
                toggles.caustics_map
            );
        }
        if !(1..=64).contains(&toggles.max_tessellation) {
            anyhow::bail!(
                "max tessellation {}: must be from 1 to 64",
                toggles.max_tessellation
            );
        }
        let old = self.toggles;
        self.toggles = toggles;
        self.rebuild_or_undo(|s| s.toggles = old)
    }

    /// Makes the renderer of the values just set; on an error `undo` puts the old ones back
    /// and their renderer is made again.
    fn rebuild_or_undo(&mut self, undo: impl FnOnce(&mut Self)) -> Result<()> {
        if let Err(e) = self.rebuild() {
            undo(self);
            self.rebuild()
                .context("the previous settings no longer render either")?;
            return Err(e);
        }
        Ok(())
    }

    /// The live scene values in force.
    pub fn controls(&self) -> LiveControls {
        self.controls
    }

    /// Sets the live scene values (the light, the medium, the water, the wind, the objects'
    /// motion); a change makes a new renderer. On an error (a value out of range, or a
    /// renderer that cannot be made) the values stay as they were.
    pub fn set_controls(&mut self, controls: LiveControls) -> Result<()> {
        if controls == self.controls && self.renderer.is_some() {
            return Ok(());
        }
        controls.apply(&self.scene).map_err(|e| anyhow!(e))?;
        let old = self.controls;
        self.controls = controls;
        self.rebuild_or_undo(|s| s.controls = old)
    }

    /// Where the centre of the pixel holding point `(x, y)` of the view (in pixels) looks at
    /// the water's mean plane (xz), inside the water's rectangle; `None` outside the view,
    /// or where its ray misses the plane or the water.
    pub fn water_point(&self, x: f32, y: f32) -> Option<Vec2> {
        let camera = self.camera();
        let (w, h) = self.size();
        let basis = caustics_raster::PinholeCamera {
            position: camera.position,
            look_at: camera.look_at,
            up: Vec3::Y,
            fov_y_deg: camera.fov_y_deg,
        }
        .basis(w, h)
        .ok()?;
        if !(x >= 0.0 && y >= 0.0 && x < w as f32 && y < h as f32) {
            return None;
        }
        let d = basis.pixel_direction(x as u32, y as u32, w, h);
        let water = &self.scene.water;
        let t = (water.height - basis.origin.y) / d.y;
        if !(t > 0.0 && t.is_finite()) {
            return None;
        }
        let p = basis.origin + t * d;
        let local = (Vec2::new(p.x, p.z) - water.center).abs();
        (local.cmple(0.5 * water.size).all()).then_some(Vec2::new(p.x, p.z))
    }

    /// Drops a ripple ([`DROP_AMPLITUDE`], two grid cells wide) at each xz point of `at`
    /// now (the clock's time on the waves' clock), where the water's grid spreads them
    /// (`caustics_core::water::ripples`); one new renderer, as the live controls make. A
    /// mesh water surface has no grid for them: an error, the scene unchanged.
    pub fn drop_ripples(&mut self, at: &[Vec2]) -> Result<()> {
        let water = &self.scene.water;
        if matches!(
            water.surface,
            caustics_core::scene::SurfaceKind::Mesh { .. }
        ) {
            bail!("a mesh water surface has no grid for ripples to spread over");
        }
        let cell = (water.size / (water.resolution.max(2) - 1) as f32).max_element();
        let time = (water.time + self.time).max(0.0);
        let before = water.ripples.len();
        self.scene
            .water
            .ripples
            .extend(at.iter().map(|&position| caustics_core::scene::Ripple {
                position,
                time,
                amplitude: DROP_AMPLITUDE,
                radius: 2.0 * cell,
            }));
        self.rebuild_or_undo(|s| s.scene.water.ripples.truncate(before))
    }

    /// Removes every ripple, the scene file's and those dropped (a new renderer).
    pub fn clear_ripples(&mut self) -> Result<()> {
        if self.scene.water.ripples.is_empty() {
            return Ok(());
        }
        let old = std::mem::take(&mut self.scene.water.ripples);
        self.rebuild_or_undo(|s| s.scene.water.ripples = old)
    }

    /// The scene as the controls and toggles set it, as a renderer and a saved file take it.
    fn live_scene(&self) -> Result<Scene> {
        let mut scene = self.controls.apply(&self.scene).map_err(|e| anyhow!(e))?;
        scene.render.bounce = self.toggles.bounce;
        scene.render.reflected = self.toggles.reflected;
        scene.render.denoise = self.toggles.denoise;
        scene.render.caustics_map = self.toggles.caustics_map;
        scene.render.max_tessellation = self.toggles.max_tessellation;
        Ok(scene)
    }

    /// Writes the scene as shown (its file with the live values and toggles written in,
    /// comments kept) to `path`, atomically. Relative paths in the scene (glTF objects) are
    /// resolved from the saved file's folder, so save beside the scene file; the built-in
    /// scene references no file.
    pub fn save_scene(&self, path: &Path) -> Result<()> {
        let scene = self.live_scene()?;
        let text = write_live_values(&self.text, &self.scene, &scene, Some(&self.controls))
            .map_err(|e| anyhow!(e))
            .context("writing the live values into the scene file")?;
        output::write_atomically(path, |w| Ok(w.write_all(text.as_bytes())?))
            .with_context(|| format!("saving the scene to `{}`", path.display()))
    }

    /// Watches the scene file: [`ViewerSession::reload_if_changed`] then reloads it when it
    /// changes on disk. Errors for the built-in scene, which has no file.
    pub fn watch(&mut self) -> Result<()> {
        let path =
            self.scene.source.clone().context(
                "--watch needs a scene file (`--scene FILE`): the built-in scene has none",
            )?;
        let modified = std::fs::metadata(&path).and_then(|m| m.modified()).ok();
        self.watched = Some((path, modified));
        Ok(())
    }

    /// With [`ViewerSession::watch`], reloads the scene file if it changed since it was last
    /// read: its values replace the live ones and the toggles, the camera, clock and layer
    /// stay. Returns what happened, for the window to show (`None`: nothing changed). A file
    /// that does not parse (being saved, say) keeps the scene shown and says why.
    pub fn reload_if_changed(&mut self) -> Option<String> {
        let (path, seen) = self.watched.clone()?;
        let modified = std::fs::metadata(&path).and_then(|m| m.modified()).ok();
        if modified == seen {
            return None;
        }
        self.watched = Some((path.clone(), modified));
        let (scene, text) = match scene::load_with_text(&path) {
            Ok(loaded) => loaded,
            Err(e) => return Some(format!("`{}` not reloaded: {e}", path.display())),
        };
        let old = (
            self.scene.clone(),
            self.text.clone(),
            self.controls,
            self.toggles,
        );
        self.controls = LiveControls::of(&scene);
        self.toggles = Toggles {
            bounce: scene.render.bounce,
            reflected: scene.render.reflected,
            denoise: scene.render.denoise,
            caustics_map: scene.render.caustics_map,
            max_tessellation: scene.render.max_tessellation,
        };
        self.scene = scene;
        self.text = text;
        match self.rebuild() {
            Ok(()) => Some(format!("reloaded `{}`", path.display())),
            Err(e) => {
                (self.scene, self.text, self.controls, self.toggles) = old;
                let _ = self.rebuild();
                Some(format!("`{}` not reloaded: {e:#}", path.display()))
            }
        }
    }

    /// Makes the renderer of the current controls and toggles (dropping the old one first).
    fn rebuild(&mut self) -> Result<()> {
        self.renderer = None;
        // The renderer takes bounce and reflected from the scene, the others from its
        // settings.
        let scene = self.live_scene()?;
        let settings = GpuRenderSettings {
            caustics_map: self.toggles.caustics_map,
            max_tessellation: self.toggles.max_tessellation,
            denoise: self.toggles.denoise,
            ..self.settings
        };
        let renderer = GpuRenderer::new(self.ctx.clone(), &scene, &self.camera(), &settings)
            .with_context(|| {
                format!(
                    "the GPU path cannot run on `{}` with these settings",
                    self.ctx.device_info().name
                )
            })?;
        self.warnings = renderer.warnings();
        self.settings = settings;
        self.renderer = Some(renderer);
        Ok(())
    }

    /// Renders the frame at the current time through the orbit camera and tone-maps the
    /// shown layer.
    pub fn render(&mut self) -> Result<Shown> {
        let camera = self.camera();
        let time = self.time;
        let renderer = self
            .renderer
            .as_mut()
            .context("the viewer has no renderer (an earlier error)")?;
        renderer.set_camera(&camera)?;
        let (w, h) = (self.settings.width, self.settings.height);
        let (image, times, frame_milliseconds) = match self.layer {
            // The beauty alone: one buffer read back, not every layer.
            Layer::Beauty => {
                let times = renderer.run_frame(time)?;
                let pixels: Vec<Vec4> = self
                    .ctx
                    .read_back(renderer.beauty())
                    .context("reading the frame back")?;
                let mut image = ImageRgb::new(w, h, Vec3::ZERO);
                for (p, v) in image.pixels.iter_mut().zip(&pixels) {
                    *p = v.truncate();
                }
                (image, times, renderer.frame_milliseconds().unwrap_or(0.0))
            }
            Layer::Debug(view) => {
                let times = renderer.run_frame(time)?;
                let image = renderer.debug_view(view)?;
                let span = renderer.frame_milliseconds().unwrap_or(0.0);
                // Display colours: encoded for the screen as they are.
                let rgba = image
                    .pixels
                    .iter()
                    .flat_map(|p| {
                        let [r, g, b] = p.to_array().map(|c| (srgb(c) * 255.0 + 0.5) as u8);
                        [r, g, b, 255]
                    })
                    .collect();
                return Ok(Shown {
                    width: w,
                    height: h,
                    rgba,
                    times,
                    frame_milliseconds: span,
                    time,
                    camera_in_water: renderer.camera_in_water(),
                });
            }
            layer => {
                let images = renderer.render_frame(time)?;
                let (times, span) = (images.times.clone(), images.frame_milliseconds);
                let image = layer.of(images).expect("a radiance layer");
                (image, times, span)
            }
        };
        let camera_in_water = renderer.camera_in_water();
        // Automatic exposure as the PNG's, smoothed in stops while the clock runs.
        let target = output::exposure_scale(&image, 0.0);
        let scale = match self.auto_scale {
            Some(previous) if !self.paused => (0.8 * previous.ln() + 0.2 * target.ln()).exp(),
            _ => target,
        };
        self.auto_scale = Some(scale);
        let rgb = output::tonemap(&image, scale * self.exposure_ev.exp2());
        let mut rgba = Vec::with_capacity(rgb.len() / 3 * 4);
        for px in rgb.chunks_exact(3) {
            rgba.extend_from_slice(&[px[0], px[1], px[2], 255]);
        }
        Ok(Shown {
            width: w,
            height: h,
            rgba,
            times,
            frame_milliseconds,
            time,
            camera_in_water,
        })
    }
}
/// The height of a ripple dropped by [`ViewerSession::drop_ripples`], metres.
pub const DROP_AMPLITUDE: f32 = 0.02;

/// The sRGB encoding of a display value in 0..1.
fn srgb(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.003_130_8 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

// The window renders on a thread of its own, which owns the session.
const _: () = {
    const fn assert_send<T: Send>() {}
    assert_send::<ViewerSession>();
};
