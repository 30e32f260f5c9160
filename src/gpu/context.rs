//! The device: adapter choice ([`GpuOptions`]), limits and features, and the probes at start-up
//! that decide how the renderers reconstruct values (the texture units' filter where it is exact,
//! the packed values buffer on a CPU device).

use super::*;
use wgpu::util::DeviceExt;

/// A device and queue, with the adapter's description.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub adapter_info: wgpu::AdapterInfo,
    /// Whether the renderers reconstruct with the texture units' trilinear filter
    /// (`textureSampleLevel`) instead of eight loads weighted in the shader: only where the
    /// device filters 32-bit floats and a probe at start-up found its weights exact (lavapipe's
    /// are f32; most hardware keeps 8 fractional bits, 100× the error the GPU-vs-CPU tests
    /// allow). [`FilterChoice::Manual`] forces the shader's own filter.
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
    /// The options this device was created with.
    pub options: GpuOptions,
    /// The memory budget when the device was made ([`crate::distributed::serial::budget_bytes`]):
    /// on a CPU device, whose textures are in the machine's memory, the volume textures' default
    /// budget is no more than it (taken once, so the budget does not follow the memory the
    /// textures themselves take).
    pub host_budget: u64,
}

/// Where the packed values buffer replaces the values texture ([`GpuContext::packed_values`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PackedUse {
    /// Never (hardware devices: their texture units filter).
    Never,
    /// For 8-bit samples, the default on CPU devices (lavapipe): two word loads a sample, where
    /// a texture sample there is a long software routine reading four cache lines. 16-bit and
    /// f32 packings measured no faster than their textures, so only 8-bit samples use it.
    EightBit,
    /// For every volume ([`FilterChoice::Packed`]; `Texture` or `Manual`: never).
    Always,
}

impl GpuContext {
    /// Whether a volume goes to this device as 32-bit floats whatever its samples' width: where
    /// the caller asks (`force_f32`) or the options do ([`GpuOptions::upload_f32`]).
    pub fn uploads_f32(&self, force_f32: bool) -> bool {
        force_f32 || self.options.upload_f32
    }

    /// Texels a side a 3D texture may have: the device's limit, or the lower one the options
    /// set ([`GpuOptions::max_texture_3d`]).
    pub fn texture_limit_3d(&self) -> usize {
        let device = self.device.limits().max_texture_dimension_3d;
        self.options.max_texture_3d.map_or(device, |m| m.min(device)) as usize
    }

    /// Bytes the volume textures may take on this device ([`GpuOptions::budget_mib`]; on a CPU
    /// device no more than the memory budget by default, [`GpuContext::host_budget`]).
    pub fn gpu_budget_bytes(&self) -> u64 {
        match self.options.budget_mib {
            Some(m) => m << 20,
            None if self.adapter_info.device_type == wgpu::DeviceType::Cpu => {
                (super::bricked::DEFAULT_BUDGET_MIB << 20).min(self.host_budget)
            }
            None => super::bricked::DEFAULT_GPU_BUDGET_MIB << 20,
        }
    }

    /// Prefers a hardware adapter and falls back to a software one (lavapipe);
    /// [`GpuOptions::adapter`] may force one.
    pub fn new(options: &GpuOptions) -> Result<GpuContext, GpuError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor {
            backends: wgpu::Backends::PRIMARY,
            ..wgpu::InstanceDescriptor::new_without_display_handle()
        });
        let adapters: Vec<wgpu::Adapter> = pollster::block_on(instance.enumerate_adapters(wgpu::Backends::PRIMARY));
        let is_software = |a: &wgpu::Adapter| a.get_info().device_type == wgpu::DeviceType::Cpu;
        let pick = match options.adapter {
            AdapterChoice::Software => adapters.into_iter().find(is_software),
            AdapterChoice::Hardware => adapters.into_iter().find(|a| !is_software(a)),
            AdapterChoice::Any => {
                let mut v = adapters;
                v.sort_by_key(|a| is_software(a));
                v.into_iter().next()
            }
        };
        let adapter = pick.ok_or_else(|| {
            GpuError::NoAdapter(match options.adapter {
                AdapterChoice::Any => "none at all".into(),
                AdapterChoice::Hardware => "none of kind \"hardware\"".into(),
                AdapterChoice::Software => "none of kind \"software\"".into(),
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
                    | wgpu::Features::FLOAT32_BLENDABLE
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
        let packed_values = match options.filter {
            FilterChoice::Packed => PackedUse::Always,
            FilterChoice::Texture | FilterChoice::Manual => PackedUse::Never,
            FilterChoice::Auto if adapter_info.device_type == wgpu::DeviceType::Cpu => PackedUse::EightBit,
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
            options: *options,
            host_budget: crate::distributed::serial::budget_bytes(),
        };
        let forced_manual = options.filter == FilterChoice::Manual;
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
