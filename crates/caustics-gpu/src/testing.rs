//! Helpers for the GPU tests of this crate and of the crates built on it: every test opens a
//! context with validation on and ends by asserting that the validation layers reported no
//! error and that nothing is left allocated.

use crate::{CPU_DRIVER_PACKAGE, Context, ContextOptions, VALIDATION_PACKAGE};

/// A context with validation on, synchronisation validation included (a missing barrier
/// before a vertex, index, copy or descriptor access fails the test as any validation error
/// does; accesses through buffer device addresses are invisible to it). A machine without a Vulkan device or validation layers
/// fails here, naming the packages to install, so a GPU test never passes silently.
pub fn validated_context() -> Context {
    validated_context_with(ContextOptions::default())
}

/// [`validated_context`] with `options` otherwise (validation and synchronisation
/// validation are turned on whatever they say).
pub fn validated_context_with(options: ContextOptions) -> Context {
    match Context::new(&ContextOptions {
        validation: true,
        synchronization_validation: true,
        ..options
    }) {
        Ok(ctx) => ctx,
        Err(e) => panic!(
            "no Vulkan context: {e}\n(GPU tests need a Vulkan device; CI uses lavapipe from \
             `{CPU_DRIVER_PACKAGE}`, bookworm-backports, plus `{VALIDATION_PACKAGE}`)"
        ),
    }
}

/// The end of every GPU test: no validation error, nothing left allocated.
pub fn assert_clean(ctx: Context) {
    let errors = ctx.validation_errors();
    assert!(
        errors.is_empty(),
        "validation errors:\n{}",
        errors.join("\n")
    );
    let leaks = ctx.leak_report();
    assert!(leaks.is_empty(), "leaks: {leaks}");
}
