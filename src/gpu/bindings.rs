//! The bind-group layout and entries every GPU renderer shares (uniforms, values, classification
//! table, gradients, halos, sampler), in the order the shaders' bindings declare.

use super::features::{Feature, Features};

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

/// The bindings both renderers declare in shaders/lib/common.wgsl: 0 the uniforms (seen by
/// `uniform_stages`), 1 the values, 2 the LUT, and 4 the gradients and 5 the halo field when
/// the features use them (seen by `stages`).
pub(crate) fn shared_layout(
    f: &Features,
    uniform_stages: wgpu::ShaderStages,
    stages: wgpu::ShaderStages,
) -> Vec<wgpu::BindGroupLayoutEntry> {
    let filterable = f.has(Feature::HW_FILTER);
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
                ty: if f.has(Feature::LUT_UNIFORM) {
                    wgpu::BufferBindingType::Uniform
                } else {
                    wgpu::BufferBindingType::Storage { read_only: true }
                },
                has_dynamic_offset: false,
                min_binding_size: None,
            },
        ),
    ];
    if f.has(Feature::GRADIENTS) {
        entries.push(tex(Feature::GRADIENTS.slot()));
    }
    if f.has(Feature::HALOS) {
        entries.push(tex(Feature::HALOS.slot()));
    }
    if filterable {
        entries.push(layout_entry(
            Feature::HW_FILTER.slot(),
            stages,
            wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        ));
    }
    entries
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
            binding: Feature::GRADIENTS.slot(),
            resource: wgpu::BindingResource::TextureView(g),
        });
    }
    if let Some(h) = halos {
        entries.push(wgpu::BindGroupEntry {
            binding: Feature::HALOS.slot(),
            resource: wgpu::BindingResource::TextureView(h),
        });
    }
    if let Some(s) = linear {
        entries.push(wgpu::BindGroupEntry {
            binding: Feature::HW_FILTER.slot(),
            resource: wgpu::BindingResource::Sampler(s),
        });
    }
    entries
}
