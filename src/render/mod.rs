//! Rendering: [`params::RenderParams`] (the single source of per-frame values), the camera, the
//! CPU reference renderer and images.

pub mod camera;
pub mod cpu;
pub mod image;
pub mod params;
pub mod stress;

pub use image::Image;
pub use params::RenderParams;
