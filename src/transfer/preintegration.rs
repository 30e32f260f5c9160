//! Pre-integration tables (Engel, Kraus & Ertl 2001) built exactly and in O(n²) by Lum, Wilson &
//! Ma's incremental sub-range integration (SPEC §4): every entry of index distance k composites
//! the k transfer-function entries of its window with per-entry opacity corrected by the exponent
//! r/k (r = segment length / ds0); each diagonal slides its window by one entry, popping the front
//! entry and pushing the next. Windows: s_f < s_b composites entries s_f … s_b−1 front to back,
//! s_f > s_b entries s_f … s_b+1, and s_f = s_b the single entry with exponent r.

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
        // Ascending windows (s_f < s_b) from the table itself; descending windows (s_f > s_b)
        // composite s_f … s_b+1, which is an ascending window of the reversed table.
        let reversed: Vec<[f32; 4]> = lut.iter().rev().copied().collect();
        ascending(lut, r, |f, b, v| entries[f + n * b] = v);
        ascending(&reversed, r, |f, b, v| entries[(n - 1 - f) + n * (n - 1 - b)] = v);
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
                    (sb + 1..=sf).rev().collect()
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

/// Fills every ascending entry (f, f + k), k ≥ 1, by sliding windows: pop the front entry, push the
/// next one; a window is rebuilt from scratch every 64 steps (against drift) and whenever the
/// entry to pop is nearly opaque (the pop divides by 1 − α).
fn ascending(lut: &[[f32; 4]], r: f64, mut set: impl FnMut(usize, usize, [f64; 4])) {
    let n = lut.len();
    for k in 1..n {
        let e = r / k as f64;
        let alpha = |j: usize| corrected((lut[j][3] as f64).clamp(0.0, 1.0), e);
        let push = |acc: &mut [f64; 4], j: usize| {
            let a = alpha(j);
            let t = 1.0 - acc[3];
            for c in 0..3 {
                acc[c] += t * a * lut[j][c] as f64;
            }
            acc[3] += t * a;
        };
        let mut acc = [0.0f64; 4];
        let mut since_rebuild = 0;
        for f in 0..n - k {
            let pop = if f == 0 { None } else { Some(f - 1) };
            match pop {
                Some(j) if since_rebuild < 64 && alpha(j) <= 1.0 - 1e-4 => {
                    let a = alpha(j);
                    for c in 0..3 {
                        acc[c] = (acc[c] - a * lut[j][c] as f64) / (1.0 - a);
                    }
                    acc[3] = (acc[3] - a) / (1.0 - a);
                    push(&mut acc, f + k - 1);
                    since_rebuild += 1;
                }
                _ => {
                    acc = [0.0; 4];
                    for j in f..f + k {
                        push(&mut acc, j);
                    }
                    since_rebuild = 0;
                }
            }
            set(f, f + k, [acc[0].max(0.0), acc[1].max(0.0), acc[2].max(0.0), acc[3].clamp(0.0, 1.0)]);
        }
    }
}
