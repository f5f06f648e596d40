//! `render --backend gpu` against closed forms: flat water under the sun and under a spot,
//! the reflected and bounce maps when toggled on, and every trace backend driving the frame.

use std::path::{Path, PathBuf};

use crate::*;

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
