//! The viewer's window: winit, with egui drawn by wgpu on Vulkan (its own device, beside the
//! renderer's). Each frame the [`ViewerSession`] renders on the renderer's device, its image
//! comes back to the host tone-mapped and goes into an egui texture shown beside the
//! controls. The copy through the host is the simple way to join two devices; sharing the
//! renderer's device with wgpu (DESIGN.md) would save it and is left for later.
//!
//! Controls: drag the image to orbit, the wheel to dolly, W/A/S/D/Q/E to fly (Shift for
//! faster), Space to pause the clock, and the panel for the camera presets, the layer shown,
//! the exposure, the `[render]` toggles, the caustics-map size and the tessellation, with
//! the last frame's GPU time per pass. A new GPU frame is rendered whenever the clock runs,
//! the camera moves or a setting changes; otherwise the last one stays on screen.

use std::num::NonZeroU32;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Result, anyhow};
use caustics_core::scene::Camera;
use egui::{ColorImage, TextureHandle, TextureOptions, ViewportId};
use winit::application::ApplicationHandler;
use winit::event::WindowEvent;
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::window::{Window, WindowId};

use super::session::{Layer, Shown, ViewerSession};

/// DejaVu Sans (assets/DejaVuSans-LICENSE.txt): egui 0.38's default fonts do not resolve
/// from this workspace's registry.
const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// How the window run ends besides its close button.
#[derive(Clone, Debug, Default)]
pub struct WindowOptions {
    /// Close after this many window frames have shown a rendered frame (scripts and
    /// tests); while the clock runs each window frame renders a new one.
    pub frames: Option<u32>,
    /// At exit, write the last rendered frame (the layer shown, tone-mapped as shown) here
    /// as a PNG.
    pub save: Option<PathBuf>,
}

/// Connects to the display, before anything slow is made: the error says what to do
/// without one.
pub fn connect() -> Result<EventLoop<()>> {
    EventLoop::new().map_err(|e| {
        anyhow!(
            "the viewer cannot open a window ({}); it needs a display (X11 with DISPLAY set, \
             or Wayland with WAYLAND_DISPLAY): without one, run it under `xvfb-run`, or use \
             `caustics render`, which needs none",
            e.to_string().trim_end_matches('.')
        )
    })
}

/// Opens the window on `event_loop` ([`connect`]) and runs until it is closed (or
/// `options.frames` have been shown).
pub fn run(
    event_loop: EventLoop<()>,
    session: ViewerSession,
    options: WindowOptions,
) -> Result<()> {
    event_loop.set_control_flow(ControlFlow::Poll);
    let presets = std::iter::once(("default".to_string(), session.scene().camera))
        .chain(session.scene().camera_presets.iter().cloned())
        .collect();
    let mut app = App {
        session,
        options,
        presets,
        gfx: None,
        error: None,
        last_tick: Instant::now(),
        dirty: true,
        frames_shown: 0,
        last: None,
        message: None,
        fps: 0.0,
    };
    event_loop
        .run_app(&mut app)
        .map_err(|e| anyhow!("the viewer's event loop failed: {e}"))?;
    if let Some(e) = app.error {
        return Err(e);
    }
    if let (Some(path), Some(last)) = (&app.options.save, &app.last) {
        write_rgba_png(path, last)?;
        eprintln!("wrote {}", path.display());
    }
    Ok(())
}

/// Writes a shown frame's RGBA as an 8-bit sRGB RGB PNG (as `render` writes its PNG).
pub fn write_rgba_png(path: &std::path::Path, shown: &Shown) -> Result<()> {
    let rgb: Vec<u8> = shown
        .rgba
        .chunks_exact(4)
        .flat_map(|p| [p[0], p[1], p[2]])
        .collect();
    crate::output::write_srgb_png(path, shown.width, shown.height, &rgb)
}

/// The window and what draws into it.
struct Gfx {
    window: Arc<Window>,
    painter: egui_wgpu::winit::Painter,
    egui: egui_winit::State,
    texture: Option<TextureHandle>,
}

struct App {
    session: ViewerSession,
    options: WindowOptions,
    /// The scene's cameras, `default` first.
    presets: Vec<(String, Camera)>,
    gfx: Option<Gfx>,
    /// The first error, which ends the run.
    error: Option<anyhow::Error>,
    last_tick: Instant,
    /// A new GPU frame is needed (camera, setting or layer changed).
    dirty: bool,
    frames_shown: u32,
    /// The last rendered frame (its times are shown; `save` writes it).
    last: Option<Shown>,
    /// A setting that could not be applied, shown until the next change.
    message: Option<String>,
    /// Rendered frames per second, smoothed.
    fps: f32,
}

impl App {
    fn create_gfx(&mut self, event_loop: &ActiveEventLoop) -> Result<Gfx> {
        let (w, h) = self.session.size();
        let attributes = Window::default_attributes()
            .with_title("caustics view")
            // The panel (300 wide) and the image beside it, which is scaled to fit.
            .with_inner_size(winit::dpi::LogicalSize::new(
                (w + 300).clamp(900, 1600),
                (h + 20).clamp(620, 900),
            ));
        let window = Arc::new(
            event_loop
                .create_window(attributes)
                .map_err(|e| anyhow!("the viewer cannot open a window: {e}"))?,
        );
        let ctx = egui::Context::default();
        let mut fonts = egui::FontDefinitions::empty();
        fonts.font_data.insert(
            "DejaVuSans".to_owned(),
            Arc::new(egui::FontData::from_static(FONT)),
        );
        for family in [egui::FontFamily::Proportional, egui::FontFamily::Monospace] {
            fonts
                .families
                .entry(family)
                .or_default()
                .push("DejaVuSans".to_owned());
        }
        ctx.set_fonts(fonts);
        let mut config = egui_wgpu::WgpuConfiguration::default();
        if let egui_wgpu::WgpuSetup::CreateNew(create) = &mut config.wgpu_setup {
            create.instance_descriptor.backends = wgpu::Backends::VULKAN;
        }
        let mut painter = pollster::block_on(egui_wgpu::winit::Painter::new(
            ctx.clone(),
            config,
            false,
            egui_wgpu::RendererOptions::default(),
        ));
        pollster::block_on(painter.set_window(ViewportId::ROOT, Some(window.clone())))
            .map_err(|e| anyhow!("the viewer cannot draw into its window through wgpu: {e}"))?;
        let egui = egui_winit::State::new(
            ctx,
            ViewportId::ROOT,
            event_loop,
            Some(window.scale_factor() as f32),
            None,
            painter.max_texture_side(),
        );
        Ok(Gfx {
            window,
            painter,
            egui,
            texture: None,
        })
    }

    /// One window frame: maybe a new GPU frame, then the UI.
    fn redraw(&mut self, event_loop: &ActiveEventLoop) -> Result<()> {
        let now = Instant::now();
        let dt = (now - self.last_tick).as_secs_f32();
        self.last_tick = now;
        if !self.session.paused {
            self.session.advance(dt);
            self.dirty = true;
        }
        let info = self.info_lines();
        let Some(gfx) = self.gfx.as_mut() else {
            return Ok(());
        };
        let input = gfx.egui.take_egui_input(&gfx.window);
        let ctx = gfx.egui.egui_ctx().clone();
        // The UI edits a copy of the view state; changes are applied after the pass.
        let mut ui_state = UiState {
            orbit: self.session.orbit,
            paused: self.session.paused,
            speed: self.session.speed,
            time: self.session.time,
            layer: self.session.layer,
            exposure_ev: self.session.exposure_ev,
            toggles: self.session.toggles(),
            preset: None,
        };
        let texture = gfx.texture.clone();
        let warnings = self.session.warnings().to_vec();
        let message = self.message.clone();
        let times = self
            .last
            .as_ref()
            .map(|l| (l.times.clone(), l.frame_milliseconds))
            .unwrap_or_default();
        let presets = &self.presets;
        let full = ctx.run_ui(input, |ui| {
            controls(
                ui,
                &mut ui_state,
                presets,
                &info,
                &warnings,
                message.as_deref(),
                &times,
            );
            image_view(ui, &mut ui_state, texture.as_ref());
        });
        gfx.egui
            .handle_platform_output(&gfx.window, full.platform_output.clone());

        // Apply what the UI changed.
        let changed_view = ui_state.orbit != self.session.orbit
            || ui_state.layer != self.session.layer
            || ui_state.exposure_ev != self.session.exposure_ev
            || ui_state.time != self.session.time;
        self.session.orbit = ui_state.orbit;
        if let Some(i) = ui_state.preset {
            self.session.set_camera(&self.presets[i].1);
        }
        self.session.paused = ui_state.paused;
        self.session.speed = ui_state.speed;
        self.session.time = ui_state.time;
        self.session.layer = ui_state.layer;
        self.session.exposure_ev = ui_state.exposure_ev;
        if ui_state.toggles != self.session.toggles() {
            self.message = self
                .session
                .set_toggles(ui_state.toggles)
                .err()
                .map(|e| format!("{e:#}"));
            self.dirty = true;
        }
        if changed_view || ui_state.preset.is_some() {
            self.dirty = true;
        }

        let gfx = self.gfx.as_mut().expect("the window exists");
        let primitives = ctx.tessellate(full.shapes, full.pixels_per_point);
        let mut textures_delta = full.textures_delta;
        gfx.painter.paint_and_update_textures(
            ViewportId::ROOT,
            full.pixels_per_point,
            [0.1, 0.1, 0.1, 1.0],
            &primitives,
            &mut textures_delta,
            Vec::new(),
            &gfx.window,
        );

        if self.dirty {
            self.dirty = false;
            let start = Instant::now();
            let shown = self.session.render()?;
            let seconds = start.elapsed().as_secs_f32().max(1e-6);
            self.fps = if self.fps == 0.0 {
                1.0 / seconds
            } else {
                0.9 * self.fps + 0.1 / seconds
            };
            let image = ColorImage::from_rgba_unmultiplied(
                [shown.width as usize, shown.height as usize],
                &shown.rgba,
            );
            match &mut gfx.texture {
                Some(t) => t.set(image, TextureOptions::LINEAR),
                None => {
                    gfx.texture = Some(ctx.load_texture("frame", image, TextureOptions::LINEAR))
                }
            }
            self.last = Some(shown);
        }
        // A window frame that showed a rendered frame (the texture painted above is the
        // previous render's: the count starts with the first one on screen).
        if texture.is_some() {
            self.frames_shown += 1;
            if self.options.frames.is_some_and(|n| self.frames_shown >= n) {
                event_loop.exit();
            }
        }
        Ok(())
    }

    fn info_lines(&self) -> Vec<String> {
        let ctx = self.session.context();
        let (w, h) = self.session.size();
        let mut lines = vec![
            format!("device: {}", ctx.device_info().name),
            format!(
                "trace: {}",
                self.session
                    .trace_backend()
                    .map_or("-".to_string(), |b| b.to_string())
            ),
            format!("image: {w}x{h}"),
            format!("frames per second: {:.2}", self.fps),
        ];
        if let Some(last) = &self.last {
            lines.push(format!(
                "t = {:.2} s, camera {} the water",
                last.time,
                if last.camera_in_water { "in" } else { "above" }
            ));
        }
        lines
    }
}

/// What the UI may change in a pass.
struct UiState {
    orbit: super::orbit::OrbitCamera,
    paused: bool,
    speed: f32,
    time: f32,
    layer: Layer,
    exposure_ev: f32,
    toggles: super::session::Toggles,
    /// A camera preset picked this pass.
    preset: Option<usize>,
}

/// The side panel.
fn controls(
    ui: &mut egui::Ui,
    s: &mut UiState,
    presets: &[(String, Camera)],
    info: &[String],
    warnings: &[String],
    message: Option<&str>,
    (times, span): &(Vec<caustics_gpu::PassTime>, f64),
) {
    egui::Panel::left("controls")
        .resizable(false)
        .exact_size(290.0)
        .show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                ui.heading("caustics");
                for line in info {
                    ui.label(line);
                }
                ui.separator();
                ui.horizontal(|ui| {
                    let label = if s.paused { "Play" } else { "Pause" };
                    if ui.button(label).clicked() {
                        s.paused = !s.paused;
                    }
                    ui.add(egui::Slider::new(&mut s.speed, 0.0..=4.0).text("speed"));
                });
                ui.add(
                    egui::Slider::new(&mut s.time, 0.0..=60.0)
                        .clamping(egui::SliderClamping::Never)
                        .text("time (s)"),
                );
                ui.horizontal_wrapped(|ui| {
                    ui.label("camera:");
                    for (i, (name, _)) in presets.iter().enumerate() {
                        if ui.button(name).clicked() {
                            s.preset = Some(i);
                        }
                    }
                });
                ui.add(
                    egui::Slider::new(&mut s.orbit.fov_y_deg, 10.0..=120.0).text("field of view"),
                );
                egui::ComboBox::from_label("layer")
                    .selected_text(s.layer.name())
                    .show_ui(ui, |ui| {
                        for layer in Layer::ALL {
                            ui.selectable_value(&mut s.layer, layer, layer.name());
                        }
                    });
                ui.add(
                    egui::Slider::new(&mut s.exposure_ev, -6.0..=6.0)
                        .clamping(egui::SliderClamping::Never)
                        .text("exposure (EV)"),
                );
                ui.separator();
                ui.checkbox(&mut s.toggles.denoise, "denoise");
                ui.checkbox(&mut s.toggles.reflected, "reflected caustics");
                ui.checkbox(&mut s.toggles.bounce, "one-bounce caustics");
                egui::ComboBox::from_label("caustics map")
                    .selected_text(format!("{0}x{0}", s.toggles.caustics_map))
                    .show_ui(ui, |ui| {
                        for n in [64, 128, 256, 512, 1024, 2048, 4096] {
                            ui.selectable_value(&mut s.toggles.caustics_map, n, format!("{n}x{n}"));
                        }
                    });
                ui.add(
                    egui::Slider::new(&mut s.toggles.max_tessellation, 1..=64)
                        .text("max tessellation"),
                );
                if let Some(m) = message {
                    ui.colored_label(egui::Color32::LIGHT_RED, m);
                }
                for w in warnings {
                    ui.colored_label(egui::Color32::YELLOW, w);
                }
                ui.separator();
                ui.label(format!("GPU frame: {span:.2} ms"));
                egui::Grid::new("pass times").striped(true).show(ui, |ui| {
                    for t in times {
                        ui.label(&t.name);
                        ui.label(format!("{:.3} ms", t.milliseconds));
                        ui.end_row();
                    }
                });
                ui.separator();
                ui.label(
                    "drag: orbit · wheel: dolly · W/A/S/D/Q/E: fly (Shift: faster) · \
                     Space: pause",
                );
            });
        });
}

/// The frame, fitted to the central panel; drags orbit, the wheel dollies, keys fly.
fn image_view(ui: &mut egui::Ui, s: &mut UiState, texture: Option<&TextureHandle>) {
    egui::CentralPanel::default().show(ui, |ui| {
        let Some(texture) = texture else {
            ui.label("rendering the first frame...");
            return;
        };
        let available = ui.available_size();
        let [tw, th] = texture.resolution().map(|v| v as f32);
        let scale = (available.x / tw).min(available.y / th).max(0.01);
        let response = ui.add(
            egui::Image::new((texture.id(), egui::vec2(tw * scale, th * scale)))
                .sense(egui::Sense::click_and_drag()),
        );
        if response.dragged() {
            let d = response.drag_delta();
            s.orbit.orbit(d.x * 0.01, d.y * 0.01);
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                s.orbit.dolly(scroll / 50.0);
            }
        }
        let (dt, keys) = ui.input(|i| {
            let k = |key| i.key_down(key) as i32 as f32;
            (
                i.stable_dt.min(0.1),
                [
                    k(egui::Key::W) - k(egui::Key::S),
                    k(egui::Key::D) - k(egui::Key::A),
                    k(egui::Key::E) - k(egui::Key::Q),
                    if i.modifiers.shift { 4.0 } else { 1.0 },
                    i.key_pressed(egui::Key::Space) as i32 as f32,
                ],
            )
        });
        let speed = 0.5 * s.orbit.distance.max(1.0) * keys[3] * dt;
        if keys[..3].iter().any(|&k| k != 0.0) {
            s.orbit
                .fly(keys[0] * speed, keys[1] * speed, keys[2] * speed);
        }
        if keys[4] != 0.0 {
            s.paused = !s.paused;
        }
    });
}

impl ApplicationHandler for App {
    fn resumed(&mut self, event_loop: &ActiveEventLoop) {
        if self.gfx.is_some() {
            return;
        }
        match self.create_gfx(event_loop) {
            Ok(gfx) => self.gfx = Some(gfx),
            Err(e) => {
                self.error = Some(e);
                event_loop.exit();
            }
        }
    }

    fn window_event(&mut self, event_loop: &ActiveEventLoop, _id: WindowId, event: WindowEvent) {
        let Some(gfx) = self.gfx.as_mut() else {
            return;
        };
        let response = gfx.egui.on_window_event(&gfx.window, &event);
        match event {
            WindowEvent::CloseRequested => event_loop.exit(),
            WindowEvent::Resized(size) => {
                if let (Some(w), Some(h)) =
                    (NonZeroU32::new(size.width), NonZeroU32::new(size.height))
                {
                    gfx.painter.on_window_resized(ViewportId::ROOT, w, h);
                }
            }
            WindowEvent::RedrawRequested => {
                if let Err(e) = self.redraw(event_loop) {
                    self.error = Some(e);
                    event_loop.exit();
                }
            }
            _ => {}
        }
        if response.repaint
            && let Some(gfx) = &self.gfx
        {
            gfx.window.request_redraw();
        }
    }

    /// While the clock runs (or a new frame or a frame count is due) the window redraws
    /// continuously; a still view waits for input instead of spinning.
    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        let busy = !self.session.paused || self.dirty || self.options.frames.is_some();
        event_loop.set_control_flow(if busy {
            ControlFlow::Poll
        } else {
            ControlFlow::Wait
        });
        if busy && let Some(gfx) = &self.gfx {
            gfx.window.request_redraw();
        }
    }

    fn exiting(&mut self, _event_loop: &ActiveEventLoop) {
        if let Some(gfx) = self.gfx.as_mut() {
            gfx.painter.destroy();
        }
    }
}
