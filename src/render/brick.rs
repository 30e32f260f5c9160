//! A scene that holds one brick of a volume, for one rank of a distributed render
//! (`crate::distributed`): its samples with a halo around them, and the part of the volume whose
//! samples it composites. Rays, steps, jitter and every global quantity (the box, the value
//! range, the gradient normaliser) are the whole volume's, so that a ray's samples fall where
//! the whole ray's fall and each is taken by exactly one brick: the bricks' partial images,
//! composited in visibility order, are the whole volume's image.

use crate::render::camera::V3;
use crate::render::params::RenderParams;
use crate::render::scene::{half_extents_of, world_scale_of, Scene};
use crate::volume::Volume;
use glam::DVec3;

/// The samples a brick composites: those whose continuous voxel coordinates p (in the whole
/// volume) have `lo[k] ≤ p[k] < hi[k]` on every axis, with ±∞ at the volume's faces, so that
/// the bricks of a partition own every point exactly once (each evaluates the same comparisons on
/// the same f64 coordinates).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Owned {
    pub lo: [f64; 3],
    pub hi: [f64; 3],
}

impl Owned {
    #[inline]
    pub fn contains(&self, p: V3) -> bool {
        (0..3).all(|k| p[k] >= self.lo[k] && p[k] < self.hi[k])
    }
}

/// What a brick's scene takes from the whole volume.
#[derive(Clone, Debug)]
pub struct BrickFrame {
    /// The whole volume, with its dims, spacing and orientation but no samples needed.
    pub dims: [usize; 3],
    pub spacing: [f64; 3],
    /// The brick's first voxel (its halo's) in the whole volume.
    pub offset: [usize; 3],
    pub owned: Owned,
    /// The whole volume's value range in data units, over all timesteps (what a
    /// [`Volume::stats`] of it says).
    pub value_range: (f64, f64),
}

/// Voxels of halo a brick needs around what it owns for `params`: the ray's reach past a sample
/// it owns (a pre-integrated segment's ends, an isosurface crossing's previous sample: up to
/// a step on any axis), the reconstruction's support (4 voxels for the cubic filters), the
/// gradient's stencil (1) under the gradients' trilinear interpolation, and the halo field's
/// window where halos are on.
pub fn halo_voxels(params: &RenderParams) -> usize {
    use crate::render::params::Reconstruction;
    let q = &params.quality;
    let step = q.step_voxels.clamp(1e-3, 1e3).ceil() as usize;
    let reconstruction = match q.reconstruction {
        Reconstruction::Trilinear => 1,
        _ => 2,
    };
    let halos = if params.illustration.halos {
        params.illustration.halo_radius_voxels.clamp(1, 8) as usize
    } else {
        0
    };
    step + reconstruction + 2 + halos
}

impl Scene {
    /// Prepares timestep `t` of `brick`, the samples [offset, offset + brick.dims) of the volume
    /// `frame` describes (its halo included), for an image of `width × height`. The gradient
    /// normaliser is the brick's own until [`Scene::set_gradient_normaliser`] gives the whole
    /// volume's.
    pub fn new_brick(
        brick: &Volume,
        t: usize,
        params: &RenderParams,
        width: usize,
        height: usize,
        frame: &BrickFrame,
    ) -> Scene {
        // The whole volume's box.
        let extent = crate::volume::extent_of(frame.dims, frame.spacing);
        Scene::new_framed(brick, t, params, width, height, frame.value_range, |s| {
            s.world_scale = world_scale_of(extent);
            s.half = half_extents_of(extent);
            s.voxel_world = frame.spacing.map(|x| x * s.world_scale).into();
            s.gdims = frame.dims;
            s.offset = frame.offset;
            s.owned = Some(frame.owned);
        })
    }

    /// Continuous voxel coordinates (of the whole volume) of a world point.
    pub fn voxel_coords_of(&self, x: V3) -> V3 {
        self.voxel_coords(x)
    }

    /// Whether this scene composites the sample at world point `x` (always, but for a brick).
    #[inline]
    pub(in crate::render) fn owns(&self, x: V3) -> bool {
        match &self.owned {
            None => true,
            Some(o) => o.contains(self.voxel_coords(x)),
        }
    }

    /// Whether the stretch [t0, t1] of the ray o + t·d may hold a sample this scene owns: a
    /// brick skips the rays that miss its box widened by a step.
    pub(in crate::render) fn may_own(&self, o: V3, d: V3, t0: f64, t1: f64) -> bool {
        let Some(w) = &self.owned else { return true };
        let world = |p: f64, k: usize| p * self.voxel_world[k] - self.half[k];
        let lo = DVec3::from([0, 1, 2].map(|k| world(w.lo[k].max(-1.0), k) - self.ds));
        let hi = DVec3::from([0, 1, 2].map(|k| world(w.hi[k].min(self.gdims[k] as f64), k) + self.ds));
        crate::render::camera::ClipRegion {
            lo,
            hi,
            planes: Vec::new(),
        }
        .interval(o, d, t0 - self.ds, t1 + self.ds)
        .is_some()
    }

    /// The largest |∇f| over the voxels this brick owns, in the units the scene's gradient
    /// normaliser takes (0 without gradients): the whole volume's normaliser is the largest of
    /// its bricks'.
    pub fn owned_gradient_max(&self) -> f64 {
        let (Some(g), Some(w)) = (&self.grads, &self.owned) else {
            return self.grads.as_ref().map(|g| g.max_magnitude as f64).unwrap_or(0.0);
        };
        let range = |k: usize| {
            let a = (w.lo[k].max(0.0).ceil() as usize).max(self.offset[k]) - self.offset[k];
            let b =
                (w.hi[k].min(self.gdims[k] as f64).ceil() as usize).min(self.offset[k] + self.dims[k]) - self.offset[k];
            a..b.max(a)
        };
        let [nx, ny, _] = self.dims;
        let mut m = 0f32;
        for z in range(2) {
            for y in range(1) {
                for x in range(0) {
                    let l = g.magnitude(x + nx * (y + ny * z));
                    if l.is_finite() {
                        m = m.max(l);
                    }
                }
            }
        }
        m as f64
    }

    /// Sets the gradient normaliser to the whole volume's largest |∇f| (unless the preset
    /// gives one) and redoes the halo field, which depends on it.
    pub fn set_gradient_normaliser(&mut self, g: f64) {
        self.gnorm = self
            .params
            .illustration
            .gradient_normaliser
            .filter(|g| g.is_finite() && *g > 0.0)
            .or(Some(g))
            .filter(|g| *g > 0.0)
            .unwrap_or(1.0);
        if self.params.illustration.halos {
            self.halo = Some(self.halo_field());
        }
    }
}

/// The whole volume's gradient normaliser for timestep `t` of `vol` under `params`, as
/// [`Scene::new`] finds it (the largest |∇f| in the normalised world frame), computed in one
/// streamed pass without the field (0 where no term needs gradients): what a brick's scene
/// takes from [`Scene::set_gradient_normaliser`] when one process renders the bricks in turn.
pub fn whole_gradient_max(vol: &Volume, t: usize, params: &RenderParams) -> f64 {
    if !params.needs_gradients() {
        return 0.0;
    }
    let m = crate::volume::gradient::max_magnitude(vol, t, params.quality.gradient);
    // The same f32 rescaling as `Scene::set_params` applies to the field's maximum.
    let inv = 1.0 / world_scale_of(vol.extent()) as f32;
    (m * inv) as f64
}

/// The eye of a view of `vol`'s box in its continuous voxel coordinates (what
/// [`Scene::voxel_coords_of`] gives for `view.eye`), without preparing a scene.
pub fn voxel_coords_in(vol: &Volume, x: V3) -> V3 {
    let e = vol.extent();
    let (half, s) = (half_extents_of(e), world_scale_of(e));
    DVec3::from([0, 1, 2].map(|k| (x[k] + half[k]) / (vol.spacing[k] * s)))
}
