//! Gradient estimation (SPEC §8): central differences, the 3D Sobel operator and the cubic
//! B-spline convolution gradient, one-sided at the borders (never zero padding), honouring
//! anisotropic spacing. Gradients are in data units per world unit.
//!
//! Stored in full (12 bytes a voxel, [`Gradients`]) or packed for large volumes and GPU upload
//! (4 bytes a voxel, [`PackedGradients`]: unit normal in RGB, normalised magnitude in A).

use super::{Sample, Volume};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How gradients are estimated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum GradientMethod {
    /// `(f[i+1] − f[i−1]) / 2h`; exact for quadratics.
    #[default]
    CentralDifference,
    /// `[−1, 0, 1] ⊗ [1, 2, 1] ⊗ [1, 2, 1] / 32h`: central difference smoothed across.
    Sobel,
    /// `[−1/2, 0, 1/2] ⊗ [1/6, 4/6, 1/6] ⊗ [1/6, 4/6, 1/6] / h` (cubic B-spline convolution).
    BSpline,
}

impl GradientMethod {
    /// Transverse smoothing weights (side, centre); the centre is `1 − 2·side`.
    fn transverse(self) -> Option<(f32, f32)> {
        match self {
            GradientMethod::CentralDifference => None,
            GradientMethod::Sobel => Some((0.25, 0.5)),
            GradientMethod::BSpline => Some((1.0 / 6.0, 4.0 / 6.0)),
        }
    }
}

/// Full-precision gradients of one timestep.
#[derive(Clone, Debug)]
pub struct Gradients {
    pub dims: [usize; 3],
    /// ∇f per voxel, x fastest.
    pub data: Vec<[f32; 3]>,
    /// The largest |∇f|, the default normaliser of the illustration terms (SPEC §6).
    pub max_magnitude: f32,
}

impl Gradients {
    pub fn magnitude(&self, i: usize) -> f32 {
        let g = self.data[i];
        (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt()
    }

    /// Packs to 4 bytes a voxel.
    pub fn pack(&self) -> PackedGradients {
        let inv = if self.max_magnitude > 0.0 {
            1.0 / self.max_magnitude
        } else {
            0.0
        };
        let data = self.data.par_iter().map(|g| pack_one(*g, inv)).collect();
        PackedGradients {
            dims: self.dims,
            data,
            max_magnitude: self.max_magnitude,
        }
    }
}

/// Gradients packed for large volumes and GPU upload (RGBA8): the unit normal mapped from [−1, 1]
/// to [0, 255] in RGB, and |∇f| / max_magnitude in [0, 255] in A.
#[derive(Clone, Debug)]
pub struct PackedGradients {
    pub dims: [usize; 3],
    pub data: Vec<[u8; 4]>,
    pub max_magnitude: f32,
}

impl PackedGradients {
    /// The gradient of voxel `i`, reconstructed (normal error ≤ 1/255 per component).
    pub fn gradient(&self, i: usize) -> [f32; 3] {
        let p = self.data[i];
        let m = p[3] as f32 / 255.0 * self.max_magnitude;
        let n = [0, 1, 2].map(|c| p[c] as f32 / 127.5 - 1.0);
        let l = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        if l < 1e-6 {
            [0.0; 3]
        } else {
            n.map(|c| c / l * m)
        }
    }
}

fn pack_one(g: [f32; 3], inv_max: f32) -> [u8; 4] {
    let m = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
    if !(m > 0.0) || !m.is_finite() {
        return [128, 128, 128, 0];
    }
    let q = |c: f32| ((c / m) * 127.5 + 127.5).round().clamp(0.0, 255.0) as u8;
    [
        q(g[0]),
        q(g[1]),
        q(g[2]),
        (m * inv_max * 255.0).round().clamp(0.0, 255.0) as u8,
    ]
}

/// Computes the gradients of timestep `t`.
pub fn compute(vol: &Volume, t: usize, method: GradientMethod) -> Gradients {
    let mut data = vec![[0f32; 3]; vol.voxel_count()];
    fill(vol, t, method, &mut data);
    let max_magnitude = data
        .par_iter()
        .map(|g| (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt())
        .filter(|m| m.is_finite())
        .reduce(|| 0.0, f32::max);
    Gradients {
        dims: vol.dims,
        data,
        max_magnitude,
    }
}

/// Runs `pass` over the slabs of timestep `t` in runs of slabs, letting go of the mapped pages of
/// the slabs no later run reads (the slab before a run is read by its first slab's stencil, of
/// radius 1 for every estimator), so a pass over a mapped volume keeps about a run's pages.
fn in_runs(vol: &Volume, t: usize, mut pass: impl FnMut(std::ops::Range<usize>)) {
    const RUN: usize = 64;
    let nz = vol.dims[2];
    let (n, slab) = (vol.voxel_count(), vol.dims[0] * vol.dims[1]);
    for z0 in (0..nz).step_by(RUN) {
        let z1 = (z0 + RUN).min(nz);
        pass(z0..z1);
        let end = if z1 == nz { nz } else { z1 - 1 };
        vol.data
            .release(t * n + z0.saturating_sub(1) * slab..t * n + end * slab);
    }
}

/// Folds the gradients of timestep `t` slab by slab without holding the field: `fold(acc, z,
/// slab)` takes slab z's gradients (x fastest, as [`compute`] gives them), in parallel over the
/// slabs of a run ([`in_runs`]), the accumulators combined with `reduce`.
pub fn fold_slabs<A: Send>(
    vol: &Volume,
    t: usize,
    method: GradientMethod,
    init: impl Fn() -> A + Sync + Send,
    fold: impl Fn(A, usize, &[[f32; 3]]) -> A + Sync + Send,
    reduce: impl Fn(A, A) -> A + Sync + Send,
) -> A {
    let [nx, ny, _] = vol.dims;
    let n = vol.voxel_count();
    crate::with_samples!(&vol.data, v => {
        let src = &v[t * n..(t + 1) * n];
        let mut acc = Some(init());
        in_runs(vol, t, |zs| {
            let run = zs
                .into_par_iter()
                .map(|z| {
                    let mut slab = vec![[0f32; 3]; nx * ny];
                    for y in 0..ny {
                        gradient_row(src, vol, method, y, z, &mut slab[nx * y..nx * (y + 1)]);
                    }
                    fold(init(), z, &slab)
                })
                .reduce(&init, &reduce);
            acc = Some(reduce(acc.take().expect("set"), run));
        });
        acc.expect("set")
    })
}

/// The largest finite |∇f| of timestep `t` (what [`compute`] gives as `max_magnitude`) without
/// holding the field ([`fold_slabs`]).
pub fn max_magnitude(vol: &Volume, t: usize, method: GradientMethod) -> f32 {
    fold_slabs(
        vol,
        t,
        method,
        || 0f32,
        |m, _, slab| {
            slab.iter()
                .map(|g| (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt())
                .filter(|l| l.is_finite())
                .fold(m, f32::max)
        },
        f32::max,
    )
}

/// Computes packed gradients without holding the full-precision field: two passes over the
/// volume (the first finds the normaliser, [`max_magnitude`]), 4 bytes a voxel of output.
pub fn compute_packed(vol: &Volume, t: usize, method: GradientMethod) -> PackedGradients {
    let [nx, ny, _] = vol.dims;
    let max_magnitude = max_magnitude(vol, t, method);
    let inv = if max_magnitude > 0.0 { 1.0 / max_magnitude } else { 0.0 };
    let mut data = vec![[0u8; 4]; vol.voxel_count()];
    crate::with_samples!(&vol.data, v => {
        let src = &v[t * vol.voxel_count()..(t + 1) * vol.voxel_count()];
        in_runs(vol, t, |zs| {
            data[zs.start * nx * ny..zs.end * nx * ny].par_chunks_mut(nx * ny).enumerate().for_each(|(i, slab)| {
                let mut row = vec![[0f32; 3]; nx];
                for y in 0..ny {
                    gradient_row(src, vol, method, y, zs.start + i, &mut row);
                    for (x, g) in row.iter().enumerate() {
                        slab[x + nx * y] = pack_one(*g, inv);
                    }
                }
            })
        })
    });
    PackedGradients {
        dims: vol.dims,
        data,
        max_magnitude,
    }
}

/// Fills `out` (the full field) slab by slab in parallel, in runs ([`in_runs`]).
fn fill(vol: &Volume, t: usize, method: GradientMethod, out: &mut [[f32; 3]]) {
    let [nx, ny, _] = vol.dims;
    crate::with_samples!(&vol.data, v => {
        let src = &v[t * vol.voxel_count()..(t + 1) * vol.voxel_count()];
        in_runs(vol, t, |zs| {
            out[zs.start * nx * ny..zs.end * nx * ny].par_chunks_mut(nx * ny).enumerate().for_each(|(i, slab)| {
                for y in 0..ny {
                    gradient_row(src, vol, method, y, zs.start + i, &mut slab[nx * y..nx * (y + 1)]);
                }
            })
        })
    });
}

/// The derivative along one axis at index `i` of a line of `n` samples (`at(k)` reads sample k),
/// one-sided at the ends; in raw units per voxel.
#[inline]
fn diff(at: impl Fn(usize) -> f32, i: usize, n: usize) -> f32 {
    if n < 2 {
        0.0
    } else if i == 0 {
        at(1) - at(0)
    } else if i == n - 1 {
        at(n - 1) - at(n - 2)
    } else {
        0.5 * (at(i + 1) - at(i - 1))
    }
}

/// Gradients of row (y, z) into `out` (length nx).
fn gradient_row<T: Sample>(src: &[T], vol: &Volume, method: GradientMethod, y: usize, z: usize, out: &mut [[f32; 3]]) {
    let [nx, ny, nz] = vol.dims;
    let scale = vol.value_scale as f32;
    let inv_h = [0, 1, 2].map(|a| scale / vol.spacing[a] as f32);
    let f = |x: usize, y: usize, z: usize| src[x + nx * (y + ny * z)].to_f32();
    match method.transverse() {
        None if nx >= 3 && y > 0 && y + 1 < ny && z > 0 && z + 1 < nz => {
            // Interior row: direct slices of the six neighbouring rows, one-sided only at x ends.
            let row = |yy: usize, zz: usize| &src[nx * (yy + ny * zz)..nx * (yy + ny * zz) + nx];
            let (c, ym, yp, zm, zp) = (row(y, z), row(y - 1, z), row(y + 1, z), row(y, z - 1), row(y, z + 1));
            let h = [0.5 * inv_h[0], 0.5 * inv_h[1], 0.5 * inv_h[2]];
            out[0] = [
                (c[1].to_f32() - c[0].to_f32()) * inv_h[0],
                (yp[0].to_f32() - ym[0].to_f32()) * h[1],
                (zp[0].to_f32() - zm[0].to_f32()) * h[2],
            ];
            for x in 1..nx - 1 {
                out[x] = [
                    (c[x + 1].to_f32() - c[x - 1].to_f32()) * h[0],
                    (yp[x].to_f32() - ym[x].to_f32()) * h[1],
                    (zp[x].to_f32() - zm[x].to_f32()) * h[2],
                ];
            }
            let l = nx - 1;
            out[l] = [
                (c[l].to_f32() - c[l - 1].to_f32()) * inv_h[0],
                (yp[l].to_f32() - ym[l].to_f32()) * h[1],
                (zp[l].to_f32() - zm[l].to_f32()) * h[2],
            ];
        }
        None => {
            for (x, o) in out.iter_mut().enumerate() {
                *o = [
                    diff(|k| f(k, y, z), x, nx) * inv_h[0],
                    diff(|k| f(x, k, z), y, ny) * inv_h[1],
                    diff(|k| f(x, y, k), z, nz) * inv_h[2],
                ];
            }
        }
        Some((side, centre)) => {
            // Transverse taps with clamp-to-edge; the weights sum to 1 so linear fields stay exact
            // in the interior and borders never see zero padding.
            let taps = |i: usize, n: usize| -> [(usize, f32); 3] {
                [(i.saturating_sub(1), side), (i, centre), ((i + 1).min(n - 1), side)]
            };
            for (x, o) in out.iter_mut().enumerate() {
                let mut g = [0f32; 3];
                for (yy, wy) in taps(y, ny) {
                    for (zz, wz) in taps(z, nz) {
                        g[0] += wy * wz * diff(|k| f(k, yy, zz), x, nx);
                    }
                }
                for (xx, wx) in taps(x, nx) {
                    for (zz, wz) in taps(z, nz) {
                        g[1] += wx * wz * diff(|k| f(xx, k, zz), y, ny);
                    }
                }
                for (xx, wx) in taps(x, nx) {
                    for (yy, wy) in taps(y, ny) {
                        g[2] += wx * wy * diff(|k| f(xx, yy, k), z, nz);
                    }
                }
                *o = [g[0] * inv_h[0], g[1] * inv_h[1], g[2] * inv_h[2]];
            }
        }
    }
    // NaN voxels make NaN gradients around them; report them as zero (no orientation) instead.
    for o in out.iter_mut() {
        if !(o[0].is_finite() && o[1].is_finite() && o[2].is_finite()) {
            *o = [0.0; 3];
        }
    }
}
