//! The camera G-buffer and the surface-caustics splat (step 3) on lavapipe, validation on, no
//! leaks: flat water over a flat floor under the sun in an absorbing medium against the
//! analytic floor irradiance; the test's power to catch a dropped footprint division or
//! extinction term; id-match rejection under an occluder; no light from an empty map; bad
//! sizes.
//!
//! The caustics map is the CPU twin of step 2 (each texel's light-view ray meets the flat
//! water plane), uploaded; step 3's `CausticsMapTrace` traces it on the compute-bvh backend.

use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::optics::fresnel_dielectric;
use caustics_core::scene::primitives::plane;
use caustics_core::scene::{Light, SurfaceKind, Water};
use caustics_core::shader_types::{CausticsMapHit, LightDesc};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Buffer, Context, MemoryLocation, TraceBackend, vk};
use caustics_raster::light_view::LightView;
use caustics_raster::{
    Accept, GBufferError, GBufferInputs, GBufferPass, PinholeCamera, SplatError, SplatInputs,
    SplatMap, SplatPass, SplatPath, TexelFlux,
};
use caustics_trace::workloads::{
    CausticsMapFlags, CausticsMapInputs, CausticsMapParams, CausticsMapTrace, SceneAttributes,
};
use caustics_trace::{InstanceDesc, SceneOptions, TraceChoice, create_tracer};
use glam::{Affine3A, Quat, Vec2, Vec3, Vec4};

const MASK_FLOOR: u32 = 2;
const MASK_OCCLUDER: u32 = 4;
const E: Vec3 = Vec3::new(1.0, 2.0, 3.0);
const SIGMA_T: Vec3 = Vec3::new(0.1, 0.2, 0.4);
const N_WATER: f32 = 1.33;
const WATER_Y: f32 = 1.0;
/// The half-resolution screen the splat writes.
const W: u32 = 32;
const H: u32 = 32;

fn sun_direction() -> Vec3 {
    let e = 50f32.to_radians();
    Vec3::new(e.cos(), -e.sin(), 0.0)
}

/// Analytic floor irradiance under flat water at depth 1 m: E T(theta_i) cos(theta_i)
/// exp(-sigma_t L) with L = depth / cos(theta_t) the refracted path (the CPU reference's
/// flat-floor E T cos(theta_i), tests/tests/reference.rs, with the medium's extinction).
fn analytic(with_extinction: bool) -> Vec3 {
    let cos_i = 50f32.to_radians().sin();
    let t = 1.0 - fresnel_dielectric(cos_i, 1.0, N_WATER);
    let sin_t = (1.0 - cos_i * cos_i).sqrt() / N_WATER;
    let path = WATER_Y / (1.0 - sin_t * sin_t).sqrt();
    let ext = if with_extinction {
        (-SIGMA_T * path).exp()
    } else {
        Vec3::ONE
    };
    E * t * cos_i * ext
}

fn camera() -> PinholeCamera {
    PinholeCamera {
        position: Vec3::new(0.55, 0.6, 0.0),
        look_at: Vec3::new(0.55, 0.0, 0.0),
        up: Vec3::Z,
        fov_y_deg: 40.0,
    }
}

fn instances(occluder: bool) -> Vec<InstanceDesc> {
    // One big triangle, so the floor has a single primitive id and id matching has no
    // internal edges to lose hits on.
    let floor = Mesh::new(
        "floor",
        vec![
            Vec3::new(-10.0, 0.0, -10.0),
            Vec3::new(30.0, 0.0, -10.0),
            Vec3::new(-10.0, 0.0, 30.0),
        ],
        Some(vec![Vec3::Y; 3]),
        Some(vec![0, 1, 2]),
    )
    .unwrap();
    let mut v = vec![InstanceDesc {
        mesh: Arc::new(floor),
        transform: Affine3A::IDENTITY,
        mask: MASK_FLOOR,
    }];
    if occluder {
        // Seen by the camera, not by the caustics-map rays (mask), so the floor under it is
        // lit but hidden.
        v.push(InstanceDesc {
            mesh: Arc::new(plane()),
            transform: Affine3A::from_scale_rotation_translation(
                Vec3::new(0.2, 1.0, 0.1),
                Quat::IDENTITY,
                Vec3::new(0.55, 0.3, 0.0),
            ),
            mask: MASK_OCCLUDER,
        });
    }
    v
}

struct Run {
    irradiance: Vec<Vec4>,
    flux: Vec<Vec4>,
    ids: Vec<[u32; 2]>,
    records: Vec<CausticsMapHit>,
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

fn run(ctx: &Arc<Context>, map_size: u32, occluder: bool, valid: bool, accept: Accept) -> Run {
    let water = Water {
        ripples: Vec::new(),
        height: WATER_Y,
        center: Vec2::ZERO,
        size: Vec2::splat(2.0),
        resolution: 8,
        ior: Vec3::splat(N_WATER),
        surface: SurfaceKind::Flat,
        time: 0.0,
    };
    let light = Light::Directional {
        direction: sun_direction(),
        irradiance: E,
    };
    let view = LightView::new(&light, &water, 0.0).unwrap();
    let mut positions = Vec::new();
    for y in 0..map_size {
        for x in 0..map_size {
            let (o, d) = view.texel_to_ray(x, y, map_size);
            let p = o + d * ((WATER_Y - o.y) / d.y);
            positions.push(p.extend(if valid { 1.0 } else { 0.0 }));
        }
    }
    let normals = vec![Vec4::new(0.0, 1.0, 0.0, 0.0); positions.len()];
    let instances = instances(occluder);
    let tracer = create_tracer(
        Some(ctx),
        TraceChoice::Backend(TraceBackend::ComputeBvh),
        &instances,
        &SceneOptions::default(),
    )
    .unwrap();
    let attributes = SceneAttributes::new(ctx, &instances).unwrap();
    let colours = upload(ctx, &[Vec4::new(0.5, 0.5, 0.5, 0.0); 2], "instance colours");
    let position_buffer = upload(ctx, &positions, "caustics map positions");
    let normal_buffer = upload(ctx, &normals, "caustics map normals");
    let mut trace = CausticsMapTrace::new(ctx).unwrap();
    let mut gbuffer = GBufferPass::new(ctx, "half", W, H).unwrap();
    let mut splat = SplatPass::new(ctx, W, H).unwrap();
    let basis = camera().basis(W, H).unwrap();
    let params = CausticsMapParams {
        width: map_size,
        height: map_size,
        light: LightDesc::directional(sun_direction()),
        ior: Vec3::splat(N_WATER),
        mask: MASK_FLOOR,
        flags: CausticsMapFlags::default(),
        water: None,
    };
    let texel_flux = view.texel_flux(0, 0, map_size);
    ctx.submit_and_wait("splat test", |cmd| -> Result<(), String> {
        let maps = trace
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
                    mask: MASK_FLOOR | MASK_OCCLUDER,
                },
            )
            .map_err(|e| e.to_string())?;
        let splat_maps = [SplatMap {
            records: maps.refracted,
            texels: maps.texels,
            channels: maps.channels,
            texel_flux: TexelFlux::Uniform(texel_flux),
            path: SplatPath::Refracted,
        }];
        splat
            .record(
                cmd,
                &SplatInputs {
                    gbuffer: g,
                    camera: basis,
                    maps: &splat_maps,
                    sigma_t: SIGMA_T,
                    accept,
                },
            )
            .map_err(|e| e.to_string())?;
        Ok(())
    })
    .unwrap()
    .unwrap();
    let out = splat.outputs();
    let records: Vec<CausticsMapHit> = trace
        .run(&*tracer, &attributes, &positions, &normals, &params)
        .unwrap()
        .refracted;
    Run {
        irradiance: ctx.read_back(out.irradiance).unwrap(),
        flux: ctx.read_back(out.flux).unwrap(),
        ids: ctx.read_back(gbuffer.outputs().ids).unwrap(),
        records,
    }
}

fn mean(v: impl Iterator<Item = Vec3>) -> Vec3 {
    let (sum, n) = v.fold((Vec3::ZERO, 0), |(s, n), x| (s + x, n + 1));
    assert!(n > 0, "no pixels to average");
    sum / n as f32
}

fn max_relative(got: Vec3, want: Vec3) -> f32 {
    ((got - want).abs() / want).max_element()
}

#[test]
fn flat_floor_irradiance_matches_the_analytic_answer() {
    let ctx = Arc::new(validated_context());
    let r = run(&ctx, 1024, false, true, Accept::Ids);
    assert!(
        r.ids.iter().all(|id| id[0] == 0),
        "every pixel sees the floor"
    );
    let got = mean(r.irradiance.iter().map(|v| v.truncate()));
    let want = analytic(true);
    let err = max_relative(got, want);
    eprintln!("floor irradiance {got} vs analytic {want}: max relative error {err:.5}");
    assert!(err < 0.02, "irradiance {got}, want {want} (error {err})");
    // (b) The bound catches a broken splat: without the footprint division the pixels hold
    // flux (W), without extinction the irradiance would be E T cos alone.
    let no_footprint = mean(r.flux.iter().map(|v| v.truncate()));
    let no_extinction = analytic(false);
    for (name, broken) in [
        ("no footprint division", no_footprint),
        ("no extinction", no_extinction),
    ] {
        let e = max_relative(broken, want);
        eprintln!("{name}: {broken}, relative error {e:.4} vs the 2 % bound");
        assert!(e > 0.02, "{name} would pass the bound: {broken} vs {want}");
    }
    drop(r);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn id_and_depth_match_reject_hits_hidden_by_an_occluder() {
    let ctx = Arc::new(validated_context());
    let basis = camera().basis(W, H).unwrap();
    for accept in [
        Accept::Ids,
        Accept::Depth {
            relative_tolerance: 0.05,
        },
    ] {
        let r = run(&ctx, 512, true, true, accept);
        let occluder: Vec<usize> = (0..r.ids.len()).filter(|&p| r.ids[p][0] == 1).collect();
        assert!(occluder.len() > 4, "the camera sees the occluder");
        // Floor hits land under the occluder's pixels, so there is something to reject.
        let hidden = r
            .records
            .iter()
            .filter(|h| h.is_hit())
            .filter_map(|h| basis.project(h.position(), W, H))
            .filter(|&(x, y)| r.ids[(x + W * y) as usize][0] == 1)
            .count();
        assert!(
            hidden > 100,
            "{accept:?}: only {hidden} hits under the occluder"
        );
        for &p in &occluder {
            assert_eq!(
                r.flux[p].truncate(),
                Vec3::ZERO,
                "{accept:?}: occluder pixel {p} received floor light"
            );
        }
        // The floor away from the occluder still gets its light.
        let lit = mean(
            (0..r.ids.len())
                .filter(|&p| {
                    let (x, y) = ((p as u32 % W) as i32, (p as u32 / W) as i32);
                    r.ids[p][0] == 0
                        && occluder.iter().all(|&q| {
                            let (qx, qy) = ((q as u32 % W) as i32, (q as u32 / W) as i32);
                            (qx - x).abs() > 1 || (qy - y).abs() > 1
                        })
                })
                .map(|p| r.irradiance[p].truncate()),
        );
        let err = max_relative(lit, analytic(true));
        eprintln!("{accept:?}: {hidden} hidden hits rejected; open floor error {err:.4}");
        assert!(err < 0.05, "{accept:?}: open floor {lit}");
    }
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn no_valid_texels_give_no_light() {
    let ctx = Arc::new(validated_context());
    let r = run(&ctx, 64, false, false, Accept::Ids);
    assert!(r.irradiance.iter().all(|v| *v == Vec4::ZERO));
    assert!(r.flux.iter().all(|v| *v == Vec4::ZERO));
    drop(r);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn bad_sizes_are_errors() {
    let ctx = Arc::new(validated_context());
    assert!(matches!(
        SplatPass::new(&ctx, 0, 4),
        Err(SplatError::BadSize(0, 4))
    ));
    assert!(matches!(
        GBufferPass::new(&ctx, "bad", 4, 0),
        Err(GBufferError::BadSize(4, 0))
    ));
    assert!(camera().basis(0, 4).is_err());
    // A G-buffer of another size, and a record buffer too small for its map.
    let instances = instances(false);
    let tracer = create_tracer(
        Some(&ctx),
        TraceChoice::Backend(TraceBackend::ComputeBvh),
        &instances,
        &SceneOptions::default(),
    )
    .unwrap();
    drop(tracer);
    let gbuffer = GBufferPass::new(&ctx, "other", 8, 8).unwrap();
    let mut splat = SplatPass::new(&ctx, 4, 4).unwrap();
    let small = upload(&ctx, &[Vec4::ZERO; 3], "small records");
    let basis = camera().basis(4, 4).unwrap();
    let err = ctx
        .submit_and_wait("bad splat", |cmd| {
            let maps = [SplatMap {
                records: &small,
                texels: 1,
                channels: 1,
                texel_flux: TexelFlux::Uniform(Vec3::ONE),
                path: SplatPath::Refracted,
            }];
            splat
                .record(
                    cmd,
                    &SplatInputs {
                        gbuffer: gbuffer.outputs(),
                        camera: basis,
                        maps: &maps,
                        sigma_t: Vec3::ZERO,
                        accept: Accept::Ids,
                    },
                )
                .err()
                .map(|e| e.to_string())
        })
        .unwrap()
        .expect("a mismatched G-buffer is refused");
    assert!(err.contains("8x8"), "{err}");
    let gbuffer4 = GBufferPass::new(&ctx, "four", 4, 4).unwrap();
    let err = ctx
        .submit_and_wait("bad splat", |cmd| {
            let maps = [SplatMap {
                records: &small,
                texels: 2,
                channels: 1,
                texel_flux: TexelFlux::Uniform(Vec3::ONE),
                path: SplatPath::Refracted,
            }];
            splat
                .record(
                    cmd,
                    &SplatInputs {
                        gbuffer: gbuffer4.outputs(),
                        camera: basis,
                        maps: &maps,
                        sigma_t: Vec3::ZERO,
                        accept: Accept::Ids,
                    },
                )
                .err()
                .map(|e| e.to_string())
        })
        .unwrap()
        .expect("a short record buffer is refused");
    assert!(err.contains("96"), "{err}");
    drop((gbuffer, gbuffer4, splat, small));
    assert_clean(Arc::into_inner(ctx).unwrap());
}
