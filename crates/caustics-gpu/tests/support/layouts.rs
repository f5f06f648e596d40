//! The push constants of the test shaders in `shaders/gpu_tests/`, declared once for the
//! tests (`mod support;`) and for `cargo xtask codegen`, which compiles this file by path and
//! writes [`GLSL`] to `shaders/common/generated/gpu_tests.glsl`.

use caustics_core::gpu_layout::{GpuStruct, Header, Item};

caustics_core::gpu_push! {
    /// The push constants of `fill.comp`.
    pub struct FillPush {
        /// The `uint` buffer written, by device address.
        pub values: u64 as Values,
        pub count: u32,
        pub pad: u32,
    }
}

caustics_core::gpu_push! {
    /// The push constants of `triangle.frag` and `passthrough.tesc`.
    pub struct TrianglePush {
        pub color: [f32; 4],
        pub tess_level: f32,
        pub pad: [f32; 3] as [float; 3],
    }
}

/// `shaders/common/generated/gpu_tests.glsl`.
pub const GLSL: Header = Header {
    name: "gpu_tests",
    doc: "The push constants of caustics-gpu's test shaders (shaders/gpu_tests/).",
    items: &[
        Item::Members(&FillPush::LAYOUT),
        Item::Members(&TrianglePush::LAYOUT),
    ],
};
