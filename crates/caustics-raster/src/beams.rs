//! Steps 4 to 6 of the method (seed sections 14.3.4 to 14.3.6), rasterised, for a camera in
//! the water: each water triangle tessellated by its compression ratio, one beam per
//! tessellated triangle built by a geometry shader, and every beam's in-scattered light added
//! along the eye rays into a radiance target (the renderer makes it half the screen's size).
//! A camera above the water, or a device without tessellation or geometry shaders
//! ([`BeamPass::missing_feature`]), takes the compute gather ([`crate::BeamGather`]).
//!
//! Inputs ([`BeamInputs`]): the frame's water mesh ([`WaterVertex`] buffer, u32 indices);
//! step 1's outputs in `caustics_trace::workloads::RefractedMesh`'s layout (`vec4` refracted
//! positions, w = 1 valid; [`RefractedVertex`] records, only `transmittance` read; an f32
//! compression ratio per triangle), one mesh per RGB channel when [`BeamInputs::channels`]
//! is 3; the scene's [`Light`] (sun or spot), the medium and a pinhole [`BeamCamera`];
//! optionally `occluders`, a G-buffer of the same camera at the target's size whose surfaces
//! end the eye rays (without it nothing occludes the beams), and [`BeamInputs::bounce`]
//! ([`BounceBeams`], the one-bounce beams of seed section 14.3.5). Every buffer needs a
//! device address; the caller makes its writes visible to [`Access::ShaderRead`].
//!
//! Output ([`BeamOutputs`]): an `RGBA32F` image of the settings' size, rgb the in-scattered
//! radiance, a the chords added; and three u32 counters: triangles that reached the geometry
//! shader, beams drawn, beams drawn as boxes. Both sum the pass's draws: one per channel, and
//! as many again with [`BeamInputs::bounce`], all with the same pipeline.
//!
//! Recording and state left: [`BeamPass::record`], or [`BeamPass::record_draw`] (clear and
//! draw; the target stays a colour attachment that nothing after waits for) and later
//! [`BeamPass::finish`], so that other work overlaps the draw. `finish` leaves the target in
//! [`Access::ShaderRead`] or [`Access::TransferRead`] (the caller returns it to `ShaderRead`
//! after its copy, where the next draw expects it) and the counters readable by shaders.
//!
//! Invariants:
//! - Step 4 (`beam.tesc`): `caustics_core::beam::TessellationPolicy`'s factor from the ratio;
//!   culled where a corner has no refracted hit or the ratio does not carry light. Step 5
//!   interpolates the coarse corners' water points, hits and transmittances (no re-trace).
//! - A beam is the volume its three rays sweep between caps at 0.1 % and 99.9 % of each
//!   water->hit segment, past a focus as well as before it, so neighbouring beams tile the
//!   medium. Each adds its chord once per pixel: the geometry shader draws the faces toward
//!   the eye of a convex surface around it (`caustics_core::beam::beam_hull` where that is
//!   convex, else a box along the rays; one screen triangle with the eye inside).
//! - The chord and its integral are `beam_radiance` of `shaders/common/beams.glsl`, shared
//!   with the gather: the midpoint rule on at most [`MAX_CHORD_STEPS`] equal steps of at most
//!   an eighth of the beam (relative error `(sigma_t h)^2 / 24` for a step h), the compression
//!   ratio capped at [`MAX_COMPRESSION`]. A spot lights each tessellated triangle from its
//!   position (`E = I / r^2`); a triangle whose centroid is outside the cone is culled.
//!
//! Shaders: `shaders/beams/beam.vert`, `.tesc`, `.tese`, `.geom`, `.frag`; shared push
//! constants, hull, light, beam shape and chord in `shaders/common/beams.glsl`. Measurements
//! are in BENCHMARKS.md ("The hulls"), approximations in docs/limitations.md.

use caustics_core::beam::TessellationPolicy;
use caustics_core::gpu_layout::{GpuStruct, Header, Item};
use caustics_core::medium::Medium;
use caustics_core::scene::Light;
use caustics_core::shader_types::{RefractedVertex, WaterVertex};
use caustics_gpu::{
    Access, Blend, Buffer, BufferBarrier, ColorAttachment, ColorTarget, Context, GpuError,
    GraphicsPipeline, GraphicsPipelineDesc, Image, ImageBarrier, ImageDesc, MemoryLocation,
    Recorder, Rendering, Tessellation, vk,
};
use glam::{Mat4, Vec3};

use crate::beam_gather::{MAX_CHORD_STEPS, MAX_COMPRESSION};

const VERT: &[u8] = include_bytes!("../../../shaders/spirv/beams/beam.vert.spv");
const TESC: &[u8] = include_bytes!("../../../shaders/spirv/beams/beam.tesc.spv");
const TESE: &[u8] = include_bytes!("../../../shaders/spirv/beams/beam.tese.spv");
const GEOM: &[u8] = include_bytes!("../../../shaders/spirv/beams/beam.geom.spv");
const FRAG: &[u8] = include_bytes!("../../../shaders/spirv/beams/beam.frag.spv");

/// The name of the pass in debug labels.
pub const PASS_NAME: &str = "volumetric beams";

/// Format of the radiance target.
pub const RADIANCE_FORMAT: vk::Format = vk::Format::R32G32B32A32_SFLOAT;

caustics_core::gpu_consts! {
    /// Bits of `BeamPush::flags` (the gather's `GatherPush::flags` shares the first two).
    pub(crate) const BEAM_FLAGS = [
        /// `BeamSettings::ignore_compression`: every beam as uncompressed (E_beam = E * T).
        pub(crate) const BEAM_IGNORE_COMPRESSION: u32 = 1;
        /// `BeamSettings::blend_back_faces`: the chord added on back faces too.
        pub(crate) const BEAM_BLEND_BACK_FACES: u32 = 2;
        /// Bits 2-3 hold 0 (every channel) or 1 + c (only channel c's radiance: dispersion,
        /// one draw per channel, each from its own refracted mesh).
        const BEAM_CHANNEL_SHIFT: u32 = 2;
        /// Diagnostics for tests: clip the eye ray by planes fitted to the beam's hull (the
        /// pass before beam_radiance), which loses the light past a focus, where the hull
        /// folds.
        const BEAM_FOLDED_HULLS: u32 = 32;
    ];
}

/// Why the pass could not be built or recorded.
#[derive(Debug, thiserror::Error)]
pub enum BeamError {
    #[error("the beam pass needs {0}, which this device lacks")]
    MissingFeature(&'static str),
    #[error("beam target size {0}x{1} is out of range (1 to 16384 per side)")]
    BadSize(u32, u32),
    #[error("beam pass input: {0}")]
    BadInput(String),
    #[error(transparent)]
    Gpu(#[from] GpuError),
}

pub type Result<T, E = BeamError> = std::result::Result<T, E>;

/// A pinhole camera: eye position and the world-to-clip matrix (Vulkan clip space, depth
/// 0..1) of the target the beams are drawn into.
#[derive(Clone, Copy, Debug)]
pub struct BeamCamera {
    pub position: Vec3,
    pub view_proj: Mat4,
}

/// How the pass is built.
#[derive(Clone, Copy, Debug)]
pub struct BeamSettings {
    /// Width and height of the radiance target (half the screen in the renderer).
    pub width: u32,
    pub height: u32,
    /// Step 4's factor rule; `max_factor` is `render.max_tessellation` (seed demo: 16).
    pub policy: TessellationPolicy,
    /// Ratios not above this carry no light and are culled (`carries_light`).
    pub threshold: f32,
    /// Diagnostics for tests: treat every beam as uncompressed (E_beam = E * T).
    pub ignore_compression: bool,
    /// Diagnostics for tests: add the chord on back faces too (counts beams twice).
    pub blend_back_faces: bool,
    /// Diagnostics for tests: clip the eye ray by planes fitted to each beam's hull, as the
    /// pass did before it followed the rays past a focus (where the hull folds and that
    /// light is lost). Only the hulls read it.
    #[doc(hidden)]
    pub folded_hulls: bool,
}

impl BeamSettings {
    pub fn new(width: u32, height: u32) -> Self {
        Self {
            width,
            height,
            policy: TessellationPolicy::default(),
            threshold: 0.0,
            ignore_compression: false,
            blend_back_faces: false,
            folded_hulls: false,
        }
    }
}

/// What the pass draws in one frame; see the module header.
#[derive(Clone, Copy)]
pub struct BeamInputs<'a> {
    /// `WaterVertex[vertex_count]`.
    pub water: &'a Buffer,
    /// `uint[3 * triangle_count]`.
    pub indices: &'a Buffer,
    pub vertex_count: u32,
    pub triangle_count: u32,
    /// `vec4[channels * vertex_count]`, step 1's refracted positions (w = valid).
    pub refracted_positions: &'a Buffer,
    /// `RefractedVertex[channels * vertex_count]`.
    pub refracted_vertices: &'a Buffer,
    /// `float[channels * triangle_count]`, step 1's compression ratios.
    pub ratios: &'a Buffer,
    /// Refracted meshes in the three buffers above: 1, or 3 under dispersion (channel c's
    /// after the c before it, `RefractedMeshOutputs::channels`), each lighting only its
    /// channel.
    pub channels: u32,
    /// The sun (unit travel direction, irradiance E on a plane perpendicular to it) or a spot
    /// (position, cone axis and half-angle, intensity I in W/sr).
    pub light: Light,
    pub medium: &'a Medium,
    pub camera: BeamCamera,
    /// The hulls' occluders: `vec4 position_depth[width * height]` of a G-buffer of the same
    /// camera at the target's size (xyz the surface a pixel sees, w its linear depth, +inf
    /// or 0 where none), whose surfaces end each pixel's eye ray, so that nothing behind an
    /// object scatters toward the eye; `None` when nothing occludes the beams. The gather
    /// (`BeamGather`) takes its surfaces from its own inputs and ignores this.
    pub occluders: Option<&'a Buffer>,
    /// The one-bounce beams (seed 14.3.5, step 4's option), drawn after the refracted ones
    /// into the same target; `None` draws none. The gather (`BeamGather`) ignores them.
    pub bounce: Option<BounceBeams<'a>>,
}

/// The one-bounce beams: each water triangle's second beam, from its refracted hits (the
/// tops, [`BeamInputs::refracted_positions`]) to where the light the surface there mirrors
/// lands next (step 1's one-bounce rays, `caustics_trace::workloads::BounceOutputs`, same
/// layout and channels as the refracted mesh), carrying the refracted beam's light that
/// reaches its top times the albedo of the surface hit: `E T albedo exp(-sigma_t l_water)`
/// over the water triangle's light-perpendicular area, as the seed's one-bounce map sends
/// it (a mirror-like bounce of a diffuse surface's light: the same flux, spread along one
/// direction rather than over the hemisphere).
#[derive(Clone, Copy)]
pub struct BounceBeams<'a> {
    /// `vec4[channels * vertex_count]`: the one-bounce hits (w = valid).
    pub positions: &'a Buffer,
    /// `RefractedVertex[channels * vertex_count]`: the one-bounce rays' records
    /// (transmittance: the refracted ray's, carried; 0 where shadow-culled).
    pub vertices: &'a Buffer,
    /// `float[channels * triangle_count]`: the one-bounce beams' compression ratios
    /// (tessellation and culling, as the refracted beams').
    pub ratios: &'a Buffer,
    /// `vec4[albedo_count]`: rgb albedo per instance of the traced scene (the ids in the
    /// refracted records); instances past it reflect nothing.
    pub albedo: &'a Buffer,
    pub albedo_count: u32,
}

/// The pass's results, valid once the recording ran.
#[derive(Clone, Copy)]
pub struct BeamOutputs<'a> {
    /// `RGBA32F`, rgb in-scattered radiance, a = chords added; in [`Access::ShaderRead`].
    pub radiance: &'a Image,
    /// `uint[3]`: tessellated triangles seen by the geometry shader, beams drawn (those
    /// carrying light), beams drawn as boxes (their hull not convex: folded or twisted).
    pub counters: &'a Buffer,
}

caustics_core::gpu_struct! {
    /// The per-frame parameters the host writes, 160 bytes.
    pub(crate) struct BeamParams {
        /// World to clip space of the camera, column-major.
        pub(crate) view_proj: [f32; 16] as mat4,
        /// xyz eye position.
        pub(crate) camera: [f32; 4],
        /// xyz sun: unit travel direction; spot: unit cone axis, w = cos(half-angle).
        pub(crate) light_dir: [f32; 4],
        /// rgb sun: irradiance E perpendicular to light_dir; spot: intensity I.
        pub(crate) irradiance: [f32; 4],
        /// rgb scattering coefficient, w = HG g.
        pub(crate) sigma_s: [f32; 4],
        /// rgb extinction coefficient.
        pub(crate) sigma_t: [f32; 4],
        /// xyz spot position, w = 1 for a spot, 0 for the sun.
        pub(crate) light_position: [f32; 4],
    }
}

caustics_core::gpu_push! {
    /// The push constants of the beam pipeline's stages (`shaders/common/beams.glsl`); 128
    /// bytes, all that every Vulkan device offers.
    struct BeamPush {
        /// Water index buffer, 3 per triangle.
        indices: u64 as UintArray,
        /// Water vertices.
        water: u64 as WaterVertexArray,
        /// Step 1 positions: xyz hit, w = valid.
        refracted: u64 as Vec4Array,
        /// Step 1 records (transmittance)
        records: u64 as RefractedVertexIn,
        /// Step 1 per-triangle compression ratio.
        ratios: u64 as FloatArray,
        /// [0] tessellated triangles, [1] beams drawn, [2] as boxes.
        counters: u64 as UintArray,
        params: u64 as BeamParamsRef,
        triangle_count: u32,
        vertex_count: u32,
        max_factor: u32,
        reference_ratio: f32,
        threshold: f32,
        flags: u32,
        /// Largest compression ratio (MAX_COMPRESSION in beam_gather.rs)
        max_compression: f32,
        /// Most midpoint steps per chord (MAX_CHORD_STEPS)
        chord_steps: u32,
        /// 0, or the straight view's position_depth at the target's size.
        occluders: u64 as Vec4Array,
        /// The target's width, for the occluders' pixel index.
        width: u32,
        /// Entries in `albedo`
        albedo_count: u32,
        /// One-bounce beams (tops != 0): the beams start at step 1's refracted hits (`tops`, with
        /// their records `top_records`) and end at the one-bounce hits (`refracted`, `records`,
        /// `ratios`); each carries albedo[instance of its top's hit] * exp(-sigma_t * distance
        /// water -> top) of its water triangle's light. 0: the beams start at the water.
        tops: u64 as Vec4Array,
        top_records: u64 as RefractedVertexIn,
        /// Rgb per instance.
        albedo: u64 as Vec4Array,
    }
}

/// The GLSL of the pass's records, push constants and flags,
/// `shaders/common/generated/beams.glsl`.
pub(crate) const GLSL: Header = Header {
    name: "beams",
    doc: "The records, push constants and flags of the beam pass (shaders/beams/).",
    items: &[
        Item::Consts(&BEAM_FLAGS),
        Item::Struct(&BeamParams::LAYOUT),
        Item::Members(&BeamPush::LAYOUT),
    ],
};

/// The beam pass: pipeline, parameter and counter buffers and the radiance target.
pub struct BeamPass {
    rec: Recorder,
    pipeline: GraphicsPipeline,
    radiance: Image,
    params: Buffer,
    counters: Buffer,
    settings: BeamSettings,
    /// A draw is recorded whose [`BeamPass::finish`] is not.
    drawn: bool,
}

/// The light's part of [`BeamParams`]: the sun's direction and irradiance (w 0), or the spot's
/// axis with w = cos(half-angle), intensity, and position with w = 1.
pub(crate) fn light_params(light: &Light) -> BeamParams {
    let (light_dir, irradiance, light_position) = match *light {
        Light::Directional {
            direction,
            irradiance,
        } => (direction.extend(0.0), irradiance, [0.0; 4]),
        Light::Spot {
            position,
            direction,
            cone_angle_deg,
            intensity,
        } => (
            direction
                .normalize_or_zero()
                .extend(cone_angle_deg.to_radians().cos()),
            intensity,
            position.extend(1.0).to_array(),
        ),
    };
    BeamParams {
        view_proj: [0.0; 16],
        camera: [0.0; 4],
        light_dir: light_dir.to_array(),
        irradiance: irradiance.extend(0.0).to_array(),
        sigma_s: [0.0; 4],
        sigma_t: [0.0; 4],
        light_position,
    }
}

impl BeamPass {
    /// The first device feature the pass needs that `ctx`'s device lacks, `None` when it
    /// can run (without them, [`crate::BeamGather`] makes the volumetrics in compute).
    pub fn missing_feature(ctx: &Context) -> Option<&'static str> {
        let f = ctx.features();
        [
            (f.tessellation_shader, "tessellationShader"),
            (f.geometry_shader, "geometryShader"),
            (
                f.vertex_pipeline_stores_and_atomics,
                "vertexPipelineStoresAndAtomics (the geometry shader counts its beams)",
            ),
            (f.shader_int64, "shaderInt64"),
        ]
        .into_iter()
        .find_map(|(has, name)| (!has).then_some(name))
    }

    pub fn new(ctx: &Context, settings: &BeamSettings) -> Result<Self> {
        if let Some(missing) = Self::missing_feature(ctx) {
            return Err(BeamError::MissingFeature(missing));
        }
        let (w, h) = (settings.width, settings.height);
        if w == 0 || h == 0 || w > 16384 || h > 16384 {
            return Err(BeamError::BadSize(w, h));
        }
        let colors = [ColorAttachment {
            format: RADIANCE_FORMAT,
            blend: Some(Blend::Additive),
        }];
        let pipeline = ctx.create_graphics_pipeline(&GraphicsPipelineDesc {
            name: PASS_NAME,
            vertex: VERT,
            tessellation: Some(Tessellation {
                control: TESC,
                evaluation: TESE,
                patch_control_points: 3,
            }),
            geometry: Some(GEOM),
            fragment: Some(FRAG),
            topology: vk::PrimitiveTopology::PATCH_LIST,
            // Faces are told apart in the fragment shader from the hull's outward normals, so
            // the result does not depend on the projection's handedness; nothing is culled.
            cull_mode: vk::CullModeFlags::NONE,
            push_constant_bytes: size_of::<BeamPush>() as u32,
            color_attachments: &colors,
            ..Default::default()
        })?;
        let radiance = ctx.create_image(&ImageDesc {
            name: "beam in-scattered radiance",
            format: RADIANCE_FORMAT,
            extent: vk::Extent2D {
                width: w,
                height: h,
            },
            usage: vk::ImageUsageFlags::COLOR_ATTACHMENT
                | vk::ImageUsageFlags::SAMPLED
                | vk::ImageUsageFlags::TRANSFER_SRC,
        })?;
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER
            | vk::BufferUsageFlags::TRANSFER_DST
            | vk::BufferUsageFlags::TRANSFER_SRC
            | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS;
        let params = ctx.create_buffer(
            size_of::<BeamParams>() as u64,
            usage,
            MemoryLocation::GpuOnly,
            "beam parameters",
        )?;
        let counters = ctx.create_buffer(16, usage, MemoryLocation::GpuOnly, "beam counters")?;
        Ok(Self {
            rec: ctx.recorder(),
            pipeline,
            radiance,
            params,
            counters,
            settings: *settings,
            drawn: false,
        })
    }

    /// The settings the pass was built with.
    pub fn settings(&self) -> &BeamSettings {
        &self.settings
    }

    /// Records the pass into `cmd` under the debug label [`PASS_NAME`]: clears the target,
    /// draws every water triangle's beams and leaves the target and counters readable.
    pub fn record(
        &mut self,
        cmd: vk::CommandBuffer,
        inputs: &BeamInputs<'_>,
    ) -> Result<BeamOutputs<'_>> {
        self.record_draw(cmd, inputs)?;
        self.finish(cmd, Access::ShaderRead)
    }

    /// The first part of [`BeamPass::record`], so that other work overlaps the draw: clears
    /// the target and draws the beams under the debug label [`PASS_NAME`], leaving the
    /// target as a colour attachment and nothing after it waiting for the draw until
    /// [`BeamPass::finish`] (work recorded in between should wait only for its own stages,
    /// as compute passes that barrier compute to compute do). Bad inputs, or a draw not yet
    /// finished, are refused before anything is recorded.
    pub fn record_draw(&mut self, cmd: vk::CommandBuffer, inputs: &BeamInputs<'_>) -> Result<()> {
        if self.drawn {
            return Err(BeamError::BadInput(
                "record_draw twice: the first draw's finish is missing".to_string(),
            ));
        }
        self.check(inputs)?;
        self.rec.begin_label(cmd, PASS_NAME);
        let result = self.record_checked(cmd, inputs);
        self.rec.end_label(cmd);
        result?;
        self.drawn = true;
        Ok(())
    }

    /// The second part of [`BeamPass::record`]: the target from the draw to `next`
    /// ([`Access::ShaderRead`], or [`Access::TransferRead`] for a copy, after which the
    /// caller returns it to [`Access::ShaderRead`], where the next draw expects it) and the
    /// counters readable by shaders.
    pub fn finish(&mut self, cmd: vk::CommandBuffer, next: Access) -> Result<BeamOutputs<'_>> {
        if !self.drawn {
            return Err(BeamError::BadInput(
                "finish without a draw: call record_draw first".to_string(),
            ));
        }
        if !matches!(next, Access::ShaderRead | Access::TransferRead) {
            return Err(BeamError::BadInput(format!(
                "the beams' target can go to ShaderRead or TransferRead, not {next:?}"
            )));
        }
        self.drawn = false;
        self.rec.barrier(
            cmd,
            &[ImageBarrier::new(
                &self.radiance,
                Access::ColorAttachment,
                next,
            )],
            &[BufferBarrier::new(
                &self.counters,
                Access::ShaderReadWrite,
                Access::ShaderRead,
            )],
        )?;
        Ok(self.outputs())
    }

    /// The outputs as the last record left them.
    pub fn outputs(&self) -> BeamOutputs<'_> {
        BeamOutputs {
            radiance: &self.radiance,
            counters: &self.counters,
        }
    }

    fn check(&self, i: &BeamInputs<'_>) -> Result<()> {
        check_inputs(i)
    }

    fn record_checked(&mut self, cmd: vk::CommandBuffer, i: &BeamInputs<'_>) -> Result<()> {
        let s = &self.settings;
        let m = i.medium;
        let params = BeamParams {
            view_proj: i.camera.view_proj.to_cols_array(),
            camera: i.camera.position.extend(1.0).to_array(),
            sigma_s: m.scattering.extend(m.phase.mean_cosine()).to_array(),
            sigma_t: m.extinction().extend(0.0).to_array(),
            ..light_params(&i.light)
        };
        let flags = if s.ignore_compression {
            BEAM_IGNORE_COMPRESSION
        } else {
            0
        } | if s.blend_back_faces {
            BEAM_BLEND_BACK_FACES
        } else {
            0
        } | if s.folded_hulls { BEAM_FOLDED_HULLS } else { 0 };
        if let Some(o) = i.occluders {
            let bytes = 16 * u64::from(s.width) * u64::from(s.height);
            if o.size() < bytes {
                return Err(BeamError::BadInput(format!(
                    "occluders `{}` hold {} bytes, fewer than the {bytes} of the {}x{} target",
                    o.name(),
                    o.size(),
                    s.width,
                    s.height
                )));
            }
        }
        let reference = s.policy.reference_ratio;
        let base = BeamPush {
            indices: i.indices.device_address(),
            water: i.water.device_address(),
            refracted: i.refracted_positions.device_address(),
            records: i.refracted_vertices.device_address(),
            ratios: i.ratios.device_address(),
            counters: self.counters.device_address(),
            params: self.params.device_address(),
            triangle_count: i.triangle_count,
            vertex_count: i.vertex_count,
            max_factor: s
                .policy
                .max_factor
                .clamp(1, TessellationPolicy::MAX_HARDWARE_FACTOR),
            reference_ratio: if reference.is_finite() && reference > 0.0 {
                reference
            } else {
                1.0
            },
            threshold: s.threshold,
            flags,
            max_compression: MAX_COMPRESSION,
            chord_steps: MAX_CHORD_STEPS,
            occluders: i.occluders.map_or(0, |b| b.device_address()),
            width: s.width,
            albedo_count: 0,
            tops: 0,
            top_records: 0,
            albedo: 0,
        };
        // The one-bounce draws: the refracted hits are the tops, the bounce hits the bottoms.
        let bounce = i.bounce.map(|b| BeamPush {
            refracted: b.positions.device_address(),
            records: b.vertices.device_address(),
            ratios: b.ratios.device_address(),
            tops: base.refracted,
            top_records: base.records,
            albedo: b.albedo.device_address(),
            albedo_count: b.albedo_count,
            ..base
        });
        let rec = &self.rec;
        let d = rec.device();
        // The previous frame's shaders may still read the parameters and counters.
        rec.barrier(
            cmd,
            &[],
            &[
                BufferBarrier::new(&self.params, Access::ShaderRead, Access::TransferWrite),
                BufferBarrier::new(
                    &self.counters,
                    Access::ShaderReadWrite,
                    Access::TransferWrite,
                ),
            ],
        )?;
        // SAFETY: both buffers have TRANSFER_DST usage and the sizes written fit them.
        unsafe {
            d.cmd_update_buffer(cmd, self.params.raw(), 0, bytemuck::bytes_of(&params));
            d.cmd_fill_buffer(cmd, self.counters.raw(), 0, 16, 0);
        }
        rec.barrier(
            cmd,
            &[ImageBarrier::discard(
                &self.radiance,
                Access::ShaderRead,
                Access::ColorAttachment,
            )],
            &[
                BufferBarrier::new(&self.params, Access::TransferWrite, Access::ShaderRead),
                BufferBarrier::new(
                    &self.counters,
                    Access::TransferWrite,
                    Access::ShaderReadWrite,
                ),
            ],
        )?;
        self.pipeline.bind(cmd);
        rec.begin_rendering(
            cmd,
            &Rendering {
                name: PASS_NAME,
                colors: &[ColorTarget {
                    image: &self.radiance,
                    clear: Some([0.0; 4]),
                }],
                depth: None,
            },
        )?;
        let draws = std::iter::once(&base)
            .chain(bounce.as_ref())
            .try_for_each(|push| {
                (0..i.channels).try_for_each(|c| {
                    self.pipeline.push(cmd, &channel_push(push, i, c))?;
                    // SAFETY: recording inside the rendering begun above; the pipeline has no
                    // vertex input and reads every buffer through checked device addresses.
                    unsafe {
                        d.cmd_draw(cmd, 3 * i.triangle_count, 1, 0, 0);
                    }
                    Ok::<_, GpuError>(())
                })
            });
        rec.end_rendering(cmd);
        draws?;
        Ok(())
    }
}

/// The push constants of channel `c`'s draw: step 1's addresses offset to its mesh and,
/// under dispersion, the channel selector; `base` itself for a single channel.
fn channel_push(base: &BeamPush, i: &BeamInputs<'_>, c: u32) -> BeamPush {
    if i.channels <= 1 {
        return *base;
    }
    let (v, t) = (
        u64::from(c) * u64::from(i.vertex_count),
        u64::from(c) * u64::from(i.triangle_count),
    );
    let record = size_of::<RefractedVertex>() as u64;
    // Addresses of 0 (no one-bounce tops) stay 0.
    let offset = |address: u64, bytes: u64| if address == 0 { 0 } else { address + bytes };
    BeamPush {
        refracted: base.refracted + 16 * v,
        records: base.records + record * v,
        ratios: base.ratios + 4 * t,
        tops: offset(base.tops, 16 * v),
        top_records: offset(base.top_records, record * v),
        flags: base.flags | ((1 + c) << BEAM_CHANNEL_SHIFT),
        ..*base
    }
}

/// The checks [`BeamPass::record`] and the compute gather make of their inputs.
pub(crate) fn check_inputs(i: &BeamInputs<'_>) -> Result<()> {
    let need = |b: &Buffer, bytes: u64, what: &str| -> Result<()> {
        if b.size() < bytes {
            return Err(BeamError::BadInput(format!(
                "{what} `{}` holds {} bytes, {bytes} needed",
                b.name(),
                b.size()
            )));
        }
        Ok(())
    };
    if i.channels != 1 && i.channels != 3 {
        return Err(BeamError::BadInput(format!(
            "{} refracted meshes: 1, or 3 under dispersion",
            i.channels
        )));
    }
    let (v, t) = (u64::from(i.vertex_count), u64::from(i.triangle_count));
    if t == 0 {
        return Err(BeamError::BadInput("no water triangles".into()));
    }
    let sets = u64::from(i.channels);
    need(
        i.water,
        v * size_of::<WaterVertex>() as u64,
        "water vertices",
    )?;
    need(i.indices, t * 12, "water indices")?;
    need(i.refracted_positions, sets * v * 16, "refracted positions")?;
    need(
        i.refracted_vertices,
        sets * v * size_of::<RefractedVertex>() as u64,
        "refracted vertices",
    )?;
    need(i.ratios, sets * t * 4, "compression ratios")?;
    if let Some(b) = i.bounce {
        need(b.positions, sets * v * 16, "one-bounce positions")?;
        need(
            b.vertices,
            sets * v * size_of::<RefractedVertex>() as u64,
            "one-bounce vertices",
        )?;
        need(b.ratios, sets * t * 4, "one-bounce compression ratios")?;
        need(b.albedo, u64::from(b.albedo_count) * 16, "instance albedos")?;
    }
    let (l, power, position, cone) = match i.light {
        Light::Directional {
            direction,
            irradiance,
        } => (direction, irradiance, Vec3::ZERO, None),
        Light::Spot {
            position,
            direction,
            cone_angle_deg,
            intensity,
        } => (direction, intensity, position, Some(cone_angle_deg)),
    };
    if !l.is_finite() || (l.length() - 1.0).abs() > 1e-3 {
        return Err(BeamError::BadInput(format!(
            "light direction {l} is not a unit vector"
        )));
    }
    if !power.is_finite() || !position.is_finite() || !i.camera.position.is_finite() {
        return Err(BeamError::BadInput(
            "the light's power or position or the camera position is not finite".into(),
        ));
    }
    if let Some(cone) = cone
        && !(cone > 0.0 && cone <= 90.0)
    {
        return Err(BeamError::BadInput(format!(
            "the spot's cone angle {cone} degrees is not in (0, 90]"
        )));
    }
    if !i.camera.view_proj.is_finite() {
        return Err(BeamError::BadInput("camera matrix is not finite".into()));
    }
    Ok(())
}
