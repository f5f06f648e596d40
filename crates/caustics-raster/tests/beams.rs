//! Steps 4-6 on the GPU (`caustics_raster::beams`), on lavapipe with validation on.
//!
//! The refracted water mesh is step 1's CPU twin (`caustics_trace::workloads::
//! refracted_mesh_cpu`) uploaded in the exact layout the GPU workload writes. Scene: flat
//! water 20 m x 20 m at y = 0, a floor at y = -4, the sun 50 degrees high along +x, a camera
//! 2 m under the water outside the lit volume looking along +x through it.
//!
//! (a) pixel radiance vs the single-scattering integral by quadrature along the pixel's eye
//! ray, within BOUND; (b) the same comparison fails by more than BOUND when the compression
//! ratio is ignored, when the phase function is isotropic instead of HG(0.8), and when back
//! faces are blended too; (c) the geometry shader's triangle count follows the tessellation
//! policy; flux through the floor summed over beams equals E * T * a_perp(water); (d) under
//! a spot 6 m above the water, pixel radiance vs the point source's single-scattering
//! integral within SPOT_BOUND, the sun's model for the same beams failing it, the cone
//! culling, and the per-triangle beam irradiance model vs the point source's; (e) under
//! dispersion (three refracted meshes, one draw per channel), each channel of the image is
//! exactly that channel of its own mesh drawn alone; (f) under a lens-shaped surface whose
//! refracted rays cross above the floor, pixel radiance vs the quadrature of the beam model
//! within FOLD_BOUND, coarse and tessellated, with the planes of the folded hulls failing it;
//! (g) one-bounce beams (the flat water's refracted beams mirrored by the floor up to the
//! water) vs the mirrored light's single-scattering integral within BOUND, a white floor
//! failing it, and under dispersion each channel's bounce beams drawn from its own
//! one-bounce mesh (step 1's CPU twin) exactly as alone.

use std::sync::Arc;

use caustics_core::beam::{TessellationPolicy, projected_area, triangle_area};
use caustics_core::medium::Medium;
use caustics_core::optics::fresnel_dielectric;
use caustics_core::phase::PhaseFunction;
use caustics_core::scene::primitives::plane;
use caustics_core::scene::{Light, SurfaceKind, Water};
use caustics_core::shader_types::{LightDesc, RefractedVertex, Status, WaterVertex};
use caustics_core::water;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Access, Buffer, Context, MemoryLocation, vk};
use caustics_raster::{BeamCamera, BeamInputs, BeamPass, BeamSettings, BounceBeams};
use caustics_trace::workloads::{
    BounceParams, BounceResult, RefractedMeshParams, RefractedMeshResult, refracted_mesh_cpu,
};
use caustics_trace::{CpuScene, InstanceDesc};
use glam::{Affine3A, DVec3, Mat4, Vec2, Vec3, Vec4};

/// Relative agreement required of (a): the midpoint rule over chords of about 1.4 m at
/// sigma_t = 0.15 errs by (0.21)^2 / 24 < 0.2 %, and the pixel sees the lit volume's lateral
/// edge only at its far side, where the integrand is down by exp(-3). The centre column's
/// eye rays lie in the plane z = 0 of a row of side faces that two beams share, where f32
/// rounding of the edge tests decides which beam holds a stretch of the ray (measured 1.7 %
/// there, at most 0.2 % elsewhere); 2 % leaves room for that.
const BOUND: f64 = 0.02;
/// Relative agreement required of the spot's in-scattering: its cells are small and nothing
/// is seen edge-on (see the test).
const SPOT_BOUND: f64 = 0.01;
const SIZE: u32 = 33;
const FLOOR_Y: f32 = -4.0;
const IOR: f32 = 1.33;
const E: Vec3 = Vec3::new(1.0, 0.8, 0.6);

fn sun() -> Vec3 {
    let e = 50f32.to_radians();
    Vec3::new(e.cos(), -e.sin(), 0.0)
}

fn medium(g: f32) -> Medium {
    Medium {
        scattering: Vec3::new(0.05, 0.08, 0.1),
        absorption: Vec3::new(0.1, 0.07, 0.05),
        phase: PhaseFunction::HenyeyGreenstein { g },
    }
}

fn camera() -> BeamCamera {
    let eye = Vec3::new(-16.0, -2.0, 0.0);
    // Looking along +x with y up: right = +z, Vulkan clip space (y down, depth 0..1), a
    // 20-degree vertical field of view.
    let f = 1.0 / 10f32.to_radians().tan();
    let (near, far) = (0.1f32, 100.0f32);
    let a = far / (far - near);
    let rows = Mat4::from_cols(
        Vec4::new(0.0, 0.0, f, 0.0),
        Vec4::new(0.0, -f, 0.0, 0.0),
        Vec4::new(a, 0.0, 0.0, -a * near),
        Vec4::new(1.0, 0.0, 0.0, 0.0),
    );
    let view_proj = rows.transpose() * Mat4::from_translation(-eye);
    BeamCamera {
        position: eye,
        view_proj,
    }
}

struct Mesh {
    light: Light,
    vertices: Vec<WaterVertex>,
    indices: Vec<u32>,
    refracted: RefractedMeshResult,
}

fn mesh(surface: SurfaceKind) -> Mesh {
    let light = Light::Directional {
        direction: sun(),
        irradiance: E,
    };
    lit_mesh(surface, light, 17)
}

/// The water of `resolution^2` vertices and its refracted mesh under `light`.
fn lit_mesh(surface: SurfaceKind, light: Light, resolution: u32) -> Mesh {
    lit_mesh_with_ior(surface, light, resolution, Vec3::splat(IOR))
}

/// [`lit_mesh`] refracted with a per-channel `ior` (three meshes when they differ).
fn lit_mesh_with_ior(surface: SurfaceKind, light: Light, resolution: u32, ior: Vec3) -> Mesh {
    lit_mesh_traced(surface, light, resolution, ior, false)
}

/// [`lit_mesh_with_ior`], with step 1's one-bounce rays when `bounce` (the scene then has the
/// water as a plane at y = 0 under mask 1, which the one-bounce rays see from below and the
/// refracted rays do not).
fn lit_mesh_traced(
    surface: SurfaceKind,
    light: Light,
    resolution: u32,
    ior: Vec3,
    bounce: bool,
) -> Mesh {
    let w = Water {
        height: 0.0,
        center: Vec2::ZERO,
        size: Vec2::splat(20.0),
        resolution,
        ior: Vec3::splat(IOR),
        surface,
        time: 0.0,
    };
    let grid = water::generate(&w, 0.0);
    let vertices = WaterVertex::from_grid(&grid);
    let indices = grid.indices.clone();
    let plane_at = |y: f32, mask: u32| InstanceDesc {
        mesh: Arc::new(plane()),
        transform: Affine3A::from_scale_rotation_translation(
            Vec3::new(80.0, 1.0, 80.0),
            glam::Quat::IDENTITY,
            Vec3::new(0.0, y, 0.0),
        ),
        mask,
    };
    let mut instances = vec![plane_at(FLOOR_Y, 2)];
    if bounce {
        instances.push(plane_at(0.0, 1));
    }
    let scene = CpuScene::new(instances);
    let params = RefractedMeshParams {
        light: LightDesc::from_light(&light),
        ior,
        mask: 2,
        shadow_culling: false,
        bounce: bounce.then_some(BounceParams { mask: 3 }),
    };
    let refracted = refracted_mesh_cpu(&scene, &vertices, &indices, &params);
    Mesh {
        light,
        vertices,
        indices,
        refracted,
    }
}

struct Uploaded {
    water: Buffer,
    indices: Buffer,
    positions: Buffer,
    records: Buffer,
    ratios: Buffer,
}

fn upload(ctx: &Context, m: &Mesh) -> Uploaded {
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS;
    let up = |bytes: &[u8], name: &str| {
        ctx.create_buffer_with_data(bytes, usage, MemoryLocation::GpuOnly, name)
            .unwrap()
    };
    Uploaded {
        water: up(bytemuck::cast_slice(&m.vertices), "test water vertices"),
        indices: up(bytemuck::cast_slice(&m.indices), "test water indices"),
        positions: up(
            bytemuck::cast_slice(&m.refracted.positions),
            "test refracted positions",
        ),
        records: up(
            bytemuck::cast_slice(&m.refracted.vertices),
            "test refracted records",
        ),
        ratios: up(bytemuck::cast_slice(&m.refracted.ratios), "test ratios"),
    }
}

/// Renders the beams; returns the radiance image (rgba per pixel) and the three counters
/// (tessellated triangles, beams drawn, beams drawn as boxes).
fn render(
    ctx: &Context,
    m: &Mesh,
    b: &Uploaded,
    settings: &BeamSettings,
    medium: &Medium,
) -> (Vec<[f32; 4]>, [u32; 3]) {
    render_occluded(ctx, m, b, settings, medium, None)
}

/// [`render`] with the eye rays ended by `occluders` (a position_depth buffer).
fn render_occluded(
    ctx: &Context,
    m: &Mesh,
    b: &Uploaded,
    settings: &BeamSettings,
    medium: &Medium,
    occluders: Option<&caustics_gpu::Buffer>,
) -> (Vec<[f32; 4]>, [u32; 3]) {
    render_with(ctx, m, b, settings, medium, occluders, None)
}

/// [`render_occluded`] with the one-bounce beams of `bounce` drawn too.
fn render_with(
    ctx: &Context,
    m: &Mesh,
    b: &Uploaded,
    settings: &BeamSettings,
    medium: &Medium,
    occluders: Option<&caustics_gpu::Buffer>,
    bounce: Option<&UploadedBounce>,
) -> (Vec<[f32; 4]>, [u32; 3]) {
    let mut pass = BeamPass::new(ctx, settings).unwrap();
    let inputs = beam_inputs(m, b, medium, occluders, bounce);
    ctx.submit_and_wait("beams test", |cmd| pass.record(cmd, &inputs).map(|_| ()))
        .unwrap()
        .unwrap();
    let out = pass.outputs();
    let image = ctx
        .read_back_image::<[f32; 4]>(out.radiance, Access::ShaderRead)
        .unwrap();
    let counters: Vec<u32> = ctx.read_back(out.counters).unwrap();
    (image, [counters[0], counters[1], counters[2]])
}

/// The pass's inputs for mesh `m` uploaded as `b`, seen from [`camera`].
fn beam_inputs<'a>(
    m: &Mesh,
    b: &'a Uploaded,
    medium: &'a Medium,
    occluders: Option<&'a caustics_gpu::Buffer>,
    bounce: Option<&'a UploadedBounce>,
) -> BeamInputs<'a> {
    BeamInputs {
        water: &b.water,
        indices: &b.indices,
        vertex_count: m.vertices.len() as u32,
        triangle_count: (m.indices.len() / 3) as u32,
        refracted_positions: &b.positions,
        refracted_vertices: &b.records,
        ratios: &b.ratios,
        channels: m.refracted.channels,
        light: m.light,
        medium,
        camera: camera(),
        occluders,
        bounce: bounce.map(|u| BounceBeams {
            positions: &u.positions,
            vertices: &u.records,
            ratios: &u.ratios,
            albedo: &u.albedo,
            albedo_count: 1,
        }),
    }
}

/// The eye ray of pixel (x, y): origin and unit direction.
fn pixel_ray(x: u32, y: u32) -> (DVec3, DVec3) {
    let cam = camera();
    let inv = cam.view_proj.inverse().as_dmat4();
    let ndc = |p: f64| (p + 0.5) / SIZE as f64 * 2.0 - 1.0;
    let far = inv.project_point3(DVec3::new(ndc(x as f64), ndc(y as f64), 1.0));
    let o = cam.position.as_dvec3();
    (o, (far - o).normalize())
}

/// The single-scattering integral along pixel (x, y)'s eye ray through the lit volume of
/// flat water: sigma_s p(theta) E T r exp(-sigma_t (l_light + s)) ds, r = cos(theta_i) /
/// cos(theta_t) the beam's perpendicular compression, by the midpoint rule on 40 000 steps.
fn reference(x: u32, y: u32, med: &Medium) -> DVec3 {
    reference_until(x, y, med, f64::INFINITY)
}

/// [`reference`] over the eye ray's first `t_max` metres.
fn reference_until(x: u32, y: u32, med: &Medium, t_max: f64) -> DVec3 {
    let (o, v) = pixel_ray(x, y);
    let FlatPath { d, t, r, .. } = flat_path();
    let phase = med.phase.eval((d.dot(-v)) as f32) as f64;
    let (ss, st) = (med.scattering.as_dvec3(), med.extinction().as_dvec3());
    let (steps, len) = (40_000, 60.0);
    let ds = len / steps as f64;
    let mut sum = DVec3::ZERO;
    for i in 0..steps {
        let s = (i as f64 + 0.5) * ds;
        let p = o + v * s;
        if s > t_max || p.y > 0.0 || p.y < FLOOR_Y as f64 {
            continue;
        }
        let back = p.y / d.y;
        let w = p - d * back;
        if w.x.abs() > 10.0 || w.z.abs() > 10.0 {
            continue;
        }
        let ext = (-st * (back + s)).exp();
        sum += ss * phase * E.as_dvec3() * t * r * ext * ds;
    }
    sum
}

const PIXELS: [(u32, u32); 5] = [(16, 16), (16, 10), (16, 22), (10, 16), (22, 16)];

/// The sun's light in flat water: its refracted direction `d`, the cosine of the refraction
/// angle, the Fresnel transmittance `t` and the beam's perpendicular compression `r =
/// cos(theta_i) / cos(theta_t)`.
struct FlatPath {
    d: DVec3,
    cos_t: f64,
    t: f64,
    r: f64,
}

fn flat_path() -> FlatPath {
    let cos_i = -sun().as_dvec3().y;
    let sin_t = (1.0 - cos_i * cos_i).sqrt() / IOR as f64;
    let cos_t = (1.0 - sin_t * sin_t).sqrt();
    FlatPath {
        d: DVec3::new(sin_t, -cos_t, 0.0),
        cos_t,
        t: 1.0 - fresnel_dielectric(cos_i as f32, 1.0, IOR) as f64,
        r: cos_i / cos_t,
    }
}

/// The largest relative error over PIXELS and channels.
fn worst(image: &[[f32; 4]], med: &Medium) -> f64 {
    worst_against("", |i| image[i], |x, y| reference(x, y, med))
}

/// The largest relative error over PIXELS and channels of `got` (by pixel index) against
/// `want` (by pixel), each logged after `label`.
fn worst_against(
    label: &str,
    got: impl Fn(usize) -> [f32; 4],
    want: impl Fn(u32, u32) -> DVec3,
) -> f64 {
    let mut worst = 0.0f64;
    for (x, y) in PIXELS {
        let got = got((x + SIZE * y) as usize);
        let want = want(x, y);
        for c in 0..3 {
            let rel = (got[c] as f64 - want[c]).abs() / want[c];
            eprintln!(
                "{label}pixel ({x}, {y}) channel {c}: gpu {} reference {} rel {rel:.4}",
                got[c], want[c]
            );
            worst = worst.max(rel);
        }
    }
    worst
}

#[test]
fn flat_water_in_scattering_matches_the_single_scattering_integral_and_ablations_fail() {
    let ctx = validated_context();
    let m = mesh(SurfaceKind::Flat);
    let b = upload(&ctx, &m);
    let settings = BeamSettings::new(SIZE, SIZE);
    let hg = medium(0.8);
    let (image, _) = render(&ctx, &m, &b, &settings, &hg);
    let err = worst(&image, &hg);
    assert!(err < BOUND, "in-scattering off by {err} (bound {BOUND})");

    let ignore = BeamSettings {
        ignore_compression: true,
        ..settings
    };
    let (image, _) = render(&ctx, &m, &b, &ignore, &hg);
    let err = worst(&image, &hg);
    assert!(
        err > 3.0 * BOUND,
        "ignoring the compression ratio went unnoticed ({err})"
    );

    let (image, _) = render(&ctx, &m, &b, &settings, &medium(0.0));
    let err = worst(&image, &hg);
    assert!(
        err > 3.0 * BOUND,
        "an isotropic phase function went unnoticed ({err})"
    );

    let back = BeamSettings {
        blend_back_faces: true,
        ..settings
    };
    let (image, _) = render(&ctx, &m, &b, &back, &hg);
    let err = worst(&image, &hg);
    assert!(
        err > 3.0 * BOUND,
        "blending back faces went unnoticed ({err})"
    );
    drop(b);
    assert_clean(ctx);
}

/// Triangles a triangle patch of integer level n (all levels equal, equal spacing) is cut
/// into: concentric rings of 3n + 3(n - 2) triangles down to a point (n = 2: 6) or a single
/// triangle (n = 1).
fn tessellated_triangles(n: u32) -> u32 {
    match n {
        0 => 0,
        1 => 1,
        2 => 6,
        n => 6 * n - 6 + tessellated_triangles(n - 2),
    }
}

#[test]
fn tessellation_follows_the_policy() {
    let ctx = validated_context();
    let m = mesh(SurfaceKind::Flat);
    let b = upload(&ctx, &m);
    for (max, reference) in [(16, 1.0), (16, 0.2), (16, 0.05), (3, 0.05), (64, 0.002)] {
        let policy = TessellationPolicy::new(max).with_reference_ratio(reference);
        let settings = BeamSettings {
            policy,
            ..BeamSettings::new(SIZE, SIZE)
        };
        let (_, counters) = render(&ctx, &m, &b, &settings, &medium(0.8));
        let want: u32 = m
            .refracted
            .ratios
            .iter()
            .map(|&r| tessellated_triangles(policy.factor(r)))
            .sum();
        assert_eq!(counters[0], want, "max {max}, reference ratio {reference}");
        // Every tessellated triangle gets a hull, except (at level 20, lavapipe) about 0.1 %
        // that are degenerate in f32 (zero light-perpendicular area) and carry no flux.
        assert!(counters[1] <= counters[0]);
        if max <= 16 {
            assert_eq!(counters[1], want, "max {max}, reference ratio {reference}");
        } else {
            assert!(counters[1] as f64 >= 0.99 * want as f64, "{counters:?}");
        }
        // Flat water under the sun: every beam is a prism, drawn as its hull.
        assert_eq!(counters[2], 0, "max {max}, reference ratio {reference}");
    }
    // A threshold above every ratio culls everything.
    let settings = BeamSettings {
        threshold: 10.0,
        ..BeamSettings::new(SIZE, SIZE)
    };
    let (image, counters) = render(&ctx, &m, &b, &settings, &medium(0.8));
    assert_eq!(counters, [0, 0, 0]);
    assert!(image.iter().all(|p| p[0] == 0.0));
    drop(b);
    assert_clean(ctx);
}

/// Flux through the floor summed over beams, E * T * r * a(refracted triangle), equals the
/// flux entering the water, E * T * a_perp(water triangle), summed (within 1 %), for flat
/// water (where it is also E * T * A * cos(theta_i)) and for a focusing wavy surface.
#[test]
fn beam_flux_is_conserved() {
    for surface in [SurfaceKind::Flat, wavy()] {
        let m = mesh(surface);
        let (mut through_floor, mut entering) = (0.0f64, 0.0f64);
        for (t, tri) in m.indices.chunks(3).enumerate() {
            let w = [0, 1, 2].map(|k| m.vertices[tri[k] as usize].position());
            let h =
                [0, 1, 2].map(|k| Vec4::from(m.refracted.positions[tri[k] as usize]).truncate());
            let tr = tri
                .iter()
                .map(|&i| m.refracted.vertices[i as usize].transmittance as f64)
                .sum::<f64>()
                / 3.0;
            through_floor += tr * m.refracted.ratios[t] as f64 * triangle_area(h) as f64;
            entering += tr * projected_area(w, sun()) as f64;
        }
        let rel = (through_floor - entering).abs() / entering;
        assert!(rel < 0.01, "flux through the floor off by {rel}");
    }
    let m = mesh(SurfaceKind::Flat);
    let t = 1.0 - fresnel_dielectric(-sun().y, 1.0, IOR) as f64;
    let expect = t * 400.0 * (-sun().y) as f64;
    let mut got = 0.0;
    for (k, tri) in m.indices.chunks(3).enumerate() {
        let h = [0, 1, 2].map(|k| Vec4::from(m.refracted.positions[tri[k] as usize]).truncate());
        got += t * m.refracted.ratios[k] as f64 * triangle_area(h) as f64;
    }
    assert!((got - expect).abs() / expect < 0.01, "{got} vs {expect}");
}

fn wavy() -> SurfaceKind {
    SurfaceKind::Waves(vec![caustics_core::scene::Wave {
        amplitude: 0.2,
        wavelength: 5.0,
        direction_deg: 15.0,
        phase: 0.0,
        steepness: 0.0,
    }])
}

const SPOT_Y: f64 = 6.0;
const SPOT_I: Vec3 = Vec3::new(40.0, 30.0, 20.0);

fn spot(cone_angle_deg: f32) -> Light {
    Light::Spot {
        position: Vec3::new(0.0, SPOT_Y as f32, 0.0),
        direction: -Vec3::Y,
        cone_angle_deg,
        intensity: SPOT_I,
    }
}

/// The single-scattering integral along pixel (x, y)'s eye ray under the spot, through flat
/// water, by the midpoint rule on 40 000 steps. At a point P at depth D and horizontal
/// distance rho from the spot's axis, the light arrived through the water point at
/// `h tan(theta_i)` from the axis, with theta_i solving `rho = h tan(theta_i) + D tan(theta_t)`
/// (bisection). The spot's flux `I T sin(theta_i) dtheta_i dphi` crosses the horizontal area
/// `rho drho dphi`, i.e. `cos(theta_t)` times that perpendicular to the ray, so
/// `E_perp = I T sin(theta_i) / (rho cos(theta_t) drho/dtheta_i)` with
/// `drho/dtheta_i = h / cos^2(theta_i) + D cos(theta_i) / (n cos^3(theta_t))`; the light's path
/// in the water is `D / cos(theta_t)`. The whole water square lies inside the cone, so its
/// edges bound the lit volume.
/// The flat-water path of the spot's light to a point at `depth` under the water and `rho`
/// from the spot's axis: (theta_i, theta_t, drho/dtheta_i), theta_i by bisection on
/// `rho = h tan(theta_i) + D tan(theta_t)`.
fn spot_path(rho: f64, depth: f64) -> (f64, f64, f64) {
    let n = IOR as f64;
    let rho_of = |ti: f64| SPOT_Y * ti.tan() + depth * ((ti.sin() / n).asin()).tan();
    let (mut lo, mut hi) = (0.0f64, 1.55f64);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if rho_of(mid) < rho {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let ti = 0.5 * (lo + hi);
    let tt = (ti.sin() / n).asin();
    let drho = SPOT_Y / ti.cos().powi(2) + depth * ti.cos() / (n * tt.cos().powi(3));
    (ti, tt, drho)
}

fn spot_reference(x: u32, y: u32, med: &Medium) -> DVec3 {
    let (o, v) = pixel_ray(x, y);
    let (ss, st) = (med.scattering.as_dvec3(), med.extinction().as_dvec3());
    let (steps, len) = (40_000, 60.0);
    let ds = len / steps as f64;
    let mut sum = DVec3::ZERO;
    for i in 0..steps {
        let s = (i as f64 + 0.5) * ds;
        let p = o + v * s;
        if p.y > 0.0 || p.y < FLOOR_Y as f64 {
            continue;
        }
        let depth = -p.y;
        let rho = (p.x * p.x + p.z * p.z).sqrt();
        let (ti, tt, drho) = spot_path(rho, depth);
        let radial = if rho > 0.0 {
            DVec3::new(p.x / rho, 0.0, p.z / rho)
        } else {
            DVec3::X
        };
        let w = radial * (SPOT_Y * ti.tan());
        if w.x.abs() > 10.0 || w.z.abs() > 10.0 {
            continue;
        }
        let geometry = if rho > 1e-9 {
            ti.sin() / (rho * drho)
        } else {
            1.0 / (drho * drho)
        } / tt.cos();
        let t = 1.0 - fresnel_dielectric(ti.cos() as f32, 1.0, IOR) as f64;
        let d = radial * tt.sin() - DVec3::Y * tt.cos();
        let phase = med.phase.eval((d.dot(-v)) as f32) as f64;
        let ext = (-st * (depth / tt.cos() + s)).exp();
        sum += ss * phase * SPOT_I.as_dvec3() * t * geometry * ext * ds;
    }
    sum
}

/// Beams under a spot light against the point source's single-scattering integral: the beam
/// irradiance `I / r^2` per triangle, its light-perpendicular area toward the spot and step 1's
/// rays from the spot's position (caustics_core::beam's compression ratio for a spot) must
/// reproduce it. The sun's model for the same beams (one direction, E = I / h^2 everywhere)
/// fails the bound, and a narrow cone culls the beams outside it.
#[test]
fn spot_in_scattering_matches_the_point_source_integral() {
    let ctx = validated_context();
    let hg = medium(0.8);
    // Every water triangle inside the 75-degree cone (the square's corners are 67 degrees
    // off the axis); 128^2 vertices, cells of 0.16 m, so that no pixel's eye ray runs along
    // a row of shared faces.
    let m = lit_mesh(SurfaceKind::Flat, spot(75.0), 128);
    let b = upload(&ctx, &m);
    let settings = BeamSettings::new(SIZE, SIZE);
    let (image, counters) = render(&ctx, &m, &b, &settings, &hg);
    let mut worst = 0.0f64;
    for (x, y) in PIXELS {
        let got = image[(x + SIZE * y) as usize];
        let want = spot_reference(x, y, &hg);
        for c in 0..3 {
            let rel = (got[c] as f64 - want[c]).abs() / want[c];
            eprintln!(
                "spot pixel ({x}, {y}) channel {c}: gpu {} reference {} rel {rel:.4}",
                got[c], want[c]
            );
            worst = worst.max(rel);
        }
    }
    // The beam irradiance model agrees with the point source to 1e-3 (the test below); the
    // midpoint rule over chords of a few cm adds far less. Under a point light the refracted
    // rays of a diagonal edge's two corners are not coplanar (their back-extensions cross the
    // axis at different heights), so the side quads twist by about 1.5 % of their width
    // whatever the cell size: clipped against the convex split's triangles, both beams sharing
    // a quad bulged into each other and this test measured 2.3-3.7 % too much light; clipped
    // against the quad's shared plane (beam.frag) it measures 0.03 %. SPOT_BOUND is 1 %.
    assert!(
        worst < SPOT_BOUND,
        "spot in-scattering off by {worst} (bound {SPOT_BOUND})"
    );

    // The same beams lit by the sun's model: straight down with the spot's on-axis E.
    let as_sun = Mesh {
        light: Light::Directional {
            direction: -Vec3::Y,
            irradiance: SPOT_I / (SPOT_Y * SPOT_Y) as f32,
        },
        ..lit_mesh(SurfaceKind::Flat, spot(75.0), 128)
    };
    let (image_sun, _) = render(&ctx, &as_sun, &b, &settings, &hg);
    let sun_err = PIXELS
        .iter()
        .map(|&(x, y)| {
            let got = image_sun[(x + SIZE * y) as usize][0] as f64;
            let want = spot_reference(x, y, &hg).x;
            (got - want).abs() / want
        })
        .fold(0.0, f64::max);
    eprintln!("the sun's model for the spot's beams: off by {sun_err:.4}");
    assert!(
        sun_err > 3.0 * SPOT_BOUND,
        "the sun's model went unnoticed ({sun_err})"
    );

    // A 10-degree cone lights only the triangles within 1.06 m of the axis.
    let narrow = lit_mesh(SurfaceKind::Flat, spot(10.0), 128);
    let nb = upload(&ctx, &narrow);
    let (image_narrow, counters_narrow) = render(&ctx, &narrow, &nb, &settings, &hg);
    eprintln!("hulls: 75-degree cone {counters:?}, 10-degree cone {counters_narrow:?}");
    assert_eq!(
        counters[1], counters[0],
        "every triangle is inside the wide cone"
    );
    assert!(
        counters_narrow[1] * 20 < counters[1],
        "the narrow cone culls the triangles outside it"
    );
    let (x, y) = (16, 16);
    let wide = image[(x + SIZE * y) as usize][0];
    let thin = image_narrow[(x + SIZE * y) as usize][0];
    assert!(thin > 0.0 && thin < 0.5 * wide, "{thin} vs {wide}");
    drop((b, nb));
    assert_clean(ctx);
}

/// The spot beam model of `beam.geom` and `beam.frag` on the CPU, per water triangle:
/// `E_beam = (I / r^2) * projected_area(water, l) / section` (caustics_core::beam's
/// light-perpendicular area toward the spot, at the triangle's centroid, over the beam's
/// cross-section perpendicular to its mean ray at 2 m depth) against the point source's
/// `E_perp` of `spot_reference` at the section's centroid, for every triangle within 8 m of
/// the axis: within 1e-3 (the centroid rule's (cell / r)^2 term, 7e-4 at 0.16 m and 6 m).
#[test]
fn spot_beam_irradiance_model_matches_the_point_source() {
    let m = lit_mesh(SurfaceKind::Flat, spot(75.0), 128);
    let (mut worst, mut count) = (0.0f64, 0);
    for tri in m.indices.chunks(3) {
        let w = [0, 1, 2].map(|k| m.vertices[tri[k] as usize].position());
        let h = [0, 1, 2].map(|k| Vec4::from(m.refracted.positions[tri[k] as usize]).truncate());
        let c = (w[0] + w[1] + w[2]) / 3.0;
        let l = c - Vec3::new(0.0, SPOT_Y as f32, 0.0);
        if Vec2::new(c.x, c.z).length() > 8.0 {
            continue;
        }
        let depth = 2.0f32;
        let u = depth / -FLOOR_Y;
        let s = [0, 1, 2].map(|k| w[k].lerp(h[k], u));
        let d = ((h[0] - w[0]) + (h[1] - w[1]) + (h[2] - w[2])).normalize();
        let section = 0.5 * (s[1] - s[0]).cross(s[2] - s[0]).dot(d).abs();
        let model = (projected_area(w, l.normalize()) / l.length_squared() / section) as f64;
        let p = (s[0] + s[1] + s[2]) / 3.0;
        let rho = (p.x as f64).hypot(p.z as f64);
        let (ti, tt, drho) = spot_path(rho, depth as f64);
        let exact = ti.sin() / (rho * drho) / tt.cos();
        worst = worst.max((model / exact - 1.0).abs());
        count += 1;
    }
    eprintln!("spot beam irradiance model: worst relative error {worst:.2e} over {count} beams");
    assert!(count > 10_000);
    assert!(worst < 1e-3, "the beam model is off by {worst}");
}

/// (e) Dispersion: step 1's three refracted meshes (IORs 1.30, 1.336 and 1.40 under the
/// focusing wavy surface) drawn as one pass of three channel draws. Each channel of the
/// image must equal, bit for bit, that channel of the pass drawn from its channel's mesh
/// alone (the other draws add exact zeros to it), and the channels must differ (each
/// channel's beams are shaped by its own IOR; the medium and light are grey).
#[test]
fn dispersion_draws_each_channel_from_its_own_mesh() {
    dispersion_draws_each_channel_alone(false);
}

/// [`dispersion_draws_each_channel_from_its_own_mesh`] with the one-bounce beams drawn too,
/// each channel's from its own one-bounce mesh (their addresses offset as the refracted
/// ones').
#[test]
fn dispersion_draws_each_channels_bounce_beams_from_its_own_mesh() {
    dispersion_draws_each_channel_alone(true);
}

fn dispersion_draws_each_channel_alone(bounce: bool) {
    let ctx = validated_context();
    let light = Light::Directional {
        direction: sun(),
        irradiance: Vec3::ONE,
    };
    let grey = Medium {
        scattering: Vec3::splat(0.08),
        absorption: Vec3::splat(0.07),
        phase: PhaseFunction::HenyeyGreenstein { g: 0.8 },
    };
    let settings = BeamSettings::new(SIZE, SIZE);
    let dispersed = lit_mesh_traced(wavy(), light, 17, Vec3::new(1.30, 1.336, 1.40), bounce);
    assert_eq!(dispersed.refracted.channels, 3);
    let draw = |m: &Mesh| {
        let b = m
            .refracted
            .bounce
            .as_ref()
            .map(|r| upload_bounce(&ctx, r, FLOOR_ALBEDO));
        render_with(
            &ctx,
            m,
            &upload(&ctx, m),
            &settings,
            &grey,
            None,
            b.as_ref(),
        )
    };
    let (image, counters) = draw(&dispersed);
    if let Some(b) = &dispersed.refracted.bounce {
        let hits = b.vertices.iter().filter(|v| v.is_hit()).count();
        assert!(
            hits * 2 > b.vertices.len(),
            "only {hits} of {} one-bounce rays hit the water",
            b.vertices.len()
        );
    }
    let mut summed = [0u32; 3];
    for c in 0..3 {
        let alone = Mesh {
            light,
            vertices: dispersed.vertices.clone(),
            indices: dispersed.indices.clone(),
            refracted: dispersed.refracted.channel(c),
        };
        let (want, n) = draw(&alone);
        for (p, (got, want)) in image.iter().zip(&want).enumerate() {
            assert_eq!(
                got[c as usize].to_bits(),
                want[c as usize].to_bits(),
                "pixel {p} channel {c}: {} drawn with the other channels, {} alone",
                got[c as usize],
                want[c as usize]
            );
        }
        summed = [summed[0] + n[0], summed[1] + n[1], summed[2] + n[2]];
    }
    assert_eq!(
        counters, summed,
        "the counters add up over the channels' draws"
    );
    let lit = image.iter().filter(|p| p[1] > 0.0).count();
    let coloured = image
        .iter()
        .filter(|p| p[1] > 0.0 && (p[0] - p[2]).abs() > 1e-3 * p[1])
        .count();
    eprintln!("{lit} lit pixels, {coloured} with red and blue 0.1 % apart");
    assert!(
        lit > 0 && coloured * 4 > lit,
        "the channels' beams hardly differ: {coloured} of {lit} lit pixels coloured"
    );
    assert_clean(ctx);
}

/// A cylindrical lens: one sine wave of 0.3 m amplitude and 3 m wavelength, its crests 15
/// degrees off the z axis. Each crest focuses the sun's light to a line above the floor, so
/// that the beams under it fold there (their rays cross).
fn lens() -> SurfaceKind {
    SurfaceKind::Waves(vec![caustics_core::scene::Wave {
        amplitude: 0.3,
        wavelength: 3.0,
        direction_deg: 15.0,
        phase: 0.0,
        steepness: 0.0,
    }])
}

/// One coarse beam of the model `beam.geom` and `beam.frag` implement, on the CPU in f64:
/// caps at 0.1 % and 99.9 % of each water->hit segment, E_beam = E T min(a_perp,light /
/// a_perp,d(u), MAX_COMPRESSION) with u the fraction along the rays' mean direction d, the
/// light's path (0.001 / 0.998 + u) times the rays' mean length between the caps.
struct ModelBeam {
    a: [DVec3; 3],
    b: [DVec3; 3],
    d: DVec3,
    ca: DVec3,
    along: f64,
    mean_length: f64,
    water_area: f64,
    et: DVec3,
    /// The caps' planes' normals, away from the beam.
    n_top: DVec3,
    n_bottom: DVec3,
    lo: DVec3,
    hi: DVec3,
}

impl ModelBeam {
    fn of(m: &Mesh, tri: &[u32]) -> Option<Self> {
        let Light::Directional {
            direction,
            irradiance,
        } = m.light
        else {
            unreachable!("the lens is lit by the sun")
        };
        let mut a = [DVec3::ZERO; 3];
        let mut b = [DVec3::ZERO; 3];
        let mut w = [DVec3::ZERO; 3];
        let mut t = 0.0;
        for k in 0..3 {
            let i = tri[k] as usize;
            let hit = Vec4::from(m.refracted.positions[i]);
            if hit.w < 0.5 {
                return None;
            }
            w[k] = m.vertices[i].position().as_dvec3();
            let seg = hit.truncate().as_dvec3() - w[k];
            a[k] = w[k] + 0.001 * seg;
            b[k] = w[k] + 0.999 * seg;
            t += m.refracted.vertices[i].transmittance as f64 / 3.0;
        }
        let water_area = 0.5
            * (w[1] - w[0])
                .cross(w[2] - w[0])
                .dot(direction.as_dvec3())
                .abs();
        let d = ((b[0] - a[0]) + (b[1] - a[1]) + (b[2] - a[2])).normalize();
        let ca = (a[0] + a[1] + a[2]) / 3.0;
        let cb = (b[0] + b[1] + b[2]) / 3.0;
        let mut n_top = (a[1] - a[0]).cross(a[2] - a[0]);
        if n_top.dot(cb - ca) > 0.0 {
            n_top = -n_top;
        }
        let mut n_bottom = (b[1] - b[0]).cross(b[2] - b[0]);
        if n_bottom.dot(ca - cb) > 0.0 {
            n_bottom = -n_bottom;
        }
        let corners = a.iter().chain(&b);
        Some(Self {
            a,
            b,
            d,
            ca,
            along: (cb - ca).dot(d),
            mean_length: (0..3).map(|k| (b[k] - a[k]).length()).sum::<f64>() / 3.0,
            water_area,
            et: irradiance.as_dvec3() * t,
            n_top,
            n_bottom,
            lo: corners.clone().fold(DVec3::INFINITY, |l, &c| l.min(c)),
            hi: corners.fold(DVec3::NEG_INFINITY, |h, &c| h.max(c)),
        })
    }

    /// Whether x lies in the beam: between the caps' planes and inside the triangle where
    /// the three rays cross the plane through x normal to d (either way round, so a beam
    /// past its focus, whose triangle has turned over, is one volume without pieces).
    fn contains(&self, x: DVec3) -> bool {
        if self.n_top.dot(x - self.a[0]) > 0.0 || self.n_bottom.dot(x - self.b[0]) > 0.0 {
            return false;
        }
        let p = [0, 1, 2].map(|k| {
            let e = self.b[k] - self.a[k];
            self.a[k] + e * (self.d.dot(x - self.a[k]) / self.d.dot(e))
        });
        let s = [0, 1, 2].map(|k| self.d.dot((p[(k + 1) % 3] - x).cross(p[(k + 2) % 3] - x)));
        s.iter().all(|&s| s >= 0.0) || s.iter().all(|&s| s <= 0.0)
    }

    /// The in-scattered radiance per unit length at x = eye + v t.
    fn integrand(&self, x: DVec3, t: f64, v: DVec3, med: &Medium) -> DVec3 {
        let u = (self.d.dot(x - self.ca) / self.along).clamp(0.0, 1.0);
        let s = [0, 1, 2].map(|k| self.a[k].lerp(self.b[k], u));
        let section = 0.5 * (s[1] - s[0]).cross(s[2] - s[0]).dot(self.d).abs();
        let cap = caustics_raster::beam_gather::MAX_COMPRESSION as f64;
        let ratio = if section * cap > self.water_area {
            self.water_area / section
        } else {
            cap
        };
        let l_light = (0.001 / 0.998 + u) * self.mean_length;
        let (ss, st) = (med.scattering.as_dvec3(), med.extinction().as_dvec3());
        let phase = med.phase.eval(self.d.dot(-v) as f32) as f64;
        ss * phase * self.et * ratio * (-st * (l_light + t)).exp()
    }
}

/// The single-scattering integral of the beam model along pixel (x, y)'s eye ray: every beam
/// whose corners' box the ray crosses, by the midpoint rule on steps of at most 1 mm
/// (membership tested per step, so each beam edge crossed errs by at most half a step over
/// chords of tens of centimetres).
fn model_reference(beams: &[ModelBeam], x: u32, y: u32, med: &Medium) -> DVec3 {
    let (o, v) = pixel_ray(x, y);
    let mut sum = DVec3::ZERO;
    for beam in beams {
        let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
        for k in 0..3 {
            let (a, b) = ((beam.lo[k] - o[k]) / v[k], (beam.hi[k] - o[k]) / v[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
        if t1 <= t0 {
            continue;
        }
        let steps = ((t1 - t0) / 1e-3).ceil().max(1.0);
        let h = (t1 - t0) / steps;
        for i in 0..steps as u32 {
            let t = t0 + (i as f64 + 0.5) * h;
            let p = o + v * t;
            if beam.contains(p) {
                sum += beam.integrand(p, t, v, med) * h;
            }
        }
    }
    sum
}

/// Relative agreement required of the focusing beams with their model's quadrature, per
/// pixel. The GPU evaluates the same model (the chord through the swept volume, exactly, by
/// the roots of its edge tests) with the midpoint rule on at most `MAX_CHORD_STEPS` steps
/// per interval and in f32; the quadrature's 1 mm steps err by less than 0.1 % over
/// chords of tens of centimetres. Measured 0.19 % (0.23 % with the default tessellation,
/// whose sub-beams have their own directions); 1 % leaves room for other drivers' rounding.
const FOLD_BOUND: f64 = 0.01;

/// Beams that fold: under the lens's crests the refracted rays cross above the floor, so a
/// third of the beams' cross-sections turn over on the way down (`BeamSections::folds`). The
/// pass must add the single-scattering integral of the beam model (`ModelBeam`: the volume
/// swept by the cross-section, whichever way round, the compression ratio capped at
/// `MAX_COMPRESSION`) within FOLD_BOUND per pixel, for the coarse beams and the tessellated
/// ones; the eye ray clipped by the planes of the folded hulls (`folded_hulls`, the pass
/// before) loses the light past the foci and must fail it. Every folding beam's hull is
/// not convex, so it is drawn as a box.
#[test]
fn focusing_beams_keep_the_light_past_their_foci() {
    let ctx = validated_context();
    let hg = medium(0.8);
    let light = Light::Directional {
        direction: sun(),
        irradiance: E,
    };
    let m = lit_mesh(lens(), light, 97);
    let b = upload(&ctx, &m);
    let beams: Vec<ModelBeam> = m
        .indices
        .chunks(3)
        .filter_map(|tri| ModelBeam::of(&m, tri))
        .collect();
    let folding = beams
        .iter()
        .filter(|beam| {
            let (a, b) = (beam.a.map(|v| v.as_vec3()), beam.b.map(|v| v.as_vec3()));
            !caustics_core::beam::BeamSections::of(a, b)
                .folds()
                .is_empty()
        })
        .count();
    eprintln!("{} beams, {folding} of them fold", beams.len());
    assert!(folding > beams.len() / 4, "too few beams fold to test them");

    // The coarse beams, as the model has them.
    let settings = BeamSettings {
        policy: TessellationPolicy::new(1),
        ..BeamSettings::new(SIZE, SIZE)
    };
    let (image, counters) = render(&ctx, &m, &b, &settings, &hg);
    let folded = BeamSettings {
        folded_hulls: true,
        ..settings
    };
    let (image_folded, counters_folded) = render(&ctx, &m, &b, &folded, &hg);
    let (image_tessellated, counters_tessellated) =
        render(&ctx, &m, &b, &BeamSettings::new(SIZE, SIZE), &hg);
    eprintln!(
        "counters: coarse {counters:?}, folded hulls {counters_folded:?}, tessellated \
         {counters_tessellated:?}"
    );
    assert_eq!(counters[1] as usize, beams.len());
    assert!(
        (counters[2] as f64 - folding as f64).abs() <= 0.01 * folding as f64,
        "{} beams drawn as boxes, {folding} fold",
        counters[2]
    );
    assert_eq!(counters_folded[2], 0);

    let (mut worst, mut worst_folded, mut worst_tessellated) = (0.0f64, 0.0f64, 0.0f64);
    let (mut sum, mut sum_gpu, mut sum_folded, mut sum_tessellated) = (0.0, 0.0, 0.0, 0.0);
    for y in (1..SIZE).step_by(3) {
        for x in (1..SIZE).step_by(3) {
            let want = model_reference(&beams, x, y, &hg).x;
            let at = |img: &[[f32; 4]]| img[(x + SIZE * y) as usize][0] as f64;
            let (got, got_folded, got_tessellated) =
                (at(&image), at(&image_folded), at(&image_tessellated));
            assert!(want > 0.0, "pixel ({x}, {y}) sees no beam");
            let rel = |g: f64| (g - want).abs() / want;
            worst = worst.max(rel(got));
            worst_folded = worst_folded.max(rel(got_folded));
            worst_tessellated = worst_tessellated.max(rel(got_tessellated));
            sum += want;
            sum_gpu += got;
            sum_folded += got_folded;
            sum_tessellated += got_tessellated;
        }
    }
    eprintln!(
        "worst relative error per pixel: {worst:.4}, tessellated {worst_tessellated:.4}, \
         folded hulls {worst_folded:.4}; sum over the model's: {:.4}, tessellated {:.4}, \
         folded hulls {:.4}",
        sum_gpu / sum,
        sum_tessellated / sum,
        sum_folded / sum
    );
    assert!(
        worst < FOLD_BOUND,
        "focusing beams off by {worst} (bound {FOLD_BOUND})"
    );
    assert!(
        worst_tessellated < FOLD_BOUND,
        "tessellated focusing beams off by {worst_tessellated} (bound {FOLD_BOUND})"
    );
    assert!(
        worst_folded > 3.0 * FOLD_BOUND,
        "the folded hulls went unnoticed ({worst_folded})"
    );
    drop(b);
    assert_clean(ctx);
}

/// The hulls end each eye ray at the surface its pixel sees (`BeamInputs::occluders`): with
/// a surface 12 m along every eye ray (the rays enter the lit volume about 7 m out, and the
/// first 12 m hold about 55 % of their light), the pixels match the single-scattering
/// integral over those 12 m within BOUND, and differ from the unoccluded ones by far more.
#[test]
fn occluders_end_the_eye_rays() {
    const T_MAX: f64 = 12.0;
    let ctx = validated_context();
    let m = mesh(SurfaceKind::Flat);
    let b = upload(&ctx, &m);
    let settings = BeamSettings::new(SIZE, SIZE);
    let hg = medium(0.8);
    let cam = camera();
    let forward = (cam.view_proj.row(3).truncate()).normalize();
    let surfaces: Vec<Vec4> = (0..SIZE * SIZE)
        .map(|k| {
            let (o, v) = pixel_ray(k % SIZE, k / SIZE);
            let p = (o + v * T_MAX).as_vec3();
            p.extend((p - cam.position).dot(forward))
        })
        .collect();
    let occluders = ctx
        .create_buffer_with_data(
            &surfaces,
            vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS,
            MemoryLocation::GpuOnly,
            "test occluders",
        )
        .unwrap();
    let (open, _) = render(&ctx, &m, &b, &settings, &hg);
    let (occluded, _) = render_occluded(&ctx, &m, &b, &settings, &hg, Some(&occluders));
    let mut worst = 0.0f64;
    let mut least_cut = f64::INFINITY;
    for (x, y) in PIXELS {
        let k = (x + SIZE * y) as usize;
        let want = reference_until(x, y, &hg, T_MAX);
        let full = reference(x, y, &hg);
        assert!(
            want.min_element() > 0.0,
            "pixel ({x}, {y}) sees no light before the occluder: the test would say nothing"
        );
        for c in 0..3 {
            let rel = (occluded[k][c] as f64 - want[c]).abs() / want[c];
            eprintln!(
                "pixel ({x}, {y}) channel {c}: occluded {} reference {} (unoccluded {} / {})",
                occluded[k][c], want[c], open[k][c], full[c]
            );
            worst = worst.max(rel);
            least_cut = least_cut.min(open[k][c] as f64 / occluded[k][c] as f64 - 1.0);
        }
    }
    assert!(
        worst < BOUND,
        "occluded in-scattering off by {worst} (bound {BOUND})"
    );
    assert!(
        least_cut > 3.0 * BOUND,
        "the occluders cut only {least_cut} of the light: the test would miss a pass ignoring them"
    );
    drop((b, occluders));
    assert_clean(ctx);
}

/// Albedo of the floor (instance 0) for the one-bounce beams.
const FLOOR_ALBEDO: Vec3 = Vec3::new(0.5, 0.7, 0.9);

/// The one-bounce rays of flat water's refracted mesh, written out here rather than traced:
/// each refracted hit on the floor mirrors its ray about the floor's normal (+y) and the
/// mirrored ray rises to the water at y = 0. The beams it makes are parallel, so every
/// ratio is 1.
struct UploadedBounce {
    positions: Buffer,
    records: Buffer,
    ratios: Buffer,
    albedo: Buffer,
}

fn flat_bounce(ctx: &Context, m: &Mesh, albedo: Vec3) -> UploadedBounce {
    let mut positions = Vec::new();
    let mut records = Vec::new();
    for (p, r) in m.refracted.positions.iter().zip(&m.refracted.vertices) {
        let d = Vec3::from(r.direction);
        let mirrored = Vec3::new(d.x, -d.y, d.z);
        let distance = -FLOOR_Y / mirrored.y;
        let hit = Vec4::from(*p).truncate() + mirrored * distance;
        assert!(r.is_hit());
        positions.push(hit.extend(1.0).to_array());
        records.push(RefractedVertex {
            direction: mirrored.to_array(),
            distance,
            instance: 1,
            primitive: 0,
            status: Status::Hit as u32,
            transmittance: r.transmittance,
        });
    }
    let ratios = vec![1.0f32; m.refracted.ratios.len()];
    upload_bounce(
        ctx,
        &BounceResult {
            positions,
            vertices: records,
            ratios,
        },
        albedo,
    )
}

/// Step 1's one-bounce outputs on the device, with a one-instance albedo table.
fn upload_bounce(ctx: &Context, r: &BounceResult, albedo: Vec3) -> UploadedBounce {
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER | vk::BufferUsageFlags::SHADER_DEVICE_ADDRESS;
    let up = |bytes: &[u8], name: &str| {
        ctx.create_buffer_with_data(bytes, usage, MemoryLocation::GpuOnly, name)
            .unwrap()
    };
    let (positions, records, ratios) = (&r.positions, &r.vertices, &r.ratios);
    UploadedBounce {
        positions: up(bytemuck::cast_slice(positions), "test bounce positions"),
        records: up(bytemuck::cast_slice(records), "test bounce records"),
        ratios: up(bytemuck::cast_slice(ratios), "test bounce ratios"),
        albedo: up(bytemuck::cast_slice(&[albedo.extend(0.0)]), "test albedo"),
    }
}

/// The single-scattering integral of the light the floor mirrors back up, along pixel (x,
/// y)'s eye ray: at a point P between the floor and the water the light rose along d' (the
/// refracted direction d mirrored about +y) from the floor point F, which the water point W
/// lit along d; it is sigma_s p(d' . -v) E T r albedo exp(-sigma_t (|W F| + |F P| + s)) ds
/// (the mirror keeps the beam's cross-section, so its compression is the refracted beam's r).
fn bounce_reference(x: u32, y: u32, med: &Medium, albedo: Vec3) -> DVec3 {
    let (o, v) = pixel_ray(x, y);
    let FlatPath { d, cos_t, t, r } = flat_path();
    let up = DVec3::new(d.x, -d.y, d.z);
    let phase = med.phase.eval((up.dot(-v)) as f32) as f64;
    let (ss, st) = (med.scattering.as_dvec3(), med.extinction().as_dvec3());
    let floor = FLOOR_Y as f64;
    let down = -floor / cos_t;
    let (steps, len) = (40_000, 60.0);
    let ds = len / steps as f64;
    let mut sum = DVec3::ZERO;
    for i in 0..steps {
        let s = (i as f64 + 0.5) * ds;
        let p = o + v * s;
        if p.y > 0.0 || p.y < floor {
            continue;
        }
        let rise = (p.y - floor) / cos_t;
        let w = p - up * rise - d * down;
        if w.x.abs() > 10.0 || w.z.abs() > 10.0 {
            continue;
        }
        let ext = (-st * (down + rise + s)).exp();
        sum += ss * phase * E.as_dvec3() * t * r * albedo.as_dvec3() * ext * ds;
    }
    sum
}

/// One-bounce beams (seed 14.3.5, step 4): flat water's refracted beams mirrored by the floor
/// back up to the water. The pixels' radiance with the bounce beams drawn, less without,
/// matches the single-scattering integral of the mirrored light within BOUND (the integral
/// includes the extinction on the way down, a factor of 0.45 to 0.6 per channel here, so a
/// beam lit at the floor by E T fails it); the bounce beams drawn with a white floor instead
/// of FLOOR_ALBEDO fail it.
#[test]
fn one_bounce_beams_match_the_mirrored_light_integral() {
    let ctx = validated_context();
    let m = mesh(SurfaceKind::Flat);
    let b = upload(&ctx, &m);
    let settings = BeamSettings::new(SIZE, SIZE);
    let hg = medium(0.8);
    let (refracted, _) = render(&ctx, &m, &b, &settings, &hg);
    let bounce_error = |albedo: Vec3| {
        let bounce = flat_bounce(&ctx, &m, albedo);
        let (both, counters) = render_with(&ctx, &m, &b, &settings, &hg, None, Some(&bounce));
        let worst = worst_against(
            &format!("albedo {albedo}: "),
            |i| std::array::from_fn(|c| both[i][c] - refracted[i][c]),
            |x, y| bounce_reference(x, y, &hg, FLOOR_ALBEDO),
        );
        (worst, counters)
    };
    let (err, counters) = bounce_error(FLOOR_ALBEDO);
    // Both draws count their beams: every coarse triangle twice, untessellated (ratio 1).
    let triangles = (m.indices.len() / 3) as u32;
    assert_eq!(counters[1], 2 * triangles, "beams drawn {counters:?}");
    assert!(
        err < BOUND,
        "one-bounce in-scattering off by {err} (bound {BOUND})"
    );
    let (err, _) = bounce_error(Vec3::ONE);
    assert!(err > 3.0 * BOUND, "a white floor went unnoticed ({err})");
    drop(b);
    assert_clean(ctx);
}

/// `record_draw` and `finish` recorded apart give `record`'s image; misordered calls and a
/// target state the next draw cannot start from are errors.
#[test]
fn the_draw_and_its_finish_record_apart() {
    let ctx = validated_context();
    let m = mesh(SurfaceKind::Flat);
    let b = upload(&ctx, &m);
    let settings = BeamSettings::new(SIZE, SIZE);
    let hg = medium(0.8);
    let (whole, _) = render(&ctx, &m, &b, &settings, &hg);
    let mut pass = BeamPass::new(&ctx, &settings).unwrap();
    let inputs = beam_inputs(&m, &b, &hg, None, None);
    let errors = ctx
        .submit_and_wait("beams apart", |cmd| {
            let early = pass
                .finish(cmd, Access::ShaderRead)
                .err()
                .map(|e| e.to_string());
            pass.record_draw(cmd, &inputs).expect("draw");
            let twice = pass.record_draw(cmd, &inputs).err().map(|e| e.to_string());
            let layout = pass
                .finish(cmd, Access::ColorAttachment)
                .err()
                .map(|e| e.to_string());
            pass.finish(cmd, Access::ShaderRead).expect("finish");
            [early, twice, layout]
        })
        .unwrap();
    for (e, want) in errors.iter().zip([
        "call record_draw first",
        "finish is missing",
        "ShaderRead or TransferRead",
    ]) {
        assert!(e.as_deref().is_some_and(|e| e.contains(want)), "{e:?}");
    }
    let apart = ctx
        .read_back_image::<[f32; 4]>(pass.outputs().radiance, Access::ShaderRead)
        .unwrap();
    assert!(whole.iter().any(|p| p[1] > 0.0), "no beams drawn");
    assert!(
        whole
            .iter()
            .zip(&apart)
            .all(|(a, b)| a.map(f32::to_bits) == b.map(f32::to_bits)),
        "the image differs when drawn and finished apart"
    );
    drop((pass, b));
    assert_clean(ctx);
}
