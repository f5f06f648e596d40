//! The `caustics` binary as a user runs it: every class of bad input gives one clear message
//! and exit code 2, never a panic; a small render writes a valid PNG and a layered EXR, and
//! a sequence numbered ones; `info` reports every trace backend and `info --trace` one,
//! consistently; `bench` (the GPU frame) and `bench --trace` at tiny sizes print their
//! tables and write JSON on the machine's Vulkan device (lavapipe in CI).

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
        "compute-bvh: available, self-test passed",
        "cpu: available",
        "usable trace backends:",
        "--trace auto:",
    ] {
        assert!(text.contains(needle), "`{needle}` missing from: {text}");
    }
}

/// The status `info` gives trace backend `name` (the text after `name: `).
fn backend_status(info: &str, name: &str) -> String {
    let prefix = format!("    {name}: ");
    info.lines()
        .find_map(|l| l.strip_prefix(&prefix))
        .unwrap_or_else(|| panic!("no `{name}` line in: {info}"))
        .to_string()
}

#[test]
fn info_trace_agrees_with_the_backend_list() {
    let out = caustics(&["info"]);
    assert!(out.status.success());
    let info = String::from_utf8_lossy(&out.stdout).into_owned();
    for name in ["rt-pipeline", "ray-query", "compute-bvh", "cpu"] {
        let status = backend_status(&info, name);
        let out = caustics(&["info", "--trace", name]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!stderr.contains("panicked"), "{name}: {stderr}");
        if let Some(reason) = status.strip_prefix("not available: ") {
            // A backend that cannot be made here is an error with the same reason (for a
            // device lacking an extension, the extension's name).
            assert_eq!(out.status.code(), Some(2), "{name}: {stdout}{stderr}");
            assert!(
                stderr.contains(reason)
                    && stderr.contains(&format!("--trace {name} cannot run here")),
                "{name}: `{reason}` missing from: {stderr}"
            );
        } else if let Some(details) = status
            .strip_prefix("available, self-test FAILED (")
            .and_then(|d| d.strip_suffix(')'))
        {
            // Made, but wrong on this device: reported, and an error when asked for by name.
            assert_eq!(out.status.code(), Some(2), "{name}: {stdout}{stderr}");
            assert!(
                stdout.contains("self-test against the CPU oracle: FAILED"),
                "{stdout}"
            );
            assert!(
                stderr.contains(details) && stderr.contains("self-test"),
                "{name}: `{details}` missing from: {stderr}"
            );
        } else if name == "cpu" {
            assert!(out.status.success(), "{stderr}");
            assert!(stdout.contains("trace: cpu"), "{stdout}");
            assert!(stdout.contains("self-test: none"), "{stdout}");
        } else {
            assert_eq!(status, "available, self-test passed", "{name}");
            assert!(out.status.success(), "{name}: {stderr}");
            assert!(
                stdout.contains(&format!("trace: {name} on device")),
                "{stdout}"
            );
            assert!(
                stdout.contains("self-test against the CPU oracle: passed"),
                "{stdout}"
            );
            assert!(stdout.contains("made for the scene's objects"), "{stdout}");
        }
    }
    // `--trace auto` uses the backend the list says it takes.
    let auto = info
        .lines()
        .find_map(|l| l.strip_prefix("  --trace auto: "))
        .and_then(|l| l.split(' ').next())
        .unwrap_or_else(|| panic!("no auto line in: {info}"))
        .to_string();
    let out = caustics(&["info", "--trace", "auto", "--validate"]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains(&format!("--trace auto uses {auto} on device")),
        "`{auto}` expected in: {stdout}"
    );
    assert!(stdout.contains("validation: on, 0 error(s)"), "{stdout}");
}

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("caustics-cli-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The table rows of `bench --trace` output whose backend is `name`.
fn table_rows<'a>(stdout: &'a str, name: &str) -> Vec<&'a str> {
    let prefix = format!("| {name} |");
    stdout.lines().filter(|l| l.starts_with(&prefix)).collect()
}

#[test]
fn bench_trace_prints_a_table_and_writes_json() {
    let dir = temp_dir("bench");
    let json = dir.join("bench.json");
    let out = caustics(&[
        "bench",
        "--trace",
        "--rays",
        "64",
        "--triangles",
        "1000",
        "--repeat",
        "2",
        "--validate",
        "--json",
        json.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}{stderr}");
    assert!(
        stdout.contains("| backend | clock | triangles | rays | median ms | p95 ms | Mrays/s |"),
        "{stdout}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).expect("valid JSON");
    assert!(
        report["device"].as_str().is_some_and(|d| !d.is_empty()),
        "{report}"
    );
    assert!(
        report["driver"].as_str().is_some_and(|d| !d.is_empty()),
        "{report}"
    );
    assert_eq!(report["repeat"], 2);
    assert!(
        report["workload"]
            .as_str()
            .is_some_and(|w| w.contains("IOR 1.33")),
        "{report}"
    );
    assert_eq!(report["validation"], true);
    let rows = report["rows"].as_array().unwrap();
    let skipped = report["skipped"].as_array().unwrap();
    // Every backend either ran once (one scene, one ray count) or says why not.
    for name in ["rt-pipeline", "ray-query", "compute-bvh", "cpu"] {
        let ran: Vec<_> = rows.iter().filter(|r| r["backend"] == name).collect();
        let why: Vec<_> = skipped.iter().filter(|s| s["backend"] == name).collect();
        assert_eq!(ran.len() + why.len(), 1, "{name}: {report}");
        assert_eq!(
            table_rows(&stdout, name).len(),
            ran.len(),
            "{name}: {stdout}"
        );
        for s in why {
            let reason = s["reason"].as_str().unwrap();
            assert!(!reason.is_empty());
            assert!(
                stdout.contains(&format!("{name}: not available: {reason}")),
                "{stdout}"
            );
        }
    }
    for name in ["compute-bvh", "cpu"] {
        assert!(
            rows.iter().any(|r| r["backend"] == name),
            "{name}: {report}"
        );
    }
    for r in rows {
        let name = r["backend"].as_str().unwrap();
        assert_eq!(r["rays"], 64 * 64, "{r}");
        assert_eq!(r["ray_grid"], 64, "{r}");
        let triangles = r["triangles"].as_u64().unwrap();
        assert!((1000..1200).contains(&triangles), "{r}");
        assert_eq!(r["times_ms"].as_array().unwrap().len(), 2, "{r}");
        assert!(r["median_ms"].as_f64().unwrap() > 0.0, "{r}");
        assert!(r["mrays_per_s"].as_f64().unwrap() > 0.0, "{r}");
        assert!(r["p95_ms"].is_null(), "two runs give no p95: {r}");
        assert_eq!(r["oracle_checked_rays"], 4096, "{r}");
        assert_eq!(
            r["agrees_with_oracle"], true,
            "{name} disagrees with the oracle: {r}"
        );
        assert!(r["oracle_hit_fraction"].as_f64().unwrap() > 0.99, "{r}");
        let clock = r["clock"].as_str().unwrap();
        if name == "cpu" {
            assert_eq!(clock, "host wall clock");
        } else {
            assert_eq!(clock, "gpu timestamps", "lavapipe has timestamp queries");
        }
        let row = table_rows(&stdout, name)[0];
        assert!(row.contains("4096 (64^2)"), "{row}");
        assert!(row.contains("| - |"), "{row}");
    }
    assert!(table_rows(&stdout, "cpu")[0].contains("(is the oracle)"));
    assert!(
        table_rows(&stdout, "compute-bvh")[0].contains("100.00 % of 4096"),
        "{stdout}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bench_trace_cpu_only_needs_no_device_and_reports_p95() {
    let out = caustics(&[
        "bench",
        "--trace",
        "--backends",
        "cpu",
        "--rays",
        "16,8",
        "--triangles",
        "2k",
        "--repeat",
        "5",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let rows = table_rows(&stdout, "cpu");
    assert_eq!(rows.len(), 2, "{stdout}");
    assert!(
        rows[0].contains("256 (16^2)") && rows[1].contains("64 (8^2)"),
        "{stdout}"
    );
    assert!(!rows[0].contains("| - |"), "five runs give a p95: {stdout}");
    assert!(
        stdout.contains("only the CPU backend was asked for"),
        "{stdout}"
    );
}

/// The shape of the GPU machine's step (`ci/device/run.sh`): rt-pipeline either runs or is
/// reported with its reason, and the others run regardless.
#[test]
fn bench_trace_reports_a_backend_that_cannot_be_made_and_goes_on() {
    let out = caustics(&[
        "bench",
        "--trace",
        "--backends",
        "rt-pipeline,compute-bvh",
        "--rays",
        "16",
        "--triangles",
        "1000",
        "--repeat",
        "1",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(table_rows(&stdout, "compute-bvh").len(), 1, "{stdout}");
    let rt = table_rows(&stdout, "rt-pipeline").len();
    assert!(
        rt == 1 || stdout.contains("rt-pipeline: not available: "),
        "{stdout}"
    );
    assert!(table_rows(&stdout, "cpu").is_empty(), "{stdout}");
}

#[test]
fn render_writes_png_and_layered_exr() {
    let dir = temp_dir("render");
    let png = dir.join("t.png");
    // No --exr: the EXR goes beside the PNG, under its name.
    let exr = dir.join("t.exr");
    let out = caustics(&[
        "render",
        "--backend",
        "reference",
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

const RGB: [&str; 3] = ["R", "G", "B"];

/// Reads the three-channel layer `layer` of an EXR as pixels, row 0 first.
fn exr_layer(path: &Path, layer: &str, names: [&str; 3]) -> (Vec<[f32; 3]>, usize, usize) {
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

/// Flat water at y = 0 over a floor at y = -1.5, wider than the water so that the middle of
/// the view is open floor.
const FLAT_FLOOR: &str = r#"
[camera]
position = [0.0, 4.0, -3.0]
look_at = [0.0, -1.5, 0.0]
fov_y = 40.0

[light]
type = "directional"
direction = [0.3, -1.0, 0.2]
irradiance = [1000.0, 1000.0, 1000.0]

[water]
height = 0.0
size = [8.0, 8.0]
resolution = 32
ior = 1.33
surface = "flat"

[medium]
scattering = [0.1, 0.1, 0.1]
absorption = [0.2, 0.05, 0.02]
phase = "isotropic"

[[object]]
mesh = "plane"
translation = [0.0, -1.5, 0.0]
scale = [12.0, 1.0, 12.0]

[render]
width = 64
height = 36
caustics_map = 128
"#;

/// `render --backend gpu` of flat water over a floor at 64x36 with a 128^2 caustics map on this
/// machine's Vulkan device (lavapipe in CI), validation on: it completes without validation
/// errors or leaks, the beauty is not black, and the floor in the middle of the image has
/// the analytic surface-caustics irradiance E T(theta_i) cos(theta_i) exp(-sigma_t L) of
/// flat water within 5 %.
#[test]
fn gpu_render_of_flat_water_matches_the_analytic_floor_irradiance() {
    use caustics_core::optics::fresnel_dielectric;
    let dir = std::env::temp_dir().join(format!("caustics-gpu-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (png, exr) = (dir.join("gpu.png"), dir.join("gpu.exr"));
    // Flat water over a wide floor under the sun, seen from above: the middle of the image
    // is open floor, lit by the refracted sun alone (no walls to shadow it).
    let scene_path = dir.join("flat_floor.toml");
    std::fs::write(&scene_path, FLAT_FLOOR).unwrap();
    let out = caustics(&[
        "render",
        "--backend",
        "gpu",
        "--validate",
        "--scene",
        scene_path.to_str().unwrap(),
        "--width",
        "64",
        "--height",
        "36",
        "--out",
        png.to_str().unwrap(),
        "--exr",
        exr.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    eprintln!("{stderr}");
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("validation: no errors, no leaks"),
        "{stderr}"
    );
    for pass in [
        "trace refracted water mesh",
        "caustics map",
        "camera g-buffers",
        "trace caustics maps",
        "gather surface caustics",
        "beams",
        "combine",
        "frame (GPU span)",
    ] {
        assert!(stderr.contains(pass), "no GPU time for `{pass}`: {stderr}");
    }
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
    let (beauty, w, h) = exr_layer(&exr, "beauty", RGB);
    assert_eq!((w, h), (64, 36));
    let lit = beauty.iter().filter(|p| p.iter().any(|&c| c > 0.0)).count();
    // Every pixel sees the floor through the water, lit by the refracted sun, or the sky.
    assert!(
        lit == w * h,
        "the beauty has black pixels: {lit} lit of {}",
        w * h
    );
    // The beams add in-scattered light over the water, and every layer is finite.
    let (volumetric, _, _) = exr_layer(&exr, "volumetric", RGB);
    let scattered = volumetric.iter().filter(|p| p[1] > 0.0).count();
    assert!(
        scattered > w * h / 4,
        "only {scattered} pixels have volumetric light"
    );
    assert!(
        beauty
            .iter()
            .chain(&volumetric)
            .flatten()
            .all(|v| v.is_finite()),
        "a layer is not finite"
    );
    // FLAT_FLOOR: sun along (0.3, -1, 0.2), E = 1000, water at y = 0 with IOR 1.33,
    // floor at y = -1.5, sigma_t = scattering + absorption.
    let d = glam::Vec3::new(0.3, -1.0, 0.2).normalize();
    let cos_i = -d.y;
    let t = 1.0 - fresnel_dielectric(cos_i, 1.0, 1.33);
    let sin_t = (1.0 - cos_i * cos_i).sqrt() / 1.33;
    let path = 1.5 / (1.0 - sin_t * sin_t).sqrt();
    let sigma_t = glam::Vec3::new(0.3, 0.15, 0.12);
    let want = 1000.0 * t * cos_i * (-sigma_t * path).exp();
    let (irr, _, _) = exr_layer(&exr, "surface_irradiance", RGB);
    let (normal, _, _) = exr_layer(&exr, "normal", ["X", "Y", "Z"]);
    let (direct, _, _) = exr_layer(&exr, "direct", RGB);
    // The middle 16x12 pixels, all open floor (facing up, below the water: no direct
    // light); the median keeps a pixel on the floor plane's diagonal, whose hits the
    // primitive-id match may split, out.
    let floor: Vec<usize> = (h / 2 - 6..h / 2 + 6)
        .flat_map(|y| (w / 2 - 8..w / 2 + 8).map(move |x| x + w * y))
        .collect();
    for &i in &floor {
        assert!(
            normal[i][1] > 0.999 && direct[i] == [0.0; 3],
            "pixel {i} is not floor"
        );
    }
    let mut worst = 0f32;
    for k in 0..3 {
        let mut v: Vec<f32> = floor.iter().map(|&i| irr[i][k]).collect();
        v.sort_by(f32::total_cmp);
        let got = v[v.len() / 2];
        let err = (got - want[k]).abs() / want[k];
        eprintln!(
            "channel {k}: median floor irradiance {got} over {} pixels vs analytic {} ({err:.4})",
            floor.len(),
            want[k]
        );
        worst = worst.max(err);
    }
    assert!(worst < 0.05, "floor irradiance off by {worst}");
    std::fs::remove_dir_all(&dir).ok();
}

/// The default scene with its water grid cut from 128^2 to 16^2 vertices, written into
/// `dir`: the beams of the full grid take seconds a frame on lavapipe, which a test of the
/// benchmark's plumbing does not need.
fn small_default_scene(dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(repo().join("crates/caustics-core/src/scene/default.toml"))
        .unwrap();
    let small = text.replacen("resolution = 128", "resolution = 16", 1);
    assert_ne!(small, text, "the default scene's water resolution moved");
    let path = dir.join("small_default.toml");
    std::fs::write(&path, small).unwrap();
    path
}

/// Pass scopes every GPU frame records.
const GPU_PASSES: [&str; 10] = [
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

/// `render --frames 3 --fps 30` (the GPU backend, the default) writes three numbered PNGs and
/// EXRs of the animated default scene, and the frames differ because the water moves.
#[test]
fn render_sequence_writes_numbered_png_and_exr() {
    let dir = temp_dir("sequence");
    let out = caustics(&[
        "render",
        "--frames",
        "3",
        "--fps",
        "30",
        "--width",
        "16",
        "--height",
        "16",
        "--caustics-map",
        "64",
        "--validate",
        "--out",
        dir.join("seq.png").to_str().unwrap(),
        "--exr",
        dir.join("seq.exr").to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("rendered 3 frames of 16x16 on the GPU")
            && stderr.contains("caustics map 64^2")
            && stderr.contains("t = 0 to 0.06666667 s"),
        "{stderr}"
    );
    assert!(stderr.contains("seq_0000.png .. "), "{stderr}");
    assert!(
        stderr.contains("validation: no errors, no leaks"),
        "{stderr}"
    );
    let mut beauties = Vec::new();
    for i in 0..3 {
        let png = dir.join(format!("seq_{i:04}.png"));
        let bytes = std::fs::read(&png).unwrap_or_else(|e| panic!("{}: {e}", png.display()));
        assert_eq!(&bytes[..8], b"\x89PNG\r\n\x1a\n");
        let (beauty, w, h) = exr_layer(&dir.join(format!("seq_{i:04}.exr")), "beauty", RGB);
        assert_eq!((w, h), (16, 16));
        assert!(beauty.iter().flatten().all(|v| v.is_finite()));
        beauties.push(beauty);
    }
    assert!(!dir.join("seq_0003.png").exists() && !dir.join("seq.png").exists());
    assert_ne!(beauties[0], beauties[2], "the water did not move");
    std::fs::remove_dir_all(&dir).ok();
}

/// `--backend reference` renders a sequence too, by looping the reference renderer.
#[test]
fn reference_sequence_writes_numbered_files() {
    let dir = temp_dir("reference-sequence");
    let out = caustics(&[
        "render",
        "--backend",
        "reference",
        "--frames",
        "2",
        "--fps",
        "10",
        "--time",
        "1.5",
        "--width",
        "8",
        "--height",
        "6",
        "--photons",
        "2000",
        "--spp",
        "1",
        "--out",
        dir.join("r.png").to_str().unwrap(),
        "--exr",
        dir.join("r.exr").to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert!(
        stderr.contains("rendered 2 frames of 8x6") && stderr.contains("t = 1.5 to 1.6 s"),
        "{stderr}"
    );
    for name in ["r_0000.png", "r_0001.png", "r_0000.exr", "r_0001.exr"] {
        assert!(dir.join(name).is_file(), "{name} missing: {stderr}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `caustics bench` (the GPU frame) at a tiny size: the table has every pass, the total and
/// the device, and the JSON has the settings and every pass with finite median <= p95 and
/// one sample per frame.
#[test]
fn bench_frame_prints_every_pass_and_writes_json() {
    let dir = temp_dir("bench-frame");
    let json = dir.join("frame.json");
    let scene = small_default_scene(&dir);
    let out = caustics(&[
        "bench",
        "--scene",
        scene.to_str().unwrap(),
        "--camera",
        "below",
        "--width",
        "16",
        "--height",
        "12",
        "--caustics-map",
        "64",
        "--frames",
        "6",
        "--warmup",
        "2",
        "--validate",
        "--json",
        json.to_str().unwrap(),
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stdout}{stderr}");
    assert!(
        stdout.contains("| pass | median ms | p95 ms | min ms | max ms |"),
        "{stdout}"
    );
    // From below the hulls are drawn, then copied after the compute passes.
    for pass in GPU_PASSES
        .iter()
        .chain(&["beams copy", "**total**", "host frame"])
    {
        assert!(
            stdout
                .lines()
                .any(|l| l.starts_with(&format!("| {pass} |"))),
            "no row for `{pass}`: {stdout}"
        );
    }
    assert!(
        stdout.contains("Settings: 16x12, caustics map 64^2"),
        "{stdout}"
    );
    assert!(stdout.contains("Device: "), "{stdout}");
    assert!(
        stderr.contains("validation: no errors, no leaks"),
        "{stderr}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).expect("valid JSON");
    assert!(
        report["device"].as_str().is_some_and(|d| !d.is_empty()),
        "{report}"
    );
    assert_eq!(report["benchmark"], "gpu frame");
    assert_eq!(report["validation"], true);
    let settings = &report["settings"];
    assert_eq!(settings["width"], 16);
    assert_eq!(settings["height"], 12);
    assert_eq!(settings["caustics_map"], 64);
    assert_eq!(settings["frames"], 6);
    assert_eq!(settings["warmup_frames"], 2);
    assert_eq!(settings["camera"], "below");
    assert!(
        settings["trace_backend"]
            .as_str()
            .is_some_and(|b| b != "cpu")
    );
    let passes = report["passes"].as_array().unwrap();
    let check = |s: &serde_json::Value| {
        let median = s["median_ms"].as_f64().unwrap();
        let p95 = s["p95_ms"].as_f64().unwrap();
        let (min, max) = (s["min_ms"].as_f64().unwrap(), s["max_ms"].as_f64().unwrap());
        assert!(median.is_finite() && p95.is_finite(), "{s}");
        assert!(
            0.0 <= min && min <= median && median <= p95 && p95 <= max,
            "{s}"
        );
        assert_eq!(s["samples_ms"].as_array().unwrap().len(), 6, "{s}");
    };
    for name in GPU_PASSES {
        let p = passes
            .iter()
            .find(|p| p["name"] == name)
            .unwrap_or_else(|| panic!("no pass `{name}`: {report}"));
        check(p);
    }
    check(&report["total"]);
    check(&report["host_frame"]);
    // The total is the frame's GPU span, frame by frame: it holds every pass scope (so it is
    // at least the longest) and lies inside the host's wall clock of that frame.
    for k in 0..6 {
        let longest = passes
            .iter()
            .map(|p| p["samples_ms"][k].as_f64().unwrap())
            .fold(0.0, f64::max);
        let total = report["total"]["samples_ms"][k].as_f64().unwrap();
        let host = report["host_frame"]["samples_ms"][k].as_f64().unwrap();
        assert!(
            longest <= total && total <= host,
            "frame {k}: longest pass {longest} ms, GPU span {total} ms, host {host} ms"
        );
    }
    let (warm, last) = (
        &report["memory_after_warmup"],
        &report["memory_after_last_frame"],
    );
    assert_eq!(warm["allocations"], last["allocations"], "{report}");
    assert_eq!(warm["allocated_bytes"], last["allocated_bytes"], "{report}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A spot 2.5 m above flat water over a wide floor 1.5 m down, seen from above; `{MAPS}` is
/// replaced by the `[render]` toggles, and `{CEILING}` by a ceiling object or nothing.
const FLAT_SPOT: &str = r#"
[camera]
position = {CAMERA}

[light]
type = "spot"
position = [0.0, 2.5, 0.0]
direction = [0.0, -1.0, 0.0]
cone_angle = 30.0
intensity = [40.0, 40.0, 40.0]

[water]
height = 0.0
size = [8.0, 8.0]
resolution = 32
ior = 1.33
surface = "flat"

[medium]
scattering = [0.1, 0.1, 0.1]
absorption = [0.2, 0.05, 0.02]
phase = "isotropic"

[[object]]
mesh = "plane"
translation = [0.0, -1.5, 0.0]
scale = [12.0, 1.0, 12.0]
albedo = [0.5, 0.5, 0.5]
{CEILING}
[render]
width = 64
height = 36
caustics_map = 256
denoise = false
{MAPS}
"#;

const SPOT_Y: f64 = 2.5;
const SPOT_DEPTH: f64 = 1.5;

/// Renders FLAT_SPOT with `--backend gpu --validate` at 64x36 into `dir` and returns the EXR's
/// path.
fn render_spot(dir: &Path, name: &str, camera: &str, ceiling: bool, maps: &str) -> PathBuf {
    let ceiling = if ceiling {
        "[[object]]\nmesh = \"plane\"\ntranslation = [0.0, 3.0, 0.0]\nrotation = [180.0, 0.0, 0.0]\nscale = [12.0, 1.0, 12.0]\n"
    } else {
        ""
    };
    let scene = FLAT_SPOT
        .replace("{CAMERA}", camera)
        .replace("{CEILING}", ceiling)
        .replace("{MAPS}", maps);
    let scene_path = dir.join(format!("{name}.toml"));
    std::fs::write(&scene_path, scene).unwrap();
    let (png, exr) = (
        dir.join(format!("{name}.png")),
        dir.join(format!("{name}.exr")),
    );
    let out = caustics(&[
        "render",
        "--backend",
        "gpu",
        "--validate",
        "--scene",
        scene_path.to_str().unwrap(),
        "--out",
        png.to_str().unwrap(),
        "--exr",
        exr.to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{name}: {stderr}");
    assert!(
        stderr.contains("validation: no errors, no leaks"),
        "{name}: {stderr}"
    );
    exr
}

/// Where pixel (x, y) of the 64x36 render of `camera` (looking at `look_at`, 40 degrees)
/// meets the plane y = `plane_y`: the G-buffer's pinhole (`caustics_raster::CameraBasis`).
fn pixel_on_plane(camera: [f32; 3], look_at: [f32; 3], x: u32, y: u32, plane_y: f32) -> glam::Vec3 {
    let basis = caustics_raster::PinholeCamera {
        position: camera.into(),
        look_at: look_at.into(),
        up: glam::Vec3::Y,
        fov_y_deg: 40.0,
    }
    .basis(64, 36)
    .unwrap();
    let d = basis.pixel_direction(x, y, 64, 36);
    basis.origin + d * ((plane_y - basis.origin.y) / d.y)
}

/// The floor irradiance of a point source `SPOT_Y` above flat water of IOR 1.33 at
/// horizontal distance `rho` from its axis, `SPOT_DEPTH` under the water, per channel of
/// sigma_t: `I T(theta_i) exp(-sigma_t l) sin(theta_i) / (rho drho/dtheta_i)` with
/// `rho(theta_i) = h tan(theta_i) + d tan(theta_t)` solved by bisection (the flux
/// `I T dOmega` of the cone's annulus lands on the floor's annulus), `l = d / cos(theta_t)`.
fn point_source_floor(rho: f64, sigma_t: [f64; 3]) -> [f64; 3] {
    use caustics_core::optics::fresnel_dielectric;
    let (h, d, n) = (SPOT_Y, SPOT_DEPTH, 1.33f64);
    let rho_of = |ti: f64| h * ti.tan() + d * (ti.sin() / n).asin().tan();
    let (mut lo, mut hi) = (0.0f64, 1.5f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if rho_of(mid) < rho {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let ti = 0.5 * (lo + hi);
    let tt = (ti.sin() / n).asin();
    let drho = h / ti.cos().powi(2) + d * ti.cos() / (n * tt.cos().powi(3));
    let t = 1.0 - fresnel_dielectric(ti.cos() as f32, 1.0, 1.33) as f64;
    let geometry = if rho > 1e-9 {
        ti.sin() / (rho * drho)
    } else {
        1.0 / (drho * drho)
    };
    sigma_t.map(|s| 40.0 * t * (-s * d / tt.cos()).exp() * geometry)
}

/// `render --backend gpu` of a spot over flat water on this machine's device (lavapipe in
/// CI), validation on: the floor in the middle of the image has the point source's refracted
/// irradiance within 5 % (the median over the pixels of the ratio to the analytic value),
/// the light falls off away from the axis, the beams add volumetric light and every layer is
/// finite.
#[test]
fn gpu_render_under_a_spot_matches_the_point_source_floor_irradiance() {
    let dir = temp_dir("gpu-spot");
    let (camera, look_at) = ([0.0f32, 4.0, -3.0], [0.0f32, -1.5, 0.0]);
    let exr = render_spot(
        &dir,
        "spot",
        "[0.0, 4.0, -3.0]\nlook_at = [0.0, -1.5, 0.0]\nfov_y = 40.0",
        false,
        "reflected = false",
    );
    let (irr, w, h) = exr_layer(&exr, "surface_irradiance", RGB);
    let (normal, _, _) = exr_layer(&exr, "normal", ["X", "Y", "Z"]);
    let (volumetric, _, _) = exr_layer(&exr, "volumetric", RGB);
    assert_eq!((w, h), (64, 36));
    let sigma_t = [0.3, 0.15, 0.12];
    // Floor pixels whose point lies within 1 m of the axis (the lit disc's radius is
    // 2.5 tan 30 + 1.5 tan 22 = 2.05 m; the half-resolution splat and upsampling blur its
    // rim).
    let mut ratios = [Vec::new(), Vec::new(), Vec::new()];
    let (mut centre, mut rim) = (0.0f32, 0.0f32);
    for y in 0..h as u32 {
        for x in 0..w as u32 {
            let i = x as usize + w * y as usize;
            let p = pixel_on_plane(camera, look_at, x, y, -1.5);
            let rho = (p.x as f64).hypot(p.z as f64);
            if normal[i][1] < 0.999 || rho > 1.0 {
                continue;
            }
            let want = point_source_floor(rho, sigma_t);
            for k in 0..3 {
                ratios[k].push(irr[i][k] as f64 / want[k]);
            }
            if rho < 0.2 {
                centre = centre.max(irr[i][0]);
            }
            if rho > 0.9 {
                rim = rim.max(irr[i][0]);
            }
        }
    }
    let mut worst = 0f64;
    for (k, r) in ratios.iter_mut().enumerate() {
        assert!(r.len() > 50, "only {} floor pixels near the axis", r.len());
        r.sort_by(f64::total_cmp);
        let median = r[r.len() / 2];
        eprintln!(
            "channel {k}: median ratio to the point source {median:.4} over {} pixels",
            r.len()
        );
        worst = worst.max((median - 1.0).abs());
    }
    assert!(worst < 0.05, "spot floor irradiance off by {worst}");
    assert!(rim < centre, "no falloff: rim {rim} vs centre {centre}");
    let scattered = volumetric.iter().filter(|p| p[1] > 0.0).count();
    assert!(scattered > w * h / 10, "only {scattered} volumetric pixels");
    assert!(
        irr.iter()
            .chain(&volumetric)
            .flatten()
            .all(|v| v.is_finite()),
        "a layer is not finite"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The `[render]` toggles on the GPU path: a ceiling 0.5 m above the spot (which points
/// down, so it lights the ceiling only through the water), seen from above the water. With
/// `reflected` and `bounce` off no caustic light reaches it; with `reflected` on, the water's
/// mirror image of the spot lights it with `I R(theta_i) cos / d^2` (within 10 %: the
/// half-resolution splat at 256^2); with `bounce` on alone, light refracted to the floor and
/// mirrored up reaches it.
#[test]
fn gpu_render_splats_the_reflected_and_bounce_maps_when_toggled_on() {
    use caustics_core::optics::fresnel_dielectric;
    let dir = temp_dir("gpu-toggles");
    let (camera, look_at) = ([0.0f32, 1.0, -2.0], [0.0f32, 3.0, 0.0]);
    let camera_toml = "[0.0, 1.0, -2.0]\nlook_at = [0.0, 3.0, 0.0]\nfov_y = 40.0";
    let ceiling_light = |name: &str, maps: &str| -> (Vec<[f32; 3]>, Vec<usize>) {
        let exr = render_spot(&dir, name, camera_toml, true, maps);
        let (irr, w, h) = exr_layer(&exr, "surface_irradiance", RGB);
        let (normal, _, _) = exr_layer(&exr, "normal", ["X", "Y", "Z"]);
        let ceiling: Vec<usize> = (0..w * h).filter(|&i| normal[i][1] < -0.999).collect();
        assert!(
            ceiling.len() > w * h / 2,
            "{name}: the camera sees the ceiling"
        );
        (irr, ceiling)
    };
    let sum = |irr: &[[f32; 3]], px: &[usize]| px.iter().map(|&i| irr[i][1] as f64).sum::<f64>();

    let (off, ceiling) = ceiling_light("off", "reflected = false\nbounce = false");
    assert_eq!(
        sum(&off, &ceiling),
        0.0,
        "light reached the ceiling with both maps off"
    );

    let (reflected, ceiling) = ceiling_light("reflected", "reflected = true\nbounce = false");
    assert!(sum(&reflected, &ceiling) > 0.0);
    // The mirror image of the spot at y = -2.5, over the ceiling pixels within 1 m of the
    // axis (the lit disc is 5.5 tan 30 = 3.2 m wide).
    let image = glam::Vec3::new(0.0, -2.5, 0.0);
    let mut ratios = Vec::new();
    for &i in &ceiling {
        let (x, y) = ((i % 64) as u32, (i / 64) as u32);
        let p = pixel_on_plane(camera, look_at, x, y, 3.0);
        if p.x.hypot(p.z) > 1.0 {
            continue;
        }
        let d = (p - image).length();
        let cos = (3.0 - image.y) / d;
        let want = 40.0 * fresnel_dielectric(cos, 1.0, 1.33) * cos / (d * d);
        ratios.push(reflected[i][1] / want);
    }
    assert!(
        ratios.len() > 50,
        "only {} ceiling pixels near the axis",
        ratios.len()
    );
    ratios.sort_by(f32::total_cmp);
    let median = ratios[ratios.len() / 2];
    eprintln!(
        "reflected caustics on the ceiling: median ratio to the mirror image {median:.4} over \
         {} pixels",
        ratios.len()
    );
    assert!(
        (median - 1.0).abs() < 0.1,
        "reflected irradiance off by {median}"
    );

    let (bounce, ceiling) = ceiling_light("bounce", "reflected = false\nbounce = true");
    let bounced = sum(&bounce, &ceiling);
    eprintln!(
        "ceiling irradiance sums: off 0, reflected {}, bounce {bounced}",
        sum(&reflected, &ceiling)
    );
    assert!(
        bounced > 0.0,
        "the one-bounce map put no light on the ceiling"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Every hardware trace backend drives the whole GPU frame (the RT pipeline and ray queries
/// where the device has them, the compute BVH everywhere): `render --trace X --validate` of
/// the flat-floor scene with each of them on this machine's device (lavapipe has all three)
/// gives the same image. They trace the same rays against the same triangles, so beyond
/// float differences in the hits (ray-box and ray-triangle tests are the backends' own) the
/// frames agree: the beauty's mean within 0.1 % and 99 % of its pixels within 1 % of the
/// compute-bvh frame's.
#[test]
fn every_trace_backend_drives_the_gpu_frame() {
    let dir = temp_dir("gpu-backends");
    let scene_path = dir.join("flat_floor.toml");
    std::fs::write(&scene_path, FLAT_FLOOR).unwrap();
    let render = |trace: &str| -> Vec<[f32; 3]> {
        let exr = dir.join(format!("{trace}.exr"));
        let out = caustics(&[
            "render",
            "--trace",
            trace,
            "--validate",
            "--scene",
            scene_path.to_str().unwrap(),
            "--out",
            dir.join(format!("{trace}.png")).to_str().unwrap(),
            "--exr",
            exr.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "--trace {trace}: {stderr}");
        assert!(
            stderr.contains(&format!("--trace {trace}")) && stderr.contains("no errors, no leaks"),
            "--trace {trace}: {stderr}"
        );
        exr_layer(&exr, "beauty", RGB).0
    };
    let reference = render("compute-bvh");
    let mean = |img: &[[f32; 3]]| img.iter().flatten().map(|&v| f64::from(v)).sum::<f64>();
    for trace in ["rt-pipeline", "ray-query"] {
        let img = render(trace);
        let (a, b) = (mean(&img), mean(&reference));
        assert!(
            (a - b).abs() <= 1e-3 * b,
            "--trace {trace}: beauty sum {a} vs compute-bvh {b}"
        );
        let close = img
            .iter()
            .zip(&reference)
            .filter(|(p, q)| (0..3).all(|k| (p[k] - q[k]).abs() <= 0.01 * q[k].abs().max(1e-3)))
            .count();
        assert!(
            close * 100 >= img.len() * 99,
            "--trace {trace}: only {close} of {} pixels within 1 % of compute-bvh's",
            img.len()
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
