//! Suggested transfer functions: opacity that emphasises the volume's boundaries.
//!
//! - [`kindlmann_durkin`] after Kindlmann & Durkin 1998 ("Semi-automatic generation of transfer
//!   functions for direct volume rendering"): per value v, the mean first and second directional
//!   derivative along the gradient, g(v) and h(v). Across a boundary blurred by a Gaussian of
//!   width σ, f′ is a Gaussian in the distance x from the boundary's centre and f″ = −x f′ / σ²,
//!   so the position function p(v) = −σ² h(v) / g(v) says how far value v lies from the nearest
//!   boundary. σ comes from the same histograms: |f″| peaks at x = ±σ with f′_max / (σ √e), so
//!   σ = 2 g_max / (√e (h_max − h_min)). Opacity is a boundary-emphasis function of p, a tent
//!   b(p) = 1 − |p| / σ, zero where g(v) is below a threshold (inside materials).
//! - [`from_spectrum`]: isovalues where the mean gradient on the isosurface, G(w) / A(w), peaks
//!   (Bajaj, Pascucci & Schikore 1997 name these the isovalues worth showing).
//!
//! Either way each boundary found becomes one opacity tent with its own colour from a colormap
//! ([`Suggestion::apply`]).

use crate::render::params::RenderParams;
use crate::spectrum::Spectrum;
use crate::transfer::{ColorPoint, Colormap, OpacityPoint, TransferFunction1D};
use crate::volume::{Sample, Volume};
use rayon::prelude::*;
use serde::Serialize;

/// Value bins of the derivative histograms.
pub const BINS: usize = 256;

/// Voxels examined at most: a larger volume is read at every s-th voxel along each axis (its
/// derivatives then at the coarser scale, which a suggestion can afford).
const MAX_VOXELS: usize = 1 << 23;

/// At most this many boundaries are proposed (the strongest).
pub const MAX_BOUNDARIES: usize = 5;

/// g(v) and h(v): the mean gradient magnitude and mean second directional derivative along the
/// gradient of the voxels in each value bin (NaN where a bin is empty), in data units per unit
/// of the volume's spacing (and per unit²).
#[derive(Clone, Debug, Serialize)]
pub struct Derivatives {
    pub lo: f64,
    pub hi: f64,
    pub g: Vec<f64>,
    pub h: Vec<f64>,
    pub count: Vec<u64>,
    /// Every s-th voxel along each axis was examined.
    pub stride: usize,
}

impl Derivatives {
    pub fn bin_centre(&self, i: usize) -> f64 {
        self.lo + (self.hi - self.lo) * (i as f64 + 0.5) / self.g.len() as f64
    }
}

/// One boundary found: its centre value, the value interval its tent covers, and how strong it
/// is (the method's own measure: the peak g(v), or the peak mean gradient G/A).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Boundary {
    pub value: f64,
    pub lo: f64,
    pub hi: f64,
    pub strength: f64,
}

/// A proposal: the boundaries (by value) and, for Kindlmann & Durkin, σ and the opacity curve
/// b(p(v)) it came from.
#[derive(Clone, Debug, Serialize)]
pub struct Suggestion {
    /// `"kindlmann-durkin"` or `"contour-spectrum"`.
    pub method: &'static str,
    pub boundaries: Vec<Boundary>,
    /// The boundary width σ in the units of the volume's spacing (Kindlmann & Durkin).
    pub sigma: Option<f64>,
    /// (value, opacity) of the boundary-emphasis curve before it is cut into tents.
    pub curve: Vec<[f64; 2]>,
}

/// g(v) and h(v) of timestep `t` over the volume's value range, in `bins` bins.
pub fn derivatives(vol: &Volume, t: usize, bins: usize) -> Derivatives {
    let bins = bins.max(2);
    let stride = {
        let n = vol.voxel_count().max(1) as f64;
        ((n / MAX_VOXELS as f64).cbrt().ceil() as usize).max(1)
    };
    let dims = vol.dims.map(|d| d.div_ceil(stride));
    let [nx, ny, nz] = dims;
    // Values in data units on the (strided) grid.
    let f: Vec<f32> = crate::with_samples!(&vol.data, v => sampled(v, vol, t, stride, dims));
    let (lo, hi) = (vol.stats.min, vol.stats.max);
    let inv_w = if hi > lo { bins as f64 / (hi - lo) } else { 0.0 };
    let inv = vol.spacing.map(|s| 1.0 / (s * stride as f64));
    let at = |x: usize, y: usize, z: usize| f[x + nx * (y + ny * z)] as f64;
    let zs: Vec<usize> = (1..nz.saturating_sub(1)).collect();
    let (gs, hs, cs) = zs
        .par_iter()
        .fold(
            || (vec![0.0; bins], vec![0.0; bins], vec![0u64; bins]),
            |(mut gs, mut hs, mut cs), &z| {
                for y in 1..ny.saturating_sub(1) {
                    for x in 1..nx.saturating_sub(1) {
                        let c = at(x, y, z);
                        let n = |dx: isize, dy: isize, dz: isize| {
                            at(
                                (x as isize + dx) as usize,
                                (y as isize + dy) as usize,
                                (z as isize + dz) as usize,
                            )
                        };
                        let e = [[1, 0, 0], [0, 1, 0], [0, 0, 1]];
                        let step = |a: usize, s: isize| {
                            let d = e[a].map(|k: isize| k * s);
                            n(d[0], d[1], d[2])
                        };
                        let g: [f64; 3] = [0, 1, 2].map(|a| 0.5 * (step(a, 1) - step(a, -1)) * inv[a]);
                        let mut hm = [[0.0; 3]; 3];
                        for a in 0..3 {
                            hm[a][a] = (step(a, 1) - 2.0 * c + step(a, -1)) * inv[a] * inv[a];
                            for b in a + 1..3 {
                                let d = |sa: isize, sb: isize| {
                                    let o: [isize; 3] = [0, 1, 2].map(|k| e[a][k] * sa + e[b][k] * sb);
                                    n(o[0], o[1], o[2])
                                };
                                let v = 0.25 * (d(1, 1) - d(1, -1) - d(-1, 1) + d(-1, -1)) * inv[a] * inv[b];
                                hm[a][b] = v;
                                hm[b][a] = v;
                            }
                        }
                        let g2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
                        let mut ghg = 0.0;
                        for a in 0..3 {
                            for b in 0..3 {
                                ghg += g[a] * hm[a][b] * g[b];
                            }
                        }
                        let h = if g2 > 0.0 { ghg / g2 } else { 0.0 };
                        let gm = g2.sqrt();
                        if !(c.is_finite() && gm.is_finite() && h.is_finite()) {
                            continue;
                        }
                        let i = (((c - lo) * inv_w) as isize).clamp(0, bins as isize - 1) as usize;
                        gs[i] += gm;
                        hs[i] += h;
                        cs[i] += 1;
                    }
                }
                (gs, hs, cs)
            },
        )
        .reduce(
            || (vec![0.0; bins], vec![0.0; bins], vec![0u64; bins]),
            |(mut a, mut b, mut c), (x, y, z)| {
                for i in 0..bins {
                    a[i] += x[i];
                    b[i] += y[i];
                    c[i] += z[i];
                }
                (a, b, c)
            },
        );
    let mean = |s: &[f64]| -> Vec<f64> {
        s.iter()
            .zip(&cs)
            .map(|(&v, &c)| if c > 0 { v / c as f64 } else { f64::NAN })
            .collect()
    };
    Derivatives {
        lo,
        hi,
        g: mean(&gs),
        h: mean(&hs),
        count: cs,
        stride,
    }
}

/// Timestep `t` at every `stride`-th voxel, in data units.
fn sampled<T: Sample>(v: &[T], vol: &Volume, t: usize, stride: usize, dims: [usize; 3]) -> Vec<f32> {
    let [nx, ny, _] = vol.dims;
    let base = t * vol.voxel_count();
    let (scale, offset) = (vol.value_scale, vol.value_offset);
    let mut out = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for z in (0..vol.dims[2]).step_by(stride) {
        for y in (0..ny).step_by(stride) {
            for x in (0..nx).step_by(stride) {
                out.push((v[base + x + nx * (y + ny * z)].to_f64() * scale + offset) as f32);
            }
        }
    }
    out
}

/// Kindlmann & Durkin's boundary-emphasis opacity for timestep `t`, cut into one tent per
/// boundary (the strongest [`MAX_BOUNDARIES`]).
pub fn kindlmann_durkin(vol: &Volume, t: usize) -> Suggestion {
    let d = derivatives(vol, t, BINS);
    kindlmann_durkin_of(&d)
}

/// As [`kindlmann_durkin`], from derivative histograms already computed.
pub fn kindlmann_durkin_of(raw: &Derivatives) -> Suggestion {
    let smoothed = smooth(raw);
    let d = &smoothed;
    let total: u64 = d.count.iter().sum();
    // Bins this sparse carry noise, not a boundary.
    let min_count = ((total as f64 * 1e-5) as u64).max(4);
    let ok: Vec<bool> = (0..d.g.len())
        .map(|i| d.count[i] >= min_count && d.g[i].is_finite() && d.h[i].is_finite())
        .collect();
    let fold = |f: &dyn Fn(usize) -> f64, init: f64, pick: fn(f64, f64) -> f64| {
        (0..d.g.len()).filter(|&i| ok[i]).map(f).fold(init, pick)
    };
    let g_max = fold(&|i| d.g[i], 0.0, f64::max);
    let h_max = fold(&|i| d.h[i], f64::NEG_INFINITY, f64::max);
    let h_min = fold(&|i| d.h[i], f64::INFINITY, f64::min);
    let none = Suggestion {
        method: "kindlmann-durkin",
        boundaries: Vec::new(),
        sigma: None,
        curve: Vec::new(),
    };
    if !(g_max > 0.0 && h_max > h_min) {
        return none;
    }
    let sigma = 2.0 * g_max / (std::f64::consts::E.sqrt() * (h_max - h_min));
    // Inside a material g(v) is noise: no boundary there.
    let g_thresh = 0.05 * g_max;
    let b: Vec<Option<f64>> = (0..d.g.len())
        .map(|i| {
            ok[i].then(|| {
                if d.g[i] > g_thresh {
                    let p = -sigma * sigma * d.h[i] / (d.g[i] - g_thresh);
                    (1.0 - p.abs() / sigma).max(0.0)
                } else {
                    0.0
                }
            })
        })
        .collect();
    // A bin too sparse to measure (an integer volume, a thin boundary: values between its
    // samples' values) takes the line between its measured neighbours, so that it neither
    // breaks a boundary in two nor adds one.
    let curve: Vec<[f64; 2]> = (0..b.len())
        .map(|i| {
            let a = b[i].unwrap_or_else(|| {
                let left = (0..i).rev().find_map(|k| b[k].map(|a| (k, a)));
                let right = (i + 1..b.len()).find_map(|k| b[k].map(|a| (k, a)));
                match (left, right) {
                    (Some((l, al)), Some((r, ar))) => al + (ar - al) * (i - l) as f64 / (r - l) as f64,
                    _ => 0.0,
                }
            });
            [d.bin_centre(i), a]
        })
        .collect();
    // Each run of non-zero opacity is one boundary: its centre where |p| is least (the curve's
    // peak), its tent's feet at the run's ends; its strength the largest g(v) in the run.
    let mut boundaries = Vec::new();
    let half_bin = 0.5 * (d.hi - d.lo) / d.g.len() as f64;
    let mut i = 0;
    while i < curve.len() {
        if curve[i][1] <= 0.0 {
            i += 1;
            continue;
        }
        let start = i;
        while i < curve.len() && curve[i][1] > 0.0 {
            i += 1;
        }
        let run = start..i;
        let peak = run
            .clone()
            .max_by(|&a, &b| curve[a][1].total_cmp(&curve[b][1]))
            .unwrap_or(start);
        let strength = run.clone().filter(|&k| ok[k]).map(|k| d.g[k]).fold(0.0, f64::max);
        // A run of one or two bins is a stray bin, not a boundary.
        if run.len() >= 3 {
            boundaries.push(Boundary {
                value: curve[peak][0],
                lo: curve[start][0] - half_bin,
                hi: curve[i - 1][0] + half_bin,
                strength,
            });
        }
    }
    Suggestion {
        method: "kindlmann-durkin",
        boundaries: strongest(boundaries),
        sigma: Some(sigma),
        curve,
    }
}

/// Boundaries from the contour spectrum: the isovalues where the mean gradient on the
/// isosurface, G(w) / A(w), has a local maximum that stands out (by at least a tenth of the
/// largest) from the valleys either side; each tent spans the peak's half-maximum width.
pub fn from_spectrum(s: &Spectrum) -> Suggestion {
    let n = s.isovalues.len();
    let a_max = s.area.iter().cloned().fold(0.0, f64::max);
    // G/A where the isosurface has area to speak of (else 0/0 noise at the range's ends).
    let m: Vec<f64> = (0..n)
        .map(|i| {
            if s.area[i] > 1e-3 * a_max && s.area[i] > 0.0 {
                s.gradient_integral[i] / s.area[i]
            } else {
                0.0
            }
        })
        .collect();
    // A three-point smoothing: one isovalue's jitter is not a peak.
    let sm: Vec<f64> = (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n.saturating_sub(1)));
            (m[a] + 2.0 * m[i] + m[b]) / 4.0
        })
        .collect();
    let top = sm.iter().cloned().fold(0.0, f64::max);
    let mut boundaries = Vec::new();
    if top > 0.0 {
        for i in 0..n {
            let left_ok = i == 0 || sm[i] > sm[i - 1];
            let right_ok = i + 1 == n || sm[i] >= sm[i + 1];
            if !(left_ok && right_ok && sm[i] > 0.0) {
                continue;
            }
            // The lowest point on each side before a higher peak (or the end): its prominence.
            let valley = |dir: isize| {
                let mut k = i as isize;
                let mut low = sm[i];
                while k + dir >= 0 && ((k + dir) as usize) < n && sm[(k + dir) as usize] <= sm[i] {
                    k += dir;
                    low = low.min(sm[k as usize]);
                }
                low
            };
            let prominence = sm[i] - valley(-1).max(valley(1));
            if prominence < 0.1 * top {
                continue;
            }
            let half = 0.5 * sm[i];
            let (mut l, mut r) = (i, i);
            while l > 0 && sm[l - 1] > half && sm[l - 1] <= sm[l] {
                l -= 1;
            }
            while r + 1 < n && sm[r + 1] > half && sm[r + 1] <= sm[r] {
                r += 1;
            }
            let step = if n > 1 { s.isovalues[1] - s.isovalues[0] } else { 0.0 };
            boundaries.push(Boundary {
                value: s.isovalues[i],
                lo: s.isovalues[l] - step,
                hi: s.isovalues[r] + step,
                strength: sm[i],
            });
        }
    }
    Suggestion {
        method: "contour-spectrum",
        boundaries: strongest(boundaries),
        sigma: None,
        curve: s
            .isovalues
            .iter()
            .zip(&m)
            .map(|(&w, &v)| [w, v / top.max(1e-300)])
            .collect(),
    }
}

/// g(v) and h(v) averaged over five neighbouring bins, weighted 1, 2, 3, 2, 1 by each bin's voxel
/// count (so a sparse bin counts little): σ comes from the extremes of h, which a single noisy
/// bin of a small or integer-valued volume would otherwise set.
fn smooth(d: &Derivatives) -> Derivatives {
    let n = d.g.len();
    let mut out = d.clone();
    for i in 0..n {
        let (mut g, mut h, mut w) = (0.0, 0.0, 0.0);
        let mut c = 0u64;
        for (k, wk) in [(-2isize, 1.0), (-1, 2.0), (0, 3.0), (1, 2.0), (2, 1.0)] {
            let j = i as isize + k;
            if j < 0 || j >= n as isize {
                continue;
            }
            let j = j as usize;
            if d.count[j] == 0 || !d.g[j].is_finite() || !d.h[j].is_finite() {
                continue;
            }
            let wj = wk * d.count[j] as f64;
            g += wj * d.g[j];
            h += wj * d.h[j];
            w += wj;
            c += d.count[j];
        }
        if d.count[i] == 0 || w == 0.0 {
            (out.g[i], out.h[i], out.count[i]) = (f64::NAN, f64::NAN, 0);
        } else {
            (out.g[i], out.h[i], out.count[i]) = (g / w, h / w, c.max(d.count[i]));
        }
    }
    out
}

/// The strongest [`MAX_BOUNDARIES`], back in value order.
fn strongest(mut b: Vec<Boundary>) -> Vec<Boundary> {
    b.sort_by(|x, y| y.strength.total_cmp(&x.strength));
    b.truncate(MAX_BOUNDARIES);
    b.sort_by(|x, y| x.value.total_cmp(&y.value));
    b
}

impl Suggestion {
    /// The 1D function of this suggestion: one tent per boundary, rising from 0 at its interval's
    /// low end (at most a tenth of `range` away) to its peak opacity at its centre and back to 0,
    /// each coloured from `map`, spread evenly along it in value order (so neighbours differ).
    /// The peak opacities rise with value from 0.2 to 0.8: the outer boundaries of a CT or an
    /// MRI (air to skin) stay see-through and the inner, denser ones show. `None` without
    /// boundaries.
    pub fn transfer(&self, map: &Colormap, range: (f64, f64), unit_distance: f64) -> Option<TransferFunction1D> {
        if self.boundaries.is_empty() {
            return None;
        }
        let span = (range.1 - range.0).max(1e-300);
        let n = self.boundaries.len();
        let mut tf = TransferFunction1D {
            color: Vec::new(),
            color_space: map.space,
            opacity: Vec::new(),
            opacity_unit_distance: unit_distance,
            gradient_opacity: None,
        };
        let mut last_hi = f64::NEG_INFINITY;
        for (k, b) in self.boundaries.iter().enumerate() {
            // Tents never overlap (a foot stops halfway to the neighbour's centre) and reach at
            // most a tenth of the range from their centre: on a noisy scan the position
            // function stays small over a wide interval, and one tent would cover the materials.
            let reach = 0.1 * span;
            let lo = b.lo.max(last_hi).max(b.value - reach).min(b.value);
            let next = self.boundaries.get(k + 1).map(|c| 0.5 * (b.value + c.value));
            let hi = next.map_or(b.hi, |m| b.hi.min(m)).min(b.value + reach).max(b.value);
            last_hi = hi;
            let peak = if n == 1 {
                0.6
            } else {
                0.2 + 0.6 * k as f64 / (n - 1) as f64
            };
            // Evenly along the map in value order, so that neighbours differ however close their
            // values; the map's darkest 30 % is left out, to show on a dark background.
            let t = if n == 1 {
                0.65
            } else {
                0.3 + 0.7 * k as f64 / (n - 1) as f64
            };
            let c = map.at(t);
            for (v, a) in [(lo, 0.0), (b.value, peak), (hi, 0.0)] {
                if tf.opacity.last().is_some_and(|q: &OpacityPoint| q.value >= v) {
                    continue;
                }
                tf.opacity.push(OpacityPoint::new(v, a));
                tf.color.push(ColorPoint::new(v, c));
            }
        }
        Some(tf)
    }

    /// Puts this suggestion for `vol` in place of `p`'s 1D function (switching to the 1D function;
    /// the rest of the preset stays) and records `vol`'s range as its design range; whether there
    /// was one to put.
    pub fn apply(&self, p: &mut RenderParams, map: &Colormap, vol: &Volume) -> bool {
        let ud = p.transfer.one_d.opacity_unit_distance;
        let Some(tf) = self.transfer(map, crate::design::fit::data_range(vol), ud) else {
            return false;
        };
        p.transfer.one_d = tf;
        p.transfer.kind = crate::render::params::TransferKind::OneD;
        crate::design::fit::record(p, vol);
        true
    }
}
