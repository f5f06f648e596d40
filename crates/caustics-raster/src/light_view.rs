//! The caustics-map light view: which world ray each caustics-map texel stands for, and how
//! much light it carries.
//!
//! Inputs: the scene's [`Light`] and the water's bounds (its rectangle, plus the largest
//! vertical displacement of the surface). Output: a [`LightView`] with the `view_proj`
//! matrix the caustics-map pass rasterises the water with, the inverse mapping from texels
//! to rays, and the measure each texel's flux is computed from.
//!
//! Texel convention, shared with the shaders: a map of `n x n` texels covers normalised
//! device coordinates `[-1, 1]^2`; texel `(x, y)` (row `y` from 0) spans
//! `ndc in [2x/n - 1, 2(x+1)/n - 1] x [2y/n - 1, 2(y+1)/n - 1]` and its centre is
//! `(x + 0.5, y + 0.5)` in continuous texel coordinates. This is Vulkan's viewport mapping
//! (row 0 at NDC y = -1) with a viewport of the whole map, so rasterising with `view_proj`
//! writes exactly the texels [`LightView::world_to_texel`] names. NDC depth is in `[0, 1]`,
//! growing away from the light, for a less-than depth test. The matrix may mirror, so the
//! pass draws with culling off.
//!
//! Sun ([`Projection::Parallel`]): a parallel projection along the light direction `d` whose
//! image plane is the mean water plane `y = h`. Texel `(x, y)` is the ray along `d` through
//! the centre of cell `(x, y)` of a rectangle on that plane; the rectangle is the water's,
//! grown by `wave_height * |d_xz| / |d_y|` on each side so that crests, which project off
//! the water rectangle, stay in the map. Every texel therefore lands on the water plane
//! (none is wasted on the sky), and all texels carry equal flux:
//! `Phi = E * A_perp` with `A_perp = (W_x / n) (W_z / n) |d_y|`, the area of the cell
//! projected onto the plane perpendicular to `d` (a plane cell of area `a` tilted by
//! `theta` from the beam intercepts the flux of `a cos theta` of perpendicular area).
//!
//! Spot ([`Projection::Perspective`]): a square perspective frustum from the light's position
//! along its direction, half-angle the cone angle, so the cone's circle is inscribed in the
//! map and the corner texels lie outside it. Texel `(x, y)` carries `Phi = I * Omega(x, y)`,
//! `Omega` the exact solid angle of its square on the image plane, or nothing outside the
//! cone.

use caustics_core::scene::{Light, Water};
use glam::{Mat4, Vec2, Vec3, Vec4};

/// Why no light view could be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LightViewError {
    #[error(
        "the light direction {0} is not a unit vector pointing somewhere; give a non-zero direction"
    )]
    BadDirection(Vec3),
    #[error(
        "the sun's direction {0} does not point down onto the water (y must be < -0.01, \
         the sun above the horizon); flip its sign or raise the sun"
    )]
    SunBelowHorizon(Vec3),
    #[error("the spot light's cone angle {0} degrees must be in (0, 89]")]
    BadConeAngle(f32),
    #[error("the water's bounds {min}..{max} are not finite or not ordered")]
    BadBounds { min: Vec3, max: Vec3 },
    #[error("wave height {0} must be finite and >= 0")]
    BadWaveHeight(f32),
    #[error(
        "the water lies entirely behind the spot light at {position} (facing {direction}); \
         point the light at the water"
    )]
    WaterBehindSpot { position: Vec3, direction: Vec3 },
}

/// How the light sees the water.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Projection {
    /// The sun: parallel rays along `direction` through a rectangle on the plane `y = plane_y`,
    /// `x` from `min.x` to `max.x`, `z` from `min.y` to `max.y` (texel x follows world x,
    /// texel y follows world z).
    Parallel {
        direction: Vec3,
        plane_y: f32,
        min: Vec2,
        max: Vec2,
        irradiance: Vec3,
    },
    /// A spot light: rays from `position` inside the square frustum of half-angle
    /// `half_angle` (radians) about `direction`.
    Perspective {
        position: Vec3,
        direction: Vec3,
        half_angle: f32,
        intensity: Vec3,
    },
}

/// The view of the water from the light, for a caustics map of any size.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LightView {
    /// World to clip space; NDC as described in the module docs.
    pub view_proj: Mat4,
    /// The inverse of `view_proj`.
    pub inv_view_proj: Mat4,
    pub projection: Projection,
}

/// Minimum |d_y| of the sun's direction: below it the map would stretch without bound.
const MIN_SUN_ELEVATION_SIN: f32 = 0.01;

impl LightView {
    /// The view of a water rectangle (`water.center`, `water.size`) at mean height
    /// `water.height` whose surface rises and falls at most `wave_height` metres from it.
    /// For surfaces that also move sideways (choppy FFT oceans) or meshes, use
    /// [`LightView::from_bounds`] with their true bounds.
    pub fn new(light: &Light, water: &Water, wave_height: f32) -> Result<Self, LightViewError> {
        if !(wave_height.is_finite() && wave_height >= 0.0) {
            return Err(LightViewError::BadWaveHeight(wave_height));
        }
        let half = water.size * 0.5;
        let min = Vec3::new(
            water.center.x - half.x,
            water.height - wave_height,
            water.center.y - half.y,
        );
        let max = Vec3::new(
            water.center.x + half.x,
            water.height + wave_height,
            water.center.y + half.y,
        );
        Self::from_bounds(light, min, max, water.height)
    }

    /// The view of water whose surface lies in the box `min..max`, with its mean plane at
    /// `y = plane_y` (the sun's image plane; ignored for a spot light).
    pub fn from_bounds(
        light: &Light,
        min: Vec3,
        max: Vec3,
        plane_y: f32,
    ) -> Result<Self, LightViewError> {
        if !(min.is_finite() && max.is_finite() && min.cmple(max).all() && plane_y.is_finite()) {
            return Err(LightViewError::BadBounds { min, max });
        }
        match *light {
            Light::Directional {
                direction,
                irradiance,
            } => sun_view(direction, irradiance, min, max, plane_y),
            Light::Spot {
                position,
                direction,
                cone_angle_deg,
                intensity,
            } => spot_view(position, direction, cone_angle_deg, intensity, min, max),
        }
    }

    /// The continuous texel coordinates of world point `p` in an `n x n` map (texel `(x, y)`
    /// covers `[x, x+1) x [y, y+1)`), or `None` for a point in the spot light's back half-space.
    pub fn world_to_texel(&self, p: Vec3, map_size: u32) -> Option<Vec2> {
        let ndc = self.world_to_ndc(p)?;
        Some((ndc.truncate() + 1.0) * (0.5 * map_size as f32))
    }

    /// `p` in normalised device coordinates (x, y in [-1, 1] over the map, z the depth), or
    /// `None` behind the spot light.
    pub fn world_to_ndc(&self, p: Vec3) -> Option<Vec3> {
        let clip = self.view_proj * p.extend(1.0);
        (clip.w > 0.0).then(|| clip.truncate() / clip.w)
    }

    /// The ray texel `(x, y)`'s centre stands for, as `(origin, unit direction)`. For the
    /// sun the origin is on the near plane of the water's box (the ray reaches the water
    /// going forward); for a spot it is the light's position.
    pub fn texel_to_ray(&self, x: u32, y: u32, map_size: u32) -> (Vec3, Vec3) {
        let ndc = texel_centre_ndc(x, y, map_size);
        match self.projection {
            Projection::Parallel { direction, .. } => {
                let origin = self.inv_view_proj.project_point3(ndc.extend(0.0));
                (origin, direction)
            }
            Projection::Perspective { position, .. } => {
                let far = self.inv_view_proj.project_point3(ndc.extend(1.0));
                (position, (far - position).normalize())
            }
        }
    }

    /// The sun only: the area (m^2) of one texel on the plane perpendicular to the light, so
    /// that the texel carries flux `irradiance * area`. `None` for a spot light.
    pub fn texel_area_perpendicular(&self, map_size: u32) -> Option<f32> {
        match self.projection {
            Projection::Parallel {
                direction,
                min,
                max,
                ..
            } => {
                let cell = (max - min) / map_size as f32;
                Some(cell.x * cell.y * direction.y.abs())
            }
            Projection::Perspective { .. } => None,
        }
    }

    /// About how wide (m) one texel of a `map_size` map is on the horizontal plane at
    /// height `plane_y`: for the sun the square root of its cell's area, for a spot the
    /// texel's width at the plane's distance below or above the light. A scale for the
    /// caustics' photon spacing, not an exact footprint (which the waves change).
    pub fn texel_side(&self, map_size: u32, plane_y: f32) -> f32 {
        let n = map_size.max(1) as f32;
        match self.projection {
            Projection::Parallel { min, max, .. } => {
                let cell = (max - min) / n;
                (cell.x * cell.y).abs().sqrt()
            }
            Projection::Perspective {
                position,
                half_angle,
                ..
            } => 2.0 * half_angle.tan() * (position.y - plane_y).abs() / n,
        }
    }

    /// The spot light only: the exact solid angle (sr) texel `(x, y)` subtends at the light,
    /// whether or not it lies inside the cone. `None` for the sun.
    pub fn texel_solid_angle(&self, x: u32, y: u32, map_size: u32) -> Option<f32> {
        let Projection::Perspective { half_angle, .. } = self.projection else {
            return None;
        };
        // On the image plane at distance 1 the map spans [-t, t]^2 with t = tan(half_angle).
        let t = (half_angle as f64).tan();
        let n = map_size as f64;
        let edge = |i: u32| (2.0 * i as f64 / n - 1.0) * t;
        let (a0, a1, b0, b1) = (edge(x), edge(x + 1), edge(y), edge(y + 1));
        let omega = rect_solid_angle(a1, b1) - rect_solid_angle(a0, b1) - rect_solid_angle(a1, b0)
            + rect_solid_angle(a0, b0);
        Some(omega as f32)
    }

    /// The spot light only: whether texel `(x, y)`'s centre ray lies inside the cone; always
    /// true for the sun.
    pub fn texel_in_cone(&self, x: u32, y: u32, map_size: u32) -> bool {
        match self.projection {
            Projection::Parallel { .. } => true,
            Projection::Perspective {
                direction,
                half_angle,
                ..
            } => {
                let (_, dir) = self.texel_to_ray(x, y, map_size);
                dir.dot(direction) >= half_angle.cos()
            }
        }
    }

    /// The flux (W per channel) texel `(x, y)` carries before any Fresnel factor or
    /// extinction: `E * A_perp` for the sun, `I * Omega` inside a spot's cone, 0 outside it.
    pub fn texel_flux(&self, x: u32, y: u32, map_size: u32) -> Vec3 {
        match self.projection {
            Projection::Parallel { irradiance, .. } => {
                irradiance * self.texel_area_perpendicular(map_size).unwrap_or(0.0)
            }
            Projection::Perspective { intensity, .. } => {
                if self.texel_in_cone(x, y, map_size) {
                    intensity * self.texel_solid_angle(x, y, map_size).unwrap_or(0.0)
                } else {
                    Vec3::ZERO
                }
            }
        }
    }
}

/// NDC of the centre of texel `(x, y)` of an `n x n` map.
fn texel_centre_ndc(x: u32, y: u32, map_size: u32) -> Vec2 {
    (Vec2::new(x as f32, y as f32) + 0.5) * (2.0 / map_size as f32) - 1.0
}

/// Solid angle of the rectangle `[0, a] x [0, b]` on the plane at distance 1 from the eye
/// (signed with `a` and `b`): `atan(a b / sqrt(1 + a^2 + b^2))`. Differences of it give any
/// axis-aligned rectangle's solid angle exactly.
fn rect_solid_angle(a: f64, b: f64) -> f64 {
    (a * b / (1.0 + a * a + b * b).sqrt()).atan()
}

fn unit_direction(direction: Vec3) -> Result<Vec3, LightViewError> {
    let d = direction.normalize_or_zero();
    if d == Vec3::ZERO || !d.is_finite() {
        return Err(LightViewError::BadDirection(direction));
    }
    Ok(d)
}

/// The eight corners of the box `min..max`.
fn corners(min: Vec3, max: Vec3) -> [Vec3; 8] {
    std::array::from_fn(|i| {
        Vec3::new(
            if i & 1 == 0 { min.x } else { max.x },
            if i & 2 == 0 { min.y } else { max.y },
            if i & 4 == 0 { min.z } else { max.z },
        )
    })
}

fn sun_view(
    direction: Vec3,
    irradiance: Vec3,
    min: Vec3,
    max: Vec3,
    plane_y: f32,
) -> Result<LightView, LightViewError> {
    let d = unit_direction(direction)?;
    if d.y > -MIN_SUN_ELEVATION_SIN {
        return Err(LightViewError::SunBelowHorizon(direction));
    }
    // Moving point p along d to the plane y = plane_y gives
    // q = p + (plane_y - p.y) / d.y * d, an affine map; its xz span over the box corners is
    // the fitted rectangle, and p . d (distance along the light) is the depth.
    let shear = Vec2::new(d.x, d.z) / d.y;
    let project = |p: Vec3| Vec2::new(p.x, p.z) + (plane_y - p.y) * shear;
    let depth_of = |p: Vec3| p.dot(d);
    let (mut lo, mut hi) = (Vec2::splat(f32::INFINITY), Vec2::splat(f32::NEG_INFINITY));
    let (mut near, mut far) = (f32::INFINITY, f32::NEG_INFINITY);
    for c in corners(min, max) {
        lo = lo.min(project(c));
        hi = hi.max(project(c));
        near = near.min(depth_of(c));
        far = far.max(depth_of(c));
    }
    // A flat, degenerate box would make the depth range empty; give it some thickness so
    // the matrix stays invertible.
    let pad = 1e-3 * (far - near).max(1.0);
    let (near, far) = (near - pad, far + pad);
    // A water rectangle of zero extent is rejected by the scene model; guard anyway.
    let span = (hi - lo).max(Vec2::splat(1e-6));
    let hi = lo + span;

    // ndc.x = 2 (q.x - lo.x) / span.x - 1 with q.x = p.x + (plane_y - p.y) shear.x, likewise
    // ndc.y from q.z; ndc.z = (p . d - near) / (far - near). Rows of the affine map:
    let sx = 2.0 / span.x;
    let sy = 2.0 / span.y;
    let sz = 1.0 / (far - near);
    let row_x = Vec4::new(
        sx,
        -sx * shear.x,
        0.0,
        sx * (plane_y * shear.x - lo.x) - 1.0,
    );
    let row_y = Vec4::new(
        0.0,
        -sy * shear.y,
        sy,
        sy * (plane_y * shear.y - lo.y) - 1.0,
    );
    let row_z = Vec4::new(sz * d.x, sz * d.y, sz * d.z, -sz * near);
    let view_proj = Mat4::from_cols_array_2d(&[
        row_x.into(),
        row_y.into(),
        row_z.into(),
        [0.0, 0.0, 0.0, 1.0],
    ])
    .transpose();
    Ok(LightView {
        view_proj,
        inv_view_proj: view_proj.inverse(),
        projection: Projection::Parallel {
            direction: d,
            plane_y,
            min: lo,
            max: hi,
            irradiance,
        },
    })
}

fn spot_view(
    position: Vec3,
    direction: Vec3,
    cone_angle_deg: f32,
    intensity: Vec3,
    min: Vec3,
    max: Vec3,
) -> Result<LightView, LightViewError> {
    let d = unit_direction(direction)?;
    if !(cone_angle_deg > 0.0 && cone_angle_deg <= 89.0) {
        return Err(LightViewError::BadConeAngle(cone_angle_deg));
    }
    let half_angle = cone_angle_deg.to_radians();
    // Any up vector not parallel to d will do; it only fixes the map's rotation.
    let up = if d.y.abs() < 0.99 { Vec3::Y } else { Vec3::Z };
    let right = d.cross(up).normalize();
    let up = right.cross(d);
    let (mut near, mut far) = (f32::INFINITY, 0.0f32);
    for c in corners(min, max) {
        let depth = (c - position).dot(d);
        near = near.min(depth);
        far = far.max(depth);
    }
    if far <= 0.0 {
        return Err(LightViewError::WaterBehindSpot {
            position,
            direction,
        });
    }
    // The light may sit inside the water's box (a spot just above the waves); the near
    // plane then moves just in front of it, and what lies behind it cannot be lit anyway.
    let near = near.max(1e-4 * far);
    let far = far * (1.0 + 1e-3);
    // With v = p - position and depth t = v . d: clip = (f v.right, f v.up, z, t) with
    // f = 1 / tan(half_angle), and z / t running from 0 at t = near to 1 at t = far
    // (z = far (t - near) / (far - near)), the Vulkan depth range.
    let f = 1.0 / half_angle.tan();
    let k = far / (far - near);
    let row = |axis: Vec3, scale: f32, offset: f32| {
        Vec4::new(
            scale * axis.x,
            scale * axis.y,
            scale * axis.z,
            offset - scale * axis.dot(position),
        )
    };
    let view_proj = Mat4::from_cols(
        row(right, f, 0.0),
        row(up, f, 0.0),
        row(d, k, -k * near),
        row(d, 1.0, 0.0),
    )
    .transpose();
    Ok(LightView {
        view_proj,
        inv_view_proj: view_proj.inverse(),
        projection: Projection::Perspective {
            position,
            direction: d,
            half_angle,
            intensity,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use caustics_core::scene::SurfaceKind;

    fn water(center: Vec2, size: Vec2, height: f32) -> Water {
        Water {
            ripples: Vec::new(),
            height,
            center,
            size,
            resolution: 16,
            ior: Vec3::splat(1.33),
            surface: SurfaceKind::Flat,
            time: 0.0,
        }
    }

    fn sun(direction: Vec3) -> Light {
        Light::Directional {
            direction: direction.normalize(),
            irradiance: Vec3::new(1.0, 2.0, 3.0),
        }
    }

    fn spot(cone_deg: f32) -> Light {
        Light::Spot {
            position: Vec3::new(0.5, 6.0, -0.3),
            direction: Vec3::new(0.1, -1.0, 0.05).normalize(),
            cone_angle_deg: cone_deg,
            intensity: Vec3::splat(100.0),
        }
    }

    #[test]
    fn sun_texels_tile_the_projected_water_exactly() {
        // A flat water rectangle under an oblique sun: the n^2 texels' perpendicular areas
        // add up to the rectangle's area times cos(theta), the area it presents to the beam.
        let w = water(Vec2::new(1.0, -2.0), Vec2::new(4.0, 3.0), 0.5);
        let d = Vec3::new(0.4, -1.0, 0.7).normalize();
        let view = LightView::new(&sun(d), &w, 0.0).unwrap();
        let n = 64;
        let area = view.texel_area_perpendicular(n).unwrap() as f64;
        let total = area * (n * n) as f64;
        let projected = 4.0 * 3.0 * (d.y.abs() as f64);
        assert!(
            (total / projected - 1.0).abs() < 1e-5,
            "{total} vs {projected}"
        );

        // And the map's corners are the water's corners: no texel is wasted.
        let corner = view.world_to_texel(Vec3::new(-1.0, 0.5, -3.5), n).unwrap();
        assert!(corner.abs_diff_eq(Vec2::ZERO, 1e-3), "{corner}");
        let corner = view.world_to_texel(Vec3::new(3.0, 0.5, -0.5), n).unwrap();
        assert!(corner.abs_diff_eq(Vec2::splat(n as f32), 1e-3), "{corner}");
    }

    #[test]
    fn sun_map_covers_wave_crests_and_troughs() {
        let w = water(Vec2::ZERO, Vec2::new(2.0, 2.0), 0.0);
        let d = Vec3::new(1.0, -1.0, 0.0).normalize();
        let view = LightView::new(&sun(d), &w, 0.25).unwrap();
        let n = 128;
        // Every point of the water's box lands inside the map and inside the depth range.
        for c in corners(Vec3::new(-1.0, -0.25, -1.0), Vec3::new(1.0, 0.25, 1.0)) {
            let ndc = view.world_to_ndc(c).unwrap();
            assert!(
                ndc.abs().max_element() <= 1.0 + 1e-5 && ndc.z >= 0.0,
                "{c} -> {ndc}"
            );
        }
        // The map grew by 0.25 * |d_x / d_y| = 0.25 m on each side in x only.
        let Projection::Parallel { min, max, .. } = view.projection else {
            unreachable!()
        };
        assert!(
            min.abs_diff_eq(Vec2::new(-1.25, -1.0), 1e-5)
                && max.abs_diff_eq(Vec2::new(1.25, 1.0), 1e-5)
        );
        assert!(view.texel_flux(3, 4, n).abs_diff_eq(
            Vec3::new(1.0, 2.0, 3.0) * view.texel_area_perpendicular(n).unwrap(),
            1e-12
        ));
    }

    #[test]
    fn sun_depth_grows_away_from_the_light() {
        let w = water(Vec2::ZERO, Vec2::new(2.0, 2.0), 0.0);
        let view = LightView::new(&sun(Vec3::new(0.2, -1.0, 0.1)), &w, 0.5).unwrap();
        let high = view.world_to_ndc(Vec3::new(0.0, 0.4, 0.0)).unwrap();
        let low = view.world_to_ndc(Vec3::new(0.0, -0.4, 0.0)).unwrap();
        assert!(
            high.z < low.z,
            "the crest is nearer the sun: {high} vs {low}"
        );
    }

    fn round_trip(view: &LightView, n: u32) {
        for (x, y) in [
            (0, 0),
            (n - 1, 0),
            (3, n - 2),
            (n / 2, n / 3),
            (n - 1, n - 1),
        ] {
            let (origin, dir) = view.texel_to_ray(x, y, n);
            assert!((dir.length() - 1.0).abs() < 1e-5);
            for s in [0.5f32, 2.0, 5.0] {
                let t = view.world_to_texel(origin + s * dir, n).unwrap();
                let want = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
                assert!(
                    t.abs_diff_eq(want, 2e-3),
                    "texel ({x}, {y}) at s = {s}: {t}"
                );
            }
        }
    }

    #[test]
    fn sun_texel_ray_round_trip() {
        let w = water(Vec2::new(1.0, -2.0), Vec2::new(4.0, 3.0), 0.5);
        let d = Vec3::new(0.4, -1.0, 0.7).normalize();
        let view = LightView::new(&sun(d), &w, 0.3).unwrap();
        round_trip(&view, 256);
        // The ray starts above the water box and travels with the light.
        let (origin, dir) = view.texel_to_ray(10, 20, 256);
        assert!(dir.abs_diff_eq(d, 1e-6));
        assert!(
            view.world_to_ndc(origin).unwrap().z.abs() < 1e-4,
            "origin on the near plane"
        );
    }

    #[test]
    fn spot_texel_ray_round_trip() {
        let w = water(Vec2::ZERO, Vec2::new(6.0, 6.0), 0.0);
        let view = LightView::new(&spot(30.0), &w, 0.2).unwrap();
        round_trip(&view, 256);
        // The centre texel looks along the light's axis.
        let (_, dir) = view.texel_to_ray(128, 128, 257);
        let Light::Spot { direction, .. } = spot(30.0) else {
            unreachable!()
        };
        assert!(dir.abs_diff_eq(direction.normalize(), 1e-5));
        assert_eq!(
            view.world_to_texel(Vec3::new(0.5, 7.0, -0.3), 256),
            None,
            "behind the light"
        );
    }

    #[test]
    fn spot_solid_angles_sum_to_the_cone() {
        for cone_deg in [20.0f32, 45.0, 70.0] {
            let view = LightView::new(
                &spot(cone_deg),
                &water(Vec2::ZERO, Vec2::new(6.0, 6.0), 0.0),
                0.0,
            )
            .unwrap();
            let n = 256;
            let (mut in_cone, mut all) = (0f64, 0f64);
            for y in 0..n {
                for x in 0..n {
                    let omega = view.texel_solid_angle(x, y, n).unwrap() as f64;
                    all += omega;
                    if view.texel_in_cone(x, y, n) {
                        in_cone += omega;
                    }
                }
            }
            let a = (cone_deg as f64).to_radians();
            let cone = std::f64::consts::TAU * (1.0 - a.cos());
            assert!(
                (in_cone / cone - 1.0).abs() < 0.01,
                "{cone_deg} deg: {in_cone} vs {cone}"
            );
            // The whole square frustum of half-angle a subtends 4 asin(sin^2 a) exactly.
            let square = 4.0 * (a.sin() * a.sin()).asin();
            assert!(
                (all / square - 1.0).abs() < 1e-4,
                "{cone_deg} deg: {all} vs {square}"
            );
        }
    }

    #[test]
    fn spot_flux_is_intensity_times_solid_angle_inside_the_cone_only() {
        let view = LightView::new(
            &spot(30.0),
            &water(Vec2::ZERO, Vec2::new(6.0, 6.0), 0.0),
            0.0,
        )
        .unwrap();
        let n = 64;
        let omega = view.texel_solid_angle(32, 32, n).unwrap();
        assert!(
            view.texel_flux(32, 32, n)
                .abs_diff_eq(Vec3::splat(100.0 * omega), 1e-9)
        );
        assert_eq!(
            view.texel_flux(0, 0, n),
            Vec3::ZERO,
            "the map's corner is outside the cone"
        );
        // Texels further off-axis subtend less: the cos^3 falloff of a flat image plane.
        assert!(view.texel_solid_angle(60, 32, n).unwrap() < omega);
    }

    #[test]
    fn bad_lights_are_errors() {
        let w = water(Vec2::ZERO, Vec2::new(2.0, 2.0), 0.0);
        assert!(matches!(
            LightView::new(&sun(Vec3::new(0.0, 1.0, 0.0)), &w, 0.0),
            Err(LightViewError::SunBelowHorizon(_))
        ));
        let zero = Light::Directional {
            direction: Vec3::ZERO,
            irradiance: Vec3::ONE,
        };
        assert!(matches!(
            LightView::new(&zero, &w, 0.0),
            Err(LightViewError::BadDirection(_))
        ));
        assert!(matches!(
            LightView::new(&spot(95.0), &w, 0.0),
            Err(LightViewError::BadConeAngle(_))
        ));
        assert!(matches!(
            LightView::new(&sun(-Vec3::Y), &w, -1.0),
            Err(LightViewError::BadWaveHeight(_))
        ));
        let up = Light::Spot {
            position: Vec3::new(0.0, 5.0, 0.0),
            direction: Vec3::Y,
            cone_angle_deg: 30.0,
            intensity: Vec3::ONE,
        };
        let err = LightView::new(&up, &w, 0.0).unwrap_err();
        assert!(err.to_string().contains("behind the spot light"), "{err}");
        // A sun straight overhead has no sideways shear and still works.
        let view = LightView::new(&sun(-Vec3::Y), &w, 0.1).unwrap();
        round_trip(&view, 32);
    }
}
