//! Camera rays from [`Camera`]: an orbit eye around the target with view-up +z.

use super::params::{Camera, Projection};
use glam::DVec3;

/// A point or direction in the world frame, in f64 (the CPU reference's precision).
pub type V3 = DVec3;

/// `n` turned toward the viewer direction `v` (two-sided lighting).
#[inline]
pub fn facing(n: V3, v: V3) -> V3 {
    if n.dot(v) < 0.0 {
        n * -1.0
    } else {
        n
    }
}

/// The camera's frame and projection, ready to make rays.
#[derive(Clone, Copy, Debug)]
pub struct View {
    pub eye: V3,
    pub forward: V3,
    pub right: V3,
    pub up: V3,
    pub projection: Projection,
    /// tan(fov_y/2) for perspective, half the view height for orthographic.
    pub half_height: f64,
    pub aspect: f64,
}

impl View {
    pub fn new(c: &Camera, width: usize, height: usize) -> View {
        let (a, e) = (
            c.azimuth_deg.to_radians(),
            c.elevation_deg.clamp(-89.999, 89.999).to_radians(),
        );
        let dir = DVec3::new(e.cos() * a.cos(), e.cos() * a.sin(), e.sin());
        let distance = if c.distance.is_finite() && c.distance > 0.0 {
            c.distance
        } else {
            1.0
        };
        let eye = DVec3::from(c.target) + dir * distance;
        let forward = dir * -1.0;
        let right = forward.cross(DVec3::Z).normalize_or(DVec3::Z);
        let up = right.cross(forward);
        let half_height = match c.projection {
            Projection::Perspective => (c.fov_y_deg.clamp(1e-3, 179.0).to_radians() / 2.0).tan(),
            Projection::Orthographic => (c.ortho_height.abs().max(1e-9)) / 2.0,
        };
        View {
            eye,
            forward,
            right,
            up,
            projection: c.projection,
            half_height,
            aspect: width as f64 / height.max(1) as f64,
        }
    }

    /// The ray through pixel centre (px, py) of a `width × height` image (py = 0 at the top):
    /// origin and unit direction.
    pub fn ray(&self, px: f64, py: f64, width: usize, height: usize) -> (V3, V3) {
        let x = (2.0 * (px + 0.5) / width as f64 - 1.0) * self.aspect;
        let y = 1.0 - 2.0 * (py + 0.5) / height as f64;
        match self.projection {
            Projection::Perspective => {
                let d = self.forward + ((self.right * (x * self.half_height)) + (self.up * (y * self.half_height)));
                (self.eye, d.normalize_or(DVec3::Z))
            }
            Projection::Orthographic => {
                let o = self.eye + ((self.right * (x * self.half_height)) + (self.up * (y * self.half_height)));
                (o, self.forward)
            }
        }
    }

    /// Where world point `p` appears: normalised device coordinates (x right, y up, each −1 to 1
    /// across the image), the inverse of [`View::ray`]; `None` at or behind a perspective eye.
    pub fn project(&self, p: V3) -> Option<[f64; 2]> {
        let d = p - self.eye;
        let (x, y) = (d.dot(self.right), d.dot(self.up));
        match self.projection {
            Projection::Perspective => {
                let z = d.dot(self.forward);
                (z > 1e-9).then(|| [x / (z * self.half_height * self.aspect), y / (z * self.half_height)])
            }
            Projection::Orthographic => Some([x / (self.half_height * self.aspect), y / self.half_height]),
        }
    }

    /// A view-space direction (x right, y up, z toward the eye) in world space.
    pub fn to_world(&self, d: V3) -> V3 {
        (((self.right * d[0]) + (self.up * d[1])) + (self.forward * (-d[2]))).normalize_or(DVec3::Z)
    }
}

/// Entry and exit distances of a ray through the box [-half, half]; `None` if it misses.
pub fn intersect_box(o: V3, d: V3, half: V3) -> Option<(f64, f64)> {
    slabs(o, d, -half, half, 0.0, f64::INFINITY)
}

/// The part of the ray o + t·d, t ∈ [t0, t1], inside the box [lo, hi] (the slab method; an axis
/// the ray runs parallel to keeps all or nothing).
fn slabs(o: V3, d: V3, lo: V3, hi: V3, mut t0: f64, mut t1: f64) -> Option<(f64, f64)> {
    for k in 0..3 {
        if d[k].abs() < 1e-300 {
            if o[k] < lo[k] || o[k] > hi[k] {
                return None;
            }
        } else {
            let (a, b) = ((lo[k] - o[k]) / d[k], (hi[k] - o[k]) / d[k]);
            t0 = t0.max(a.min(b));
            t1 = t1.min(a.max(b));
        }
    }
    (t1 > t0).then_some((t0, t1))
}

/// A frame's clip region in the world frame: the crop box and the kept half-spaces (unit
/// normals), as [`crate::render::params::Clip`] describes them for a box of half extents `half`.
#[derive(Clone, Debug, PartialEq)]
pub struct ClipRegion {
    pub lo: V3,
    pub hi: V3,
    pub planes: Vec<(V3, f64)>,
}

impl ClipRegion {
    pub fn new(clip: &crate::render::params::Clip, half: V3) -> ClipRegion {
        let at = |k: usize, u: f64| -half[k] + 2.0 * half[k] * u;
        ClipRegion {
            lo: DVec3::from([0, 1, 2].map(|k| at(k, clip.crop[k][0]))),
            hi: DVec3::from([0, 1, 2].map(|k| at(k, clip.crop[k][1]))),
            planes: clip
                .planes
                .iter()
                .filter_map(|q| {
                    let n = DVec3::from(q.normal);
                    let m = n.length();
                    (m > 0.0 && m.is_finite()).then(|| (n / m, q.offset / m))
                })
                .collect(),
        }
    }

    /// The part [a, b] of the ray o + t·d, t ∈ [t0, t1], inside the region, if any.
    pub fn interval(&self, o: V3, d: V3, t0: f64, t1: f64) -> Option<(f64, f64)> {
        let (mut a, mut b) = slabs(o, d, self.lo, self.hi, t0, t1)?;
        for &(n, off) in &self.planes {
            // n·(o + t d) ≥ off.
            let (nd, no) = (n.dot(d), n.dot(o));
            if nd.abs() < 1e-300 {
                if no < off {
                    return None;
                }
            } else if nd > 0.0 {
                a = a.max((off - no) / nd);
            } else {
                b = b.min((off - no) / nd);
            }
        }
        (b > a).then_some((a, b))
    }

    /// Whether a point is kept.
    pub fn contains(&self, x: V3) -> bool {
        (0..3).all(|k| x[k] >= self.lo[k] && x[k] <= self.hi[k]) && self.planes.iter().all(|&(n, off)| n.dot(x) >= off)
    }
}
