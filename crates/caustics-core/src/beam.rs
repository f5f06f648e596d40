//! Beam geometry: compression ratio, tessellation-factor policy and triangular beam hulls.
//!
//! A beam is the volume swept by the light refracted through one water triangle: its top is
//! the water triangle (from the caustics map), its bottom the triangle formed by the hit
//! points of the three refracted rays (from the refracted caustics map). Vertex `i` of the top
//! and vertex `i` of the bottom lie on the same ray.
//!
//! Inputs: triangles as `[Vec3; 3]` in world space and the unit light propagation direction.
//! Outputs: areas, the compression ratio `r` (irradiance gain of the beam), a tessellation
//! factor and cull decision per water triangle (steps 1 and 4 of the pipeline), the
//! 8-triangle outward-facing hull of a beam (step 5, `beam.geom` and the compute beam path),
//! and its cross-sections along the rays with the fractions where they turn over, the
//! beam's foci ([`BeamSections`]).

use glam::Vec3;

crate::gpu_consts! {
    /// The compression-ratio limits the shaders share (`optics.glsl`).
    pub const COMPRESSION_LIMITS = [
        /// The largest compression ratio reported, reached at a focus (a refracted triangle
        /// of zero area) where the ideal geometric ratio is infinite.
        ///
        /// A real focus is finite because the sun is a disc, not a point: by conservation of
        /// etendue no passive optical system can raise irradiance above
        /// `n^2 / sin^2(theta_sun)` times the incident irradiance, where `theta_sun` = 0.2666
        /// degrees is the sun's angular radius and `n` the IOR around the receiver. In water
        /// (`n` = 1.33) that bound is about 81 700; this cap is that bound rounded down. It
        /// also keeps additive blending of beam intensities far from f32 overflow. Display
        /// clamps (the seed's `min(v, 5)`) are an artistic choice made later.
        pub const MAX_COMPRESSION: f32 = 8.0e4;
        /// Relative threshold under which a triangle counts as degenerate: its area is
        /// compared with its longest squared edge, so the test does not depend on the
        /// scene's units. f32 rounding of the cross product is about 1.2e-7 of that scale,
        /// so 1e-6 lies just above the noise.
        const DEGENERATE_RELATIVE_AREA: f32 = 1e-6;
    ];
}

/// The GLSL of [`COMPRESSION_LIMITS`], `shaders/common/generated/beam.glsl`.
pub const GLSL: crate::gpu_layout::Header = crate::gpu_layout::Header {
    name: "beam",
    doc: "The beam formulas' constants (caustics_core::beam).",
    items: &[crate::gpu_layout::Item::Consts(&COMPRESSION_LIMITS)],
};

/// The area of a triangle, `|(b - a) x (c - a)| / 2`.
pub fn triangle_area(t: [Vec3; 3]) -> f32 {
    0.5 * area_vector(t).length()
}

/// The area of the triangle's projection onto the plane perpendicular to `light_dir`:
/// `|((b - a) x (c - a)) . l| / 2`, which is its area times |cos| of the angle between its
/// normal and the light. `light_dir` should be unit; it is normalised here, and a zero
/// direction gives 0.
pub fn projected_area(t: [Vec3; 3], light_dir: Vec3) -> f32 {
    0.5 * area_vector(t).dot(light_dir.normalize_or_zero()).abs()
}

/// The compression ratio `r = projected_area(water, light_dir) / triangle_area(refracted)`.
///
/// Why the light-perpendicular area conserves flux: a directional light of irradiance `E`
/// (measured on a plane perpendicular to its direction, as the sun's is specified) sends the
/// flux `E * projected_area(water)` into the water triangle; the plain area would miss the
/// cosine of the incidence angle and over-state the light at a low sun. A fraction `T`
/// (Fresnel transmittance) enters the water, and to first order all of it stays between the
/// three refracted rays and lands on the refracted triangle. So the irradiance on the receiver
/// is `E * T * r` (times the extinction along the way); because the refracted triangle's own
/// area is used, the receiver's cosine is already included. For a spot light, pass the
/// direction from the light to the triangle and use the irradiance `I / d^2` there as `E`.
///
/// Degenerate cases: a water triangle with (relatively) zero projected area lets no light in
/// and gives 0, even if the refracted triangle is degenerate too; a degenerate refracted
/// triangle is a focus and gives [`MAX_COMPRESSION`], as does any ratio above it; non-finite
/// inputs give 0 so that broken rays never add light. The result does not depend on the
/// vertex order of either triangle.
pub fn compression_ratio(water: [Vec3; 3], refracted: [Vec3; 3], light_dir: Vec3) -> f32 {
    let finite = water.iter().chain(&refracted).all(|v| v.is_finite()) && light_dir.is_finite();
    if !finite {
        return 0.0;
    }
    let water_area = projected_area(water, light_dir);
    let water_floor = 0.5 * DEGENERATE_RELATIVE_AREA * longest_edge_squared(water);
    if !water_area.is_finite() || water_area <= water_floor {
        return 0.0;
    }
    let refracted_area = triangle_area(refracted);
    let refracted_floor = 0.5 * DEGENERATE_RELATIVE_AREA * longest_edge_squared(refracted);
    if refracted_area.is_nan() || refracted_area <= refracted_floor {
        return MAX_COMPRESSION;
    }
    (water_area / refracted_area).min(MAX_COMPRESSION)
}

/// The compression ratio of the beam whose rays leave the water corners `water[k]` along
/// `directions[k]` and land after `distances[k]` (in units of the direction's length):
/// [`compression_ratio`] of the water triangle and the landed triangle.
///
/// The landed triangle is built relative to its first corner, as
/// `(water[k] - water[0]) + ((t_k - t_0) d_k + t_0 (d_k - d_0))` with `t` the distances and
/// `d` the directions, rather than from absolute hit points. The ratio is the same (areas do
/// not depend on translation); only its precision improves, in two ways. Far from the world
/// origin (1e4) the hit points themselves are rounded to about 1e-3, while differences of
/// nearby water corners are exact. And near a focus the landed edges are tiny differences of
/// long rays: `t_k d_k - t_0 d_0` computed as written loses all but a few bits of them,
/// while `t_k - t_0` and `d_k - d_0` are exact (Sterbenz) for neighbouring rays, so every
/// rounding error stays proportional to the small quantities. This is the formula of step 1
/// (the refracted water mesh) on the CPU and in `shaders/common/optics.glsl`.
pub fn compression_ratio_of_rays(
    water: [Vec3; 3],
    directions: [Vec3; 3],
    distances: [f32; 3],
    light_dir: Vec3,
) -> f32 {
    let landed = [0, 1, 2].map(|k| {
        if k == 0 {
            Vec3::ZERO
        } else {
            let (t, t0) = (distances[k], distances[0]);
            (water[k] - water[0])
                + ((t - t0) * directions[k] + t0 * (directions[k] - directions[0]))
        }
    });
    compression_ratio(water, landed, light_dir)
}

/// True when a beam of compression ratio `ratio` is bright enough to draw: `ratio` is the
/// beam's irradiance relative to the unrefracted light (before Fresnel and extinction), so
/// `threshold` is a relative-irradiance cutoff such as 1e-3. Zero, negative and NaN ratios
/// never carry light, whatever the threshold.
pub fn carries_light(ratio: f32, threshold: f32) -> bool {
    ratio > threshold.max(0.0)
}

/// How finely each water triangle is tessellated before its beams are built (step 4).
///
/// Rule: `factor = ceil(sqrt(r / reference_ratio))`, clamped to `[1, max_factor]`. The beams
/// of a triangle are built by linear interpolation of the refracted surface between its
/// vertices; the error of piecewise-linear interpolation over an edge of length `h` is
/// `O(h^2)`, and a beam of compression `r` multiplies any error in where the light lands by
/// `r` in irradiance. Splitting each edge into `f` pieces divides the error by `f^2`, so the
/// irradiance error `r / f^2` stays bounded when `f` grows with `sqrt(r)`. Diverging beams
/// (`r <= reference_ratio`) spread their light thinly and smoothly and are not subdivided.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TessellationPolicy {
    /// The largest factor handed to the tessellator, in `[1, MAX_HARDWARE_FACTOR]`.
    pub max_factor: u32,
    /// The compression ratio up to which a triangle is not subdivided; a larger value trades
    /// caustic detail for speed. Positive and finite; anything else is treated as 1.
    pub reference_ratio: f32,
}

impl TessellationPolicy {
    /// The tessellation level every Vulkan device supports
    /// (`maxTessellationGenerationLevel` is at least 64).
    pub const MAX_HARDWARE_FACTOR: u32 = 64;

    /// The maximum factor of the seed's demo.
    pub const SEED_MAX_FACTOR: u32 = 16;

    /// A policy with the given maximum factor (clamped to `[1, MAX_HARDWARE_FACTOR]`) and a
    /// reference ratio of 1, so that exactly the converging beams are refined.
    pub fn new(max_factor: u32) -> Self {
        Self {
            max_factor: max_factor.clamp(1, Self::MAX_HARDWARE_FACTOR),
            reference_ratio: 1.0,
        }
    }

    /// The same policy with another reference ratio; values that are not positive and finite
    /// are replaced by 1.
    pub fn with_reference_ratio(self, reference_ratio: f32) -> Self {
        let reference_ratio = if reference_ratio.is_finite() && reference_ratio > 0.0 {
            reference_ratio
        } else {
            1.0
        };
        Self {
            reference_ratio,
            ..self
        }
    }

    /// The tessellation factor for a triangle of compression ratio `ratio`: monotone
    /// non-decreasing in `ratio`, in `[1, max_factor]`; NaN, zero and negative ratios give 1
    /// and an infinite ratio gives `max_factor`.
    pub fn factor(&self, ratio: f32) -> u32 {
        let cap = self.max_factor.clamp(1, Self::MAX_HARDWARE_FACTOR);
        if ratio.is_nan() || ratio <= 0.0 {
            return 1;
        }
        let reference = if self.reference_ratio.is_finite() && self.reference_ratio > 0.0 {
            self.reference_ratio
        } else {
            1.0
        };
        // ratio and reference are positive, so f is positive or +inf, never NaN.
        let f = (ratio / reference).sqrt().ceil();
        if f >= cap as f32 {
            cap
        } else {
            (f as u32).max(1)
        }
    }
}

impl Default for TessellationPolicy {
    fn default() -> Self {
        Self::new(Self::SEED_MAX_FACTOR)
    }
}

/// The closed 8-triangle hull of the beam between `top` and `bottom` (vertex `i` of each on
/// the same ray), every triangle wound counter-clockwise seen from outside, so that
/// `(b - a) x (c - a)` points outward.
///
/// Order: `[0]` top cap, `[1]` bottom cap, then for each side edge `i -> i + 1` (in the
/// oriented vertex order) its two triangles at `[2 + 2i]` and `[3 + 2i]`.
///
/// The orientation does not depend on how the inputs are wound: the hull is first built in
/// the given vertex order and its signed volume (divergence theorem) decides whether the order
/// is reversed. Side quads of a twisted beam are not planar; each is split along the diagonal
/// that makes its fold convex (the fourth vertex lies behind the plane of the first triangle),
/// so the hull of a beam whose caps are convex and whose twist is moderate (tested up to 60
/// degrees for equilateral caps) is convex. A convex hull is what the beam shaders need: a view ray
/// then enters it through exactly one front face, so in-scattering is added once. A planar
/// quad takes the diagonal from top vertex `i` to bottom vertex `i + 1`.
pub fn beam_hull(top: [Vec3; 3], bottom: [Vec3; 3]) -> [[Vec3; 3]; 8] {
    let (mut a, mut b) = (top, bottom);
    if signed_volume(&hull_in_order(a, b, |_, _, _, _| true)) < 0.0 {
        a.swap(1, 2);
        b.swap(1, 2);
    }
    hull_in_order(a, b, |ai, bi, bj, aj| {
        (bi - ai).cross(bj - ai).dot(aj - ai) <= 0.0
    })
}

/// The signed volume enclosed by a closed triangle mesh, `sum dot(a, b x c) / 6` (positive
/// for outward winding). Vertices are taken relative to their mean to keep f32 precision away
/// from the origin.
pub fn signed_volume(triangles: &[[Vec3; 3]]) -> f32 {
    let count = (triangles.len() * 3).max(1) as f32;
    let origin = triangles.iter().flatten().copied().sum::<Vec3>() / count;
    triangles
        .iter()
        .map(|[a, b, c]| (*a - origin).dot((*b - origin).cross(*c - origin)))
        .sum::<f32>()
        / 6.0
}

/// The hull for the vertex order as given (outward when `a` is counter-clockwise seen from
/// the side facing away from `b`). `diagonal_ai_bj(ai, bi, bj, aj)` picks the split of each
/// side quad `ai, bi, bj, aj`.
fn hull_in_order(
    a: [Vec3; 3],
    b: [Vec3; 3],
    diagonal_ai_bj: impl Fn(Vec3, Vec3, Vec3, Vec3) -> bool,
) -> [[Vec3; 3]; 8] {
    let mut out = [[Vec3::ZERO; 3]; 8];
    out[0] = [a[0], a[1], a[2]];
    out[1] = [b[0], b[2], b[1]];
    for i in 0..3 {
        let j = (i + 1) % 3;
        let (ai, aj, bi, bj) = (a[i], a[j], b[i], b[j]);
        if diagonal_ai_bj(ai, bi, bj, aj) {
            out[2 + 2 * i] = [ai, bi, bj];
            out[3 + 2 * i] = [ai, bj, aj];
        } else {
            out[2 + 2 * i] = [ai, bi, aj];
            out[3 + 2 * i] = [bi, bj, aj];
        }
    }
    out
}

/// The cross-sections of the beam between `top` and `bottom` (vertex `i` of each on the same
/// ray) along its rays: the triangle `top.lerp(bottom, u)` at fraction `u`, its area measured
/// perpendicular to the rays' mean direction `d` and signed, `area(u) = 0.5 (k0 + k1 u +
/// k2 u^2)`, quadratic because each corner moves linearly.
///
/// Where the signed area changes sign the beam's rays cross (a focus) and its sides fold: a
/// hull through the folded sides intersects itself and is not convex, and clipping against
/// its planes loses the light past the focus. [`BeamSections::folds`] gives those fractions.
/// The beam shaders follow the cross-section past them (`beam_radiance` in
/// `shaders/common/beams.glsl`, whose `BeamShape.k` are these coefficients) and draw such a
/// beam as a box rather than its hull (`beam.geom`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeamSections {
    /// The rays' mean direction, unit (zero when the rays cancel).
    pub direction: Vec3,
    /// `[k0, k1, k2]` of the signed area above.
    pub coefficients: [f32; 3],
}

impl BeamSections {
    pub fn of(top: [Vec3; 3], bottom: [Vec3; 3]) -> Self {
        let d = ((bottom[0] - top[0]) + (bottom[1] - top[1]) + (bottom[2] - top[2]))
            .normalize_or_zero();
        let (pa, qa) = (top[1] - top[0], top[2] - top[0]);
        let pe = (bottom[1] - top[1]) - (bottom[0] - top[0]);
        let qe = (bottom[2] - top[2]) - (bottom[0] - top[0]);
        Self {
            direction: d,
            coefficients: [
                pa.cross(qa).dot(d),
                (pa.cross(qe) + pe.cross(qa)).dot(d),
                pe.cross(qe).dot(d),
            ],
        }
    }

    /// The signed area perpendicular to [`Self::direction`] of the cross-section at `u`.
    pub fn area(&self, u: f32) -> f32 {
        let [k0, k1, k2] = self.coefficients;
        0.5 * (k0 + u * (k1 + u * k2))
    }

    /// The fractions in (0, 1) where the signed area changes sign, increasing; at most two.
    /// Terms below 1e-6 of the coefficients' sum count as zero (a beam whose corners move in
    /// parallel has an exactly linear or constant area, which f32 rounding would otherwise
    /// give spurious far roots).
    pub fn folds(&self) -> Vec<f32> {
        let [k0, k1, k2] = self.coefficients;
        let scale = k0.abs() + k1.abs() + k2.abs();
        let inside = |u: f32| u > 0.0 && u < 1.0;
        let mut roots = Vec::with_capacity(2);
        if k2.abs() > 1e-6 * scale {
            let disc = k1 * k1 - 4.0 * k2 * k0;
            if disc > 0.0 {
                // The root formula that avoids cancellation.
                let sq = disc.sqrt();
                let q = -0.5 * (k1 + if k1 >= 0.0 { sq } else { -sq });
                let r0 = q / k2;
                let r1 = if q != 0.0 { k0 / q } else { r0 };
                let (lo, hi) = (r0.min(r1), r0.max(r1));
                if inside(lo) {
                    roots.push(lo);
                }
                if inside(hi) && hi > lo {
                    roots.push(hi);
                }
            }
        } else if k1.abs() > 1e-6 * scale {
            let r = -k0 / k1;
            if inside(r) {
                roots.push(r);
            }
        }
        roots
    }
}

fn area_vector(t: [Vec3; 3]) -> Vec3 {
    (t[1] - t[0]).cross(t[2] - t[0])
}

fn longest_edge_squared(t: [Vec3; 3]) -> f32 {
    (t[1] - t[0])
        .length_squared()
        .max((t[2] - t[1]).length_squared())
        .max((t[0] - t[2]).length_squared())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optics::refract;
    use crate::rng::Pcg32;
    use glam::{Mat3, Quat};

    fn normal(t: &[Vec3; 3]) -> Vec3 {
        (t[1] - t[0]).cross(t[2] - t[0])
    }

    fn centroid(t: &[Vec3; 3]) -> Vec3 {
        (t[0] + t[1] + t[2]) / 3.0
    }

    /// Every non-degenerate triangle faces away from the centroid of the six beam vertices.
    fn assert_outward(hull: &[[Vec3; 3]; 8], top: [Vec3; 3], bottom: [Vec3; 3]) {
        let c = (centroid(&top) + centroid(&bottom)) / 2.0;
        for (k, t) in hull.iter().enumerate() {
            let n = normal(t);
            if n.length() < 1e-6 {
                continue;
            }
            assert!(
                n.dot(centroid(t) - c) > 0.0,
                "triangle {k} {t:?} faces inward (normal {n})"
            );
        }
    }

    /// No hull vertex lies in front of any triangle's plane.
    fn assert_convex(hull: &[[Vec3; 3]; 8]) {
        for (k, t) in hull.iter().enumerate() {
            let n = normal(t).normalize_or_zero();
            for v in hull.iter().flatten() {
                assert!(
                    n.dot(*v - t[0]) < 1e-4,
                    "vertex {v} in front of triangle {k}"
                );
            }
        }
    }

    fn equilateral(center: Vec3, radius: f32, angle: f32) -> [Vec3; 3] {
        std::array::from_fn(|i| {
            let a = angle + i as f32 * std::f32::consts::TAU / 3.0;
            center + radius * Vec3::new(a.cos(), a.sin(), 0.0)
        })
    }

    #[test]
    fn beam_sections_and_folds() {
        // Parallel rays: a constant cross-section, no fold.
        let top = equilateral(Vec3::ZERO, 1.0, 0.3);
        let bottom = top.map(|v| v + Vec3::new(0.2, 0.0, -4.0));
        let s = BeamSections::of(top, bottom);
        assert!(s.folds().is_empty());
        let d = s.direction;
        for u in [0.0, 0.4, 1.0] {
            let t = [0, 1, 2].map(|k| top[k].lerp(bottom[k], u));
            let want = 0.5 * area_vector(t).dot(d);
            assert!(
                (s.area(u) - want).abs() < 1e-5,
                "{u}: {} vs {want}",
                s.area(u)
            );
        }
        // Rays through the line x = 0, z = -1 (a cylindrical lens): one fold at a quarter of
        // the way. (Rays through one point would turn the cross-section by half a turn,
        // keeping its sign: a double root, which is no fold.)
        let bottom = top.map(|v| v + Vec3::new(-4.0 * v.x, 0.0, -4.0));
        let s = BeamSections::of(top, bottom);
        let folds = s.folds();
        assert_eq!(folds.len(), 1, "{folds:?}");
        assert!((folds[0] - 0.25).abs() < 1e-5, "{folds:?}");
        assert!(s.area(0.1) * s.area(0.9) < 0.0);
        for u in [0.1, 0.6, 0.9] {
            let t = [0, 1, 2].map(|k| top[k].lerp(bottom[k], u));
            let want = 0.5 * area_vector(t).dot(s.direction);
            assert!(
                (s.area(u) - want).abs() < 1e-4,
                "{u}: {} vs {want}",
                s.area(u)
            );
        }
        // An astigmatic beam focused in x at 0.3 and in y at 0.7: two folds.
        let bottom = top.map(|v| v + Vec3::new(-v.x / 0.3, -v.y / 0.7, -4.0));
        let folds = BeamSections::of(top, bottom).folds();
        assert_eq!(folds.len(), 2, "{folds:?}");
        assert!(
            (folds[0] - 0.3).abs() < 1e-4 && (folds[1] - 0.7).abs() < 1e-4,
            "{folds:?}"
        );
    }

    #[test]
    fn areas() {
        let t = [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 3.0, 0.0),
        ];
        assert_eq!(triangle_area(t), 3.0);
        assert_eq!(projected_area(t, Vec3::Z), 3.0);
        assert_eq!(projected_area(t, -Vec3::Z), 3.0);
        assert_eq!(projected_area(t, Vec3::X), 0.0);
        let l = Vec3::new(1.0, 0.0, -1.0).normalize();
        assert!((projected_area(t, l) - 3.0 * std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6);
        // Not normalised: same answer.
        assert!((projected_area(t, 5.0 * l) - projected_area(t, l)).abs() < 1e-6);
    }

    /// A horizontal water triangle lit at 45 degrees, refracted into water and intersected
    /// with a receiver plane through `floor_point` with normal `floor_normal`.
    fn refract_onto(floor_point: Vec3, floor_normal: Vec3) -> ([Vec3; 3], [Vec3; 3], Vec3) {
        let water = [
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.2, 0.7, 0.0),
        ];
        let l = Vec3::new(1.0, 0.0, -1.0).normalize();
        let t = refract(l, Vec3::Z, 1.0, 1.33)
            .direction()
            .expect("no total internal reflection entering water");
        let hit = water.map(|p| p + t * (floor_point - p).dot(floor_normal) / t.dot(floor_normal));
        (water, hit, t)
    }

    #[test]
    fn compression_ratio_of_a_flat_surface_at_45_degrees() {
        // Parallel refracted rays onto a parallel floor: the refracted triangle is a copy of
        // the water triangle, so r = cos 45 = 0.707107: the floor receives E cos(45).
        let (water, floor, _) = refract_onto(Vec3::new(0.0, 0.0, -2.0), Vec3::Z);
        let r = compression_ratio(water, floor, Vec3::new(1.0, 0.0, -1.0).normalize());
        assert!((r - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-5, "{r}");
        // A receiver perpendicular to the refracted rays: r = cos 45 / cos theta_t with
        // sin theta_t = sin 45 / 1.33, i.e. 0.707107 / 0.846958 = 0.834878.
        let t0 = refract_onto(Vec3::ZERO, Vec3::Z).2;
        let (water, perp, _) = refract_onto(3.0 * t0, t0);
        let r = compression_ratio(water, perp, Vec3::new(1.0, 0.0, -1.0).normalize());
        assert!((r - 0.834_878).abs() < 1e-4, "{r}");
    }

    #[test]
    fn compression_ratio_of_a_converging_beam_and_degenerate_cases() {
        let water = [
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let half = water.map(|p| 0.5 * p + Vec3::new(0.1, 0.1, -3.0));
        assert!((compression_ratio(water, half, -Vec3::Z) - 4.0).abs() < 1e-5);
        // A focus: all rays meet in a point or a line.
        let point = [Vec3::new(0.3, 0.3, -3.0); 3];
        assert_eq!(compression_ratio(water, point, -Vec3::Z), MAX_COMPRESSION);
        let line = [Vec3::ZERO, Vec3::X, 2.0 * Vec3::X].map(|p| p - 3.0 * Vec3::Z);
        assert_eq!(compression_ratio(water, line, -Vec3::Z), MAX_COMPRESSION);
        let tiny = water.map(|p| 1e-4 * p);
        assert_eq!(compression_ratio(water, tiny, -Vec3::Z), MAX_COMPRESSION);
        // No light enters a water triangle seen edge-on or collapsed, focus or not.
        assert_eq!(compression_ratio(water, half, Vec3::X), 0.0);
        assert_eq!(compression_ratio([Vec3::ONE; 3], half, -Vec3::Z), 0.0);
        assert_eq!(compression_ratio([Vec3::ONE; 3], point, -Vec3::Z), 0.0);
        // Broken inputs never add light.
        let mut nan = half;
        nan[1].y = f32::NAN;
        assert_eq!(compression_ratio(water, nan, -Vec3::Z), 0.0);
        let mut inf = water;
        inf[2].x = f32::INFINITY;
        assert_eq!(compression_ratio(inf, half, -Vec3::Z), 0.0);
        assert_eq!(compression_ratio(water, half, Vec3::NAN), 0.0);
        assert_eq!(compression_ratio(water, half, Vec3::ZERO), 0.0);
    }

    #[test]
    fn compression_ratio_of_rays_matches_hit_points_and_keeps_precision_far_away() {
        let (water, floor, t) = refract_onto(Vec3::new(0.0, 0.0, -2.0), Vec3::new(0.1, 0.2, 1.0));
        let l = Vec3::new(1.0, 0.0, -1.0).normalize();
        let distances = [0, 1, 2].map(|k| (floor[k] - water[k]).dot(t));
        let r = compression_ratio_of_rays(water, [t; 3], distances, l);
        assert!((r - compression_ratio(water, floor, l)).abs() < 1e-5, "{r}");
        // 1e4 metres from the origin the absolute hit points are rounded to about 1e-3, which
        // a 1 m triangle turns into a ratio error near 1e-3; the ray form stays exact.
        // Compared with the same (rounded) corners moved back to the origin, exactly.
        let far = Vec3::new(1.0e4, -2.0e4, 1.5e4);
        let far_water = water.map(|p| p + far);
        let near_water = far_water.map(|p| p - far);
        let far_ratio = compression_ratio_of_rays(far_water, [t; 3], distances, l);
        let near_ratio = compression_ratio_of_rays(near_water, [t; 3], distances, l);
        assert!(
            (far_ratio - near_ratio).abs() < 1e-6 * near_ratio,
            "{far_ratio} vs {near_ratio}"
        );
        let hits = [0, 1, 2].map(|k| far_water[k] + distances[k] * t);
        let naive = compression_ratio(far_water, hits, l);
        assert!((naive - near_ratio).abs() > 10.0 * (far_ratio - near_ratio).abs());
    }

    #[test]
    fn compression_ratio_ignores_vertex_order() {
        let (water, floor, _) = refract_onto(Vec3::new(0.0, 0.0, -2.0), Vec3::new(0.1, 0.2, 1.0));
        let l = Vec3::new(1.0, 0.0, -1.0).normalize();
        let r = compression_ratio(water, floor, l);
        let perms = [
            [0, 1, 2],
            [0, 2, 1],
            [1, 0, 2],
            [1, 2, 0],
            [2, 0, 1],
            [2, 1, 0],
        ];
        for p in perms {
            for q in perms {
                let w = p.map(|i| water[i]);
                let f = q.map(|i| floor[i]);
                assert!((compression_ratio(w, f, l) - r).abs() < 1e-5);
            }
        }
    }

    #[test]
    fn tessellation_policy_is_monotone_and_clamped() {
        let p = TessellationPolicy::new(16);
        assert_eq!(p, TessellationPolicy::default());
        assert_eq!(p.factor(0.5), 1);
        assert_eq!(p.factor(1.0), 1);
        assert_eq!(p.factor(1.01), 2);
        assert_eq!(p.factor(4.0), 2);
        assert_eq!(p.factor(9.0), 3);
        assert_eq!(p.factor(100.0), 10);
        assert_eq!(p.factor(1000.0), 16);
        assert_eq!(p.factor(f32::INFINITY), 16);
        assert_eq!(p.factor(MAX_COMPRESSION), 16);
        for bad in [f32::NAN, -1.0, 0.0, f32::NEG_INFINITY] {
            assert_eq!(p.factor(bad), 1);
        }
        let mut prev = 1;
        for i in 0..20_000 {
            let r = 1e-3 * 1.001f32.powi(i);
            let f = p.factor(r);
            assert!(
                f >= prev && (1..=16).contains(&f),
                "r {r}: {f} after {prev}"
            );
            prev = f;
        }
        assert_eq!(prev, 16);
        let coarse = p.with_reference_ratio(4.0);
        assert_eq!(coarse.factor(4.0), 1);
        assert_eq!(coarse.factor(16.0), 2);
        assert_eq!(p.with_reference_ratio(f32::NAN).reference_ratio, 1.0);
        assert_eq!(TessellationPolicy::new(0).factor(1e6), 1);
        assert_eq!(TessellationPolicy::new(1000).max_factor, 64);
        // Public fields set out of range still give factors in range.
        let raw = TessellationPolicy {
            max_factor: 0,
            reference_ratio: -2.0,
        };
        assert_eq!(raw.factor(50.0), 1);
    }

    #[test]
    fn light_culling() {
        assert!(carries_light(0.5, 1e-3));
        assert!(!carries_light(1e-4, 1e-3));
        assert!(!carries_light(0.0, 0.0));
        assert!(!carries_light(0.0, -1.0));
        assert!(!carries_light(f32::NAN, 0.0));
        assert!(carries_light(MAX_COMPRESSION, 1e-3));
    }

    #[test]
    fn prism_hull_is_outward_with_the_analytic_volume() {
        let top = [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        // A sheared prism: parallel rays at an angle, height 3, cap area 1.
        let bottom = top.map(|p| p + Vec3::new(0.3, 0.2, -3.0));
        let hull = beam_hull(top, bottom);
        assert_outward(&hull, top, bottom);
        assert_convex(&hull);
        assert!(
            (signed_volume(&hull) - 3.0).abs() < 1e-4,
            "{}",
            signed_volume(&hull)
        );
        assert_eq!(hull[0].map(|v| v.z), [0.0; 3], "top cap first");
        assert!(normal(&hull[0]).z > 0.0 && normal(&hull[1]).z < 0.0);
    }

    #[test]
    fn frustum_and_focus_hulls_have_the_analytic_volume() {
        let top = [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let apex = Vec3::new(0.5, 0.4, -4.0);
        // Converging rays towards the apex, cut halfway: similar caps of area 1 and 1/4, so
        // V = h / 3 (A1 + A2 + sqrt(A1 A2)) = 2 / 3 * 1.75.
        let bottom = top.map(|p| p.lerp(apex, 0.5));
        let hull = beam_hull(top, bottom);
        assert_outward(&hull, top, bottom);
        assert_convex(&hull);
        assert!((signed_volume(&hull) - 2.0 / 3.0 * 1.75).abs() < 1e-4);
        // A perfect focus: the bottom cap collapses and the beam is a pyramid, V = A h / 3.
        let hull = beam_hull(top, [apex; 3]);
        assert_outward(&hull, top, [apex; 3]);
        assert!((signed_volume(&hull) - 4.0 / 3.0).abs() < 1e-4);
    }

    #[test]
    fn twisted_hull_stays_outward_and_convex() {
        for twist in [60f32, -60.0, 25.0, -40.0] {
            let top = equilateral(Vec3::ZERO, 1.0, 0.3);
            let bottom = equilateral(Vec3::new(0.2, -0.1, -2.0), 0.8, 0.3 + twist.to_radians());
            let hull = beam_hull(top, bottom);
            assert_outward(&hull, top, bottom);
            assert_convex(&hull);
            assert!(signed_volume(&hull) > 0.0);
            // Flipping the winding of both caps yields the same outward hull.
            let flipped = beam_hull([top[0], top[2], top[1]], [bottom[0], bottom[2], bottom[1]]);
            assert_outward(&flipped, top, bottom);
            assert_convex(&flipped);
            assert!((signed_volume(&flipped) - signed_volume(&hull)).abs() < 1e-5);
        }
    }

    #[test]
    fn hull_orientation_survives_any_affine_map() {
        // Rotations, shears and mirror images (negative determinant) of a frustum: the hull is
        // always outward and its volume is |det| times the original.
        let top = [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 1.0, 0.0),
        ];
        let bottom = top.map(|p| p.lerp(Vec3::new(0.5, 0.4, -4.0), 0.5));
        let volume = 2.0 / 3.0 * 1.75;
        let mut rng = Pcg32::new(9, 9);
        for i in 0..200 {
            let mut m = Mat3::from_cols(
                Vec3::new(
                    1.0 + rng.next_f32(),
                    rng.next_f32() - 0.5,
                    rng.next_f32() - 0.5,
                ),
                Vec3::new(
                    rng.next_f32() - 0.5,
                    1.0 + rng.next_f32(),
                    rng.next_f32() - 0.5,
                ),
                Vec3::new(
                    rng.next_f32() - 0.5,
                    rng.next_f32() - 0.5,
                    1.0 + rng.next_f32(),
                ),
            );
            if i % 2 == 1 {
                m = Mat3::from_diagonal(Vec3::new(-1.0, 1.0, 1.0)) * m;
            }
            let q = Quat::from_axis_angle(
                Vec3::new(rng.next_f32(), rng.next_f32(), 0.5).normalize(),
                std::f32::consts::TAU * rng.next_f32(),
            );
            let map = |p: Vec3| q * (m * p) + Vec3::new(5.0, -2.0, 1.0);
            let (t, b) = (top.map(map), bottom.map(map));
            let hull = beam_hull(t, b);
            assert_outward(&hull, t, b);
            let expect = volume * m.determinant().abs();
            assert!(
                (signed_volume(&hull) - expect).abs() < 1e-3 * expect,
                "case {i}"
            );
        }
    }
}
