//! Stage 3 of the frame (step 7): the denoise of the signals that are noisy, the upsamples to
//! full resolution, a camera in the water's mirror beams, the direct light and the combine,
//! whose output is the beauty.

use caustics_denoise::gpu::{
    BlurInputs, BlurPass, CombinePass, CombinePassInputs, GuideView, UpsampleInputs, UpsamplePass,
};
use caustics_denoise::{BlurParams, UpsampleParams};
use caustics_gpu::{Buffer, GpuTimer, vk};
use caustics_raster::{
    BeamGather, BeamGatherInputs, BeamInputs, DirectInputs, DirectPass, GBufferOutputs,
    GatherBranch,
};

use crate::error::{GpuFrameError, Result, pass_err};
use crate::graph::Stage;
use crate::recording::*;
use crate::stages::geometry::*;
use crate::stages::lighting::*;

/// Cross-bilateral iterations of the splatted surface caustics' denoise
/// (`SurfaceCaustics::Splat`, the seed's path).
pub(crate) const BLUR_ITERATIONS: u32 = 3;
/// Variance-guided iterations of the sky light's denoise (SVGF's five reach 62 pixels; the
/// sky light at half resolution is smooth where it is not shadowed).
pub(crate) const SKY_BLUR_ITERATIONS: u32 = 4;
/// The third stage, step 7 and the image: every half-resolution layer blurred, then
/// upsampled to full size; a camera in the water's mirror gather; the direct light and the
/// combine.
pub(crate) struct ImageStage {
    pub(crate) volumetric_upsample: UpsamplePass,
    /// The splatted surface caustics' denoise and upsample (`SurfaceCaustics::Splat` only).
    pub(crate) surface: Option<HalfLayer>,
    /// The sky light's denoise and upsample, when the sky lights the scene.
    pub(crate) sky: Option<HalfLayer>,
    /// The full-resolution volumetrics (gathered, or the hulls upsampled) in the denoise
    /// passes' buffer layout.
    pub(crate) volumetric: Buffer,
    pub(crate) direct: DirectPass,
    pub(crate) combine: CombinePass,
}

/// The denoise and upsample of a layer made at half resolution in the straight view.
pub(crate) struct HalfLayer {
    pub(crate) blur: BlurPass,
    pub(crate) upsample: UpsamplePass,
}

impl ImageStage {
    pub(crate) fn record(
        &mut self,
        f: &mut FrameRecording<'_>,
        geo: &Geometry<'_>,
        lit: &Lighting<'_>,
        beams: BeamInputs<'_>,
        gather: &mut BeamGather,
    ) -> Result<()> {
        let (scene, p) = (f.scene, f.p);
        let Self {
            volumetric_upsample,
            surface,
            sky,
            volumetric,
            direct,
            combine,
        } = self;
        let cmd = f.cmd;
        let half_guide = guide(&geo.half);
        let full_guide = guide(&geo.full);
        // The half-resolution hulls are exact per pixel (each beam's in-scattering is
        // integrated in closed form along the eye ray): nothing to denoise.
        let volumetric_low = lit.hulls;
        let surface_low = match (lit.surface, surface) {
            (SurfaceLight::Splatted(splatted), Some(HalfLayer { blur, upsample })) => {
                f.declare(
                    "denoise surface caustics",
                    Stage::Trace,
                    &[splatted, half_guide.position_depth, half_guide.normal],
                    &[],
                )?;
                let low = blur_if(
                    p.denoise.then_some(blur),
                    cmd,
                    splatted,
                    half_guide,
                    (Filter::FixedReach, BLUR_ITERATIONS),
                    f.timer,
                )
                .map_err(|e| pass_err("denoise")(&e))?;
                if !std::ptr::eq(low, splatted) {
                    f.produced(Stage::Trace, &[low])?;
                }
                Some((low, upsample))
            }
            _ => None,
        };
        let (sky_low, sky_up) = match (sky, lit.sky) {
            (Some(HalfLayer { blur, upsample }), Some(irradiance)) => {
                // Four probes a pixel: noisy, and filtered by their own variance.
                f.declare(
                    "denoise sky light",
                    Stage::Trace,
                    &[irradiance, half_guide.position_depth, half_guide.normal],
                    &[],
                )?;
                let low = blur_if(
                    p.denoise.then_some(blur),
                    cmd,
                    irradiance,
                    half_guide,
                    (Filter::VarianceGuided, SKY_BLUR_ITERATIONS),
                    f.timer,
                )
                .map_err(|e| pass_err("sky light")(&e))?;
                if !std::ptr::eq(low, irradiance) {
                    f.produced(Stage::Trace, &[low])?;
                }
                (Some(low), Some(upsample))
            }
            _ => (None, None),
        };
        let up_params = UpsampleParams::default();
        let guides = [
            half_guide.position_depth,
            half_guide.normal,
            full_guide.position_depth,
            full_guide.normal,
        ];

        let upsample_inputs = |low| UpsampleInputs {
            low,
            low_guide: half_guide,
            high_guide: full_guide,
            params: &up_params,
        };
        let volumetric_up = match volumetric_low {
            None => None,
            Some(low) => {
                f.declare(
                    "upsample volumetrics",
                    Stage::Trace,
                    &with_guides(low, guides),
                    &[],
                )?;
                let up = volumetric_upsample
                    .record_timed(cmd, &upsample_inputs(low), f.timer)
                    .map_err(|e| pass_err("upsample volumetrics")(&e))?
                    .image;
                f.produced(Stage::Trace, &[up])?;
                Some(up)
            }
        };
        // The full-resolution surface caustics: gathered there, or the splat reprojected.
        let (surface_irradiance, mirror_caustics) = match (lit.surface, surface_low) {
            (SurfaceLight::Gathered(irradiance), _) => (irradiance, Some(irradiance)),
            (_, Some((low, upsample))) => {
                f.declare("upsample", Stage::Trace, &with_guides(low, guides), &[])?;
                let up = upsample
                    .record_reprojected(cmd, &upsample_inputs(low), &p.low_camera, f.timer)
                    .map_err(|e| pass_err("upsample")(&e))?
                    .image;
                f.produced(Stage::Trace, &[up])?;
                (up, None)
            }
            (_, None) => {
                return Err(GpuFrameError::Pass(
                    "the frame made no surface caustics".to_string(),
                ));
            }
        };
        let sky_irradiance = match (sky_up, sky_low) {
            (Some(upsample), Some(low)) => {
                f.declare(
                    "upsample sky light",
                    Stage::Trace,
                    &with_guides(low, guides),
                    &[],
                )?;
                let up = upsample
                    .record_reprojected(cmd, &upsample_inputs(low), &p.low_camera, f.timer)
                    .map_err(|e| pass_err("sky light")(&e))?
                    .image;
                f.produced(Stage::Trace, &[up])?;
                Some(up)
            }
            _ => None,
        };
        // A camera in the water over a generated grid also sees the medium in the water's
        // mirror image: gathered along the reflected rays and added to the upsampled hulls.
        let mirror_gathered = match (volumetric_up, p.mirror) {
            (Some(up), Some(layout)) => {
                let reads: Vec<&Buffer> = beam_reads(&beams)
                    .into_iter()
                    .chain([geo.water.water_hit, geo.water.shade_points, up])
                    .collect();
                f.pass("mirror beams", Stage::Trace, &reads, &[])?;
                gather
                    .record_timed(
                        cmd,
                        &BeamGatherInputs {
                            beams,
                            grid: layout,
                            branch: GatherBranch::Mirror,
                            water_hit: geo.water.water_hit,
                            position_depth: geo.water.shade_points,
                            add_to: Some(up),
                            camera_ior: p.beam_ior,
                            light_ior: p.beam_ior,
                            half_resolution: p.half_gather,
                        },
                        f.timer,
                    )
                    .map_err(|e| pass_err("mirror beams")(&e))?;
                f.produced(Stage::Trace, &[gather.outputs().radiance])?;
                f.end();
                true
            }
            _ => false,
        };
        // The full-resolution volumetrics (gathered, or the hulls upsampled) into the buffer
        // the direct-light pass and the read-back take.
        let volumetric_full = if p.gather.is_some() || mirror_gathered {
            gather.outputs().radiance
        } else {
            volumetric_up.ok_or_else(|| {
                GpuFrameError::Pass("the frame made no volumetric layer".to_string())
            })?
        };
        f.declare(
            "copy volumetrics",
            Stage::Transfer,
            &[volumetric_full],
            &[volumetric],
        )?;
        let region = vk::BufferCopy::default().size(volumetric.size());
        // SAFETY: both buffers live in the renderer and hold `width * height` vec4s; the
        // declarations order the copy after its writer and before its readers.
        unsafe {
            f.ctx
                .device()
                .cmd_copy_buffer(cmd, volumetric_full.raw(), volumetric.raw(), &[region])
        };
        let volumetric: &Buffer = volumetric;
        let mut reads = vec![
            geo.full.position_depth,
            geo.full.normal,
            geo.full.albedo,
            geo.water.transmittance,
            geo.water.environment,
            geo.water.shade_points,
            geo.water.reflection,
            geo.water.water_hit,
            lit.visible,
            volumetric,
        ];
        reads.extend(sky_irradiance);
        reads.extend(mirror_caustics);
        if p.undeclared_read {
            reads.retain(|b| !std::ptr::eq(*b, lit.visible));
        }
        f.pass("direct light", Stage::Trace, &reads, &[])?;
        let lit_layers = direct
            .record(
                cmd,
                &DirectInputs {
                    gbuffer: geo.full,
                    water: geo.water,
                    visible: lit.visible,
                    volumetric,
                    sky_irradiance,
                    mirror_caustics,
                    light: scene.light,
                },
            )
            .map_err(|e| pass_err("direct light")(&e))?;
        f.produced(
            Stage::Trace,
            &[
                lit_layers.direct,
                lit_layers.direct_layer,
                lit_layers.additive,
            ],
        )?;
        f.end();
        f.declare(
            "combine",
            Stage::Trace,
            &[
                lit_layers.direct,
                geo.full.albedo,
                surface_irradiance,
                geo.water.transmittance,
                lit_layers.additive,
            ],
            &[],
        )?;
        let combined = combine
            .record_timed(
                cmd,
                &CombinePassInputs {
                    direct: lit_layers.direct,
                    albedo: geo.full.albedo,
                    caustics_irradiance: surface_irradiance,
                    view_transmittance: Some(geo.water.transmittance),
                    volumetric: lit_layers.additive,
                },
                f.timer,
            )
            .map_err(|e| pass_err("combine")(&e))?;
        f.produced(Stage::Trace, &[combined.image])?;
        Ok(())
    }
}

/// An upsample's reads: the low-resolution layer and both guides.
fn with_guides<'b>(low: &'b Buffer, guides: [&'b Buffer; 4]) -> Vec<&'b Buffer> {
    std::iter::once(low).chain(guides).collect()
}

/// How a signal is denoised.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Filter {
    /// The seed's: a fixed world reach (`BlurParams::default`), whatever the signal's noise.
    FixedReach,
    /// As much as the signal's own variance (in each pixel's `w`) calls for
    /// (`caustics_denoise::variance_guided_blur`), without a world reach.
    VarianceGuided,
}

/// `image` after `iterations` à-trous passes of `blur` (timed under the pass's name) on
/// `guide` as `filter` says, or `image` itself when there is no blur (denoise off).
pub(crate) fn blur_if<'a>(
    blur: Option<&'a mut BlurPass>,
    cmd: vk::CommandBuffer,
    image: &'a Buffer,
    guide: GuideView<'a>,
    (filter, iterations): (Filter, u32),
    timer: &mut GpuTimer,
) -> std::result::Result<&'a Buffer, caustics_denoise::gpu::GpuDenoiseError> {
    let Some(blur) = blur else {
        return Ok(image);
    };
    let params = match filter {
        Filter::FixedReach => BlurParams::default(),
        Filter::VarianceGuided => BlurParams {
            sigma_position: f32::INFINITY,
            ..BlurParams::default()
        },
    };
    let inputs = BlurInputs {
        image,
        guide,
        params: &params,
        iterations,
    };
    Ok(match filter {
        Filter::FixedReach => blur.record_timed(cmd, &inputs, timer)?.image,
        Filter::VarianceGuided => blur.record_guided_timed(cmd, &inputs, timer)?.image,
    })
}

/// The denoise passes' view of a G-buffer.
pub(crate) fn guide<'a>(g: &GBufferOutputs<'a>) -> GuideView<'a> {
    GuideView {
        width: g.width,
        height: g.height,
        position_depth: g.position_depth,
        normal: g.normal,
    }
}
