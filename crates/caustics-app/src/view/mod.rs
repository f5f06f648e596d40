//! `caustics view`: the interactive viewer. The scene renders through the GPU frame
//! (`caustics-frame`) as `caustics render` renders it, through an orbit camera
//! ([`orbit`]), with the clock running, and the `[render]` toggles at hand
//! ([`session`], which needs no window and is what the tests drive); [`window`] shows it
//! with egui in a winit window, with the GPU-time graph of [`history`].

mod command;
pub mod history;
pub mod orbit;
pub mod session;
pub mod window;

#[cfg(test)]
mod tests;

pub(crate) use command::{ViewArgs, view};
