//! The Vulkan context of the renderer (ash + gpu-allocator).
//!
//! - [`context`]: instance, device choice (`CAUSTICS_DEVICE`), validation messages, debug
//!   names, the one-shot command helper, the ray-tracing pipeline limits, the leak
//!   report and the memory-usage snapshot.
//! - [`features`]: the device description and optional-feature probe, and the trace backends
//!   a device can run.
//! - [`requirements`]: what the renderer needs of a device an engine makes (extensions,
//!   the feature chain, the queue family), and what [`Context::new`] enables itself.
//! - [`buffer`]: buffers owning their allocation, staging upload and readback.
//! - [`image`]: 2D images owning their allocation and a view, readback through staging.
//! - [`commands`]: the [`Recorder`] handle: access kinds and barriers, dynamic rendering,
//!   image-to-buffer copies, debug labels.
//! - [`pipeline`]: compute pipelines from committed SPIR-V.
//! - [`graphics`]: graphics pipelines (vertex, optional tessellation, geometry and
//!   fragment stages) for dynamic rendering.
//! - [`timer`]: per-pass GPU milliseconds from timestamp queries.
//!
//! Every object made through a [`Context`] keeps the device alive until it is dropped, so
//! drop order never causes use-after-free; objects still alive when the context is dropped
//! are reported as leaks on stderr.

pub mod buffer;
pub mod commands;
pub mod context;
pub mod error;
pub mod features;
pub mod graphics;
pub mod image;
pub mod pipeline;
pub mod requirements;
pub mod testing;
pub mod timer;

pub use ash::vk;
pub use buffer::Buffer;
pub use commands::{
    Access, BufferBarrier, ColorTarget, DepthTarget, ImageBarrier, Recorder, Rendering,
};
pub use context::{
    Context, ContextOptions, DEFAULT_GPU_TIMEOUT_S, DEVICE_VARIABLE, ExternalDevice,
    GPU_FAULT_VARIABLE, GPU_TIMEOUT_VARIABLE, LOADER_VARIABLE, LeakReport, MEMORY_BUDGET_VARIABLE,
    MemoryBudget, MemoryUsage, PushRecord, SYNC_VALIDATION_VARIABLE, enumerate_devices,
};
pub use error::{CPU_DRIVER_PACKAGE, GpuError, LOADER_PACKAGE, Result, VALIDATION_PACKAGE};
pub use features::{ApiVersion, DeviceInfo, DeviceKind, Features, TraceBackend};
pub use gpu_allocator::MemoryLocation;
pub use graphics::{
    Blend, ColorAttachment, DepthAttachment, GraphicsPipeline, GraphicsPipelineDesc, Tessellation,
};
pub use image::{Image, ImageDesc, format_aspect, texel_bytes};
pub use pipeline::{ComputePipeline, ComputePipelineDesc};
pub use requirements::{DeviceRequirements, FeatureChain, device_requirements};
pub use timer::{GpuTimer, PartTimer, PassTime};

/// The context and the objects made from it can be shared between threads.
const _: () = {
    const fn send_sync<T: Send + Sync>() {}
    send_sync::<Context>();
    send_sync::<Buffer>();
    send_sync::<ComputePipeline>();
    send_sync::<GraphicsPipeline>();
    send_sync::<Image>();
    send_sync::<Recorder>();
    send_sync::<GpuTimer>();
};
