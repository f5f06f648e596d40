//! Tests of the scene parser, its error messages and glTF loading.

use std::path::{Path, PathBuf};

use glam::Vec3;

use super::*;

/// A minimal valid scene; tests append or replace lines to make it invalid.
const MINIMAL: &str = r#"
[camera]
position = [0, 1, -5]
look_at = [0, 0, 0]

[light]
direction = [0, -2, 0]
irradiance = [1, 1, 1]

[water]
size = [4, 4]
"#;

fn parse_str(text: &str) -> Result<Scene, SceneError> {
    parse(text, Path::new("."), "test.toml")
}

fn probe(text: &str) {
    match parse_str(text) {
        Ok(_) => println!("OK"),
        Err(e) => println!("{e}\n  {e:?}"),
    }
}

#[test]
fn probe_messages() {
    probe("a = 1\nb = = 2\n");
    probe("[render]\nwidth = 480\nheight = 27 0\n");
    probe("x = [[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[1");
    probe("a = 1\na = 2\n");
    probe("é = \"x\"\n  [x\n");
}
