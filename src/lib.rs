//! volstudio: a studio for direct volume rendering.
//!
//! Data flows one way: a [`volume::Volume`] is read (or generated) once; derived fields
//! (gradients, histograms, brick grids, filters) are computed from it on demand. Later layers —
//! transfer functions, optics, the CPU reference and GPU renderers, the contour spectrum and the
//! egui studio — read volumes through this layer and nothing else.
//!
//! Modules:
//! - [`volume`]: the volume model, readers for every supported format, built-in phantoms and
//!   derived fields (no egui, no wgpu).
//! - [`spectrum`]: the contour spectrum (area, volume, gradient integral, components for every
//!   isovalue at once).
//! - [`cli`]: the headless command-line subcommands.

pub mod cli;
pub mod spectrum;
pub mod volume;
