//! The contour spectrum (Bajaj, Pascucci & Schikore 1997; SPEC §7): for K isovalues w at once, the
//! isosurface area A(w), the volume below V(w) and above, the gradient integral
//! G(w) = ∫_{f=w} |∇f| dA — exact for the piecewise-linear interpolant of the grid on the
//! alternating five-tetrahedron decomposition of each cell ([`decomposition`]; conforming, no
//! cracks), in world units with anisotropic spacing — and the number of connected components of
//! each isosurface from the contour tree ([`topology`]).
//!
//! One pass over the cells, O(n + K): each tetrahedron adds its closed-form cubic (SPEC §7.1) at
//! the few isovalues its value range spans; an interval spanning many isovalues is added once as
//! polynomial coefficients to difference arrays instead, so the cost never grows as n·K.
//!
//! One algorithm in one file (over 700 lines, on purpose): the isovalue grid, the accumulators, the
//! slab traversal and the batched evaluation are one pass whose parts share their invariants
//! (which isovalues a span writes, in which bank); the closed forms, the decomposition and the
//! component counts have files of their own.

pub mod decomposition;
pub mod job;
pub mod tet;
pub mod time;
pub mod topology;

use crate::volume::{Sample, Volume};
use rayon::prelude::*;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// What to compute.
#[derive(Clone, Debug, PartialEq)]
pub struct SpectrumParams {
    /// Number of isovalues K (≥ 1).
    pub isovalues: usize,
    /// Isovalue range in data units; the volume's value range if `None`.
    pub range: Option<(f64, f64)>,
    /// Also count the connected components of each isosurface (contour tree).
    pub components: bool,
}

impl Default for SpectrumParams {
    fn default() -> Self {
        SpectrumParams {
            isovalues: 256,
            range: None,
            components: true,
        }
    }
}

/// The largest K accepted.
pub const MAX_ISOVALUES: usize = 1 << 20;

/// The contour spectrum of one timestep.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Spectrum {
    /// The K isovalues, evenly spaced over the range, in data units.
    pub isovalues: Vec<f64>,
    /// Isosurface area A(w) (world units²).
    pub area: Vec<f64>,
    /// Volume where f ≤ w (world units³).
    pub volume_below: Vec<f64>,
    /// Volume where f > w.
    pub volume_above: Vec<f64>,
    /// G(w) = ∫_{f=w} |∇f| dA (data units · world units).
    pub gradient_integral: Vec<f64>,
    /// Connected components of each isosurface, when asked for.
    pub components: Option<Vec<u64>>,
    /// Volume of the cells taken into account (all cells without NaN/Inf corners).
    pub total_volume: f64,
    /// Cells left out because a corner is NaN or infinite.
    pub skipped_cells: u64,
}

/// Why a spectrum was not computed.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum SpectrumError {
    #[error("cancelled")]
    Cancelled,
    #[error("{volume}: `{field}`: expected {expected}, found {found}")]
    Invalid {
        volume: String,
        field: &'static str,
        expected: String,
        found: String,
    },
}

/// Progress reporting and cancellation shared with a caller on another thread.
#[derive(Debug, Default)]
pub struct Control {
    /// Work units done so far (out of `total`).
    pub done: AtomicUsize,
    pub total: AtomicUsize,
    pub cancel: AtomicBool,
}

impl Control {
    /// Fraction done in [0, 1].
    pub fn progress(&self) -> f32 {
        let t = self.total.load(Ordering::Relaxed);
        if t == 0 {
            0.0
        } else {
            (self.done.load(Ordering::Relaxed) as f32 / t as f32).min(1.0)
        }
    }
    pub fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }
}

/// The isovalue grid: w_k = lo + (hi − lo)·k/(K − 1) (the midpoint when K = 1).
#[derive(Clone, Debug)]
pub(crate) struct Grid {
    pub lo: f64,
    pub hi: f64,
    pub k: usize,
    /// The isovalues, for exact comparisons.
    ws: Vec<f64>,
    /// (K − 1)/(HI − LO), 0 when degenerate.
    inv_dw: f64,
}

impl Grid {
    pub fn new(lo: f64, hi: f64, k: usize) -> Grid {
        let mut g = Grid {
            lo,
            hi,
            k,
            ws: Vec::new(),
            inv_dw: 0.0,
        };
        g.ws = (0..k).map(|i| g.w(i)).collect();
        g.inv_dw = if k > 1 && hi > lo {
            (k - 1) as f64 / (hi - lo)
        } else {
            0.0
        };
        g
    }

    #[inline]
    pub fn w(&self, i: usize) -> f64 {
        if self.k == 1 {
            0.5 * (self.lo + self.hi)
        } else {
            self.lo + (self.hi - self.lo) * (i as f64 / (self.k - 1) as f64)
        }
    }
    /// The first index whose isovalue is ≥ v (K if none).
    #[inline]
    pub fn first_ge(&self, v: f64) -> usize {
        let k = self.k;
        if self.inv_dw == 0.0 {
            return self.ws.partition_point(|&w| w < v);
        }
        let g = (v - self.lo) * self.inv_dw;
        // ceil without a libm call: truncate, then step up past a fractional part.
        let mut i = if g <= 0.0 {
            0
        } else if g >= k as f64 {
            k
        } else {
            let t = g as usize;
            t + usize::from((t as f64) < g)
        };
        // The float estimate can be one off; settle it against the exact isovalues.
        while i > 0 && self.ws[i - 1] >= v {
            i -= 1;
        }
        while i < k && self.ws[i] < v {
            i += 1;
        }
        i
    }
    /// The global polynomial variable x = (i − c)/c, c = (K − 1)/2 (centred for conditioning).
    #[inline]
    fn x_of_w(&self, w: f64) -> f64 {
        let c = 0.5 * (self.k - 1) as f64;
        if self.inv_dw == 0.0 {
            return 0.0; // one isovalue or an empty range: the polynomial path is never taken
        }
        ((w - self.lo) * self.inv_dw - c) / c
    }
    #[inline]
    fn x_of_i(&self, i: usize) -> f64 {
        let c = 0.5 * (self.k - 1) as f64;
        if self.inv_dw == 0.0 {
            return 0.0;
        }
        (i as f64 - c) / c
    }
}

/// Intervals spanning more isovalues than this go to the polynomial difference arrays.
const DIRECT_SPAN: usize = 8;

/// Per-thread sums.
struct Acc {
    /// Directly evaluated [V, A, G] at each isovalue, in `banks` interleaved copies
    /// (`direct[bank·K + i]`): consecutive tetrahedra mostly hit the same isovalue, and
    /// rotating through copies breaks that chain of dependent read–modify–writes.
    direct: Vec<[f64; 3]>,
    banks: usize,
    /// Difference array of whole-tetrahedron volume steps (V += |σ| from index i on), one copy
    /// per tetrahedron of a cell (`step[ti·(K + 1) + i]`): the five tetrahedra of a cell mostly
    /// step at the same index, and separate copies keep their additions from waiting on each other.
    step: Vec<f64>,
    /// Difference arrays of cubic coefficients (in x) of F weighted by |σ|, g|σ| and g²|σ|.
    poly: [Vec<[f64; 4]>; 3],
    total: f64,
    skipped: u64,
}

impl Acc {
    fn new(k: usize) -> Acc {
        Acc {
            direct: vec![[0.0; 3]; Acc::banks(k) * k],
            banks: Acc::banks(k),
            step: vec![0.0; 5 * (k + 1)],
            poly: [vec![[0.0; 4]; k + 1], vec![[0.0; 4]; k + 1], vec![[0.0; 4]; k + 1]],
            total: 0.0,
            skipped: 0,
        }
    }
    /// Four copies while they are small (K ≤ 4096, 384 KiB); one beyond, where consecutive
    /// tetrahedra rarely share an isovalue anyway.
    fn banks(k: usize) -> usize {
        if k <= 4096 {
            4
        } else {
            1
        }
    }
    /// [V, A, G] summed over the banks.
    fn direct_sums(&self) -> [Vec<f64>; 3] {
        let k = self.direct.len() / self.banks;
        std::array::from_fn(|q| {
            (0..k)
                .map(|i| (0..self.banks).map(|b| self.direct[b * k + i][q]).sum())
                .collect()
        })
    }
    fn merge(mut self, o: Acc) -> Acc {
        let add = |a: &mut [f64], b: &[f64]| a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        self.direct
            .iter_mut()
            .zip(&o.direct)
            .for_each(|(a, b)| (0..3).for_each(|c| a[c] += b[c]));
        add(&mut self.step, &o.step);
        for q in 0..3 {
            self.poly[q]
                .iter_mut()
                .zip(&o.poly[q])
                .for_each(|(a, b)| (0..4).for_each(|c| a[c] += b[c]));
        }
        self.total += o.total;
        self.skipped += o.skipped;
        self
    }
}

/// Bytes a voxel of one timestep the component count holds ([`topology::components`]).
pub const COMPONENT_BYTES_PER_VOXEL: u64 = 12;

/// Where counting the components of timestep-sized `vol` would hold more than `budget` bytes
/// (the memory budget, [`crate::distributed::serial::budget_bytes`]): why, to tell the user, who
/// may still ask for them or raise the budget.
pub fn components_over_budget(vol: &Volume, budget: u64) -> Option<String> {
    use crate::distributed::serial::{show_bytes, BUDGET_ENV};
    let need = vol.voxel_count() as u64 * COMPONENT_BYTES_PER_VOXEL;
    (need > budget).then(|| {
        format!(
            "counting the isosurface components holds {COMPONENT_BYTES_PER_VOXEL} bytes a voxel, {} for {}, over the memory budget of {} ({BUDGET_ENV} sets it)",
            show_bytes(need),
            vol.name,
            show_bytes(budget)
        )
    })
}

/// The spectrum of every timestep of a 4D volume, in order, over one grid of isovalues (the
/// range defaults to the value range over all timesteps), so that `[timestep][isovalue]` is an
/// isovalue × time map. Stops at the first error (a cancel included).
pub fn compute_timesteps(vol: &Volume, p: &SpectrumParams, ctl: &Control) -> Result<Vec<Spectrum>, SpectrumError> {
    (0..vol.timesteps).map(|t| compute(vol, t, p, ctl)).collect()
}

/// Computes the geometric spectrum (and, if asked, the components) of timestep `t`.
pub fn compute(vol: &Volume, t: usize, p: &SpectrumParams, ctl: &Control) -> Result<Spectrum, SpectrumError> {
    let invalid = |field, expected: String, found: String| SpectrumError::Invalid {
        volume: vol.name.clone(),
        field,
        expected,
        found,
    };
    if p.isovalues == 0 || p.isovalues > MAX_ISOVALUES {
        return Err(invalid(
            "isovalues",
            format!("1 to {MAX_ISOVALUES}"),
            p.isovalues.to_string(),
        ));
    }
    if t >= vol.timesteps {
        return Err(invalid("timestep", format!("below {}", vol.timesteps), t.to_string()));
    }
    let (lo, hi) = p.range.unwrap_or((vol.stats.min, vol.stats.max));
    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
        return Err(invalid("range", "finite LO ≤ HI".into(), format!("{lo}:{hi}")));
    }
    let grid = Grid::new(lo, hi, p.isovalues);
    let n = vol.voxel_count();
    let acc = crate::with_samples!(&vol.data, v => geometry(&v[t * n..(t + 1) * n], t * n, vol, &grid, ctl))?;
    let k = grid.k;
    let isovalues = grid.ws.clone();
    let [mut volume_below, mut area, mut gradient_integral] = acc.direct_sums();
    let mut running = [[0.0f64; 4]; 3];
    let mut step = 0.0;
    let dxdw = if k > 1 && hi > lo {
        (k - 1) as f64 / (hi - lo) / (0.5 * (k - 1) as f64)
    } else {
        0.0
    };
    for i in 0..k {
        step += (0..5).map(|ti| acc.step[ti * (k + 1) + i]).sum::<f64>();
        for q in 0..3 {
            (0..4).for_each(|c| running[q][c] += acc.poly[q][i][c]);
        }
        let x = grid.x_of_i(i);
        let eval = |c: &[f64; 4]| c[0] + x * (c[1] + x * (c[2] + x * c[3]));
        let deriv = |c: &[f64; 4]| c[1] + x * (2.0 * c[2] + x * 3.0 * c[3]);
        volume_below[i] += step + eval(&running[0]);
        area[i] += deriv(&running[1]) * dxdw;
        gradient_integral[i] += deriv(&running[2]) * dxdw;
    }
    // Rounding can leave −1e-18 where the exact value is 0; areas and volumes are non-negative.
    for a in area
        .iter_mut()
        .chain(gradient_integral.iter_mut())
        .chain(volume_below.iter_mut())
    {
        debug_assert!(a.is_finite(), "spectrum sums must be finite");
        *a = a.max(0.0);
    }
    let volume_above = volume_below.iter().map(|v| (acc.total - v).max(0.0)).collect();
    let components = if p.components {
        Some(topology::components(vol, t, &isovalues, ctl)?)
    } else {
        None
    };
    Ok(Spectrum {
        isovalues,
        area,
        volume_below,
        volume_above,
        gradient_integral,
        components,
        total_volume: acc.total,
        skipped_cells: acc.skipped,
    })
}

/// The sums over the cells of `src`, the samples from `base` on of `vol`'s data (whose pages
/// each chunk of slabs releases once read, see [`crate::volume::VoxelData::release`]).
fn geometry<T: Sample>(src: &[T], base: usize, vol: &Volume, grid: &Grid, ctl: &Control) -> Result<Acc, SpectrumError> {
    let [nx, ny, nz] = vol.dims;
    if nx < 2 || ny < 2 || nz < 2 {
        // No cells: a 1-voxel-thick volume encloses no volume and has no isosurface.
        return Ok(Acc::new(grid.k));
    }
    let h = vol.spacing;
    let cell_volume = h[0] * h[1] * h[2];
    // Corner tetrahedra hold 1/6 of the cell, the central one 1/3.
    let tet_volume = cell_volume / 6.0;
    let inv_h = h.map(|x| 1.0 / x);
    let (scale, offset) = (vol.value_scale, vol.value_offset);
    ctl.total.store(nz - 1, Ordering::Relaxed);
    let corner_offsets: [usize; 8] = std::array::from_fn(|b| (b & 1) + nx * (((b >> 1) & 1) + ny * ((b >> 2) & 1)));
    let k = grid.k;
    if k > u32::MAX as usize - 1 {
        return Err(SpectrumError::Invalid {
            volume: vol.name.clone(),
            field: "isovalues",
            expected: format!("at most {}", u32::MAX - 1),
            found: k.to_string(),
        });
    }
    let ki_of_sample = small_sample_table::<T>(
        scale,
        offset,
        |v| {
            if v.is_finite() {
                grid.first_ge(v) as u32
            } else {
                0
            }
        },
    );
    let cx = Cells {
        nx,
        ny,
        cell_volume,
        tet_volume,
        inv_h,
        scale,
        offset,
        corner_offsets,
        grid,
        ki_of_sample: &ki_of_sample,
    };
    // The slabs in a fixed number of runs of consecutive slabs, summed each on its own and then
    // in order: the same sums in the same order whatever the threads did, so one volume gives
    // one spectrum, to the last bit (rayon's fold and reduce associate as the work was stolen).
    // Each run converts a vertex plane once and carries it to the next slab.
    let runs = sum_runs(k, nz - 1);
    let per_run = (nz - 1).div_ceil(runs);
    let sums = (0..runs)
        .into_par_iter()
        .map(|r| {
            let mut acc = Acc::new(k);
            let mut planes = Planes::default();
            let (z0, z1) = (r * per_run, ((r + 1) * per_run).min(nz - 1));
            for z in z0..z1 {
                if ctl.cancelled() {
                    return Err(SpectrumError::Cancelled);
                }
                planes.load(&cx, src, z);
                #[cfg(target_arch = "x86_64")]
                {
                    if has_avx2_fma() {
                        // SAFETY: the CPU has the features the function is compiled for.
                        unsafe { slab_avx2(&cx, &planes, z, &mut acc) };
                    } else {
                        slab(&cx, &planes, z, &mut acc);
                    }
                }
                #[cfg(not(target_arch = "x86_64"))]
                slab(&cx, &planes, z, &mut acc);
                ctl.done.fetch_add(1, Ordering::Relaxed);
                if (z + 1 - z0) % RELEASE_SLABS == 0 || z + 1 == z1 {
                    // The planes read since the last release, the upper one shared with the
                    // next slab (read again if it is dropped first).
                    let from = z0 + (z - z0) / RELEASE_SLABS * RELEASE_SLABS;
                    vol.data.release(base + from * nx * ny..base + (z + 2) * nx * ny);
                }
            }
            Ok(acc)
        })
        .collect::<Result<Vec<Acc>, SpectrumError>>()?;
    Ok(sums.into_iter().reduce(Acc::merge).unwrap_or_else(|| Acc::new(k)))
}

/// Slabs a run reads between releases of the pages it has read.
const RELEASE_SLABS: usize = 4;

/// How many runs the slabs are summed in: enough for 64 threads, fewer where K is so large that
/// 64 sets of sums would pass 512 MiB (at least 2). Depends on K and the slabs only, never on
/// the machine, so that the sums are associated the same way everywhere.
fn sum_runs(k: usize, slabs: usize) -> usize {
    let acc_bytes = (Acc::banks(k) * 24 + 5 * 8 + 3 * 32) * (k + 1);
    ((512usize << 20) / acc_bytes.max(1)).clamp(2, 64).min(slabs).max(1)
}

/// What every slab of cells shares.
struct Cells<'a> {
    nx: usize,
    ny: usize,
    cell_volume: f64,
    tet_volume: f64,
    inv_h: [f64; 3],
    scale: f64,
    offset: f64,
    corner_offsets: [usize; 8],
    grid: &'a Grid,
    /// For 8- and 16-bit samples, the first isovalue index of each possible sample (see
    /// [`small_sample_table`]); empty for wider types.
    ki_of_sample: &'a [u32],
}

/// Samples of at most 16 bits take at most 2¹⁶ values, so what a pass derives from a sample's
/// value (here its first isovalue index, in [`topology`] its isovalue group) comes from a table
/// of `of(value)` instead of a search per vertex, indexed by `order_key` less
/// [`SMALL_KEY_BASE`] (which places i16::MIN at 0 and u16::MAX at 98303); empty for wider types.
pub(crate) fn small_sample_table<T: Sample>(scale: f64, offset: f64, of: impl Fn(f64) -> u32) -> Vec<u32> {
    if std::mem::size_of::<T>() > 2 {
        return Vec::new();
    }
    (0..SMALL_KEYS)
        .map(|i| of((i as f64 - 32768.0) * scale + offset))
        .collect()
}

pub(crate) const SMALL_KEY_BASE: u64 = (1 << 63) - 32768;
const SMALL_KEYS: usize = 32768 + 65536;

/// Whether the CPU runs the AVX2+FMA builds of the hot loops.
#[cfg(target_arch = "x86_64")]
fn has_avx2_fma() -> bool {
    std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
}

/// The values and first-isovalue indices of vertex planes z and z + 1, contiguous.
#[derive(Default)]
struct Planes {
    vals: Vec<f64>,
    kis: Vec<u32>,
    /// The z of the lower plane held, if any.
    z: Option<usize>,
}

impl Planes {
    fn load<T: Sample>(&mut self, cx: &Cells, src: &[T], z: usize) {
        let plane = cx.nx * cx.ny;
        let convert = |vals: &mut [f64], kis: &mut [u32], src: &[T]| {
            if cx.ki_of_sample.is_empty() {
                for ((v, ki), s) in vals.iter_mut().zip(kis.iter_mut()).zip(src) {
                    *v = s.to_f64() * cx.scale + cx.offset;
                    *ki = if v.is_finite() { cx.grid.first_ge(*v) as u32 } else { 0 };
                }
            } else {
                for ((v, ki), s) in vals.iter_mut().zip(kis.iter_mut()).zip(src) {
                    *v = s.to_f64() * cx.scale + cx.offset;
                    *ki = cx.ki_of_sample[(s.order_key() - SMALL_KEY_BASE) as usize];
                }
            }
        };
        if self.z == Some(z) {
            return;
        }
        self.vals.resize(2 * plane, 0.0);
        self.kis.resize(2 * plane, 0);
        if self.z.is_some_and(|p| p + 1 == z) {
            // The old upper plane becomes the lower one.
            self.vals.copy_within(plane.., 0);
            self.kis.copy_within(plane.., 0);
        } else {
            convert(
                &mut self.vals[..plane],
                &mut self.kis[..plane],
                &src[plane * z..plane * (z + 1)],
            );
        }
        convert(
            &mut self.vals[plane..],
            &mut self.kis[plane..],
            &src[plane * (z + 1)..plane * (z + 2)],
        );
        self.z = Some(z);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn slab_avx2(cx: &Cells, planes: &Planes, z: usize, acc: &mut Acc) {
    slab(cx, planes, z, acc)
}

/// Adds the cells between vertex planes `z` and `z + 1`.
#[inline(always)]
fn slab(cx: &Cells, planes: &Planes, z: usize, acc: &mut Acc) {
    let Cells {
        nx,
        ny,
        cell_volume,
        tet_volume,
        inv_h,
        corner_offsets,
        grid,
        ..
    } = *cx;
    // Values and isovalue indices of the slab's two vertex planes, once per vertex (the
    // first isovalue at or above a corner: a tetrahedron spans the isovalues from its
    // lowest to its highest corner's index).
    let mut batch = Batch::default();
    let (vals, kis) = (&planes.vals, &planes.kis);
    for y in 0..ny - 1 {
        for x in 0..nx - 1 {
            let base = x + nx * y;
            let c: [f64; 8] = std::array::from_fn(|b| vals[base + corner_offsets[b]]);
            if c.iter().any(|v| !v.is_finite()) {
                acc.skipped += 1;
                continue;
            }
            acc.total += cell_volume;
            let ki: [usize; 8] = std::array::from_fn(|b| kis[base + corner_offsets[b]] as usize);
            let (mut k_lo, mut k_hi) = (ki[0], ki[0]);
            for &q in &ki[1..] {
                k_lo = k_lo.min(q);
                k_hi = k_hi.max(q);
            }
            if k_lo == k_hi {
                // No isovalue in [cmin, cmax): the cell is a volume step at k_hi.
                acc.step[k_hi] += cell_volume;
                continue;
            }
            // The parity as a constant, so that the five tetrahedra unroll with fixed corners.
            if (x + y + z) & 1 == 0 {
                cell_tets::<0>(&c, &ki, tet_volume, inv_h, grid, &mut batch, acc);
            } else {
                cell_tets::<1>(&c, &ki, tet_volume, inv_h, grid, &mut batch, acc);
            }
        }
    }
    batch.flush(acc);
}

/// The five tetrahedra of a cell whose corner 000 has parity `P`: values `c`, isovalue indices `ki`.
#[inline(always)]
fn cell_tets<const P: usize>(
    c: &[f64; 8],
    ki: &[usize; 8],
    tet_volume: f64,
    inv_h: [f64; 3],
    grid: &Grid,
    batch: &mut Batch,
    acc: &mut Acc,
) {
    // Written out with constant indices rather than a loop, so that every corner is a fixed
    // register or stack slot (the loop was not unrolled, and reloaded the corners each time).
    one_tet::<P, 0>(c, ki, tet_volume, inv_h, grid, batch, acc);
    one_tet::<P, 1>(c, ki, tet_volume, inv_h, grid, batch, acc);
    one_tet::<P, 2>(c, ki, tet_volume, inv_h, grid, batch, acc);
    one_tet::<P, 3>(c, ki, tet_volume, inv_h, grid, batch, acc);
    one_tet::<P, 4>(c, ki, tet_volume, inv_h, grid, batch, acc);
}

/// Tetrahedron `TI` of a cell of parity `P`.
#[inline(always)]
fn one_tet<const P: usize, const TI: usize>(
    c: &[f64; 8],
    ki: &[usize; 8],
    tet_volume: f64,
    inv_h: [f64; 3],
    grid: &Grid,
    batch: &mut Batch,
    acc: &mut Acc,
) {
    let t = &decomposition::CELL_TETS[P][TI];
    let central = TI == decomposition::CENTRAL[P];
    let kt = [ki[t[0]], ki[t[1]], ki[t[2]], ki[t[3]]];
    // The tetrahedron spans isovalues k_min..k_max (the full sort only for wide spans).
    let (k_min, k_max) = (
        kt[0].min(kt[1]).min(kt[2].min(kt[3])),
        kt[0].max(kt[1]).max(kt[2].max(kt[3])),
    );
    let tv = if central { tet_volume * 2.0 } else { tet_volume };
    acc.step[TI * (grid.k + 1) + k_max] += tv;
    let g2 = decomposition::gradient_squared(c, t, central, inv_h);
    let v = [c[t[0]], c[t[1]], c[t[2]], c[t[3]]];
    if k_max - k_min <= DIRECT_SPAN {
        // None or a few isovalues in the tetrahedron's range (nearly all of them when
        // isovalues are about as far apart as a cell's values): batched, without a branch
        // on how many (which would mispredict about every other time).
        batch.push_span(v, k_min, k_max, tv, g2, acc, grid);
    } else {
        // first_ge is monotone, so the sorted indices are those of the sorted values.
        add_tet(acc, grid, tet::sort4(v), sort4_usize(kt), tv, g2);
    }
}

/// Adds one tetrahedron: sorted values `v` and their isovalue indices `k` (the first isovalue at or
/// above each value, so knot interval j holds the isovalues `k[j]..k[j+1]`). Its volume step at
/// `k[3]` is added by the caller.
#[inline]
fn add_tet(acc: &mut Acc, grid: &Grid, v: [f64; 4], k: [usize; 4], vol: f64, g2: f64) {
    let g = g2.sqrt();
    for j in 0..3 {
        let (from, to) = (k[j], k[j + 1]);
        if from == to {
            continue;
        }
        if to - from > DIRECT_SPAN {
            // Wide interval: its cubic in x goes to the difference arrays, O(1) whatever its span.
            let c = interval_cubic(grid, v, v[j], v[j + 1]);
            for (q, wgt) in [vol, g * vol, g2 * vol].into_iter().enumerate() {
                for e in 0..4 {
                    acc.poly[q][from][e] += wgt * c[e];
                    acc.poly[q][to][e] -= wgt * c[e];
                }
            }
            continue;
        }
        let piece = match j {
            0 => tet::Piece::lower(v),
            1 => tet::Piece::middle(v),
            _ => tet::Piece::upper(v),
        };
        for i in from..to {
            let (f, m) = piece.eval(v, grid.ws[i]);
            let d = &mut acc.direct[i];
            d[0] += vol * f;
            d[1] += g * vol * m;
            d[2] += g2 * vol * m;
        }
    }
}

/// (Tetrahedron, isovalue) pairs of tetrahedra that span a few isovalues, gathered so that their (F, M) evaluations run
/// branch-free over whole arrays (vectorised, with AVX2 where the CPU has it) instead of one
/// mispredicted branch and one dependent division at a time.
struct Batch {
    len: usize,
    v: [[f64; BATCH]; 4],
    w: [f64; BATCH],
    tv: [f64; BATCH],
    g2: [f64; BATCH],
    i: [u32; BATCH],
    f: [f64; BATCH],
    m: [f64; BATCH],
}

/// Entries per batch (a power of two).
const BATCH: usize = 256;

impl Default for Batch {
    fn default() -> Self {
        Batch {
            len: 0,
            v: [[0.0; BATCH]; 4],
            w: [0.0; BATCH],
            tv: [0.0; BATCH],
            g2: [0.0; BATCH],
            i: [0; BATCH],
            f: [0.0; BATCH],
            m: [0.0; BATCH],
        }
    }
}

impl Batch {
    /// Writes slot `n` (masked into range) for isovalue `i`, without counting it.
    #[inline(always)]
    fn write(&mut self, n: usize, v: [f64; 4], i: usize, tv: f64, g2: f64, grid: &Grid) {
        let n = n & (BATCH - 1);
        for (col, x) in self.v.iter_mut().zip(v) {
            col[n] = x;
        }
        self.w[n] = grid.ws[i];
        self.tv[n] = tv;
        self.g2[n] = g2;
        self.i[n] = i as u32;
    }

    /// Queues tetrahedron values `v` (in any order) for the isovalues `from..to`. The first two
    /// slots are always written and then counted or not, so that spans of 0, 1 and 2 take the
    /// same path.
    // Eight scalars, not a struct: this is the inner loop of the spectrum, inlined into it.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn push_span(&mut self, v: [f64; 4], from: usize, to: usize, tv: f64, g2: f64, acc: &mut Acc, grid: &Grid) {
        let last = grid.k - 1;
        let n = self.len;
        self.write(n, v, from.min(last), tv, g2, grid);
        self.write(n + 1, v, (from + 1).min(last), tv, g2, grid);
        self.len = n + (to - from).min(2);
        // Keep room for two unconditional slots (the next span's, or the loop's one).
        if self.len > BATCH - 2 {
            self.flush(acc);
        }
        for i in from + 2..to {
            self.write(self.len, v, i, tv, g2, grid);
            self.len += 1;
            if self.len > BATCH - 2 {
                self.flush(acc);
            }
        }
    }

    fn flush(&mut self, acc: &mut Acc) {
        let n = self.len;
        #[cfg(target_arch = "x86_64")]
        {
            if has_avx2_fma() {
                // SAFETY: the CPU has the features the function is compiled for.
                unsafe { self.eval_avx2(n) };
            } else {
                self.eval(n);
            }
        }
        #[cfg(not(target_arch = "x86_64"))]
        self.eval(n);
        let k = acc.direct.len() / acc.banks;
        let mask = acc.banks - 1;
        for j in 0..n {
            let d = &mut acc.direct[(j & mask) * k + self.i[j] as usize];
            d[0] += self.f[j];
            d[1] += self.m[j];
            d[2] += self.g2[j];
        }
        self.len = 0;
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn eval_avx2(&mut self, n: usize) {
        self.eval(n)
    }

    /// (F, M) of each entry (its values sorted here, v0 ≤ w < v3): the formulas of [`tet::Piece`] with the piece chosen by
    /// selects and one division by that piece's (positive) denominator.
    #[inline(always)]
    fn eval(&mut self, n: usize) {
        let [v0, v1, v2, v3] = &self.v;
        for j in 0..n {
            let [a0, a1, a2, a3] = tet::sort4([v0[j], v1[j], v2[j], v3[j]]);
            let w = self.w[j];
            let (d10, d20, d30, d21, d31, d32) = (a1 - a0, a2 - a0, a3 - a0, a2 - a1, a3 - a1, a3 - a2);
            let lower = w < a1;
            let upper = w >= a2;
            let den = if lower {
                d10 * d20 * d30
            } else if upper {
                d30 * d31 * d32
            } else {
                d21 * d20 * d31 * d30
            };
            let r = 1.0 / den;
            // Lower and upper: F = t³/den (or 1 − t³/den), M = 3t²/den.
            let t = if lower { w - a0 } else { a3 - w };
            let q = t * t * r;
            // Middle (see Piece::Middle): a = d10, L = d21, b = d31, u = w − v1, s = u/L.
            let u = w - a1;
            let (inv_l, inv_d30d20, inv_d30b) = (d20 * d31 * d30 * r, d21 * d31 * r, d21 * d20 * r);
            let s = u * inv_l;
            let fm = (d10 * d10 + 3.0 * (d10 * u * (1.0 - 0.5 * s) + u * u * (0.5 - s * (1.0 / 3.0)))) * inv_d30d20
                + 3.0 * u * s * (0.5 * d31 - u * (1.0 / 3.0)) * inv_d30b;
            let mm = 3.0 * ((w - a0) * (1.0 - s) * inv_d30d20 + (a3 - w) * s * inv_d30b);
            let (f, m) = if lower {
                (q * t, 3.0 * q)
            } else if upper {
                (1.0 - q * t, 3.0 * q)
            } else {
                (fm.min(1.0), mm)
            };
            // The contributions |σ|F, |∇f||σ|M and |∇f|²|σ|M, in place.
            let (tv, g2) = (self.tv[j], self.g2[j]);
            self.f[j] = tv * f;
            self.m[j] = g2.sqrt() * tv * m;
            self.g2[j] = g2 * tv * m;
        }
    }
}

/// [`tet::sort4`] for indices (compiles to conditional moves).
#[inline(always)]
fn sort4_usize(v: [usize; 4]) -> [usize; 4] {
    let (a, b) = (v[0].min(v[1]), v[0].max(v[1]));
    let (c, d) = (v[2].min(v[3]), v[2].max(v[3]));
    let (lo, m1) = (a.min(c), a.max(c));
    let (m2, hi) = (b.min(d), b.max(d));
    [lo, m1.min(m2), m1.max(m2), hi]
}

/// The monomial coefficients in x of the cubic F on the knot interval [a, b), from four exact
/// evaluations (Newton divided differences).
fn interval_cubic(grid: &Grid, v: [f64; 4], a: f64, b: f64) -> [f64; 4] {
    let ws = [a, a + (b - a) / 3.0, a + 2.0 * (b - a) / 3.0, b - (b - a) * 1e-9];
    let xs = ws.map(|w| grid.x_of_w(w));
    // Evaluate inside the interval so that the branch of F is the one for [a, b).
    let fs = ws.map(|w| tet::cdf_density(v, w).0);
    // Divided differences.
    let mut d = fs;
    for j in 1..4 {
        for i in (j..4).rev() {
            d[i] = (d[i] - d[i - 1]) / (xs[i] - xs[i - j]);
        }
    }
    // Newton form to monomials: p = d0 + (x−x0)(d1 + (x−x1)(d2 + (x−x2) d3)).
    let mut c = [d[3], 0.0, 0.0, 0.0];
    for (deg, i) in (0..3).rev().enumerate() {
        // c ← c·(x − xs[i]) + d[i]
        let mut nc = [0.0; 4];
        for e in 0..=deg {
            nc[e + 1] += c[e];
            nc[e] -= xs[i] * c[e];
        }
        nc[0] += d[i];
        c = nc;
    }
    c
}
