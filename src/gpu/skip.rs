//! Empty-space skipping: which bricks a frame's transfer function leaves empty, as one bit a brick
//! for the shader, and when skipping pays.

use super::features::{Feature, Features};
use super::*;
use crate::render::scene::Scene;

/// Voxels per brick edge of the empty-space-skipping grid (the shaders' `BRICK`, written into
/// them by `compose::prelude`).
pub const BRICK: usize = 8;

/// Skipping pays for its one extra load a sample only where this fraction of the bricks
/// at least is empty.
pub const SKIP_WORTHWHILE: f64 = 0.05;

/// How far (in LUT entries) the shader's f32 LUT coordinate may stray from the exact one: the
/// rounding of the trilinear value and of (v − lo)/(hi − lo)·(n − 1), some 1e-4 entries for a
/// 1024-entry table even with CT values far from zero; 1/16 leaves a wide margin.
const ENTRY_MARGIN: f64 = 1.0 / 16.0;

/// Whether a frame of feature set `f` may skip empty bricks: the emission–absorption family,
/// where a transparent sample adds exactly nothing, without halos (which add opacity where the
/// transfer function has none).
pub fn skip_applies(f: &Features) -> bool {
    // A pre-integrated segment reaches the next sample, which may lie outside the brick.
    // A tricubic sample reads two voxels around it, past the bricks' halo of one.
    f.has(Feature::MODEL_INTEGRAL) && !f.has(Feature::HALOS) && !f.has(Feature::PREINT) && !f.has(Feature::TRICUBIC)
}

/// The min/max bricks of a scene for skipping, with a halo of one voxel: trilinear and
/// pre-classified samples in a brick read the voxels up to one past its far faces (and, with the
/// texture filter, at its near faces).
pub fn skip_bricks(scene: &Scene) -> crate::volume::bricks::BrickGrid {
    scene.brick_grid(BRICK, 1)
}

/// [`occupancy`] as the shader reads it: brick k's flag is bit k % 32 of word k / 32.
pub fn occupancy_bits(occupancy: &[u8]) -> Vec<u32> {
    let mut words = vec![0u32; occupancy.len().div_ceil(32)];
    for (k, &o) in occupancy.iter().enumerate() {
        words[k / 32] |= u32::from(o != 0) << (k % 32);
    }
    words
}

/// Words of the occupancy bits in a uniform buffer (`SKIP_UNIFORM` in shaders/lib/skip.wgsl):
/// 64 KiB, 524 288 bricks (a volume of 512 × 512 × 1024 voxels).
pub const SKIP_UNIFORM_WORDS: usize = 16384;

/// Whether the occupancy bits of `bricks` bricks go in a uniform buffer: where they fit, on a CPU
/// device (lavapipe), whose storage-buffer loads are a loop over the lanes (as for
/// [`lut_uniform`]). On a GPU a uniform buffer read at an index that differs between lanes may be
/// serialised, so the storage buffer stays.
pub fn skip_uniform(ctx: &GpuContext, bricks: usize) -> bool {
    ctx.adapter_info.device_type == wgpu::DeviceType::Cpu
        && bricks <= SKIP_UNIFORM_WORDS * 32
        && ctx.device.limits().max_uniform_buffer_binding_size as usize >= SKIP_UNIFORM_WORDS * 4
}

/// The fraction of [`occupancy`]'s bricks that are empty.
pub fn empty_fraction(occupancy: &[u8]) -> f64 {
    occupancy.iter().filter(|&&o| o == 0).count() as f64 / occupancy.len().max(1) as f64
}

/// Per brick, whether the transfer function baked into `lut` (entries over [`lo`, `hi`], read
/// with linear interpolation as `classify` does) gives opacity anywhere in its value range: a
/// prefix count of the entries with α > 0, so each brick is O(1). [`ENTRY_MARGIN`] covers f32
/// rounding of the LUT coordinate; a brick with a NaN sample is always occupied.
pub fn occupancy(grid: &crate::volume::bricks::BrickGrid, lut: &[[f32; 4]], lo: f64, hi: f64) -> Vec<u8> {
    let n = lut.len().max(2);
    let mut nonzero = vec![0usize; lut.len() + 1];
    for (k, e) in lut.iter().enumerate() {
        nonzero[k + 1] = nonzero[k] + usize::from(e[3] > 0.0);
    }
    let entry = |v: f32| -> f64 {
        if hi > lo {
            ((v as f64 - lo) / (hi - lo)).clamp(0.0, 1.0) * (n - 1) as f64
        } else {
            0.0
        }
    };
    grid.ranges
        .iter()
        .map(|r| {
            if r[0] > r[1] {
                return 0; // no finite sample at all
            }
            if !(r[0].is_finite() && r[1].is_finite()) {
                return 1;
            }
            // A value reads entries i and i + 1, i = ⌊t⌋ (at most n − 2).
            let a = ((entry(r[0]) - ENTRY_MARGIN).max(0.0).floor() as usize).min(n - 2);
            let b = (((entry(r[1]) + ENTRY_MARGIN).floor() as usize).min(n - 2) + 1).min(lut.len() - 1);
            u8::from(nonzero[b + 1] > nonzero[a])
        })
        .collect()
}
