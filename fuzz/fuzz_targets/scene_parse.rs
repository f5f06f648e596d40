//! The scene-file parser on arbitrary bytes: every input is a scene or a `SceneError`, never
//! a panic, a hang or an unbounded allocation. Files the input names (meshes, glTF) resolve
//! against tests/scenes, so the loaders behind them are reached too.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/scenes");
        let _ = caustics_core::scene::parse(text, &base, "fuzz.toml");
    }
});
