//! Why the GPU frame could not be made or rendered: [`GpuFrameError`], with every pass's
//! failure named by the pass (`pass_err`).

/// Why the GPU frame could not be made or rendered.
#[derive(Debug, thiserror::Error)]
pub enum GpuFrameError {
    #[error(
        "image size {0}x{1} is too small for the GPU path: width and height must be at least 2"
    )]
    BadSize(u32, u32),
    #[error("the GPU frame needs a GPU trace backend; `--trace cpu` has no command buffers")]
    CpuTracer,
    /// The frame would not fit in the device's free memory; says which setting to lower
    /// and to what.
    #[error("{0}")]
    OutOfMemory(String),
    #[error("{0}")]
    Pass(String),
}

pub(crate) type Result<T> = std::result::Result<T, GpuFrameError>;

pub(crate) fn pass_err(what: &str) -> impl Fn(&dyn std::fmt::Display) -> GpuFrameError + '_ {
    move |e| GpuFrameError::Pass(format!("{what}: {e}"))
}
