//! Histograms in data units: 1D over the value range, and 2D over value × gradient magnitude (the
//! domain of the 2D transfer-function editor). NaN and ±Inf samples are never counted.

use super::{Sample, Volume};
use rayon::prelude::*;
use serde::Serialize;

/// A 1D histogram: bin `i` covers `[lo + i·w, lo + (i+1)·w)` with `w = (hi − lo)/bins`; the last
/// bin includes `hi`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Histogram {
    pub lo: f64,
    pub hi: f64,
    pub counts: Vec<u64>,
}

impl Histogram {
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }
    /// Centre of bin `i` in data units.
    pub fn bin_centre(&self, i: usize) -> f64 {
        self.lo + (i as f64 + 0.5) * (self.hi - self.lo) / self.counts.len() as f64
    }
}

/// A 2D histogram over (value, |∇f|): `counts[v + bins_value · g]`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Histogram2d {
    pub value_lo: f64,
    pub value_hi: f64,
    /// The gradient-magnitude axis runs from 0 to this.
    pub gradient_hi: f64,
    pub bins_value: usize,
    pub bins_gradient: usize,
    pub counts: Vec<u64>,
}

#[inline]
fn bin_of(x: f64, lo: f64, inv_w: f64, bins: usize) -> usize {
    (((x - lo) * inv_w) as isize).clamp(0, bins as isize - 1) as usize
}

/// The 1D histogram of timestep `t` over the volume's value range.
pub fn histogram_1d(vol: &Volume, t: usize, bins: usize) -> Histogram {
    let bins = bins.max(1);
    let (lo, hi) = (vol.stats.min, vol.stats.max);
    let inv_w = if hi > lo { bins as f64 / (hi - lo) } else { 0.0 };
    let n = vol.voxel_count();
    let (scale, offset) = (vol.value_scale, vol.value_offset);
    let release = |r: std::ops::Range<usize>| vol.data.release(t * n + r.start..t * n + r.end);
    let counts =
        crate::with_samples!(&vol.data, v => hist_1d(&v[t * n..(t + 1) * n], scale, offset, lo, inv_w, bins, &release));
    Histogram { lo, hi, counts }
}

/// The histogram of samples `v`; `release` is told each range it has read.
fn hist_1d<T: Sample>(
    v: &[T],
    scale: f64,
    offset: f64,
    lo: f64,
    inv_w: f64,
    bins: usize,
    release: &(dyn Fn(std::ops::Range<usize>) + Sync),
) -> Vec<u64> {
    const CHUNK: usize = 1 << 16;
    v.par_chunks(CHUNK)
        .enumerate()
        .fold(
            || vec![0u64; bins],
            |mut c, (i, chunk)| {
                for &s in chunk {
                    let x = s.to_f64() * scale + offset;
                    if x.is_finite() {
                        c[bin_of(x, lo, inv_w, bins)] += 1;
                    }
                }
                release(i * CHUNK..i * CHUNK + chunk.len());
                c
            },
        )
        .reduce(
            || vec![0u64; bins],
            |mut a, b| {
                a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
                a
            },
        )
}

/// The 2D histogram of timestep `t`, its gradients estimated by `method`: two passes that never
/// hold the gradient field (the largest |∇f|, [`gradient::max_magnitude`], then the counts slab by
/// slab, [`gradient::fold_slabs`]), so a volume larger than memory has one.
pub fn histogram_2d(
    vol: &Volume,
    t: usize,
    method: crate::volume::gradient::GradientMethod,
    bins_value: usize,
    bins_gradient: usize,
) -> Histogram2d {
    use crate::volume::gradient;
    let (bv, bg) = (bins_value.max(1), bins_gradient.max(1));
    let (lo, hi) = (vol.stats.min, vol.stats.max);
    let inv_v = if hi > lo { bv as f64 / (hi - lo) } else { 0.0 };
    let ghi = gradient::max_magnitude(vol, t, method) as f64;
    let inv_g = if ghi > 0.0 { bg as f64 / ghi } else { 0.0 };
    let n = vol.voxel_count();
    let slab = vol.dims[0] * vol.dims[1];
    let (scale, offset) = (vol.value_scale, vol.value_offset);
    let counts = crate::with_samples!(&vol.data, v => {
        let src = &v[t * n..(t + 1) * n];
        gradient::fold_slabs(
            vol,
            t,
            method,
            || vec![0u64; bv * bg],
            |mut c, z, grads| {
                for (&s, g) in src[z * slab..(z + 1) * slab].iter().zip(grads) {
                    let x = s.to_f64() * scale + offset;
                    if x.is_finite() {
                        let m = ((g[0] * g[0] + g[1] * g[1] + g[2] * g[2]) as f64).sqrt();
                        c[bin_of(x, lo, inv_v, bv) + bv * bin_of(m, 0.0, inv_g, bg)] += 1;
                    }
                }
                c
            },
            |mut a, b| {
                a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
                a
            },
        )
    });
    Histogram2d {
        value_lo: lo,
        value_hi: hi,
        gradient_hi: ghi,
        bins_value: bv,
        bins_gradient: bg,
        counts,
    }
}
