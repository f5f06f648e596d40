//! The cases the hardware trace backends share (`tests/ray_query.rs`, `tests/rt_pipeline.rs`),
//! by subject (`instanced`, `watertight`, `precision`, `launches`), each against the CPU oracle
//! with validation on, ending with no validation error and nothing left allocated. A backend
//! plugs in through [`HardwareTracer`]; [`hardware_tracer_tests!`] expands to one `#[test]` each.

mod instanced;
mod launches;
mod precision;
mod scenes;
mod watertight;

pub use instanced::{
    any_hit_agrees_with_closest_hit, empty_scene_misses_everything,
    instanced_meshes_match_the_oracle, masks_select_instances, record_into_caller_buffers,
    update_transforms_moves_hits,
};
pub use launches::{more_rays_than_one_launch_row, throughput};
pub use precision::{
    degenerate_rays_and_transforms, degenerate_triangles_are_never_hit, large_and_small_coordinates,
};
pub use watertight::{grid_vertices_edges_and_grazing_rays, rays_from_inside_closed_meshes_hit};

use caustics_gpu::testing::validated_context;
use caustics_gpu::{Buffer, Context, Result, vk};
use caustics_trace::CpuScene;
use caustics_trace::gpu_types::{Agreement, GpuHit, GpuRay, compare, trace_cpu};
use caustics_trace::vulkan::GpuScene;

/// The bar of the issue: share of rays with the same instance and primitive.
pub const SAME_IDS: f64 = 0.999;
/// Largest relative difference of `t` where the ids agree.
pub const T_RELATIVE: f32 = 1e-4;

/// What the shared cases need of a backend.
pub trait HardwareTracer: Sized {
    /// The backend's name in messages ("ray-query").
    const NAME: &'static str;
    /// The extensions the backend needs; its error on a device without them names them.
    const EXTENSIONS: [&'static str; 2];
    /// The pipeline stage whose shaders write the hits, for barriers between traces.
    const STAGE: vk::PipelineStageFlags;
    /// The environment variable that sets the throughput case's ray count (and turns
    /// validation off for timing).
    const THROUGHPUT_VARIABLE: &'static str;

    fn create(ctx: &Context) -> Result<Self>;
    fn trace_rays(&self, ctx: &Context, scene: &GpuScene, rays: &[GpuRay]) -> Result<Vec<GpuHit>>;
    fn record_rays(
        &self,
        cmd: vk::CommandBuffer,
        scene: &GpuScene,
        rays: &Buffer,
        hits: &Buffer,
        count: u32,
    ) -> Result<()>;
    /// Whether the device has what the backend needs.
    fn supported(ctx: &Context) -> bool;
}

/// One `#[test]` per shared case for backend `$t` (include this module with
/// `#[macro_use] mod common;`).
macro_rules! hardware_tracer_tests {
    ($t:ty) => {
        hardware_tracer_tests!(
            $t;
            instanced_meshes_match_the_oracle,
            empty_scene_misses_everything,
            record_into_caller_buffers,
            masks_select_instances,
            grid_vertices_edges_and_grazing_rays,
            rays_from_inside_closed_meshes_hit,
            large_and_small_coordinates,
            update_transforms_moves_hits,
            degenerate_rays_and_transforms,
            degenerate_triangles_are_never_hit,
            any_hit_agrees_with_closest_hit,
            more_rays_than_one_launch_row,
            throughput
        );
    };
    ($t:ty; $($case:ident),+) => {
        $(
            #[test]
            fn $case() {
                common::$case::<$t>();
            }
        )+
    };
}

/// The tracer on a validated context. A device without the backend's extensions fails the
/// test with the backend's own error, after checking that it names both extensions.
pub fn setup<T: HardwareTracer>() -> (Context, T) {
    setup_with(validated_context())
}

fn setup_with<T: HardwareTracer>(ctx: Context) -> (Context, T) {
    match T::create(&ctx) {
        Ok(t) => (ctx, t),
        Err(e) => {
            assert!(!T::supported(&ctx), "{}: {e}", T::NAME);
            let text = e.to_string();
            for ext in T::EXTENSIONS {
                assert!(text.contains(ext), "the error does not name {ext}: {text}");
            }
            panic!(
                "the {} backend cannot run on this device, so its tests cannot: {text}",
                T::NAME
            );
        }
    }
}

/// Traces `rays` with both backends and returns (gpu, cpu, agreement).
fn both<T: HardwareTracer>(
    ctx: &Context,
    tracer: &T,
    gpu: &GpuScene,
    cpu: &CpuScene,
    rays: &[GpuRay],
) -> (Vec<GpuHit>, Vec<GpuHit>, Agreement) {
    let got = tracer
        .trace_rays(ctx, gpu, rays)
        .unwrap_or_else(|e| panic!("{} trace: {e}", T::NAME));
    assert_eq!(got.len(), rays.len());
    let want = trace_cpu(cpu, rays);
    let a = compare(rays, &got, &want);
    (got, want, a)
}

/// The bar of every case: the same instance and primitive on at least [`SAME_IDS`] of the
/// rays, `t` within [`T_RELATIVE`] relative where they agree.
fn assert_agrees(what: &str, a: &Agreement) {
    eprintln!(
        "{what}: {} rays, same ids {:.4} %, hit/miss mismatches {}, max t rel err {:.2e}",
        a.rays,
        100.0 * a.fraction_same_ids(),
        a.hit_miss_mismatches,
        a.max_t_relative_error
    );
    assert!(
        a.fraction_same_ids() >= SAME_IDS,
        "{what}: same ids on only {:.4} % of rays: {a:?}",
        100.0 * a.fraction_same_ids()
    );
    assert!(
        a.max_t_relative_error <= T_RELATIVE,
        "{what}: t differs by {:.3e} relative: {a:?}",
        a.max_t_relative_error
    );
}

/// [`assert_agrees`] with no hit/miss mismatch allowed.
fn assert_agrees_exactly(what: &str, a: &Agreement) {
    assert_agrees(what, a);
    assert_eq!(a.hit_miss_mismatches, 0, "{what}: {a:?}");
}

/// Largest barycentric difference where both hit the same primitive (closest-hit rays).
fn max_barycentric_error(rays: &[GpuRay], got: &[GpuHit], want: &[GpuHit]) -> f32 {
    let mut worst = 0.0f32;
    for ((r, g), w) in rays.iter().zip(got).zip(want) {
        if r.flags == 0 && !g.is_miss() && g.instance == w.instance && g.primitive == w.primitive {
            for k in 0..2 {
                worst = worst.max((g.barycentrics[k] - w.barycentrics[k]).abs());
            }
        }
    }
    worst
}

fn hits(hits: &[GpuHit]) -> usize {
    hits.iter().filter(|h| !h.is_miss()).count()
}
