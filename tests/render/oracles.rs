//! SPEC's closed forms through the renderers themselves: the CPU reference, and the GPU ray
//! marcher and slicer where they have the path. Max's integrals for linear and varying
//! extinction and the emission-only limit (§3.4), the early-termination bound (§1.4),
//! opacity-weighted interpolation of an affine classifier (§2.5), pre-integration of a linear
//! transfer function (§4.4), reconstruction at the samples (§8.4) and the mean optical depth of
//! jittered rays (§11.4).

use super::*;
use crate::support::device::device;
use volstudio::gpu::features::slices_features;
use volstudio::gpu::slicer::Slicer;
use volstudio::gpu::{GpuContext, RayMarcher};
use volstudio::render::Scene;

/// The renderers that draw `p`, each with its image and the tolerance of its arithmetic against
/// an exact value of order 1: the CPU reference in f64 (1e-9: rounding of a few hundred
/// segments, and the transfer function's knots interpolated linearly where the oracle's
/// opacity is exponential, below 1e-10 at the knot spacings used here); the ray marcher in f32
/// through a 1024-entry table (2e-5: the constant-medium test measured 1.3e-6 for the f32
/// product alone, and a smooth function between table entries adds up to |α''|Δ²/8); the slicer
/// blending into an Rgba16Float target (6e-3: 2⁻¹¹ relative a blend over up to a few hundred
/// slices, the bound its constant-medium test measured).
fn renderers(
    ctx: Option<&GpuContext>,
    v: &Volume,
    p: &RenderParams,
    w: usize,
    h: usize,
) -> Vec<(&'static str, Image, f64)> {
    let mut out = vec![("cpu", render(v, 0, p, w, h), 1e-9)];
    if let Some(ctx) = ctx {
        let scene = Scene::new(v, 0, p, w, h);
        out.push((
            "ray march",
            RayMarcher::new().render(ctx, &scene, p, w, h).unwrap(),
            2e-5,
        ));
        if slices_features(p).is_ok() {
            out.push(("slices", Slicer::new().render(ctx, &scene, p, w, h).unwrap(), 6e-3));
        }
    }
    out
}

/// Opacity per reference distance `ds0` of extinction `tau(s)` (per world unit), tabulated at
/// `n + 1` knots over s ∈ [0, 1].
fn opacity_of(tau: impl Fn(f64) -> f64, n: usize, ds0: f64) -> Vec<(f64, f64)> {
    (0..=n)
        .map(|i| {
            let s = i as f64 / n as f64;
            (s, -(-tau(s) * ds0).exp_m1())
        })
        .collect()
}

/// The ramp seen along x (every ray crosses 2 world units while s runs over [0, 1]) in the
/// emission–absorption model with a constant colour `c` over background `bg`.
fn ramp_params(opacity: &[(f64, f64)], ds0: f64, c: f64, bg: f64) -> RenderParams {
    let mut p = RenderParams {
        camera: ortho_along_x(),
        background: [bg; 3],
        ..Default::default()
    };
    p.transfer.one_d = tf(&[(0.0, [c; 3])], opacity, ds0);
    p.shading.model = ShadingModel::None;
    p
}

#[test]
fn linear_extinction_is_integrated_exactly_at_every_step() {
    // SPEC §3.4: τ varying linearly, ∫τ = 1 over the ray: T = e⁻¹ = 0.3678794412, and with g = Cτ
    // (C = 0.4, I0 = 0.9) I = I0 T + C(1 − T) = 0.5839397206. Each segment's sample at its middle
    // integrates a linear τ exactly, so this holds at every step; a sample at the segment's start
    // (first order) is off by 0.04 in T at step 8. A jittered ray samples its two partial
    // segments 3/8 of their length in (unbiased over the offsets, `sample_fraction`), each off
    // by at most τ'L²/8 in depth, L ≤ ds: I within (I0 − C)·T·τ'ds²/4 (τ' = 0.5 per world unit).
    // The slicer's planes stay put and a jittered pixel samples anywhere in each plane's segment
    // (unbiased, the mean-depth test below): off by up to τ'·ds/2 in depth a unit of ray.
    let ctx = device();
    let v = ramp();
    let ds0 = 1e-3;
    let opacity = opacity_of(|s| s, 1000, ds0);
    for step in [8.0, 4.0, 2.0, 1.0, 0.5] {
        for jitter in [false, true] {
            let mut p = ramp_params(&opacity, ds0, 0.4, 0.9);
            p.quality.step_voxels = step;
            p.quality.jitter = jitter;
            let ds = step * v.spacing[0];
            let (t, bound) = ((-1.0f64).exp(), if jitter { 0.5 * ds * ds / 4.0 } else { 0.0 });
            let bound_for = |name: &str| {
                if jitter && name == "slices" {
                    0.5 * 2.0 * ds / 2.0
                } else {
                    bound
                }
            };
            for (name, img, tol) in renderers(ctx.as_ref(), &v, &p, 5, 5) {
                for px in &img.pixels {
                    assert_close(
                        px[0],
                        0.5839397206,
                        (0.9 - 0.4) * t * bound_for(name) + tol + 1e-10,
                        &format!("{name}: I for linear τ at step {step}, jitter {jitter}"),
                    );
                }
            }
            p.optics.model = OpticalModel::AbsorptionOnly;
            p.background = [1.0; 3];
            for (name, img, tol) in renderers(ctx.as_ref(), &v, &p, 5, 5) {
                assert_close(
                    centre(&img)[0],
                    0.3678794412,
                    t * bound_for(name) + tol + 1e-10,
                    &format!("{name}: T for linear τ at step {step}, jitter {jitter}"),
                );
            }
        }
    }
}

#[test]
fn varying_extinction_with_a_source_proportional_to_it_matches_the_ode() {
    // SPEC §3.4: τ(s) = 1 + 3 sin²(5s) over s ∈ [0, 1], g = Cτ, C = 0.4, I0 = 0.9: the ODE's
    // solution is 0.4378263115. The midpoint rule's error in the optical depth is
    // (h²/24)∫τ'' = −0.34 h² (h the step in s, 1/32 a voxel here), which moves I by
    // (I0 − C)·T·0.34 h² = 1.3e-5 at step 1 and 8e-7 at step 0.25 (T = 0.0756); a first-order
    // rule is off by 1.6e-3 at step 1.
    let ctx = device();
    let v = ramp();
    let ds0 = 1e-3;
    // Per world unit: the ray crosses 2 world units while s crosses 1.
    let opacity = opacity_of(|s| 0.5 * (1.0 + 3.0 * (5.0 * s).sin().powi(2)), 2000, ds0);
    for (step, bound) in [(1.0, 2e-5), (0.25, 1.5e-6)] {
        let mut p = ramp_params(&opacity, ds0, 0.4, 0.9);
        p.quality.step_voxels = step;
        for (name, img, tol) in renderers(ctx.as_ref(), &v, &p, 5, 5) {
            assert_close(
                centre(&img)[0],
                0.4378263115,
                bound + tol,
                &format!("{name}: I for τ = 1 + 3 sin²(5s), g = Cτ at step {step}"),
            );
        }
    }
}

#[test]
fn emission_only_adds_the_source_integral_at_every_step() {
    // SPEC §3.4's limit τ → 0 with constant g: I = I0 + gD. Here g = Cτ = 1 per world unit (C = 1,
    // τ = 1) over D = 2 in front of I0 = 1: I = 3 whatever the step. Before each segment's
    // emission was Cα = C(1 − e^{−τ ds}), which saturates: 2.57 at step 8 voxels, 2.98 at 0.25.
    let ctx = device();
    let v = ramp();
    let ds0 = 1.0;
    let opacity = [(0.0, -(-1.0f64).exp_m1())];
    for step in [8.0, 3.0, 1.0, 0.25] {
        for jitter in [false, true] {
            let mut p = ramp_params(&opacity, ds0, 1.0, 1.0);
            p.optics.model = OpticalModel::EmissionOnly;
            p.quality.step_voxels = step;
            p.quality.jitter = jitter;
            for (name, img, tol) in renderers(ctx.as_ref(), &v, &p, 5, 5) {
                for px in &img.pixels {
                    assert_close(
                        px[0],
                        3.0,
                        3.0 * tol + 1e-10,
                        &format!("{name}: emission only, step {step}, jitter {jitter}"),
                    );
                }
            }
        }
    }
}

#[test]
fn early_termination_stays_within_its_bound() {
    // SPEC §1.4: a ray stopped once T ≤ ε misses at most T·C_max of what lies behind, C_max the
    // brightest colour it could still meet (the transfer function's or the background's).
    let ctx = device();
    let v = open("synth:ct-head:40");
    let mut p = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/ct-skin.json"
    )))
    .unwrap()
    .preset
    .params;
    // Straight colours only (no highlight above the table's colours), bright behind.
    p.shading.model = ShadingModel::None;
    p.background = [1.0, 0.9, 0.8];
    p.quality.jitter = false;
    let c_max = p
        .transfer
        .one_d
        .color
        .iter()
        .flat_map(|q| q.color)
        .chain(p.background)
        .fold(0.0f64, f64::max);
    let (w, h) = (32, 32);
    p.quality.early_termination = 0.0;
    let full = renderers(ctx.as_ref(), &v, &p, w, h);
    let eps = 0.02;
    p.quality.early_termination = eps;
    let cut = renderers(ctx.as_ref(), &v, &p, w, h);
    for ((name, a, tol), (_, b, _)) in full.iter().zip(&cut) {
        if *name == "slices" {
            continue; // the slicer draws every slice
        }
        let diffs: Vec<f64> = a
            .pixels
            .iter()
            .zip(&b.pixels)
            .map(|(x, y)| (0..3).map(|k| (x[k] - y[k]).abs()).fold(0.0, f64::max))
            .collect();
        let worst = diffs.iter().cloned().fold(0.0, f64::max);
        let stopped = diffs.iter().filter(|&&d| d > 10.0 * tol).count();
        eprintln!(
            "{name}: early termination at {eps}: max |ΔC| {worst:.2e} (bound {:.2e}), {stopped} of {} pixels changed",
            eps * c_max,
            w * h
        );
        assert!(
            worst <= eps * c_max + tol,
            "{name}: early termination changed a pixel by {worst:e}, over ε·C_max = {}",
            eps * c_max
        );
        assert!(
            stopped > w * h / 20,
            "{name}: only {stopped} rays were stopped early: the test sees nothing"
        );
    }
}

#[test]
fn opacity_weighted_interpolation_equals_post_classification_for_an_affine_classifier() {
    // SPEC §2.5: α(f) = a f + b and αC(f) = c f + d make Wittenbrink's interpolation of α and αC
    // at the voxels the classification of the interpolated value, at every sample. Here α = 0.5 f
    // and αC = 0.25 f + 0.05 (straight C = 0.5 + 0.1/f, tabulated at 801 knots over the values
    // [0.2, 1] the volume holds: within 1e-7 of it between them). Levoy's separate interpolation
    // of C and α differs (by the curvature of C across a cell).
    let ctx = device();
    let n = 12;
    let mut seed = 17u64;
    let data: Vec<f32> = (0..n * n * n)
        .map(|_| {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (0.2 + 0.8 * ((seed >> 11) as f64 / (1u64 << 53) as f64)) as f32
        })
        .collect();
    let mut v = Volume::new("noise", [n, n, n], 1, VoxelData::F32(data.into()));
    v.spacing = [2.0 / (n - 1) as f64; 3];
    let colors: Vec<(f64, [f64; 3])> = (0..=800)
        .map(|i| {
            let f = 0.2 + 0.8 * i as f64 / 800.0;
            let c = 0.5 + 0.1 / f;
            (f, [c, 1.0 - 0.5 * c, 0.3])
        })
        .collect();
    let mut p = RenderParams::default();
    p.camera.azimuth_deg = 25.0;
    p.camera.elevation_deg = 30.0;
    p.camera.distance = 4.5;
    p.shading.model = ShadingModel::None;
    p.transfer.one_d = tf(&colors, &[(0.0, 0.0), (1.0, 0.5)], 0.05);
    let (w, h) = (24, 24);
    let image = |c: Classification| {
        let mut q = p.clone();
        q.optics.classification = c;
        renderers(ctx.as_ref(), &v, &q, w, h)
    };
    let post = image(Classification::PostClassified);
    let owci = image(Classification::PreOpacityWeighted);
    let separate = image(Classification::PreSeparate);
    for k in 0..post.len().min(2) {
        let (name, tol) = (post[k].0, post[k].2);
        // The ray marcher's table is exact only at its entries: α is linear (exact between them),
        // the straight colour 0.1/f curves by up to 2.5 (at f = 0.2) over entries 8e-4 apart.
        let tol = if name == "cpu" { 1e-6 } else { tol + 2e-4 };
        let e = volstudio::render::image::compare(&post[k].1, &owci[k].1);
        assert!(e.max_abs < tol, "{name}: opacity-weighted vs post-classified {e:?}");
        let s = volstudio::render::image::compare(&post[k].1, &separate[k].1);
        assert!(
            s.max_abs > 20.0 * tol,
            "{name}: separate interpolation should differ ({s:?})"
        );
        eprintln!(
            "{name}: affine classifier, OWCI vs post max {:.1e}; separate vs post max {:.1e}",
            e.max_abs, s.max_abs
        );
    }
}

#[test]
fn preintegration_of_a_linear_transfer_function_has_its_closed_form() {
    // SPEC §4.4: τ(s) = κs and constant c give α(s_f, s_b, d) = 1 − exp(−dκ(s_f + s_b)/2) and
    // Ĉ = cα. Along the ramp the segments' values are the ray's, so the pre-integrated image is
    // the product of these at any step: T = exp(−∫κs) = e^{−κ/2·2} and I = I0T + c(1 − T).
    let ctx = device();
    let v = ramp();
    let ds0 = 1e-3;
    let kappa = 1.3;
    let opacity = opacity_of(|s| kappa * s, 1000, ds0);
    let t = (-kappa).exp();
    for step in [8.0, 4.0, 2.0, 1.0] {
        let mut p = ramp_params(&opacity, ds0, 0.7, 0.2);
        p.optics.classification = Classification::PreIntegrated;
        p.quality.step_voxels = step;
        for (name, img, tol) in renderers(ctx.as_ref(), &v, &p, 5, 5) {
            // The ray marcher's table is 256² entries over the value range, indexed by the
            // segment's end values (exact at entries, bilinear between).
            let tol = if name == "cpu" { tol } else { tol + 1e-4 };
            assert_close(
                centre(&img)[0],
                0.2 * t + 0.7 * (1.0 - t),
                tol,
                &format!("{name}: pre-integrated linear τ at step {step}"),
            );
        }
    }
    // The ray marcher's table itself, entry by entry (`preint_table`: the function baked at the
    // cells' midpoints, which a window of cells integrates by the midpoint rule, exact here).
    let mut p = ramp_params(&opacity, ds0, 0.7, 0.2);
    p.optics.classification = Classification::PreIntegrated;
    p.quality.step_voxels = 4.0;
    let scene = Scene::new(&v, 0, &p, 4, 4);
    let table = volstudio::gpu::preint_table(&p, &scene);
    let n = p.quality.preintegration_size;
    let (lo, hi) = scene.value_range();
    let d = scene.step();
    let mut worst = 0.0f64;
    for sf in (0..n).step_by(5) {
        for sb in (0..n).step_by(7) {
            let value = |i: usize| lo + (hi - lo) * i as f64 / (n - 1) as f64;
            let want = -(-d * kappa * (value(sf) + value(sb)) / 2.0).exp_m1();
            let e = table[sf + n * sb];
            worst = worst.max((e[3] as f64 - want).abs());
            assert_close(e[0] as f64, 0.7 * e[3] as f64, 1e-6, "Ĉ = cα");
        }
    }
    eprintln!("pre-integration table of a linear τ ({n}² entries, d = {d}): max |α − closed form| {worst:.2e}");
    // f32 entries (6e-8 relative) and the knots' linear interpolation of an exponential α.
    assert!(worst < 1e-6, "pre-integration table vs closed form: {worst:e}");
}

#[test]
fn reconstruction_at_the_samples() {
    // SPEC §8.4: at t = 0 trilinear and Catmull–Rom reproduce the samples; the cubic B-spline
    // gives (f₋₁ + 4f₀ + f₁)/6 along each axis, the 27-voxel tensor product of (1, 4, 1)/6.
    let n = 9;
    let mut seed = 5u64;
    let data: Vec<f32> = (0..n * n * n)
        .map(|_| {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) as f32
        })
        .collect();
    let mut v = Volume::new("noise", [n, n, n], 1, VoxelData::F32(data.clone().into()));
    v.spacing = [0.25, 0.3, 0.2];
    let f = |i: usize, j: usize, k: usize| data[i + n * (j + n * k)] as f64;
    for r in [
        Reconstruction::Trilinear,
        Reconstruction::CatmullRom,
        Reconstruction::TricubicBSpline,
    ] {
        let mut p = RenderParams::default();
        p.quality.reconstruction = r;
        let s = Scene::new(&v, 0, &p, 4, 4);
        let (half, vw) = (s.half_extents(), s.voxel_world());
        for (i, j, k) in [(1, 1, 1), (4, 2, 6), (7, 7, 3), (3, 5, 4)] {
            let x = glam::DVec3::new(
                i as f64 * vw[0] - half[0],
                j as f64 * vw[1] - half[1],
                k as f64 * vw[2] - half[2],
            );
            let want = if r == Reconstruction::TricubicBSpline {
                let w = [1.0 / 6.0, 4.0 / 6.0, 1.0 / 6.0];
                let mut sum = 0.0;
                for (c, wc) in w.iter().enumerate() {
                    for (b, wb) in w.iter().enumerate() {
                        for (a, wa) in w.iter().enumerate() {
                            sum += wa * wb * wc * f(i + a - 1, j + b - 1, k + c - 1);
                        }
                    }
                }
                sum
            } else {
                f(i, j, k)
            };
            assert_close(s.value(x), want, 1e-12, &format!("{r:?} at voxel ({i}, {j}, {k})"));
        }
    }
}

#[test]
fn jittered_rays_average_to_the_exact_optical_depth() {
    // SPEC §11.4: over the jitter offsets the mean optical depth is the exact integral; for
    // τ = 4s² + 1 on s ∈ [0, 1], 7/3. Each pixel's ray has its own offset (a hash), so the mean of
    // −ln T over 48² pixels estimates it: within 2e-4 (the spread of a pixel's depth over its
    // offset is ~1e-3 at step 4, so the mean of 2304 varies by some 2e-5). Unjittered, the
    // midpoint rule's error at step 4 voxels is (h²/24)∫τ'' = 1.3e-3 (h = 1/8): the mean must come
    // closer to the integral than that.
    let ctx = device();
    let v = ramp();
    let ds0 = 1e-3;
    let opacity = opacity_of(|s| 0.5 * (4.0 * s * s + 1.0), 1000, ds0);
    let (w, h) = (48, 48);
    let mean_depth = |img: &Image| img.pixels.iter().map(|q| -q[0].ln()).sum::<f64>() / img.pixels.len() as f64;
    let mut p = ramp_params(&opacity, ds0, 0.0, 1.0);
    p.optics.model = OpticalModel::AbsorptionOnly;
    p.quality.step_voxels = 4.0;
    let plain = renderers(ctx.as_ref(), &v, &p, w, h);
    p.quality.jitter = true;
    let jittered = renderers(ctx.as_ref(), &v, &p, w, h);
    for ((name, a, tol), (_, b, _)) in plain.iter().zip(&jittered) {
        let (d0, d1) = (mean_depth(a), mean_depth(b));
        eprintln!(
            "{name}: mean optical depth at step 4, plain {d0:.6}, jittered {d1:.6} (exact {:.6})",
            7.0 / 3.0
        );
        let tol = if *name == "slices" { 10.0 * tol } else { *tol };
        assert!(
            (d0 - 7.0 / 3.0).abs() > 1e-3,
            "{name}: the unjittered error should show ({d0})"
        );
        assert!(
            (d1 - 7.0 / 3.0).abs() < 2e-4 + tol,
            "{name}: jittered mean depth {d1} vs 7/3"
        );
    }
}
