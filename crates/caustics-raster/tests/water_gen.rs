//! Tests of the water-generation pass on the machine's device (lavapipe in CI), validation on:
//! every surface kind it generates against its CPU twin, `water::generate(..).gpu_vertices()`,
//! at frame times from 0 to a day (`TIMES`), vertex for vertex in the grid's order.
//!
//! Bounds: the worst position error over the grid, relative to the CPU grid's height range
//! (for flat water, to the water's side), within `POSITION_TOLERANCE`, and the worst angle
//! between GPU and CPU normals within `NORMAL_TOLERANCE_DEG`. Measured on lavapipe (worst over
//! the three times): default FFT ocean 2.4e-6 of its height range and 8.6e-5 degrees, JONSWAP
//! ocean over several tiles 4.1e-6 and 3.5e-4 degrees, spot.toml's sine/Gerstner waves 4.1e-6
//! and 8.3e-5 degrees, steeper Gerstner waves 2.3e-6 and 2.0e-3 degrees, flat water 4.2e-8 of
//! its side and 0 degrees (f32 rounding of positions a few metres from the origin and of the
//! phases); the bounds sit 2.5 times above the worst. The same GPU surface compared with the
//! CPU's at t + 0.1 s must exceed both bounds (by 3,000 times and more), so a wrong
//! time, sign or frequency fails. The target buffer starts as NaNs, so a vertex left
//! unwritten fails too.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use ash::vk;
use caustics_core::mesh::Mesh;
use caustics_core::scene::{self, FftOcean, Scene, Spectrum, SurfaceKind, Water, Wave};
use caustics_core::water::{self, OceanTile, WaterGrid, WaterVertex, fft_size_for};
use caustics_gpu::Context;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_raster::water_gen::PASS_NAME;
use caustics_raster::{WaterGenError, WaterGenPass, WaterMeshBuffers};
use glam::{Vec2, Vec3};

/// Worst position error allowed, as a fraction of the height range.
const POSITION_TOLERANCE: f64 = 1e-5;
/// Worst normal angle allowed, in degrees.
const NORMAL_TOLERANCE_DEG: f64 = 0.005;

/// The frame times, up to a day: the phases are exact fractions of a turn at any time
/// (`water_gen::turn_rate`), where in f32 they drifted past the bounds after about a minute.
const TIMES: [f32; 5] = [0.0, 0.37, 5.0, 3600.25, 86400.5];

fn scene_file(name: &str) -> Scene {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/scenes")
        .join(name);
    scene::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The worst differences of two vertex arrays: position distance in metres and normal angle
/// in degrees.
fn worst(gpu: &[WaterVertex], cpu: &[WaterVertex]) -> (f64, f64) {
    assert_eq!(gpu.len(), cpu.len());
    gpu.iter()
        .zip(cpu)
        .fold((0.0f64, 0.0f64), |(p, n), (g, c)| {
            let dp = (g.position().as_dvec3() - c.position().as_dvec3()).length();
            let (gn, cn) = (g.normal().as_dvec3(), c.normal().as_dvec3());
            let cos = gn.dot(cn) / (gn.length() * cn.length());
            // NaN (an unwritten or degenerate vertex) must fail, so it maps to the largest error.
            let dp = if dp.is_nan() { f64::INFINITY } else { dp };
            let angle = if cos.is_nan() {
                180.0
            } else {
                cos.clamp(-1.0, 1.0).acos().to_degrees()
            };
            assert_eq!(g.position.w, 1.0);
            assert_eq!(g.normal.w, 0.0);
            (p.max(dp), n.max(angle))
        })
}

fn height_range(grid: &WaterGrid) -> f64 {
    let (lo, hi) = grid
        .positions
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        });
    f64::from(hi - lo)
}

/// The pass's vertices at `t`, written over a NaN-filled buffer.
fn generate_on_gpu(
    ctx: &Context,
    pass: &mut WaterGenPass,
    mesh: &WaterMeshBuffers,
    t: f32,
) -> Vec<WaterVertex> {
    ctx.submit_and_wait("water gen test", |cmd| {
        // SAFETY: `cmd` is recording; the buffer is the mesh's, alive until the wait.
        unsafe {
            ctx.device()
                .cmd_fill_buffer(cmd, mesh.vertices.raw(), 0, vk::WHOLE_SIZE, u32::MAX)
        };
        pass.record_mesh(cmd, t, mesh)
    })
    .expect("submit")
    .expect("record");
    ctx.read_back(&mesh.vertices).expect("read back")
}

/// Compares the GPU surface of `water` with the CPU's at every time of [`TIMES`], and with the
/// CPU's at t + 0.1 s when `time_matters`. Returns the worst (relative position, angle).
fn check(ctx: &Arc<Context>, what: &str, water: &Water, time_matters: bool) -> (f64, f64) {
    let mut pass = WaterGenPass::new(ctx, water).expect("pass");
    let first = water::generate(water, 0.0);
    assert_eq!(pass.resolution(), first.resolution);
    assert_eq!(pass.vertex_count() as usize, first.positions.len());
    let mesh = WaterMeshBuffers::upload(ctx, &first, "water gen test").expect("upload");
    let mut worst_all = (0.0f64, 0.0f64);
    for t in TIMES {
        let cpu = water::generate(water, t);
        let range = height_range(&cpu);
        let scale = if time_matters {
            range
        } else {
            f64::from(water.size.max_element())
        };
        assert!(scale > 0.0, "{what}: the test surface must have waves");
        let gpu = generate_on_gpu(ctx, &mut pass, &mesh, t);
        let (dp, angle) = worst(&gpu, &cpu.gpu_vertices());
        let rel = dp / scale;
        eprintln!(
            "{what}, t = {t}: worst position error {dp:.3e} m = {rel:.2e} of {scale:.4} m, \
             worst normal angle {angle:.2e} deg"
        );
        assert!(
            rel <= POSITION_TOLERANCE && angle <= NORMAL_TOLERANCE_DEG,
            "{what} at t = {t}: position {rel:.3e} (bound {POSITION_TOLERANCE:e}), normal \
             {angle:.3e} deg (bound {NORMAL_TOLERANCE_DEG} deg)"
        );
        worst_all = (worst_all.0.max(rel), worst_all.1.max(angle));
        if time_matters {
            let (dp, angle) = worst(&gpu, &water::generate(water, t + 0.1).gpu_vertices());
            eprintln!(
                "{what}, GPU at t = {t} vs CPU at t + 0.1: position {:.2e}, normal {angle:.2} deg",
                dp / scale
            );
            assert!(
                dp / scale > POSITION_TOLERANCE && angle > NORMAL_TOLERANCE_DEG,
                "{what}: a surface 0.1 s off must fail the bounds"
            );
        }
    }
    worst_all
}

#[test]
fn fft_ocean_of_the_default_scene_matches_the_cpu() {
    let ctx = Arc::new(validated_context());
    let water = Scene::builtin_default().water;
    assert_eq!(water.resolution, 128);
    let SurfaceKind::Fft(ocean) = &water.surface else {
        panic!("the default scene's water is an FFT ocean");
    };
    assert_eq!(fft_size_for(&water, ocean), 128);
    check(&ctx, "default FFT ocean", &water, true);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn jonswap_ocean_over_several_tiles_matches_the_cpu() {
    // Off the origin, three and a bit tiles wide, a grid that is not a power of two and not
    // on the FFT samples: wrap-around, negative sample indices and interpolation all matter.
    let ctx = Arc::new(validated_context());
    let water = Water {
        ripples: Vec::new(),
        height: -0.4,
        center: Vec2::new(-3.3, 5.2),
        size: Vec2::new(20.0, 15.0),
        resolution: 97,
        ior: Vec3::splat(1.333),
        surface: SurfaceKind::Fft(FftOcean {
            wind_speed: 6.0,
            wind_direction_deg: -20.0,
            seed: 11,
            choppiness: 1.2,
            spectrum: Spectrum::Jonswap {
                gamma: 3.3,
                fetch: 5000.0,
            },
            tile_size: 6.0,
            amplitude_scale: 1.0,
        }),
        time: 1.5,
    };
    let SurfaceKind::Fft(ocean) = &water.surface else {
        unreachable!()
    };
    assert_eq!(fft_size_for(&water, ocean), 64);
    check(&ctx, "JONSWAP ocean over tiles", &water, true);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn sine_and_gerstner_waves_match_the_cpu() {
    let ctx = Arc::new(validated_context());
    let spot = scene_file("spot.toml").water;
    let SurfaceKind::Waves(waves) = &spot.surface else {
        panic!("spot.toml has waves");
    };
    assert!(waves.iter().any(|w| w.steepness > 0.0) && waves.iter().any(|w| w.steepness == 0.0));
    check(&ctx, "spot.toml waves", &spot, true);
    // Steeper Gerstner waves off the origin, with a scene time offset.
    let wave = |amplitude, wavelength, direction_deg, phase, steepness| Wave {
        amplitude,
        wavelength,
        direction_deg,
        phase,
        steepness,
    };
    let steep = Water {
        ripples: Vec::new(),
        height: 1.5,
        center: Vec2::new(2.0, -3.0),
        size: Vec2::new(8.0, 6.0),
        resolution: 75,
        ior: Vec3::splat(1.333),
        surface: SurfaceKind::Waves(vec![
            wave(0.2, 3.0, 20.0, 0.1, 0.9),
            wave(0.1, 1.3, 110.0, 0.0, 0.0),
            wave(0.05, 0.8, -150.0, 2.0, 1.0),
        ]),
        time: 2.25,
    };
    check(&ctx, "steep Gerstner waves", &steep, true);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn flat_water_matches_the_cpu() {
    let ctx = Arc::new(validated_context());
    let water = scene_file("flat_pool.toml").water;
    assert!(matches!(water.surface, SurfaceKind::Flat));
    let (position, angle) = check(&ctx, "flat_pool.toml", &water, false);
    assert_eq!(angle, 0.0, "flat water's normals are exactly +y");
    assert!(position < 1e-6);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn mesh_surfaces_and_wrong_targets_are_refused() {
    let ctx = Arc::new(validated_context());
    let mesh = Mesh::new(
        "m",
        vec![Vec3::ZERO, Vec3::Z, Vec3::X],
        None,
        Some(vec![0, 1, 2]),
    )
    .unwrap();
    let flat = scene_file("flat_pool.toml").water;
    let water = Water {
        surface: SurfaceKind::Mesh {
            path: "surface.gltf".into(),
            mesh: Arc::new(mesh),
        },
        ..flat.clone()
    };
    let Err(e) = WaterGenPass::new(&ctx, &water) else {
        panic!("a mesh surface must be refused");
    };
    assert!(matches!(e, WaterGenError::BadInput(_)));
    let message = e.to_string();
    assert!(
        message.contains("mesh")
            && message.contains("uploaded")
            && message.contains("surface.gltf"),
        "{message}"
    );
    // A mesh of another grid is refused before anything is recorded.
    let mut pass = WaterGenPass::new(&ctx, &flat).expect("pass");
    let small = Water {
        resolution: 8,
        ..flat.clone()
    };
    let other = WaterMeshBuffers::upload(&ctx, &water::generate(&small, 0.0), "small").unwrap();
    let refused = ctx
        .submit_and_wait("water gen refusal", |cmd| {
            pass.record_mesh(cmd, 0.0, &other)
        })
        .expect("submit");
    let message = refused
        .expect_err("a 8 x 8 mesh for a 32 x 32 grid")
        .to_string();
    assert!(message.contains("64 vertices"), "{message}");
    drop((pass, other));
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// (median, minimum) of `v`.
fn median_min(mut v: Vec<f64>) -> (f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[v.len() / 2], v[0])
}

/// GPU time of the pass against the CPU's for the default scene, median and minimum of
/// `RUNS` (printed, not asserted: lavapipe runs on the same, possibly busy, CPU cores; run it
/// alone with `--test-threads=1`).
#[test]
fn gpu_and_cpu_times_for_the_default_scene() {
    const RUNS: usize = 15;
    let ctx = Arc::new(validated_context());
    let water = Scene::builtin_default().water;
    let SurfaceKind::Fft(ocean) = &water.surface else {
        panic!("the default scene's water is an FFT ocean");
    };
    let t = 0.37;
    let cpu_grid = water::generate(&water, t);
    let mesh = WaterMeshBuffers::upload(&ctx, &cpu_grid, "water gen timing").expect("upload");
    let mut pass = WaterGenPass::new(&ctx, &water).expect("pass");
    let mut timer = ctx.create_timer("water gen timer", 1).unwrap_or_else(|e| {
        panic!("the timing test needs timestamp queries, which this device lacks: {e}")
    });
    let mut gpu_ms = Vec::new();
    for run in 0..=RUNS {
        ctx.submit_and_wait("water gen timing", |cmd| {
            timer.reset(cmd);
            timer.begin(cmd, PASS_NAME);
            let r = pass.record_mesh(cmd, t, &mesh);
            timer.end(cmd);
            r
        })
        .expect("submit")
        .expect("record");
        let times = timer.results().expect("timestamps");
        // The first run warms up.
        if run > 0 {
            gpu_ms.push(times[0].milliseconds);
        }
    }
    let cpu_ms = |f: &dyn Fn() -> Vec<WaterVertex>| {
        median_min(
            (0..RUNS)
                .map(|_| {
                    let start = Instant::now();
                    std::hint::black_box(f());
                    start.elapsed().as_secs_f64() * 1e3
                })
                .collect(),
        )
    };
    let generate = cpu_ms(&|| water::generate(&water, t).gpu_vertices());
    let tile = OceanTile::new(ocean, fft_size_for(&water, ocean));
    let per_frame = cpu_ms(&|| {
        tile.grid(&water, f64::from(water.time) + f64::from(t))
            .gpu_vertices()
    });
    let gpu = median_min(gpu_ms);
    eprintln!(
        "default scene ({n} x {n} vertices, FFT {m}) on {}, median (min) of {RUNS} in ms: GPU \
         pass {:.3} ({:.3}); CPU water::generate + gpu_vertices {:.3} ({:.3}), with a kept \
         OceanTile {:.3} ({:.3})",
        ctx.device_info().name,
        gpu.0,
        gpu.1,
        generate.0,
        generate.1,
        per_frame.0,
        per_frame.1,
        n = water.resolution,
        m = tile.fft_size(),
    );
    drop((pass, mesh, timer));
    assert_clean(Arc::into_inner(ctx).unwrap());
}
