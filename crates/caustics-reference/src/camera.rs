//! The pinhole camera: primary rays, projection of world points to pixels, and the solid
//! angle of a pixel, which turns a light-traced flux sample into pixel radiance.

use caustics_core::scene::Camera;
use glam::{Vec2, Vec3};

/// A pinhole camera with square pixels, y up.
#[derive(Clone, Copy, Debug)]
pub struct PinholeCamera {
    pub position: Vec3,
    forward: Vec3,
    right: Vec3,
    up: Vec3,
    /// tan(fov_y / 2).
    tan_half: f32,
    aspect: f32,
    width: u32,
    height: u32,
    /// Area of one pixel on the image plane at unit distance.
    pixel_area: f32,
}

impl PinholeCamera {
    /// `None` when the camera looks at its own position.
    pub fn new(camera: &Camera, width: u32, height: u32) -> Option<Self> {
        let forward = (camera.look_at - camera.position).try_normalize()?;
        // Looking straight up or down, world +Z stands in for the up vector.
        let world_up = if forward.y.abs() > 0.999 {
            Vec3::Z
        } else {
            Vec3::Y
        };
        let right = forward.cross(world_up).normalize();
        let up = right.cross(forward);
        let tan_half = (camera.fov_y_deg.to_radians() * 0.5).tan();
        let pixel = 2.0 * tan_half / height as f32;
        Some(Self {
            position: camera.position,
            forward,
            right,
            up,
            tan_half,
            aspect: width as f32 / height as f32,
            width,
            height,
            pixel_area: pixel * pixel,
        })
    }

    /// Unit direction through image position `p` in pixels ((0, 0) top left corner).
    pub fn ray_direction(&self, p: Vec2) -> Vec3 {
        let x = (2.0 * p.x / self.width as f32 - 1.0) * self.tan_half * self.aspect;
        let y = (1.0 - 2.0 * p.y / self.height as f32) * self.tan_half;
        (self.forward + x * self.right + y * self.up).normalize()
    }

    /// The image position (pixels) that sees world point `p`, if inside the image or within
    /// one pixel of it (the pixel filter's reach), and the solid angle of a pixel as seen
    /// along the direction to `p` (pixel area at unit distance times cos^3 of the off-axis
    /// angle).
    pub fn project(&self, p: Vec3) -> Option<(Vec2, f32)> {
        let q = self.image_position(p)?;
        let (w, h) = (self.width as f32, self.height as f32);
        if !(q.x > -1.0 && q.y > -1.0 && q.x < w + 1.0 && q.y < h + 1.0) {
            return None;
        }
        let v = p - self.position;
        let cos = v.dot(self.forward) / v.length();
        Some((q, self.pixel_area * cos * cos * cos))
    }

    /// Image-plane position of `p` in pixels, unclipped; `None` behind the camera.
    pub fn image_position(&self, p: Vec3) -> Option<Vec2> {
        let v = p - self.position;
        let z = v.dot(self.forward);
        if z <= 1e-6 {
            return None;
        }
        let x = v.dot(self.right) / z;
        let y = v.dot(self.up) / z;
        Some(Vec2::new(
            (x / (self.tan_half * self.aspect) + 1.0) * 0.5 * self.width as f32,
            (1.0 - y / self.tan_half) * 0.5 * self.height as f32,
        ))
    }

    /// The parameter range `[s0, s1]` within `[0, 1]` of the segment `a + s (b - a)` that lies
    /// inside the view frustum grown by one pixel on every side (the pixel filter's reach) and
    /// in front of a near plane at `near`, or `None`.
    pub fn clip_to_frustum(&self, a: Vec3, b: Vec3, near: f32) -> Option<(f32, f32)> {
        let (ta, tb) = (a - self.position, b - self.position);
        let sx = self.tan_half * self.aspect * (1.0 + 2.0 / self.width as f32);
        let sy = self.tan_half * (1.0 + 2.0 / self.height as f32);
        // Each plane as a linear function that is non-negative inside.
        let planes = [
            (self.forward, -near),
            (self.forward * sx - self.right, 0.0),
            (self.forward * sx + self.right, 0.0),
            (self.forward * sy - self.up, 0.0),
            (self.forward * sy + self.up, 0.0),
        ];
        let (mut s0, mut s1) = (0.0f32, 1.0f32);
        for (n, d) in planes {
            let fa = n.dot(ta) + d;
            let fb = n.dot(tb) + d;
            if fa < 0.0 && fb < 0.0 {
                return None;
            }
            if fa < 0.0 {
                s0 = s0.max(fa / (fa - fb));
            } else if fb < 0.0 {
                s1 = s1.min(fa / (fa - fb));
            }
        }
        (s1 > s0).then_some((s0, s1))
    }

    pub fn width(&self) -> u32 {
        self.width
    }

    pub fn height(&self) -> u32 {
        self.height
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> PinholeCamera {
        let c = Camera {
            position: Vec3::new(1.0, 2.0, 3.0),
            look_at: Vec3::ZERO,
            fov_y_deg: 50.0,
        };
        PinholeCamera::new(&c, 64, 48).unwrap()
    }

    #[test]
    fn projection_inverts_ray_direction() {
        let cam = camera();
        for (x, y) in [(0.5, 0.5), (10.25, 40.75), (63.5, 0.5), (32.0, 24.0)] {
            let d = cam.ray_direction(Vec2::new(x, y));
            let p = cam.image_position(cam.position + 3.7 * d).unwrap();
            assert!((p - Vec2::new(x, y)).length() < 1e-3, "{p} vs {x},{y}");
        }
    }

    #[test]
    fn frustum_clipping_keeps_exactly_the_visible_part() {
        let cam = camera();
        let a = cam.position + cam.ray_direction(Vec2::new(-40.0, 20.0)) * 2.0;
        let b = cam.position + cam.ray_direction(Vec2::new(100.0, 30.0)) * 2.0;
        let (s0, s1) = cam.clip_to_frustum(a, b, 0.01).unwrap();
        for k in 0..=200 {
            let s = k as f32 / 200.0;
            let inside = cam.project(a + (b - a) * s).is_some();
            // Both include the one-pixel margin of the pixel filter.
            let kept = s > s0 + 1e-3 && s < s1 - 1e-3;
            let dropped = s < s0 - 1e-3 || s > s1 + 1e-3;
            assert!(
                !kept || inside,
                "kept an invisible point: s = {s}, [{s0}, {s1}]"
            );
            assert!(
                !dropped || !inside,
                "dropped a visible point: s = {s}, [{s0}, {s1}]"
            );
        }
        let behind = cam.position - cam.ray_direction(Vec2::new(32.0, 24.0));
        assert!(
            cam.clip_to_frustum(behind, behind * 2.0 - cam.position, 0.01)
                .is_none()
        );
    }

    #[test]
    fn pixel_solid_angles_sum_to_the_frustum() {
        // The frustum's solid angle for a rectangle of half-sizes a, b at unit distance is
        // 4 asin(a b / sqrt((1 + a^2)(1 + b^2))).
        let cam = camera();
        let mut sum = 0.0f64;
        for y in 0..cam.height() {
            for x in 0..cam.width() {
                let d = cam.ray_direction(Vec2::new(x as f32 + 0.5, y as f32 + 0.5));
                let (_, omega) = cam.project(cam.position + d).unwrap();
                sum += omega as f64;
            }
        }
        let b = cam.tan_half as f64;
        let a = b * cam.aspect as f64;
        let exact = 4.0 * (a * b / ((1.0 + a * a) * (1.0 + b * b)).sqrt()).asin();
        assert!((sum / exact - 1.0).abs() < 1e-3, "{sum} vs {exact}");
    }
}
