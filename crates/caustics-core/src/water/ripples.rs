//! Ripples: disturbances dropped on the water (`[[water.ripple]]`, the viewer's clicks)
//! spreading over the pool as a damped wave equation on the water grid, added to the
//! surface's own waves.
//!
//! Input: the water (its grid layout and its ripples) and a time on the waves' clock
//! (`Water::time` plus the frame time). Output: the ripple
//! height at every grid vertex ([`RippleField::heights`]), and its slopes, which
//! [`super::generate`] adds to the surface's heights and normals.
//!
//! The model: `h_tt = c^2 (h_xx + h_zz) - gamma h_t` with `c` = [`RIPPLE_SPEED`] and
//! `gamma` = [`RIPPLE_DAMPING`], reflecting (zero slope) at the pool's edges, stepped
//! explicitly (leapfrog) on the grid with `dt` = [`COURANT`] times the smaller cell over `c`.
//! A ripple is a Gaussian bump `amplitude * exp(-r^2 / (2 radius^2))` released at rest at
//! the first step at or after its time.
//!
//! Invariants: deterministic per water and time, whatever was evaluated before: the field
//! at time `t` is stepped from rest at step `floor((t - RIPPLE_MEMORY) / dt)` (0 at
//! the latest), so ripples older than [`RIPPLE_MEMORY`] (damped to `exp(-gamma T / 2)`,
//! below 1e-4 of their height) are gone, and a frame costs at most `RIPPLE_MEMORY / dt`
//! steps of the grid. The scheme moves a disturbance at most one cell per step, so nothing
//! reaches further than `cell / dt * (t - t_drop)` from its bump, exactly zero beyond
//! (the tests rely on that). Between steps the field is interpolated linearly.

use glam::Vec2;

use crate::scene::Water;

/// Speed of the ripples (m/s): short gravity-capillary waves, a few centimetres long.
pub const RIPPLE_SPEED: f64 = 0.6;
/// Amplitude damping rate (1/s) of `h_t`: a ripple's height halves in about 2.8 s.
pub const RIPPLE_DAMPING: f64 = 0.5;
/// Seconds a ripple lasts: after it, its height is below 1e-4 of what it was dropped with.
pub const RIPPLE_MEMORY: f64 = 40.0;
/// The step's Courant number `c dt / cell`, below the explicit scheme's 1/sqrt(2) in 2D.
pub const COURANT: f64 = 0.5;

/// The ripples of a water surface on its grid.
pub struct RippleField {
    n: usize,
    cell: (f64, f64),
    origin: (f64, f64),
    dt: f64,
}

impl RippleField {
    /// The field of `water`'s grid; `None` without ripples.
    pub fn of(water: &Water) -> Option<Self> {
        if water.ripples.is_empty() {
            return None;
        }
        let n = water.resolution.max(2) as usize;
        let size = water.size.as_dvec2();
        let cell = size / (n - 1) as f64;
        let lo = water.center.as_dvec2() - 0.5 * size;
        Some(Self {
            n,
            cell: (cell.x, cell.y),
            origin: (lo.x, lo.y),
            dt: COURANT * cell.min_element() / RIPPLE_SPEED,
        })
    }

    /// The time step (seconds).
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The furthest a disturbance can have moved `elapsed` seconds after its drop (metres):
    /// one cell per step.
    pub fn reach(&self, elapsed: f64) -> f64 {
        let steps = (elapsed / self.dt).ceil() + 1.0;
        steps * self.cell.0.max(self.cell.1)
    }

    /// The ripple heights (metres) at every grid vertex (`i + N j`) at time `t` on the
    /// waves' clock.
    pub fn heights(&self, water: &Water, t: f64) -> Vec<f64> {
        let n = self.n;
        let mut h = vec![0.0; n * n];
        if !t.is_finite() || t < 0.0 {
            return h;
        }
        let mut prev = h.clone();
        let mut next = h.clone();
        let last = (t / self.dt).floor() as i64;
        let first = (((t - RIPPLE_MEMORY) / self.dt).floor() as i64).max(0);
        let (cx, cz) = (
            RIPPLE_SPEED * self.dt / self.cell.0,
            RIPPLE_SPEED * self.dt / self.cell.1,
        );
        let (kx, kz) = (cx * cx, cz * cz);
        let keep = 1.0 - RIPPLE_DAMPING * self.dt;
        let at = |i: usize, j: usize| i + n * j;
        for k in first..=last + 1 {
            let step_time = k as f64 * self.dt;
            // Ripples whose time falls in this step (and not after t), released at rest;
            // those dropped before the first step are older than RIPPLE_MEMORY.
            for r in &water.ripples {
                let rt = f64::from(r.time);
                if rt <= step_time && rt > step_time - self.dt && rt <= t {
                    self.add_bump(&mut h, &mut prev, r.position, r.amplitude, r.radius);
                }
            }
            if k == last + 1 {
                break;
            }
            for j in 0..n {
                let (jm, jp) = (j.saturating_sub(1), (j + 1).min(n - 1));
                for i in 0..n {
                    let (im, ip) = (i.saturating_sub(1), (i + 1).min(n - 1));
                    let c = h[at(i, j)];
                    let lap = kx * (h[at(im, j)] + h[at(ip, j)] - 2.0 * c)
                        + kz * (h[at(i, jm)] + h[at(i, jp)] - 2.0 * c);
                    next[at(i, j)] = c + keep * (c - prev[at(i, j)]) + lap;
                }
            }
            std::mem::swap(&mut prev, &mut h);
            std::mem::swap(&mut h, &mut next);
        }
        // h is the field at step last + 1, prev at step last: t lies between them.
        let f = (t / self.dt - last as f64).clamp(0.0, 1.0);
        prev.iter().zip(&h).map(|(a, b)| a + f * (b - a)).collect()
    }

    fn add_bump(&self, h: &mut [f64], prev: &mut [f64], at: Vec2, amplitude: f32, radius: f32) {
        let (a, s) = (f64::from(amplitude), f64::from(radius));
        if !(a.is_finite() && s > 0.0 && at.is_finite()) {
            return;
        }
        let (px, pz) = (f64::from(at.x), f64::from(at.y));
        let reach = 4.0 * s;
        let n = self.n;
        let index = |x: f64, origin: f64, cell: f64| ((x - origin) / cell).floor();
        let i0 = index(px - reach, self.origin.0, self.cell.0).clamp(0.0, (n - 1) as f64) as usize;
        let i1 = index(px + reach, self.origin.0, self.cell.0).clamp(0.0, (n - 1) as f64) as usize;
        let j0 = index(pz - reach, self.origin.1, self.cell.1).clamp(0.0, (n - 1) as f64) as usize;
        let j1 = index(pz + reach, self.origin.1, self.cell.1).clamp(0.0, (n - 1) as f64) as usize;
        for j in j0..=(j1 + 1).min(n - 1) {
            for i in i0..=(i1 + 1).min(n - 1) {
                let x = self.origin.0 + i as f64 * self.cell.0 - px;
                let z = self.origin.1 + j as f64 * self.cell.1 - pz;
                let r2 = x * x + z * z;
                if r2 <= reach * reach {
                    let b = a * (-r2 / (2.0 * s * s)).exp();
                    h[i + n * j] += b;
                    prev[i + n * j] += b;
                }
            }
        }
    }

    /// The slopes (dh/dx, dh/dz) of `heights` at vertex (i, j), by central differences (one
    /// side at the edges).
    pub fn slope(&self, heights: &[f64], i: usize, j: usize) -> (f64, f64) {
        let n = self.n;
        let (im, ip) = (i.saturating_sub(1), (i + 1).min(n - 1));
        let (jm, jp) = (j.saturating_sub(1), (j + 1).min(n - 1));
        let dx =
            (heights[ip + n * j] - heights[im + n * j]) / ((ip - im).max(1) as f64 * self.cell.0);
        let dz =
            (heights[i + n * jp] - heights[i + n * jm]) / ((jp - jm).max(1) as f64 * self.cell.1);
        (dx, dz)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Ripple, SurfaceKind};
    use glam::Vec3;

    fn pool(ripples: Vec<Ripple>) -> Water {
        Water {
            height: 0.0,
            center: Vec2::ZERO,
            size: Vec2::new(4.0, 4.0),
            resolution: 65,
            ior: Vec3::splat(1.33),
            surface: SurfaceKind::Flat,
            time: 0.0,
            ripples,
        }
    }

    fn drop_at(x: f32, z: f32, time: f32) -> Ripple {
        Ripple {
            position: Vec2::new(x, z),
            time,
            amplitude: 0.01,
            radius: 0.12,
        }
    }

    #[test]
    fn without_ripples_there_is_no_field_and_before_the_drop_no_height() {
        assert!(RippleField::of(&pool(Vec::new())).is_none());
        let water = pool(vec![drop_at(0.0, 0.0, 1.0)]);
        let field = RippleField::of(&water).unwrap();
        assert!(field.heights(&water, 0.5).iter().all(|&h| h == 0.0));
        let at_drop = field.heights(&water, 1.0 + field.dt());
        let peak = at_drop.iter().fold(0.0f64, |m, &h| m.max(h));
        assert!(peak > 0.005 && peak <= 0.0101, "the bump's peak {peak}");
    }

    #[test]
    fn a_ripple_spreads_symmetrically_no_further_than_a_cell_a_step_and_dies_down() {
        let water = pool(vec![drop_at(0.0, 0.0, 0.0)]);
        let field = RippleField::of(&water).unwrap();
        let n = 65usize;
        let t = 1.0;
        let h = field.heights(&water, t);
        // Symmetric under x -> -x and x <-> z (a centred drop on a square grid).
        for j in 0..n {
            for i in 0..n {
                let a = h[i + n * j];
                assert!((a - h[(n - 1 - i) + n * j]).abs() < 1e-12);
                assert!((a - h[j + n * i]).abs() < 1e-12);
            }
        }
        // Nothing beyond the scheme's reach from the bump (4 radii wide).
        let cell = 4.0 / 64.0;
        let reach = field.reach(t) + 4.0 * 0.12 + cell;
        let mut beyond = 0.0f64;
        let mut inside = 0.0f64;
        for j in 0..n {
            for i in 0..n {
                let (x, z) = (-2.0 + i as f64 * cell, -2.0 + j as f64 * cell);
                let v = h[i + n * j].abs();
                if (x * x + z * z).sqrt() > reach {
                    beyond = beyond.max(v);
                } else {
                    inside = inside.max(v);
                }
            }
        }
        assert_eq!(beyond, 0.0, "a ripple moved faster than a cell a step");
        assert!(inside > 1e-4, "the ripple vanished: {inside}");
        // A ring at about c t from the drop: the crest's distance.
        let row: Vec<f64> = (0..n).map(|i| h[i + n * (n / 2)]).collect();
        let crest = (n / 2..n)
            .max_by(|&a, &b| row[a].total_cmp(&row[b]))
            .unwrap();
        let r = (crest - n / 2) as f64 * cell;
        assert!(
            (r - RIPPLE_SPEED * t).abs() < 0.25,
            "the crest at {r} m, expected about {} m",
            RIPPLE_SPEED * t
        );
        // Damped: much lower later, and gone after RIPPLE_MEMORY.
        let later = field.heights(&water, 12.0);
        let peak = |v: &[f64]| v.iter().fold(0.0f64, |m, &x| m.max(x.abs()));
        assert!(
            peak(&later) < 0.2 * peak(&h),
            "{} against {}",
            peak(&later),
            peak(&h)
        );
        assert!(
            field
                .heights(&water, RIPPLE_MEMORY + 1.0)
                .iter()
                .all(|&x| x == 0.0)
        );
    }

    #[test]
    fn the_field_depends_on_the_time_alone() {
        let water = pool(vec![drop_at(0.5, -0.3, 0.2), drop_at(-1.0, 1.0, 0.7)]);
        let field = RippleField::of(&water).unwrap();
        let a = field.heights(&water, 1.3);
        let _ = field.heights(&water, 5.0);
        let b = field.heights(&water, 1.3);
        assert_eq!(a, b);
        // Between steps, continuous.
        let dt = field.dt();
        let (x, y) = (
            field.heights(&water, 2.0),
            field.heights(&water, 2.0 + 1e-4 * dt),
        );
        let gap = x
            .iter()
            .zip(&y)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(gap < 1e-5, "{gap}");
    }
}
