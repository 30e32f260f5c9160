//! Smoothing filters of SPEC §9: the 3D bilateral filter (Tomasi & Manduchi) evaluated directly,
//! and MLCA smoothing (multi-linear centroid averaging, as in the Bajaj lab's PEDetection code).
//! Both write to a separate output buffer (never in place) and return f32 volumes in data units.

use super::{Sample, Volume, VolumeError, VoxelData};
use rayon::prelude::*;

/// The largest bilateral window radius accepted (the cost grows as (2R + 1)³).
pub const MAX_RADIUS: usize = 8;

/// Parameters of the bilateral filter.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bilateral {
    /// Spatial sigma in voxels (> 0).
    pub sigma_spatial: f64,
    /// Range sigma in data units (> 0; `f64::INFINITY` gives a Gaussian blur).
    pub sigma_range: f64,
    /// Window radius in voxels (1 ..= MAX_RADIUS).
    pub radius: usize,
}

impl Default for Bilateral {
    /// VolMagick's defaults (SPEC §9.2): σ_d = 1.5, σ_r = 200, R = 2.
    fn default() -> Self {
        Bilateral {
            sigma_spatial: 1.5,
            sigma_range: 200.0,
            radius: 2,
        }
    }
}

fn f32_volume(vol: &Volume, name: &str, data: Vec<f32>) -> Volume {
    let mut out = Volume::new(
        format!("{} ({name})", vol.name),
        vol.dims,
        1,
        VoxelData::F32(data.into()),
    );
    out.spacing = vol.spacing;
    out.origin = vol.origin;
    out.axes = vol.axes;
    out.value_unit = vol.value_unit.clone();
    out.spacing_unit = vol.spacing_unit.clone();
    out
}

fn timestep_f32(vol: &Volume, t: usize) -> Vec<f32> {
    let n = vol.voxel_count();
    let (s, o) = (vol.value_scale, vol.value_offset);
    crate::with_samples!(&vol.data, v => v[t * n..(t + 1) * n].par_iter().map(|x| (x.to_f64() * s + o) as f32).collect())
}

/// Applies the bilateral filter to timestep `t`. Neighbours outside the volume are left out of the
/// window (the centre always has weight 1, so the denominator is ≥ 1). NaN samples pass through
/// unchanged and never enter a neighbour's sum.
pub fn bilateral(vol: &Volume, t: usize, p: Bilateral) -> Result<Volume, VolumeError> {
    let name = format!("{}: bilateral", vol.name);
    if !(p.sigma_spatial.is_finite() && p.sigma_spatial > 0.0) {
        return Err(VolumeError::field(
            &name,
            "sigma_spatial",
            "a finite value > 0",
            p.sigma_spatial,
        ));
    }
    if !(p.sigma_range > 0.0) {
        return Err(VolumeError::field(&name, "sigma_range", "a value > 0", p.sigma_range));
    }
    if !(1..=MAX_RADIUS).contains(&p.radius) {
        return Err(VolumeError::field(
            &name,
            "radius",
            format!("1 to {MAX_RADIUS}"),
            p.radius,
        ));
    }
    let src = timestep_f32(vol, t);
    let [nx, ny, nz] = vol.dims;
    let r = p.radius as isize;
    let inv2d = 1.0 / (2.0 * p.sigma_spatial * p.sigma_spatial);
    let inv2r = if p.sigma_range.is_finite() {
        1.0 / (2.0 * p.sigma_range * p.sigma_range)
    } else {
        0.0
    };
    let mut spatial = Vec::new();
    for dz in -r..=r {
        for dy in -r..=r {
            for dx in -r..=r {
                spatial.push(((dx, dy, dz), (-((dx * dx + dy * dy + dz * dz) as f64) * inv2d).exp()));
            }
        }
    }
    let mut out = vec![0f32; src.len()];
    out.par_chunks_mut(nx * ny).enumerate().for_each(|(z, slab)| {
        for y in 0..ny {
            for x in 0..nx {
                let c = src[x + nx * (y + ny * z)] as f64;
                if !c.is_finite() {
                    slab[x + nx * y] = c as f32;
                    continue;
                }
                let (mut num, mut den) = (0.0f64, 0.0f64);
                for &((dx, dy, dz), ws) in &spatial {
                    let (xx, yy, zz) = (x as isize + dx, y as isize + dy, z as isize + dz);
                    if xx < 0 || yy < 0 || zz < 0 || xx >= nx as isize || yy >= ny as isize || zz >= nz as isize {
                        continue;
                    }
                    let f = src[xx as usize + nx * (yy as usize + ny * zz as usize)] as f64;
                    if !f.is_finite() {
                        continue;
                    }
                    let w = ws * (-(f - c) * (f - c) * inv2r).exp();
                    num += w * f;
                    den += w;
                }
                slab[x + nx * y] = (num / den) as f32;
            }
        }
    });
    Ok(f32_volume(vol, "bilateral", out))
}

/// MLCA smoothing of timestep `t`, `iterations` times: each cell takes the mean of its 8 corners,
/// then each interior vertex the mean of its 8 incident cells; boundary vertices are unchanged.
/// In the interior this is the 27-tap kernel (1,2,1)⊗(1,2,1)⊗(1,2,1)/64; linear fields are
/// invariant.
pub fn mlca(vol: &Volume, t: usize, iterations: usize) -> Volume {
    let mut cur = timestep_f32(vol, t);
    let [nx, ny, nz] = vol.dims;
    if nx < 3 || ny < 3 || nz < 3 {
        return f32_volume(vol, "MLCA", cur);
    }
    let (cx, cy, cz) = (nx - 1, ny - 1, nz - 1);
    let mut cells = vec![0f32; cx * cy * cz];
    for _ in 0..iterations {
        cells.par_chunks_mut(cx * cy).enumerate().for_each(|(k, slab)| {
            for j in 0..cy {
                for i in 0..cx {
                    let mut s = 0.0;
                    for (a, b, c) in CORNERS {
                        s += cur[(i + a) + nx * ((j + b) + ny * (k + c))];
                    }
                    slab[i + cx * j] = s * 0.125;
                }
            }
        });
        let mut next = cur.clone();
        next.par_chunks_mut(nx * ny).enumerate().for_each(|(z, slab)| {
            if z == 0 || z == nz - 1 {
                return;
            }
            for y in 1..ny - 1 {
                for x in 1..nx - 1 {
                    let mut s = 0.0;
                    for (a, b, c) in CORNERS {
                        s += cells[(x - 1 + a) + cx * ((y - 1 + b) + cy * (z - 1 + c))];
                    }
                    slab[x + nx * y] = s * 0.125;
                }
            }
        });
        cur = next;
    }
    f32_volume(vol, "MLCA", cur)
}

const CORNERS: [(usize, usize, usize); 8] = [
    (0, 0, 0),
    (1, 0, 0),
    (0, 1, 0),
    (1, 1, 0),
    (0, 0, 1),
    (1, 0, 1),
    (0, 1, 1),
    (1, 1, 1),
];
