//! The `caustics` binary as a user runs it: every class of bad input gives one clear message
//! and exit code 2, never a panic; a small render writes a valid PNG and a layered EXR, and
//! a sequence numbered ones; `info` reports every trace backend and `info --trace` one,
//! consistently; `bench` (the GPU frame) and `bench --trace` at tiny sizes print their
//! tables and write JSON on the machine's Vulkan device (lavapipe in CI). One binary, a
//! module per subject; the helpers every module uses are here.

mod auto;
mod bench;
mod errors;
mod gpu_render;
mod info;
mod render;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

pub(crate) fn caustics(args: &[&str]) -> Output {
    caustics_with_env(args, &[])
}

/// [`caustics`] with extra environment variables.
pub(crate) fn caustics_with_env(args: &[&str], env: &[(&str, &str)]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_caustics"))
        .args(args)
        .envs(env.iter().copied())
        .output()
        .expect("the caustics binary runs")
}

pub(crate) fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

pub(crate) fn bad_scene(name: &str) -> String {
    repo()
        .join("tests/scenes/bad")
        .join(name)
        .to_string_lossy()
        .into_owned()
}

/// Runs `args`, expects exit code 2 and a single error message containing every `needle`.
pub(crate) fn expect_error(args: &[&str], needles: &[&str]) {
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

pub(crate) fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("caustics-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub(crate) const RGB: [&str; 3] = ["R", "G", "B"];

/// Reads the three-channel layer `layer` of an EXR as pixels, row 0 first.
pub(crate) fn exr_layer(
    path: &Path,
    layer: &str,
    names: [&str; 3],
) -> (Vec<[f32; 3]>, usize, usize) {
    use exr::prelude::*;
    let image = read_all_data_from_file(path).expect("the EXR reads back");
    let data = &image.layer_data[0];
    let (w, h) = (data.size.width(), data.size.height());
    let mut out = vec![[0f32; 3]; w * h];
    for (k, c) in names.iter().enumerate() {
        let name = format!("{layer}.{c}");
        let channel = data
            .channel_data
            .list
            .iter()
            .find(|ch| ch.name.to_string() == name)
            .unwrap_or_else(|| panic!("{name} missing"));
        for (i, v) in channel.sample_data.levels_as_slice()[0]
            .values_as_f32()
            .enumerate()
        {
            out[i][k] = v;
        }
    }
    (out, w, h)
}

/// The default scene with its water grid cut from 128^2 to 16^2 vertices, written into
/// `dir`: the beams of the full grid take seconds a frame on lavapipe, which a test of the
/// benchmark's plumbing does not need.
pub(crate) fn small_default_scene(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("crates/caustics-core/src/scene/default.toml"))
        .unwrap();
    let small = text.replacen("resolution = 128", "resolution = 16", 1);
    assert_ne!(small, text, "the default scene's water resolution moved");
    let path = dir.join("small_default.toml");
    std::fs::write(&path, small).unwrap();
    path
}

/// Pass scopes every GPU frame records.
pub(crate) const GPU_PASSES: [&str; 11] = [
    "update traced scene",
    "upload water",
    "trace refracted water mesh",
    "caustics map",
    "camera g-buffers",
    "caustics map copy",
    "trace caustics maps",
    "gather surface caustics",
    "beams",
    "light visibility",
    "combine",
];
