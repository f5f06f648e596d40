//! Bad input of every class: one clear message, exit code 2, never a panic.

use std::process::Command;

use crate::*;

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
    let reference = ["render", "--backend", "reference"];
    expect_error(
        &[&reference[..], &["--photons", "0"]].concat(),
        &["--photons"],
    );
    expect_error(&[&reference[..], &["--spp", "0"]].concat(), &["--spp"]);
    // Options of the other renderer are refused rather than silently unused.
    for flag in ["--photons", "--spp", "--seed"] {
        expect_error(
            &["render", flag, "5"],
            &[flag, "reference renderer", "--backend reference"],
        );
    }
    expect_error(
        &[&reference[..], &["--caustics-map", "64"]].concat(),
        &["--caustics-map", "GPU backend"],
    );
    expect_error(
        &[&reference[..], &["--underwater-beams", "gather"]].concat(),
        &["--underwater-beams", "GPU backend"],
    );
    expect_error(
        &["render", "--underwater-beams", "rasterised"],
        &["--underwater-beams", "hulls", "gather"],
    );
    expect_error(
        &[&reference[..], &["--gather-resolution", "full"]].concat(),
        &["--gather-resolution", "GPU backend"],
    );
    expect_error(
        &["bench", "--gather-resolution", "quarter"],
        &["--gather-resolution", "half", "full"],
    );
    for bad in ["100", "8", "8192"] {
        expect_error(
            &["render", "--caustics-map", bad],
            &["--caustics-map", bad, "power of two from 16 to 4096"],
        );
    }
    expect_error(&["render", "--frames", "0"], &["--frames", "at least 1"]);
    expect_error(&["render", "--frames", "-2"], &["--frames"]);
    for bad in ["0", "-30", "NaN", "inf"] {
        expect_error(
            &["render", "--frames", "3", "--fps", bad],
            &["--fps", "positive"],
        );
    }
    expect_error(&["render", "--time", "NaN"], &["--time"]);
    expect_error(&["render", "--exposure", "inf"], &["--exposure"]);
    expect_error(
        &["render", "--camera", "sideways"],
        &["sideways", "above", "below"],
    );
    expect_error(&["render", "--out", "image.jpg"], &["--out", ".png"]);
    expect_error(&["render", "--frobnicate"], &["--frobnicate"]);
}

/// Without a Vulkan device the GPU backend (the default of `render`) and the GPU-frame
/// benchmark say so and name the CPU way out; the loader is pointed at a driver list that
/// does not exist.
#[test]
fn no_vulkan_device_suggests_the_reference_renderer() {
    let run = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_caustics"))
            .args(args)
            .env("VK_DRIVER_FILES", "/nonexistent/icd.json")
            .env("VK_ICD_FILENAMES", "/nonexistent/icd.json")
            .output()
            .expect("the caustics binary runs")
    };
    for (args, needles) in [
        (
            &["render", "--width", "8", "--height", "8"][..],
            &["GPU backend", "Vulkan device", "--backend reference"][..],
        ),
        (
            &["bench", "--width", "8", "--height", "8"][..],
            &["GPU frame", "Vulkan device", "--backends cpu"][..],
        ),
    ] {
        let out = run(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        for needle in needles {
            assert!(
                stderr.contains(needle),
                "{args:?}: `{needle}` missing: {stderr}"
            );
        }
    }
}

#[test]
fn bad_trace_arguments_exit_2() {
    for name in ["optix", "auto-bvh", ""] {
        expect_error(&["render", "--trace", name], &["--trace", "compute-bvh"]);
        expect_error(&["info", "--trace", name], &["--trace", "compute-bvh"]);
    }
    // The reference renderer has its own CPU BVH; a named backend would be silently unused.
    expect_error(
        &["render", "--backend", "reference", "--trace", "compute-bvh"],
        &["--trace compute-bvh", "GPU backend", "--backend gpu"],
    );
    // The GPU frame records command buffers, which the CPU backend has not.
    expect_error(
        &["render", "--trace", "cpu", "--backend", "gpu"],
        &["GPU trace backend", "--trace cpu"],
    );
    // Each benchmark refuses the other one's options.
    expect_error(&["bench", "--rays", "64"], &["--rays", "--trace"]);
    expect_error(&["bench", "--repeat", "3"], &["--repeat", "--trace"]);
    expect_error(
        &["bench", "--trace", "--width", "64"],
        &["--width", "GPU-frame benchmark"],
    );
    expect_error(
        &["bench", "--trace", "--tracer", "compute-bvh"],
        &["--tracer", "GPU-frame benchmark"],
    );
    expect_error(&["bench", "--frames", "0"], &["--frames"]);
    expect_error(&["bench", "--width", "1"], &["1x1080", "2 to 16384"]);
    expect_error(
        &["bench", "--caustics-map", "3000"],
        &["--caustics-map", "power of two"],
    );
    expect_error(
        &["bench", "--tracer", "optix"],
        &["--tracer", "compute-bvh"],
    );
    expect_error(
        &["bench", "--tracer", "cpu"],
        &["--tracer cpu", "command buffers"],
    );
    expect_error(&["bench", "--camera", "sideways"], &["sideways", "above"]);
    expect_error(&["bench", "--trace", "--rays", "0"], &["--rays", "1 to"]);
    expect_error(&["bench", "--trace", "--rays", "64,x"], &["--rays", "`x`"]);
    expect_error(&["bench", "--trace", "--triangles", "lots"], &["lots"]);
    expect_error(&["bench", "--trace", "--triangles", "1"], &["out of range"]);
    expect_error(&["bench", "--trace", "--repeat", "0"], &["--repeat"]);
    expect_error(
        &["bench", "--trace", "--backends", "auto"],
        &["not a backend"],
    );
    expect_error(&["bench", "--trace", "--backends", "cpu,optix"], &["optix"]);
    expect_error(
        &["bench", "--trace", "--json", "/nonexistent/dir/bench.json"],
        &["/nonexistent/dir"],
    );
}
