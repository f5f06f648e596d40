//! The G-buffer guide that steers the edge-avoiding filters.
//!
//! Inputs: three images of one size, written by the G-buffer pass. Output: a validated
//! [`Guide`]. A pixel whose depth is not finite or not positive is background (sky): the
//! filters pass it through unchanged and never use it as a neighbour of geometry.

use caustics_core::image::Image;
use glam::Vec3;

use crate::{DenoiseError, check_pixels, check_size};

/// Per-pixel geometry of the visible surface.
#[derive(Clone, Debug, PartialEq)]
pub struct Guide {
    /// Linear view depth in metres: distance along the camera's forward axis, > 0. Not a
    /// hardware depth-buffer value (those are non-linear); background is `f32::INFINITY`.
    pub depth: Image<f32>,
    /// Unit world-space shading normal.
    pub normal: Image<Vec3>,
    /// World-space position in metres.
    pub position: Image<Vec3>,
}

impl Guide {
    /// Checks that the three images agree in size.
    pub fn new(
        depth: Image<f32>,
        normal: Image<Vec3>,
        position: Image<Vec3>,
    ) -> Result<Self, DenoiseError> {
        let guide = Self {
            depth,
            normal,
            position,
        };
        guide.validate()?;
        Ok(guide)
    }

    /// Checks the invariants of [`Guide::new`] on a guide built field by field.
    pub fn validate(&self) -> Result<(), DenoiseError> {
        check_pixels("guide depth", &self.depth)?;
        let (w, h) = (self.width(), self.height());
        check_size("guide normal", &self.normal, "guide depth", w, h)?;
        check_size("guide position", &self.position, "guide depth", w, h)
    }

    pub fn width(&self) -> u32 {
        self.depth.width
    }

    pub fn height(&self) -> u32 {
        self.depth.height
    }

    /// True when pixel `i` (row-major index) sees geometry rather than background.
    pub fn is_geometry(&self, i: usize) -> bool {
        is_geometry_depth(self.depth.pixels[i])
    }
}

/// True for the depth of a pixel that sees geometry.
pub(crate) fn is_geometry_depth(z: f32) -> bool {
    z.is_finite() && z > 0.0
}

/// The geometric edge-stopping weight shared by blur and upsampling: 1 for identical
/// geometry, falling with relative depth difference and normal angle, and exactly 0 across
/// a depth edge (relative difference above `depth_edge`) or between back-to-back normals.
///
/// `w = exp(-|z_q - z_p| / (sigma_depth * z_p)) * max(0, n_p . n_q)^normal_power`
///
/// The depth difference is relative to `z_p` so that the same parameters suit near and far
/// surfaces, whose depth varies across a pixel in proportion to their distance.
pub(crate) fn geometry_weight(
    z_p: f32,
    n_p: Vec3,
    z_q: f32,
    n_q: Vec3,
    sigma_depth: f32,
    depth_edge: f32,
    normal_power: f32,
) -> f32 {
    let rel = (z_q - z_p).abs() / z_p;
    // A NaN difference (from a NaN depth) counts as an edge too.
    if rel.is_nan() || rel > depth_edge {
        return 0.0;
    }
    let cos = n_p.dot(n_q);
    if cos <= 0.0 {
        return 0.0;
    }
    (-rel / sigma_depth).exp() * cos.powf(normal_power)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mismatched_sizes_are_refused() {
        let err = Guide::new(
            Image::new(4, 4, 1.0),
            Image::new(4, 3, Vec3::Z),
            Image::new(4, 4, Vec3::ZERO),
        )
        .unwrap_err();
        assert!(
            err.to_string()
                .contains("guide normal is 4x3 but must be 4x4"),
            "{err}"
        );
    }

    #[test]
    fn geometry_weight_stops_at_edges() {
        let w = |zq: f32, nq: Vec3| geometry_weight(2.0, Vec3::Z, zq, nq, 0.05, 0.1, 32.0);
        assert_eq!(w(2.0, Vec3::Z), 1.0);
        assert!(w(2.1, Vec3::Z) < 1.0 && w(2.1, Vec3::Z) > 0.0);
        assert_eq!(
            w(2.3, Vec3::Z),
            0.0,
            "relative difference 0.15 > depth_edge 0.1"
        );
        assert_eq!(w(1.7, Vec3::Z), 0.0, "the edge test is symmetric in sign");
        assert_eq!(w(2.0, Vec3::X), 0.0, "perpendicular normals");
        assert_eq!(
            w(2.0, -Vec3::Z),
            0.0,
            "opposite normals, though (-1)^32 = 1"
        );
        assert_eq!(w(f32::NAN, Vec3::Z), 0.0);
        let tilted = Vec3::new(0.0, 0.6, 0.8);
        assert!((w(2.0, tilted) - 0.8f32.powf(32.0)).abs() < 1e-9);
    }
}
