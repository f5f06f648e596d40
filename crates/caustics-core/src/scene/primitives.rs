//! Built-in primitive meshes a scene file names by keyword (`plane`, `box`, `sphere`,
//! `terrain`).
//!
//! Inputs: a detail level (and a seed for the terrain). Output: a [`Mesh`] in object space,
//! unit-sized and centred on the origin so the object's transform alone places and sizes it.
//! Winding is counter-clockwise about the outward normal: for every triangle (a, b, c),
//! (b - a) x (c - a) points out of the surface (+Y for the plane).

use glam::Vec3;

use crate::mesh::Mesh;

/// Peak height of the terrain noise in object space; the heightfield stays within
/// [-TERRAIN_AMPLITUDE, TERRAIN_AMPLITUDE] in y.
pub const TERRAIN_AMPLITUDE: f32 = 0.1;

/// Builds a mesh from data these functions generated; it is valid by construction.
fn build(name: &str, positions: Vec<Vec3>, normals: Option<Vec<Vec3>>, indices: Vec<u32>) -> Mesh {
    Mesh::new(name, positions, normals, Some(indices))
        .expect("built-in primitives are valid meshes")
}

/// The unit square [-0.5, 0.5]^2 in the xz plane at y = 0, facing +Y: two triangles.
pub fn plane() -> Mesh {
    let positions = vec![
        Vec3::new(-0.5, 0.0, -0.5),
        Vec3::new(0.5, 0.0, -0.5),
        Vec3::new(0.5, 0.0, 0.5),
        Vec3::new(-0.5, 0.0, 0.5),
    ];
    build(
        "plane",
        positions,
        Some(vec![Vec3::Y; 4]),
        vec![0, 3, 2, 0, 2, 1],
    )
}

/// The unit cube [-0.5, 0.5]^3, flat-shaded: 4 vertices per face (24 in all) so every face
/// carries its own outward normal, 12 triangles.
pub fn cube() -> Mesh {
    // (normal, u, v) with u x v = normal, so corners ordered u-then-v wind outwards.
    let faces = [
        (Vec3::X, Vec3::Y, Vec3::Z),
        (Vec3::NEG_X, Vec3::Z, Vec3::Y),
        (Vec3::Y, Vec3::Z, Vec3::X),
        (Vec3::NEG_Y, Vec3::X, Vec3::Z),
        (Vec3::Z, Vec3::X, Vec3::Y),
        (Vec3::NEG_Z, Vec3::Y, Vec3::X),
    ];
    let mut positions = Vec::with_capacity(24);
    let mut normals = Vec::with_capacity(24);
    let mut indices = Vec::with_capacity(36);
    for (n, u, v) in faces {
        let base = positions.len() as u32;
        for (su, sv) in [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)] {
            positions.push(0.5 * n + su * u + sv * v);
            normals.push(n);
        }
        indices.extend([base, base + 1, base + 2, base, base + 2, base + 3]);
    }
    build("box", positions, Some(normals), indices)
}

/// A UV sphere of radius 1 with `segments` latitude bands and `2 * segments` longitude
/// sectors (at least 3 bands), smooth normals, `4 * s * (s - 1)` triangles.
pub fn sphere(segments: u32) -> Mesh {
    let rings = segments.max(3);
    let sectors = 2 * rings;
    let mut positions = Vec::new();
    for i in 0..=rings {
        let theta = std::f32::consts::PI * i as f32 / rings as f32;
        for j in 0..=sectors {
            let phi = std::f32::consts::TAU * j as f32 / sectors as f32;
            positions.push(Vec3::new(
                theta.sin() * phi.cos(),
                theta.cos(),
                theta.sin() * phi.sin(),
            ));
        }
    }
    let normals = positions.clone();
    let row = sectors + 1;
    let mut indices = Vec::new();
    for i in 0..rings {
        for j in 0..sectors {
            // a, b one band further from the north pole than a, d one sector further in phi.
            let a = i * row + j;
            let b = a + row;
            let c = b + 1;
            let d = a + 1;
            // The triangle touching a pole in a zero-length edge is dropped.
            if i + 1 != rings {
                indices.extend([a, c, b]);
            }
            if i != 0 {
                indices.extend([a, d, c]);
            }
        }
    }
    build("sphere", positions, Some(normals), indices)
}

/// A heightfield over the unit square [-0.5, 0.5]^2 in xz with `resolution` vertices per
/// side (at least 2), facing +Y. Heights are a deterministic value noise of three octaves
/// (lattice frequencies 3, 6 and 12 per unit, weights 1, 1/2, 1/4) with smoothstep
/// interpolation, scaled so |y| <= [`TERRAIN_AMPLITUDE`]; the same `seed` always gives the
/// same terrain. Normals are the area-weighted normals of the heightfield.
pub fn terrain(resolution: u32, seed: u64) -> Mesh {
    let n = resolution.max(2);
    let mut positions = Vec::with_capacity((n * n) as usize);
    for iz in 0..n {
        for ix in 0..n {
            let x = ix as f32 / (n - 1) as f32 - 0.5;
            let z = iz as f32 / (n - 1) as f32 - 0.5;
            positions.push(Vec3::new(
                x,
                TERRAIN_AMPLITUDE * terrain_noise(x, z, seed),
                z,
            ));
        }
    }
    let mut indices = Vec::with_capacity(6 * ((n - 1) * (n - 1)) as usize);
    for iz in 0..n - 1 {
        for ix in 0..n - 1 {
            let v00 = iz * n + ix;
            let v10 = v00 + 1;
            let v01 = v00 + n;
            let v11 = v01 + 1;
            // Same winding as `plane`: (-x,-z), (-x,+z), (+x,+z) faces +Y.
            indices.extend([v00, v01, v11, v00, v11, v10]);
        }
    }
    build("terrain", positions, None, indices)
}

/// Value noise in [-1, 1] at (x, z).
fn terrain_noise(x: f32, z: f32, seed: u64) -> f32 {
    let mut sum = 0.0;
    let mut weight = 1.0;
    let mut total = 0.0;
    for octave in 0..3u64 {
        let f = 3.0 * (1u32 << octave) as f32;
        sum += weight
            * lattice_noise(
                x * f,
                z * f,
                seed.wrapping_add(octave.wrapping_mul(0x9E37_79B9)),
            );
        total += weight;
        weight *= 0.5;
    }
    sum / total
}

/// Smoothly interpolated hash values in [-1, 1] on the integer lattice.
fn lattice_noise(x: f32, z: f32, seed: u64) -> f32 {
    let (x0, z0) = (x.floor(), z.floor());
    let (fx, fz) = (x - x0, z - z0);
    let (sx, sz) = (fx * fx * (3.0 - 2.0 * fx), fz * fz * (3.0 - 2.0 * fz));
    let (ix, iz) = (x0 as i64, z0 as i64);
    let h = |dx: i64, dz: i64| lattice_value(ix + dx, iz + dz, seed);
    let top = h(0, 0) + (h(1, 0) - h(0, 0)) * sx;
    let bottom = h(0, 1) + (h(1, 1) - h(0, 1)) * sx;
    top + (bottom - top) * sz
}

/// A hash of a lattice point (SplitMix64 finaliser) mapped to [-1, 1].
fn lattice_value(ix: i64, iz: i64, seed: u64) -> f32 {
    let mut h = seed
        ^ (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iz as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h = (h ^ (h >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h = (h ^ (h >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    h ^= h >> 31;
    (h >> 40) as f32 / (1u64 << 23) as f32 - 1.0
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sum over triangles of the face normal times area, which is zero for a closed surface,
    /// and the divergence-theorem volume (1/6) sum a . (b x c), positive for outward winding.
    fn closed_surface_stats(m: &Mesh) -> (Vec3, f64) {
        let mut area_vec = glam::DVec3::ZERO;
        let mut volume = 0.0f64;
        for t in 0..m.triangle_count() {
            let [a, b, c] = m.triangle(t).map(|p| p.as_dvec3());
            area_vec += 0.5 * (b - a).cross(c - a);
            volume += a.dot(b.cross(c)) / 6.0;
        }
        (area_vec.as_vec3(), volume)
    }

    #[test]
    fn plane_faces_up_with_unit_area() {
        let m = plane();
        assert_eq!(m.triangle_count(), 2);
        let mut area = 0.0f64;
        for t in 0..2 {
            let [a, b, c] = m.triangle(t);
            let n = (b - a).cross(c - a);
            assert!(
                n.normalize().abs_diff_eq(Vec3::Y, 1e-6),
                "triangle {t} normal {n}"
            );
            area += 0.5 * n.length() as f64;
        }
        assert!((area - 1.0).abs() < 1e-9);
        assert!(m.normals.iter().all(|n| *n == Vec3::Y));
    }

    #[test]
    fn cube_is_closed_with_outward_flat_normals() {
        let m = cube();
        assert_eq!(m.positions.len(), 24);
        assert_eq!(m.triangle_count(), 12);
        let (area_vec, volume) = closed_surface_stats(&m);
        assert!(area_vec.length() < 1e-6);
        assert!((volume - 1.0).abs() < 1e-6, "volume {volume}");
        for t in 0..12 {
            let [a, b, c] = m.triangle(t);
            let face = (b - a).cross(c - a).normalize();
            let centre = (a + b + c) / 3.0;
            // The face normal points away from the centre, and matches the vertex normals.
            assert!(face.dot(centre) > 0.0);
            for k in 0..3 {
                let i = m.indices[3 * t + k] as usize;
                assert!(m.normals[i].abs_diff_eq(face, 1e-6));
            }
        }
        let (lo, hi) = m.bounds();
        assert_eq!((lo, hi), (Vec3::splat(-0.5), Vec3::splat(0.5)));
    }

    #[test]
    fn sphere_is_closed_outward_and_unit() {
        let s = 12;
        let m = sphere(s);
        assert_eq!(m.triangle_count() as u32, 4 * s * (s - 1));
        let (area_vec, volume) = closed_surface_stats(&m);
        assert!(area_vec.length() < 1e-4);
        // The inscribed polyhedron is a little smaller than the 4/3 pi ball.
        let ball = 4.0 / 3.0 * std::f64::consts::PI;
        assert!(volume > 0.95 * ball && volume < ball, "volume {volume}");
        for (p, n) in m.positions.iter().zip(&m.normals) {
            assert!((p.length() - 1.0).abs() < 1e-5);
            assert!(n.abs_diff_eq(*p, 1e-5));
        }
        for t in 0..m.triangle_count() {
            let [a, b, c] = m.triangle(t);
            assert!(
                (b - a).cross(c - a).dot(a + b + c) > 0.0,
                "triangle {t} winds inwards"
            );
        }
    }

    #[test]
    fn terrain_is_deterministic_bounded_and_faces_up() {
        let a = terrain(17, 7);
        let b = terrain(17, 7);
        let c = terrain(17, 8);
        assert_eq!(a, b);
        assert_ne!(a.positions, c.positions);
        assert_eq!(a.triangle_count(), 2 * 16 * 16);
        let heights: Vec<f32> = a.positions.iter().map(|p| p.y).collect();
        let max = heights.iter().fold(0.0f32, |m, h| m.max(h.abs()));
        assert!(
            max <= TERRAIN_AMPLITUDE && max > 0.2 * TERRAIN_AMPLITUDE,
            "max |y| {max}"
        );
        let (lo, hi) = a.bounds();
        assert!((lo.x + 0.5).abs() < 1e-6 && (hi.z - 0.5).abs() < 1e-6);
        assert!(a.normals.iter().all(|n| n.y > 0.5));
        for t in 0..a.triangle_count() {
            let [p, q, r] = a.triangle(t);
            assert!((q - p).cross(r - p).y > 0.0);
        }
    }
}
