//! glTF 2.0 loading (`.gltf` with external or embedded buffers, and `.glb`).
//!
//! Input: a file path. Output: one [`ObjectPart`] per triangle primitive reachable from the
//! default scene (every scene when there is no default; every mesh at identity when the file
//! has no scenes), each with its node transform composed down the hierarchy and its
//! material's base colour factor as albedo. Images are never decoded: the renderer uses
//! constant albedo only. Primitives of other modes (points, lines, strips) are skipped; a file
//! left with no triangles is an error.

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use glam::{Affine3A, Mat4, Vec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::Mode;

use super::error::SceneError;
use super::model::ObjectPart;
use crate::mesh::Mesh;

/// Deeper node hierarchies than this are treated as cyclic (glTF forbids cycles, but a
/// malformed file must not overflow the stack).
const MAX_NODE_DEPTH: usize = 256;

fn gltf_error(path: &Path, message: impl Into<String>) -> SceneError {
    SceneError::Gltf {
        path: path.to_owned(),
        message: message.into(),
    }
}

/// Loads every triangle primitive of the glTF file at `path`; see the module header.
pub fn load_gltf(path: &Path) -> Result<Vec<ObjectPart>, SceneError> {
    let bytes = std::fs::read(path).map_err(|e| {
        gltf_error(
            path,
            format!("could not be read ({e}); paths are relative to the scene file's folder"),
        )
    })?;
    // The gltf crate indexes a few slices directly; a malformed file must become an error,
    // never a panic that takes the application down.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        load_gltf_bytes(path, &bytes)
    }))
    .unwrap_or_else(|_| {
        Err(gltf_error(
            path,
            "is malformed (the glTF reader failed on it); re-export the file",
        ))
    })
}

fn load_gltf_bytes(path: &Path, bytes: &[u8]) -> Result<Vec<ObjectPart>, SceneError> {
    let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| {
        gltf_error(
            path,
            format!("could not be parsed: {e}; check that it is valid glTF 2.0"),
        )
    })?;
    let base = path.parent().unwrap_or(Path::new("."));
    check_buffer_uris(path, &gltf.document)?;
    let buffers = gltf::import_buffers(&gltf.document, Some(base), gltf.blob.clone())
        .map_err(|e| gltf_error(path, format!("has a buffer that could not be loaded: {e}")))?;
    let doc = &gltf.document;

    let mut loader = Loader {
        path,
        buffers: &buffers,
        cache: HashMap::new(),
        parts: Vec::new(),
    };
    let roots: Vec<(gltf::Node, Affine3A)> = match doc.default_scene() {
        Some(scene) => scene.nodes().map(|n| (n, Affine3A::IDENTITY)).collect(),
        None if doc.scenes().len() > 0 => doc
            .scenes()
            .flat_map(|s| s.nodes())
            .map(|n| (n, Affine3A::IDENTITY))
            .collect(),
        None => Vec::new(),
    };
    if doc.scenes().len() == 0 {
        for mesh in doc.meshes() {
            loader.add_mesh(&mesh, Affine3A::IDENTITY)?;
        }
    }
    for (node, parent) in roots {
        loader.add_node(&node, parent, 0)?;
    }
    if loader.parts.is_empty() {
        return Err(gltf_error(
            path,
            "has no triangles (no mesh primitive of mode TRIANGLES in its scenes); export the geometry as triangles",
        ));
    }
    Ok(loader.parts)
}

/// The gltf crate percent-decodes relative buffer URIs and panics on invalid UTF-8; reject
/// such URIs first with a proper message.
fn check_buffer_uris(path: &Path, doc: &gltf::Document) -> Result<(), SceneError> {
    for buffer in doc.buffers() {
        let gltf::buffer::Source::Uri(uri) = buffer.source() else {
            continue;
        };
        if !uri.contains(':') && percent_decode(uri).is_none() {
            return Err(gltf_error(
                path,
                format!(
                    "buffer {} has a URI `{uri}` that is not UTF-8 once percent-decoded; fix the file name",
                    buffer.index()
                ),
            ));
        }
    }
    Ok(())
}

/// Percent-decodes `s` as the gltf crate does (a `%` without two hex digits stays as it is);
/// `None` when the result is not UTF-8.
fn percent_decode(s: &str) -> Option<String> {
    let bytes = s.as_bytes();
    let mut out = Vec::with_capacity(bytes.len());
    let mut i = 0;
    while i < bytes.len() {
        let hex = |k: usize| bytes.get(k).and_then(|&b| (b as char).to_digit(16));
        match (bytes[i], hex(i + 1), hex(i + 2)) {
            (b'%', Some(hi), Some(lo)) => {
                out.push((hi * 16 + lo) as u8);
                i += 3;
            }
            (b, _, _) => {
                out.push(b);
                i += 1;
            }
        }
    }
    String::from_utf8(out).ok()
}

struct Loader<'a> {
    path: &'a Path,
    buffers: &'a [gltf::buffer::Data],
    /// Meshes by (mesh index, primitive index), so instanced meshes are loaded once.
    cache: HashMap<(usize, usize), Arc<Mesh>>,
    parts: Vec<ObjectPart>,
}

impl Loader<'_> {
    fn add_node(
        &mut self,
        node: &gltf::Node,
        parent: Affine3A,
        depth: usize,
    ) -> Result<(), SceneError> {
        if depth > MAX_NODE_DEPTH {
            return Err(gltf_error(
                self.path,
                format!(
                    "has a node hierarchy deeper than {MAX_NODE_DEPTH} levels (a cycle?); fix the file"
                ),
            ));
        }
        let local = Mat4::from_cols_array_2d(&node.transform().matrix());
        if !local.is_finite() {
            return Err(gltf_error(
                self.path,
                format!(
                    "node {} has a non-finite transform; fix the file",
                    node.index()
                ),
            ));
        }
        let world = parent * Affine3A::from_mat4(local);
        if let Some(mesh) = node.mesh() {
            self.add_mesh(&mesh, world)?;
        }
        for child in node.children() {
            self.add_node(&child, world, depth + 1)?;
        }
        Ok(())
    }

    fn add_mesh(&mut self, mesh: &gltf::Mesh, world: Affine3A) -> Result<(), SceneError> {
        for prim in mesh.primitives() {
            if prim.mode() != Mode::Triangles {
                continue;
            }
            let key = (mesh.index(), prim.index());
            let m = match self.cache.get(&key) {
                Some(m) => m.clone(),
                None => {
                    let m = Arc::new(self.read_primitive(mesh, &prim)?);
                    self.cache.insert(key, m.clone());
                    m
                }
            };
            let [r, g, b, _] = prim.material().pbr_metallic_roughness().base_color_factor();
            let albedo = Vec3::new(r, g, b);
            let albedo = if albedo.is_finite() {
                albedo.clamp(Vec3::ZERO, Vec3::ONE)
            } else {
                Vec3::ONE
            };
            self.parts.push(ObjectPart {
                mesh: m,
                local: world,
                albedo,
            });
        }
        Ok(())
    }

    fn read_primitive(
        &self,
        mesh: &gltf::Mesh,
        prim: &gltf::Primitive,
    ) -> Result<Mesh, SceneError> {
        let name = format!(
            "{}#{}/{}",
            self.path
                .file_name()
                .map_or_else(String::new, |f| f.to_string_lossy().into_owned()),
            mesh.name()
                .map_or_else(|| mesh.index().to_string(), str::to_owned),
            prim.index()
        );
        let where_ = format!("mesh {} primitive {}", mesh.index(), prim.index());
        let Some(pos) = prim.get(&gltf::Semantic::Positions) else {
            return Err(gltf_error(
                self.path,
                format!("{where_} has no POSITION attribute"),
            ));
        };
        self.check_vec3(&pos, &where_, "POSITION")?;
        if let Some(n) = prim.get(&gltf::Semantic::Normals) {
            self.check_vec3(&n, &where_, "NORMAL")?;
        }
        let reader = prim.reader(|b| self.buffers.get(b.index()).map(|d| &d.0[..]));
        let positions: Vec<Vec3> = reader
            .read_positions()
            .ok_or_else(|| {
                gltf_error(
                    self.path,
                    format!("{where_}: POSITION data could not be read"),
                )
            })?
            .map(Vec3::from)
            .collect();
        let normals = reader
            .read_normals()
            .map(|n| n.map(Vec3::from).collect::<Vec<_>>());
        let indices = reader
            .read_indices()
            .map(|i| i.into_u32().collect::<Vec<_>>());
        Mesh::new(name, positions, normals, indices).map_err(|e| {
            gltf_error(
                self.path,
                format!("{where_} is not a valid triangle mesh: {e}"),
            )
        })
    }

    fn check_vec3(&self, a: &gltf::Accessor, where_: &str, what: &str) -> Result<(), SceneError> {
        if a.dimensions() != Dimensions::Vec3 || a.data_type() != DataType::F32 {
            return Err(gltf_error(
                self.path,
                format!(
                    "{where_}: {what} must be float VEC3 as glTF 2.0 requires, found {:?} {:?}",
                    a.data_type(),
                    a.dimensions()
                ),
            ));
        }
        Ok(())
    }
}

/// Merges parts into one world-space mesh (for a water surface given as a file): positions
/// by each part's transform, normals by its inverse transpose.
pub fn merge_parts(name: &str, parts: &[ObjectPart]) -> Result<Mesh, crate::mesh::MeshError> {
    let mut positions = Vec::new();
    let mut normals = Vec::new();
    let mut indices = Vec::new();
    for part in parts {
        let base = positions.len() as u32;
        let normal_matrix = glam::Mat3::from(part.local.matrix3).inverse().transpose();
        positions.extend(
            part.mesh
                .positions
                .iter()
                .map(|&p| part.local.transform_point3(p)),
        );
        normals.extend(part.mesh.normals.iter().map(|&n| normal_matrix * n));
        indices.extend(part.mesh.indices.iter().map(|&i| base + i));
    }
    Mesh::new(name, positions, Some(normals), Some(indices))
}
