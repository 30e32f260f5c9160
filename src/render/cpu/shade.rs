//! One sample's look: the illustration terms that modulate opacity, Blinn–Phong or tone shading,
//! boundary and distance colour, in SPEC §6.3's order.

use super::unit_normal;
use crate::optics::{self, illustration as il, opacity_correct, Rgba};
use crate::render::camera::{facing, V3};
use crate::render::params::*;
use crate::render::scene::*;
use glam::DVec3;

impl Scene {
    /// One sample: associated colour and opacity for a step of `r` reference distances.
    pub(in crate::render) fn sample(&self, x: V3, d: V3, dv: f64, r: f64) -> Rgba {
        let grad = self.gradient(x);
        let g = grad.map(|g| g.1).unwrap_or(0.0);
        let (c, a) = self.classify(x, g);
        self.finish_sample(x, d, dv, grad, c, a, r)
    }

    /// Applies the illustration terms, shading and opacity correction.
    #[allow(clippy::too_many_arguments)]
    pub(in crate::render) fn finish_sample(
        &self,
        x: V3,
        d: V3,
        dv: f64,
        grad: Option<(V3, f64)>,
        mut c: [f64; 3],
        mut a: f64,
        r: f64,
    ) -> Rgba {
        let p = &self.params;
        let il = &p.illustration;
        let v = d * -1.0;
        let normal = unit_normal(grad);
        let g = grad.map(|g| g.1).unwrap_or(0.0);
        (c, a) = self.modulate(x, v, grad, c, a);
        // Blinn's gaseous layer replaces the sample's colour and opacity; every other shading
        // goes through the colour terms.
        if !il.tone && p.shading.model == ShadingModel::BlinnGaseous {
            if let Some(n) = normal {
                let ar = opacity_correct(a, r);
                let tau = -(1.0 - ar.min(1.0 - 1e-12)).ln();
                let (mut b, mut tr) = ([0.0; 3], 1.0);
                for &(l, i, lc) in &self.lights {
                    let phase = 4.0 * std::f64::consts::PI * p.optics.phase.p((l * -1.0).dot(v));
                    let (bb, t) = optics::blinn_layer(p.optics.albedo, phase, n.dot(v), n.dot(l), tau);
                    (0..3).for_each(|k| b[k] += bb * i * lc[k] * c[k]);
                    tr = t;
                }
                return Rgba {
                    c: b,
                    a: (1.0 - tr).clamp(0.0, 1.0),
                };
            }
        }
        c = self.color_terms(c, normal, v, g, dv);
        let ac = if p.optics.opacity_correction {
            opacity_correct(a, r)
        } else {
            a.min(1.0) * f64::from(r > 0.0)
        };
        Rgba {
            c: c.map(|q| q.max(0.0) * ac),
            a: ac,
        }
    }

    /// The opacity-modulating illustration terms (boundary enhancement, silhouettes, oriented
    /// fading) and the halo, on a reference-distance opacity `a` and straight colour `c`.
    pub(in crate::render) fn modulate(
        &self,
        x: V3,
        v: V3,
        grad: Option<(V3, f64)>,
        mut c: [f64; 3],
        mut a: f64,
    ) -> ([f64; 3], f64) {
        let il = &self.params.illustration;
        let normal = unit_normal(grad);
        let g = grad.map(|g| g.1).unwrap_or(0.0);
        if il.boundary {
            a *= il::boundary_factor(il.k_gc, il.k_gs, il.k_ge, g);
        }
        if il.silhouette {
            a *= match normal {
                Some(n) => il::silhouette_factor(il.k_sc, il.k_ss, il.k_se, n.dot(v)),
                None => il.k_sc,
            };
        }
        if il.oriented_fading {
            if let Some(n) = normal {
                a *= il::oriented_fading(il.k_oe, n.dot(v));
            }
        }
        a = if a.is_finite() { a.clamp(0.0, 1.0) } else { 1.0 };
        if let Some(h) = &self.halo {
            let hv = self.interpolate_field(h, x);
            let oh = (hv * il.halo_strength).clamp(0.0, 1.0);
            if oh > 0.0 {
                c = [0, 1, 2].map(|k| (1.0 - oh) * c[k] + oh * il.halo_color[k]);
                a = a + oh * (1.0 - a);
            }
        }
        (c, a)
    }

    /// Whether any term changes a sample's opacity after classification.
    pub(in crate::render) fn modulates(&self) -> bool {
        let il = &self.params.illustration;
        il.boundary || il.silhouette || il.oriented_fading || self.halo.is_some()
    }

    pub(in crate::render) fn blinn_phong(&self, c: [f64; 3], n: V3, v: V3) -> [f64; 3] {
        let s = &self.params.shading;
        let n = facing(n, v);
        let mut out = c.map(|q| q * s.ambient);
        for &(l, i, lc) in &self.lights {
            let nl = n.dot(l).max(0.0);
            let h = (l + v).normalize_or(DVec3::Z);
            let spec = if nl > 0.0 {
                optics::safe_pow(n.dot(h).max(0.0), s.specular_power)
            } else {
                0.0
            };
            (0..3).for_each(|k| out[k] += i * lc[k] * (s.diffuse * nl * c[k] + s.specular * spec));
        }
        out
    }

    /// The colour terms of a sample (straight colour): tone shading or Blinn–Phong where there is
    /// a normal, then boundary colour and distance blending.
    pub(in crate::render) fn color_terms(
        &self,
        mut c: [f64; 3],
        normal: Option<V3>,
        v: V3,
        g: f64,
        dv: f64,
    ) -> [f64; 3] {
        let p = &self.params;
        let il = &p.illustration;
        if let Some(n) = normal {
            if il.tone {
                let n = facing(n, v);
                c = il::tone(c, n, &self.light_dirs, il.k_ta, il.k_td, il.k_ty, il.k_tb);
            } else if p.shading.model == ShadingModel::BlinnPhong {
                c = self.blinn_phong(c, n, v);
            }
        }
        if il.boundary_color {
            c = il::boundary_hsv(c, g, il.k_bs, il.k_bv, il.k_be);
        }
        if il.distance_color {
            c = il::distance_blend(c, il.c_b, il.k_ds, il.k_de, dv);
        }
        c
    }
}
