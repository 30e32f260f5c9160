//! The lecture's texture-based volume renderer: view-aligned proxy slices through the volume's
//! box, each fragment classified and shaded as a ray-marcher sample, composited by the blender
//! into a float target, 32-bit where the device blends it, else 16-bit (back to front: One,
//! OneMinusSrcAlpha; front to back: OneMinusDstAlpha, One), with opacity corrected for the slice
//! spacing along each ray.

use super::compose;
use super::features::{self, Feature, Features};
use super::{GpuContext, GpuError, Volumes, MAX_TILE};
use crate::render::camera::{View, V3};
use crate::render::params::{Compositing, Projection, RenderParams};
use crate::render::scene::Scene;
use crate::render::Image;
use glam::DVec3;
use std::collections::HashMap;
use wgpu::util::DeviceExt;

/// The slices' own uniforms (`SliceUniforms` in shaders/slices.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SliceUniforms {
    pub forward_ds: [f32; 4],
    pub tile: [f32; 4],
    pub light_right: [f32; 4],
    pub light_up: [f32; 4],
}

/// How slices are blended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Blend {
    /// Premultiplied over, slices drawn far to near.
    BackToFront,
    /// Under (OneMinusDstAlpha, One), near to far; also the isosurface's first hit, whose
    /// fragments are opaque: the nearest one drawn takes the pixel.
    FrontToBack,
    /// Emission only: additive.
    Add,
    /// Absorption only: α accumulates as 1 − Π(1 − α).
    Absorb,
    /// Maximum intensity projection: the blender's Max of the visible samples' values
    /// (normalised to the table's range in red, 1 in alpha where any was visible).
    Max,
    /// Minimum intensity projection: the blender's Min (invisible samples write 2, above any).
    Min,
    /// Average: the sum of the visible samples' values in red, their count in alpha.
    Average,
}

impl Blend {
    fn of(f: &Features, p: &RenderParams) -> Blend {
        if f.has(Feature::MODEL_MIP) {
            Blend::Max
        } else if f.has(Feature::MODEL_MINIP) {
            Blend::Min
        } else if f.has(Feature::MODEL_AVERAGE) {
            Blend::Average
        } else if f.has(Feature::MODEL_ISO) {
            Blend::FrontToBack
        } else if f.has(Feature::MODEL_EMISSION) {
            Blend::Add
        } else if f.has(Feature::MODEL_ABSORPTION) {
            Blend::Absorb
        } else if p.optics.compositing == Compositing::BackToFront {
            Blend::BackToFront
        } else {
            Blend::FrontToBack
        }
    }
    fn state(self) -> wgpu::BlendState {
        use wgpu::{BlendComponent, BlendFactor as F, BlendOperation as O};
        let c = |src, dst, operation| BlendComponent {
            src_factor: src,
            dst_factor: dst,
            operation,
        };
        let b = match self {
            Blend::BackToFront | Blend::Absorb => c(F::One, F::OneMinusSrcAlpha, O::Add),
            Blend::FrontToBack => c(F::OneMinusDstAlpha, F::One, O::Add),
            Blend::Add | Blend::Average => c(F::One, F::One, O::Add),
            Blend::Max => c(F::One, F::One, O::Max),
            Blend::Min => c(F::One, F::One, O::Min),
        };
        // A minimum projection keeps its visibility flag (alpha) by Max.
        let alpha = if self == Blend::Min {
            c(F::One, F::One, O::Max)
        } else {
            b
        };
        wgpu::BlendState { color: b, alpha }
    }
    /// What the target is cleared to: below (Max) or above (Min) every normalised value.
    fn clear(self) -> wgpu::Color {
        match self {
            Blend::Max => wgpu::Color {
                r: -1.0,
                g: 0.0,
                b: 0.0,
                a: 0.0,
            },
            Blend::Min => wgpu::Color {
                r: 2.0,
                g: 0.0,
                b: 0.0,
                a: 0.0,
            },
            _ => wgpu::Color::TRANSPARENT,
        }
    }
}

/// The render target: 32-bit float where the device blends it (`FLOAT32_BLENDABLE`), else
/// 16-bit float, blendable everywhere. In 16 bits every blend rounds to 2⁻¹¹ relative, and
/// lavapipe rounds toward zero: an emission-only ray of 32 slices summing to 2 came out 1.979.
pub fn target(ctx: &GpuContext) -> wgpu::TextureFormat {
    if ctx.device.features().contains(wgpu::Features::FLOAT32_BLENDABLE) {
        wgpu::TextureFormat::Rgba32Float
    } else {
        wgpu::TextureFormat::Rgba16Float
    }
}

/// The slicing renderer: pipelines cached per feature set and blend, textures per scene.
#[derive(Default)]
pub struct Slicer {
    pipelines: HashMap<(Features, Pass), (wgpu::RenderPipeline, wgpu::BindGroupLayout)>,
    volumes: Volumes,
}

/// Triangles (world positions) of the view-aligned slices through the box [-half, half], ds
/// apart along the view direction, ordered far to near (`back_to_front`) or near to far.
pub fn slice_triangles(view: &View, half: V3, ds: f64, back_to_front: bool) -> Vec<[f32; 3]> {
    // Only planes in front of the eye (perspective).
    let near = (view.projection == Projection::Perspective).then_some(1e-4);
    planes(view.forward, view.forward.dot(view.eye), near, half, ds, back_to_front).0
}

/// The polygons where planes perpendicular to `n` cut the box [-half, half], as triangles: the
/// planes at depths (n·x − origin) of lo + (i + ½)·ds, lo the box's least depth (at least
/// `near`), ascending or (`descending`) the other way; with each plane's range of vertices.
fn planes(
    n: V3,
    origin: f64,
    near: Option<f64>,
    half: V3,
    ds: f64,
    descending: bool,
) -> (Vec<[f32; 3]>, Vec<std::ops::Range<u32>>) {
    let corners: Vec<V3> = (0..8)
        .map(|b| DVec3::from([0, 1, 2].map(|k| if b >> k & 1 == 1 { half[k] } else { -half[k] })))
        .collect();
    let depth = |x: V3| n.dot(x) - origin;
    let (lo, hi) = corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &c| {
        (a.min(depth(c)), b.max(depth(c)))
    });
    let near = near.map_or(lo, |m| lo.max(m));
    if !(ds > 0.0) || !(hi > near) {
        return (Vec::new(), Vec::new());
    }
    let count = (((hi - near) / ds).floor() as usize + 1).min(1 << 16);
    let edges: Vec<(usize, usize)> = (0..8)
        .flat_map(|a| (0..3).map(move |k| (a, a | 1 << k)))
        .filter(|&(a, b)| a != b)
        .collect();
    // Any two axes across the planes, to order each polygon's corners by angle.
    let right = n.any_orthonormal_vector();
    let up = n.cross(right);
    let mut tris = Vec::with_capacity(count * 12);
    let mut ranges = Vec::with_capacity(count);
    for j in 0..count {
        let i = if descending { count - 1 - j } else { j };
        let s = near + (i as f64 + 0.5) * ds;
        if s >= hi {
            continue;
        }
        let mut poly: Vec<V3> = Vec::with_capacity(6);
        for &(a, b) in &edges {
            let (da, db) = (depth(corners[a]) - s, depth(corners[b]) - s);
            if (da <= 0.0) != (db <= 0.0) {
                let t = da / (da - db);
                poly.push(DVec3::from(
                    [0, 1, 2].map(|k| corners[a][k] + (corners[b][k] - corners[a][k]) * t),
                ));
            }
        }
        if poly.len() < 3 {
            continue;
        }
        let c = poly.iter().fold(DVec3::ZERO, |acc, p| acc + *p) / poly.len() as f64;
        let angle = |p: &V3| {
            let d = *p - c;
            d.dot(up).atan2(d.dot(right))
        };
        poly.sort_by(|a, b| angle(a).total_cmp(&angle(b)));
        let first = tris.len() as u32;
        for k in 1..poly.len() - 1 {
            for p in [poly[0], poly[k], poly[k + 1]] {
                tris.push(p.to_array().map(|x| x as f32));
            }
        }
        ranges.push(first..tris.len() as u32);
    }
    (tris, ranges)
}

/// Half-angle slicing's geometry (Kniss et al. 2003) for one directional light: the slices are
/// perpendicular to the vector half way between the view direction and the light's (or the
/// reversed view direction, when the light comes toward the eye), drawn from the light's side, so
/// that each is composited into the eye's image front to back (or back to front) and into the
/// light buffer in the light's order.
#[derive(Clone, Copy, Debug)]
pub struct HalfAngle {
    /// The slices' normal, pointing away from the light.
    pub normal: V3,
    /// Whether the eye composites front to back (the light behind the viewer) or back to front.
    pub front_to_back: bool,
    /// The spacing along the normal: the scene's step along the view direction.
    pub spacing: f64,
    /// The light buffer's axes, across the light's direction of travel.
    pub right: V3,
    pub up: V3,
    /// The light's path through one slab.
    pub light_path: f64,
}

impl HalfAngle {
    /// `to_light`: the direction toward the light; `step`: the sample spacing along the view.
    pub fn new(forward: V3, to_light: V3, step: f64) -> HalfAngle {
        let travel = -to_light.normalize_or(DVec3::Z);
        let front_to_back = forward.dot(travel) >= 0.0;
        let toward = if front_to_back { forward } else { -forward };
        // A light straight toward the eye has no half-way vector: the light's direction serves.
        let normal = (toward + travel).try_normalize().unwrap_or(travel);
        let cos_view = normal.dot(forward).abs().max(1e-3);
        let spacing = step * cos_view;
        let right = travel.any_orthonormal_vector();
        HalfAngle {
            normal,
            front_to_back,
            spacing,
            right,
            up: travel.cross(right),
            light_path: spacing / normal.dot(travel).max(1e-3),
        }
    }
}

/// IEEE half to single (the target's texels).
fn f16_to_f32(h: u16) -> f32 {
    let sign = if h & 0x8000 != 0 { -1.0 } else { 1.0 };
    let e = ((h >> 10) & 0x1f) as i32;
    let m = (h & 0x3ff) as f32;
    sign * match e {
        0 => m * (2f32).powi(-24),
        31 => {
            if m == 0.0 {
                f32::INFINITY
            } else {
                f32::NAN
            }
        }
        _ => (1.0 + m / 1024.0) * (2f32).powi(e - 15),
    }
}

/// A pipeline of the slicer: which entry points draw, and into what.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Pass {
    /// The slices into the eye's image, blended so.
    Eye(Blend),
    /// Half-angle slicing's slices into the light buffer (opacity, by "over" on alpha).
    Light,
}

/// The light buffer's format: opacity only, filterable on every device.
const LIGHT_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba16Float;

impl Slicer {
    pub fn new() -> Slicer {
        Slicer::default()
    }

    fn pipeline(
        &mut self,
        ctx: &GpuContext,
        f: &Features,
        pass: Pass,
    ) -> &(wgpu::RenderPipeline, wgpu::BindGroupLayout) {
        self.pipelines.entry((f.clone(), pass)).or_insert_with(|| {
            let src = compose::slices_source(f);
            let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("slices"),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            });
            let both = wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT;
            let frag = wgpu::ShaderStages::FRAGMENT;
            let mut entries = super::shared_layout(f, both, frag);
            entries.push(super::layout_entry(
                6,
                both,
                wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
            ));
            let storage = wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Storage { read_only: true },
                has_dynamic_offset: false,
                min_binding_size: None,
            };
            if let Pass::Eye(_) = pass {
                if f.has(Feature::PREINT) {
                    entries.push(super::layout_entry(Feature::PREINT.slot(), frag, storage));
                }
                if f.has(Feature::PHASE) {
                    entries.push(super::layout_entry(Feature::PHASE.slot(), frag, storage));
                }
                if f.has(Feature::SHADOWS) {
                    entries.push(super::layout_entry(
                        12,
                        frag,
                        wgpu::BindingType::Texture {
                            sample_type: wgpu::TextureSampleType::Float { filterable: true },
                            view_dimension: wgpu::TextureViewDimension::D2,
                            multisampled: false,
                        },
                    ));
                    entries.push(super::layout_entry(
                        13,
                        frag,
                        wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    ));
                }
            }
            let bgl = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("slices"),
                entries: &entries,
            });
            let layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("slices"),
                bind_group_layouts: &[Some(&bgl)],
                ..Default::default()
            });
            let (vs, fs, format, blend) = match pass {
                Pass::Eye(b) => ("vs_main", "fs_main", target(ctx), b.state()),
                Pass::Light => {
                    let over = wgpu::BlendComponent {
                        src_factor: wgpu::BlendFactor::One,
                        dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
                        operation: wgpu::BlendOperation::Add,
                    };
                    (
                        "vs_light",
                        "fs_light",
                        LIGHT_FORMAT,
                        wgpu::BlendState {
                            color: over,
                            alpha: over,
                        },
                    )
                }
            };
            let pipeline = ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("slices"),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some(vs),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: 12,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &wgpu::vertex_attr_array![0 => Float32x3],
                    })],
                },
                primitive: wgpu::PrimitiveState {
                    topology: wgpu::PrimitiveTopology::TriangleList,
                    cull_mode: None,
                    ..Default::default()
                },
                depth_stencil: None,
                multisample: wgpu::MultisampleState::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &module,
                    entry_point: Some(fs),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &f.pipeline_constants(),
                        ..Default::default()
                    },
                    targets: &[Some(wgpu::ColorTargetState {
                        format,
                        blend: Some(blend),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                multiview_mask: None,
                cache: None,
            });
            (pipeline, bgl)
        })
    }

    /// Renders a prepared scene by slicing (tiled for large images) and reads the image back.
    /// Single scattering with shadows slices half-angle ([`HalfAngle`]): each slice is drawn
    /// into the eye's image and then into the light buffer, in turn.
    pub fn render(
        &mut self,
        ctx: &GpuContext,
        scene: &Scene,
        p: &RenderParams,
        width: usize,
        height: usize,
    ) -> Result<Image, GpuError> {
        let f = features::slices_features(p)?.with(Feature::HW_FILTER, ctx.exact_filtering);
        let (lo, hi) = scene.value_range();
        let table = super::ClassTable::of(p, lo, hi);
        let f = f.with(Feature::LUT_EVEN, table.even);
        let view = scene.view();
        let half_angle = f.has(Feature::SHADOWS).then(|| {
            let to_light = scene.lights().first().map_or(-view.forward, |l| l.0);
            HalfAngle::new(view.forward, to_light, scene.step())
        });
        let blend = match half_angle {
            Some(h) if h.front_to_back => Blend::FrontToBack,
            Some(_) => Blend::BackToFront,
            None => Blend::of(&f, p),
        };
        let dev = &ctx.device;
        let up = self.volumes.ensure(ctx, scene, &f)?;
        let lut_buf = super::lut_buffer(ctx, &table, false);
        // The projections' colour: the transfer function's at the projected value (normalised
        // to the table's range on the GPU), as the ray marcher's `classify(acc, 0.0)`.
        let color_of = |t: f64| scene.value_color(lo + t * (hi - lo));
        let storage = |label, contents: &[u8]| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents,
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let preint = f
            .has(Feature::PREINT)
            .then(|| storage("pre-integration", bytemuck::cast_slice(&super::preint_table(p, scene))));
        let phase = f
            .has(Feature::PHASE)
            .then(|| storage("phase", bytemuck::cast_slice(&super::phase_table(p))));
        let mut pixels = vec![[0f64; 4]; width * height];
        let format = target(ctx);
        let texel = format.block_copy_size(None).unwrap_or(8) as usize;
        // Planes across the view (near to far, or far to near), or across the half-way vector
        // from the light's side.
        let (normal, spacing, (tris, ranges)) = match half_angle {
            Some(h) => (
                h.normal,
                h.spacing,
                planes(h.normal, 0.0, None, scene.half_extents(), h.spacing, false),
            ),
            None => {
                let near = (view.projection == Projection::Perspective).then_some(1e-4);
                let o = view.forward.dot(view.eye);
                let btf = blend == Blend::BackToFront;
                (
                    view.forward,
                    scene.step(),
                    planes(view.forward, o, near, scene.half_extents(), scene.step(), btf),
                )
            }
        };
        let bg = p.background;
        let transparent = p.transparent_background;
        let (pipeline, bgl) = self.pipeline(ctx, &f, Pass::Eye(blend)).clone();
        let light = half_angle.map(|_| self.pipeline(ctx, &f, Pass::Light).clone());
        let vbuf = (!tris.is_empty()).then(|| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("slices"),
                contents: bytemuck::cast_slice(&tris),
                usage: wgpu::BufferUsages::VERTEX,
            })
        });
        // The light buffer: about two texels a voxel across the box's silhouette.
        let light_size = (2 * scene.dims().into_iter().max().unwrap_or(64)).clamp(256, 1024) as u32;
        let light_target = half_angle.map(|_| {
            dev.create_texture(&wgpu::TextureDescriptor {
                label: Some("light buffer"),
                size: wgpu::Extent3d {
                    width: light_size,
                    height: light_size,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: LIGHT_FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            })
        });
        let light_view = light_target
            .as_ref()
            .map(|t| t.create_view(&wgpu::TextureViewDescriptor::default()));
        let light_sampler = half_angle.map(|_| {
            dev.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("light buffer"),
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                address_mode_u: wgpu::AddressMode::ClampToEdge,
                address_mode_v: wgpu::AddressMode::ClampToEdge,
                ..Default::default()
            })
        });
        let radius = scene.half_extents().length().max(1e-12);
        for y0 in (0..height).step_by(MAX_TILE) {
            for x0 in (0..width).step_by(MAX_TILE) {
                let (tw, th) = ((width - x0).min(MAX_TILE), (height - y0).min(MAX_TILE));
                let u = super::uniforms::Uniforms {
                    value_map: [up.value_map.0, up.value_map.1, 0.0, 0.0],
                    ..super::uniforms::Uniforms::new(scene, p, &table, width, height, x0, y0, tw, th)
                };
                let v4 = |v: V3, w: f64| [v[0] as f32, v[1] as f32, v[2] as f32, w as f32];
                let su = SliceUniforms {
                    forward_ds: v4(normal, spacing),
                    tile: [x0 as f32, y0 as f32, tw as f32, th as f32],
                    light_right: half_angle.map_or([0.0; 4], |h| v4(h.right, 1.0 / radius)),
                    light_up: half_angle.map_or([0.0; 4], |h| v4(h.up, h.light_path)),
                };
                let ubuf = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("uniforms"),
                    contents: bytemuck::bytes_of(&u),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                let sbuf = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("slice uniforms"),
                    contents: bytemuck::bytes_of(&su),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                let mut entries = super::shared_bindings(
                    &ubuf,
                    &up.values,
                    &lut_buf,
                    up.grads.as_ref(),
                    up.halos.as_ref(),
                    f.has(Feature::HW_FILTER).then_some(&ctx.linear),
                );
                entries.push(wgpu::BindGroupEntry {
                    binding: 6,
                    resource: sbuf.as_entire_binding(),
                });
                let light_bind = light.as_ref().map(|(_, lbgl)| {
                    dev.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some("slices, light"),
                        layout: lbgl,
                        entries: &entries,
                    })
                });
                for (slot, buffer) in [(Feature::PREINT.slot(), &preint), (Feature::PHASE.slot(), &phase)] {
                    if let Some(b) = buffer {
                        entries.push(wgpu::BindGroupEntry {
                            binding: slot,
                            resource: b.as_entire_binding(),
                        });
                    }
                }
                if let (Some(v), Some(s)) = (&light_view, &light_sampler) {
                    entries.push(wgpu::BindGroupEntry {
                        binding: 12,
                        resource: wgpu::BindingResource::TextureView(v),
                    });
                    entries.push(wgpu::BindGroupEntry {
                        binding: 13,
                        resource: wgpu::BindingResource::Sampler(s),
                    });
                }
                let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("slices"),
                    layout: &bgl,
                    entries: &entries,
                });
                let target_tex = dev.create_texture(&wgpu::TextureDescriptor {
                    label: Some("slices target"),
                    size: wgpu::Extent3d {
                        width: tw as u32,
                        height: th as u32,
                        depth_or_array_layers: 1,
                    },
                    mip_level_count: 1,
                    sample_count: 1,
                    dimension: wgpu::TextureDimension::D2,
                    format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
                    view_formats: &[],
                });
                let target_view = target_tex.create_view(&wgpu::TextureViewDescriptor::default());
                let row = (tw * texel).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT as usize);
                let staging = dev.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("readback"),
                    size: (row * th) as u64,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("slices") });
                let pass = |enc: &mut wgpu::CommandEncoder, view: &wgpu::TextureView, clear: Option<wgpu::Color>| {
                    enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                        label: Some("slices"),
                        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                            view,
                            depth_slice: None,
                            resolve_target: None,
                            ops: wgpu::Operations {
                                load: clear.map_or(wgpu::LoadOp::Load, wgpu::LoadOp::Clear),
                                store: wgpu::StoreOp::Store,
                            },
                        })],
                        depth_stencil_attachment: None,
                        timestamp_writes: None,
                        occlusion_query_set: None,
                        multiview_mask: None,
                    })
                    .forget_lifetime()
                };
                match (&vbuf, &light, &light_bind, &light_view) {
                    (Some(vb), Some((lpipe, _)), Some(lbind), Some(lview)) => {
                        // Each slice into the eye's image (lit by the light buffer so far), then
                        // into the light buffer; both cleared first.
                        drop(pass(&mut enc, lview, Some(wgpu::Color::TRANSPARENT)));
                        drop(pass(&mut enc, &target_view, Some(blend.clear())));
                        for r in &ranges {
                            let mut e = pass(&mut enc, &target_view, None);
                            e.set_pipeline(&pipeline);
                            e.set_bind_group(0, &bind, &[]);
                            e.set_vertex_buffer(0, vb.slice(..));
                            e.draw(r.clone(), 0..1);
                            drop(e);
                            let mut l = pass(&mut enc, lview, None);
                            l.set_pipeline(lpipe);
                            l.set_bind_group(0, lbind, &[]);
                            l.set_vertex_buffer(0, vb.slice(..));
                            l.draw(r.clone(), 0..1);
                        }
                    }
                    _ => {
                        let mut e = pass(&mut enc, &target_view, Some(blend.clear()));
                        if let Some(vb) = &vbuf {
                            e.set_pipeline(&pipeline);
                            e.set_bind_group(0, &bind, &[]);
                            e.set_vertex_buffer(0, vb.slice(..));
                            e.draw(0..tris.len() as u32, 0..1);
                        }
                    }
                }
                enc.copy_texture_to_buffer(
                    target_tex.as_image_copy(),
                    wgpu::TexelCopyBufferInfo {
                        buffer: &staging,
                        layout: wgpu::TexelCopyBufferLayout {
                            offset: 0,
                            bytes_per_row: Some(row as u32),
                            rows_per_image: Some(th as u32),
                        },
                    },
                    wgpu::Extent3d {
                        width: tw as u32,
                        height: th as u32,
                        depth_or_array_layers: 1,
                    },
                );
                ctx.queue.submit([enc.finish()]);
                let slice = super::map_read(ctx, &staging)?;
                {
                    let data = slice
                        .get_mapped_range()
                        .map_err(|e| GpuError::Readback(e.to_string()))?;
                    for y in 0..th {
                        let bytes = &data[row * y..row * y + tw * texel];
                        for x in 0..tw {
                            // Not sanitised: a NaN here is a bug the tests must see.
                            let q: [f64; 4] = std::array::from_fn(|k| {
                                if texel == 16 {
                                    let b = &bytes[16 * x + 4 * k..16 * x + 4 * k + 4];
                                    f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64
                                } else {
                                    let b = &bytes[8 * x + 2 * k..8 * x + 2 * k + 2];
                                    f16_to_f32(u16::from_le_bytes([b[0], b[1]])) as f64
                                }
                            });
                            pixels[(x0 + x) + width * (y0 + y)] = finish(blend, q, bg, transparent, &color_of);
                        }
                    }
                }
                staging.unmap();
            }
        }
        Ok(Image { width, height, pixels })
    }
}

/// The accumulated target texel over the background, as the ray marcher's `finish`; a
/// projection's value (normalised) takes the colour `color_of` gives it.
fn finish(blend: Blend, q: [f64; 4], bg: [f64; 3], transparent: bool, color_of: &dyn Fn(f64) -> [f64; 3]) -> [f64; 4] {
    if matches!(blend, Blend::Max | Blend::Min | Blend::Average) {
        if !(q[3] > 0.0) {
            return if transparent {
                [0.0; 4]
            } else {
                [bg[0], bg[1], bg[2], 1.0]
            };
        }
        let t = if blend == Blend::Average { q[0] / q[3] } else { q[0] };
        let c = color_of(t.clamp(0.0, 1.0)).map(|x| x.max(0.0));
        return [c[0], c[1], c[2], 1.0];
    }
    let a = q[3].clamp(0.0, 1.0);
    let c = [q[0].max(0.0), q[1].max(0.0), q[2].max(0.0)];
    match blend {
        Blend::Absorb if transparent => [0.0, 0.0, 0.0, a],
        Blend::Absorb => [bg[0] * (1.0 - a), bg[1] * (1.0 - a), bg[2] * (1.0 - a), 1.0],
        Blend::Add if transparent => [c[0], c[1], c[2], 0.0],
        Blend::Add => [c[0] + bg[0], c[1] + bg[1], c[2] + bg[2], 1.0],
        _ if transparent => [c[0], c[1], c[2], a],
        _ => [
            c[0] + (1.0 - a) * bg[0],
            c[1] + (1.0 - a) * bg[1],
            c[2] + (1.0 - a) * bg[2],
            1.0,
        ],
    }
}

/// Renders with a fresh device by slicing; with the notice of a downsampling, if any.
pub fn render(
    options: &super::GpuOptions,
    vol: &crate::volume::Volume,
    t: usize,
    p: &RenderParams,
    width: usize,
    height: usize,
) -> Result<(Image, Option<String>), GpuError> {
    features::slices_features(p)?;
    let ctx = GpuContext::new(options)?;
    let (scene, notice) = super::gpu_scene(&ctx, vol, t, p, width, height);
    Ok((Slicer::new().render(&ctx, &scene, p, width, height)?, notice))
}
