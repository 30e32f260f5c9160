//! The uniform block of the ray marcher. Keep in sync with `struct Uniforms` in
//! `shaders/lib/common.wgsl`; a test checks the size against naga's layout of the WGSL struct.

use crate::render::params::{Projection, RenderParams};
use crate::render::scene::Scene;

#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct Uniforms {
    pub eye: [f32; 4],
    pub forward: [f32; 4],
    pub right: [f32; 4],
    pub up: [f32; 4],
    pub half_ds: [f32; 4],
    pub voxel_runit: [f32; 4],
    pub dims_lut: [f32; 4],
    pub image: [f32; 4],
    pub tile: [f32; 4],
    pub lut_range: [f32; 4],
    pub misc: [f32; 4],
    pub background: [f32; 4],
    pub shading: [f32; 4],
    pub light_count: [f32; 4],
    pub lights: [[f32; 4]; 8],
    pub boundary: [f32; 4],
    pub silhouette: [f32; 4],
    pub bcolor: [f32; 4],
    pub distance: [f32; 4],
    pub c_b: [f32; 4],
    pub tone: [f32; 4],
    pub halo: [f32; 4],
    pub halo_color: [f32; 4],
    pub tf2d: [f32; 4],
    pub scatter: [f32; 4],
    pub preint: [f32; 4],
    pub value_map: [f32; 4],
    pub path: [f32; 4],
    pub rows: [f32; 4],
    pub clip_lo: [f32; 4],
    pub clip_hi: [f32; 4],
    pub clip_planes: [[f32; 4]; 6],
}

fn v4(a: impl Into<[f64; 3]>, w: f64) -> [f32; 4] {
    let a: [f64; 3] = a.into();
    [a[0] as f32, a[1] as f32, a[2] as f32, w as f32]
}

impl Uniforms {
    /// From the prepared scene and its parameters, for a tile at (x0, y0) of a `width × height`
    /// image whose tile is `tw × th`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        s: &Scene,
        p: &RenderParams,
        table: &super::ClassTable,
        width: usize,
        height: usize,
        x0: usize,
        y0: usize,
        tw: usize,
        th: usize,
    ) -> Uniforms {
        let v = s.view();
        let dims = s.dims();
        let (lo, hi) = s.value_range();
        let il = &p.illustration;
        let mut lights = [[0f32; 4]; 8];
        for (i, (d, inten, c)) in s.lights().iter().take(4).enumerate() {
            lights[2 * i] = v4(*d, *inten);
            lights[2 * i + 1] = v4(*c, 0.0);
        }
        Uniforms {
            eye: v4(v.eye, 0.0),
            forward: v4(v.forward, 0.0),
            right: v4(v.right, 0.0),
            up: v4(v.up, 0.0),
            half_ds: v4(s.half_extents(), s.step()),
            voxel_runit: v4(s.voxel_world(), 1.0 / s.opacity_unit()),
            dims_lut: [dims[0] as f32, dims[1] as f32, dims[2] as f32, table.nv as f32],
            image: [tw as f32, th as f32, v.half_height as f32, v.aspect as f32],
            tile: [x0 as f32, y0 as f32, width as f32, height as f32],
            lut_range: [
                lo as f32,
                hi as f32,
                s.gradient_normaliser() as f32,
                if v.projection == Projection::Orthographic {
                    1.0
                } else {
                    0.0
                },
            ],
            misc: [
                p.quality.early_termination as f32,
                p.optics.isovalue as f32,
                lo as f32,
                hi as f32,
            ],
            background: v4(p.background, if p.transparent_background { 1.0 } else { 0.0 }),
            shading: [
                p.shading.ambient as f32,
                p.shading.diffuse as f32,
                p.shading.specular as f32,
                p.shading.specular_power as f32,
            ],
            light_count: [s.lights().len().min(4) as f32, 0.0, 0.0, 0.0],
            lights,
            boundary: [il.k_gc as f32, il.k_gs as f32, il.k_ge as f32, 0.0],
            silhouette: [il.k_sc as f32, il.k_ss as f32, il.k_se as f32, il.k_oe as f32],
            bcolor: [il.k_bs as f32, il.k_bv as f32, il.k_be as f32, 0.0],
            distance: [il.k_ds as f32, il.k_de as f32, 0.0, 0.0],
            c_b: v4(il.c_b, 0.0),
            tone: [il.k_ta as f32, il.k_td as f32, il.k_ty as f32, il.k_tb as f32],
            halo: [il.halo_strength as f32, 0.0, 0.0, 0.0],
            halo_color: v4(il.halo_color, 0.0),
            tf2d: [table.ng as f32, 0.0, 0.0, 0.0],
            scatter: [p.optics.albedo as f32, super::PHASE_ENTRIES as f32, 0.0, 0.0],
            // R32Float by default; the renderers set the map of an 8- or 16-bit texture.
            value_map: [1.0, 0.0, 0.0, 0.0],
            preint: [
                p.quality.preintegration_size.max(2) as f32,
                (s.step() / s.opacity_unit()) as f32,
                0.0,
                0.0,
            ],
            // The renderer sets the pass (first sample, samples) of multiple scattering.
            path: [
                if p.optics.model == crate::render::params::OpticalModel::MultipleScattering {
                    s.path_majorant() as f32
                } else {
                    0.0
                },
                p.optics.max_bounces as f32,
                0.0,
                0.0,
            ],
            // The crop box and the clip planes (unit normal, offset); a plane not in use keeps
            // everything (normal 0, offset −1e30).
            clip_lo: s.clip_region().map_or([0.0; 4], |c| v4(c.lo, 0.0)),
            clip_hi: s.clip_region().map_or([0.0; 4], |c| v4(c.hi, 0.0)),
            clip_planes: std::array::from_fn(|i| {
                s.clip_region()
                    .and_then(|c| c.planes.get(i))
                    .map_or([0.0, 0.0, 0.0, -1e30], |&(n, off)| v4(n, off))
            }),
            // The order of the ray marcher's rows of 8 × 8 workgroups (`main` in raymarch.wgsl).
            rows: [
                row_stride(th.div_ceil(8) as u32) as f32,
                th.div_ceil(8) as f32,
                0.0,
                0.0,
            ],
        }
    }
}

/// The stride of the order in which the ray marcher's workgroup rows march the image's rows of
/// tiles (row r marches (r · stride) mod `rows`): coprime to `rows`, so every row is marched once,
/// and the nearest such to `rows` / φ, so that any contiguous run of workgroup rows (the share a
/// software GPU's thread takes) is spread evenly over the image.
pub fn row_stride(rows: u32) -> u32 {
    if rows <= 2 {
        return 1;
    }
    let gcd = |mut a: u32, mut b: u32| {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    };
    let ideal = (rows as f64 / 1.618_033_988_749_895).round() as u32;
    (0..rows)
        .flat_map(|d| [ideal.saturating_sub(d), ideal + d])
        .find(|&s| s >= 1 && s < rows && gcd(s, rows) == 1)
        .unwrap_or(1)
}
