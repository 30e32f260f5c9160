//! The prepared scene: what every renderer needs from a volume and a [`RenderParams`], computed
//! once — the timestep's values in data units, gradients and the halo field when a term needs them,
//! the box, the step, the view and the lights. The CPU reference (`render::cpu`) and the GPU
//! renderers both start from it, so they cannot drift apart.

use crate::render::camera::{View, V3};
use crate::render::params::*;
use crate::volume::gradient::{self, Gradients};
use crate::volume::Volume;
use glam::DVec3;
use rayon::prelude::*;

/// The most samples one ray takes (a guard against absurd step settings; validation keeps
/// normal presets far below it).
pub const MAX_SAMPLES_PER_RAY: usize = 200_000;

/// Tracking steps allowed per flight or shadow ray. Only reached where the majorant times the
/// path length exceeds about 10⁶ (a nearly opaque medium at a tiny opacity unit distance), where
/// a flight this long has essentially no chance of getting through; the bounded cost is the
/// point (no hang), at the price of a bias there.
pub const MAX_NULL_COLLISIONS: usize = 1 << 20;

/// The most Monte Carlo samples per pixel taken (the preset's `samples_per_pixel` is clamped).
pub const MAX_SAMPLES_PER_PIXEL: u32 = 1 << 16;

/// What a render needs from the volume, prepared once.
pub struct Scene {
    pub params: RenderParams,
    /// Unique per prepared scene (never reused), so GPU uploads can be cached by it.
    pub(in crate::render) id: u64,
    pub(in crate::render) dims: [usize; 3],
    /// Data-unit values of the timestep; NaN/Inf voxels replaced by the lowest finite value.
    pub(in crate::render) values: Vec<f32>,
    /// The samples' stored width where it is 8 or 16 bits (so a GPU may keep them so).
    pub(in crate::render) stored: Option<StoredWidth>,
    pub(in crate::render) vmin: f64,
    pub(in crate::render) vmax: f64,
    pub(in crate::render) grads: Option<Gradients>,
    /// |∇f| normaliser (data units per world unit of the normalised frame).
    pub(in crate::render) gnorm: f64,
    /// Per-voxel halo field, view dependent, when halos are on.
    pub(in crate::render) halo: Option<Vec<f32>>,
    /// Half extents of the box in the world frame.
    pub(in crate::render) half: V3,
    /// World units per voxel along each axis.
    pub(in crate::render) voxel_world: V3,
    /// Ray step in world units.
    pub(in crate::render) ds: f64,
    pub(in crate::render) view: View,
    pub(in crate::render) lights: Vec<(V3, f64, [f64; 3])>,
    /// (direction, intensity) of each light, as the tone-shading terms take them.
    pub(in crate::render) light_dirs: Vec<(V3, f64)>,
    /// The crop box and clip planes in the world frame, where anything is cut away.
    pub(in crate::render) clip: Option<crate::render::camera::ClipRegion>,
    /// World units per physical unit (the whole volume's longest extent spans 2).
    pub(in crate::render) world_scale: f64,
    /// The whole volume's dims, of which `values` holds the box from `offset` on, `dims` long:
    /// the same as `dims` and 0 but for a brick of a distributed render (`render::brick`).
    pub(in crate::render) gdims: [usize; 3],
    pub(in crate::render) offset: [usize; 3],
    /// The part of the volume whose samples this scene composites, in voxel coordinates, where
    /// it renders one brick of a distributed render.
    pub(in crate::render) owned: Option<crate::render::brick::Owned>,
    /// Where the samples stay in the volume's file, for a volume whose prepared scene is over
    /// the memory budget: `values` is empty, and the GPU's brick pool reads each brick it
    /// uploads from here ([`Scene::streamed`]).
    pub(in crate::render) stream: Option<Stream>,
}

/// The volume and timestep a streamed scene reads its bricks from, and the whole timestep's
/// gradient normaliser for the estimator it was found with (one streamed pass).
#[derive(Clone)]
pub struct Stream {
    pub vol: std::sync::Arc<Volume>,
    pub t: usize,
    gmax: Option<(crate::volume::gradient::GradientMethod, f64)>,
}

/// A scene identity never used before, for the GPU's upload cache.
fn next_id() -> u64 {
    static NEXT_ID: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT_ID.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// Timestep `t` of `vol` in data units in f32, NaN and infinite samples replaced by `lowest` (0
/// where it is not finite), chunk by chunk, each chunk's mapped pages let go once converted.
fn data_units(vol: &Volume, t: usize, lowest: f64) -> Vec<f32> {
    let n = vol.voxel_count();
    const CHUNK: usize = 1 << 16;
    let mut values = vec![0f32; n];
    values.par_chunks_mut(CHUNK).enumerate().for_each(|(c, out)| {
        let from = t * n + c * CHUNK;
        data_units_of(vol, from, lowest, out);
        vol.data.release(from..from + out.len());
    });
    values
}

/// Samples `from..from + out.len()` of `vol` in data units into `out`, as [`data_units`] takes
/// them: the type dispatched once, not per voxel.
fn data_units_of(vol: &Volume, from: usize, lowest: f64, out: &mut [f32]) {
    use crate::volume::Sample;
    let lo = if lowest.is_finite() { lowest } else { 0.0 } as f32;
    crate::with_samples!(&vol.data, s => {
        let n = out.len();
        for (o, x) in out.iter_mut().zip(&s[from..from + n]) {
            let y = vol.to_data_units(x.to_f64());
            *o = if y.is_finite() { y as f32 } else { lo };
        }
    })
}

/// The half extents of the volume's box in the world frame (its longest side spans [−1, 1]).
pub fn world_half_extents(vol: &Volume) -> V3 {
    half_extents_of(vol.extent())
}

/// The half extents of the box of a volume of physical extent `e`.
pub(in crate::render) fn half_extents_of(e: [f64; 3]) -> V3 {
    let s = world_scale_of(e);
    V3::new(0.5 * e[0] * s, 0.5 * e[1] * s, 0.5 * e[2] * s)
}

/// World units per physical unit: the volume's longest extent becomes 2 (the box [−1, 1]).
fn world_scale(vol: &Volume) -> f64 {
    world_scale_of(vol.extent())
}

pub(in crate::render) fn world_scale_of(e: [f64; 3]) -> f64 {
    let max_extent = e.iter().cloned().fold(0.0, f64::max);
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
        Scene::new_framed(vol, t, params, width, height, (vol.stats.min, vol.stats.max), |_| {})
    }

    /// As [`Scene::new`], with the value range given and `frame` setting the geometry (a brick's,
    /// `render::brick`) before anything is derived from it.
    pub(in crate::render) fn new_framed(
        vol: &Volume,
        t: usize,
        params: &RenderParams,
        width: usize,
        height: usize,
        range: (f64, f64),
        frame: impl FnOnce(&mut Scene),
    ) -> Scene {
        let t = t.min(vol.timesteps.saturating_sub(1));
        let values = data_units(vol, t, range.0);
        Scene::assemble(vol, t, params, width, height, range, values, None, frame)
    }

    /// Prepares timestep `t` of `vol` without its samples, which stay in the volume (memory
    /// mapped from its file): for the GPU ray marcher's brick pool, which reads each brick it
    /// uploads from the volume ([`Scene::block`]), where the prepared scene would be over the
    /// memory budget. Halo fields are not made (they need the whole volume's gradients), so a
    /// frame with halos is refused; the CPU reference renders such a volume in bricks
    /// (`distributed::serial`).
    pub fn streamed(
        vol: std::sync::Arc<Volume>,
        t: usize,
        params: &RenderParams,
        width: usize,
        height: usize,
    ) -> Scene {
        let t = t.min(vol.timesteps.saturating_sub(1));
        let range = (vol.stats.min, vol.stats.max);
        let stream = Stream {
            vol: vol.clone(),
            t,
            gmax: None,
        };
        Scene::assemble(&vol, t, params, width, height, range, Vec::new(), Some(stream), |_| {})
    }

    /// The scene of timestep `t` of `vol` holding `values` (empty for a streamed scene, which
    /// reads them from `stream`), `frame` setting the geometry before anything is derived.
    #[allow(clippy::too_many_arguments)]
    fn assemble(
        vol: &Volume,
        t: usize,
        params: &RenderParams,
        width: usize,
        height: usize,
        range: (f64, f64),
        values: Vec<f32>,
        stream: Option<Stream>,
        frame: impl FnOnce(&mut Scene),
    ) -> Scene {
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
        let half = world_half_extents(vol);
        let mut s = Scene {
            params: params.clone(),
            id: next_id(),
            dims: vol.dims,
            values,
            stored,
            vmin: range.0,
            vmax: range.1,
            grads: None,
            gnorm: 1.0,
            halo: None,
            half,
            voxel_world: vol.spacing.map(|s| s * world_scale).into(),
            ds: 0.0,
            view: View::new(&params.camera, width, height),
            lights: Vec::new(),
            light_dirs: Vec::new(),
            clip: None,
            world_scale,
            gdims: vol.dims,
            offset: [0; 3],
            owned: None,
            stream,
        };
        frame(&mut s);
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
        if let Some(st) = &mut self.stream {
            // The normaliser from one streamed pass; the bricks' gradients as they are uploaded.
            let method = params.quality.gradient;
            if params.needs_gradients() && st.gmax.is_none_or(|(m, _)| m != method) {
                st.gmax = Some((method, crate::render::brick::whole_gradient_max(&st.vol, t, params)));
                self.id = next_id();
            }
        } else if regrad {
            // Gradients of the (reoriented) volume in data units per physical unit, rescaled to
            // the normalised world frame.
            let mut g = gradient::compute(vol, t, params.quality.gradient);
            let inv = 1.0 / self.world_scale as f32;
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
            .or_else(|| {
                let st = self.stream.as_ref().filter(|_| params.needs_gradients())?;
                st.gmax.map(|(_, g)| g)
            })
            .filter(|g| *g > 0.0)
            .unwrap_or(1.0);
        let min_voxel = self.voxel_world.to_array().into_iter().fold(f64::INFINITY, f64::min);
        self.ds = params.quality.step_voxels.clamp(1e-3, 1e3) * min_voxel;
        self.clip = params
            .clip
            .is_active()
            .then(|| crate::render::camera::ClipRegion::new(&params.clip, self.half));
        self.params = params.clone();
        self.halo = None;
        self.set_camera(&params.camera, width, height);
    }

    /// Moves the camera (turntables, interaction) without preparing the volume again; the
    /// view-dependent halo field is recomputed when halos are on.
    pub fn set_camera(&mut self, camera: &Camera, width: usize, height: usize) {
        self.set_camera_keeping_halos(camera, width, height);
        if self.params.illustration.halos && self.stream.is_none() {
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
                        self.view.to_world(l.direction.into())
                    } else {
                        DVec3::from(l.direction).normalize_or(DVec3::Z)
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

    /// Data-unit values (x fastest), NaN/Inf replaced; empty for a streamed scene, whose
    /// samples stay in the volume ([`Scene::block`]).
    pub fn values(&self) -> &[f32] {
        &self.values
    }

    /// Bytes the scene holds: its values, gradients and halo field (none of them for a streamed
    /// scene).
    pub fn bytes(&self) -> u64 {
        let n = self.values.len() as u64;
        4 * n
            + self.grads.as_ref().map_or(0, |g| 12 * g.data.len() as u64)
            + self.halo.as_ref().map_or(0, |h| 4 * h.len() as u64)
    }

    /// Where a streamed scene reads its samples ([`Scene::streamed`]); `None` for a scene that
    /// holds them.
    pub fn stream(&self) -> Option<&Stream> {
        self.stream.as_ref()
    }

    /// The min/max bricks of the scene's values ([`BrickGrid::from_values`]), read a layer of
    /// bricks at a time from the volume for a streamed scene.
    pub fn brick_grid(&self, brick: usize, halo: usize) -> crate::volume::bricks::BrickGrid {
        use crate::volume::bricks::BrickGrid;
        match &self.stream {
            None => BrickGrid::from_values(&self.values, self.dims, brick, halo),
            Some(_) => {
                let [nx, ny, _] = self.dims;
                BrickGrid::from_slabs(self.dims, brick, halo, |z0, z1| {
                    self.block([0, 0, z0], [nx, ny, z1], false).0
                })
            }
        }
    }

    /// The voxels [lo, hi) of the scene (x fastest): their values, as [`Scene::values`] holds
    /// them, and with `grads` their gradients, as [`Scene::gradients`] holds them (zero where
    /// the scene has none). A streamed scene cuts them from its volume with the gradient's
    /// stencil (one voxel) around them, so they equal the whole volume's: the stencil reaches
    /// past the box only where the volume goes on.
    pub fn block(&self, lo: [usize; 3], hi: [usize; 3], grads: bool) -> (Vec<f32>, Vec<[f32; 3]>) {
        let d = [0, 1, 2].map(|k| hi[k].saturating_sub(lo[k]));
        let Some(st) = &self.stream else {
            let [nx, ny, _] = self.dims;
            let mut v = Vec::with_capacity(d.iter().product());
            let mut g = Vec::with_capacity(if grads { v.capacity() } else { 0 });
            for z in lo[2]..hi[2] {
                for y in lo[1]..hi[1] {
                    let row = nx * (y + ny * z);
                    v.extend_from_slice(&self.values[row + lo[0]..row + hi[0]]);
                    if grads {
                        match &self.grads {
                            Some(gr) => g.extend_from_slice(&gr.data[row + lo[0]..row + hi[0]]),
                            None => g.extend(std::iter::repeat_n([0.0; 3], d[0])),
                        }
                    }
                }
            }
            return (v, g);
        };
        let m = usize::from(grads);
        let clo = lo.map(|x| x.saturating_sub(m));
        let chi = [0, 1, 2].map(|k| (hi[k] + m).min(self.dims[k]));
        let cut = crate::distributed::source::crop_timestep(&st.vol, st.t, clo, chi);
        // The box's rows within the cut: (first sample, z, y) in box order.
        let cd = cut.dims;
        let rows: Vec<usize> = (lo[2] - clo[2]..hi[2] - clo[2])
            .flat_map(|z| (lo[1] - clo[1]..hi[1] - clo[1]).map(move |y| lo[0] - clo[0] + cd[0] * (y + cd[1] * z)))
            .collect();
        let mut v = vec![0f32; d.iter().product()];
        v.par_chunks_mut(d[0].max(1))
            .zip(&rows)
            .for_each(|(out, &r)| data_units_of(&cut, r, self.vmin, out));
        let mut g = Vec::new();
        if grads {
            let field = gradient::compute(&cut, 0, self.params.quality.gradient);
            let inv = 1.0 / self.world_scale as f32;
            g = vec![[0f32; 3]; v.len()];
            g.par_chunks_mut(d[0].max(1)).zip(&rows).for_each(|(out, &r)| {
                for (o, f) in out.iter_mut().zip(&field.data[r..r + d[0]]) {
                    *o = f.map(|c| c * inv);
                }
            });
        }
        (v, g)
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

    /// The crop box and clip planes in the world frame, where anything is cut away.
    pub fn clip_region(&self) -> Option<&crate::render::camera::ClipRegion> {
        self.clip.as_ref()
    }

    /// The part of the ray o + t·d, t ∈ [t0, t1] (its stretch inside the box), that the crop
    /// box and clip planes keep.
    pub fn clipped(&self, o: V3, d: V3, t0: f64, t1: f64) -> Option<(f64, f64)> {
        match &self.clip {
            Some(c) => c.interval(o, d, t0, t1),
            None => Some((t0, t1)),
        }
    }

    /// Whether the crop box and clip planes keep the point x.
    #[inline]
    pub fn kept(&self, x: V3) -> bool {
        self.clip.as_ref().is_none_or(|c| c.contains(x))
    }

    /// The transfer function's colour at value `v` (a projection's colour, as MIP, MinIP and
    /// the average show it).
    pub fn value_color(&self, v: f64) -> [f64; 3] {
        self.classify_color(v)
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
    pub fn lights(&self) -> &[(V3, f64, [f64; 3])] {
        &self.lights
    }

    pub fn opacity_unit(&self) -> f64 {
        self.opacity_unit_distance()
    }

    pub(in crate::render) fn opacity_unit_distance(&self) -> f64 {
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
}
