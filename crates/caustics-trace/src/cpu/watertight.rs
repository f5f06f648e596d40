//! Watertight ray-triangle intersection (Woop, Benthin and Wald, "Watertight Ray/Triangle
//! Intersection", JCGT 2013), double-sided.
//!
//! Inputs: a [`RaySpace`] (the ray's origin and shear, set up once per ray and per instance)
//! and a triangle's three corners. Output: `(t, u, v)` where `t` is in units of the ray
//! direction's length and `(u, v)` are the weights of the second and third corners.
//!
//! Why watertight: the test translates every corner by the ray origin and shears it into a
//! space where the ray is the +z axis; the three 2D edge functions of a shared edge are then
//! computed from bit-identical inputs in both triangles, so a ray through a shared edge or
//! vertex is never missed by both. Edge functions that come out exactly zero are recomputed in
//! f64, as the paper does, so that their sign is exact.

use glam::{BVec3A, Vec3A};

/// One triangle as stored in BVH primitive order: three corners, `w` unused (padding keeps
/// the per-axis index `& 3` in bounds without a bounds check).
pub(crate) type TriCorners = [[f32; 4]; 3];

/// Builds the padded corner triple of a triangle.
pub(crate) fn corners(a: glam::Vec3, b: glam::Vec3, c: glam::Vec3) -> TriCorners {
    [
        a.extend(0.0).to_array(),
        b.extend(0.0).to_array(),
        c.extend(0.0).to_array(),
    ]
}

/// A ray prepared for traversal and the watertight test in one coordinate space (world for
/// the top level, an instance's object space for the bottom level).
#[derive(Clone, Copy, Debug)]
pub(crate) struct RaySpace {
    pub origin: Vec3A,
    /// Component-wise `1 / direction`; zero components give signed infinities, which the
    /// box test in `bvh.rs` handles without NaNs leaking into the result.
    pub inv_dir: Vec3A,
    /// Lanes whose direction sign bit is set (so the box test can pick near and far planes).
    pub neg: BVec3A,
    pub t_min: f32,
    org: [f32; 4],
    kx: usize,
    ky: usize,
    kz: usize,
    sx: f32,
    sy: f32,
    sz: f32,
}

impl RaySpace {
    /// Prepares `origin + t * direction`; `direction` must be finite and non-zero (the
    /// caller checks).
    pub fn new(origin: Vec3A, direction: Vec3A, t_min: f32) -> Self {
        let abs = direction.abs();
        // The dominant axis becomes the shear's z so that the divisions below are by the
        // largest component.
        let kz = if abs.x >= abs.y && abs.x >= abs.z {
            0
        } else if abs.y >= abs.z {
            1
        } else {
            2
        };
        let mut kx = (kz + 1) % 3;
        let mut ky = (kx + 1) % 3;
        let d = direction.to_array();
        // Swapping keeps the winding (and so the sign of the edge functions) consistent; the
        // test is double-sided, but the convention keeps `det > 0` for counter-clockwise.
        if d[kz] < 0.0 {
            std::mem::swap(&mut kx, &mut ky);
        }
        let sz = 1.0 / d[kz];
        Self {
            origin,
            inv_dir: Vec3A::ONE / direction,
            neg: BVec3A::new(
                direction.x.is_sign_negative(),
                direction.y.is_sign_negative(),
                direction.z.is_sign_negative(),
            ),
            t_min,
            org: origin.extend(0.0).to_array(),
            kx,
            ky,
            kz,
            sx: d[kx] * sz,
            sy: d[ky] * sz,
            sz,
        }
    }

    /// Intersects the triangle; returns `(t, u, v)` when `t_min < t < t_max` (both
    /// exclusive). Zero-area triangles (and rays in a triangle's plane) never hit.
    #[inline(always)]
    pub fn intersect(&self, tri: &TriCorners, t_max: f32) -> Option<(f32, f32, f32)> {
        let (kx, ky, kz) = (self.kx & 3, self.ky & 3, self.kz & 3);
        let o = &self.org;
        let [a, b, c] = tri;
        let az = a[kz] - o[kz];
        let bz = b[kz] - o[kz];
        let cz = c[kz] - o[kz];
        let ax = (a[kx] - o[kx]) - self.sx * az;
        let ay = (a[ky] - o[ky]) - self.sy * az;
        let bx = (b[kx] - o[kx]) - self.sx * bz;
        let by = (b[ky] - o[ky]) - self.sy * bz;
        let cx = (c[kx] - o[kx]) - self.sx * cz;
        let cy = (c[ky] - o[ky]) - self.sy * cz;

        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        if u == 0.0 || v == 0.0 || w == 0.0 {
            return self.finish_f64([ax, ay, az, bx, by, bz, cx, cy, cz], t_max);
        }
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        let t_scaled = self.sz * (u * az + v * bz + w * cz);
        let inv_det = 1.0 / det;
        let t = t_scaled * inv_det;
        // NaN (from det == 0) fails both comparisons and so misses.
        if t > self.t_min && t < t_max {
            Some((t, v * inv_det, w * inv_det))
        } else {
            None
        }
    }

    /// The rare path where an edge function is exactly zero in f32: the sheared corners are
    /// exact inputs, so f64 products of them are exact and the signs become exact.
    #[cold]
    #[inline(never)]
    fn finish_f64(&self, s: [f32; 9], t_max: f32) -> Option<(f32, f32, f32)> {
        let [ax, ay, az, bx, by, bz, cx, cy, cz] = s.map(f64::from);
        let u = cx * by - cy * bx;
        let v = ax * cy - ay * cx;
        let w = bx * ay - by * ax;
        if (u < 0.0 || v < 0.0 || w < 0.0) && (u > 0.0 || v > 0.0 || w > 0.0) {
            return None;
        }
        let det = u + v + w;
        if det == 0.0 {
            return None;
        }
        let t = (f64::from(self.sz) * (u * az + v * bz + w * cz) / det) as f32;
        if t > self.t_min && t < t_max {
            Some((t, (v / det) as f32, (w / det) as f32))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn ray(o: Vec3, d: Vec3) -> RaySpace {
        RaySpace::new(o.into(), d.into(), 0.0)
    }

    #[test]
    fn exact_t_and_barycentrics_for_all_dominant_axes() {
        let tri = corners(Vec3::ZERO, Vec3::X, Vec3::Y);
        // Hitting (0.25, 0.5, 0) from z = 2 straight down: t = 2, u = 0.25 (weight of X),
        // v = 0.5 (weight of Y).
        let (t, u, v) = ray(Vec3::new(0.25, 0.5, 2.0), Vec3::NEG_Z)
            .intersect(&tri, f32::INFINITY)
            .unwrap();
        assert_eq!((t, u, v), (2.0, 0.25, 0.5));
        // The same point from below (double-sided) and with a scaled direction: t halves.
        let (t, u, v) = ray(Vec3::new(0.25, 0.5, -2.0), Vec3::Z * 2.0)
            .intersect(&tri, f32::INFINITY)
            .unwrap();
        assert_eq!((t, u, v), (1.0, 0.25, 0.5));
        // A triangle in the x = 1 plane hit along x, so the shear's z is the x axis.
        let tri = corners(Vec3::X, Vec3::new(1.0, 1.0, 0.0), Vec3::new(1.0, 0.0, 1.0));
        let (t, u, v) = ray(Vec3::new(4.0, 0.125, 0.5), Vec3::NEG_X)
            .intersect(&tri, f32::INFINITY)
            .unwrap();
        assert_eq!((t, u, v), (3.0, 0.125, 0.5));
    }

    #[test]
    fn interval_is_open_at_both_ends() {
        let tri = corners(Vec3::ZERO, Vec3::X, Vec3::Y);
        let r = RaySpace::new(Vec3A::new(0.2, 0.2, 1.0), Vec3A::NEG_Z, 1.0);
        assert!(r.intersect(&tri, 2.0).is_none(), "t == t_min must miss");
        let r = RaySpace::new(Vec3A::new(0.2, 0.2, 1.0), Vec3A::NEG_Z, 0.5);
        assert!(r.intersect(&tri, 1.0).is_none(), "t == t_max must miss");
        assert!(r.intersect(&tri, 1.0001).is_some());
    }

    #[test]
    fn degenerate_triangles_and_coplanar_rays_miss() {
        let line = corners(Vec3::ZERO, Vec3::X, Vec3::X * 2.0);
        let point = corners(Vec3::ONE, Vec3::ONE, Vec3::ONE);
        for d in [Vec3::NEG_Z, Vec3::new(0.3, -0.2, -1.0), Vec3::NEG_Y] {
            let r = ray(Vec3::new(1.0, 0.0, 1.0) - d, d);
            assert!(r.intersect(&line, f32::INFINITY).is_none());
            assert!(r.intersect(&point, f32::INFINITY).is_none());
        }
        let tri = corners(Vec3::ZERO, Vec3::X, Vec3::Y);
        assert!(
            ray(Vec3::new(-1.0, 0.2, 0.0), Vec3::X)
                .intersect(&tri, 9.0)
                .is_none()
        );
    }
}
