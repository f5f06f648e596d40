//! glTF 2.0 loading (`.gltf` with external or embedded buffers, and `.glb`), including files
//! as tools write them: KHR_mesh_quantization and EXT_/KHR_meshopt_compression are read
//! (`accessor`, `data`), and EXT_mesh_gpu_instancing; KHR_draco_mesh_compression and other
//! unsupported required extensions are refused with a message that names them.
//!
//! Input: a file path. Output ([`GltfContent`]): one [`ObjectPart`] per triangle primitive
//! reachable from the default scene (every scene when there is no default; every mesh at
//! identity when the file has no scenes), each with its node transform composed down the
//! hierarchy (where quantizing tools put the dequantization scale and offset) and its
//! material's base colour factor as albedo; and the directional and spot lights
//! (KHR_lights_punctual) and perspective cameras of those nodes (`punctual`). Images are
//! never decoded. Primitives of other modes are skipped.

mod accessor;
mod data;
mod punctual;
#[cfg(test)]
mod tests;

use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use glam::{Affine3A, Mat4, Quat, Vec3};
use gltf::json::Value;
use gltf::mesh::Mode;

use self::data::Data;
use super::error::SceneError;
use super::model::{Camera, Light, ObjectPart};
use crate::mesh::Mesh;

/// Deeper node hierarchies than this are treated as cyclic (glTF forbids cycles, but a
/// malformed file must not overflow the stack).
const MAX_NODE_DEPTH: usize = 256;

/// Required extensions that the loader reads (Blender's exporter marks KHR_lights_punctual
/// required whenever it writes a light).
const READ_EXTENSIONS: &[&str] = &[
    "KHR_mesh_quantization",
    "EXT_meshopt_compression",
    "KHR_meshopt_compression",
    "KHR_lights_punctual",
    INSTANCING,
];

/// Required extensions that only change how images are stored or mapped: the loader never
/// decodes images, so it loads such files unchanged.
const IGNORED_EXTENSIONS: &[&str] = &[
    "KHR_texture_basisu",
    "EXT_texture_webp",
    "EXT_texture_avif",
    "KHR_texture_transform",
];

const DRACO: &str = "KHR_draco_mesh_compression";
const INSTANCING: &str = "EXT_mesh_gpu_instancing";

fn gltf_error(path: &Path, message: impl Into<String>) -> SceneError {
    SceneError::Gltf {
        path: path.to_owned(),
        message: message.into(),
    }
}

/// What a glTF file holds that a scene can use, in the file's world space.
#[derive(Clone, Debug, Default)]
pub struct GltfContent {
    /// The triangle primitives (see the module header).
    pub parts: Vec<ObjectPart>,
    /// Directional and spot lights (KHR_lights_punctual), by node name.
    pub lights: Vec<(String, Light)>,
    /// Perspective cameras, by node name, with +Y up (a camera's roll is dropped).
    pub cameras: Vec<(String, Camera)>,
    /// The lights and cameras that cannot be used, each with the reason (a point light, an
    /// orthographic camera, ...), for an error when a scene asks for one of them.
    pub unusable: Vec<String>,
}

/// Loads every triangle primitive of the glTF file at `path`; see the module header. A file
/// without triangles is an error.
pub fn load_gltf(path: &Path) -> Result<Vec<ObjectPart>, SceneError> {
    let content = load_gltf_content(path)?;
    if content.parts.is_empty() {
        return Err(gltf_error(
            path,
            "has no triangles (no mesh primitive of mode TRIANGLES in its scenes); export the geometry as triangles",
        ));
    }
    Ok(content.parts)
}

/// Loads the triangles, lights and cameras of the glTF file at `path` (possibly none of
/// them); see the module header and [`GltfContent`].
pub fn load_gltf_content(path: &Path) -> Result<GltfContent, SceneError> {
    let bytes = std::fs::read(path).map_err(|e| {
        gltf_error(
            path,
            format!("could not be read ({e}); paths are relative to the scene file's folder"),
        )
    })?;
    load_gltf_content_from_bytes(path, &bytes)
}

/// As [`load_gltf_content`], for the bytes of a `.gltf` or `.glb` file already in memory;
/// `path` names it in errors and its folder is where external buffers are looked up.
pub fn load_gltf_content_from_bytes(path: &Path, bytes: &[u8]) -> Result<GltfContent, SceneError> {
    // The gltf crate indexes a few slices directly; a malformed file must become an error,
    // never a panic that takes the application down.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        load_gltf_bytes(path, bytes)
    }))
    .unwrap_or_else(|_| {
        Err(gltf_error(
            path,
            "is malformed (the glTF reader failed on it); re-export the file",
        ))
    })
}

fn load_gltf_bytes(path: &Path, bytes: &[u8]) -> Result<GltfContent, SceneError> {
    let parse_error = |e: &dyn std::fmt::Display| {
        gltf_error(
            path,
            format!("could not be parsed: {e}; check that it is valid glTF 2.0"),
        )
    };
    let (json, blob) = if bytes.starts_with(b"glTF") {
        // The glTF reader subtracts the header's 12 bytes from the length it declares
        // without checking (found by fuzzing): a shorter claim is refused here.
        let declared = bytes
            .get(8..12)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]));
        if declared.is_none_or(|n| n < 12) {
            return Err(parse_error(
                &"its GLB header is truncated or declares fewer bytes than the header's own 12",
            ));
        }
        let glb = gltf::Glb::from_slice(bytes).map_err(|e| parse_error(&e))?;
        (glb.json, glb.bin.map(|b| b.into_owned()))
    } else {
        (std::borrow::Cow::Borrowed(bytes), None)
    };
    // The typed document for the structure, and the raw JSON for the extension objects that
    // the gltf crate drops (EXT_meshopt_compression's, KHR_draco_mesh_compression's).
    let root: gltf::json::Root =
        gltf::json::deserialize::from_slice(&json).map_err(|e| parse_error(&e))?;
    let raw: Value = gltf::json::deserialize::from_slice(&json).map_err(|e| parse_error(&e))?;
    check_required_extensions(path, &root)?;
    validate(path, &root)?;
    let base = path.parent().unwrap_or(Path::new("."));
    let buffers = load_buffers(path, base, &root, &raw, blob)?;
    let doc = gltf::Document::from_json_without_validation(root);
    let data = Data::new(doc.as_json(), &raw, buffers);

    let mut loader = Loader {
        path,
        data: &data,
        json: doc.as_json(),
        raw: &raw,
        cache: HashMap::new(),
        content: GltfContent::default(),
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
    Ok(loader.content)
}

/// The refusal of a Draco-compressed file, with the command that writes a copy this loader
/// reads (gltf-transform decodes Draco when it reads a file and writes what it holds).
fn draco_error(path: &Path) -> SceneError {
    let name = path.file_name().map_or_else(
        || "model.glb".to_owned(),
        |f| f.to_string_lossy().into_owned(),
    );
    let stem = path
        .file_stem()
        .map_or_else(|| "model".to_owned(), |f| f.to_string_lossy().into_owned());
    gltf_error(
        path,
        format!(
            "uses {DRACO}, which this loader does not decode; write an uncompressed copy with \
             `npx @gltf-transform/cli copy {name} {stem}-uncompressed.glb` (or a \
             meshopt-compressed one, which loads too, with \
             `npx @gltf-transform/cli meshopt {name} {stem}-meshopt.glb`) and load that"
        ),
    )
}

/// Refuses a file that requires an extension the loader neither reads nor may ignore.
fn check_required_extensions(path: &Path, root: &gltf::json::Root) -> Result<(), SceneError> {
    for ext in &root.extensions_required {
        if ext == DRACO {
            return Err(draco_error(path));
        }
        if !READ_EXTENSIONS.contains(&ext.as_str()) && !IGNORED_EXTENSIONS.contains(&ext.as_str()) {
            return Err(gltf_error(
                path,
                format!(
                    "requires the glTF extension `{ext}`, which this loader does not support \
                     (it reads {}, and ignores {}, as it decodes no images); re-export the model \
                     without `{ext}`",
                    READ_EXTENSIONS.join(", "),
                    IGNORED_EXTENSIONS.join(", ")
                ),
            ));
        }
    }
    Ok(())
}

/// The gltf crate's structural checks (indices in range, enum values known, ...), less the
/// ones this loader handles itself: required extensions (checked above), POSITION bounds
/// (never used) and, in a file that uses Draco, accessors without data (refused when read).
fn validate(path: &Path, root: &gltf::json::Root) -> Result<(), SceneError> {
    use gltf::json::validation::{Error, Validate};
    let draco_used = root.extensions_used.iter().any(|e| e == DRACO);
    let mut errors = Vec::new();
    // The crate's POSITION check indexes the accessors before their indices are checked (a
    // panic); attribute indices are checked here first.
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            for (semantic, a) in &prim.attributes {
                if a.value() >= root.accessors.len() {
                    errors.push(format!(
                        "meshes[{m}].primitives[{p}].attributes[\"{}\"]: {}",
                        match semantic {
                            gltf::json::validation::Checked::Valid(s) => s.to_string(),
                            gltf::json::validation::Checked::Invalid => "?".to_owned(),
                        },
                        Error::IndexOutOfBounds
                    ));
                }
            }
        }
    }
    if errors.is_empty() {
        root.validate(root, gltf::json::Path::new, &mut |p, e| {
            let p = p().to_string();
            let handled = match e {
                Error::Unsupported => true,
                _ if p.ends_with(".min") || p.ends_with(".max") => true,
                Error::Missing if draco_used => {
                    p.starts_with("accessors[") && p.ends_with(".bufferView")
                }
                _ => false,
            };
            if !handled {
                errors.push(format!("{p}: {e}"));
            }
        });
    }
    match errors.as_slice() {
        [] => Ok(()),
        [first, rest @ ..] => Err(gltf_error(
            path,
            format!(
                "is not valid glTF 2.0 ({first}{}); fix or re-export the file",
                match rest.len() {
                    0 => String::new(),
                    n => format!(", and {n} more"),
                }
            ),
        )),
    }
}

/// The bytes of every buffer, `None` for meshopt compression fallback buffers, which
/// are not loaded (their data, if any, only repeats what the compressed views hold).
fn load_buffers(
    path: &Path,
    base: &Path,
    root: &gltf::json::Root,
    raw: &Value,
    blob: Option<Vec<u8>>,
) -> Result<Vec<Option<Vec<u8>>>, SceneError> {
    let fallback: Vec<bool> = (0..root.buffers.len())
        .map(|i| data::is_fallback_buffer(raw, i))
        .collect();
    // The gltf crate loads every buffer; fallback buffers become empty embedded ones.
    let mut stripped = root.clone();
    for (buffer, _) in stripped
        .buffers
        .iter_mut()
        .zip(&fallback)
        .filter(|(_, f)| **f)
    {
        buffer.uri = Some("data:application/octet-stream;base64,".to_owned());
        buffer.byte_length = 0u64.into();
    }
    let doc = gltf::Document::from_json_without_validation(stripped);
    check_buffer_uris(path, &doc)?;
    let buffers = gltf::import_buffers(&doc, Some(base), blob)
        .map_err(|e| gltf_error(path, format!("has a buffer that could not be loaded: {e}")))?;
    Ok(buffers
        .into_iter()
        .zip(fallback)
        .map(|(data, fallback)| (!fallback).then_some(data.0))
        .collect())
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
    data: &'a Data<'a>,
    json: &'a gltf::json::Root,
    raw: &'a Value,
    /// Meshes by (mesh index, primitive index), so instanced meshes are loaded once.
    cache: HashMap<(usize, usize), Arc<Mesh>>,
    content: GltfContent,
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
            match self.instances(node)? {
                Some(instances) => {
                    for instance in instances {
                        self.add_mesh(&mesh, world * instance)?;
                    }
                }
                None => self.add_mesh(&mesh, world)?,
            }
        }
        let c = &mut self.content;
        match punctual::light(node, world, self.raw) {
            Some(Ok(light)) => c.lights.push(light),
            Some(Err(why)) => c.unusable.push(why),
            None => {}
        }
        match punctual::camera(node, world) {
            Some(Ok(camera)) => c.cameras.push(camera),
            Some(Err(why)) => c.unusable.push(why),
            None => {}
        }
        for child in node.children() {
            self.add_node(&child, world, depth + 1)?;
        }
        Ok(())
    }

    /// The instance transforms of `node`'s mesh (EXT_mesh_gpu_instancing), applied after the
    /// node's own; `None` when the node has none.
    fn instances(&self, node: &gltf::Node) -> Result<Option<Vec<Affine3A>>, SceneError> {
        let Some(attributes) = self
            .raw
            .get("nodes")
            .and_then(|n| n.get(node.index()))
            .and_then(|n| data::extension(n, INSTANCING))
            .and_then(|e| e.get("attributes"))
        else {
            return Ok(None);
        };
        let error = |e: String| {
            gltf_error(
                self.path,
                format!("node {} ({INSTANCING}): {e}", node.index()),
            )
        };
        let read = |name: &str| -> Result<Option<Vec<[f32; 4]>>, SceneError> {
            let Some(index) = attributes.get(name) else {
                return Ok(None);
            };
            let index = index
                .as_u64()
                .ok_or_else(|| error(format!("{name} is not an accessor index; fix the file")))?
                as usize;
            let values = if name == "ROTATION" {
                accessor::read_vec::<4>(self.data, self.json, index)
            } else {
                accessor::read_vec::<3>(self.data, self.json, index)
                    .map(|v| v.into_iter().map(|[x, y, z]| [x, y, z, 0.0]).collect())
            };
            values.map(Some).map_err(|e| error(format!("{name}: {e}")))
        };
        let translations = read("TRANSLATION")?;
        let rotations = read("ROTATION")?;
        let scales = read("SCALE")?;
        let counts: Vec<usize> = [&translations, &rotations, &scales]
            .into_iter()
            .flatten()
            .map(Vec::len)
            .collect();
        let Some(&count) = counts.first() else {
            return Err(error(
                "has no TRANSLATION, ROTATION or SCALE attribute; fix the file".to_owned(),
            ));
        };
        if counts.iter().any(|&c| c != count) {
            return Err(error(format!(
                "its attributes have different counts ({counts:?}); fix the file"
            )));
        }
        let at = |v: &Option<Vec<[f32; 4]>>, i: usize, default: [f32; 4]| {
            v.as_ref().map_or(default, |v| v[i])
        };
        (0..count)
            .map(|i| {
                let [tx, ty, tz, _] = at(&translations, i, [0.0; 4]);
                let [sx, sy, sz, _] = at(&scales, i, [1.0; 4]);
                let q = Quat::from_array(at(&rotations, i, [0.0, 0.0, 0.0, 1.0]));
                let (t, s) = (Vec3::new(tx, ty, tz), Vec3::new(sx, sy, sz));
                if !(t.is_finite() && s.is_finite() && q.is_finite() && q.length() > 1e-6) {
                    return Err(error(format!(
                        "instance {i} has a non-finite or degenerate transform; fix the file"
                    )));
                }
                Ok(Affine3A::from_scale_rotation_translation(
                    s,
                    q.normalize(),
                    t,
                ))
            })
            .collect::<Result<Vec<_>, _>>()
            .map(Some)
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
            self.content.parts.push(ObjectPart {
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
        let draco = self
            .raw
            .get("meshes")
            .and_then(|m| m.get(mesh.index()))
            .and_then(|m| m.get("primitives"))
            .and_then(|p| p.get(prim.index()))
            .and_then(|p| data::extension(p, DRACO))
            .is_some();
        if draco && pos.view().is_none() && pos.sparse().is_none() {
            return Err(draco_error(self.path));
        }
        let error = |what: &str, e: String| gltf_error(self.path, format!("{where_}: {what}: {e}"));
        let positions = accessor::read_vec3(self.data, self.json, pos.index())
            .map_err(|e| error("POSITION", e))?;
        let normals = match prim.get(&gltf::Semantic::Normals) {
            Some(n) => Some(
                accessor::read_vec3(self.data, self.json, n.index())
                    .map_err(|e| error("NORMAL", e))?,
            ),
            None => None,
        };
        let indices = match prim.indices() {
            Some(i) => Some(
                accessor::read_indices(self.data, self.json, i.index())
                    .map_err(|e| error("indices", e))?,
            ),
            None => None,
        };
        Mesh::new(name, positions, normals, indices).map_err(|e| {
            gltf_error(
                self.path,
                format!("{where_} is not a valid triangle mesh: {e}"),
            )
        })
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
