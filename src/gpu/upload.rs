//! A scene's data on the device: the values texture in the samples' own width where that is exact,
//! the packed values buffer, gradients and halo field, each uploaded once per scene and kept.

use super::features::{Feature, Features, Unsupported};
use super::*;
use crate::render::scene::Scene;
use rayon::prelude::*;
use wgpu::util::DeviceExt;

/// The scene's textures on the device: values and (when a term needs them) gradients, uploaded
/// again only when the samples change; the halo field, which follows the view, every frame.
#[derive(Default)]
pub struct Volumes {
    /// (scene id, gradients present, forced f32) → values and gradient views.
    uploaded: Option<((u64, bool, bool), Uploaded)>,
    /// Upload every volume as R32Float (to compare with the native widths).
    pub force_f32: bool,
    /// The scene's min/max bricks for empty-space skipping, by scene id.
    bricks: Option<(u64, crate::volume::bricks::BrickGrid)>,
    /// (scene id, sample width) → the packed values buffer, its sample width and its map.
    packed: Option<((u64, u32), PackedBuffer)>,
    /// The brick pool, for a volume over the 3D texture limit or the budget (`bricked`).
    pub pool: super::bricked::Bricks,
    /// Draw every volume through the brick pool (to compare it with the monolithic textures).
    pub force_bricks: bool,
}

/// The packed values buffer on the device, its sample width and its map to data units.
pub type PackedBuffer = (wgpu::Buffer, u32, (f32, f32));

/// A scene's volume textures on the device.
#[derive(Clone)]
pub struct Uploaded {
    pub values: wgpu::TextureView,
    /// The values texture's format: R8Unorm or R16Unorm for 8- and 16-bit samples (where the
    /// device has R16Unorm), else R32Float.
    pub format: wgpu::TextureFormat,
    /// data = a·texel + b, the map from a texel read back to data units.
    pub value_map: (f32, f32),
    /// RGBA32Float: the gradient in xyz, the value in data units in w.
    pub grads: Option<wgpu::TextureView>,
    pub halos: Option<wgpu::TextureView>,
}

/// The values texture for a scene on a device: 8- and 16-bit samples in their own width (a half
/// or a quarter of the memory and bandwidth of R32Float), with the map back to data units; f32
/// otherwise, or everywhere with `force_f32` or [`GpuOptions::upload_f32`]. Where the texture units reconstruct
/// (exact on f32) but are not exact on the narrow format, f32 keeps both speed and exactness.
pub fn values_texel(ctx: &GpuContext, scene: &Scene, force_f32: bool) -> (wgpu::TextureFormat, Vec<u8>, (f32, f32)) {
    let format = values_format(ctx, scene, force_f32);
    match scene.stored_width() {
        Some(w) if format != wgpu::TextureFormat::R32Float => {
            let (a, b) = w.texel_map();
            let bytes: Vec<u8> = if w.bits == 8 {
                scene.values().iter().map(|&v| w.code(v) as u8).collect()
            } else {
                scene
                    .values()
                    .iter()
                    .flat_map(|&v| (w.code(v) as u16).to_le_bytes())
                    .collect()
            };
            (format, bytes, (a as f32, b as f32))
        }
        _ => (
            wgpu::TextureFormat::R32Float,
            bytemuck::cast_slice(scene.values()).to_vec(),
            (1.0, 0.0),
        ),
    }
}

/// The values texture's format for a scene on a device (see [`values_texel`]).
pub fn values_format(ctx: &GpuContext, scene: &Scene, force_f32: bool) -> wgpu::TextureFormat {
    let forced = ctx.uploads_f32(force_f32);
    let filter_ok = |exact: bool| !ctx.exact_filtering || exact;
    match scene.stored_width() {
        Some(w) if !forced && w.bits == 8 && filter_ok(ctx.exact_unorm.0) => wgpu::TextureFormat::R8Unorm,
        Some(w) if !forced && w.bits == 16 && ctx.norm16 && filter_ok(ctx.exact_unorm.1) => {
            wgpu::TextureFormat::R16Unorm
        }
        _ => wgpu::TextureFormat::R32Float,
    }
}

/// A scene's samples as the ray marcher's packed values buffer holds them (`packed_value` in
/// shaders/lib/sample.wgsl), one 32-bit word per voxel, x fastest: for 8-bit samples the codes at
/// (x, y), (x + 1, y), (x, y + 1) and (x + 1, y + 1) of the voxel's slice, low byte first, so
/// that a trilinear sample takes two loads; for 16-bit samples the codes at x and x + 1 (four
/// loads); otherwise the f32 value (eight loads). Neighbours past a face repeat the face's
/// sample (clamp to edge). data = code·a + b with (a, b) the map returned beside the width.
#[derive(Clone, Debug, PartialEq)]
pub struct PackedValues {
    pub words: Vec<u32>,
    /// 8, 16 or 32 (f32).
    pub bits: u32,
    pub map: (f32, f32),
}

/// The sample width [`packed_values`] packs a scene in: 8, 16 or 32 (f32, also wherever
/// `force_f32` asks for it; pass [`GpuOptions::upload_f32`] in it as for the values texture).
pub fn packed_values_bits(scene: &Scene, force_f32: bool) -> u32 {
    match scene.stored_width() {
        Some(w) if !force_f32 && (w.bits == 8 || w.bits == 16) => w.bits,
        _ => 32,
    }
}

pub fn packed_values(scene: &Scene, force_f32: bool) -> PackedValues {
    let [nx, ny, nz] = scene.dims();
    let v = scene.values();
    let at = |x: usize, y: usize, z: usize| v[x.min(nx - 1) + nx * (y.min(ny - 1) + ny * z)];
    let mut words = Vec::with_capacity(v.len());
    match scene.stored_width() {
        Some(w) if packed_values_bits(scene, force_f32) != 32 => {
            let code = |x, y, z| w.code(at(x, y, z));
            for z in 0..nz {
                for y in 0..ny {
                    for x in 0..nx {
                        words.push(if w.bits == 8 {
                            code(x, y, z)
                                | code(x + 1, y, z) << 8
                                | code(x, y + 1, z) << 16
                                | code(x + 1, y + 1, z) << 24
                        } else {
                            code(x, y, z) | code(x + 1, y, z) << 16
                        });
                    }
                }
            }
            let (a, b) = w.texel_map();
            PackedValues {
                words,
                bits: w.bits,
                map: ((a / w.max_code()) as f32, b as f32),
            }
        }
        _ => PackedValues {
            words: v.iter().map(|x| x.to_bits()).collect(),
            bits: 32,
            map: (1.0, 0.0),
        },
    }
}

/// Whether a frame of feature set `f` reads its values from the packed buffer on this device:
/// where the device wants it for this volume ([`GpuContext::packed_values`]), for trilinear reconstruction of
/// interpolated values (tricubic and pre-classified samples load single voxels from the
/// texture), and where one word a voxel fits the device's storage-buffer limits. `force_f32` (or
/// [`GpuOptions::upload_f32`]) as for [`packed_values_bits`].
pub fn packed_applies(ctx: &GpuContext, scene: &Scene, f: &Features, force_f32: bool) -> bool {
    let force_f32 = ctx.uploads_f32(force_f32);
    let bytes = 4 * scene.values().len() as u64;
    let limits = ctx.device.limits();
    let wanted = match ctx.packed_values {
        PackedUse::Never => false,
        PackedUse::EightBit => packed_values_bits(scene, force_f32) == 8,
        PackedUse::Always => true,
    };
    wanted
        && !f.has(Feature::TRICUBIC)
        && !f.has(Feature::CLASS_PRE)
        && bytes <= limits.max_storage_buffer_binding_size
        && bytes <= limits.max_buffer_size
}

impl Volumes {
    /// The values, gradient and halo textures of `scene` for the features `f`.
    pub fn ensure(&mut self, ctx: &GpuContext, scene: &Scene, f: &Features) -> Result<Uploaded, GpuError> {
        let dims = scene.dims();
        let limit = ctx.texture_limit_3d();
        if scene.stream().is_some() {
            // Only the ray marcher's brick pool reads a streamed scene's samples.
            return Err(GpuError::Unsupported(Unsupported(format!("one texture of a volume of {} × {} × {} voxels streamed from its file (its prepared scene is over the memory budget); the ray marcher draws it through its brick pool", dims[0], dims[1], dims[2]))));
        }
        if dims.iter().any(|&d| d > limit) {
            // Refused before wgpu would panic on the texture (the ray marcher bricks such a
            // volume instead, `bricked`); a caller falls back to the CPU.
            return Err(GpuError::Unsupported(Unsupported(format!("a volume of {} × {} × {} voxels: this GPU's 3D textures hold at most {limit} a side; use --renderer gpu (the ray marcher bricks it) or cpu", dims[0], dims[1], dims[2]))));
        }
        let dev = &ctx.device;
        let size = wgpu::Extent3d {
            width: dims[0] as u32,
            height: dims[1] as u32,
            depth_or_array_layers: dims[2] as u32,
        };
        let make = |label: &str, format: wgpu::TextureFormat, data: &[u8]| -> wgpu::TextureView {
            dev.create_texture_with_data(
                &ctx.queue,
                &wgpu::TextureDescriptor {
                    label: Some(label),
                    size,
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D3,
                    format,
                    usage: wgpu::TextureUsages::TEXTURE_BINDING,
                    view_formats: &[],
                },
                wgpu::util::TextureDataOrder::LayerMajor,
                data,
            )
            .create_view(&wgpu::TextureViewDescriptor::default())
        };
        let key = (scene.id(), f.has(Feature::GRADIENTS), self.force_f32);
        if self.uploaded.as_ref().map(|u| u.0) != Some(key) {
            let (format, bytes, value_map) = values_texel(ctx, scene, self.force_f32);
            let values = make("values", format, &bytes);
            // The gradient in xyz and the value (data units) in w: a shaded sample reads both with
            // one trilinear sample (`value_and_gradient` in shaders/lib/sample.wgsl).
            let grads = f.has(Feature::GRADIENTS).then(|| {
                let g = scene.gradients().map(|g| g.data.as_slice());
                let texels: Vec<[f32; 4]> = scene
                    .values()
                    .par_iter()
                    .enumerate()
                    .map(|(i, &v)| g.map_or([0.0, 0.0, 0.0, v], |g| [g[i][0], g[i][1], g[i][2], v]))
                    .collect();
                make(
                    "gradients",
                    wgpu::TextureFormat::Rgba32Float,
                    bytemuck::cast_slice(&texels),
                )
            });
            self.uploaded = Some((
                key,
                Uploaded {
                    values,
                    format,
                    value_map,
                    grads,
                    halos: None,
                },
            ));
        }
        let halos = f.has(Feature::HALOS).then(|| {
            let h = scene
                .halo()
                .map(|h| h.to_vec())
                .unwrap_or_else(|| vec![0.0; scene.values().len()]);
            make("halos", wgpu::TextureFormat::R32Float, bytemuck::cast_slice(&h))
        });
        Ok(Uploaded {
            halos,
            ..self.uploaded.as_ref().expect("uploaded above").1.clone()
        })
    }
}

impl Volumes {
    /// The packed values buffer of `scene` where the frame reads it ([`packed_applies`]), with
    /// its sample width and map; built again only when the samples change.
    pub fn packed(&mut self, ctx: &GpuContext, scene: &Scene, f: &Features) -> Option<PackedBuffer> {
        if !packed_applies(ctx, scene, f, self.force_f32) {
            return None;
        }
        let force_f32 = ctx.uploads_f32(self.force_f32);
        let key = (scene.id(), packed_values_bits(scene, force_f32));
        if self.packed.as_ref().map(|q| q.0) != Some(key) {
            let q = packed_values(scene, force_f32);
            let buf = ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("packed values"),
                contents: bytemuck::cast_slice(&q.words),
                usage: wgpu::BufferUsages::STORAGE,
            });
            self.packed = Some((key, (buf, q.bits, q.map)));
        }
        self.packed.as_ref().map(|q| q.1.clone())
    }

    /// The empty-space-skipping buffer for this frame's transfer function ([`occupancy_bits`]),
    /// in a uniform buffer where `uniform` and [`skip_uniform`] allow, and whether it is, or `None`
    /// where too few bricks are empty for skipping to pay.
    pub fn occupancy(
        &mut self,
        ctx: &GpuContext,
        scene: &Scene,
        lut: &[[f32; 4]],
        uniform: bool,
    ) -> Option<(wgpu::Buffer, bool)> {
        if self.bricks.as_ref().map(|b| b.0) != Some(scene.id()) {
            self.bricks = Some((scene.id(), skip_bricks(scene)));
        }
        let grid = &self.bricks.as_ref().expect("built above").1;
        let (lo, hi) = scene.value_range();
        let occ = occupancy(grid, lut, lo, hi);
        if empty_fraction(&occ) < SKIP_WORTHWHILE {
            return None;
        }
        let mut words = occupancy_bits(&occ);
        let uniform = uniform && skip_uniform(ctx, occ.len());
        if uniform {
            words.resize(SKIP_UNIFORM_WORDS, 0);
        }
        let usage = if uniform {
            wgpu::BufferUsages::UNIFORM
        } else {
            wgpu::BufferUsages::STORAGE
        };
        Some((
            ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("occupancy"),
                contents: bytemuck::cast_slice(&words),
                usage,
            }),
            uniform,
        ))
    }
}
