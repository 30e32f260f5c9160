//! Values uploaded in their own width (8- and 16-bit textures, packed buffers) give the image of
//! an f32 upload.

use super::*;

/// The tissue-and-bone phantom as i16 codes with a CT-like rescale (slope 0.5, intercept −1024).
fn ct_like_i16(tb: &Volume) -> Volume {
    let codes: Vec<i16> = (0..tb.voxel_count())
        .map(|i| (tb.data.get_f64(i) * 4000.0 - 1000.0).round() as i16)
        .collect();
    let mut ct = Volume::new("i16", tb.dims, 1, volstudio::volume::VoxelData::I16(codes.into()));
    ct.spacing = tb.spacing;
    ct.value_scale = 0.5;
    ct.value_offset = -1024.0;
    ct.update_stats();
    ct
}

#[test]
fn eight_and_sixteen_bit_volumes_upload_in_their_own_width_with_the_same_image() {
    let Some(mut ctx) = device() else { return };
    // u8 as stored (Marschner–Lobb quantised), and i16 with a CT-like rescale (slope 0.5,
    // intercept −1024) of the tissue-and-bone phantom.
    let ml = open("synth:marschner-lobb-u8:32");
    let tb = open("synth:tissue-bone:32");
    let ct = ct_like_i16(&tb);
    let mut native_seen = 0;
    // With the shader's own filter (as on hardware with 8-bit filter weights) and with the
    // texture units' where this device has them exact on f32: a narrow format is used only where
    // its filter is exact too (lavapipe filters 8-bit textures in fixed point).
    let hw = ctx.exact_filtering;
    for exact in [false, hw] {
        ctx.exact_filtering = exact;
        for (v, bits) in [(&ml, 8), (&ct, 16)] {
            let narrow = if bits == 8 {
                wgpu::TextureFormat::R8Unorm
            } else {
                wgpu::TextureFormat::R16Unorm
            };
            let available = bits == 8 || ctx.norm16;
            let filter_ok = !exact
                || if bits == 8 {
                    ctx.exact_unorm.0
                } else {
                    ctx.exact_unorm.1
                };
            let want = if available && filter_ok {
                narrow
            } else {
                wgpu::TextureFormat::R32Float
            };
            for p in [RenderParams::default(), {
                let mut p = RenderParams::default();
                p.shading.model = ShadingModel::BlinnPhong;
                p.optics.classification = Classification::PreOpacityWeighted;
                p
            }] {
                let (lo, hi) = (v.stats.min, v.stats.max);
                let mut p = p;
                // A smooth ramp over the data range, in data units.
                p.transfer.one_d.opacity = vec![
                    volstudio::transfer::OpacityPoint::new(lo, 0.0),
                    volstudio::transfer::OpacityPoint::new(hi, 0.4),
                ];
                p.transfer.one_d.color = vec![
                    volstudio::transfer::ColorPoint::new(lo, [0.1, 0.2, 0.9]),
                    volstudio::transfer::ColorPoint::new(hi, [1.0, 0.9, 0.3]),
                ];
                p.camera.distance = 5.0;
                let scene = Scene::new(v, 0, &p, 40, 32);
                assert_eq!(
                    volstudio::gpu::values_format(&ctx, &scene, false),
                    want,
                    "{} (texture filter {exact})",
                    v.name
                );
                native_seen += usize::from(want == narrow);
                let mut native = RayMarcher::new();
                let mut wide = RayMarcher::new();
                wide.volumes.force_f32 = true;
                let a = native.render(&ctx, &scene, &p, 40, 32).unwrap();
                let b = wide.render(&ctx, &scene, &p, 40, 32).unwrap();
                let e = compare(&a, &b);
                // The texel is code/255 (or /65535) in f32, mapped back to data units: rounding
                // of 1e-7 relative, far below a LUT entry.
                assert!(
                    e.mean_abs < 1e-6 && e.max_abs < 1e-4,
                    "{} {:?} (texture filter {exact}): native vs f32 upload {e:?}",
                    v.name,
                    p.optics.classification
                );
                assert!(
                    a.pixels.iter().any(|q| q[0] > 0.05),
                    "{}: the image is not blank",
                    v.name
                );
                // And both match the CPU reference.
                let cpu = cpu_render(v, 0, &p, 40, 32);
                assert!(
                    compare(&a, &cpu).mean_abs < 2e-5,
                    "{}: vs CPU {:?}",
                    v.name,
                    compare(&a, &cpu)
                );
            }
        }
    }
    assert!(
        native_seen >= 2,
        "8-bit samples always have a narrow path with the shader's filter"
    );
}

#[test]
fn the_packed_values_buffer_renders_as_the_values_texture_for_every_width() {
    use volstudio::gpu::PackedUse;
    let Some(mut ctx) = device() else { return };
    let ml = open("synth:marschner-lobb-u8:32");
    let tb = open("synth:tissue-bone:32");
    let ct = ct_like_i16(&tb);
    // An axis two voxels thick: one cell, whose far face has weight 1.
    let thin_codes: Vec<u8> = (0..24 * 2 * 16).map(|i| ((i * 37) % 251) as u8).collect();
    let mut thin = Volume::new(
        "thin u8",
        [24, 2, 16],
        1,
        volstudio::volume::VoxelData::U8(thin_codes.into()),
    );
    thin.update_stats();
    // A single image, one voxel thick: a slab one spacing deep (it had no box at all).
    let flat_codes: Vec<u8> = (0..24 * 20).map(|i| ((i * 29) % 239) as u8).collect();
    let mut flat = Volume::new(
        "single image u8",
        [24, 20, 1],
        1,
        volstudio::volume::VoxelData::U8(flat_codes.into()),
    );
    flat.update_stats();
    let mut widths_seen = std::collections::BTreeSet::new();
    for (v, bits) in [(&ml, 8), (&ct, 16), (&tb, 32), (&thin, 8), (&flat, 8)] {
        let mut base = RenderParams::default();
        let (lo, hi) = (v.stats.min, v.stats.max);
        // Transparent a little above the minimum: at the minimum itself, where air lies, f32 and
        // f64 rounding would decide which samples a projection counts.
        let start = lo + 0.05 * (hi - lo);
        base.transfer.one_d.opacity = vec![
            volstudio::transfer::OpacityPoint::new(start, 0.0),
            volstudio::transfer::OpacityPoint::new(hi, 0.6),
        ];
        base.transfer.one_d.color = vec![
            volstudio::transfer::ColorPoint::new(lo, [0.1, 0.2, 0.9]),
            volstudio::transfer::ColorPoint::new(hi, [1.0, 0.9, 0.3]),
        ];
        base.camera.distance = 4.0;
        base.camera.elevation_deg = 35.0;
        base.camera.azimuth_deg = 40.0;
        let mut cases = vec![base.clone()];
        for model in [OpticalModel::Mip, OpticalModel::Isosurface] {
            let mut p = base.clone();
            p.optics.model = model;
            p.optics.isovalue = 0.5 * (lo + hi);
            cases.push(p);
        }
        let mut p = base.clone();
        p.optics.classification = Classification::PreIntegrated;
        cases.push(p.clone());
        p.shading.model = ShadingModel::BlinnPhong;
        cases.push(p);
        for p in &cases {
            let scene = Scene::new(v, 0, p, 40, 32);
            assert_eq!(volstudio::gpu::packed_values_bits(&scene, false), bits, "{}", v.name);
            let f = Features::of(p).unwrap();
            let mut images = Vec::new();
            for use_ in [PackedUse::Never, PackedUse::Always] {
                ctx.packed_values = use_;
                assert_eq!(
                    volstudio::gpu::packed_applies(&ctx, &scene, &f, false),
                    use_ == PackedUse::Always,
                    "{}",
                    v.name
                );
                images.push(RayMarcher::new().render(&ctx, &scene, p, 40, 32).unwrap());
            }
            widths_seen.insert(bits);
            let e = compare(&images[1], &images[0]);
            // Both interpolate the same samples in f32 (the buffer the integer codes, mapped
            // afterwards): rounding of 1e-7 relative, far below a LUT entry; the isosurface's
            // bisection may settle one f32 step apart.
            assert!(
                e.mean_abs < 2e-6 && e.max_abs < 2e-3,
                "{} {:?}: packed buffer vs texture {e:?}",
                v.name,
                p.optics.model
            );
            assert!(
                images[1].pixels.iter().any(|q| q[0].max(q[1]).max(q[2]) > 0.05),
                "{} {:?}: the image is not blank",
                v.name,
                p.optics.model
            );
            let cpu = cpu_render(v, 0, p, 40, 32);
            let c = compare(&images[1], &cpu);
            assert!(
                c.mean_abs < 1e-4,
                "{} {:?} {:?}: packed buffer vs CPU {c:?}",
                v.name,
                p.optics.model,
                p.optics.classification
            );
        }
    }
    assert_eq!(widths_seen.len(), 3);
    // By default a CPU device packs 8-bit volumes only (where it measured faster); hardware never.
    let fresh = GpuContext::new(&volstudio::gpu::GpuOptions::from_env()).unwrap();
    let forced = std::env::var("VOLSTUDIO_FILTER")
        .unwrap_or_default()
        .to_ascii_lowercase();
    let want = match forced.as_str() {
        "packed" => PackedUse::Always,
        "texture" | "manual" => PackedUse::Never,
        _ if fresh.adapter_info.device_type == wgpu::DeviceType::Cpu => PackedUse::EightBit,
        _ => PackedUse::Never,
    };
    assert_eq!(fresh.packed_values, want);
}
