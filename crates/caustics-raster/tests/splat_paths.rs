//! The surface-caustics splat (step 3) under a spot light, its fixed-point accumulation and
//! its one-bounce and reflected maps, on lavapipe with validation on and no leaks.
//!
//! Scene: flat water at y = 1 over a floor at y = 0 (one big triangle, albedo 0.5), a ceiling
//! at y = 2.8 (one big triangle, facing down), a spot 1.5 m above the water pointing down with
//! a 30-degree cone. The caustics map is the CPU twin of step 2 (each texel's centre ray from
//! the spot meets the water plane; texels outside the cone are invalid, as the raster pass
//! discards them); step 3's `CausticsMapTrace` traces it on the compute-bvh backend.
//!
//! (a) The floor irradiance seen from under the water against the analytic
//! `I T(theta_i) exp(-sigma_t l) dOmega/dA` of a point source refracted by a flat interface;
//! (b) fixed-point against float accumulation, pixel by pixel; (c) the reflected and
//! one-bounce maps seen on the ceiling against a CPU twin of the splat's weights, the reflected
//! irradiance against the mirror image's `I R(theta_i) cos / d^2`, and no ceiling light when
//! only the refracted map is splatted (the maps toggled off); (d) the one-bounce light alone
//! on the ceiling, having left the water through its surface (which is in the traced scene,
//! mask 1), against the point source through the water, off the floor's mirror and out.

use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::optics::fresnel_dielectric;
use caustics_core::scene::{Light, SurfaceKind, Water};
use caustics_core::shader_types::{CausticsMapHit, LightDesc};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Buffer, Context, MemoryLocation, TraceBackend, vk};
use caustics_raster::light_view::LightView;
use caustics_raster::{
    Accept, Accumulation, CameraBasis, GBufferInputs, GBufferPass, PinholeCamera, SplatInputs,
    SplatMap, SplatPass, SplatPath, TexelFlux,
};
use caustics_trace::workloads::{
    CausticsMapFlags, CausticsMapInputs, CausticsMapParams, CausticsMapTrace, SceneAttributes,
    WaterCrossing,
};
use caustics_trace::{InstanceDesc, SceneOptions, TraceChoice, create_tracer};
use glam::{Affine3A, Vec2, Vec3, Vec4};

const MASK: u32 = 2;
const MASK_WATER: u32 = 1;
const I: Vec3 = Vec3::new(40.0, 30.0, 20.0);
const SIGMA_T: Vec3 = Vec3::new(0.1, 0.2, 0.4);
const N_WATER: f32 = 1.33;
const WATER_Y: f32 = 1.0;
const SPOT_Y: f32 = 2.5;
const CEILING_Y: f32 = 2.8;
const CONE_DEG: f32 = 30.0;
const FLOOR_ALBEDO: f32 = 0.5;
/// The half-resolution screen the splat writes.
const W: u32 = 32;
const H: u32 = 32;

fn spot() -> Light {
    Light::Spot {
        position: Vec3::new(0.0, SPOT_Y, 0.0),
        direction: -Vec3::Y,
        cone_angle_deg: CONE_DEG,
        intensity: I,
    }
}

/// Looking down at the floor from under the water, 0.8 m either side of the axis.
fn floor_camera() -> PinholeCamera {
    PinholeCamera {
        position: Vec3::new(0.0, 0.6, 0.0),
        look_at: Vec3::ZERO,
        up: Vec3::Z,
        fov_y_deg: 2.0 * (0.8f32 / 0.6).atan().to_degrees(),
    }
}

/// Looking up at the ceiling from above the water.
fn ceiling_camera() -> PinholeCamera {
    PinholeCamera {
        position: Vec3::new(0.0, 1.6, 0.0),
        look_at: Vec3::new(0.0, CEILING_Y, 0.0),
        up: Vec3::Z,
        fov_y_deg: 90.0,
    }
}

fn big_triangle(name: &str, y: f32, up: bool) -> InstanceDesc {
    let (a, b) = (Vec3::new(30.0, y, -10.0), Vec3::new(-10.0, y, 30.0));
    let c = Vec3::new(-10.0, y, -10.0);
    let (n, order) = if up {
        (Vec3::Y, vec![0, 2, 1])
    } else {
        (-Vec3::Y, vec![0, 1, 2])
    };
    InstanceDesc {
        mesh: Arc::new(Mesh::new(name, vec![a, b, c], Some(vec![n; 3]), Some(order)).unwrap()),
        transform: Affine3A::IDENTITY,
        mask: MASK,
    }
}

struct Run {
    flux: Vec<Vec4>,
    irradiance: Vec<Vec4>,
    ids: Vec<[u32; 2]>,
    refracted: Vec<CausticsMapHit>,
    reflected: Vec<CausticsMapHit>,
    bounce: Vec<CausticsMapHit>,
    texel_flux: TexelFlux,
}

fn upload(ctx: &Context, data: &[Vec4], name: &str) -> Buffer {
    ctx.create_buffer_with_data(
        data,
        vk::BufferUsageFlags::STORAGE_BUFFER,
        MemoryLocation::CpuToGpu,
        name,
    )
    .unwrap()
}

#[derive(Clone, Copy, PartialEq)]
enum Maps {
    Refracted,
    Reflected,
    Bounce,
    ReflectedAndBounce,
}

fn run(
    ctx: &Arc<Context>,
    map_size: u32,
    camera: PinholeCamera,
    maps: Maps,
    accumulation: Accumulation,
) -> Run {
    let water = Water {
        ripples: Vec::new(),
        height: WATER_Y,
        center: Vec2::ZERO,
        size: Vec2::splat(6.0),
        resolution: 8,
        ior: Vec3::splat(N_WATER),
        surface: SurfaceKind::Flat,
        time: 0.0,
    };
    let view = LightView::new(&spot(), &water, 0.0).unwrap();
    let mut positions = Vec::new();
    for y in 0..map_size {
        for x in 0..map_size {
            let (o, d) = view.texel_to_ray(x, y, map_size);
            let p = o + d * ((WATER_Y - o.y) / d.y);
            let ndc = (Vec2::new(x as f32, y as f32) + 0.5) * (2.0 / map_size as f32) - 1.0;
            positions.push(p.extend(if ndc.dot(ndc) <= 1.0 { 1.0 } else { 0.0 }));
        }
    }
    let normals = vec![Vec4::new(0.0, 1.0, 0.0, 0.0); positions.len()];
    // The water is in the traced scene for the bounce rays, which leave the water there.
    let instances = vec![
        big_triangle("floor", 0.0, true),
        big_triangle("ceiling", CEILING_Y, false),
        InstanceDesc {
            mask: MASK_WATER,
            ..big_triangle("water", WATER_Y, true)
        },
    ];
    let tracer = create_tracer(
        Some(ctx),
        TraceChoice::Backend(TraceBackend::ComputeBvh),
        &instances,
        &SceneOptions::default(),
    )
    .unwrap();
    let attributes = SceneAttributes::new(ctx, &instances).unwrap();
    let albedo = [
        Vec4::new(FLOOR_ALBEDO, FLOOR_ALBEDO, FLOOR_ALBEDO, 0.0),
        Vec4::new(0.7, 0.7, 0.7, 0.0),
    ];
    let colours = upload(ctx, &albedo, "instance colours");
    let position_buffer = upload(ctx, &positions, "caustics map positions");
    let normal_buffer = upload(ctx, &normals, "caustics map normals");
    let mut trace = CausticsMapTrace::new(ctx).unwrap();
    let mut gbuffer = GBufferPass::new(ctx, "half", W, H).unwrap();
    let mut splat = SplatPass::with_accumulation(ctx, W, H, accumulation).unwrap();
    assert_eq!(splat.accumulation(), accumulation);
    let basis = camera.basis(W, H).unwrap();
    let Light::Spot {
        position,
        direction,
        ..
    } = spot()
    else {
        unreachable!()
    };
    let params = CausticsMapParams {
        width: map_size,
        height: map_size,
        light: LightDesc::spot(position, direction),
        ior: Vec3::splat(N_WATER),
        mask: MASK,
        flags: CausticsMapFlags {
            one_bounce: true,
            reflected: true,
            ..CausticsMapFlags::default()
        },
        water: Some(WaterCrossing {
            instance: 2,
            mask: MASK_WATER,
        }),
    };
    let texel_flux = TexelFlux::from_view(&view, map_size);
    ctx.submit_and_wait("splat paths test", |cmd| -> Result<(), String> {
        let out = trace
            .record(
                cmd,
                &*tracer,
                &CausticsMapInputs {
                    positions: &position_buffer,
                    normals: &normal_buffer,
                    attributes: &attributes,
                    params,
                },
            )
            .map_err(|e| e.to_string())?;
        let g = gbuffer
            .record(
                cmd,
                &*tracer,
                &GBufferInputs {
                    camera: basis,
                    attributes: &attributes,
                    colours: &colours,
                    colour_count: 2,
                    mask: MASK,
                },
            )
            .map_err(|e| e.to_string())?;
        let map = |records, path| SplatMap {
            records,
            texels: out.texels,
            channels: out.channels,
            texel_flux,
            path,
        };
        let splat_maps = match maps {
            Maps::Refracted => vec![map(out.refracted, SplatPath::Refracted)],
            Maps::Reflected => vec![map(out.reflected.unwrap(), SplatPath::Reflected)],
            Maps::Bounce => vec![map(
                out.one_bounce.unwrap(),
                SplatPath::Bounce {
                    parents: out.refracted,
                    albedo: &colours,
                    albedo_count: 2,
                },
            )],
            Maps::ReflectedAndBounce => vec![
                map(out.reflected.unwrap(), SplatPath::Reflected),
                map(
                    out.one_bounce.unwrap(),
                    SplatPath::Bounce {
                        parents: out.refracted,
                        albedo: &colours,
                        albedo_count: 2,
                    },
                ),
            ],
        };
        splat
            .record(
                cmd,
                &SplatInputs {
                    gbuffer: g,
                    camera: basis,
                    maps: &splat_maps,
                    sigma_t: SIGMA_T,
                    accept: Accept::Ids,
                },
            )
            .map_err(|e| e.to_string())?;
        Ok(())
    })
    .unwrap()
    .unwrap();
    let out = splat.outputs();
    let records = trace
        .run(&*tracer, &attributes, &positions, &normals, &params)
        .unwrap();
    Run {
        flux: ctx.read_back(out.flux).unwrap(),
        irradiance: ctx.read_back(out.irradiance).unwrap(),
        ids: ctx.read_back(gbuffer.outputs().ids).unwrap(),
        refracted: records.refracted,
        reflected: records.reflected,
        bounce: records.one_bounce,
        texel_flux,
    }
}

/// The incidence angle at the water of the spot's ray that reaches horizontal distance `rho`
/// from the axis after `air` metres of height in air and `water` in the water (each summed
/// over the path's legs), by bisection on `rho(theta_i) = air tan(theta_i) + water
/// tan(theta_t)`, which grows with theta_i.
fn incidence_along(rho: f64, air: f64, water: f64) -> f64 {
    let n = N_WATER as f64;
    let rho_of = |ti: f64| {
        let tt = (ti.sin() / n).asin();
        air * ti.tan() + water * tt.tan()
    };
    let (mut lo, mut hi) = (0.0f64, 1.5f64);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if rho_of(mid) < rho {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Irradiance on a horizontal plane at horizontal distance `rho` from the axis, of the
/// spot's light that crossed `air` metres of height in air and `water` in the water (as
/// [`incidence_along`]) with the factor `factor(theta_i, theta_t)` (Fresnel, albedo): the
/// flux `I sin(theta_i) dtheta_i dphi` lands on `rho drho dphi`, so
/// `E = I factor exp(-sigma_t l) sin(theta_i) / (rho drho/dtheta_i)`, with
/// `drho/dtheta_i = air / cos^2(theta_i) + water / cos^2(theta_t) * cos(theta_i) /
/// (n cos(theta_t))` and `l = water / cos(theta_t)` the path in the water.
fn point_source(rho: f64, air: f64, water: f64, factor: impl Fn(f64, f64) -> f64) -> [f64; 3] {
    let n = N_WATER as f64;
    let ti = incidence_along(rho, air, water);
    let tt = (ti.sin() / n).asin();
    let drho = air / ti.cos().powi(2) + water / tt.cos().powi(2) * ti.cos() / (n * tt.cos());
    let l = water / tt.cos();
    let geometry = if rho > 1e-9 {
        ti.sin() / (rho * drho)
    } else {
        // On the axis sin(theta_i) / rho -> 1 / drho/dtheta_i at 0.
        1.0 / (drho * drho)
    };
    let f = factor(ti, tt);
    [0, 1, 2].map(|c| I[c] as f64 * f * (-(SIGMA_T[c] as f64) * l).exp() * geometry)
}

/// The Fresnel transmittance into the water at incidence `ti`.
fn t_in(ti: f64) -> f64 {
    1.0 - fresnel_dielectric(ti.cos() as f32, 1.0, N_WATER) as f64
}

/// Floor irradiance at horizontal distance `rho` from the axis: the spot's light refracted
/// into the water, `T(theta_i)` of it, over the depth.
fn analytic_floor(rho: f64) -> [f64; 3] {
    let (h, d) = ((SPOT_Y - WATER_Y) as f64, WATER_Y as f64);
    point_source(rho, h, d, |ti, _| t_in(ti))
}

/// Ceiling irradiance of the one-bounce light at horizontal distance `rho` from the axis:
/// the spot's ray refracts into the water, meets the floor, leaves it mirrored (the seed's
/// one-bounce map: a flat floor sends it up at theta_t), refracts out at theta_i and rises
/// to the ceiling: through the spot's height h over the water and the ceiling's c in air,
/// twice the depth d in the water, times `T_in T_out a` (`T_out = T_in` by reciprocity, a
/// the floor's albedo).
fn analytic_bounce_ceiling(rho: f64) -> [f64; 3] {
    let air = (SPOT_Y - WATER_Y + CEILING_Y - WATER_Y) as f64;
    point_source(rho, air, 2.0 * WATER_Y as f64, |ti, tt| {
        let t_out = 1.0 - fresnel_dielectric(tt.cos() as f32, N_WATER, 1.0) as f64;
        t_in(ti) * t_out * FLOOR_ALBEDO as f64
    })
}

/// The splatted irradiance over the view of `basis` on the plane y = `plane_y` against
/// `analytic` (of the horizontal distance from the axis): the ratio minus one over the
/// whole view (channels summed) and the worst of the 4x4 blocks of 8x8 pixels (red).
fn against_analytic(
    r: &Run,
    basis: &CameraBasis,
    plane_y: f32,
    analytic: impl Fn(f64) -> [f64; 3],
) -> (f64, f64) {
    let mut blocks = [[0.0f64; 2]; 16];
    let mut all = [0.0f64; 2];
    for y in 0..H {
        for x in 0..W {
            let p = pixel_point(basis, x, y, plane_y);
            let want = analytic(Vec2::new(p.x, p.z).length() as f64);
            let got = r.irradiance[(x + W * y) as usize];
            // Every channel carries its own extinction; the red one is compared per block, the
            // three channels' means over the view.
            let b = &mut blocks[((x / 8) + 4 * (y / 8)) as usize];
            b[0] += got.x as f64;
            b[1] += want[0];
            all[0] += got.x as f64 + got.y as f64 + got.z as f64;
            all[1] += want[0] + want[1] + want[2];
        }
    }
    let worst_block = blocks
        .iter()
        .map(|b| (b[0] / b[1] - 1.0).abs())
        .fold(0.0, f64::max);
    (all[0] / all[1] - 1.0, worst_block)
}

/// Where pixel (x, y)'s centre ray meets the plane y = `plane_y`.
fn pixel_point(basis: &CameraBasis, x: u32, y: u32, plane_y: f32) -> Vec3 {
    let d = basis.pixel_direction(x, y, W, H);
    basis.origin + d * ((plane_y - basis.origin.y) / d.y)
}

#[test]
fn spot_floor_irradiance_matches_the_point_source_through_flat_water() {
    let ctx = Arc::new(validated_context());
    let r = run(
        &ctx,
        1024,
        floor_camera(),
        Maps::Refracted,
        Accumulation::Float,
    );
    assert!(
        r.ids.iter().all(|id| id[0] == 0),
        "every pixel sees the floor"
    );
    let basis = floor_camera().basis(W, H).unwrap();
    let (whole, worst_block) = against_analytic(&r, &basis, 0.0, analytic_floor);
    eprintln!(
        "spot floor irradiance: whole view {whole:+.5}, worst 8x8 block {worst_block:.5} \
         (1024^2 map)"
    );
    // The bound: the splat's error is the aliasing of a regular texel grid onto pixels, each
    // pixel collecting ~230 texels (~3700 per block) with one texel row more or less along
    // its edges, 2 / sqrt(3700) = 3 % per block at worst, and far less over the whole view
    // (the edges cancel); the pixel-centre evaluation of a field varying on the metre scale
    // over 5 cm pixels is 1e-3; the A cos^3 solid angle 1e-6.
    assert!(whole.abs() < 0.01, "whole view off by {whole}");
    assert!(worst_block < 0.03, "a block off by {worst_block}");
    // The profile has the shape to test: the view's corner receives well under the axis.
    let centre = analytic_floor(0.0)[0];
    let corner = analytic_floor(0.8 * 2f64.sqrt())[0];
    assert!(corner < 0.8 * centre, "{corner} vs {centre}");
    drop(r);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn fixed_point_splat_agrees_with_float_atomics() {
    let ctx = Arc::new(validated_context());
    for (camera, maps) in [
        (floor_camera(), Maps::Refracted),
        (ceiling_camera(), Maps::ReflectedAndBounce),
    ] {
        let float = run(&ctx, 256, camera, maps, Accumulation::Float);
        let fixed = run(&ctx, 256, camera, maps, Accumulation::FixedPoint);
        let basis = camera.basis(W, H).unwrap();
        // Records landing in each pixel (the CPU projection; a record on a pixel border may
        // land next door on the GPU, hence the margin below).
        let mut hits = vec![0u32; (W * H) as usize];
        let splatted: Vec<&CausticsMapHit> = match maps {
            Maps::Refracted => float.refracted.iter().collect(),
            _ => float.reflected.iter().chain(&float.bounce).collect(),
        };
        for h in splatted.iter().filter(|h| h.is_hit()) {
            if let Some((x, y)) = basis.project(h.position(), W, H) {
                hits[(x + W * y) as usize] += 1;
            }
        }
        let maps_count = if maps == Maps::Refracted { 1.0 } else { 2.0 };
        // One fixed-point unit: R B / 2^62 watts (splat.rs, "Fixed point").
        let unit = maps_count * (256.0 * 256.0) * float.texel_flux.bound() as f64 / 2f64.powi(62);
        let eps = 2f64.powi(-24);
        let (mut worst, mut total) = (0.0f64, 0.0f32);
        for (p, (a, b)) in float.flux.iter().zip(&fixed.flux).enumerate() {
            for c in 0..3 {
                let (a, b) = (a[c] as f64, b[c] as f64);
                total += a as f32;
                // Float atomics: each of n additions rounds by at most 2^-24 of the sum. Fixed
                // point: each record's scaled f32 value is the float path's flux rounded once
                // more (2^-24 of it), truncated by under a unit, summed exactly, converted
                // back with three more f32 roundings of the sum. So
                // |a - b| <= (n + 4) 2^-24 S + n units, with 8 records of margin.
                let n = f64::from(hits[p] + 8);
                let bound = (n + 4.0) * eps * a.max(b) + n * unit;
                worst = worst.max((a - b).abs() / bound);
            }
        }
        assert!(total > 0.0, "nothing was splatted");
        eprintln!(
            "fixed point vs float: worst pixel difference {worst:.3} of the stated bound \
             (unit {unit:.2e} W)"
        );
        assert!(
            worst <= 1.0,
            "fixed point and float differ by {worst} bounds"
        );
    }
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// The splat's weight for reflected record `i` on the CPU: texel flux x reflectance, no
/// extinction (air).
fn reflected_weight(r: &Run, i: usize) -> Vec3 {
    r.texel_flux.at(i as u32) * r.reflected[i].fresnel
}

/// The splat's weight for one-bounce record `i` on the CPU: texel flux x the parent's
/// transmittance x extinction along both segments x the floor's albedo.
fn bounce_weight(r: &Run, i: usize) -> Vec3 {
    let rec = &r.bounce[i];
    let parent = &r.refracted[i];
    assert_eq!(parent.instance, 0, "refracted rays land on the floor");
    r.texel_flux.at(i as u32)
        * rec.fresnel
        * (-SIGMA_T * rec.distance).exp()
        * FLOOR_ALBEDO
        * (-SIGMA_T * parent.distance).exp()
}

#[test]
fn reflected_and_bounce_maps_land_on_the_ceiling_with_their_flux() {
    let ctx = Arc::new(validated_context());
    let map_size = 512;
    let basis = ceiling_camera().basis(W, H).unwrap();
    let r = run(
        &ctx,
        map_size,
        ceiling_camera(),
        Maps::ReflectedAndBounce,
        Accumulation::Float,
    );
    assert!(
        r.ids.iter().all(|id| id[0] == 1),
        "every pixel sees the ceiling"
    );
    // The CPU twin: every hit record that projects into the view adds its weight.
    let mut want = Vec3::ZERO;
    let (mut reflected_hits, mut bounce_hits) = (0, 0);
    for i in 0..r.reflected.len() {
        for (rec, bounce) in [(&r.reflected[i], false), (&r.bounce[i], true)] {
            if !rec.is_hit() || basis.project(rec.position(), W, H).is_none() {
                continue;
            }
            assert_eq!(rec.instance, 1, "the ceiling is hit");
            if bounce {
                bounce_hits += 1;
                want += bounce_weight(&r, i);
            } else {
                reflected_hits += 1;
                want += reflected_weight(&r, i);
            }
        }
    }
    let got = r.flux.iter().fold(Vec3::ZERO, |s, v| s + v.truncate());
    let rel = ((got - want).abs() / want).max_element();
    eprintln!(
        "ceiling flux {got} vs CPU twin {want} ({reflected_hits} reflected, {bounce_hits} \
         bounce records): {rel:.2e}"
    );
    assert!(reflected_hits > 1000 && bounce_hits > 1000);
    // One record is 1/165 000 = 6e-6 of the sum; f32 rounding can put a record on the view's
    // border on the other side in the shader than in `CameraBasis::project`, and the two sums
    // round differently. 3e-4 allows some 50 such records, while a dropped albedo (x2 on the
    // bounce part), extinction or Fresnel factor moves the sum by percents.
    assert!(rel < 3e-4, "ceiling flux off by {rel}");

    // The reflected irradiance alone against the mirror image of the spot at
    // y = 2 WATER_Y - SPOT_Y: I R(theta_i) cos / d^2 on the ceiling, in air.
    let refl = run(
        &ctx,
        map_size,
        ceiling_camera(),
        Maps::Reflected,
        Accumulation::Float,
    );
    let image = Vec3::new(0.0, 2.0 * WATER_Y - SPOT_Y, 0.0);
    let (mut got, mut want) = (0.0f64, 0.0f64);
    for y in 0..H {
        for x in 0..W {
            let p = pixel_point(&basis, x, y, CEILING_Y);
            let d = (p - image).length() as f64;
            let cos = (CEILING_Y - image.y) as f64 / d;
            let reflectance = fresnel_dielectric(cos as f32, 1.0, N_WATER) as f64;
            want += I.x as f64 * reflectance * cos / (d * d);
            got += refl.irradiance[(x + W * y) as usize].x as f64;
        }
    }
    let rel = got / want - 1.0;
    eprintln!("reflected ceiling irradiance vs the mirror image: {rel:+.5}");
    // The whole-view mean as in the floor test (aliasing cancels over the view): 1 %.
    assert!(rel.abs() < 0.01, "reflected irradiance off by {rel}");

    // Only the refracted map (the optional maps toggled off): nothing reaches the ceiling.
    let off = run(
        &ctx,
        64,
        ceiling_camera(),
        Maps::Refracted,
        Accumulation::Float,
    );
    assert!(off.flux.iter().all(|v| v.truncate() == Vec3::ZERO));
    drop((r, refl, off));
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// The one-bounce map alone, seen on the ceiling: the bounce rays leave the water at its
/// surface (`CausticsMapParams::water`), refracted and weighted by `1 - R`, with extinction
/// over their path in the water only, so the ceiling's irradiance is the point source's
/// through the water, off the floor's mirror and out again (`analytic_bounce_ceiling`).
/// Measured on lavapipe: +0.0002 over the view, 0.0029 in the worst block. Traced straight
/// through the surface (`water: None`: no refraction, no `T_out`, extinction over the 1.8 m
/// above the water too) the view measures -0.083 and its worst block 0.038, so both bounds
/// catch it; a dropped `T_out` alone (0.97 at these angles) fails the whole-view one.
#[test]
fn bounce_light_leaves_the_water_onto_the_ceiling_as_the_point_source_predicts() {
    let ctx = Arc::new(validated_context());
    let r = run(
        &ctx,
        1024,
        ceiling_camera(),
        Maps::Bounce,
        Accumulation::Float,
    );
    let basis = ceiling_camera().basis(W, H).unwrap();
    let (whole, worst_block) = against_analytic(&r, &basis, CEILING_Y, analytic_bounce_ceiling);
    eprintln!(
        "one-bounce ceiling irradiance: whole view {whole:+.5}, worst 8x8 block \
         {worst_block:.5} (1024^2 map)"
    );
    // The floor test's bounds and reasons: the texel grid's aliasing onto pixels.
    assert!(whole.abs() < 0.01, "whole view off by {whole}");
    assert!(worst_block < 0.03, "a block off by {worst_block}");
    drop(r);
    assert_clean(Arc::into_inner(ctx).unwrap());
}
