//! Stage 2 of the frame: a camera in the water's beam hulls (steps 4-6), step 3 (the caustics
//! maps traced), the surface caustics (the world-space gather, or the seed's splat), a
//! camera above the water's beam gather, the sky probes, the light visibility and the hulls'
//! copy. Its output is [`Lighting`].

use caustics_core::scene::Scene;
use caustics_gpu::{Access, Buffer, BufferBarrier, ImageBarrier, Recorder, vk};
use caustics_raster::{
    Accept, BeamGather, BeamGatherInputs, BeamInputs, BeamPass, BounceBeams, CausticsGatherInputs,
    CausticsGatherPass, GBufferPass, GatherBranch, SkyProbes, SplatInputs, SplatMap, SplatPass,
    SplatPath, TexelFlux,
};
use caustics_trace::workloads::{
    CausticsMapFlags, CausticsMapParams, CausticsMapTrace, Toward, Visibility, VisibilityInputs,
    WaterCrossing, secondary_ray_offset,
};
use glam::Vec3;

use crate::error::{GpuFrameError, Result, pass_err};
use crate::graph::Stage;
use crate::plan::*;
use crate::recording::*;
use crate::stages::geometry::*;
use crate::traced::*;

/// Which splatted hits a pixel keeps: a relative depth tolerance rather than the
/// instance+primitive id match, because with ids every triangle edge inside a pixel rejects
/// the hits on the far side of it (all of them on meshes finer than the pixels), and the blur
/// then spreads that loss; 5 % covers the depth spread of a half-resolution pixel on a floor
/// seen at 45 degrees from a few metres.
pub(crate) const SPLAT_ACCEPT: Accept = Accept::Depth {
    relative_tolerance: 0.05,
};
/// Sky-light probes per half-resolution pixel (a square: they are stratified), about one
/// per full-resolution pixel before the blur.
pub(crate) const SKY_PROBES: u32 = 4;

/// The second stage, the light's paths: a camera in the water's hulls (drawn first, copied
/// last, so that the compute passes between overlap them), step 3, the surface splat, the
/// gather of a camera above the water, the sky probes and the light visibility. The gather
/// (`BeamGather`) is the frame's, since the image stage's mirror gather uses it too.
pub(crate) struct LightingStage {
    /// The hulls, on devices with their stages unless the gather is chosen.
    pub(crate) beams: Option<BeamPass>,
    pub(crate) map_trace: CausticsMapTrace,
    /// The surface caustics: the world-space gather, or the splat into the straight view.
    pub(crate) surface: SurfacePass,
    /// The sky-light probes, when the sky lights the scene (`environment.lights_scene`).
    pub(crate) sky_probes: Option<GBufferPass>,
    pub(crate) visibility: Visibility,
    /// The half-resolution hulls of a camera in the water, copied out of their target.
    pub(crate) volumetric_half: Buffer,
}

/// How the lighting stage makes the surface caustics ([`SurfaceCaustics`]).
pub(crate) enum SurfacePass {
    Gather(Box<CausticsGatherPass>),
    Splat(Box<SplatPass>),
}

/// The surface caustics the lighting stage recorded.
#[derive(Clone, Copy)]
pub(crate) enum SurfaceLight<'a> {
    /// Gathered at full resolution: `2 * width * height` `vec4` irradiance, the main branch's
    /// then the mirror branch's.
    Gathered(&'a Buffer),
    /// Splatted into the straight half view (irradiance, or flux when broken), for step 7.
    Splatted(&'a Buffer),
}

/// What the lighting stage recorded: the half-resolution layers step 7 denoises, and the
/// light's visibility from the full view's points.
pub(crate) struct Lighting<'a> {
    pub(crate) surface: SurfaceLight<'a>,
    /// The sky probes' irradiance.
    pub(crate) sky: Option<&'a Buffer>,
    pub(crate) visible: &'a Buffer,
    /// The hulls, when drawn.
    pub(crate) hulls: Option<&'a Buffer>,
    /// Records per texel of the refracted caustics map.
    pub(crate) map_channels: u32,
}

impl LightingStage {
    pub(crate) fn record<'a>(
        &'a mut self,
        f: &mut FrameRecording<'_>,
        geo: &Geometry<'_>,
        beams: BeamInputs<'_>,
        gather: &mut BeamGather,
    ) -> Result<Lighting<'a>> {
        let (scene, p, plan, data) = (f.scene, f.p, f.plan, f.data);
        let Self {
            beams: hull_pass,
            map_trace,
            surface,
            sky_probes,
            visibility,
            volumetric_half,
        } = self;
        let volumetric_half: &Buffer = volumetric_half;
        let cmd = f.cmd;
        let beam_in = beam_reads(&beams);
        // Steps 4-6 for a camera in the water: the hulls along straight eye rays, at half
        // resolution, copied into a buffer for the denoise; the compute passes after them
        // do not wait for them.
        let mut hull_pass = match p.gather {
            Some(_) => None,
            None => Some(hull_pass.as_mut().ok_or_else(|| {
                GpuFrameError::Pass(
                    "the frame needs the beam hulls, which this renderer was made without"
                        .to_string(),
                )
            })?),
        };
        if let Some(hull_pass) = hull_pass.as_deref_mut() {
            f.pass("beams", Stage::Graphics, &beam_in, &[])?;
            hull_pass
                .record_draw(cmd, &beams)
                .map_err(|e| pass_err("beams")(&e))?;
            f.end();
        }
        // Step 3.
        f.pass(
            "trace caustics maps",
            Stage::Trace,
            &[geo.map.position_buffer, geo.map.normal_buffer],
            &[],
        )?;
        let maps = map_trace
            .record_timed(
                cmd,
                f.tracer,
                &caustics_trace::workloads::CausticsMapInputs {
                    positions: geo.map.position_buffer,
                    normals: geo.map.normal_buffer,
                    attributes: &data.attributes,
                    params: CausticsMapParams {
                        width: geo.map.size,
                        height: geo.map.size,
                        light: p.light,
                        ior: p.ior,
                        mask: MASK_OBJECTS,
                        // One ray per channel under dispersion, and no light from water that
                        // geometry above it shadows (the pool walls), as the reference
                        // renderer's photons see it.
                        flags: CausticsMapFlags {
                            dispersion: true,
                            shadow_culling: true,
                            one_bounce: scene.render.bounce,
                            reflected: scene.render.reflected,
                        },
                        // Bounces that rise to the surface leave the water there.
                        water: Some(WaterCrossing {
                            instance: data.water_instance,
                            mask: MASK_WATER,
                        }),
                    },
                },
                f.timer,
            )
            .map_err(|e| pass_err("step 3")(&e))?;
        let traced: Vec<&Buffer> = std::iter::once(maps.refracted)
            .chain(maps.one_bounce)
            .chain(maps.reflected)
            .collect();
        f.produced(Stage::Trace, &traced)?;
        f.end();
        let map_channels = maps.channels;
        let surface = match surface {
            SurfacePass::Gather(pass) => {
                let reads: Vec<&Buffer> = traced
                    .iter()
                    .copied()
                    .chain([
                        geo.map.position_buffer,
                        geo.water.shade_points,
                        geo.full.normal,
                        geo.water.reflection,
                        geo.water.water_hit,
                    ])
                    .collect();
                f.pass("gather surface caustics", Stage::Trace, &reads, &[])?;
                let out = pass
                    .record_timed(
                        cmd,
                        &CausticsGatherInputs {
                            maps: &splat_maps(&maps, p.texel_flux, data),
                            origins: geo.map.position_buffer,
                            sigma_t: p.sigma_t,
                            points: geo.water.shade_points,
                            main_normals: geo.full.normal,
                            mirror_normals: geo.water.reflection,
                            water_hit: geo.water.water_hit,
                            camera: plan.basis.origin,
                            pixel_angle: plan.pixel_angle,
                            cell: plan.caustics_cell,
                            unnormalised: p.no_footprint,
                        },
                        f.timer,
                    )
                    .map_err(|e| pass_err("surface caustics")(&e))?;
                f.produced(Stage::Trace, &[out.irradiance, out.stats])?;
                f.end();
                SurfaceLight::Gathered(out.irradiance)
            }
            SurfacePass::Splat(splat) => {
                let reads: Vec<&Buffer> = traced
                    .iter()
                    .copied()
                    .chain([geo.half.position_depth, geo.half.normal, geo.half.ids])
                    .collect();
                f.pass("surface splat", Stage::Trace, &reads, &[])?;
                let splatted = splat
                    .record(
                        cmd,
                        &SplatInputs {
                            gbuffer: geo.half,
                            camera: plan.basis_half,
                            maps: &splat_maps(&maps, p.texel_flux, data),
                            sigma_t: p.sigma_t,
                            accept: SPLAT_ACCEPT,
                        },
                    )
                    .map_err(|e| pass_err("splat")(&e))?;
                f.produced(Stage::Trace, &[splatted.flux, splatted.irradiance])?;
                f.end();
                SurfaceLight::Splatted(if p.no_footprint {
                    splatted.flux
                } else {
                    splatted.irradiance
                })
            }
        };
        // Steps 4-6 in compute: a camera above the water's refracted rays, or a camera in the
        // water's eye rays and their mirror branch (step 1 and the G-buffer are visible since
        // the geometry's handoff).
        if let Some((layout, branch)) = p.gather {
            let position_depth = match branch {
                GatherBranch::Refracted => geo.full.position_depth,
                _ => geo.water.shade_points,
            };
            let reads: Vec<&Buffer> = beam_in
                .iter()
                .copied()
                .chain([geo.water.water_hit, position_depth])
                .collect();
            f.pass("beams", Stage::Trace, &reads, &[])?;
            gather
                .record_timed(
                    cmd,
                    &BeamGatherInputs {
                        beams,
                        grid: layout,
                        branch,
                        water_hit: geo.water.water_hit,
                        position_depth,
                        add_to: None,
                        camera_ior: p.beam_ior,
                        light_ior: p.beam_ior,
                        half_resolution: p.half_gather,
                    },
                    f.timer,
                )
                .map_err(|e| pass_err("beams")(&e))?;
            f.produced(Stage::Trace, &[gather.outputs().radiance])?;
            f.end();
        }
        // Sky light on diffuse surfaces (the reference's `lights_scene`): probes from the
        // straight half view's surfaces, denoised there and gathered as the caustics are.
        let sky = match sky_probes {
            None => None,
            Some(sky_probes) => {
                f.pass(
                    "sky light",
                    Stage::Trace,
                    &[
                        geo.half.position_depth,
                        geo.half.normal,
                        &geo.mesh.vertices,
                        &geo.mesh.indices,
                    ],
                    &[],
                )?;
                let probes = SkyProbes {
                    position_depth: geo.half.position_depth,
                    normal: geo.half.normal,
                    width: geo.half.width,
                    height: geo.half.height,
                    per_pixel: SKY_PROBES,
                    seed: scene.render.seed as u32,
                };
                let water_view = water_view(geo.mesh, scene, p, plan, data);
                let irradiance = sky_probes
                    .record_sky_probes(
                        cmd,
                        f.tracer,
                        &g_inputs(data, plan.basis_half),
                        &water_view,
                        &probes,
                    )
                    .map_err(|e| pass_err("sky light")(&e))?;
                f.produced(Stage::Trace, &[irradiance])?;
                f.end();
                Some(irradiance)
            }
        };
        f.pass(
            "light visibility",
            Stage::Trace,
            &[geo.water.shade_points],
            &[],
        )?;
        let visible = visibility
            .record(
                cmd,
                f.tracer,
                &VisibilityInputs {
                    points: geo.water.shade_points,
                    targets: None,
                    count: 2 * geo.full.width * geo.full.height,
                    toward: Toward::light(&p.light),
                    offset: secondary_ray_offset(scene.water.height * Vec3::Y + plan.water_top),
                    mask: MASK_ALL,
                },
            )
            .map_err(|e| pass_err("visibility")(&e))?;
        f.produced(Stage::Trace, &[visible])?;
        f.end();
        // The hulls, drawn while the compute passes above ran, into a buffer for the
        // denoise: the first command since the draw that waits for it.
        let hulls = match hull_pass {
            None => None,
            Some(hull_pass) => {
                f.pass("beams copy", Stage::Transfer, &[], &[volumetric_half])?;
                copy_hulls(f.rec, cmd, hull_pass, volumetric_half)
                    .map_err(|e| pass_err("beams")(&e))?;
                f.end();
                Some(volumetric_half)
            }
        };
        Ok(Lighting {
            surface,
            sky,
            visible,
            hulls,
            map_channels,
        })
    }
}

/// Steps 4-6's inputs, for the hulls and both gathers: step 1's refracted (and one-bounce)
/// mesh over the frame's water, and the straight half view, whose surfaces end the hulls'
/// rays.
pub(crate) fn beam_inputs<'a>(
    geo: &Geometry<'a>,
    scene: &Scene,
    p: &'a FrameParams,
    data: &'a SceneData,
) -> BeamInputs<'a> {
    let (mesh, refr) = (geo.mesh, &geo.refracted);
    BeamInputs {
        water: &mesh.vertices,
        indices: &mesh.indices,
        vertex_count: mesh.vertex_count,
        triangle_count: mesh.index_count / 3,
        refracted_positions: refr.positions,
        refracted_vertices: refr.vertices,
        ratios: refr.ratios,
        channels: refr.channels,
        light: scene.light,
        medium: &p.beam_medium,
        camera: p.beam_camera,
        occluders: Some(geo.half.position_depth),
        bounce: refr.bounce.map(|b| BounceBeams {
            positions: b.positions,
            vertices: b.vertices,
            ratios: b.ratios,
            albedo: &data.colours,
            albedo_count: data.instance_count,
        }),
    }
}

/// The frame buffers steps 4-6 read (the hulls and both gathers): the water, step 1's
/// refracted (and one-bounce) mesh and the straight half view's depths.
pub(crate) fn beam_reads<'a>(beams: &BeamInputs<'a>) -> Vec<&'a Buffer> {
    let mut reads = vec![
        beams.water,
        beams.indices,
        beams.refracted_positions,
        beams.refracted_vertices,
        beams.ratios,
    ];
    reads.extend(beams.occluders);
    if let Some(b) = &beams.bounce {
        reads.extend([b.positions, b.vertices, b.ratios]);
    }
    reads
}

/// Every traced caustics map with its light path's weights, for the splat.
pub(crate) fn splat_maps<'a>(
    maps: &caustics_trace::workloads::CausticsMapOutputs<'a>,
    texel_flux: TexelFlux,
    data: &'a SceneData,
) -> Vec<SplatMap<'a>> {
    let map = |records, path| SplatMap {
        records,
        texels: maps.texels,
        channels: maps.channels,
        texel_flux,
        path,
    };
    let mut all = vec![map(maps.refracted, SplatPath::Refracted)];
    if let Some(reflected) = maps.reflected {
        all.push(map(reflected, SplatPath::Reflected));
    }
    if let Some(bounce) = maps.one_bounce {
        all.push(map(
            bounce,
            SplatPath::Bounce {
                parents: maps.refracted,
                albedo: &data.colours,
                albedo_count: data.instance_count,
            },
        ));
    }
    all
}

/// The hulls' target (drawn by [`BeamPass::record_draw`]) copied into `half`, both then
/// readable by shaders (the target where the next draw expects it).
pub(crate) fn copy_hulls(
    rec: &Recorder,
    cmd: vk::CommandBuffer,
    beams: &mut BeamPass,
    half: &Buffer,
) -> std::result::Result<(), caustics_raster::BeamError> {
    let radiance = beams.finish(cmd, Access::TransferRead)?.radiance;
    rec.barrier(
        cmd,
        &[],
        &[BufferBarrier::new(
            half,
            Access::ShaderRead,
            Access::TransferWrite,
        )],
    )?;
    rec.copy_image_to_buffer(cmd, radiance, half, 0)?;
    rec.barrier(
        cmd,
        &[ImageBarrier::new(
            radiance,
            Access::TransferRead,
            Access::ShaderRead,
        )],
        &[BufferBarrier::new(
            half,
            Access::TransferWrite,
            Access::ShaderRead,
        )],
    )?;
    Ok(())
}
