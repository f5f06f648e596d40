//! Step 3's one-bounce rays with the water in the traced scene: leaving flat water (against the
//! analytic answer, also mirrored back in past the critical angle) and wavy water like the
//! twin, the water's normals also from a buffer of their own.

use std::sync::Arc;

use caustics_core::optics::fresnel_dielectric;
use caustics_core::scene::primitives::plane;
use caustics_core::shader_types::{LightDesc, Status, WaterVertex};
use caustics_core::water;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{MemoryLocation, vk};
use caustics_trace::workloads::{
    CausticsMapFlags, CausticsMapParams, CausticsMapTrace, SceneAttributes, WaterCrossing,
    caustics_map_cpu,
};
use caustics_trace::{CpuScene, InstanceDesc};
use glam::{Affine3A, DVec3, Vec2, Vec3};

use crate::map_bar::{assert_backends_match, check_caustics_map};
use crate::scenes::{
    all_flags, analytic_refraction, caustics_map, count_status, flat_map, flat_water, floor, sun,
    water_instance, wavy_default_scene,
};
use crate::{MASK_OBJECTS, MASK_WATER, gpu_tracers};

/// A wide plane at height `y` (normal +y), tilted `tilt_deg` about +z (toward -x), for the
/// one-bounce tests of step 3.
fn tilted_plane(y: f32, tilt_deg: f32) -> InstanceDesc {
    InstanceDesc {
        mesh: Arc::new(plane()),
        transform: Affine3A::from_scale_rotation_translation(
            Vec3::new(40.0, 1.0, 40.0),
            glam::Quat::from_rotation_z(tilt_deg.to_radians()),
            Vec3::new(0.0, y, 0.0),
        ),
        mask: MASK_OBJECTS,
    }
}

/// Where the ray `o + s d` (s > 0) meets the plane through `q` with normal `n`.
fn plane_hit(o: DVec3, d: DVec3, q: DVec3, n: DVec3) -> DVec3 {
    o + d * ((q - o).dot(n) / d.dot(n))
}

/// Step 3's one-bounce rays with the water surface in the traced scene
/// (`CausticsMapParams::water`): flat water at y = 0, 20 m wide, over a floor at y = -2 and
/// under a ceiling at y = 1.5. Each bounce leaves the floor along the refracted direction
/// mirrored, meets the water from below at the mirror image of the refracted path, refracts
/// out along the sun's direction mirrored and lands on the ceiling: position, distance (the
/// bounce's path in the water alone, depth / cos theta_t; the refracted ray's is its
/// parent's) and Fresnel factor (T_in T_out, which
/// reciprocity makes T_in^2) against the analytic answer. Without `water` the bounce runs
/// straight through to the ceiling with its whole length as distance. A floor tilted 30
/// degrees under a high sun sends every bounce past the critical angle: mirrored back into
/// the water, it lands on the floor again, its distance both legs, its Fresnel factor T_in.
/// GPU against the twin on every backend.
#[test]
fn one_bounce_caustics_map_rays_leave_the_water() {
    let ctx = Arc::new(validated_context());
    let (depth, ceiling) = (2.0, 1.5);
    let grid = water::generate(&flat_water(Vec2::ZERO, 0.0, 20.0, 9), 0.0);
    let mut instances = floor(Vec3::ZERO, -depth);
    instances.push(tilted_plane(ceiling, 0.0));
    instances.push(water_instance(&grid));
    let (positions, normals) = flat_map();
    let sun_dir = sun(50.0, 30.0);
    let flags = CausticsMapFlags {
        one_bounce: true,
        ..CausticsMapFlags::default()
    };
    let crossing = WaterCrossing {
        instance: 2,
        mask: MASK_WATER,
    };
    let params = CausticsMapParams {
        width: 12,
        height: 12,
        light: LightDesc::directional(sun_dir),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        flags,
        water: Some(crossing),
    };
    let maps = check_caustics_map(&ctx, "leaving", &instances, &positions, &normals, &params);
    let (t, t_in) = analytic_refraction(sun_dir, 1.33);
    let cos_t = -t.y;
    let t_out = 1.0 - fresnel_dielectric(cos_t as f32, 1.33, 1.0) as f64;
    assert!(
        (t_out - t_in).abs() < 1e-6,
        "reciprocity: {t_out} vs {t_in}"
    );
    let (d, depth64) = (sun_dir.as_dvec3().normalize(), depth as f64);
    let mirror = |v: DVec3| DVec3::new(v.x, -v.y, v.z);
    for (i, r) in maps.one_bounce.iter().enumerate() {
        let p = positions[i].truncate().as_dvec3();
        let f = p + t * (depth64 / cos_t);
        let w = f + mirror(t) * (depth64 / cos_t);
        let expect = w + mirror(d) * (ceiling as f64 / -d.y);
        assert_eq!(r.status(), Some(Status::Hit), "texel {i}");
        assert_eq!(r.instance, 1, "texel {i} lands on the ceiling");
        let err = (r.position().as_dvec3() - expect).abs().max_element();
        assert!(
            err < 1e-4,
            "texel {i} lands at {:?}, not {expect}",
            r.position
        );
        let length = depth64 / cos_t;
        assert!(
            (r.distance as f64 - length).abs() < 1e-4 * length,
            "texel {i}: distance {} vs the bounce's path in the water {length}",
            r.distance
        );
        assert!(
            (r.fresnel as f64 - t_in * t_out).abs() < 1e-5,
            "texel {i}: Fresnel {} vs T_in T_out {}",
            r.fresnel,
            t_in * t_out
        );
    }
    // Without the water crossing: straight on, the whole length, no second Fresnel factor.
    let through = CausticsMapParams {
        water: None,
        ..params
    };
    let maps = check_caustics_map(&ctx, "through", &instances, &positions, &normals, &through);
    for (i, r) in maps.one_bounce.iter().enumerate() {
        let p = positions[i].truncate().as_dvec3();
        let f = p + t * (depth64 / cos_t);
        let length = (depth64 + ceiling as f64) / cos_t;
        let expect = f + mirror(t) * length;
        assert_eq!(r.instance, 1, "texel {i}");
        assert!((r.position().as_dvec3() - expect).abs().max_element() < 1e-4);
        assert!((r.distance as f64 - length).abs() < 1e-4 * length);
        assert!((r.fresnel as f64 - t_in).abs() < 1e-5);
    }
    // Total internal reflection: a 5 m tile tilted 30 degrees toward -x under a sun at 80
    // degrees mirrors the refracted rays to 52 degrees from the vertical, past the critical
    // 48.8; the water mirrors them back down, past the tile, onto a floor at y = -4.
    let tilt = 30.0f32;
    let tile = InstanceDesc {
        mesh: Arc::new(plane()),
        transform: Affine3A::from_scale_rotation_translation(
            Vec3::new(5.0, 1.0, 5.0),
            glam::Quat::from_rotation_z(tilt.to_radians()),
            Vec3::new(0.0, -depth, 0.0),
        ),
        mask: MASK_OBJECTS,
    };
    let instances = vec![
        tile,
        tilted_plane(ceiling, 0.0),
        tilted_plane(-4.0, 0.0),
        water_instance(&grid),
    ];
    let high_sun = sun(80.0, 0.0);
    let tir = CausticsMapParams {
        light: LightDesc::directional(high_sun),
        water: Some(WaterCrossing {
            instance: 3,
            ..crossing
        }),
        ..params
    };
    let maps = check_caustics_map(
        &ctx,
        "mirrored back",
        &instances,
        &positions,
        &normals,
        &tir,
    );
    let (t, t_in) = analytic_refraction(high_sun, 1.33);
    let floor_q = DVec3::new(0.0, -depth64, 0.0);
    let floor_n = DVec3::new(
        -(tilt as f64).to_radians().sin(),
        (tilt as f64).to_radians().cos(),
        0.0,
    );
    for (i, r) in maps.one_bounce.iter().enumerate() {
        let p = positions[i].truncate().as_dvec3();
        let f = plane_hit(p, t, floor_q, floor_n);
        let up = t - floor_n * (2.0 * t.dot(floor_n));
        assert!(
            up.y < (1.0 - 1.0 / (1.33f64 * 1.33)).sqrt(),
            "past the critical angle"
        );
        let w = plane_hit(f, up, DVec3::ZERO, DVec3::Y);
        let down = mirror(up);
        let g = plane_hit(w, down, DVec3::new(0.0, -4.0, 0.0), DVec3::Y);
        assert_eq!(r.status(), Some(Status::Hit), "texel {i}");
        assert_eq!(r.instance, 2, "texel {i} lands on the floor");
        let scale = g.abs().max_element().max(1.0);
        assert!(
            (r.position().as_dvec3() - g).abs().max_element() < 1e-4 * scale,
            "texel {i} lands at {:?}, not {g}",
            r.position
        );
        let length = (w - f).length() + (g - w).length();
        assert!(
            (r.distance as f64 - length).abs() < 1e-4 * length,
            "texel {i}: distance {} vs both legs {length}",
            r.distance
        );
        assert!(
            (r.fresnel as f64 - t_in).abs() < 1e-5,
            "texel {i}: Fresnel {}",
            r.fresnel
        );
    }
    assert_clean(Arc::into_inner(ctx).unwrap());
}

/// The one-bounce rays over the default scene's pool under wavy water, the water in the
/// traced scene, with dispersion: each channel leaves the water with its own IOR, some
/// bounces land on the walls above the water and some are mirrored back in, all as the twin.
/// Then the water's shading normals come from a buffer of their own
/// (`SceneAttributes::use_vertices`, as the GPU frame reads each frame's water): with the
/// normals tilted 10 degrees there the records match the twin of a water mesh with those
/// normals, and differ from it without the buffer.
#[test]
fn one_bounce_caustics_map_leaves_wavy_water_like_the_twin() {
    let ctx = Arc::new(validated_context());
    let (mut instances, grid, scene) = wavy_default_scene();
    let water_index = instances.len() as u32;
    instances.push(water_instance(&grid));
    let (positions, normals) = caustics_map(&grid, &scene.light, 64);
    let params = CausticsMapParams {
        width: 64,
        height: 64,
        light: LightDesc::from_light(&scene.light),
        ior: Vec3::new(1.331, 1.336, 1.343),
        mask: MASK_OBJECTS,
        flags: all_flags(),
        water: Some(WaterCrossing {
            instance: water_index,
            mask: MASK_WATER,
        }),
    };
    let maps = check_caustics_map(
        &ctx,
        "wavy leaving",
        &instances,
        &positions,
        &normals,
        &params,
    );
    assert_eq!(maps.channels, 3);
    let height = scene.water.height;
    let above = maps
        .one_bounce
        .iter()
        .filter(|r| r.is_hit() && r.position[1] > height + 0.05)
        .count();
    let hits = count_status(&maps.one_bounce, Status::Hit);
    eprintln!("{hits} one-bounce hits, {above} above the water");
    assert!(
        above > 0 && hits > above,
        "{hits} hits, {above} above the water"
    );

    // The water's normals from a buffer of their own.
    let tilt = glam::Quat::from_rotation_z(10f32.to_radians());
    let mut tilted = grid.clone();
    for n in &mut tilted.normals {
        *n = tilt * *n;
    }
    let mut tilted_instances = instances.clone();
    *tilted_instances.last_mut().unwrap() = water_instance(&tilted);
    let plain = CausticsMapParams {
        flags: CausticsMapFlags {
            one_bounce: true,
            ..CausticsMapFlags::default()
        },
        ior: Vec3::splat(1.33),
        ..params
    };
    let want = caustics_map_cpu(
        &CpuScene::new(tilted_instances),
        &positions,
        &normals,
        &plain,
    );
    let untilted = caustics_map_cpu(
        &CpuScene::new(instances.clone()),
        &positions,
        &normals,
        &plain,
    );
    let moved = want
        .one_bounce
        .iter()
        .zip(&untilted.one_bounce)
        .filter(|(a, b)| a.status != b.status || a.position != b.position)
        .count();
    assert!(moved > 100, "the tilt moves {moved} bounce records");
    let mut attributes = SceneAttributes::new(&ctx, &instances).unwrap();
    let buffer = ctx
        .create_buffer_with_data(
            &WaterVertex::from_grid(&tilted),
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "tilted water vertices",
        )
        .unwrap();
    attributes.use_vertices(&ctx, water_index, &buffer).unwrap();
    assert_backends_match(
        &ctx,
        "tilted water",
        &instances,
        &attributes,
        (&positions, &normals),
        &plain,
        &want,
    );
    let mut workload = CausticsMapTrace::new(&ctx).unwrap();
    // Bad requests name the problem.
    let e = attributes
        .use_vertices(&ctx, water_index + 1, &buffer)
        .unwrap_err()
        .to_string();
    assert!(e.contains("instance"), "{e}");
    let small = ctx
        .create_buffer(
            64,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "two water vertices",
        )
        .unwrap();
    let e = attributes
        .use_vertices(&ctx, water_index, &small)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("64 bytes") && e.contains("two water vertices"),
        "{e}"
    );
    let tracer = gpu_tracers(&ctx, &instances).remove(0);
    for (water, needle) in [
        (
            WaterCrossing {
                instance: water_index,
                mask: MASK_OBJECTS,
            },
            "share no bit",
        ),
        (
            WaterCrossing {
                instance: water_index,
                mask: 0,
            },
            "non-zero",
        ),
        (
            WaterCrossing {
                instance: water_index + 1,
                mask: MASK_WATER,
            },
            "CausticsMapParams::water",
        ),
    ] {
        let e = workload
            .run(
                tracer.as_ref(),
                &attributes,
                &positions,
                &normals,
                &CausticsMapParams {
                    water: Some(water),
                    ..plain
                },
            )
            .unwrap_err()
            .to_string();
        assert!(e.contains(needle), "{e}");
    }
    drop((tracer, workload, attributes, buffer, small));
    assert_clean(Arc::into_inner(ctx).unwrap());
}
