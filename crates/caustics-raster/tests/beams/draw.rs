//! The water meshes the tests draw, refracted by step 1's CPU twin and uploaded in the layout
//! the GPU workload writes, and the pass that draws them.

use std::sync::Arc;

use caustics_core::medium::Medium;
use caustics_core::scene::primitives::plane;
use caustics_core::scene::{Light, SurfaceKind, Water};
use caustics_core::shader_types::{LightDesc, WaterVertex};
use caustics_core::water;
use caustics_gpu::{Access, Buffer, Context, MemoryLocation, vk};
use caustics_raster::{BeamInputs, BeamPass, BeamSettings, BounceBeams};
use caustics_trace::workloads::{
    BounceParams, BounceResult, RefractedMeshParams, RefractedMeshResult, refracted_mesh_cpu,
};
use caustics_trace::{CpuScene, InstanceDesc};
use glam::{Affine3A, Vec2, Vec3};

use crate::{E, FLOOR_Y, IOR, camera, sun};

pub struct Mesh {
    pub light: Light,
    pub vertices: Vec<WaterVertex>,
    pub indices: Vec<u32>,
    pub refracted: RefractedMeshResult,
}

pub fn mesh(surface: SurfaceKind) -> Mesh {
    let light = Light::Directional {
        direction: sun(),
        irradiance: E,
    };
    lit_mesh(surface, light, 17)
}

/// The water of `resolution^2` vertices and its refracted mesh under `light`.
pub fn lit_mesh(surface: SurfaceKind, light: Light, resolution: u32) -> Mesh {
    lit_mesh_with_ior(surface, light, resolution, Vec3::splat(IOR))
}

/// [`lit_mesh`] refracted with a per-channel `ior` (three meshes when they differ).
pub fn lit_mesh_with_ior(surface: SurfaceKind, light: Light, resolution: u32, ior: Vec3) -> Mesh {
    lit_mesh_traced(surface, light, resolution, ior, false)
}

/// [`lit_mesh_with_ior`], with step 1's one-bounce rays when `bounce` (the scene then has the
/// water as a plane at y = 0 under mask 1, which the one-bounce rays see from below and the
/// refracted rays do not).
pub fn lit_mesh_traced(
    surface: SurfaceKind,
    light: Light,
    resolution: u32,
    ior: Vec3,
    bounce: bool,
) -> Mesh {
    let w = Water {
        ripples: Vec::new(),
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

pub fn wavy() -> SurfaceKind {
    SurfaceKind::Waves(vec![caustics_core::scene::Wave {
        amplitude: 0.2,
        wavelength: 5.0,
        direction_deg: 15.0,
        phase: 0.0,
        steepness: 0.0,
    }])
}

pub struct Uploaded {
    water: Buffer,
    indices: Buffer,
    positions: Buffer,
    records: Buffer,
    ratios: Buffer,
}

pub fn upload(ctx: &Context, m: &Mesh) -> Uploaded {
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

/// Step 1's one-bounce outputs on the device, with an albedo table.
pub struct UploadedBounce {
    positions: Buffer,
    records: Buffer,
    ratios: Buffer,
    albedo: Buffer,
}

/// Step 1's one-bounce outputs on the device, with a one-instance albedo table.
pub fn upload_bounce(ctx: &Context, r: &BounceResult, albedo: Vec3) -> UploadedBounce {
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

/// Renders the beams; returns the radiance image (rgba per pixel) and the three counters
/// (tessellated triangles, beams drawn, beams drawn as boxes).
pub fn render(
    ctx: &Context,
    m: &Mesh,
    b: &Uploaded,
    settings: &BeamSettings,
    medium: &Medium,
) -> (Vec<[f32; 4]>, [u32; 3]) {
    render_occluded(ctx, m, b, settings, medium, None)
}

/// [`render`] with the eye rays ended by `occluders` (a position_depth buffer).
pub fn render_occluded(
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
pub fn render_with(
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
pub fn beam_inputs<'a>(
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
