//! Steps 1 and 3 under wavy water over the default scene's geometry (sun and spot) against the
//! twin, with shadow culling (the walls shade the water) and dispersion (a mesh per channel).

use std::sync::Arc;

use caustics_core::scene::Light;
use caustics_core::shader_types::{LightDesc, Status};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_trace::CpuScene;
use caustics_trace::workloads::{
    CausticsMapFlags, CausticsMapParams, RefractedMeshParams, RefractedMeshResult,
    refracted_mesh_cpu,
};
use glam::{Vec3, Vec4};

use crate::MASK_OBJECTS;
use crate::map_bar::check_caustics_map;
use crate::mesh_bar::check_refracted_mesh;
use crate::scenes::{all_flags, caustics_map, count_status, grid_mesh, sun, wavy_default_scene};

#[test]
fn wavy_water_over_the_default_scene_refracts_like_the_twin() {
    let ctx = Arc::new(validated_context());
    let (instances, grid, scene) = wavy_default_scene();
    let (vertices, indices) = grid_mesh(&grid);
    let sun = RefractedMeshParams {
        light: LightDesc::from_light(&scene.light),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    let mesh = check_refracted_mesh(&ctx, "wavy sun", &instances, &vertices, &indices, &sun);
    // Waves focus and spread the light: ratios on both sides of the flat value |sun.y|.
    let flat = -sun.light.direction()[1];
    assert!(mesh.ratios.iter().any(|&r| r > 1.2 * flat));
    assert!(mesh.ratios.iter().any(|&r| r > 0.0 && r < 0.8 * flat));
    assert!(
        mesh.vertices.iter().all(|v| v.is_hit()),
        "the pool catches every ray"
    );
    let spot = RefractedMeshParams {
        light: LightDesc::spot(Vec3::new(0.5, 3.0, -0.4), Vec3::NEG_Y),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    check_refracted_mesh(&ctx, "wavy spot", &instances, &vertices, &indices, &spot);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn wavy_water_over_the_default_scene_traces_caustics_maps_like_the_twin() {
    let ctx = Arc::new(validated_context());
    let (instances, grid, scene) = wavy_default_scene();
    let (positions, normals) = caustics_map(&grid, &scene.light, 80);
    let params = CausticsMapParams {
        width: 80,
        height: 80,
        light: LightDesc::from_light(&scene.light),
        ior: Vec3::new(1.331, 1.336, 1.343),
        mask: MASK_OBJECTS,
        flags: all_flags(),
        water: None,
    };
    let maps = check_caustics_map(&ctx, "wavy sun", &instances, &positions, &normals, &params);
    assert_eq!(maps.channels, 3);
    // The walls above the water shade part of it, and reflected light lands on the walls.
    let shadowed = count_status(&maps.refracted, Status::Shadowed);
    let reflected_hits = count_status(&maps.reflected, Status::Hit);
    let bounce_hits = count_status(&maps.one_bounce, Status::Hit);
    eprintln!("shadowed {shadowed}, reflected hits {reflected_hits}, bounce hits {bounce_hits}");
    assert!(shadowed > 0 && reflected_hits > 0 && bounce_hits > 0);
    // Dispersion: the three channels land apart.
    let n = 80 * 80;
    let spread = (0..n)
        .filter(|&i| maps.refracted[i].is_hit() && maps.refracted[i + 2 * n].is_hit())
        .map(|i| (maps.refracted[i].position() - maps.refracted[i + 2 * n].position()).length())
        .fold(0.0f32, f32::max);
    assert!(spread > 1e-3, "red and blue land {spread} m apart");
    // Without culling and dispersion: one channel, nothing shadowed.
    let plain = CausticsMapParams {
        flags: CausticsMapFlags {
            one_bounce: false,
            reflected: true,
            dispersion: false,
            shadow_culling: false,
        },
        ..params
    };
    let maps = check_caustics_map(
        &ctx,
        "wavy sun plain",
        &instances,
        &positions,
        &normals,
        &plain,
    );
    assert_eq!(maps.channels, 1);
    assert!(maps.one_bounce.is_empty());
    assert_eq!(count_status(&maps.refracted, Status::Shadowed), 0);
    // A spot light above the pool.
    let spot_light = Light::Spot {
        position: Vec3::new(0.5, 3.0, -0.4),
        direction: Vec3::NEG_Y,
        cone_angle_deg: 50.0,
        intensity: Vec3::splat(100.0),
    };
    let (positions, normals) = caustics_map(&grid, &spot_light, 48);
    let spot = CausticsMapParams {
        width: 48,
        height: 48,
        light: LightDesc::from_light(&spot_light),
        ..params
    };
    check_caustics_map(&ctx, "wavy spot", &instances, &positions, &normals, &spot);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// Step 1's shadow culling on the default pool: the water next to the walls the sun comes
/// over (+x and -z, 0.6 m above the water) is shadowed; those vertices keep their hits and
/// ratios but carry no light, every other vertex is as without culling, and every backend
/// agrees with the twin vertex by vertex.
#[test]
fn shadow_culling_marks_the_water_the_walls_shade() {
    let ctx = Arc::new(validated_context());
    let (instances, grid, scene) = wavy_default_scene();
    let (vertices, indices) = grid_mesh(&grid);
    let params = RefractedMeshParams {
        light: LightDesc::from_light(&scene.light),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: true,
        bounce: None,
    };
    let culled = check_refracted_mesh(
        &ctx,
        "shadow culling",
        &instances,
        &vertices,
        &indices,
        &params,
    );
    let plain = refracted_mesh_cpu(
        &CpuScene::new(instances.clone()),
        &vertices,
        &indices,
        &RefractedMeshParams {
            shadow_culling: false,
            ..params
        },
    );
    assert_eq!(
        culled.positions, plain.positions,
        "culling keeps the refracted mesh"
    );
    assert_eq!(
        culled.ratios, plain.ratios,
        "culling keeps the compression ratios"
    );
    let mut shadowed = 0;
    for (i, (c, p)) in culled.vertices.iter().zip(&plain.vertices).enumerate() {
        if c.status() == Some(Status::Shadowed) {
            shadowed += 1;
            assert!(p.is_hit(), "vertex {i}: only hits are culled");
            assert_eq!(
                c.transmittance, 0.0,
                "vertex {i}: a shadowed vertex carries no light"
            );
            let at = vertices[i].position();
            // The walls' shadow on the water: 0.6 m x (0.30 / 0.77) = 0.23 m from the +x wall
            // and 0.6 m x (0.57 / 0.77) = 0.44 m from the -z wall, waves aside.
            assert!(
                at.x > 3.6 || at.z < -3.4,
                "vertex {i} at {at} is shadowed away from the walls"
            );
        } else {
            assert_eq!(c, p, "vertex {i}: a lit vertex is as without culling");
        }
    }
    let near_walls = vertices
        .iter()
        .filter(|v| v.position().x > 3.85 || v.position().z < -3.7)
        .count();
    assert!(
        shadowed >= near_walls,
        "{shadowed} shadowed vertices, fewer than the {near_walls} right next to the walls"
    );
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// Dispersion: step 1 refracts one mesh per RGB channel (GPU against the twin channel by
/// channel), each exactly the mesh a run with that channel's IOR alone gives, and the
/// channels land apart. Shadow culling is on (one shadow ray per vertex serves all three),
/// and a second light makes the channels' statuses differ: under a low sun with a red IOR
/// below 1, red meets total internal reflection where green and blue refract, so those
/// vertices must still get their shadow ray.
#[test]
fn dispersion_refracts_one_mesh_per_channel() {
    let ctx = Arc::new(validated_context());
    let (instances, grid, scene) = wavy_default_scene();
    let (vertices, indices) = grid_mesh(&grid);
    let oracle = CpuScene::new(instances.clone());
    let ior = Vec3::new(1.331, 1.336, 1.343);
    let params = RefractedMeshParams {
        light: LightDesc::from_light(&scene.light),
        ior,
        mask: MASK_OBJECTS,
        shadow_culling: true,
        bounce: None,
    };
    assert_eq!(params.channels(), 3);
    assert_eq!(
        RefractedMeshParams {
            ior: Vec3::splat(1.336),
            ..params
        }
        .channels(),
        1,
        "equal IORs are one channel"
    );
    let mesh = check_refracted_mesh(
        &ctx,
        "dispersive sun",
        &instances,
        &vertices,
        &indices,
        &params,
    );
    assert_eq!(mesh.channels, 3);
    let (v, t) = (vertices.len(), indices.len() / 3);
    assert_eq!((mesh.vertices.len(), mesh.ratios.len()), (3 * v, 3 * t));
    for c in 0..3 {
        let single = refracted_mesh_cpu(
            &oracle,
            &vertices,
            &indices,
            &RefractedMeshParams {
                ior: Vec3::splat(ior[c]),
                ..params
            },
        );
        assert_eq!(single.channels, 1);
        assert!(
            mesh.channel(c as u32) == single,
            "channel {c} is not the mesh of its IOR alone"
        );
    }
    // The channels land apart (about 3 mm at the pool's depth for this sun), and their
    // compression ratios differ where the waves focus.
    let (red, blue) = (mesh.channel(0), mesh.channel(2));
    let spread = red
        .positions
        .iter()
        .zip(&blue.positions)
        .filter(|(r, b)| r[3] == 1.0 && b[3] == 1.0)
        .map(|(r, b)| (Vec4::from(*r) - Vec4::from(*b)).truncate().length())
        .fold(0.0f32, f32::max);
    assert!(spread > 1e-3, "red and blue land at most {spread} m apart");
    assert!(
        red.ratios.iter().zip(&blue.ratios).any(|(r, b)| r != b),
        "red and blue have the same compression ratios"
    );
    let shadowed = |m: &RefractedMeshResult| {
        m.vertices
            .iter()
            .map(|r| r.status() == Some(Status::Shadowed))
            .collect::<Vec<_>>()
    };
    assert!(
        shadowed(&red).iter().any(|&s| s),
        "the walls shade some water"
    );
    assert_eq!(
        shadowed(&red),
        shadowed(&blue),
        "one shadow ray per vertex for every channel"
    );

    // A low sun (incidence about 60 degrees, the waves' slopes around it) with a red IOR
    // below 1 (critical angle 60.4 degrees): some vertices reflect red totally and refract
    // green and blue.
    let split = RefractedMeshParams {
        light: LightDesc::directional(sun(30.0, 40.0)),
        ior: Vec3::new(0.87, 1.336, 1.343),
        ..params
    };
    let mesh = check_refracted_mesh(
        &ctx,
        "red total internal reflection",
        &instances,
        &vertices,
        &indices,
        &split,
    );
    let tir = |c: u32| {
        mesh.channel(c)
            .vertices
            .iter()
            .filter(|r| r.status() == Some(Status::TotalInternalReflection))
            .count()
    };
    // Vertices where red reflects totally and blue refracts into light: their shadow ray
    // was traced for blue's sake.
    let (red, blue) = (mesh.channel(0), mesh.channel(2));
    let lit_blue_only = red
        .vertices
        .iter()
        .zip(&blue.vertices)
        .filter(|(r, b)| r.status() == Some(Status::TotalInternalReflection) && b.is_hit())
        .count();
    eprintln!(
        "red TIR at {} vertices, blue at {}; lit in blue alone {lit_blue_only}",
        tir(0),
        tir(2)
    );
    assert!(
        tir(0) > 0 && tir(0) < v,
        "red reflects totally at {} vertices",
        tir(0)
    );
    assert_eq!(tir(2), 0, "blue refracts everywhere");
    assert!(lit_blue_only > 0, "no vertex is lit in blue alone");
    assert_clean(Arc::into_inner(ctx).unwrap());
}
