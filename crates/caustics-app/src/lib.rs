//! The library half of `caustics-app`: the end-to-end GPU frame, so that integration tests
//! (`tests/frame_reference.rs`, `tests/goldens.rs`) can drive [`gpu_frame::GpuRenderer`]
//! directly and compare it with the reference renderer. The `caustics` binary (`main.rs`)
//! uses it from here.

pub mod gpu_frame;
