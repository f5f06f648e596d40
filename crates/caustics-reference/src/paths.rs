//! Camera paths: primary rays followed through specular reflection and refraction at the
//! water (split deterministically, per channel under dispersion) to the first diffuse
//! surface, where direct light is evaluated with a shadow ray and, if the path met the water,
//! caustic light is gathered from the photon map, and (when the sky lights the scene) one
//! cosine-sampled ray looks for the sky; underwater stretches after a specular vertex gather
//! in-scattering from the fluence grid; paths that escape see the sky.
//!
//! Stretches and surfaces the camera sees along a straight line are the light tracer's
//! (crate::photons), so each light path is counted exactly once.

use caustics_core::image::{Image, ImageRgb};
use caustics_core::rng::Pcg32;
use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::camera::PinholeCamera;
use crate::density::{FluenceGrid, PhotonMap};
use crate::frame::{EPSILON, FrameScene, MASK_ALL};
use crate::photons::cosine_direction;
use crate::{Progress, RenderOptions, black};

/// Specular vertices followed per camera path.
const MAX_SPECULAR: u32 = 6;
/// Branches whose throughput falls below this are dropped.
const MIN_THROUGHPUT: f32 = 1e-3;
/// Seeds camera-path streams apart from photon streams.
const CAMERA_STREAM: u64 = 1 << 40;

/// The camera-path part of every layer.
pub struct Gathered {
    pub direct: ImageRgb,
    pub surface_caustics: ImageRgb,
    pub volumetric: ImageRgb,
    pub environment: ImageRgb,
    pub depth: Image<f32>,
    pub normal: ImageRgb,
    pub albedo: ImageRgb,
}

#[derive(Clone, Copy)]
struct Branch {
    origin: Vec3,
    dir: Vec3,
    beta: Vec3,
    in_water: bool,
    specular: u32,
    channel: Option<usize>,
    /// Path length so far, for the depth buffer.
    length: f32,
    /// The branch the G-buffer follows: transmission where it exists, else reflection.
    main: bool,
    /// A cosine-sampled ray from a diffuse surface that only looks for the sky.
    sky_probe: bool,
}

#[derive(Default, Clone, Copy)]
struct PixelSum {
    direct: Vec3,
    caustics: Vec3,
    volume: Vec3,
    environment: Vec3,
}

#[derive(Clone, Copy)]
struct Surface {
    depth: f32,
    normal: Vec3,
    albedo: Vec3,
}

struct Paths<'a> {
    frame: &'a FrameScene,
    photons: &'a PhotonMap,
    fluence: Option<&'a FluenceGrid>,
    dispersive: bool,
    near_radius: f32,
}

pub fn trace(
    frame: &FrameScene,
    cam: &PinholeCamera,
    options: &RenderOptions,
    photons: &PhotonMap,
    fluence: Option<&FluenceGrid>,
    progress: &Progress,
) -> Gathered {
    let paths = Paths {
        frame,
        photons,
        fluence,
        dispersive: frame.ior.x != frame.ior.y || frame.ior.y != frame.ior.z,
        near_radius: crate::near_camera_radius(frame),
    };
    let camera_in_water = frame.in_water(cam.position);
    let spp = options.samples_per_pixel.max(1);
    let strata = (spp as f32).sqrt().ceil() as u32;
    let (w, h) = (options.width, options.height);
    let rows: Vec<Vec<(PixelSum, Option<Surface>)>> = (0..h)
        .into_par_iter()
        .map(|y| {
            let row = (0..w)
                .map(|x| {
                    let pixel = y as u64 * w as u64 + x as u64;
                    let mut rng = Pcg32::new(options.seed, CAMERA_STREAM + pixel);
                    let mut sum = PixelSum::default();
                    let mut surface = None;
                    for s in 0..spp {
                        let cell = Vec2::new((s % strata) as f32, (s / strata) as f32);
                        let u = (cell + rng.next_vec2()) / strata as f32;
                        let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                        let dir = cam.ray_direction(centre + Vec2::new(tent(u.x), tent(u.y)));
                        let first =
                            paths.sample(cam.position, dir, camera_in_water, &mut rng, &mut sum);
                        if s == 0 {
                            surface = first;
                        }
                    }
                    let scale = 1.0 / spp as f32;
                    sum.direct *= scale;
                    sum.caustics *= scale;
                    sum.volume *= scale;
                    sum.environment *= scale;
                    (sum, surface)
                })
                .collect();
            progress.advance(w as u64);
            row
        })
        .collect();
    let mut out = Gathered {
        direct: black(options),
        surface_caustics: black(options),
        volumetric: black(options),
        environment: black(options),
        depth: Image::new(w, h, f32::INFINITY),
        normal: black(options),
        albedo: black(options),
    };
    for (i, (sum, surface)) in rows.into_iter().flatten().enumerate() {
        out.direct.pixels[i] = sum.direct;
        out.surface_caustics.pixels[i] = sum.caustics;
        out.volumetric.pixels[i] = sum.volume;
        out.environment.pixels[i] = sum.environment;
        if let Some(s) = surface {
            out.depth.pixels[i] = s.depth;
            out.normal.pixels[i] = s.normal;
            out.albedo.pixels[i] = s.albedo;
        }
    }
    out
}

/// Maps a uniform number in [0, 1) to the tent filter on [-1, 1], the pixel filter the light
/// tracer's splats use too (crate::photons::splat_tent).
fn tent(u: f32) -> f32 {
    if u < 0.5 {
        (2.0 * u).sqrt() - 1.0
    } else {
        1.0 - (2.0 - 2.0 * u).sqrt()
    }
}

impl Paths<'_> {
    /// Adds one camera sample's radiance to `sum`; returns the main branch's first diffuse
    /// surface.
    fn sample(
        &self,
        origin: Vec3,
        dir: Vec3,
        in_water: bool,
        rng: &mut Pcg32,
        sum: &mut PixelSum,
    ) -> Option<Surface> {
        let frame = self.frame;
        let medium = &frame.medium;
        let mut surface = None;
        let mut stack = vec![Branch {
            origin,
            dir,
            beta: Vec3::ONE,
            in_water,
            specular: 0,
            channel: None,
            length: 0.0,
            main: true,
            sky_probe: false,
        }];
        while let Some(b) = stack.pop() {
            let hit = frame.closest(b.origin, b.dir, f32::INFINITY, MASK_ALL);
            let t_end = hit.map_or(1e4, |h| h.t);
            let mut beta = b.beta;
            if b.in_water
                && let Some((t0, t1)) = frame.water_interval(b.origin, b.dir, t_end)
            {
                if let Some(grid) = self.fluence.filter(|_| !b.sky_probe) {
                    // A straight underwater stretch from the camera is light-traced, except
                    // within the near ball; after a specular vertex all of it is gathered.
                    let t1 = if b.specular == 0 {
                        t1.min(self.near_radius)
                    } else {
                        t1
                    };
                    if t1 > t0 {
                        sum.volume += beta * grid.in_scatter(medium, b.origin, b.dir, t0, t1, rng);
                    }
                }
                beta *= medium.transmittance(t1 - t0);
            }
            let Some(hit) = hit else {
                sum.environment += beta * frame.environment.sky(b.dir);
                continue;
            };
            let length = b.length + hit.t;
            if FrameScene::is_water(&hit) {
                self.interface(Branch { beta, length, ..b }, &hit, &mut stack);
                continue;
            }
            if b.sky_probe {
                // Sky light reaches surfaces in one diffuse bounce only.
                continue;
            }
            let n = if hit.geometric_normal.dot(b.dir) < 0.0 {
                hit.geometric_normal
            } else {
                -hit.geometric_normal
            };
            let albedo = frame.albedo[hit.instance as usize];
            if b.main && surface.is_none() {
                surface = Some(Surface {
                    depth: length,
                    normal: n,
                    albedo,
                });
            }
            let brdf = albedo * std::f32::consts::FRAC_1_PI;
            let (e, target) = frame.light_at(hit.position, n);
            if e.max_element() > 0.0 && frame.visible(hit.position + n * EPSILON, target) {
                sum.direct += beta * brdf * e;
            }
            if b.specular > 0 {
                sum.caustics += beta * brdf * self.photons.irradiance(hit.position, n);
            }
            if frame.environment.lights_scene {
                // One cosine-distributed direction: albedo/pi * cos / (cos/pi) = albedo. It
                // follows the water's reflection and refraction, so the sky lights the pool
                // through the surface, attenuated by the medium.
                let dir = cosine_direction(n, rng.next_vec2());
                stack.push(Branch {
                    origin: hit.position + n * EPSILON,
                    dir,
                    beta: beta * albedo,
                    length,
                    main: false,
                    sky_probe: true,
                    ..b
                });
            }
        }
        surface
    }

    /// Splits a branch at the water surface into reflection and refraction.
    fn interface(&self, b: Branch, hit: &caustics_trace::Hit, stack: &mut Vec<Branch>) {
        if b.specular >= MAX_SPECULAR {
            return;
        }
        if b.channel.is_none() && self.dispersive {
            for c in 0..3 {
                let mut beta = Vec3::ZERO;
                beta[c] = b.beta[c];
                self.interface(
                    Branch {
                        beta,
                        channel: Some(c),
                        main: b.main && c == 1,
                        ..b
                    },
                    hit,
                    stack,
                );
            }
            return;
        }
        let interface = self.frame.interface(hit, b.dir, b.in_water, b.channel);
        let next = Branch {
            origin: hit.position,
            specular: b.specular + 1,
            ..b
        };
        if let Some(t) = interface.refracted {
            // Radiance crossing an interface scales by (n_i / n_t)^2, seen from the camera
            // side i: the same flux fills a solid angle compressed by the refraction.
            let beta = b.beta * (1.0 - interface.reflectance) * interface.eta * interface.eta;
            if beta.max_element() > MIN_THROUGHPUT {
                stack.push(Branch {
                    origin: next.origin + t * EPSILON,
                    dir: t,
                    beta,
                    in_water: !b.in_water,
                    ..next
                });
            }
        }
        let beta = b.beta * interface.reflectance;
        if beta.max_element() > MIN_THROUGHPUT {
            let r = interface.reflected;
            stack.push(Branch {
                origin: next.origin + r * EPSILON,
                dir: r,
                beta,
                main: b.main && interface.refracted.is_none(),
                ..next
            });
        }
    }
}
