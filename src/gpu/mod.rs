//! The GPU layer (wgpu, no egui): the device, shader composition, the uniform mirror and the
//! compute ray marcher with headless readback. The CLI and tests own their own device; so does the
//! studio's render worker, whose images the window's device shows through egui-wgpu's paint
//! callback ([`display`]).

mod bindings;
pub mod bricked;
pub mod compose;
mod context;
pub mod display;
pub mod features;
pub mod options;
mod raymarcher;
mod readback;
mod skip;
pub mod slicer;
mod tables;
pub mod uniforms;
mod upload;

use crate::transfer::lut::ClassTable;
pub(crate) use bindings::*;
pub use context::*;
pub use features::{Feature, Features, Unsupported};
pub use options::{AdapterChoice, FilterChoice, GpuOptions};
pub use raymarcher::*;
pub(crate) use readback::*;
pub use skip::*;
pub use tables::*;
pub use upload::*;

use crate::render::params::RenderParams;
use crate::render::scene::Scene;
use crate::render::Image;

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no GPU adapter found ({0}). On Debian/Ubuntu install a software Vulkan driver with \
         `apt-get install mesa-vulkan-drivers`, or use --renderer cpu"
    )]
    NoAdapter(String),
    #[error("the GPU device could not be created: {0}")]
    Device(String),
    #[error(transparent)]
    Unsupported(#[from] Unsupported),
    #[error("GPU readback failed: {0}")]
    Readback(String),
}

/// Where timestep `t` of `vol` is over `ctx`'s 3D texture limit on some axis: the timestep
/// downsampled to fit (see [`crate::volume::resample`]) and the notice to show the user. For the
/// slicing renderer, whose slices read one texture; the ray marcher bricks such a volume instead
/// ([`bricked`]).
pub fn fitted_to_device(
    ctx: &GpuContext,
    vol: &crate::volume::Volume,
    t: usize,
) -> Option<(crate::volume::Volume, String)> {
    let limit = ctx.texture_limit_3d();
    let dims = crate::volume::resample::fitted_dims(vol.dims, limit);
    (dims != vol.dims).then(|| {
        let notice = format!(
            "{}: {} × {} × {} voxels are over this GPU's 3D texture limit of {limit} a side; the slicing renderer draws it downsampled to {} × {} × {} (the ray marcher and the CPU reference draw every voxel)",
            vol.name, vol.dims[0], vol.dims[1], vol.dims[2], dims[0], dims[1], dims[2]
        );
        (crate::volume::resample::downsampled(vol, t, dims), notice)
    })
}

/// Prepares the scene the slicing renderer draws: timestep `t` of `vol`, downsampled with a
/// notice where the device's 3D textures cannot hold it.
pub fn gpu_scene(
    ctx: &GpuContext,
    vol: &crate::volume::Volume,
    t: usize,
    p: &RenderParams,
    width: usize,
    height: usize,
) -> (Scene, Option<String>) {
    match fitted_to_device(ctx, vol, t) {
        Some((small, notice)) => (Scene::new(&small, 0, p, width, height), Some(notice)),
        None => (Scene::new(vol, t, p, width, height), None),
    }
}

/// Where the scene of `vol` prepared for `p` would be over the memory budget
/// ([`crate::distributed::serial::budget_bytes_freeing`], `held` bytes of a scene to be replaced
/// counted as free): what to tell the user of the ray marcher streaming it from the volume
/// instead ([`Scene::streamed`]).
pub fn streams(vol: &crate::volume::Volume, p: &RenderParams, held: u64) -> Option<String> {
    use crate::distributed::serial::{budget_bytes_freeing, scene_bytes_per_voxel, show_bytes, BUDGET_ENV};
    let whole = vol.voxel_count() as u64 * scene_bytes_per_voxel(p);
    let budget = budget_bytes_freeing(held);
    (whole > budget).then(|| {
        format!(
            "streamed from the volume: its prepared scene would take {}, over the memory budget of {} ({BUDGET_ENV} sets it), so each brick is made as it is uploaded",
            show_bytes(whole),
            show_bytes(budget)
        )
    })
}

/// The scene the ray marcher draws timestep `t` of `vol` from: prepared in memory (values,
/// gradients and halo field only when needed) where that fits the memory budget, else streamed
/// from the volume, with the note that says so ([`streams`]).
pub fn raymarch_scene(
    vol: &std::sync::Arc<crate::volume::Volume>,
    t: usize,
    p: &RenderParams,
    width: usize,
    height: usize,
) -> (Scene, Option<String>) {
    match streams(vol, p, 0) {
        Some(note) => (Scene::streamed(vol.clone(), t, p, width, height), Some(note)),
        None => (Scene::new(vol, t, p, width, height), None),
    }
}

/// Renders with a fresh device: prepares the scene ([`raymarch_scene`]) and ray-marches it on
/// the GPU, through the brick pool where the volume is over the 3D texture limit or the budget,
/// or streamed; with the notes on how ([`bricked::BrickReport::line`]).
pub fn render(
    options: &GpuOptions,
    vol: &std::sync::Arc<crate::volume::Volume>,
    t: usize,
    p: &RenderParams,
    width: usize,
    height: usize,
) -> Result<(Image, Option<String>), GpuError> {
    Features::of(p)?;
    let ctx = GpuContext::new(options)?;
    let (scene, streamed) = raymarch_scene(vol, t, p, width, height);
    let mut rm = RayMarcher::new();
    let img = rm.render(&ctx, &scene, p, width, height)?;
    let notes: Vec<String> = [streamed, rm.last_bricks.map(|r| r.line())]
        .into_iter()
        .flatten()
        .collect();
    Ok((img, (!notes.is_empty()).then(|| notes.join("; "))))
}
