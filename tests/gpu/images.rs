//! GPU images against the CPU reference: every model, term and blend mode, every shipped preset,
//! tiles, extreme cases, the 3D texture limit.

use super::*;

#[test]
fn gpu_matches_the_cpu_reference_for_each_model_term_and_blend_mode() {
    let Some(ctx) = device() else { return };
    let mut rm = RayMarcher::new();
    let v = open("synth:tissue-bone:24");
    let smooth = |p: &mut RenderParams| {
        p.transfer.one_d.color = vec![
            volstudio::transfer::ColorPoint::new(0.0, [0.2, 0.3, 0.9]),
            volstudio::transfer::ColorPoint::new(1.0, [1.0, 0.8, 0.5]),
        ];
        p.transfer.one_d.opacity = vec![
            volstudio::transfer::OpacityPoint::new(0.0, 0.0),
            volstudio::transfer::OpacityPoint::new(1.0, 0.3),
        ];
    };
    for (i, mut p) in variants().into_iter().enumerate() {
        if p.optics.model == OpticalModel::MultipleScattering {
            continue; // Monte Carlo: compared within its noise in `multiple_scattering_on_the_gpu_…`
        }
        smooth(&mut p);
        if p.transfer.one_d.gradient_opacity.is_some() {
            // Opacity rising with |∇f| (knots off the table's entries).
            p.transfer.one_d.gradient_opacity = Some(vec![
                volstudio::transfer::OpacityPoint::new(0.03, 0.2),
                volstudio::transfer::OpacityPoint::new(0.61, 1.3),
            ]);
        }
        if p.transfer.kind == TransferKind::TwoD {
            // Smooth widgets: Gaussians, and a triangle (piecewise linear) over a wide range.
            use volstudio::transfer::{Widget, WidgetShape};
            p.transfer.two_d.widgets = vec![
                Widget {
                    shape: WidgetShape::Gaussian {
                        value: 0.35,
                        gradient: 0.3,
                        sigma_value: 0.15,
                        sigma_gradient: 0.25,
                    },
                    color: [0.9, 0.4, 0.2],
                    opacity: 0.25,
                },
                Widget {
                    shape: WidgetShape::Gaussian {
                        value: 0.8,
                        gradient: 0.1,
                        sigma_value: 0.2,
                        sigma_gradient: 0.4,
                    },
                    color: [0.2, 0.5, 1.0],
                    opacity: 0.2,
                },
                Widget {
                    shape: WidgetShape::Triangle {
                        value: 0.6,
                        half_width: 0.5,
                        gradient_min: 0.0,
                        gradient_max: 1.0,
                    },
                    color: [0.3, 0.9, 0.3],
                    opacity: 0.15,
                },
            ];
        }
        p.camera.distance = 5.0;
        p.optics.isovalue = 0.6;
        // Grey, so that absorption-only images are not black on black.
        p.background = [0.5, 0.5, 0.5];
        if p.optics.classification == Classification::PreIntegrated {
            // The table resolves the transfer function to 1/255 of the range where the CPU
            // integrates it exactly (SPEC §4). Measured with midpoint cells: mean 4e-6, p99 2e-5
            // (emission–absorption); emission only adds every segment's error unattenuated: mean
            // 1.5e-5, p99 3e-4. Allowed: mean 5e-5, p99 1e-3 (a table of entries at the grid
            // values instead of the cells' midpoints gives p99 7e-3).
            check(
                &ctx,
                &mut rm,
                &v,
                &p,
                &format!("variant-{i}-{:?}-preintegrated", p.optics.model),
                5e-5,
                1e-3,
            );
            continue;
        }
        let name = format!(
            "variant-{i}-{:?}-{:?}-{:?}-{:?}",
            p.optics.model, p.optics.classification, p.quality.reconstruction, p.shading.model
        );
        check(&ctx, &mut rm, &v, &p, &name, MEAN, P99);
    }
}

#[test]
fn gpu_matches_the_cpu_reference_on_every_preset_it_supports() {
    let Some(ctx) = device() else { return };
    let mut rm = RayMarcher::new();
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets");
    let mut count = 0;
    let mut files: Vec<_> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    for f in files {
        let p = Preset::load(&f).unwrap().preset;
        // Monte Carlo presets are compared statistically (`multiple_scattering_on_the_gpu_…`).
        if Features::of(&p.params).is_err() || p.params.optics.model == OpticalModel::MultipleScattering {
            continue;
        }
        let Some(spec) = p.volume.as_deref().and_then(|s| s.strip_prefix("synth:")) else {
            continue;
        };
        let v = open(&format!("synth:{}:32", spec.split(':').next().unwrap()));
        // Presets use sharp transfer functions (Shepp–Logan's features 0.01 wide over a range of 2;
        // thin skull ramps). The GPU's knotted table is exact at every knot (`gpu::knotted`); a
        // fixed 1024 entries evenly spaced cut the corners of those features, and the default
        // measured mean 2.3e-3, p99 5.5e-2 (28 dB against the converged reference at 460×250,
        // where the CPU reached 54 dB). With 64 entries across the narrowest gap the largest were
        // the default's, mean 1.6e-4 and p99 4.4e-3; knotted, the default measures mean 4e-7 and
        // p99 1.2e-5. The largest now are MinIP's mean 1.6e-4 (one pixel whose minimum sits on a
        // feature edge, 0.3 off) and the pre-integrated preset's p99 3.1e-3 (its own table, over
        // 256 values). Allowed: mean 3e-4, p99 6e-3.
        check(
            &ctx,
            &mut rm,
            &v,
            &p.params,
            f.file_stem().unwrap().to_str().unwrap(),
            3e-4,
            6e-3,
        );
        count += 1;
    }
    assert!(count >= 15, "only {count} presets ran on the GPU");
}

/// The studio compiles the previews' shader variant while idle after a full frame (a software
/// GPU compiles at the first dispatch: the first preview after start took 0.21–0.35 s with a cold
/// shader cache, 20–50 ms warmed) by rendering the preview's parameters at a few pixels through
/// the full frame's scene: that must build the very pipeline the previews then use, whatever
/// their size and step.
#[test]
fn a_tiny_frame_of_the_previews_parameters_builds_the_previews_pipeline() {
    let Some(ctx) = device() else { return };
    let v = open("synth:shepp-logan:32");
    let preset = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/default.json"
    )))
    .unwrap()
    .preset;
    let mut rm = RayMarcher::new();
    let mut scene = Scene::new(&v, 0, &preset.params, 64, 48);
    rm.render(&ctx, &scene, &preset.params, 64, 48).unwrap();
    assert_eq!(rm.pipelines_built(), 1);
    let warm = volstudio::ui::preview_preset(&preset, preset.params.quality.step_voxels);
    rm.render(
        &ctx,
        &scene,
        &warm.params,
        volstudio::ui::WARM_SIZE,
        volstudio::ui::WARM_SIZE,
    )
    .unwrap();
    assert_eq!(
        rm.pipelines_built(),
        2,
        "the preview's variant is the full frame's (jitter is on in the default)"
    );
    for (step, w, h) in [(1.0, 16, 12), (2.7, 23, 12), (4.0, 8, 8)] {
        let p = volstudio::ui::preview_preset(&preset, step).params;
        scene.set_camera_keeping_halos(&p.camera, w, h);
        let img = rm.render(&ctx, &scene, &p, w, h).unwrap();
        assert!(img.is_finite());
        assert_eq!(
            rm.pipelines_built(),
            2,
            "a preview at step {step}, {w} × {h} needed another pipeline"
        );
    }
}

#[test]
fn large_images_render_in_tiles() {
    let Some(ctx) = device() else { return };
    let v = open("synth:sphere:16");
    let p = RenderParams::default();
    let (w, h) = (volstudio::gpu::MAX_TILE + 37, 40);
    let scene = Scene::new(&v, 0, &p, w, h);
    let img = RayMarcher::new().render(&ctx, &scene, &p, w, h).unwrap();
    let cpu = cpu_render(&v, 0, &p, w, h);
    let e = compare(&img, &cpu);
    assert!(e.mean_abs < MEAN && e.p99 < P99, "tiled render differs: {e:?}");
}

#[test]
fn extreme_cases_render_finite_images_on_the_gpu() {
    let Some(ctx) = device() else { return };
    let mut rm = RayMarcher::new();
    let report = volstudio::cli::stress::run(1000, 200, 4, Some((&ctx, &mut rm)));
    eprintln!("GPU stress: {report:?}");
    assert!(report.failures.is_empty(), "{:#?}", report.failures);
    assert!(report.gpu_rendered > 20, "too few cases reached the GPU: {report:?}");
}

#[test]
fn timestamp_queries_time_the_ray_marcher_where_the_device_has_them() {
    let Some(ctx) = device() else { return };
    let v = open("synth:sphere:24");
    let p = RenderParams::default();
    let scene = Scene::new(&v, 0, &p, 64, 64);
    let mut rm = RayMarcher::new();
    let t = std::time::Instant::now();
    rm.render(&ctx, &scene, &p, 64, 64).unwrap();
    let wall = t.elapsed().as_secs_f64();
    match rm.last_gpu_seconds {
        Some(g) => assert!(g > 0.0 && g <= wall, "GPU time {g} s within the frame's {wall} s"),
        None => assert!(
            !ctx.device.features().contains(wgpu::Features::TIMESTAMP_QUERY),
            "the device has timestamp queries, yet no GPU time"
        ),
    }
}

#[test]
fn a_volume_over_the_3d_texture_limit_is_bricked_by_the_ray_marcher_and_refused_by_name_by_the_slicer() {
    let Some(ctx) = device() else { return };
    let limit = ctx.texture_limit_3d();
    let n = 2 * 2 * (limit + 1);
    let mut v = Volume::new(
        "tall",
        [2, 2, limit + 1],
        1,
        volstudio::volume::VoxelData::F32((0..n).map(|i| (i % 7) as f32).collect()),
    );
    v.update_stats();
    let p = RenderParams::default();
    let scene = Scene::new(&v, 0, &p, 8, 8);
    let mut rm = RayMarcher::new();
    let img = rm.render(&ctx, &scene, &p, 8, 8).unwrap();
    assert!(img.is_finite());
    let r = rm.last_bricks.expect("bricked");
    assert!(r.full_resolution(), "{}", r.line());
    let e = volstudio::gpu::slicer::Slicer::new()
        .render(&ctx, &scene, &p, 8, 8)
        .unwrap_err()
        .to_string();
    assert!(e.contains(&format!("at most {limit}")), "{e}");
}

#[test]
fn a_volume_over_the_3d_texture_limit_is_drawn_at_full_resolution_bricked_as_the_reference_draws_it() {
    // A 128 limit (`VOLSTUDIO_MAX_TEXTURE_3D`): slots of 32³, bricks of 28³.
    let mut options = volstudio::gpu::GpuOptions::from_env();
    options.max_texture_3d = Some(128);
    if device().is_none() {
        return;
    }
    // A slab 428 samples deep over a 12² square, four periods along z: over the limit by 300.
    let dims = [12, 12, 428];
    let h = 2.0 / (dims[2] - 1) as f64;
    let mut data = Vec::with_capacity(dims.iter().product());
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                let r = ((x as f64 - 5.5).powi(2) + (y as f64 - 5.5).powi(2)).sqrt() / 5.5;
                data.push(
                    ((0.5 + 0.4 * (4.0 * std::f64::consts::PI * z as f64 * h).sin()) * (1.0 - r).max(0.0)) as f32,
                );
            }
        }
    }
    let mut v = Volume::new("deep", dims, 1, volstudio::volume::VoxelData::F32(data.into()));
    v.spacing = [2.0 / 11.0, 2.0 / 11.0, h];
    v.origin = [-1.0; 3];
    v.update_stats();
    let mut p = RenderParams::default();
    p.camera.azimuth_deg = 90.0;
    p.camera.elevation_deg = 0.0;
    let (gpu, notice) = volstudio::gpu::render(&options, &std::sync::Arc::new(v.clone()), 0, &p, 48, 48).unwrap();
    let notice = notice.expect("a notice of the bricking");
    assert!(
        notice.contains("bricks of 28³") && notice.contains("all at full resolution") && notice.contains("limit 128"),
        "{notice}"
    );
    let cpu = cpu_render(&v, 0, &p, 48, 48);
    // Every voxel drawn: the plain GPU-vs-reference bounds, not the downsampling's wider ones.
    assert_images_close(&gpu, &cpu, "bricked over the limit", MEAN, P99);
    assert!(gpu.pixels.iter().any(|q| q[0] > 0.05), "the slab is drawn");
    // The slicer's slices read one texture: it draws the volume downsampled, and says so.
    let (_, notice) = volstudio::gpu::slicer::render(&options, &v, 0, &p, 48, 48).unwrap();
    let notice = notice.expect("a notice of the downsampling");
    assert!(
        notice.contains("limit of 128") && notice.contains("12 × 12 × 128"),
        "{notice}"
    );
}
