//! Pre-integrated segments: the transfer function integrated exactly between its knots over a
//! segment's front and back values (SPEC §5).

use super::unit_normal;
use crate::optics::{opacity_correct, FrontToBack, Rgba};
use crate::render::camera::V3;
use crate::render::scene::*;

impl Scene {
    /// A pre-integrated segment from value `vf` (front) to `vb` (back), `r` reference distances
    /// long: split at the transfer function's knots, each piece integrated by 8 midpoint
    /// sub-steps of its own (exact for piecewise-constant extinction).
    pub(in crate::render) fn preintegrated_segment(&self, vf: f64, vb: f64, r: f64, x: V3, d: V3, dv: f64) -> Rgba {
        let grad = self.gradient(x);
        let g = grad.map(|g| g.1).unwrap_or(0.0);
        let mut knots: Vec<f64> = vec![0.0, 1.0];
        if (vb - vf).abs() > 0.0 {
            let tf = &self.params.transfer.one_d;
            for k in tf
                .opacity
                .iter()
                .map(|p| p.value)
                .chain(tf.color.iter().map(|p| p.value))
            {
                let w = (k - vf) / (vb - vf);
                if w > 0.0 && w < 1.0 {
                    knots.push(w);
                }
            }
        }
        knots.sort_by(|a, b| a.total_cmp(b));
        let mut acc = FrontToBack::default();
        const SUB: usize = 8;
        for win in knots.windows(2) {
            let (w0, w1) = (win[0], win[1]);
            for j in 0..SUB {
                let wm = w0 + (w1 - w0) * (j as f64 + 0.5) / SUB as f64;
                let (c, a) = self.classify_value(vf + (vb - vf) * wm, g);
                let ac = opacity_correct(a, r * (w1 - w0) / SUB as f64);
                acc.add(Rgba {
                    c: c.map(|q| q * ac),
                    a: ac,
                });
            }
        }
        let seg = acc.result();
        let mut a = seg.a;
        let modulates = self.modulates() && r > 0.0;
        if a <= 0.0 && !modulates {
            return Rgba::default();
        }
        // Straight colour; where the segment is transparent (a halo may still darken it), the
        // transfer function's colour at its middle.
        let mut c = if a > 0.0 {
            seg.c.map(|q| q / a)
        } else {
            self.classify_value(0.5 * (vf + vb), g).0
        };
        if modulates {
            // The opacity-modulating terms act on reference-distance opacity, as for a sample:
            // the segment's equivalent reference opacity 1 − (1 − α)^(1/r), modulated, then
            // corrected back to the segment's length. As ds → 0 this is the per-sample path.
            let a_ref = if a >= 1.0 - 1e-12 {
                1.0
            } else {
                1.0 - (1.0 - a).powf(1.0 / r)
            };
            let (cm, am) = self.modulate(x, d * -1.0, grad, c, a_ref);
            c = cm;
            a = opacity_correct(am, r);
            if a <= 0.0 {
                return Rgba::default();
            }
        }
        // Shading and colour terms act on the segment's straight colour.
        let s = self.color_terms(c, unit_normal(grad), d * -1.0, grad.map(|g| g.1).unwrap_or(0.0), dv);
        Rgba { c: s.map(|q| q * a), a }
    }
}
