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

use caustics_core::image::ImageRgb;
use caustics_core::rng::Pcg32;
use caustics_core::scene::Light;
use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::camera::PinholeCamera;
use crate::frame::{EPSILON, FrameScene, MASK_ALL};
use crate::{Progress, RenderOptions, Sampler, accumulate, black};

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
            if flux.max_element() > self.min_flux {
                stack.push(State {
                    origin: hit.position + normal * EPSILON,
                    dir: cosine_direction(normal, rng.next_vec2()),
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

/// A cosine-distributed unit direction about unit `n`.
pub(crate) fn cosine_direction(n: Vec3, u: Vec2) -> Vec3 {
    let r = u.x.sqrt();
    let phi = std::f32::consts::TAU * u.y;
    let [a, b] = orthonormal_basis(n);
    (a * (r * phi.cos()) + b * (r * phi.sin()) + n * (1.0 - u.x).max(0.0).sqrt()).normalize()
}
