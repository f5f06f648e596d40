//! What the tests share with `cargo xtask codegen`.

pub mod layouts;
