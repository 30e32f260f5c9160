//! volstudio: a studio for direct volume rendering.
//!
//! Data flows one way: a [`volume::Volume`] is read (or generated) once; derived fields
//! (gradients, histograms, brick grids, filters) are computed from it on demand. A preset holds a
//! [`render::RenderParams`], the one description of a frame; the CPU reference renderer (and the
//! GPU renderers and the studio to come) work from it and from nothing else.
//!
//! Modules:
//! - [`volume`]: the volume model, readers for every supported format, built-in phantoms and
//!   derived fields (no egui, no wgpu).
//! - [`transfer`]: 1D and 2D transfer functions in data units, lookup tables, pre-integration.
//! - [`optics`]: optical models, compositing, phase functions, illustration terms (plain functions).
//! - [`render`]: `RenderParams`, the camera and the CPU reference renderer.
//! - [`preset`]: versioned JSON presets with validation, warnings for unknown fields, atomic saves.
//! - [`gpu`]: wgpu device, shader composition per feature set, the compute ray marcher.
//! - [`spectrum`]: the contour spectrum (area, volume, gradient integral, components for every
//!   isovalue at once).
//! - [`ui`]: the eframe/egui studio (the only module where the model, renderers and egui meet).
//! - [`cli`]: the headless command-line subcommands.

pub mod cli;
pub mod gpu;
pub mod optics;
pub mod preset;
pub mod render;
pub mod spectrum;
pub mod transfer;
pub mod ui;
pub mod volume;
