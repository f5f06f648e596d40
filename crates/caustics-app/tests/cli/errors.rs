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

/// Without Vulkan, in both ways a fresh machine lacks it (a loader that finds no driver: the
/// loader pointed at a driver list that does not exist; no loader at all:
/// `CAUSTICS_VULKAN_LOADER` naming a library that does not exist), `render` renders the
/// scene with the CPU reference renderer, says so in one line that names the package for the
/// GPU path, and writes the same bytes `--backend reference` writes. `--backend gpu`, an
/// option only the GPU path uses, and the GPU-frame benchmark stop with exit code 2 naming
/// the missing device and the way out.
#[test]
fn without_vulkan_render_falls_back_to_the_reference_renderer() {
    let dir = temp_dir("no_vulkan");
    // The built-in scene with fewer photons, so the test takes seconds.
    let default =
        std::fs::read_to_string(repo().join("crates/caustics-core/src/scene/default.toml"))
            .expect("the default scene file");
    assert!(default.contains("photons = 4000000"));
    let scene = dir.join("small.toml");
    std::fs::write(
        &scene,
        default.replace("photons = 4000000", "photons = 20000"),
    )
    .expect("write the scene");
    let scene = scene.to_str().expect("utf-8 path");
    let no_device = [
        ("VK_DRIVER_FILES", "/nonexistent/icd.json"),
        ("VK_ICD_FILENAMES", "/nonexistent/icd.json"),
    ];
    let no_loader = [("CAUSTICS_VULKAN_LOADER", "/nonexistent/libvulkan.so.1")];
    let run = |env: &[(&str, &str)], args: &[&str]| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_caustics"));
        cmd.args(args);
        for (k, v) in env {
            cmd.env(k, v);
        }
        cmd.output().expect("the caustics binary runs")
    };
    let size = [
        "render", "--width", "32", "--height", "18", "--scene", scene,
    ];
    let reference_png = dir.join("reference.png");
    let out = run(
        &[],
        &[
            &size[..],
            &[
                "--backend",
                "reference",
                "--out",
                reference_png.to_str().unwrap(),
            ],
        ]
        .concat(),
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for (what, env) in [("no device", &no_device[..]), ("no loader", &no_loader[..])] {
        let png = dir.join(format!("{}.png", what.replace(' ', "_")));
        let out = run(
            env,
            &[&size[..], &["--out", png.to_str().unwrap()]].concat(),
        );
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{what}: {stderr}");
        let notes: Vec<&str> = stderr
            .lines()
            .filter(|l| l.contains("no Vulkan device here"))
            .collect();
        assert_eq!(notes.len(), 1, "{what}: one line says so: {stderr}");
        for needle in ["reference renderer", "mesa-vulkan-drivers", "libvulkan1"] {
            assert!(
                notes[0].contains(needle),
                "{what}: `{needle}` missing: {}",
                notes[0]
            );
        }
        if what == "no loader" {
            assert!(notes[0].contains("no Vulkan loader"), "{}", notes[0]);
        }
        for ext in ["png", "exr"] {
            let got = std::fs::read(png.with_extension(ext)).expect("the fallback's file");
            let want = std::fs::read(reference_png.with_extension(ext)).expect("reference file");
            assert!(
                got == want,
                "{what}: the fallback's {ext} differs from --backend reference's"
            );
        }
        // Asked for the GPU explicitly, or for what only the GPU path does: exit code 2.
        for (args, needles) in [
            (
                &[
                    "render",
                    "--backend",
                    "gpu",
                    "--width",
                    "8",
                    "--height",
                    "8",
                ][..],
                &["GPU backend", "Vulkan", "--backend reference"][..],
            ),
            (
                &[
                    "render",
                    "--caustics-map",
                    "64",
                    "--width",
                    "8",
                    "--height",
                    "8",
                ][..],
                &["--caustics-map", "no Vulkan device", "mesa-vulkan-drivers"][..],
            ),
            (
                &["bench", "--width", "8", "--height", "8"][..],
                &["GPU frame", "Vulkan", "--backends cpu"][..],
            ),
        ] {
            let out = run(env, args);
            let stderr = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{what} {args:?}: {stderr}");
            assert!(!stderr.contains("panicked"), "{what} {args:?}: {stderr}");
            for needle in needles {
                assert!(
                    stderr.contains(needle),
                    "{what} {args:?}: `{needle}` missing: {stderr}"
                );
            }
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

/// A lost device and a hung GPU (the fault hook `CAUSTICS_FAULT_GPU`: `lost` fails every
/// submission as VK_ERROR_DEVICE_LOST does, `timeout` leaves it unsent so its wait runs out,
/// here after `CAUSTICS_GPU_TIMEOUT=1` second) end a render with exit code 2 and a message
/// saying which and what to do, and write no file.
#[test]
fn a_lost_or_hung_device_ends_the_render_with_a_clear_error() {
    for (fault, needles) in [
        ("lost", ["device was lost", "VK_ERROR_DEVICE_LOST"]),
        (
            "timeout",
            ["did not finish within 1 s", "CAUSTICS_GPU_TIMEOUT"],
        ),
    ] {
        let dir = temp_dir(&format!("fault_gpu_{fault}"));
        let png = dir.join("frame.png");
        let out = Command::new(env!("CARGO_BIN_EXE_caustics"))
            .args([
                "render",
                "--backend",
                "gpu",
                "--width",
                "16",
                "--height",
                "9",
            ])
            .args(["--caustics-map", "64", "--out"])
            .arg(&png)
            .env("CAUSTICS_FAULT_GPU", fault)
            .env("CAUSTICS_GPU_TIMEOUT", "1")
            .output()
            .expect("the caustics binary runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{fault}: {stderr}");
        assert!(!stderr.contains("panicked"), "{fault}: {stderr}");
        for needle in needles {
            assert!(
                stderr.contains(needle),
                "{fault}: `{needle}` missing: {stderr}"
            );
        }
        assert!(
            !png.exists() && !png.with_extension("exr").exists(),
            "{fault}"
        );
    }
}
