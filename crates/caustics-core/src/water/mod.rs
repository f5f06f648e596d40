//! Water surface generators: the water grid of the pipeline (step 1 refracts one ray per
//! vertex of it) at a given time, deterministic per scene and time.
//!
//! Input: a validated [`Water`] and a frame time; the surface is evaluated at
//! `water.time + frame_time`. Output: a [`WaterGrid`] of world-space positions, unit normals and
//! a triangle index buffer.
//!
//! Surfaces: [`SurfaceKind::Flat`] (height `water.height`, normals +y), explicit sine and
//! Gerstner waves ([`waves`], analytic normals), the Tessendorf FFT ocean ([`ocean`], spectra in
//! [`spectrum`]) and a loaded mesh, passed through as it is (time ignored). The ripples
//! dropped on a generated surface ([`ripples`], `Water::ripples`) add their heights and
//! slopes to it.
//!
//! # Grid layout
//!
//! For the generated surfaces the grid has N = `max(water.resolution, 2)` vertices per side.
//! Vertex (i, j), i along +x and j along +z, both in 0..N, has index `v = i + N j` and rest
//! position `center - size/2 + size * (i, j) / (N - 1)` in xz at height `water.height`; the
//! surface then displaces it. Cell (i, j), i and j in 0..N-1, is cell `c = i + (N - 1) j`
//! (row-major), and owns triangles 2c and 2c + 1, indices `6c..6c + 6`:
//!
//! ```text
//! v00 = v(i, j), v10 = v(i+1, j), v01 = v(i, j+1), v11 = v(i+1, j+1)
//! triangle 2c     = [v00, v01, v11]
//! triangle 2c + 1 = [v00, v11, v10]     (split along the v00-v11 diagonal)
//! ```
//!
//! Both are wound so that the geometric normal (b - a) x (c - a) of flat water is +y
//! (z x x = +y); the renderer relies on that.

pub mod gpu;
pub mod ocean;
pub mod ripples;
pub mod spectrum;
pub mod waves;

pub use gpu::WaterVertex;

pub use ocean::{FieldSample, MAX_FFT_SIZE, MIN_FFT_SIZE, OceanFields, OceanTile, fft_size_for};
pub use spectrum::{
    GRAVITY, PHILLIPS_ALPHA, deep_water_omega, directional_spectrum, donelan_banner,
};
pub use waves::WaveSet;

use glam::{DVec2, DVec3, Vec3};

use crate::mesh::Mesh;
use crate::scene::{SurfaceKind, Water};

/// A water surface at one instant: world-space vertices and the index buffer described in the
/// module header.
#[derive(Clone, Debug, PartialEq)]
pub struct WaterGrid {
    pub positions: Vec<Vec3>,
    /// Unit vertex normals, pointing up (+y) on the water side above the surface.
    pub normals: Vec<Vec3>,
    pub indices: Vec<u32>,
    /// Vertices per side of the generated grid; 0 for a mesh surface, whose vertex data is
    /// the mesh's own.
    pub resolution: u32,
}

impl WaterGrid {
    /// The grid as a [`Mesh`] named `name` (world space, so its object transform is identity).
    pub fn to_mesh(&self, name: &str) -> Mesh {
        Mesh {
            name: name.to_owned(),
            positions: self.positions.clone(),
            normals: self.normals.clone(),
            indices: self.indices.clone(),
        }
    }

    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// The three corner positions of triangle `t`.
    pub fn triangle(&self, t: usize) -> [Vec3; 3] {
        let i = &self.indices[3 * t..3 * t + 3];
        [0, 1, 2].map(|c| self.positions[i[c] as usize])
    }
}

/// One evaluated surface point: its displacement from the rest position on the mean plane and
/// its unit normal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceSample {
    pub displacement: DVec3,
    pub normal: DVec3,
}

/// The water surface at `water.time + frame_time` seconds.
///
/// For an FFT ocean this draws the spectrum anew on every call; an animation should keep an
/// [`OceanTile`] and call [`OceanTile::grid`] per frame instead.
pub fn generate(water: &Water, frame_time: f32) -> WaterGrid {
    let mut grid = generate_surface(water, frame_time);
    add_ripples(water, frame_time, &mut grid);
    grid
}

/// Adds the ripples of `water` at `frame_time` ([`ripples`]) to a generated grid: their
/// heights to the vertices' and their slopes to the normals'.
pub fn add_ripples(water: &Water, frame_time: f32, grid: &mut WaterGrid) {
    let Some(field) = ripples::RippleField::of(water) else {
        return;
    };
    let n = grid.resolution as usize;
    if n < 2 || grid.positions.len() != n * n {
        return;
    }
    let heights = field.heights(water, f64::from(water.time) + f64::from(frame_time));
    for j in 0..n {
        for i in 0..n {
            let v = i + n * j;
            grid.positions[v].y += heights[v] as f32;
            let (hx, hz) = field.slope(&heights, i, j);
            let m = grid.normals[v];
            if m.y > 1e-6 {
                // The surface's slopes (-m.x / m.y, -m.z / m.y) plus the ripples'.
                let (sx, sz) = (-m.x as f64 / m.y as f64 + hx, -m.z as f64 / m.y as f64 + hz);
                grid.normals[v] = DVec3::new(-sx, 1.0, -sz).normalize().as_vec3();
            }
        }
    }
}

/// The surface of `water` at `water.time + frame_time` seconds, without its ripples.
fn generate_surface(water: &Water, frame_time: f32) -> WaterGrid {
    let t = water.time as f64 + frame_time as f64;
    match &water.surface {
        SurfaceKind::Flat => build_grid(water, |_| SurfaceSample {
            displacement: DVec3::ZERO,
            normal: DVec3::Y,
        }),
        SurfaceKind::Waves(waves) => {
            let set = WaveSet::new(waves);
            build_grid(water, |p| set.sample(p, t))
        }
        SurfaceKind::Fft(ocean) => OceanTile::new(ocean, fft_size_for(water, ocean)).grid(water, t),
        SurfaceKind::Mesh { mesh, .. } => WaterGrid {
            positions: mesh.positions.clone(),
            normals: mesh.normals.clone(),
            indices: mesh.indices.clone(),
            resolution: 0,
        },
    }
}

/// The index buffer of an `resolution` x `resolution` vertex grid (clamped to at least 2), in
/// the layout of the module header.
pub fn grid_indices(resolution: u32) -> Vec<u32> {
    let n = resolution.max(2);
    let mut indices = Vec::with_capacity(6 * (n as usize - 1).pow(2));
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let v00 = i + n * j;
            let (v10, v01, v11) = (v00 + 1, v00 + n, v00 + n + 1);
            indices.extend_from_slice(&[v00, v01, v11, v00, v11, v10]);
        }
    }
    indices
}

/// Rest position (xz) of grid vertex (i, j) for `n` vertices per side.
fn rest_position(water: &Water, n: usize, i: usize, j: usize) -> DVec2 {
    let size = water.size.as_dvec2();
    let lo = water.center.as_dvec2() - size * 0.5;
    let u = DVec2::new(i as f64, j as f64) / (n - 1) as f64;
    lo + size * u
}

/// Evaluates `surface` at every rest position of the grid of `water`.
fn build_grid(water: &Water, surface: impl Fn(DVec2) -> SurfaceSample) -> WaterGrid {
    let n = water.resolution.max(2) as usize;
    let height = water.height as f64;
    let mut positions = Vec::with_capacity(n * n);
    let mut normals = Vec::with_capacity(n * n);
    for j in 0..n {
        for i in 0..n {
            let p = rest_position(water, n, i, j);
            let s = surface(p);
            let d = s.displacement;
            positions.push(DVec3::new(p.x + d.x, height + d.y, p.y + d.z).as_vec3());
            normals.push(s.normal.as_vec3().normalize_or(Vec3::Y));
        }
    }
    WaterGrid {
        positions,
        normals,
        indices: grid_indices(n as u32),
        resolution: n as u32,
    }
}

/// The unit normal dP/dz0 x dP/dx0 of a surface with tangents `tx` = dP/dx0 and `tz` = dP/dz0
/// (the order that gives +y for the flat plane); +y where the tangents are degenerate.
fn surface_normal(tx: DVec3, tz: DVec3) -> DVec3 {
    tz.cross(tx).normalize_or(DVec3::Y)
}

/// The steepest vertex slope of the grid, tan of the angle between a vertex normal and +y
/// (infinite where a normal is horizontal or points down). A cheap measure of how rough the
/// surface is, e.g. to pick a caustics map or tessellation budget.
pub fn max_slope(grid: &WaterGrid) -> f32 {
    grid.normals
        .iter()
        .map(|n| {
            if n.y > 0.0 {
                (1.0 - n.y * n.y).max(0.0).sqrt() / n.y
            } else {
                f32::INFINITY
            }
        })
        .fold(0.0, f32::max)
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use glam::Vec2;

    use super::*;
    use crate::scene::Wave;

    pub(crate) fn water(surface: SurfaceKind, resolution: u32) -> Water {
        Water {
            ripples: Vec::new(),
            height: 1.5,
            center: Vec2::new(2.0, -3.0),
            size: Vec2::new(8.0, 6.0),
            resolution,
            ior: Vec3::splat(1.333),
            surface,
            time: 0.0,
        }
    }

    #[test]
    fn flat_grid_geometry_and_up_facing_winding() {
        let g = generate(&water(SurfaceKind::Flat, 5), 0.0);
        assert_eq!(g.resolution, 5);
        assert_eq!(g.positions.len(), 25);
        assert_eq!(g.indices.len(), 6 * 16);
        assert_eq!(g.positions[0], Vec3::new(-2.0, 1.5, -6.0));
        assert_eq!(g.positions[4], Vec3::new(6.0, 1.5, -6.0));
        assert_eq!(g.positions[24], Vec3::new(6.0, 1.5, 0.0));
        // Vertex (i, j) = (1, 2) is index 1 + 5 * 2.
        assert_eq!(g.positions[11], Vec3::new(0.0, 1.5, -3.0));
        assert!(g.normals.iter().all(|&n| n == Vec3::Y));
        let mut area = 0.0f64;
        for t in 0..g.triangle_count() {
            let [a, b, c] = g.triangle(t);
            let n = (b - a).cross(c - a);
            assert!(n.y > 0.0 && n.x == 0.0 && n.z == 0.0, "triangle {t}: {n}");
            area += 0.5 * n.length() as f64;
        }
        assert!(
            (area - 48.0).abs() < 1e-9,
            "triangles must tile the rectangle: {area}"
        );
        // Cell (1, 2) owns triangles 2c, 2c+1 with c = 1 + 4 * 2, corners as documented.
        let c = 9;
        assert_eq!(&g.indices[6 * c..6 * c + 6], &[11, 16, 17, 11, 17, 12]);
        let mesh = g.to_mesh("water");
        assert_eq!(mesh.triangle_count(), 32);
        assert_eq!(mesh.triangle(7), g.triangle(7));
    }

    #[test]
    fn resolution_below_two_is_clamped() {
        for r in [0, 1] {
            let g = generate(&water(SurfaceKind::Flat, r), 0.0);
            assert_eq!(
                (g.resolution, g.positions.len(), g.indices.len()),
                (2, 4, 6)
            );
        }
        assert_eq!(grid_indices(0), vec![0, 2, 3, 0, 3, 1]);
    }

    #[test]
    fn waves_grid_uses_time_offset_and_analytic_normals() {
        let waves = vec![
            Wave {
                amplitude: 0.2,
                wavelength: 3.0,
                direction_deg: 20.0,
                phase: 0.1,
                steepness: 0.6,
            },
            Wave {
                amplitude: 0.1,
                wavelength: 1.3,
                direction_deg: 110.0,
                phase: 0.0,
                steepness: 0.0,
            },
        ];
        let mut w = water(SurfaceKind::Waves(waves.clone()), 33);
        w.time = 1.25;
        let a = generate(&w, 0.5);
        w.time = 0.0;
        let b = generate(&w, 1.75);
        assert_eq!(a, b);
        let c = generate(&w, 0.0);
        assert_ne!(a.positions, c.positions);
        // The vertex normals are the evaluator's normals at the rest positions.
        let set = WaveSet::new(&waves);
        let s = set.sample(rest_position(&w, 33, 7, 12), 1.75);
        let v = 7 + 33 * 12;
        assert!((a.normals[v].as_dvec3() - s.normal).length() < 1e-6);
        assert!(
            a.normals
                .iter()
                .all(|n| (n.length() - 1.0).abs() < 1e-5 && n.y > 0.0)
        );
        for t in 0..a.triangle_count() {
            let [p, q, r] = a.triangle(t);
            assert!((q - p).cross(r - p).y > 0.0);
        }
    }

    #[test]
    fn max_slope_of_a_sine_wave_is_amplitude_times_k() {
        let wave = Wave {
            amplitude: 0.1,
            wavelength: 2.0,
            direction_deg: 0.0,
            phase: 0.0,
            steepness: 0.0,
        };
        // Vertices every 0.05 m from x = -2 include the zero crossings where the slope peaks.
        let mut w = water(SurfaceKind::Waves(vec![wave]), 161);
        w.center = Vec2::ZERO;
        w.size = Vec2::new(8.0, 8.0);
        let expected = 0.1 * std::f32::consts::PI;
        assert!((max_slope(&generate(&w, 0.0)) - expected).abs() < 1e-4);
        assert_eq!(max_slope(&generate(&water(SurfaceKind::Flat, 4), 0.0)), 0.0);
    }

    #[test]
    fn mesh_surface_passes_through() {
        let mesh = Mesh::new(
            "m",
            vec![Vec3::ZERO, Vec3::Z, Vec3::X],
            None,
            Some(vec![0, 1, 2]),
        )
        .unwrap();
        let w = water(
            SurfaceKind::Mesh {
                path: "m.gltf".into(),
                mesh: Arc::new(mesh.clone()),
            },
            64,
        );
        let g = generate(&w, 3.0);
        assert_eq!(g.resolution, 0);
        assert_eq!(
            (g.positions, g.normals, g.indices),
            (mesh.positions, mesh.normals, mesh.indices)
        );
    }
}
