//! Extreme and invalid values: finite images or errors naming the field, never NaN or a panic.

use super::*;

#[test]
fn extremes_give_finite_images_or_validation_errors() {
    // Zero-gradient, constant, 1-voxel-thick and NaN volumes with every term on.
    let mut nan = open("synth:sphere:8");
    if let VoxelData::F32(d) = &mut nan.data {
        d[100] = f32::NAN;
        d[3] = f32::INFINITY;
    }
    nan.update_stats();
    let thin = Volume::new("thin", [6, 6, 1], 1, VoxelData::F32(vec![0.5; 36].into()));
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
fn extreme_cases_render_finite_images_or_are_refused_by_name() {
    // 400 generated cases (render::stress; `volstudio trade --stress N` runs more): coefficients
    // at 0, tiny, huge and the ends of their ranges, |g| → 1, exponents → 0, steps 0.01–100
    // voxels, NaN voxels, constant, one-voxel-thick and 16-bit extreme volumes, every model.
    let report = volstudio::cli::stress::run(0, 400, 5, None);
    eprintln!("stress: {report:?}");
    assert_eq!(report.cases, 400);
    assert!(report.failures.is_empty(), "{:#?}", report.failures);
    assert!(
        report.rendered > 300,
        "most cases must render, not be refused: {report:?}"
    );
    assert!(report.refused > 10, "some cases carry an invalid value: {report:?}");
}
