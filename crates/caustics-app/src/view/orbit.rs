//! The viewer's camera: an orbit around a target point, y up, that a mouse drags, a wheel
//! dollies and the keyboard flies. It converts to and from the scene's [`Camera`] (position,
//! look-at, vertical field of view) exactly enough that a camera handed in and read back
//! without a move renders the same image.

use caustics_core::scene::Camera;
use glam::Vec3;

/// Highest elevation above or below the horizon, in radians: the view direction must never
/// be along y (the renderer's up vector).
const MAX_PITCH: f32 = 89.0 * std::f32::consts::PI / 180.0;

/// Nearest the camera comes to its target, in metres.
const MIN_DISTANCE: f32 = 0.05;

/// An orbit camera: the eye at `distance` from `target`, seen from azimuth `yaw` (radians
/// about +y, 0 looking down -z) and elevation `pitch` (radians, positive above the target).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    pub target: Vec3,
    pub distance: f32,
    pub yaw: f32,
    pub pitch: f32,
    pub fov_y_deg: f32,
}

impl OrbitCamera {
    /// The orbit that sees what `camera` sees: its look-at as the target.
    pub fn from_camera(camera: &Camera) -> Self {
        let offset = camera.position - camera.look_at;
        let distance = offset.length().max(MIN_DISTANCE);
        let d = offset / distance;
        Self {
            target: camera.look_at,
            distance,
            yaw: d.x.atan2(d.z),
            pitch: d.y.clamp(-1.0, 1.0).asin().clamp(-MAX_PITCH, MAX_PITCH),
            fov_y_deg: camera.fov_y_deg,
        }
    }

    /// Unit vector from the target to the eye.
    fn back(&self) -> Vec3 {
        let (sy, cy) = self.yaw.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        Vec3::new(sy * cp, sp, cy * cp)
    }

    /// The scene camera of this orbit.
    pub fn camera(&self) -> Camera {
        Camera {
            position: self.target + self.distance * self.back(),
            look_at: self.target,
            fov_y_deg: self.fov_y_deg,
        }
    }

    /// Turns the eye about the target: `dx`, `dy` in radians of azimuth and elevation
    /// (a drag to the right turns the view to the left, as a turntable).
    pub fn orbit(&mut self, dx: f32, dy: f32) {
        self.yaw -= dx;
        self.pitch = (self.pitch + dy).clamp(-MAX_PITCH, MAX_PITCH);
    }

    /// Moves the eye towards the target (`steps` > 0) or away, 10 % of the distance a step.
    pub fn dolly(&mut self, steps: f32) {
        self.distance = (self.distance * 0.9f32.powf(steps)).max(MIN_DISTANCE);
    }

    /// Moves target and eye together: `forward` along the view projected on the ground,
    /// `right` across it, `up` along y, in metres.
    pub fn fly(&mut self, forward: f32, right: f32, up: f32) {
        let back = self.back();
        let ground = Vec3::new(-back.x, 0.0, -back.z).normalize_or_zero();
        let side = ground.cross(Vec3::Y);
        self.target += forward * ground + right * side + up * Vec3::Y;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: Vec3, b: Vec3, tol: f32) -> bool {
        (a - b).length() <= tol
    }

    #[test]
    fn a_camera_survives_the_round_trip() {
        let camera = Camera {
            position: Vec3::new(3.0, 4.5, 6.0),
            look_at: Vec3::new(0.0, -1.0, 0.5),
            fov_y_deg: 50.0,
        };
        let back = OrbitCamera::from_camera(&camera).camera();
        assert!(close(back.position, camera.position, 1e-5), "{back:?}");
        assert_eq!(back.look_at, camera.look_at);
        assert_eq!(back.fov_y_deg, camera.fov_y_deg);
    }

    #[test]
    fn orbiting_keeps_the_distance_and_the_target() {
        let mut orbit = OrbitCamera::from_camera(&Camera {
            position: Vec3::new(0.0, 2.0, 5.0),
            look_at: Vec3::ZERO,
            fov_y_deg: 45.0,
        });
        let before = orbit.camera();
        orbit.orbit(0.7, -0.3);
        let after = orbit.camera();
        assert_eq!(after.look_at, before.look_at);
        let (r0, r1) = (before.position.length(), after.position.length());
        assert!((r0 - r1).abs() < 1e-5, "{r0} then {r1}");
        assert!(!close(before.position, after.position, 0.5));
        // A quarter turn of azimuth from +z puts the eye on -x (turntable to the left).
        let mut quarter = OrbitCamera::from_camera(&before);
        quarter.orbit(std::f32::consts::FRAC_PI_2, 0.0);
        let p = quarter.camera().position;
        assert!(p.x < -4.0 && p.z.abs() < 1e-4, "{p}");
    }

    #[test]
    fn elevation_stops_short_of_the_poles() {
        let mut orbit = OrbitCamera::from_camera(&Camera {
            position: Vec3::new(0.0, 0.0, 5.0),
            look_at: Vec3::ZERO,
            fov_y_deg: 45.0,
        });
        orbit.orbit(0.0, 10.0);
        assert_eq!(orbit.pitch, MAX_PITCH);
        let c = orbit.camera();
        let d = (c.look_at - c.position).normalize();
        assert!(d.y > -1.0 && d.cross(Vec3::Y).length() > 0.01, "{d}");
        orbit.orbit(0.0, -20.0);
        assert_eq!(orbit.pitch, -MAX_PITCH);
        // Straight down is clamped when read from a camera too.
        let top = OrbitCamera::from_camera(&Camera {
            position: Vec3::new(0.0, 5.0, 0.0),
            look_at: Vec3::ZERO,
            fov_y_deg: 45.0,
        });
        assert_eq!(top.pitch, MAX_PITCH);
    }

    #[test]
    fn dolly_and_fly_move_as_asked() {
        let mut orbit = OrbitCamera::from_camera(&Camera {
            position: Vec3::new(0.0, 0.0, 10.0),
            look_at: Vec3::ZERO,
            fov_y_deg: 45.0,
        });
        orbit.dolly(1.0);
        assert!((orbit.distance - 9.0).abs() < 1e-5);
        orbit.dolly(-1.0);
        assert!((orbit.distance - 10.0).abs() < 1e-4);
        orbit.dolly(1000.0);
        assert_eq!(orbit.distance, MIN_DISTANCE);
        // Looking down -z: forward is -z, right is +x.
        orbit.fly(2.0, 1.0, 0.5);
        assert!(
            close(orbit.target, Vec3::new(1.0, 0.5, -2.0), 1e-5),
            "{}",
            orbit.target
        );
    }
}
