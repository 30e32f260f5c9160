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
}

/// How slices are blended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
enum Blend {
    /// Premultiplied over, slices drawn far to near.
    BackToFront,
    /// Under (OneMinusDstAlpha, One), near to far.
    FrontToBack,
    /// Emission only: additive.
    Add,
    /// Absorption only: α accumulates as 1 − Π(1 − α).
    Absorb,
}

impl Blend {
    fn of(f: &Features, p: &RenderParams) -> Blend {
        if f.has(Feature::MODEL_EMISSION) {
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
        use wgpu::{BlendComponent, BlendFactor as F, BlendOperation};
        let c = |src, dst| BlendComponent {
            src_factor: src,
            dst_factor: dst,
            operation: BlendOperation::Add,
        };
        let b = match self {
            Blend::BackToFront | Blend::Absorb => c(F::One, F::OneMinusSrcAlpha),
            Blend::FrontToBack => c(F::OneMinusDstAlpha, F::One),
            Blend::Add => c(F::One, F::One),
        };
        wgpu::BlendState { color: b, alpha: b }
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
    pipelines: HashMap<(Features, Blend), (wgpu::RenderPipeline, wgpu::BindGroupLayout)>,
    volumes: Volumes,
}

/// Triangles (world positions) of the view-aligned slices through the box [-half, half], ds
/// apart along the view direction, ordered far to near (`back_to_front`) or near to far.
pub fn slice_triangles(view: &View, half: V3, ds: f64, back_to_front: bool) -> Vec<[f32; 3]> {
    let f = view.forward;
    let corners: Vec<V3> = (0..8)
        .map(|b| DVec3::from([0, 1, 2].map(|k| if b >> k & 1 == 1 { half[k] } else { -half[k] })))
        .collect();
    let depth = |x: V3| f.dot(x) - f.dot(view.eye);
    let (lo, hi) = corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &c| {
        (a.min(depth(c)), b.max(depth(c)))
    });
    // Only planes in front of the eye (perspective); the first half a step in.
    let near = if view.projection == Projection::Perspective {
        lo.max(1e-4)
    } else {
        lo
    };
    if !(ds > 0.0) || !(hi > near) {
        return Vec::new();
    }
    let count = (((hi - near) / ds).floor() as usize + 1).min(1 << 16);
    let edges: Vec<(usize, usize)> = (0..8)
        .flat_map(|a| (0..3).map(move |k| (a, a | 1 << k)))
        .filter(|&(a, b)| a != b)
        .collect();
    let mut tris = Vec::with_capacity(count * 12);
    for j in 0..count {
        let i = if back_to_front { count - 1 - j } else { j };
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
        let c = poly
            .iter()
            .fold([0.0; 3], |acc, p| [acc[0] + p[0], acc[1] + p[1], acc[2] + p[2]])
            .map(|x| x / poly.len() as f64);
        let angle = |p: &V3| {
            let d = DVec3::new(p[0] - c[0], p[1] - c[1], p[2] - c[2]);
            d.dot(view.up).atan2(d.dot(view.right))
        };
        poly.sort_by(|a, b| angle(a).total_cmp(&angle(b)));
        for k in 1..poly.len() - 1 {
            for p in [poly[0], poly[k], poly[k + 1]] {
                tris.push(p.to_array().map(|x| x as f32));
            }
        }
    }
    tris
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

impl Slicer {
    pub fn new() -> Slicer {
        Slicer::default()
    }

    fn pipeline(
        &mut self,
        ctx: &GpuContext,
        f: &Features,
        blend: Blend,
    ) -> &(wgpu::RenderPipeline, wgpu::BindGroupLayout) {
        self.pipelines.entry((f.clone(), blend)).or_insert_with(|| {
            let src = compose::slices_source(f);
            let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("slices"),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            });
            let both = wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT;
            let mut entries = super::shared_layout(f, both, wgpu::ShaderStages::FRAGMENT);
            entries.push(super::layout_entry(
                6,
                both,
                wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
            ));
            let bgl = ctx.device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
                label: Some("slices"),
                entries: &entries,
            });
            let layout = ctx.device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
                label: Some("slices"),
                bind_group_layouts: &[Some(&bgl)],
                ..Default::default()
            });
            let pipeline = ctx.device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("slices"),
                layout: Some(&layout),
                vertex: wgpu::VertexState {
                    module: &module,
                    entry_point: Some("vs_main"),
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
                    entry_point: Some("fs_main"),
                    compilation_options: wgpu::PipelineCompilationOptions {
                        constants: &f.pipeline_constants(),
                        ..Default::default()
                    },
                    targets: &[Some(wgpu::ColorTargetState {
                        format: target(ctx),
                        blend: Some(blend.state()),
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
    pub fn render(
        &mut self,
        ctx: &GpuContext,
        scene: &Scene,
        p: &RenderParams,
        width: usize,
        height: usize,
    ) -> Result<Image, GpuError> {
        let f = features::slices_features(p)?.with(Feature::HW_FILTER, ctx.exact_filtering);
        let blend = Blend::of(&f, p);
        let (lo, hi) = scene.value_range();
        let table = super::ClassTable::of(p, lo, hi);
        let f = f.with(Feature::LUT_EVEN, table.even);
        let dev = &ctx.device;
        let up = self.volumes.ensure(ctx, scene, &f)?;
        let lut_buf = super::lut_buffer(ctx, &table, false);
        let view = scene.view();
        let tris = slice_triangles(view, scene.half_extents(), scene.step(), blend == Blend::BackToFront);
        let mut pixels = vec![[0f64; 4]; width * height];
        let format = target(ctx);
        let texel = format.block_copy_size(None).unwrap_or(8) as usize;
        let bg = p.background;
        let transparent = p.transparent_background;
        let (pipeline, bgl) = {
            let (pl, bgl) = self.pipeline(ctx, &f, blend);
            (pl.clone(), bgl.clone())
        };
        let vbuf = (!tris.is_empty()).then(|| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("slices"),
                contents: bytemuck::cast_slice(&tris),
                usage: wgpu::BufferUsages::VERTEX,
            })
        });
        for y0 in (0..height).step_by(MAX_TILE) {
            for x0 in (0..width).step_by(MAX_TILE) {
                let (tw, th) = ((width - x0).min(MAX_TILE), (height - y0).min(MAX_TILE));
                let u = super::uniforms::Uniforms {
                    value_map: [up.value_map.0, up.value_map.1, 0.0, 0.0],
                    ..super::uniforms::Uniforms::new(scene, p, &table, width, height, x0, y0, tw, th)
                };
                let su = SliceUniforms {
                    forward_ds: [
                        view.forward[0] as f32,
                        view.forward[1] as f32,
                        view.forward[2] as f32,
                        scene.step() as f32,
                    ],
                    tile: [x0 as f32, y0 as f32, tw as f32, th as f32],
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
                let bind = dev.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("slices"),
                    layout: &bgl,
                    entries: &entries,
                });
                let target = dev.create_texture(&wgpu::TextureDescriptor {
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
                let target_view = target.create_view(&wgpu::TextureViewDescriptor::default());
                let row = (tw * texel).next_multiple_of(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT as usize);
                let staging = dev.create_buffer(&wgpu::BufferDescriptor {
                    label: Some("readback"),
                    size: (row * th) as u64,
                    usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                    mapped_at_creation: false,
                });
                let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("slices") });
                {
                    let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                        label: Some("slices"),
                        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                            view: &target_view,
                            depth_slice: None,
                            resolve_target: None,
                            ops: wgpu::Operations {
                                load: wgpu::LoadOp::Clear(wgpu::Color::TRANSPARENT),
                                store: wgpu::StoreOp::Store,
                            },
                        })],
                        depth_stencil_attachment: None,
                        timestamp_writes: None,
                        occlusion_query_set: None,
                        multiview_mask: None,
                    });
                    if let Some(vb) = &vbuf {
                        pass.set_pipeline(&pipeline);
                        pass.set_bind_group(0, &bind, &[]);
                        pass.set_vertex_buffer(0, vb.slice(..));
                        pass.draw(0..tris.len() as u32, 0..1);
                    }
                }
                enc.copy_texture_to_buffer(
                    target.as_image_copy(),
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
                            pixels[(x0 + x) + width * (y0 + y)] = finish(blend, q, bg, transparent);
                        }
                    }
                }
                staging.unmap();
            }
        }
        Ok(Image { width, height, pixels })
    }
}

/// The accumulated target texel over the background, as the ray marcher's `finish`.
fn finish(blend: Blend, q: [f64; 4], bg: [f64; 3], transparent: bool) -> [f64; 4] {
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
