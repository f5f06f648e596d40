//! Debug views: one of the last frame's own buffers drawn as display colours by a compute
//! pass on the GPU (`shaders/frame/debug_view.comp`), for the viewer's panel and for tools:
//! the caustics map's positions and normals, step 3's traced hits, the surface gather's
//! photon count and relative noise per pixel, step 1's compression ratio and the hulls'
//! tessellation factor of the water triangle each pixel sees, and the water mesh and the
//! beam hulls as wireframes (`shaders/frame/debug_lines.comp`) over the dimmed beauty.
//!
//! Input: the renderer after a frame ([`GpuRenderer::debug_view`]). Output: an `ImageRgb` of
//! the frame's size, display colours in 0..1 (linear; not radiance, not to be exposed or
//! tone-mapped). Invariants: the pass reads the frame's buffers as the frame left them and
//! writes only its own, in a submission of its own after the frame's; a view whose buffer
//! the renderer was made without (the gather's statistics under the splat) is an error
//! naming the setting.

use caustics_core::image::ImageRgb;
use caustics_core::scene::Light;
use caustics_gpu::{Buffer, ComputePipeline, ComputePipelineDesc, Context, MemoryLocation, vk};
use glam::{Vec3, Vec4};

use crate::error::{GpuFrameError, Result, pass_err};
use crate::renderer::GpuRenderer;
use crate::settings::SurfaceCaustics;
use crate::stages::lighting::SurfacePass;

const SPIRV: &[u8] = include_bytes!("../../../shaders/spirv/frame/debug_view.comp.spv");
const LINES_SPIRV: &[u8] = include_bytes!("../../../shaders/spirv/frame/debug_lines.comp.spv");
const LOCAL_SIZE: u32 = 8;
/// `debug_lines.comp`'s workgroup size.
const LINE_GROUP: u32 = 64;

caustics_core::gpu_consts! {
    /// `DebugViewPush::mode`.
    pub(crate) const DEBUG_MODES = [
        const DEBUG_MAP_POSITIONS: u32 = 0;
        const DEBUG_MAP_NORMALS: u32 = 1;
        const DEBUG_TRACED_HITS: u32 = 2;
        const DEBUG_GATHER_COUNT: u32 = 3;
        const DEBUG_GATHER_VARIANCE: u32 = 4;
        const DEBUG_COMPRESSION: u32 = 5;
        const DEBUG_TESSELLATION: u32 = 6;
    ];
}

caustics_core::gpu_push! {
    /// The push constants of `debug_view.comp`.
    pub(crate) struct DebugViewPush {
        /// The positions' colour box (the compression views: xy the water grid's origin, zw
        /// its cell).
        lo: [f32; 4],
        hi: [f32; 4],
        /// xyz the direction the light travels (the traced hits' shading).
        light: [f32; 4],
        /// The map's positions or normals, or the gather's statistics.
        src: u64 as DenoiseIn,
        /// The map's positions (w 1 on water), for its validity.
        valid: u64 as DenoiseIn,
        /// Step 3's refracted records.
        hits: u64 as DebugHits,
        /// Step 1's compression ratio per water triangle.
        ratios: u64 as DebugFloats,
        dst: u64 as DenoiseOut,
        width: u32,
        height: u32,
        /// The caustics map's side (the compression views: the grid's vertices per side).
        side: u32,
        mode: u32,
        /// The ramp's top: photons (count), relative standard deviation (variance), the
        /// largest ratio (compression); the tessellation's reference ratio.
        scale: f32,
        /// The tessellation's largest factor.
        max_factor: u32,
        pad1: u32,
        pad2: u32,
    }
}

caustics_core::gpu_consts! {
    /// `DebugLinesPush::mode`, and `DebugViewPush::mode`'s background for the lines.
    pub(crate) const DEBUG_LINE_MODES = [
        const LINES_WATER: u32 = 0;
        const LINES_HULLS: u32 = 1;
        /// `DebugViewPush::mode`: the beauty (src), its luminance tone-mapped and dimmed.
        const DEBUG_BEAUTY: u32 = 7;
    ];
}

caustics_core::gpu_push! {
    /// The push constants of `debug_lines.comp`.
    pub(crate) struct DebugLinesPush {
        /// The camera: its position, right and up over the half-angles' tangents, forward.
        origin: [f32; 4],
        right: [f32; 4],
        up: [f32; 4],
        forward: [f32; 4],
        indices: u64 as LineIndices,
        water: u64 as LineWater,
        /// Step 1's refracted hits (`vec4`, w 1 where there is one).
        refracted: u64 as DenoiseIn,
        /// Step 1's ratio per triangle.
        ratios: u64 as DebugFloats,
        dst: u64 as LineImage,
        width: u32,
        height: u32,
        vertex_count: u32,
        triangle_count: u32,
        mode: u32,
        /// A triangle sends a beam where its ratio is above this.
        threshold: f32,
    }
}

/// Which buffer a debug view draws (see the module header).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum DebugView {
    /// Step 2's caustics map: where each texel's light meets the water, as colours over the
    /// water's rectangle (x red, height green, z blue); black where no water.
    CausticsMapPositions,
    /// Step 2's caustics map: the water's normal there, `n / 2 + 1/2`.
    CausticsMapNormals,
    /// Step 3's refracted rays: where each texel's light lands, coloured by the instance it
    /// hit and shaded by the surface's tilt to the light; dark blue where shadowed before the
    /// water, purple under total internal reflection, dark red where it left the scene.
    TracedHits,
    /// The surface gather: the photons each pixel's main surface point summed, on a heat
    /// ramp from 1 to [`GATHER_COUNT_SCALE`] (logarithmic).
    GatherCount,
    /// The surface gather: each pixel's relative standard deviation (Poisson, from the
    /// photons' contributions), on a heat ramp from 0 to [`GATHER_NOISE_SCALE`].
    GatherNoise,
    /// Step 1's compression ratio of the water triangle each pixel sees the water through,
    /// on a heat ramp over its logarithm: 1/16 dark blue, 1 (no compression) green, 16 and
    /// above red; grey where the triangle sends no beam, black where no water is seen. The
    /// triangle is the one whose rest cell holds the water point (the waves' horizontal
    /// displacement moves it by up to their sideways amplitude); a generated grid only.
    Compression,
    /// The beam hulls' tessellation factor of that triangle (`TessellationPolicy`: from 1,
    /// dark blue, to the largest, red), grey where it is culled.
    Tessellation,
    /// The water mesh as this frame displaced it, as a wireframe over the dimmed beauty
    /// (drawn over everything, not hidden by surfaces).
    WaterWireframe,
    /// Each lit water triangle's beam hull as step 1 built it (caps and side rays), as a
    /// wireframe over the dimmed beauty: top caps yellow, bottom caps orange.
    BeamHulls,
}

/// The photon count at the heat ramp's top.
pub const GATHER_COUNT_SCALE: f32 = 256.0;
/// The relative standard deviation at the heat ramp's top.
pub const GATHER_NOISE_SCALE: f32 = 1.0;

impl DebugView {
    pub const ALL: [DebugView; 9] = [
        DebugView::CausticsMapPositions,
        DebugView::CausticsMapNormals,
        DebugView::TracedHits,
        DebugView::GatherCount,
        DebugView::GatherNoise,
        DebugView::Compression,
        DebugView::Tessellation,
        DebugView::WaterWireframe,
        DebugView::BeamHulls,
    ];

    /// A lowercase name for menus and messages.
    pub fn name(self) -> &'static str {
        match self {
            DebugView::CausticsMapPositions => "caustics map positions",
            DebugView::CausticsMapNormals => "caustics map normals",
            DebugView::TracedHits => "step 3 traced hits",
            DebugView::GatherCount => "gather photon count",
            DebugView::GatherNoise => "gather relative noise",
            DebugView::Compression => "water compression ratio",
            DebugView::Tessellation => "beam tessellation factor",
            DebugView::WaterWireframe => "water mesh wireframe",
            DebugView::BeamHulls => "beam hulls wireframe",
        }
    }
}

/// The pass: its pipelines and output, made on first use.
pub(crate) struct DebugViewPass {
    pipeline: ComputePipeline,
    lines: ComputePipeline,
    output: Buffer,
}

impl DebugViewPass {
    fn new(ctx: &Context, pixels: u64) -> Result<Self> {
        let pipeline = ctx
            .create_compute_pipeline(&ComputePipelineDesc {
                name: "debug view",
                spirv: SPIRV,
                push_constant_bytes: size_of::<DebugViewPush>() as u32,
                set_layouts: &[],
            })
            .map_err(|e| pass_err("debug view")(&e))?;
        let lines = ctx
            .create_compute_pipeline(&ComputePipelineDesc {
                name: "debug view lines",
                spirv: LINES_SPIRV,
                push_constant_bytes: size_of::<DebugLinesPush>() as u32,
                set_layouts: &[],
            })
            .map_err(|e| pass_err("debug view")(&e))?;
        let output = ctx
            .create_buffer(
                pixels * 16,
                vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::TRANSFER_SRC,
                MemoryLocation::GpuOnly,
                "debug view",
            )
            .map_err(|e| pass_err("debug view")(&e))?;
        Ok(Self {
            pipeline,
            lines,
            output,
        })
    }
}

impl GpuRenderer {
    /// The hulls' tessellation policy of this renderer's settings.
    fn beam_policy(&self) -> caustics_core::beam::TessellationPolicy {
        let mut policy = caustics_raster::BeamSettings::new(1, 1).policy;
        policy.max_factor = self.settings.max_tessellation.max(1);
        policy
    }

    /// Draws `view` from the last frame's buffers on the GPU and reads it back (see the
    /// module `debug_view`): `width x height` display colours in 0..1, row 0 at the top.
    /// Errors before a frame has run, and for the gather's views when the surface caustics
    /// are splatted.
    pub fn debug_view(&mut self, view: DebugView) -> Result<ImageRgb> {
        if !self.frame_ran {
            return Err(GpuFrameError::Pass(
                "a debug view draws the last frame's buffers: render a frame first".to_string(),
            ));
        }
        let (w, h) = (self.settings.width, self.settings.height);
        let pixels = u64::from(w) * u64::from(h);
        if self.debug_pass.is_none() {
            self.debug_pass = Some(DebugViewPass::new(&self.ctx, pixels)?);
        }
        let map = self.geometry.caustics_map.outputs();
        let water = &self.scene.water;
        let half = (0.5 * water.size).extend(0.2);
        let centre = Vec3::new(water.center.x, water.height, water.center.y);
        let (lo, hi) = (
            centre - Vec3::new(half.x, half.z, half.y),
            centre + Vec3::new(half.x, half.z, half.y),
        );
        let light = match self.scene.light {
            Light::Directional { direction, .. } | Light::Spot { direction, .. } => direction,
        };
        let mut lines = None;
        let (mut lo, mut side, mut ratios, mut max_factor) = (lo.extend(0.0), map.size, 0, 0);
        let (mode, src, hits, scale) = match view {
            DebugView::WaterWireframe | DebugView::BeamHulls => {
                let basis = self
                    .camera
                    .basis(w, h)
                    .map_err(|e| GpuFrameError::Pass(format!("debug view: {e}")))?;
                let tan_x = basis.tan_half_y * basis.aspect;
                let mesh = &self.geometry.water;
                let refracted = self.geometry.refracted.positions_output();
                let step1 = self.geometry.refracted.ratios_output();
                let (Some(refracted), Some(step1)) = (refracted, step1) else {
                    return Err(GpuFrameError::Pass(
                        "no frame has traced step 1 yet".to_string(),
                    ));
                };
                let triangles = mesh.index_count / 3;
                let (mode, edges) = if view == DebugView::WaterWireframe {
                    (LINES_WATER, 3 * triangles)
                } else {
                    (LINES_HULLS, 9 * triangles)
                };
                lines = Some((
                    DebugLinesPush {
                        origin: basis.origin.extend(0.0).to_array(),
                        right: (basis.right / tan_x).extend(0.0).to_array(),
                        up: (basis.up / basis.tan_half_y).extend(0.0).to_array(),
                        forward: basis.forward.extend(0.0).to_array(),
                        indices: mesh.indices.device_address(),
                        water: mesh.vertices.device_address(),
                        refracted: refracted.device_address(),
                        ratios: step1.device_address(),
                        dst: 0,
                        width: w,
                        height: h,
                        vertex_count: mesh.vertex_count,
                        triangle_count: triangles,
                        mode,
                        threshold: caustics_raster::BeamSettings::new(1, 1).threshold,
                    },
                    edges,
                ));
                // The background: the beauty, tone-mapped against a white surface's radiance
                // under the light.
                let white = match self.scene.light {
                    Light::Directional { irradiance, .. } => irradiance.max_element(),
                    Light::Spot { intensity, .. } => intensity.max_element(),
                } / std::f32::consts::PI;
                let beauty = self.image.combine.outputs().image.device_address();
                (DEBUG_BEAUTY, beauty, 0, white.max(1e-6))
            }
            DebugView::Compression | DebugView::Tessellation => {
                let layout = self.grid_layout.ok_or_else(|| {
                    GpuFrameError::Pass(format!(
                        "the debug view `{}` maps pixels to the water grid's triangles, and \
                         this scene's water is a mesh: use a generated water surface",
                        view.name()
                    ))
                })?;
                let water = self.geometry.gbuffer.water_outputs().ok_or_else(|| {
                    GpuFrameError::Pass("the frame has no view through the water".to_string())
                })?;
                let r = self.geometry.refracted.ratios_output().ok_or_else(|| {
                    GpuFrameError::Pass("no frame has traced step 1 yet".to_string())
                })?;
                lo = Vec4::new(
                    layout.origin.x,
                    layout.origin.y,
                    layout.cell.x,
                    layout.cell.y,
                );
                side = layout.resolution;
                ratios = r.device_address();
                let policy = self.beam_policy();
                max_factor = policy.max_factor;
                let (mode, scale) = if view == DebugView::Compression {
                    (
                        DEBUG_COMPRESSION,
                        caustics_raster::beam_gather::MAX_COMPRESSION,
                    )
                } else {
                    (DEBUG_TESSELLATION, policy.reference_ratio)
                };
                (mode, water.water_hit.device_address(), 0, scale)
            }
            DebugView::CausticsMapPositions => (
                DEBUG_MAP_POSITIONS,
                map.position_buffer.device_address(),
                0,
                0.0,
            ),
            DebugView::CausticsMapNormals => (
                DEBUG_MAP_NORMALS,
                map.normal_buffer.device_address(),
                0,
                0.0,
            ),
            DebugView::TracedHits => {
                let records = self.lighting.map_trace.refracted_output().ok_or_else(|| {
                    GpuFrameError::Pass("no frame has traced step 3 yet".to_string())
                })?;
                (DEBUG_TRACED_HITS, 0, records.device_address(), 0.0)
            }
            DebugView::GatherCount | DebugView::GatherNoise => match &self.lighting.surface {
                SurfacePass::Gather(pass) => {
                    let (mode, scale) = if view == DebugView::GatherCount {
                        (DEBUG_GATHER_COUNT, GATHER_COUNT_SCALE)
                    } else {
                        (DEBUG_GATHER_VARIANCE, GATHER_NOISE_SCALE)
                    };
                    (mode, pass.outputs().stats.device_address(), 0, scale)
                }
                SurfacePass::Splat(_) => {
                    return Err(GpuFrameError::Pass(format!(
                        "the debug view `{}` draws the surface gather's statistics, and this \
                         renderer splats the surface caustics: make it with surface caustics \
                         {:?}",
                        view.name(),
                        SurfaceCaustics::Gather
                    )));
                }
            },
        };
        let pass = self.debug_pass.as_ref().expect("made above");
        let push = DebugViewPush {
            src: if src == 0 { hits } else { src },
            valid: map.position_buffer.device_address(),
            hits: if hits == 0 { src } else { hits },
            ratios: if ratios == 0 { src } else { ratios },
            dst: pass.output.device_address(),
            lo: lo.to_array(),
            hi: hi.extend(0.0).to_array(),
            light: light.extend(0.0).to_array(),
            width: w,
            height: h,
            side,
            mode,
            scale,
            max_factor,
            pad1: 0,
            pad2: 0,
        };
        let (ctx, rec) = (&self.ctx, &self.rec);
        ctx.submit_and_wait("debug view", |cmd| {
            // The frame's writes, in an earlier submission, made visible to this pass.
            let barrier = vk::MemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::MEMORY_WRITE)
                .dst_access_mask(vk::AccessFlags::SHADER_READ);
            // SAFETY: `cmd` is recording on this device, outside a rendering.
            unsafe {
                ctx.device().cmd_pipeline_barrier(
                    cmd,
                    vk::PipelineStageFlags::ALL_COMMANDS,
                    vk::PipelineStageFlags::COMPUTE_SHADER,
                    vk::DependencyFlags::empty(),
                    &[barrier],
                    &[],
                    &[],
                )
            };
            pass.pipeline.dispatch(
                cmd,
                &push,
                [w.div_ceil(LOCAL_SIZE), h.div_ceil(LOCAL_SIZE), 1],
            )?;
            if let Some((lines, edges)) = &lines {
                // The background's writes, then the lines over them.
                let compute = vk::PipelineStageFlags::COMPUTE_SHADER;
                crate::recording::stage_barrier(rec, cmd, compute, compute);
                let push = DebugLinesPush {
                    dst: pass.output.device_address(),
                    ..*lines
                };
                let groups = edges.div_ceil(LINE_GROUP).max(1);
                let x = groups.min(65535);
                pass.lines
                    .dispatch(cmd, &push, [x, groups.div_ceil(x), 1])?;
            }
            Ok(())
        })
        .and_then(|r| r)
        .map_err(|e| pass_err("debug view")(&e))?;
        let data: Vec<Vec4> = ctx
            .read_back(&pass.output)
            .map_err(|e| pass_err("debug view")(&e))?;
        let mut image = ImageRgb::new(w, h, Vec3::ZERO);
        for (p, v) in image.pixels.iter_mut().zip(data) {
            *p = v.truncate();
        }
        Ok(image)
    }
}
