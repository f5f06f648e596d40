//! The camera G-buffer through the water (`GBufferPass::record_through_water`) on lavapipe,
//! validation on, no leaks, against caustics-reference's frame queries (the CPU renderer's
//! water interface, medium length and sky) for flat water over a floor:
//! - from above: every pixel's refracted floor point, view transmittance (1 - R) (1/n)^2
//!   exp(-sigma_t l), Fresnel reflectance and sky seen in the mirror image;
//! - from below: Snell's window (refraction inside the critical angle asin(1/n) from the
//!   zenith, total internal reflection outside it, where the G-buffer sees the floor in the
//!   mirror with transmittance exp(-sigma_t l) and no Fresnel factor), the same quantities;
//! - sky probes (`record_sky_probes`) from a floor under flat water see the uniform sky
//!   through Snell's window only: their irradiance is the integral of n^2 (1 - R) L
//!   exp(-sigma_t d / cos) cos over the window;
//! - secondary rays that would see the water again, or a water instance the tracer does not
//!   have, are refused before anything is recorded.
//!
//! Tolerances: positions within 2e-5 m, transmittance and sky radiance within 1e-5 relative,
//! R within 1e-6: the shaders port the reference's formulas operation for operation, so only
//! the rounding of sqrt, exp and division differs (measured: 2.6e-6 m, 5.5e-7, 6.2e-7, 3e-8).

use std::sync::Arc;

use caustics_core::scene::{Environment, Scene, parse};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Context, MemoryLocation, TraceBackend, vk};
use caustics_raster::{
    CameraBasis, GBufferInputs, GBufferPass, GBufferWater, PinholeCamera, SkyProbes,
    WaterMeshBuffers,
};
use caustics_reference::{FrameScene, MASK_OBJECTS, MASK_WATER};
use caustics_trace::workloads::SceneAttributes;
use caustics_trace::{
    InstanceDesc, SceneOptions, TraceChoice, create_tracer, mesh_indices, object_instances,
};
use glam::{Affine3A, Vec3, Vec4};

const W: u32 = 40;
const H: u32 = 30;
const IOR: f32 = 1.33;

const SCENE: &str = r#"
[camera]
position = [0.3, 2.0, -2.5]
look_at = [0.0, -1.5, 0.0]
fov_y = 50.0

[light]
type = "directional"
direction = [0.3, -1.0, 0.2]
irradiance = [1000.0, 1000.0, 1000.0]

[water]
height = 0.0
size = [8.0, 8.0]
resolution = 8
ior = 1.33
surface = "flat"

[medium]
scattering = [0.1, 0.1, 0.1]
absorption = [0.2, 0.05, 0.02]
phase = "isotropic"

[environment]
sky_horizon = [70.0, 80.0, 95.0]
sky_zenith = [25.0, 45.0, 90.0]

[[object]]
mesh = "plane"
translation = [0.0, -1.5, 0.0]
scale = [30.0, 1.0, 30.0]
albedo = [0.5, 0.6, 0.7]
"#;

fn scene() -> Scene {
    parse(SCENE, std::path::Path::new("."), "gbuffer_water test").unwrap()
}

/// Walls around the water, from the floor to just below the surface: probes too low to reach
/// the surface inside the water rectangle end on them rather than passing under its edge,
/// and no wall stands in the way of light leaving the surface near the horizon.
const WALLS: &str = r#"
[[object]]
mesh = "box"
translation = [4.1, -0.76, 0.0]
scale = [0.2, 1.48, 8.4]

[[object]]
mesh = "box"
translation = [-4.1, -0.76, 0.0]
scale = [0.2, 1.48, 8.4]

[[object]]
mesh = "box"
translation = [0.0, -0.76, 4.1]
scale = [8.4, 1.48, 0.2]

[[object]]
mesh = "box"
translation = [0.0, -0.76, -4.1]
scale = [8.4, 1.48, 0.2]
"#;

/// What the G-buffer wrote, per pixel.
struct Pixels {
    position_depth: Vec<Vec4>,
    transmittance: Vec<Vec4>,
    environment: Vec<Vec4>,
    water_hit: Vec<Vec4>,
    basis: CameraBasis,
}

/// Traces the scene's G-buffer through the water from `camera` (in the water or not).
fn run(ctx: &Arc<Context>, scene: &Scene, camera: PinholeCamera, in_water: bool) -> Pixels {
    let grid = caustics_core::water::generate(&scene.water, 0.0);
    let mut instances = object_instances(scene, 0.0, MASK_OBJECTS);
    instances.push(InstanceDesc {
        mesh: Arc::new(grid.to_mesh("water surface")),
        transform: Affine3A::IDENTITY,
        mask: MASK_WATER,
    });
    let water_instance = instances.len() as u32 - 1;
    let water_mesh = mesh_indices(&instances)[water_instance as usize];
    let tracer = create_tracer(
        Some(ctx),
        TraceChoice::Backend(TraceBackend::ComputeBvh),
        &instances,
        &SceneOptions::deformable([water_mesh]),
    )
    .unwrap();
    let attributes = SceneAttributes::new(ctx, &instances).unwrap();
    let colours = ctx
        .create_buffer_with_data(
            &[Vec4::new(0.5, 0.6, 0.7, 0.0)],
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::CpuToGpu,
            "instance colours",
        )
        .unwrap();
    let mesh = WaterMeshBuffers::upload(ctx, &grid, "test water").unwrap();
    let mut pass = GBufferPass::new(ctx, "full", W, H).unwrap();
    let basis = camera.basis(W, H).unwrap();
    let half = scene.water.size * 0.5;
    let water = GBufferWater {
        vertices: &mesh.vertices,
        indices: &mesh.indices,
        triangle_count: mesh.index_count / 3,
        instance: water_instance,
        primary_mask: MASK_WATER | MASK_OBJECTS,
        ior: scene.water.ior.x,
        camera_in_water: in_water,
        sigma_t: scene.medium.extinction(),
        rect_min: scene.water.center - half,
        rect_max: scene.water.center + half,
        environment: scene.environment,
    };
    ctx.submit_and_wait("gbuffer water test", |cmd| -> Result<(), String> {
        pass.record_through_water(
            cmd,
            &*tracer,
            &GBufferInputs {
                camera: basis,
                attributes: &attributes,
                colours: &colours,
                colour_count: 1,
                mask: MASK_OBJECTS,
            },
            &water,
        )
        .map(|_| ())
        .map_err(|e| e.to_string())
    })
    .unwrap()
    .unwrap();
    let g = pass.outputs();
    let gw = pass.water_outputs().unwrap();
    Pixels {
        position_depth: ctx.read_back(g.position_depth).unwrap(),
        transmittance: ctx.read_back(gw.transmittance).unwrap(),
        environment: ctx.read_back(gw.environment).unwrap(),
        water_hit: ctx.read_back(gw.water_hit).unwrap(),
        basis,
    }
}

/// What caustics-reference's camera paths find along one camera ray (paths.rs, with the
/// frame's own queries): the main branch's surface point (None for sky), its throughput,
/// the sky radiance of the escaping branches, and the Fresnel reflectance at the water.
struct Expected {
    surface: Option<Vec3>,
    transmittance: Vec3,
    environment: Vec3,
    reflectance: Option<f32>,
}

fn reference(frame: &FrameScene, env: &Environment, origin: Vec3, dir: Vec3) -> Expected {
    let in_water = frame.in_water(origin);
    let medium = frame.medium;
    let through = |o: Vec3, d: Vec3, t: Option<f32>, wet: bool| -> Vec3 {
        if wet {
            medium.transmittance(frame.medium_length(o, d, t.unwrap_or(1e4)))
        } else {
            Vec3::ONE
        }
    };
    let hit = frame.closest(origin, dir, f32::INFINITY, MASK_WATER | MASK_OBJECTS);
    let Some(hit) = hit else {
        return Expected {
            surface: None,
            transmittance: Vec3::ONE,
            environment: env.sky(dir),
            reflectance: None,
        };
    };
    let beta = through(origin, dir, Some(hit.t), in_water);
    if !FrameScene::is_water(&hit) {
        return Expected {
            surface: Some(hit.position),
            transmittance: beta,
            environment: Vec3::ZERO,
            reflectance: None,
        };
    }
    let i = frame.interface(&hit, dir, in_water, None);
    let follow = |d: Vec3, wet: bool, beta: Vec3| -> (Option<Vec3>, Vec3, Vec3) {
        let o = hit.position + d * 1e-4;
        let h = frame.closest(o, d, f32::INFINITY, MASK_OBJECTS);
        let beta = beta * through(o, d, h.map(|h| h.t), wet);
        match h {
            Some(h) => (Some(h.position), beta, Vec3::ZERO),
            None => (None, beta, beta * env.sky(d)),
        }
    };
    let (surface, transmittance, mut environment) = match i.refracted {
        Some(t) => follow(t, !in_water, beta * (1.0 - i.reflectance) * i.eta * i.eta),
        None => follow(i.reflected, in_water, beta),
    };
    if i.refracted.is_some() {
        environment += follow(i.reflected, in_water, beta * i.reflectance).2;
    }
    Expected {
        surface,
        transmittance,
        environment,
        reflectance: Some(i.reflectance),
    }
}

fn relative(got: Vec3, want: Vec3) -> f32 {
    ((got - want).abs() / want.abs().max(Vec3::splat(1e-6))).max_element()
}

/// Compares every pixel with the reference; returns the worst position (m), transmittance,
/// environment and reflectance errors.
fn check(scene: &Scene, camera: PinholeCamera, px: &Pixels) -> [f32; 4] {
    let frame = FrameScene::build(scene, 0.0);
    let mut worst = [0f32; 4];
    for y in 0..H {
        for x in 0..W {
            let i = (x + W * y) as usize;
            let dir = px.basis.pixel_direction(x, y, W, H);
            let want = reference(&frame, &scene.environment, camera.position, dir);
            let pd = px.position_depth[i];
            match want.surface {
                Some(p) => {
                    assert!(
                        pd.w.is_finite(),
                        "pixel ({x}, {y}) misses the surface at {p}"
                    );
                    worst[0] = worst[0].max((pd.truncate() - p).length());
                    worst[1] =
                        worst[1].max(relative(px.transmittance[i].truncate(), want.transmittance));
                }
                None => assert!(pd.w.is_infinite(), "pixel ({x}, {y}) should see sky"),
            }
            worst[2] = worst[2].max(relative(px.environment[i].truncate(), want.environment));
            let hit = px.water_hit[i];
            match want.reflectance {
                Some(r) => {
                    assert_eq!(
                        px.water_hit[i + (W * H) as usize].w,
                        1.0,
                        "({x}, {y}) met water"
                    );
                    worst[3] = worst[3].max((hit.w - r).abs());
                }
                None => assert_eq!(hit, Vec4::ZERO, "pixel ({x}, {y}) did not meet the water"),
            }
        }
    }
    worst
}

#[test]
fn from_above_the_floor_is_seen_refracted_with_the_reference_transmittance() {
    let ctx = Arc::new(validated_context());
    let scene = scene();
    let camera = PinholeCamera {
        position: scene.camera.position,
        look_at: scene.camera.look_at,
        up: Vec3::Y,
        fov_y_deg: scene.camera.fov_y_deg,
    };
    let px = run(&ctx, &scene, camera, false);
    let [pos, t, env, r] = check(&scene, camera, &px);
    eprintln!(
        "above: position {pos:.2e} m, transmittance {t:.2e}, environment {env:.2e}, R {r:.2e}"
    );
    assert!(
        pos < 2e-5 && t < 1e-5 && env < 1e-5 && r < 1e-6,
        "{pos} {t} {env} {r}"
    );
    // A straight ray would meet the floor elsewhere: the check sees refraction.
    let centre = (W / 2 + W * (H / 2)) as usize;
    let dir = px.basis.pixel_direction(W / 2, H / 2, W, H);
    let straight = camera.position + dir * ((-1.5 - camera.position.y) / dir.y);
    assert!((px.position_depth[centre].truncate() - straight).length() > 0.1);
    drop(px);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn from_below_snells_window_and_total_internal_reflection_match_the_reference() {
    let ctx = Arc::new(validated_context());
    let scene = scene();
    // Looking straight up with a wide field: the window's rim crosses the image.
    let camera = PinholeCamera {
        position: Vec3::new(0.1, -1.0, 0.2),
        look_at: Vec3::new(0.1, 0.0, 0.2),
        up: Vec3::Z,
        fov_y_deg: 130.0,
    };
    let frame = FrameScene::build(&scene, 0.0);
    assert!(frame.in_water(camera.position));
    let px = run(&ctx, &scene, camera, true);
    let [pos, t, env, r] = check(&scene, camera, &px);
    eprintln!(
        "below: position {pos:.2e} m, transmittance {t:.2e}, environment {env:.2e}, R {r:.2e}"
    );
    assert!(
        pos < 2e-5 && t < 1e-5 && env < 1e-5 && r < 1e-6,
        "{pos} {t} {env} {r}"
    );
    // Snell's window: refraction (R < 1) exactly for rays within asin(1 / n) of the zenith;
    // total internal reflection (R = 1, the floor seen in the mirror, no sky) outside.
    let critical = (1.0 / IOR).asin().to_degrees();
    let (mut inside, mut outside) = (0, 0);
    for y in 0..H {
        for x in 0..W {
            let i = (x + W * y) as usize;
            let angle = px.basis.pixel_direction(x, y, W, H).y.acos().to_degrees();
            if (angle - critical).abs() < 0.2 {
                continue;
            }
            let refracts = px.water_hit[i].w < 1.0;
            assert_eq!(
                refracts,
                angle < critical,
                "pixel ({x}, {y}) at {angle} degrees"
            );
            if refracts {
                inside += 1;
                assert!(px.environment[i].y > 0.0, "sky through the window");
            } else {
                outside += 1;
                assert!(
                    px.position_depth[i].w.is_finite(),
                    "the floor in the mirror"
                );
                assert_eq!(px.environment[i], Vec4::ZERO, "no sky under TIR");
            }
        }
    }
    eprintln!("{inside} pixels inside Snell's window ({critical:.2} degrees), {outside} outside");
    assert!(inside > 100 && outside > 100, "{inside} {outside}");
    drop(px);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn bad_water_inputs_are_refused() {
    let ctx = Arc::new(validated_context());
    {
        let scene = scene();
        let grid = caustics_core::water::generate(&scene.water, 0.0);
        let mut instances = object_instances(&scene, 0.0, MASK_OBJECTS);
        instances.push(InstanceDesc {
            mesh: Arc::new(grid.to_mesh("water surface")),
            transform: Affine3A::IDENTITY,
            mask: MASK_WATER,
        });
        let tracer = create_tracer(
            Some(&ctx),
            TraceChoice::Backend(TraceBackend::ComputeBvh),
            &instances,
            &SceneOptions::default(),
        )
        .unwrap();
        let attributes = SceneAttributes::new(&ctx, &instances).unwrap();
        let colours = ctx
            .create_buffer_with_data(
                &[Vec4::ONE],
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::CpuToGpu,
                "instance colours",
            )
            .unwrap();
        let mesh = WaterMeshBuffers::upload(&ctx, &grid, "test water").unwrap();
        let mut pass = GBufferPass::new(&ctx, "full", 4, 4).unwrap();
        let camera = PinholeCamera {
            position: scene.camera.position,
            look_at: scene.camera.look_at,
            up: Vec3::Y,
            fov_y_deg: 50.0,
        };
        let inputs = |mask| GBufferInputs {
            camera: camera.basis(4, 4).unwrap(),
            attributes: &attributes,
            colours: &colours,
            colour_count: 1,
            mask,
        };
        let half = scene.water.size * 0.5;
        let water = |instance| GBufferWater {
            vertices: &mesh.vertices,
            indices: &mesh.indices,
            triangle_count: mesh.index_count / 3,
            instance,
            primary_mask: MASK_WATER | MASK_OBJECTS,
            ior: IOR,
            camera_in_water: false,
            sigma_t: Vec3::splat(0.1),
            rect_min: -half,
            rect_max: half,
            environment: scene.environment,
        };
        for (mask, instance) in [(MASK_WATER | MASK_OBJECTS, 1), (MASK_OBJECTS, 7)] {
            let err = ctx
                .submit_and_wait("bad water inputs", |cmd| {
                    pass.record_through_water(cmd, &*tracer, &inputs(mask), &water(instance))
                        .map(|_| ())
                })
                .unwrap()
                .unwrap_err()
                .to_string();
            assert!(
                err.contains("water instance") && err.contains("secondary mask"),
                "{err}"
            );
        }
    }
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn sky_probes_under_flat_water_see_snells_window() {
    use caustics_core::optics::fresnel_dielectric;
    let ctx = Arc::new(validated_context());
    let text = format!("{SCENE}{WALLS}");
    let mut scene = parse(&text, std::path::Path::new("."), "sky probes test").unwrap();
    let sky = Vec3::new(100.0, 120.0, 140.0);
    scene.environment = Environment {
        sky_horizon: sky,
        sky_zenith: sky,
        lights_scene: true,
    };
    const K: u32 = 16;
    const SIDE: u32 = 32;
    let e_sky: Vec<Vec4> = {
        let grid = caustics_core::water::generate(&scene.water, 0.0);
        let mut instances = object_instances(&scene, 0.0, MASK_OBJECTS);
        instances.push(InstanceDesc {
            mesh: Arc::new(grid.to_mesh("water surface")),
            transform: Affine3A::IDENTITY,
            mask: MASK_WATER,
        });
        let tracer = create_tracer(
            Some(&ctx),
            TraceChoice::Backend(TraceBackend::ComputeBvh),
            &instances,
            &SceneOptions::default(),
        )
        .unwrap();
        let attributes = SceneAttributes::new(&ctx, &instances).unwrap();
        let colours = ctx
            .create_buffer_with_data(
                &[Vec4::ONE; 5],
                vk::BufferUsageFlags::STORAGE_BUFFER,
                MemoryLocation::CpuToGpu,
                "instance colours",
            )
            .unwrap();
        let mesh = WaterMeshBuffers::upload(&ctx, &grid, "test water").unwrap();
        // The floor straight below, within 1.7 m of the pool's centre: every probe that
        // reaches the surface does so inside the water rectangle.
        let camera = PinholeCamera {
            position: Vec3::new(0.0, 3.0, 0.0),
            look_at: Vec3::new(0.0, -1.5, 0.0),
            up: Vec3::Z,
            fov_y_deg: 40.0,
        };
        let mut view = GBufferPass::new(&ctx, "half", SIDE, SIDE).unwrap();
        let mut probes = GBufferPass::new(&ctx, "sky probes", K * SIDE, SIDE).unwrap();
        let half = scene.water.size * 0.5;
        let water = GBufferWater {
            vertices: &mesh.vertices,
            indices: &mesh.indices,
            triangle_count: mesh.index_count / 3,
            instance: instances.len() as u32 - 1,
            primary_mask: MASK_WATER | MASK_OBJECTS,
            ior: IOR,
            camera_in_water: false,
            sigma_t: scene.medium.extinction(),
            rect_min: -half,
            rect_max: half,
            environment: scene.environment,
        };
        let inputs = GBufferInputs {
            camera: camera.basis(SIDE, SIDE).unwrap(),
            attributes: &attributes,
            colours: &colours,
            colour_count: 1,
            mask: MASK_OBJECTS,
        };
        ctx.submit_and_wait("sky probes test", |cmd| -> Result<(), String> {
            let g = view
                .record(cmd, &*tracer, &inputs)
                .map_err(|e| e.to_string())?;
            let guide = SkyProbes {
                position_depth: g.position_depth,
                normal: g.normal,
                width: SIDE,
                height: SIDE,
                per_pixel: K,
                seed: 5,
            };
            probes
                .record_sky_probes(cmd, &*tracer, &inputs, &water, &guide)
                .map_err(|e| e.to_string())?;
            Ok(())
        })
        .unwrap()
        .unwrap();
        // The shader's average of each pixel's probes is pi / K times their radiance sum.
        let all: Vec<Vec4> = ctx
            .read_back(probes.water_outputs().unwrap().environment)
            .unwrap();
        let mut e: Vec<Vec4> = ctx.read_back(probes.sky_irradiance().unwrap()).unwrap();
        for p in 0..(SIDE * SIDE) as usize {
            let sum: Vec4 = all[p * K as usize..(p + 1) * K as usize]
                .iter()
                .copied()
                .sum();
            let want = sum.truncate() * (std::f32::consts::PI / K as f32);
            let got = e[p].truncate();
            assert!((got - want).abs().max_element() <= 1e-4 * want.abs().max_element());
            // w: the variance of the mean's luminance, from the probes' sample variance.
            let lum: Vec<f32> = all[p * K as usize..(p + 1) * K as usize]
                .iter()
                .map(|l| std::f32::consts::PI * l.truncate().dot(Vec3::new(0.2126, 0.7152, 0.0722)))
                .collect();
            let k = K as f32;
            let mean = lum.iter().sum::<f32>() / k;
            let variance = lum.iter().map(|l| (l - mean).powi(2)).sum::<f32>() / (k - 1.0) / k;
            assert!(
                (e[p].w - variance).abs() <= 1e-3 * variance.max(mean * mean * 1e-3),
                "pixel {p}: the probes' variance {} on the GPU, {variance} on the host",
                e[p].w
            );
        }
        e.truncate((SIDE * SIDE) as usize);
        e
    };
    // The window integral: 2 pi int_0^theta_c n^2 (1 - R) L exp(-sigma_t d / cos) cos sin.
    let (n, d) = (IOR, 1.5f32);
    let sigma_t = scene.medium.extinction();
    let critical = (1.0 / n).asin();
    let steps = 4000;
    let mut want = Vec3::ZERO;
    for k in 0..steps {
        let theta = critical * (k as f32 + 0.5) / steps as f32;
        let (s, c) = theta.sin_cos();
        let t = 1.0 - fresnel_dielectric(c, n, 1.0);
        want += n * n * t * sky * (-sigma_t * (d / c)).exp() * c * s;
    }
    want *= std::f32::consts::TAU * critical / steps as f32;
    let got = e_sky.iter().map(|v| v.truncate()).sum::<Vec3>() / e_sky.len() as f32;
    let err = ((got - want).abs() / want).max_element();
    eprintln!("sky irradiance under flat water {got} vs the window integral {want} ({err:.4})");
    // 1024 pixels x 16 stratified probes: the Monte Carlo error is well under 1 %.
    assert!(err < 0.01, "sky irradiance {got}, want {want}");
    assert_clean(Arc::into_inner(ctx).unwrap());
}
