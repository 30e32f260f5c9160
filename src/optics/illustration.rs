//! The volume-illustration terms of Rheingans & Ebert (SPEC §6) as plain functions. Gradient
//! magnitudes `g` are normalised to [0, 1]; `n` is the unit gradient, `v` the unit view vector
//! (toward the eye), `l` the unit light vector. Bases in [0, 1] are clamped before `safe_pow`.

use super::safe_pow;
use glam::DVec3;

/// Boundary enhancement factor: k_gc + k_gs |∇f|^k_ge.
pub fn boundary_factor(k_gc: f64, k_gs: f64, k_ge: f64, g: f64) -> f64 {
    k_gc + k_gs * safe_pow(g.clamp(0.0, 1.0), k_ge)
}

/// Silhouette enhancement factor: k_sc + k_ss (1 − |n·V|)^k_se.
pub fn silhouette_factor(k_sc: f64, k_ss: f64, k_se: f64, n_dot_v: f64) -> f64 {
    k_sc + k_ss * safe_pow((1.0 - n_dot_v.abs()).clamp(0.0, 1.0), k_se)
}

/// Oriented fading: (1 − |n·V|)^k_oe.
pub fn oriented_fading(k_oe: f64, n_dot_v: f64) -> f64 {
    safe_pow((1.0 - n_dot_v.abs()).clamp(0.0, 1.0), k_oe)
}

/// Distance colour blending: (1 − k_ds d^k_de) c + k_ds d^k_de c_b, d ∈ [0, 1] the fraction of
/// the way through the volume (the weight is clamped to [0, 1]).
pub fn distance_blend(c: [f64; 3], c_b: [f64; 3], k_ds: f64, k_de: f64, d: f64) -> [f64; 3] {
    let w = (k_ds * safe_pow(d.clamp(0.0, 1.0), k_de)).clamp(0.0, 1.0);
    [0, 1, 2].map(|k| (1.0 - w) * c[k] + w * c_b[k])
}

/// Tone shading for one light of intensity `i` (SPEC §6.1): I_t + k_td I_o, with
/// I_t = ((1 + n·L)/2) c_w + (1 − (1 + n·L)/2) c_c, c_w = (k_ty, k_ty, 0), c_c = (0, 0, k_tb),
/// and I_o = i c_v (n·L) where n·L > 0. The gaseous term k_ta c_v is added once by [`tone`].
pub fn tone_light(c_v: [f64; 3], n: DVec3, l: DVec3, i: f64, k_td: f64, k_ty: f64, k_tb: f64) -> [f64; 3] {
    let nl = n.dot(l).clamp(-1.0, 1.0);
    let w = (1.0 + nl) / 2.0;
    let warm = [k_ty, k_ty, 0.0];
    let cool = [0.0, 0.0, k_tb];
    let lit = nl.max(0.0) * i;
    [0, 1, 2].map(|k| w * warm[k] + (1.0 - w) * cool[k] + k_td * lit * c_v[k])
}

/// Tone shading over all lights: k_ta c_v + Σ (I_t + k_td I_o).
pub fn tone(c_v: [f64; 3], n: DVec3, lights: &[(DVec3, f64)], k_ta: f64, k_td: f64, k_ty: f64, k_tb: f64) -> [f64; 3] {
    let mut c = c_v.map(|x| k_ta * x);
    for &(l, i) in lights {
        let t = tone_light(c_v, n, l, i, k_td, k_ty, k_tb);
        (0..3).for_each(|k| c[k] += t[k]);
    }
    c
}

/// Boundary colour modification in HSV: S += k_bs g^k_be, V += k_bv g^k_be, clamped to [0, 1]
/// (V to [0, max(V, 1)] so lit colours above 1 are kept).
pub fn boundary_hsv(c: [f64; 3], g: f64, k_bs: f64, k_bv: f64, k_be: f64) -> [f64; 3] {
    let w = safe_pow(g.clamp(0.0, 1.0), k_be);
    if k_bs * w == 0.0 && k_bv * w == 0.0 {
        return c; // the identity, exactly
    }
    let [h, s, v] = rgb_to_hsv(c);
    // V may exceed 1 after lighting; the clamp keeps such values rather than cutting them to 1.
    hsv_to_rgb([h, (s + k_bs * w).clamp(0.0, 1.0), (v + k_bv * w).clamp(0.0, v.max(1.0))])
}

/// The halo contribution of one neighbour at offset `d = P_i − P_n` (world units) with unit
/// gradient `n_n`: (n_n · d/|d|)^k_hpe (1 − n_n·V)^k_hse / |d|², both bases clamped to [0, 1].
pub fn halo_neighbour(n_n: DVec3, d: DVec3, v: DVec3, k_hpe: f64, k_hse: f64) -> f64 {
    let r2 = d.dot(d);
    if r2 <= 0.0 {
        return 0.0; // never the sample itself (SPEC §6.3)
    }
    let r = r2.sqrt();
    let toward = (n_n.dot(d) / r).clamp(0.0, 1.0);
    let view = (1.0 - n_n.dot(v)).clamp(0.0, 1.0);
    safe_pow(toward, k_hpe) * safe_pow(view, k_hse) / r2
}

/// h_i = (Σ_n h_n) · (1 − |∇f(P_i)|) from the summed neighbour terms.
pub fn halo(sum: f64, g_i: f64) -> f64 {
    (sum * (1.0 - g_i.clamp(0.0, 1.0))).max(0.0)
}

pub fn rgb_to_hsv(c: [f64; 3]) -> [f64; 3] {
    let (mx, mn) = (c[0].max(c[1]).max(c[2]), c[0].min(c[1]).min(c[2]));
    let d = mx - mn;
    let h = if d <= 0.0 {
        0.0
    } else if mx == c[0] {
        ((c[1] - c[2]) / d).rem_euclid(6.0)
    } else if mx == c[1] {
        (c[2] - c[0]) / d + 2.0
    } else {
        (c[0] - c[1]) / d + 4.0
    } / 6.0;
    let s = if mx > 0.0 { d / mx } else { 0.0 };
    [h, s, mx]
}

pub fn hsv_to_rgb(hsv: [f64; 3]) -> [f64; 3] {
    let [h, s, v] = hsv;
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let i = h6.floor();
    let f = h6 - i;
    let (p, q, t) = (v * (1.0 - s), v * (1.0 - s * f), v * (1.0 - s * (1.0 - f)));
    match i as i64 % 6 {
        0 => [v, t, p],
        1 => [q, v, p],
        2 => [p, v, t],
        3 => [p, q, v],
        4 => [t, p, v],
        _ => [v, p, q],
    }
}
