//! The scene files under tests/scenes: every good one loads, and every file under
//! tests/scenes/bad fails with the error its first line announces
//! (`# expect: VARIANT DETAILS...`).

use std::path::{Path, PathBuf};

use caustics_core::scene::{self, Light, Scene, SceneError, SurfaceKind};

fn scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes")
}

fn toml_files(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .collect();
    files.sort();
    files
}

fn load(name: &str) -> Scene {
    scene::load(&scenes_dir().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn every_good_scene_file_loads() {
    let files = toml_files(&scenes_dir());
    assert!(files.len() >= 5, "{files:?}");
    for f in &files {
        let s = scene::load(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        assert_eq!(s.source.as_deref(), Some(f.as_path()));
        for (name, _) in &s.camera_presets {
            assert!(s.camera_named(name).is_some());
        }
    }
}

#[test]
fn test_scenes_have_the_features_they_are_named_for() {
    let flat = load("flat_pool.toml");
    assert!(matches!(flat.water.surface, SurfaceKind::Flat));
    assert_eq!(flat.objects.len(), 5);
    assert!(flat.camera_named("below").unwrap().position.y < flat.water.height);

    let spot = load("spot.toml");
    assert!(matches!(
        spot.light,
        Light::Spot {
            cone_angle_deg: 25.0,
            ..
        }
    ));
    assert!(matches!(&spot.water.surface, SurfaceKind::Waves(w) if w.len() == 2));

    let disp = load("dispersion.toml");
    assert!(disp.water.has_dispersion());
    assert_eq!(disp.water.ior.to_array(), [1.330, 1.336, 1.343]);

    let thin = load("thin_occluder.toml");
    let plank = &thin.objects[1];
    let (lo, hi) = plank.parts[0].mesh.bounds();
    let m = plank.world_transform(0.0);
    let thickness = m.transform_point3(hi).y - m.transform_point3(lo).y;
    assert!(thickness <= 0.011 && m.transform_point3(hi).y < thin.water.height);

    let g = load("gltf_objects.toml");
    assert_eq!(g.objects.len(), 3);
    assert!(g.objects.iter().all(|o| o.parts.len() == 2));
    // The third object's albedo overrides the file's red and green materials.
    assert!(
        g.objects[2]
            .parts
            .iter()
            .all(|p| p.albedo.to_array() == [0.3, 0.3, 0.9])
    );
    assert_ne!(g.objects[0].parts[0].albedo, g.objects[0].parts[1].albedo);
}

#[test]
fn every_bad_scene_file_fails_as_announced() {
    let files = toml_files(&scenes_dir().join("bad"));
    assert!(files.len() >= 10);
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        let expect = text
            .lines()
            .next()
            .and_then(|l| l.strip_prefix("# expect: "))
            .unwrap_or_else(|| panic!("{} lacks an `# expect:` first line", f.display()));
        let mut words = expect.split_whitespace();
        let variant = words.next().unwrap();
        let details: Vec<&str> = words.collect();
        let err = scene::load(&f)
            .map(|_| ())
            .expect_err(&f.display().to_string());
        let msg = err.to_string();
        let ok = match (&err, variant) {
            (SceneError::Syntax { line, column, .. }, "Syntax") => {
                format!("{line}:{column}") == details[0]
            }
            (
                SceneError::UnknownKey {
                    table,
                    key,
                    suggestion,
                    ..
                },
                "UnknownKey",
            ) => {
                table == details[0]
                    && key == details[1]
                    && suggestion.as_deref() == details.get(2).copied()
            }
            (SceneError::Type { key, .. }, "Type") => key == details[0],
            (SceneError::Invalid { key, .. }, "Invalid") => key == details[0],
            (SceneError::MissingKey { key, .. }, "MissingKey") => key == details[0],
            (SceneError::Gltf { .. }, "Gltf") => msg.contains(&details.join(" ")),
            _ => false,
        };
        assert!(ok, "{}: expected {expect}, got {err:?}", f.display());
        // Messages name the file they are about (the scene file, or the glTF file).
        let stem = f.file_stem().unwrap().to_string_lossy().into_owned();
        assert!(
            msg.contains(&stem) || matches!(err, SceneError::Gltf { .. }),
            "{msg}"
        );
    }
}

/// The built-in scene's presets: the chapter's view from above and its views from below,
/// those with the secondary volumetric bounce and their own tessellation limits, which
/// `Scene::apply_preset` sets; the plain presets and `default` change nothing, and a preset
/// key outside its range is an error naming it.
#[test]
fn presets_carry_the_render_settings_they_are_shown_with() {
    let base = Scene::builtin_default();
    assert!(!base.render.bounce && base.render.max_tessellation == 16);
    let names: Vec<&str> = base
        .camera_presets
        .iter()
        .map(|(n, _)| n.as_str())
        .collect();
    assert_eq!(
        names,
        [
            "above",
            "below",
            "below_bounce",
            "below_bounce_high",
            "below_box"
        ]
    );
    for (name, bounce, tessellation) in [
        ("default", false, 16),
        ("above", false, 16),
        ("below", false, 16),
        ("below_bounce", true, 16),
        ("below_bounce_high", true, 32),
        ("below_box", true, 16),
    ] {
        let mut scene = base.clone();
        let camera = scene.apply_preset(name).expect("the preset");
        assert_eq!(camera, *base.camera_named(name).unwrap(), "{name}");
        assert_eq!(scene.render.bounce, bounce, "{name}");
        assert_eq!(scene.render.max_tessellation, tessellation, "{name}");
        if name.starts_with("below") {
            assert!(
                camera.position.y < base.water.height,
                "{name} is under water"
            );
        }
    }
    assert!(base.clone().apply_preset("nowhere").is_none());
    let text = "[camera]\nposition = [0, 1, -3]\nlook_at = [0, 0, 0]\n\
        [camera.presets.p]\nposition = [0, -1, -3]\nlook_at = [0, -1, 0]\nmax_tessellation = 100\n\
        [light]\ntype = \"directional\"\ndirection = [0, -1, 0.1]\nirradiance = [1, 1, 1]\n\
        [water]\nsize = [4, 4]\n";
    let e = scene::parse(text, Path::new("."), "presets.toml").expect_err("out of range");
    assert!(
        e.to_string().contains("camera.presets.p.max_tessellation"),
        "{e}"
    );
}

/// A scene's light and cameras taken from a glTF file as Blender exports it
/// (`tests/scenes/assets/tools/blender_scene.glb`: a sun, a spot, a point light and the
/// camera `view`): `[light] from` picks the light by `name` (the file has two usable ones,
/// so without a name it is an error listing them), `[camera] from` makes the file's camera
/// the scene's and a preset under its node name; a point light is refused naming why.
#[test]
fn light_and_cameras_come_from_a_gltf_file() {
    let scene_text = |light: &str| {
        format!(
            "[camera]\nfrom = \"assets/tools/blender_scene.glb\"\n[light]\n{light}\n\
             [water]\nsize = [8, 8]\n[[object]]\nmesh = \"assets/tools/blender_scene.glb\"\n"
        )
    };
    let parse = |text: &str| scene::parse(text, &scenes_dir(), "blender.toml");
    let s = parse(&scene_text(
        "from = \"assets/tools/blender_scene.glb\"\nname = \"sun\"",
    ))
    .expect("the sun and the camera from the file");
    assert!(
        matches!(s.light, Light::Directional { .. }),
        "{:?}",
        s.light
    );
    assert!(s.camera_named("view").is_some(), "{:?}", s.camera_presets);
    assert_eq!(*s.camera_named("view").unwrap(), s.camera);
    let spot = parse(&scene_text(
        "from = \"assets/tools/blender_scene.glb\"\nname = \"spot\"",
    ))
    .expect("the spot");
    assert!(matches!(spot.light, Light::Spot { .. }), "{:?}", spot.light);
    let e = parse(&scene_text("from = \"assets/tools/blender_scene.glb\""))
        .expect_err("two usable lights and no name");
    assert!(e.to_string().contains("light.name"), "{e}");
    let e = parse(&scene_text(
        "from = \"assets/tools/blender_scene.glb\"\nname = \"lamp\"",
    ))
    .expect_err("a point light");
    assert!(e.to_string().contains("lamp"), "{e}");
    let e = parse(&scene_text(
        "from = \"assets/tools/blender_scene.glb\"\nirradiance = 3",
    ))
    .expect_err("from with the light's own keys");
    assert!(e.to_string().contains("irradiance"), "{e}");
}
