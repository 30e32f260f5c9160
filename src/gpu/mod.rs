//! The GPU layer (wgpu, no egui): the device, shader composition, the uniform mirror and the
//! compute ray marcher with headless readback. The CLI and tests own their own device; so does the
//! studio's render worker, whose images the window's device shows through egui-wgpu's paint
//! callback ([`display`]).

pub mod compose;
pub mod display;
pub mod slicer;
pub mod uniforms;

use crate::render::cpu::Scene;
use crate::render::params::{RenderParams, TransferKind};
use crate::render::Image;
use compose::{Features, Unsupported};
use rayon::prelude::*;
use std::collections::HashMap;
use wgpu::util::DeviceExt;

#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no GPU adapter found ({0}). On Debian/Ubuntu install a software Vulkan driver with \
         `apt-get install mesa-vulkan-drivers`, or use --renderer cpu"
    )]
    NoAdapter(String),
    #[error("the GPU device could not be created: {0}")]
    Device(String),
    #[error(transparent)]
    Unsupported(#[from] Unsupported),
    #[error("GPU readback failed: {0}")]
    Readback(String),
}

/// A device and queue, with the adapter's description.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter_info: wgpu::AdapterInfo,
    /// Whether the renderers reconstruct with the texture units' trilinear filter
    /// (`textureSampleLevel`) instead of eight loads weighted in the shader: only where the
    /// device filters 32-bit floats and a probe at start-up found its weights exact (lavapipe's
    /// are f32; most hardware keeps 8 fractional bits, 100× the error the GPU-vs-CPU tests
    /// allow). `VOLSTUDIO_FILTER=manual` forces the shader's own filter.
    pub exact_filtering: bool,
    /// The linear, clamp-to-edge sampler of that filter.
    pub linear: wgpu::Sampler,
    /// Which volumes the ray marcher reads interpolated values of from a packed storage buffer
    /// ([`packed_values`]) instead of the values texture.
    pub packed_values: PackedUse,
    /// Whether R16Unorm textures are available (TEXTURE_FORMAT_16BIT_NORM).
    pub norm16: bool,
    /// Whether the texture filter is exact on R8Unorm and on R16Unorm textures too (probed
    /// where it is on R32Float).
    pub exact_unorm: (bool, bool),
}

/// Where the packed values buffer replaces the values texture ([`GpuContext::packed_values`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PackedUse {
    /// Never (hardware devices: their texture units filter).
    Never,
    /// For 8-bit samples, the default on CPU devices (lavapipe): two word loads a sample, where
    /// a texture sample there is a long software routine reading four cache lines. Measured on
    /// lavapipe, 256³ volumes: 25–35 % less GPU time a frame at 512² with early termination
    /// (bench-ml; the bonsai under ct-bone unshaded: 22 %), nothing beyond noise on volumes that
    /// fit the caches; 16-bit and f32 packings gained nothing on a small volume, or lost.
    EightBit,
    /// For every volume (`VOLSTUDIO_FILTER=packed`; `=texture` or `=manual`: never).
    Always,
}

impl GpuContext {
    /// Prefers a hardware adapter and falls back to a software one (lavapipe);
    /// `VOLSTUDIO_ADAPTER=hardware|software` forces one.
    pub fn new() -> Result<GpuContext, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::PRIMARY,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let want = std::env::var("VOLSTUDIO_ADAPTER")
            .unwrap_or_default()
            .to_ascii_lowercase();
        let adapters: Vec<wgpu::Adapter> = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::PRIMARY));
        let is_software = |a: &wgpu::Adapter| a.get_info().device_type == wgpu::DeviceType::Cpu;
        let pick = match want.as_str() {
            "software" => adapters.into_iter().find(is_software),
            "hardware" => adapters.into_iter().find(|a| !is_software(a)),
            _ => {
                let mut v = adapters;
                v.sort_by_key(|a| is_software(a));
                v.into_iter().next()
            }
        };
        let adapter = pick.ok_or_else(|| {
            GpuError::NoAdapter(if want.is_empty() {
                "none at all".into()
            } else {
                format!("none of kind {want:?}")
            })
        })?;
        let adapter_info = adapter.get_info();
        let limits = wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits());
        let limits = wgpu::Limits {
            max_storage_buffer_binding_size: adapter.limits().max_storage_buffer_binding_size,
            max_buffer_size: adapter.limits().max_buffer_size,
            max_uniform_buffer_binding_size: adapter
                .limits()
                .max_uniform_buffer_binding_size
                .max(limits.max_uniform_buffer_binding_size),
            ..limits
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("volstudio"),
            required_limits: limits,
            required_features: adapter.features()
                & (wgpu::Features::FLOAT32_FILTERABLE
                    | wgpu::Features::TEXTURE_FORMAT_16BIT_NORM
                    | wgpu::Features::TIMESTAMP_QUERY),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device(e.to_string()))?;
        let linear = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("linear clamp"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let norm16 = device.features().contains(wgpu::Features::TEXTURE_FORMAT_16BIT_NORM);
        let filter = std::env::var("VOLSTUDIO_FILTER")
            .unwrap_or_default()
            .to_ascii_lowercase();
        let packed_values = match filter.as_str() {
            "packed" => PackedUse::Always,
            "texture" | "manual" => PackedUse::Never,
            _ if adapter_info.device_type == wgpu::DeviceType::Cpu => PackedUse::EightBit,
            _ => PackedUse::Never,
        };
        let mut ctx = GpuContext {
            device,
            queue,
            adapter_info,
            exact_filtering: false,
            linear,
            packed_values,
            norm16,
            exact_unorm: (false, false),
        };
        let forced_manual = filter == "manual";
        if !forced_manual && ctx.device.features().contains(wgpu::Features::FLOAT32_FILTERABLE) {
            ctx.exact_filtering = filter_error(&ctx).is_ok_and(|e| e < FILTER_EXACT);
            if ctx.exact_filtering {
                let exact = |f| filter_error_of(&ctx, f).is_ok_and(|e| e < FILTER_EXACT);
                ctx.exact_unorm = (
                    exact(wgpu::TextureFormat::R8Unorm),
                    ctx.norm16 && exact(wgpu::TextureFormat::R16Unorm),
                );
            }
        }
        Ok(ctx)
    }
}

/// The largest error (in units of the difference between two texels) a trilinear filter may
/// make to count as exact: f32 coordinate rounding, far below 8-bit weights' 1/512.
pub const FILTER_EXACT: f32 = 1e-5;

/// The device's trilinear filter against exact interpolation: the worst error over 256
/// fractions between two texels of an R32Float 3D texture holding 0 and 1.
pub fn filter_error(ctx: &GpuContext) -> Result<f32, GpuError> {
    filter_error_of(ctx, wgpu::TextureFormat::R32Float)
}

/// [`filter_error`] for a texture of `format` (R32Float, R8Unorm or R16Unorm): software
/// rasterisers may filter 8-bit textures with fixed-point weights even where their f32 filter
/// is exact (lavapipe does).
pub fn filter_error_of(ctx: &GpuContext, format: wgpu::TextureFormat) -> Result<f32, GpuError> {
    const SRC: &str = r#"
@group(0) @binding(0) var t: texture_3d<f32>;
@group(0) @binding(1) var s: sampler;
@group(0) @binding(2) var<storage, read_write> o: array<f32>;
@compute @workgroup_size(64)
fn main(@builtin(global_invocation_id) g: vec3<u32>) {
    let f = (f32(g.x) + 0.37) / 256.0;
    // Texel centres of a 2-texel axis sit at 0.25 and 0.75; y and z at a centre.
    o[g.x] = textureSampleLevel(t, s, vec3<f32>(0.25 + 0.5 * f, 0.25, 0.25), 0.0).x - f;
}
"#;
    let dev = &ctx.device;
    let texel = [0f32, 1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0];
    let data: Vec<u8> = match format {
        wgpu::TextureFormat::R8Unorm => texel.iter().map(|&x| (x * 255.0) as u8).collect(),
        wgpu::TextureFormat::R16Unorm => texel
            .iter()
            .flat_map(|&x| ((x * 65535.0) as u16).to_le_bytes())
            .collect(),
        _ => bytemuck::cast_slice(&texel).to_vec(),
    };
    let tex = dev.create_texture_with_data(
        &ctx.queue,
        &wgpu::TextureDescriptor {
            label: Some("filter probe"),
            size: wgpu::Extent3d {
                width: 2,
                height: 2,
                depth_or_array_layers: 2,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D3,
            format,
            usage: wgpu::TextureUsages::TEXTURE_BINDING,
            view_formats: &[],
        },
        wgpu::util::TextureDataOrder::LayerMajor,
        &data,
    );
    let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some("filter probe"),
        source: wgpu::ShaderSource::Wgsl(SRC.into()),
    });
    let pipeline = dev.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some("filter probe"),
        layout: None,
        module: &module,
        entry_point: Some("main"),
        compilation_options: Default::default(),
        cache: None,
    });
    let bytes = 256 * 4;
    let out = dev.create_buffer(&wgpu::BufferDescriptor {
        label: Some("filter probe"),
        size: bytes,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    });
    let staging = dev.create_buffer(&wgpu::BufferDescriptor {
        label: Some("filter probe readback"),
        size: bytes,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let view = tex.create_view(&wgpu::TextureViewDescriptor::default());
    let bg = dev.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("filter probe"),
        layout: &pipeline.get_bind_group_layout(0),
        entries: &[
            wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::TextureView(&view),
            },
            wgpu::BindGroupEntry {
                binding: 1,
                resource: wgpu::BindingResource::Sampler(&ctx.linear),
            },
            wgpu::BindGroupEntry {
                binding: 2,
                resource: out.as_entire_binding(),
            },
        ],
    });
    let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor {
        label: Some("filter probe"),
    });
    {
        let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
            label: Some("filter probe"),
            timestamp_writes: None,
        });
        pass.set_pipeline(&pipeline);
        pass.set_bind_group(0, &bg, &[]);
        pass.dispatch_workgroups(4, 1, 1);
    }
    enc.copy_buffer_to_buffer(&out, 0, &staging, 0, bytes);
    ctx.queue.submit([enc.finish()]);
    let slice = map_read(ctx, &staging)?;
    let data = slice
        .get_mapped_range()
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    let errors: &[f32] = bytemuck::cast_slice(&data);
    // NaN counts as inexact.
    Ok(errors
        .iter()
        .map(|e| if e.is_nan() { f32::INFINITY } else { e.abs() })
        .fold(0.0, f32::max))
}

/// The compute ray marcher: pipelines cached per feature set, volume textures cached per scene
/// (uploaded again only when the samples change; the halo field follows the view).
pub struct RayMarcher {
    pipelines: HashMap<Features, (wgpu::ComputePipeline, wgpu::BindGroupLayout)>,
    pub volumes: Volumes,
    /// A feature whose code is deleted from the WGSL before composition, as in a build that
    /// never had it (the feature-cost benchmark's baseline).
    without: Option<String>,
    /// Skip empty bricks where the frame allows it (on by default; off to measure or check it).
    pub skip_empty: bool,
    /// Whether the classification table goes in a uniform buffer where [`lut_uniform`] allows.
    pub lut_uniform: bool,
    /// Whether the occupancy bits go in a uniform buffer where [`skip_uniform`] allows.
    pub skip_uniform: bool,
    /// The GPU time of the last frame's compute passes from timestamp queries (all tiles
    /// together), where the device has TIMESTAMP_QUERY.
    pub last_gpu_seconds: Option<f64>,
}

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
    packed: Option<((u64, u32), (wgpu::Buffer, u32, (f32, f32)))>,
}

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
/// otherwise, or everywhere with `VOLSTUDIO_UPLOAD=f32`. Where the texture units reconstruct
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

/// Whether `VOLSTUDIO_UPLOAD=f32` asks for every volume in f32 on the device.
pub fn upload_forced_f32() -> bool {
    std::env::var("VOLSTUDIO_UPLOAD").is_ok_and(|v| v.eq_ignore_ascii_case("f32"))
}

/// The values texture's format for a scene on a device (see [`values_texel`]).
pub fn values_format(ctx: &GpuContext, scene: &Scene, force_f32: bool) -> wgpu::TextureFormat {
    let forced = force_f32 || upload_forced_f32();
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
/// shaders/raymarch.wgsl), one 32-bit word per voxel, x fastest: for 8-bit samples the codes at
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
/// `force_f32` or `VOLSTUDIO_UPLOAD=f32` asks for it, as for the values texture).
pub fn packed_values_bits(scene: &Scene, force_f32: bool) -> u32 {
    match scene.stored_width() {
        Some(w) if !(force_f32 || upload_forced_f32()) && (w.bits == 8 || w.bits == 16) => w.bits,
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
/// texture), and where one word a voxel fits the device's storage-buffer limits. `force_f32` as
/// for [`packed_values_bits`].
pub fn packed_applies(ctx: &GpuContext, scene: &Scene, f: &Features, force_f32: bool) -> bool {
    let bytes = 4 * scene.values().len() as u64;
    let limits = ctx.device.limits();
    let wanted = match ctx.packed_values {
        PackedUse::Never => false,
        PackedUse::EightBit => packed_values_bits(scene, force_f32) == 8,
        PackedUse::Always => true,
    };
    wanted
        && !f.has("TRICUBIC")
        && !f.has("CLASS_PRE")
        && bytes <= limits.max_storage_buffer_binding_size
        && bytes <= limits.max_buffer_size
}

/// Voxels per brick edge of the empty-space-skipping grid (keep in sync with `BRICK` in
/// shaders/raymarch.wgsl).
pub const BRICK: usize = 8;

/// Gradient-magnitude entries of a 2D classification table, over normalised |∇f| ∈ [0, 1].
pub const GRADIENT_ENTRIES: usize = 256;
/// The most value entries of a 2D table (a 1D LUT may have more): 1024 × 256 entries are 4 MiB.
pub const MAX_VALUE_ENTRIES_2D: usize = 1024;

/// The most cells of a 1D table, the most `quality.lut_size` a preset may ask for:
/// [`knotted_len`] of them is 147 457 entries (2.25 MiB, a storage buffer).
pub const MAX_LUT_CELLS: usize = 65536;

/// Entries of a knotted table of `n` cells (the shader's `knotted`): the function at the
/// n + 1 cell boundaries, at the knot inside each cell (or at its far boundary where none is),
/// and the knots' positions in their cells, four to an entry.
pub fn knotted_len(n: usize) -> usize {
    2 * n + 1 + n.div_ceil(4)
}

/// The cells a 1D table over [lo, hi] needs for a piecewise-linear function with knots at
/// `knots`: at least `at_least`, and enough that no cell holds two knots (cells no wider than the
/// narrowest gap between two distinct knots inside the range), at most [`MAX_LUT_CELLS`].
pub fn table_cells(knots: impl Iterator<Item = f64>, lo: f64, hi: f64, at_least: usize) -> usize {
    let mut k: Vec<f64> = knots.filter(|v| v.is_finite() && *v >= lo && *v <= hi).collect();
    k.sort_by(|a, b| a.total_cmp(b));
    let gap = k
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|g| *g > 0.0)
        .fold(f64::INFINITY, f64::min);
    // In f64 up to the cap: extreme ranges and gaps overflow any integer. One cell more than the
    // quotient, so that rounding cannot put two knots a gap apart inside one cell.
    let needed = if gap.is_finite() && hi > lo {
        ((hi - lo) / gap).ceil().min(MAX_LUT_CELLS as f64) as usize + 1
    } else {
        1
    };
    needed.max(at_least).clamp(1, MAX_LUT_CELLS)
}

/// A knot closer than this to a cell boundary (in cells) is taken to lie on it: the function is
/// continuous, so the boundary's value differs from the knot's by the slope times at most this.
const KNOT_ON_BOUNDARY: f64 = 1e-6;

/// A piecewise-linear function (`eval` at any value, RGBA) over [lo, hi] as a knotted table of
/// `n` cells ([`knotted_len`] entries): read as the shader's `knotted` does, linearly between a
/// cell's boundaries and the knot inside it, the table reproduces the function exactly (to f32
/// rounding) wherever each cell holds at most one of its knots ([`table_cells`]). Where a cell
/// holds more (a table at [`MAX_LUT_CELLS`]), it keeps the knot farthest from the line between
/// its boundaries. A function curved between its knots (colour interpolated in CIELAB) is read
/// linearly between the table's points.
pub fn knotted(eval: &dyn Fn(f64) -> [f32; 4], knots: &[f64], lo: f64, hi: f64, n: usize) -> Vec<[f32; 4]> {
    let n = n.max(1);
    let span = hi - lo;
    let bounds = boundaries(eval, lo, hi, n);
    // Per cell: the knot kept (its fraction of the cell, its value, its distance from the chord).
    let mut inner: Vec<Option<(f64, [f32; 4], f32)>> = vec![None; n];
    if span > 0.0 {
        for &k in knots.iter().filter(|k| k.is_finite() && **k > lo && **k < hi) {
            let t = (k - lo) / span * n as f64;
            let c = (t.floor() as usize).min(n - 1);
            let p = t - c as f64;
            if p <= KNOT_ON_BOUNDARY || p >= 1.0 - KNOT_ON_BOUNDARY {
                continue;
            }
            let v = eval(k);
            let off = (0..4)
                .map(|i| (v[i] - (bounds[c][i] + (bounds[c + 1][i] - bounds[c][i]) * p as f32)).abs())
                .fold(0.0, f32::max);
            if inner[c].is_none_or(|(_, _, o)| off > o) {
                inner[c] = Some((p, v, off));
            }
        }
    }
    let mut out = bounds.clone();
    out.extend((0..n).map(|c| inner[c].map_or(bounds[c + 1], |(_, v, _)| v)));
    let fractions: Vec<f32> = (0..n).map(|c| inner[c].map_or(1.0, |(p, _, _)| p as f32)).collect();
    out.extend(
        fractions
            .chunks(4)
            .map(|q| std::array::from_fn(|i| q.get(i).copied().unwrap_or(1.0))),
    );
    out
}

/// `eval` at the n + 1 boundaries of `n` cells over [lo, hi] (the last at hi itself): an even
/// table, and the first part of a knotted one.
fn boundaries(eval: &dyn Fn(f64) -> [f32; 4], lo: f64, hi: f64, n: usize) -> Vec<[f32; 4]> {
    (0..=n)
        .map(|c| {
            eval(if c == n {
                hi
            } else {
                lo + (hi - lo) * c as f64 / n as f64
            })
        })
        .collect()
}

/// The fewest cells from `least` to `most` whose boundaries all of `knots` inside (lo, hi) lie on
/// (to [`KNOT_ON_BOUNDARY`]), if any: a table of such cells is exact read evenly.
pub fn aligned_cells(knots: &[f64], lo: f64, hi: f64, least: usize, most: usize) -> Option<usize> {
    let inside: Vec<f64> = knots
        .iter()
        .copied()
        .filter(|k| k.is_finite() && *k > lo && *k < hi)
        .map(|k| (k - lo) / (hi - lo))
        .collect();
    (least.max(1)..=most).find(|&n| {
        inside.iter().all(|x| {
            let t = x * n as f64;
            (t - t.round()).abs() <= KNOT_ON_BOUNDARY
        })
    })
}

/// A frame's classification table as the shader's `classify` reads it: straight RGB and reference
/// α over the scene's [lo, hi]. A 1D function is a knotted table of `nv` cells ([`knotted`]); with
/// gradient-opacity modulation it is `separable`, and a table of γ(|∇f|) over normalised |∇f| ∈
/// [0, 1] in `ng` cells follows, in the α. Where every knot of both lies on a cell boundary
/// ([`aligned_cells`]), each table is `even`: its n + 1 boundary values alone, read linearly
/// (`LUT_EVEN` in shaders/raymarch.wgsl, two loads a read instead of three). A 2D function is `nv`
/// values by `ng` gradient magnitudes (read bilinearly, value fastest). For a plain 1D function
/// `ng` is 0.
#[derive(Clone, Debug, PartialEq)]
pub struct ClassTable {
    pub entries: Vec<[f32; 4]>,
    pub nv: usize,
    pub ng: usize,
    pub separable: bool,
    pub two_d: bool,
    pub even: bool,
}

impl ClassTable {
    /// The table of `p`'s transfer function over [lo, hi]: a 1D function in at least
    /// `quality.lut_size` cells and as many more as its knots need ([`table_cells`]), exact at
    /// every knot, or in the fewest cells up to twice that number on whose boundaries all its
    /// knots lie; a gradient-opacity factor is tabulated on its own, and the shader multiplies
    /// α(v)·γ(g) as the CPU reference does. A 2D function in `quality.lut_size` values (at most
    /// [`MAX_VALUE_ENTRIES_2D`]) by [`GRADIENT_ENTRIES`].
    pub fn of(p: &RenderParams, lo: f64, hi: f64) -> ClassTable {
        let t = &p.transfer;
        let n = p.quality.lut_size.max(2);
        if t.kind == TransferKind::TwoD {
            let nv = n.min(MAX_VALUE_ENTRIES_2D);
            return ClassTable {
                entries: t.two_d.bake(lo, hi, nv, GRADIENT_ENTRIES),
                nv,
                ng: GRADIENT_ENTRIES,
                separable: false,
                two_d: true,
                even: false,
            };
        }
        let tf = &t.one_d;
        let value = |v: f64| {
            let (c, a) = tf.eval(v);
            [c[0] as f32, c[1] as f32, c[2] as f32, a as f32]
        };
        let gamma = |g: f64| [0.0, 0.0, 0.0, tf.gradient_factor(g) as f32];
        let vk: Vec<f64> = tf
            .opacity
            .iter()
            .map(|k| k.value)
            .chain(tf.color.iter().map(|k| k.value))
            .collect();
        let gk: Vec<f64> = tf.gradient_opacity.iter().flatten().map(|k| k.value).collect();
        let separable = tf.gradient_opacity.is_some();
        // CIELAB colour is curved between knots: only its knotted table has a cell's knot.
        let rgb = tf.color_space == crate::transfer::ColorSpace::Rgb;
        let even_v = rgb
            .then(|| aligned_cells(&vk, lo, hi, n, n.saturating_mul(2).min(MAX_LUT_CELLS)))
            .flatten();
        let even_g = if separable {
            aligned_cells(&gk, 0.0, 1.0, GRADIENT_ENTRIES, 2 * GRADIENT_ENTRIES)
        } else {
            Some(0)
        };
        if let (Some(nv), Some(ng)) = (even_v, even_g) {
            let mut entries = boundaries(&value, lo, hi, nv);
            if separable {
                entries.extend(boundaries(&gamma, 0.0, 1.0, ng));
            }
            return ClassTable {
                entries,
                nv,
                ng,
                separable,
                two_d: false,
                even: true,
            };
        }
        let nv = table_cells(vk.iter().copied(), lo, hi, n);
        let mut entries = knotted(&value, &vk, lo, hi, nv);
        if !separable {
            return ClassTable {
                entries,
                nv,
                ng: 0,
                separable,
                two_d: false,
                even: false,
            };
        }
        let ng = table_cells(gk.iter().copied(), 0.0, 1.0, GRADIENT_ENTRIES);
        entries.extend(knotted(&gamma, &gk, 0.0, 1.0, ng));
        ClassTable {
            entries,
            nv,
            ng,
            separable,
            two_d: false,
            even: false,
        }
    }

    /// The entries of a 1D table of `n` cells: [`knotted_len`], or n + 1 where `even`.
    pub fn len_of(&self, n: usize) -> usize {
        if self.even {
            n + 1
        } else {
            knotted_len(n)
        }
    }

    /// Per value entry (a 1D table's cell boundaries), the largest opacity at any gradient
    /// magnitude, and in a knotted table's entry c also that of the knot in cell c: what
    /// [`occupancy`] needs, which reads a value's cell from its two boundary entries (a linear
    /// piece never exceeds its ends, a bilinear read its four entries, nor a product of reads the
    /// product of the largest).
    pub fn value_opacity(&self) -> Vec<[f32; 4]> {
        if self.two_d {
            return (0..self.nv)
                .map(|i| {
                    [
                        0.0,
                        0.0,
                        0.0,
                        (0..self.ng)
                            .map(|j| self.entries[i + self.nv * j][3])
                            .fold(0.0, f32::max),
                    ]
                })
                .collect();
        }
        let even = self.even;
        let largest = |block: &[[f32; 4]], n: usize, c: usize| {
            if c < n && !even {
                block[c][3].max(block[n + 1 + c][3])
            } else {
                block[c][3]
            }
        };
        let top = if self.separable {
            let g = &self.entries[self.len_of(self.nv)..];
            (0..=self.ng).map(|c| largest(g, self.ng, c)).fold(0.0, f32::max)
        } else {
            1.0
        };
        (0..=self.nv)
            .map(|c| [0.0, 0.0, 0.0, (largest(&self.entries, self.nv, c) * top).min(1.0)])
            .collect()
    }
}

/// Skipping pays for its one extra load a sample only where this fraction of the bricks
/// at least is empty.
pub const SKIP_WORTHWHILE: f64 = 0.05;

/// How far (in LUT entries) the shader's f32 LUT coordinate may stray from the exact one: the
/// rounding of the trilinear value and of (v − lo)/(hi − lo)·(n − 1), some 1e-4 entries for a
/// 1024-entry table even with CT values far from zero; 1/16 leaves a wide margin.
const ENTRY_MARGIN: f64 = 1.0 / 16.0;

/// Whether a frame of feature set `f` may skip empty bricks: the emission–absorption family,
/// where a transparent sample adds exactly nothing, without halos (which add opacity where the
/// transfer function has none).
pub fn skip_applies(f: &Features) -> bool {
    // A pre-integrated segment reaches the next sample, which may lie outside the brick.
    // A tricubic sample reads two voxels around it, past the bricks' halo of one.
    f.has("MODEL_INTEGRAL") && !f.has("HALOS") && !f.has("PREINT") && !f.has("TRICUBIC")
}

/// Entries of the phase-function table of single scattering, over cos θ ∈ [−1, 1]: Henyey–
/// Greenstein at g = 0.9 varies by 1 % between neighbours.
pub const PHASE_ENTRIES: usize = 4096;

/// Φ = 4π p(cos θ) at [`PHASE_ENTRIES`] cosines evenly over [−1, 1].
pub fn phase_table(p: &RenderParams) -> Vec<f32> {
    let n = PHASE_ENTRIES;
    (0..n)
        .map(|k| (4.0 * std::f64::consts::PI * p.optics.phase.p(-1.0 + 2.0 * k as f64 / (n - 1) as f64)) as f32)
        .collect()
}

/// The pre-integration table of a frame for a full step, as the shader reads it: n =
/// `quality.preintegration_size` values v_i over the scene's range. The table's window for
/// (s_f, s_b) composites the cells between the grid values, each as one constant, so the
/// function is baked at the cells' midpoints v_i + Δ/2 (the midpoint rule, second order, where
/// entries at v_i would shift every segment by half a cell); the diagonal s_f = s_b, a
/// homogeneous segment, takes the function at v_i itself.
pub fn preint_table(p: &RenderParams, scene: &Scene) -> Vec<[f32; 4]> {
    use crate::transfer::preintegration::{corrected, PreIntegrationTable};
    let (lo, hi) = scene.value_range();
    let n = p.quality.preintegration_size.max(2);
    let tf = &p.transfer.one_d;
    let span = hi - lo;
    let cells: Vec<[f32; 4]> = (0..n)
        .map(|i| {
            let (c, a) = tf.eval(lo + span * (i as f64 + 0.5) / (n - 1) as f64);
            [c[0] as f32, c[1] as f32, c[2] as f32, a as f32]
        })
        .collect();
    let r = scene.step() / scene.opacity_unit();
    let mut t = PreIntegrationTable::incremental(&cells, r);
    for i in 0..n {
        let (c, a) = tf.eval(lo + span * i as f64 / (n - 1) as f64);
        let a = corrected(a, r);
        t.entries[i + n * i] = [c[0] * a, c[1] * a, c[2] * a, a];
    }
    t.entries.iter().map(|e| e.map(|c| c as f32)).collect()
}

/// The min/max bricks of a scene for skipping, with a halo of one voxel: trilinear and
/// pre-classified samples in a brick read the voxels up to one past its far faces (and, with the
/// texture filter, at its near faces).
pub fn skip_bricks(scene: &Scene) -> crate::volume::bricks::BrickGrid {
    crate::volume::bricks::BrickGrid::from_values(scene.values(), scene.dims(), BRICK, 1)
}

/// [`occupancy`] as the shader reads it: brick k's flag is bit k % 32 of word k / 32.
pub fn occupancy_bits(occupancy: &[u8]) -> Vec<u32> {
    let mut words = vec![0u32; occupancy.len().div_ceil(32)];
    for (k, &o) in occupancy.iter().enumerate() {
        words[k / 32] |= u32::from(o != 0) << (k % 32);
    }
    words
}

/// Words of the occupancy bits in a uniform buffer (`SKIP_UNIFORM` in shaders/raymarch.wgsl):
/// 64 KiB, 524 288 bricks (a volume of 512 × 512 × 1024 voxels).
pub const SKIP_UNIFORM_WORDS: usize = 16384;

/// Whether the occupancy bits of `bricks` bricks go in a uniform buffer: where they fit, on a CPU
/// device (lavapipe), whose storage-buffer loads are a loop over the lanes (as for
/// [`lut_uniform`]). On a GPU a uniform buffer read at an index that differs between lanes may be
/// serialised, so the storage buffer stays.
pub fn skip_uniform(ctx: &GpuContext, bricks: usize) -> bool {
    ctx.adapter_info.device_type == wgpu::DeviceType::Cpu
        && bricks <= SKIP_UNIFORM_WORDS * 32
        && ctx.device.limits().max_uniform_buffer_binding_size as usize >= SKIP_UNIFORM_WORDS * 4
}

/// The fraction of [`occupancy`]'s bricks that are empty.
pub fn empty_fraction(occupancy: &[u8]) -> f64 {
    occupancy.iter().filter(|&&o| o == 0).count() as f64 / occupancy.len().max(1) as f64
}

/// Per brick, whether the transfer function baked into `lut` (entries over [`lo`, `hi`], read
/// with linear interpolation as `classify` does) gives opacity anywhere in its value range: a
/// prefix count of the entries with α > 0, so each brick is O(1). [`ENTRY_MARGIN`] covers f32
/// rounding of the LUT coordinate; a brick with a NaN sample is always occupied.
pub fn occupancy(grid: &crate::volume::bricks::BrickGrid, lut: &[[f32; 4]], lo: f64, hi: f64) -> Vec<u8> {
    let n = lut.len().max(2);
    let mut nonzero = vec![0usize; lut.len() + 1];
    for (k, e) in lut.iter().enumerate() {
        nonzero[k + 1] = nonzero[k] + usize::from(e[3] > 0.0);
    }
    let entry = |v: f32| -> f64 {
        if hi > lo {
            ((v as f64 - lo) / (hi - lo)).clamp(0.0, 1.0) * (n - 1) as f64
        } else {
            0.0
        }
    };
    grid.ranges
        .iter()
        .map(|r| {
            if r[0] > r[1] {
                return 0; // no finite sample at all
            }
            if !(r[0].is_finite() && r[1].is_finite()) {
                return 1;
            }
            // A value reads entries i and i + 1, i = ⌊t⌋ (at most n − 2).
            let a = ((entry(r[0]) - ENTRY_MARGIN).max(0.0).floor() as usize).min(n - 2);
            let b = (((entry(r[1]) + ENTRY_MARGIN).floor() as usize).min(n - 2) + 1).min(lut.len() - 1);
            u8::from(nonzero[b + 1] > nonzero[a])
        })
        .collect()
}

impl Volumes {
    /// The values, gradient and halo textures of `scene` for the features `f`.
    pub fn ensure(&mut self, ctx: &GpuContext, scene: &Scene, f: &Features) -> Result<Uploaded, GpuError> {
        let dims = scene.dims();
        let limit = ctx.device.limits().max_texture_dimension_3d as usize;
        if dims.iter().any(|&d| d > limit) {
            // Refused before wgpu would panic on the texture; a caller falls back to the CPU.
            return Err(GpuError::Unsupported(Unsupported(format!("a volume of {} × {} × {} voxels: this GPU's 3D textures hold at most {limit} a side (bricking is not built yet); use --renderer cpu", dims[0], dims[1], dims[2]))));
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
        let key = (scene.id(), f.has("GRADIENTS"), self.force_f32);
        if self.uploaded.as_ref().map(|u| u.0) != Some(key) {
            let (format, bytes, value_map) = values_texel(ctx, scene, self.force_f32);
            let values = make("values", format, &bytes);
            // The gradient in xyz and the value (data units) in w: a shaded sample reads both with
            // one trilinear sample (`value_and_gradient` in shaders/raymarch.wgsl).
            let grads = f.has("GRADIENTS").then(|| {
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
        let halos = f.has("HALOS").then(|| {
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
    pub fn packed(&mut self, ctx: &GpuContext, scene: &Scene, f: &Features) -> Option<(wgpu::Buffer, u32, (f32, f32))> {
        if !packed_applies(ctx, scene, f, self.force_f32) {
            return None;
        }
        let key = (scene.id(), packed_values_bits(scene, self.force_f32));
        if self.packed.as_ref().map(|q| q.0) != Some(key) {
            let q = packed_values(scene, self.force_f32);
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

impl Default for RayMarcher {
    fn default() -> Self {
        Self::new()
    }
}

/// The largest tile rendered in one dispatch (keeps the output buffer within binding limits).
pub const MAX_TILE: usize = 1024;

impl RayMarcher {
    pub fn new() -> RayMarcher {
        RayMarcher {
            pipelines: HashMap::new(),
            volumes: Volumes::default(),
            without: None,
            skip_empty: true,
            lut_uniform: true,
            skip_uniform: true,
            last_gpu_seconds: None,
        }
    }

    /// A ray marcher built from a shader source with `feature`'s code deleted (its `// #if`
    /// blocks removed before composition): the renderer as if the feature had never been written.
    pub fn without_feature(feature: &str) -> RayMarcher {
        RayMarcher {
            without: Some(feature.to_string()),
            ..RayMarcher::new()
        }
    }

    fn pipeline(&mut self, ctx: &GpuContext, f: &Features) -> &(wgpu::ComputePipeline, wgpu::BindGroupLayout) {
        let without = self.without.clone();
        self.pipelines.entry(f.clone()).or_insert_with(|| {
            let src = match &without {
                Some(name) => compose::raymarch_source_without(f, name),
                None => compose::raymarch_source(f),
            };
            let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("raymarch"),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            });
            let compute = wgpu::ShaderStages::COMPUTE;
            let mut entries = shared_layout(f, compute, compute);
            entries.push(layout_entry(
                3,
                compute,
                wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: false },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
            ));
            if f.has("SKIP") {
                let ty = if f.has("SKIP_UNIFORM") {
                    wgpu::BufferBindingType::Uniform
                } else {
                    wgpu::BufferBindingType::Storage { read_only: true }
                };
                entries.push(layout_entry(
                    8,
                    compute,
                    wgpu::BindingType::Buffer {
                        ty,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                ));
            }
            let storage = wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: true },
                has_dynamic_offset: false,
                min_binding_size: None,
            };
            if f.has("PHASE") {
                entries.push(layout_entry(9, compute, storage));
            }
            if f.has("PREINT") {
                entries.push(layout_entry(10, compute, storage));
            }
            if f.has("PACKED") {
                entries.push(layout_entry(11, compute, storage));
            }
            let bgl = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("raymarch"),
                entries: &entries,
            });
            let layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("raymarch"),
                bind_group_layouts: &[Some(&bgl)],
                ..Default::default()
            });
            let pipeline = ctx.device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("raymarch"),
                layout: Some(&layout),
                module: &module,
                entry_point: Some("main"),
                compilation_options: Default::default(),
                cache: None,
            });
            (pipeline, bgl)
        })
    }

    /// The pipelines built so far, one per feature set rendered.
    pub fn pipelines_built(&self) -> usize {
        self.pipelines.len()
    }

    /// Renders a prepared scene (tiled for large images) and reads the image back.
    pub fn render(
        &mut self,
        ctx: &GpuContext,
        scene: &Scene,
        p: &RenderParams,
        width: usize,
        height: usize,
    ) -> Result<Image, GpuError> {
        self.render_progressive(ctx, scene, p, width, height, &mut |_, _| true)
    }

    /// As [`RayMarcher::render`]; multiple scattering accumulates its samples per pixel in
    /// passes ([`path_passes`]), each a short dispatch, and after each pass `progress` gets the
    /// image of the samples so far and their number: it returns whether to go on (false: the
    /// image so far is the result, as when a newer frame is wanted). Other models render in one
    /// pass and call it once.
    pub fn render_progressive(
        &mut self,
        ctx: &GpuContext,
        scene: &Scene,
        p: &RenderParams,
        width: usize,
        height: usize,
        progress: &mut dyn FnMut(&Image, u32) -> bool,
    ) -> Result<Image, GpuError> {
        let f = Features::of(p)?.with("HW_FILTER", ctx.exact_filtering);
        let (lo, hi) = scene.value_range();
        let table = ClassTable::of(p, lo, hi);
        // Skipping empty bricks changes no sample that counts (see `skip_applies`).
        let occupancy = (self.skip_empty && skip_applies(&f))
            .then(|| {
                self.volumes
                    .occupancy(ctx, scene, &table.value_opacity(), self.skip_uniform)
            })
            .flatten();
        let f = f
            .with("SKIP", occupancy.is_some())
            .with("SKIP_UNIFORM", occupancy.as_ref().is_some_and(|o| o.1));
        let dev = &ctx.device;
        let up = self.volumes.ensure(ctx, scene, &f)?;
        let packed = self.volumes.packed(ctx, scene, &f);
        let f = match &packed {
            Some((_, bits, _)) => f
                .with("PACKED", true)
                .with("PACKED8", *bits == 8)
                .with("PACKED16", *bits == 16),
            None => f,
        };
        let f = f
            .with("LUT_UNIFORM", self.lut_uniform && lut_uniform(ctx, &table))
            .with("LUT_EVEN", table.even);
        let lut_buf = lut_buffer(ctx, &table, f.has("LUT_UNIFORM"));
        let storage = |label: &str, bytes: &[u8]| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let path = f.has("MODEL_PATH");
        let phase = f.has("PHASE").then(|| {
            let mut t = phase_table(p);
            if path {
                t.extend(phase_inverse_cdf(p));
            }
            storage("phase", bytemuck::cast_slice(&t))
        });
        let preint = f
            .has("PREINT")
            .then(|| storage("pre-integration", bytemuck::cast_slice(&preint_table(p, scene))));
        let (pipeline, bgl) = {
            let (pl, bgl) = self.pipeline(ctx, &f);
            (pl.clone(), bgl.clone())
        };
        // Timestamps around each dispatch, where the device has them.
        let timing = dev.features().contains(wgpu::Features::TIMESTAMP_QUERY).then(|| {
            let set = dev.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("raymarch time"),
                ty: wgpu::QueryType::Timestamp,
                count: 2,
            });
            let resolve = dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamps"),
                size: 16,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let read = dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamps readback"),
                size: 16,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            (set, resolve, read)
        });
        struct Tile {
            x0: usize,
            y0: usize,
            tw: usize,
            th: usize,
            u: uniforms::Uniforms,
            ubuf: wgpu::Buffer,
            out: wgpu::Buffer,
            staging: wgpu::Buffer,
            bg: wgpu::BindGroup,
        }
        let mut tiles = Vec::new();
        for y0 in (0..height).step_by(MAX_TILE) {
            for x0 in (0..width).step_by(MAX_TILE) {
                let (tw, th) = ((width - x0).min(MAX_TILE), (height - y0).min(MAX_TILE));
                let pm = packed.as_ref().map_or((1.0, 0.0), |q| q.2);
                let u = uniforms::Uniforms {
                    value_map: [up.value_map.0, up.value_map.1, pm.0, pm.1],
                    ..uniforms::Uniforms::new(scene, p, &table, width, height, x0, y0, tw, th)
                };
                let ubuf = dev.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("uniforms"),
                    size: std::mem::size_of::<uniforms::Uniforms>() as u64,
                    usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                let bytes = (tw * th * 16) as u64;
                let out = dev.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("pixels"),
                    size: bytes,
                    usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                    mapped_at_creation: false,
                });
                let staging = dev.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("readback"),
                    size: bytes,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                let mut entries = shared_bindings(
                    &ubuf,
                    &up.values,
                    &lut_buf,
                    up.grads.as_ref(),
                    up.halos.as_ref(),
                    f.has("HW_FILTER").then_some(&ctx.linear),
                );
                entries.push(wgpu::BindGroupEntry {
                    binding: 3,
                    resource: out.as_entire_binding(),
                });
                if let Some((o, _)) = &occupancy {
                    entries.push(wgpu::BindGroupEntry {
                        binding: 8,
                        resource: o.as_entire_binding(),
                    });
                }
                if let Some(b) = &phase {
                    entries.push(wgpu::BindGroupEntry {
                        binding: 9,
                        resource: b.as_entire_binding(),
                    });
                }
                if let Some(b) = &preint {
                    entries.push(wgpu::BindGroupEntry {
                        binding: 10,
                        resource: b.as_entire_binding(),
                    });
                }
                if let Some((b, _, _)) = &packed {
                    entries.push(wgpu::BindGroupEntry {
                        binding: 11,
                        resource: b.as_entire_binding(),
                    });
                }
                let bg = dev.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("raymarch"),
                    layout: &bgl,
                    entries: &entries,
                });
                tiles.push(Tile {
                    x0,
                    y0,
                    tw,
                    th,
                    u,
                    ubuf,
                    out,
                    staging,
                    bg,
                });
            }
        }
        let passes = if path {
            path_passes(p.optics.samples_per_pixel)
        } else {
            vec![(0, 1)]
        };
        let mut sums = vec![[0f64; 4]; width * height];
        let mut gpu_ns = 0.0f64;
        let mut image = Image {
            width,
            height,
            pixels: Vec::new(),
        };
        for &(first, count) in &passes {
            for t in &tiles {
                let u = uniforms::Uniforms {
                    path: [t.u.path[0], t.u.path[1], first as f32, count as f32],
                    ..t.u
                };
                ctx.queue.write_buffer(&t.ubuf, 0, bytemuck::bytes_of(&u));
                let bytes = (t.tw * t.th * 16) as u64;
                let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("raymarch"),
                });
                {
                    let timestamp_writes = timing.as_ref().map(|(set, _, _)| wgpu::ComputePassTimestampWrites {
                        query_set: set,
                        beginning_of_pass_write_index: Some(0),
                        end_of_pass_write_index: Some(1),
                    });
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some("raymarch"),
                        timestamp_writes,
                    });
                    pass.set_pipeline(&pipeline);
                    pass.set_bind_group(0, &t.bg, &[]);
                    pass.dispatch_workgroups(t.tw.div_ceil(8) as u32, t.th.div_ceil(8) as u32, 1);
                }
                enc.copy_buffer_to_buffer(&t.out, 0, &t.staging, 0, bytes);
                if let Some((set, resolve, read)) = &timing {
                    enc.resolve_query_set(set, 0..2, resolve, 0);
                    enc.copy_buffer_to_buffer(resolve, 0, read, 0, 16);
                }
                ctx.queue.submit([enc.finish()]);
                let slice = map_read(ctx, &t.staging)?;
                {
                    let data = slice
                        .get_mapped_range()
                        .map_err(|e| GpuError::Readback(e.to_string()))?;
                    let px: &[[f32; 4]] = bytemuck::cast_slice(&data);
                    for y in 0..t.th {
                        for x in 0..t.tw {
                            // Not sanitised: a NaN here is a bug the tests must see.
                            sums[(t.x0 + x) + width * (t.y0 + y)] = px[x + t.tw * y].map(|c| c as f64);
                        }
                    }
                }
                t.staging.unmap();
                if let Some((_, _, read)) = &timing {
                    let slice = map_read(ctx, read)?;
                    {
                        let data = slice
                            .get_mapped_range()
                            .map_err(|e| GpuError::Readback(e.to_string()))?;
                        let ts: &[u64] = bytemuck::cast_slice(&data);
                        gpu_ns += ts[1].saturating_sub(ts[0]) as f64 * ctx.queue.get_timestamp_period() as f64;
                    }
                    read.unmap();
                }
            }
            let done = first + count;
            image.pixels = if path {
                // The running sums: radiance and coverage over `done` samples.
                let n = done as f64;
                sums.iter()
                    .map(|q| {
                        [
                            q[0] / n,
                            q[1] / n,
                            q[2] / n,
                            if p.transparent_background { q[3] / n } else { 1.0 },
                        ]
                    })
                    .collect()
            } else {
                // The one pass: the image as read.
                std::mem::take(&mut sums)
            };
            if !progress(&image, done) {
                break;
            }
        }
        self.last_gpu_seconds = timing.is_some().then_some(gpu_ns * 1e-9);
        Ok(image)
    }
}

/// The passes (first sample, samples) of multiple scattering at `spp` samples per pixel (clamped
/// as the CPU reference clamps it): 1, 1, 2 and then at most 4 samples a pass, so that the first
/// images come quickly and no dispatch runs long enough for a driver's watchdog.
pub fn path_passes(spp: u32) -> Vec<(u32, u32)> {
    let spp = spp.clamp(1, crate::render::cpu::MAX_SAMPLES_PER_PIXEL);
    let mut v = Vec::new();
    let mut first = 0;
    while first < spp {
        let count = match first {
            0 | 1 => 1,
            2 => 2,
            _ => 4,
        }
        .min(spp - first);
        v.push((first, count));
        first += count;
    }
    v
}

/// The phase function's inverse CDF: cos θ at [`PHASE_ENTRIES`] values of ξ evenly over [0, 1],
/// as multiple scattering draws new directions (read linearly).
pub fn phase_inverse_cdf(p: &RenderParams) -> Vec<f32> {
    let n = PHASE_ENTRIES;
    (0..n)
        .map(|k| p.optics.phase.sample_cos(k as f64 / (n - 1) as f64) as f32)
        .collect()
}

/// A bind-group-layout entry.
pub(crate) fn layout_entry(
    binding: u32,
    visibility: wgpu::ShaderStages,
    ty: wgpu::BindingType,
) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility,
        ty,
        count: None,
    }
}

/// The bindings both renderers declare in shaders/raymarch.wgsl: 0 the uniforms (seen by
/// `uniform_stages`), 1 the values, 2 the LUT, and 4 the gradients and 5 the halo field when
/// the features use them (seen by `stages`).
pub(crate) fn shared_layout(
    f: &Features,
    uniform_stages: wgpu::ShaderStages,
    stages: wgpu::ShaderStages,
) -> Vec<wgpu::BindGroupLayoutEntry> {
    let filterable = f.has("HW_FILTER");
    let tex = |binding| {
        layout_entry(
            binding,
            stages,
            wgpu::BindingType::Texture {
                sample_type: wgpu::TextureSampleType::Float { filterable },
                view_dimension: wgpu::TextureViewDimension::D3,
                multisampled: false,
            },
        )
    };
    let mut entries = vec![
        layout_entry(
            0,
            uniform_stages,
            wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
        ),
        tex(1),
        layout_entry(
            2,
            stages,
            wgpu::BindingType::Buffer {
                ty: if f.has("LUT_UNIFORM") {
                    wgpu::BufferBindingType::Uniform
                } else {
                    wgpu::BufferBindingType::Storage { read_only: true }
                },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
        ),
    ];
    if f.has("GRADIENTS") {
        entries.push(tex(4));
    }
    if f.has("HALOS") {
        entries.push(tex(5));
    }
    if filterable {
        entries.push(layout_entry(
            7,
            stages,
            wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        ));
    }
    entries
}

/// Entries of the classification table in a uniform buffer (`LUT_UNIFORM` in
/// shaders/raymarch.wgsl): 64 KiB.
pub const LUT_UNIFORM_ENTRIES: usize = 4096;

/// Whether `table` goes in a uniform buffer: where it fits, on a CPU device (lavapipe), whose
/// storage-buffer loads are a loop over the lanes with a bounds check per component (uniform
/// ones, by gallivm's source, a gather without those branches), unless `VOLSTUDIO_LUT=storage`.
pub fn lut_uniform(ctx: &GpuContext, table: &ClassTable) -> bool {
    ctx.adapter_info.device_type == wgpu::DeviceType::Cpu
        && table.entries.len() <= LUT_UNIFORM_ENTRIES
        && ctx.device.limits().max_uniform_buffer_binding_size as usize >= LUT_UNIFORM_ENTRIES * 16
        && std::env::var("VOLSTUDIO_LUT").map_or(true, |v| v != "storage")
}

/// The classification table's buffer: a uniform buffer padded to [`LUT_UNIFORM_ENTRIES`], or a
/// storage buffer.
pub(crate) fn lut_buffer(ctx: &GpuContext, table: &ClassTable, uniform: bool) -> wgpu::Buffer {
    let dev = &ctx.device;
    if uniform {
        let mut e = table.entries.clone();
        e.resize(LUT_UNIFORM_ENTRIES, [0.0; 4]);
        dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("lut"),
            contents: bytemuck::cast_slice(&e),
            usage: wgpu::BufferUsages::UNIFORM,
        })
    } else {
        dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("lut"),
            contents: bytemuck::cast_slice(&table.entries),
            usage: wgpu::BufferUsages::STORAGE,
        })
    }
}

/// The resources of [`shared_layout`]'s bindings.
pub(crate) fn shared_bindings<'a>(
    uniforms: &'a wgpu::Buffer,
    values: &'a wgpu::TextureView,
    lut: &'a wgpu::Buffer,
    grads: Option<&'a wgpu::TextureView>,
    halos: Option<&'a wgpu::TextureView>,
    linear: Option<&'a wgpu::Sampler>,
) -> Vec<wgpu::BindGroupEntry<'a>> {
    let mut entries = vec![
        wgpu::BindGroupEntry {
            binding: 0,
            resource: uniforms.as_entire_binding(),
        },
        wgpu::BindGroupEntry {
            binding: 1,
            resource: wgpu::BindingResource::TextureView(values),
        },
        wgpu::BindGroupEntry {
            binding: 2,
            resource: lut.as_entire_binding(),
        },
    ];
    if let Some(g) = grads {
        entries.push(wgpu::BindGroupEntry {
            binding: 4,
            resource: wgpu::BindingResource::TextureView(g),
        });
    }
    if let Some(h) = halos {
        entries.push(wgpu::BindGroupEntry {
            binding: 5,
            resource: wgpu::BindingResource::TextureView(h),
        });
    }
    if let Some(s) = linear {
        entries.push(wgpu::BindGroupEntry {
            binding: 7,
            resource: wgpu::BindingResource::Sampler(s),
        });
    }
    entries
}

/// Maps a readback buffer (its copy already submitted) and waits for it.
pub(crate) fn map_read<'a>(ctx: &GpuContext, staging: &'a wgpu::Buffer) -> Result<wgpu::BufferSlice<'a>, GpuError> {
    let slice = staging.slice(..);
    let (tx, rx) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    ctx.device
        .poll(wgpu::PollType::wait_indefinitely())
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    rx.recv()
        .map_err(|e| GpuError::Readback(e.to_string()))?
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    Ok(slice)
}

/// Where timestep `t` of `vol` is over `ctx`'s 3D texture limit on some axis: the timestep
/// downsampled to fit (see [`crate::volume::resample`]) and the notice to show the user.
pub fn fitted_to_device(
    ctx: &GpuContext,
    vol: &crate::volume::Volume,
    t: usize,
) -> Option<(crate::volume::Volume, String)> {
    let limit = ctx.device.limits().max_texture_dimension_3d as usize;
    let dims = crate::volume::resample::fitted_dims(vol.dims, limit);
    (dims != vol.dims).then(|| {
        let notice = format!(
            "{}: {} × {} × {} voxels are over this GPU's 3D texture limit of {limit} a side; the GPU draws it downsampled to {} × {} × {} (the CPU reference draws every voxel)",
            vol.name, vol.dims[0], vol.dims[1], vol.dims[2], dims[0], dims[1], dims[2]
        );
        (crate::volume::resample::downsampled(vol, t, dims), notice)
    })
}

/// Prepares the scene a GPU renderer draws: timestep `t` of `vol`, downsampled with a notice
/// where the device's 3D textures cannot hold it.
pub fn gpu_scene(
    ctx: &GpuContext,
    vol: &crate::volume::Volume,
    t: usize,
    p: &RenderParams,
    width: usize,
    height: usize,
) -> (Scene, Option<String>) {
    match fitted_to_device(ctx, vol, t) {
        Some((small, notice)) => (Scene::new(&small, 0, p, width, height), Some(notice)),
        None => (Scene::new(vol, t, p, width, height), None),
    }
}

/// Renders with a fresh device: prepares the scene on the CPU (values, gradients and halo field
/// only when needed) and ray-marches it on the GPU; with the notice of a downsampling, if any.
pub fn render(
    vol: &crate::volume::Volume,
    t: usize,
    p: &RenderParams,
    width: usize,
    height: usize,
) -> Result<(Image, Option<String>), GpuError> {
    Features::of(p)?;
    let ctx = GpuContext::new()?;
    let (scene, notice) = gpu_scene(&ctx, vol, t, p, width, height);
    Ok((RayMarcher::new().render(&ctx, &scene, p, width, height)?, notice))
}
