//! The CPU reference's optical integral against closed forms: constant slabs, blend orders,
//! pre-integration, convergence order, identity illustration settings, jitter, halos.

use super::*;

#[test]
fn constant_slab_gives_exp_minus_tau_d_in_every_pixel() {
    let v = open("synth:constant:9");
    let alpha_ref = 0.05;
    let ds0 = 0.1;
    let mut p = RenderParams {
        camera: ortho_along_x(),
        background: [1.0; 3],
        ..Default::default()
    };
    p.transfer.one_d = tf(&[(0.0, [0.3, 0.6, 0.9])], &[(0.0, alpha_ref)], ds0);
    p.optics.model = OpticalModel::AbsorptionOnly;
    let tau = -(1.0f64 - alpha_ref).ln() / ds0;
    let want = (-tau * 2.0).exp();
    for step in [0.37, 0.5, 1.0, 3.0] {
        for jitter in [false, true] {
            p.quality.step_voxels = step;
            p.quality.jitter = jitter;
            let img = render(&v, 0, &p, 9, 9);
            for px in &img.pixels {
                // Exact up to rounding: the last partial step is corrected with its true length,
                // and a jittered ray's part before its first sample is a segment of its own
                // (SPEC §11.3; it was lost: T off by 9e-3 at step 0.37, more at coarser steps).
                assert_close(
                    px[0],
                    want,
                    1e-9,
                    &format!("T = exp(−τD) at step {step}, jitter {jitter}"),
                );
            }
        }
    }
    p.quality.jitter = false;
    // g = Cτ: I = I0 T + C (1 − T), exactly, for emission–absorption.
    p.optics.model = OpticalModel::EmissionAbsorption;
    p.background = [0.9; 3];
    let img = render(&v, 0, &p, 5, 5);
    let i = 0.9 * want + 0.3 * (1.0 - want);
    assert_close(centre(&img)[0], i, 1e-9, "I0 T + C(1 − T)");
}

#[test]
fn front_to_back_equals_back_to_front_on_a_real_scene() {
    let v = open("synth:shepp-logan:48");
    let mut p = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/default.json"
    )))
    .unwrap()
    .preset
    .params;
    p.quality.jitter = false;
    let a = render(&v, 0, &p, 24, 24);
    p.optics.compositing = Compositing::BackToFront;
    let b = render(&v, 0, &p, 24, 24);
    let e = volstudio::render::image::compare(&a, &b);
    assert!(e.max_abs < 1e-12, "FTB vs BTF max |Δ| {}", e.max_abs);
}

#[test]
fn opacity_weighted_images_ignore_the_colour_of_transparent_voxels() {
    let v = open("synth:tissue-bone:32");
    let mut p = RenderParams::default();
    p.camera.distance = 5.0;
    let make = |air: [f64; 3], c: Classification| {
        let mut p = p.clone();
        p.optics.classification = c;
        // Air (value 0) is transparent with an arbitrary colour; tissue and bone are visible.
        // Every visible value (≥ 0.05) has a colour independent of the air colour.
        p.transfer.one_d = tf(
            &[
                (0.0, air),
                (0.05, [0.9, 0.1, 0.1]),
                (0.3, [0.9, 0.1, 0.1]),
                (1.0, [1.0; 3]),
            ],
            &[(0.0, 0.0), (0.05, 0.0), (0.3, 0.05), (1.0, 0.9)],
            1.0 / 64.0,
        );
        p
    };
    for (c, same) in [
        (Classification::PreOpacityWeighted, true),
        (Classification::PreSeparate, false),
    ] {
        let a = render(&v, 0, &make([0.0, 1.0, 0.0], c), 20, 20);
        let b = render(&v, 0, &make([0.0, 0.0, 1.0], c), 20, 20);
        let d = volstudio::render::image::compare(&a, &b).max_abs;
        if same {
            assert!(d < 1e-12, "opacity-weighted images differ by {d}");
        } else {
            assert!(d > 1e-3, "separate interpolation should bleed the air colour ({d})");
        }
    }
}

#[test]
fn preintegration_is_exact_on_the_thin_spike_at_every_step() {
    // SPEC §4.4: τ = 25 per world unit on s ∈ [0.503, 0.513] (0.02 world units of ray), c = 1:
    // α = 1 − e^{−0.5} = 0.3935 whatever the step; point sampling misses the spike at large steps.
    let v = ramp();
    let eps = 1e-9;
    let a = 1.0 - (-25.0f64).exp(); // per ds0 = 1 world unit
    let mut p = RenderParams {
        camera: ortho_along_x(),
        transparent_background: true,
        ..Default::default()
    };
    p.transfer.one_d = tf(
        &[(0.0, [1.0; 3])],
        &[(0.503 - eps, 0.0), (0.503, a), (0.513, a), (0.513 + eps, 0.0)],
        1.0,
    );
    p.shading.model = ShadingModel::None;
    let want = 1.0 - (-0.5f64).exp();
    for step in [8.0, 4.0, 2.0, 1.0, 0.5, 0.25] {
        p.quality.step_voxels = step;
        p.optics.classification = Classification::PreIntegrated;
        let got = centre(&render(&v, 0, &p, 3, 3))[3];
        assert_close(got, want, 1e-3, &format!("pre-integrated α at step {step} voxels"));
        if step >= 4.0 {
            p.optics.classification = Classification::PostClassified;
            let post = centre(&render(&v, 0, &p, 3, 3))[3];
            assert!(
                (post - want).abs() > 0.1,
                "point sampling at step {step} should miss the spike (got {post})"
            );
        }
    }
}

#[test]
fn the_renderers_optical_integral_converges_at_second_order() {
    // Each sample stands for the segment around it (the midpoint rule, SPEC §4.1: second order;
    // a sample at the segment's start, as the renderers had before, measured order 1.0 here).
    // τ = 4s² + 1 per world unit, c = s along a ray of length 1 world unit… here the ray crosses
    // 2 world units while s runs over [0, 1], so τ per world unit is (4s² + 1)/2 and the exact
    // integral is SPEC's 0.42383405336518637 (with c = s, front at s = 0).
    let v = ramp();
    let mut p = RenderParams {
        camera: Camera {
            azimuth_deg: 180.0,
            ..ortho_along_x()
        },
        transparent_background: true,
        ..Default::default()
    };
    // The opacity per ds0 = 1e-3 world units of τ(s) = (4s² + 1)/2, tabulated finely.
    let ds0 = 1e-3;
    let pts: Vec<(f64, f64)> = (0..=2000)
        .map(|i| {
            let s = i as f64 / 2000.0;
            (s, -(-(4.0 * s * s + 1.0) / 2.0 * ds0).exp_m1())
        })
        .collect();
    p.transfer.one_d = tf(&[(0.0, [0.0; 3]), (1.0, [1.0; 3])], &pts, ds0);
    let exact = 0.42383405336518637;
    let err = |step: f64, p: &mut RenderParams| {
        p.quality.step_voxels = step;
        centre(&render(&v, 0, p, 3, 3))[0] - exact
    };
    let (e1, e2) = (err(1.0, &mut p), err(0.25, &mut p));
    // The midpoint rule's error, (h²/24)∫(c·τ·T)'' in SPEC §4.4's units: 1.100e-3 at N = 8 there,
    // so about 1.1e-3·(8/32)² = 6.9e-5 at step 1 (N = 32 segments of s) and 4.3e-6 at 0.25.
    eprintln!("midpoint rule through the renderer: error {e1:.3e} at step 1, {e2:.3e} at step 0.25");
    assert!(e1.abs() < 1e-4 && e2.abs() < 7e-6, "errors {e1:e}, {e2:e}");
    let order = (e1.abs() / e2.abs()).log2() / 2.0;
    assert_close(
        order,
        2.0,
        0.15,
        &format!("midpoint-rule order from errors {e1:e}, {e2:e}"),
    );
}

#[test]
fn illustration_identity_settings_give_the_unenhanced_image_exactly() {
    let v = open("synth:ct-head:32");
    let base = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/ct-soft-tissue.json"
    )))
    .unwrap()
    .preset
    .params;
    let plain = render(&v, 0, &base, 16, 16);
    let mut p = base.clone();
    let il = &mut p.illustration;
    // Every technique switched on with its identity coefficients.
    il.boundary = true;
    il.silhouette = true;
    il.distance_color = true;
    il.boundary_color = true;
    (il.k_gc, il.k_gs, il.k_sc, il.k_ss, il.k_ds, il.k_bs, il.k_bv) = (1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0);
    let same = render(&v, 0, &p, 16, 16);
    let d = volstudio::render::image::compare(&plain, &same).max_abs;
    assert!(d < 1e-12, "identity illustration changed the image by {d}");
    // And a real coefficient does change it.
    p.illustration.k_gs = 10.0;
    assert!(volstudio::render::image::compare(&plain, &render(&v, 0, &p, 16, 16)).max_abs > 1e-3);
}

#[test]
fn jitter_off_is_deterministic_and_jitter_is_reproducible() {
    let v = open("synth:torus:24");
    let mut p = RenderParams::default();
    let a = render(&v, 0, &p, 12, 12);
    assert_eq!(a, render(&v, 0, &p, 12, 12));
    p.quality.jitter = true;
    let j = render(&v, 0, &p, 12, 12);
    assert_eq!(j, render(&v, 0, &p, 12, 12), "jitter comes from a per-pixel hash");
    assert_ne!(a, j);
}

#[test]
fn multiple_scattering_converges_as_samples_grow() {
    let v = open("synth:sphere:16");
    let mut p = RenderParams::default();
    p.optics.model = OpticalModel::MultipleScattering;
    p.transfer.one_d = tf(&[(0.0, [1.0; 3])], &[(0.0, 0.02), (0.9, 0.02), (0.95, 0.0)], 1.0 / 64.0);
    p.background = [0.2; 3];
    let reference = {
        p.optics.samples_per_pixel = 2048;
        render(&v, 0, &p, 6, 6)
    };
    let mut errs = Vec::new();
    for spp in [16, 256] {
        p.optics.samples_per_pixel = spp;
        let img = render(&v, 0, &p, 6, 6);
        assert!(img.is_finite());
        errs.push(volstudio::render::image::compare(&img, &reference).rmse);
    }
    // Monte Carlo error falls as 1/√N: 16× the samples, about a quarter of the error.
    assert!(errs[1] < errs[0] * 0.5, "{errs:?}");
}

#[test]
fn converged_reference_is_close_to_a_fine_render() {
    let v = open("synth:marschner-lobb:24");
    let p = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/bench-ml.json"
    )))
    .unwrap()
    .preset
    .params;
    let mut p = p;
    // bench-ml's transfer function is in u8 units; the f32 phantom runs 0…1.
    for q in p.transfer.one_d.opacity.iter_mut() {
        q.value /= 255.0;
    }
    for q in p.transfer.one_d.color.iter_mut() {
        q.value /= 255.0;
    }
    let reference = render(&v, 0, &p.converged(), 16, 16);
    let coarse = render(&v, 0, &p, 16, 16);
    let e = volstudio::render::image::compare(&coarse, &reference);
    assert!(
        e.psnr > 25.0 && e.psnr.is_finite(),
        "step 0.5 against the converged reference: {e:?}"
    );
}

#[test]
fn preintegrated_segments_take_the_opacity_modulating_terms_too() {
    // Boundary enhancement, silhouettes and halos act on reference-distance opacity; a
    // pre-integrated segment converts its opacity to that, modulates and converts back, so that
    // as ds → 0 both classifications reach the same image (before, pre-integration skipped the
    // terms and the converged reference of an illustration preset lacked them: 20–33 dB apart).
    let v = open("synth:ct-head:32");
    for name in [
        "illustration-boundary",
        "illustration-halos",
        "illustration-silhouette-boundary",
    ] {
        let mut p = Preset::load(std::path::Path::new(&format!(
            "{}/presets/{name}.json",
            env!("CARGO_MANIFEST_DIR")
        )))
        .unwrap()
        .preset
        .params;
        p.quality.step_voxels = 1.0 / 32.0;
        p.quality.jitter = false;
        p.optics.classification = Classification::PostClassified;
        let post = render(&v, 0, &p, 24, 24);
        p.optics.classification = Classification::PreIntegrated;
        let pre = render(&v, 0, &p, 24, 24);
        let e = volstudio::render::image::compare(&post, &pre);
        eprintln!("{name}: post vs pre-integrated at ds = 1/32 voxel: {:.1} dB", e.psnr);
        assert!(
            e.psnr > 38.0,
            "{name}: post-classified and pre-integrated limits differ: {e:?}"
        );
    }
}

#[test]
fn the_halo_field_is_the_sum_of_spec_neighbour_terms() {
    // SPEC §6.1 evaluated directly at every voxel, independently of the renderer's code: central
    // differences of the scene's values (one-sided at the faces, SPEC §8.3) for the gradients,
    // normalised by a normaliser the test sets, and h_n written out from SPEC, for exponents
    // including 0 (where a neighbour pointing away still counts) and an anisotropic grid.
    // Each h_n is weighted by its neighbour's normalised |∇f|, as src/render/halo.rs argues
    // (SPEC's h_n is a neighbour's *potential* contribution, and halos surround strong
    // features); distances are in units of the x spacing.
    use volstudio::render::scene::Scene;
    let mut v = open("synth:tissue-bone:14");
    v.spacing = [v.spacing[0], v.spacing[1] * 1.5, v.spacing[2]];
    let pow = |x: f64, e: f64| if e == 0.0 { 1.0 } else { x.max(0.0).powf(e) };
    for (k_hpe, k_hse, radius) in [(1.0, 2.0, 2), (0.0, 2.0, 1), (2.5, 0.0, 3)] {
        let mut p = RenderParams::default();
        p.illustration.halos = true;
        p.illustration.k_hpe = k_hpe;
        p.illustration.k_hse = k_hse;
        p.illustration.halo_radius_voxels = radius;
        p.camera.azimuth_deg = 20.0;
        p.camera.elevation_deg = 35.0;
        let probe = Scene::new(&v, 0, &p, 8, 8);
        let [nx, ny, nz] = probe.dims();
        let vw = probe.voxel_world();
        let f = probe.values();
        let at = |x: usize, y: usize, z: usize| f[x + nx * (y + ny * z)] as f64;
        let grad = |x: usize, y: usize, z: usize| -> [f64; 3] {
            let c = [x, y, z];
            let n = [nx, ny, nz];
            std::array::from_fn(|k| {
                let (mut a, mut b) = (c, c);
                if c[k] > 0 {
                    a[k] -= 1;
                }
                if c[k] + 1 < n[k] {
                    b[k] += 1;
                }
                (at(b[0], b[1], b[2]) - at(a[0], a[1], a[2])) / ((b[k] - a[k]) as f64 * vw[k])
            })
        };
        let grads: Vec<[f64; 3]> = (0..nx * ny * nz)
            .map(|i| grad(i % nx, (i / nx) % ny, i / (nx * ny)))
            .collect();
        let norm = |g: &[f64; 3]| (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        let g_max = grads.iter().map(norm).fold(0.0, f64::max);
        p.illustration.gradient_normaliser = Some(g_max);
        let s = Scene::new(&v, 0, &p, 8, 8);
        let field = s.halo().expect("halos on");
        let view = s.view().forward.map(|c| -c);
        let r = radius as isize;
        let mut worst = 0.0f64;
        for z in 0..nz as isize {
            for y in 0..ny as isize {
                for x in 0..nx as isize {
                    let mut sum = 0.0;
                    for dz in -r..=r {
                        for dy in -r..=r {
                            for dx in -r..=r {
                                let (a, b, c) = (x + dx, y + dy, z + dz);
                                if (dx, dy, dz) == (0, 0, 0)
                                    || a < 0
                                    || b < 0
                                    || c < 0
                                    || a >= nx as isize
                                    || b >= ny as isize
                                    || c >= nz as isize
                                {
                                    continue;
                                }
                                let g = grads[a as usize + nx * (b as usize + ny * c as usize)];
                                let m = norm(&g);
                                if m == 0.0 {
                                    continue;
                                }
                                let n = g.map(|q| q / m);
                                // P_i − P_n in units of the x spacing.
                                let d = [-(dx as f64) * vw[0], -(dy as f64) * vw[1], -(dz as f64) * vw[2]]
                                    .map(|q| q / vw[0]);
                                let dist = norm(&d);
                                let toward = (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]) / dist;
                                let facing = n[0] * view[0] + n[1] * view[1] + n[2] * view[2];
                                let h_n =
                                    pow(toward.clamp(0.0, 1.0), k_hpe) * pow((1.0 - facing).clamp(0.0, 1.0), k_hse);
                                sum += h_n * (m / g_max) / (dist * dist);
                            }
                        }
                    }
                    let i = x as usize + nx * (y as usize + ny * z as usize);
                    let want = sum * (1.0 - norm(&grads[i]) / g_max);
                    worst = worst.max((field[i] as f64 - want).abs() / want.abs().max(1e-3));
                }
            }
        }
        // The renderer keeps ∇f in f32: a difference of neighbouring values near 1 that differ by
        // 1e-3 keeps 1e-4 of its relative precision (measured worst 2.7e-4 here). A missing or
        // extra factor (the |∇f_n| weight, an exponent, the 1/|d|²) is off by 10⁻¹ or more.
        assert!(
            worst < 1e-3,
            "k_hpe {k_hpe}, k_hse {k_hse}, radius {radius}: the field is off by {worst:.2e} (relative)"
        );
        assert!(field.iter().any(|&h| h > 0.01), "a visible halo somewhere");
    }
}
