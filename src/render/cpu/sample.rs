//! Reconstruction (trilinear, tricubic B-spline, Catmull–Rom; gradients) and classification
//! in the configured order (post-classified, Levoy's separate or Wittenbrink's opacity-weighted
//! pre-classification).

use super::blend_preclassified;
use crate::render::camera::V3;
use crate::render::params::*;
use crate::render::scene::*;
use glam::DVec3;

impl Scene {
    /// Continuous voxel coordinates of a world point.
    #[inline]
    pub(in crate::render) fn voxel_coords(&self, x: V3) -> V3 {
        DVec3::from([0, 1, 2].map(|k| (x[k] + self.half[k]) / self.voxel_world[k]))
    }

    #[inline]
    pub(in crate::render) fn at(&self, i: isize, j: isize, k: isize) -> f64 {
        // Clamped to the whole volume's edge, then into the brick this scene holds (all of it
        // but in a distributed render).
        let ([nx, ny, _], g, o) = (self.dims, self.gdims, self.offset);
        let c = |v: isize, a: usize| v.clamp(0, g[a] as isize - 1) as usize - o[a];
        self.values[c(i, 0) + nx * (c(j, 1) + ny * c(k, 2))] as f64
    }

    /// The reconstructed value at a world point.
    pub fn value(&self, x: V3) -> f64 {
        let p = self.voxel_coords(x);
        match self.params.quality.reconstruction {
            Reconstruction::Trilinear => self.trilinear(p),
            r => {
                let w = |t: f64| -> [f64; 4] {
                    match r {
                        Reconstruction::TricubicBSpline => {
                            let s = 1.0 - t;
                            [
                                s * s * s / 6.0,
                                (3.0 * t * t * t - 6.0 * t * t + 4.0) / 6.0,
                                (-3.0 * t * t * t + 3.0 * t * t + 3.0 * t + 1.0) / 6.0,
                                t * t * t / 6.0,
                            ]
                        }
                        _ => [
                            (-t * t * t + 2.0 * t * t - t) / 2.0,
                            (3.0 * t * t * t - 5.0 * t * t + 2.0) / 2.0,
                            (-3.0 * t * t * t + 4.0 * t * t + t) / 2.0,
                            (t * t * t - t * t) / 2.0,
                        ],
                    }
                };
                let b = p.map(|c| c.floor());
                let f = [0, 1, 2].map(|k| p[k] - b[k]);
                let (wx, wy, wz) = (w(f[0]), w(f[1]), w(f[2]));
                let mut v = 0.0;
                for (c, wzc) in wz.iter().enumerate() {
                    for (bj, wyb) in wy.iter().enumerate() {
                        for (a, wxa) in wx.iter().enumerate() {
                            v += wxa
                                * wyb
                                * wzc
                                * self.at(
                                    b[0] as isize + a as isize - 1,
                                    b[1] as isize + bj as isize - 1,
                                    b[2] as isize + c as isize - 1,
                                );
                        }
                    }
                }
                // Catmull–Rom overshoots: clamp to the data range before classification.
                v.clamp(self.vmin, self.vmax)
            }
        }
    }

    /// Trilinear weights and the 8 voxel indices around continuous coordinates.
    #[inline]
    pub(in crate::render) fn corners(&self, p: V3) -> [(usize, f64); 8] {
        let ([nx, ny, _], g, o) = (self.dims, self.gdims, self.offset);
        let b = [0, 1, 2].map(|k| p[k].floor());
        let f = [0, 1, 2].map(|k| p[k] - b[k]);
        let idx = |v: f64, a: usize| (v as isize).clamp(0, g[a] as isize - 1) as usize - o[a];
        std::array::from_fn(|c| {
            let (dx, dy, dz) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
            let i = idx(b[0] + dx as f64, 0) + nx * (idx(b[1] + dy as f64, 1) + ny * idx(b[2] + dz as f64, 2));
            let w = (if dx == 1 { f[0] } else { 1.0 - f[0] })
                * (if dy == 1 { f[1] } else { 1.0 - f[1] })
                * (if dz == 1 { f[2] } else { 1.0 - f[2] });
            (i, w)
        })
    }

    pub(in crate::render) fn trilinear(&self, p: V3) -> f64 {
        self.corners(p).iter().map(|&(i, w)| w * self.values[i] as f64).sum()
    }

    /// The interpolated gradient (world frame) and its normalised magnitude.
    pub(in crate::render) fn gradient(&self, x: V3) -> Option<(V3, f64)> {
        let g = self.grads.as_ref()?;
        let p = self.voxel_coords(x);
        let mut v = DVec3::ZERO;
        for (i, w) in self.corners(p) {
            let gi = g.data[i];
            (0..3).for_each(|k| v[k] += w * gi[k] as f64);
        }
        let m = v.dot(v).sqrt();
        Some((v, (m / self.gnorm).clamp(0.0, 1.0)))
    }

    pub(in crate::render) fn classify_value(&self, v: f64, g: f64) -> ([f64; 3], f64) {
        let t = &self.params.transfer;
        match t.kind {
            TransferKind::OneD => {
                let (c, a) = t.one_d.eval(v);
                (c, (a * t.one_d.gradient_factor(g)).clamp(0.0, 1.0))
            }
            TransferKind::TwoD => t.two_d.eval(v, g),
        }
    }

    pub(in crate::render) fn classify_color(&self, v: f64) -> [f64; 3] {
        self.classify_value(v, 0.0).0
    }

    /// Straight colour and reference opacity at a sample, in the configured classification order.
    pub(in crate::render) fn classify(&self, x: V3, g: f64) -> ([f64; 3], f64) {
        match self.params.optics.classification {
            Classification::PostClassified | Classification::PreIntegrated => self.classify_value(self.value(x), g),
            Classification::PreSeparate | Classification::PreOpacityWeighted => {
                let ow = self.params.optics.classification == Classification::PreOpacityWeighted;
                let corners = self.corners(self.voxel_coords(x)).map(|(i, w)| {
                    let (c, a) = self.classify_value(self.values[i] as f64, g);
                    (w, c, a)
                });
                blend_preclassified(&corners, ow)
            }
        }
    }

    pub(in crate::render) fn interpolate_field(&self, f: &[f32], x: V3) -> f64 {
        self.corners(self.voxel_coords(x))
            .iter()
            .map(|&(i, w)| w * f[i] as f64)
            .sum()
    }
}
