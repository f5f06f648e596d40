//! Errors of the Vulkan context. Every message names what is missing and what to do.

use ash::vk;

/// The Debian package that provides the Vulkan loader.
pub const LOADER_PACKAGE: &str = "libvulkan1";
/// The Debian package that provides lavapipe, the CPU Vulkan driver (Mesa >= 24.2 from
/// bookworm-backports has ray tracing).
pub const CPU_DRIVER_PACKAGE: &str = "mesa-vulkan-drivers";
/// The Debian package that provides `VK_LAYER_KHRONOS_validation`.
pub const VALIDATION_PACKAGE: &str = "vulkan-validationlayers";

/// What can go wrong while creating or using the context.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no Vulkan loader could be loaded ({reason}): install the Debian package `{LOADER_PACKAGE}`, and `{CPU_DRIVER_PACKAGE}` from bookworm-backports for a CPU driver (lavapipe)"
    )]
    LoaderMissing { reason: String },
    #[error(
        "the Vulkan loader found no device: install `{CPU_DRIVER_PACKAGE}` from bookworm-backports for the CPU driver lavapipe (Mesa >= 24.2), or a GPU driver"
    )]
    NoDevice,
    #[error(
        "no Vulkan device is usable: {details}; install `{CPU_DRIVER_PACKAGE}` from bookworm-backports for lavapipe, which has all of them"
    )]
    NoSuitableDevice { details: String },
    #[error("device {index} ({name}) cannot run this renderer: it lacks {missing}")]
    DeviceUnsuitable {
        index: usize,
        name: String,
        missing: String,
    },
    #[error(
        "device index {index} is out of range: there are {count} Vulkan device(s) (see `caustics info`)"
    )]
    DeviceIndexOutOfRange { index: usize, count: usize },
    #[error("CAUSTICS_DEVICE must be a device index such as 0, got `{value}`")]
    BadDeviceVariable { value: String },
    #[error(
        "the Vulkan instance supports only version {found}, 1.2 or newer is required: update the Vulkan loader (`{LOADER_PACKAGE}`)"
    )]
    InstanceTooOld { found: String },
    #[error(
        "validation was requested but VK_LAYER_KHRONOS_validation is not installed: install the Debian package `{VALIDATION_PACKAGE}`"
    )]
    ValidationLayerMissing,
    #[error("{what} is not supported by this device: {hint}")]
    Unsupported { what: String, hint: String },
    #[error("{what} failed: {result}")]
    Vulkan { what: String, result: vk::Result },
    #[error("allocating memory for {what} failed: {source}")]
    Allocation {
        what: String,
        source: gpu_allocator::AllocationError,
    },
    #[error(
        "the Vulkan device was lost (VK_ERROR_DEVICE_LOST) during {what}: the driver reset the GPU or crashed, and nothing more can run on it; run again, and if it repeats update the driver or lower the caustics map or the resolution (the driver's watchdog resets a GPU whose work runs too long)"
    )]
    DeviceLost { what: String },
    #[error(
        "{what} did not finish within {seconds} s: the GPU is hung or the work is far too heavy for it; lower the caustics map or the resolution, or set CAUSTICS_GPU_TIMEOUT to more seconds"
    )]
    Timeout { what: String, seconds: u64 },
    #[error("{0}")]
    Invalid(String),
}

/// Shorthand for results of this crate.
pub type Result<T, E = GpuError> = std::result::Result<T, E>;

/// Adds the operation's name to a raw Vulkan result.
pub(crate) trait VkContext<T> {
    fn what(self, what: impl Into<String>) -> Result<T>;
}

impl<T> VkContext<T> for std::result::Result<T, vk::Result> {
    fn what(self, what: impl Into<String>) -> Result<T> {
        self.map_err(|result| GpuError::Vulkan {
            what: what.into(),
            result,
        })
    }
}
