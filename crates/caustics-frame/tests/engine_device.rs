//! The GPU frame on an engine's own Vulkan device, made the way an engine makes it: the test
//! creates its instance (validation and synchronisation validation on, VK_EXT_debug_utils),
//! asks `caustics_gpu::device_requirements` what to enable on its physical device, adds a
//! feature of its own to the chain, makes the device and a queue, and hands the raw handles
//! to `Context::from_external`. Then, in its own command pool and command buffer: work of
//! its own, the frame (`record_frame`), and a copy of every layer image
//! (`GpuRenderer::layer_images`) behind its own barrier from the documented state
//! (`SHADER_READ_ONLY_OPTIMAL`, shader reads; a wrong layout is a validation error at
//! submission); one submission to its queue, its own fence.
//!
//! Checks: every layer image equals the layer `read_back` composes on the host for the same
//! frame; the beauty equals that of a renderer on a context that made its own device; no
//! validation error, nothing leaked; and after the context is dropped the engine's device
//! and instance are still the engine's (it waits on the device and destroys both itself).
//! From above (the sky light in the environment layer) and from below (the mirror image's
//! caustics), on the built-in scene at 24x16 with a 64^2 map. Also: a device requirement
//! that cannot be met (an instance older than Vulkan 1.2) is an error saying so.

use std::ffi::{CStr, c_char};
use std::sync::Arc;

use ash::vk;
use caustics_core::image::ImageRgb;
use caustics_core::scene::Scene;
use caustics_frame::{GpuRenderSettings, GpuRenderer};
use caustics_gpu::testing::{assert_clean, validated_context};
use caustics_gpu::{Context, ExternalDevice, MemoryLocation, device_requirements};
use glam::Vec4;

const T: f32 = 0.25;
const VALIDATION: &CStr = c"VK_LAYER_KHRONOS_validation";
/// The layer images against the host's composition of the same buffers: the same sums,
/// apart from the GPU's division by pi and its fused multiply-adds.
const LAYER_TOLERANCE: f32 = 1e-5;
/// The beauty of two renderers on two devices of the same driver, as `tests/record_frame.rs`.
const PIXEL_TOLERANCE: f32 = 1e-4;

/// An engine's Vulkan objects, destroyed by the engine in its own order.
struct Engine {
    _entry: ash::Entry,
    instance: ash::Instance,
    api_version: u32,
    physical_device: vk::PhysicalDevice,
    device: ash::Device,
    queue: vk::Queue,
    queue_family: u32,
    pool: vk::CommandPool,
    sampler_anisotropy: bool,
}

impl Engine {
    fn new() -> Self {
        // SAFETY: loading the system loader, as every Vulkan application does.
        let entry = unsafe { ash::Entry::load() }.expect(
            "no Vulkan loader (CI installs libvulkan1 and lavapipe from mesa-vulkan-drivers)",
        );
        let api_version = vk::API_VERSION_1_3.min(
            unsafe { entry.try_enumerate_instance_version() }
                .expect("instance version")
                .unwrap_or(vk::API_VERSION_1_0),
        );
        // SAFETY: global queries with a valid layer name.
        let sync = unsafe { entry.enumerate_instance_extension_properties(Some(VALIDATION)) }
            .expect("the validation layer (vulkan-validationlayers) is installed")
            .iter()
            .any(|e| e.extension_name_as_c_str() == Ok(ash::ext::validation_features::NAME));
        let layers = [VALIDATION.as_ptr()];
        let mut extensions: Vec<*const c_char> = vec![ash::ext::debug_utils::NAME.as_ptr()];
        if sync {
            extensions.push(ash::ext::validation_features::NAME.as_ptr());
        }
        let enabled = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut features =
            vk::ValidationFeaturesEXT::default().enabled_validation_features(&enabled);
        let app = vk::ApplicationInfo::default()
            .application_name(c"an engine")
            .api_version(api_version);
        let mut info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layers)
            .enabled_extension_names(&extensions);
        if sync {
            info = info.push_next(&mut features);
        }
        // SAFETY: every pointer lives until the call returns.
        let instance =
            unsafe { entry.create_instance(&info, None) }.expect("the engine's instance");
        let physical_device = unsafe { instance.enumerate_physical_devices() }
            .expect("physical devices")
            .into_iter()
            .find(|pd| device_requirements(&instance, *pd, api_version, false).is_ok())
            .expect("a device the renderer can use");
        let requirements =
            device_requirements(&instance, physical_device, api_version, false).expect("probe");
        // The engine's own feature, merged into the renderer's chain.
        let sampler_anisotropy = unsafe { instance.get_physical_device_features(physical_device) }
            .sampler_anisotropy
            == vk::TRUE;
        let mut chain = requirements.feature_chain();
        chain.core().sampler_anisotropy = sampler_anisotropy.into();
        let names = requirements.extension_names();
        let priorities = [1.0f32];
        let queues = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(requirements.queue_family)
            .queue_priorities(&priorities)];
        let mut info = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queues)
            .enabled_extension_names(&names);
        info.p_next = chain.features2() as *mut vk::PhysicalDeviceFeatures2 as *const _;
        // SAFETY: the chain and names live until the call returns.
        let device = unsafe { instance.create_device(physical_device, &info, None) }
            .expect("the engine's device");
        let queue = unsafe { device.get_device_queue(requirements.queue_family, 0) };
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(requirements.queue_family)
            .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER);
        let pool = unsafe { device.create_command_pool(&pool_info, None) }.expect("pool");
        Self {
            _entry: entry,
            instance,
            api_version,
            physical_device,
            device,
            queue,
            queue_family: requirements.queue_family,
            pool,
            sampler_anisotropy,
        }
    }

    fn external(&self) -> ExternalDevice {
        ExternalDevice {
            instance: self.instance.handle(),
            api_version: self.api_version,
            physical_device: self.physical_device,
            device: self.device.handle(),
            queue: self.queue,
            debug_utils: true,
            validation: true,
        }
    }
}

impl Drop for Engine {
    fn drop(&mut self) {
        // SAFETY: the renderer's context is gone; the device is idle after the wait.
        unsafe {
            self.device
                .device_wait_idle()
                .expect("the engine's device is still alive");
            self.device.destroy_command_pool(self.pool, None);
            self.device.destroy_device(None);
            self.instance.destroy_instance(None);
        }
    }
}

fn settings(scene: &Scene) -> GpuRenderSettings {
    GpuRenderSettings {
        caustics_map: 64,
        layer_images: true,
        ..GpuRenderSettings::for_scene(scene, 24, 16)
    }
}

fn scene() -> Scene {
    let mut scene = Scene::builtin_default();
    scene.water.resolution = 16;
    scene
}

/// Worst per-pixel difference of `got` against `want`, relative to the pixel's largest
/// channel (absolute below 1e-6).
fn worst(got: &[Vec4], want: &ImageRgb) -> f32 {
    assert_eq!(got.len(), want.pixels.len());
    got.iter()
        .zip(&want.pixels)
        .map(|(g, w)| (g.truncate() - *w).abs().max_element() / w.max_element().max(1e-6))
        .fold(0.0, f32::max)
}

fn check_engine_device(preset: &str) {
    let scene = scene();
    let camera = *scene.camera_named(preset).expect("the preset");
    let settings = settings(&scene);
    // The beauty on a context that made its own device.
    let own = Arc::new(validated_context());
    let mut reference =
        GpuRenderer::new(own.clone(), &scene, &camera, &settings).expect("renderer");
    reference.run_frame(T).expect("run_frame");
    let expected = reference.read_back().expect("read_back");
    drop(reference);
    assert_clean(Arc::into_inner(own).expect("the renderer is gone"));

    let engine = Engine::new();
    let requirements = device_requirements(
        &engine.instance,
        engine.physical_device,
        engine.api_version,
        false,
    )
    .expect("probe");
    assert_eq!(requirements.queue_family, engine.queue_family);
    // SAFETY: the engine made its device from these requirements and keeps every handle
    // alive until the context is dropped; no other thread submits to its queue.
    let ctx = Arc::new(
        unsafe { Context::from_external(&engine.external(), &requirements) }
            .expect("a context on the engine's device"),
    );
    assert!(!ctx.owns_device());
    assert_eq!(
        ctx.features().trace_backends(),
        requirements.features.trace_backends()
    );
    let mut renderer = GpuRenderer::new(ctx.clone(), &scene, &camera, &settings)
        .unwrap_or_else(|e| panic!("{preset}: the GPU frame on the engine's device: {e}"));
    let n = u64::from(settings.width * settings.height);
    let usage = vk::BufferUsageFlags::TRANSFER_DST;
    let copies: Vec<_> = (0..5)
        .map(|k| {
            ctx.create_buffer(
                n * 16,
                usage,
                MemoryLocation::GpuToCpu,
                &format!("engine copy {k}"),
            )
            .expect("engine buffer")
        })
        .collect();
    let own_work = ctx
        .create_buffer(n * 16, usage, MemoryLocation::GpuToCpu, "engine's own work")
        .expect("engine buffer");

    renderer.prepare_frame(T).expect("prepare_frame");
    let d = &engine.device;
    let alloc = vk::CommandBufferAllocateInfo::default()
        .command_pool(engine.pool)
        .level(vk::CommandBufferLevel::PRIMARY)
        .command_buffer_count(1);
    // SAFETY: everything below records into the engine's command buffer on its device, and
    // every object it names lives until the fence is waited for.
    let cmd = unsafe { d.allocate_command_buffers(&alloc) }.expect("command buffer")[0];
    unsafe {
        d.begin_command_buffer(cmd, &vk::CommandBufferBeginInfo::default())
            .expect("begin");
        d.cmd_fill_buffer(cmd, own_work.raw(), 0, vk::WHOLE_SIZE, 0x3f80_0000);
    }
    renderer
        .record_frame(cmd)
        .unwrap_or_else(|e| panic!("{preset}: record_frame: {e}"));
    let images = renderer
        .layer_images()
        .expect("layer images were asked for");
    let layers = [
        images.beauty,
        images.direct,
        images.surface_caustics,
        images.volumetric,
        images.environment,
    ];
    // From the documented state: shader-readable, in SHADER_READ_ONLY_OPTIMAL.
    let to_copy: Vec<vk::ImageMemoryBarrier> = layers
        .iter()
        .map(|image| {
            vk::ImageMemoryBarrier::default()
                .src_access_mask(vk::AccessFlags::SHADER_READ)
                .dst_access_mask(vk::AccessFlags::TRANSFER_READ)
                .old_layout(vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL)
                .new_layout(vk::ImageLayout::TRANSFER_SRC_OPTIMAL)
                .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
                .image(image.raw())
                .subresource_range(image.subresource_range())
        })
        .collect();
    let to_host = vk::MemoryBarrier::default()
        .src_access_mask(vk::AccessFlags::TRANSFER_WRITE)
        .dst_access_mask(vk::AccessFlags::HOST_READ);
    unsafe {
        d.cmd_pipeline_barrier(
            cmd,
            vk::PipelineStageFlags::ALL_COMMANDS,
            vk::PipelineStageFlags::TRANSFER,
            vk::DependencyFlags::empty(),
            &[],
            &[],
            &to_copy,
        );
        for (image, copy) in layers.iter().zip(&copies) {
            let extent = image.extent();
            let region = vk::BufferImageCopy::default()
                .image_subresource(
                    vk::ImageSubresourceLayers::default()
                        .aspect_mask(vk::ImageAspectFlags::COLOR)
                        .layer_count(1),
                )
                .image_extent(vk::Extent3D {
                    width: extent.width,
                    height: extent.height,
                    depth: 1,
                });
            d.cmd_copy_image_to_buffer(
                cmd,
                image.raw(),
                vk::ImageLayout::TRANSFER_SRC_OPTIMAL,
                copy.raw(),
                &[region],
            );
        }
        // Back to where the renderer left them, for its next frame.
        let back: Vec<vk::ImageMemoryBarrier> = to_copy
            .iter()
            .map(|b| {
                (*b).src_access_mask(vk::AccessFlags::TRANSFER_READ)
                    .dst_access_mask(vk::AccessFlags::SHADER_READ)
                    .old_layout(vk::ImageLayout::TRANSFER_SRC_OPTIMAL)
                    .new_layout(vk::ImageLayout::SHADER_READ_ONLY_OPTIMAL)
            })
            .collect();
        d.cmd_pipeline_barrier(
            cmd,
            vk::PipelineStageFlags::TRANSFER,
            vk::PipelineStageFlags::ALL_COMMANDS | vk::PipelineStageFlags::HOST,
            vk::DependencyFlags::empty(),
            &[to_host],
            &[],
            &back,
        );
        d.end_command_buffer(cmd).expect("end");
        let fence = d
            .create_fence(&vk::FenceCreateInfo::default(), None)
            .expect("fence");
        let cmds = [cmd];
        d.queue_submit(
            engine.queue,
            &[vk::SubmitInfo::default().command_buffers(&cmds)],
            fence,
        )
        .expect("the engine's submission");
        d.wait_for_fences(&[fence], true, u64::MAX).expect("wait");
        d.destroy_fence(fence, None);
        d.free_command_buffers(engine.pool, &cmds);
    }
    renderer.finish_frame().expect("finish_frame");
    let frame = renderer.read_back().expect("read_back");
    let filled: Vec<f32> = ctx.read_back(&own_work).expect("the engine's buffer");
    assert!(
        filled.iter().all(|&v| v == 1.0),
        "{preset}: the engine's own work was lost"
    );
    let named = [
        ("beauty", &frame.beauty),
        ("direct", &frame.direct),
        ("surface caustics", &frame.surface_caustics),
        ("volumetric", &frame.volumetric),
        ("environment", &frame.environment),
    ];
    for ((what, want), copy) in named.iter().zip(&copies) {
        let got: Vec<Vec4> = ctx.read_back(copy).expect("read the engine's copy");
        let lit = want.pixels.iter().filter(|p| p.max_element() > 0.0).count();
        let w = worst(&got, want);
        eprintln!("{preset}: {what} image against read_back: {lit} lit pixels, worst {w:.2e}");
        assert!(
            w <= LAYER_TOLERANCE,
            "{preset}: the {what} image differs from read_back's layer by {w} (tolerance \
             {LAYER_TOLERANCE})"
        );
    }
    for what in ["direct", "surface caustics", "environment"] {
        let (_, image) = named.iter().find(|(n, _)| *n == what).unwrap();
        assert!(
            image.pixels.iter().any(|p| p.max_element() > 0.0),
            "{preset}: the {what} layer is black: the comparison would say little"
        );
    }
    let w = worst(
        &expected
            .beauty
            .pixels
            .iter()
            .map(|p| p.extend(0.0))
            .collect::<Vec<_>>(),
        &frame.beauty,
    );
    eprintln!("{preset}: the engine's device against an own device, beauty worst {w:.2e}");
    assert!(
        w <= PIXEL_TOLERANCE,
        "{preset}: the frame on the engine's device differs from one on an own device by {w}"
    );
    drop(renderer);
    drop((copies, own_work));
    assert_clean(Arc::into_inner(ctx).expect("the renderer is gone"));
    eprintln!(
        "{preset}: the engine added samplerAnisotropy ({}) to the renderer's features",
        engine.sampler_anisotropy
    );
    drop(engine);
}

#[test]
fn the_frame_runs_on_an_engines_device_and_leaves_its_layers_as_images_from_above() {
    check_engine_device("above");
}

#[test]
fn the_frame_runs_on_an_engines_device_and_leaves_its_layers_as_images_from_below() {
    check_engine_device("below");
}

#[test]
fn a_device_requirement_that_cannot_be_met_is_an_error_saying_which() {
    // SAFETY: as in `Engine::new`.
    let entry = unsafe { ash::Entry::load() }.expect("a Vulkan loader");
    let app = vk::ApplicationInfo::default().api_version(vk::API_VERSION_1_1);
    let info = vk::InstanceCreateInfo::default().application_info(&app);
    let instance = unsafe { entry.create_instance(&info, None) }.expect("an instance");
    let pd = unsafe { instance.enumerate_physical_devices() }.expect("devices")[0];
    let e = device_requirements(&instance, pd, vk::API_VERSION_1_1, false)
        .expect_err("a Vulkan 1.1 instance is refused");
    unsafe { instance.destroy_instance(None) };
    assert!(e.to_string().contains("Vulkan 1.2"), "{e}");
}
