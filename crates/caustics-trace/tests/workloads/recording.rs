//! The workloads frame after frame: instances that move between frames, outputs that grow and
//! shrink, and a record into the caller's command buffer from device buffers.

use std::sync::Arc;

use caustics_core::shader_types::LightDesc;
use caustics_core::water;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{MemoryLocation, TraceBackend, vk};
use caustics_trace::workloads::{
    CausticsMapFlags, CausticsMapParams, CausticsMapResult, CausticsMapTrace, RefractedMesh,
    RefractedMeshInputs, RefractedMeshParams, SceneAttributes, caustics_map_cpu,
    refracted_mesh_cpu,
};
use caustics_trace::{CpuScene, InstanceDesc, SceneOptions, TraceChoice, create_tracer};
use glam::{Affine3A, Vec2, Vec3, Vec4};

use crate::map_bar::assert_maps_agree;
use crate::mesh_bar::assert_meshes_agree;
use crate::scenes::{flat_water, floor, grid_mesh, sun};
use crate::{MASK_OBJECTS, close, gpu_tracers};

#[test]
fn moved_instances_move_hits_and_normals() {
    let ctx = Arc::new(validated_context());
    let place = |angle: f32, x: f32| {
        Affine3A::from_scale_rotation_translation(
            Vec3::splat(0.8),
            glam::Quat::from_euler(glam::EulerRot::XYZ, 0.4, angle, 0.2),
            Vec3::new(x, -1.0, 0.1),
        )
    };
    let mut instances = floor(Vec3::ZERO, -2.0);
    instances.push(InstanceDesc {
        mesh: Arc::new(caustics_core::scene::primitives::sphere(10)),
        transform: place(0.0, -0.6),
        mask: MASK_OBJECTS,
    });
    let water = flat_water(Vec2::ZERO, 0.0, 3.0, 24);
    let (vertices, indices) = grid_mesh(&water::generate(&water, 0.0));
    let positions: Vec<Vec4> = vertices.iter().map(|v| v.position().extend(1.0)).collect();
    let normals = vec![Vec4::Y; positions.len()];
    let light = LightDesc::directional(sun(55.0, 200.0));
    let mesh_params = RefractedMeshParams {
        light,
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    let map_params = CausticsMapParams {
        width: 24,
        height: 24,
        light,
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        flags: CausticsMapFlags {
            one_bounce: true,
            ..CausticsMapFlags::default()
        },
        water: None,
    };
    let mut mesh = RefractedMesh::new(&ctx).unwrap();
    let mut maps = CausticsMapTrace::new(&ctx).unwrap();
    for mut tracer in gpu_tracers(&ctx, &instances) {
        let b = tracer.backend();
        let mut oracle = CpuScene::new(instances.clone());
        let mut attributes = SceneAttributes::new(&ctx, &instances).unwrap();
        let mut before: Option<CausticsMapResult> = None;
        for (frame, transform) in [place(0.0, -0.6), place(1.1, 0.5)].into_iter().enumerate() {
            let moved = [instances[0].transform, transform];
            tracer.update_transforms(&moved).unwrap();
            attributes.update_transforms(&ctx, &moved).unwrap();
            oracle.update_transforms(&moved).unwrap();
            let name = format!("moved frame {frame} [{b}]");
            let got = mesh
                .run(tracer.as_ref(), None, &vertices, &indices, &mesh_params)
                .unwrap();
            let want = refracted_mesh_cpu(&oracle, &vertices, &indices, &mesh_params);
            assert_meshes_agree(&name, &vertices, &indices, &light, &got, &want);
            let got = maps
                .run(
                    tracer.as_ref(),
                    &attributes,
                    &positions,
                    &normals,
                    &map_params,
                )
                .unwrap();
            let want = caustics_map_cpu(&oracle, &positions, &normals, &map_params);
            assert_maps_agree(&name, &got, &want);
            let on_sphere = got.refracted.iter().filter(|r| r.instance == 1).count();
            assert!(
                on_sphere > 10,
                "{name}: {on_sphere} texels land on the sphere"
            );
            if let Some(before) = &before {
                let moved_normals = before
                    .refracted
                    .iter()
                    .zip(&got.refracted)
                    .filter(|(a, b)| a.instance == 1 && b.instance == 1)
                    .filter(|(a, b)| (a.normal() - b.normal()).length() > 0.1)
                    .count();
                assert!(moved_normals > 0, "{name}: the sphere's normals turned");
            }
            before = Some(got);
        }
    }
    drop((mesh, maps));
    assert_clean(Arc::into_inner(ctx).unwrap());
}

#[test]
fn outputs_grow_and_recording_into_a_caller_command_buffer_reads_device_buffers() {
    let ctx = Arc::new(validated_context());
    let instances = floor(Vec3::ZERO, -2.0);
    let tracer = create_tracer(
        Some(&ctx),
        TraceChoice::Backend(TraceBackend::ComputeBvh),
        &instances,
        &SceneOptions::default(),
    )
    .unwrap();
    let oracle = CpuScene::new(instances.clone());
    let mut workload = RefractedMesh::new(&ctx).unwrap();
    let params = RefractedMeshParams {
        light: LightDesc::directional(sun(40.0, 70.0)),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    // Small, then larger, then small again: the buffers grow and the prefix stays right.
    for resolution in [3, 12, 5] {
        let water = flat_water(Vec2::ZERO, 0.0, 3.0, resolution);
        let (vertices, indices) = grid_mesh(&water::generate(&water, 0.0));
        let got = workload
            .run(tracer.as_ref(), None, &vertices, &indices, &params)
            .unwrap();
        let want = refracted_mesh_cpu(&oracle, &vertices, &indices, &params);
        assert_meshes_agree(
            &format!("resolution {resolution}"),
            &vertices,
            &indices,
            &params.light,
            &got,
            &want,
        );
    }
    // The caller's own device-local buffers and command buffer.
    let water = flat_water(Vec2::ZERO, 0.0, 3.0, 6);
    let (vertices, indices) = grid_mesh(&water::generate(&water, 0.0));
    let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
    let vb = ctx
        .create_buffer_with_data(
            &vertices,
            usage,
            MemoryLocation::GpuOnly,
            "test water vertices",
        )
        .unwrap();
    let ib = ctx
        .create_buffer_with_data(
            &indices,
            usage,
            MemoryLocation::GpuOnly,
            "test water indices",
        )
        .unwrap();
    let inputs = RefractedMeshInputs {
        vertices: &vb,
        indices: &ib,
        vertex_count: vertices.len() as u32,
        triangle_count: (indices.len() / 3) as u32,
        params,
        attributes: None,
    };
    let ratios: Vec<f32> = {
        let w = &mut workload;
        let t = tracer.as_ref();
        let out = ctx
            .submit_and_wait("test frame", move |cmd| w.record(cmd, t, &inputs))
            .unwrap()
            .unwrap();
        assert_eq!(out.triangle_count, inputs.triangle_count);
        ctx.read_back::<f32>(out.ratios).unwrap()[..indices.len() / 3].to_vec()
    };
    let want = refracted_mesh_cpu(&oracle, &vertices, &indices, &params);
    assert_eq!(ratios.len(), want.ratios.len());
    for (g, w) in ratios.iter().zip(&want.ratios) {
        assert!(close(*g, *w, 1e-4));
    }
    drop((vb, ib, workload, tracer));
    assert_clean(Arc::into_inner(ctx).unwrap());
}
