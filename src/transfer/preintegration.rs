//! Pre-integration tables (Engel, Kraus & Ertl 2001) built exactly and in O(n²) by Lum, Wilson &
//! Ma's incremental sub-range integration (SPEC §4): every entry of index distance k composites
//! the k transfer-function entries of its window with per-entry opacity corrected by the exponent
//! r/k (r = segment length / ds0); each diagonal slides its window by one entry. The window of
//! (s_f, s_b) is the k entries min … max − 1 of the index range, composited from the s_f side:
//! ascending for s_f < s_b, descending for s_f > s_b (so opacity is symmetric and colour is not),
//! and s_f = s_b is the single entry with exponent r.

/// A table of associated colour and opacity, `n × n`, indexed `[s_f + n·s_b]`.
#[derive(Clone, Debug, PartialEq)]
pub struct PreIntegrationTable {
    pub n: usize,
    pub entries: Vec<[f64; 4]>,
}

/// Opacity of one entry for a fraction `e` of the reference distance: 1 − (1 − α)^e.
#[inline]
pub fn corrected(alpha: f64, e: f64) -> f64 {
    crate::optics::opacity_correct(alpha, e)
}

impl PreIntegrationTable {
    /// The exact table by incremental sub-range integration; `lut` holds straight RGB and α per
    /// reference distance; `r` = segment length / ds0.
    pub fn incremental(lut: &[[f32; 4]], r: f64) -> PreIntegrationTable {
        let n = lut.len();
        let mut entries = vec![[0.0f64; 4]; n * n];
        for (i, e) in lut.iter().enumerate() {
            let a = corrected((e[3] as f64).clamp(0.0, 1.0), r);
            entries[i + n * i] = [e[0] as f64 * a, e[1] as f64 * a, e[2] as f64 * a, a];
        }
        slide(lut, r, true, |f, b, v| entries[f + n * b] = v);
        slide(lut, r, false, |f, b, v| entries[f + n * b] = v);
        PreIntegrationTable { n, entries }
    }

    /// The same table by direct compositing of every window (O(n³), for tests).
    pub fn brute_force(lut: &[[f32; 4]], r: f64) -> PreIntegrationTable {
        let n = lut.len();
        let mut entries = vec![[0.0f64; 4]; n * n];
        for sf in 0..n {
            for sb in 0..n {
                let window: Vec<usize> = if sf == sb {
                    vec![sf]
                } else if sf < sb {
                    (sf..sb).collect()
                } else {
                    (sb..sf).rev().collect()
                };
                let e = if sf == sb { r } else { r / window.len() as f64 };
                let mut acc = [0.0f64; 4];
                for &j in &window {
                    let a = corrected((lut[j][3] as f64).clamp(0.0, 1.0), e);
                    let t = 1.0 - acc[3];
                    for c in 0..3 {
                        acc[c] += t * a * lut[j][c] as f64;
                    }
                    acc[3] += t * a;
                }
                entries[sf + n * sb] = acc;
            }
        }
        PreIntegrationTable { n, entries }
    }
}

/// Fills every entry with s_f < s_b (`ascending`) or s_f > s_b by sliding each diagonal's window
/// [lo, lo + k) up one entry at a time. Ascending windows are composited from their low end: pop
/// the front entry (lo − 1), push the back one (lo + k − 1). Descending windows from their high end:
/// put the new entry lo + k − 1 in front (over), take the old lowest lo − 1 off the back (the inverse
/// of `acc = A over B`: α_A = (α − α_B)/(1 − α_B), Ĉ_A = Ĉ − (1 − α_A) Ĉ_B). A window is rebuilt
/// from scratch every 64 steps (against drift), and before the removals since the last rebuild
/// (both inverses divide by 1 − α of the entry removed, and these factors multiply) would
/// magnify rounding more than 10⁴-fold: runs of nearly opaque entries, each under a per-entry
/// threshold, once compounded until whole windows were wrong.
fn slide(lut: &[[f32; 4]], r: f64, ascending: bool, mut set: impl FnMut(usize, usize, [f64; 4])) {
    // f64 rounding (1e-16) times this stays far below the f32 the shader reads.
    const MAX_GAIN: f64 = 1e4;
    let n = lut.len();
    for k in 1..n {
        let e = r / k as f64;
        let alpha = |j: usize| corrected((lut[j][3] as f64).clamp(0.0, 1.0), e);
        let entry = |j: usize| -> [f64; 4] {
            let a = alpha(j);
            [lut[j][0] as f64 * a, lut[j][1] as f64 * a, lut[j][2] as f64 * a, a]
        };
        let over = |front: [f64; 4], back: [f64; 4]| -> [f64; 4] {
            let t = 1.0 - front[3];
            [
                front[0] + t * back[0],
                front[1] + t * back[1],
                front[2] + t * back[2],
                front[3] + t * back[3],
            ]
        };
        let build = |lo: usize| -> [f64; 4] {
            let mut acc = [0.0f64; 4];
            let order: Vec<usize> = if ascending {
                (lo..lo + k).collect()
            } else {
                (lo..lo + k).rev().collect()
            };
            for j in order {
                acc = over(acc, entry(j));
            }
            acc
        };
        let mut acc = [0.0f64; 4];
        let mut since_rebuild = 64;
        // How much the removals since the last rebuild have magnified the window's rounding
        // error: each divides by 1 − α of the entry it removes, and these multiply.
        let mut gain = 1.0f64;
        for lo in 0..n - k {
            let out = lo.checked_sub(1);
            match out {
                Some(j) if since_rebuild < 64 && gain / (1.0 - alpha(j)) <= MAX_GAIN => {
                    let ej = entry(j);
                    let a = ej[3];
                    gain /= 1.0 - a;
                    if ascending {
                        // Pop the front: acc = e_j over rest → rest = (acc − e_j)/(1 − α_j).
                        for c in 0..4 {
                            acc[c] = (acc[c] - ej[c]) / (1.0 - a);
                        }
                        acc = over(acc, entry(lo + k - 1));
                    } else {
                        // Take e_j off the back, then put the new entry in front.
                        let alpha_a = ((acc[3] - a) / (1.0 - a)).clamp(0.0, 1.0);
                        for c in 0..3 {
                            acc[c] -= (1.0 - alpha_a) * ej[c];
                        }
                        acc[3] = alpha_a;
                        acc = over(entry(lo + k - 1), acc);
                    }
                    since_rebuild += 1;
                }
                _ => {
                    acc = build(lo);
                    since_rebuild = 0;
                    gain = 1.0;
                }
            }
            let v = [
                acc[0].max(0.0),
                acc[1].max(0.0),
                acc[2].max(0.0),
                acc[3].clamp(0.0, 1.0),
            ];
            if ascending {
                set(lo, lo + k, v);
            } else {
                set(lo + k, lo, v);
            }
        }
    }
}
