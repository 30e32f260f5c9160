//! Scattering: single scattering with and without shadow rays, and multiple scattering by
//! progressive Monte Carlo path tracing (delta tracking, ratio-tracked shadow rays).

use crate::optics::{opacity_correct, Rgba};
use crate::render::camera::{intersect_box, V3};
use crate::render::params::*;
use crate::render::rng::Pcg;
use crate::render::scene::*;
use glam::DVec3;

impl Scene {
    /// Single scattering of the lights toward the eye (SPEC §3): albedo · phase · transmittance to
    /// the light, plus ambient; the sample's associated colour is the scattering colour.
    pub(in crate::render) fn scatter(&self, x: V3, d: V3, s: Rgba) -> Rgba {
        let p = &self.params;
        let v = d * -1.0;
        let mut c = s.c.map(|q| q * p.shading.ambient);
        for &(l, i, lc) in &self.lights {
            let phase = 4.0 * std::f64::consts::PI * p.optics.phase.p((l * -1.0).dot(v));
            let t = if p.optics.model == OpticalModel::SingleScatteringShadows {
                self.transmittance_to_light(x, l)
            } else {
                1.0
            };
            (0..3).for_each(|k| c[k] += p.optics.albedo * phase * t * i * lc[k] * s.c[k]);
        }
        Rgba { c, a: s.a }
    }

    /// Transmittance from `x` toward direction `l` out of the box (the shadow ray).
    pub(in crate::render) fn transmittance_to_light(&self, x: V3, l: V3) -> f64 {
        let Some((_, t1)) = intersect_box(x, l, self.half) else {
            return 1.0;
        };
        let step = self.ds * 2.0;
        let r = step / self.opacity_unit_distance();
        let mut t = 1.0;
        let mut s = step;
        while s < t1 && t > 1e-6 {
            let y = x + (l * s);
            if self.kept(y) {
                let (_, a) = self.classify_value(self.value(y), self.gradient(y).map(|g| g.1).unwrap_or(0.0));
                t *= 1.0 - opacity_correct(a, r);
            }
            s += step;
        }
        t
    }

    /// Progressive Monte Carlo path tracing with delta tracking (Woodcock): extinction from the
    /// transfer function's opacity, scattering colour = the classified colour × albedo, next-event
    /// estimation toward each light, the background as environment light.
    #[allow(clippy::too_many_arguments)]
    pub(in crate::render) fn path_traced(
        &self,
        px: usize,
        py: usize,
        w: usize,
        o: V3,
        d: V3,
        t0: f64,
        t1: f64,
    ) -> [f64; 4] {
        let p = &self.params;
        let spp = p.optics.samples_per_pixel.clamp(1, MAX_SAMPLES_PER_PIXEL);
        let ds0 = self.opacity_unit_distance();
        let tau_max = self.path_majorant();
        let bg = p.background;
        let mut sum = [0.0; 3];
        let mut coverage = 0.0;
        for s in 0..spp {
            let mut rng = Pcg::new((py * w + px) as u64, s as u64);
            let (mut x, mut dir) = ((o + (d * t0)), d);
            let mut tmax = t1 - t0;
            let mut thr = [1.0; 3];
            let mut radiance = [0.0; 3];
            let mut escaped_direct = true;
            for bounce in 0..=p.optics.max_bounces {
                // Free flight to the next real collision.
                let mut t = 0.0;
                let mut hit = None;
                if tau_max > 0.0 {
                    for _ in 0..MAX_NULL_COLLISIONS {
                        t -= (1.0 - rng.uniform()).ln() / tau_max;
                        if t >= tmax {
                            break;
                        }
                        let y = x + (dir * t);
                        // Cut away by the crop box or a clip plane: empty.
                        if !self.kept(y) {
                            continue;
                        }
                        let (c, a) = self.classify_value(self.value(y), 0.0);
                        let tau = -(1.0 - a.min(1.0 - 1e-9)).ln() / ds0;
                        if rng.uniform() < tau / tau_max {
                            hit = Some((y, c));
                            break;
                        }
                    }
                }
                let Some((y, c)) = hit else {
                    // Escaped: the background lights the path.
                    (0..3).for_each(|k| radiance[k] += thr[k] * bg[k]);
                    break;
                };
                escaped_direct = false;
                (0..3).for_each(|k| thr[k] *= p.optics.albedo * c[k]);
                // Next-event estimation.
                for &(l, i, lc) in &self.lights {
                    // Light travels along −l, then back along −dir toward the eye: cos θ = l·dir.
                    let ph = p.optics.phase.p(l.dot(dir));
                    let tr = self.ratio_tracking(y, l, tau_max, ds0, &mut rng);
                    (0..3).for_each(|k| radiance[k] += thr[k] * ph * 4.0 * std::f64::consts::PI * tr * i * lc[k]);
                }
                if bounce == p.optics.max_bounces {
                    break;
                }
                // Scatter: a new direction from the phase function around the current one.
                let cos = p.optics.phase.sample_cos(rng.uniform());
                let phi = 2.0 * std::f64::consts::PI * rng.uniform();
                dir = rotate_about(dir, cos, phi);
                x = y;
                let Some((_, e)) = intersect_box(x, dir, self.half) else {
                    break;
                };
                tmax = e;
                // Russian roulette after a few bounces.
                let m = thr[0].max(thr[1]).max(thr[2]);
                if bounce >= 3 {
                    if rng.uniform() > m {
                        break;
                    }
                    thr = thr.map(|q| q / m.max(1e-12));
                }
            }
            if escaped_direct {
                // The camera ray crossed the volume without interacting: background, not coverage.
                (0..3).for_each(|k| sum[k] += if p.transparent_background { 0.0 } else { bg[k] });
            } else {
                coverage += 1.0;
                (0..3).for_each(|k| sum[k] += radiance[k]);
            }
        }
        let n = spp as f64;
        let c = sum.map(|q| if q.is_finite() { q / n } else { 0.0 });
        if p.transparent_background {
            [c[0], c[1], c[2], coverage / n]
        } else {
            [c[0], c[1], c[2], 1.0]
        }
    }

    /// Transmittance toward a light by ratio tracking (unbiased, never zero-variance-free).
    pub(in crate::render) fn ratio_tracking(&self, x: V3, l: V3, tau_max: f64, ds0: f64, rng: &mut Pcg) -> f64 {
        let Some((_, t1)) = intersect_box(x, l, self.half) else {
            return 1.0;
        };
        if tau_max <= 0.0 {
            return 1.0;
        }
        let (mut t, mut tr) = (0.0, 1.0);
        for _ in 0..MAX_NULL_COLLISIONS {
            t -= (1.0 - rng.uniform()).ln() / tau_max;
            if t >= t1 || tr < 1e-6 {
                return tr;
            }
            let y = x + (l * t);
            if !self.kept(y) {
                continue;
            }
            let (_, a) = self.classify_value(self.value(y), 0.0);
            let tau = -(1.0 - a.min(1.0 - 1e-9)).ln() / ds0;
            tr *= 1.0 - tau / tau_max;
        }
        // Still inside after the cap: the light is, for this estimate, blocked.
        0.0
    }
}

/// A direction at angle acos(cos) from `d`, azimuth `phi`.
pub(in crate::render) fn rotate_about(d: V3, cos: f64, phi: f64) -> V3 {
    let sin = (1.0 - cos * cos).max(0.0).sqrt();
    let a = if d[0].abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let u = d.cross(a).normalize_or(DVec3::Z);
    let v = d.cross(u);
    (((d * cos) + (u * (sin * phi.cos()))) + (v * (sin * phi.sin()))).normalize_or(DVec3::Z)
}
