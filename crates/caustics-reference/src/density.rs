//! Photon density estimates for camera paths that reach a surface or the water through the
//! water surface, where no unbiased connection to a delta light exists.
//!
//! - [`PhotonMap`]: photon hits in a hashed grid; surface irradiance is a 2D Epanechnikov
//!   kernel estimate over the photons within `radius` on the same side of the same surface.
//! - [`FluenceGrid`]: the beams' flux-weighted path length per cell divided by the cell's
//!   volume, i.e. the fluence rate (W/m^2) of the refracted light, with its flux-weighted mean
//!   direction; in-scattered radiance per metre is `sigma_s p(theta) phi`. The phase
//!   function is evaluated at the cell's mean light direction, which is exact for a single
//!   direction per cell and a small bias where waves spread the directions.
//!
//! Both are biased by their kernel size and consistent as it shrinks with more photons.

use caustics_core::medium::Medium;
use caustics_core::rng::Pcg32;
use glam::{IVec3, UVec3, Vec3};
use rayon::prelude::*;

use crate::frame::FrameScene;
use crate::photons::{Beam, SurfaceHit};

/// Photons expected inside one gather disc, at [`KERNEL_REFERENCE_PHOTONS`] photons, on a
/// surface lit at the water's mean density.
const PHOTONS_PER_KERNEL: f32 = 100.0;
const KERNEL_REFERENCE_PHOTONS: f32 = 1.0e6;
/// Most lookups one gather along a camera ray makes.
pub const MAX_MARCH_STEPS: u32 = 256;
/// Cap on fluence-grid cells, to bound memory (each cell holds two `Vec3`).
const MAX_GRID_CELLS: f32 = 8.0e6;

/// A gather radius from the photon count. The disc holds `PHOTONS_PER_KERNEL` photons
/// at a million photons when they spread evenly over the water, and that count grows as the
/// cube root of the photon count (the radius shrinks as N^(-1/3), as in progressive photon
/// mapping with alpha = 2/3), so both the noise and the blur fall as photons are added.
pub fn auto_kernel_radius(frame: &FrameScene, photons: u64) -> f32 {
    let size = frame.water_max - frame.water_min;
    let n = photons.max(1) as f32;
    let density = n / (size.x * size.y).max(1e-6);
    let per_kernel = PHOTONS_PER_KERNEL * (n / KERNEL_REFERENCE_PHOTONS).cbrt();
    (per_kernel / (std::f32::consts::PI * density)).sqrt()
}

/// Photon hits hashed by grid cell of side `radius`.
pub struct PhotonMap {
    radius: f32,
    mask: u64,
    /// `starts[h]..starts[h + 1]` indexes the photons of hash bucket `h`.
    starts: Vec<u32>,
    photons: Vec<SurfaceHit>,
}

fn hash(c: IVec3) -> u64 {
    let x = (c.x as u32 as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    let y = (c.y as u32 as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    let z = (c.z as u32 as u64).wrapping_mul(0x1656_67B1_9E37_79F9);
    (x ^ y ^ z) >> 20
}

impl PhotonMap {
    pub fn build(hits: &[SurfaceHit], radius: f32) -> Self {
        let buckets = (hits.len().max(1) as u64).next_power_of_two();
        let mask = buckets - 1;
        let key = |p: Vec3| hash((p / radius).floor().as_ivec3()) & mask;
        let mut counts = vec![0u32; buckets as usize + 1];
        for h in hits {
            counts[key(h.position) as usize + 1] += 1;
        }
        for i in 1..counts.len() {
            counts[i] += counts[i - 1];
        }
        let starts = counts.clone();
        let mut fill = counts;
        let mut photons = vec![
            SurfaceHit {
                position: Vec3::ZERO,
                normal: Vec3::ZERO,
                flux: Vec3::ZERO,
                instance: 0,
                under_water: false
            };
            hits.len()
        ];
        for h in hits {
            let k = key(h.position) as usize;
            photons[fill[k] as usize] = *h;
            fill[k] += 1;
        }
        Self {
            radius,
            mask,
            starts,
            photons,
        }
    }

    pub fn radius(&self) -> f32 {
        self.radius
    }

    /// Irradiance (W/m^2) at `p` on a surface with unit normal `n` facing the viewer.
    pub fn irradiance(&self, p: Vec3, n: Vec3) -> Vec3 {
        let r = self.radius;
        let r2 = r * r;
        let cell = (p / r).floor().as_ivec3();
        let mut sum = Vec3::ZERO;
        for dz in -1..=1 {
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let h = (hash(cell + IVec3::new(dx, dy, dz)) & self.mask) as usize;
                    for ph in &self.photons[self.starts[h] as usize..self.starts[h + 1] as usize] {
                        let d = ph.position - p;
                        let d2 = d.length_squared();
                        // Same side of the same surface: this stops light leaking through
                        // thin geometry and round corners.
                        if d2 < r2 && ph.normal.dot(n) > 0.7 && d.dot(n).abs() < 0.25 * r {
                            sum += ph.flux * (1.0 - d2 / r2);
                        }
                    }
                }
            }
        }
        // The 2D Epanechnikov kernel 2/(pi r^2) (1 - d^2/r^2) integrates to 1 over the disc.
        sum * (2.0 / (std::f32::consts::PI * r2))
    }
}

/// Fluence rate and mean light direction of the underwater light on a regular grid.
pub struct FluenceGrid {
    origin: Vec3,
    cell: f32,
    dims: UVec3,
    fluence: Vec<Vec3>,
    direction: Vec<Vec3>,
}

impl FluenceGrid {
    /// Deposits every beam, each standing for `weight` photons, into a grid over the water
    /// body, cells about twice the kernel radius (larger if memory demands).
    pub fn build(frame: &FrameScene, beams: &[Beam], weight: f32, kernel_radius: f32) -> Self {
        let mut lo = Vec3::new(frame.water_min.x, frame.scene_bounds.0.y, frame.water_min.y);
        let hi = Vec3::new(frame.water_max.x, frame.water_bounds.1.y, frame.water_max.y);
        let extent = (hi - lo).max(Vec3::splat(1e-3));
        let volume = extent.x * extent.y * extent.z;
        let cell = (2.0 * kernel_radius).max((volume / MAX_GRID_CELLS).cbrt());
        let dims = (extent / cell).ceil().as_uvec3().max(UVec3::ONE);
        // The top face sits exactly at the highest water point, so the top cells hold no air
        // that would dilute their fluence; the spare fraction of a cell goes below the floor.
        lo.y = hi.y - dims.y as f32 * cell;
        let slab_count = (rayon::current_num_threads() * 2)
            .min(dims.x as usize)
            .max(1);
        let slab_width = dims.x.div_ceil(slab_count as u32);
        let sigma_t = frame.medium.extinction();
        let inv_volume = weight / (cell * cell * cell);
        // Each task owns a slab of cells in x and walks every beam through it, so no two
        // tasks write the same cell and the result is independent of scheduling.
        let slabs: Vec<(Vec<Vec3>, Vec<Vec3>)> = (0..slab_count as u32)
            .into_par_iter()
            .map(|s| {
                let x0 = s * slab_width;
                let x1 = ((s + 1) * slab_width).min(dims.x);
                let n = ((x1.saturating_sub(x0)) * dims.y * dims.z) as usize;
                let mut fluence = vec![Vec3::ZERO; n];
                let mut direction = vec![Vec3::ZERO; n];
                let grid = GridWalk {
                    origin: lo,
                    cell,
                    dims,
                    x0,
                    x1,
                };
                for beam in beams {
                    grid.walk(beam, |index, ta, tb| {
                        let flux = integrate_decay(beam.flux, sigma_t, ta - beam.t0, tb - ta);
                        fluence[index] += flux * inv_volume;
                        direction[index] += beam.dir * (flux.x + flux.y + flux.z);
                    });
                }
                (fluence, direction)
            })
            .collect();
        let mut fluence = Vec::with_capacity((dims.x * dims.y * dims.z) as usize);
        let mut direction = Vec::with_capacity(fluence.capacity());
        // Slabs are x ranges, and x is the slowest index, so they concatenate in order.
        for (f, d) in slabs {
            fluence.extend(f);
            direction.extend(d);
        }
        Self {
            origin: lo,
            cell,
            dims,
            fluence,
            direction,
        }
    }

    pub fn cell_size(&self) -> f32 {
        self.cell
    }

    fn index(&self, c: UVec3) -> usize {
        ((c.x * self.dims.y + c.y) * self.dims.z + c.z) as usize
    }

    /// Trilinearly interpolated fluence rate at `p` and the mean light direction there.
    pub fn lookup(&self, p: Vec3) -> (Vec3, Vec3) {
        let g = (p - self.origin) / self.cell - Vec3::splat(0.5);
        let base = g.floor();
        let f = g - base;
        let base = base.as_ivec3();
        let max = self.dims.as_ivec3() - IVec3::ONE;
        let mut fluence = Vec3::ZERO;
        let mut direction = Vec3::ZERO;
        for corner in 0..8 {
            let o = IVec3::new(corner & 1, (corner >> 1) & 1, (corner >> 2) & 1);
            // Clamping repeats the edge cells, so the estimate does not fade within half a
            // cell of the grid's faces.
            let c = (base + o).clamp(IVec3::ZERO, max);
            let w = (if o.x == 1 { f.x } else { 1.0 - f.x })
                * (if o.y == 1 { f.y } else { 1.0 - f.y })
                * (if o.z == 1 { f.z } else { 1.0 - f.z });
            let i = self.index(c.as_uvec3());
            fluence += self.fluence[i] * w;
            direction += self.direction[i] * w;
        }
        (fluence, direction.normalize_or_zero())
    }

    /// In-scattered radiance towards `-dir` gathered along `origin + t dir`, t in [t0, t1],
    /// attenuated from t0 (the caller attenuates up to t0), by jittered midpoint steps of one
    /// cell (the grid's own resolution; trilinear lookups make finer steps pointless), at
    /// most [`MAX_MARCH_STEPS`].
    pub fn in_scatter(
        &self,
        medium: &Medium,
        origin: Vec3,
        dir: Vec3,
        t0: f32,
        t1: f32,
        rng: &mut Pcg32,
    ) -> Vec3 {
        let length = t1 - t0;
        if length <= 0.0 {
            return Vec3::ZERO;
        }
        let steps = ((length / self.cell).ceil() as u32).clamp(1, MAX_MARCH_STEPS);
        let h = length / steps as f32;
        let jitter = rng.next_f32();
        let mut sum = Vec3::ZERO;
        for k in 0..steps {
            let t = t0 + (k as f32 + jitter) * h;
            let (phi, light_dir) = self.lookup(origin + dir * t);
            if phi == Vec3::ZERO {
                continue;
            }
            let phase = medium.phase.eval(light_dir.dot(-dir));
            sum += phi * phase * medium.transmittance(t - t0);
        }
        sum * medium.scattering * h
    }
}

/// Amanatides-Woo traversal of a beam through the cells of an x slab.
struct GridWalk {
    origin: Vec3,
    cell: f32,
    dims: UVec3,
    x0: u32,
    x1: u32,
}

impl GridWalk {
    /// Calls `f(local_index, ta, tb)` for each cell the beam crosses within the slab.
    fn walk(&self, beam: &Beam, mut f: impl FnMut(usize, f32, f32)) {
        if self.x1 <= self.x0 {
            return;
        }
        let lo = self.origin + Vec3::new(self.x0 as f32 * self.cell, 0.0, 0.0);
        let hi = self.origin
            + Vec3::new(self.x1 as f32, self.dims.y as f32, self.dims.z as f32) * self.cell;
        let inv = beam.dir.recip();
        let ta = (lo - beam.origin) * inv;
        let tb = (hi - beam.origin) * inv;
        let t_enter = ta.min(tb).max_element().max(beam.t0);
        let t_exit = ta.max(tb).min_element().min(beam.t1);
        if t_exit.partial_cmp(&t_enter) != Some(std::cmp::Ordering::Greater) {
            return;
        }
        let start = beam.origin + beam.dir * (0.5 * (t_enter + t_exit.min(t_enter + 1e-4)));
        let local_dims = UVec3::new(self.x1 - self.x0, self.dims.y, self.dims.z);
        let mut c = ((start - lo) / self.cell).floor().as_ivec3();
        c = c.clamp(IVec3::ZERO, local_dims.as_ivec3() - IVec3::ONE);
        let step = IVec3::new(
            if beam.dir.x >= 0.0 { 1 } else { -1 },
            if beam.dir.y >= 0.0 { 1 } else { -1 },
            if beam.dir.z >= 0.0 { 1 } else { -1 },
        );
        let next_boundary = |c: IVec3| {
            let b = (c + step.max(IVec3::ZERO)).as_vec3() * self.cell + lo;
            (b - beam.origin) * inv
        };
        let mut t_max = next_boundary(c);
        let t_delta = (Vec3::splat(self.cell) * inv).abs();
        let mut t = t_enter;
        loop {
            let t_next = t_max.min_element().min(t_exit);
            if t_next > t {
                let u = c.as_uvec3();
                let index = ((u.x * local_dims.y + u.y) * local_dims.z + u.z) as usize;
                f(index, t, t_next);
            }
            if t_next >= t_exit {
                return;
            }
            t = t_next;
            let axis = if t_max.x <= t_max.y && t_max.x <= t_max.z {
                0
            } else if t_max.y <= t_max.z {
                1
            } else {
                2
            };
            c[axis] += step[axis];
            t_max[axis] += t_delta[axis];
            if c[axis] < 0 || c[axis] >= local_dims[axis] as i32 {
                return;
            }
        }
    }
}

/// Integral over [s, s + len] of `flux * exp(-sigma_t u)` du, per channel.
fn integrate_decay(flux: Vec3, sigma_t: Vec3, s: f32, len: f32) -> Vec3 {
    let f = |phi: f32, sigma: f32| {
        if sigma * len < 1e-4 {
            phi * (-sigma * s).exp() * len * (1.0 - 0.5 * sigma * len)
        } else {
            phi * (-sigma * s).exp() * (1.0 - (-sigma * len).exp()) / sigma
        }
    };
    Vec3::new(
        f(flux.x, sigma_t.x),
        f(flux.y, sigma_t.y),
        f(flux.z, sigma_t.z),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn decay_integral_matches_quadrature() {
        let flux = Vec3::new(1.0, 2.0, 3.0);
        let sigma = Vec3::new(0.0, 0.3, 2.0);
        let got = integrate_decay(flux, sigma, 0.5, 1.5);
        let n = 100_000;
        let mut want = Vec3::ZERO;
        for k in 0..n {
            let u = 0.5 + 1.5 * (k as f32 + 0.5) / n as f32;
            want += flux
                * Vec3::new(
                    (-sigma.x * u).exp(),
                    (-sigma.y * u).exp(),
                    (-sigma.z * u).exp(),
                );
        }
        want *= 1.5 / n as f32;
        assert!(
            ((got - want) / want).abs().max_element() < 1e-4,
            "{got} vs {want}"
        );
    }

    #[test]
    fn grid_walk_covers_the_segment_exactly() {
        let walk = GridWalk {
            origin: Vec3::new(-1.0, -2.0, -1.0),
            cell: 0.1,
            dims: UVec3::new(20, 20, 20),
            x0: 5,
            x1: 12,
        };
        let beam = Beam {
            origin: Vec3::new(-2.0, 0.5, 0.3),
            dir: Vec3::new(0.8, -0.5, 0.1).normalize(),
            t0: 0.0,
            t1: 10.0,
            flux: Vec3::ONE,
        };
        let mut total = 0.0;
        let mut last = f32::NEG_INFINITY;
        walk.walk(&beam, |_, a, b| {
            assert!(a >= last - 1e-5 && b > a);
            last = b;
            total += b - a;
        });
        // The slab spans x in [-0.5, 0.2]: the beam crosses it over 0.7 / dir.x metres.
        let expected = 0.7 / beam.dir.x;
        assert!((total - expected).abs() < 1e-4, "{total} vs {expected}");
    }
}
