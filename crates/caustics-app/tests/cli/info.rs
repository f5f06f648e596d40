//! `caustics info`: the default scene and every trace backend, and `info --trace` agreeing
//! with that list.

use crate::*;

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
