//! The glTF loader on arbitrary bytes (`.gltf` JSON or `.glb`): every input is its content or
//! a `SceneError`, never a panic, a hang or an unbounded allocation (an accessor claiming
//! billions of vertices is an error). External buffers resolve against the tool-made
//! fixtures' folder.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/scenes/assets/tools/fuzz.glb");
    let _ = caustics_core::scene::load_gltf_content_from_bytes(&path, data);
});
