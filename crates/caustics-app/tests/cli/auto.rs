//! `auto` by measurement (`caustics_frame::autotune`): `caustics info` measures the frame's
//! trace backends and beam paths once, caches them per device and reads them back; the
//! frame follows what the cache says was faster; `CAUSTICS_AUTO_TUNE=off` keeps the fixed
//! order. Lavapipe is a CPU device, which measures only when asked (`=measure`).

use crate::*;

/// The bench JSON's resolved underwater beams and caustics-map method with the cache at
/// `cache`.
fn bench_beams(dir: &Path, cache: &Path, mode: &str) -> (String, String) {
    let scene = small_default_scene(dir);
    let json = dir.join(format!("bench-{mode}.json"));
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
            "32",
            "--frames",
            "1",
            "--warmup",
            "0",
            "--json",
            json.to_str().unwrap(),
        ],
        &[
            ("CAUSTICS_AUTO_TUNE", mode),
            ("CAUSTICS_CACHE_DIR", cache.to_str().unwrap()),
        ],
    );
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let setting = |name: &str| report["settings"][name].as_str().unwrap().to_string();
    (setting("underwater_beams"), setting("caustics_map_method"))
}

#[test]
fn info_measures_once_caches_and_the_frame_follows_the_cache() {
    let dir = temp_dir("auto-tune");
    let cache = dir.join("cache");
    let file = cache.join("auto_tune.txt");
    let env = [
        ("CAUSTICS_AUTO_TUNE", "measure"),
        ("CAUSTICS_CACHE_DIR", cache.to_str().unwrap()),
    ];
    let first = caustics_with_env(&["info"], &env);
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(first.status.success(), "{stdout}");
    assert!(
        stdout.contains(&format!("measured now (cached in {})", file.display())),
        "{stdout}"
    );
    // Every usable GPU trace backend and both beam paths were timed.
    let above = stdout
        .lines()
        .find(|l| l.contains("frame above, per trace backend: "))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(
        above.contains("compute-bvh ") && above.contains(" ms"),
        "{above}"
    );
    let below = stdout
        .lines()
        .find(|l| l.contains("frame below, per beam path: "))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(
        below.contains("hulls ") && below.contains("gather "),
        "{below}"
    );
    let maps = stdout
        .lines()
        .find(|l| l.contains("caustics map passes above, per method: "))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(
        maps.contains("raster ") && maps.contains("traced "),
        "{maps}"
    );
    assert!(stdout.contains("--trace auto (the frame): "), "{stdout}");
    let text = std::fs::read_to_string(&file).unwrap();
    assert_eq!(text.lines().count(), 1, "{text}");
    // A second process reads the cache instead of measuring.
    let second = caustics_with_env(&["info"], &env);
    let stdout = String::from_utf8_lossy(&second.stdout);
    assert!(
        stdout.contains(&format!("from the cache {}", file.display())),
        "{stdout}"
    );
    assert!(stdout.contains(above.trim()), "{stdout}");
    // The frame takes what the cache says: gather, then hulls, for the same device.
    let line = text.lines().next().unwrap();
    let fields: Vec<&str> = line.split('\t').collect();
    assert_eq!(fields.len(), 5, "{line}");
    for (beams, map) in [("gather", "traced"), ("hulls", "raster")] {
        let edited = format!(
            "{}\t{}\t{beams}\t{map}\t{}\n",
            fields[0], fields[1], fields[4]
        );
        std::fs::write(&file, edited).unwrap();
        assert_eq!(
            bench_beams(&dir, &cache, "measure"),
            (beams.to_string(), map.to_string())
        );
    }
    // Off: the fixed rule (hulls on a device with their stages, the map rasterised),
    // whatever the cache says.
    let edited = format!(
        "{}\t{}\tgather\ttraced\t{}\n",
        fields[0], fields[1], fields[4]
    );
    std::fs::write(&file, edited).unwrap();
    assert_eq!(
        bench_beams(&dir, &cache, "off"),
        ("hulls".to_string(), "raster".to_string())
    );
    // A damaged cache is measured again and rewritten.
    std::fs::write(&file, format!("{}\tnot-a-backend\t-\t-\t\n", fields[0])).unwrap();
    let third = caustics_with_env(&["info"], &env);
    let stdout = String::from_utf8_lossy(&third.stdout);
    assert!(stdout.contains("measured now (cached in "), "{stdout}");
    assert!(
        !std::fs::read_to_string(&file)
            .unwrap()
            .contains("not-a-backend")
    );
}

/// By default a CPU device is not measured: `info` says so and the fixed order stands.
#[test]
fn a_cpu_device_keeps_the_fixed_order_by_default() {
    let dir = temp_dir("auto-tune-cpu");
    let cache = dir.join("cache");
    let out = caustics_with_env(
        &["info"],
        &[
            ("CAUSTICS_AUTO_TUNE", ""),
            ("CAUSTICS_CACHE_DIR", cache.to_str().unwrap()),
        ],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}");
    if stdout.contains("kind: CPU") {
        assert!(stdout.contains("not measured: a CPU device"), "{stdout}");
        assert!(!cache.join("auto_tune.txt").exists());
    }
}
