//! The compute ray marcher: a pipeline per shader variant (cached), the frame's uploads and tables,
//! tiled dispatches with progressive passes for path tracing, and the readback of the image.

use super::compose;
use super::features::{Feature, Features};
use super::*;
use crate::render::params::RenderParams;
use crate::render::scene::Scene;
use crate::render::Image;
use std::collections::HashMap;
use wgpu::util::DeviceExt;

/// The compute ray marcher: pipelines cached per feature set, volume textures cached per scene
/// (uploaded again only when the samples change; the halo field follows the view).
pub struct RayMarcher {
    pipelines: HashMap<Features, (wgpu::ComputePipeline, wgpu::BindGroupLayout)>,
    pub volumes: Volumes,
    /// A feature whose code is deleted from the WGSL before composition, as in a build that
    /// never had it (the feature-cost benchmark's baseline).
    without: Option<Feature>,
    /// Skip empty bricks where the frame allows it (on by default; off to measure or check it).
    pub skip_empty: bool,
    /// Whether the classification table goes in a uniform buffer where [`lut_uniform`] allows.
    pub lut_uniform: bool,
    /// Whether the occupancy bits go in a uniform buffer where [`skip_uniform`] allows.
    pub skip_uniform: bool,
    /// The GPU time of the last frame's compute passes from timestamp queries (all tiles
    /// together), where the device has TIMESTAMP_QUERY.
    pub last_gpu_seconds: Option<f64>,
    /// Whether the brick pool's page table goes in a uniform buffer where
    /// [`bricked::pages_uniform`] allows.
    pub pages_uniform: bool,
    /// What the last frame's brick pool showed, where it drew the volume bricked.
    pub last_bricks: Option<super::bricked::BrickReport>,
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
            last_bricks: None,
            pages_uniform: true,
        }
    }

    /// A ray marcher built from a shader source with `feature`'s code deleted (its `// #if`
    /// blocks removed before composition): the renderer as if the feature had never been written.
    pub fn without_feature(feature: Feature) -> RayMarcher {
        RayMarcher {
            without: Some(feature),
            ..RayMarcher::new()
        }
    }

    fn pipeline(&mut self, ctx: &GpuContext, f: &Features) -> &(wgpu::ComputePipeline, wgpu::BindGroupLayout) {
        let without = self.without;
        self.pipelines.entry(f.clone()).or_insert_with(|| {
            let src = match without {
                Some(feature) => compose::raymarch_source_without(f, feature),
                None => compose::raymarch_source(f),
            };
            let module = ctx.device.create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some("raymarch"),
                source: wgpu::ShaderSource::Wgsl(src.into()),
            });
            let compute = wgpu::ShaderStages::COMPUTE;
            let mut entries = shared_layout(f, compute, compute);
            entries.push(layout_entry(
                Feature::RAYMARCH.slot(),
                compute,
                wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Storage { read_only: false },
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
            ));
            if f.has(Feature::SKIP) {
                let ty = if f.has(Feature::SKIP_UNIFORM) {
                    wgpu::BufferBindingType::Uniform
                } else {
                    wgpu::BufferBindingType::Storage { read_only: true }
                };
                entries.push(layout_entry(
                    Feature::SKIP.slot(),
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
            if f.has(Feature::PHASE) {
                entries.push(layout_entry(Feature::PHASE.slot(), compute, storage));
            }
            if f.has(Feature::PREINT) {
                entries.push(layout_entry(Feature::PREINT.slot(), compute, storage));
            }
            if f.has(Feature::PACKED) {
                entries.push(layout_entry(Feature::PACKED.slot(), compute, storage));
            }
            if f.has(Feature::BRICKED) {
                let ty = if f.has(Feature::BRICKED_UNIFORM) {
                    wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    }
                } else {
                    storage
                };
                entries.push(layout_entry(Feature::BRICKED.slot(), compute, ty));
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
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &f.pipeline_constants(),
                    ..Default::default()
                },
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
        let f = Features::of(p)?.with(Feature::HW_FILTER, ctx.exact_filtering);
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
            .with(Feature::SKIP, occupancy.is_some())
            .with(Feature::SKIP_UNIFORM, occupancy.as_ref().is_some_and(|o| o.1));
        let dev = &ctx.device;
        let format = values_format(ctx, scene, self.volumes.force_f32);
        let bricked = bricked::wants_bricks(ctx, scene, &f, format, self.volumes.force_bricks)
            .then(|| {
                let lut = table.value_opacity();
                let request = bricked::BrickRequest {
                    features: &f,
                    lut: &lut,
                    // Empty bricks read as a transparent value: where no transparent sample
                    // adds anything, exactly as empty-space skipping needs.
                    empties: skip_applies(&f),
                    width,
                    height,
                    force_f32: self.volumes.force_f32,
                    uniform: self.pages_uniform,
                };
                self.volumes.pool.frame(ctx, scene, &request)
            })
            .transpose()?;
        self.last_bricks = bricked.as_ref().map(|b| b.report.clone());
        let f = f
            .with(Feature::BRICKED, bricked.is_some())
            .with(Feature::BRICKED_UNIFORM, bricked.as_ref().is_some_and(|b| b.uniform));
        let (up, pages, packed) = match bricked {
            Some(b) => (b.uploaded, Some(b.pages), None),
            None => {
                let up = self.volumes.ensure(ctx, scene, &f)?;
                (up, None, self.volumes.packed(ctx, scene, &f))
            }
        };
        let f = match &packed {
            Some((_, bits, _)) => f
                .with(Feature::PACKED, true)
                .with(Feature::PACKED8, *bits == 8)
                .with(Feature::PACKED16, *bits == 16),
            None => f,
        };
        let f = f
            .with(Feature::LUT_UNIFORM, self.lut_uniform && lut_uniform(ctx, &table))
            .with(Feature::LUT_EVEN, table.even);
        let lut_buf = lut_buffer(ctx, &table, f.has(Feature::LUT_UNIFORM));
        let storage = |label: &str, bytes: &[u8]| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some(label),
                contents: bytes,
                usage: wgpu::BufferUsages::STORAGE,
            })
        };
        let path = f.has(Feature::MODEL_PATH);
        let phase = f.has(Feature::PHASE).then(|| {
            let mut t = phase_table(p);
            if path {
                t.extend(phase_inverse_cdf(p));
            }
            storage("phase", bytemuck::cast_slice(&t))
        });
        let preint = f
            .has(Feature::PREINT)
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
                    f.has(Feature::HW_FILTER).then_some(&ctx.linear),
                );
                entries.push(wgpu::BindGroupEntry {
                    binding: Feature::RAYMARCH.slot(),
                    resource: out.as_entire_binding(),
                });
                if let Some((o, _)) = &occupancy {
                    entries.push(wgpu::BindGroupEntry {
                        binding: Feature::SKIP.slot(),
                        resource: o.as_entire_binding(),
                    });
                }
                if let Some(b) = &phase {
                    entries.push(wgpu::BindGroupEntry {
                        binding: Feature::PHASE.slot(),
                        resource: b.as_entire_binding(),
                    });
                }
                if let Some(b) = &preint {
                    entries.push(wgpu::BindGroupEntry {
                        binding: Feature::PREINT.slot(),
                        resource: b.as_entire_binding(),
                    });
                }
                if let Some(b) = &pages {
                    entries.push(wgpu::BindGroupEntry {
                        binding: Feature::BRICKED.slot(),
                        resource: b.as_entire_binding(),
                    });
                }
                if let Some((b, _, _)) = &packed {
                    entries.push(wgpu::BindGroupEntry {
                        binding: Feature::PACKED.slot(),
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
    let spp = spp.clamp(1, crate::render::scene::MAX_SAMPLES_PER_PIXEL);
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
