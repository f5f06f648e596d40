//! Indexed triangle meshes: the one geometry type the scene, the trace backends and the
//! reference renderer share.
//!
//! Inputs: positions, optional normals and indices (from glTF, a built-in primitive or a water
//! grid). Output: a [`Mesh`] whose normals and indices are always present and valid.

use glam::Vec3;

/// An indexed triangle mesh in its own object space.
///
/// Invariants (checked by [`Mesh::new`]): `normals.len() == positions.len()`, every index is
/// in range, `indices.len()` is a non-zero multiple of 3 and all positions are finite.
#[derive(Clone, Debug, PartialEq)]
pub struct Mesh {
    pub name: String,
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub indices: Vec<u32>,
}

/// Why a mesh could not be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum MeshError {
    #[error("mesh `{0}` has no triangles")]
    NoTriangles(String),
    #[error("mesh `{name}` has {len} indices, which is not a multiple of 3")]
    IndexCount { name: String, len: usize },
    #[error("mesh `{name}` index {index} is out of range for {vertices} vertices")]
    IndexOutOfRange {
        name: String,
        index: u32,
        vertices: usize,
    },
    #[error("mesh `{name}` has {normals} normals for {positions} positions")]
    NormalCount {
        name: String,
        normals: usize,
        positions: usize,
    },
    #[error("mesh `{name}` has a non-finite position at vertex {vertex}")]
    NonFinite { name: String, vertex: usize },
}

impl Mesh {
    /// Builds a mesh, computing area-weighted vertex normals when `normals` is `None` and a
    /// trivial index buffer when `indices` is `None`.
    pub fn new(
        name: impl Into<String>,
        positions: Vec<Vec3>,
        normals: Option<Vec<Vec3>>,
        indices: Option<Vec<u32>>,
    ) -> Result<Self, MeshError> {
        let name = name.into();
        let indices = indices.unwrap_or_else(|| (0..positions.len() as u32).collect());
        if indices.is_empty() {
            return Err(MeshError::NoTriangles(name));
        }
        if !indices.len().is_multiple_of(3) {
            return Err(MeshError::IndexCount {
                name,
                len: indices.len(),
            });
        }
        if let Some(&index) = indices.iter().find(|&&i| i as usize >= positions.len()) {
            return Err(MeshError::IndexOutOfRange {
                name,
                index,
                vertices: positions.len(),
            });
        }
        if let Some(vertex) = positions.iter().position(|p| !p.is_finite()) {
            return Err(MeshError::NonFinite { name, vertex });
        }
        let normals = match normals {
            Some(n) if n.len() != positions.len() => {
                return Err(MeshError::NormalCount {
                    name,
                    normals: n.len(),
                    positions: positions.len(),
                });
            }
            Some(n) => n
                .into_iter()
                .map(|v| v.try_normalize().unwrap_or(Vec3::Y))
                .collect(),
            None => vertex_normals(&positions, &indices),
        };
        Ok(Self {
            name,
            positions,
            normals,
            indices,
        })
    }

    pub fn triangle_count(&self) -> usize {
        self.indices.len() / 3
    }

    /// The three corner positions of triangle `t`.
    pub fn triangle(&self, t: usize) -> [Vec3; 3] {
        let i = &self.indices[3 * t..3 * t + 3];
        [
            self.positions[i[0] as usize],
            self.positions[i[1] as usize],
            self.positions[i[2] as usize],
        ]
    }

    /// Smooth shading normal of triangle `t` at barycentrics (u, v) (weights of corners 1, 2).
    pub fn shading_normal(&self, t: usize, u: f32, v: f32) -> Vec3 {
        let i = &self.indices[3 * t..3 * t + 3];
        let n = self.normals[i[0] as usize] * (1.0 - u - v)
            + self.normals[i[1] as usize] * u
            + self.normals[i[2] as usize] * v;
        n.try_normalize().unwrap_or_else(|| {
            let [a, b, c] = self.triangle(t);
            (b - a).cross(c - a).normalize_or(Vec3::Y)
        })
    }

    /// Axis-aligned bounds (min, max) of all positions.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        self.positions.iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(lo, hi), &p| (lo.min(p), hi.max(p)),
        )
    }
}

/// Area-weighted vertex normals; vertices of only degenerate triangles get +Y.
pub fn vertex_normals(positions: &[Vec3], indices: &[u32]) -> Vec<Vec3> {
    let mut normals = vec![Vec3::ZERO; positions.len()];
    for tri in indices.chunks_exact(3) {
        let [a, b, c] = [0, 1, 2].map(|k| positions[tri[k] as usize]);
        // The cross product's length is twice the area, so this weights by area.
        let n = (b - a).cross(c - a);
        for &i in tri {
            normals[i as usize] += n;
        }
    }
    normals
        .into_iter()
        .map(|n| n.normalize_or(Vec3::Y))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn computes_normals_and_validates() {
        let p = vec![Vec3::ZERO, Vec3::X, Vec3::Z];
        let m = Mesh::new("t", p.clone(), None, None).unwrap();
        // Counter-clockwise seen from +Y is x -> z, whose cross product X x Z = -Y.
        assert!((m.normals[0] - Vec3::NEG_Y).length() < 1e-6);
        assert_eq!(
            Mesh::new("t", p.clone(), None, Some(vec![0, 1])),
            Err(MeshError::IndexCount {
                name: "t".into(),
                len: 2
            })
        );
        assert!(matches!(
            Mesh::new("t", p.clone(), None, Some(vec![0, 1, 3])),
            Err(MeshError::IndexOutOfRange { index: 3, .. })
        ));
        assert!(matches!(
            Mesh::new("t", vec![], None, None),
            Err(MeshError::NoTriangles(_))
        ));
        assert!(matches!(
            Mesh::new("t", vec![Vec3::NAN, Vec3::X, Vec3::Z], None, None),
            Err(MeshError::NonFinite { vertex: 0, .. })
        ));
    }
}
