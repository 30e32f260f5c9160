//! The min/max brick grid for empty-space skipping (SPEC §11): per brick of `brick³` voxels the
//! range of the data, enlarged by the reconstruction footprint (`halo` voxels on each side), so a
//! brick whose range the transfer function maps to zero opacity can be skipped without cracks.

use super::{Sample, Volume};
use rayon::prelude::*;

#[derive(Clone, Debug)]
pub struct BrickGrid {
    /// Voxels per brick edge.
    pub brick: usize,
    /// Halo voxels included on each side.
    pub halo: usize,
    /// Bricks per axis.
    pub bricks: [usize; 3],
    /// Per brick (x fastest): [min, max] in data units; NaN samples are ignored; an all-NaN brick is
    /// [+∞, −∞] (empty).
    pub ranges: Vec<[f32; 2]>,
}

impl BrickGrid {
    /// Bricks per axis over a volume of `dims` voxels in bricks of `brick` (≥ 1) voxels.
    pub fn bricks_per_axis(dims: [usize; 3], brick: usize) -> [usize; 3] {
        dims.map(|d| d.div_ceil(brick.max(1)))
    }

    /// Bricks of `brick` voxels (≥ 1) with a halo of `halo` voxels, for timestep `t`.
    pub fn build(vol: &Volume, t: usize, brick: usize, halo: usize) -> BrickGrid {
        let brick = brick.max(1);
        let bricks = BrickGrid::bricks_per_axis(vol.dims, brick);
        let n = vol.voxel_count();
        let (scale, offset) = (vol.value_scale, vol.value_offset);
        let ranges = crate::with_samples!(&vol.data, v => ranges_of(&v[t * n..(t + 1) * n], vol.dims, brick, halo, |x| Some(x.to_f64() * scale + offset).filter(|y| y.is_finite())));
        BrickGrid {
            brick,
            halo,
            bricks,
            ranges,
        }
    }

    /// Bricks over samples already in data units (a renderer's f32 copy, x fastest). Unlike
    /// [`BrickGrid::build`], a NaN or infinite sample makes its brick's range [−∞, +∞], so that a
    /// renderer never skips what it would have drawn (or propagated as NaN).
    pub fn from_values(values: &[f32], dims: [usize; 3], brick: usize, halo: usize) -> BrickGrid {
        let brick = brick.max(1);
        let bricks = BrickGrid::bricks_per_axis(dims, brick);
        let ranges = ranges_of(values, dims, brick, halo, finite_or_nan);
        let ranges = ranges.into_iter().map(never_skipped_if_poisoned).collect();
        BrickGrid {
            brick,
            halo,
            bricks,
            ranges,
        }
    }

    /// [`BrickGrid::from_values`] over samples read a layer of bricks at a time: `slabs(z0, z1)`
    /// gives the values of slabs [z0, z1) (x fastest), so a volume that stays in its file is
    /// read once, a layer and its halo in memory at a time.
    pub fn from_slabs(
        dims: [usize; 3],
        brick: usize,
        halo: usize,
        mut slabs: impl FnMut(usize, usize) -> Vec<f32>,
    ) -> BrickGrid {
        let brick = brick.max(1);
        let bricks = BrickGrid::bricks_per_axis(dims, brick);
        let per_layer = bricks[0] * bricks[1];
        let mut ranges = Vec::with_capacity(per_layer * bricks[2]);
        for bz in 0..bricks[2] {
            let z0 = (bz * brick).saturating_sub(halo);
            let z1 = ((bz + 1) * brick + halo).min(dims[2]);
            let v = slabs(z0, z1);
            ranges.par_extend(
                (bz * per_layer..(bz + 1) * per_layer)
                    .into_par_iter()
                    .map(|b| brick_range(&v, z0, dims, brick, halo, b, &finite_or_nan))
                    .map(never_skipped_if_poisoned),
            );
        }
        BrickGrid {
            brick,
            halo,
            bricks,
            ranges,
        }
    }

    /// Flags the bricks for which `visible(min, max)` is false (empty for the current transfer
    /// function; see SPEC §11: a prefix-sum test of the opacity table).
    pub fn empty_mask(&self, visible: impl Fn(f32, f32) -> bool + Sync) -> Vec<bool> {
        self.ranges
            .par_iter()
            .map(|r| r[0] > r[1] || !visible(r[0], r[1]))
            .collect()
    }
}

/// A renderer's value as the ranges take it: a NaN or infinite one poisons its brick's range.
fn finite_or_nan(x: f32) -> Option<f64> {
    Some(if x.is_finite() { x as f64 } else { f64::NAN })
}

/// A range that a NaN poisoned as the whole line, so no transfer function leaves its brick out.
fn never_skipped_if_poisoned(r: [f32; 2]) -> [f32; 2] {
    if r[0].is_nan() || r[1].is_nan() {
        [f32::NEG_INFINITY, f32::INFINITY]
    } else {
        r
    }
}

/// Per brick, [min, max] of `value(sample)` over the brick and its halo (`None`: left out; NaN:
/// poisons the range, which then reads NaN).
fn ranges_of<T: Copy + Sync>(
    v: &[T],
    dims: [usize; 3],
    brick: usize,
    halo: usize,
    value: impl Fn(T) -> Option<f64> + Sync,
) -> Vec<[f32; 2]> {
    let bricks = dims.map(|d| d.div_ceil(brick));
    (0..bricks[0] * bricks[1] * bricks[2])
        .into_par_iter()
        .map(|b| brick_range(v, 0, dims, brick, halo, b, &value))
        .collect()
}

/// The range of brick `b` (x fastest over the bricks of a volume of `dims`) over the samples `v`
/// of the volume's slabs from `z0` on, which hold the brick's and its halo's.
fn brick_range<T: Copy>(
    v: &[T],
    z0: usize,
    dims: [usize; 3],
    brick: usize,
    halo: usize,
    b: usize,
    value: &impl Fn(T) -> Option<f64>,
) -> [f32; 2] {
    let [nx, ny, _] = dims;
    let bricks = dims.map(|d| d.div_ceil(brick));
    let bc = [b % bricks[0], (b / bricks[0]) % bricks[1], b / (bricks[0] * bricks[1])];
    let lo = [0, 1, 2].map(|a| (bc[a] * brick).saturating_sub(halo));
    let hi = [0, 1, 2].map(|a| ((bc[a] + 1) * brick + halo).min(dims[a]));
    let (mut mn, mut mx) = (f64::INFINITY, f64::NEG_INFINITY);
    let mut poisoned = false;
    for z in lo[2]..hi[2] {
        for y in lo[1]..hi[1] {
            let row = nx * (y + ny * (z - z0));
            for s in &v[row + lo[0]..row + hi[0]] {
                match value(*s) {
                    Some(x) if x.is_nan() => poisoned = true,
                    Some(x) => {
                        mn = mn.min(x);
                        mx = mx.max(x);
                    }
                    None => {}
                }
            }
        }
    }
    if poisoned {
        [f32::NAN, f32::NAN]
    } else if mn > mx {
        [f32::INFINITY, f32::NEG_INFINITY]
    } else {
        [mn as f32, mx as f32]
    }
}
