//! volstudio: a studio for direct volume rendering.
//!
//! Data flows one way: a [`volume::Volume`] is read (or generated) once; derived fields
//! (gradients, histograms, brick grids, filters) are computed from it on demand. A preset holds a
//! [`render::RenderParams`], the one description of a frame; [`render::Scene`] prepares a volume
//! for it, and the CPU reference renderer ([`render::cpu`]), the GPU renderers ([`gpu`]), the
//! studio ([`ui`]) and the command line ([`cli`]) all work from those and from nothing else.
//!
//! Modules, each importing only those above it in this list (`docs/architecture.md`):
//! - [`volume`]: the volume model, readers for every supported format, built-in phantoms and
//!   derived fields (no egui, no wgpu).
//! - [`optics`]: optical models, compositing, phase functions, illustration terms (plain functions).
//! - [`transfer`]: 1D and 2D transfer functions in data units, classification tables,
//!   pre-integration, the 2D widgets' geometry.
//! - [`spectrum`]: the contour spectrum (area, volume, gradient integral, components for every
//!   isovalue at once).
//! - [`render`]: `RenderParams` and its validation, the prepared scene, the camera, images and the
//!   CPU reference renderer.
//! - [`preset`]: versioned JSON presets with warnings for unknown fields and atomic saves.
//! - [`design`]: transfer functions from the data: following a volume's range, suggestions after
//!   Kindlmann & Durkin and from the contour spectrum.
//! - [`gpu`]: wgpu device and options, shader composition per feature set, the compute ray marcher,
//!   the texture-slicing renderer, the viewport's display pipeline.
//! - [`session`], [`atomic_write`]: what the studio remembers between runs; the one atomic save.
//! - [`animation`]: turntables, camera paths and parameter sweeps streamed to PNG sequences, GIF,
//!   animated PNG or ffmpeg.
//! - [`ui`]: the eframe/egui studio (the only module where the model, renderers and egui meet).
//! - [`cli`]: the headless command-line subcommands.

// Comparisons are written `!(x >= lo)` where NaN must count as out of range; `partial_cmp` would
// hide that intent.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
// Numeric kernels index several arrays with one index, as the formulas they follow do.
#![allow(clippy::needless_range_loop)]

#[cfg(feature = "studio")]
pub mod animation;
pub mod atomic_write;
#[cfg(feature = "studio")]
pub mod cli;
pub mod design;
pub mod distributed;
#[cfg(feature = "studio")]
pub mod gpu;
pub mod optics;
pub mod preset;
pub mod render;
pub mod session;
pub mod spectrum;
pub mod transfer;
#[cfg(feature = "studio")]
pub mod ui;
pub mod volume;
