//! Stage 1 of the frame: the water upload, step 1 (the refracted water mesh), step 2's
//! caustics-map draw, the camera G-buffers (the straight half view and the full view through
//! the water) and step 2's copy. Its output, [`Geometry`], is what the later stages read.

use caustics_core::scene::Scene;
use caustics_gpu::{Buffer, vk};
use caustics_raster::{
    CameraBasis, CausticsMapInputs, CausticsMapOutputs, CausticsMapPass, GBufferInputs,
    GBufferOutputs, GBufferPass, GBufferWater, GBufferWaterOutputs, MapMethod, WaterMeshBuffers,
};
use caustics_trace::workloads::{
    BounceParams, RefractedMesh, RefractedMeshInputs, RefractedMeshOutputs, RefractedMeshParams,
};

use crate::error::{GpuFrameError, Result, pass_err};
use crate::graph::Stage;
use crate::plan::*;
use crate::recording::*;
use crate::traced::*;

/// The frame's first stage: the water upload, step 1, step 2's draw, the camera G-buffers
/// and step 2's copy, whose outputs the later stages read.
pub(crate) struct GeometryStage {
    /// The water mesh, made once and re-filled every frame from `water_staging`.
    pub(crate) water: WaterMeshBuffers,
    /// Host-visible copy of the water vertices, written by the host each frame and copied
    /// into `water.vertices` at the start of the frame's command buffer.
    pub(crate) water_staging: Buffer,
    pub(crate) refracted: RefractedMesh,
    pub(crate) caustics_map: CausticsMapPass,
    /// The full-resolution view through the water.
    pub(crate) gbuffer: GBufferPass,
    /// The straight half-resolution view of the objects.
    pub(crate) gbuffer_half: GBufferPass,
}

/// What the geometry stage recorded.
pub(crate) struct Geometry<'a> {
    pub(crate) mesh: &'a WaterMeshBuffers,
    pub(crate) refracted: RefractedMeshOutputs<'a>,
    pub(crate) map: CausticsMapOutputs<'a>,
    pub(crate) half: GBufferOutputs<'a>,
    pub(crate) full: GBufferOutputs<'a>,
    pub(crate) water: GBufferWaterOutputs<'a>,
}

impl GeometryStage {
    pub(crate) fn record<'a>(&'a mut self, f: &mut FrameRecording<'_>) -> Result<Geometry<'a>> {
        let (scene, p, plan, data) = (f.scene, f.p, f.plan, f.data);
        let Self {
            water,
            water_staging,
            refracted,
            caustics_map,
            gbuffer,
            gbuffer_half,
        } = self;
        let mesh: &WaterMeshBuffers = water;
        let cmd = f.cmd;
        // Written once, or by the host before the submission.
        f.graph
            .statics(&[water_staging, &mesh.indices, &data.colours]);
        f.pass(
            "upload water",
            Stage::Transfer,
            &[water_staging],
            &[&mesh.vertices],
        )?;
        let region = vk::BufferCopy::default().size(water_staging.size());
        // SAFETY: both buffers live in the renderer; the previous frame that read the vertex
        // buffer has completed (one frame in flight), and the host wrote the staging buffer
        // in `prepare_frame`, before the submission.
        unsafe {
            f.ctx
                .device()
                .cmd_copy_buffer(cmd, water_staging.raw(), mesh.vertices.raw(), &[region])
        };
        f.end();
        // Step 1.
        let water_in = [&mesh.vertices, &mesh.indices];
        f.pass("trace refracted water mesh", Stage::Trace, &water_in, &[])?;
        let refr = refracted
            .record(
                cmd,
                f.tracer,
                &RefractedMeshInputs {
                    vertices: &mesh.vertices,
                    indices: &mesh.indices,
                    vertex_count: mesh.vertex_count,
                    triangle_count: mesh.index_count / 3,
                    params: RefractedMeshParams {
                        light: p.light,
                        ior: p.beam_ior,
                        mask: MASK_OBJECTS,
                        shadow_culling: true,
                        // The one-bounce beams' rays, which the hulls of a camera in the
                        // water draw; they stop at the water surface (mask 1) seen from below
                        // as at the objects.
                        bounce: p.bounce_beams.then_some(BounceParams { mask: MASK_ALL }),
                    },
                    attributes: Some(&data.attributes),
                },
            )
            .map_err(|e| pass_err("step 1")(&e))?;
        f.produced(Stage::Trace, &[refr.positions, refr.vertices, refr.ratios])?;
        if let Some(b) = &refr.bounce {
            f.produced(Stage::Trace, &[b.positions, b.vertices, b.ratios])?;
        }
        f.end();
        // Step 2, rasterised: drawn while the G-buffers below are traced, nothing waiting
        // for the draw until its copy into buffers after them. Traced: the texels' rays
        // against the water alone, straight into the buffers.
        let map_in = CausticsMapInputs {
            vertices: &mesh.vertices,
            indices: &mesh.indices,
            index_count: mesh.index_count,
            view: &plan.view,
        };
        let traced_map = caustics_map.method() == MapMethod::Traced;
        if traced_map {
            f.pass("caustics map", Stage::Trace, &water_in, &[])?;
            let map = caustics_map
                .record_traced(cmd, f.tracer, &map_in, MASK_WATER)
                .map_err(|e| pass_err("step 2")(&e))?;
            f.produced(Stage::Trace, &[map.position_buffer, map.normal_buffer])?;
        } else {
            f.pass("caustics map", Stage::Graphics, &water_in, &[])?;
            caustics_map
                .record_draw(cmd, &map_in)
                .map_err(|e| pass_err("step 2")(&e))?;
        }
        f.end();
        // The camera G-buffers serve the splat, the beams, the denoise and the combine: the
        // half one is the straight view of the objects the splat projects into, the full one
        // sees through the water and gathers the caustics from it by reprojection.
        f.pass("camera g-buffers", Stage::Trace, &water_in, &[])?;
        let water_view = water_view(mesh, scene, p, plan, data);
        gbuffer
            .record_through_water(cmd, f.tracer, &g_inputs(data, plan.basis), &water_view)
            .map_err(|e| pass_err("G-buffer")(&e))?;
        let half = gbuffer_half
            .record(cmd, f.tracer, &g_inputs(data, plan.basis_half))
            .map_err(|e| pass_err("G-buffer")(&e))?;
        let gbuffer: &GBufferPass = gbuffer;
        let full = gbuffer.outputs();
        // The through-water G-buffer's extra outputs, for the gather, the visibility, the
        // direct light and the combine.
        let water = gbuffer
            .water_outputs()
            .ok_or_else(|| GpuFrameError::Pass("the G-buffer has no water outputs".into()))?;
        for g in [&half, &full] {
            f.produced(Stage::Trace, &[g.position_depth, g.normal, g.albedo, g.ids])?;
        }
        f.produced(
            Stage::Trace,
            &[
                water.transmittance,
                water.environment,
                water.shade_points,
                water.reflection,
                water.water_hit,
            ],
        )?;
        f.end();
        let map = if traced_map {
            caustics_map.outputs()
        } else {
            f.pass("caustics map copy", Stage::Transfer, &[], &[])?;
            let map = caustics_map
                .record_resolve(cmd)
                .map_err(|e| pass_err("step 2")(&e))?;
            f.produced(Stage::Transfer, &[map.position_buffer, map.normal_buffer])?;
            f.end();
            map
        };
        Ok(Geometry {
            mesh,
            refracted: refr,
            map,
            half,
            full,
            water,
        })
    }
}

/// The water as the camera rays and sky probes meet it: the frame's mesh, the camera rays'
/// IOR, and which side of it the camera is on.
pub(crate) fn water_view<'a>(
    mesh: &'a WaterMeshBuffers,
    scene: &Scene,
    p: &FrameParams,
    plan: &FramePlan,
    data: &SceneData,
) -> GBufferWater<'a> {
    let half_size = scene.water.size * 0.5;
    GBufferWater {
        vertices: &mesh.vertices,
        indices: &mesh.indices,
        triangle_count: mesh.index_count / 3,
        instance: data.water_instance,
        primary_mask: MASK_ALL,
        ior: p.camera_ior,
        camera_in_water: plan.camera_in_water,
        sigma_t: p.sigma_t,
        rect_min: scene.water.center - half_size,
        rect_max: scene.water.center + half_size,
        environment: scene.environment,
    }
}

/// The G-buffers' view of the objects (mask 2) through `camera`.
pub(crate) fn g_inputs(data: &SceneData, camera: CameraBasis) -> GBufferInputs<'_> {
    GBufferInputs {
        camera,
        attributes: &data.attributes,
        colours: &data.colours,
        colour_count: data.instance_count,
        mask: MASK_OBJECTS,
    }
}
