//! `caustics render`: the PNG and layered EXR of one frame, and numbered files of a
//! sequence on both backends.

use std::process::Command;

use crate::*;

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

/// A write that fails part-way (the fault hook `CAUSTICS_FAULT_WRITE=N`: every output file
/// fails after its first N bytes, as a full disk would) exits with code 2 naming the file,
/// leaves no truncated or temporary file, and keeps an earlier render's file as it was: the
/// files are written beside their names and renamed into place.
#[test]
fn a_failed_write_keeps_the_earlier_file_and_leaves_no_partial_one() {
    let dir = temp_dir("fault_write");
    let png = dir.join("frame.png");
    let exr = dir.join("frame.exr");
    let render = |seed: &str, fault: Option<&str>| {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_caustics"));
        cmd.args([
            "render",
            "--backend",
            "reference",
            "--width",
            "16",
            "--height",
            "9",
        ])
        .args(["--photons", "20000", "--seed", seed, "--out"])
        .arg(&png);
        if let Some(n) = fault {
            cmd.env("CAUSTICS_FAULT_WRITE", n);
        }
        cmd.output().expect("the caustics binary runs")
    };
    let out = render("1", None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (png0, exr0) = (std::fs::read(&png).unwrap(), std::fs::read(&exr).unwrap());
    assert!(
        png0.len() < 1000 && exr0.len() > 1000,
        "{} {}",
        png0.len(),
        exr0.len()
    );
    // The PNG fails (after 100 bytes), then, with a larger limit, the EXR after it.
    for (limit, failing) in [("100", &png), ("1000", &exr)] {
        let out = render("2", Some(limit));
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        let name = failing.file_name().unwrap().to_string_lossy();
        assert!(
            stderr.contains("cannot write") && stderr.contains(&*name),
            "{stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        assert_eq!(
            names,
            ["frame.exr", "frame.png"],
            "no temporary file is left"
        );
        assert_eq!(
            std::fs::read(&exr).unwrap(),
            exr0,
            "the earlier EXR is kept"
        );
        if failing == &png {
            assert_eq!(
                std::fs::read(&png).unwrap(),
                png0,
                "the earlier PNG is kept"
            );
        }
    }
}

/// `render --camera all` writes one PNG and EXR per preset of the scene, each named after its
/// preset; the README's gallery (docs/gallery, made by ci/gallery.sh) holds one 480x270 image
/// per preset of the built-in scene, so a preset added or renamed without its image fails.
#[test]
fn camera_all_renders_every_preset_and_the_gallery_has_each() {
    let dir = temp_dir("camera_all");
    let scene = small_default_scene(&dir);
    let out = caustics(&[
        "render",
        "--scene",
        scene.to_str().unwrap(),
        "--camera",
        "all",
        "--width",
        "16",
        "--height",
        "9",
        "--caustics-map",
        "64",
        "--out",
        dir.join("shot.png").to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let presets = [
        "above",
        "below",
        "below_bounce",
        "below_bounce_high",
        "below_box",
    ];
    for name in presets {
        for ext in ["png", "exr"] {
            let file = dir.join(format!("shot_{name}.{ext}"));
            assert!(file.is_file(), "{} missing", file.display());
        }
    }
    for name in presets {
        let file = repo().join(format!("docs/gallery/caustics_{name}.png"));
        let decoder = png::Decoder::new(std::io::BufReader::new(
            std::fs::File::open(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display())),
        ));
        let info = decoder.read_info().expect("a PNG").info().clone();
        assert_eq!((info.width, info.height), (480, 270), "{}", file.display());
    }
    let gallery = std::fs::read_dir(repo().join("docs/gallery"))
        .unwrap()
        .count();
    assert_eq!(
        gallery,
        presets.len(),
        "one gallery image per preset, no others"
    );
}
