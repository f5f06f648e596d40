//! Scenes: the validated model, the TOML scene-file parser with its errors, glTF loading,
//! built-in primitive meshes and the built-in default scene.

mod model;

pub use model::*;
