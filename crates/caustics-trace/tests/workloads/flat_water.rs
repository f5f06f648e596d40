//! Steps 1 and 3 under flat water over a floor, at the origin and near 1e4: against the twin
//! and against the analytic hit points, compression ratios and Fresnel factors.

use std::sync::Arc;

use caustics_core::optics::fresnel_dielectric;
use caustics_core::shader_types::{LightDesc, Status};
use caustics_core::water;
use caustics_gpu::Context;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_trace::workloads::{CausticsMapParams, RefractedMeshParams};
use glam::{Vec2, Vec3, Vec4};

use crate::MASK_OBJECTS;
use crate::map_bar::check_caustics_map;
use crate::mesh_bar::check_refracted_mesh;
use crate::scenes::{all_flags, analytic_refraction, flat_water, floor, grid_mesh, sun};

/// Flat water at height `h` over a floor at `h - depth`, at an offset from the origin:
/// steps 1 and 3 against the twin and against the analytic answers.
fn flat_water_over_a_floor(ctx: &Arc<Context>, name: &str, offset: Vec3) {
    let depth = 2.0;
    let water = flat_water(Vec2::new(offset.x, offset.z), offset.y, 4.0, 17);
    let grid = water::generate(&water, 0.0);
    let (vertices, indices) = grid_mesh(&grid);
    let instances = floor(offset, offset.y - depth);
    let sun_dir = sun(50.0, 30.0);
    let params = RefractedMeshParams {
        light: LightDesc::directional(sun_dir),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    let mesh = check_refracted_mesh(ctx, name, &instances, &vertices, &indices, &params);
    let (t_dir, transmittance) = analytic_refraction(sun_dir, 1.33);
    for (i, v) in mesh.vertices.iter().enumerate() {
        assert_eq!(v.status(), Some(Status::Hit), "{name}: vertex {i}");
        let p = vertices[i].position().as_dvec3();
        let expect = p + t_dir * (depth as f64 / -t_dir.y);
        let got = Vec4::from(mesh.positions[i]).truncate().as_dvec3();
        let scale = p.abs().max_element().max(1.0);
        assert!(
            (got - expect).abs().max_element() < 1e-5 * scale,
            "{name}: vertex {i} lands at {got}, expected {expect}"
        );
        assert!(
            (v.transmittance as f64 - transmittance).abs() < 1e-5,
            "{name}: vertex {i} transmittance {}",
            v.transmittance
        );
    }
    // Parallel rays onto a parallel floor: the landed triangle is a copy of the water
    // triangle, so r is the light-perpendicular share of its area, |sun.y|.
    for (t, r) in mesh.ratios.iter().enumerate() {
        assert!(
            (r - -sun_dir.y).abs() < 1e-4 * -sun_dir.y,
            "{name}: triangle {t} ratio {r}, expected {}",
            -sun_dir.y
        );
    }
    // Step 3 on a hand-made map of the same water: every texel valid, normal up.
    let size = 12u32;
    let mut positions = Vec::new();
    for y in 0..size {
        for x in 0..size {
            let u = Vec2::new(x as f32 + 0.5, y as f32 + 0.5) / size as f32 - 0.5;
            positions.push((offset + Vec3::new(4.0 * u.x, 0.0, 4.0 * u.y)).extend(1.0));
        }
    }
    let normals = vec![Vec4::new(0.0, 1.0, 0.0, 0.0); positions.len()];
    let map_params = CausticsMapParams {
        width: size,
        height: size,
        light: LightDesc::directional(sun_dir),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        flags: all_flags(),
        water: None,
    };
    let maps = check_caustics_map(ctx, name, &instances, &positions, &normals, &map_params);
    assert_eq!(maps.channels, 1, "{name}: equal IORs give one channel");
    let reflectance = fresnel_dielectric(-sun_dir.y, 1.0, 1.33);
    for (i, r) in maps.refracted.iter().enumerate() {
        assert_eq!(r.status(), Some(Status::Hit), "{name}: texel {i}");
        let p = positions[i].truncate().as_dvec3();
        let expect = p + t_dir * (depth as f64 / -t_dir.y);
        let scale = p.abs().max_element().max(1.0);
        assert!(
            (r.position().as_dvec3() - expect).abs().max_element() < 1e-5 * scale,
            "{name}: texel {i} lands at {:?}, expected {expect}",
            r.position
        );
        assert!(
            (r.normal() - Vec3::Y).length() < 1e-6,
            "{name}: texel {i} normal"
        );
        assert!(
            (r.fresnel as f64 - transmittance).abs() < 1e-5,
            "{name}: texel {i} Fresnel {}",
            r.fresnel
        );
        // The bounce leaves the floor upward and meets nothing; the reflection too.
        assert_eq!(
            maps.one_bounce[i].status(),
            Some(Status::Miss),
            "{name}: texel {i}"
        );
        assert_eq!(maps.one_bounce[i].fresnel, r.fresnel, "{name}: texel {i}");
        assert_eq!(
            maps.reflected[i].status(),
            Some(Status::Miss),
            "{name}: texel {i}"
        );
        assert!(
            (maps.reflected[i].fresnel - reflectance).abs() < 1e-6,
            "{name}: texel {i} reflected Fresnel {}",
            maps.reflected[i].fresnel
        );
    }
}

/// Where the flat water lies: its centre (the floor is 2 m below it).
struct Case {
    name: &'static str,
    offset: Vec3,
}

const CASES: &[Case] = &[
    Case {
        name: "flat water",
        offset: Vec3::ZERO,
    },
    // Coordinates near 1e4 keep their precision.
    Case {
        name: "flat water at 1e4",
        offset: Vec3::new(1.0e4, 2.0e3, -1.0e4),
    },
];

/// Every case on a context of its own, which ends clean.
#[test]
fn flat_water_over_a_floor_matches_the_twin_and_the_analytic_answer() {
    for case in CASES {
        let ctx = Arc::new(validated_context());
        flat_water_over_a_floor(&ctx, case.name, case.offset);
        assert_clean(Arc::into_inner(ctx).unwrap());
    }
}
