//! Scenes: the validated model, the TOML scene-file parser with its errors, glTF loading,
//! built-in primitive meshes and the built-in default scene.
//!
//! Inputs: a scene file (docs/scene-format.md) or its text. Output: a validated [`Scene`]
//! or a [`SceneError`] that names the file, the key and what to change.

pub mod controls;
mod error;
mod gltf;
mod model;
mod parse;
pub mod primitives;
mod reader;

use std::path::Path;

pub use controls::{LiveControls, Wind, write_live_values};
pub use error::SceneError;
pub use gltf::{
    GltfContent, load_gltf, load_gltf_content, load_gltf_content_from_bytes, merge_parts,
};
pub use model::*;
pub use parse::{DEFAULT_ALBEDO, DEFAULT_SPHERE_SEGMENTS, DEFAULT_TERRAIN_RESOLUTION, parse};

/// The text of the built-in default scene.
pub const DEFAULT_SCENE_TOML: &str = include_str!("default.toml");

/// Reads and parses the scene file at `path`; relative paths inside it are resolved against
/// its folder, and the returned scene's `source` is `path`.
pub fn load(path: &Path) -> Result<Scene, SceneError> {
    Ok(load_with_text(path)?.0)
}

/// [`load`], also returning the text the scene was parsed from (one read of the file, so
/// the two always agree; what a viewer writes live values into).
pub fn load_with_text(path: &Path) -> Result<(Scene, String), SceneError> {
    let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io {
        path: path.to_owned(),
        source,
    })?;
    let base = path.parent().unwrap_or(Path::new("."));
    let mut scene = parse(&text, base, &path.display().to_string())?;
    scene.source = Some(path.to_owned());
    Ok((scene, text))
}

impl Scene {
    /// The built-in default scene: a pool with pillars, rocks and a bobbing box under an FFT
    /// ocean, lit by a sun 50 degrees above the horizon, with camera presets `above` and
    /// `below` and the chapter's three views from below with the volumetric bounce
    /// (`below_bounce`, `below_bounce_high`, `below_box`). It uses only built-in meshes, so it
    /// never touches the file system.
    pub fn builtin_default() -> Scene {
        parse(
            DEFAULT_SCENE_TOML,
            Path::new("."),
            "<built-in default scene>",
        )
        .expect("the embedded default scene parses (checked by a unit test)")
    }
}
#[cfg(test)]
mod tests;
