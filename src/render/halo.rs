//! The view-dependent halo field of Rheingans & Ebert's feature halos (SPEC §6.1), prepared with
//! the scene for every renderer.

use crate::optics::{self, illustration as il};
use crate::render::camera::V3;
use crate::render::scene::*;
use glam::DVec3;
use rayon::prelude::*;

impl Scene {
    /// The halo field h_i at every voxel for the current view (SPEC §6.1), over a window of
    /// `halo_radius_voxels`. The view vector is the camera's central one.
    pub(in crate::render) fn halo_field(&self) -> Vec<f32> {
        let il = &self.params.illustration;
        let Some(g) = self.grads.as_ref() else {
            return vec![0.0; self.values.len()];
        };
        let [nx, ny, nz] = self.dims;
        let r = il.halo_radius_voxels.clamp(1, 8) as isize;
        let v = self.view.forward * -1.0;
        let gn = self.gnorm;
        let (k_hpe, k_hse) = (il.k_hpe, il.k_hse);
        // Per voxel as a neighbour: its unit gradient, normalised magnitude, and the factors of
        // `il::halo_neighbour` that do not depend on the offset, (1 − n·V)^k_hse · |∇f|
        // (0 where |∇f| = 0, which contributes nothing).
        //
        // The weight |∇f_n| is ours, not in SPEC §6.1's h_n. SPEC calls h_n "the maximum
        // potential halo contribution of neighbour n" and halos darken the space "just around
        // strong features": h_n depends on the neighbour's gradient direction alone, so without
        // a measure of how strong the neighbour is, every voxel with any gradient at all (noise
        // in a homogeneous region, a CT's soft tissue) would contribute its full potential and
        // halos would cover the whole volume. Weighted by the normalised magnitude, h_n is that
        // potential realised in proportion to the feature's strength: at the strongest
        // boundary (|∇f_n| = 1) it is SPEC's h_n exactly, and SPEC's oracle (one neighbour at
        // distance 1 pointing at P_i, ⟂ V, |∇f(P_i)| = 0 ⇒ h_i = 1) holds there.
        let unit: Vec<(V3, f64, f64)> = g
            .data
            .par_iter()
            .map(|q| {
                let q = DVec3::new(q[0] as f64, q[1] as f64, q[2] as f64);
                let m = q.dot(q).sqrt();
                if m > 0.0 {
                    let (n, gm) = ((q * (1.0 / m)), (m / gn).clamp(0.0, 1.0));
                    let w = if gm > 0.0 {
                        optics::safe_pow((1.0 - n.dot(v)).clamp(0.0, 1.0), k_hse) * gm
                    } else {
                        0.0
                    };
                    (n, gm, w)
                } else {
                    (DVec3::ZERO, 0.0, 0.0)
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
                    let d = DVec3::new(
                        -(dx as f64) * self.voxel_world[0],
                        -(dy as f64) * self.voxel_world[1],
                        -(dz as f64) * self.voxel_world[2],
                    );
                    let r2 = d.dot(d);
                    offsets.push((
                        [dx, dy, dz],
                        dx + nx as isize * (dy + ny as isize * dz),
                        (d * (1.0 / r2.sqrt())),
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
                    let toward = nn.dot(*dir);
                    if toward <= 0.0 && skip_away {
                        continue;
                    }
                    sum += optics::safe_pow(toward.clamp(0.0, 1.0), k_hpe) * w * inv_r2;
                }
                il::halo(sum * vw2, unit[i].1) as f32
            })
            .collect()
    }
}
