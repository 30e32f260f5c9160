//! The CPU reference renderer: [`RenderParams`] to an RGBA image in f64, in parallel and
//! deterministically (jitter and Monte Carlo draw from a per-pixel hash, never from a shared RNG).
//! It is the ground truth for the GPU renderers and for accuracy figures.
//!
//! Per sample (SPEC §6.3 order): reconstruct the value; classify (post, or at the 8 voxels for the
//! pre-classified orders); modulate the reference opacity by the enabled illustration terms and
//! clamp to 1; add halos; shade the straight colour (Blinn–Phong or tone), modify boundary colour,
//! blend by distance; correct the opacity for the step; composite associated colour.
//!
//! Files: `sample` (reconstruction and classification), `shade` (a sample's illustration terms and
//! shading), `preint` (pre-integrated segments), `scatter` (single and multiple scattering); this
//! file marches the rays and composites.

mod preint;
mod sample;
mod scatter;
mod shade;

use crate::optics::{self, FrontToBack, Rgba};
use crate::render::camera::{intersect_box, V3};
use crate::render::image::Image;
use crate::render::params::*;
use crate::render::rng::hash01;
use crate::render::scene::*;
use crate::volume::Volume;
use glam::DVec3;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

impl Scene {
    /// Renders the image.
    pub fn render(&self, width: usize, height: usize) -> Image {
        self.render_unless(width, height, &AtomicBool::new(false))
            .expect("never cancelled")
    }

    /// As [`Scene::render`], but gives up (None) once `cancel` is set: every pixel looks at it
    /// before it starts, so a cancelled render ends within a pixel's time on each core (the
    /// studio's accuracy estimate, whose view has changed).
    pub fn render_unless(&self, width: usize, height: usize, cancel: &AtomicBool) -> Option<Image> {
        let pixels: Vec<[f64; 4]> = (0..width * height)
            .into_par_iter()
            .map(|i| {
                if cancel.load(Ordering::Relaxed) {
                    return [0.0; 4];
                }
                let (px, py) = (i % width, i / width);
                self.pixel(px, py, width, height)
            })
            .collect();
        (!cancel.load(Ordering::Relaxed)).then_some(Image { width, height, pixels })
    }

    pub(in crate::render) fn pixel(&self, px: usize, py: usize, w: usize, h: usize) -> [f64; 4] {
        if self.params.optics.model == OpticalModel::MultipleScattering {
            let (o, d) = self.view.ray(px as f64, py as f64, w, h);
            return match intersect_box(o, d, self.half).and_then(|(b0, b1)| self.clipped(o, d, b0, b1)) {
                Some((t0, t1)) => self.path_traced(px, py, w, o, d, t0, t1),
                None => self.out([0.0; 3], 0.0),
            };
        }
        self.finish(self.partial(px, py, w, h))
    }

    /// A pixel's colour and opacity over the background (or without it, transparent).
    fn out(&self, c: [f64; 3], a: f64) -> [f64; 4] {
        let p = &self.params;
        let bg = p.background;
        let a = if a.is_finite() { a.clamp(0.0, 1.0) } else { 0.0 };
        let c = c.map(|x| if x.is_finite() { x.max(0.0) } else { 0.0 });
        if p.transparent_background {
            [c[0], c[1], c[2], a]
        } else {
            [
                c[0] + (1.0 - a) * bg[0],
                c[1] + (1.0 - a) * bg[1],
                c[2] + (1.0 - a) * bg[2],
                1.0,
            ]
        }
    }

    /// A pixel as it is composited, before [`Scene::finish`]: what the samples of one stretch of
    /// its ray give, so that stretches in front-to-back order combine by [`partial_op`] into
    /// the whole ray's (a distributed render composites its bricks' images so):
    /// - the optical integral's models: associated colour and opacity (1 − T), combined by
    ///   `over`; emission only has opacity 0, so its stretches add;
    /// - MIP and MinIP: (the largest or smallest visible value, the count of visible samples),
    ///   combined by max or min and a sum;
    /// - the average: (sum, count), added;
    /// - the isosurface: the first crossing's shaded colour with opacity 1, or nothing, `over`.
    ///
    /// Where the scene renders a brick, only the samples the brick owns are taken (each sample
    /// is owned by exactly one brick; an isosurface crossing by the brick of the sample after it),
    /// at the positions the whole ray takes them. Multiple scattering has no partial form.
    pub fn partial(&self, px: usize, py: usize, w: usize, h: usize) -> [f64; 4] {
        let p = &self.params;
        let empty = partial_empty(p.optics.model);
        let (o, d) = self.view.ray(px as f64, py as f64, w, h);
        let Some((b0, b1)) = intersect_box(o, d, self.half) else {
            return empty;
        };
        // The stretch the crop box and clip planes keep: samples and segments lie in it, exactly
        // up to its ends; the distance colour's d_v stays the fraction of the whole box.
        let Some((t0, t1)) = self.clipped(o, d, b0, b1) else {
            return empty;
        };
        if !self.may_own(o, d, t0, t1) {
            return empty;
        }
        let jitter = if p.quality.jitter {
            hash01(px as u64, py as u64, 0)
        } else {
            0.0
        };
        let len = t1 - t0;
        let n = (((len / self.ds) - jitter).floor().max(0.0) as usize + 1).min(MAX_SAMPLES_PER_RAY);
        // Sample i at t0 + (i + jitter)·ds, for the projections and the isosurface search; the
        // optical integral's segments are below.
        let sample_t = |i: usize| t0 + (i as f64 + jitter) * self.ds;
        match p.optics.model {
            OpticalModel::Mip | OpticalModel::Minip | OpticalModel::Average => {
                // Over the samples the transfer function makes visible (opacity > 0), so that air
                // around an object does not decide a minimum or dilute an average.
                let [mut acc, mut count, _, _] = empty;
                for i in 0..n {
                    let x = o + (d * sample_t(i));
                    if !self.owns(x) {
                        continue;
                    }
                    let v = self.value(x);
                    if self.classify_value(v, 0.0).1 <= 0.0 {
                        continue;
                    }
                    count += 1.0;
                    acc = match p.optics.model {
                        OpticalModel::Mip => acc.max(v),
                        OpticalModel::Minip => acc.min(v),
                        _ => acc + v,
                    };
                }
                [acc, count, 0.0, 0.0]
            }
            OpticalModel::Isosurface => match self.isosurface(o, d, n, &sample_t) {
                Some(c) => [c[0], c[1], c[2], 1.0],
                None => empty,
            },
            _ => {
                let r_unit = 1.0 / self.opacity_unit_distance();
                let mut samples: Vec<Rgba> = Vec::new();
                let mut ftb = FrontToBack::default();
                let btf = p.optics.compositing == Compositing::BackToFront;
                let mut emission = [0.0; 3];
                let mut prev_value = None;
                // Segment k starts at t0 + (k + off)·ds and reaches the next one's start or the
                // exit. Jittered, off = jitter − 1, and segment 0 is the part of the ray before
                // the first jittered start, from t0 with its true length (SPEC §11.3: without it
                // the ray lost jitter·ds of its depth, half a step on average); unjittered, off = 0.
                let (off, segments) = if p.quality.jitter {
                    (jitter - 1.0, n + 1)
                } else {
                    (0.0, n)
                };
                let segment = |k: usize| {
                    let a = t0 + (k as f64 + off) * self.ds;
                    if a < t0 {
                        (t0, ((a + self.ds).min(t1) - t0).clamp(0.0, self.ds))
                    } else {
                        (a, (t1 - a).clamp(0.0, self.ds))
                    }
                };
                for i in 0..segments {
                    let (t, seg) = segment(i);
                    // The optical integral by the midpoint rule (SPEC §4.1, second order in the
                    // step; a sample at the segment's start is first order): a segment's sample,
                    // shading and scattering are at its middle. Pre-integration reads the values
                    // at both ends.
                    let tm = t + sample_fraction(p.quality.jitter, i, t + seg >= t1) * seg;
                    let x = o + (d * tm);
                    if !self.owns(x) {
                        prev_value = None;
                        continue;
                    }
                    let dv = ((tm - b0) / (b1 - b0).max(1e-300)).clamp(0.0, 1.0);
                    let s = if p.optics.classification == Classification::PreIntegrated {
                        let vf = prev_value.unwrap_or_else(|| self.value(o + (d * t)));
                        let xb = o + (d * (t + seg));
                        let vb = self.value(xb);
                        prev_value = Some(vb);
                        self.preintegrated_segment(vf, vb, seg * r_unit, x, d, dv)
                    } else {
                        self.sample(x, d, dv, seg * r_unit)
                    };
                    match p.optics.model {
                        OpticalModel::EmissionOnly => {
                            // C·τ·ds, the source integrated over the segment (Max's g = Cτ).
                            let w = optics::depth_per_opacity(s.a);
                            (0..3).for_each(|k| emission[k] += s.c[k] * w)
                        }
                        OpticalModel::AbsorptionOnly => ftb.add(Rgba { c: [0.0; 3], a: s.a }),
                        OpticalModel::SingleScattering | OpticalModel::SingleScatteringShadows => {
                            let sc = self.scatter(x, d, s);
                            if btf {
                                samples.push(sc)
                            } else {
                                ftb.add(sc)
                            }
                        }
                        _ => {
                            if btf {
                                samples.push(s)
                            } else {
                                ftb.add(s)
                            }
                        }
                    }
                    if !btf && p.quality.early_termination > 0.0 && ftb.t <= p.quality.early_termination {
                        break;
                    }
                }
                match p.optics.model {
                    OpticalModel::EmissionOnly => [emission[0], emission[1], emission[2], 0.0],
                    _ => {
                        let r = if btf {
                            optics::composite_back_to_front(&samples)
                        } else {
                            ftb.result()
                        };
                        [r.c[0], r.c[1], r.c[2], r.a]
                    }
                }
            }
        }
    }

    /// The pixel a [`Scene::partial`] of the whole ray stands for: classified, over the
    /// background.
    pub fn finish(&self, q: [f64; 4]) -> [f64; 4] {
        let p = &self.params;
        match p.optics.model {
            OpticalModel::Mip | OpticalModel::Minip | OpticalModel::Average => {
                if q[1] <= 0.0 {
                    return self.out([0.0; 3], 0.0);
                }
                let v = if p.optics.model == OpticalModel::Average {
                    q[0] / q[1]
                } else {
                    q[0]
                };
                self.out(self.classify_color(v), 1.0)
            }
            OpticalModel::EmissionOnly => self.out([q[0], q[1], q[2]], 0.0),
            OpticalModel::AbsorptionOnly => {
                // I = I0 · T: the background seen through the medium.
                let t = 1.0 - q[3];
                let bg = p.background;
                if p.transparent_background {
                    [0.0, 0.0, 0.0, q[3]]
                } else {
                    [bg[0] * t, bg[1] * t, bg[2] * t, 1.0]
                }
            }
            _ => self.out([q[0], q[1], q[2]], q[3]),
        }
    }

    /// The first crossing of the isovalue along the ray, shaded.
    pub(in crate::render) fn isosurface(
        &self,
        o: V3,
        d: V3,
        n: usize,
        sample_t: &dyn Fn(usize) -> f64,
    ) -> Option<[f64; 3]> {
        let iso = self.params.optics.isovalue;
        let mut prev: Option<(f64, f64)> = None;
        for i in 0..n {
            let t = sample_t(i);
            // A brick looks for the crossings that end at the samples it owns, and reads the
            // sample before each from its halo.
            let owned = self.owns(o + (d * t));
            let next_owned = i + 1 < n && self.owns(o + (d * sample_t(i + 1)));
            if !(owned || next_owned) {
                prev = None;
                continue;
            }
            let v = self.value(o + (d * t));
            if let Some((tp, vp)) = prev.filter(|_| owned) {
                if (vp - iso) * (v - iso) <= 0.0 && vp != v {
                    // Refine by bisection.
                    let (mut a, mut b, mut va) = (tp, t, vp);
                    for _ in 0..24 {
                        let m = 0.5 * (a + b);
                        let vm = self.value(o + (d * m));
                        if (va - iso) * (vm - iso) <= 0.0 {
                            b = m;
                        } else {
                            a = m;
                            va = vm;
                        }
                    }
                    let x = o + (d * (0.5 * (a + b)));
                    let c = self.classify_color(iso);
                    let v = d * -1.0;
                    return Some(match self.gradient(x) {
                        // The isosurface is always lit (Blinn–Phong with the preset's coefficients).
                        Some((gv, _)) if gv.dot(gv) > 0.0 => self.blinn_phong(c, gv.normalize_or(DVec3::Z), v),
                        _ => c,
                    });
                }
            }
            prev = Some((t, v));
        }
        None
    }
}

/// The partial pixel of a ray that takes no sample (see [`Scene::partial`]).
pub fn partial_empty(model: OpticalModel) -> [f64; 4] {
    match model {
        OpticalModel::Mip => [f64::NEG_INFINITY, 0.0, 0.0, 0.0],
        OpticalModel::Minip => [f64::INFINITY, 0.0, 0.0, 0.0],
        _ => [0.0; 4],
    }
}

/// How two partial pixels of one ray combine, `front` nearer the eye (see [`Scene::partial`]).
#[inline]
pub fn partial_op(model: OpticalModel, front: [f64; 4], back: [f64; 4]) -> [f64; 4] {
    match model {
        OpticalModel::Mip => [front[0].max(back[0]), front[1] + back[1], 0.0, 0.0],
        OpticalModel::Minip => [front[0].min(back[0]), front[1] + back[1], 0.0, 0.0],
        OpticalModel::Average => [front[0] + back[0], front[1] + back[1], 0.0, 0.0],
        _ => {
            let t = 1.0 - front[3];
            [
                front[0] + t * back[0],
                front[1] + t * back[1],
                front[2] + t * back[2],
                front[3] + t * back[3],
            ]
        }
    }
}

/// Where in its segment (a fraction of its length from its start) segment `k` is sampled: the
/// middle (the midpoint rule, second order), except for a jittered ray's two partial segments.
/// Their lengths are uniform over the jitter, and the full segments' middles cover the ray but
/// half a step at either end; sampled 3/8 of their length in from the ray's entry and exit they
/// cover that half step in expectation for any linear extinction (E[jh(j)] = 1/8 for a first
/// segment j·ds long sampled h·ds in), so that the mean optical depth over the offsets is the
/// integral (SPEC §11.4; at their middles the mean was as far off as an unjittered ray's,
/// −4.9e-3 of 7/3 at step 4). A constant medium stays exact per ray, wherever the sample.
#[inline]
pub(in crate::render) fn sample_fraction(jitter: bool, k: usize, last: bool) -> f64 {
    match (jitter, k, last) {
        (true, 0, _) => 0.375,
        (true, _, true) => 0.625,
        _ => 0.5,
    }
}

/// A unit normal only where the gradient is meaningful (SPEC §6.3: orientation terms are skipped
/// where |∇f| vanishes).
pub(in crate::render) fn unit_normal(grad: Option<(V3, f64)>) -> Option<V3> {
    grad.and_then(|(gv, gm)| {
        let m = gv.dot(gv).sqrt();
        (gm > 1e-6 && m > 0.0).then(|| gv * (1.0 / m))
    })
}

/// Interpolates voxel classifications `(weight, straight colour, opacity)` at a sample: Levoy's
/// separate interpolation of C and α, or Wittenbrink's opacity-weighted interpolation of α and αC.
/// Returns the straight colour (αC/α where α > 0; unused where α = 0) and α.
pub fn blend_preclassified(corners: &[(f64, [f64; 3], f64)], opacity_weighted: bool) -> ([f64; 3], f64) {
    let (mut c, mut a) = ([0.0; 3], 0.0);
    for &(w, ci, ai) in corners {
        a += w * ai;
        let k = if opacity_weighted { w * ai } else { w };
        (0..3).for_each(|q| c[q] += k * ci[q]);
    }
    if opacity_weighted {
        c = if a > 1e-12 { c.map(|q| q / a) } else { [0.0; 3] };
    }
    (c, a.clamp(0.0, 1.0))
}

/// Renders `params` on timestep `t` of `vol` at `width × height` (the volume should already be
/// reoriented to RAS).
pub fn render(vol: &Volume, t: usize, params: &RenderParams, width: usize, height: usize) -> Image {
    Scene::new(vol, t, params, width, height).render(width, height)
}
