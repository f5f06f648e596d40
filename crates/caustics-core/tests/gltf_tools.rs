//! glTF files as gltfpack and gltf-transform write them (tests/scenes/assets/tools/, whose
//! README lists the commands): each loads, and its world-space triangles match those of the
//! uncompressed source model within the quantization step; Draco, unknown required
//! extensions and lying sizes are refused with messages that say why.

use std::path::{Path, PathBuf};

use caustics_core::glam::{Mat3, Vec3};
use caustics_core::scene::{ObjectPart, SceneError, load_gltf};

fn tools() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/assets/tools")
}

/// A fresh, empty folder under the system temp folder for this test.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("caustics-gltf-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A vertex in world space with its part's albedo.
struct Vertex {
    position: Vec3,
    normal: Vec3,
    albedo: Vec3,
}

/// The world-space content of a loaded file.
struct World {
    vertices: Vec<Vertex>,
    triangles: usize,
    area: f32,
    /// The smallest altitude of any triangle, metres.
    min_altitude: f32,
    min: Vec3,
    max: Vec3,
}

fn world(parts: &[ObjectPart]) -> World {
    let mut w = World {
        vertices: Vec::new(),
        triangles: 0,
        area: 0.0,
        min_altitude: f32::INFINITY,
        min: Vec3::INFINITY,
        max: Vec3::NEG_INFINITY,
    };
    for part in parts {
        let normal_matrix = Mat3::from(part.local.matrix3).inverse().transpose();
        let positions: Vec<Vec3> = part
            .mesh
            .positions
            .iter()
            .map(|&p| part.local.transform_point3(p))
            .collect();
        for (&position, &n) in positions.iter().zip(&part.mesh.normals) {
            w.min = w.min.min(position);
            w.max = w.max.max(position);
            w.vertices.push(Vertex {
                position,
                normal: (normal_matrix * n).normalize(),
                albedo: part.albedo,
            });
        }
        for t in part.mesh.indices.chunks(3) {
            let [a, b, c] = [0, 1, 2].map(|k| positions[t[k] as usize]);
            let area = 0.5 * (b - a).cross(c - a).length();
            let longest = (b - a).length().max((c - b).length()).max((a - c).length());
            w.area += area;
            w.min_altitude = w.min_altitude.min(2.0 * area / longest);
            w.triangles += 1;
        }
    }
    w
}

/// How far `file`'s content is from `source`'s.
#[derive(Debug)]
struct Errors {
    /// Largest distance from a vertex of either to the nearest vertex of the other, metres.
    position: f32,
    /// Largest difference of a bounding-box coordinate, metres.
    bounds: f32,
    /// Relative difference of the total surface area.
    area: f32,
    /// Largest angle between a vertex normal and the nearest matching source normal, degrees.
    normal_deg: f32,
}

fn compare(source: &World, file: &World, position_tolerance: f32) -> Errors {
    let nearest = |p: Vec3, of: &World| {
        of.vertices
            .iter()
            .map(|v| v.position.distance(p))
            .fold(f32::INFINITY, f32::min)
    };
    let position = file
        .vertices
        .iter()
        .map(|v| nearest(v.position, source))
        .chain(source.vertices.iter().map(|v| nearest(v.position, file)))
        .fold(0.0, f32::max);
    // Box corners carry three normals (flat shading): compare with the best-matching source
    // vertex at the same place, which must also have the same albedo (the same part).
    let normal_deg = file
        .vertices
        .iter()
        .map(|v| {
            source
                .vertices
                .iter()
                .filter(|s| s.position.distance(v.position) <= position_tolerance)
                .inspect(|s| assert!(s.albedo.abs_diff_eq(v.albedo, 1e-6), "albedo"))
                .map(|s| s.normal.dot(v.normal).clamp(-1.0, 1.0).acos().to_degrees())
                .fold(f32::INFINITY, f32::min)
        })
        .fold(0.0, f32::max);
    Errors {
        position,
        bounds: (source.min - file.min)
            .abs()
            .max((source.max - file.max).abs())
            .max_element(),
        area: (file.area / source.area - 1.0).abs(),
        normal_deg,
    }
}

fn load(name: &str) -> Vec<ObjectPart> {
    load_gltf(&tools().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Each tool-made fixture loads with the source's 132 triangles and two materials and, in
/// world space, the source's vertices within one step of 14-bit quantization of the model's
/// extent (all tools here quantize positions to 14 bits: gltfpack over the whole scene,
/// gltf-transform and Draco per mesh, which is finer), so 5.71 m / 16383 = 0.349 mm. The total
/// area may change by at most 2 steps over the smallest triangle altitude (relative), and
/// normals by three 8-bit steps, 3 atan(1/127) = 1.35 degrees. Measured (largest vertex
/// distance and bounding-box difference in mm, relative area difference, normal angle):
/// - gltfpack, 14-bit UNSIGNED_SHORT positions, 8-bit normals: 0.248, 0.072, 6.1e-6, 0.25 deg
/// - gltfpack -cc, the same through EXT_meshopt_compression with OCTAHEDRAL normals: 0.248,
///   0.072, 6.0e-6, 0.75 deg
/// - gltfpack -cc -ce khr, the same through KHR_meshopt_compression (version 1 vertex
///   codec): identical to -cc
/// - gltfpack -cf, EXT_meshopt_compression only used, plain 8-bit normals: 0.248, 0.072,
///   6.1e-6, 0.25 deg
/// - gltf-transform meshopt, 14 bits in normalized SHORT, OCTAHEDRAL 8-bit normals: 0.145,
///   0.134, 9.7e-5, 0.75 deg
/// - gltf-transform quantize, 14 bits in normalized SHORT, 10-bit normals: 0.145, 0.134,
///   9.7e-5, 0.074 deg
/// - gltf-transform copy of the Draco file (floats as Draco's quantization left them): 0.139,
///   0.049, 4.5e-5, 0.11 deg
#[test]
fn tool_made_files_match_the_source_within_the_quantization_step() {
    let source = world(&load("source.gltf"));
    assert_eq!(source.triangles, 132);
    let extent = (source.max - source.min).max_element();
    let step = extent / ((1 << 14) - 1) as f32;
    let area_tolerance = 2.0 * step / source.min_altitude;
    let normal_tolerance = 3.0 * (1.0f32 / 127.0).atan().to_degrees();
    for name in [
        "gltfpack.glb",
        "gltfpack_cc.glb",
        "gltfpack_cc_khr.glb",
        "gltfpack_cf.glb",
        "gltf_transform_meshopt.glb",
        "gltf_transform_quantize.glb",
        "gltf_transform_draco_copy.glb",
    ] {
        let parts = load(name);
        let file = world(&parts);
        assert_eq!(file.triangles, source.triangles, "{name}");
        let e = compare(&source, &file, step);
        eprintln!("{name}: step {step} m, area tolerance {area_tolerance}: {e:?}");
        assert!(e.position <= step, "{name}: {e:?}");
        assert!(e.bounds <= step, "{name}: {e:?}");
        assert!(e.area <= area_tolerance, "{name}: {e:?}");
        assert!(e.normal_deg <= normal_tolerance, "{name}: {e:?}");
    }
}

/// The box of source.gltf under four nodes (instances.gltf), made into EXT_mesh_gpu_instancing
/// by the tools: gltfpack stores instance rotations as normalized SHORT, or with `-cc` through
/// meshopt's QUATERNION filter at 12 bits (its `-ar` default; translations and scales through
/// EXPONENTIAL); gltf-transform keeps floats and does not mark the extension required, so a
/// loader that ignored it would show one box instead of four. The tolerance is one 14-bit
/// step of the extent (9.12 m / 16383 = 0.56 mm) plus, for a K-bit rotation, its angle error
/// sqrt(3) / (2^(K-1) - 1) times the largest instance's bounding-box diagonal (5.03 m): 0.82 mm
/// at 16 bits, 4.8 mm at 12, 0.56 mm for floats. Measured (largest vertex distance and
/// bounding-box difference in mm, relative area difference, normal angle):
/// - gltfpack -mi: 0.035, 0.013, 0, 0 deg
/// - gltfpack -cc -mi: 1.01, 0.42, 2.5e-5, 0.028 deg (the 12-bit rotation: meshoptimizer's own
///   JavaScript decoder, through gltf-transform, gives the same instance transforms)
/// - gltf-transform instance: 0.0012, 0.0012, 0, 0 deg
#[test]
fn instanced_files_match_the_source_instances() {
    let source_parts = load("instances.gltf");
    let source = world(&source_parts);
    assert_eq!(source.triangles, 48);
    let extent = (source.max - source.min).max_element();
    let step = extent / ((1 << 14) - 1) as f32;
    let diagonal = source_parts
        .iter()
        .map(|p| {
            let w = world(std::slice::from_ref(p));
            w.max.distance(w.min)
        })
        .fold(0.0, f32::max);
    let normal_tolerance = 3.0 * (1.0f32 / 127.0).atan().to_degrees();
    for (name, rotation_bits) in [
        ("gltfpack_instances.glb", 16),
        ("gltfpack_cc_instances.glb", 12),
        ("gltf_transform_instances.glb", 24),
    ] {
        let parts = load(name);
        assert_eq!(parts.len(), 4, "{name}");
        let file = world(&parts);
        assert_eq!(file.triangles, source.triangles, "{name}");
        let angle = 3f32.sqrt() / ((1 << (rotation_bits - 1)) - 1) as f32;
        let tolerance = step + angle * diagonal;
        let area_tolerance = 2.0 * tolerance / source.min_altitude;
        let e = compare(&source, &file, tolerance);
        eprintln!("{name}: tolerance {tolerance} m, area tolerance {area_tolerance}: {e:?}");
        assert!(e.position <= tolerance, "{name}: {e:?}");
        assert!(e.bounds <= tolerance, "{name}: {e:?}");
        assert!(e.area <= area_tolerance, "{name}: {e:?}");
        assert!(e.normal_deg <= normal_tolerance, "{name}: {e:?}");
    }
}

/// A file compressed with a fallback (`gltfpack -cf`) loads without its fallback file, which
/// only loaders without meshopt support read.
#[test]
fn fallback_buffers_are_not_read() {
    let dir = temp_dir("fallback");
    std::fs::copy(tools().join("gltfpack_cf.glb"), dir.join("alone.glb")).unwrap();
    let parts = load_gltf(&dir.join("alone.glb")).unwrap();
    assert_eq!(world(&parts).triangles, 132);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A scene file takes tool-made files as objects and as the water surface.
#[test]
fn scene_files_use_tool_made_files() {
    let text = r#"
[camera]
position = [0, 1, -5]
look_at = [0, 0, 0]

[light]
direction = [0, -2, 0]

[water]
size = [4, 4]
surface = "mesh"
path = "gltf_transform_meshopt.glb"

[[object]]
mesh = "gltfpack_cc.glb"

[[object]]
mesh = "gltfpack_cc_instances.glb"
"#;
    let scene = caustics_core::scene::parse(text, &tools(), "tools.toml").unwrap();
    assert_eq!(scene.objects[0].parts.len(), 2);
    assert_eq!(scene.objects[1].parts.len(), 4);
    let caustics_core::scene::SurfaceKind::Mesh { mesh, .. } = &scene.water.surface else {
        panic!("{:?}", scene.water.surface)
    };
    assert_eq!(mesh.triangle_count(), 132);
    let e = caustics_core::scene::parse(
        &text.replace("gltfpack_cc.glb", "gltf_transform_draco.glb"),
        &tools(),
        "tools.toml",
    )
    .unwrap_err();
    assert!(e.to_string().contains("KHR_draco_mesh_compression"), "{e}");
}

/// The JSON chunk (as text) and the BIN chunk of a GLB file.
fn glb_chunks(bytes: &[u8]) -> (String, Vec<u8>) {
    let len = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
    let json_len = len(12);
    let json = String::from_utf8(bytes[20..20 + json_len].to_vec()).unwrap();
    let bin_at = 20 + json_len;
    let bin = bytes[bin_at + 8..bin_at + 8 + len(bin_at)].to_vec();
    (json, bin)
}

fn glb(json: &str, bin: &[u8]) -> Vec<u8> {
    let mut json = json.as_bytes().to_vec();
    json.resize(json.len().next_multiple_of(4), b' ');
    let mut bin = bin.to_vec();
    bin.resize(bin.len().next_multiple_of(4), 0);
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend(b"glTF");
    out.extend(2u32.to_le_bytes());
    out.extend((total as u32).to_le_bytes());
    out.extend((json.len() as u32).to_le_bytes());
    out.extend(b"JSON");
    out.extend(json);
    out.extend((bin.len() as u32).to_le_bytes());
    out.extend(b"BIN\0");
    out.extend(bin);
    out
}

/// `fixture`'s JSON with `from` replaced by `to` (which must occur), written to `dir/name`.
fn edited(dir: &Path, fixture: &str, name: &str, from: &str, to: &str) -> PathBuf {
    let bytes = std::fs::read(tools().join(fixture)).unwrap();
    let path = dir.join(name);
    if fixture.ends_with(".glb") {
        let (json, bin) = glb_chunks(&bytes);
        assert!(json.contains(from), "{fixture} lacks {from}");
        std::fs::write(&path, glb(&json.replacen(from, to, 1), &bin)).unwrap();
    } else {
        let text = String::from_utf8(bytes).unwrap();
        assert!(text.contains(from), "{fixture} lacks {from}");
        std::fs::write(&path, text.replacen(from, to, 1)).unwrap();
    }
    path
}

fn message(path: &Path) -> String {
    match load_gltf(path) {
        Err(e @ SceneError::Gltf { .. }) => e.to_string(),
        other => panic!("{}: expected a glTF error, got {other:?}", path.display()),
    }
}

#[test]
fn draco_is_refused_with_the_command_that_writes_an_uncompressed_copy() {
    let e = message(&tools().join("gltf_transform_draco.glb"));
    assert!(e.contains("KHR_draco_mesh_compression"), "{e}");
    assert!(
        e.contains("`npx @gltf-transform/cli copy gltf_transform_draco.glb gltf_transform_draco-uncompressed.glb`"),
        "{e}"
    );
    assert!(!e.contains("valid glTF"), "{e}");
    // Used without being required, Draco leaves accessors without data: the same message.
    let dir = temp_dir("draco");
    let path = edited(
        &dir,
        "gltf_transform_draco.glb",
        "optional.glb",
        r#","extensionsRequired":["KHR_draco_mesh_compression"]"#,
        "",
    );
    let e = message(&path);
    assert!(
        e.contains("KHR_draco_mesh_compression") && e.contains("copy optional.glb"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unsupported_required_extensions_are_named_not_called_invalid() {
    let dir = temp_dir("extensions");
    let required = |ext: &str| {
        format!("\"extensionsUsed\": [\"{ext}\"], \"extensionsRequired\": [\"{ext}\"], \"asset\":")
    };
    let path = edited(
        &dir,
        "source.gltf",
        "made_up.gltf",
        "\"asset\":",
        &required("EXT_made_up"),
    );
    let e = message(&path);
    assert!(
        e.contains("requires the glTF extension `EXT_made_up`"),
        "{e}"
    );
    assert!(!e.contains("valid glTF") && !e.contains("parsed"), "{e}");
    // Extensions that only concern images are ignored: the geometry loads.
    let path = edited(
        &dir,
        "source.gltf",
        "basisu.gltf",
        "\"asset\":",
        &required("KHR_texture_basisu"),
    );
    assert_eq!(world(&load_gltf(&path).unwrap()).triangles, 132);
    // Truly invalid structure is still reported as such.
    let path = edited(
        &dir,
        "source.gltf",
        "index.gltf",
        "\"POSITION\": 3",
        "\"POSITION\": 99",
    );
    let e = message(&path);
    assert!(
        e.contains("is not valid glTF 2.0") && e.contains("POSITION"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn lying_or_truncated_sizes_are_errors_not_allocations() {
    let dir = temp_dir("sizes");
    let cases = [
        // An accessor claiming four billion vertices in a 3 KB file.
        (
            "gltfpack.glb",
            r#""count":62,"#,
            r#""count":4000000000,"#,
            "claims 4000000000 elements",
        ),
        // A compressed view claiming four billion vertices.
        (
            "gltfpack_cc.glb",
            r#""mode":"ATTRIBUTES","count":86"#,
            r#""mode":"ATTRIBUTES","count":4000000000"#,
            "more than the codec can encode",
        ),
        // Compressed data cut short.
        (
            "gltfpack_cc.glb",
            r#""byteLength":482,"#,
            r#""byteLength":100,"#,
            "could not be decoded",
        ),
        // A stride meshoptimizer would assert on (aborting the process) if it were called.
        (
            "gltfpack_cc.glb",
            r#""byteLength":482,"byteStride":8"#,
            r#""byteLength":482,"byteStride":6"#,
            "byteStride 6",
        ),
        // An uncompressed view in the fallback buffer, which has no data.
        (
            "gltfpack_cc.glb",
            r#","extensions":{"EXT_meshopt_compression":{"buffer":0,"byteOffset":680"#,
            r#","unused":{"EXT_meshopt_compression":{"buffer":0,"byteOffset":680"#,
            "fallback buffer",
        ),
        // A view beyond the end of its buffer.
        (
            "gltfpack.glb",
            r#""byteOffset":1032,"byteLength":792"#,
            r#""byteOffset":1032,"byteLength":7920"#,
            "beyond the end of buffer 0",
        ),
        // A filter of a later meshoptimizer (KHR_meshopt_compression's COLOR).
        (
            "gltfpack_cc.glb",
            r#""filter":"OCTAHEDRAL""#,
            r#""filter":"COLOR""#,
            "has filter `COLOR`, which this loader does not decode",
        ),
        // Instance attributes of different counts, and an instance count beyond the data.
        (
            "gltfpack_instances.glb",
            r#""bufferView":3,"byteOffset":0,"componentType":5126,"count":4,"#,
            r#""bufferView":3,"byteOffset":0,"componentType":5126,"count":3,"#,
            "(EXT_mesh_gpu_instancing): its attributes have different counts ([3, 4, 4])",
        ),
        (
            "gltfpack_instances.glb",
            r#""bufferView":3,"byteOffset":0,"componentType":5126,"count":4,"#,
            r#""bufferView":3,"byteOffset":0,"componentType":5126,"count":4000000000,"#,
            "TRANSLATION: accessor 3 claims 4000000000 elements",
        ),
    ];
    for (i, (fixture, from, to, expected)) in cases.into_iter().enumerate() {
        let e = message(&edited(&dir, fixture, &format!("case{i}.glb"), from, to));
        assert!(e.contains(expected), "case {i}: {e}");
    }
    // A file cut in half.
    let bytes = std::fs::read(tools().join("gltfpack_cc.glb")).unwrap();
    let path = dir.join("half.glb");
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    message(&path);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A sparse POSITION accessor over a buffer view, and one without, over a triangle.
#[test]
fn sparse_accessors_are_read() {
    let dir = temp_dir("sparse");
    let mut bin = Vec::new();
    for v in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]] {
        bin.extend(v.iter().flat_map(|c| c.to_le_bytes()));
    }
    bin.extend([1u8, 0, 0, 0]); // sparse index 1 (UNSIGNED_BYTE), padded
    bin.extend([5.0f32, 0.0, 0.0].iter().flat_map(|c| c.to_le_bytes()));
    bin.extend([1u16, 2].iter().flat_map(|c| c.to_le_bytes())); // sparse indices 1, 2
    for v in [[2.0f32, 0.0, 0.0], [0.0, 0.0, -2.0]] {
        bin.extend(v.iter().flat_map(|c| c.to_le_bytes()));
    }
    std::fs::write(dir.join("sparse.bin"), &bin).unwrap();
    let json = |second_count: u64| {
        format!(
            r#"{{"asset":{{"version":"2.0"}},"buffers":[{{"byteLength":{len},"uri":"sparse.bin"}}],
            "bufferViews":[{{"buffer":0,"byteLength":36}},{{"buffer":0,"byteOffset":36,"byteLength":4}},
              {{"buffer":0,"byteOffset":40,"byteLength":12}},{{"buffer":0,"byteOffset":52,"byteLength":4}},
              {{"buffer":0,"byteOffset":56,"byteLength":24}}],
            "accessors":[
              {{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","sparse":{{"count":1,
                "indices":{{"bufferView":1,"componentType":5121}},"values":{{"bufferView":2}}}}}},
              {{"componentType":5126,"count":{second_count},"type":"VEC3","sparse":{{"count":2,
                "indices":{{"bufferView":3,"componentType":5123}},"values":{{"bufferView":4}}}}}}],
            "meshes":[{{"primitives":[{{"attributes":{{"POSITION":0}}}}]}},
              {{"primitives":[{{"attributes":{{"POSITION":1}}}}]}}]}}"#,
            len = bin.len()
        )
    };
    let path = dir.join("sparse.gltf");
    std::fs::write(&path, json(3)).unwrap();
    let parts = load_gltf(&path).unwrap();
    assert_eq!(
        parts[0].mesh.positions,
        [Vec3::ZERO, Vec3::new(5.0, 0.0, 0.0), Vec3::NEG_Z]
    );
    assert_eq!(
        parts[1].mesh.positions,
        [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 0.0, -2.0)
        ]
    );
    // Without a buffer view, a count is only a claim: a huge one is refused.
    std::fs::write(&path, json(4_000_000_000)).unwrap();
    let e = message(&path);
    assert!(
        e.contains("claims 4000000000 elements without a buffer view"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Deterministic mutations of the compressed and quantized fixtures (numbers in the JSON set
/// to edge values, meshopt modes and filters swapped, bytes of the binary chunk changed)
/// load or fail with a message; none panics inside the loader (which would read "is
/// malformed") or aborts in meshoptimizer. A run of 60,000 such files found one panic, an
/// overflow while formatting an error, since fixed.
#[test]
fn mutated_files_are_errors_not_panics() {
    struct XorShift(u64);
    impl XorShift {
        fn below(&mut self, n: usize) -> usize {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 % n as u64) as usize
        }
    }
    const NUMBERS: &[&str] = &[
        "0",
        "1",
        "2",
        "3",
        "4",
        "6",
        "8",
        "255",
        "256",
        "65535",
        "65536",
        "2147483647",
        "4294967295",
        "4294967296",
        "18446744073709551615",
    ];
    const WORDS: &[&str] = &[
        "\"ATTRIBUTES\"",
        "\"TRIANGLES\"",
        "\"INDICES\"",
        "\"OCTAHEDRAL\"",
        "\"QUATERNION\"",
        "\"EXPONENTIAL\"",
        "\"NONE\"",
    ];
    let dir = temp_dir("mutations");
    let mut rng = XorShift(0x9e37_79b9_7f4a_7c15);
    let mut loaded = 0;
    for fixture in [
        "gltfpack.glb",
        "gltfpack_cc.glb",
        "gltf_transform_meshopt.glb",
        "gltf_transform_quantize.glb",
        "gltfpack_cc_instances.glb",
    ] {
        let (json, bin) = glb_chunks(&std::fs::read(tools().join(fixture)).unwrap());
        let numbers: Vec<(usize, usize)> = json
            .match_indices(|c: char| c.is_ascii_digit())
            .map(|(i, _)| i)
            .filter(|&i| i == 0 || !json.as_bytes()[i - 1].is_ascii_digit())
            .map(|i| {
                (
                    i,
                    i + json[i..].find(|c: char| !c.is_ascii_digit()).unwrap(),
                )
            })
            .collect();
        for i in 0..300 {
            let (start, end) = numbers[rng.below(numbers.len())];
            let mut json = json.clone();
            json.replace_range(start..end, NUMBERS[rng.below(NUMBERS.len())]);
            let from = WORDS[rng.below(WORDS.len())];
            if let Some(at) = json.find(from).filter(|_| rng.below(2) == 0) {
                json.replace_range(at..at + from.len(), WORDS[rng.below(WORDS.len())]);
            }
            let mut bin = bin.clone();
            if rng.below(3) == 0 {
                let at = rng.below(bin.len());
                bin[at] = rng.below(256) as u8;
            }
            let path = dir.join(format!("{fixture}-{i}.glb"));
            std::fs::write(&path, glb(&json, &bin)).unwrap();
            match load_gltf(&path) {
                Ok(_) => loaded += 1,
                Err(e) => assert!(!e.to_string().contains("is malformed"), "{e}"),
            }
        }
    }
    // Many mutations are harmless (a changed min/max, target or colour): some files load.
    assert!(loaded > 0);
    let _ = std::fs::remove_dir_all(&dir);
}
