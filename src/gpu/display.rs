//! Shows a rendered image on a window's render pass: the studio's viewport, drawn through
//! egui-wgpu's paint callback (src/ui) on the window's device. The image is uploaded once per new
//! frame and drawn as one quad over the viewport the pass has set, bilinearly scaled where it is
//! smaller (a preview). Knows nothing of egui.
//!
//! Why not an egui texture: on lavapipe egui-wgpu's fragment shader costs several times this one
//! (`shaders/display.wgsl` explains why), and the window repaints on every pointer motion, on
//! the cores the view's renderer needs.

use crate::render::Image;

pub const DISPLAY_WGSL: &str = include_str!("../../shaders/display.wgsl");

/// Premultiplied, sRGB-encoded RGBA8 rows, top first: what the display texture holds. The same
/// texels as egui's own texture of the image ([`Image::to_rgba8`], then premultiplied in the
/// encoded values and rounded as egui's `Color32::from_rgba_unmultiplied`), so the viewport looks
/// the same drawn either way.
pub fn premultiplied_rgba8(image: &Image) -> Vec<u8> {
    let mut out = image.to_rgba8();
    for p in out.chunks_exact_mut(4) {
        let a = p[3] as u16;
        for c in &mut p[..3] {
            let x = *c as u16 * a + 128;
            *c = ((x + (x >> 8)) >> 8) as u8;
        }
    }
    out
}

/// The pipeline for one framebuffer format, and the image last uploaded.
pub struct ImageDisplay {
    pipeline: wgpu::RenderPipeline,
    layout: wgpu::BindGroupLayout,
    sampler: wgpu::Sampler,
    shown: Option<Shown>,
}

struct Shown {
    texture: wgpu::Texture,
    bind_group: wgpu::BindGroup,
    serial: u64,
}

impl ImageDisplay {
    /// The pipeline for a framebuffer of `target` format (decoding in the shader for an sRGB one).
    pub fn new(device: &wgpu::Device, target: wgpu::TextureFormat) -> ImageDisplay {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("display"),
            source: wgpu::ShaderSource::Wgsl(DISPLAY_WGSL.into()),
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("display"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Float { filterable: true },
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::FRAGMENT,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
                    count: None,
                },
            ],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("display"),
            bind_group_layouts: &[Some(&layout)],
            ..Default::default()
        });
        let pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("display"),
            layout: Some(&pipeline_layout),
            vertex: wgpu::VertexState {
                module: &module,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[],
            },
            primitive: wgpu::PrimitiveState::default(),
            depth_stencil: None,
            multisample: wgpu::MultisampleState::default(),
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some(if target.is_srgb() { "fs_linear" } else { "fs_gamma" }),
                compilation_options: Default::default(),
                // Over the panel, as egui blends: a transparent background shows it.
                targets: &[Some(wgpu::ColorTargetState {
                    format: target,
                    blend: Some(wgpu::BlendState::PREMULTIPLIED_ALPHA_BLENDING),
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let sampler = device.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("display"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        ImageDisplay {
            pipeline,
            layout,
            sampler,
            shown: None,
        }
    }

    /// The serial of the image uploaded last, if any.
    pub fn serial(&self) -> Option<u64> {
        self.shown.as_ref().map(|s| s.serial)
    }

    /// Uploads `rgba` ([`premultiplied_rgba8`], `width` × `height`) as image `serial`, unless that
    /// one is already there; a texture of another size is made anew.
    pub fn upload(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        serial: u64,
        width: u32,
        height: u32,
        rgba: &[u8],
    ) {
        if self.serial() == Some(serial)
            || width == 0
            || height == 0
            || rgba.len() != (width as usize) * (height as usize) * 4
        {
            return;
        }
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let same_size = self.shown.as_ref().is_some_and(|s| s.texture.size() == size);
        if !same_size {
            let texture = device.create_texture(&wgpu::TextureDescriptor {
                label: Some("viewport image"),
                size,
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: wgpu::TextureFormat::Rgba8Unorm,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            });
            let view = texture.create_view(&Default::default());
            let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("display"),
                layout: &self.layout,
                entries: &[
                    wgpu::BindGroupEntry {
                        binding: 0,
                        resource: wgpu::BindingResource::TextureView(&view),
                    },
                    wgpu::BindGroupEntry {
                        binding: 1,
                        resource: wgpu::BindingResource::Sampler(&self.sampler),
                    },
                ],
            });
            self.shown = Some(Shown {
                texture,
                bind_group,
                serial,
            });
        }
        if let Some(s) = &mut self.shown {
            queue.write_texture(
                wgpu::TexelCopyTextureInfo {
                    texture: &s.texture,
                    mip_level: 0,
                    origin: wgpu::Origin3d::ZERO,
                    aspect: wgpu::TextureAspect::All,
                },
                rgba,
                wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(4 * width),
                    rows_per_image: Some(height),
                },
                size,
            );
            s.serial = serial;
        }
    }

    /// Draws the image over the pass's viewport (nothing before the first upload).
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        if let Some(s) = &self.shown {
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &s.bind_group, &[]);
            pass.draw(0..6, 0..1);
        }
    }
}
