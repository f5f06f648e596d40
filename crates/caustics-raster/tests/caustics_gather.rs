//! The world-space surface-caustics gather (`caustics_raster::caustics_gather`) on lavapipe,
//! validation on, no leaks, against its CPU twin and against closed forms, on hit records
//! made on the host (no trace): a floor at y = 0 lit through a wavy lattice of texels, a wall
//! at x = 1 beside it, and points on both.
//!
//! (a) Every pixel, main and mirror branch, against `gather_reference` over `photons`
//! (relative 1e-3 of the brightest pixel); (b) a uniform lattice of photons gives the
//! irradiance `Phi / s^2` within the kernel's lattice error; (c) a line of light one
//! photon wide stays as narrow as the pixel kernel, and a broken kernel normalisation
//! (the negative control) is caught by (b); (d) the wall's photons never light the floor
//! beside it, nor the floor's the wall.

use std::sync::Arc;

use caustics_core::shader_types::{CausticsMapHit, NO_HIT, Status};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Buffer, Context, MemoryLocation, vk};
use caustics_raster::caustics_gather::{self, HostMap, HostPath, Photon};
use caustics_raster::{CausticsGatherInputs, CausticsGatherPass, SplatMap, SplatPath, TexelFlux};
use glam::{Vec3, Vec4};

/// Texels per side of the synthetic map.
const SIDE: u32 = 64;
/// Lattice spacing of the hits on the floor, metres.
const SPACING: f32 = 0.02;
/// Flux per texel, W.
const PHI: Vec3 = Vec3::new(0.004, 0.003, 0.002);
/// The gathered image: `W x H` points.
const W: u32 = 24;
const H: u32 = 16;
const CAMERA: Vec3 = Vec3::new(0.6, 2.0, 0.6);
/// The pixel angle: kernels of 1 pixel spacing at ~2 m are ~2 cm.
const PIXEL_ANGLE: f32 = 0.01;
/// The hash cell: wider than the photons' footprint kernels (1.5 spacings), about the
/// pixels' kernels.
const CELL: f32 = 0.03;

fn upload<T: bytemuck::Pod>(ctx: &Context, data: &[T], name: &str) -> Buffer {
    ctx.create_buffer_with_data(
        data,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::CpuToGpu,
        name,
    )
    .unwrap()
}

fn hit(position: Vec3, normal: Vec3, instance: u32) -> CausticsMapHit {
    CausticsMapHit {
        position: position.to_array(),
        distance: 1.0,
        normal: normal.to_array(),
        fresnel: 0.9,
        instance,
        primitive: 0,
        status: Status::Hit as u32,
        pad: 0,
    }
}

/// A map whose texel `(x, y)` lands where `land` says (None: a miss), with origins 1 m
/// above the floor.
fn map(land: impl Fn(u32, u32) -> Option<(Vec3, Vec3, u32)>) -> (Vec<CausticsMapHit>, Vec<Vec4>) {
    let mut records = Vec::new();
    let mut origins = Vec::new();
    for y in 0..SIDE {
        for x in 0..SIDE {
            let o = Vec3::new(0.5 * x as f32 * SPACING, 1.0, y as f32 * SPACING);
            origins.push(o.extend(1.0));
            records.push(match land(x, y) {
                Some((p, n, i)) => hit(p, n, i),
                None => CausticsMapHit {
                    instance: NO_HIT,
                    primitive: NO_HIT,
                    ..CausticsMapHit::empty(Status::Miss, 0.0)
                },
            });
        }
    }
    (records, origins)
}

/// The floor lit through a wavy lattice (footprints vary, a fold of dense light at
/// x ~ 0.5 m), the wall at x = 1.2 m taking the texels past it, a few misses.
fn wavy(x: u32, y: u32) -> Option<(Vec3, Vec3, u32)> {
    if (x * 7 + y * 3).is_multiple_of(97) {
        return None;
    }
    let u = x as f32 * SPACING;
    let v = y as f32 * SPACING;
    let px = u + 0.03 * (u * 9.0).sin() + 0.01 * (v * 13.0).cos();
    if px > 1.2 {
        return Some((Vec3::new(1.2, 0.005 + (px - 1.2), v), -Vec3::X, 1));
    }
    Some((Vec3::new(px, 0.0, v), Vec3::Y, 0))
}

/// The gather's inputs: points on a `W x H` grid over the floor (main branch) and the
/// mirror branch's points on the wall, every other one.
struct Points {
    points: Vec<Vec4>,
    main_normals: Vec<Vec4>,
    mirror_normals: Vec<Vec4>,
}

fn points(floor_at: impl Fn(u32, u32) -> Vec3) -> Points {
    let n = (W * H) as usize;
    let mut points = vec![Vec4::ZERO; 2 * n];
    let mut main_normals = vec![Vec4::ZERO; n];
    let mut mirror_normals = vec![Vec4::ZERO; n];
    for y in 0..H {
        for x in 0..W {
            let i = (x + W * y) as usize;
            points[i] = floor_at(x, y).extend(1.0);
            main_normals[i] = Vec4::new(0.0, 1.0, 0.0, 0.0);
            if (x + y) % 2 == 0 {
                let p = Vec3::new(
                    1.2,
                    0.01 + 0.08 * x as f32 / W as f32,
                    0.05 + y as f32 * 0.07,
                );
                points[n + i] = p.extend(1.0);
                mirror_normals[i] = Vec4::new(-1.0, 0.0, 0.0, 0.0);
            }
        }
    }
    // One pixel without a surface (background).
    points[3] = Vec4::ZERO;
    Points {
        points,
        main_normals,
        mirror_normals,
    }
}

fn floor_grid(x: u32, y: u32) -> Vec3 {
    Vec3::new(0.05 + x as f32 * 0.05, 0.0, 0.05 + y as f32 * 0.05)
}

/// Runs the gather on the GPU: the main and mirror irradiance and the photon counts.
fn gpu_at(
    records: &[CausticsMapHit],
    origins: &[Vec4],
    pts: &Points,
    unnormalised: bool,
    cell: f32,
) -> Vec<Vec4> {
    let ctx = Arc::new(validated_context());
    let out = {
        let records_buf = upload(&ctx, records, "gather test records");
        let origins_buf = upload(&ctx, origins, "gather test origins");
        let points = upload(&ctx, &pts.points, "gather test points");
        let main_normals = upload(&ctx, &pts.main_normals, "gather test main normals");
        let mirror_normals = upload(&ctx, &pts.mirror_normals, "gather test mirror normals");
        let water_hit = upload(
            &ctx,
            &vec![Vec4::ZERO; 2 * (W * H) as usize],
            "gather test water",
        );
        let mut pass = CausticsGatherPass::new(&ctx, W, H, u64::from(SIDE * SIDE)).unwrap();
        let maps = [SplatMap {
            records: &records_buf,
            texels: SIDE * SIDE,
            channels: 1,
            texel_flux: TexelFlux::Uniform(PHI),
            path: SplatPath::Refracted,
        }];
        let inputs = CausticsGatherInputs {
            maps: &maps,
            origins: &origins_buf,
            sigma_t: Vec3::new(0.1, 0.2, 0.3),
            points: &points,
            main_normals: &main_normals,
            mirror_normals: &mirror_normals,
            water_hit: &water_hit,
            camera: CAMERA,
            pixel_angle: PIXEL_ANGLE,
            cell,
            unnormalised,
        };
        ctx.submit_and_wait("gather test", |cmd| pass.record(cmd, &inputs).map(|_| ()))
            .unwrap()
            .unwrap();
        ctx.read_back::<Vec4>(pass.outputs().irradiance).unwrap()
    };
    assert_clean(Arc::into_inner(ctx).expect("the pass is dropped"));
    out
}

fn gpu(
    records: &[CausticsMapHit],
    origins: &[Vec4],
    pts: &Points,
    unnormalised: bool,
) -> Vec<Vec4> {
    gpu_at(records, origins, pts, unnormalised, CELL)
}

/// The CPU twin's irradiance at every point of `pts` (main then mirror).
fn cpu_at(records: &[CausticsMapHit], origins: &[Vec4], pts: &Points, cell: f32) -> Vec<Vec3> {
    let origins: Vec<Vec3> = origins.iter().map(|o| o.truncate()).collect();
    let host = HostMap {
        records,
        origins: &origins,
        texels: SIDE * SIDE,
        channels: 1,
        texel_flux: TexelFlux::Uniform(PHI),
        path: HostPath::Refracted,
    };
    let photons = caustics_gather::photons(&host, Vec3::new(0.1, 0.2, 0.3), cell);
    let n = (W * H) as usize;
    (0..2 * n)
        .map(|o| {
            let p = pts.points[o];
            if p.w < 0.5 {
                return Vec3::ZERO;
            }
            let normal = if o < n {
                pts.main_normals[o]
            } else {
                pts.mirror_normals[o - n]
            }
            .truncate();
            let path = p.truncate().distance(CAMERA);
            caustics_gather::gather_reference(
                &photons,
                p.truncate(),
                normal,
                path,
                PIXEL_ANGLE,
                cell,
            )
            .0
        })
        .collect()
}

/// At the test's cell, and at a cell narrower than the pixels' kernels, which then reach
/// over several cells each way.
#[test]
fn the_gpu_gather_matches_its_cpu_twin_on_both_branches() {
    for cell in [CELL, 0.007] {
        matches_its_cpu_twin(cell);
    }
}

fn matches_its_cpu_twin(cell: f32) {
    let (records, origins) = map(wavy);
    let pts = points(floor_grid);
    let gpu = gpu_at(&records, &origins, &pts, false, cell);
    let cpu = cpu_at(&records, &origins, &pts, cell);
    let peak = cpu.iter().map(|e| e.max_element()).fold(0.0f32, f32::max);
    assert!(peak > 0.0, "the CPU twin gathers no light at all");
    let n = (W * H) as usize;
    let mut worst = 0.0f32;
    let mut lit = [0usize; 2];
    for (o, (g, c)) in gpu.iter().zip(&cpu).enumerate() {
        let has_point = pts.points[o].w > 0.5;
        assert_eq!(
            g.w,
            if has_point { 1.0 } else { 0.0 },
            "point {o}: the w flag"
        );
        worst = worst.max((g.truncate() - *c).abs().max_element() / peak);
        if c.max_element() > 0.0 {
            lit[o / n] += 1;
        }
    }
    eprintln!("cell {cell}: worst difference {worst:.2e} of the peak {peak}; lit points {lit:?}");
    assert!(
        worst < 1e-3,
        "GPU and CPU gathers differ by {worst} of the peak"
    );
    // Both branches see light: the floor through the lattice, the wall from its texels.
    assert!(
        lit[0] > n / 2 && lit[1] > n / 4,
        "lit points per branch: {lit:?}"
    );
}

/// A flat lattice of photons `SPACING` apart gives `Phi * 0.9 * exp(-sigma_t) / SPACING^2`.
fn flat(x: u32, y: u32) -> Option<(Vec3, Vec3, u32)> {
    Some((
        Vec3::new(x as f32 * SPACING, 0.0, y as f32 * SPACING),
        Vec3::Y,
        0,
    ))
}

fn interior(x: u32, y: u32) -> Vec3 {
    // Inside the lattice, at least a kernel from its edges (it spans 0..1.26 m).
    Vec3::new(
        0.2 + x as f32 * 0.037 + 0.0031 * y as f32,
        0.0,
        0.2 + y as f32 * 0.041 + 0.0017 * x as f32,
    )
}

#[test]
fn a_uniform_lattice_gives_its_irradiance_and_a_broken_kernel_does_not() {
    let (records, origins) = map(flat);
    let pts = points(interior);
    let expected = PHI * 0.9 * (-Vec3::new(0.1, 0.2, 0.3)).exp() / (SPACING * SPACING);
    let check = |irradiance: &[Vec4]| -> f32 {
        (0..(W * H) as usize)
            .filter(|&i| pts.points[i].w > 0.5)
            .map(|i| {
                ((irradiance[i].truncate() / expected) - Vec3::ONE)
                    .abs()
                    .max_element()
            })
            .fold(0.0f32, f32::max)
    };
    let good = check(&gpu(&records, &origins, &pts, false));
    eprintln!("uniform lattice: largest relative error {good:.4}");
    // The biweight kernel of 1.5 spacings sums to within 3 % of its mean over a lattice.
    assert!(
        good < 0.04,
        "a uniform lattice's irradiance is off by {good}"
    );
    let broken = check(&gpu(&records, &origins, &pts, true));
    assert!(
        broken > 0.5,
        "the unnormalised kernel passes the lattice check (error {broken})"
    );
}

/// A lattice stretched threefold along one axis, and the same turned by 30 degrees about
/// the vertical (rows neither along x nor z): light that spread, or met the surface at a
/// grazing angle. Each photon's kernel is its footprint's ellipse, so the rows 6 cm apart
/// still overlap and the irradiance is `Phi / (s 3 s)` within the kernel's lattice error; a
/// disk as wide as the footprint's area left stripes between the rows (visible at 1080p on
/// the default scene's pillars).
#[test]
fn a_stretched_lattice_gives_its_irradiance_without_stripes() {
    let expected = PHI * 0.9 * (-Vec3::new(0.1, 0.2, 0.3)).exp() / (SPACING * 3.0 * SPACING);
    for turn_deg in [0.0f32, 30.0] {
        let (sin, cos) = turn_deg.to_radians().sin_cos();
        let (records, origins) = map(|x, y| {
            let (u, v) = (x as f32 * SPACING - 0.6, y as f32 * 3.0 * SPACING - 1.5);
            Some((
                Vec3::new(0.6 + cos * u - sin * v, 0.0, 1.5 + sin * u + cos * v),
                Vec3::Y,
                0,
            ))
        });
        // Points well inside the lattice, whose nearest edge is 0.6 m away at 30 degrees.
        let pts = points(|x, y| {
            Vec3::new(
                0.45 + x as f32 * 0.013 + 0.0011 * y as f32,
                0.0,
                1.2 + y as f32 * 0.037 + 0.0007 * x as f32,
            )
        });
        let e = gpu(&records, &origins, &pts, false);
        let worst = (0..(W * H) as usize)
            .filter(|&i| pts.points[i].w > 0.5)
            .map(|i| {
                ((e[i].truncate() / expected) - Vec3::ONE)
                    .abs()
                    .max_element()
            })
            .fold(0.0f32, f32::max);
        eprintln!("stretched lattice turned {turn_deg} deg: largest relative error {worst:.4}");
        assert!(
            worst < 0.04,
            "a lattice stretched threefold (turned {turn_deg} deg) is off by {worst}"
        );
    }
}

/// A caustic fold: the texels of columns 10..30 all land within 2 mm of the line x = 0.4 m
/// (compressed a hundredfold), the rest of the map is dark.
fn line(x: u32, y: u32) -> Option<(Vec3, Vec3, u32)> {
    (10..30).contains(&x).then(|| {
        let px = 0.4 + (x as f32 - 19.5) * 0.0002;
        (Vec3::new(px, 0.0, y as f32 * SPACING), Vec3::Y, 0)
    })
}

#[test]
fn a_line_of_light_stays_as_narrow_as_the_pixel_kernel() {
    let (records, origins) = map(line);
    // Rows of points across the line, 5 mm apart, on the lit part of the floor.
    let pts = points(|x, y| Vec3::new(0.34 + x as f32 * 0.005, 0.0, 0.3 + y as f32 * 0.04));
    let e = gpu(&records, &origins, &pts, false);
    // The line's flux per metre, and its widest pixel kernel (the farthest point's).
    let per_metre = 20.0 * PHI.x * 0.9 * (-0.1f32).exp() / SPACING;
    let reach = caustics_gather::PIXEL_RADIUS * PIXEL_ANGLE * 2.3 + 0.002;
    for y in 0..H {
        let mut integral = 0.0;
        for x in 0..W {
            let i = (x + W * y) as usize;
            let p = pts.points[i];
            if p.w < 0.5 {
                continue;
            }
            integral += e[i].x * 0.005;
            if (p.x - 0.4).abs() > reach {
                assert_eq!(e[i].x, 0.0, "row {y}: light at x = {} m, off the line", p.x);
            }
        }
        if y == 0 {
            continue; // it holds the background pixel
        }
        assert!(
            (integral / per_metre - 1.0).abs() < 0.05,
            "row {y}: the line carries {integral} W/m across, {per_metre} expected"
        );
    }
}

#[test]
fn the_walls_light_stays_on_the_wall() {
    let (records, origins) = map(wavy);
    // Floor points at the wall's foot, within a kernel of the wall's photons.
    let pts = points(|x, y| Vec3::new(1.185 + 0.0005 * x as f32, 0.0, 0.1 + y as f32 * 0.07));
    let e = gpu(&records, &origins, &pts, false);
    let origins3: Vec<Vec3> = origins.iter().map(|o| o.truncate()).collect();
    let host = HostMap {
        records: &records,
        origins: &origins3,
        texels: SIDE * SIDE,
        channels: 1,
        texel_flux: TexelFlux::Uniform(PHI),
        path: HostPath::Refracted,
    };
    let photons = caustics_gather::photons(&host, Vec3::new(0.1, 0.2, 0.3), CELL);
    let (floor, wall): (Vec<Photon>, Vec<Photon>) = photons.iter().partition(|p| p.normal.y > 0.5);
    assert!(!wall.is_empty() && wall.iter().all(|p| p.normal.x < -0.99));
    let n = (W * H) as usize;
    let mut near = 0;
    for (i, g) in e.iter().enumerate().take(n) {
        let p = pts.points[i];
        if p.w < 0.5 {
            continue;
        }
        let path = p.truncate().distance(CAMERA);
        let (own, _) = caustics_gather::gather_reference(
            &floor,
            p.truncate(),
            Vec3::Y,
            path,
            PIXEL_ANGLE,
            CELL,
        );
        assert!(
            (g.truncate() - own).abs().max_element() <= 1e-3 * own.max_element().max(1e-3),
            "floor point {i}: GPU {g}, the floor's photons alone {own}"
        );
        // The wall's photons within reach of the point, which the normal test keeps off it.
        near += wall
            .iter()
            .filter(|w| w.position.distance(p.truncate()) < w.radius.max(0.02))
            .count();
    }
    assert!(
        near > 0,
        "no wall photon is near enough to the floor points to test anything"
    );
}
