//! Lights and cameras of a file written by Blender's glTF exporter
//! (tests/scenes/assets/tools/blender_scene.glb, made by make_blender_scene.py there).

use std::f32::consts::PI;
use std::path::{Path, PathBuf};

use glam::{Mat3, Vec3};

use super::{GltfContent, load_gltf_content};
use crate::scene::{Camera, Light};

fn blender_scene() -> (PathBuf, GltfContent) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/scenes/assets/tools/blender_scene.glb");
    let content = load_gltf_content(&path).unwrap_or_else(|e| panic!("{e}"));
    (path, content)
}

/// A Blender (Z-up) direction in glTF's +Y-up frame, as the exporter converts it.
fn y_up(v: Vec3) -> Vec3 {
    Vec3::new(v.x, v.z, -v.y)
}

/// Blender's XYZ Euler rotation (applied x, then y, then z) of its lights' and cameras'
/// view direction, local -Z.
fn blender_view(x_deg: f32, z_deg: f32) -> Vec3 {
    let r = Mat3::from_rotation_z(z_deg.to_radians()) * Mat3::from_rotation_x(x_deg.to_radians());
    y_up(r * Vec3::NEG_Z)
}

#[test]
fn blender_lights_become_the_scene_model_lights() {
    let (_, content) = blender_scene();
    assert_eq!(content.parts.len(), 3, "floor, rock and water");
    let names: Vec<&str> = content.lights.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(names, ["sun", "spot"]);
    // A sun of strength 3 W/m^2 with colour (1, 0.9, 0.8), rotated (40, 0, 30) degrees.
    let Light::Directional {
        direction,
        irradiance,
    } = content.lights[0].1
    else {
        panic!("{:?}", content.lights[0])
    };
    assert!(
        direction.abs_diff_eq(blender_view(40.0, 30.0), 1e-5),
        "{direction}"
    );
    assert!(
        irradiance.abs_diff_eq(3.0 * Vec3::new(1.0, 0.9, 0.8), 1e-5),
        "{irradiance}"
    );
    // A 100 W spot of 60 degrees at Blender (1, -2, 3), tilted 20 degrees about x: 100 / 4 pi
    // W/sr, half-angle 30 degrees (the outer cone; Blender's blend is not modelled).
    let Light::Spot {
        position,
        direction,
        cone_angle_deg,
        intensity,
    } = content.lights[1].1
    else {
        panic!("{:?}", content.lights[1])
    };
    assert!(
        position.abs_diff_eq(Vec3::new(1.0, 3.0, 2.0), 1e-5),
        "{position}"
    );
    assert!(
        direction.abs_diff_eq(blender_view(20.0, 0.0), 1e-5),
        "{direction}"
    );
    assert!((cone_angle_deg - 30.0).abs() < 1e-4, "{cone_angle_deg}");
    assert!(
        intensity.abs_diff_eq(Vec3::splat(100.0 / (4.0 * PI)), 1e-4),
        "{intensity}"
    );
    // The point light has no counterpart; the reason names it.
    assert_eq!(content.unusable.len(), 1, "{:?}", content.unusable);
    assert!(
        content.unusable[0].contains("`lamp`") && content.unusable[0].contains("point light"),
        "{:?}",
        content.unusable
    );
}

#[test]
fn blender_cameras_become_presets() {
    let (_, content) = blender_scene();
    // At Blender (0, -6, 2.5), rotated 75 degrees about x (15 degrees below the horizon),
    // 45 degrees vertical field of view.
    let [(name, camera)] = content.cameras.as_slice() else {
        panic!("{:?}", content.cameras)
    };
    assert_eq!(name, "view");
    let Camera {
        position,
        look_at,
        fov_y_deg,
    } = *camera;
    assert!(
        position.abs_diff_eq(Vec3::new(0.0, 2.5, 6.0), 1e-5),
        "{position}"
    );
    assert!(
        (look_at - position).abs_diff_eq(blender_view(75.0, 0.0), 1e-5),
        "{look_at}"
    );
    assert!((fov_y_deg - 45.0).abs() < 1e-4, "{fov_y_deg}");
}

#[test]
fn unusable_lights_and_cameras_say_why() {
    let dir = std::env::temp_dir().join(format!("caustics-gltf-punctual-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("punctual.gltf");
    std::fs::write(
        &path,
        r#"{"asset":{"version":"2.0"},"extensionsUsed":["KHR_lights_punctual"],
        "extensions":{"KHR_lights_punctual":{"lights":[{"type":"spot","spot":{"outerConeAngle":2}},
          {"type":"directional","intensity":-1},{"type":"area"}]}},
        "cameras":[{"type":"orthographic","orthographic":{"xmag":1,"ymag":1,"znear":0.1,"zfar":10}},
          {"type":"perspective","perspective":{"yfov":0.8,"znear":0.1}}],
        "scene":0,"scenes":[{"nodes":[0,1,2,3,4,5]}],
        "nodes":[{"name":"wide","extensions":{"KHR_lights_punctual":{"light":0}}},
          {"extensions":{"KHR_lights_punctual":{"light":1}}},
          {"extensions":{"KHR_lights_punctual":{"light":7}}},
          {"name":"plan","camera":0},
          {"name":"down","camera":1,"rotation":[-0.7071068,0,0,0.7071068]},
          {"extensions":{"KHR_lights_punctual":{"light":2}}}]}"#,
    )
    .unwrap();
    let content = load_gltf_content(&path).unwrap();
    assert!(content.parts.is_empty() && content.lights.is_empty() && content.cameras.is_empty());
    let expected = [
        "light `wide` (KHR_lights_punctual light 0) has outerConeAngle 2 rad",
        "light `light 1` (KHR_lights_punctual light 1) has intensity -1",
        "node 2 refers to light 7, which does not exist",
        "camera `plan` (glTF camera 0) is orthographic",
        "camera `down` (glTF camera 1) looks straight up or down",
        "light `light 2` (KHR_lights_punctual light 2) has type Some(\"area\")",
    ];
    assert_eq!(
        content.unusable.len(),
        expected.len(),
        "{:?}",
        content.unusable
    );
    for (got, want) in content.unusable.iter().zip(expected) {
        assert!(
            got.starts_with(want),
            "{got:?} does not start with {want:?}"
        );
    }
    // Without triangles, the mesh loader still refuses the file.
    let e = super::load_gltf(&path).unwrap_err().to_string();
    assert!(e.contains("has no triangles"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Found by fuzzing (`fuzz/`, `crates/caustics-core/tests/fuzz_corpus.rs`): a GLB header
/// declaring fewer bytes than its own 12 made the glTF reader subtract with overflow, a
/// panic the loader caught as "malformed"; it is refused by our own check now, and so is a
/// header cut short.
#[test]
fn a_glb_header_shorter_than_itself_is_refused_not_a_caught_panic() {
    let path = Path::new("short.glb");
    for bytes in [
        b"glTF\x02\x00\x00\x00\x04\x00\x00\x00\x00\x00\x00\x00".to_vec(),
        b"glTF\x02\x00\x00\x00".to_vec(),
        b"glTF".to_vec(),
    ] {
        let e = super::load_gltf_content_from_bytes(path, &bytes)
            .expect_err("a header shorter than itself");
        let message = e.to_string();
        assert!(message.contains("GLB header"), "{message}");
        assert!(!message.contains("reader failed"), "{message}");
    }
}
