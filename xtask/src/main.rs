//! `cargo xtask`: the project's build chores, in Rust so that they run wherever cargo does.
//!
//! Commands:
//! - `cargo xtask shaders`: compiles every GLSL stage under `shaders/` to the committed
//!   SPIR-V in `shaders/spirv/` (see [`shaders`]), so `cargo build` never needs glslang.
//! - `cargo xtask shaders --check`: compiles into a temporary folder and fails, naming the
//!   stale files, when the committed SPIR-V differs from what the sources give.
//! - `cargo xtask codegen`: writes the GLSL declarations of the structs and constants the
//!   crates share with their shaders (`caustics_core::gpu_layout`) to
//!   `shaders/common/generated/` (see [`codegen`]).
//! - `cargo xtask codegen --check`: fails, naming the stale files, when the committed
//!   headers differ from what the Rust declarations give, or naming the member, when
//!   glslang lays a declared struct out otherwise than Rust does.
//! - `cargo xtask golden`: runs the golden-image tests of the GPU frame's intermediates
//!   (`crates/caustics-frame/tests/goldens.rs`); `--bless` runs them with `CAUSTICS_BLESS=1`,
//!   which rewrites `tests/goldens/*.png` from this machine's render instead of comparing.
//!
//! Following matklad's xtask pattern it has few dependencies: std, and for `codegen` the
//! crates whose layouts it renders; arguments are parsed by hand.

mod codegen;
mod shaders;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

const USAGE: &str = "\
usage: cargo xtask <command>

commands:
  codegen          write shaders/common/generated/*.glsl from the Rust layout declarations
  codegen --check  fail if the committed generated GLSL is stale or glslang lays a
                   declared struct out otherwise than Rust (CI runs this)
  shaders          compile shaders/**/*.{comp,vert,frag,...} to shaders/spirv/**/*.spv
  shaders --check  fail if the committed SPIR-V is stale (CI runs this)
  golden           compare the GPU frame's intermediates with tests/goldens/*.png (FLIP)
  golden --bless   rewrite tests/goldens/*.png from this machine's render
  help             print this message";

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    match args.as_slice() {
        ["codegen"] => finish(codegen::build(&root_dir(), &codegen::headers()).map(|r| {
            println!("{r}");
            true
        })),
        ["codegen", "--check"] => {
            finish(codegen::check(&root_dir(), &codegen::headers()).map(|r| {
                println!("{r}");
                r.is_clean()
            }))
        }
        ["shaders"] => finish(shaders::build(&shaders_dir()).map(|r| {
            println!("{r}");
            true
        })),
        ["shaders", "--check"] => finish(shaders::check(&shaders_dir()).map(|r| {
            println!("{r}");
            r.is_clean()
        })),
        ["golden"] => finish(golden(false)),
        ["golden", "--bless"] => finish(golden(true)),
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

/// The workspace root, above `shaders/`.
fn root_dir() -> PathBuf {
    shaders_dir()
        .parent()
        .expect("shaders/ has a parent folder")
        .to_path_buf()
}

/// Runs the golden-image tests (`cargo test -p caustics-frame --test goldens`), in bless mode
/// through the `CAUSTICS_BLESS` variable the test reads.
fn golden(bless: bool) -> Result<bool, String> {
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let root = root_dir();
    let mut command = std::process::Command::new(cargo);
    command
        .current_dir(&root)
        .args(["test", "-p", "caustics-frame", "--test", "goldens"]);
    if bless {
        command.env("CAUSTICS_BLESS", "1");
    }
    let status = command
        .status()
        .map_err(|e| format!("cannot run cargo test: {e}"))?;
    if bless && status.success() {
        println!("blessed tests/goldens/*.png; look at them before committing");
    }
    Ok(status.success())
}
