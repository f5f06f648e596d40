//! One frame of a scene, ready to trace: the water surface generated at the frame time, the
//! animated objects placed, one CPU BVH over both, and the queries every estimator shares
//! (which instance is water, whether a point is under water, how much of a segment runs
//! through the medium, how the light reaches a point).

use std::sync::Arc;

use caustics_core::medium::Medium;
use caustics_core::optics::{Refraction, fresnel_dielectric, reflect, refract};
use caustics_core::scene::{Environment, Light, Scene};
use caustics_core::water;
use caustics_trace::{CpuScene, Hit, InstanceDesc, Ray, object_instances};
use glam::{Affine3A, Vec2, Vec3};

/// Ray mask bit of the water surface instance.
pub const MASK_WATER: u32 = 1;
/// Ray mask bit of every scene object.
pub const MASK_OBJECTS: u32 = 2;
/// Both.
pub const MASK_ALL: u32 = MASK_WATER | MASK_OBJECTS;

/// Ray offsets in metres that keep secondary rays off the surface they start on.
pub const EPSILON: f32 = 1e-4;

/// The outcome of meeting the water surface.
#[derive(Clone, Copy, Debug)]
pub struct Interface {
    /// Mirror direction.
    pub reflected: Vec3,
    /// Fresnel reflectance (1 under total internal reflection).
    pub reflectance: f32,
    /// Refracted direction; `None` under total internal reflection.
    pub refracted: Option<Vec3>,
    /// n_i / n_t: IOR on the incoming side over the IOR on the far side.
    pub eta: f32,
}

/// The eight corners of the box `[lo, hi]`.
pub fn box_corners(lo: Vec3, hi: Vec3) -> [Vec3; 8] {
    std::array::from_fn(|i| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    })
}

/// A frame of the scene in world space.
pub struct FrameScene {
    pub bvh: CpuScene,
    /// Albedo per BVH instance (unused for the water instance 0).
    pub albedo: Vec<Vec3>,
    pub light: Light,
    pub medium: Medium,
    pub environment: Environment,
    /// Per-channel IOR of the water.
    pub ior: Vec3,
    /// The water rectangle in xz: min and max corners.
    pub water_min: Vec2,
    pub water_max: Vec2,
    /// World bounds of the water surface (all vertices).
    pub water_bounds: (Vec3, Vec3),
    /// World bounds of everything.
    pub scene_bounds: (Vec3, Vec3),
}

/// Instance 0 is always the water surface.
pub const WATER_INSTANCE: u32 = 0;

impl FrameScene {
    /// Builds the frame at `time` seconds.
    pub fn build(scene: &Scene, time: f32) -> Self {
        let grid = water::generate(&scene.water, time);
        let water_mesh = Arc::new(grid.to_mesh("water surface"));
        let water_bounds = water_mesh.bounds();
        let mut instances = vec![InstanceDesc {
            mesh: water_mesh,
            transform: Affine3A::IDENTITY,
            mask: MASK_WATER,
        }];
        let mut albedo = vec![Vec3::ZERO];
        albedo.extend(
            scene
                .objects
                .iter()
                .flat_map(|o| o.parts.iter().map(|p| p.albedo)),
        );
        let mut scene_bounds = water_bounds;
        for inst in object_instances(scene, time, MASK_OBJECTS) {
            let (lo, hi) = inst.mesh.bounds();
            for c in box_corners(lo, hi) {
                let w = inst.transform.transform_point3(c);
                scene_bounds.0 = scene_bounds.0.min(w);
                scene_bounds.1 = scene_bounds.1.max(w);
            }
            instances.push(inst);
        }
        let half = scene.water.size * 0.5;
        Self {
            bvh: CpuScene::new(instances),
            albedo,
            light: scene.light,
            medium: scene.medium,
            environment: scene.environment,
            ior: scene.water.ior,
            water_min: scene.water.center - half,
            water_max: scene.water.center + half,
            water_bounds,
            scene_bounds,
        }
    }

    pub fn closest(&self, origin: Vec3, direction: Vec3, t_max: f32, mask: u32) -> Option<Hit> {
        self.bvh.closest_hit(&Ray {
            origin,
            direction,
            t_min: EPSILON,
            t_max,
            mask,
        })
    }

    /// True when nothing blocks the open segment from `a` to `b`.
    pub fn visible(&self, a: Vec3, b: Vec3) -> bool {
        let d = b - a;
        let len = d.length();
        if len <= 2.0 * EPSILON {
            return true;
        }
        let dir = d / len;
        !self.bvh.any_hit(&Ray {
            origin: a,
            direction: dir,
            t_min: EPSILON,
            t_max: len - EPSILON,
            mask: MASK_ALL,
        })
    }

    /// True when `p` lies in the water body: inside the water rectangle and below the
    /// surface, which a ray straight up then meets from underneath. The water grid's
    /// geometric normals face up, so meeting it from below means the normal's y is positive.
    pub fn in_water(&self, p: Vec3) -> bool {
        if !self.in_rectangle(p) || p.y > self.water_bounds.1.y {
            return false;
        }
        match self.closest(p, Vec3::Y, f32::INFINITY, MASK_WATER) {
            Some(hit) => hit.geometric_normal.y > 0.0,
            None => false,
        }
    }

    fn in_rectangle(&self, p: Vec3) -> bool {
        p.x >= self.water_min.x
            && p.x <= self.water_max.x
            && p.z >= self.water_min.y
            && p.z <= self.water_max.y
    }

    /// The part `[t0, t1]` of the ray `origin + t dir`, `t` in `[0, t_end]`, inside the
    /// water rectangle's vertical slab; the caller knows the ray is below the surface there.
    pub fn water_interval(&self, origin: Vec3, dir: Vec3, t_end: f32) -> Option<(f32, f32)> {
        let mut t0 = 0.0f32;
        let mut t1 = t_end;
        for (o, d, lo, hi) in [
            (origin.x, dir.x, self.water_min.x, self.water_max.x),
            (origin.z, dir.z, self.water_min.y, self.water_max.y),
        ] {
            if d.abs() < 1e-12 {
                if o < lo || o > hi {
                    return None;
                }
            } else {
                let a = (lo - o) / d;
                let b = (hi - o) / d;
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        (t1 > t0).then_some((t0, t1))
    }

    /// Length of the ray `[0, t_end]` that runs through the medium, for a ray that starts
    /// below the water surface and meets no water surface before `t_end`.
    pub fn medium_length(&self, origin: Vec3, dir: Vec3, t_end: f32) -> f32 {
        self.water_interval(origin, dir, t_end)
            .map_or(0.0, |(a, b)| b - a)
    }

    /// True when the light itself is below the water surface (unsupported).
    pub fn light_under_water(&self) -> bool {
        match self.light {
            Light::Directional { .. } => false,
            Light::Spot { position, .. } => self.in_water(position),
        }
    }

    /// Irradiance the light delivers at `p` on a surface with unit normal `n`, ignoring
    /// occlusion, and the point the shadow ray must reach (towards the light).
    pub fn light_at(&self, p: Vec3, n: Vec3) -> (Vec3, Vec3) {
        match self.light {
            Light::Directional {
                direction,
                irradiance,
            } => {
                let reach = self.scene_radius() * 4.0;
                (
                    irradiance * n.dot(-direction).max(0.0),
                    p - direction * reach,
                )
            }
            Light::Spot {
                position,
                direction,
                cone_angle_deg,
                intensity,
            } => {
                let to_light = position - p;
                let d2 = to_light.length_squared();
                let l = to_light / d2.sqrt();
                let inside = direction.dot(-l) >= cone_angle_deg.to_radians().cos();
                let e = if inside {
                    intensity * n.dot(l).max(0.0) / d2
                } else {
                    Vec3::ZERO
                };
                (e, position)
            }
        }
    }

    /// Radius of a sphere about the scene's centre that holds everything.
    pub fn scene_radius(&self) -> f32 {
        0.5 * (self.scene_bounds.1 - self.scene_bounds.0).length() + 1.0
    }

    pub fn scene_center(&self) -> Vec3 {
        0.5 * (self.scene_bounds.0 + self.scene_bounds.1)
    }

    /// Reflection and refraction of a ray travelling along unit `dir` that meets the water
    /// surface at `hit`, from inside the water when `in_water`, for RGB channel `channel`
    /// (all channels share channel 0's IOR when `None`).
    pub fn interface(
        &self,
        hit: &Hit,
        dir: Vec3,
        in_water: bool,
        channel: Option<usize>,
    ) -> Interface {
        let ior = self.ior[channel.unwrap_or(0)];
        let (n_i, n_t) = if in_water { (ior, 1.0) } else { (1.0, ior) };
        // Shade with the smooth normal on the side the ray came from; fall back to the
        // geometric normal where interpolation tilts the normal past the ray.
        let mut n = hit.shading_normal;
        if n.dot(dir) > 0.0 {
            n = -n;
        }
        if n.dot(dir) > -1e-4 {
            n = hit.geometric_normal * -hit.geometric_normal.dot(dir).signum();
        }
        let cos_i = (-dir.dot(n)).clamp(0.0, 1.0);
        let (reflectance, refracted) = match refract(dir, n, n_i, n_t) {
            Refraction::TotalInternalReflection => (1.0, None),
            Refraction::Refracted(t) => (fresnel_dielectric(cos_i, n_i, n_t), Some(t)),
        };
        Interface {
            reflected: reflect(dir, n),
            reflectance,
            refracted,
            eta: n_i / n_t,
        }
    }

    /// True when `hit` is on the water surface.
    pub fn is_water(hit: &Hit) -> bool {
        hit.instance == WATER_INSTANCE
    }
}
