//! `caustics view` as a user runs it: in a window on a virtual X display (`xvfb-run`, which
//! `ci/test.sh` installs) it shows the frame `caustics render` writes for the same settings,
//! validation on, and each debug view (`--layer`) drawn; without a display, and with bad
//! arguments, it exits with code 2 and one message saying what to do, before any slow work.

use std::path::Path;
use std::process::{Command, Output};

fn caustics() -> Command {
    Command::new(env!("CARGO_BIN_EXE_caustics"))
}

fn run(command: &mut Command) -> Output {
    command.output().expect("the command runs")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// An 8-bit RGB PNG's size and bytes.
fn read_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let file = std::fs::File::open(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut reader = png::Decoder::new(std::io::BufReader::new(file))
        .read_info()
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut bytes = vec![0; reader.output_buffer_size().expect("a PNG of a sane size")];
    let info = reader.next_frame(&mut bytes).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb, "{}", path.display());
    bytes.truncate(info.buffer_size());
    (info.width, info.height, bytes)
}

#[test]
fn the_window_shows_the_frame_that_render_writes() {
    let dir = tempdir();
    let (shown, written) = (dir.join("view.png"), dir.join("render.png"));
    // The built-in scene as a file, watched (`--watch`) while the viewer runs.
    let scene = dir.join("pool.toml");
    std::fs::write(&scene, caustics_core::scene::DEFAULT_SCENE_TOML).unwrap();
    let scene = scene.to_str().unwrap().to_string();
    let size = [
        "--scene",
        &scene,
        "--width",
        "64",
        "--height",
        "36",
        "--caustics-map",
        "64",
        "--time",
        "0.5",
    ];
    // `timeout`: a viewer that never closes fails the test instead of hanging CI.
    let mut xvfb = Command::new("timeout");
    xvfb.args(["300", "xvfb-run", "-a", "-s", "-screen 0 1280x800x24"])
        .arg(env!("CARGO_BIN_EXE_caustics"))
        .arg("view")
        .args(size)
        .args([
            "--paused",
            "--frames",
            "3",
            "--validate",
            "--watch",
            "--save",
        ])
        .arg(&shown);
    let out = run(&mut xvfb);
    let err = stderr(&out);
    assert_ne!(
        out.status.code(),
        Some(124),
        "the viewer did not close after its frames: {err}"
    );
    assert_ne!(
        out.status.code(),
        Some(127),
        "xvfb-run is not installed: install the Debian package xvfb (ci/test.sh does)"
    );
    assert!(out.status.success(), "the viewer failed: {err}");
    assert!(
        err.contains("validation: no errors, no leaks"),
        "the viewer's device should end clean: {err}"
    );
    let out = run(caustics()
        .arg("render")
        .args(size)
        .arg("--out")
        .arg(&written));
    assert!(out.status.success(), "render failed: {}", stderr(&out));
    let (vw, vh, view) = read_png(&shown);
    let (rw, rh, render) = read_png(&written);
    assert_eq!((vw, vh), (rw, rh));
    assert_eq!((vw, vh), (64, 36));
    // Up to the order of the splat's float atomics, which can move a byte by one.
    let worst = view
        .iter()
        .zip(&render)
        .map(|(a, b)| a.abs_diff(*b))
        .max()
        .unwrap_or(0);
    assert!(
        worst <= 1,
        "the viewer's frame differs from render's by up to {worst}"
    );
    assert!(
        view.iter().any(|&b| b > 16),
        "the frame should not be black"
    );
}

#[test]
fn without_a_display_the_viewer_says_what_to_do() {
    for display in [None, Some(":97")] {
        let mut command = caustics();
        command
            .args(["view", "--frames", "1"])
            .env_remove("WAYLAND_DISPLAY")
            .env_remove("WAYLAND_SOCKET");
        match display {
            None => command.env_remove("DISPLAY"),
            Some(d) => command.env("DISPLAY", d),
        };
        let start = std::time::Instant::now();
        let out = run(&mut command);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{display:?}: {err}");
        assert!(!err.contains("panicked"), "{display:?}: {err}");
        for needle in [
            "cannot open a window",
            "needs a display",
            "xvfb-run",
            "caustics render",
        ] {
            assert!(
                err.contains(needle),
                "{display:?}: `{needle}` missing from: {err}"
            );
        }
        assert_eq!(
            err.trim().lines().count(),
            1,
            "{display:?}: one message: {err}"
        );
        // Before the renderer is made (which takes seconds on lavapipe).
        assert!(
            start.elapsed().as_secs_f32() < 5.0,
            "{display:?}: the display should be checked first"
        );
    }
}

/// Each debug view (`--layer`), shown in the window on the virtual display and saved: drawn,
/// not black, validation on.
#[test]
fn each_debug_view_is_shown_in_the_window() {
    let dir = tempdir();
    for layer in [
        "caustics-map-positions",
        "caustics-map-normals",
        "step-3-traced-hits",
        "gather-photon-count",
        "gather-relative-noise",
        "water-compression-ratio",
        "beam-tessellation-factor",
        "water-mesh-wireframe",
        "beam-hulls-wireframe",
    ] {
        let saved = dir.join(format!("{layer}.png"));
        let mut xvfb = Command::new("timeout");
        xvfb.args(["300", "xvfb-run", "-a", "-s", "-screen 0 1280x800x24"])
            .arg(env!("CARGO_BIN_EXE_caustics"))
            .arg("view")
            .args(["--width", "64", "--height", "36", "--caustics-map", "64"])
            .args([
                "--paused",
                "--frames",
                "1",
                "--validate",
                "--layer",
                layer,
                "--save",
            ])
            .arg(&saved);
        let out = run(&mut xvfb);
        let err = stderr(&out);
        assert!(out.status.success(), "{layer}: the viewer failed: {err}");
        assert!(
            err.contains("validation: no errors, no leaks"),
            "{layer}: the viewer's device should end clean: {err}"
        );
        let (w, h, bytes) = read_png(&saved);
        assert_eq!((w, h), (64, 36), "{layer}");
        let drawn = bytes
            .chunks_exact(3)
            .filter(|p| p.iter().any(|&c| c > 16))
            .count();
        assert!(
            drawn > (w * h / 10) as usize,
            "{layer}: {drawn} of {} pixels drawn",
            w * h
        );
    }
}

#[test]
fn bad_arguments_are_refused_before_the_window() {
    for (args, needle) in [
        (&["--caustics-map", "100"][..], "power of two"),
        (&["--frames", "0"][..], "--frames must be at least 1"),
        (&["--save", "frame.jpg"][..], "must end in .png"),
        (&["--trace", "cpu"][..], "GPU trace backend"),
        (&["--camera", "sideways"][..], "no camera `sideways`"),
        (&["--width", "1"][..], "out of range"),
        (&["--time", "NaN"][..], "finite"),
        (&["--scene", "no/such/scene.toml"][..], "no/such/scene.toml"),
        (&["--watch"][..], "--watch needs a scene file"),
        (&["--layer", "normals"][..], "unknown layer `normals`"),
    ] {
        // No display either: an argument error must come first.
        let out = run(caustics()
            .arg("view")
            .args(args)
            .env_remove("DISPLAY")
            .env_remove("WAYLAND_DISPLAY"));
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(needle),
            "{args:?}: `{needle}` missing from: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

/// A fresh folder under the target directory's temporary space.
fn tempdir() -> std::path::PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "view-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}
