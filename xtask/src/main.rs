//! `cargo xtask`: the project's build chores, in Rust so that they run wherever cargo does.
//!
//! Commands:
//! - `cargo xtask shaders`: compiles every GLSL stage under `shaders/` to the committed
//!   SPIR-V in `shaders/spirv/` (see [`shaders`]), so `cargo build` never needs glslang.
//! - `cargo xtask shaders --check`: compiles into a temporary folder and fails, naming the
//!   stale files, when the committed SPIR-V differs from what the sources give.
//!
//! Following matklad's xtask pattern it has no dependencies beyond std; arguments are parsed
//! by hand.

mod shaders;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

const USAGE: &str = "\
usage: cargo xtask <command>

commands:
  shaders          compile shaders/**/*.{comp,vert,frag,...} to shaders/spirv/**/*.spv
  shaders --check  fail if the committed SPIR-V is stale (CI runs this)
  help             print this message";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    match args.as_slice() {
        ["shaders"] => finish(shaders::build(&shaders_dir()).map(|r| {
            println!("{r}");
            true
        })),
        ["shaders", "--check"] => finish(shaders::check(&shaders_dir()).map(|r| {
            println!("{r}");
            r.is_clean()
        })),
        ["help" | "--help" | "-h"] | [] => {
            println!("{USAGE}");
            ExitCode::SUCCESS
        }
        _ => {
            eprintln!("xtask: unknown arguments {args:?}\n\n{USAGE}");
            ExitCode::from(2)
        }
    }
}

/// Turns a command's outcome into the exit code: 0 when it succeeded and found nothing wrong.
fn finish(result: Result<bool, String>) -> ExitCode {
    match result {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("xtask: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// `shaders/` at the workspace root; xtask's manifest sits one folder below the root, and
/// using it (rather than the current directory) lets the command run from anywhere.
fn shaders_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask/ has a parent folder")
        .join("shaders")
}
