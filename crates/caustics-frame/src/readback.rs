//! What a frame gives back: [`FrameImages`] (the beauty and its layers, read back and
//! composed on the host; they add up to the beauty) and [`Intermediate`] (one pass's output
//! on request, for golden-image tests and debugging).

use std::f32::consts::PI;

use caustics_core::image::ImageRgb;
use caustics_core::shader_types::{CausticsMapHit, Status};
use caustics_gpu::{Buffer, PassTime};
use glam::{Vec3, Vec4};

use crate::breakage::Breakage;
use crate::error::{GpuFrameError, Result, pass_err};
use crate::renderer::*;
use crate::settings::*;
use crate::stages::lighting::*;

/// An intermediate buffer of the last frame, for debug read-back
/// ([`GpuRenderer::intermediate`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Intermediate {
    /// Step 2, `map x map`: the water's unit normal seen from the light, zero where no water.
    CausticsMap,
    /// Step 3, `map x map`: the fraction of each texel's flux that reaches the scene,
    /// `fresnel * exp(-sigma_t * distance)` per channel, zero without a hit.
    RefractedCausticsMap,
    /// Step 3's splat at half resolution: surface-caustics irradiance (W/m^2) before denoise
    /// ([`SurfaceCaustics::Splat`] only).
    SurfaceSplat,
    /// The world-space gather at full resolution: the main branch's surface-caustics
    /// irradiance (W/m^2) ([`SurfaceCaustics::Gather`] only).
    SurfaceGather,
    /// Steps 4-6 at full resolution: in-scattered radiance (W m^-2 sr^-1), the half-resolution
    /// hulls upsampled, or gathered (from above, and from
    /// below with `UnderwaterBeams::Gather`).
    Beams,
    /// Step 7's blur at half resolution: denoised irradiance (the splat when denoise is off;
    /// [`SurfaceCaustics::Splat`] only).
    Denoised,
    /// Step 7's combine at full resolution: the beauty (every layer, as the camera sees it).
    Final,
}

impl Intermediate {
    pub const ALL: [Intermediate; 7] = [
        Intermediate::CausticsMap,
        Intermediate::RefractedCausticsMap,
        Intermediate::SurfaceSplat,
        Intermediate::SurfaceGather,
        Intermediate::Beams,
        Intermediate::Denoised,
        Intermediate::Final,
    ];

    /// The surface caustics a renderer must make to have this intermediate; `None` for
    /// both.
    pub fn surface_caustics(self) -> Option<SurfaceCaustics> {
        match self {
            Intermediate::SurfaceSplat | Intermediate::Denoised => Some(SurfaceCaustics::Splat),
            Intermediate::SurfaceGather => Some(SurfaceCaustics::Gather),
            _ => None,
        }
    }

    /// A lowercase name for files and messages.
    pub fn name(self) -> &'static str {
        match self {
            Intermediate::CausticsMap => "caustics_map",
            Intermediate::RefractedCausticsMap => "refracted_caustics_map",
            Intermediate::SurfaceSplat => "surface_splat",
            Intermediate::SurfaceGather => "surface_gather",
            Intermediate::Beams => "beams",
            Intermediate::Denoised => "denoised",
            Intermediate::Final => "final",
        }
    }
}

/// One frame's read-back results, all `width x height`, row 0 at the top. The radiance
/// layers add up to the beauty: `beauty = direct + surface_caustics + volumetric +
/// environment`, as the reference renderer's.
pub struct FrameImages {
    pub beauty: ImageRgb,
    /// Direct sunlight the camera receives: at the surface seen (times the view
    /// transmittance) and in the water's mirror image.
    pub direct: ImageRgb,
    /// Surface-caustics irradiance (W/m^2) on the surface each pixel sees.
    pub surface_irradiance: ImageRgb,
    /// Surface-caustics radiance the camera receives: view transmittance x albedo / pi x
    /// the irradiance.
    pub surface_caustics: ImageRgb,
    pub volumetric: ImageRgb,
    /// The sky seen directly, through the water surface or in its mirror image, and (when
    /// the scene's sky lights it) the sky light on the surface seen.
    pub environment: ImageRgb,
    /// Whether the pixel's surface caustics were gathered at its own surface point: every
    /// surface pixel with the world-space gather; with [`SurfaceCaustics::Splat`] only where
    /// the straight half-resolution view, where the splat lands them, sees the point (its
    /// reprojected gather blended a tap of like depth and normal), elsewhere 0 (outside that
    /// view) or the nearest-depth tap's, an occluder's.
    pub caustics_gathered: Vec<bool>,
    /// RGB throughput from the camera to the surface seen: Fresnel transmittance and
    /// exp(-sigma_t l) through the water.
    pub view_transmittance: ImageRgb,
    /// Path length in metres from the camera to the surface seen, through the water where
    /// the ray met it (the reference renderer's depth); infinity where only sky is seen.
    pub depth: Vec<f32>,
    pub normal: ImageRgb,
    pub albedo: ImageRgb,
    /// GPU time of each pass scope, in recording order.
    pub times: Vec<PassTime>,
    /// The frame's GPU span, first command to last ([`GpuRenderer::frame_milliseconds`]).
    pub frame_milliseconds: f64,
}

impl GpuRenderer {
    /// Reads the last frame [`GpuRenderer::run_frame`] ran back into its layers, with its
    /// pass times.
    pub fn read_back(&self) -> Result<FrameImages> {
        if !self.frame_ran {
            return Err(GpuFrameError::Pass(
                "read_back before any frame ran: call run_frame first".to_string(),
            ));
        }
        let ctx = &self.ctx;
        let (w, h) = (self.settings.width, self.settings.height);
        let read = |b: &Buffer| -> Result<Vec<Vec4>> {
            ctx.read_back(b).map_err(|e| pass_err("read-back")(&e))
        };
        let g = self.geometry.gbuffer.outputs();
        let gw = self
            .geometry
            .gbuffer
            .water_outputs()
            .ok_or_else(|| GpuFrameError::Pass("the G-buffer has no water outputs".into()))?;
        let position_depth = read(g.position_depth)?;
        let normal = read(g.normal)?;
        let albedo = read(g.albedo)?;
        let transmittance = read(gw.transmittance)?;
        let water_hit = read(gw.water_hit)?;
        let mut environment = read(gw.environment)?;
        // The sky light of the main surface belongs to the environment layer, as in the
        // reference (the GPU adds it into the beauty in the direct-light pass).
        if let Some(sky) = &self.image.sky {
            let e_sky = read(sky.upsample.outputs().image)?;
            let visible_surface = read(gw.shade_points)?;
            for (i, env) in environment.iter_mut().enumerate() {
                if visible_surface[i].w > 0.5 {
                    let (t, a) = (transmittance[i].truncate(), albedo[i].truncate());
                    *env += (t * a * e_sky[i].truncate() / PI).extend(0.0);
                }
            }
        }
        let direct = read(self.image.direct.outputs().direct_layer)?;
        let irr = read(self.surface_irradiance()?)?;
        // The surface caustics seen in the water's mirror image, when gathered there: the
        // mirror throughput x albedo / pi times the mirror point's irradiance.
        let mirror_caustics: Vec<Vec3> = match self.lighting.surface {
            SurfacePass::Gather(_) => {
                let (points, reflection) = (read(gw.shade_points)?, read(gw.reflection)?);
                let n = (w * h) as usize;
                (0..n)
                    .map(|i| {
                        if points[n + i].w > 0.5 {
                            reflection[n + i].truncate() * irr[n + i].truncate() / PI
                        } else {
                            Vec3::ZERO
                        }
                    })
                    .collect()
            }
            SurfacePass::Splat(_) => vec![Vec3::ZERO; (w * h) as usize],
        };
        let combined = read(self.image.combine.outputs().image)?;
        let volumetric = read(&self.image.volumetric)?;
        let times = self.last_times.clone();

        let n = (w * h) as usize;
        let to_rgb = |f: &dyn Fn(usize) -> Vec3| -> ImageRgb {
            let mut img = ImageRgb::new(w, h, Vec3::ZERO);
            for (i, p) in img.pixels.iter_mut().enumerate().take(n) {
                *p = f(i);
            }
            img
        };
        let rgb = |v: &[Vec4]| to_rgb(&|i| v[i].truncate());
        Ok(FrameImages {
            beauty: rgb(&combined),
            surface_irradiance: rgb(&irr),
            caustics_gathered: irr.iter().take(n).map(|p| p.w > 0.5).collect(),
            surface_caustics: to_rgb(&|i| {
                transmittance[i].truncate() * (albedo[i].truncate() * irr[i].truncate() / PI)
                    + mirror_caustics[i]
            }),
            volumetric: rgb(&volumetric),
            direct: rgb(&direct),
            environment: rgb(&environment),
            view_transmittance: rgb(&transmittance),
            depth: (0..n)
                .map(|i| {
                    let (p, cam) = (position_depth[i], self.camera.position);
                    if !(p.w.is_finite() && p.w > 0.0) {
                        f32::INFINITY
                    } else if water_hit[n + i].w == 1.0 {
                        let at = water_hit[i].truncate();
                        (at - cam).length() + (p.truncate() - at).length()
                    } else {
                        (p.truncate() - cam).length()
                    }
                })
                .collect(),
            normal: rgb(&normal),
            albedo: rgb(&albedo),
            times,
            frame_milliseconds: self.frame_ms.unwrap_or(0.0),
        })
    }

    /// Reads back one intermediate buffer of the last [`GpuRenderer::render_frame`] (see
    /// [`Intermediate`] for sizes and contents), row 0 first as the buffers store it. The
    /// passes keep their outputs between frames, so this costs nothing unless called.
    pub fn intermediate(&self, which: Intermediate) -> Result<ImageRgb> {
        let ctx = &self.ctx;
        let read = |b: &Buffer| -> Result<Vec<Vec4>> {
            ctx.read_back(b).map_err(|e| pass_err("read-back")(&e))
        };
        let image = |w: u32, h: u32, data: Vec<Vec3>| -> ImageRgb {
            let mut img = ImageRgb::new(w, h, Vec3::ZERO);
            for (p, v) in img.pixels.iter_mut().zip(data) {
                *p = v;
            }
            img
        };
        let (w, h) = (self.settings.width, self.settings.height);
        let (hw, hh) = self.geometry.gbuffer_half.size();
        let rgb = |v: Vec<Vec4>| v.into_iter().map(Vec4::truncate).collect::<Vec<_>>();
        Ok(match which {
            Intermediate::CausticsMap => {
                let map = self.geometry.caustics_map.outputs();
                let n = map.size;
                let valid = read(map.position_buffer)?;
                let normal = read(map.normal_buffer)?;
                let texels = (n * n) as usize;
                let data = (0..texels)
                    .map(|i| {
                        if valid[i].w > 0.5 {
                            normal[i].truncate()
                        } else {
                            Vec3::ZERO
                        }
                    })
                    .collect();
                image(n, n, data)
            }
            Intermediate::RefractedCausticsMap => {
                let n = self.geometry.caustics_map.size();
                let texels = (n * n) as usize;
                let buffer = self.lighting.map_trace.refracted_output().ok_or_else(|| {
                    GpuFrameError::Pass("no frame has been rendered yet".to_string())
                })?;
                let records: Vec<CausticsMapHit> = ctx
                    .read_back(buffer)
                    .map_err(|e| pass_err("read-back")(&e))?;
                let channels = self.map_channels as usize;
                let sigma_t = self.scene.medium.extinction();
                let data = (0..texels)
                    .map(|i| {
                        Vec3::from_array(std::array::from_fn(|c| {
                            let r = &records[i + texels * c.min(channels - 1)];
                            if r.status == Status::Hit as u32 {
                                r.fresnel * (-sigma_t[c] * r.distance).exp()
                            } else {
                                0.0
                            }
                        }))
                    })
                    .collect();
                image(n, n, data)
            }
            Intermediate::SurfaceSplat => image(hw, hh, rgb(read(self.splat_result()?)?)),
            Intermediate::SurfaceGather => match &self.lighting.surface {
                SurfacePass::Gather(pass) => {
                    let mut main = rgb(read(pass.outputs().irradiance)?);
                    main.truncate((w * h) as usize);
                    image(w, h, main)
                }
                SurfacePass::Splat(_) => return Err(not_made(which, "gather")),
            },
            Intermediate::Beams => image(w, h, rgb(read(&self.image.volumetric)?)),
            Intermediate::Denoised => {
                let splat = self.splat_result()?;
                let b = match (&self.image.surface, self.settings.denoise) {
                    (Some(layer), true) => layer.blur.outputs().image,
                    _ => splat,
                };
                image(hw, hh, rgb(read(b)?))
            }
            Intermediate::Final => image(w, h, rgb(read(self.image.combine.outputs().image)?)),
        })
    }

    /// The splat's buffer the frame passes on: its irradiance, or its flux under
    /// [`Breakage::NoFootprint`].
    pub(crate) fn splat_result(&self) -> Result<&Buffer> {
        let SurfacePass::Splat(splat) = &self.lighting.surface else {
            return Err(not_made(Intermediate::SurfaceSplat, "splat"));
        };
        let splat = splat.outputs();
        Ok(if self.settings.broken(Breakage::NoFootprint) {
            splat.flux
        } else {
            splat.irradiance
        })
    }

    /// The full-resolution surface-caustics irradiance the combine took: the gather's (the
    /// main branch first, then the mirror branch) or the splat's reprojection.
    pub(crate) fn surface_irradiance(&self) -> Result<&Buffer> {
        match (&self.lighting.surface, &self.image.surface) {
            (SurfacePass::Gather(pass), _) => Ok(pass.outputs().irradiance),
            (SurfacePass::Splat(_), Some(layer)) => Ok(layer.upsample.outputs().image),
            (SurfacePass::Splat(_), None) => Err(GpuFrameError::Pass(
                "the splat's surface caustics have no upsample pass".to_string(),
            )),
        }
    }
}

/// The error of an intermediate that this renderer's [`SurfaceCaustics`] does not make.
pub(crate) fn not_made(which: Intermediate, needs: &str) -> GpuFrameError {
    GpuFrameError::Pass(format!(
        "the {} intermediate exists only with the surface caustics made by the {needs} \
         (`SurfaceCaustics::{}`)",
        which.name(),
        if needs == "gather" { "Gather" } else { "Splat" }
    ))
}
