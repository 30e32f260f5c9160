//! Multiple scattering on the GPU against the reference within its Monte Carlo noise, and its
//! passes.

use super::*;

/// Per channel, the largest |mean(a − b)| over blocks of `block` × `block` pixels in units of the
/// block's standard error (the spread of its pixels' differences / √pixels).
fn worst_block_z(a: &volstudio::render::Image, b: &volstudio::render::Image, block: usize) -> f64 {
    let mut worst = 0.0f64;
    for by in (0..a.height).step_by(block) {
        for bx in (0..a.width).step_by(block) {
            for c in 0..3 {
                let d: Vec<f64> = (by..(by + block).min(a.height))
                    .flat_map(|y| (bx..(bx + block).min(a.width)).map(move |x| (x, y)))
                    .map(|(x, y)| a.pixels[x + a.width * y][c] - b.pixels[x + a.width * y][c])
                    .collect();
                let n = d.len() as f64;
                let mean = d.iter().sum::<f64>() / n;
                let var = d.iter().map(|q| (q - mean) * (q - mean)).sum::<f64>() / (n - 1.0);
                // A floor of 1e-4 levels: a block where both are (nearly) noiseless background.
                worst = worst.max(mean.abs() / ((var / n).sqrt() + 1e-4));
            }
        }
    }
    worst
}

#[test]
fn multiple_scattering_on_the_gpu_agrees_with_the_reference_within_its_monte_carlo_noise() {
    let Some(ctx) = device() else { return };
    // The preset's torus (HG g = 0.6, albedo, every bounce) and variants: isotropic with a
    // transparent background (coverage), a back-scattering phase function, and one bounce.
    // The two renderers draw different random numbers, so their images differ by noise alone:
    // per block of 4 × 4 pixels at 64 samples, the mean difference must be within 5 standard
    // errors of that block's own spread (the images are deterministic, so this cannot flake; a
    // biased estimator — a wrong albedo, phase draw, majorant or bounce count — moves whole
    // regions by many standard errors).
    let base = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/optics-multiple-scattering.json"
    )))
    .unwrap()
    .preset
    .params;
    let v = open("synth:torus:32");
    let mut cases = Vec::new();
    cases.push(("preset", base.clone()));
    let mut p = base.clone();
    p.optics.phase = volstudio::optics::phase::Phase::Isotropic;
    p.transparent_background = true;
    cases.push(("isotropic-transparent", p));
    let mut p = base.clone();
    p.optics.phase = volstudio::optics::phase::Phase::HenyeyGreenstein { g: -0.5 };
    p.optics.max_bounces = 1;
    cases.push(("back-scattering-one-bounce", p));
    let mut rm = RayMarcher::new();
    for (name, mut p) in cases {
        p.optics.samples_per_pixel = 64;
        let (w, h) = (32, 32);
        let scene = Scene::new(&v, 0, &p, w, h);
        let gpu = rm.render(&ctx, &scene, &p, w, h).unwrap();
        let cpu = cpu_render(&v, 0, &p, w, h);
        assert!(gpu.is_finite(), "{name}: NaN on the GPU");
        let z = worst_block_z(&gpu, &cpu, 4);
        let e = compare(&gpu, &cpu);
        eprintln!(
            "{name}: worst block {z:.2} standard errors; mean |Δ| {:.3e}, p99 {:.3e}",
            e.mean_abs, e.p99
        );
        assert!(
            z < 5.0,
            "{name}: GPU vs CPU multiple scattering differ by {z:.1} standard errors in a block ({e:?})"
        );
        assert!(cpu.pixels.iter().any(|q| q[0] > 0.05), "{name}: the torus is drawn");
        if p.transparent_background {
            assert!(
                gpu.pixels.iter().any(|q| q[3] > 0.2 && q[3] < 0.999) && gpu.pixels[0][3] == 0.0,
                "{name}: coverage as alpha"
            );
        }
    }
}

#[test]
fn multiple_scattering_accumulates_in_passes_and_stops_when_asked() {
    let Some(ctx) = device() else { return };
    let mut p = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/optics-multiple-scattering.json"
    )))
    .unwrap()
    .preset
    .params;
    p.optics.samples_per_pixel = 11;
    assert_eq!(
        volstudio::gpu::path_passes(11),
        vec![(0, 1), (1, 1), (2, 2), (4, 4), (8, 3)]
    );
    let v = open("synth:torus:24");
    let scene = Scene::new(&v, 0, &p, 24, 24);
    let mut rm = RayMarcher::new();
    let whole = rm.render(&ctx, &scene, &p, 24, 24).unwrap();
    let mut seen = Vec::new();
    let mut images = Vec::new();
    let all = rm
        .render_progressive(&ctx, &scene, &p, 24, 24, &mut |img, done| {
            seen.push(done);
            images.push(img.clone());
            true
        })
        .unwrap();
    assert_eq!(seen, vec![1, 2, 4, 8, 11]);
    assert_eq!(all.pixels, whole.pixels, "passes are deterministic");
    // Two samples are the mean of the first two one-sample passes, up to f32 sums.
    for k in 0..whole.pixels.len() {
        for c in 0..3 {
            let expect = 0.5 * (images[0].pixels[k][c] + (2.0 * images[1].pixels[k][c] - images[0].pixels[k][c]));
            assert!((images[1].pixels[k][c] - expect).abs() < 1e-5);
        }
    }
    let mut calls = 0;
    let early = rm
        .render_progressive(&ctx, &scene, &p, 24, 24, &mut |_, done| {
            calls += 1;
            done < 2
        })
        .unwrap();
    assert_eq!(calls, 2, "stopped after the pass that returned false");
    assert_eq!(early.pixels, images[1].pixels, "the image of the samples so far");
    // More samples, less noise: the 11-sample image is closer to a converged reference than one sample.
    let mut q = p.clone();
    q.optics.samples_per_pixel = 256;
    let reference = cpu_render(&v, 0, &q, 24, 24);
    assert!(compare(&all, &reference).rmse < 0.6 * compare(&images[0], &reference).rmse);
}
