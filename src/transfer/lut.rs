//! Classification tables baked for any renderer: a 1D function's table exact at every knot (each
//! cell's boundaries and the one knot inside it, or an even table where every knot lies on a cell
//! boundary), a gradient-opacity factor's own table, a 2D function's value × gradient table. The
//! layout is what `knotted` and `classify` in the ray marcher's shaders read.

use super::{TransferFunction1D, TransferFunction2D};

/// Gradient-magnitude entries of a 2D classification table, over normalised |∇f| ∈ [0, 1].
pub const GRADIENT_ENTRIES: usize = 256;

/// The most value entries of a 2D table (a 1D LUT may have more): 1024 × 256 entries are 4 MiB.
pub const MAX_VALUE_ENTRIES_2D: usize = 1024;

/// The most cells of a 1D table, the most `quality.lut_size` a preset may ask for:
/// [`knotted_len`] of them is 147 457 entries (2.25 MiB, a storage buffer).
pub const MAX_LUT_CELLS: usize = 65536;

/// Entries of a knotted table of `n` cells (the shader's `knotted`): the function at the
/// n + 1 cell boundaries, at the knot inside each cell (or at its far boundary where none is),
/// and the knots' positions in their cells, four to an entry.
pub fn knotted_len(n: usize) -> usize {
    2 * n + 1 + n.div_ceil(4)
}

/// The cells a 1D table over [lo, hi] needs for a piecewise-linear function with knots at
/// `knots`: at least `at_least`, and enough that no cell holds two knots (cells no wider than the
/// narrowest gap between two distinct knots inside the range), at most [`MAX_LUT_CELLS`].
pub fn table_cells(knots: impl Iterator<Item = f64>, lo: f64, hi: f64, at_least: usize) -> usize {
    let mut k: Vec<f64> = knots.filter(|v| v.is_finite() && *v >= lo && *v <= hi).collect();
    k.sort_by(|a, b| a.total_cmp(b));
    let gap = k
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|g| *g > 0.0)
        .fold(f64::INFINITY, f64::min);
    // In f64 up to the cap: extreme ranges and gaps overflow any integer. One cell more than the
    // quotient, so that rounding cannot put two knots a gap apart inside one cell.
    let needed = if gap.is_finite() && hi > lo {
        ((hi - lo) / gap).ceil().min(MAX_LUT_CELLS as f64) as usize + 1
    } else {
        1
    };
    needed.max(at_least).clamp(1, MAX_LUT_CELLS)
}

/// A knot closer than this to a cell boundary (in cells) is taken to lie on it: the function is
/// continuous, so the boundary's value differs from the knot's by the slope times at most this.
const KNOT_ON_BOUNDARY: f64 = 1e-6;

/// A piecewise-linear function (`eval` at any value, RGBA) over [lo, hi] as a knotted table of
/// `n` cells ([`knotted_len`] entries): read as the shader's `knotted` does, linearly between a
/// cell's boundaries and the knot inside it, the table reproduces the function exactly (to f32
/// rounding) wherever each cell holds at most one of its knots ([`table_cells`]). Where a cell
/// holds more (a table at [`MAX_LUT_CELLS`]), it keeps the knot farthest from the line between
/// its boundaries. A function curved between its knots (colour interpolated in CIELAB) is read
/// linearly between the table's points.
pub fn knotted(eval: &dyn Fn(f64) -> [f32; 4], knots: &[f64], lo: f64, hi: f64, n: usize) -> Vec<[f32; 4]> {
    let n = n.max(1);
    let span = hi - lo;
    let bounds = boundaries(eval, lo, hi, n);
    // Per cell: the knot kept (its fraction of the cell, its value, its distance from the chord).
    let mut inner: Vec<Option<(f64, [f32; 4], f32)>> = vec![None; n];
    if span > 0.0 {
        for &k in knots.iter().filter(|k| k.is_finite() && **k > lo && **k < hi) {
            let t = (k - lo) / span * n as f64;
            let c = (t.floor() as usize).min(n - 1);
            let p = t - c as f64;
            if p <= KNOT_ON_BOUNDARY || p >= 1.0 - KNOT_ON_BOUNDARY {
                continue;
            }
            let v = eval(k);
            let off = (0..4)
                .map(|i| (v[i] - (bounds[c][i] + (bounds[c + 1][i] - bounds[c][i]) * p as f32)).abs())
                .fold(0.0, f32::max);
            if inner[c].is_none_or(|(_, _, o)| off > o) {
                inner[c] = Some((p, v, off));
            }
        }
    }
    let mut out = bounds.clone();
    out.extend((0..n).map(|c| inner[c].map_or(bounds[c + 1], |(_, v, _)| v)));
    let fractions: Vec<f32> = (0..n).map(|c| inner[c].map_or(1.0, |(p, _, _)| p as f32)).collect();
    out.extend(
        fractions
            .chunks(4)
            .map(|q| std::array::from_fn(|i| q.get(i).copied().unwrap_or(1.0))),
    );
    out
}

/// `eval` at the n + 1 boundaries of `n` cells over [lo, hi] (the last at hi itself): an even
/// table, and the first part of a knotted one.
fn boundaries(eval: &dyn Fn(f64) -> [f32; 4], lo: f64, hi: f64, n: usize) -> Vec<[f32; 4]> {
    (0..=n)
        .map(|c| {
            eval(if c == n {
                hi
            } else {
                lo + (hi - lo) * c as f64 / n as f64
            })
        })
        .collect()
}

/// The fewest cells from `least` to `most` whose boundaries all of `knots` inside (lo, hi) lie on
/// (to [`KNOT_ON_BOUNDARY`]), if any: a table of such cells is exact read evenly.
pub fn aligned_cells(knots: &[f64], lo: f64, hi: f64, least: usize, most: usize) -> Option<usize> {
    let inside: Vec<f64> = knots
        .iter()
        .copied()
        .filter(|k| k.is_finite() && *k > lo && *k < hi)
        .map(|k| (k - lo) / (hi - lo))
        .collect();
    (least.max(1)..=most).find(|&n| {
        inside.iter().all(|x| {
            let t = x * n as f64;
            (t - t.round()).abs() <= KNOT_ON_BOUNDARY
        })
    })
}

/// A frame's classification table as the shader's `classify` reads it: straight RGB and reference
/// α over the scene's [lo, hi]. A 1D function is a knotted table of `nv` cells ([`knotted`]); with
/// gradient-opacity modulation it is `separable`, and a table of γ(|∇f|) over normalised |∇f| ∈
/// [0, 1] in `ng` cells follows, in the α. Where every knot of both lies on a cell boundary
/// ([`aligned_cells`]), each table is `even`: its n + 1 boundary values alone, read linearly
/// (`LUT_EVEN` in shaders/lib/classify.wgsl, two loads a read instead of three). A 2D function is `nv`
/// values by `ng` gradient magnitudes (read bilinearly, value fastest). For a plain 1D function
/// `ng` is 0.
#[derive(Clone, Debug, PartialEq)]
pub struct ClassTable {
    pub entries: Vec<[f32; 4]>,
    pub nv: usize,
    pub ng: usize,
    pub separable: bool,
    pub two_d: bool,
    pub even: bool,
}

impl ClassTable {
    /// The table of a 1D transfer function over [lo, hi]: in at least `lut_size` cells and as
    /// many more as its knots need ([`table_cells`]), exact at every knot, or in the fewest cells
    /// up to twice that number on whose boundaries all its knots lie; a gradient-opacity factor is
    /// tabulated on its own, and the shader multiplies α(v)·γ(g) as the CPU reference does.
    pub fn one_d(tf: &TransferFunction1D, lo: f64, hi: f64, lut_size: usize) -> ClassTable {
        let n = lut_size.max(2);
        let value = |v: f64| {
            let (c, a) = tf.eval(v);
            [c[0] as f32, c[1] as f32, c[2] as f32, a as f32]
        };
        let gamma = |g: f64| [0.0, 0.0, 0.0, tf.gradient_factor(g) as f32];
        let vk: Vec<f64> = tf
            .opacity
            .iter()
            .map(|k| k.value)
            .chain(tf.color.iter().map(|k| k.value))
            .collect();
        let gk: Vec<f64> = tf.gradient_opacity.iter().flatten().map(|k| k.value).collect();
        let separable = tf.gradient_opacity.is_some();
        // Colour in another space than linear RGB, or a segment VTK-shaped (midpoint, sharpness),
        // is curved between knots: only its knotted table has a cell's knot.
        let linear = tf.linear_between_knots();
        let even_v = linear
            .then(|| aligned_cells(&vk, lo, hi, n, n.saturating_mul(2).min(MAX_LUT_CELLS)))
            .flatten();
        let g_linear = super::all_linear(tf.gradient_opacity.iter().flatten().map(|k| (k.midpoint, k.sharpness)));
        let even_g = if !g_linear {
            None
        } else if separable {
            aligned_cells(&gk, 0.0, 1.0, GRADIENT_ENTRIES, 2 * GRADIENT_ENTRIES)
        } else {
            Some(0)
        };
        if let (Some(nv), Some(ng)) = (even_v, even_g) {
            let mut entries = boundaries(&value, lo, hi, nv);
            if separable {
                entries.extend(boundaries(&gamma, 0.0, 1.0, ng));
            }
            return ClassTable {
                entries,
                nv,
                ng,
                separable,
                two_d: false,
                even: true,
            };
        }
        let nv = table_cells(vk.iter().copied(), lo, hi, n);
        let mut entries = knotted(&value, &vk, lo, hi, nv);
        if !separable {
            return ClassTable {
                entries,
                nv,
                ng: 0,
                separable,
                two_d: false,
                even: false,
            };
        }
        let ng = table_cells(gk.iter().copied(), 0.0, 1.0, GRADIENT_ENTRIES);
        entries.extend(knotted(&gamma, &gk, 0.0, 1.0, ng));
        ClassTable {
            entries,
            nv,
            ng,
            separable,
            two_d: false,
            even: false,
        }
    }

    /// The table of a 2D transfer function over [lo, hi] × [0, 1]: `lut_size` values (at most
    /// [`MAX_VALUE_ENTRIES_2D`]) by [`GRADIENT_ENTRIES`] normalised gradient magnitudes.
    pub fn two_d(tf: &TransferFunction2D, lo: f64, hi: f64, lut_size: usize) -> ClassTable {
        let n = lut_size.max(2);
        let nv = n.min(MAX_VALUE_ENTRIES_2D);
        ClassTable {
            entries: tf.bake(lo, hi, nv, GRADIENT_ENTRIES),
            nv,
            ng: GRADIENT_ENTRIES,
            separable: false,
            two_d: true,
            even: false,
        }
    }

    /// The entries of a 1D table of `n` cells: [`knotted_len`], or n + 1 where `even`.
    pub fn len_of(&self, n: usize) -> usize {
        if self.even {
            n + 1
        } else {
            knotted_len(n)
        }
    }

    /// Per value entry (a 1D table's cell boundaries), the largest opacity at any gradient
    /// magnitude, and in a knotted table's entry c also that of the knot in cell c: what
    /// `gpu::occupancy` needs, which reads a value's cell from its two boundary entries (a linear
    /// piece never exceeds its ends, a bilinear read its four entries, nor a product of reads the
    /// product of the largest).
    pub fn value_opacity(&self) -> Vec<[f32; 4]> {
        if self.two_d {
            return (0..self.nv)
                .map(|i| {
                    [
                        0.0,
                        0.0,
                        0.0,
                        (0..self.ng)
                            .map(|j| self.entries[i + self.nv * j][3])
                            .fold(0.0, f32::max),
                    ]
                })
                .collect();
        }
        let even = self.even;
        let largest = |block: &[[f32; 4]], n: usize, c: usize| {
            if c < n && !even {
                block[c][3].max(block[n + 1 + c][3])
            } else {
                block[c][3]
            }
        };
        let top = if self.separable {
            let g = &self.entries[self.len_of(self.nv)..];
            (0..=self.ng).map(|c| largest(g, self.ng, c)).fold(0.0, f32::max)
        } else {
            1.0
        };
        (0..=self.nv)
            .map(|c| [0.0, 0.0, 0.0, (largest(&self.entries, self.nv, c) * top).min(1.0)])
            .collect()
    }
}
