//! What the renderer needs of a Vulkan device, for an engine that makes the device itself.
//!
//! [`device_requirements`] probes a physical device of the engine's instance and returns
//! [`DeviceRequirements`]: the queue family to make a queue in, the device extensions to
//! enable ([`DeviceRequirements::extension_names`]) and the features, as a chain the engine
//! links into its `VkDeviceCreateInfo` ([`DeviceRequirements::feature_chain`]). Every
//! optional feature the device has is asked for (ray tracing, tessellation, mesh shaders,
//! float atomics, ...), so the renderer can pick its fastest path; what the device lacks is
//! left out, and [`DeviceRequirements::features`] says what the renderer will use.
//! [`Context::new`](crate::Context::new) makes its own device from the same requirements,
//! so both ways enable exactly the same things.

use std::ffi::{CStr, c_char, c_void};

use ash::{ext, khr, vk};

use crate::error::{GpuError, Result};
use crate::features::{self, Features};

/// What the renderer needs of one physical device (see the module header).
#[derive(Clone, Debug)]
pub struct DeviceRequirements {
    /// The Vulkan version the renderer runs at: the lower of the instance's and the
    /// device's (at least 1.2).
    pub api_version: u32,
    /// The queue family the renderer submits to (graphics and compute, with timestamps
    /// where a family has them): make a queue in it.
    pub queue_family: u32,
    /// The optional features the renderer uses on this device, once they are enabled.
    pub features: Features,
    extensions: Vec<&'static CStr>,
    /// Vulkan 1.2 features that are enabled where the device has them.
    host_query_reset: bool,
    timeline_semaphore: bool,
    descriptor_indexing: bool,
    runtime_descriptor_array: bool,
    storage_buffer_array_non_uniform_indexing: bool,
    float32_atomics: bool,
    /// Dynamic rendering from VK_KHR_dynamic_rendering (a 1.2 device), not 1.3 core.
    pub(crate) khr_dynamic_rendering: bool,
}

/// Probes `physical_device` of `instance` (made with API version `instance_api`, at least
/// Vulkan 1.2) for what the renderer needs; `withhold_tessellation_and_geometry` leaves
/// those two stages out as on a device without them. An error names what the device lacks
/// (a compute queue, Vulkan 1.2, buffer device address).
pub fn device_requirements(
    instance: &ash::Instance,
    physical_device: vk::PhysicalDevice,
    instance_api: u32,
    withhold_tessellation_and_geometry: bool,
) -> Result<DeviceRequirements> {
    let pd = physical_device;
    let info = features::describe(instance, instance_api, 0, pd);
    if let Some(missing) = info.missing {
        return Err(GpuError::DeviceUnsuitable {
            index: 0,
            name: info.name,
            missing,
        });
    }
    if instance_api < vk::API_VERSION_1_2 {
        return Err(GpuError::DeviceUnsuitable {
            index: 0,
            name: info.name,
            missing: "an instance of Vulkan 1.2 or later (VkApplicationInfo::apiVersion)"
                .to_string(),
        });
    }
    // SAFETY: `pd` comes from `instance`.
    let properties = unsafe { instance.get_physical_device_properties(pd) };
    let api_version = instance_api.min(properties.api_version);
    let (queue_family, family) =
        features::pick_queue_family(instance, pd).ok_or_else(|| GpuError::DeviceUnsuitable {
            index: 0,
            name: info.name.clone(),
            missing: "a queue family with graphics and compute".to_string(),
        })?;
    let exts = features::device_extensions(instance, pd);
    let has = |name: &CStr| exts.contains(name);
    let has_as = has(khr::acceleration_structure::NAME) && has(khr::deferred_host_operations::NAME);
    let has_rtp = has_as && has(khr::ray_tracing_pipeline::NAME);
    let has_rq = has_as && has(khr::ray_query::NAME);
    let has_mesh = has(ext::mesh_shader::NAME);
    let has_float = has(ext::shader_atomic_float::NAME);
    let has_budget = has(ext::memory_budget::NAME);
    // Dynamic rendering is core from Vulkan 1.3; a 1.2 device may have the KHR extension.
    let core13 = api_version >= vk::API_VERSION_1_3;
    let has_khr_dr = !core13 && has(khr::dynamic_rendering::NAME);

    // Probe: chain only the structs whose extension the device has.
    let mut p12 = vk::PhysicalDeviceVulkan12Features::default();
    let mut p_as = vk::PhysicalDeviceAccelerationStructureFeaturesKHR::default();
    let mut p_rtp = vk::PhysicalDeviceRayTracingPipelineFeaturesKHR::default();
    let mut p_rq = vk::PhysicalDeviceRayQueryFeaturesKHR::default();
    let mut p_mesh = vk::PhysicalDeviceMeshShaderFeaturesEXT::default();
    let mut p_float = vk::PhysicalDeviceShaderAtomicFloatFeaturesEXT::default();
    let mut p13 = vk::PhysicalDeviceVulkan13Features::default();
    let mut p_dr = vk::PhysicalDeviceDynamicRenderingFeatures::default();
    let core = {
        let mut p2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut p12);
        if has_as {
            p2 = p2.push_next(&mut p_as);
        }
        if has_rtp {
            p2 = p2.push_next(&mut p_rtp);
        }
        if has_rq {
            p2 = p2.push_next(&mut p_rq);
        }
        if has_mesh {
            p2 = p2.push_next(&mut p_mesh);
        }
        if has_float {
            p2 = p2.push_next(&mut p_float);
        }
        if core13 {
            p2 = p2.push_next(&mut p13);
        }
        if has_khr_dr {
            p2 = p2.push_next(&mut p_dr);
        }
        // SAFETY: every chained struct belongs to a supported extension or to the Vulkan
        // version the renderer runs at.
        unsafe { instance.get_physical_device_features2(pd, &mut p2) };
        p2.features
    };
    let on = |b: vk::Bool32| b == vk::TRUE;
    if !on(p12.buffer_device_address) {
        return Err(GpuError::DeviceUnsuitable {
            index: 0,
            name: info.name,
            missing: "bufferDeviceAddress".to_string(),
        });
    }
    let limits = properties.limits;
    let acceleration_structure = has_as && on(p_as.acceleration_structure);
    let withhold = withhold_tessellation_and_geometry;
    let features = Features {
        acceleration_structure,
        ray_tracing_pipeline: acceleration_structure && has_rtp && on(p_rtp.ray_tracing_pipeline),
        ray_query: acceleration_structure && has_rq && on(p_rq.ray_query),
        tessellation_shader: on(core.tessellation_shader) && !withhold,
        geometry_shader: on(core.geometry_shader) && !withhold,
        dynamic_rendering: (core13 && on(p13.dynamic_rendering))
            || (has_khr_dr && on(p_dr.dynamic_rendering)),
        mesh_shader: has_mesh && on(p_mesh.mesh_shader),
        task_shader: has_mesh && on(p_mesh.mesh_shader) && on(p_mesh.task_shader),
        float_atomic_add: has_float && on(p_float.shader_buffer_float32_atomic_add),
        memory_budget: has_budget,
        timestamps: family.timestamp_valid_bits > 0,
        timestamp_compute_and_graphics: on(limits.timestamp_compute_and_graphics),
        timestamp_period_ns: limits.timestamp_period,
        timestamp_valid_bits: family.timestamp_valid_bits,
        shader_int64: on(core.shader_int64),
        scalar_block_layout: on(p12.scalar_block_layout),
        vertex_pipeline_stores_and_atomics: on(core.vertex_pipeline_stores_and_atomics),
        fragment_stores_and_atomics: on(core.fragment_stores_and_atomics),
    };
    let khr_dynamic_rendering = features.dynamic_rendering && !core13;
    let mut extensions = Vec::new();
    if features.acceleration_structure {
        extensions.push(khr::acceleration_structure::NAME);
        extensions.push(khr::deferred_host_operations::NAME);
    }
    if features.ray_tracing_pipeline {
        extensions.push(khr::ray_tracing_pipeline::NAME);
    }
    if features.ray_query {
        extensions.push(khr::ray_query::NAME);
    }
    if features.mesh_shader {
        extensions.push(ext::mesh_shader::NAME);
    }
    if features.float_atomic_add {
        extensions.push(ext::shader_atomic_float::NAME);
    }
    if khr_dynamic_rendering {
        extensions.push(khr::dynamic_rendering::NAME);
    }
    if features.memory_budget {
        extensions.push(ext::memory_budget::NAME);
    }
    Ok(DeviceRequirements {
        api_version,
        queue_family,
        features,
        extensions,
        host_query_reset: on(p12.host_query_reset),
        timeline_semaphore: on(p12.timeline_semaphore),
        descriptor_indexing: on(p12.descriptor_indexing),
        runtime_descriptor_array: on(p12.runtime_descriptor_array),
        storage_buffer_array_non_uniform_indexing: on(
            p12.shader_storage_buffer_array_non_uniform_indexing
        ),
        float32_atomics: on(p_float.shader_buffer_float32_atomics),
        khr_dynamic_rendering,
    })
}

impl DeviceRequirements {
    /// The device extensions to enable.
    pub fn extensions(&self) -> &[&'static CStr] {
        &self.extensions
    }

    /// [`DeviceRequirements::extensions`] as the pointers `ppEnabledExtensionNames` takes
    /// (they point into static strings).
    pub fn extension_names(&self) -> Vec<*const c_char> {
        self.extensions.iter().map(|e| e.as_ptr()).collect()
    }

    /// The features to enable, as a `VkPhysicalDeviceFeatures2` chain: link
    /// [`FeatureChain::features2`] into `VkDeviceCreateInfo::pNext` (with
    /// `pEnabledFeatures` null). An engine that needs more features sets them in the
    /// chain's structs ([`FeatureChain::core`], [`FeatureChain::vulkan12`]) before making
    /// its device.
    pub fn feature_chain(&self) -> FeatureChain {
        let f = &self.features;
        let core13 = self.api_version >= vk::API_VERSION_1_3;
        let mut chain = FeatureChain {
            features2: Box::new(vk::PhysicalDeviceFeatures2::default().features(
                vk::PhysicalDeviceFeatures {
                    tessellation_shader: f.tessellation_shader.into(),
                    geometry_shader: f.geometry_shader.into(),
                    shader_int64: f.shader_int64.into(),
                    vertex_pipeline_stores_and_atomics: f.vertex_pipeline_stores_and_atomics.into(),
                    fragment_stores_and_atomics: f.fragment_stores_and_atomics.into(),
                    ..Default::default()
                },
            )),
            vulkan12: Box::new(
                vk::PhysicalDeviceVulkan12Features::default()
                    .buffer_device_address(true)
                    .scalar_block_layout(f.scalar_block_layout)
                    .host_query_reset(self.host_query_reset)
                    .timeline_semaphore(self.timeline_semaphore)
                    .descriptor_indexing(self.descriptor_indexing)
                    .runtime_descriptor_array(self.runtime_descriptor_array)
                    .shader_storage_buffer_array_non_uniform_indexing(
                        self.storage_buffer_array_non_uniform_indexing,
                    ),
            ),
            acceleration_structure: f.acceleration_structure.then(|| {
                Box::new(
                    vk::PhysicalDeviceAccelerationStructureFeaturesKHR::default()
                        .acceleration_structure(true),
                )
            }),
            ray_tracing_pipeline: f.ray_tracing_pipeline.then(|| {
                Box::new(
                    vk::PhysicalDeviceRayTracingPipelineFeaturesKHR::default()
                        .ray_tracing_pipeline(true),
                )
            }),
            ray_query: f.ray_query.then(|| {
                Box::new(vk::PhysicalDeviceRayQueryFeaturesKHR::default().ray_query(true))
            }),
            mesh_shader: f.mesh_shader.then(|| {
                Box::new(
                    vk::PhysicalDeviceMeshShaderFeaturesEXT::default()
                        .mesh_shader(true)
                        .task_shader(f.task_shader),
                )
            }),
            float_atomics: f.float_atomic_add.then(|| {
                Box::new(
                    vk::PhysicalDeviceShaderAtomicFloatFeaturesEXT::default()
                        .shader_buffer_float32_atomics(self.float32_atomics)
                        .shader_buffer_float32_atomic_add(true),
                )
            }),
            vulkan13: (f.dynamic_rendering && core13).then(|| {
                Box::new(vk::PhysicalDeviceVulkan13Features::default().dynamic_rendering(true))
            }),
            dynamic_rendering: self.khr_dynamic_rendering.then(|| {
                Box::new(
                    vk::PhysicalDeviceDynamicRenderingFeatures::default().dynamic_rendering(true),
                )
            }),
        };
        chain.link();
        chain
    }
}

/// The feature structs of [`DeviceRequirements::feature_chain`], each boxed so that the
/// `pNext` links between them stay valid while the chain moves.
pub struct FeatureChain {
    features2: Box<vk::PhysicalDeviceFeatures2<'static>>,
    vulkan12: Box<vk::PhysicalDeviceVulkan12Features<'static>>,
    acceleration_structure:
        Option<Box<vk::PhysicalDeviceAccelerationStructureFeaturesKHR<'static>>>,
    ray_tracing_pipeline: Option<Box<vk::PhysicalDeviceRayTracingPipelineFeaturesKHR<'static>>>,
    ray_query: Option<Box<vk::PhysicalDeviceRayQueryFeaturesKHR<'static>>>,
    mesh_shader: Option<Box<vk::PhysicalDeviceMeshShaderFeaturesEXT<'static>>>,
    float_atomics: Option<Box<vk::PhysicalDeviceShaderAtomicFloatFeaturesEXT<'static>>>,
    vulkan13: Option<Box<vk::PhysicalDeviceVulkan13Features<'static>>>,
    dynamic_rendering: Option<Box<vk::PhysicalDeviceDynamicRenderingFeatures<'static>>>,
}

// SAFETY: the chain's raw `pNext` pointers point only into its own boxes, which move with it
// and are never shared; nothing else aliases them.
unsafe impl Send for FeatureChain {}

impl FeatureChain {
    /// The head of the chain, for `VkDeviceCreateInfo::pNext`. It stays valid while the
    /// chain lives and is not changed.
    pub fn features2(&mut self) -> &mut vk::PhysicalDeviceFeatures2<'static> {
        &mut self.features2
    }

    /// The Vulkan 1.0 features (`VkPhysicalDeviceFeatures2::features`), to add an engine's.
    pub fn core(&mut self) -> &mut vk::PhysicalDeviceFeatures {
        &mut self.features2.features
    }

    /// The Vulkan 1.2 features, to add an engine's.
    pub fn vulkan12(&mut self) -> &mut vk::PhysicalDeviceVulkan12Features<'static> {
        &mut self.vulkan12
    }

    /// Links every present struct after the head, in a fixed order.
    fn link(&mut self) {
        let mut next: *mut c_void = std::ptr::null_mut();
        macro_rules! push {
            ($field:expr) => {
                $field.p_next = next;
                next = (&mut **$field) as *mut _ as *mut c_void;
            };
        }
        if let Some(s) = &mut self.dynamic_rendering {
            push!(s);
        }
        if let Some(s) = &mut self.vulkan13 {
            push!(s);
        }
        if let Some(s) = &mut self.float_atomics {
            push!(s);
        }
        if let Some(s) = &mut self.mesh_shader {
            push!(s);
        }
        if let Some(s) = &mut self.ray_query {
            push!(s);
        }
        if let Some(s) = &mut self.ray_tracing_pipeline {
            push!(s);
        }
        if let Some(s) = &mut self.acceleration_structure {
            push!(s);
        }
        let v12 = &mut self.vulkan12;
        push!(v12);
        self.features2.p_next = next;
    }
}
