//! Rendering: [`params::RenderParams`] (the single source of per-frame values) and its validation,
//! the camera, the prepared [`scene::Scene`] every renderer starts from, the CPU reference
//! renderer and images. Imports only `volume`, `transfer` and `optics`.

pub mod brick;
pub mod camera;
pub mod cpu;
mod halo;
pub mod image;
pub mod params;
pub mod rng;
pub mod scene;
pub mod validate;

pub use image::Image;
pub use params::RenderParams;
pub use scene::Scene;
pub use validate::InvalidParam;
