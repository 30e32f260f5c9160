//! The CPU reference renderer: [`RenderParams`] to an RGBA image in f64, in parallel and
//! deterministically (jitter and Monte Carlo draw from a per-pixel hash, never from a shared RNG).
//! It is the ground truth for the GPU renderers and for accuracy figures.
//!
//! Per sample (SPEC §6.3 order): reconstruct the value; classify (post, or at the 8 voxels for the
//! pre-classified orders); modulate the reference opacity by the enabled illustration terms and
//! clamp to 1; add halos; shade the straight colour (Blinn–Phong or tone), modify boundary colour,
//! blend by distance; correct the opacity for the step; composite associated colour.

use super::camera::{add, dot, facing, intersect_box, normalize, scale, View, V3};
use super::image::Image;
use super::params::*;
use crate::optics::{self, illustration as il, opacity_correct, FrontToBack, Rgba};
use crate::volume::gradient::{self, Gradients};
use crate::volume::Volume;
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, Ordering};

/// The most samples one ray takes (a guard against absurd step settings; validation keeps
/// normal presets far below it).
pub const MAX_SAMPLES_PER_RAY: usize = 200_000;

/// What a render needs from the volume, prepared once.
pub struct Scene {
    pub params: RenderParams,
    /// Unique per prepared scene (never reused), so GPU uploads can be cached by it.
    id: u64,
    dims: [usize; 3],
    /// Data-unit values of the timestep; NaN/Inf voxels replaced by the lowest finite value.
    values: Vec<f32>,
    /// The samples' stored width where it is 8 or 16 bits (so a GPU may keep them so).
    stored: Option<StoredWidth>,
    vmin: f64,
    vmax: f64,
    grads: Option<Gradients>,
    /// |∇f| normaliser (data units per world unit of the normalised frame).
    gnorm: f64,
    /// Per-voxel halo field, view dependent, when halos are on.
    halo: Option<Vec<f32>>,
    /// Half extents of the box in the world frame.
    half: V3,
    /// World units per voxel along each axis.
    voxel_world: V3,
    /// Ray step in world units.
    ds: f64,
    view: View,
    lights: Vec<(V3, f64, V3)>,
    /// (direction, intensity) of each light, as the tone-shading terms take them.
    light_dirs: Vec<(V3, f64)>,
}

/// A scene identity never used before, for the GPU's upload cache.
fn next_id() -> u64 {
    static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// World units per physical unit: the volume's longest extent becomes 2 (the box [−1, 1]).
fn world_scale(vol: &Volume) -> f64 {
    let max_extent = vol.extent().iter().cloned().fold(0.0, f64::max);
    if max_extent > 0.0 {
        2.0 / max_extent
    } else {
        1.0
    }
}

/// How integer samples of 8 or 16 bits were stored: data = (code − bias)·scale + offset, with
/// code the unsigned sample (bias 2^(bits−1) for a signed type).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StoredWidth {
    pub bits: u32,
    pub signed: bool,
    pub scale: f64,
    pub offset: f64,
}

impl StoredWidth {
    /// The largest code.
    pub fn max_code(&self) -> f64 {
        ((1u64 << self.bits) - 1) as f64
    }

    /// The bias of a signed type.
    pub fn bias(&self) -> f64 {
        if self.signed {
            (1u64 << (self.bits - 1)) as f64
        } else {
            0.0
        }
    }

    /// The unsigned code of a data-unit value of such a volume (exact: the value came from
    /// one, and f32 holds 24 bits).
    pub fn code(&self, v: f32) -> u32 {
        (((v as f64 - self.offset) / self.scale).round() + self.bias()).clamp(0.0, self.max_code()) as u32
    }

    /// (a, b) with data = a·texel + b for a normalised texel code / max_code.
    pub fn texel_map(&self) -> (f64, f64) {
        (self.max_code() * self.scale, self.offset - self.bias() * self.scale)
    }
}

impl Scene {
    /// Prepares timestep `t` of `vol` for an image of `width × height`. Gradients and halo
    /// fields are computed only when an enabled term needs them.
    pub fn new(vol: &Volume, t: usize, params: &RenderParams, width: usize, height: usize) -> Scene {
        let n = vol.voxel_count();
        let t = t.min(vol.timesteps.saturating_sub(1));
        let lo = if vol.stats.min.is_finite() { vol.stats.min } else { 0.0 };
        let values: Vec<f32> = (0..n)
            .into_par_iter()
            .map(|i| {
                let x = vol.to_data_units(vol.data.get_f64(t * n + i));
                if x.is_finite() {
                    x as f32
                } else {
                    lo as f32
                }
            })
            .collect();
        let stored = {
            use crate::volume::VoxelData::*;
            let (bits, signed) = match &vol.data {
                U8(_) => (8, false),
                I8(_) => (8, true),
                U16(_) => (16, false),
                I16(_) => (16, true),
                _ => (0, false),
            };
            (bits > 0 && vol.value_scale != 0.0 && vol.value_scale.is_finite() && vol.value_offset.is_finite())
                .then_some(StoredWidth {
                    bits,
                    signed,
                    scale: vol.value_scale,
                    offset: vol.value_offset,
                })
        };
        let world_scale = world_scale(vol);
        let half = vol.extent().map(|e| 0.5 * e * world_scale);
        let mut s = Scene {
            params: params.clone(),
            id: next_id(),
            dims: vol.dims,
            values,
            stored,
            vmin: vol.stats.min,
            vmax: vol.stats.max,
            grads: None,
            gnorm: 1.0,
            halo: None,
            half,
            voxel_world: vol.spacing.map(|s| s * world_scale),
            ds: 0.0,
            view: View::new(&params.camera, width, height),
            lights: Vec::new(),
            light_dirs: Vec::new(),
        };
        // Everything that depends on the parameters (gradients only when an enabled term needs
        // them, the halo field only when halos are on).
        s.set_params(vol, t, params, width, height);
        s
    }

    /// Takes new parameters for the same timestep of the same volume `vol` (the one this scene
    /// was prepared from) without preparing it again: the values stay, the gradients stay unless
    /// their estimator changed or they were not computed, and what depends on the parameters
    /// (step, normaliser, view, lights, halo field) is redone. The scene keeps its identity, so
    /// the GPU keeps its textures, unless the gradients were recomputed. The result equals
    /// `Scene::new(vol, t, params, width, height)`.
    pub fn set_params(&mut self, vol: &Volume, t: usize, params: &RenderParams, width: usize, height: usize) {
        let t = t.min(vol.timesteps.saturating_sub(1));
        let regrad = params.needs_gradients()
            && (self.grads.is_none() || params.quality.gradient != self.params.quality.gradient);
        if regrad {
            // Gradients of the (reoriented) volume in data units per physical unit, rescaled to
            // the normalised world frame.
            let mut g = gradient::compute(vol, t, params.quality.gradient);
            let inv = 1.0 / world_scale(vol) as f32;
            g.data.iter_mut().for_each(|v| *v = v.map(|c| c * inv));
            g.max_magnitude *= inv;
            self.grads = Some(g);
            self.id = next_id();
        } else if !params.needs_gradients() {
            self.grads = None;
        }
        self.gnorm = params
            .illustration
            .gradient_normaliser
            .filter(|g| g.is_finite() && *g > 0.0)
            .or_else(|| self.grads.as_ref().map(|g| g.max_magnitude as f64))
            .filter(|g| *g > 0.0)
            .unwrap_or(1.0);
        let min_voxel = self.voxel_world.iter().cloned().fold(f64::INFINITY, f64::min);
        self.ds = params.quality.step_voxels.clamp(1e-3, 1e3) * min_voxel;
        self.params = params.clone();
        self.halo = None;
        self.set_camera(&params.camera, width, height);
    }

    /// Moves the camera (turntables, interaction) without preparing the volume again; the
    /// view-dependent halo field is recomputed when halos are on.
    pub fn set_camera(&mut self, camera: &Camera, width: usize, height: usize) {
        self.set_camera_keeping_halos(camera, width, height);
        if self.params.illustration.halos {
            self.halo = Some(self.halo_field());
        }
    }

    /// As [`Scene::set_camera`], but the halo field stays that of the previous view (it is
    /// view-dependent and costs a (2r + 1)³ window per voxel): for previews while the camera
    /// moves, refined with `set_camera` when it stops.
    pub fn set_camera_keeping_halos(&mut self, camera: &Camera, width: usize, height: usize) {
        self.view = View::new(camera, width, height);
        self.lights = self
            .params
            .shading
            .lights
            .iter()
            .map(|l| {
                (
                    if l.headlight {
                        self.view.to_world(l.direction)
                    } else {
                        normalize(l.direction)
                    },
                    l.intensity,
                    l.color,
                )
            })
            .collect();
        self.light_dirs = self.lights.iter().map(|l| (l.0, l.1)).collect();
    }

    /// This scene's identity: the same for its lifetime (camera moves included), never reused.
    pub fn id(&self) -> u64 {
        self.id
    }

    /// Data-unit values (x fastest), NaN/Inf replaced.
    pub fn values(&self) -> &[f32] {
        &self.values
    }
    /// The samples' stored width where it is 8 or 16 bits.
    pub fn stored_width(&self) -> Option<StoredWidth> {
        self.stored
    }
    pub fn dims(&self) -> [usize; 3] {
        self.dims
    }
    pub fn value_range(&self) -> (f64, f64) {
        (self.vmin, self.vmax)
    }
    /// Gradients in the normalised world frame, when a term needs them.
    pub fn gradients(&self) -> Option<&Gradients> {
        self.grads.as_ref()
    }
    pub fn gradient_normaliser(&self) -> f64 {
        self.gnorm
    }
    /// The per-voxel halo field for this view, when halos are on.
    pub fn halo(&self) -> Option<&[f32]> {
        self.halo.as_deref()
    }
    pub fn half_extents(&self) -> V3 {
        self.half
    }
    pub fn voxel_world(&self) -> V3 {
        self.voxel_world
    }
    /// The ray step in world units.
    pub fn step(&self) -> f64 {
        self.ds
    }
    pub fn view(&self) -> &View {
        &self.view
    }
    /// Lights in world space: (direction toward the light, intensity, colour).
    pub fn lights(&self) -> &[(V3, f64, V3)] {
        &self.lights
    }
    pub fn opacity_unit(&self) -> f64 {
        self.opacity_unit_distance()
    }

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

    fn pixel(&self, px: usize, py: usize, w: usize, h: usize) -> [f64; 4] {
        let p = &self.params;
        let (o, d) = self.view.ray(px as f64, py as f64, w, h);
        let bg = p.background;
        let out = |c: [f64; 3], a: f64| -> [f64; 4] {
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
        };
        let Some((t0, t1)) = intersect_box(o, d, self.half) else {
            return out([0.0; 3], 0.0);
        };
        if p.optics.model == OpticalModel::MultipleScattering {
            return self.path_traced(px, py, w, o, d, t0, t1);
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
                let (mut acc, mut count) = (
                    match p.optics.model {
                        OpticalModel::Mip => f64::NEG_INFINITY,
                        OpticalModel::Minip => f64::INFINITY,
                        _ => 0.0,
                    },
                    0usize,
                );
                for i in 0..n {
                    let v = self.value(add(o, scale(d, sample_t(i))));
                    if self.classify_value(v, 0.0).1 <= 0.0 {
                        continue;
                    }
                    count += 1;
                    acc = match p.optics.model {
                        OpticalModel::Mip => acc.max(v),
                        OpticalModel::Minip => acc.min(v),
                        _ => acc + v,
                    };
                }
                if count == 0 {
                    return out([0.0; 3], 0.0);
                }
                if p.optics.model == OpticalModel::Average {
                    acc /= count as f64;
                }
                out(self.classify_color(acc), 1.0)
            }
            OpticalModel::Isosurface => self
                .isosurface(o, d, n, &sample_t)
                .map(|c| out(c, 1.0))
                .unwrap_or_else(|| out([0.0; 3], 0.0)),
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
                    let tm = t + 0.5 * seg;
                    let x = add(o, scale(d, tm));
                    let dv = ((tm - t0) / len.max(1e-300)).clamp(0.0, 1.0);
                    let s = if p.optics.classification == Classification::PreIntegrated {
                        let vf = prev_value.unwrap_or_else(|| self.value(add(o, scale(d, t))));
                        let xb = add(o, scale(d, t + seg));
                        let vb = self.value(xb);
                        prev_value = Some(vb);
                        self.preintegrated_segment(vf, vb, seg * r_unit, x, d, dv)
                    } else {
                        self.sample(x, d, dv, seg * r_unit)
                    };
                    match p.optics.model {
                        OpticalModel::EmissionOnly => (0..3).for_each(|k| emission[k] += s.c[k]),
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
                    OpticalModel::EmissionOnly => out(emission, 0.0),
                    OpticalModel::AbsorptionOnly => {
                        // I = I0 · T: the background seen through the medium.
                        let t = ftb.t;
                        if p.transparent_background {
                            [0.0, 0.0, 0.0, 1.0 - t]
                        } else {
                            [bg[0] * t, bg[1] * t, bg[2] * t, 1.0]
                        }
                    }
                    _ => {
                        let r = if btf {
                            optics::composite_back_to_front(&samples)
                        } else {
                            ftb.result()
                        };
                        out(r.c, r.a)
                    }
                }
            }
        }
    }

    fn opacity_unit_distance(&self) -> f64 {
        let d = match self.params.transfer.kind {
            TransferKind::OneD => self.params.transfer.one_d.opacity_unit_distance,
            TransferKind::TwoD => self.params.transfer.two_d.opacity_unit_distance,
        };
        if d.is_finite() && d > 0.0 {
            d
        } else {
            1.0
        }
    }

    // ----- reconstruction -----

    /// Continuous voxel coordinates of a world point.
    #[inline]
    fn voxel_coords(&self, x: V3) -> V3 {
        [0, 1, 2].map(|k| (x[k] + self.half[k]) / self.voxel_world[k])
    }

    #[inline]
    fn at(&self, i: isize, j: isize, k: isize) -> f64 {
        let [nx, ny, nz] = self.dims;
        let c = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
        self.values[c(i, nx) + nx * (c(j, ny) + ny * c(k, nz))] as f64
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
    fn corners(&self, p: V3) -> [(usize, f64); 8] {
        let [nx, ny, nz] = self.dims;
        let b = [0, 1, 2].map(|k| p[k].floor());
        let f = [0, 1, 2].map(|k| p[k] - b[k]);
        let idx = |v: f64, n: usize| (v as isize).clamp(0, n as isize - 1) as usize;
        std::array::from_fn(|c| {
            let (dx, dy, dz) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
            let i = idx(b[0] + dx as f64, nx) + nx * (idx(b[1] + dy as f64, ny) + ny * idx(b[2] + dz as f64, nz));
            let w = (if dx == 1 { f[0] } else { 1.0 - f[0] })
                * (if dy == 1 { f[1] } else { 1.0 - f[1] })
                * (if dz == 1 { f[2] } else { 1.0 - f[2] });
            (i, w)
        })
    }

    fn trilinear(&self, p: V3) -> f64 {
        self.corners(p).iter().map(|&(i, w)| w * self.values[i] as f64).sum()
    }

    /// The interpolated gradient (world frame) and its normalised magnitude.
    fn gradient(&self, x: V3) -> Option<(V3, f64)> {
        let g = self.grads.as_ref()?;
        let p = self.voxel_coords(x);
        let mut v = [0.0; 3];
        for (i, w) in self.corners(p) {
            let gi = g.data[i];
            (0..3).for_each(|k| v[k] += w * gi[k] as f64);
        }
        let m = dot(v, v).sqrt();
        Some((v, (m / self.gnorm).clamp(0.0, 1.0)))
    }

    // ----- classification -----

    fn classify_value(&self, v: f64, g: f64) -> ([f64; 3], f64) {
        let t = &self.params.transfer;
        match t.kind {
            TransferKind::OneD => {
                let (c, a) = t.one_d.eval(v);
                (c, (a * t.one_d.gradient_factor(g)).clamp(0.0, 1.0))
            }
            TransferKind::TwoD => t.two_d.eval(v, g),
        }
    }

    fn classify_color(&self, v: f64) -> [f64; 3] {
        self.classify_value(v, 0.0).0
    }

    /// Straight colour and reference opacity at a sample, in the configured classification order.
    fn classify(&self, x: V3, g: f64) -> ([f64; 3], f64) {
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

    /// One sample: associated colour and opacity for a step of `r` reference distances.
    fn sample(&self, x: V3, d: V3, dv: f64, r: f64) -> Rgba {
        let grad = self.gradient(x);
        let g = grad.map(|g| g.1).unwrap_or(0.0);
        let (c, a) = self.classify(x, g);
        self.finish_sample(x, d, dv, grad, c, a, r)
    }

    /// Applies the illustration terms, shading and opacity correction.
    #[allow(clippy::too_many_arguments)]
    fn finish_sample(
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
        let v = scale(d, -1.0);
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
                    let phase = 4.0 * std::f64::consts::PI * p.optics.phase.p(dot(scale(l, -1.0), v));
                    let (bb, t) = optics::blinn_layer(p.optics.albedo, phase, dot(n, v), dot(n, l), tau);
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
    fn modulate(&self, x: V3, v: V3, grad: Option<(V3, f64)>, mut c: [f64; 3], mut a: f64) -> ([f64; 3], f64) {
        let il = &self.params.illustration;
        let normal = unit_normal(grad);
        let g = grad.map(|g| g.1).unwrap_or(0.0);
        if il.boundary {
            a *= il::boundary_factor(il.k_gc, il.k_gs, il.k_ge, g);
        }
        if il.silhouette {
            a *= match normal {
                Some(n) => il::silhouette_factor(il.k_sc, il.k_ss, il.k_se, dot(n, v)),
                None => il.k_sc,
            };
        }
        if il.oriented_fading {
            if let Some(n) = normal {
                a *= il::oriented_fading(il.k_oe, dot(n, v));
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
    fn modulates(&self) -> bool {
        let il = &self.params.illustration;
        il.boundary || il.silhouette || il.oriented_fading || self.halo.is_some()
    }

    fn blinn_phong(&self, c: [f64; 3], n: V3, v: V3) -> [f64; 3] {
        let s = &self.params.shading;
        let n = facing(n, v);
        let mut out = c.map(|q| q * s.ambient);
        for &(l, i, lc) in &self.lights {
            let nl = dot(n, l).max(0.0);
            let h = normalize(add(l, v));
            let spec = if nl > 0.0 {
                optics::safe_pow(dot(n, h).max(0.0), s.specular_power)
            } else {
                0.0
            };
            (0..3).for_each(|k| out[k] += i * lc[k] * (s.diffuse * nl * c[k] + s.specular * spec));
        }
        out
    }

    /// Single scattering of the lights toward the eye (SPEC §3): albedo · phase · transmittance to
    /// the light, plus ambient; the sample's associated colour is the scattering colour.
    fn scatter(&self, x: V3, d: V3, s: Rgba) -> Rgba {
        let p = &self.params;
        let v = scale(d, -1.0);
        let mut c = s.c.map(|q| q * p.shading.ambient);
        for &(l, i, lc) in &self.lights {
            let phase = 4.0 * std::f64::consts::PI * p.optics.phase.p(dot(scale(l, -1.0), v));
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
    fn transmittance_to_light(&self, x: V3, l: V3) -> f64 {
        let Some((_, t1)) = intersect_box(x, l, self.half) else {
            return 1.0;
        };
        let step = self.ds * 2.0;
        let r = step / self.opacity_unit_distance();
        let mut t = 1.0;
        let mut s = step;
        while s < t1 && t > 1e-6 {
            let y = add(x, scale(l, s));
            let (_, a) = self.classify_value(self.value(y), self.gradient(y).map(|g| g.1).unwrap_or(0.0));
            t *= 1.0 - opacity_correct(a, r);
            s += step;
        }
        t
    }

    /// The first crossing of the isovalue along the ray, shaded.
    fn isosurface(&self, o: V3, d: V3, n: usize, sample_t: &dyn Fn(usize) -> f64) -> Option<[f64; 3]> {
        let iso = self.params.optics.isovalue;
        let mut prev: Option<(f64, f64)> = None;
        for i in 0..n {
            let t = sample_t(i);
            let v = self.value(add(o, scale(d, t)));
            if let Some((tp, vp)) = prev {
                if (vp - iso) * (v - iso) <= 0.0 && vp != v {
                    // Refine by bisection.
                    let (mut a, mut b, mut va) = (tp, t, vp);
                    for _ in 0..24 {
                        let m = 0.5 * (a + b);
                        let vm = self.value(add(o, scale(d, m)));
                        if (va - iso) * (vm - iso) <= 0.0 {
                            b = m;
                        } else {
                            a = m;
                            va = vm;
                        }
                    }
                    let x = add(o, scale(d, 0.5 * (a + b)));
                    let c = self.classify_color(iso);
                    let v = scale(d, -1.0);
                    return Some(match self.gradient(x) {
                        // The isosurface is always lit (Blinn–Phong with the preset's coefficients).
                        Some((gv, _)) if dot(gv, gv) > 0.0 => self.blinn_phong(c, normalize(gv), v),
                        _ => c,
                    });
                }
            }
            prev = Some((t, v));
        }
        None
    }

    /// A pre-integrated segment from value `vf` (front) to `vb` (back), `r` reference distances
    /// long: split at the transfer function's knots, each piece integrated by 8 midpoint
    /// sub-steps of its own (exact for piecewise-constant extinction).
    fn preintegrated_segment(&self, vf: f64, vb: f64, r: f64, x: V3, d: V3, dv: f64) -> Rgba {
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
            let (cm, am) = self.modulate(x, scale(d, -1.0), grad, c, a_ref);
            c = cm;
            a = opacity_correct(am, r);
            if a <= 0.0 {
                return Rgba::default();
            }
        }
        // Shading and colour terms act on the segment's straight colour.
        let s = self.color_terms(
            c,
            unit_normal(grad),
            scale(d, -1.0),
            grad.map(|g| g.1).unwrap_or(0.0),
            dv,
        );
        Rgba { c: s.map(|q| q * a), a }
    }

    /// The colour terms of a sample (straight colour): tone shading or Blinn–Phong where there is
    /// a normal, then boundary colour and distance blending.
    fn color_terms(&self, mut c: [f64; 3], normal: Option<V3>, v: V3, g: f64, dv: f64) -> [f64; 3] {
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

    fn interpolate_field(&self, f: &[f32], x: V3) -> f64 {
        self.corners(self.voxel_coords(x))
            .iter()
            .map(|&(i, w)| w * f[i] as f64)
            .sum()
    }

    /// The halo field h_i at every voxel for the current view (SPEC §6.1), over a window of
    /// `halo_radius_voxels`. The view vector is the camera's central one.
    fn halo_field(&self) -> Vec<f32> {
        let il = &self.params.illustration;
        let Some(g) = self.grads.as_ref() else {
            return vec![0.0; self.values.len()];
        };
        let [nx, ny, nz] = self.dims;
        let r = il.halo_radius_voxels.clamp(1, 8) as isize;
        let v = scale(self.view.forward, -1.0);
        let gn = self.gnorm;
        let (k_hpe, k_hse) = (il.k_hpe, il.k_hse);
        // Per voxel as a neighbour: its unit gradient, normalised magnitude, and the factors of
        // `il::halo_neighbour` that do not depend on the offset, (1 − n·V)^k_hse · |∇f|
        // (0 where |∇f| = 0, which contributes nothing).
        let unit: Vec<(V3, f64, f64)> = g
            .data
            .par_iter()
            .map(|q| {
                let q = [q[0] as f64, q[1] as f64, q[2] as f64];
                let m = dot(q, q).sqrt();
                if m > 0.0 {
                    let (n, gm) = (scale(q, 1.0 / m), (m / gn).clamp(0.0, 1.0));
                    let w = if gm > 0.0 {
                        optics::safe_pow((1.0 - dot(n, v)).clamp(0.0, 1.0), k_hse) * gm
                    } else {
                        0.0
                    };
                    (n, gm, w)
                } else {
                    ([0.0; 3], 0.0, 0.0)
                }
            })
            .collect();
        // Per offset: the unit direction of d = P_i − P_n (world units) and 1/|d|².
        let mut offsets = Vec::new();
        for dz in -r..=r {
            for dy in -r..=r {
                for dx in -r..=r {
                    if (dx, dy, dz) == (0, 0, 0) {
                        continue;
                    }
                    let d = [
                        -(dx as f64) * self.voxel_world[0],
                        -(dy as f64) * self.voxel_world[1],
                        -(dz as f64) * self.voxel_world[2],
                    ];
                    let r2 = dot(d, d);
                    offsets.push((
                        [dx, dy, dz],
                        dx + nx as isize * (dy + ny as isize * dz),
                        scale(d, 1.0 / r2.sqrt()),
                        1.0 / r2,
                    ));
                }
            }
        }
        // (n·d/|d|)^k_hpe is 0 for a neighbour whose gradient points away, unless k_hpe = 0.
        let skip_away = k_hpe > 0.0;
        // Distances in voxel units keep the field independent of the volume's size.
        let vw2 = self.voxel_world[0] * self.voxel_world[0];
        (0..nx * ny * nz)
            .into_par_iter()
            .map(|i| {
                let p = [(i % nx) as isize, ((i / nx) % ny) as isize, (i / (nx * ny)) as isize];
                let inside = (0..3).all(|k| p[k] >= r && p[k] + r < self.dims[k] as isize);
                let mut sum = 0.0;
                for (o, step, dir, inv_r2) in &offsets {
                    if !inside && (0..3).any(|k| p[k] + o[k] < 0 || p[k] + o[k] >= self.dims[k] as isize) {
                        continue;
                    }
                    let (nn, _, w) = unit[(i as isize + step) as usize];
                    if w <= 0.0 {
                        continue;
                    }
                    let toward = dot(nn, *dir);
                    if toward <= 0.0 && skip_away {
                        continue;
                    }
                    sum += optics::safe_pow(toward.clamp(0.0, 1.0), k_hpe) * w * inv_r2;
                }
                il::halo(sum * vw2, unit[i].1) as f32
            })
            .collect()
    }

    // ----- multiple scattering -----

    /// Progressive Monte Carlo path tracing with delta tracking (Woodcock): extinction from the
    /// transfer function's opacity, scattering colour = the classified colour × albedo, next-event
    /// estimation toward each light, the background as environment light.
    #[allow(clippy::too_many_arguments)]
    fn path_traced(&self, px: usize, py: usize, w: usize, o: V3, d: V3, t0: f64, t1: f64) -> [f64; 4] {
        let p = &self.params;
        let spp = p.optics.samples_per_pixel.clamp(1, MAX_SAMPLES_PER_PIXEL);
        let ds0 = self.opacity_unit_distance();
        let tau_max = self.path_majorant();
        let bg = p.background;
        let mut sum = [0.0; 3];
        let mut coverage = 0.0;
        for s in 0..spp {
            let mut rng = Pcg::new((py * w + px) as u64, s as u64);
            let (mut x, mut dir) = (add(o, scale(d, t0)), d);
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
                        t -= (1.0 - rng.next()).ln() / tau_max;
                        if t >= tmax {
                            break;
                        }
                        let y = add(x, scale(dir, t));
                        let (c, a) = self.classify_value(self.value(y), 0.0);
                        let tau = -(1.0 - a.min(1.0 - 1e-9)).ln() / ds0;
                        if rng.next() < tau / tau_max {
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
                    let ph = p.optics.phase.p(dot(l, dir));
                    let tr = self.ratio_tracking(y, l, tau_max, ds0, &mut rng);
                    (0..3).for_each(|k| radiance[k] += thr[k] * ph * 4.0 * std::f64::consts::PI * tr * i * lc[k]);
                }
                if bounce == p.optics.max_bounces {
                    break;
                }
                // Scatter: a new direction from the phase function around the current one.
                let cos = p.optics.phase.sample_cos(rng.next());
                let phi = 2.0 * std::f64::consts::PI * rng.next();
                dir = rotate_about(dir, cos, phi);
                x = y;
                let Some((_, e)) = intersect_box(x, dir, self.half) else {
                    break;
                };
                tmax = e;
                // Russian roulette after a few bounces.
                let m = thr[0].max(thr[1]).max(thr[2]);
                if bounce >= 3 {
                    if rng.next() > m {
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

    /// The majorant extinction of delta tracking, per world unit: from the transfer function's
    /// largest opacity over the values the volume holds (its knots inside the data range and the
    /// range's ends; it is piecewise linear), not over all values: a dense feature the data never
    /// reaches would make every flight take millions of null collisions.
    pub fn path_majorant(&self) -> f64 {
        let p = &self.params;
        let (lo, hi) = self.value_range();
        let alpha_max = p
            .transfer
            .one_d
            .opacity
            .iter()
            .map(|q| q.value)
            .filter(|v| *v > lo && *v < hi)
            .chain([lo, hi])
            .map(|v| self.classify_value(v, 0.0).1)
            .fold(0.0f64, f64::max)
            .clamp(0.0, 1.0 - 1e-9);
        -(1.0 - alpha_max).ln() / self.opacity_unit_distance()
    }

    /// Transmittance toward a light by ratio tracking (unbiased, never zero-variance-free).
    fn ratio_tracking(&self, x: V3, l: V3, tau_max: f64, ds0: f64, rng: &mut Pcg) -> f64 {
        let Some((_, t1)) = intersect_box(x, l, self.half) else {
            return 1.0;
        };
        if tau_max <= 0.0 {
            return 1.0;
        }
        let (mut t, mut tr) = (0.0, 1.0);
        for _ in 0..MAX_NULL_COLLISIONS {
            t -= (1.0 - rng.next()).ln() / tau_max;
            if t >= t1 || tr < 1e-6 {
                return tr;
            }
            let (_, a) = self.classify_value(self.value(add(x, scale(l, t))), 0.0);
            let tau = -(1.0 - a.min(1.0 - 1e-9)).ln() / ds0;
            tr *= 1.0 - tau / tau_max;
        }
        // Still inside after the cap: the light is, for this estimate, blocked.
        0.0
    }
}

/// Tracking steps allowed per flight or shadow ray. Only reached where the majorant times the
/// path length exceeds about 10⁶ (a nearly opaque medium at a tiny opacity unit distance), where
/// a flight this long has essentially no chance of getting through; the bounded cost is the
/// point (no hang), at the price of a bias there.
pub const MAX_NULL_COLLISIONS: usize = 1 << 20;

/// The most Monte Carlo samples per pixel taken (the preset's `samples_per_pixel` is clamped).
pub const MAX_SAMPLES_PER_PIXEL: u32 = 1 << 16;

/// A unit normal only where the gradient is meaningful (SPEC §6.3: orientation terms are skipped
/// where |∇f| vanishes).
fn unit_normal(grad: Option<(V3, f64)>) -> Option<V3> {
    grad.and_then(|(gv, gm)| {
        let m = dot(gv, gv).sqrt();
        (gm > 1e-6 && m > 0.0).then(|| scale(gv, 1.0 / m))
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

/// A direction at angle acos(cos) from `d`, azimuth `phi`.
fn rotate_about(d: V3, cos: f64, phi: f64) -> V3 {
    let sin = (1.0 - cos * cos).max(0.0).sqrt();
    let a = if d[0].abs() < 0.9 {
        [1.0, 0.0, 0.0]
    } else {
        [0.0, 1.0, 0.0]
    };
    let u = normalize(super::camera::cross(d, a));
    let v = super::camera::cross(d, u);
    normalize(add(
        add(scale(d, cos), scale(u, sin * phi.cos())),
        scale(v, sin * phi.sin()),
    ))
}

/// A small PCG32 generator seeded per pixel and sample, so renders are deterministic in parallel.
pub struct Pcg {
    state: u64,
    inc: u64,
}

impl Pcg {
    pub fn new(seed: u64, stream: u64) -> Pcg {
        let mut p = Pcg {
            state: 0,
            inc: (stream << 1) | 1,
        };
        p.step();
        p.state = p.state.wrapping_add(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15));
        p.step();
        p
    }
    fn step(&mut self) -> u32 {
        let old = self.state;
        self.state = old.wrapping_mul(6364136223846793005).wrapping_add(self.inc);
        let xorshifted = (((old >> 18) ^ old) >> 27) as u32;
        let rot = (old >> 59) as u32;
        xorshifted.rotate_right(rot)
    }
    /// Uniform in [0, 1).
    pub fn next(&mut self) -> f64 {
        self.step() as f64 / 4294967296.0
    }
}

/// The PCG hash of one 32-bit word (shared with `shaders/raymarch.wgsl`, which computes the same).
#[inline]
pub fn pcg_hash(v: u32) -> u32 {
    let state = v.wrapping_mul(747796405).wrapping_add(2891336453);
    let word = ((state >> ((state >> 28) + 4)) ^ state).wrapping_mul(277803737);
    (word >> 22) ^ word
}

/// A deterministic per-pixel value in [0, 1) (24 bits, exact in f32 on the GPU as well).
pub fn hash01(x: u64, y: u64, s: u64) -> f64 {
    let h = pcg_hash((x as u32).wrapping_add(pcg_hash((y as u32).wrapping_add(pcg_hash(s as u32)))));
    (h >> 8) as f64 / 16777216.0
}

/// Renders `params` on timestep `t` of `vol` at `width × height` (the volume should already be
/// reoriented to RAS).
pub fn render(vol: &Volume, t: usize, params: &RenderParams, width: usize, height: usize) -> Image {
    Scene::new(vol, t, params, width, height).render(width, height)
}
