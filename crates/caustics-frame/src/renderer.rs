//! [`GpuRenderer`]: every pass of one scene made once ([`GpuRenderer::new`]), and a frame run
//! in three steps: `prepare_frame` (the host's part), `record_frame` (the three stages into
//! the caller's command buffer) and `finish_frame` (the pass times). One frame is in flight:
//! the passes' buffers are reused.

use std::sync::Arc;

use caustics_core::scene::Scene;
use caustics_core::water;
use caustics_denoise::gpu::{BlurPass, CombinePass, UpsamplePass};
use caustics_gpu::{Buffer, Context, GpuTimer, MemoryLocation, PassTime, Recorder, vk};
use caustics_raster::{
    BeamGather, BeamPass, BeamSettings, CausticsGatherPass, CausticsMapPass, DirectPass,
    GBufferPass, MapMethod, PinholeCamera, SplatPass, WaterGridLayout, WaterMeshBuffers,
};
use caustics_trace::workloads::{CausticsMapTrace, RefractedMesh, SceneAttributes, Visibility};
use caustics_trace::{
    InstanceDesc, SceneOptions, TraceChoice, Tracer, create_tracer, mesh_indices,
};
use glam::{Affine3A, Vec3, Vec4};

use crate::autotune::{self, AutoTune};
use crate::breakage::Breakage;
use crate::error::{GpuFrameError, Result, pass_err};
use crate::graph::{FrameGraph, Stage};
use crate::layers::{LAYER_IMAGES, LayerImages, LayerInputs, LayersPass};
use crate::plan::*;
use crate::readback::*;
use crate::recording::*;
use crate::settings::*;
use crate::stages::geometry::*;
use crate::stages::image::*;
use crate::stages::lighting::*;
use crate::traced::*;

/// The GPU renderer: every pass, the tracer and the per-frame buffers of one scene, the
/// passes grouped by the stage of the frame that records them.
pub struct GpuRenderer {
    pub(crate) ctx: Arc<Context>,
    /// Shared so a frame can hold it while the passes are borrowed mutably.
    pub(crate) scene: Arc<Scene>,
    pub(crate) settings: GpuRenderSettings,
    pub(crate) camera: PinholeCamera,
    pub(crate) tracer: Box<dyn Tracer>,
    pub(crate) data: SceneData,
    pub(crate) geometry: GeometryStage,
    pub(crate) lighting: LightingStage,
    pub(crate) image: ImageStage,
    /// The beams gathered along the rays of a camera above the water (lighting stage) or
    /// along its mirror rays in the water (image stage).
    pub(crate) beam_gather: BeamGather,
    /// The water surface's distinct-mesh index in the traced scene, deformable.
    pub(crate) water_mesh: usize,
    /// Whether a camera in the water gets the hulls (`UnderwaterBeams` resolved for the
    /// device) rather than the compute gather.
    pub(crate) hulls_below: bool,
    /// What `auto` resolved to on this device, when a setting was `auto`.
    pub(crate) auto: Option<AutoTune>,
    /// The traced objects' world bounds at time 0, whose middle sets the typical camera
    /// distance of the caustics gather's cells.
    pub(crate) scene_bounds: (Vec3, Vec3),
    pub(crate) timer: GpuTimer,
    pub(crate) rec: Recorder,
    /// The water grid's triangle indices, to check that later frames keep the topology the
    /// index buffer holds.
    pub(crate) water_indices: Vec<u32>,
    /// Whether a frame has run, so `read_back` has something to read.
    pub(crate) frame_ran: bool,
    /// Whether the camera of the last prepared frame was in the water.
    pub(crate) camera_in_water: bool,
    /// Records per texel of the last frame's refracted caustics map (for read-back).
    pub(crate) map_channels: u32,
    /// What `prepare_frame` set up for `record_frame`.
    pub(crate) plan: Option<FramePlan>,
    /// Whether `record_frame` recorded a whole frame that `finish_frame` has not ended.
    pub(crate) recorded: bool,
    /// The last finished frame's GPU span and pass scopes.
    pub(crate) frame_ms: Option<f64>,
    pub(crate) last_times: Vec<PassTime>,
    /// The layers as images, with `GpuRenderSettings::layer_images`.
    pub(crate) layers: Option<LayersPass>,
    /// The debug views' pass, made on the first `debug_view`.
    pub(crate) debug_pass: Option<crate::debug_view::DebugViewPass>,
    /// Where the water grid's vertices rest (`None` for a mesh water surface).
    pub(crate) grid_layout: Option<WaterGridLayout>,
}

/// The traced maps (the refracted one, the reflected and one-bounce ones when toggled on)
/// and the records per map texel (one per channel under dispersion).
fn records_per_texel(scene: &Scene) -> (u64, u64) {
    let ior = scene.water.ior;
    let channels = if ior.x != ior.y || ior.y != ior.z {
        3
    } else {
        1
    };
    (
        1 + u64::from(scene.render.reflected) + u64::from(scene.render.bounce),
        channels,
    )
}

/// The timer scope around the whole frame.
pub(crate) const FRAME_SCOPE: &str = "frame";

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
        // `auto` by measurement, per device (autotune.rs): the trace backend and the
        // underwater beams that measured fastest, or the fixed order.
        let auto = (settings.trace == TraceChoice::Auto
            || settings.underwater_beams == UnderwaterBeams::Auto
            || settings.caustics_map_method == CausticsMapMethod::Auto)
            .then(|| autotune::for_device(&ctx));
        let options = SceneOptions::deformable([water_mesh]);
        let measured = match (settings.trace, auto.as_ref().and_then(|a| a.trace)) {
            (TraceChoice::Auto, Some(b)) => {
                create_tracer(Some(&ctx), TraceChoice::Backend(b), &instances, &options).ok()
            }
            _ => None,
        };
        let mut tracer = match measured {
            Some(t) => t,
            None => create_tracer(Some(&ctx), settings.trace, &instances, &options)
                .map_err(|e| pass_err("making the tracer")(&e))?,
        };
        // The per-frame refit and transform updates are recorded into the frame's command
        // buffer ("update traced scene"), not submitted and waited for by the tracer.
        tracer.set_deferred_updates(true);
        if tracer.backend() == caustics_gpu::TraceBackend::Cpu {
            return Err(GpuFrameError::CpuTracer);
        }
        // `auto` rasterises the caustics map unless tracing it measured clearly faster.
        let map_method = match settings.caustics_map_method {
            CausticsMapMethod::Raster => MapMethod::Raster,
            CausticsMapMethod::Traced => MapMethod::Traced,
            CausticsMapMethod::Auto => auto
                .as_ref()
                .and_then(|a| a.caustics_map)
                .unwrap_or(MapMethod::Raster),
        };
        // The passes' memory, checked against what the device has left once the traced
        // scene is built: a frame that does not fit is an error naming the setting to
        // lower, never a failed allocation half-way or a driver crash.
        let records_per_texel = records_per_texel(scene);
        let need = frame_memory_bytes(settings.caustics_map, records_per_texel, w, h, map_method);
        let free = ctx.memory_budget().free;
        if need > free {
            return Err(memory_error(
                settings.caustics_map,
                records_per_texel,
                (w, h),
                map_method,
                need,
                free,
            ));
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
        beam_settings.ignore_compression = settings.broken(Breakage::IgnoreCompression);
        beam_settings.blend_back_faces = settings.broken(Breakage::BeamsTwice);
        // The hulls where asked for (or, by default, where the device has their stages), and
        // always over a mesh water surface, which the gather cannot look beams up in.
        let grid_layout = WaterGridLayout::of(&scene.water, &grid);
        let mesh_water = grid_layout.is_none();
        let missing = BeamPass::missing_feature(&ctx);
        // `auto` takes the hulls where the device has their stages unless the gather measured
        // clearly faster, and always with `[render] bounce`, whose one-bounce beams only the
        // hulls draw.
        let gather_measured_faster =
            auto.as_ref().and_then(|a| a.underwater_beams) == Some(UnderwaterBeams::Gather);
        let hulls_below = match settings.underwater_beams {
            UnderwaterBeams::Auto => {
                missing.is_none() && (scene.render.bounce || !gather_measured_faster)
            }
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
            .create_timer("gpu frame timer", 64)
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
            caustics_map: CausticsMapPass::with_method(&ctx, settings.caustics_map, map_method)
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
                    // Every record of every map this scene traces.
                    let (maps, channels) = records_per_texel;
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
            auto,
            scene_bounds,
            camera: pinhole(camera),
            scene: Arc::new(scene.clone()),
            settings: *settings,
            tracer,
            timer,
            rec,
            water_indices: grid.indices,
            debug_pass: None,
            grid_layout,
            frame_ran: false,
            camera_in_water: false,
            map_channels: 1,
            plan: None,
            recorded: false,
            frame_ms: None,
            last_times: Vec::new(),
            layers: match settings.layer_images {
                true => Some(LayersPass::new(&ctx, w, h)?),
                false => None,
            },
            ctx,
        })
    }

    /// About how many bytes of device memory the passes of a renderer for `scene` at
    /// `settings` allocate (the traced scene not included): what [`GpuRenderer::new`]
    /// checks against [`Context::memory_budget`] before it allocates, for an engine to check
    /// first (with [`CausticsMapMethod::Auto`], the larger of the two methods'). Measured on
    /// lavapipe; `tests/record_frame.rs` holds it within 25 % of the allocator's count.
    pub fn memory_estimate(scene: &Scene, settings: &GpuRenderSettings) -> u64 {
        let of = |method| {
            frame_memory_bytes(
                settings.caustics_map,
                records_per_texel(scene),
                settings.width,
                settings.height,
                method,
            )
        };
        match settings.caustics_map_method {
            CausticsMapMethod::Raster => of(MapMethod::Raster),
            CausticsMapMethod::Traced => of(MapMethod::Traced),
            CausticsMapMethod::Auto => of(MapMethod::Raster).max(of(MapMethod::Traced)),
        }
    }

    /// How a camera in the water's volumetrics are made ([`UnderwaterBeams::Auto`]
    /// resolved for the device: `Hulls` or `Gather`).
    pub fn underwater_beams(&self) -> UnderwaterBeams {
        match self.hulls_below {
            true => UnderwaterBeams::Hulls,
            false => UnderwaterBeams::Gather,
        }
    }

    /// How step 2 finds the water ([`CausticsMapMethod::Auto`] resolved for the device).
    pub fn caustics_map_method(&self) -> MapMethod {
        self.geometry.caustics_map.method()
    }

    /// What `auto` resolved to on this device and the measurement behind it (autotune.rs),
    /// when [`GpuRenderSettings::trace`] or [`GpuRenderSettings::underwater_beams`] was
    /// `auto`.
    pub fn auto_tune(&self) -> Option<&AutoTune> {
        self.auto.as_ref()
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
    /// transforms updated on the host (their uploads, BLAS refit and TLAS rebuild are
    /// recorded by `record_frame`: no submission and no wait here), and the frame's light
    /// view and cameras are set. Call it only when no earlier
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
            layers,
            ..
        } = self;
        let data: &SceneData = data;
        // A validating context also audits the passes' declarations (the frame graph).
        let audit = ctx.validation_enabled();
        ctx.set_push_audit(audit);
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
            graph: match audit {
                true => FrameGraph::audited(),
                false => FrameGraph::default(),
            },
        };
        f.timer.reset(cmd);
        f.timer.begin(cmd, FRAME_SCOPE);
        // Every stage, then the audit of the last pass; the push audit goes off whatever
        // the outcome.
        let recorded_frame = (|| -> Result<()> {
            f.pass("update traced scene", Stage::Trace, &[], &[])?;
            f.tracer
                .record_updates(f.cmd)
                .map_err(|e| pass_err("updating the traced scene")(&e))?;
            f.end();
            let geo = geometry.record(&mut f)?;
            let beams = beam_inputs(&geo, &scene, &p, data);
            let lit = lighting.record(&mut f, &geo, beams, beam_gather)?;
            *map_channels = lit.map_channels;
            image.record(&mut f, &geo, &lit, beams, beam_gather)?;
            if let Some(layers) = layers {
                let irradiance = match lit.surface {
                    SurfaceLight::Gathered(irradiance) => irradiance,
                    SurfaceLight::Splatted(_) => match &image.surface {
                        Some(layer) => layer.upsample.outputs().image,
                        None => {
                            return Err(GpuFrameError::Pass(
                                "the splat's surface caustics have no upsample pass".to_string(),
                            ));
                        }
                    },
                };
                let inputs = LayerInputs {
                    beauty: image.combine.outputs().image,
                    direct: image.direct.outputs().direct_layer,
                    transmittance: geo.water.transmittance,
                    albedo: geo.full.albedo,
                    irradiance,
                    mirror: matches!(lit.surface, SurfaceLight::Gathered(_)),
                    shade_points: geo.water.shade_points,
                    reflection: geo.water.reflection,
                    environment: geo.water.environment,
                    sky: image.sky.as_ref().map(|s| s.upsample.outputs().image),
                    volumetric: &image.volumetric,
                };
                let mut reads = vec![
                    inputs.beauty,
                    inputs.direct,
                    inputs.transmittance,
                    inputs.albedo,
                    inputs.irradiance,
                    inputs.shade_points,
                    inputs.reflection,
                    inputs.environment,
                    inputs.volumetric,
                ];
                reads.extend(inputs.sky);
                f.declare(LAYER_IMAGES, Stage::Trace, &reads, &[])?;
                layers.record(f.cmd, &inputs, f.timer)?;
            }
            f.finish()
        })();
        ctx.set_push_audit(false);
        recorded_frame?;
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

    /// The beauty and every layer of the last recorded frame as images an engine samples,
    /// with [`GpuRenderSettings::layer_images`] (else `None`); [`LayerImages`] says their
    /// format, and the `layers` module header the layout and access they are left in:
    /// `SHADER_READ_ONLY_OPTIMAL`, readable by shaders of every stage after `record_frame`'s
    /// commands without a barrier of the engine's.
    pub fn layer_images(&self) -> Option<LayerImages<'_>> {
        self.layers.as_ref().map(LayersPass::images)
    }

    /// The beauty of the last recorded frame: `vec4 rgb[width * height]` (linear radiance,
    /// row 0 at the top), written by a compute shader; an engine's commands after
    /// [`GpuRenderer::record_frame`] read it after a barrier from compute-shader writes.
    pub fn beauty(&self) -> &Buffer {
        self.image.combine.outputs().image
    }
}
