//! The CPU reference renderer against closed forms and properties (issue: optics §9, §10), and
//! every shipped preset loaded and rendered.

use crate::common::{assert_close, data_dir};
use volstudio::preset::Preset;
use volstudio::render::cpu::render;
use volstudio::render::params::*;
use volstudio::render::Image;
use volstudio::transfer::{ColorPoint, OpacityPoint};
use volstudio::volume::{load, LoadOptions, Volume, VoxelData};

fn open(spec: &str) -> Volume {
    load(spec, &LoadOptions::default()).unwrap().reoriented_to_ras()
}

fn tf(colors: &[(f64, [f64; 3])], opacity: &[(f64, f64)], ds0: f64) -> volstudio::transfer::TransferFunction1D {
    volstudio::transfer::TransferFunction1D {
        color: colors
            .iter()
            .map(|&(value, color)| ColorPoint { value, color })
            .collect(),
        opacity: opacity
            .iter()
            .map(|&(value, opacity)| OpacityPoint { value, opacity })
            .collect(),
        opacity_unit_distance: ds0,
        ..Default::default()
    }
}

/// Looking down −x at the box, orthographic, so every ray inside crosses 2 world units.
fn ortho_along_x() -> Camera {
    Camera {
        azimuth_deg: 0.0,
        elevation_deg: 0.0,
        distance: 4.0,
        projection: Projection::Orthographic,
        ortho_height: 1.0,
        ..Default::default()
    }
}

fn centre(img: &Image) -> [f64; 4] {
    img.pixels[img.width / 2 + img.width * (img.height / 2)]
}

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

/// A linear ramp f = (x + 1)/2 on [-1, 1] along x, seen orthographically along x: s runs 0 → 1
/// along each ray (front at x = +1, so s = 1 − t/2).
fn ramp() -> Volume {
    let n = 33;
    let mut d = Vec::new();
    for _z in 0..n {
        for _y in 0..n {
            for x in 0..n {
                d.push(x as f32 / (n - 1) as f32);
            }
        }
    }
    let mut v = Volume::new("ramp", [n, n, n], 1, VoxelData::F32(d));
    v.spacing = [2.0 / (n - 1) as f64; 3];
    v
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

fn assert_finite_image(v: &Volume, p: &RenderParams, what: &str) {
    let img = render(v, 0, p, 6, 6);
    assert!(img.is_finite(), "{what}: NaN or Inf pixel");
    assert!(
        img.pixels.iter().all(|px| px[3] >= 0.0 && px[3] <= 1.0),
        "{what}: alpha out of range"
    );
}

#[test]
fn extremes_give_finite_images_or_validation_errors() {
    // Zero-gradient, constant, 1-voxel-thick and NaN volumes with every term on.
    let mut nan = open("synth:sphere:8");
    if let VoxelData::F32(d) = &mut nan.data {
        d[100] = f32::NAN;
        d[3] = f32::INFINITY;
    }
    nan.update_stats();
    let thin = Volume::new("thin", [6, 6, 1], 1, VoxelData::F32(vec![0.5; 36]));
    let vols = [open("synth:constant:8"), thin, nan, open("synth:tissue-bone:8")];
    let mut p = RenderParams::default();
    let il = &mut p.illustration;
    (
        il.boundary,
        il.silhouette,
        il.oriented_fading,
        il.boundary_color,
        il.distance_color,
        il.halos,
        il.tone,
    ) = (true, true, true, true, true, true, true);
    (il.k_ge, il.k_se, il.k_de, il.k_oe, il.k_be, il.k_hpe, il.k_hse) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    (il.k_gs, il.k_ss) = (1e3, 1e3);
    p.shading.model = ShadingModel::BlinnPhong;
    p.shading.specular_power = 0.0;
    for model in [
        OpticalModel::EmissionAbsorption,
        OpticalModel::AbsorptionOnly,
        OpticalModel::EmissionOnly,
        OpticalModel::SingleScatteringShadows,
        OpticalModel::MultipleScattering,
        OpticalModel::Mip,
        OpticalModel::Minip,
        OpticalModel::Average,
        OpticalModel::Isosurface,
    ] {
        for c in [
            Classification::PostClassified,
            Classification::PreSeparate,
            Classification::PreOpacityWeighted,
            Classification::PreIntegrated,
        ] {
            for v in &vols {
                let mut q = p.clone();
                q.optics.model = model;
                q.optics.classification = c;
                q.optics.samples_per_pixel = 2;
                q.optics.phase = volstudio::optics::phase::Phase::HenyeyGreenstein { g: 0.999 };
                assert_finite_image(v, &q, &format!("{model:?} {c:?} on {}", v.name));
            }
        }
    }
    // Tiny and huge steps.
    for step in [0.01, 100.0] {
        let mut q = p.clone();
        q.quality.step_voxels = step;
        assert_finite_image(&vols[3], &q, &format!("step {step}"));
    }
}

#[test]
fn invalid_values_are_refused_with_the_field_named() {
    let p = Preset::default();
    for (path, json, field) in [
        ("illustration.k_gs", "-1", "illustration.k_gs"),
        ("illustration.k_bs", "3", "illustration.k_bs"),
        ("quality.step_voxels", "0", "quality.step_voxels"),
        ("quality.step_voxels", "1e9", "quality.step_voxels"),
        ("optics.albedo", "1.5", "optics.albedo"),
        (
            "optics.phase",
            r#"{"type":"henyey-greenstein","g":1.0}"#,
            "optics.phase.g",
        ),
        (
            "transfer.one_d.opacity_unit_distance",
            "0",
            "transfer.one_d.opacity_unit_distance",
        ),
        ("camera.fov_y_deg", "0", "camera.fov_y_deg"),
        ("background", "[0, -1, 0]", "background.1"),
    ] {
        let e = p.set(path, json, "test").unwrap_err().to_string();
        assert!(e.contains(field), "{path}={json}: {e}");
    }
    // A wrong type names its path; NaN is not JSON at all.
    let e = Preset::from_json(r#"{"optics": {"albedo": "high"}}"#, "p.json")
        .unwrap_err()
        .to_string();
    assert!(e.contains("p.json") && e.contains("optics.albedo"), "{e}");
    let e = Preset::from_json(r#"{"illustration": {"k_gc": NaN}}"#, "p.json")
        .unwrap_err()
        .to_string();
    assert!(e.contains("p.json") && e.contains("not valid preset JSON"), "{e}");
    let e = p.set("optics.no_such_field", "1", "test").unwrap_err().to_string();
    assert!(e.contains("no_such_field"), "{e}");
}

mod properties {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngSeed};

    fn coefficient() -> impl Strategy<Value = f64> {
        prop_oneof![Just(0.0), Just(1e-9), Just(1.0), Just(10.0), Just(100.0), 0.0..50.0f64]
    }

    proptest! {
        #![proptest_config(Config { cases: 48, rng_seed: RngSeed::Fixed(20261213), failure_persistence: None, ..Config::default() })]
        #[test]
        fn random_valid_presets_render_finite_images(
            k in proptest::collection::vec(coefficient(), 12),
            flags in proptest::collection::vec(any::<bool>(), 8),
            model in 0usize..6, class in 0usize..4, step in prop_oneof![Just(0.01), Just(0.5), Just(7.0), 0.05..4.0f64],
            g in -0.999..0.999f64, vol in 0usize..3,
        ) {
            let mut p = RenderParams::default();
            let il = &mut p.illustration;
            (il.boundary, il.silhouette, il.oriented_fading, il.boundary_color, il.distance_color, il.halos, il.tone) = (flags[0], flags[1], flags[2], flags[3], flags[4], flags[5], flags[6]);
            (il.k_gc, il.k_gs, il.k_ge, il.k_sc, il.k_ss, il.k_se, il.k_de, il.k_oe, il.k_be, il.k_hpe, il.k_hse, il.halo_strength) = (k[0], k[1], k[2], k[3], k[4], k[5], k[6], k[7], k[8], k[9], k[10], k[11]);
            il.k_ds = k[0].min(1.0);
            p.shading.model = if flags[7] { ShadingModel::BlinnPhong } else { ShadingModel::BlinnGaseous };
            p.optics.model = [OpticalModel::EmissionAbsorption, OpticalModel::AbsorptionOnly, OpticalModel::EmissionOnly, OpticalModel::SingleScattering, OpticalModel::Isosurface, OpticalModel::Mip][model];
            p.optics.classification = [Classification::PostClassified, Classification::PreSeparate, Classification::PreOpacityWeighted, Classification::PreIntegrated][class];
            p.optics.phase = volstudio::optics::phase::Phase::HenyeyGreenstein { g };
            p.quality.step_voxels = step;
            let preset = Preset { params: p.clone(), ..Preset::default() };
            prop_assert!(preset.validate().is_ok(), "{:?}", preset.validate());
            let v = [open("synth:sphere:6"), open("synth:constant:5"), open("synth:tissue-bone:7")][vol].clone();
            let img = render(&v, 0, &p, 4, 4);
            prop_assert!(img.is_finite());
        }
    }
}

#[test]
fn every_shipped_preset_loads_and_renders() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets");
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .collect();
    files.sort();
    assert!(files.len() >= 28, "presets/ holds {} presets", files.len());
    for f in files {
        let loaded = Preset::load(&f).unwrap_or_else(|e| panic!("{e}"));
        assert!(
            loaded.warnings.is_empty(),
            "{}: unknown fields {:?}",
            f.display(),
            loaded.warnings
        );
        let p = loaded.preset;
        let spec = p.volume.clone().expect("every shipped preset names its volume");
        let vol = if let Some(s) = spec.strip_prefix("synth:") {
            // The phantom at a small size keeps the test quick.
            let name = s.split(':').next().unwrap();
            open(&format!("synth:{name}:24"))
        } else {
            match data_dir() {
                Some(_) => open(dir.join(&spec).to_str().unwrap()),
                None => continue,
            }
        };
        let mut params = p.params.clone();
        params.optics.samples_per_pixel = params.optics.samples_per_pixel.min(4);
        let img = render(&vol, 0, &params, 12, 12);
        assert!(img.is_finite(), "{}: NaN pixel", f.display());
        let bg = img.pixels[0];
        assert!(
            img.pixels.iter().any(|px| (0..3).any(|k| (px[k] - bg[k]).abs() > 1e-3)),
            "{}: an empty image",
            f.display()
        );
    }
}

#[test]
fn presets_keep_loading_and_report_unknown_fields() {
    // An old preset: only a version and one section.
    let l = Preset::from_json(r#"{"version": 1, "optics": {"model": "mip"}}"#, "old.json").unwrap();
    assert_eq!(l.preset.params.optics.model, OpticalModel::Mip);
    assert_eq!(l.preset.params.quality, Quality::default());
    let l = Preset::from_json(
        r#"{"version": 1, "future_field": 3, "optics": {"shiny": true}}"#,
        "new.json",
    )
    .unwrap();
    assert_eq!(l.warnings, vec!["future_field".to_string(), "optics.shiny".to_string()]);
    let e = Preset::from_json(r#"{"version": 99}"#, "v99.json")
        .unwrap_err()
        .to_string();
    assert!(e.contains("version") && e.contains("99"), "{e}");
    // Round trip through an atomic save.
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("p.json");
    let mut p = volstudio::preset::studio_default();
    p.params.illustration.k_gs = 4.5;
    p.save(&path).unwrap();
    assert_eq!(Preset::load(&path).unwrap().preset, p);
    assert!(
        std::fs::read_dir(d.path()).unwrap().count() == 1,
        "no temporary file left behind"
    );
    // The schema describes the sections.
    let s = Preset::schema();
    assert!(s.to_string().contains("illustration") && s.to_string().contains("k_hse"));
}

#[test]
fn two_d_widgets_combine_as_independent_layers() {
    use volstudio::transfer::{TransferFunction2D, Widget, WidgetShape};
    let w = |shape, color, opacity| Widget { shape, color, opacity };
    let tf = TransferFunction2D {
        widgets: vec![
            w(
                WidgetShape::Box {
                    value_min: 0.2,
                    value_max: 0.6,
                    gradient_min: 0.0,
                    gradient_max: 1.0,
                },
                [1.0, 0.0, 0.0],
                0.5,
            ),
            w(
                WidgetShape::Gaussian {
                    value: 0.5,
                    gradient: 0.5,
                    sigma_value: 0.1,
                    sigma_gradient: 0.1,
                },
                [0.0, 0.0, 1.0],
                0.5,
            ),
            w(
                WidgetShape::Triangle {
                    value: 0.8,
                    half_width: 0.1,
                    gradient_min: 0.0,
                    gradient_max: 1.0,
                },
                [0.0, 1.0, 0.0],
                1.0,
            ),
        ],
        ..Default::default()
    };
    // Both the box and the Gaussian's peak: α = 1 − (1 − ½)(1 − ½), colour their α-weighted mean.
    let (c, a) = tf.eval(0.5, 0.5);
    assert_close(a, 0.75, 1e-12, "1 − Π(1 − α)");
    assert_close(c[0], 0.5, 1e-12, "red share");
    assert_close(c[2], 0.5, 1e-12, "blue share");
    // The triangle alone: full at its centre line, half at half its width, narrower lower down.
    let tri = &tf.widgets[2];
    assert_close(tri.alpha(0.8, 1.0), 1.0, 1e-12, "triangle centre");
    assert_close(tri.alpha(0.85, 1.0), 0.5, 1e-12, "triangle half width");
    assert_close(tri.alpha(0.85, 0.4), 0.0, 1e-12, "narrower at lower |∇f|");
    assert!(tf.eval(0.1, 0.0).1 < 1e-9, "only the Gaussian's far tail out here");
    // Rendered through the 2D classification path.
    let v = open("synth:tissue-bone:16");
    let mut p = RenderParams::default();
    p.transfer.kind = TransferKind::TwoD;
    p.transfer.two_d = tf;
    assert!(render(&v, 0, &p, 8, 8).is_finite());
}

#[test]
fn lab_colour_ramps_keep_their_end_points_and_differ_from_rgb_inside() {
    let mut t = tf(
        &[(0.0, [0.230, 0.299, 0.754]), (1.0, [0.706, 0.016, 0.150])],
        &[(0.0, 1.0)],
        1.0,
    );
    t.color_space = volstudio::transfer::ColorSpace::Lab;
    for (x, want) in [(0.0, [0.230, 0.299, 0.754]), (1.0, [0.706, 0.016, 0.150])] {
        let c = t.color_at(x);
        (0..3).for_each(|k| assert_close(c[k], want[k], 1e-12, "Lab round trip"));
    }
    let lab = t.color_at(0.5);
    t.color_space = volstudio::transfer::ColorSpace::Rgb;
    let rgb = t.color_at(0.5);
    assert!((0..3).any(|k| (lab[k] - rgb[k]).abs() > 0.01), "{lab:?} vs {rgb:?}");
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
fn trade_marks_the_pareto_front_and_measures_convergence_orders() {
    use volstudio::cli::trade::{mark_pareto, measure, order, Row};
    let row = |s: f64, e: f64| Row {
        label: String::new(),
        renderer: "cpu".into(),
        step_voxels: 1.0,
        seconds: s,
        rmse: e,
        max_abs: 0.0,
        psnr: 0.0,
        delta_e: 0.0,
        pareto: false,
    };
    let mut rows = vec![row(1.0, 1.0), row(2.0, 0.5), row(2.0, 2.0), row(0.5, 3.0)];
    mark_pareto(&mut rows);
    assert_eq!(
        rows.iter().map(|r| r.pareto).collect::<Vec<_>>(),
        vec![true, true, false, true]
    );
    assert_close(
        order(&[(2.0, 8.0), (1.0, 2.0), (0.5, 0.5)]),
        2.0,
        1e-12,
        "slope of a pure power law",
    );
    // On the benchmark scene post-classified samples, each at the middle of its segment, converge
    // at second order (±0.15; measured 1.90 over the five steps; at the segments' starts they
    // converged at first order, 0.83–0.95).
    let v = open("synth:marschner-lobb-u8:64");
    let p = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/bench-ml.json"
    )))
    .unwrap()
    .preset
    .params;
    let (rows, orders) = measure(&v, &p, 32, 32, false).unwrap();
    assert!(rows.iter().any(|r| r.pareto) && rows.iter().all(|r| r.rmse.is_finite()));
    let post = orders.iter().find(|(k, _)| k.starts_with("post")).unwrap().1;
    assert_close(post, 2.0, 0.15, "post-classified step order");
    // Pre-integrated segments (exact between knots for linear data along the segment) converge
    // at second order once the step is fine (measured 2.09 over 1/2, 1/4, 1/8 voxel; 1.81 over
    // all five steps, the coarsest being pre-asymptotic).
    let pre = orders
        .iter()
        .find(|(k, _)| k == "pre-integrated step sweep, finest three steps")
        .unwrap()
        .1;
    assert_close(pre, 2.0, 0.15, "pre-integrated asymptotic step order");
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
fn quality_levels_meet_their_targets_and_round_trip_in_presets() {
    // On the benchmark scene each level reaches its PSNR against the converged reference (the
    // levels were chosen from `volstudio trade` on the shipped presets; README).
    let v = open("synth:marschner-lobb-u8:64");
    let base = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/bench-ml.json"
    )))
    .unwrap()
    .preset
    .params;
    let reference = render(&v, 0, &base.converged(), 32, 32);
    let mut last = 0.0;
    for level in QualityLevel::ALL {
        let mut p = base.clone();
        level.apply(&mut p);
        assert!(level.matches(&p) && p.quality.level == Some(level));
        let Some(target) = level.target_psnr() else {
            assert_eq!(p.quality.step_voxels, base.converged().quality.step_voxels);
            continue;
        };
        let e = volstudio::render::image::compare(&render(&v, 0, &p, 32, 32), &reference);
        assert!(e.psnr >= target, "{level:?}: {:.1} dB < {target} dB", e.psnr);
        assert!(
            e.psnr > last,
            "levels must get more accurate: {level:?} {:.1} dB after {last:.1}",
            e.psnr
        );
        last = e.psnr;
        // Changing a knob leaves the level.
        let mut q = p.clone();
        q.quality.step_voxels *= 2.0;
        assert!(!level.matches(&q));
    }
    // In presets: written by name, read back; absent in older presets.
    let mut preset = volstudio::preset::studio_default();
    QualityLevel::High.apply(&mut preset.params);
    let json = preset.to_json();
    assert!(json.contains("\"level\": \"high\""), "{json}");
    let back = Preset::from_json(&json, "levels.json").unwrap();
    assert!(back.warnings.is_empty() && back.preset.params.quality.level == Some(QualityLevel::High));
    assert_eq!(volstudio::preset::studio_default().params.quality.level, None);
}

#[test]
fn extreme_cases_render_finite_images_or_are_refused_by_name() {
    // 400 generated cases (render::stress; `volstudio trade --stress N` runs more): coefficients
    // at 0, tiny, huge and the ends of their ranges, |g| → 1, exponents → 0, steps 0.01–100
    // voxels, NaN voxels, constant, one-voxel-thick and 16-bit extreme volumes, every model.
    let report = volstudio::render::stress::run(0, 400, 5, None);
    eprintln!("stress: {report:?}");
    assert_eq!(report.cases, 400);
    assert!(report.failures.is_empty(), "{:#?}", report.failures);
    assert!(
        report.rendered > 300,
        "most cases must render, not be refused: {report:?}"
    );
    assert!(report.refused > 10, "some cases carry an invalid value: {report:?}");
}

#[test]
fn colormaps_reproduce_their_published_stops() {
    use volstudio::transfer::{srgb_to_linear, ColorSpace, Colormap, TransferFunction1D};
    let encode = |l: f64| {
        if l <= 0.0031308 {
            12.92 * l
        } else {
            1.055 * l.powf(1.0 / 2.4) - 0.055
        }
    };
    assert_close(
        srgb_to_linear(0.5),
        0.21404114048223255,
        1e-12,
        "sRGB 0.5 decodes to 0.214",
    );
    for m in Colormap::ALL {
        let mut tf = TransferFunction1D::default();
        m.apply(&mut tf, -1000.0, 3000.0);
        let stops = m.stops();
        assert_eq!(tf.color.len(), stops.len());
        assert_close(tf.color[0].value, -1000.0, 1e-9, "first stop at lo");
        assert_close(tf.color.last().unwrap().value, 3000.0, 1e-9, "last stop at hi");
        assert!(
            tf.color.windows(2).all(|w| w[0].value < w[1].value),
            "{}: sorted",
            m.name()
        );
        for (p, (_, c)) in tf.color.iter().zip(stops) {
            for k in 0..3 {
                assert!(
                    (encode(p.color[k]) * 255.0 - c[k] as f64).abs() < 1e-6,
                    "{}: stop {c:?} round trip",
                    m.name()
                );
            }
        }
        // The viridis midpoint is matplotlib's #21918c.
        if m == Colormap::Viridis {
            let c = tf.color_at(1000.0).map(|x| (encode(x) * 255.0).round() as u8);
            assert_eq!(c, [33, 145, 140]);
        }
        assert_eq!(
            tf.color_space,
            if m == Colormap::CoolWarm {
                ColorSpace::Lab
            } else {
                ColorSpace::Rgb
            }
        );
    }
}

#[test]
fn a_presets_relative_volume_path_is_taken_from_its_folder() {
    let d = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(d.path().join("presets")).unwrap();
    std::fs::write(d.path().join("scan.nrrd"), b"not read here").unwrap();
    let mut p = volstudio::preset::studio_default();
    let save = |p: &volstudio::preset::Preset, name: &str| {
        let path = d.path().join("presets").join(name);
        p.save(&path).unwrap();
        volstudio::preset::Preset::load(&path).unwrap().preset.volume
    };
    // Beside the preset's folder: resolved against it.
    p.volume = Some("../scan.nrrd".into());
    let got = save(&p, "a.json").unwrap();
    assert_eq!(
        std::path::Path::new(&got),
        d.path().join("presets").join("../scan.nrrd")
    );
    // Not there: left as it stands (relative to the working directory); phantoms untouched.
    p.volume = Some("../missing.nrrd".into());
    assert_eq!(save(&p, "b.json").as_deref(), Some("../missing.nrrd"));
    p.volume = Some("synth:sphere:16".into());
    assert_eq!(save(&p, "c.json").as_deref(), Some("synth:sphere:16"));
}

#[test]
fn a_scene_takes_new_parameters_as_a_freshly_prepared_one_would() {
    use volstudio::render::cpu::Scene;
    use volstudio::volume::gradient::GradientMethod;
    let v = open("synth:tissue-bone:20");
    let base = RenderParams::default();
    let mut scene = Scene::new(&v, 0, &base, 24, 24);
    let mut id = scene.id();
    // Each change (in sequence) renders exactly as a scene prepared afresh with it; the
    // identity (the GPU's upload cache) changes only where the gradients were recomputed.
    let steps: Vec<(&str, fn(&mut RenderParams), bool)> = vec![
        (
            "shading on (gradients computed)",
            |p| p.shading.model = ShadingModel::BlinnPhong,
            true,
        ),
        ("a finer step", |p| p.quality.step_voxels = 0.25, false),
        ("boundary enhancement", |p| p.illustration.boundary = true, false),
        (
            "a gradient normaliser",
            |p| p.illustration.gradient_normaliser = Some(0.5),
            false,
        ),
        ("halos", |p| p.illustration.halos = true, false),
        (
            "the camera and a halo exponent",
            |p| {
                p.camera.azimuth_deg = 80.0;
                p.illustration.k_hpe = 2.0;
            },
            false,
        ),
        (
            "another gradient estimator",
            |p| p.quality.gradient = GradientMethod::Sobel,
            true,
        ),
        ("jitter", |p| p.quality.jitter = true, false),
        (
            "gradient-opacity modulation",
            |p| {
                p.transfer.one_d.gradient_opacity = Some(vec![
                    volstudio::transfer::OpacityPoint {
                        value: 0.0,
                        opacity: 1.0,
                    },
                    volstudio::transfer::OpacityPoint {
                        value: 0.3,
                        opacity: 0.2,
                    },
                ])
            },
            false,
        ),
        ("the converged reference's settings", |p| *p = p.converged(), false),
        (
            "back to post-classification at a coarse step",
            |p| {
                p.optics.classification = Classification::PostClassified;
                p.quality.step_voxels = 1.0;
                p.quality.jitter = true;
            },
            false,
        ),
        (
            "no term needs gradients",
            |p| {
                p.shading.model = ShadingModel::None;
                p.illustration.boundary = false;
                p.illustration.halos = false;
            },
            false,
        ),
    ];
    let mut p = base.clone();
    for (what, change, regrad) in steps {
        change(&mut p);
        scene.set_params(&v, 0, &p, 24, 24);
        let fresh = Scene::new(&v, 0, &p, 24, 24);
        assert!(
            scene.render(24, 24).pixels == fresh.render(24, 24).pixels,
            "{what}: the image differs from a freshly prepared scene's"
        );
        assert_eq!(
            scene.id() != id,
            regrad,
            "{what}: a new identity exactly when the gradients were recomputed"
        );
        id = scene.id();
    }
}

/// The studio's accuracy estimate gives up once its view has changed (`render_unless`); left
/// alone it is the scene's render.
#[test]
fn a_cancelled_render_gives_up_and_one_left_alone_is_the_render() {
    use std::sync::atomic::AtomicBool;
    use volstudio::render::cpu::Scene;
    let v = open("synth:tissue-bone:24");
    let mut p = RenderParams::default();
    p.camera.azimuth_deg = 30.0;
    let s = Scene::new(&v, 0, &p, 20, 16);
    let img = s.render_unless(20, 16, &AtomicBool::new(false)).expect("not cancelled");
    assert!(img.pixels == s.render(20, 16).pixels);
    assert!(img.pixels.iter().any(|q| q[0] > 0.0), "the scene shows something");
    assert!(
        s.render_unless(20, 16, &AtomicBool::new(true)).is_none(),
        "a cancelled render gives no image"
    );
}

#[test]
fn the_halo_field_is_the_sum_of_spec_neighbour_terms() {
    // SPEC §6.1 evaluated directly at every voxel (the oracle `il::halo_neighbour`, checked
    // against closed forms in the optics tests), against the scene's field, for exponents
    // including 0 (where a neighbour pointing away still counts) and an anisotropic grid.
    use volstudio::optics::illustration as il;
    use volstudio::render::cpu::Scene;
    let mut v = open("synth:tissue-bone:14");
    v.spacing = [v.spacing[0], v.spacing[1] * 1.5, v.spacing[2]];
    for (k_hpe, k_hse, radius) in [(1.0, 2.0, 2), (0.0, 2.0, 1), (2.5, 0.0, 3)] {
        let mut p = RenderParams::default();
        p.illustration.halos = true;
        p.illustration.k_hpe = k_hpe;
        p.illustration.k_hse = k_hse;
        p.illustration.halo_radius_voxels = radius;
        p.camera.azimuth_deg = 20.0;
        p.camera.elevation_deg = 35.0;
        let s = Scene::new(&v, 0, &p, 8, 8);
        let field = s.halo().expect("halos on");
        let g = s.gradients().unwrap();
        let [nx, ny, nz] = s.dims();
        let vw = s.voxel_world();
        let view = s.view().forward.map(|c| -c);
        let unit = |j: usize| {
            let q = g.data[j].map(|c| c as f64);
            let m = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
            if m > 0.0 {
                (q.map(|c| c / m), (m / s.gradient_normaliser()).clamp(0.0, 1.0))
            } else {
                ([0.0; 3], 0.0)
            }
        };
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
                                if a < 0 || b < 0 || c < 0 || a >= nx as isize || b >= ny as isize || c >= nz as isize {
                                    continue;
                                }
                                let (n, gm) = unit(a as usize + nx * (b as usize + ny * c as usize));
                                let d = [-(dx as f64) * vw[0], -(dy as f64) * vw[1], -(dz as f64) * vw[2]];
                                sum += il::halo_neighbour(n, d, view, k_hpe, k_hse) * gm;
                            }
                        }
                    }
                    let i = x as usize + nx * (y as usize + ny * z as usize);
                    let want = il::halo(sum * vw[0] * vw[0], unit(i).1);
                    worst = worst.max((field[i] as f64 - want).abs() / want.abs().max(1e-3));
                }
            }
        }
        assert!(
            worst < 1e-5,
            "k_hpe {k_hpe}, k_hse {k_hse}, radius {radius}: the field is off by {worst:.2e} (relative)"
        );
        assert!(field.iter().any(|&h| h > 0.01), "a visible halo somewhere");
    }
}
