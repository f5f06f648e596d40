//! The Vulkan context: instance, device, queue, allocator, pipeline cache, debug names and
//! validation messages.
//!
//! Inputs: [`ContextOptions`] and the environment variable `CAUSTICS_DEVICE=<index>`.
//! Outputs: a [`Context`] on the chosen device with every optional feature of [`Features`]
//! that the device has enabled. The Vulkan loader is loaded at run time, so a binary linked
//! against this crate starts on machines without libvulkan and gets
//! [`GpuError::LoaderMissing`] here.
//!
//! Device choice: `ContextOptions::device_index` when set, else `CAUSTICS_DEVICE`, else the
//! first usable device of the best kind (discrete, integrated, virtual, CPU).

use std::ffi::{CStr, CString, c_void};
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use ash::{ext, khr, vk};
use gpu_allocator::vulkan::{Allocator, AllocatorCreateDesc};
use gpu_allocator::{AllocationSizes, AllocatorDebugSettings};

use crate::error::{GpuError, Result, VkContext};
use crate::features::{self, DeviceInfo, Features, TARGET_API};
use crate::requirements::{DeviceRequirements, device_requirements};

/// The environment variable that names the Vulkan loader library to load instead of the
/// system's (`libvulkan.so.1`): for a loader outside the library path, and for tests of a
/// machine without one.
pub const LOADER_VARIABLE: &str = "CAUSTICS_VULKAN_LOADER";
/// The environment variable that caps [`Context::memory_budget`] (bytes).
pub const MEMORY_BUDGET_VARIABLE: &str = "CAUSTICS_MEMORY_BUDGET";

/// What [`Context::memory_budget`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MemoryBudget {
    /// Bytes of device-local memory this context may still allocate.
    pub free: u64,
    /// The device-local heaps' total size.
    pub device_local_size: u64,
    /// Whether the budget comes from VK_EXT_memory_budget (else from the heap sizes).
    pub from_extension: bool,
    /// Whether `CAUSTICS_MEMORY_BUDGET` capped it.
    pub capped: bool,
}

/// The environment variable of the GPU fault hook: `lost` makes every submission fail as on
/// a lost device (VK_ERROR_DEVICE_LOST), `timeout` leaves every submission unsent so its
/// wait times out as on a hung GPU (for the tests that both end with a clear error).
pub const GPU_FAULT_VARIABLE: &str = "CAUSTICS_FAULT_GPU";
/// The environment variable that sets how many seconds a submission may take before it is
/// reported as hung ([`DEFAULT_GPU_TIMEOUT_S`] when unset).
pub const GPU_TIMEOUT_VARIABLE: &str = "CAUSTICS_GPU_TIMEOUT";
/// Seconds a submission may take by default: far more than any frame on lavapipe.
pub const DEFAULT_GPU_TIMEOUT_S: u64 = 600;
/// The environment variable that picks a device by index.
pub const DEVICE_VARIABLE: &str = "CAUSTICS_DEVICE";
const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";
/// The environment variable that turns synchronisation validation off with `0`.
pub const SYNC_VALIDATION_VARIABLE: &str = "CAUSTICS_SYNC_VALIDATION";

/// Whether `layer` provides the instance extension `name`.
fn layer_has_extension(entry: &ash::Entry, layer: &CStr, name: &CStr) -> Result<bool> {
    // SAFETY: a global query with a valid layer name.
    let exts = unsafe { entry.enumerate_instance_extension_properties(Some(layer)) }
        .what("listing the validation layer's extensions")?;
    Ok(exts
        .iter()
        .any(|e| e.extension_name_as_c_str().is_ok_and(|n| n == name)))
}

/// How to create a [`Context`].
#[derive(Clone, Debug, Default)]
pub struct ContextOptions {
    /// Device index in the loader's list (see `caustics info`); overrides `CAUSTICS_DEVICE`.
    pub device_index: Option<usize>,
    /// Enable VK_LAYER_KHRONOS_validation and collect its messages.
    pub validation: bool,
    /// With `validation`, also the layer's synchronisation validation (read-after-write and
    /// write-after-write hazards between commands that no barrier orders), through
    /// VK_EXT_validation_features; ignored where the layer lacks that extension. The
    /// environment variable `CAUSTICS_SYNC_VALIDATION=0` turns it off (it slows recording).
    pub synchronization_validation: bool,
    /// Leave tessellation and geometry shaders off even where the device has them, as on a
    /// device without them (MoltenVK, many mobile GPUs): for tests and measurements of the
    /// paths that do without. [`Context::features`] then reports them absent.
    pub withhold_tessellation_and_geometry: bool,
}

/// Validation messages collected by the debug messenger.
#[derive(Default)]
struct Messages {
    errors: Vec<String>,
    warnings: Vec<String>,
}

/// What every object made by the context shares: it stays alive until the last buffer,
/// pipeline or timer is gone, so dropping those can never touch a destroyed device.
pub(crate) struct Shared {
    _entry: ash::Entry,
    pub(crate) instance: ash::Instance,
    pub(crate) physical_device: vk::PhysicalDevice,
    pub(crate) device: ash::Device,
    /// Whether the device and instance are this crate's to destroy (false on an engine's,
    /// [`Context::from_external`]).
    pub(crate) owns_device: bool,
    pub(crate) allocator: Mutex<Option<Allocator>>,
    debug_instance: Option<ext::debug_utils::Instance>,
    messenger: vk::DebugUtilsMessengerEXT,
    pub(crate) debug_device: Option<ext::debug_utils::Device>,
    /// Boxed so the messenger's user-data pointer stays valid while `Shared` moves.
    messages: Box<Mutex<Messages>>,
    pub(crate) live_buffers: AtomicUsize,
    pub(crate) live_images: AtomicUsize,
    /// Buffers and images created since the device was made, dropped ones included: how
    /// much a loop allocates per iteration, which [`Context::memory_usage`] reports.
    pub(crate) created: AtomicU64,
    /// How `vkCmdBeginRendering` is reached; `None` without dynamic rendering.
    pub(crate) dynamic_rendering: Option<DynamicRendering>,
    /// With [`Context::set_push_audit`], every push-constant block pushed through this
    /// context's pipelines, in recording order.
    pub(crate) push_log: Mutex<Option<Vec<PushRecord>>>,
    /// Set when a submission found the device lost or hung: nothing more is submitted or
    /// waited for (a wait on a hung GPU would never end).
    pub(crate) lost: std::sync::atomic::AtomicBool,
    /// Submissions made through the context, each waited for on the host.
    pub(crate) submissions: AtomicU64,
}

/// One push-constant block as a pipeline of the context pushed it
/// ([`Context::set_push_audit`]).
#[derive(Clone, Debug)]
pub struct PushRecord {
    /// The pipeline's name.
    pub pipeline: String,
    pub bytes: Vec<u8>,
}

/// Where the dynamic-rendering commands come from: Vulkan 1.3 core, or the KHR extension on
/// a 1.2 device (whose entry points have the `KHR` suffix).
pub(crate) enum DynamicRendering {
    Core,
    Khr(khr::dynamic_rendering::Device),
}

/// What a context's device and instance are, owned or an engine's, for [`Shared::new`].
struct Handles {
    entry: ash::Entry,
    instance: ash::Instance,
    physical_device: vk::PhysicalDevice,
    device: ash::Device,
    owns_device: bool,
    debug_instance: Option<ext::debug_utils::Instance>,
    messenger: vk::DebugUtilsMessengerEXT,
    messages: Box<Mutex<Messages>>,
}

impl Shared {
    /// The shared state of a context on `h`'s device with the objects made on it, and the
    /// extension entry points, which the context keeps.
    fn new(h: Handles, parts: DeviceParts) -> (Arc<Shared>, Extensions) {
        let shared = Arc::new(Shared {
            _entry: h.entry,
            instance: h.instance,
            physical_device: h.physical_device,
            device: h.device,
            owns_device: h.owns_device,
            allocator: Mutex::new(Some(parts.allocator)),
            debug_instance: h.debug_instance,
            messenger: h.messenger,
            debug_device: parts.debug_device,
            messages: h.messages,
            live_buffers: AtomicUsize::new(0),
            live_images: AtomicUsize::new(0),
            created: AtomicU64::new(0),
            dynamic_rendering: parts.dynamic_rendering,
            push_log: Mutex::new(None),
            lost: std::sync::atomic::AtomicBool::new(false),
            submissions: AtomicU64::new(0),
        });
        (shared, parts.extensions)
    }

    pub(crate) fn allocator(&self) -> MutexGuard<'_, Option<Allocator>> {
        // A panic while the lock was held leaves the allocator consistent (every call into it
        // is a single operation), so a poisoned lock is still usable.
        self.allocator.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub(crate) fn set_name<H: vk::Handle>(&self, handle: H, name: &str) {
        let Some(debug) = &self.debug_device else {
            return;
        };
        let Ok(name) = CString::new(name.replace('\0', " ")) else {
            return;
        };
        let info = vk::DebugUtilsObjectNameInfoEXT::default()
            .object_handle(handle)
            .object_name(&name);
        // SAFETY: the handle belongs to this device; a failure to name is not worth an error.
        let _ = unsafe { debug.set_debug_utils_object_name(&info) };
    }

    /// Keeps `bytes` pushed by `pipeline` when the push audit is on.
    pub(crate) fn log_push(&self, pipeline: &str, bytes: &[u8]) {
        let mut log = self.push_log.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(log) = log.as_mut() {
            log.push(PushRecord {
                pipeline: pipeline.to_string(),
                bytes: bytes.to_vec(),
            });
        }
    }

    pub(crate) fn begin_label(&self, cmd: vk::CommandBuffer, name: &str) {
        if let (Some(debug), Ok(name)) = (&self.debug_device, CString::new(name.replace('\0', " ")))
        {
            let label = vk::DebugUtilsLabelEXT::default().label_name(&name);
            // SAFETY: `cmd` is recording on this device.
            unsafe { debug.cmd_begin_debug_utils_label(cmd, &label) };
        }
    }

    pub(crate) fn end_label(&self, cmd: vk::CommandBuffer) {
        if let Some(debug) = &self.debug_device {
            // SAFETY: paired with `begin_label` on the same command buffer.
            unsafe { debug.cmd_end_debug_utils_label(cmd) };
        }
    }
}

impl Drop for Shared {
    fn drop(&mut self) {
        // SAFETY: every object made from this device holds an Arc to `Shared`, so none is
        // alive now; the allocator frees its blocks before the device goes.
        unsafe {
            // An engine's device is the engine's to wait for (the context waited for its
            // own queue when it was dropped).
            if self.owns_device && !self.lost.load(Ordering::Relaxed) {
                let _ = self.device.device_wait_idle();
            }
            self.allocator().take();
            if self.owns_device {
                self.device.destroy_device(None);
            }
            if let Some(d) = &self.debug_instance
                && self.messenger != vk::DebugUtilsMessengerEXT::null()
            {
                d.destroy_debug_utils_messenger(self.messenger, None);
            }
            if self.owns_device {
                self.instance.destroy_instance(None);
            }
        }
    }
}

/// Leaks found at shutdown (or whenever asked): live allocations, buffers and images.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct LeakReport {
    /// Live gpu-allocator allocations as (name, size in bytes).
    pub allocations: Vec<(String, u64)>,
    /// Buffers created by the context and not dropped yet.
    pub live_buffers: usize,
    /// Images created by the context and not dropped yet.
    pub live_images: usize,
}

impl LeakReport {
    pub fn is_empty(&self) -> bool {
        self.allocations.is_empty() && self.live_buffers == 0 && self.live_images == 0
    }
}

impl std::fmt::Display for LeakReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} live buffer(s), {} live image(s), {} live allocation(s)",
            self.live_buffers,
            self.live_images,
            self.allocations.len()
        )?;
        for (name, size) in &self.allocations {
            write!(f, "; `{name}` {size} bytes")?;
        }
        Ok(())
    }
}

/// What the allocator holds right now, and how many buffers and images were ever made: two
/// snapshots taken a number of frames apart show whether a frame loop leaks or churns.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct MemoryUsage {
    /// Live gpu-allocator allocations.
    pub allocations: usize,
    /// Bytes of those allocations.
    pub allocated_bytes: u64,
    /// Bytes of the memory blocks the allocator holds, free space included.
    pub reserved_bytes: u64,
    /// Memory blocks the allocator holds.
    pub blocks: usize,
    pub live_buffers: usize,
    pub live_images: usize,
    /// Buffers and images created since the context was made, dropped ones included.
    pub created: u64,
}

/// Optional extension entry points, present when the matching feature is.
pub struct Extensions {
    pub acceleration_structure: Option<khr::acceleration_structure::Device>,
    pub ray_tracing_pipeline: Option<khr::ray_tracing_pipeline::Device>,
    pub mesh_shader: Option<ext::mesh_shader::Device>,
}

/// The Vulkan context. Create one per renderer (or per test); it is `Send + Sync`, with
/// submissions serialised inside.
pub struct Context {
    pub(crate) shared: Arc<Shared>,
    queue: Mutex<vk::Queue>,
    queue_family: u32,
    command_pool: Mutex<vk::CommandPool>,
    pipeline_cache: vk::PipelineCache,
    devices: Vec<DeviceInfo>,
    chosen: usize,
    features: Features,
    api_version: u32,
    extensions: Extensions,
    validation: bool,
}

/// Lists the Vulkan devices without creating one (for reports such as `caustics info`).
pub fn enumerate_devices() -> Result<Vec<DeviceInfo>> {
    let entry = load_entry()?;
    let instance_api = instance_api(&entry)?;
    let app = vk::ApplicationInfo::default().api_version(instance_api);
    let info = vk::InstanceCreateInfo::default().application_info(&app);
    // SAFETY: a plain instance, destroyed below before `entry` goes.
    let instance = unsafe { entry.create_instance(&info, None) }.map_err(instance_error)?;
    let list = unsafe { instance.enumerate_physical_devices() }
        .what("listing Vulkan devices")
        .map(|pds| {
            pds.iter()
                .enumerate()
                .map(|(i, pd)| features::describe(&instance, instance_api, i, *pd))
                .collect::<Vec<_>>()
        });
    unsafe { instance.destroy_instance(None) };
    list
}

fn load_entry() -> Result<ash::Entry> {
    let err = |e: ash::LoadingError| GpuError::LoaderMissing {
        reason: e.to_string(),
    };
    // SAFETY: loading a Vulkan loader runs its initialisers, which is the point.
    match std::env::var_os(LOADER_VARIABLE) {
        Some(path) if !path.is_empty() => unsafe { ash::Entry::load_from(path) }.map_err(err),
        _ => unsafe { ash::Entry::load() }.map_err(err),
    }
}

/// The loader answers `ERROR_INCOMPATIBLE_DRIVER` when it found no driver at all.
fn instance_error(result: vk::Result) -> GpuError {
    match result {
        vk::Result::ERROR_INCOMPATIBLE_DRIVER => GpuError::NoDevice,
        result => GpuError::Vulkan {
            what: "creating the Vulkan instance".to_string(),
            result,
        },
    }
}

fn instance_api(entry: &ash::Entry) -> Result<u32> {
    // SAFETY: a global query.
    let found = unsafe { entry.try_enumerate_instance_version() }
        .what("querying the Vulkan instance version")?
        .unwrap_or(vk::API_VERSION_1_0);
    if found < vk::API_VERSION_1_2 {
        return Err(GpuError::InstanceTooOld {
            found: features::ApiVersion::from_vk(found).to_string(),
        });
    }
    Ok(found.min(TARGET_API))
}

unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    if data.is_null() || user.is_null() {
        return vk::FALSE;
    }
    // SAFETY: `user` is the `Mutex<Messages>` boxed in `Shared`, alive until the messenger is
    // destroyed; `data` is valid for the duration of the call.
    let (messages, data) = unsafe { (&*(user as *const Mutex<Messages>), &*data) };
    let text = unsafe { data.message_as_c_str() }
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let line = format!("[{types:?}] {text}");
    let mut m = messages.lock().unwrap_or_else(|e| e.into_inner());
    if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::ERROR) {
        m.errors.push(line);
    } else if severity.contains(vk::DebugUtilsMessageSeverityFlagsEXT::WARNING) {
        m.warnings.push(line);
    }
    vk::FALSE
}

/// An engine's Vulkan objects, for [`Context::from_external`]: raw handles of the same
/// loader (the process's libvulkan).
#[derive(Clone, Copy, Debug)]
pub struct ExternalDevice {
    pub instance: vk::Instance,
    /// `VkApplicationInfo::apiVersion` the instance was made with (at least Vulkan 1.2).
    pub api_version: u32,
    pub physical_device: vk::PhysicalDevice,
    pub device: vk::Device,
    /// A queue of [`DeviceRequirements::queue_family`] that the renderer submits to.
    pub queue: vk::Queue,
    /// Whether VK_EXT_debug_utils is enabled on the instance: then the context names its
    /// objects and labels its passes.
    pub debug_utils: bool,
    /// Whether the validation layer is enabled on the instance: with `debug_utils`, the
    /// context collects its messages ([`Context::validation_errors`]) through a messenger
    /// of its own.
    pub validation: bool,
}

/// The objects made on a device once it exists, the same for an owned and an engine's
/// device: the allocator, the debug-utils device functions and the extension entry points.
struct DeviceParts {
    allocator: Allocator,
    debug_device: Option<ext::debug_utils::Device>,
    dynamic_rendering: Option<DynamicRendering>,
    extensions: Extensions,
}

impl DeviceParts {
    fn new(
        instance: &ash::Instance,
        pd: vk::PhysicalDevice,
        device: &ash::Device,
        requirements: &DeviceRequirements,
        debug_utils: bool,
    ) -> Result<Self> {
        let features = &requirements.features;
        let allocator = Allocator::new(&AllocatorCreateDesc {
            instance: instance.clone(),
            device: device.clone(),
            physical_device: pd,
            debug_settings: AllocatorDebugSettings {
                log_leaks_on_shutdown: false,
                ..Default::default()
            },
            buffer_device_address: true,
            allocation_sizes: AllocationSizes::default(),
        })
        .map_err(|source| GpuError::Allocation {
            what: "the allocator".to_string(),
            source,
        })?;
        Ok(Self {
            allocator,
            debug_device: debug_utils.then(|| ext::debug_utils::Device::new(instance, device)),
            dynamic_rendering: match (
                features.dynamic_rendering,
                requirements.khr_dynamic_rendering,
            ) {
                (false, _) => None,
                (true, false) => Some(DynamicRendering::Core),
                (true, true) => Some(DynamicRendering::Khr(khr::dynamic_rendering::Device::new(
                    instance, device,
                ))),
            },
            extensions: Extensions {
                acceleration_structure: features
                    .acceleration_structure
                    .then(|| khr::acceleration_structure::Device::new(instance, device)),
                ray_tracing_pipeline: features
                    .ray_tracing_pipeline
                    .then(|| khr::ray_tracing_pipeline::Device::new(instance, device)),
                mesh_shader: features
                    .mesh_shader
                    .then(|| ext::mesh_shader::Device::new(instance, device)),
            },
        })
    }
}

/// The debug messenger's create info: errors and warnings of every type, to `user` (a
/// `Mutex<Messages>`).
fn messenger_info(user: *mut c_void) -> vk::DebugUtilsMessengerCreateInfoEXT<'static> {
    vk::DebugUtilsMessengerCreateInfoEXT::default()
        .message_severity(
            vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
                | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING,
        )
        .message_type(
            vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
        )
        .pfn_user_callback(Some(debug_callback))
        .user_data(user)
}

impl Context {
    /// Creates the instance and the device; see the module header for the device choice.
    pub fn new(options: &ContextOptions) -> Result<Context> {
        let requested = match options.device_index {
            Some(i) => Some(i),
            None => match std::env::var(DEVICE_VARIABLE) {
                Ok(v) if !v.trim().is_empty() => Some(
                    v.trim()
                        .parse::<usize>()
                        .map_err(|_| GpuError::BadDeviceVariable { value: v.clone() })?,
                ),
                _ => None,
            },
        };

        let entry = load_entry()?;
        let instance_api = instance_api(&entry)?;

        // SAFETY: global queries.
        let layers =
            unsafe { entry.enumerate_instance_layer_properties() }.what("listing Vulkan layers")?;
        let has_layer = |name: &CStr| {
            layers
                .iter()
                .any(|l| l.layer_name_as_c_str().is_ok_and(|n| n == name))
        };
        if options.validation && !has_layer(VALIDATION_LAYER) {
            return Err(GpuError::ValidationLayerMissing);
        }
        let instance_exts = unsafe { entry.enumerate_instance_extension_properties(None) }
            .what("listing Vulkan instance extensions")?;
        let has_debug_utils = instance_exts.iter().any(|e| {
            e.extension_name_as_c_str()
                .is_ok_and(|n| n == ext::debug_utils::NAME)
        });

        let messages: Box<Mutex<Messages>> = Box::default();
        let user = &*messages as *const Mutex<Messages> as *mut c_void;
        let mut messenger_info = messenger_info(user);

        let app_name = c"caustics";
        let app = vk::ApplicationInfo::default()
            .application_name(app_name)
            .engine_name(app_name)
            .api_version(instance_api);
        let layer_ptrs: Vec<*const i8> = if options.validation {
            vec![VALIDATION_LAYER.as_ptr()]
        } else {
            Vec::new()
        };
        let mut ext_ptrs: Vec<*const i8> = if has_debug_utils {
            vec![ext::debug_utils::NAME.as_ptr()]
        } else {
            Vec::new()
        };
        let sync_validation = options.validation
            && options.synchronization_validation
            && std::env::var(SYNC_VALIDATION_VARIABLE).map_or(true, |v| v != "0")
            && layer_has_extension(&entry, VALIDATION_LAYER, ext::validation_features::NAME)?;
        if sync_validation {
            ext_ptrs.push(ext::validation_features::NAME.as_ptr());
        }
        let enabled_features = [vk::ValidationFeatureEnableEXT::SYNCHRONIZATION_VALIDATION];
        let mut validation_features =
            vk::ValidationFeaturesEXT::default().enabled_validation_features(&enabled_features);
        let mut instance_info = vk::InstanceCreateInfo::default()
            .application_info(&app)
            .enabled_layer_names(&layer_ptrs)
            .enabled_extension_names(&ext_ptrs);
        if has_debug_utils && options.validation {
            // Chained so that messages from instance creation and destruction are caught too.
            instance_info = instance_info.push_next(&mut messenger_info);
        }
        if sync_validation {
            instance_info = instance_info.push_next(&mut validation_features);
        }
        // SAFETY: all pointers in the create info live until the call returns.
        let instance =
            unsafe { entry.create_instance(&instance_info, None) }.map_err(instance_error)?;
        // From here on a failure must destroy the instance; `Guard` does it.
        let guard = InstanceGuard(Some(instance.clone()));

        let (debug_instance, messenger) = if has_debug_utils && options.validation {
            let d = ext::debug_utils::Instance::new(&entry, &instance);
            let messenger_info = vk::DebugUtilsMessengerCreateInfoEXT {
                p_next: std::ptr::null(),
                ..messenger_info
            };
            // SAFETY: `user` points into `messages`, which outlives the messenger.
            let m = unsafe { d.create_debug_utils_messenger(&messenger_info, None) }
                .what("creating the debug messenger")?;
            (Some(d), m)
        } else if has_debug_utils {
            (
                Some(ext::debug_utils::Instance::new(&entry, &instance)),
                vk::DebugUtilsMessengerEXT::null(),
            )
        } else {
            (None, vk::DebugUtilsMessengerEXT::null())
        };
        let messenger_guard = MessengerGuard(debug_instance.clone(), messenger);

        let pds =
            unsafe { instance.enumerate_physical_devices() }.what("listing Vulkan devices")?;
        if pds.is_empty() {
            return Err(GpuError::NoDevice);
        }
        let devices: Vec<DeviceInfo> = pds
            .iter()
            .enumerate()
            .map(|(i, pd)| features::describe(&instance, instance_api, i, *pd))
            .collect();
        let chosen = match requested {
            Some(index) => {
                let d = devices.get(index).ok_or(GpuError::DeviceIndexOutOfRange {
                    index,
                    count: devices.len(),
                })?;
                if let Some(missing) = &d.missing {
                    return Err(GpuError::DeviceUnsuitable {
                        index,
                        name: d.name.clone(),
                        missing: missing.clone(),
                    });
                }
                index
            }
            None => devices
                .iter()
                .filter(|d| d.is_suitable())
                .min_by_key(|d| (d.kind, d.index))
                .map(|d| d.index)
                .ok_or_else(|| GpuError::NoSuitableDevice {
                    details: devices
                        .iter()
                        .map(|d| format!("{} lacks {}", d.name, d.missing.as_deref().unwrap_or("")))
                        .collect::<Vec<_>>()
                        .join("; "),
                })?,
        };
        let pd = pds[chosen];
        let requirements = device_requirements(
            &instance,
            pd,
            instance_api,
            options.withhold_tessellation_and_geometry,
        )?;
        let (api_version, queue_family) = (requirements.api_version, requirements.queue_family);
        let features = requirements.features;
        let device = create_device(&instance, pd, &requirements)?;
        let device_guard = DeviceGuard(Some(device.clone()));

        let parts = DeviceParts::new(&instance, pd, &device, &requirements, has_debug_utils)?;
        // Every guard is disarmed: `Shared` owns the instance, messenger and device now.
        std::mem::forget(device_guard);
        std::mem::forget(messenger_guard);
        std::mem::forget(guard);
        let (shared, extensions) = Shared::new(
            Handles {
                entry,
                instance,
                physical_device: pd,
                device,
                owns_device: true,
                debug_instance,
                messenger,
                messages,
            },
            parts,
        );
        // SAFETY: the family and queue index exist (queue_count > 0 was checked).
        let queue = unsafe { shared.device.get_device_queue(queue_family, 0) };
        Context::on_shared(
            shared,
            queue,
            queue_family,
            (devices, chosen),
            (features, api_version),
            extensions,
            options.validation,
        )
    }

    /// A context on an engine's device (see [`ExternalDevice`]), which the engine made with
    /// `requirements` (from [`device_requirements`] on the same physical device): the
    /// renderer's buffers, images and pipelines are made on it and its frames are recorded
    /// into the engine's command buffers; the context's own one-shot submissions (uploads,
    /// the tracer's builds, read-backs) go to the engine's queue and wait for their fence.
    /// Dropping the context destroys only what it made: the device and instance stay the
    /// engine's.
    ///
    /// # Safety
    /// The handles are valid and belong together: `device` was made on `physical_device` of
    /// `instance` with every extension of `requirements.extension_names()` and every feature
    /// of `requirements.feature_chain()` enabled, and `queue` is queue 0 or another queue of
    /// `requirements.queue_family`. They outlive the context and everything made through it.
    /// While a call of this context or of a renderer on it runs, no other thread uses
    /// `queue` (Vulkan's external synchronisation of `vkQueueSubmit`).
    pub unsafe fn from_external(
        external: &ExternalDevice,
        requirements: &DeviceRequirements,
    ) -> Result<Context> {
        let entry = load_entry()?;
        // SAFETY: the caller guarantees a valid instance and device of this loader.
        let instance = unsafe { ash::Instance::load(entry.static_fn(), external.instance) };
        let device = unsafe { ash::Device::load(instance.fp_v1_0(), external.device) };
        let pd = external.physical_device;
        let messages: Box<Mutex<Messages>> = Box::default();
        let (debug_instance, messenger) = match (external.debug_utils, external.validation) {
            (false, _) => (None, vk::DebugUtilsMessengerEXT::null()),
            (true, false) => (
                Some(ext::debug_utils::Instance::new(&entry, &instance)),
                vk::DebugUtilsMessengerEXT::null(),
            ),
            (true, true) => {
                // A messenger of the context's own on the engine's instance, for the
                // validation messages of its calls (the engine's own messengers still see
                // them too).
                let d = ext::debug_utils::Instance::new(&entry, &instance);
                let user = &*messages as *const Mutex<Messages> as *mut c_void;
                let info = messenger_info(user);
                // SAFETY: `user` points into `messages`, which outlives the messenger.
                let m = unsafe { d.create_debug_utils_messenger(&info, None) }
                    .what("creating the debug messenger")?;
                (Some(d), m)
            }
        };
        let messenger_guard = MessengerGuard(debug_instance.clone(), messenger);
        let list =
            unsafe { instance.enumerate_physical_devices() }.what("listing Vulkan devices")?;
        let api = external.api_version.min(TARGET_API);
        let devices: Vec<DeviceInfo> = list
            .iter()
            .enumerate()
            .map(|(i, p)| features::describe(&instance, api, i, *p))
            .collect();
        let chosen = list
            .iter()
            .position(|p| *p == pd)
            .ok_or_else(|| GpuError::Vulkan {
                what: "finding the engine's physical device among its instance's".to_string(),
                result: vk::Result::ERROR_INITIALIZATION_FAILED,
            })?;
        let parts = DeviceParts::new(&instance, pd, &device, requirements, external.debug_utils)?;
        std::mem::forget(messenger_guard);
        let (shared, extensions) = Shared::new(
            Handles {
                entry,
                instance,
                physical_device: pd,
                device,
                owns_device: false,
                debug_instance,
                messenger,
                messages,
            },
            parts,
        );
        Context::on_shared(
            shared,
            external.queue,
            requirements.queue_family,
            (devices, chosen),
            (requirements.features, requirements.api_version),
            extensions,
            external.validation,
        )
    }

    /// The rest of a context once its device is shared: the queue named, the one-shot
    /// command pool and the pipeline cache.
    fn on_shared(
        shared: Arc<Shared>,
        queue: vk::Queue,
        queue_family: u32,
        (devices, chosen): (Vec<DeviceInfo>, usize),
        (features, api_version): (Features, u32),
        extensions: Extensions,
        validation: bool,
    ) -> Result<Context> {
        let d = &shared.device;
        shared.set_name(queue, "main queue");
        if shared.owns_device {
            shared.set_name(shared.device.handle(), "caustics device");
        }
        let pool_info = vk::CommandPoolCreateInfo::default()
            .queue_family_index(queue_family)
            .flags(vk::CommandPoolCreateFlags::TRANSIENT);
        let command_pool =
            unsafe { d.create_command_pool(&pool_info, None) }.what("creating the command pool")?;
        shared.set_name(command_pool, "one-shot command pool");
        let pipeline_cache =
            match unsafe { d.create_pipeline_cache(&vk::PipelineCacheCreateInfo::default(), None) }
            {
                Ok(c) => c,
                Err(result) => {
                    unsafe { d.destroy_command_pool(command_pool, None) };
                    return Err(GpuError::Vulkan {
                        what: "creating the pipeline cache".to_string(),
                        result,
                    });
                }
            };
        shared.set_name(pipeline_cache, "pipeline cache");

        Ok(Context {
            shared,
            queue: Mutex::new(queue),
            queue_family,
            command_pool: Mutex::new(command_pool),
            pipeline_cache,
            devices,
            chosen,
            features,
            api_version,
            extensions,
            validation,
        })
    }

    /// Whether this context made its device (and instance), rather than running on an
    /// engine's ([`Context::from_external`]).
    pub fn owns_device(&self) -> bool {
        self.shared.owns_device
    }

    pub fn instance(&self) -> &ash::Instance {
        &self.shared.instance
    }

    pub fn device(&self) -> &ash::Device {
        &self.shared.device
    }

    pub fn physical_device(&self) -> vk::PhysicalDevice {
        self.shared.physical_device
    }

    pub fn queue_family(&self) -> u32 {
        self.queue_family
    }

    /// The pipeline cache every pipeline helper uses.
    pub fn pipeline_cache(&self) -> vk::PipelineCache {
        self.pipeline_cache
    }

    /// Every device the loader reported, usable or not.
    pub fn devices(&self) -> &[DeviceInfo] {
        &self.devices
    }

    /// The chosen device.
    pub fn device_info(&self) -> &DeviceInfo {
        &self.devices[self.chosen]
    }

    /// The Vulkan version the context runs at: the lower of the device's, the loader's and 1.3.
    pub fn api_version(&self) -> features::ApiVersion {
        features::ApiVersion::from_vk(self.api_version)
    }

    pub fn features(&self) -> &Features {
        &self.features
    }

    pub fn extensions(&self) -> &Extensions {
        &self.extensions
    }

    /// The device's ray-tracing pipeline limits (shader group handle size and alignments,
    /// the largest launch, the recursion depth), which shader binding tables and
    /// `vkCmdTraceRaysKHR` launches must respect; `None` without the ray-tracing pipeline
    /// feature. The `p_next` pointer of the result is null.
    pub fn ray_tracing_pipeline_properties(
        &self,
    ) -> Option<vk::PhysicalDeviceRayTracingPipelinePropertiesKHR<'static>> {
        if !self.features.ray_tracing_pipeline {
            return None;
        }
        let mut rt = vk::PhysicalDeviceRayTracingPipelinePropertiesKHR::default();
        let mut props = vk::PhysicalDeviceProperties2::default().push_next(&mut rt);
        // SAFETY: the chained struct belongs to an extension the device has enabled.
        unsafe {
            self.shared
                .instance
                .get_physical_device_properties2(self.shared.physical_device, &mut props)
        };
        rt.p_next = std::ptr::null_mut();
        Some(rt)
    }

    pub fn validation_enabled(&self) -> bool {
        self.validation
    }

    /// Turns the push audit on or off: while on, every push-constant block that a pipeline
    /// of this context records is kept (the buffer device addresses a pass hands its
    /// shaders are in them), for checks of what a pass reads and writes against what it
    /// declared ([`Context::take_push_log`]). Off (the default) it costs nothing.
    pub fn set_push_audit(&self, on: bool) {
        *self
            .shared
            .push_log
            .lock()
            .unwrap_or_else(|e| e.into_inner()) = on.then(Vec::new);
    }

    /// The push-constant blocks recorded since the last call (empty when the audit is off).
    pub fn take_push_log(&self) -> Vec<PushRecord> {
        let mut log = self
            .shared
            .push_log
            .lock()
            .unwrap_or_else(|e| e.into_inner());
        log.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// Keeps a push-constant block that code outside this crate pushed (a ray-tracing
    /// pipeline of its own) when the push audit is on.
    pub fn log_push(&self, pipeline: &str, bytes: &[u8]) {
        self.shared.log_push(pipeline, bytes);
    }

    /// Gives `handle` a debug name (shown by validation messages and capture tools); a no-op
    /// without VK_EXT_debug_utils. Names are lowercase phrases: "trace refracted caustics map".
    pub fn set_name<H: vk::Handle>(&self, handle: H, name: &str) {
        self.shared.set_name(handle, name);
    }

    /// Opens a debug label named `name` (a lowercase pass phrase) in `cmd`, shown by capture
    /// tools and validation messages; a no-op without VK_EXT_debug_utils. Close it with
    /// [`Context::end_label`] in the same command buffer.
    pub fn begin_label(&self, cmd: vk::CommandBuffer, name: &str) {
        self.shared.begin_label(cmd, name);
    }

    /// Closes the innermost debug label opened by [`Context::begin_label`].
    pub fn end_label(&self, cmd: vk::CommandBuffer) {
        self.shared.end_label(cmd);
    }

    /// Every validation error so far (empty without validation).
    pub fn validation_errors(&self) -> Vec<String> {
        self.messages().errors.clone()
    }

    /// Every validation warning so far.
    pub fn validation_warnings(&self) -> Vec<String> {
        self.messages().warnings.clone()
    }

    fn messages(&self) -> MutexGuard<'_, Messages> {
        self.shared
            .messages
            .lock()
            .unwrap_or_else(|e| e.into_inner())
    }

    /// Live allocations and buffers right now; empty when everything made was dropped.
    pub fn leak_report(&self) -> LeakReport {
        let allocations = self
            .shared
            .allocator()
            .as_ref()
            .map(|a| {
                a.generate_report()
                    .allocations
                    .into_iter()
                    .map(|r| (r.name, r.size))
                    .collect()
            })
            .unwrap_or_default();
        LeakReport {
            allocations,
            live_buffers: self.shared.live_buffers.load(Ordering::SeqCst),
            live_images: self.shared.live_images.load(Ordering::SeqCst),
        }
    }

    /// The allocator's live allocations and blocks and the object counters right now (see
    /// [`MemoryUsage`]).
    pub fn memory_usage(&self) -> MemoryUsage {
        let (allocations, allocated_bytes, reserved_bytes, blocks) = self
            .shared
            .allocator()
            .as_ref()
            .map(|a| {
                let r = a.generate_report();
                (
                    r.allocations.len(),
                    r.total_allocated_bytes,
                    r.total_reserved_bytes,
                    r.blocks.len(),
                )
            })
            .unwrap_or_default();
        MemoryUsage {
            allocations,
            allocated_bytes,
            reserved_bytes,
            blocks,
            live_buffers: self.shared.live_buffers.load(Ordering::SeqCst),
            live_images: self.shared.live_images.load(Ordering::SeqCst),
            created: self.shared.created.load(Ordering::SeqCst),
        }
    }

    /// Records `record` into a fresh command buffer labelled `name`, submits it and waits for
    /// it. The buffer ends with a barrier that makes every write visible to the host, so
    /// mapped buffers can be read right after.
    pub fn submit_and_wait<R>(
        &self,
        name: &str,
        record: impl FnOnce(vk::CommandBuffer) -> R,
    ) -> Result<R> {
        let d = &self.shared.device;
        let pool = self.command_pool.lock().unwrap_or_else(|e| e.into_inner());
        let alloc = vk::CommandBufferAllocateInfo::default()
            .command_pool(*pool)
            .level(vk::CommandBufferLevel::PRIMARY)
            .command_buffer_count(1);
        // SAFETY: the pool is locked for the whole recording and submission.
        let cmd = unsafe { d.allocate_command_buffers(&alloc) }
            .what(format!("allocating the command buffer for {name}"))?[0];
        let free = || unsafe { d.free_command_buffers(*pool, &[cmd]) };
        self.shared.set_name(cmd, name);
        let begin = vk::CommandBufferBeginInfo::default()
            .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT);
        if let Err(result) = unsafe { d.begin_command_buffer(cmd, &begin) } {
            free();
            return Err(GpuError::Vulkan {
                what: format!("beginning the command buffer for {name}"),
                result,
            });
        }
        self.shared.begin_label(cmd, name);
        let out = record(cmd);
        self.shared.end_label(cmd);
        let to_host = vk::MemoryBarrier::default()
            .src_access_mask(vk::AccessFlags::MEMORY_WRITE)
            .dst_access_mask(vk::AccessFlags::HOST_READ | vk::AccessFlags::MEMORY_READ);
        let result = unsafe {
            d.cmd_pipeline_barrier(
                cmd,
                vk::PipelineStageFlags::ALL_COMMANDS,
                vk::PipelineStageFlags::HOST | vk::PipelineStageFlags::ALL_COMMANDS,
                vk::DependencyFlags::empty(),
                &[to_host],
                &[],
                &[],
            );
            d.end_command_buffer(cmd)
        }
        .what(format!("recording {name}"))
        .and_then(|()| self.submit_one(d, cmd, name));
        // A command buffer that a hung GPU may still run is left to the device's end.
        if !self.is_lost() {
            free();
        }
        result.map(|()| out)
    }

    fn submit_one(&self, d: &ash::Device, cmd: vk::CommandBuffer, name: &str) -> Result<()> {
        if self.shared.lost.load(Ordering::Relaxed) {
            return Err(GpuError::DeviceLost {
                what: format!("{name} (lost earlier)"),
            });
        }
        let fault = std::env::var(GPU_FAULT_VARIABLE).unwrap_or_default();
        let seconds = std::env::var(GPU_TIMEOUT_VARIABLE)
            .ok()
            .and_then(|v| v.trim().parse::<u64>().ok())
            .filter(|&s| s > 0)
            .unwrap_or(DEFAULT_GPU_TIMEOUT_S);
        // SAFETY: the fence is waited on and destroyed before returning (unless the wait
        // timed out or the device was lost: then it may still be pending and is left alone).
        let fence = unsafe { d.create_fence(&vk::FenceCreateInfo::default(), None) }
            .what("creating a fence")?;
        self.shared.set_name(fence, &format!("{name} fence"));
        let cmds = [cmd];
        let submit = vk::SubmitInfo::default().command_buffers(&cmds);
        self.shared.submissions.fetch_add(1, Ordering::Relaxed);
        let submitted = match fault.trim() {
            // The fault hook: the submission "fails" as a lost device's does, or is never
            // made, so the wait below times out as a hung GPU's would.
            "lost" => Err(vk::Result::ERROR_DEVICE_LOST),
            "timeout" => Ok(()),
            _ => {
                let queue = self.queue.lock().unwrap_or_else(|e| e.into_inner());
                unsafe { d.queue_submit(*queue, &[submit], fence) }
            }
        };
        let waited = submitted.and_then(|()| unsafe {
            d.wait_for_fences(&[fence], true, seconds.saturating_mul(1_000_000_000))
        });
        match waited {
            Ok(()) => {
                unsafe { d.destroy_fence(fence, None) };
                Ok(())
            }
            Err(vk::Result::ERROR_DEVICE_LOST) => {
                self.shared.lost.store(true, Ordering::Relaxed);
                Err(GpuError::DeviceLost {
                    what: name.to_string(),
                })
            }
            Err(vk::Result::TIMEOUT) => {
                self.shared.lost.store(true, Ordering::Relaxed);
                Err(GpuError::Timeout {
                    what: name.to_string(),
                    seconds,
                })
            }
            Err(result) => {
                unsafe { d.destroy_fence(fence, None) };
                Err(GpuError::Vulkan {
                    what: format!("submitting and waiting for {name}"),
                    result,
                })
            }
        }
    }

    /// The device-local memory this context may still allocate: for every `DEVICE_LOCAL`
    /// heap, its budget less its usage (VK_EXT_memory_budget, which counts every process's
    /// allocations), or without the extension its size less what this context holds. The
    /// environment variable `CAUSTICS_MEMORY_BUDGET` (bytes) caps it, for tests and for
    /// leaving memory to other work.
    pub fn memory_budget(&self) -> MemoryBudget {
        let instance = &self.shared.instance;
        let pd = self.shared.physical_device;
        let mut budget = vk::PhysicalDeviceMemoryBudgetPropertiesEXT::default();
        let mut props = vk::PhysicalDeviceMemoryProperties2::default();
        if self.features.memory_budget {
            props = props.push_next(&mut budget);
        }
        // SAFETY: `pd` belongs to this instance; the budget struct is chained only where the
        // device has (and the context enabled) VK_EXT_memory_budget.
        unsafe { instance.get_physical_device_memory_properties2(pd, &mut props) };
        let memory = props.memory_properties;
        let held = self.memory_usage().reserved_bytes;
        let mut free = 0u64;
        let mut size = 0u64;
        for (i, heap) in memory.memory_heaps_as_slice().iter().enumerate() {
            if !heap.flags.contains(vk::MemoryHeapFlags::DEVICE_LOCAL) {
                continue;
            }
            size += heap.size;
            free += match self.features.memory_budget {
                true => budget.heap_budget[i].saturating_sub(budget.heap_usage[i]),
                false => heap.size,
            };
        }
        if !self.features.memory_budget {
            free = free.saturating_sub(held);
        }
        let cap = std::env::var(MEMORY_BUDGET_VARIABLE)
            .ok()
            .and_then(|v| v.trim().parse::<u64>().ok());
        MemoryBudget {
            free: cap.map_or(free, |c| c.min(free)),
            device_local_size: size,
            from_extension: self.features.memory_budget,
            capped: cap.is_some(),
        }
    }

    /// How many submissions this context has made (its own: `submit_and_wait`, which each
    /// wait on the host; not an engine's submissions of command buffers it recorded into).
    pub fn submission_count(&self) -> u64 {
        self.shared.submissions.load(Ordering::Relaxed)
    }

    /// Whether a submission found the device lost or hung; nothing more runs on it then.
    pub fn is_lost(&self) -> bool {
        self.shared.lost.load(Ordering::Relaxed)
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        let d = &self.shared.device;
        // SAFETY: waiting idle first, so the pool's buffers and the cache are unused; on an
        // engine's device only for the queue the context submits to, whose use the engine
        // leaves to the context during its calls.
        unsafe {
            if self.shared.lost.load(Ordering::Relaxed) {
                // A hung GPU never goes idle, and its pool may hold a pending command
                // buffer: leave both to the device's end.
                return;
            } else if self.shared.owns_device {
                let _ = d.device_wait_idle();
            } else {
                let queue = self.queue.get_mut().unwrap_or_else(|e| e.into_inner());
                let _ = d.queue_wait_idle(*queue);
            }
            d.destroy_pipeline_cache(self.pipeline_cache, None);
            d.destroy_command_pool(
                *self
                    .command_pool
                    .get_mut()
                    .unwrap_or_else(|e| e.into_inner()),
                None,
            );
        }
        let leaks = self.leak_report();
        if !leaks.is_empty() {
            eprintln!("caustics-gpu: leak report at shutdown: {leaks}");
        }
    }
}

/// Destroys the instance if context creation fails half-way.
struct InstanceGuard(Option<ash::Instance>);

impl Drop for InstanceGuard {
    fn drop(&mut self) {
        if let Some(i) = self.0.take() {
            // SAFETY: only reached on an error path, before anything else owns the instance;
            // the messenger and device guards drop first (declared later).
            unsafe { i.destroy_instance(None) };
        }
    }
}

struct MessengerGuard(
    Option<ext::debug_utils::Instance>,
    vk::DebugUtilsMessengerEXT,
);

impl Drop for MessengerGuard {
    fn drop(&mut self) {
        if let Some(d) = &self.0
            && self.1 != vk::DebugUtilsMessengerEXT::null()
        {
            // SAFETY: error path only; the messenger was created from this instance.
            unsafe { d.destroy_debug_utils_messenger(self.1, None) };
        }
    }
}

struct DeviceGuard(Option<ash::Device>);

impl Drop for DeviceGuard {
    fn drop(&mut self) {
        if let Some(d) = self.0.take() {
            // SAFETY: error path only, nothing was created on the device yet.
            unsafe { d.destroy_device(None) };
        }
    }
}

/// Creates the device on `pd` with everything [`device_requirements`] asks for (every
/// optional feature the device has), one queue in its queue family.
fn create_device(
    instance: &ash::Instance,
    pd: vk::PhysicalDevice,
    requirements: &DeviceRequirements,
) -> Result<ash::Device> {
    let priorities = [1.0f32];
    let queues = [vk::DeviceQueueCreateInfo::default()
        .queue_family_index(requirements.queue_family)
        .queue_priorities(&priorities)];
    let ext_names = requirements.extension_names();
    let mut chain = requirements.feature_chain();
    let mut info = vk::DeviceCreateInfo::default()
        .queue_create_infos(&queues)
        .enabled_extension_names(&ext_names);
    info.p_next = chain.features2() as *mut vk::PhysicalDeviceFeatures2 as *const c_void;
    // SAFETY: every enabled feature was reported by the probe and every struct in the chain
    // belongs to an enabled extension or to the Vulkan version the context runs at; the
    // chain and the names live until the call returns.
    unsafe { instance.create_device(pd, &info, None) }.what("creating the Vulkan device")
}
