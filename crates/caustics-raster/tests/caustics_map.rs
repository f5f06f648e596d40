//! Tests of the caustics-map pass (step 2) on the machine's device (lavapipe in CI),
//! validation on. Each map is compared with a CPU ray cast through the same `LightView`: for
//! every texel centre the oracle (`caustics_trace::CpuScene`) casts the texel's ray onto the
//! water mesh and interpolates position and normal at the closest hit.
//!
//! What must agree, and the bounds:
//! * the valid mask, except texels whose centre lies within `EDGE_TEXELS` of the water's
//!   projected outline (or, for a spot, of the cone's circle), where rasteriser and ray test
//!   may break the tie differently; at most `MAX_EDGE_MISMATCHES` such texels per map;
//! * positions: within `POSITION_TEXELS` of the oracle's, in units of the texel's world size
//!   (cell side on the water plane for the sun, cell side at the hit's depth for a spot), and
//!   on the texel's centre ray within the same fraction of a texel;
//! * normals: within `NORMAL_TOLERANCE` (length of the difference of unit vectors);
//! * triangle ids (the normal's w): equal, except on edges shared by two triangles, where
//!   the texel's ray must pass through the GPU's triangle too;
//! * the valid texel count: the water's projected area in texels within a fraction of its
//!   projected perimeter.

use std::collections::HashMap;
use std::sync::Arc;

use caustics_core::scene::{Light, SurfaceKind, Water, Wave};
use caustics_core::water::{self, WaterGrid};
use caustics_gpu::TraceBackend;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Access, Context, vk};
use caustics_raster::MapMethod;
use caustics_raster::caustics_map::{MAX_SIZE, PASS_NAME};
use caustics_raster::{
    CausticsMapError, CausticsMapInputs, CausticsMapPass, LightView, Projection, WaterMeshBuffers,
    grid_bounds,
};
use caustics_trace::{CpuScene, Hit, InstanceDesc, Ray, SceneOptions, TraceChoice, create_tracer};
use glam::{Affine3A, DVec3, Vec2, Vec3, Vec4, Vec4Swizzles};

/// Texel centres this close (in texels) to the outline may disagree on validity.
const EDGE_TEXELS: f32 = 0.01;
/// At most this many texels of a map may disagree on validity.
const MAX_EDGE_MISMATCHES: usize = 4;
/// Position error bound, in texel sizes.
const POSITION_TEXELS: f32 = 0.01;
/// Normal error bound.
const NORMAL_TOLERANCE: f32 = 1e-3;

fn water(surface: SurfaceKind, resolution: u32) -> Water {
    Water {
        ripples: Vec::new(),
        height: 1.5,
        center: Vec2::new(2.0, -3.0),
        size: Vec2::new(8.0, 6.0),
        resolution,
        ior: Vec3::splat(1.333),
        surface,
        time: 0.0,
    }
}

/// Two sine waves and a Gerstner wave, steep enough that a low sun sees crests hide troughs.
fn wavy(amplitude: f32, resolution: u32) -> (Water, WaterGrid) {
    let wave = |amplitude, wavelength, direction_deg, phase, steepness| Wave {
        amplitude,
        wavelength,
        direction_deg,
        phase,
        steepness,
    };
    let w = water(
        SurfaceKind::Waves(vec![
            wave(amplitude, 2.1, 20.0, 0.3, 0.0),
            wave(0.6 * amplitude, 1.3, 115.0, 1.1, 0.0),
            wave(0.4 * amplitude, 1.7, -40.0, 2.0, 0.5),
        ]),
        resolution,
    );
    let grid = water::generate(&w, 0.25);
    (w, grid)
}

fn sun(direction: Vec3) -> Light {
    Light::Directional {
        direction: direction.normalize(),
        irradiance: Vec3::ONE,
    }
}

fn spot(position: Vec3, direction: Vec3, cone_angle_deg: f32) -> Light {
    Light::Spot {
        position,
        direction: direction.normalize(),
        cone_angle_deg,
        intensity: Vec3::splat(10.0),
    }
}

fn view_of(light: &Light, w: &Water, grid: &WaterGrid) -> LightView {
    let (min, max) = grid_bounds(grid).expect("grid has vertices");
    LightView::from_bounds(light, min, max, w.height).expect("light view")
}

/// The GPU's map, read back from the output buffers.
struct Map {
    size: u32,
    position: Vec<Vec4>,
    normal: Vec<Vec4>,
}

impl Map {
    fn at(&self, x: u32, y: u32) -> (Vec4, Vec4) {
        let i = (x + self.size * y) as usize;
        (self.position[i], self.normal[i])
    }
}

/// How a test makes its map: rasterised, or traced by a backend (`None`: the device's first).
#[derive(Clone, Copy, Debug)]
enum How {
    Raster,
    Traced(Option<TraceBackend>),
}

/// Both ways, each oracle test runs for.
const BOTH: [How; 2] = [How::Raster, How::Traced(None)];

/// Renders the map of `grid` as `how` says.
fn render_as(ctx: &Arc<Context>, grid: &WaterGrid, view: &LightView, size: u32, how: How) -> Map {
    let How::Traced(backend) = how else {
        return render(ctx, grid, view, size);
    };
    let mesh = WaterMeshBuffers::upload(ctx, grid, "test water").expect("upload");
    let choice = backend.map_or(TraceChoice::Auto, TraceChoice::Backend);
    let instances = scene_instances(grid);
    let tracer = create_tracer(Some(ctx), choice, &instances, &SceneOptions::default())
        .expect("a GPU tracer");
    assert_ne!(tracer.backend(), TraceBackend::Cpu);
    let mut pass = CausticsMapPass::with_method(ctx, size, MapMethod::Traced).expect("pass");
    assert_eq!(pass.method(), MapMethod::Traced);
    let inputs = CausticsMapInputs {
        vertices: &mesh.vertices,
        indices: &mesh.indices,
        index_count: mesh.index_count,
        view,
    };
    // The rasterised map's calls are refused, as is the CPU tracer.
    assert!(matches!(
        ctx.submit_and_wait("refused", |cmd| pass.record(cmd, &inputs).map(|_| ())),
        Ok(Err(CausticsMapError::BadInput(_)))
    ));
    // Twice in one command buffer: the second overwrites the first with the same texels.
    ctx.submit_and_wait("traced caustics map test", |cmd| {
        pass.record_traced(cmd, &*tracer, &inputs, u32::MAX)?;
        pass.record_traced(cmd, &*tracer, &inputs, u32::MAX)
            .map(|_| ())
    })
    .expect("submit")
    .expect("record");
    let out = pass.outputs();
    assert!(out.position.is_none() && out.normal.is_none());
    let n = (size * size) as usize;
    let position: Vec<Vec4> = ctx.read_back(out.position_buffer).expect("positions");
    let normal: Vec<Vec4> = ctx.read_back(out.normal_buffer).expect("normals");
    assert_eq!((position.len(), normal.len()), (n, n));
    Map {
        size,
        position,
        normal,
    }
}

/// Renders the map of `grid` twice in one command buffer (the second reuses the targets
/// and must give the same result), timed, and reads it back from both the buffers and the
/// images.
fn render(ctx: &Context, grid: &WaterGrid, view: &LightView, size: u32) -> Map {
    let mesh = WaterMeshBuffers::upload(ctx, grid, "test water").expect("upload");
    let mut pass = CausticsMapPass::new(ctx, size).expect("pass");
    assert_eq!(pass.size(), size);
    let mut timer = ctx
        .create_timer("caustics map test timer", 2)
        .expect("timer");
    let inputs = CausticsMapInputs {
        vertices: &mesh.vertices,
        indices: &mesh.indices,
        index_count: mesh.index_count,
        view,
    };
    ctx.submit_and_wait("caustics map test", |cmd| {
        timer.reset(cmd);
        pass.record_timed(cmd, &inputs, &mut timer)?;
        pass.record(cmd, &inputs).map(|_| ())
    })
    .expect("submit")
    .expect("record");
    let times = timer.results().expect("timestamps");
    assert_eq!(times.len(), 1);
    assert_eq!(times[0].name, PASS_NAME);
    assert_eq!(PASS_NAME, "caustics map");
    let out = pass.outputs();
    assert_eq!(out.size, size);
    let n = (size * size) as usize;
    let position: Vec<Vec4> = ctx.read_back(out.position_buffer).expect("positions");
    let normal: Vec<Vec4> = ctx.read_back(out.normal_buffer).expect("normals");
    assert_eq!((position.len(), normal.len()), (n, n));
    // The buffers are the images, texel for texel, in the same order.
    let position_image: Vec<Vec4> = ctx
        .read_back_image(out.position.expect("a rasterised map"), Access::ShaderRead)
        .expect("position image");
    let normal_image: Vec<Vec4> = ctx
        .read_back_image(out.normal.expect("a rasterised map"), Access::ShaderRead)
        .expect("normal image");
    assert!(position_image == position && normal_image == normal);
    Map {
        size,
        position,
        normal,
    }
}

/// The oracle: the closest hit of every texel's centre ray, `None` where it misses or (for
/// a spot) leaves the cone. Index `x + size * y`.
fn reference(scene: &CpuScene, view: &LightView, size: u32) -> Vec<Option<Hit>> {
    let mut rays = Vec::with_capacity((size * size) as usize);
    for y in 0..size {
        for x in 0..size {
            let (origin, direction) = view.texel_to_ray(x, y, size);
            rays.push(Ray::new(origin, direction));
        }
    }
    scene
        .closest_hits(&rays)
        .into_iter()
        .enumerate()
        .map(|(i, hit)| {
            let (x, y) = (i as u32 % size, i as u32 / size);
            hit.filter(|_| view.texel_in_cone(x, y, size))
        })
        .collect()
}

fn scene_instances(grid: &WaterGrid) -> Vec<InstanceDesc> {
    vec![InstanceDesc {
        mesh: Arc::new(grid.to_mesh("water")),
        transform: Affine3A::IDENTITY,
        // Vulkan's instance masks have 8 bits.
        mask: 0xff,
    }]
}

fn scene_of(grid: &WaterGrid) -> CpuScene {
    CpuScene::new(scene_instances(grid))
}

/// The world size of one texel at world point `p`.
fn texel_world_size(view: &LightView, size: u32, p: Vec3) -> f32 {
    match view.projection {
        Projection::Parallel { min, max, .. } => {
            let cell = (max - min) / size as f32;
            (cell.x * cell.y).sqrt()
        }
        Projection::Perspective {
            position,
            direction,
            half_angle,
            ..
        } => 2.0 * (p - position).dot(direction) * half_angle.tan() / size as f32,
    }
}

/// The grid's outline: edges used by one triangle only, directed as that triangle winds.
fn outline(grid: &WaterGrid) -> Vec<(Vec3, Vec3)> {
    let mut uses: HashMap<(u32, u32), (u32, u32, u32)> = HashMap::new();
    for t in grid.indices.chunks_exact(3) {
        for (a, b) in [(t[0], t[1]), (t[1], t[2]), (t[2], t[0])] {
            let e = uses.entry((a.min(b), a.max(b))).or_insert((a, b, 0));
            e.2 += 1;
        }
    }
    uses.values()
        .filter(|e| e.2 == 1)
        .map(|&(a, b, _)| (grid.positions[a as usize], grid.positions[b as usize]))
        .collect()
}

/// The outline in texel coordinates.
fn projected_outline(grid: &WaterGrid, view: &LightView, size: u32) -> Vec<(Vec2, Vec2)> {
    outline(grid)
        .into_iter()
        .map(|(a, b)| {
            (
                view.world_to_texel(a, size).expect("in front of the light"),
                view.world_to_texel(b, size).expect("in front of the light"),
            )
        })
        .collect()
}

/// (area, perimeter) of the projected outline in texels (shoelace over directed edges).
fn projected_area(edges: &[(Vec2, Vec2)]) -> (f64, f64) {
    let mut twice_area = 0.0f64;
    let mut perimeter = 0.0f64;
    for (a, b) in edges {
        let (a, b) = (a.as_dvec2(), b.as_dvec2());
        twice_area += a.x * b.y - b.x * a.y;
        perimeter += (b - a).length();
    }
    (0.5 * twice_area.abs(), perimeter)
}

fn distance_to_segment(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-20)).clamp(0.0, 1.0);
    (a + t * ab - p).length()
}

/// How far (world units) the ray passes outside triangle `tri` where it meets its plane (0
/// through the triangle), and that point's `t`.
fn ray_triangle_miss(origin: Vec3, dir: Vec3, tri: [Vec3; 3]) -> (f64, f64) {
    let (u, v, t) = ray_triangle(origin, dir, tri);
    if u >= 0.0 && v >= 0.0 && u + v <= 1.0 {
        return (0.0, t);
    }
    let q = origin.as_dvec3() + t * dir.as_dvec3();
    let [a, b, c] = tri.map(|v| v.as_dvec3());
    let to_segment = |p: DVec3, q0: DVec3| {
        let e = q0 - p;
        let s = ((q - p).dot(e) / e.length_squared()).clamp(0.0, 1.0);
        (p + s * e - q).length()
    };
    let d = to_segment(a, b).min(to_segment(b, c)).min(to_segment(c, a));
    (d, t)
}

/// Barycentrics (of corners 1 and 2) and `t` where the ray meets triangle `tri`'s plane.
fn ray_triangle(origin: Vec3, dir: Vec3, tri: [Vec3; 3]) -> (f64, f64, f64) {
    let [a, b, c] = tri.map(|v| v.as_dvec3());
    let (o, d) = (origin.as_dvec3(), dir.as_dvec3());
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    let s = o - a;
    let u = s.dot(p) / det;
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    let t = e2.dot(q) / det;
    (u, v, t)
}

/// What a comparison found.
#[derive(Debug, Default)]
struct Report {
    gpu_valid: usize,
    cpu_valid: usize,
    /// Texels valid on one side only.
    mask_mismatches: usize,
    /// Largest distance (texels) of a mismatched texel's centre from the outline or circle.
    worst_mismatch_texels: f32,
    /// Largest |gpu - cpu| position, in texel sizes.
    position_texels: f32,
    /// Largest distance of a GPU position from its texel centre in the map, in texels.
    off_ray_texels: f32,
    normal_error: f32,
    /// Texels whose triangle ids differ (all on shared edges, checked).
    id_mismatches: usize,
    /// Largest distance (texels) the ray passes outside the GPU's triangle there.
    worst_id_miss_texels: f32,
}

fn compare(map: &Map, cpu: &[Option<Hit>], grid: &WaterGrid, view: &LightView) -> Report {
    let size = map.size;
    let edges = projected_outline(grid, view, size);
    let cone = matches!(view.projection, Projection::Perspective { .. });
    let mut r = Report::default();
    for y in 0..size {
        for x in 0..size {
            let (p, n) = map.at(x, y);
            let hit = cpu[(x + size * y) as usize];
            assert!(
                p.w == 0.0 || p.w == 1.0,
                "texel ({x}, {y}): position w = {}",
                p.w
            );
            let valid = p.w == 1.0;
            if !valid {
                assert_eq!(
                    (p, n),
                    (Vec4::ZERO, Vec4::ZERO),
                    "invalid texel ({x}, {y}) is cleared"
                );
            }
            r.gpu_valid += valid as usize;
            r.cpu_valid += hit.is_some() as usize;
            let centre = Vec2::new(x as f32 + 0.5, y as f32 + 0.5);
            let Some(hit) = hit.filter(|_| valid) else {
                if valid != hit.is_some() {
                    r.mask_mismatches += 1;
                    let to_outline = edges
                        .iter()
                        .map(|(a, b)| distance_to_segment(centre, *a, *b))
                        .fold(f32::INFINITY, f32::min);
                    let to_circle = if cone {
                        let ndc = centre * (2.0 / size as f32) - 1.0;
                        (ndc.length() - 1.0).abs() * 0.5 * size as f32
                    } else {
                        f32::INFINITY
                    };
                    let d = to_outline.min(to_circle);
                    r.worst_mismatch_texels = r.worst_mismatch_texels.max(d);
                    assert!(
                        d < EDGE_TEXELS,
                        "texel ({x}, {y}) is {} on the GPU and {} for the oracle, {d} texels \
                         from the outline",
                        if valid { "valid" } else { "invalid" },
                        if valid { "invalid" } else { "valid" },
                    );
                }
                continue;
            };
            let scale = texel_world_size(view, size, hit.position);
            let dp = (p.xyz() - hit.position).length() / scale;
            r.position_texels = r.position_texels.max(dp);
            let in_map = view.world_to_texel(p.xyz(), size).expect("in front");
            r.off_ray_texels = r.off_ray_texels.max((in_map - centre).length());
            let dn = (n.xyz() - hit.shading_normal).length();
            r.normal_error = r.normal_error.max(dn);
            assert!(
                dp <= POSITION_TEXELS && dn <= NORMAL_TOLERANCE,
                "texel ({x}, {y}): GPU {p} {n}, oracle {} {} (position off by {dp} texels, \
                 normal by {dn})",
                hit.position,
                hit.shading_normal
            );
            let id = n.w as u32;
            assert_eq!(
                n.w, id as f32,
                "texel ({x}, {y}): triangle id {} is whole",
                n.w
            );
            if id != hit.primitive {
                // The texel's ray must pass (within the edge tolerance) through the GPU's
                // triangle too, at the same distance: it runs along their shared edge.
                r.id_mismatches += 1;
                let (origin, dir) = view.texel_to_ray(x, y, size);
                let (miss, t) = ray_triangle_miss(origin, dir, grid.triangle(id as usize));
                let miss_texels = miss as f32 / scale;
                r.worst_id_miss_texels = r.worst_id_miss_texels.max(miss_texels);
                assert!(
                    miss_texels < EDGE_TEXELS
                        && ((t as f32) - hit.t).abs() <= POSITION_TEXELS * scale,
                    "texel ({x}, {y}): GPU triangle {id} (ray passes {miss_texels} texels \
                     outside it, t {t}), oracle triangle {} (t {})",
                    hit.primitive,
                    hit.t
                );
            }
        }
    }
    assert!(
        r.mask_mismatches <= MAX_EDGE_MISMATCHES,
        "{} texels disagree on validity: {r:?}",
        r.mask_mismatches
    );
    assert!(
        r.off_ray_texels <= POSITION_TEXELS,
        "positions leave their texel's centre ray: {r:?}"
    );
    r
}

/// Checks the valid count against the outline's projected area (texels), allowing `slack`
/// texels per texel of projected perimeter.
fn check_count(report: &Report, edges: &[(Vec2, Vec2)], slack: f64) {
    let (area, perimeter) = projected_area(edges);
    let diff = (report.gpu_valid as f64 - area).abs();
    assert!(
        diff <= slack * perimeter + 2.0,
        "{} valid texels, projected area {area:.1} (perimeter {perimeter:.1})",
        report.gpu_valid
    );
    eprintln!(
        "valid texels {} vs projected area {area:.2} (perimeter {perimeter:.1})",
        report.gpu_valid
    );
}

fn run(
    ctx: &Arc<Context>,
    w: &Water,
    grid: &WaterGrid,
    light: &Light,
    size: u32,
    how: How,
) -> Report {
    let view = view_of(light, w, grid);
    let map = render_as(ctx, grid, &view, size, how);
    let cpu = reference(&scene_of(grid), &view, size);
    let report = compare(&map, &cpu, grid, &view);
    eprintln!("{how:?} {size}^2: {report:?}");
    report
}

#[test]
fn flat_water_under_an_oblique_sun_fills_the_map() {
    let ctx = Arc::new(validated_context());
    let w = water(SurfaceKind::Flat, 16);
    let grid = water::generate(&w, 0.0);
    let light = sun(Vec3::new(0.3, -1.0, 0.2));
    let size = 64;
    let view = view_of(&light, &w, &grid);
    for how in BOTH {
        let map = render_as(&ctx, &grid, &view, size, how);
        let report = compare(
            &map,
            &reference(&scene_of(&grid), &view, size),
            &grid,
            &view,
        );
        // The sun's map is fitted to the water rectangle, so every texel sees water.
        assert_eq!(report.gpu_valid, (size * size) as usize, "{report:?}");
        assert_eq!(report.mask_mismatches, 0);
        check_count(&report, &projected_outline(&grid, &view, size), 0.0);
        // Orientation: columns follow world x and rows world z, from the water's corner at
        // (min x, min z); every position lies on the water plane with normal +y.
        let cell = Vec2::new(8.0, 6.0) / size as f32;
        for (x, y) in [(0, 0), (size - 1, 0), (0, size - 1), (17, 40)] {
            let (p, n) = map.at(x, y);
            let want = Vec2::new(-2.0, -6.0) + (Vec2::new(x as f32, y as f32) + 0.5) * cell;
            assert!(
                (p.xz() - want).length() < 1e-4 && (p.y - 1.5).abs() < 1e-5,
                "texel ({x}, {y}) at {p}, want {want}"
            );
            assert!((n.xyz() - Vec3::Y).length() < 1e-6, "{n}");
        }
    }
    assert_clean(Arc::into_inner(ctx).expect("one owner"));
}

#[test]
fn wavy_water_under_the_sun_matches_the_ray_cast() {
    let ctx = Arc::new(validated_context());
    let (w, grid) = wavy(0.12, 40);
    let light = sun(Vec3::new(0.3, -1.0, 0.2));
    let size = 128;
    let view = view_of(&light, &w, &grid);
    // Rasterised, and traced by every GPU backend the device has.
    let traced = TraceBackend::ALL
        .into_iter()
        .filter(|&b| b != TraceBackend::Cpu && caustics_trace::self_test(&ctx, b).is_ok())
        .map(|b| How::Traced(Some(b)));
    for how in std::iter::once(How::Raster).chain(traced) {
        let report = run(&ctx, &w, &grid, &light, size, how);
        check_count(&report, &projected_outline(&grid, &view, size), 0.05);
    }
    assert_clean(Arc::into_inner(ctx).expect("one owner"));
}

#[test]
fn low_sun_keeps_the_water_nearest_the_light() {
    // Under a low sun crests hide the troughs behind them: those texels' rays cross the
    // surface more than once, and the map must hold the first crossing (the depth test's
    // job), as the oracle's closest hit does.
    let ctx = Arc::new(validated_context());
    let (w, grid) = wavy(0.12, 40);
    let light = sun(Vec3::new(1.0, -0.3, 0.35));
    let size = 64;
    let view = view_of(&light, &w, &grid);
    let scene = scene_of(&grid);
    let mut occluding = 0;
    for y in 0..size {
        for x in 0..size {
            let (origin, dir) = view.texel_to_ray(x, y, size);
            if let Some(first) = scene.closest_hit(&Ray::new(origin, dir)) {
                let beyond = Ray {
                    t_min: first.t + 1e-3,
                    ..Ray::new(origin, dir)
                };
                occluding += scene.closest_hit(&beyond).is_some() as u32;
            }
        }
    }
    assert!(
        occluding > 20,
        "the test scene should have hidden water, {occluding} texels do"
    );
    // No texel-count check here: where the projection folds (slopes facing away from the
    // light steeper than its elevation) the outline's shoelace area counts folded triangles
    // negatively and so undercounts the covered area.
    for how in BOTH {
        let report = run(&ctx, &w, &grid, &light, size, how);
        assert!(
            report.gpu_valid > size as usize * size as usize / 2,
            "{report:?}"
        );
    }
    assert_clean(Arc::into_inner(ctx).expect("one owner"));
}

#[test]
fn spot_light_over_wavy_water() {
    let ctx = Arc::new(validated_context());
    let (w, grid) = wavy(0.12, 40);
    // The cone's footprint lies inside the water: the valid texels are those in the cone's
    // disk, whose count is the disk's area in texels to within the circle's perimeter.
    let light = spot(Vec3::new(2.3, 4.5, -2.8), Vec3::new(0.05, -1.0, 0.08), 30.0);
    let size = 128;
    for how in BOTH {
        let report = run(&ctx, &w, &grid, &light, size, how);
        let centres_in_disk = (0..size * size)
            .filter(|i| {
                let c = Vec2::new((i % size) as f32 + 0.5, (i / size) as f32 + 0.5);
                (c * (2.0 / size as f32) - 1.0).length_squared() <= 1.0
            })
            .count();
        assert_eq!(report.gpu_valid, centres_in_disk, "{report:?}");
        let radius = size as f64 / 2.0;
        let disk = std::f64::consts::PI * radius * radius;
        let perimeter = std::f64::consts::TAU * radius;
        let diff = (report.gpu_valid as f64 - disk).abs();
        assert!(
            diff <= 0.1 * perimeter,
            "{} valid texels, disk {disk:.1}",
            report.gpu_valid
        );
        // A tilted spot whose cone crosses the water's corner: outline and circle both count.
        let light = spot(Vec3::new(7.5, 3.5, 1.2), Vec3::new(-1.0, -2.2, -1.0), 35.0);
        let report = run(&ctx, &w, &grid, &light, 64, how);
        assert!(
            report.gpu_valid > 200 && report.gpu_valid < 64 * 64 / 2,
            "the corner should fill part of the map: {report:?}"
        );
    }
    assert_clean(Arc::into_inner(ctx).expect("one owner"));
}

/// The traced map in chunks that do not divide it (1000 texels of 4096) is the map traced
/// whole, texel for texel.
#[test]
fn a_traced_map_in_chunks_is_the_whole_map() {
    let ctx = Arc::new(validated_context());
    let (w, grid) = wavy(0.12, 24);
    let view = view_of(&sun(Vec3::new(0.3, -1.0, 0.2)), &w, &grid);
    let mesh = WaterMeshBuffers::upload(&ctx, &grid, "test water").expect("upload");
    let tracer = create_tracer(
        Some(&ctx),
        TraceChoice::Auto,
        &scene_instances(&grid),
        &SceneOptions::default(),
    )
    .expect("a GPU tracer");
    let inputs = CausticsMapInputs {
        vertices: &mesh.vertices,
        indices: &mesh.indices,
        index_count: mesh.index_count,
        view: &view,
    };
    let mut maps = Vec::new();
    for chunk in [1000, 4096] {
        let mut pass = CausticsMapPass::traced_in_chunks(&ctx, 64, chunk).expect("pass");
        ctx.submit_and_wait("chunked map", |cmd| {
            pass.record_traced(cmd, &*tracer, &inputs, u32::MAX)
                .map(|_| ())
        })
        .expect("submit")
        .expect("record");
        let out = pass.outputs();
        let p: Vec<Vec4> = ctx.read_back(out.position_buffer).expect("positions");
        let n: Vec<Vec4> = ctx.read_back(out.normal_buffer).expect("normals");
        assert!(p.iter().filter(|t| t.w == 1.0).count() > 2000);
        maps.push((p, n));
    }
    assert!(
        maps[0] == maps[1],
        "the chunked map differs from the whole one"
    );
    for chunk in [0, caustics_raster::caustics_map::TRACED_CHUNK_TEXELS + 1] {
        assert!(CausticsMapPass::traced_in_chunks(&ctx, 64, chunk).is_err());
    }
    drop((tracer, mesh));
    assert_clean(Arc::into_inner(ctx).expect("one owner"));
}

#[test]
fn bad_sizes_and_inputs_are_errors() {
    let ctx = Arc::new(validated_context());
    for size in [0, MAX_SIZE + 1, 10_000] {
        let e = CausticsMapPass::new(&ctx, size)
            .err()
            .expect("bad size must fail");
        assert!(matches!(e, CausticsMapError::BadSize(s) if s == size));
        let text = e.to_string();
        assert!(
            text.contains("render.caustics_map") && text.contains("1 to 4096"),
            "{text}"
        );
    }
    let w = water(SurfaceKind::Flat, 4);
    let grid = water::generate(&w, 0.0);
    let mesh = WaterMeshBuffers::upload(&ctx, &grid, "test water").expect("upload");
    let view = view_of(&sun(-Vec3::Y), &w, &grid);
    let mut pass = CausticsMapPass::new(&ctx, 16).expect("pass");
    let no_storage = ctx
        .create_buffer(
            64,
            vk::BufferUsageFlags::VERTEX_BUFFER | vk::BufferUsageFlags::INDEX_BUFFER,
            caustics_gpu::MemoryLocation::GpuOnly,
            "no storage",
        )
        .expect("buffer");
    let good = CausticsMapInputs {
        vertices: &mesh.vertices,
        indices: &mesh.indices,
        index_count: mesh.index_count,
        view: &view,
    };
    let cases = [
        (
            CausticsMapInputs {
                index_count: 4,
                ..good
            },
            "multiple of 3",
        ),
        (
            CausticsMapInputs {
                index_count: mesh.index_count + 3,
                ..good
            },
            "index buffer",
        ),
        (
            CausticsMapInputs {
                vertices: &no_storage,
                ..good
            },
            "vertex buffer `no storage` lacks STORAGE_BUFFER",
        ),
        (
            CausticsMapInputs {
                indices: &no_storage,
                ..good
            },
            "index buffer `no storage` lacks STORAGE_BUFFER",
        ),
    ];
    let errors = ctx
        .submit_and_wait("bad caustics map inputs", |cmd| {
            cases
                .iter()
                .map(|(inputs, _)| pass.record(cmd, inputs).err().map(|e| e.to_string()))
                .collect::<Vec<_>>()
        })
        .expect("submit");
    for (e, (_, message)) in errors.iter().zip(&cases) {
        let e = e.as_ref().expect("bad input must fail");
        assert!(e.contains(message), "{e}");
    }
    drop((pass, mesh, no_storage));
    assert_clean(Arc::into_inner(ctx).expect("one owner"));
}

/// The draw and its copy recorded apart (`record_draw`, other work, `record_resolve`) give
/// the maps `record` gives; misordered calls are errors that name the missing call.
#[test]
fn the_draw_and_its_copy_record_apart() {
    let ctx = Arc::new(validated_context());
    let (w, grid) = wavy(0.3, 16);
    let view = view_of(&sun(Vec3::new(0.3, -1.0, 0.2).normalize()), &w, &grid);
    let mesh = WaterMeshBuffers::upload(&ctx, &grid, "test water").expect("upload");
    let inputs = CausticsMapInputs {
        vertices: &mesh.vertices,
        indices: &mesh.indices,
        index_count: mesh.index_count,
        view: &view,
    };
    let mut pass = CausticsMapPass::new(&ctx, 32).expect("pass");
    ctx.submit_and_wait("caustics map in one", |cmd| {
        pass.record(cmd, &inputs).map(|_| ())
    })
    .expect("submit")
    .expect("record");
    let whole: Vec<Vec4> = ctx.read_back(pass.outputs().position_buffer).expect("read");
    let mut apart = CausticsMapPass::new(&ctx, 32).expect("pass");
    let errors = ctx
        .submit_and_wait("caustics map apart", |cmd| {
            let early = apart.record_resolve(cmd).err().map(|e| e.to_string());
            apart.record_draw(cmd, &inputs).expect("draw");
            let twice = apart.record_draw(cmd, &inputs).err().map(|e| e.to_string());
            apart.record_resolve(cmd).expect("resolve");
            [early, twice]
        })
        .expect("submit");
    let [early, twice] = errors;
    assert!(
        early
            .as_deref()
            .is_some_and(|e| e.contains("record_draw first")),
        "{early:?}"
    );
    assert!(
        twice
            .as_deref()
            .is_some_and(|e| e.contains("record_resolve is missing")),
        "{twice:?}"
    );
    let split: Vec<Vec4> = ctx
        .read_back(apart.outputs().position_buffer)
        .expect("read");
    assert!(whole.iter().any(|p| p.w > 0.5), "the map is empty");
    assert!(
        whole == split,
        "the maps differ when drawn and copied apart"
    );
    drop((pass, apart, mesh));
    assert_clean(Arc::into_inner(ctx).expect("one owner"));
}

/// The ray-triangle helper the id check relies on: a ray through a triangle's centroid has
/// barycentrics (1/3, 1/3).
#[test]
fn ray_triangle_helper() {
    let tri = [Vec3::ZERO, Vec3::X, Vec3::Z];
    let c = (tri[0] + tri[1] + tri[2]) / 3.0;
    let (u, v, t) = ray_triangle(c + Vec3::Y * 2.0, -Vec3::Y, tri);
    assert!((u - 1.0 / 3.0).abs() < 1e-6 && (v - 1.0 / 3.0).abs() < 1e-6);
    assert!((t - 2.0).abs() < 1e-6);
    // Half a unit beyond the hypotenuse's midpoint, the ray misses by half a unit.
    let (miss, _) = ray_triangle_miss(Vec3::new(1.0, 2.0, 1.0), -Vec3::Y, tri);
    assert!((miss - 0.5f64.sqrt()).abs() < 1e-6, "{miss}");
}
