//! Bad inputs to the workloads are refused with errors that name the problem.

use std::sync::Arc;

use caustics_core::shader_types::LightDesc;
use caustics_core::water;
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{MemoryLocation, TraceBackend, vk};
use caustics_trace::workloads::{
    BounceParams, CausticsMapFlags, CausticsMapParams, CausticsMapTrace, RefractedMesh,
    RefractedMeshInputs, RefractedMeshParams, SceneAttributes, Toward, Visibility, WorkloadError,
};
use caustics_trace::{SceneOptions, TraceChoice, create_tracer};
use glam::{Vec2, Vec3, Vec4};

use crate::MASK_OBJECTS;
use crate::scenes::{flat_water, floor, grid_mesh, sun};

#[test]
fn bad_inputs_are_clear_errors() {
    let ctx = Arc::new(validated_context());
    let instances = floor(Vec3::ZERO, -2.0);
    let water = flat_water(Vec2::ZERO, 0.0, 3.0, 4);
    let (vertices, indices) = grid_mesh(&water::generate(&water, 0.0));
    let gpu = create_tracer(
        Some(&ctx),
        TraceChoice::Backend(TraceBackend::ComputeBvh),
        &instances,
        &SceneOptions::default(),
    )
    .unwrap();
    let cpu = create_tracer(
        Some(&ctx),
        TraceChoice::Backend(TraceBackend::Cpu),
        &instances,
        &SceneOptions::default(),
    )
    .unwrap();
    let mut mesh = RefractedMesh::new(&ctx).unwrap();
    let good = RefractedMeshParams {
        light: LightDesc::directional(sun(40.0, 0.0)),
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        shadow_culling: false,
        bounce: None,
    };
    let message = |e: WorkloadError| e.to_string();
    let e = message(
        mesh.run(cpu.as_ref(), None, &vertices, &indices, &good)
            .unwrap_err(),
    );
    assert!(e.contains("cpu") && e.contains("twin"), "{e}");
    for ior in [0.0, -1.0, f32::NAN, f32::INFINITY] {
        let e = message(
            mesh.run(
                gpu.as_ref(),
                None,
                &vertices,
                &indices,
                &RefractedMeshParams {
                    ior: Vec3::splat(ior),
                    ..good
                },
            )
            .unwrap_err(),
        );
        assert!(e.contains("IOR"), "{e}");
    }
    let dark = RefractedMeshParams {
        light: LightDesc::directional(Vec3::ZERO),
        ..good
    };
    let e = message(
        mesh.run(gpu.as_ref(), None, &vertices, &indices, &dark)
            .unwrap_err(),
    );
    assert!(e.contains("light"), "{e}");
    let e = message(
        mesh.run(gpu.as_ref(), None, &vertices, &indices[..4], &good)
            .unwrap_err(),
    );
    assert!(e.contains("triangles"), "{e}");
    // A vertex buffer too small for the count.
    let small = ctx
        .create_buffer(
            64,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            MemoryLocation::GpuOnly,
            "small",
        )
        .unwrap();
    let inputs = RefractedMeshInputs {
        vertices: &small,
        indices: &small,
        vertex_count: 100,
        triangle_count: 1,
        params: good,
        attributes: None,
    };
    let e = ctx
        .submit_and_wait("bad", |cmd| {
            mesh.record(cmd, gpu.as_ref(), &inputs).map(|_| ())
        })
        .unwrap()
        .unwrap_err()
        .to_string();
    assert!(e.contains("small") && e.contains("3200"), "{e}");
    // Caustics maps: empty size, wrong slice lengths.
    let attributes = SceneAttributes::new(&ctx, &instances).unwrap();
    // One-bounce rays: a mask that culls everything, no attributes, the wrong attributes.
    let bounce = |mask| RefractedMeshParams {
        bounce: Some(BounceParams { mask }),
        ..good
    };
    let e = message(
        mesh.run(
            gpu.as_ref(),
            Some(&attributes),
            &vertices,
            &indices,
            &bounce(0),
        )
        .unwrap_err(),
    );
    assert!(
        e.contains("BounceParams::mask") && e.contains("is 0"),
        "{e}"
    );
    let e = message(
        mesh.run(
            gpu.as_ref(),
            None,
            &vertices,
            &indices,
            &bounce(MASK_OBJECTS),
        )
        .unwrap_err(),
    );
    assert!(
        e.contains("scene attributes") && e.contains("RefractedMeshInputs::attributes"),
        "{e}"
    );
    let empty = SceneAttributes::new(&ctx, &[]).unwrap();
    let e = message(
        mesh.run(
            gpu.as_ref(),
            Some(&empty),
            &vertices,
            &indices,
            &bounce(MASK_OBJECTS),
        )
        .unwrap_err(),
    );
    assert!(e.contains("same InstanceDesc list"), "{e}");
    drop(empty);
    let mut maps = CausticsMapTrace::new(&ctx).unwrap();
    let params = CausticsMapParams {
        width: 0,
        height: 4,
        light: good.light,
        ior: Vec3::splat(1.33),
        mask: MASK_OBJECTS,
        flags: CausticsMapFlags::default(),
        water: None,
    };
    let e = message(
        maps.run(gpu.as_ref(), &attributes, &[], &[], &params)
            .unwrap_err(),
    );
    assert!(e.contains("0x4"), "{e}");
    let params = CausticsMapParams { width: 2, ..params };
    let e = message(
        maps.run(
            gpu.as_ref(),
            &attributes,
            &[Vec4::ZERO; 3],
            &[Vec4::ZERO; 8],
            &params,
        )
        .unwrap_err(),
    );
    assert!(e.contains("8 positions"), "{e}");
    let empty = SceneAttributes::new(&ctx, &[]).unwrap();
    let e = message(
        maps.run(
            gpu.as_ref(),
            &empty,
            &[Vec4::ZERO; 8],
            &[Vec4::ZERO; 8],
            &params,
        )
        .unwrap_err(),
    );
    assert!(e.contains("same InstanceDesc list"), "{e}");
    drop(empty);
    let mut vis = Visibility::new(&ctx).unwrap();
    let e = message(
        vis.run(
            gpu.as_ref(),
            &[Vec4::ONE],
            &[],
            Toward::Direction(Vec3::ZERO),
            0.0,
            1,
        )
        .unwrap_err(),
    );
    assert!(e.contains("direction"), "{e}");
    let e = message(
        vis.run(gpu.as_ref(), &[Vec4::ONE], &[], Toward::PerPoint, 0.0, 1)
            .unwrap_err(),
    );
    assert!(e.contains("targets"), "{e}");
    drop((small, attributes, maps, vis, mesh, gpu, cpu));
    assert_clean(Arc::into_inner(ctx).unwrap());
}
