//! The texture-slicing renderer: as accurate as the ray marcher at one step, exact on a constant
//! medium, its blend orders and tiles agree.

use super::*;

/// The slicer samples on view-aligned planes, the ray marcher and the reference along each ray,
/// so at one step their images differ by sampling error, not by a bug. The oracle: against a
/// converged CPU reference (step 1/8 voxel), the slicer at the ray marcher's step is about as
/// accurate as the ray marcher (within 2× its mean error plus the 16-bit target's rounding,
/// 2⁻¹¹ relative), for every model, classification, term and both compositing orders.
#[test]
fn slicing_is_as_accurate_as_ray_marching() {
    let Some(ctx) = device() else { return };
    let (mut rm, mut sl) = (RayMarcher::new(), volstudio::gpu::slicer::Slicer::new());
    let v = open("synth:tissue-bone:24");
    let (w, h) = (40, 40);
    let mut count = 0;
    for (i, mut p) in variants().into_iter().enumerate() {
        if features::slices_features(&p).is_err() {
            continue;
        }
        p.camera.distance = 5.0;
        p.background = [0.5, 0.5, 0.5];
        p.quality.step_voxels = 1.0;
        let mut fine = p.clone();
        fine.quality.step_voxels = 0.125;
        fine.quality.jitter = false;
        let reference = cpu_render(&v, 0, &fine, w, h);
        let scene = Scene::new(&v, 0, &p, w, h);
        let marched = rm.render(&ctx, &scene, &p, w, h).unwrap();
        let sliced = sl.render(&ctx, &scene, &p, w, h).unwrap();
        assert!(sliced.is_finite(), "variant {i}: NaN from the slicer");
        let (em, es) = (compare(&marched, &reference), compare(&sliced, &reference));
        eprintln!(
            "slicing variant {i} {:?} {:?}: ray march mean {:.2e} p99 {:.2e}; slices mean {:.2e} p99 {:.2e}",
            p.optics.model, p.optics.compositing, em.mean_abs, em.p99, es.mean_abs, es.p99
        );
        assert!(
            es.mean_abs <= 2.0 * em.mean_abs + 5e-4,
            "variant {i}: slices mean error {:.2e} vs ray march {:.2e}",
            es.mean_abs,
            em.mean_abs
        );
        assert!(
            es.p99 <= 2.0 * em.p99 + 5e-3,
            "variant {i}: slices p99 {:.2e} vs ray march {:.2e}",
            es.p99,
            em.p99
        );
        count += 1;
    }
    assert!(count > 15);
}

/// Absorption through a constant medium: T = (1 − α)^(L/ds0) for a ray that crosses L of the box,
/// whatever the step, exactly where a renderer's segments tile the ray, each counted once: a
/// perspective view at an angle to the box, so that the rays' lengths and the slices' spacing
/// along them vary, at three steps, with and without jitter, through the ray marcher and the
/// slicer (whose slices each stand for the ray half way to their neighbours).
#[test]
fn a_constant_medium_absorbs_exactly_through_both_gpu_renderers_at_every_step() {
    let Some(ctx) = device() else { return };
    let v = open("synth:constant:9");
    let (a, ds0) = (0.05, 0.1);
    let mut p = RenderParams {
        background: [1.0; 3],
        ..Default::default()
    };
    p.camera = Camera {
        azimuth_deg: 30.0,
        elevation_deg: 20.0,
        distance: 4.5,
        ..Default::default()
    };
    p.transfer.one_d.color = vec![volstudio::transfer::ColorPoint::new(0.0, [0.3, 0.6, 0.9])];
    p.transfer.one_d.opacity = vec![volstudio::transfer::OpacityPoint::new(0.0, a)];
    p.transfer.one_d.opacity_unit_distance = ds0;
    p.optics.model = OpticalModel::AbsorptionOnly;
    let (w, h) = (40, 32);
    let (mut rm, mut sl) = (RayMarcher::new(), volstudio::gpu::slicer::Slicer::new());
    let mut inside = 0;
    for step in [0.37, 1.0, 3.0] {
        for jitter in [false, true] {
            p.quality.step_voxels = step;
            p.quality.jitter = jitter;
            let scene = Scene::new(&v, 0, &p, w, h);
            let marched = rm.render(&ctx, &scene, &p, w, h).unwrap();
            let sliced = sl.render(&ctx, &scene, &p, w, h).unwrap();
            let (mut worst_m, mut worst_s) = (0.0f64, 0.0f64);
            for py in 0..h {
                for px in 0..w {
                    let (o, d) = scene.view().ray(px as f64, py as f64, w, h);
                    let len = volstudio::render::camera::intersect_box(o, d, scene.half_extents())
                        .map_or(0.0, |(t0, t1)| t1 - t0);
                    inside += (len > 0.1) as usize;
                    let want = (1.0 - a).powf(len / ds0);
                    worst_m = worst_m.max((marched.pixels[px + w * py][0] - want).abs());
                    // The slices are ds apart in depth, ds / cos θ along this ray: a ray that
                    // crosses the box between two of them meets none (the proxy geometry's limit).
                    let along = scene.step() / (0..3).map(|k| d[k] * scene.view().forward[k]).sum::<f64>();
                    if len > 1.05 * along {
                        worst_s = worst_s.max((sliced.pixels[px + w * py][0] - want).abs());
                    }
                }
            }
            // The ray marcher in f32: a product of up to ~100 factors (measured max 1.3e-6). The
            // slicer blends into an Rgba16Float target, 2⁻¹¹ relative a blend over up to ~100
            // slices (measured max 4.0e-3 at step 0.37, 1e-3 at 3). The faults this test found
            // were larger: the jittered ray marcher lost its part of the ray before the first
            // jittered sample (3e-3 at step 0.37, over the tolerance of 1e-5); the slicer lost up
            // to a segment at every ray's entry before its slices stood for the ray around them
            // (1.5e-2), and counted half a segment twice or not at all where a plane cut the ray
            // at the box's surface (3.6e-2 and 1e-1).
            assert!(
                worst_m < 1e-5,
                "ray march, step {step}, jitter {jitter}: max |T − (1 − α)^(L/ds0)| = {worst_m:e}"
            );
            assert!(
                worst_s < 6e-3,
                "slices, step {step}, jitter {jitter}: max |T − (1 − α)^(L/ds0)| = {worst_s:e}"
            );
            eprintln!("constant medium, step {step}, jitter {jitter}: ray march max error {worst_m:.1e}, slices {worst_s:.1e}");
        }
    }
    assert!(inside > 6 * w * h / 4, "too few rays cross the box: {inside}");
}

#[test]
fn slicing_orders_agree_and_tiles_join() {
    let Some(ctx) = device() else { return };
    let v = open("synth:tissue-bone:24");
    let mut p = RenderParams::default();
    p.camera.distance = 5.0;
    let p = p;
    let mut sl = volstudio::gpu::slicer::Slicer::new();
    let (w, h) = (volstudio::gpu::MAX_TILE + 21, 30);
    let scene = Scene::new(&v, 0, &p, w, h);
    let ftb = sl.render(&ctx, &scene, &p, w, h).unwrap();
    let mut pb = p.clone();
    pb.optics.compositing = Compositing::BackToFront;
    let btf = sl.render(&ctx, &Scene::new(&v, 0, &pb, w, h), &pb, w, h).unwrap();
    // The same slices blended in the two orders: equal up to the 16-bit target's rounding, 2⁻¹¹
    // relative per blend, accumulated differently over the ~80 slices of a ray (measured: max
    // 5e-3, mean 1e-5).
    let e = compare(&ftb, &btf);
    assert!(
        e.max_abs < 1.5e-2 && e.mean_abs < 1e-4,
        "front-to-back vs back-to-front slicing: {e:?}"
    );
    // Tiles join: the tiled image equals the ray marcher's within the sampling difference.
    let marched = RayMarcher::new().render(&ctx, &scene, &p, w, h).unwrap();
    let e = compare(&btf, &marched);
    assert!(e.mean_abs < 2e-2, "tiled slices vs ray march: {e:?}");
    // No slice proxy is lost at the tile seam: columns either side of it match the ray marcher.
    let seam = volstudio::gpu::MAX_TILE;
    for y in 0..h {
        for x in [seam - 1, seam] {
            let (a, b) = (btf.pixels[x + w * y], marched.pixels[x + w * y]);
            assert!(
                (0..3).all(|k| (a[k] - b[k]).abs() < 0.1),
                "seam pixel ({x},{y}): {a:?} vs {b:?}"
            );
        }
    }
}

/// Half-angle slicing (Kniss et al. 2003) against the reference's shadow rays: for a light
/// behind the viewer (slices composited front to back) and one shining toward the eye (back to
/// front), the slicer's shadows are the reference's. The oracle: the reference's image with
/// shadows; the slicer's error against it must be a small part of what the shadows change
/// (the reference with shadows against without), so that an image without shadows, or with the
/// light buffer read at the wrong place or time, fails.
#[test]
fn half_angle_slicing_casts_the_reference_shadows() {
    let Some(ctx) = device() else { return };
    let v = open("synth:tissue-bone:32");
    let (w, h) = (40, 40);
    let mut sl = volstudio::gpu::slicer::Slicer::new();
    for (direction, case) in [
        ([0.6, 0.5, 0.8], "light behind the viewer"),
        ([-0.9, 0.3, -0.2], "light toward the viewer"),
    ] {
        let mut p = RenderParams::default();
        p.camera.distance = 5.0;
        p.camera.azimuth_deg = 30.0;
        p.camera.elevation_deg = 20.0;
        p.background = [0.1, 0.1, 0.1];
        p.optics.model = OpticalModel::SingleScatteringShadows;
        p.optics.albedo = 0.9;
        p.quality.step_voxels = 0.5;
        p.shading.lights = vec![Light {
            headlight: false,
            direction,
            color: [1.0; 3],
            intensity: 1.0,
        }];
        let scene = Scene::new(&v, 0, &p, w, h);
        let eye_to_light = {
            let l = scene.lights()[0].0;
            (0..3).map(|k| l[k] * scene.view().forward[k]).sum::<f64>()
        };
        let sliced = sl.render(&ctx, &scene, &p, w, h).unwrap();
        let reference = cpu_render(&v, 0, &p, w, h);
        let mut unshadowed = p.clone();
        unshadowed.optics.model = OpticalModel::SingleScattering;
        let lit = cpu_render(&v, 0, &unshadowed, w, h);
        let (err, signal) = (compare(&sliced, &reference), compare(&lit, &reference));
        eprintln!(
            "half-angle slicing, {case} (forward·to-light {eye_to_light:.2}): error mean {:.2e} p99 {:.2e}; shadows change the image by mean {:.2e} p99 {:.2e}",
            err.mean_abs, err.p99, signal.mean_abs, signal.p99
        );
        assert!(sliced.is_finite(), "{case}: NaN from the slicer");
        assert!(
            signal.mean_abs > 5e-3,
            "{case}: the scene shows no shadows to test ({signal:?})"
        );
        // The light buffer is bilinear at two texels a voxel and stands for the opacity up to the
        // slab before a sample, where the reference's shadow ray starts a step past it at twice
        // the step: a difference of a few percent of the shadows' effect (measured 0.1–0.2).
        assert!(
            err.mean_abs < 0.3 * signal.mean_abs,
            "{case}: half-angle shadows off by mean {:.2e} against a shadow signal of {:.2e}",
            err.mean_abs,
            signal.mean_abs
        );
    }
}

/// The slicer refuses by name what it cannot draw: multiple scattering, and shadows of more
/// than one light (half-angle slicing follows one light's direction).
#[test]
fn the_slicer_names_what_it_refuses() {
    let mut p = RenderParams::default();
    p.optics.model = OpticalModel::MultipleScattering;
    let e = features::slices_features(&p).unwrap_err().to_string();
    assert!(e.contains("multiple scattering"), "{e}");
    p.optics.model = OpticalModel::SingleScatteringShadows;
    assert!(features::slices_features(&p).is_ok());
    p.shading.lights.push(p.shading.lights[0].clone());
    let e = features::slices_features(&p).unwrap_err().to_string();
    assert!(e.contains("one light"), "{e}");
    for model in [
        OpticalModel::Mip,
        OpticalModel::Minip,
        OpticalModel::Average,
        OpticalModel::Isosurface,
        OpticalModel::SingleScattering,
    ] {
        let mut p = RenderParams::default();
        p.optics.model = model;
        assert!(features::slices_features(&p).is_ok(), "{model:?}");
    }
    let mut p = RenderParams::default();
    p.optics.classification = Classification::PreIntegrated;
    assert!(features::slices_features(&p).is_ok());
}

/// Every shipped preset but multiple scattering renders sliced (the issue found 9 of 28 refused).
#[test]
fn every_shipped_preset_but_multiple_scattering_slices() {
    let mut refused = Vec::new();
    for entry in std::fs::read_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/presets")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "json") {
            let p = Preset::load(&path).unwrap().preset.params;
            if features::slices_features(&p).is_err() {
                refused.push(path.file_stem().unwrap().to_string_lossy().into_owned());
            }
        }
    }
    assert_eq!(
        refused,
        ["optics-multiple-scattering"],
        "refused by the slicer: {refused:?}"
    );
}
