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

pub mod decomposition;
pub mod job;
pub mod tet;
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
        SpectrumParams { isovalues: 256, range: None, components: true }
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
    Invalid { volume: String, field: &'static str, expected: String, found: String },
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
        let mut g = Grid { lo, hi, k, ws: Vec::new(), inv_dw: 0.0 };
        g.ws = (0..k).map(|i| g.w(i)).collect();
        g.inv_dw = if k > 1 && hi > lo { (k - 1) as f64 / (hi - lo) } else { 0.0 };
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
    /// Directly evaluated A, G, V at each isovalue.
    area: Vec<f64>,
    grad: Vec<f64>,
    vol: Vec<f64>,
    /// Difference array of whole-tetrahedron volume steps (V += |σ| from index i on).
    step: Vec<f64>,
    /// Difference arrays of cubic coefficients (in x) of F weighted by |σ|, g|σ| and g²|σ|.
    poly: [Vec<[f64; 4]>; 3],
    total: f64,
    skipped: u64,
}

impl Acc {
    fn new(k: usize) -> Acc {
        Acc {
            area: vec![0.0; k],
            grad: vec![0.0; k],
            vol: vec![0.0; k],
            step: vec![0.0; k + 1],
            poly: [vec![[0.0; 4]; k + 1], vec![[0.0; 4]; k + 1], vec![[0.0; 4]; k + 1]],
            total: 0.0,
            skipped: 0,
        }
    }
    fn merge(mut self, o: Acc) -> Acc {
        let add = |a: &mut [f64], b: &[f64]| a.iter_mut().zip(b).for_each(|(x, y)| *x += y);
        add(&mut self.area, &o.area);
        add(&mut self.grad, &o.grad);
        add(&mut self.vol, &o.vol);
        add(&mut self.step, &o.step);
        for q in 0..3 {
            self.poly[q].iter_mut().zip(&o.poly[q]).for_each(|(a, b)| (0..4).for_each(|c| a[c] += b[c]));
        }
        self.total += o.total;
        self.skipped += o.skipped;
        self
    }
}


/// Computes the geometric spectrum (and, if asked, the components) of timestep `t`.
pub fn compute(vol: &Volume, t: usize, p: &SpectrumParams, ctl: &Control) -> Result<Spectrum, SpectrumError> {
    let invalid = |field, expected: String, found: String| SpectrumError::Invalid { volume: vol.name.clone(), field, expected, found };
    if p.isovalues == 0 || p.isovalues > MAX_ISOVALUES {
        return Err(invalid("isovalues", format!("1 to {MAX_ISOVALUES}"), p.isovalues.to_string()));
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
    let acc = crate::with_samples!(&vol.data, v => geometry(&v[t * n..(t + 1) * n], vol, &grid, ctl))?;
    let k = grid.k;
    let isovalues = grid.ws.clone();
    let mut area = acc.area;
    let mut gradient_integral = acc.grad;
    let mut volume_below = acc.vol;
    let mut running = [[0.0f64; 4]; 3];
    let mut step = 0.0;
    let dxdw = if k > 1 && hi > lo { (k - 1) as f64 / (hi - lo) / (0.5 * (k - 1) as f64) } else { 0.0 };
    for i in 0..k {
        step += acc.step[i];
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
    for a in area.iter_mut().chain(gradient_integral.iter_mut()).chain(volume_below.iter_mut()) {
        debug_assert!(a.is_finite(), "spectrum sums must be finite");
        *a = a.max(0.0);
    }
    let volume_above = volume_below.iter().map(|v| (acc.total - v).max(0.0)).collect();
    let components = if p.components { Some(topology::components(vol, t, &isovalues, ctl)?) } else { None };
    Ok(Spectrum { isovalues, area, volume_below, volume_above, gradient_integral, components, total_volume: acc.total, skipped_cells: acc.skipped })
}

fn geometry<T: Sample>(src: &[T], vol: &Volume, grid: &Grid, ctl: &Control) -> Result<Acc, SpectrumError> {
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
        return Err(SpectrumError::Invalid { volume: vol.name.clone(), field: "isovalues", expected: format!("at most {}", u32::MAX - 1), found: k.to_string() });
    }
    (0..nz - 1)
        .into_par_iter()
        .try_fold(
            || Acc::new(k),
            |mut acc, z| {
                if ctl.cancelled() {
                    return Err(SpectrumError::Cancelled);
                }
                // Values and isovalue indices of the slab's two vertex planes, once per vertex (the
                // first isovalue at or above a corner: a tetrahedron spans the isovalues from its
                // lowest to its highest corner's index).
                let plane = nx * ny;
                let vals: Vec<f64> = src[plane * z..plane * (z + 2)].iter().map(|s| s.to_f64() * scale + offset).collect();
                let kis: Vec<u32> = vals.iter().map(|&v| if v.is_finite() { grid.first_ge(v) as u32 } else { 0 }).collect();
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
                        let parity = (x + y + z) & 1;
                        let (tets, central) = (&decomposition::CELL_TETS[parity], decomposition::CENTRAL[parity]);
                        for (ti, t) in tets.iter().enumerate() {
                            // first_ge is monotone, so the sorted indices are those of the sorted values.
                            let kk = sort4_usize([ki[t[0]], ki[t[1]], ki[t[2]], ki[t[3]]]);
                            let tv = if ti == central { tet_volume * 2.0 } else { tet_volume };
                            acc.step[kk[3]] += tv;
                            if kk[0] == kk[3] {
                                continue;
                            }
                            let g2 = decomposition::gradient_squared(&c, t, ti == central, inv_h);
                            add_tet(&mut acc, grid, tet::sort4([c[t[0]], c[t[1]], c[t[2]], c[t[3]]]), kk, tv, g2);
                        }
                    }
                }
                ctl.done.fetch_add(1, Ordering::Relaxed);
                Ok(acc)
            },
        )
        .try_reduce(|| Acc::new(k), |a, b| Ok(a.merge(b)))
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
            acc.vol[i] += vol * f;
            acc.area[i] += g * vol * m;
            acc.grad[i] += g2 * vol * m;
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
    let mut deg = 0;
    for i in (0..3).rev() {
        // c ← c·(x − xs[i]) + d[i]
        let mut nc = [0.0; 4];
        for e in 0..=deg {
            nc[e + 1] += c[e];
            nc[e] -= xs[i] * c[e];
        }
        nc[0] += d[i];
        c = nc;
        deg += 1;
    }
    c
}
