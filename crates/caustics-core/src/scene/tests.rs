//! Tests of the scene parser, its error messages and glTF loading.

use std::path::{Path, PathBuf};

use glam::Vec3;

use super::*;
use crate::phase::PhaseFunction;

/// A minimal valid scene; tests append tables or lines to make it invalid.
const MINIMAL: &str = r#"
[camera]
position = [0, 1, -5]
look_at = [0, 0, 0]

[light]
direction = [0, -2, 0]
irradiance = [1, 1, 1]

[water]
size = [4, 4]
"#;

fn parse_str(text: &str) -> Result<Scene, SceneError> {
    parse(text, Path::new("."), "test.toml")
}

/// MINIMAL with `extra` appended.
fn with(extra: &str) -> Result<Scene, SceneError> {
    parse_str(&format!("{MINIMAL}\n{extra}"))
}

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/scenes/assets")
}

/// A fresh, empty folder under the system temp folder for this test.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("caustics-scene-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn invalid_message(r: Result<Scene, SceneError>, key: &str) -> String {
    match r {
        Err(SceneError::Invalid {
            key: k, message, ..
        }) => {
            assert_eq!(k, key);
            message
        }
        other => panic!("expected Invalid for {key}, got {other:?}"),
    }
}

#[test]
fn minimal_scene_gets_model_defaults() {
    let s = parse_str(MINIMAL).unwrap();
    assert_eq!(s.render, RenderSettings::default());
    assert_eq!(s.environment, Environment::default());
    assert_eq!(s.medium, Medium::VACUUM);
    assert_eq!(s.camera.fov_y_deg, 45.0);
    assert!(matches!(s.water.surface, SurfaceKind::Flat));
    assert_eq!(s.water.ior, Vec3::splat(1.33));
    assert_eq!(s.water.resolution, 128);
    assert!(s.objects.is_empty() && s.camera_presets.is_empty());
    // The light direction is normalised on load and keeps its sense (the way light travels).
    let Light::Directional { direction, .. } = s.light else {
        panic!()
    };
    assert_eq!(direction, Vec3::NEG_Y);
}

#[test]
fn default_scene_parses_and_matches_its_description() {
    let s = Scene::builtin_default();
    assert!(s.source.is_none());
    let above = s.camera_named("above").unwrap();
    let below = s.camera_named("below").unwrap();
    assert_eq!(s.camera_named("default"), Some(&s.camera));
    assert!(s.camera_named("sideways").is_none());
    // `above` is above the water looking down; `below` is under it.
    assert!(above.position.y > s.water.height && above.look_at.y < above.position.y);
    assert!(below.position.y < s.water.height && below.look_at.y < s.water.height);
    let Light::Directional {
        direction,
        irradiance,
    } = s.light
    else {
        panic!("sun expected")
    };
    let elevation = (-direction.y).asin().to_degrees();
    assert!((elevation - 50.0).abs() < 0.1, "sun elevation {elevation}");
    assert!(irradiance.min_element() > 0.0);
    let SurfaceKind::Fft(fft) = &s.water.surface else {
        panic!("FFT ocean expected")
    };
    assert!((3.0..=5.0).contains(&fft.wind_speed) && (0.5..=1.0).contains(&fft.choppiness));
    assert_eq!(fft.tile_size, 8.0);
    assert_eq!((s.water.size.x, s.water.resolution), (8.0, 128));
    assert!(
        s.medium.absorption.x > s.medium.absorption.y
            && s.medium.absorption.x > s.medium.absorption.z
    );
    assert!(
        matches!(s.medium.phase, PhaseFunction::HenyeyGreenstein { g } if (0.6..=0.8).contains(&g))
    );
    let triangles: usize = s
        .objects
        .iter()
        .flat_map(|o| &o.parts)
        .map(|p| p.mesh.triangle_count())
        .sum();
    assert!((1000..6000).contains(&triangles), "{triangles} triangles");
    assert_eq!(
        s.objects.iter().filter(|o| o.animation.is_some()).count(),
        1
    );
    // Some geometry (the walls) rises above the water so reflected caustics can land on it.
    let tops_above_water = s
        .objects
        .iter()
        .filter(|o| {
            let m = o.world_transform(0.0);
            o.parts[0]
                .mesh
                .positions
                .iter()
                .any(|&p| m.transform_point3(p).y > s.water.height + 0.3)
        })
        .count();
    assert_eq!(tops_above_water, 4);
    assert_eq!(
        (s.render.width, s.render.height, s.render.photons),
        (480, 270, 4_000_000)
    );
    // Repeated primitives share one mesh.
    let boxes: Vec<_> = s.objects.iter().filter(|o| o.source == "box").collect();
    assert!(
        boxes.len() >= 9
            && boxes
                .iter()
                .all(|b| std::sync::Arc::ptr_eq(&b.parts[0].mesh, &boxes[0].parts[0].mesh))
    );
}

#[test]
fn syntax_errors_report_one_based_line_and_column() {
    let text = "[camera]\nposition = [0, 1, 2]\nlook_at = = [0, 0, 0]\n";
    match parse_str(text) {
        Err(SceneError::Syntax {
            file,
            line,
            column,
            message,
        }) => {
            assert_eq!((file.as_str(), line, column), ("test.toml", 3, 11));
            assert!(!message.is_empty());
        }
        other => panic!("{other:?}"),
    }
    let e = parse_str("a = 1\na = 2\n").unwrap_err();
    assert!(
        e.to_string()
            .starts_with("test.toml:2:1: TOML syntax error: duplicate key"),
        "{e}"
    );
}

#[test]
fn line_col_counts_characters_from_one() {
    let text = "ab\néx = 1\n";
    assert_eq!(parse::line_col(text, 0), (1, 1));
    assert_eq!(parse::line_col(text, 3), (2, 1));
    // 'x' follows the two-byte 'é', so it is byte 5 but character column 2.
    assert_eq!(parse::line_col(text, 5), (2, 2));
    assert_eq!(parse::line_col(text, 999), (3, 1));
}

#[test]
fn unknown_keys_name_the_table_and_suggest_the_nearest_key() {
    let e = with(
        "[[water.waves]]\namplitude = 0.1\nwavelength = 2\n[[water.waves]]\namplitude = 0.1\nwavelenght = 2\n",
    )
    .map(|_| ())
    .unwrap_err();
    // The surface is flat, so the waves are rejected before their keys are read; use waves.
    assert!(matches!(e, SceneError::Invalid { .. }), "{e:?}");
    let text = MINIMAL.replace("size = [4, 4]", "size = [4, 4]\nsurface = \"waves\"")
        + "[[water.waves]]\namplitude = 0.1\nwavelength = 2\n[[water.waves]]\namplitude = 0.1\nwavelenght = 2\n";
    match parse_str(&text) {
        Err(e @ SceneError::UnknownKey { .. }) => {
            let SceneError::UnknownKey {
                table,
                key,
                suggestion,
                ..
            } = &e
            else {
                unreachable!()
            };
            assert_eq!(
                (table.as_str(), key.as_str()),
                ("water.waves[1]", "wavelenght")
            );
            assert_eq!(suggestion.as_deref(), Some("wavelength"));
            assert!(e.to_string().contains("did you mean `wavelength`?"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    match with("[rendr]\nwidth = 4\n") {
        Err(SceneError::UnknownKey {
            table,
            key,
            suggestion,
            ..
        }) => {
            assert_eq!((table.as_str(), key.as_str()), ("top level", "rendr"));
            assert_eq!(suggestion.as_deref(), Some("render"));
        }
        other => panic!("{other:?}"),
    }
    match with("[render]\nqqqqqq = 1\n") {
        Err(
            e @ SceneError::UnknownKey {
                suggestion: None, ..
            },
        ) => {
            assert!(e.to_string().contains("remove it"), "{e}")
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn wrong_types_say_what_was_expected() {
    let cases = [
        ("[render]\nwidth = \"wide\"\n", "render.width", "an integer"),
        ("[render]\nwidth = 480.0\n", "render.width", "an integer"),
        (
            "[render]\ndenoise = 1\n",
            "render.denoise",
            "a boolean (true or false)",
        ),
        (
            "[environment]\nsky_zenith = [1, 2]\n",
            "environment.sky_zenith",
            "an array of 3 numbers",
        ),
        (
            "[environment]\nsky_zenith = [1, \"x\", 2]\n",
            "environment.sky_zenith",
            "an array of 3 numbers",
        ),
        ("[[object]]\nmesh = 3\n", "object[0].mesh", "a string"),
        (
            "[environment]\nsky_zenith = { r = 1 }\n",
            "environment.sky_zenith",
            "a number or an array of 3 numbers",
        ),
    ];
    for (extra, key, expected) in cases {
        match with(extra) {
            Err(e @ SceneError::Type { .. }) => {
                let SceneError::Type {
                    key: k,
                    expected: x,
                    ..
                } = &e
                else {
                    unreachable!()
                };
                assert_eq!((k.as_str(), x.as_str()), (key, expected), "{e}");
            }
            other => panic!("{extra}: {other:?}"),
        }
    }
    assert!(matches!(
        parse_str(&format!("render = 3\n{MINIMAL}")),
        Err(SceneError::Type { key, expected, .. }) if key == "render" && expected == "a table"
    ));
    let e = with("[render]\nwidth = \"wide\"\n")
        .unwrap_err()
        .to_string();
    assert_eq!(
        e,
        "test.toml: `render.width` must be an integer, but it is a string"
    );
}

#[test]
fn non_finite_numbers_are_rejected() {
    for (extra, key) in [
        ("[render]\nexposure = nan\n", "render.exposure"),
        ("[render]\nexposure = inf\n", "render.exposure"),
        ("[render]\nexposure = -inf\n", "render.exposure"),
        ("[render]\nexposure = 1e300\n", "render.exposure"),
        (
            "[environment]\nsky_horizon = [1, nan, 1]\n",
            "environment.sky_horizon",
        ),
    ] {
        let m = invalid_message(with(extra), key);
        assert!(m.contains("not a finite number"), "{m}");
    }
    let text = MINIMAL.replace("[0, -2, 0]", "[0, nan, 0]");
    invalid_message(parse_str(&text), "light.direction");
}

#[test]
fn zero_and_negative_sizes_are_rejected() {
    let m = invalid_message(
        parse_str(&MINIMAL.replace("[4, 4]", "[0, 4]")),
        "water.size",
    );
    assert!(m.contains("greater than 0"), "{m}");
    invalid_message(
        parse_str(&MINIMAL.replace("[4, 4]", "[4, -1]")),
        "water.size",
    );
    invalid_message(
        with("[[object]]\nmesh = \"box\"\nscale = [1, -1, 1]\n"),
        "object[0].scale",
    );
    invalid_message(
        with("[[object]]\nmesh = \"box\"\nscale = 0\n"),
        "object[0].scale",
    );
    let waves = MINIMAL.replace("size = [4, 4]", "size = [4, 4]\nsurface = \"waves\"");
    invalid_message(
        parse_str(&format!(
            "{waves}[[water.waves]]\namplitude = 0.1\nwavelength = 0\n"
        )),
        "water.waves[0].wavelength",
    );
    invalid_message(
        with("[[object]]\nmesh = \"box\"\nanimation = { bob_period = 0 }\n"),
        "object[0].animation.bob_period",
    );
    invalid_message(
        with("[medium]\nabsorption = [0.1, -0.1, 0]\n"),
        "medium.absorption",
    );
}

#[test]
fn out_of_range_integers_name_the_allowed_values() {
    let m = invalid_message(
        with("[render]\ncaustics_map = 5000\n"),
        "render.caustics_map",
    );
    assert_eq!(
        m,
        "render.caustics_map = 5000 is out of range: use a power of two from 16 to 4096"
    );
    for v in [1000, 8, 8192, 0, -16] {
        invalid_message(
            with(&format!("[render]\ncaustics_map = {v}\n")),
            "render.caustics_map",
        );
    }
    for v in [16, 1024, 4096] {
        assert_eq!(
            with(&format!("[render]\ncaustics_map = {v}\n"))
                .unwrap()
                .render
                .caustics_map,
            v
        );
    }
    for v in ["1", "1025", "-3", "99999999999"] {
        let text = MINIMAL.replace("size = [4, 4]", &format!("size = [4, 4]\nresolution = {v}"));
        let m = invalid_message(parse_str(&text), "water.resolution");
        assert!(m.contains("use an integer from 2 to 1024"), "{m}");
    }
    invalid_message(with("[render]\nwidth = 0\n"), "render.width");
    invalid_message(
        with("[render]\nmax_tessellation = 65\n"),
        "render.max_tessellation",
    );
    invalid_message(with("[render]\nphotons = 0\n"), "render.photons");
    invalid_message(
        parse_str(&MINIMAL.replace("look_at = [0, 0, 0]", "look_at = [0, 0, 0]\nfov_y = 180")),
        "camera.fov_y",
    );
    invalid_message(
        parse_str(&MINIMAL.replace("size = [4, 4]", "size = [4, 4]\nior = 0.9")),
        "water.ior",
    );
    invalid_message(
        parse_str(&MINIMAL.replace("size = [4, 4]", "size = [4, 4]\nior = [1.33, 1.34, 3.5]")),
        "water.ior",
    );
    invalid_message(
        with("[[object]]\nmesh = \"box\"\nalbedo = [0.5, 1.2, 0.5]\n"),
        "object[0].albedo",
    );
    invalid_message(
        with("[medium]\nphase = { type = \"hg\", g = 1.0 }\n"),
        "medium.phase.g",
    );
}

#[test]
fn missing_keys_and_tables() {
    // A misspelt table is reported as an unknown key before the missing table it leaves.
    let no_light = MINIMAL.replace("[light]", "[ligth]");
    assert!(matches!(
        parse_str(&no_light),
        Err(SceneError::UnknownKey { suggestion: Some(s), .. }) if s == "light"
    ));
    let text = "[camera]\nposition = [0, 1, -5]\nlook_at = [0, 0, 0]\n[water]\n";
    match parse_str(text) {
        Err(e @ SceneError::MissingKey { .. }) => {
            assert!(e.to_string().contains("`[light]`"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    let text = MINIMAL.replace("look_at = [0, 0, 0]", "");
    assert!(
        matches!(parse_str(&text), Err(SceneError::MissingKey { key, .. }) if key == "camera.look_at")
    );
    assert!(
        matches!(with("[[object]]\nalbedo = 0.5\n"), Err(SceneError::MissingKey { key, .. }) if key == "object[0].mesh")
    );
    let waves = MINIMAL.replace("size = [4, 4]", "size = [4, 4]\nsurface = \"waves\"");
    assert!(
        matches!(parse_str(&waves), Err(SceneError::MissingKey { key, .. }) if key == "[[water.waves]]")
    );
}

#[test]
fn lights_are_checked_and_normalised() {
    let zero = MINIMAL.replace("[0, -2, 0]", "[0, 0, 0]");
    let m = invalid_message(parse_str(&zero), "light.direction");
    assert!(m.contains("non-zero"), "{m}");
    let spot = MINIMAL.replace(
        "direction = [0, -2, 0]\nirradiance = [1, 1, 1]",
        "type = \"spot\"\nposition = [0, 3, 0]\ndirection = [0, -3, 4]\ncone_angle = 30\nintensity = 50",
    );
    let Light::Spot {
        position,
        direction,
        cone_angle_deg,
        intensity,
    } = parse_str(&spot).unwrap().light
    else {
        panic!()
    };
    assert_eq!(
        (position, cone_angle_deg, intensity),
        (Vec3::new(0.0, 3.0, 0.0), 30.0, Vec3::splat(50.0))
    );
    assert!(direction.abs_diff_eq(Vec3::new(0.0, -0.6, 0.8), 1e-6));
    invalid_message(
        parse_str(&spot.replace("cone_angle = 30", "cone_angle = 95")),
        "light.cone_angle",
    );
    invalid_message(
        parse_str(&spot.replace("cone_angle = 30", "cone_angle = 0")),
        "light.cone_angle",
    );
    // A directional-light key on a spot light is unknown there.
    assert!(matches!(
        parse_str(&spot.replace("intensity = 50", "irradiance = 50")),
        Err(SceneError::UnknownKey { table, key, .. }) if table == "light" && key == "irradiance"
    ));
    let m = invalid_message(
        parse_str(&MINIMAL.replace("[light]", "[light]\ntype = \"spott\"")),
        "light.type",
    );
    assert!(m.contains("did you mean \"spot\"?"), "{m}");
}

#[test]
fn water_surfaces_parse_with_their_own_keys() {
    let base = MINIMAL.replace(
        "size = [4, 4]",
        "size = [4, 6]\nior = [1.330, 1.336, 1.343]",
    );
    let fft = parse_str(&base.replace(
        "[water]",
        "[water]\nsurface = \"fft\"\nwind_speed = 5\nspectrum = \"jonswap\"\nfetch = 5000",
    ))
    .unwrap();
    assert!(fft.water.has_dispersion());
    let SurfaceKind::Fft(o) = fft.water.surface else {
        panic!()
    };
    assert_eq!(
        (o.wind_speed, o.tile_size, o.amplitude_scale),
        (5.0, 6.0, 1.0)
    );
    assert_eq!(
        o.spectrum,
        Spectrum::Jonswap {
            gamma: 3.3,
            fetch: 5000.0
        }
    );
    // An FFT key on a flat surface is named as belonging to another surface kind.
    let m = invalid_message(
        parse_str(&base.replace("[water]", "[water]\nwind_speed = 5")),
        "water.wind_speed",
    );
    assert!(m.contains("surface = \"fft\""), "{m}");
    let m = invalid_message(
        parse_str(&base.replace("[water]", "[water]\nsurface = \"fft\"\ngamma = 2")),
        "water.gamma",
    );
    assert!(m.contains("jonswap"), "{m}");
    invalid_message(
        parse_str(&base.replace("[water]", "[water]\nsurface = \"fft\"\nwind_speed = 0")),
        "water.wind_speed",
    );
    let m = invalid_message(
        parse_str(&base.replace("[water]", "[water]\nsurface = \"wave\"")),
        "water.surface",
    );
    assert!(m.contains("did you mean \"waves\"?"), "{m}");
    let waves = base.replace("[water]", "[water]\nsurface = \"waves\"")
        + "[[water.waves]]\namplitude = 0.05\nwavelength = 1.5\ndirection = 30\nphase = 1\nsteepness = 0.5\n";
    let SurfaceKind::Waves(w) = parse_str(&waves).unwrap().water.surface else {
        panic!()
    };
    assert_eq!(
        w,
        vec![Wave {
            amplitude: 0.05,
            wavelength: 1.5,
            direction_deg: 30.0,
            phase: 1.0,
            steepness: 0.5
        }]
    );
    invalid_message(
        parse_str(&waves.replace("steepness = 0.5", "steepness = 1.5")),
        "water.waves[0].steepness",
    );
}

#[test]
fn phase_functions_parse() {
    let cases = [
        ("\"isotropic\"", PhaseFunction::Isotropic),
        ("\"rayleigh\"", PhaseFunction::Rayleigh),
        ("{ type = \"rayleigh\" }", PhaseFunction::Rayleigh),
        (
            "{ type = \"hg\", g = 0.6 }",
            PhaseFunction::HenyeyGreenstein { g: 0.6 },
        ),
        (
            "{ type = \"schlick\", k = -0.3 }",
            PhaseFunction::Schlick { k: -0.3 },
        ),
        (
            "{ type = \"cornette-shanks\", g = 0.8 }",
            PhaseFunction::CornetteShanks { g: 0.8 },
        ),
    ];
    for (src, want) in cases {
        let s = with(&format!("[medium]\nscattering = 0.2\nphase = {src}\n")).unwrap();
        assert_eq!(s.medium.phase, want, "{src}");
        assert_eq!(s.medium.scattering, Vec3::splat(0.2));
    }
    assert!(matches!(
        with("[medium]\nphase = \"hg\"\n"),
        Err(SceneError::Invalid { .. })
    ));
    assert!(matches!(
        with("[medium]\nphase = { type = \"hg\" }\n"),
        Err(SceneError::MissingKey { .. })
    ));
    assert!(matches!(
        with("[medium]\nphase = { type = \"hg\", k = 0.5 }\n"),
        Err(SceneError::UnknownKey { .. })
    ));
}

#[test]
fn presets_resolve_and_inherit_the_field_of_view() {
    let s = parse_str(&MINIMAL.replace(
        "look_at = [0, 0, 0]",
        "look_at = [0, 0, 0]\nfov_y = 60\n[camera.presets.low]\nposition = [1, -1, 1]\nlook_at = [0, -1, 3]\n[camera.presets.wide]\nposition = [0, 2, 0]\nlook_at = [0, 0, 1]\nfov_y = 90",
    ))
    .unwrap();
    let low = s.camera_named("low").unwrap();
    assert_eq!(
        (low.position, low.fov_y_deg),
        (Vec3::new(1.0, -1.0, 1.0), 60.0)
    );
    assert_eq!(s.camera_named("wide").unwrap().fov_y_deg, 90.0);
    // Straight down leaves the camera's orientation undefined with +Y up.
    let m = invalid_message(
        parse_str(&MINIMAL.replace("[0, 1, -5]", "[0, 5, 0]")),
        "camera.look_at",
    );
    assert!(m.contains("straight up or down"), "{m}");
    invalid_message(
        parse_str(&MINIMAL.replace("[0, 1, -5]", "[0, 0, 0]")),
        "camera.look_at",
    );
}

#[test]
fn object_transforms_apply_rotation_x_then_y_then_z() {
    let s = with(
        "[[object]]\nmesh = \"box\"\nrotation = [90, 90, 0]\ntranslation = [1, 2, 3]\nscale = [2, 1, 1]\n",
    )
    .unwrap();
    let o = &s.objects[0];
    assert_eq!(o.transform.rotation_deg, Vec3::new(90.0, 90.0, 0.0));
    let m = o.world_transform(0.0);
    // Rotating +Y by 90 degrees about x gives +Z; then about y, +Z goes to +X. The other order
    // (y first) would leave +Y at +Y and then send it to +Z.
    let y = m.transform_vector3(Vec3::Y);
    assert!(y.abs_diff_eq(Vec3::X, 1e-6), "{y}");
    assert!(
        m.transform_point3(Vec3::ZERO)
            .abs_diff_eq(Vec3::new(1.0, 2.0, 3.0), 1e-6)
    );
    // Scale applies before rotation: +X (scaled by 2) about x stays +X, about y goes to -Z.
    assert!(
        m.transform_vector3(Vec3::X)
            .abs_diff_eq(Vec3::new(0.0, 0.0, -2.0), 1e-5)
    );
    let z = with("[[object]]\nmesh = \"box\"\nrotation = [0, 0, 90]\n")
        .unwrap()
        .objects[0]
        .world_transform(0.0);
    assert!(z.transform_vector3(Vec3::X).abs_diff_eq(Vec3::Y, 1e-6));
}

#[test]
fn objects_get_primitive_meshes_albedo_and_animation() {
    let s = with(
        "[[object]]\nmesh = \"sphere\"\nsegments = 6\n[[object]]\nmesh = \"terrain\"\nresolution = 9\nseed = 4\nalbedo = 0.3\n\
         [[object]]\nmesh = \"plane\"\n[object.animation]\nspin_axis = [0, 2, 0]\nbob_amplitude = 0.2\nbob_period = 2\n",
    )
    .unwrap();
    assert_eq!(s.objects[0].parts[0].mesh.triangle_count(), 4 * 6 * 5);
    assert_eq!(s.objects[0].parts[0].albedo, DEFAULT_ALBEDO);
    assert_eq!(s.objects[1].parts[0].mesh.positions.len(), 81);
    assert_eq!(s.objects[1].parts[0].albedo, Vec3::splat(0.3));
    let a = s.objects[2].animation.unwrap();
    assert_eq!(
        (a.spin_axis, a.bob_amplitude, a.bob_period, a.spin_deg_per_s),
        (Vec3::Y, 0.2, 2.0, 0.0)
    );
    let m = invalid_message(with("[[object]]\nmesh = \"shpere\"\n"), "object[0].mesh");
    assert!(m.contains("did you mean \"sphere\"?"), "{m}");
    invalid_message(
        with("[[object]]\nmesh = \"box\"\nsegments = 8\n"),
        "object[0].segments",
    );
    invalid_message(
        with("[[object]]\nmesh = \"box\"\nanimation = { spin_axis = [0, 0, 0] }\n"),
        "object[0].animation.spin_axis",
    );
}

#[test]
fn scene_files_are_read_with_io_errors_named() {
    let dir = temp_dir("io");
    let missing = dir.join("nope.toml");
    let e = load(&missing).unwrap_err();
    assert!(matches!(&e, SceneError::Io { path, .. } if *path == missing));
    assert!(e.to_string().contains("could not read scene file"), "{e}");
    // A folder is not readable as a file.
    assert!(matches!(load(&dir), Err(SceneError::Io { .. })));
    let bad_utf8 = dir.join("latin1.toml");
    std::fs::write(&bad_utf8, b"a = \"\xe9\"\n").unwrap();
    assert!(matches!(load(&bad_utf8), Err(SceneError::Io { .. })));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn relative_mesh_paths_resolve_against_the_scene_folder() {
    let dir = temp_dir("relative");
    std::fs::create_dir_all(dir.join("models")).unwrap();
    std::fs::copy(
        assets().join("two_nodes.gltf"),
        dir.join("models/thing.gltf"),
    )
    .unwrap();
    let scene_path = dir.join("scene.toml");
    std::fs::write(
        &scene_path,
        format!("{MINIMAL}\n[[object]]\nmesh = \"models/thing.gltf\"\n"),
    )
    .unwrap();
    let s = load(&scene_path).unwrap();
    assert_eq!(s.source.as_deref(), Some(scene_path.as_path()));
    assert_eq!(s.objects[0].parts.len(), 2);
    // The same text parsed against another folder does not find the file.
    let text = std::fs::read_to_string(&scene_path).unwrap();
    match parse(&text, &assets(), "scene.toml") {
        Err(e @ SceneError::Gltf { .. }) => {
            assert!(e.to_string().contains("could not be read"), "{e}")
        }
        other => panic!("{other:?}"),
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The expected content of the two-node test asset (see tests/scenes/assets/make_assets.py).
fn check_two_nodes(parts: &[ObjectPart]) {
    assert_eq!(parts.len(), 2, "the POINTS primitive must be skipped");
    let (quad, tri) = (&parts[0], &parts[1]);
    assert_eq!(quad.mesh.triangle_count(), 2);
    assert_eq!(tri.mesh.triangle_count(), 1);
    assert!(quad.albedo.abs_diff_eq(Vec3::new(0.1, 0.7, 0.2), 1e-6));
    assert!(tri.albedo.abs_diff_eq(Vec3::new(0.9, 0.1, 0.1), 1e-6));
    // Parent: translate (1, 0, 0) after 90 degrees about +Y.
    assert!(
        quad.local
            .transform_point3(Vec3::new(0.0, 0.0, 1.0))
            .abs_diff_eq(Vec3::new(2.0, 0.0, 0.0), 1e-6)
    );
    // Child: parent * translate (0, 0, 2) * scale 2, so (1, 0, 0) -> (2, 0, 2) -> rotated
    // (2, 0, -2) -> (3, 0, -2). Composing child * parent would give a different point.
    let p = tri.local.transform_point3(Vec3::X);
    assert!(p.abs_diff_eq(Vec3::new(3.0, 0.0, -2.0), 1e-5), "{p}");
    // The quad had no normals: computed ones face +Y; the triangle's own normals are kept.
    assert!(
        quad.mesh
            .normals
            .iter()
            .all(|n| n.abs_diff_eq(Vec3::Y, 1e-6))
    );
    assert!(tri.mesh.normals.iter().all(|n| *n == Vec3::Y));
    assert_eq!(quad.mesh.indices, vec![0, 3, 2, 0, 2, 1]);
}

#[test]
fn gltf_files_load_with_transforms_and_colours() {
    for name in ["two_nodes.gltf", "two_nodes.glb", "external.gltf"] {
        let parts = load_gltf(&assets().join(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        check_two_nodes(&parts);
    }
    // An albedo in the scene file overrides the file's materials on every part.
    let s = parse(
        &format!("{MINIMAL}\n[[object]]\nmesh = \"two_nodes.glb\"\nalbedo = [0.2, 0.3, 0.4]\n"),
        &assets(),
        "t",
    )
    .unwrap();
    assert!(
        s.objects[0]
            .parts
            .iter()
            .all(|p| p.albedo == Vec3::new(0.2, 0.3, 0.4))
    );
}

#[test]
fn gltf_errors_are_reported() {
    let e = load_gltf(&assets().join("no_triangles.gltf")).unwrap_err();
    assert!(
        matches!(e, SceneError::Gltf { .. }) && e.to_string().contains("has no triangles"),
        "{e}"
    );
    let e = load_gltf(&assets().join("broken.gltf")).unwrap_err();
    assert!(
        matches!(e, SceneError::Gltf { .. }) && e.to_string().contains("could not be parsed"),
        "{e}"
    );
    let e = load_gltf(&assets().join("missing.glb")).unwrap_err();
    assert!(e.to_string().contains("could not be read"), "{e}");
    // Bytes that are not glTF at all, and a GLB header with nonsense lengths.
    let dir = temp_dir("gltf");
    for (name, bytes) in [
        ("noise.glb", b"\x00\x01\x02garbage".to_vec()),
        (
            "header.glb",
            b"glTF\x02\x00\x00\x00\xff\xff\xff\x7f\x10\x00\x00\x00JSON{}".to_vec(),
        ),
        ("empty.gltf", Vec::new()),
        (
            "bad_uri.gltf",
            br#"{"asset":{"version":"2.0"},"buffers":[{"byteLength":4,"uri":"%FF%FE.bin"}]}"#
                .to_vec(),
        ),
    ] {
        let path = dir.join(name);
        std::fs::write(&path, bytes).unwrap();
        let e = load_gltf(&path).unwrap_err();
        assert!(matches!(e, SceneError::Gltf { .. }), "{name}");
        if name == "bad_uri.gltf" {
            assert!(e.to_string().contains("not UTF-8"), "{e}");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn water_mesh_surface_merges_parts_into_world_space() {
    let text = MINIMAL.replace(
        "size = [4, 4]",
        "size = [4, 4]\nsurface = \"mesh\"\npath = \"two_nodes.gltf\"",
    );
    let s = parse(&text, &assets(), "t").unwrap();
    let SurfaceKind::Mesh { path, mesh } = &s.water.surface else {
        panic!()
    };
    assert_eq!(path, &assets().join("two_nodes.gltf"));
    assert_eq!(mesh.triangle_count(), 3);
    assert!(
        mesh.positions
            .iter()
            .any(|p| p.abs_diff_eq(Vec3::new(3.0, 0.0, -2.0), 1e-5))
    );
    assert!(mesh.normals.iter().all(|n| n.abs_diff_eq(Vec3::Y, 1e-5)));
    let missing = text.replace("two_nodes.gltf", "nothing_here.gltf");
    assert!(matches!(
        parse(&missing, &assets(), "t"),
        Err(SceneError::Gltf { .. })
    ));
}

#[test]
fn garbage_input_never_panics() {
    let mut inputs: Vec<String> = [
        "",
        "\0",
        "[[[",
        "]]",
        "=",
        "camera = 1",
        "[camera]\nposition = []",
        "[camera]\n[camera]",
        "[water]\nresolution = 9223372036854775807",
        "[render]\nwidth = -9223372036854775808",
        "[[object]]\n[[object]]\nmesh = {}",
        "object = [1, 2]",
        "object = [{ mesh = [] }]",
        "[camera.presets]\nx = 1",
        "[light]\ntype = []",
        "a = 1979-05-27T07:32:00Z",
        "[medium]\nphase = { type = 1 }",
        "[water]\nsurface = \"mesh\"\npath = \"\"",
        "[water]\nsurface = \"mesh\"\npath = \"/\"",
    ]
    .iter()
    .map(|s| format!("{MINIMAL}\n{s}"))
    .collect();
    inputs.push("x = ".to_owned() + &"[".repeat(100_000));
    inputs.push("\u{feff}[camera]\n".to_owned());
    // Deterministic mutations of the default scene: replaced and deleted bytes.
    let mut rng = crate::rng::Pcg32::new(42, 7);
    let bytes = DEFAULT_SCENE_TOML.as_bytes();
    let alphabet = b"[]{}=\",.-+0123456789enaif \n#'\\";
    for _ in 0..300 {
        let mut b = bytes.to_vec();
        for _ in 0..1 + rng.next_u32() % 4 {
            let at = rng.next_u32() as usize % b.len();
            if rng.next_u32().is_multiple_of(2) {
                b[at] = alphabet[rng.next_u32() as usize % alphabet.len()];
            } else {
                b.remove(at);
            }
        }
        inputs.push(String::from_utf8_lossy(&b).into_owned());
    }
    let mut errors = 0;
    for text in &inputs {
        if let Err(e) = parse_str(text) {
            errors += 1;
            // Every message names the file it is about, except glTF ones, which name theirs.
            let msg = e.to_string();
            assert!(
                msg.contains("test.toml") || msg.starts_with("glTF file"),
                "{msg}"
            );
        }
    }
    assert!(
        errors > inputs.len() / 4,
        "only {errors} of {} garbage inputs were rejected",
        inputs.len()
    );
}

#[test]
fn the_documented_example_parses() {
    let doc = include_str!("../../../../docs/scene-format.md");
    let start = doc.find("```toml\n").expect("the doc has a toml example") + "```toml\n".len();
    let end = start + doc[start..].find("```").unwrap();
    // The example's glTF model is illustrative; a built-in box stands in for it.
    let text = doc[start..end].replace("mesh = \"models/buoy.glb\"", "mesh = \"box\"");
    let s = parse(&text, Path::new("."), "scene-format.md").unwrap();
    assert!(s.water.has_dispersion());
    assert_eq!(s.objects.len(), 4);
    assert!(s.camera_named("below").is_some());
}

#[test]
fn ripples_are_read_with_their_defaults_and_bad_ones_are_refused() {
    let scene = with(
        "[[water.ripple]]\nposition = [0.5, -0.4]\ntime = 0.2\namplitude = 0.01\n\
         [[water.ripple]]\nposition = [0, 0]\namplitude = -0.02\nradius = 0.2\n",
    )
    .unwrap();
    let r = &scene.water.ripples;
    assert_eq!(r.len(), 2);
    assert_eq!(
        (r[0].position, r[0].time, r[0].amplitude),
        (glam::Vec2::new(0.5, -0.4), 0.2, 0.01)
    );
    // Two cells of the default 128 grid over 4 m.
    assert!(
        (r[0].radius - 2.0 * 4.0 / 127.0).abs() < 1e-6,
        "{}",
        r[0].radius
    );
    assert_eq!((r[1].time, r[1].radius), (0.0, 0.2));
    assert!(with("").unwrap().water.ripples.is_empty());
    let missing = with("[[water.ripple]]\namplitude = 0.01\n").unwrap_err();
    assert!(missing.to_string().contains("position"), "{missing}");
    let missing = with("[[water.ripple]]\nposition = [0, 0]\n").unwrap_err();
    assert!(missing.to_string().contains("amplitude"), "{missing}");
    for (bad, key) in [
        ("position = [0, 0]\namplitude = 2.0", "amplitude"),
        ("position = [0, 0]\namplitude = nan", "amplitude"),
        ("position = [0, 0]\namplitude = 0.01\ntime = -1", "time"),
        (
            "position = [0, 0]\namplitude = 0.01\nradius = 0.001",
            "radius",
        ),
    ] {
        let message = invalid_message(
            with(&format!("[[water.ripple]]\n{bad}\n")),
            &format!("water.ripple[0].{key}"),
        );
        assert!(!message.is_empty());
    }
    let unknown =
        with("[[water.ripple]]\nposition = [0, 0]\namplitude = 0.01\nspeed = 2\n").unwrap_err();
    assert!(unknown.to_string().contains("speed"), "{unknown}");
}
