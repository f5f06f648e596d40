//! Adversarial inputs to steps 1 and 3: total internal reflection everywhere, light from below
//! the surface, rays that miss everything, one valid texel and none.

use std::sync::Arc;

use caustics_core::optics::refract;
use caustics_core::shader_types::{CausticsMapHit, LightDesc, NO_HIT, Status};
use caustics_core::water;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_trace::workloads::{CausticsMapParams, RefractedMeshParams, RefractedMeshResult};
use glam::{Vec2, Vec3, Vec4};

use crate::MASK_OBJECTS;
use crate::map_bar::check_caustics_map;
use crate::mesh_bar::check_refracted_mesh;
use crate::scenes::{
    all_flags, caustics_map, count_status, flat_water, floor, grid_mesh, sun, wavy_default_scene,
};

fn mesh_all_tir_but(mesh: &RefractedMeshResult, except: usize) {
    for (i, (v, p)) in mesh.vertices.iter().zip(&mesh.positions).enumerate() {
        if i != except {
            assert_eq!(v.status(), Some(Status::TotalInternalReflection));
        }
        assert_eq!((v.direction, v.transmittance, p[3]), ([0.0; 3], 0.0, 0.0));
    }
}

#[test]
fn total_internal_reflection_everywhere() {
    let ctx = Arc::new(validated_context());
    // From air into a medium of relative IOR 0.75 at a grazing 10 degree sun: sin_t = 1.31.
    let water = flat_water(Vec2::ZERO, 0.0, 4.0, 9);
    let (vertices, indices) = grid_mesh(&water::generate(&water, 0.0));
    let instances = floor(Vec3::ZERO, -2.0);
    let sun_dir = sun(10.0, 0.0);
    assert!(refract(sun_dir, Vec3::Y, 1.0, 0.75).direction().is_none());
    let params = RefractedMeshParams {
        light: LightDesc::directional(sun_dir),
        ior: Vec3::splat(0.75),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    // One vertex without a usable normal counts as no water.
    let mut vertices = vertices;
    vertices[40].normal = Vec4::ZERO;
    let mesh = check_refracted_mesh(&ctx, "tir", &instances, &vertices, &indices, &params);
    assert_eq!(mesh.vertices[40].status(), Some(Status::NoWater));
    mesh_all_tir_but(&mesh, 40);
    assert!(mesh.ratios.iter().all(|&r| r == 0.0));
    let positions: Vec<Vec4> = vertices.iter().map(|v| v.position().extend(1.0)).collect();
    let normals = vec![Vec4::Y; positions.len()];
    let map = CausticsMapParams {
        width: 9,
        height: 9,
        light: params.light,
        ior: Vec3::new(0.74, 0.75, 0.76),
        mask: MASK_OBJECTS,
        flags: all_flags(),
        water: None,
    };
    let maps = check_caustics_map(&ctx, "tir", &instances, &positions, &normals, &map);
    assert_eq!(
        count_status(&maps.refracted, Status::TotalInternalReflection),
        3 * 81
    );
    assert_eq!(
        count_status(&maps.one_bounce, Status::TotalInternalReflection),
        3 * 81
    );
    // Everything is reflected (and rises into an empty sky).
    assert!(
        maps.reflected
            .iter()
            .all(|r| r.status() == Some(Status::Miss) && r.fresnel == 1.0)
    );
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn light_from_below_the_surface_enters_nowhere() {
    let ctx = Arc::new(validated_context());
    let water = flat_water(Vec2::ZERO, 0.0, 4.0, 9);
    let (vertices, indices) = grid_mesh(&water::generate(&water, 0.0));
    let instances = floor(Vec3::ZERO, -2.0);
    let positions: Vec<Vec4> = vertices.iter().map(|v| v.position().extend(1.0)).collect();
    let normals = vec![Vec4::Y; positions.len()];
    for (name, light) in [
        (
            "sun from below",
            LightDesc::directional(Vec3::new(0.2, 1.0, 0.1)),
        ),
        (
            "spot below",
            LightDesc::spot(Vec3::new(0.3, -1.0, 0.2), Vec3::Y),
        ),
    ] {
        let params = RefractedMeshParams {
            light,
            ior: Vec3::splat(1.33),
            mask: MASK_OBJECTS,
            shadow_culling: false,
            bounce: None,
        };
        let mesh = check_refracted_mesh(&ctx, name, &instances, &vertices, &indices, &params);
        assert!(
            mesh.vertices
                .iter()
                .all(|v| v.status() == Some(Status::FromBelow))
        );
        assert!(mesh.ratios.iter().all(|&r| r == 0.0));
        let map = CausticsMapParams {
            width: 9,
            height: 9,
            light,
            ior: Vec3::splat(1.33),
            mask: MASK_OBJECTS,
            flags: all_flags(),
            water: None,
        };
        let maps = check_caustics_map(&ctx, name, &instances, &positions, &normals, &map);
        for records in [&maps.refracted, &maps.one_bounce, &maps.reflected] {
            assert!(
                records
                    .iter()
                    .all(|r| r.status() == Some(Status::FromBelow))
            );
        }
    }
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn rays_that_miss_everything() {
    let ctx = Arc::new(validated_context());
    let (instances, grid, scene) = wavy_default_scene();
    let (vertices, indices) = grid_mesh(&grid);
    // A mask no instance has.
    let params = RefractedMeshParams {
        light: LightDesc::from_light(&scene.light),
        ior: Vec3::splat(1.33),
        mask: 0x4,
        shadow_culling: false,
        bounce: None,
    };
    let mesh = check_refracted_mesh(&ctx, "masked out", &instances, &vertices, &indices, &params);
    assert!(
        mesh.vertices
            .iter()
            .all(|v| v.status() == Some(Status::Miss))
    );
    assert!(
        mesh.vertices
            .iter()
            .all(|v| v.distance == 0.0 && v.instance == NO_HIT)
    );
    assert!(mesh.positions.iter().all(|p| p[3] == 0.0));
    assert!(mesh.ratios.iter().all(|&r| r == 0.0));
    let (positions, normals) = caustics_map(&grid, &scene.light, 24);
    let map = CausticsMapParams {
        width: 24,
        height: 24,
        light: params.light,
        ior: Vec3::splat(1.33),
        mask: 0x4,
        flags: all_flags(),
        water: None,
    };
    let maps = check_caustics_map(&ctx, "masked out", &instances, &positions, &normals, &map);
    let valid = positions.iter().filter(|p| p.w == 1.0).count();
    assert_eq!(count_status(&maps.refracted, Status::Miss), valid);
    assert_eq!(count_status(&maps.one_bounce, Status::NoBounce), valid);
    assert_eq!(count_status(&maps.reflected, Status::Miss), valid);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn one_valid_texel_and_none() {
    let ctx = Arc::new(validated_context());
    let instances = floor(Vec3::ZERO, -2.0);
    let mut positions = vec![Vec4::new(0.1, 0.0, 0.2, 0.0); 7 * 5];
    let normals = vec![Vec4::Y; positions.len()];
    let mut params = CausticsMapParams {
        width: 7,
        height: 5,
        light: LightDesc::directional(sun(60.0, 10.0)),
        ior: Vec3::new(1.32, 1.33, 1.34),
        mask: MASK_OBJECTS,
        flags: all_flags(),
        water: None,
    };
    let maps = check_caustics_map(
        &ctx,
        "no valid texel",
        &instances,
        &positions,
        &normals,
        &params,
    );
    for records in [&maps.refracted, &maps.one_bounce, &maps.reflected] {
        assert_eq!(records.len(), 3 * 35);
        assert!(
            records
                .iter()
                .all(|r| *r == CausticsMapHit::empty(Status::NoWater, 0.0))
        );
    }
    positions[23].w = 1.0;
    let maps = check_caustics_map(
        &ctx,
        "one valid texel",
        &instances,
        &positions,
        &normals,
        &params,
    );
    for c in 0..3 {
        for i in 0..35 {
            let r = maps.refracted[i + 35 * c];
            assert_eq!(r.is_hit(), i == 23, "texel {i} channel {c}");
        }
    }
    // A 1 x 1 map.
    params.width = 1;
    params.height = 1;
    let one = [positions[23]];
    let maps = check_caustics_map(&ctx, "1x1 map", &instances, &one, &normals[..1], &params);
    assert_eq!(maps.refracted.len(), 3);
    assert!(maps.refracted.iter().all(|r| r.is_hit()));
    assert_clean(Arc::into_inner(ctx).unwrap());
}
