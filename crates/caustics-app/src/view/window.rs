//! The viewer's window: winit, with egui drawn by wgpu on Vulkan (its own device, beside the
//! renderer's). The [`ViewerSession`] lives on a render thread: the window sends it the
//! view (camera, time, layer, exposure, toggles) whenever a new frame is needed and none is
//! on its way, the thread renders on the renderer's device, and the image, back on the host
//! and tone-mapped, goes into an egui texture shown beside the controls; the thread wakes
//! the event loop when it is ready. So the window keeps answering input while a slow device
//! renders, and the next frame takes the view as it is by then. The copy through the host is the simple way to join two devices; sharing the
//! renderer's device with wgpu (DESIGN.md) would save it and is left for later.
//!
//! Controls: drag the image to orbit, the wheel to dolly, W/A/S/D/Q/E to fly (Shift for
//! faster), Space to pause the clock, and the panel for the camera presets, the layer shown,
//! the exposure, the `[render]` toggles, the caustics-map size and the tessellation, with
//! the last frame's GPU time per pass. A new GPU frame is rendered whenever the clock runs,
//! the camera moves or a setting changes; otherwise the last one stays on screen.

use std::num::NonZeroU32;
use std::path::PathBuf;
use std::sync::{Arc, mpsc};
use std::time::Instant;

use anyhow::{Result, anyhow};
use caustics_core::scene::Camera;
use egui::{ColorImage, TextureHandle, TextureOptions, ViewportId};
use winit::application::ApplicationHandler;
use winit::event::WindowEvent;
use winit::event_loop::{ActiveEventLoop, ControlFlow, EventLoop};
use winit::window::{Window, WindowId};

use super::history::{PassHistory, Series};
use super::orbit::OrbitCamera;
use super::session::{Layer, Shown, Toggles, ViewerSession};
use caustics_core::scene::LiveControls;

/// DejaVu Sans (assets/DejaVuSans-LICENSE.txt): egui 0.38's default fonts do not resolve
/// from this workspace's registry.
const FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");

/// How the window run ends besides its close button.
#[derive(Clone, Debug, Default)]
pub struct WindowOptions {
    /// Close after this many rendered frames have been shown (scripts and tests); a
    /// paused view, which renders no more, closes after its first.
    pub frames: Option<u32>,
    /// At exit, write the last rendered frame (the layer shown, tone-mapped as shown) here
    /// as a PNG.
    pub save: Option<PathBuf>,
    /// Reload the scene file when it changes on disk (`--watch`; the session watches it).
    pub watch: bool,
}

/// Wakes the event loop: the render thread has a frame (or an error) ready.
#[derive(Debug)]
pub struct FrameReady;

/// Connects to the display, before anything slow is made: the error says what to do
/// without one.
pub fn connect() -> Result<EventLoop<FrameReady>> {
    EventLoop::with_user_event().build().map_err(|e| {
        anyhow!(
            "the viewer cannot open a window ({}); it needs a display (X11 with DISPLAY set, \
             or Wayland with WAYLAND_DISPLAY): without one, run it under `xvfb-run`, or use \
             `caustics render`, which needs none",
            e.to_string().trim_end_matches('.')
        )
    })
}

/// What the window asks the render thread for: the whole view state, applied to the
/// session before it renders.
struct Request {
    /// A preset picked since the last request: set first, so the frame renders through it
    /// exactly (`ViewerSession::set_camera`).
    preset: Option<Camera>,
    orbit: OrbitCamera,
    time: f32,
    paused: bool,
    layer: Layer,
    exposure_ev: f32,
    toggles: Toggles,
    controls: LiveControls,
    /// "save scene" was pressed: write the scene as shown here.
    save_scene: Option<PathBuf>,
    /// The watched scene file changed on disk.
    reload: bool,
    /// Pixels of the frame right-clicked since the last request: a ripple dropped where
    /// each looks at the water.
    drops: Vec<[f32; 2]>,
    /// "reset ripples" was pressed.
    clear_ripples: bool,
}

/// The render thread's answer.
struct Reply {
    /// The frame, or the error that ends the run.
    frame: Result<Shown>,
    /// Host seconds the frame took (render, read-back and tone map).
    seconds: f32,
    /// The toggles in force, and why a requested change was refused.
    toggles: Toggles,
    refused: Option<String>,
    /// The live scene values in force, and what a save or a reload did.
    controls: LiveControls,
    note: Option<String>,
    warnings: Vec<String>,
    backend: Option<String>,
}

/// Serves one request on the render thread.
fn serve(session: &mut ViewerSession, request: Request) -> Reply {
    let start = Instant::now();
    if let Some(camera) = &request.preset {
        session.set_camera(camera);
    }
    session.orbit = request.orbit;
    session.time = request.time;
    session.paused = request.paused;
    session.layer = request.layer;
    session.exposure_ev = request.exposure_ev;
    let mut note = request
        .reload
        .then(|| session.reload_if_changed())
        .flatten();
    let refused = match note {
        // A reload sets the toggles and values from the file; the request's are stale.
        Some(_) => None,
        None => session
            .set_toggles(request.toggles)
            .and_then(|()| session.set_controls(request.controls))
            .err()
            .map(|e| format!("{e:#}")),
    };
    if request.clear_ripples
        && let Err(e) = session.clear_ripples()
    {
        note = Some(format!("{e:#}"));
    }
    if !request.drops.is_empty() {
        let points: Vec<_> = request
            .drops
            .iter()
            .filter_map(|&[x, y]| session.water_point(x, y))
            .collect();
        if points.is_empty() {
            note = Some("that point of the view does not look at the water".to_string());
        } else if let Err(e) = session.drop_ripples(&points) {
            note = Some(format!("{e:#}"));
        }
    }
    if let Some(path) = &request.save_scene {
        note = Some(match session.save_scene(path) {
            Ok(()) => format!("saved the scene to {}", path.display()),
            Err(e) => format!("{e:#}"),
        });
    }
    let frame = session.render();
    Reply {
        frame,
        seconds: start.elapsed().as_secs_f32(),
        toggles: session.toggles(),
        refused,
        controls: session.controls(),
        note,
        warnings: session.warnings().to_vec(),
        backend: session.trace_backend().map(|b| b.to_string()),
    }
}

/// Opens the window on `event_loop` ([`connect`]) and runs until it is closed (or
/// `options.frames` have been shown). The session renders on a thread of its own, so the
/// window stays responsive while a frame is on the GPU; the window asks for one frame at a
/// time, with the view as it is when the last one arrives.
pub fn run(
    event_loop: EventLoop<FrameReady>,
    session: ViewerSession,
    options: WindowOptions,
) -> Result<()> {
    event_loop.set_control_flow(ControlFlow::Wait);
    let presets = std::iter::once(("default".to_string(), session.scene().camera))
        .chain(session.scene().camera_presets.iter().cloned())
        .collect();
    let preset_render = session.scene().preset_render.clone();
    let size = session.size();
    let view = ViewState {
        orbit: session.orbit,
        paused: session.paused,
        speed: 1.0,
        time: session.time,
        layer: session.layer,
        exposure_ev: session.exposure_ev,
        toggles: session.toggles(),
        controls: session.controls(),
        save_scene: false,
        drops: Vec::new(),
        clear_ripples: false,
        preset: None,
    };
    // "save scene" writes beside the scene file (its relative paths then still resolve).
    let save_path = match &session.scene().source {
        Some(p) => p.with_extension("saved.toml"),
        None => PathBuf::from("caustics_scene.saved.toml"),
    };
    let watched = options
        .watch
        .then(|| session.scene().source.clone())
        .flatten()
        .map(|p| {
            let t = std::fs::metadata(&p).and_then(|m| m.modified()).ok();
            (p, t)
        });
    let info = vec![
        format!("device: {}", session.context().device_info().name),
        format!("image: {}x{}", size.0, size.1),
    ];
    let warnings = session.warnings().to_vec();
    let backend = session.trace_backend().map(|b| b.to_string());
    let (requests, request_rx) = mpsc::channel::<Request>();
    let (reply_tx, replies) = mpsc::channel::<Reply>();
    let proxy = event_loop.create_proxy();
    let worker = std::thread::Builder::new()
        .name("caustics view render".into())
        .spawn(move || {
            let mut session = session;
            while let Ok(request) = request_rx.recv() {
                let reply = serve(&mut session, request);
                if reply_tx.send(reply).is_err() || proxy.send_event(FrameReady).is_err() {
                    break;
                }
            }
            // The session (and its GPU objects) is dropped here, before the join returns.
        })
        .map_err(|e| anyhow!("cannot start the viewer's render thread: {e}"))?;
    let mut app = App {
        requests: Some(requests),
        replies,
        in_flight: false,
        options,
        presets,
        preset_render,
        size,
        view,
        info,
        backend,
        warnings,
        gfx: None,
        error: None,
        last_tick: Instant::now(),
        dirty: true,
        frames_shown: 0,
        fresh: false,
        redraws: 0,
        rendered: Vec::new(),
        history: PassHistory::new(HISTORY_SECONDS),
        started: Instant::now(),
        last: None,
        message: None,
        fps: 0.0,
        save_path,
        watched,
        reload: false,
        next_watch: Instant::now(),
    };
    let result = event_loop
        .run_app(&mut app)
        .map_err(|e| anyhow!("the viewer's event loop failed: {e}"));
    // Closing the request channel ends the render thread after its frame in flight.
    app.requests = None;
    if worker.join().is_err() {
        return Err(anyhow!("the viewer's render thread panicked"));
    }
    result?;
    if let Some(e) = app.error {
        return Err(e);
    }
    if !app.rendered.is_empty() {
        let n = app.rendered.len();
        let mut sorted = std::mem::take(&mut app.rendered);
        sorted.sort_by(f32::total_cmp);
        eprintln!(
            "rendered {n} frame(s) of {}x{}: median {:.3} s each (GPU frame, read-back and \
             tone map), last GPU frame {:.2} ms; {} window frames drawn",
            size.0,
            size.1,
            sorted[n / 2],
            app.last.as_ref().map_or(0.0, |l| l.frame_milliseconds),
            app.redraws
        );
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
    /// To the render thread; `None` once the window closes.
    requests: Option<mpsc::Sender<Request>>,
    replies: mpsc::Receiver<Reply>,
    /// A request is being rendered.
    in_flight: bool,
    options: WindowOptions,
    /// The scene's cameras, `default` first.
    presets: Vec<(String, Camera)>,
    /// The `[render]` settings each preset is shown with, where it sets any.
    preset_render: Vec<(String, caustics_core::scene::PresetRender)>,
    size: (u32, u32),
    /// The view as the UI sets it; each request sends it whole.
    view: ViewState,
    /// Device and size lines of the panel.
    info: Vec<String>,
    backend: Option<String>,
    warnings: Vec<String>,
    gfx: Option<Gfx>,
    /// The first error, which ends the run.
    error: Option<anyhow::Error>,
    last_tick: Instant,
    /// A new GPU frame is needed (camera, setting or layer changed, or the clock ran).
    dirty: bool,
    /// Rendered frames painted so far, and whether the texture holds one not yet painted.
    frames_shown: u32,
    fresh: bool,
    /// Window frames drawn.
    redraws: u32,
    /// Host seconds of each rendered frame (render, read-back and tone map).
    rendered: Vec<f32>,
    /// The rendered frames' GPU times over the last seconds, for the panel's graph, by
    /// seconds since `started`.
    history: PassHistory,
    started: Instant,
    /// The last rendered frame (its times are shown; `save` writes it).
    last: Option<Shown>,
    /// A setting that could not be applied, shown until the next change.
    message: Option<String>,
    /// Rendered frames per second, smoothed.
    fps: f32,
    /// Where "save scene" writes.
    save_path: PathBuf,
    /// With `--watch`, the scene file and its modification time when last seen; `reload`
    /// asks the render thread to reload it, checked every half second (`next_watch`).
    watched: Option<(PathBuf, Option<std::time::SystemTime>)>,
    reload: bool,
    next_watch: Instant,
}

impl App {
    fn create_gfx(&mut self, event_loop: &ActiveEventLoop) -> Result<Gfx> {
        let (w, h) = self.size;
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

    /// Takes the render thread's answers: the newest frame goes into the texture.
    fn receive(&mut self) -> Result<()> {
        loop {
            let reply = match self.replies.try_recv() {
                Ok(reply) => reply,
                Err(mpsc::TryRecvError::Empty) => break,
                Err(mpsc::TryRecvError::Disconnected) => {
                    return Err(anyhow!("the viewer's render thread stopped"));
                }
            };
            self.in_flight = false;
            let shown = reply.frame?;
            self.rendered.push(reply.seconds);
            self.history.push(
                self.started.elapsed().as_secs_f64(),
                shown.frame_milliseconds,
                &shown.times,
            );
            let seconds = reply.seconds.max(1e-6);
            self.fps = if self.fps == 0.0 {
                1.0 / seconds
            } else {
                0.9 * self.fps + 0.1 / seconds
            };
            // A refused toggle or value goes back to what is in force, and a reload brings
            // the file's; otherwise the panel keeps what it has set since the request.
            if reply.refused.is_some() || reply.note.is_some() {
                self.view.toggles = reply.toggles;
                self.view.controls = reply.controls;
            }
            if reply.note.is_some() {
                self.message = reply.note;
            }
            if reply.refused.is_some() {
                self.message = reply.refused;
            }
            self.warnings = reply.warnings;
            self.backend = reply.backend;
            if let Some(gfx) = self.gfx.as_mut() {
                let image = ColorImage::from_rgba_unmultiplied(
                    [shown.width as usize, shown.height as usize],
                    &shown.rgba,
                );
                match &mut gfx.texture {
                    Some(t) => t.set(image, TextureOptions::LINEAR),
                    None => {
                        let ctx = gfx.egui.egui_ctx();
                        gfx.texture = Some(ctx.load_texture("frame", image, TextureOptions::LINEAR))
                    }
                }
            }
            self.last = Some(shown);
            self.fresh = true;
        }
        Ok(())
    }

    /// Asks for a frame of the view as it is, when one is needed and none is on its way.
    fn request(&mut self) -> Result<()> {
        if !self.dirty || self.in_flight {
            return Ok(());
        }
        let Some(requests) = &self.requests else {
            return Ok(());
        };
        let preset = self.view.preset.take().map(|i| self.presets[i].1);
        let save_scene = std::mem::take(&mut self.view.save_scene).then(|| self.save_path.clone());
        let reload = std::mem::take(&mut self.reload);
        requests
            .send(Request {
                controls: self.view.controls,
                save_scene,
                reload,
                drops: std::mem::take(&mut self.view.drops),
                clear_ripples: std::mem::take(&mut self.view.clear_ripples),
                preset,
                orbit: self.view.orbit,
                time: self.view.time,
                paused: self.view.paused,
                layer: self.view.layer,
                exposure_ev: self.view.exposure_ev,
                toggles: self.view.toggles,
            })
            .map_err(|_| anyhow!("the viewer's render thread has stopped"))?;
        self.in_flight = true;
        self.dirty = false;
        Ok(())
    }

    /// One window frame: the UI over the newest rendered frame.
    fn redraw(&mut self, event_loop: &ActiveEventLoop) -> Result<()> {
        self.receive()?;
        let now = Instant::now();
        let dt = (now - self.last_tick).as_secs_f32();
        self.last_tick = now;
        if !self.view.paused && dt.is_finite() && dt > 0.0 {
            self.view.time += dt * self.view.speed;
            self.dirty = true;
        }
        let info = self.info_lines();
        let Some(gfx) = self.gfx.as_mut() else {
            return Ok(());
        };
        let input = gfx.egui.take_egui_input(&gfx.window);
        let ctx = gfx.egui.egui_ctx().clone();
        let before = self.view.clone();
        let texture = gfx.texture.clone();
        let times = self
            .last
            .as_ref()
            .map(|l| (l.times.clone(), l.frame_milliseconds))
            .unwrap_or_default();
        let graph = self.history.series(GRAPH_PASSES);
        let (view, presets, warnings, message) = (
            &mut self.view,
            (&self.presets[..], &self.preset_render[..]),
            &self.warnings,
            self.message.as_deref(),
        );
        let full = ctx.run_ui(input, |ui| {
            let timing = Timing {
                times: &times.0,
                span: times.1,
                graph: &graph,
            };
            controls(ui, view, presets, &info, warnings, message, &timing);
            image_view(ui, view, texture.as_ref());
        });
        gfx.egui
            .handle_platform_output(&gfx.window, full.platform_output.clone());
        self.redraws += 1;
        if full
            .viewport_output
            .get(&ViewportId::ROOT)
            .is_some_and(|v| v.repaint_delay.is_zero())
        {
            gfx.window.request_redraw();
        }
        if self.view != before {
            self.dirty = true;
            if self.view.toggles != before.toggles {
                self.message = None;
            }
        }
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
        self.request()?;
        if std::mem::take(&mut self.fresh) {
            self.frames_shown += 1;
        }
        // `--frames`: enough rendered frames shown, or a still view that has shown its one.
        let still = self.view.paused && !self.dirty && !self.in_flight;
        if let Some(n) = self.options.frames
            && (self.frames_shown >= n || (still && self.frames_shown >= 1))
        {
            event_loop.exit();
        }
        Ok(())
    }

    fn info_lines(&self) -> Vec<String> {
        let mut lines = self.info.clone();
        lines.insert(
            1,
            format!("trace: {}", self.backend.as_deref().unwrap_or("-")),
        );
        lines.push(format!("frames per second: {:.2}", self.fps));
        if self.in_flight {
            lines.push("rendering...".to_string());
        }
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

/// The view the UI sets.
#[derive(Clone, PartialEq)]
struct ViewState {
    orbit: OrbitCamera,
    paused: bool,
    speed: f32,
    time: f32,
    layer: Layer,
    exposure_ev: f32,
    toggles: Toggles,
    /// The live scene values (the "scene" section of the panel).
    controls: LiveControls,
    /// "save scene" pressed and not yet sent.
    save_scene: bool,
    /// Frame pixels right-clicked (or right-dragged over) and not yet sent.
    drops: Vec<[f32; 2]>,
    /// "reset ripples" pressed and not yet sent.
    clear_ripples: bool,
    /// A camera preset picked and not yet sent to the render thread.
    preset: Option<usize>,
}

/// The side panel.
/// The camera presets the panel offers, and the `[render]` settings each is shown with.
type Presets<'a> = (
    &'a [(String, Camera)],
    &'a [(String, caustics_core::scene::PresetRender)],
);

/// What the panel shows of the GPU's time: the last frame's passes and span, and the graph
/// over the last seconds.
#[derive(Clone, Copy)]
struct Timing<'a> {
    times: &'a [caustics_gpu::PassTime],
    span: f64,
    graph: &'a [Series],
}

fn controls(
    ui: &mut egui::Ui,
    s: &mut ViewState,
    (presets, preset_render): Presets<'_>,
    info: &[String],
    warnings: &[String],
    message: Option<&str>,
    timing: &Timing<'_>,
) {
    let Timing { times, span, graph } = *timing;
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
                            // The `[render]` settings the preset is shown with (the
                            // chapter's views from below turn the bounce on).
                            if let Some((_, r)) = preset_render.iter().find(|(n, _)| n == name) {
                                if let Some(bounce) = r.bounce {
                                    s.toggles.bounce = bounce;
                                }
                                if let Some(t) = r.max_tessellation {
                                    s.toggles.max_tessellation = t;
                                }
                            }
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
                scene_controls(ui, s);
                if let Some(m) = message {
                    ui.colored_label(egui::Color32::LIGHT_RED, m);
                }
                for w in warnings {
                    ui.colored_label(egui::Color32::YELLOW, w);
                }
                ui.separator();
                ui.label(format!("GPU frame: {span:.2} ms"));
                time_graph(ui, graph);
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

/// Seconds of rendered frames the GPU-time graph shows.
const HISTORY_SECONDS: f64 = 10.0;

/// Passes the graph draws beside the span and the rest.
const GRAPH_PASSES: usize = 5;

/// The GPU-time graph (`history`): the span and the largest passes over the last
/// [`HISTORY_SECONDS`], one line each, with a legend of their mean and largest times.
fn time_graph(ui: &mut egui::Ui, series: &[Series]) {
    if series.is_empty() {
        return;
    }
    let colours = [
        egui::Color32::WHITE,
        egui::Color32::from_rgb(0x4e, 0xa8, 0xde),
        egui::Color32::from_rgb(0xf2, 0x8e, 0x2b),
        egui::Color32::from_rgb(0x59, 0xa1, 0x4f),
        egui::Color32::from_rgb(0xe1, 0x57, 0x59),
        egui::Color32::from_rgb(0xb0, 0x7a, 0xa1),
        egui::Color32::from_rgb(0xed, 0xc9, 0x48),
        egui::Color32::GRAY,
    ];
    let top = series
        .iter()
        .map(|s| s.max)
        .fold(0.0_f64, f64::max)
        .max(1e-3)
        * 1.1;
    let (rect, _) = ui.allocate_exact_size(
        egui::vec2(ui.available_width(), 110.0),
        egui::Sense::hover(),
    );
    let painter = ui.painter_at(rect);
    painter.rect_filled(rect, 2.0, egui::Color32::from_gray(24));
    let to_screen = |p: &[f64; 2]| {
        let x = rect.right() + (p[0] / HISTORY_SECONDS) as f32 * rect.width();
        let y = rect.bottom() - (p[1] / top) as f32 * rect.height();
        egui::pos2(x.clamp(rect.left(), rect.right()), y)
    };
    for (k, s) in series.iter().enumerate() {
        let colour = colours[k.min(colours.len() - 1)];
        let points: Vec<egui::Pos2> = s.points.iter().map(to_screen).collect();
        if points.len() == 1 {
            painter.circle_filled(points[0], 2.0, colour);
        } else {
            painter.add(egui::Shape::line(points, egui::Stroke::new(1.5, colour)));
        }
    }
    painter.text(
        rect.left_top() + egui::vec2(4.0, 2.0),
        egui::Align2::LEFT_TOP,
        format!("{top:.1} ms, last {HISTORY_SECONDS:.0} s"),
        egui::FontId::proportional(11.0),
        egui::Color32::LIGHT_GRAY,
    );
    egui::Grid::new("graph legend").show(ui, |ui| {
        for (k, s) in series.iter().enumerate() {
            ui.colored_label(colours[k.min(colours.len() - 1)], &s.name);
            ui.label(format!("{:.3} ms, max {:.3}", s.mean, s.max));
            ui.end_row();
        }
    });
}

/// The panel's "scene" section: the live values of the light, the medium, the water and the
/// wind, whether the objects move, and "save scene".
fn scene_controls(ui: &mut egui::Ui, s: &mut ViewState) {
    let c = &mut s.controls;
    let rgb = |ui: &mut egui::Ui, label: &str, v: &mut glam::Vec3, speed: f64| {
        ui.horizontal(|ui| {
            ui.label(label);
            for x in [&mut v.x, &mut v.y, &mut v.z] {
                ui.add(egui::DragValue::new(x).speed(speed).range(0.0..=f32::MAX));
            }
        });
    };
    egui::CollapsingHeader::new("scene")
        .default_open(true)
        .show(ui, |ui| {
            ui.add(
                egui::Slider::new(&mut c.light_azimuth_deg, -180.0..=180.0).text("light azimuth"),
            );
            ui.add(
                egui::Slider::new(&mut c.light_elevation_deg, -90.0..=90.0).text("light elevation"),
            );
            rgb(ui, "light power", &mut c.light_power, 5.0);
            rgb(ui, "scattering", &mut c.scattering, 0.005);
            rgb(ui, "absorption", &mut c.absorption, 0.005);
            if let Some(g) = &mut c.phase_g {
                ui.add(egui::Slider::new(g, -0.95..=0.95).text("phase g"));
            }
            ui.add(egui::Slider::new(&mut c.ior, 1.0..=2.0).text("water IOR"));
            ui.checkbox(&mut c.dispersion, "dispersion");
            if let Some(w) = &mut c.wind {
                ui.add(egui::Slider::new(&mut w.speed, 0.5..=20.0).text("wind (m/s)"));
                ui.add(
                    egui::Slider::new(&mut w.direction_deg, -180.0..=180.0).text("wind direction"),
                );
                ui.add(egui::Slider::new(&mut w.choppiness, 0.0..=2.0).text("choppiness"));
            }
            ui.checkbox(&mut c.animation, "objects move");
            ui.horizontal(|ui| {
                if ui.button("save scene").clicked() {
                    s.save_scene = true;
                }
                if ui.button("reset ripples").clicked() {
                    s.clear_ripples = true;
                }
            });
            ui.label("right-click or right-drag on the water: drop ripples");
        });
}

/// The frame, fitted to the central panel; drags orbit, the wheel dollies, keys fly.
fn image_view(ui: &mut egui::Ui, s: &mut ViewState, texture: Option<&TextureHandle>) {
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
        // The right button drops ripples where it clicks, or every few pixels it drags.
        let frame_pixel = |p: egui::Pos2| {
            let q = (p - response.rect.min) / scale;
            [q.x, q.y]
        };
        if response.secondary_clicked()
            && let Some(p) = response.interact_pointer_pos()
        {
            s.drops.push(frame_pixel(p));
        } else if response.dragged_by(egui::PointerButton::Secondary)
            && let Some(p) = response.interact_pointer_pos()
        {
            let at = frame_pixel(p);
            let far = s
                .drops
                .last()
                .is_none_or(|l| (l[0] - at[0]).hypot(l[1] - at[1]) > 6.0);
            if far {
                s.drops.push(at);
            }
        } else if response.dragged() {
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

impl ApplicationHandler<FrameReady> for App {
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
        let redraw = matches!(event, WindowEvent::RedrawRequested);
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
        // Input that egui wants drawn; a redraw's own response is not input (asking again
        // would redraw without end and take the render thread's processor time).
        if response.repaint
            && !redraw
            && let Some(gfx) = &self.gfx
        {
            gfx.window.request_redraw();
        }
    }

    /// A frame arrived: draw it (and, while the clock runs, ask for the next).
    fn user_event(&mut self, _event_loop: &ActiveEventLoop, _event: FrameReady) {
        if let Some(gfx) = &self.gfx {
            gfx.window.request_redraw();
        }
    }

    /// The window waits for input or a frame; it redraws unasked only when a frame is
    /// needed and none is on its way.
    fn about_to_wait(&mut self, event_loop: &ActiveEventLoop) {
        event_loop.set_control_flow(ControlFlow::Wait);
        // `--watch`: a look at the file's modification time every half second.
        if let Some((path, seen)) = &mut self.watched {
            let now = Instant::now();
            if now >= self.next_watch {
                self.next_watch = now + std::time::Duration::from_millis(500);
                let modified = std::fs::metadata(&*path).and_then(|m| m.modified()).ok();
                if modified != *seen {
                    *seen = modified;
                    self.reload = true;
                    self.dirty = true;
                }
            }
            event_loop.set_control_flow(ControlFlow::WaitUntil(self.next_watch));
        }
        if self.dirty
            && !self.in_flight
            && let Some(gfx) = &self.gfx
        {
            gfx.window.request_redraw();
        }
    }

    fn exiting(&mut self, _event_loop: &ActiveEventLoop) {
        if let Some(gfx) = self.gfx.as_mut() {
            gfx.painter.destroy();
        }
    }
}
