//! Photon tracing from the light through the water surface, with light-tracing splats.
//!
//! Inputs: the frame, the camera and the options. Outputs: the light-traced surface-caustics
//! and volumetric images (the camera-side-straight part of those layers), every photon hit on
//! a diffuse surface (for the photon map) and every underwater photon segment (a beam, for
//! the fluence grid).
//!
//! A photon that meets anything but the water first carries direct light, which camera paths
//! compute exactly with shadow rays, so it is dropped here: every photon kept has met the
//! water surface, which is what defines the caustics layers.
//!
//! With `RenderOptions::bounce`, a kept photon's first diffuse hit sends on one bounced photon
//! with flux * albedo, traced on like any other (beams under water, Fresnel split at the
//! water surface) but never bounced again. `BounceLobe::Diffuse` (the physical default)
//! leaves cosine-distributed; `BounceLobe::Mirror` leaves along the incoming direction
//! mirrored about the hit's shading normal, the GPU's one-bounce caustics map, so that its
//! splat and one-bounce beams can be checked here at the same settings.

use caustics_core::image::ImageRgb;
use caustics_core::optics::reflect;
use caustics_core::rng::Pcg32;
use caustics_core::scene::Light;
use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::camera::PinholeCamera;
use crate::frame::{EPSILON, FrameScene, MASK_ALL};
use crate::{BounceLobe, Progress, RenderOptions, Sampler, accumulate, black};

/// Photons per work item: each item has its own random stream and its own splat images.
const CHUNK: u64 = 16_384;
/// Specular interactions (reflections and refractions) followed per photon.
const MAX_SPECULAR: u32 = 6;
/// Photons whose flux falls below this fraction of the emitted flux are dropped.
const MIN_WEIGHT: f32 = 1e-4;
/// Most equiangular samples one beam may splat.
const MAX_BEAM_SAMPLES: u32 = 512;

/// A photon's arrival on a diffuse surface.
#[derive(Clone, Copy, Debug)]
pub struct SurfaceHit {
    pub position: Vec3,
    /// Unit geometric normal on the side the photon arrived from.
    pub normal: Vec3,
    /// Flux in watts (RGB) arriving, after extinction.
    pub flux: Vec3,
    pub instance: u32,
    /// True when the photon reached this surface through the medium.
    pub under_water: bool,
}

/// An underwater photon segment: flux `flux` at `origin + t0 dir` decaying with the
/// medium's extinction to `origin + t1 dir`.
#[derive(Clone, Copy, Debug)]
pub struct Beam {
    pub origin: Vec3,
    pub dir: Vec3,
    pub t0: f32,
    pub t1: f32,
    pub flux: Vec3,
}

/// Counts from the photon pass.
#[derive(Clone, Copy, Debug, Default)]
pub struct PhotonStats {
    pub emitted: u64,
    /// Photons whose first hit was the water surface.
    pub reached_water: u64,
    pub surface_hits: u64,
    pub beams: u64,
    /// Total flux (RGB watts) refracted into the water.
    pub flux_into_water: Vec3,
    /// Total flux arriving on diffuse surfaces under water and above it (reflected caustics).
    pub flux_on_wet_surfaces: Vec3,
    pub flux_on_dry_surfaces: Vec3,
}

impl PhotonStats {
    fn add(&mut self, o: &PhotonStats) {
        self.emitted += o.emitted;
        self.reached_water += o.reached_water;
        self.surface_hits += o.surface_hits;
        self.beams += o.beams;
        self.flux_into_water += o.flux_into_water;
        self.flux_on_wet_surfaces += o.flux_on_wet_surfaces;
        self.flux_on_dry_surfaces += o.flux_on_dry_surfaces;
    }
}

/// Everything the photon pass produced.
pub struct Traced {
    pub surface_caustics: ImageRgb,
    pub volumetric: ImageRgb,
    pub hits: Vec<SurfaceHit>,
    /// The beams of one photon in `beam_stride`, each standing for `beam_stride` photons.
    pub beams: Vec<Beam>,
    pub stats: PhotonStats,
}

/// Where photons start and how much flux each carries.
enum Emitter {
    /// Uniform over a rectangle perpendicular to the sun that covers the water.
    Sun {
        corner: Vec3,
        edge_u: Vec3,
        edge_v: Vec3,
        direction: Vec3,
        flux: Vec3,
    },
    /// Uniform over the cone's solid angle.
    Spot {
        position: Vec3,
        frame: [Vec3; 3],
        cos_cone: f32,
        flux: Vec3,
    },
}

impl Emitter {
    fn new(frame: &FrameScene, photons: u64) -> Self {
        let n = photons.max(1) as f32;
        match frame.light {
            Light::Directional {
                direction,
                irradiance,
            } => {
                // Photons start on the water rectangle's xz extent at the surface's highest
                // point, moved back along the light past everything above the water, so
                // geometry above it still shadows the water. That footprint's area
                // perpendicular to the light is its area times |d_y|.
                let (lo, hi) = frame.water_bounds;
                let top = frame.scene_bounds.1.y + 1.0;
                let back = (top - hi.y) / -direction.y;
                let size = hi - lo;
                let area = size.x * size.z * -direction.y;
                Emitter::Sun {
                    corner: Vec3::new(lo.x, hi.y, lo.z) - direction * back,
                    edge_u: Vec3::new(size.x, 0.0, 0.0),
                    edge_v: Vec3::new(0.0, 0.0, size.z),
                    direction,
                    flux: irradiance * area / n,
                }
            }
            Light::Spot {
                position,
                direction,
                cone_angle_deg,
                intensity,
            } => {
                let cos_cone = cone_angle_deg.to_radians().cos();
                let solid_angle = std::f32::consts::TAU * (1.0 - cos_cone);
                let [u, v] = orthonormal_basis(direction);
                Emitter::Spot {
                    position,
                    frame: [u, v, direction],
                    cos_cone,
                    flux: intensity * solid_angle / n,
                }
            }
        }
    }

    /// Origin, unit direction and flux of one photon from two uniform numbers.
    fn emit(&self, u: Vec2) -> (Vec3, Vec3, Vec3) {
        match *self {
            Emitter::Sun {
                corner,
                edge_u,
                edge_v,
                direction,
                flux,
            } => (corner + u.x * edge_u + u.y * edge_v, direction, flux),
            Emitter::Spot {
                position,
                frame,
                cos_cone,
                flux,
            } => {
                let cos = 1.0 - u.x * (1.0 - cos_cone);
                let sin = (1.0 - cos * cos).max(0.0).sqrt();
                let phi = std::f32::consts::TAU * u.y;
                let d =
                    frame[0] * (sin * phi.cos()) + frame[1] * (sin * phi.sin()) + frame[2] * cos;
                (position, d, flux)
            }
        }
    }
}

/// The R2 low-discrepancy sequence (Roberts 2018) with a Cranley-Patterson rotation per
/// seed: randomised quasi-Monte Carlo, unbiased over seeds and far less noisy than
/// independent samples for the smooth map from the light's plane to the scene.
struct Sequence {
    offset: [f64; 2],
}

impl Sequence {
    /// `None` for [`Sampler::Random`].
    fn new(sampler: Sampler, seed: u64) -> Option<Self> {
        match sampler {
            Sampler::Random => None,
            Sampler::Stratified => {
                let mut rng = Pcg32::new(seed, u64::MAX);
                Some(Self {
                    offset: [rng.next_f64(), rng.next_f64()],
                })
            }
        }
    }

    fn point(&self, i: u64) -> Vec2 {
        // 1/g and 1/g^2 for the plastic number g, the 2D golden ratio.
        const A: [f64; 2] = [0.754_877_666_246_692_8, 0.569_840_290_998_053_3];
        let i = i as f64;
        let x = (self.offset[0] + i * A[0]).fract();
        let y = (self.offset[1] + i * A[1]).fract();
        Vec2::new((x as f32).min(0.999_999_94), (y as f32).min(0.999_999_94))
    }
}

/// Two unit vectors completing `n` to a right-handed orthonormal basis (Duff et al. 2017).
pub(crate) fn orthonormal_basis(n: Vec3) -> [Vec3; 2] {
    let sign = 1.0f32.copysign(n.z);
    let a = -1.0 / (sign + n.z);
    let b = n.x * n.y * a;
    [
        Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x),
        Vec3::new(b, sign + n.y * n.y * a, -n.y),
    ]
}

/// A photon in flight.
#[derive(Clone, Copy)]
struct State {
    origin: Vec3,
    dir: Vec3,
    flux: Vec3,
    in_water: bool,
    /// The RGB channel this photon carries alone after a dispersive refraction.
    channel: Option<usize>,
    specular: u32,
    bounced: bool,
    /// True once the photon has met the water surface.
    met_water: bool,
    /// True when this photon's beams are splatted towards an underwater camera and kept for
    /// the fluence grid (one photon in `beam_stride`).
    splat_beams: bool,
}

/// Per-chunk output.
struct ChunkOut {
    surface: ImageRgb,
    volume: ImageRgb,
    hits: Vec<SurfaceHit>,
    beams: Vec<Beam>,
    stats: PhotonStats,
}

struct Tracer<'a> {
    frame: &'a FrameScene,
    cam: &'a PinholeCamera,
    options: &'a RenderOptions,
    camera_in_water: bool,
    splat_volume: bool,
    /// The IOR differs per channel, so refraction splits photons per channel.
    dispersive: bool,
    /// Beam points closer to the camera than this are left to the camera paths.
    near_radius: f32,
    /// Every `beam_stride`-th photon splats its beams, with that much more weight.
    beam_stride: u64,
    min_flux: f32,
}

/// Traces `options.photons` photons and splats what the camera sees along straight lines.
pub fn trace(
    frame: &FrameScene,
    cam: &PinholeCamera,
    options: &RenderOptions,
    progress: &Progress,
) -> Traced {
    let emitter = Emitter::new(frame, options.photons);
    let camera_in_water = frame.in_water(cam.position);
    let probe = emitter.emit(Vec2::splat(0.5)).2;
    let tracer = Tracer {
        frame,
        cam,
        options,
        camera_in_water,
        splat_volume: camera_in_water && frame.medium.scatters(),
        dispersive: frame.ior.x != frame.ior.y || frame.ior.y != frame.ior.z,
        near_radius: crate::near_camera_radius(frame),
        beam_stride: options.beam_stride.max(1),
        min_flux: probe.max_element() * MIN_WEIGHT,
    };
    let chunks = options.photons.div_ceil(CHUNK);
    let wave = (rayon::current_num_threads() as u64 * 4).max(1);
    let mut out = Traced {
        surface_caustics: black(options),
        volumetric: black(options),
        hits: Vec::new(),
        beams: Vec::new(),
        stats: PhotonStats::default(),
    };
    // Chunks run in parallel waves and are reduced in chunk order, so the sums do not depend
    // on scheduling.
    let mut first = 0;
    while first < chunks {
        let last = (first + wave).min(chunks);
        let results: Vec<ChunkOut> = (first..last)
            .into_par_iter()
            .map(|chunk| {
                let begin = chunk * CHUNK;
                let end = (begin + CHUNK).min(options.photons);
                let result = tracer.chunk(&emitter, chunk, end - begin);
                progress.advance(end - begin);
                result
            })
            .collect();
        for r in results {
            accumulate(&mut out.surface_caustics, &r.surface);
            accumulate(&mut out.volumetric, &r.volume);
            out.hits.extend(r.hits);
            out.beams.extend(r.beams);
            out.stats.add(&r.stats);
        }
        first = last;
    }
    out
}

impl Tracer<'_> {
    fn chunk(&self, emitter: &Emitter, chunk: u64, count: u64) -> ChunkOut {
        let mut rng = Pcg32::new(self.options.seed, chunk);
        let mut out = ChunkOut {
            surface: black(self.options),
            volume: black(self.options),
            hits: Vec::new(),
            beams: Vec::new(),
            stats: PhotonStats::default(),
        };
        let mut stack = Vec::with_capacity(16);
        let sequence = Sequence::new(self.options.sampler, self.options.seed);
        for i in 0..count {
            let u = match sequence {
                Some(ref s) => s.point(chunk * CHUNK + i),
                None => rng.next_vec2(),
            };
            let (origin, dir, flux) = emitter.emit(u);
            out.stats.emitted += 1;
            let index = chunk * CHUNK + i;
            stack.push(State {
                origin,
                dir,
                flux,
                in_water: false,
                channel: None,
                specular: 0,
                bounced: false,
                met_water: false,
                splat_beams: index.is_multiple_of(self.beam_stride),
            });
            while let Some(s) = stack.pop() {
                self.step(s, &mut stack, &mut rng, &mut out);
            }
        }
        out
    }

    /// Follows one straight photon segment and pushes what continues from its end.
    fn step(&self, s: State, stack: &mut Vec<State>, rng: &mut Pcg32, out: &mut ChunkOut) {
        let frame = self.frame;
        let hit = frame.closest(s.origin, s.dir, f32::INFINITY, MASK_ALL);
        let t_end = hit.map_or(f32::INFINITY, |h| h.t);
        let mut flux_end = s.flux;
        if s.in_water {
            let end = if t_end.is_finite() { t_end } else { 1e4 };
            if let Some((t0, t1)) = frame.water_interval(s.origin, s.dir, end) {
                let beam = Beam {
                    origin: s.origin,
                    dir: s.dir,
                    t0,
                    t1,
                    flux: s.flux,
                };
                if self.splat_volume && s.splat_beams {
                    self.splat_beam(&beam, rng, &mut out.volume);
                }
                flux_end = s.flux * frame.medium.transmittance(t1 - t0);
                if s.splat_beams {
                    out.beams.push(beam);
                }
                out.stats.beams += 1;
            }
        }
        let Some(hit) = hit else { return };
        if FrameScene::is_water(&hit) {
            if !s.met_water {
                out.stats.reached_water += 1;
            }
            self.interface(s, flux_end, &hit, stack, &mut out.stats.flux_into_water);
            return;
        }
        if !s.met_water {
            // Direct light: the camera paths account for it exactly.
            return;
        }
        let facing = if hit.geometric_normal.dot(s.dir) < 0.0 {
            1.0
        } else {
            -1.0
        };
        let normal = hit.geometric_normal * facing;
        let deposit = SurfaceHit {
            position: hit.position,
            normal,
            flux: flux_end,
            instance: hit.instance,
            under_water: s.in_water,
        };
        let albedo = frame.albedo[hit.instance as usize];
        self.splat_surface(&deposit, albedo, &mut out.surface);
        out.hits.push(deposit);
        out.stats.surface_hits += 1;
        if s.in_water {
            out.stats.flux_on_wet_surfaces += flux_end;
        } else {
            out.stats.flux_on_dry_surfaces += flux_end;
        }
        if self.options.bounce && !s.bounced {
            let flux = flux_end * albedo;
            let dir = match self.options.bounce_lobe {
                BounceLobe::Diffuse => Some(cosine_direction(normal, rng.next_vec2())),
                BounceLobe::Mirror => mirror_direction(s.dir, hit.shading_normal, normal),
            };
            if let Some(dir) = dir
                && flux.max_element() > self.min_flux
            {
                // Both lobes leave on the side of the facet the photon came from
                // (`dir . normal > 0`, which `mirror_direction` guarantees), so the diffuse
                // bounce's origin, EPSILON off the facet along that normal, starts the ray
                // clear of the triangle it leaves at any exit angle. The GPU's one-bounce ray
                // starts at the hit and skips `secondary_ray_offset` along itself instead,
                // which at a grazing exit is only that times the exit cosine off the plane;
                // the two starting points differ by about 1e-4 m.
                stack.push(State {
                    origin: hit.position + normal * EPSILON,
                    dir,
                    flux,
                    bounced: true,
                    ..s
                });
            }
        }
    }

    /// Reflection and refraction at the water surface, split deterministically, per channel
    /// when the IOR disperses.
    fn interface(
        &self,
        s: State,
        flux: Vec3,
        hit: &caustics_trace::Hit,
        stack: &mut Vec<State>,
        flux_into_water: &mut Vec3,
    ) {
        if s.specular >= MAX_SPECULAR {
            return;
        }
        let frame = self.frame;
        if s.channel.is_none() && self.dispersive {
            for c in 0..3 {
                let mut mono = Vec3::ZERO;
                mono[c] = flux[c];
                if mono[c] > 0.0 {
                    self.interface(
                        State {
                            channel: Some(c),
                            ..s
                        },
                        mono,
                        hit,
                        stack,
                        flux_into_water,
                    );
                }
            }
            return;
        }
        let interface = frame.interface(hit, s.dir, s.in_water, s.channel);
        let base = State {
            origin: hit.position,
            specular: s.specular + 1,
            met_water: true,
            ..s
        };
        let reflected_flux = flux * interface.reflectance;
        if let Some(t) = interface.refracted {
            let f = flux * (1.0 - interface.reflectance);
            if f.max_element() > self.min_flux {
                if !s.in_water {
                    *flux_into_water += f;
                }
                stack.push(State {
                    origin: base.origin + t * EPSILON,
                    dir: t,
                    flux: f,
                    in_water: !s.in_water,
                    ..base
                });
            }
        }
        // Light reflected up from the top of the water is the reflected-caustics path; it
        // can be switched off. Reflection from below (TIR included) always stays.
        let keep_reflection = s.in_water || self.options.reflected;
        if keep_reflection && reflected_flux.max_element() > self.min_flux {
            let r = interface.reflected;
            stack.push(State {
                origin: base.origin + r * EPSILON,
                dir: r,
                flux: reflected_flux,
                ..base
            });
        }
    }

    /// Connects a photon hit to the camera: the pixel's radiance grows by
    /// flux * albedo/pi * cos_o * T / (pixel solid angle * distance^2).
    fn splat_surface(&self, hit: &SurfaceHit, albedo: Vec3, image: &mut ImageRgb) {
        if hit.under_water != self.camera_in_water {
            return;
        }
        let to_cam = self.cam.position - hit.position;
        let d2 = to_cam.length_squared();
        let d = d2.sqrt();
        let cos_o = hit.normal.dot(to_cam) / d;
        if cos_o <= 0.0 {
            return;
        }
        let Some((p, omega)) = self.cam.project(hit.position) else {
            return;
        };
        let origin = hit.position + hit.normal * EPSILON;
        if !self.frame.visible(origin, self.cam.position) {
            return;
        }
        let t = if hit.under_water {
            self.frame
                .medium
                .transmittance(self.frame.medium_length(origin, to_cam / d, d))
        } else {
            Vec3::ONE
        };
        let value = hit.flux * albedo * (std::f32::consts::FRAC_1_PI * cos_o / (omega * d2)) * t;
        splat_tent(image, p, value);
    }

    /// Splats a beam's single scattering towards an underwater camera with equiangular
    /// samples along it, about one per pixel its image covers.
    fn splat_beam(&self, beam: &Beam, rng: &mut Pcg32, image: &mut ImageRgb) {
        let cam = self.cam;
        let medium = &self.frame.medium;
        let c = cam.position;
        // Only the part of the beam inside the view frustum can scatter into a pixel.
        let (a, b) = (
            beam.origin + beam.dir * beam.t0,
            beam.origin + beam.dir * beam.t1,
        );
        let Some((s0, s1)) = cam.clip_to_frustum(a, b, 1e-3) else {
            return;
        };
        let length = beam.t1 - beam.t0;
        let (t0, t1) = (beam.t0 + s0 * length, beam.t0 + s1 * length);
        let (Some(pa), Some(pb)) = (
            cam.image_position(beam.origin + beam.dir * t0),
            cam.image_position(beam.origin + beam.dir * t1),
        ) else {
            return;
        };
        let samples = ((pa - pb).length().ceil() as u32).clamp(1, MAX_BEAM_SAMPLES);
        // Equiangular sampling over [t0, t1] about the camera (Kulla and Fajardo 2012).
        let delta = (c - beam.origin).dot(beam.dir);
        let dist = (beam.origin + beam.dir * delta - c).length().max(1e-5);
        let theta_a = ((t0 - delta) / dist).atan();
        let theta_b = ((t1 - delta) / dist).atan();
        let span = theta_b - theta_a;
        if span <= 0.0 {
            return;
        }
        let sigma_s = medium.scattering;
        for k in 0..samples {
            let u = (k as f32 + rng.next_f32()) / samples as f32;
            let theta = theta_a + u * span;
            let t = delta + dist * theta.tan();
            let pdf = dist / (span * (dist * dist + (t - delta) * (t - delta)));
            let x = beam.origin + beam.dir * t;
            let to_cam = c - x;
            let d2 = to_cam.length_squared();
            let d = d2.sqrt();
            if d < self.near_radius {
                // The camera paths gather this part from the fluence grid.
                continue;
            }
            let Some((p, omega)) = cam.project(x) else {
                continue;
            };
            if !self.frame.visible(x, c) {
                continue;
            }
            let dir_cam = to_cam / d;
            let phase = medium.phase.eval(beam.dir.dot(dir_cam));
            let t_light = medium.transmittance(t - beam.t0);
            let t_cam = medium.transmittance(self.frame.medium_length(x, dir_cam, d));
            let weight = phase * self.beam_stride as f32 / (omega * d2 * pdf * samples as f32);
            splat_tent(image, p, beam.flux * sigma_s * t_light * t_cam * weight);
        }
    }
}

/// Adds `value` at continuous image position `p` with the pixel filter every layer uses: a
/// tent of radius one pixel, i.e. bilinear weights on the four nearest pixel centres. Weight
/// falling outside the image is lost, as it would be for a camera sample there.
pub(crate) fn splat_tent(image: &mut ImageRgb, p: Vec2, value: Vec3) {
    let q = p - Vec2::splat(0.5);
    let base = q.floor();
    let f = q - base;
    let (x0, y0) = (base.x as i64, base.y as i64);
    for (dx, dy, w) in [
        (0, 0, (1.0 - f.x) * (1.0 - f.y)),
        (1, 0, f.x * (1.0 - f.y)),
        (0, 1, (1.0 - f.x) * f.y),
        (1, 1, f.x * f.y),
    ] {
        let (x, y) = (x0 + dx, y0 + dy);
        if x >= 0 && y >= 0 && x < image.width as i64 && y < image.height as i64 && w > 0.0 {
            *image.get_mut(x as u32, y as u32) += value * w;
        }
    }
}

/// The mirror bounce of a photon travelling along `incoming` that met a surface with the
/// interpolated normal `shading` and the geometric normal `facing` (unit, on the side the
/// photon came from): `incoming` reflected about the shading normal turned to that side, as
/// the GPU's one-bounce map reflects it (`caustics_map_cpu`; the sign of the normal does not
/// change a reflection). `None` where interpolation tilts the shading normal so far that the
/// mirror direction points into the surface: an opaque surface sends no light there (the
/// GPU's ray there starts into the surface, and its light is lost or leaks through).
pub(crate) fn mirror_direction(incoming: Vec3, shading: Vec3, facing: Vec3) -> Option<Vec3> {
    let n = if shading.dot(incoming) > 0.0 {
        -shading
    } else {
        shading
    };
    let r = reflect(incoming, n).normalize();
    (r.dot(facing) > 0.0).then_some(r)
}

/// A cosine-distributed unit direction about unit `n`.
pub(crate) fn cosine_direction(n: Vec3, u: Vec2) -> Vec3 {
    let r = u.x.sqrt();
    let phi = std::f32::consts::TAU * u.y;
    let [a, b] = orthonormal_basis(n);
    (a * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u.x).max(0.0).sqrt()).normalize()
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use caustics_core::medium::Medium;
    use caustics_core::mesh::Mesh;
    use caustics_core::phase::PhaseFunction;
    use caustics_core::scene::{
        Camera, Environment, Light, Object, ObjectPart, RenderSettings, Scene, SurfaceKind,
        Transform, Water,
    };
    use glam::Affine3A;

    use super::*;

    const E: Vec3 = Vec3::new(1000.0, 800.0, 600.0);
    const ALBEDO: Vec3 = Vec3::new(0.8, 0.6, 0.4);
    const ABSORPTION: Vec3 = Vec3::new(0.1, 0.2, 0.4);
    const N_WATER: f64 = 1.33;
    /// Sun elevation in degrees (incidence 40 degrees on the flat water), travelling +x.
    const ELEVATION: f64 = 50.0;
    /// Floor tile depth, ceiling height, tile half-size (metres).
    const DEPTH: f64 = 0.5;
    const HEIGHT: f64 = 0.5;
    const HALF: f64 = 0.1;

    /// Unpolarised Fresnel reflectance written out again, independently of caustics-core.
    fn fresnel(cos_i: f64, n1: f64, n2: f64) -> f64 {
        let sin_t = n1 / n2 * (1.0 - cos_i * cos_i).max(0.0).sqrt();
        if sin_t >= 1.0 {
            return 1.0;
        }
        let cos_t = (1.0 - sin_t * sin_t).sqrt();
        let rs = (n1 * cos_i - n2 * cos_t) / (n1 * cos_i + n2 * cos_t);
        let rp = (n2 * cos_i - n1 * cos_t) / (n2 * cos_i + n1 * cos_t);
        0.5 * (rs * rs + rp * rp)
    }

    /// A horizontal square of half-size `half` at `centre`, facing up, with the vertex normal
    /// `normal` everywhere (flat geometry, possibly tilted shading).
    fn tile(centre: Vec3, half: f32, normal: Vec3, albedo: Vec3) -> Object {
        let h = half;
        let positions = vec![
            Vec3::new(-h, 0.0, -h),
            Vec3::new(h, 0.0, -h),
            Vec3::new(h, 0.0, h),
            Vec3::new(-h, 0.0, h),
        ];
        let mesh = Mesh::new(
            "tile",
            positions,
            Some(vec![normal; 4]),
            Some(vec![0, 3, 2, 0, 2, 1]),
        )
        .unwrap();
        Object {
            source: "tile".into(),
            parts: vec![ObjectPart {
                mesh: Arc::new(mesh),
                local: Affine3A::IDENTITY,
                albedo,
            }],
            transform: Transform {
                translation: centre,
                ..Transform::default()
            },
            animation: None,
        }
    }

    /// Flat water 2 x 2 m at y = 0 in an absorbing medium, no floor but one small tile of
    /// albedo ALBEDO at depth DEPTH under the middle, and (when `ceiling`) a wide ceiling at
    /// HEIGHT on the +x side that the sun's light to the tile passes by.
    fn tile_scene(tile_normal: Vec3, ceiling: bool) -> Scene {
        let e = (ELEVATION as f32).to_radians();
        let mut objects = vec![tile(
            Vec3::new(0.0, -DEPTH as f32, 0.0),
            HALF as f32,
            tile_normal,
            ALBEDO,
        )];
        if ceiling {
            // x in [0.3, 3.3]: its shadow on the water starts at x = 0.72, past the light
            // that reaches the tile (it enters at x in [-0.38, -0.18]).
            objects.push(tile(
                Vec3::new(1.8, HEIGHT as f32, 0.0),
                1.5,
                Vec3::Y,
                Vec3::splat(0.5),
            ));
        }
        Scene {
            camera: Camera {
                position: Vec3::new(0.0, 1.0, -0.5),
                look_at: Vec3::ZERO,
                fov_y_deg: 40.0,
            },
            camera_presets: Vec::new(),
            preset_render: Vec::new(),
            light: Light::Directional {
                direction: Vec3::new(e.cos(), -e.sin(), 0.0),
                irradiance: E,
            },
            water: Water {
                ripples: Vec::new(),
                height: 0.0,
                center: Vec2::ZERO,
                size: Vec2::splat(2.0),
                resolution: 8,
                ior: Vec3::splat(N_WATER as f32),
                surface: SurfaceKind::Flat,
                time: 0.0,
            },
            medium: Medium {
                scattering: Vec3::ZERO,
                absorption: ABSORPTION,
                phase: PhaseFunction::Isotropic,
            },
            objects,
            render: RenderSettings::default(),
            environment: Environment::default(),
            source: None,
        }
    }

    fn trace_scene(scene: &Scene, lobe: BounceLobe, photons: u64) -> Traced {
        let options = RenderOptions {
            width: 8,
            height: 8,
            photons,
            kernel_radius: 0.0,
            samples_per_pixel: 1,
            seed: 7,
            time: 0.0,
            bounce: true,
            bounce_lobe: lobe,
            reflected: false,
            sampler: Sampler::Stratified,
            beam_stride: 1,
        };
        let frame = FrameScene::build(scene, 0.0);
        let cam = PinholeCamera::new(&scene.camera, options.width, options.height).unwrap();
        let callback = |_: f64| {};
        let progress = Progress::new(photons, &callback);
        trace(&frame, &cam, &options, &progress)
    }

    /// The flat-water geometry: (cos and sin of the refracted angle from the vertical,
    /// Fresnel transmittance at that pair of angles, path length between water and tile).
    fn flat_path() -> (f64, f64, f64, f64) {
        let cos_i = (90.0 - ELEVATION).to_radians().cos();
        let sin_t = (1.0 - cos_i * cos_i).sqrt() / N_WATER;
        let cos_t = (1.0 - sin_t * sin_t).sqrt();
        // Fresnel is the same both ways across the interface at conjugate angles.
        let t = 1.0 - fresnel(cos_i, 1.0, N_WATER);
        (cos_t, sin_t, t, DEPTH / cos_t)
    }

    fn extinction(length: f64) -> Vec3 {
        (-ABSORPTION * length as f32).exp()
    }

    fn relative_error(got: Vec3, want: Vec3) -> f32 {
        ((got - want) / want).abs().max_element()
    }

    /// Sun at 50 degrees through flat water onto a floor tile of albedo a at depth D, a
    /// ceiling above the water on the far side. The mirror bounce is a parallel bundle that
    /// keeps the tile's horizontal cross-section: it lands on the ceiling as the tile's
    /// square shifted by D tan(theta_t) + H / tan(elevation) along +x, with irradiance
    /// E cos(theta_i) T_in exp(-sigma_t L) a exp(-sigma_t L) T_out. A diffuse bounce spreads
    /// the same flux over the whole ceiling, so only a small part lands in that square.
    #[test]
    fn mirror_bounce_lands_where_and_as_bright_as_the_mirror_predicts() {
        let (cos_t, sin_t, t, length) = flat_path();
        let cos_i = (90.0 - ELEVATION).to_radians().cos();
        let area = (2.0 * HALF) * (2.0 * HALF);
        let tile_irradiance = E * (cos_i * t) as f32 * extinction(length);
        let ceiling_irradiance = tile_irradiance * ALBEDO * extinction(length) * t as f32;
        let shift = DEPTH * sin_t / cos_t + HEIGHT / ELEVATION.to_radians().tan();
        let centre = Vec3::new(shift as f32, HEIGHT as f32, 0.0);
        let in_square = |p: Vec3| {
            (p.x - centre.x).abs() <= HALF as f32 + 1e-3 && p.z.abs() <= HALF as f32 + 1e-3
        };

        let scene = tile_scene(Vec3::Y, true);
        let photons = 400_000;
        let mirror = trace_scene(&scene, BounceLobe::Mirror, photons);
        let on_tile: Vec<&SurfaceHit> = mirror.hits.iter().filter(|h| h.under_water).collect();
        let on_ceiling: Vec<&SurfaceHit> = mirror.hits.iter().filter(|h| !h.under_water).collect();
        let tile_flux: Vec3 = on_tile.iter().map(|h| h.flux).sum();
        let tile_error = relative_error(tile_flux / area as f32, tile_irradiance);
        eprintln!(
            "tile: {} hits, irradiance {} want {tile_irradiance} (error {tile_error:.4})",
            on_tile.len(),
            tile_flux / area as f32
        );
        assert!(tile_error < 0.01, "tile irradiance off by {tile_error}");

        assert!(
            !on_ceiling.is_empty(),
            "the mirror bounce reaches the ceiling"
        );
        let outside = on_ceiling.iter().filter(|h| !in_square(h.position)).count();
        assert_eq!(
            outside, 0,
            "mirror-bounced hits outside the predicted square"
        );
        let ceiling_flux: Vec3 = on_ceiling.iter().map(|h| h.flux).sum();
        let mean = on_ceiling
            .iter()
            .map(|h| h.position * h.flux.x)
            .sum::<Vec3>()
            / ceiling_flux.x;
        let offset = (mean - centre).length();
        let got = ceiling_flux / area as f32;
        let error = relative_error(got, ceiling_irradiance);
        // The bounce's own factor a exp(-sigma_t L) T_out is deterministic per photon.
        let ratio_error = relative_error(
            ceiling_flux / tile_flux,
            ALBEDO * extinction(length) * t as f32,
        );
        eprintln!(
            "mirror ceiling: {} hits, centroid {mean} want {centre} (off {offset:.2e} m), \
             irradiance {got} want {ceiling_irradiance} (error {error:.4}), \
             ceiling / tile flux error {ratio_error:.2e}",
            on_ceiling.len()
        );
        assert!(offset < 2e-3, "centroid off by {offset} m");
        assert!(error < 0.02, "ceiling irradiance off by {error}");
        assert!(ratio_error < 1e-3, "bounce factor off by {ratio_error}");

        // The bounced beams all run up along the mirror direction, from the tile, carrying
        // a times the tile's flux.
        let mirror_dir = Vec3::new(sin_t as f32, cos_t as f32, 0.0);
        let up: Vec<&Beam> = mirror.beams.iter().filter(|b| b.dir.y > 0.0).collect();
        let worst = up
            .iter()
            .map(|b| (b.dir - mirror_dir).length())
            .fold(0.0f32, f32::max);
        let beam_flux: Vec3 = up.iter().map(|b| b.flux).sum();
        let beam_error = relative_error(beam_flux, tile_flux * ALBEDO);
        eprintln!(
            "mirror beams: {} up, worst direction error {worst:.2e}, flux error {beam_error:.2e}",
            up.len()
        );
        assert_eq!(up.len(), on_tile.len(), "one bounced beam per tile hit");
        assert!(worst < 1e-5, "a bounced beam left off the mirror direction");
        assert!(beam_error < 1e-4, "bounced beams carry a x tile flux");
        assert!(
            up.iter()
                .all(|b| (b.origin.y + DEPTH as f32).abs() < 1e-3 && b.t0 == 0.0),
            "bounced beams start at the tile"
        );

        // Negative control: the diffuse bounce sends most of the light elsewhere.
        let diffuse = trace_scene(&scene, BounceLobe::Diffuse, photons);
        let (inside, all) = diffuse.hits.iter().filter(|h| !h.under_water).fold(
            (Vec3::ZERO, Vec3::ZERO),
            |(i, a), h| {
                let f = h.flux;
                (if in_square(h.position) { i + f } else { i }, a + f)
            },
        );
        let fraction = (inside / area as f32 / ceiling_irradiance).x;
        eprintln!(
            "diffuse ceiling: flux {all}, in the mirror square {:.4} of the mirror prediction",
            fraction
        );
        assert!(all.x > 0.0, "the diffuse bounce reaches the ceiling too");
        assert!(
            fraction < 0.2,
            "the diffuse bounce concentrated {fraction} of the mirror prediction in its square"
        );
    }

    /// A flat tile with shading normals tilted away from its facet: the mirror follows the
    /// shading normal (as the GPU's one-bounce map does), and is dropped where that sends
    /// it into the surface.
    #[test]
    fn mirror_bounce_follows_the_shading_normal() {
        let (cos_t, sin_t, _, _) = flat_path();
        let incoming = Vec3::new(sin_t as f32, -cos_t as f32, 0.0);
        let photons = 50_000;
        let mut primary_hits = None;
        for (tilt_deg, leaves) in [(10.0f32, true), (-10.0, true), (40.0, false)] {
            let a = tilt_deg.to_radians();
            let n = Vec3::new(a.sin(), a.cos(), 0.0);
            let want = incoming - 2.0 * incoming.dot(n) * n;
            assert_eq!(want.y > 0.0, leaves, "test setup: tilt {tilt_deg}");
            let traced = trace_scene(&tile_scene(n, false), BounceLobe::Mirror, photons);
            let tile_hits = traced.hits.iter().filter(|h| h.under_water).count();
            let up: Vec<&Beam> = traced.beams.iter().filter(|b| b.dir.y > 0.0).collect();
            let worst = up
                .iter()
                .map(|b| (b.dir - want).length())
                .fold(0.0f32, f32::max);
            eprintln!(
                "tilt {tilt_deg}: {tile_hits} tile hits, {} bounced beams, worst direction \
                 error {worst:.2e}",
                up.len()
            );
            // The shading normal changes nothing before the bounce. At a tilt of 10 degrees
            // no bounced light returns to the tile (what the water reflects back down lands
            // 1.3 m away), so its count is the photons that reached the tile; at -10 degrees
            // the bounce rises almost vertically and part of it is reflected back onto it.
            let primary = *primary_hits.get_or_insert(tile_hits);
            assert!(primary > 0);
            if leaves {
                assert_eq!(up.len(), primary, "tilt {tilt_deg}: one bounce per hit");
                assert!(worst < 1e-5, "tilt {tilt_deg}: off the shading mirror");
            } else {
                assert!(up.is_empty(), "tilt {tilt_deg}: a bounce into the surface");
                // A mirror into the surface, were it traced, would hit the tile again at
                // once.
                assert_eq!(tile_hits, primary, "tilt {tilt_deg}: the bounce is dropped");
            }
        }
    }
}
