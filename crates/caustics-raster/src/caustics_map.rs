//! Step 2 of the method (seed section 14.3): the caustics map, the water surface seen from
//! the light.
//!
//! Inputs ([`CausticsMapInputs`]): the current frame's water mesh, a vertex buffer of
//! [`WaterVertex`] records (world space; `vec4 position` with w = 1, `vec4 normal` with
//! w = 0, 32 bytes, see `caustics_core::water::gpu`) and a u32 triangle-list index buffer,
//! both with `STORAGE_BUFFER` usage (as [`crate::WaterMeshBuffers`] makes them; the vertex
//! shader pulls the vertices through the indices by their device addresses, so that the
//! triangle's index reaches the fragment shader as a flat varying: `gl_PrimitiveID` would
//! need geometry shaders, which devices such as MoltenVK lack), and the [`LightView`]: for
//! the sun a parallel projection along its direction fitted to the water's bounds, for a
//! spot a square perspective frustum of the cone's half-angle. The caller makes the
//! buffers' writes visible to vertex-shader reads ([`Access::ShaderRead`]).
//!
//! Outputs ([`CausticsMapOutputs`]), all `size x size` texels, `size` being
//! `render.caustics_map` (1 to [`MAX_SIZE`]):
//! * two `R32G32B32A32_SFLOAT` render targets: `position` holds the world position of the
//!   water nearest the light along the texel's centre ray with w = 1, or (0, 0, 0, 0) where
//!   the ray misses the water (or, for a spot, leaves the cone: those texels carry no flux);
//!   `normal` holds the interpolated vertex normal there, renormalised, with w = the index of
//!   the water triangle hit (triangle `t` of the index buffer, exact as a float up to 2^24),
//!   and (0, 0, 0, 0) where invalid;
//! * the same texels copied into two storage buffers, `vec4 position_valid[size * size]` and
//!   `vec4 normal[size * size]`, texel `(x, y)` at index `x + size * y`: what the step-3
//!   trace reads.
//!
//! Orientation: row `y` of the images and buffers is the texel row `y` of
//! [`LightView::world_to_texel`]: it covers NDC y in `[2y/n - 1, 2(y+1)/n - 1]`, i.e.
//! light-space `v = (ndc.y + 1) / 2` in `[y/n, (y+1)/n)`, row 0 at NDC y = -1 (Vulkan's
//! viewport with a positive height), and column `x` likewise covers `u = (ndc.x + 1) / 2`.
//! For the sun, `u` follows world x and `v` world z across the fitted rectangle on the mean
//! water plane (row 0 at its smallest z). For a spot, `u` follows the light frame's `right =
//! normalize(d x Y)` and `v` its `up = right x d` (with Z in place of Y for a light pointing
//! straight up or down, where d x Y vanishes), `d` the light's direction. Texel `(x, y)`'s
//! centre ray is [`LightView::texel_to_ray`]`(x, y, size)`.
//!
//! After [`CausticsMapPass::record`] the images are in [`Access::ShaderRead`]
//! (`SHADER_READ_ONLY_OPTIMAL`) and both buffers' writes are visible to shader reads of
//! any later stage and pipeline. The depth test (less, D32) keeps the water nearest the
//! light where waves hide each other. The pass is labelled and timed as [`PASS_NAME`].
//!
//! The same in two parts, so that other work overlaps the draw:
//! [`CausticsMapPass::record_draw`] draws and leaves the images as colour attachments,
//! nothing after it waiting for them; [`CausticsMapPass::record_resolve`], recorded where
//! the maps are next needed, copies them into the buffers behind the barriers above. Any
//! barrier between the two that waits for graphics work (or for all commands) waits for the
//! draw, so the work recorded between them should only wait for its own stages (compute,
//! ray tracing), as the trace workloads and the G-buffer do.
//!
//! Two methods ([`MapMethod`]): the seed's, above, rasterises the water from the light;
//! [`MapMethod::Traced`] ([`CausticsMapPass::record_traced`]) traces each texel's centre ray
//! ([`LightView::texel_to_ray`]) against the water through the frame's [`Tracer`], in chunks
//! of [`TRACED_CHUNK_TEXELS`], and interpolates the closest hit's vertices into the same two
//! buffers (no images, no graphics stages, no copy). Both are checked against the same ray
//! cast on the CPU (tests/caustics_map.rs); the traced one is exact to a few 1e-5 of a texel
//! and breaks no ties at the outline. On the H100, whose graphics stages run on a small part
//! of the chip, the raster and its copy cost 7.2 ms at 2048^2 (BENCHMARKS.md "GPU").
//!
//! Shaders: `shaders/caustics_map/caustics_map.vert` and `.frag` (raster),
//! `traced_rays.comp` and `traced_resolve.comp` (traced), push constants in
//! `shaders/common/caustics_map.glsl` (members generated from `CausticsMapPush`), the vertices
//! `WaterVertex` of `shaders/common/generated/shader_types.glsl`.

use caustics_core::gpu_layout::{GpuStruct, Header, Item};
use caustics_core::water::WaterVertex;
use caustics_gpu::{
    Access, Buffer, BufferBarrier, ColorAttachment, ColorTarget, ComputePipeline, Context,
    DepthAttachment, DepthTarget, GpuError, GpuTimer, GraphicsPipeline, GraphicsPipelineDesc,
    Image, ImageBarrier, ImageDesc, MemoryLocation, Recorder, Rendering, TraceBackend, vk,
};
use caustics_trace::Tracer;
use caustics_trace::gpu_types::{GpuHit, GpuRay};
use glam::{Mat4, Vec4};

use crate::light_view::{LightView, Projection};

const VERT: &[u8] = include_bytes!("../../../shaders/spirv/caustics_map/caustics_map.vert.spv");
const FRAG: &[u8] = include_bytes!("../../../shaders/spirv/caustics_map/caustics_map.frag.spv");
const TRACED_RAYS: &[u8] =
    include_bytes!("../../../shaders/spirv/caustics_map/traced_rays.comp.spv");
const TRACED_RESOLVE: &[u8] =
    include_bytes!("../../../shaders/spirv/caustics_map/traced_resolve.comp.spv");

/// The name of the pass in debug labels and timings.
pub const PASS_NAME: &str = "caustics map";

/// The largest map side, as `render.caustics_map` allows.
pub const MAX_SIZE: u32 = 4096;

/// Format of both render targets.
pub const MAP_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

/// Format of the depth buffer the nearest water is found with.
pub const DEPTH_FORMAT: vk::Format = vk::Format::D32_SFLOAT;

/// Bytes of one texel of either output buffer (a vec4).
pub const TEXEL_BYTES: u64 = 16;

/// The most triangles whose index the normal's w holds exactly (floats count to 2^24).
pub const MAX_TRIANGLES: u32 = 1 << 24;

/// Why the pass could not be built or recorded.
#[derive(Debug, thiserror::Error)]
pub enum CausticsMapError {
    #[error(
        "caustics map size {0} is out of range: render.caustics_map must be 1 to {MAX_SIZE} \
         texels per side"
    )]
    BadSize(u32),
    #[error("caustics map input: {0}")]
    BadInput(String),
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

pub type Result<T, E = CausticsMapError> = std::result::Result<T, E>;

/// What the pass draws in one frame.
#[derive(Clone, Copy)]
pub struct CausticsMapInputs<'a> {
    /// `WaterVertex[]`, world space, with `STORAGE_BUFFER` usage.
    pub vertices: &'a Buffer,
    /// `uint[index_count]`, a triangle list, with `STORAGE_BUFFER` usage; every index must be
    /// below the vertex count (the GPU cannot check it).
    pub indices: &'a Buffer,
    pub index_count: u32,
    pub view: &'a LightView,
}

/// The maps of one frame; see the module header for contents, orientation and state.
#[derive(Clone, Copy)]
pub struct CausticsMapOutputs<'a> {
    /// Texels per side.
    pub size: u32,
    /// World position, w = 1 valid / 0 invalid (a rasterised map only).
    pub position: Option<&'a Image>,
    /// World unit normal, w = triangle index (valid texels only; a rasterised map only).
    pub normal: Option<&'a Image>,
    /// `vec4 position_valid[size * size]`, texel `(x, y)` at `x + size * y`.
    pub position_buffer: &'a Buffer,
    /// `vec4 normal[size * size]`, same indexing.
    pub normal_buffer: &'a Buffer,
}

caustics_core::gpu_push! {
    /// Push constants of both shaders (`shaders/common/caustics_map.glsl`).
    struct CausticsMapPush {
        /// World to clip space of the light view (LightView::view_proj), column-major.
        view_proj: Mat4,
        /// Texels per side of the map.
        map_size: u32,
        /// 1 for a spot light: texels whose centre ray leaves the cone are discarded.
        cone_mask: u32,
        pad0: u32,
        pad1: u32,
        /// The water's triangle-list indices and vertices.
        indices: u64 as CausticsMapIndices,
        vertices: u64 as CausticsMapVertices,
    }
}

caustics_core::gpu_push! {
    /// Push constants of `shaders/caustics_map/traced_rays.comp`: one chunk of texels' rays.
    struct TracedRaysPush {
        /// Clip to world space of the light view (LightView::inv_view_proj).
        inv_view_proj: Mat4,
        /// A spot's position with w = 1; w = 0 for the sun.
        spot: Vec4,
        /// The light's direction (the sun's, or the spot's axis), w = 0.
        direction: Vec4,
        rays: u64 as RayArray,
        /// Texels `first .. first + count` of the map, texel `x + size * y`.
        first: u32,
        count: u32,
        map_size: u32,
        /// The rays' mask: the water only.
        mask: u32,
        pad0: u32,
        pad1: u32,
    }
}

caustics_core::gpu_push! {
    /// Push constants of `shaders/caustics_map/traced_resolve.comp`: one chunk's hits into
    /// the map's buffers.
    struct TracedResolvePush {
        hits: u64 as HitArray,
        indices: u64 as UintArray,
        vertices: u64 as WaterVertexArray,
        positions: u64 as Vec4Array,
        normals: u64 as Vec4Array,
        first: u32,
        count: u32,
        triangle_count: u32,
        pad: u32,
    }
}

/// The GLSL of the push constants, `shaders/common/generated/caustics_map.glsl`.
pub(crate) const GLSL: Header = Header {
    name: "caustics_map",
    doc: "The push constants of the caustics-map pass (shaders/caustics_map/).",
    items: &[
        Item::Members(&CausticsMapPush::LAYOUT),
        Item::Members(&TracedRaysPush::LAYOUT),
        Item::Members(&TracedResolvePush::LAYOUT),
    ],
};

/// How the pass finds the water nearest the light at each texel.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum MapMethod {
    /// The seed's: the water mesh rasterised from the light into two render targets (depth
    /// test), then copied into the buffers ([`CausticsMapPass::record_draw`] and
    /// [`CausticsMapPass::record_resolve`]).
    #[default]
    Raster,
    /// Each texel's centre ray traced against the water by the frame's tracer, its closest
    /// hit interpolated straight into the buffers ([`CausticsMapPass::record_traced`]): no
    /// graphics stages and no image copy, for GPUs whose graphics stages are the slower path.
    Traced,
}

impl MapMethod {
    /// The name `--caustics-map-method` takes.
    pub fn name(self) -> &'static str {
        match self {
            Self::Raster => "raster",
            Self::Traced => "traced",
        }
    }
}

/// The rasterised map's pipeline and targets.
struct RasterTargets {
    pipeline: GraphicsPipeline,
    position: Image,
    normal: Image,
    depth: Image,
}

/// The traced map's pipelines and the scratch of one chunk of texels.
struct TracedMap {
    rays_pipeline: ComputePipeline,
    resolve_pipeline: ComputePipeline,
    rays: Buffer,
    hits: Buffer,
    /// Texels per chunk (the scratch's records).
    chunk: u32,
}

/// The most texels traced in one chunk, which sizes the traced map's scratch (80 MiB).
pub const TRACED_CHUNK_TEXELS: u32 = 1 << 20;

/// The caustics-map pass: its pipelines, render targets (rasterised) or ray scratch
/// (traced), and output buffers.
pub struct CausticsMapPass {
    rec: Recorder,
    raster: Option<RasterTargets>,
    traced: Option<TracedMap>,
    position_buffer: Buffer,
    normal_buffer: Buffer,
    size: u32,
    /// A draw is recorded whose resolve is not.
    drawn: bool,
}

impl CausticsMapPass {
    /// Builds the pipeline and allocates a `size x size` rasterised map (render targets,
    /// depth, output buffers: 68 bytes per texel, 1.06 GiB at 4096).
    pub fn new(ctx: &Context, size: u32) -> Result<Self> {
        Self::with_method(ctx, size, MapMethod::Raster)
    }

    /// As [`CausticsMapPass::new`], found by `method`. A traced map holds the output buffers
    /// (32 bytes per texel) and the scratch of [`TRACED_CHUNK_TEXELS`] rays and hits.
    pub fn with_method(ctx: &Context, size: u32, method: MapMethod) -> Result<Self> {
        Self::build(ctx, size, method, TRACED_CHUNK_TEXELS)
    }

    /// [`CausticsMapPass::with_method`], a traced map tracing at most `chunk` texels at a
    /// time.
    fn build(ctx: &Context, size: u32, method: MapMethod, chunk: u32) -> Result<Self> {
        if size == 0 || size > MAX_SIZE {
            return Err(CausticsMapError::BadSize(size));
        }
        let bytes = size as u64 * size as u64 * TEXEL_BYTES;
        let buffer = |name: &str| {
            ctx.create_buffer(
                bytes,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuOnly,
                name,
            )
        };
        let position_buffer = buffer("caustics map position buffer")?;
        let normal_buffer = buffer("caustics map normal buffer")?;
        let chunk = (size * size).min(chunk);
        let (raster, traced) = match method {
            MapMethod::Raster => (Some(Self::raster_targets(ctx, size)?), None),
            MapMethod::Traced => (None, Some(Self::traced_map(ctx, chunk)?)),
        };
        Ok(Self {
            rec: ctx.recorder(),
            raster,
            traced,
            position_buffer,
            normal_buffer,
            size,
            drawn: false,
        })
    }

    /// A traced map that traces `chunk` texels at a time (1 to [`TRACED_CHUNK_TEXELS`]),
    /// for tests of the chunking at small sizes.
    #[doc(hidden)]
    pub fn traced_in_chunks(ctx: &Context, size: u32, chunk: u32) -> Result<Self> {
        if chunk == 0 || chunk > TRACED_CHUNK_TEXELS {
            return Err(CausticsMapError::BadInput(format!(
                "a chunk of {chunk} texels: give 1 to {TRACED_CHUNK_TEXELS}"
            )));
        }
        Self::build(ctx, size, MapMethod::Traced, chunk)
    }

    /// The traced map's pipelines and the scratch of `chunk` texels.
    fn traced_map(ctx: &Context, chunk: u32) -> Result<TracedMap> {
        let scratch = |bytes: u64, name: &str| {
            ctx.create_buffer(
                bytes,
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::GpuOnly,
                name,
            )
        };
        Ok(TracedMap {
            rays_pipeline: crate::gbuffer::pipeline(
                ctx,
                "caustics map rays",
                TRACED_RAYS,
                size_of::<TracedRaysPush>(),
            )?,
            resolve_pipeline: crate::gbuffer::pipeline(
                ctx,
                "caustics map hits",
                TRACED_RESOLVE,
                size_of::<TracedResolvePush>(),
            )?,
            rays: scratch(
                u64::from(chunk) * size_of::<GpuRay>() as u64,
                "caustics map rays",
            )?,
            hits: scratch(
                u64::from(chunk) * size_of::<GpuHit>() as u64,
                "caustics map hits",
            )?,
            chunk,
        })
    }

    /// The rasterised map's pipeline and targets.
    fn raster_targets(ctx: &Context, size: u32) -> Result<RasterTargets> {
        let colors = [
            ColorAttachment {
                format: MAP_FORMAT,
                blend: None,
            },
            ColorAttachment {
                format: MAP_FORMAT,
                blend: None,
            },
        ];
        let pipeline = ctx.create_graphics_pipeline(&GraphicsPipelineDesc {
            name: PASS_NAME,
            vertex: VERT,
            fragment: Some(FRAG),
            topology: vk::PrimitiveTopology::TRIANGLE_LIST,
            // The light view may mirror and the water is seen from either side, so nothing
            // is culled.
            cull_mode: vk::CullModeFlags::NONE,
            push_constant_bytes: size_of::<CausticsMapPush>() as u32,
            color_attachments: &colors,
            depth: Some(DepthAttachment {
                format: DEPTH_FORMAT,
                compare: Some(vk::CompareOp::LESS),
                write: true,
            }),
            ..Default::default()
        })?;
        let extent = vk::Extent2D {
            width: size,
            height: size,
        };
        let target = |name: &str, format, usage| {
            ctx.create_image(&ImageDesc {
                name,
                format,
                extent,
                usage,
            })
        };
        let map_usage = vk::ImageUsageFlags::COLOR_ATTACHMENT | vk::ImageUsageFlags::SAMPLED;
        let position = target("caustics map positions", MAP_FORMAT, map_usage)?;
        let normal = target("caustics map normals", MAP_FORMAT, map_usage)?;
        let depth = target(
            "caustics map depth",
            DEPTH_FORMAT,
            vk::ImageUsageFlags::DEPTH_STENCIL_ATTACHMENT,
        )?;
        Ok(RasterTargets {
            pipeline,
            position,
            normal,
            depth,
        })
    }

    /// How this pass finds the water.
    pub fn method(&self) -> MapMethod {
        match self.traced {
            Some(_) => MapMethod::Traced,
            None => MapMethod::Raster,
        }
    }

    /// Texels per side.
    pub fn size(&self) -> u32 {
        self.size
    }

    /// Records the pass into `cmd` under the debug label [`PASS_NAME`]. Bad inputs are
    /// refused before anything is recorded.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &CausticsMapInputs<'_>,
    ) -> Result<CausticsMapOutputs<'_>> {
        self.record_draw(cmd, inputs)?;
        self.record_resolve(cmd)
    }

    /// The first part of [`CausticsMapPass::record`] (see the module header): the draw,
    /// under the debug label [`PASS_NAME`], leaving the images as colour attachments until
    /// [`CausticsMapPass::record_resolve`]. Bad inputs, or a draw whose resolve was not
    /// recorded, are refused before anything is recorded.
    pub fn record_draw(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &CausticsMapInputs<'_>,
    ) -> Result<()> {
        self.ready(inputs)?;
        self.rec.begin_label(cmd, PASS_NAME);
        let result = self.record_drawing(cmd, inputs);
        self.rec.end_label(cmd);
        result?;
        self.drawn = true;
        Ok(())
    }

    /// The second part of [`CausticsMapPass::record`]: the images into the buffers, under
    /// the debug label "caustics map copy", both then readable by any shader.
    pub fn record_resolve(&mut self, cmd: vk::CommandBuffer) -> Result<CausticsMapOutputs<'_>> {
        if !self.drawn {
            return Err(CausticsMapError::BadInput(
                "record_resolve without a draw: call record_draw first".to_string(),
            ));
        }
        self.rec.begin_label(cmd, "caustics map copy");
        let result = self.record_copies(cmd);
        self.rec.end_label(cmd);
        self.drawn = false;
        result?;
        Ok(self.outputs())
    }

    /// As [`CausticsMapPass::record`], inside a scope of `timer` named [`PASS_NAME`] (which
    /// also labels it).
    pub fn record_timed(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &CausticsMapInputs<'_>,
        timer: &mut GpuTimer,
    ) -> Result<CausticsMapOutputs<'_>> {
        self.ready(inputs)?;
        timer.begin(cmd, PASS_NAME);
        let result = self
            .record_drawing(cmd, inputs)
            .and_then(|()| self.record_copies(cmd));
        timer.end(cmd);
        result?;
        Ok(self.outputs())
    }

    /// The maps as the last record left them (unspecified before the first).
    pub fn outputs(&self) -> CausticsMapOutputs<'_> {
        CausticsMapOutputs {
            size: self.size,
            position: self.raster.as_ref().map(|r| &r.position),
            normal: self.raster.as_ref().map(|r| &r.normal),
            position_buffer: &self.position_buffer,
            normal_buffer: &self.normal_buffer,
        }
    }

    /// The whole pass by tracing (a map made with [`MapMethod::Traced`]), under the debug
    /// label [`PASS_NAME`]: each texel's centre ray ([`LightView::texel_to_ray`], masked by
    /// `mask`, which should select only the water) traced by `tracer`, chunk by chunk, and its
    /// closest hit interpolated into the buffers as the rasteriser writes them; the hit's
    /// primitive is taken as the index buffer's triangle, so the tracer's water mesh must be
    /// the same triangles in the same order, and its instance must be placed in world space
    /// as the vertices are. The buffers are then readable by any shader, as after
    /// [`CausticsMapPass::record`]; no image is written.
    pub fn record_traced(
        &mut self,
        cmd: vk::CommandBuffer,
        tracer: &dyn Tracer,
        inputs: &CausticsMapInputs<'_>,
        mask: u32,
    ) -> Result<CausticsMapOutputs<'_>> {
        let Some(traced) = &self.traced else {
            return Err(CausticsMapError::BadInput(
                "this caustics map is rasterised: record it with record or record_draw".to_string(),
            ));
        };
        self.check(inputs)?;
        if tracer.backend() == TraceBackend::Cpu {
            return Err(CausticsMapError::BadInput(
                "a traced caustics map needs a GPU trace backend, not the CPU one".to_string(),
            ));
        }
        let view = inputs.view;
        if !view.inv_view_proj.is_finite() {
            return Err(CausticsMapError::BadInput(
                "the light view's inverse matrix is not finite".to_string(),
            ));
        }
        let (spot, direction) = match view.projection {
            Projection::Parallel { direction, .. } => (Vec4::ZERO, direction.extend(0.0)),
            Projection::Perspective {
                position,
                direction,
                ..
            } => (position.extend(1.0), direction.extend(0.0)),
        };
        let rec = &self.rec;
        let ctx_device = rec.device();
        let stages = crate::gbuffer::trace_stages(tracer.backend());
        let texels = self.size * self.size;
        rec.begin_label(cmd, PASS_NAME);
        let result = (|| -> Result<()> {
            // Earlier readers of the buffers (the previous frame's) and of the scratch.
            rec.barrier(
                cmd,
                &[],
                &[
                    BufferBarrier::new(
                        &self.position_buffer,
                        Access::ShaderRead,
                        Access::ShaderReadWrite,
                    ),
                    BufferBarrier::new(
                        &self.normal_buffer,
                        Access::ShaderRead,
                        Access::ShaderReadWrite,
                    ),
                ],
            )?;
            let mut first = 0;
            while first < texels {
                let count = traced.chunk.min(texels - first);
                crate::gbuffer::shader_barrier_on(ctx_device, cmd, stages);
                traced.rays_pipeline.dispatch(
                    cmd,
                    &TracedRaysPush {
                        inv_view_proj: view.inv_view_proj,
                        spot,
                        direction,
                        rays: traced.rays.device_address(),
                        first,
                        count,
                        map_size: self.size,
                        mask,
                        pad0: 0,
                        pad1: 0,
                    },
                    crate::gbuffer::dispatch_grid(count),
                )?;
                crate::gbuffer::shader_barrier_on(ctx_device, cmd, stages);
                tracer
                    .record(cmd, &traced.rays, &traced.hits, count)
                    .map_err(|e| CausticsMapError::BadInput(format!("tracing the map: {e}")))?;
                crate::gbuffer::shader_barrier_on(ctx_device, cmd, stages);
                traced.resolve_pipeline.dispatch(
                    cmd,
                    &TracedResolvePush {
                        hits: traced.hits.device_address(),
                        indices: inputs.indices.device_address(),
                        vertices: inputs.vertices.device_address(),
                        positions: self.position_buffer.device_address(),
                        normals: self.normal_buffer.device_address(),
                        first,
                        count,
                        triangle_count: inputs.index_count / 3,
                        pad: 0,
                    },
                    crate::gbuffer::dispatch_grid(count),
                )?;
                first += count;
            }
            rec.barrier(
                cmd,
                &[],
                &[
                    BufferBarrier::new(
                        &self.position_buffer,
                        Access::ShaderReadWrite,
                        Access::ShaderRead,
                    ),
                    BufferBarrier::new(
                        &self.normal_buffer,
                        Access::ShaderReadWrite,
                        Access::ShaderRead,
                    ),
                ],
            )?;
            Ok(())
        })();
        rec.end_label(cmd);
        result?;
        Ok(self.outputs())
    }

    /// Whether a draw may be recorded: a rasterised map, no draw waiting for its resolve,
    /// and good inputs.
    fn ready(&self, inputs: &CausticsMapInputs<'_>) -> Result<()> {
        if self.raster.is_none() {
            return Err(CausticsMapError::BadInput(
                "this caustics map is traced: record it with record_traced".to_string(),
            ));
        }
        if self.drawn {
            return Err(CausticsMapError::BadInput(
                "record_draw twice: the first draw's record_resolve is missing".to_string(),
            ));
        }
        self.check(inputs)
    }

    fn check(&self, inputs: &CausticsMapInputs<'_>) -> Result<()> {
        let bad = |msg: String| Err(CausticsMapError::BadInput(msg));
        let (v, i) = (inputs.vertices, inputs.indices);
        let stride = size_of::<WaterVertex>() as u64;
        if !v.usage().contains(vk::BufferUsageFlags::STORAGE_BUFFER) {
            return bad(format!(
                "vertex buffer `{}` lacks STORAGE_BUFFER usage (the vertex shader reads it \
                 through its address)",
                v.name()
            ));
        }
        if !v.size().is_multiple_of(stride) {
            return bad(format!(
                "vertex buffer `{}` holds {} bytes, not a whole number of {stride}-byte \
                 WaterVertex records",
                v.name(),
                v.size()
            ));
        }
        if !i.usage().contains(vk::BufferUsageFlags::STORAGE_BUFFER) {
            return bad(format!(
                "index buffer `{}` lacks STORAGE_BUFFER usage (the vertex shader reads it \
                 through its address)",
                i.name()
            ));
        }
        let count = inputs.index_count;
        if count == 0 || !count.is_multiple_of(3) {
            return bad(format!(
                "{count} indices do not make a triangle list (a non-zero multiple of 3)"
            ));
        }
        if count as u64 * 4 > i.size() {
            return bad(format!(
                "{count} indices need {} bytes, index buffer `{}` holds {}",
                count as u64 * 4,
                i.name(),
                i.size()
            ));
        }
        if count / 3 > MAX_TRIANGLES {
            return bad(format!(
                "{} triangles are more than the {MAX_TRIANGLES} whose index a float holds",
                count / 3
            ));
        }
        if !inputs.view.view_proj.is_finite() {
            return bad("the light view's matrix is not finite".to_string());
        }
        Ok(())
    }

    fn record_drawing(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &CausticsMapInputs<'_>,
    ) -> Result<()> {
        let rec = &self.rec;
        let raster = self.raster.as_ref().expect("ready() checked it");
        let (pos, nrm, depth) = (&raster.position, &raster.normal, &raster.depth);
        let push = CausticsMapPush {
            view_proj: inputs.view.view_proj,
            map_size: self.size,
            cone_mask: matches!(inputs.view.projection, Projection::Perspective { .. }) as u32,
            pad0: 0,
            pad1: 0,
            indices: inputs.indices.device_address(),
            vertices: inputs.vertices.device_address(),
        };
        // Binding and pushing may come before the rendering begins; a failed push then
        // leaves nothing half-recorded.
        raster.pipeline.bind(cmd);
        raster.pipeline.push(cmd, &push)?;
        // The targets are cleared, so their contents are discarded; the barrier still waits
        // for the previous frame's readers (any shader) and depth writes.
        rec.barrier(
            cmd,
            &[
                ImageBarrier::discard(pos, Access::ShaderRead, Access::ColorAttachment),
                ImageBarrier::discard(nrm, Access::ShaderRead, Access::ColorAttachment),
                ImageBarrier::discard(depth, Access::DepthAttachment, Access::DepthAttachment),
            ],
            &[],
        )?;
        rec.begin_rendering(
            cmd,
            &Rendering {
                name: PASS_NAME,
                colors: &[
                    ColorTarget {
                        image: pos,
                        clear: Some([0.0; 4]),
                    },
                    ColorTarget {
                        image: nrm,
                        clear: Some([0.0; 4]),
                    },
                ],
                depth: Some(DepthTarget {
                    image: depth,
                    clear: Some(1.0),
                }),
            },
        )?;
        let d = rec.device();
        // SAFETY: `cmd` is recording inside the rendering begun above; the vertex shader reads
        // `index_count` indices and the vertices they name through the buffers' addresses,
        // whose sizes were checked.
        unsafe { d.cmd_draw(cmd, inputs.index_count, 1, 0, 0) };
        rec.end_rendering(cmd);
        Ok(())
    }

    fn record_copies(&self, cmd: vk::CommandBuffer) -> Result<()> {
        let rec = &self.rec;
        let raster = self.raster.as_ref().expect("a draw was recorded");
        let (pos, nrm) = (&raster.position, &raster.normal);
        let (pos_buf, nrm_buf) = (&self.position_buffer, &self.normal_buffer);
        rec.barrier(
            cmd,
            &[
                ImageBarrier::new(pos, Access::ColorAttachment, Access::TransferRead),
                ImageBarrier::new(nrm, Access::ColorAttachment, Access::TransferRead),
            ],
            &[
                BufferBarrier::new(pos_buf, Access::ShaderRead, Access::TransferWrite),
                BufferBarrier::new(nrm_buf, Access::ShaderRead, Access::TransferWrite),
            ],
        )?;
        rec.copy_image_to_buffer(cmd, pos, pos_buf, 0)?;
        rec.copy_image_to_buffer(cmd, nrm, nrm_buf, 0)?;
        rec.barrier(
            cmd,
            &[
                ImageBarrier::new(pos, Access::TransferRead, Access::ShaderRead),
                ImageBarrier::new(nrm, Access::TransferRead, Access::ShaderRead),
            ],
            &[
                BufferBarrier::new(pos_buf, Access::TransferWrite, Access::ShaderRead),
                BufferBarrier::new(nrm_buf, Access::TransferWrite, Access::ShaderRead),
            ],
        )?;
        Ok(())
    }
}
