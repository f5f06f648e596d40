//! The `caustics` binary as a user runs it: every class of bad input gives one clear message
//! and exit code 2, never a panic; a small render writes a valid PNG and a layered EXR.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn caustics(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_caustics"))
        .args(args)
        .output()
        .expect("the caustics binary runs")
}

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn bad_scene(name: &str) -> String {
    repo()
        .join("tests/scenes/bad")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

/// Runs `args`, expects exit code 2 and a single error message containing every `needle`.
fn expect_error(args: &[&str], needles: &[&str]) {
    let out = caustics(args);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(
        out.status.code(),
        Some(2),
        "{args:?} exited {:?}: {stderr}",
        out.status
    );
    assert!(!stderr.contains("panicked"), "{args:?} panicked: {stderr}");
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "{args:?}: `{needle}` missing from: {stderr}"
        );
    }
}

#[test]
fn bad_scene_files_exit_2_with_a_clear_message() {
    let cases: &[(&str, &[&str])] = &[
        ("syntax.toml", &["syntax.toml", "12:14"]),
        ("unknown_key.toml", &["wavelenght", "wavelength"]),
        ("wrong_type.toml", &["render.width"]),
        ("nan.toml", &["water.height"]),
        ("zero_size.toml", &["water.size"]),
        ("negative_scale.toml", &["scale"]),
        (
            "caustics_map.toml",
            &["render.caustics_map", "power of two"],
        ),
        ("resolution.toml", &["water.resolution"]),
        ("gltf_broken.toml", &["broken.gltf"]),
        ("gltf_no_triangles.toml", &["no triangles"]),
        ("missing_light.toml", &["light"]),
    ];
    for (file, needles) in cases {
        let path = bad_scene(file);
        expect_error(
            &["render", "--scene", &path, "--width", "8", "--height", "8"],
            needles,
        );
        expect_error(&["info", "--scene", &path], needles);
    }
}

#[test]
fn missing_and_unreadable_files_exit_2() {
    expect_error(
        &["render", "--scene", "/nonexistent/scene.toml"],
        &["/nonexistent/scene.toml"],
    );
    // A folder is not a readable scene file.
    let dir = repo().join("tests/scenes");
    expect_error(&["info", "--scene", &dir.to_string_lossy()], &["scenes"]);
}

#[test]
fn bad_arguments_exit_2() {
    expect_error(&["render", "--width", "0"], &["width"]);
    expect_error(&["render", "--photons", "0"], &["--photons"]);
    expect_error(&["render", "--spp", "0"], &["--spp"]);
    expect_error(&["render", "--time", "NaN"], &["--time"]);
    expect_error(&["render", "--exposure", "inf"], &["--exposure"]);
    expect_error(
        &["render", "--camera", "sideways"],
        &["sideways", "above", "below"],
    );
    expect_error(
        &["render", "--backend", "gpu"],
        &["GPU backend", "--backend reference"],
    );
    expect_error(&["render", "--out", "image.jpg"], &["--out", ".png"]);
    expect_error(&["render", "--frobnicate"], &["--frobnicate"]);
}

#[test]
fn info_reports_the_default_scene_and_backends() {
    let out = caustics(&["info"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "built-in default",
        "preset above",
        "preset below",
        "FFT ocean",
        "reference (CPU",
        "50.0 deg",
        "trace backends:",
        "compute-bvh",
    ] {
        assert!(text.contains(needle), "`{needle}` missing from: {text}");
    }
}

#[test]
fn render_writes_png_and_layered_exr() {
    let dir = std::env::temp_dir().join(format!("caustics-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let png = dir.join("t.png");
    let exr = dir.join("t.exr");
    let out = caustics(&[
        "render",
        "--camera",
        "below",
        "--width",
        "40",
        "--height",
        "24",
        "--photons",
        "20000",
        "--out",
        png.to_str().unwrap(),
        "--exr",
        exr.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let image = exr::prelude::read_all_data_from_file(&exr).expect("the EXR reads back");
    let names: Vec<String> = image.layer_data[0]
        .channel_data
        .list
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    for layer in [
        "beauty",
        "direct",
        "surface_caustics",
        "volumetric",
        "environment",
        "albedo",
    ] {
        for c in ["R", "G", "B"] {
            let name = format!("{layer}.{c}");
            assert!(names.contains(&name), "{name} missing from {names:?}");
        }
    }
    for name in ["depth.Z", "normal.X", "normal.Y", "normal.Z"] {
        assert!(
            names.iter().any(|n| n == name),
            "{name} missing from {names:?}"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
