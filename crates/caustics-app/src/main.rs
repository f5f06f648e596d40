//! The `caustics` binary: `render` (headless, PNG + multi-layer EXR, one frame or an
//! animation sequence, on the GPU frame of `caustics-frame` or the CPU reference renderer),
//! `info` (scene, device and trace-backend report, with `--trace` one backend's self-test),
//! `bench` (per-pass GPU times of the GPU frame) and `bench --trace` (trace-backend
//! throughput), `view` (the interactive viewer): one module each (`render.rs`, `info.rs`,
//! `bench/`, `view/`), with what they share in `common.rs`; `main.rs` only dispatches.
//!
//! Every failure prints one message naming the problem and what to do, and exits with
//! code 2; nothing the user types makes it panic.

mod bench;
mod common;
#[cfg(test)]
mod frame_loop_tests;
mod info;
mod output;
mod render;
mod trace;
mod view;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::bench::{BenchArgs, bench};
use crate::info::{InfoArgs, info};
use crate::render::{RenderArgs, render};
use crate::view::{ViewArgs, view};

#[derive(Parser)]
#[command(
    name = "caustics",
    version,
    about = "Surface and volumetric water caustics renderer"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene (or an animation sequence) to tone-mapped PNGs and multi-layer linear
    /// EXRs.
    Render(RenderArgs),
    /// Print the scene summary and which backends can run here.
    Info(InfoArgs),
    /// Benchmark: per-pass GPU times of the GPU frame; with `--trace`, the trace backends'
    /// throughput on caustic rays.
    Bench(BenchArgs),
    /// Interactive viewer: the GPU frame in a window, with an orbit camera, the clock
    /// running, the `[render]` toggles and per-pass GPU times (needs a display).
    View(ViewArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Render(args) => render(args),
        Command::Info(args) => info(args.scene.as_deref(), args.validate, args.trace),
        Command::Bench(args) => bench(args),
        Command::View(args) => view(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
