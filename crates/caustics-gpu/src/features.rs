//! Device description and the optional-feature probe.
//!
//! Inputs: a Vulkan instance and a physical device. Outputs: [`DeviceInfo`] (name, kind,
//! driver, API version, whether it meets the requirements: Vulkan 1.2, buffer device address
//! and a compute queue) and [`Features`] (which optional features it has; the context enables
//! exactly those), from which [`Features::trace_backends`] says which trace backends can run.

use std::collections::BTreeSet;
use std::ffi::{CStr, CString};
use std::fmt;

use ash::vk;

/// The kind of a physical device, in order of preference for the automatic choice.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum DeviceKind {
    Discrete,
    Integrated,
    Virtual,
    Cpu,
    Other,
}

impl DeviceKind {
    fn from_vk(t: vk::PhysicalDeviceType) -> Self {
        match t {
            vk::PhysicalDeviceType::DISCRETE_GPU => Self::Discrete,
            vk::PhysicalDeviceType::INTEGRATED_GPU => Self::Integrated,
            vk::PhysicalDeviceType::VIRTUAL_GPU => Self::Virtual,
            vk::PhysicalDeviceType::CPU => Self::Cpu,
            _ => Self::Other,
        }
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Self::Discrete => "discrete GPU",
            Self::Integrated => "integrated GPU",
            Self::Virtual => "virtual GPU",
            Self::Cpu => "CPU",
            Self::Other => "other",
        }
    }
}

/// A Vulkan version split into its parts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct ApiVersion {
    pub major: u32,
    pub minor: u32,
    pub patch: u32,
}

impl ApiVersion {
    pub fn from_vk(v: u32) -> Self {
        Self {
            major: vk::api_version_major(v),
            minor: vk::api_version_minor(v),
            patch: vk::api_version_patch(v),
        }
    }
}

impl fmt::Display for ApiVersion {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}.{}.{}", self.major, self.minor, self.patch)
    }
}

/// One physical device as the loader reports it.
#[derive(Clone, Debug)]
pub struct DeviceInfo {
    /// Position in the loader's list: the value `CAUSTICS_DEVICE` and
    /// `ContextOptions::device_index` take.
    pub index: usize,
    pub name: String,
    pub kind: DeviceKind,
    pub vendor_id: u32,
    pub device_id: u32,
    /// The device's own Vulkan version (the context uses at most 1.3).
    pub api_version: ApiVersion,
    /// Driver name, e.g. "llvmpipe" or "NVIDIA".
    pub driver_name: String,
    /// Driver details, e.g. "Mesa 25.0.7 (LLVM 15.0.6)".
    pub driver_info: String,
    /// The driver version decoded by the vendor's scheme (NVIDIA packs it differently).
    pub driver_version: String,
    /// `None` when the device meets the requirements, else what it lacks.
    pub missing: Option<String>,
}

impl DeviceInfo {
    pub fn is_suitable(&self) -> bool {
        self.missing.is_none()
    }
}

impl fmt::Display for DeviceInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "[{}] {} ({}, Vulkan {}, driver {} {})",
            self.index,
            self.name,
            self.kind.as_str(),
            self.api_version,
            self.driver_name,
            self.driver_version
        )?;
        if let Some(m) = &self.missing {
            write!(f, ", unusable: lacks {m}")?;
        }
        Ok(())
    }
}

/// A way to trace rays, in order of preference.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum TraceBackend {
    /// Acceleration structures + ray-tracing pipeline.
    RtPipeline,
    /// Acceleration structures + ray queries in compute shaders.
    RayQuery,
    /// A BVH traversed in compute shaders; runs on every device.
    ComputeBvh,
    /// The CPU backend (`caustics-trace`); runs everywhere.
    Cpu,
}

impl TraceBackend {
    pub const ALL: [TraceBackend; 4] = [
        TraceBackend::RtPipeline,
        TraceBackend::RayQuery,
        TraceBackend::ComputeBvh,
        TraceBackend::Cpu,
    ];

    /// The name used on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            Self::RtPipeline => "rt-pipeline",
            Self::RayQuery => "ray-query",
            Self::ComputeBvh => "compute-bvh",
            Self::Cpu => "cpu",
        }
    }
}

impl fmt::Display for TraceBackend {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Optional features of the chosen device. The context enables every one that is present, so
/// "present" and "enabled" are the same here.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Features {
    /// VK_KHR_acceleration_structure with VK_KHR_deferred_host_operations.
    pub acceleration_structure: bool,
    /// VK_KHR_ray_tracing_pipeline (only counted with acceleration structures).
    pub ray_tracing_pipeline: bool,
    /// VK_KHR_ray_query (only counted with acceleration structures).
    pub ray_query: bool,
    pub tessellation_shader: bool,
    pub geometry_shader: bool,
    /// Dynamic rendering (Vulkan 1.3 core, else VK_KHR_dynamic_rendering): what every
    /// graphics pipeline of this crate renders with, so no render-pass objects exist.
    pub dynamic_rendering: bool,
    /// VK_EXT_mesh_shader: mesh shaders, and task shaders when `task_shader`.
    pub mesh_shader: bool,
    pub task_shader: bool,
    /// VK_EXT_shader_atomic_float: `shaderBufferFloat32AtomicAdd`.
    pub float_atomic_add: bool,
    /// VK_EXT_memory_budget: the heaps' budgets and usage ([`crate::Context::memory_budget`]).
    pub memory_budget: bool,
    /// Timestamp queries on the context's queue (`timestampComputeAndGraphics` or valid
    /// timestamp bits on the queue family).
    pub timestamps: bool,
    /// `timestampComputeAndGraphics`: timestamps on every graphics and compute queue.
    pub timestamp_compute_and_graphics: bool,
    /// Nanoseconds per timestamp tick.
    pub timestamp_period_ns: f32,
    /// Valid bits of the context queue's timestamps (0 when it has none).
    pub timestamp_valid_bits: u32,
    pub shader_int64: bool,
    pub scalar_block_layout: bool,
    pub vertex_pipeline_stores_and_atomics: bool,
    pub fragment_stores_and_atomics: bool,
}

impl Features {
    /// Trace backends this device can run, best first; `compute-bvh` and `cpu` always.
    pub fn trace_backends(&self) -> Vec<TraceBackend> {
        TraceBackend::ALL
            .into_iter()
            .filter(|b| self.supports(*b))
            .collect()
    }

    /// Whether `backend` can run on this device.
    pub fn supports(&self, backend: TraceBackend) -> bool {
        match backend {
            TraceBackend::RtPipeline => self.acceleration_structure && self.ray_tracing_pipeline,
            TraceBackend::RayQuery => self.acceleration_structure && self.ray_query,
            TraceBackend::ComputeBvh | TraceBackend::Cpu => true,
        }
    }

    /// Every optional feature with a human-readable name, for reports.
    pub fn list(&self) -> Vec<(&'static str, bool)> {
        vec![
            (
                "acceleration structures (VK_KHR_acceleration_structure)",
                self.acceleration_structure,
            ),
            (
                "ray-tracing pipeline (VK_KHR_ray_tracing_pipeline)",
                self.ray_tracing_pipeline,
            ),
            ("ray query (VK_KHR_ray_query)", self.ray_query),
            ("tessellation shaders", self.tessellation_shader),
            ("geometry shaders", self.geometry_shader),
            (
                "dynamic rendering (Vulkan 1.3 or VK_KHR_dynamic_rendering)",
                self.dynamic_rendering,
            ),
            ("mesh shaders (VK_EXT_mesh_shader)", self.mesh_shader),
            ("task shaders (VK_EXT_mesh_shader)", self.task_shader),
            (
                "float atomic add (VK_EXT_shader_atomic_float)",
                self.float_atomic_add,
            ),
            ("memory budget (VK_EXT_memory_budget)", self.memory_budget),
            ("timestamp queries", self.timestamps),
            (
                "timestamps on all compute and graphics queues",
                self.timestamp_compute_and_graphics,
            ),
            ("64-bit integers in shaders", self.shader_int64),
            ("scalar block layout", self.scalar_block_layout),
            (
                "stores and atomics in vertex stages",
                self.vertex_pipeline_stores_and_atomics,
            ),
            (
                "stores and atomics in fragment shaders",
                self.fragment_stores_and_atomics,
            ),
        ]
    }
}

/// The highest Vulkan version the context asks for; newer devices run it unchanged.
pub(crate) const TARGET_API: u32 = vk::API_VERSION_1_3;

/// Names of the device extensions, for membership tests.
pub(crate) fn device_extensions(
    instance: &ash::Instance,
    pd: vk::PhysicalDevice,
) -> BTreeSet<CString> {
    // SAFETY: `pd` comes from this instance's enumeration.
    let props = unsafe { instance.enumerate_device_extension_properties(pd) }.unwrap_or_default();
    props
        .iter()
        .filter_map(|p| p.extension_name_as_c_str().ok().map(CStr::to_owned))
        .collect()
}

/// The queue family the context uses: graphics + compute when there is one (later passes
/// rasterise), else the first compute family.
pub(crate) fn pick_queue_family(
    instance: &ash::Instance,
    pd: vk::PhysicalDevice,
) -> Option<(u32, vk::QueueFamilyProperties)> {
    // SAFETY: `pd` comes from this instance's enumeration.
    let families = unsafe { instance.get_physical_device_queue_family_properties(pd) };
    let find = |want: vk::QueueFlags| {
        families
            .iter()
            .enumerate()
            .find(|(_, f)| f.queue_flags.contains(want) && f.queue_count > 0)
            .map(|(i, f)| (i as u32, *f))
    };
    find(vk::QueueFlags::GRAPHICS | vk::QueueFlags::COMPUTE)
        .or_else(|| find(vk::QueueFlags::COMPUTE))
}

/// Describes device `index`, including whether it meets the requirements.
pub(crate) fn describe(
    instance: &ash::Instance,
    instance_api: u32,
    index: usize,
    pd: vk::PhysicalDevice,
) -> DeviceInfo {
    // SAFETY: `pd` comes from this instance's enumeration; the chained struct outlives the call.
    let props = unsafe { instance.get_physical_device_properties(pd) };
    let mut driver = vk::PhysicalDeviceDriverProperties::default();
    let device_api = props.api_version;
    let has_props2 = device_api >= vk::API_VERSION_1_1 && instance_api >= vk::API_VERSION_1_1;
    if has_props2 {
        let mut props2 = vk::PhysicalDeviceProperties2::default().push_next(&mut driver);
        unsafe { instance.get_physical_device_properties2(pd, &mut props2) };
    }
    let text = |r: Result<&CStr, _>| {
        r.map(|s: &CStr| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let name = text(props.device_name_as_c_str());
    let driver_name = text(driver.driver_name_as_c_str());
    let driver_info = text(driver.driver_info_as_c_str());
    let v = props.driver_version;
    let driver_version = if props.vendor_id == 0x10de {
        format!(
            "{}.{}.{}.{}",
            v >> 22,
            (v >> 14) & 0xff,
            (v >> 6) & 0xff,
            v & 0x3f
        )
    } else {
        ApiVersion::from_vk(v).to_string()
    };

    let mut missing = Vec::new();
    if device_api < vk::API_VERSION_1_2 {
        missing.push(format!(
            "Vulkan 1.2 (it has {})",
            ApiVersion::from_vk(device_api)
        ));
    } else {
        let mut f12 = vk::PhysicalDeviceVulkan12Features::default();
        let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut f12);
        // SAFETY: as above; Vulkan 1.2 guarantees the Vulkan12Features struct is known.
        unsafe { instance.get_physical_device_features2(pd, &mut f2) };
        if f12.buffer_device_address == vk::FALSE {
            missing.push("buffer device address (bufferDeviceAddress)".to_string());
        }
    }
    if pick_queue_family(instance, pd).is_none() {
        missing.push("a compute queue".to_string());
    }
    DeviceInfo {
        index,
        name,
        kind: DeviceKind::from_vk(props.device_type),
        vendor_id: props.vendor_id,
        device_id: props.device_id,
        api_version: ApiVersion::from_vk(device_api),
        driver_name,
        driver_info,
        driver_version,
        missing: (!missing.is_empty()).then(|| missing.join(", ")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backends_need_acceleration_structures() {
        let none = Features::default();
        assert_eq!(
            none.trace_backends(),
            vec![TraceBackend::ComputeBvh, TraceBackend::Cpu]
        );
        // Ray query or RT pipeline alone are useless without acceleration structures.
        let no_as = Features {
            ray_query: true,
            ray_tracing_pipeline: true,
            ..Features::default()
        };
        assert_eq!(no_as.trace_backends(), none.trace_backends());
        let rq = Features {
            acceleration_structure: true,
            ray_query: true,
            ..Features::default()
        };
        assert_eq!(
            rq.trace_backends(),
            vec![
                TraceBackend::RayQuery,
                TraceBackend::ComputeBvh,
                TraceBackend::Cpu
            ]
        );
        let rtp = Features {
            acceleration_structure: true,
            ray_tracing_pipeline: true,
            ..Features::default()
        };
        assert_eq!(rtp.trace_backends()[0], TraceBackend::RtPipeline);
        assert!(!rtp.supports(TraceBackend::RayQuery));
        let names: Vec<&str> = TraceBackend::ALL.iter().map(|b| b.name()).collect();
        assert_eq!(names, ["rt-pipeline", "ray-query", "compute-bvh", "cpu"]);
    }

    #[test]
    fn device_kinds_rank_discrete_first() {
        let mut kinds = [
            DeviceKind::Cpu,
            DeviceKind::Other,
            DeviceKind::Integrated,
            DeviceKind::Virtual,
            DeviceKind::Discrete,
        ];
        kinds.sort();
        assert_eq!(
            kinds,
            [
                DeviceKind::Discrete,
                DeviceKind::Integrated,
                DeviceKind::Virtual,
                DeviceKind::Cpu,
                DeviceKind::Other
            ]
        );
    }
}
