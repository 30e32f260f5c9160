//! The CPU reference within a memory budget. A prepared scene holds 4 to 20 bytes a voxel
//! (values in f32; gradients, 12, where a term needs them; the halo field, 4, where halos are
//! on), so a volume that opens memory-mapped may still not fit once prepared: 7.5 GB for the
//! 512 × 512 × 1871 Visible Human with shading. Over the budget, the volume renders as the bricks
//! of a distributed render (`kd`, `render::brick`) taken in turn by one process, front to back:
//! each brick is cut from the volume (its mapped pages let go once read), prepared, rendered to a
//! partial image that is composited into the frame, and dropped. Peak memory is one brick's
//! scene and samples plus the frame's f64 pixels, whatever the volume's size.
//!
//! The image is the whole volume's render: each sample of a ray is taken by exactly one brick,
//! at the positions the whole ray takes it, the value range and the gradient normaliser are the
//! whole volume's, and the partial pixels combine in f64 as the ray's samples do, so the two
//! differ only by the association of the compositing sums. Early termination, as in a
//! distributed render, stops a brick's stretch of a ray rather than the whole ray; shadow rays
//! and scattered paths cross the bricks, so those models are refused over the budget.

use super::{kd, refusal, source::crop_timestep, DistributedError};
use crate::render::brick::{halo_voxels, voxel_coords_in, whole_gradient_max, BrickFrame};
use crate::render::camera::View;
use crate::render::cpu::{partial_empty, partial_op};
use crate::render::image::Image;
use crate::render::params::{Projection, RenderParams};
use crate::render::scene::Scene;
use crate::volume::Volume;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// The variable that sets the CPU reference's memory budget, in MiB.
pub const BUDGET_ENV: &str = "VOLSTUDIO_CPU_BUDGET_MIB";

/// The most bricks a render is split into: past it a brick is a few voxels wide and all halo.
pub const MAX_BRICKS: usize = 4096;

/// The memory budget in bytes (of the CPU reference, the view's prepared scene and, on a CPU
/// device, its brick pool): `VOLSTUDIO_CPU_BUDGET_MIB`, or half the memory this process may
/// still take: what the machine has available now (so the studio, holding its view's scene,
/// leaves room for it), or what its control group leaves it where less (a container, a Slurm
/// job); 8 GiB where neither can be read.
pub fn budget_bytes() -> u64 {
    budget_bytes_freeing(0)
}

/// [`budget_bytes`] once `held` bytes this process holds now are let go (a scene about to be
/// replaced), which count as available.
pub fn budget_bytes_freeing(held: u64) -> u64 {
    let var = |name: &str| std::env::var(name).ok();
    crate::gpu::options::positive(&var, BUDGET_ENV).map_or_else(
        || {
            let machine = available_bytes().unwrap_or(16 << 30) + held;
            cgroup_available_bytes().map_or(machine, |c| (c + held).min(machine)) / 2
        },
        |m| m << 20,
    )
}

/// The memory available for new allocations, from /proc/meminfo (free, and the page cache and
/// buffers the kernel can reclaim).
fn available_bytes() -> Option<u64> {
    let info = std::fs::read_to_string("/proc/meminfo").ok()?;
    let kib = info.lines().find_map(|l| l.strip_prefix("MemAvailable:"))?;
    Some(kib.trim().trim_end_matches("kB").trim().parse::<u64>().ok()? << 10)
}

/// The least memory this process's control groups leave it (v2 `memory.max` less
/// `memory.current`, v1 `memory.limit_in_bytes` less `memory.usage_in_bytes`, the inactive page
/// cache, which the kernel reclaims first, counted as free), where one sets a limit: so the
/// studio's later work (its accuracy estimate) keeps within what its view's pool left.
fn cgroup_available_bytes() -> Option<u64> {
    let groups = std::fs::read_to_string("/proc/self/cgroup").ok()?;
    let read = |path: &str| std::fs::read_to_string(path).ok()?.trim().parse::<u64>().ok();
    let stat = |path: &str, key: &str| -> u64 {
        std::fs::read_to_string(path)
            .ok()
            .and_then(|s| {
                s.lines()
                    .find_map(|l| l.strip_prefix(key)?.strip_prefix(' ')?.trim().parse().ok())
            })
            .unwrap_or(0)
    };
    let left = |dir: String, limit: &str, usage: &str, inactive: &str| -> Option<u64> {
        let limit = read(&format!("{dir}/{limit}"))?;
        let used = read(&format!("{dir}/{usage}")).unwrap_or(0);
        let cache = stat(&format!("{dir}/memory.stat"), inactive);
        Some(limit.saturating_sub(used.saturating_sub(cache)))
    };
    groups
        .lines()
        .filter_map(|l| {
            let mut f = l.splitn(3, ':');
            let (_, controllers, path) = (f.next()?, f.next()?, f.next()?);
            if controllers.is_empty() {
                let v2 = |root: &str| left(format!("{root}{path}"), "memory.max", "memory.current", "inactive_file");
                v2("/sys/fs/cgroup").or_else(|| v2("/sys/fs/cgroup/unified"))
            } else if controllers.split(',').any(|c| c == "memory") {
                left(
                    format!("/sys/fs/cgroup/memory{path}"),
                    "memory.limit_in_bytes",
                    "memory.usage_in_bytes",
                    "total_inactive_file",
                )
            } else {
                None
            }
        })
        .min()
}

/// Bytes a voxel of a scene prepared for `params` takes.
pub fn scene_bytes_per_voxel(params: &RenderParams) -> u64 {
    4 + if params.needs_gradients() { 12 } else { 0 } + if params.illustration.halos { 4 } else { 0 }
}

/// Bytes as MiB, or as KiB or bytes below one MiB (rounded up).
pub(crate) fn show_bytes(b: u64) -> String {
    match b {
        0..1024 => format!("{b} bytes"),
        1024..1_048_576 => format!("{} KiB", b.div_ceil(1 << 10)),
        _ => format!("{} MiB", b.div_ceil(1 << 20)),
    }
}

/// How a render fits the budget.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// Bricks rendered in turn (1: the whole volume, prepared as one scene).
    pub bricks: usize,
    /// Bytes the whole volume's scene would take, and the largest brick's (its samples, cut from
    /// the volume, included).
    pub whole_bytes: u64,
    pub brick_bytes: u64,
    pub budget: u64,
}

impl Plan {
    /// The fewest bricks whose scenes fit `budget` bytes for timestep-sized cuts of `vol`
    /// under `params`, or why there are none.
    pub fn new(vol: &Volume, params: &RenderParams, budget: u64) -> Result<Plan, String> {
        let per_voxel = scene_bytes_per_voxel(params);
        let whole_bytes = vol.voxel_count() as u64 * per_voxel;
        if whole_bytes <= budget {
            return Ok(Plan {
                bricks: 1,
                whole_bytes,
                brick_bytes: whole_bytes,
                budget,
            });
        }
        // A brick holds its cut samples as well as its scene.
        let per_voxel = per_voxel + vol.data.voxel_type().size() as u64;
        let halo = halo_voxels(params);
        let first = whole_bytes.div_ceil(budget.max(1)).max(2) as usize;
        for n in first..=MAX_BRICKS {
            // A count with a prime factor over an axis's voxels has no split: try the next.
            let Ok(d) = kd::Decomposition::new(vol.dims, n) else {
                continue;
            };
            let largest = (0..n)
                .map(|r| {
                    let (lo, hi) = d.read_box(r, halo);
                    (0..3).map(|k| (hi[k] - lo[k]) as u64).product::<u64>() * per_voxel
                })
                .max()
                .unwrap_or(0);
            if largest <= budget {
                return Ok(Plan {
                    bricks: n,
                    whole_bytes,
                    brick_bytes: largest,
                    budget,
                });
            }
        }
        Err(format!(
            "{}: no split into at most {MAX_BRICKS} bricks fits a budget of {} (the whole scene \
             would take {})",
            vol.name,
            show_bytes(budget),
            show_bytes(whole_bytes)
        ))
    }

    /// What to tell the user of a bricked render.
    pub fn note(&self) -> String {
        format!(
            "the CPU reference rendered {} bricks in turn, each at most {}: the whole scene would take {}, \
             over its budget of {} (half the memory available; {BUDGET_ENV} sets it)",
            self.bricks,
            show_bytes(self.brick_bytes),
            show_bytes(self.whole_bytes),
            show_bytes(self.budget)
        )
    }
}

/// Renders timestep `t` of `vol` (in RAS order) with the CPU reference within the memory budget
/// ([`budget_bytes`]): as one scene where it fits, else in bricks ([`render_in_bricks`]), with
/// a note saying so. An error names the volume and why (a model whose rays cross bricks, a
/// budget no split fits).
pub fn render(
    vol: &Volume,
    t: usize,
    params: &RenderParams,
    width: usize,
    height: usize,
) -> Result<(Image, Option<String>), String> {
    let plan = Plan::new(vol, params, budget_bytes()).map_err(|e| format!("{e}; raise {BUDGET_ENV}"))?;
    if plan.bricks == 1 {
        return Ok((crate::render::cpu::render(vol, t, params, width, height), None));
    }
    match render_in_bricks(vol, t, params, width, height, plan.bricks) {
        Ok(img) => Ok((img, Some(plan.note()))),
        Err(DistributedError::Refused(why)) => Err(format!(
            "{}: the CPU reference's scene would take {}, over its budget of {} (half the memory \
             available; {BUDGET_ENV} sets it), and {}",
            vol.name,
            show_bytes(plan.whole_bytes),
            show_bytes(plan.budget),
            why.trim_start_matches("optics.model ")
        )),
        Err(e) => Err(format!("{}: {e}", vol.name)),
    }
}

/// Renders timestep `t` of `vol` (in RAS order) as `n` bricks of the k-d decomposition, one
/// after another, composited front to back (see the module's documentation).
pub fn render_in_bricks(
    vol: &Volume,
    t: usize,
    params: &RenderParams,
    width: usize,
    height: usize,
    n: usize,
) -> Result<Image, DistributedError> {
    let never = AtomicBool::new(false);
    let images = render_each_in_bricks_unless(vol, t, std::slice::from_ref(params), width, height, n, &never)?;
    Ok(images
        .and_then(|v| v.into_iter().next())
        .expect("never cancelled, one image"))
}

/// As [`render_in_bricks`], an image for each of `params` (which differ in their knobs, not in
/// their camera: the accuracy estimate's current settings and their converged reference), each
/// brick cut and prepared once for all of them; gives up (`Ok(None)`) once `cancel` is set,
/// within a pixel's time on each core.
pub fn render_each_in_bricks_unless(
    vol: &Volume,
    t: usize,
    params: &[RenderParams],
    width: usize,
    height: usize,
    n: usize,
    cancel: &AtomicBool,
) -> Result<Option<Vec<Image>>, DistributedError> {
    let Some(first) = params.first() else {
        return Ok(Some(Vec::new()));
    };
    if let Some(why) = params.iter().find_map(refusal) {
        return Err(DistributedError::Refused(why));
    }
    let t = t.min(vol.timesteps.saturating_sub(1));
    let dec = kd::Decomposition::new(vol.dims, n).map_err(DistributedError::Refused)?;
    let halo = params.iter().map(halo_voxels).max().unwrap_or(0);
    let value_range = (vol.stats.min, vol.stats.max);
    let gnorms: Vec<f64> = params.iter().map(|p| whole_gradient_max(vol, t, p)).collect();
    // Front to back: by the position of each rank's digit in its node's order, root first.
    let view = View::new(&first.camera, width, height);
    let eye = voxel_coords_in(vol, view.eye);
    let perspective = view.projection == Projection::Perspective;
    let key = |r: usize| -> Vec<usize> {
        (0..dec.radices.len())
            .rev()
            .map(|i| {
                let split = &dec.splits[r][i];
                let order = kd::front_to_back(split, perspective.then_some(eye[split.axis]), view.forward[split.axis]);
                let d = dec.digit(r, i);
                order.iter().position(|&j| j == d).unwrap_or(0)
            })
            .collect()
    };
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_cached_key(|&r| key(r));
    let mut frames: Vec<Vec<[f64; 4]>> = params
        .iter()
        .map(|p| vec![partial_empty(p.optics.model); width * height])
        .collect();
    let cancelled = || cancel.load(Ordering::Relaxed);
    // The last brick and its scene finish the frames (classification and background only).
    let mut last: Option<(Volume, Scene)> = None;
    for r in order {
        // One brick's scene at a time.
        drop(last.take());
        if cancelled() {
            return Ok(None);
        }
        let (lo, hi) = dec.read_box(r, halo);
        let brick = crop_timestep(vol, t, lo, hi);
        let f = BrickFrame {
            dims: vol.dims,
            spacing: vol.spacing,
            offset: lo,
            owned: dec.owned(r),
            value_range,
        };
        let mut scene = Scene::new_brick(&brick, 0, first, width, height, &f);
        for (k, (p, frame)) in params.iter().zip(&mut frames).enumerate() {
            if k > 0 {
                scene.set_params(&brick, 0, p, width, height);
            }
            scene.set_gradient_normaliser(gnorms[k]);
            let model = p.optics.model;
            frame.par_iter_mut().enumerate().for_each(|(i, px)| {
                if !cancelled() {
                    *px = partial_op(model, *px, scene.partial(i % width, i / width, width, height));
                }
            });
        }
        last = Some((brick, scene));
    }
    if cancelled() {
        return Ok(None);
    }
    let (brick, mut scene) = last.expect("one brick at least");
    let mut images = Vec::with_capacity(params.len());
    for (k, (p, frame)) in params.iter().zip(frames).enumerate() {
        if params.len() > 1 {
            scene.set_params(&brick, 0, p, width, height);
            scene.set_gradient_normaliser(gnorms[k]);
        }
        images.push(Image {
            width,
            height,
            pixels: frame.into_par_iter().map(|q| scene.finish(q)).collect(),
        });
    }
    Ok(Some(images))
}
