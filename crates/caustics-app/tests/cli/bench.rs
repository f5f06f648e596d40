//! `caustics bench --trace` and `caustics bench` (the GPU frame) at tiny sizes: their tables
//! and JSON.

use crate::*;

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

/// `caustics bench` (the GPU frame) at a tiny size: the table has every pass, the total and
/// the device, and the JSON has the settings and every pass with finite median <= p95 and
/// one sample per frame. Uploads into device-local buffers are staged as on a discrete GPU
/// (`CAUSTICS_STAGE_DEVICE_LOCAL`; lavapipe's memory is all host-visible), so that the count
/// of one submission a frame holds there too.
#[test]
fn bench_frame_prints_every_pass_and_writes_json() {
    let dir = temp_dir("bench-frame");
    let json = dir.join("frame.json");
    let scene = small_default_scene(&dir);
    let out = caustics_with_env(
        &[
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
        ],
        &[("CAUSTICS_STAGE_DEVICE_LOCAL", "1")],
    );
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
    // One submission a frame, the frame's own: the tracer's updates of the water and the
    // moving box are recorded into it.
    let submissions = report["submissions_per_frame"].as_f64().unwrap();
    assert_eq!(submissions, 1.0, "{report}");
    assert_eq!(
        report["host_waits_per_frame"],
        report["submissions_per_frame"]
    );
    let cpu = report["host_cpu_ms_per_frame"].as_f64().unwrap();
    assert!(cpu.is_finite() && cpu >= 0.0, "{cpu}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `bench --soak N`: N validated frames of the animated default scene (its water grid cut to
/// 16^2) at 16x16 with the clock running, then the summary: the allocations and memory the
/// same after the last frame as after the warm-up, no buffer or image made in between, and
/// the drift of both frame times; `--soak` with `--frames` is an error.
#[test]
fn bench_soak_reports_memory_and_drift_of_a_clean_frame_loop() {
    let dir = temp_dir("bench_soak");
    let scene = small_default_scene(&dir);
    let out = caustics(&[
        "bench",
        "--scene",
        scene.to_str().unwrap(),
        "--width",
        "16",
        "--height",
        "16",
        "--caustics-map",
        "64",
        "--warmup",
        "5",
        "--soak",
        "60",
    ]);
    let (stdout, stderr) = (
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr),
    );
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("Soak: 60 frames after 5 warm-up frames at 16x16"),
        "{stdout}"
    );
    assert!(stdout.contains("validation on"), "{stdout}");
    let line = |key: &str| {
        stdout
            .lines()
            .find(|l| l.trim_start().starts_with(key))
            .unwrap_or_else(|| panic!("no `{key}` line: {stdout}"))
            .to_string()
    };
    let allocations: Vec<u64> = line("allocations:")
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|w| w.parse().ok())
        .collect();
    assert_eq!(allocations.len(), 2, "{stdout}");
    assert_eq!(
        allocations[0], allocations[1],
        "the loop allocates: {stdout}"
    );
    assert!(
        line("buffers and images made").contains("timed frames: 0;"),
        "{stdout}"
    );
    for key in ["GPU span per frame:", "host time per frame:"] {
        assert!(line(key).contains("over the last 6"), "{stdout}");
    }
    assert!(
        stderr.contains("validation: no errors, no leaks"),
        "{stderr}"
    );
    expect_error(
        &["bench", "--soak", "5", "--frames", "5"],
        &["--soak", "--frames"],
    );
    expect_error(
        &["bench", "--trace", "--soak", "5"],
        &["--soak", "GPU-frame benchmark"],
    );
}
