//! Step 1's one-bounce rays: off a floor up to flat water (against the analytic answer), over
//! the default scene (default-like and adversarial), and bounces into their own surface dropped.

use std::sync::Arc;

use caustics_core::mesh::Mesh;
use caustics_core::shader_types::{LightDesc, Status};
use caustics_core::water;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_trace::workloads::{
    BounceParams, CausticsMapFlags, CausticsMapParams, RefractedMeshParams, RefractedMeshResult,
};
use caustics_trace::{CpuScene, InstanceDesc};
use glam::{Affine3A, DVec3, Vec2, Vec3, Vec4};

use crate::map_bar::check_caustics_map;
use crate::mesh_bar::check_refracted_mesh;
use crate::scenes::{
    analytic_refraction, count_status, flat_map, flat_water, floor, grid_mesh, sun, water_instance,
    wavy_default_scene,
};
use crate::{MASK_OBJECTS, MASK_WATER};

fn bounce_count(mesh: &RefractedMeshResult, status: Status) -> usize {
    mesh.bounce
        .as_ref()
        .unwrap()
        .vertices
        .iter()
        .filter(|r| r.status() == Some(status))
        .count()
}

/// Step 1's one-bounce rays under flat water over a floor, the water in the traced scene:
/// each bounce leaves the floor along the refracted direction mirrored (upward) and meets the
/// water from below, at the mirror image of the refracted path, or leaves past the water's
/// edge and misses; where a triangle's corners all meet the water, the bounce beam's bottom
/// is a copy of its top, so its ratio is the top's share of area across the refracted light,
/// |t.y|. Without the water's bit every bounce misses. GPU against the twin on every backend.
#[test]
fn one_bounce_rays_off_the_floor_stop_at_the_water() {
    let ctx = Arc::new(validated_context());
    let depth = 2.0;
    let water = flat_water(Vec2::ZERO, 0.0, 4.0, 17);
    let grid = water::generate(&water, 0.0);
    let (vertices, indices) = grid_mesh(&grid);
    let mut instances = floor(Vec3::ZERO, -depth);
    instances.push(water_instance(&grid));
    let sun_dir = sun(50.0, 30.0);
    let params = RefractedMeshParams {
        light: LightDesc::directional(sun_dir),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: Some(BounceParams {
            mask: MASK_OBJECTS | MASK_WATER,
        }),
    };
    let mesh = check_refracted_mesh(
        &ctx,
        "bounce to the water",
        &instances,
        &vertices,
        &indices,
        &params,
    );
    let (t_dir, transmittance) = analytic_refraction(sun_dir, 1.33);
    let up = DVec3::new(t_dir.x, -t_dir.y, t_dir.z);
    let bounce = mesh.bounce.as_ref().unwrap();
    let mut hits = 0;
    for (i, b) in bounce.vertices.iter().enumerate() {
        let p = vertices[i].position().as_dvec3();
        let floor_hit = p + t_dir * (depth as f64 / -t_dir.y);
        let surfaced = floor_hit + up * (depth as f64 / up.y);
        let inside = surfaced.x.abs() < 2.0 - 1e-3 && surfaced.z.abs() < 2.0 - 1e-3;
        let outside = surfaced.x.abs() > 2.0 + 1e-3 || surfaced.z.abs() > 2.0 + 1e-3;
        assert!(
            (Vec3::from(b.direction).as_dvec3() - up)
                .abs()
                .max_element()
                < 1e-5
        );
        assert!((b.transmittance as f64 - transmittance).abs() < 1e-5);
        let at = Vec4::from(bounce.positions[i]);
        if inside {
            hits += 1;
            assert_eq!(b.status(), Some(Status::Hit), "vertex {i}");
            assert_eq!(b.instance, 1, "vertex {i} surfaces at the water");
            assert!(
                (at.truncate().as_dvec3() - surfaced).abs().max_element() < 1e-5,
                "vertex {i}: bounce at {at}, expected {surfaced}"
            );
        } else if outside {
            assert_eq!(b.status(), Some(Status::Miss), "vertex {i}");
            assert_eq!(at, Vec4::from(mesh.positions[i]).truncate().extend(0.0));
        }
    }
    assert!(hits > 0 && bounce_count(&mesh, Status::Miss) > 0);
    let cos_t = -t_dir.y as f32;
    let mut full = 0;
    for (t, r) in bounce.ratios.iter().enumerate() {
        let all_hit = indices[3 * t..3 * t + 3]
            .iter()
            .all(|&v| bounce.vertices[v as usize].is_hit());
        if all_hit {
            full += 1;
            assert!(
                (r - cos_t).abs() < 1e-4 * cos_t,
                "bounce triangle {t} ratio {r}, expected {cos_t}"
            );
        } else {
            assert_eq!(*r, 0.0, "bounce triangle {t} with a corner that missed");
        }
    }
    assert!(full > 0);
    // Without the water's bit the bounces rise into an empty sky.
    let sky = RefractedMeshParams {
        bounce: Some(BounceParams { mask: MASK_OBJECTS }),
        ..params
    };
    let mesh = check_refracted_mesh(
        &ctx,
        "bounce to the sky",
        &instances,
        &vertices,
        &indices,
        &sky,
    );
    assert_eq!(bounce_count(&mesh, Status::Miss), vertices.len());
    assert!(
        mesh.bounce
            .as_ref()
            .unwrap()
            .ratios
            .iter()
            .all(|&r| r == 0.0)
    );
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// Step 1's one-bounce rays over the default scene's geometry: the default-like frame (sun,
/// shadow culling, the wavy water in the scene so bounces stop at it from below) and an
/// adversarial one: a low sun with a red IOR below 1 (dispersion, 3 channels; red reflects
/// totally at some vertices: no bounce), one vertex without a normal, shadow culling (the
/// walls shade the water: shadowed vertices bounce all the same) and bounce rays without the
/// water's bit (those rising out of the pool miss). The bounces off the rocks and the
/// terrain mirror about interpolated normals that differ from the facets', so a bounce about
/// the geometric normal would fail the direction bar.
#[test]
fn one_bounce_rays_over_the_default_scene_match_the_twin() {
    let ctx = Arc::new(validated_context());
    let (objects, grid, scene) = wavy_default_scene();
    let (mut vertices, indices) = grid_mesh(&grid);
    let mut instances = objects.clone();
    instances.push(water_instance(&grid));
    let params = RefractedMeshParams {
        light: LightDesc::from_light(&scene.light),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: true,
        bounce: Some(BounceParams {
            mask: MASK_OBJECTS | MASK_WATER,
        }),
    };
    let mesh = check_refracted_mesh(
        &ctx,
        "default bounce",
        &instances,
        &vertices,
        &indices,
        &params,
    );
    let surfaced = mesh
        .bounce
        .as_ref()
        .unwrap()
        .vertices
        .iter()
        .filter(|b| b.is_hit() && b.instance == objects.len() as u32)
        .count();
    eprintln!(
        "default bounce: {} hits ({surfaced} at the water), {} shadowed, {} misses",
        bounce_count(&mesh, Status::Hit),
        bounce_count(&mesh, Status::Shadowed),
        bounce_count(&mesh, Status::Miss)
    );
    assert!(surfaced > 0 && bounce_count(&mesh, Status::Shadowed) > 0);

    vertices[100].normal = Vec4::ZERO;
    let adversarial = RefractedMeshParams {
        light: LightDesc::directional(sun(30.0, 40.0)),
        ior: Vec3::new(0.87, 1.336, 1.343),
        bounce: Some(BounceParams { mask: MASK_OBJECTS }),
        ..params
    };
    let mesh = check_refracted_mesh(
        &ctx,
        "adversarial bounce",
        &instances,
        &vertices,
        &indices,
        &adversarial,
    );
    assert_eq!(mesh.channels, 3);
    let counts = Status::ALL.map(|s| (s, bounce_count(&mesh, s)));
    eprintln!("adversarial bounce statuses: {counts:?}");
    for s in [
        Status::Hit,
        Status::Miss,
        Status::NoBounce,
        Status::Shadowed,
    ] {
        assert!(bounce_count(&mesh, s) > 0, "no bounce with status {s:?}");
    }
    let bounce = mesh.bounce.as_ref().unwrap();
    let n = vertices.len();
    assert_eq!(bounce.vertices[100].status(), Some(Status::NoBounce));
    assert_eq!(bounce.positions[100], mesh.positions[100]);
    let mut into_surface = 0;
    for (j, (b, r)) in bounce.vertices.iter().zip(&mesh.vertices).enumerate() {
        let traced = matches!(r.status(), Some(Status::Hit | Status::Shadowed));
        match r.status() {
            // A refracted hit whose mirror ray the interpolated normal sends into its
            // surface: no bounce, and no light carried.
            _ if traced && b.status() == Some(Status::NoBounce) => {
                into_surface += 1;
                assert_eq!(b.transmittance, 0.0, "record {j}: into the surface");
            }
            Some(Status::Shadowed) => {
                assert!(b.status() == Some(Status::Shadowed) || b.status() == Some(Status::Miss));
                assert_eq!(b.transmittance, 0.0, "record {j}: shadowed");
            }
            Some(Status::Hit) => {
                assert!(b.is_hit() || b.status() == Some(Status::Miss), "record {j}");
                assert_eq!(b.transmittance, r.transmittance, "record {j}: carried");
            }
            _ => assert_eq!(b.status(), Some(Status::NoBounce), "record {j}: {r:?}"),
        }
        if j < n && b.status() == Some(Status::NoBounce) {
            assert_eq!(b.direction, [0.0; 3]);
        }
    }
    // A few, at the spheres' and the terrain's grazing facets.
    eprintln!("adversarial bounce: {into_surface} into their surfaces");
    assert!(
        into_surface < mesh.vertices.len() / 100,
        "{into_surface} into their surfaces"
    );
    // The interpolated normals matter: bounces whose mirror about the facet's normal is
    // another direction by far more than the bar.
    let oracle = CpuScene::new(instances.clone());
    let curved = (0..mesh.vertices.len())
        .filter(|&j| {
            let r = &mesh.vertices[j];
            if !(r.is_hit() || r.status() == Some(Status::Shadowed)) {
                return false;
            }
            let ray = caustics_trace::Ray {
                origin: vertices[j % n].position(),
                direction: Vec3::from(r.direction),
                t_min: 0.0,
                t_max: f32::INFINITY,
                mask: MASK_OBJECTS,
            };
            let hit = oracle.closest_hit(&ray).unwrap();
            let d = Vec3::from(r.direction);
            let facet = caustics_core::optics::reflect(d, hit.geometric_normal);
            (facet - Vec3::from(bounce.vertices[j].direction))
                .abs()
                .max_element()
                > 1e-3
        })
        .count();
    eprintln!("adversarial bounce: {curved} bounces off interpolated normals");
    assert!(curved > 100);
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// A floor whose interpolated normals tilt `tilt_deg` about +z from its facets' (+y), as a
/// smooth low-poly mesh's do, 2 m under flat water at y = 0.
fn tilted_normal_floor(tilt_deg: f32) -> InstanceDesc {
    let n = glam::Quat::from_rotation_z(-tilt_deg.to_radians()) * Vec3::Y;
    let y = -2.0;
    let positions = vec![
        Vec3::new(-20.0, y, -20.0),
        Vec3::new(20.0, y, -20.0),
        Vec3::new(20.0, y, 20.0),
        Vec3::new(-20.0, y, 20.0),
    ];
    let mesh = Mesh::new(
        "tilted floor",
        positions,
        Some(vec![n; 4]),
        Some(vec![0, 2, 1, 0, 3, 2]),
    )
    .unwrap();
    InstanceDesc {
        mesh: Arc::new(mesh),
        transform: Affine3A::IDENTITY,
        mask: MASK_OBJECTS,
    }
}

/// Where a smooth mesh's interpolated normal tilts so far from its facet that the mirror of
/// the arriving light points into the surface, no bounce leaves (caustics-reference's
/// `mirror_direction` drops it; before, the ray started into the floor and passed through
/// it). Under a sun at 80 degrees the refracted light arrives 7.5 degrees off the vertical:
/// a normal tilted 50 degrees toward it mirrors that light 17 degrees below the floor, every
/// texel and vertex `NoBounce` in step 3's map and step 1's bounce mesh; tilted 10 degrees
/// it mirrors it 62 degrees above, and every bounce leaves (and misses: nothing is above).
/// GPU against the twin on every backend.
#[test]
fn a_bounce_into_its_surface_is_dropped() {
    let ctx = Arc::new(validated_context());
    let (positions, normals) = flat_map();
    let grid = water::generate(&flat_water(Vec2::ZERO, 0.0, 4.0, 9), 0.0);
    let (vertices, indices) = grid_mesh(&grid);
    let light = LightDesc::directional(sun(80.0, 0.0));
    for (tilt, into) in [(50.0, true), (10.0, false)] {
        let instances = vec![tilted_normal_floor(tilt)];
        let name = format!("normals tilted {tilt}");
        let map = CausticsMapParams {
            width: 12,
            height: 12,
            light,
            ior: Vec3::splat(1.33),
            mask: MASK_OBJECTS,
            flags: CausticsMapFlags {
                one_bounce: true,
                ..CausticsMapFlags::default()
            },
            water: None,
        };
        let maps = check_caustics_map(&ctx, &name, &instances, &positions, &normals, &map);
        let mesh = check_refracted_mesh(
            &ctx,
            &name,
            &instances,
            &vertices,
            &indices,
            &RefractedMeshParams {
                light,
                ior: Vec3::splat(1.33),
                mask: MASK_OBJECTS,
                shadow_culling: false,
                bounce: Some(BounceParams { mask: MASK_OBJECTS }),
            },
        );
        assert_eq!(count_status(&maps.refracted, Status::Hit), 144, "{name}");
        let want = if into { Status::NoBounce } else { Status::Miss };
        assert_eq!(count_status(&maps.one_bounce, want), 144, "{name}: map");
        let bounce = mesh.bounce.as_ref().unwrap();
        let dropped = bounce
            .vertices
            .iter()
            .filter(|r| r.status() == Some(want))
            .count();
        assert_eq!(dropped, vertices.len(), "{name}: step 1");
        if into {
            assert!(
                bounce.ratios.iter().all(|&r| r == 0.0),
                "{name}: no bounce beams"
            );
        }
    }
    assert_clean(Arc::into_inner(ctx).unwrap());
}
