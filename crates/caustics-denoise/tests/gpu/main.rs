//! The GPU passes of step 7 against the CPU references of this crate, on the machine's device
//! (lavapipe in CI) with validation on, every channel of every pixel within `TOL` of the CPU's;
//! every test ends with no validation error and nothing left allocated.

mod inputs;

mod blur;
mod combine;
mod errors;
mod upsample;
mod weights;

use caustics_core::image::ImageRgb;
use caustics_denoise::gpu;
use caustics_gpu::{Buffer, Context};

/// Relative bound per channel between GPU and CPU. The shaders evaluate the CPU's expressions
/// in its order without contraction, so only `exp`, `pow` and division round differently (a few
/// ulp, ~1e-7 relative in a weight); a weighted mean moves by at most its weights' relative
/// error, and iterations and chained passes add up a handful of those. `weights_are_all_tested`
/// shows that dropping any one weight from the CPU reference moves it from the GPU by far more.
pub const TOL: f32 = 1e-5;

/// The image sizes of the comparisons: odd (37x23) to catch edge handling, even (64x64), and
/// tiny (1x1, 2x2, 3x1).
pub const SIZES: [(u32, u32); 5] = [(37, 23), (64, 64), (1, 1), (2, 2), (3, 1)];

/// The largest per-channel relative difference of `a` from the reference `b`, and where.
pub fn max_relative_error(a: &ImageRgb, b: &ImageRgb) -> (f32, u32, u32) {
    assert_eq!((a.width, a.height), (b.width, b.height));
    let mut worst = (0.0f32, 0, 0);
    for y in 0..a.height {
        for x in 0..a.width {
            let (p, q) = (*a.get(x, y), *b.get(x, y));
            for c in 0..3 {
                let err = if p[c] == q[c] {
                    0.0
                } else {
                    (p[c] - q[c]).abs() / q[c].abs().max(1e-20)
                };
                // NaN errors (a NaN pixel) must count as the worst.
                if err.is_nan() || err > worst.0 {
                    worst = (if err.is_nan() { f32::INFINITY } else { err }, x, y);
                }
            }
        }
    }
    worst
}

/// Asserts that the GPU's image is the CPU's within `TOL`; returns the largest error.
pub fn assert_close(what: &str, gpu: &ImageRgb, cpu: &ImageRgb) -> f32 {
    let (err, x, y) = max_relative_error(gpu, cpu);
    assert!(
        err <= TOL,
        "{what}: pixel ({x}, {y}) is {} on the GPU and {} on the CPU: relative error {err:e} \
         > {TOL:e}",
        gpu.get(x, y),
        cpu.get(x, y)
    );
    err
}

pub fn upload(ctx: &Context, img: &ImageRgb, name: &str) -> Buffer {
    gpu::upload_rgb(ctx, img, name).expect("upload image")
}

pub fn read(ctx: &Context, buffer: &Buffer, width: u32, height: u32) -> ImageRgb {
    gpu::read_back_rgb(ctx, buffer, width, height).expect("read back")
}
