//! Downsampling a timestep onto a coarser grid over the same world box, for a device whose 3D
//! textures cannot hold the volume (SPEC's GPU limits): each axis over the limit is resampled on
//! its own with a tent (linear) prefilter as wide as the new spacing, so detail finer than the
//! new grid is averaged away instead of aliased, and an axis within the limit is left untouched.

use super::{Sample, Volume, VoxelData};
use rayon::prelude::*;

/// The grid `dims` shrunk to at most `limit` samples a side (an axis within it is kept).
pub fn fitted_dims(dims: [usize; 3], limit: usize) -> [usize; 3] {
    dims.map(|d| d.min(limit.max(2)))
}

/// Timestep `t` of `vol` resampled to `dims` (each at most the volume's own): f32 samples in data
/// units over the same world box (the spacing grows by (n − 1)/(m − 1), the origin and axes stay),
/// with a note saying what was done. Sample i of an axis of n → m samples sits at source position
/// c = i·(n − 1)/(m − 1) and takes the tent-weighted mean of the source samples within one new
/// spacing s of it, weight 1 − |j − c|/s, mirrored at the ends. NaN samples are left out of the
/// mean; a window of NaN alone gives NaN.
pub fn downsampled(vol: &Volume, t: usize, dims: [usize; 3]) -> Volume {
    let n = vol.voxel_count();
    let (s, o) = (vol.value_scale, vol.value_offset);
    let mut data: Vec<f32> = crate::with_samples!(&vol.data, v => v[t * n..(t + 1) * n].par_iter().map(|x| (x.to_f64() * s + o) as f32).collect());
    let mut cur = vol.dims;
    for axis in 0..3 {
        if dims[axis] < cur[axis] {
            data = along_axis(&data, cur, axis, dims[axis]);
            cur[axis] = dims[axis];
        }
    }
    let mut out = Volume::new(
        format!("{} (downsampled)", vol.name),
        cur,
        1,
        VoxelData::F32(data.into()),
    );
    out.spacing = [0, 1, 2].map(|a| {
        if cur[a] > 1 {
            vol.spacing[a] * (vol.dims[a] - 1) as f64 / (cur[a] - 1) as f64
        } else {
            vol.spacing[a]
        }
    });
    out.origin = vol.origin;
    out.axes = vol.axes;
    out.value_unit = vol.value_unit.clone();
    out.spacing_unit = vol.spacing_unit.clone();
    out.notes = vol.notes.clone();
    out.notes.push(format!(
        "downsampled from {} × {} × {} to {} × {} × {} voxels over the same box",
        vol.dims[0], vol.dims[1], vol.dims[2], cur[0], cur[1], cur[2]
    ));
    out
}

/// The taps of a tent filter taking n samples to m: for each new sample, (source index, weight)
/// with the weights summing to 1 (before NaN samples are left out).
fn taps(n: usize, m: usize) -> Vec<Vec<(usize, f32)>> {
    let step = if m > 1 { (n - 1) as f64 / (m - 1) as f64 } else { 0.0 };
    let width = step.max(1.0);
    let mirror = |j: isize| -> usize {
        let last = n as isize - 1;
        let j = if j < 0 { -j } else { j };
        let j = if j > last { 2 * last - j } else { j };
        j.clamp(0, last) as usize
    };
    (0..m)
        .map(|i| {
            let c = i as f64 * step;
            let (a, b) = ((c - width).ceil() as isize, (c + width).floor() as isize);
            let mut w: Vec<(usize, f32)> = (a..=b)
                .map(|j| (mirror(j), (1.0 - (j as f64 - c).abs() / width).max(0.0)))
                .filter(|&(_, w)| w > 0.0)
                .map(|(j, w)| (j, w as f32))
                .collect();
            let sum: f32 = w.iter().map(|e| e.1).sum();
            w.iter_mut().for_each(|e| e.1 /= sum);
            w
        })
        .collect()
}

fn along_axis(src: &[f32], dims: [usize; 3], axis: usize, m: usize) -> Vec<f32> {
    let mut out_dims = dims;
    out_dims[axis] = m;
    let taps = taps(dims[axis], m);
    let stride = [1, dims[0], dims[0] * dims[1]];
    let [ox, oy, _] = out_dims;
    let mut out = vec![0f32; out_dims.iter().product()];
    out.par_chunks_mut(ox * oy).enumerate().for_each(|(z, slab)| {
        for y in 0..oy {
            for x in 0..ox {
                let p = [x, y, z];
                let base: usize = (0..3).filter(|&a| a != axis).map(|a| p[a] * stride[a]).sum();
                let (mut num, mut den) = (0f64, 0f64);
                for &(j, w) in &taps[p[axis]] {
                    let f = src[base + j * stride[axis]];
                    if !f.is_nan() {
                        num += w as f64 * f as f64;
                        den += w as f64;
                    }
                }
                slab[x + ox * y] = if den > 0.0 { (num / den) as f32 } else { f32::NAN };
            }
        }
    });
    out
}
