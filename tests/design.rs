//! Transfer-function design from the data: fitting a preset's functions to a volume's range, and
//! the suggested boundary-emphasis function (Kindlmann & Durkin 1998; the contour spectrum's
//! mean-gradient peaks) against the known boundaries of the tissue–bone phantom.

use volstudio::design::{fit, suggest};
use volstudio::preset::Preset;
use volstudio::transfer::{colormap, DataRange};

/// The phantom's materials: air 0, soft tissue 0.3 (r < 0.8), bone 1.0 (r < 0.4), each edge a
/// two-voxel smoothstep; its two boundaries' mid-values are 0.15 and 0.65.
fn tissue_bone() -> volstudio::volume::Volume {
    volstudio::volume::synth::from_spec("tissue-bone").unwrap()
}

/// The local maxima of a (value, opacity) curve above `floor`, by value.
fn peaks(curve: &[[f64; 2]], floor: f64) -> Vec<f64> {
    (1..curve.len() - 1)
        .filter(|&i| curve[i][1] > floor && curve[i][1] >= curve[i - 1][1] && curve[i][1] > curve[i + 1][1])
        .map(|i| curve[i][0])
        .collect()
}

#[test]
fn kindlmann_durkin_finds_one_peak_per_boundary_of_the_tissue_bone_phantom() {
    let vol = tissue_bone();
    let s = suggest::kindlmann_durkin(&vol, 0);
    let values: Vec<f64> = s.boundaries.iter().map(|b| b.value).collect();
    assert_eq!(values.len(), 2, "boundaries {values:?}");
    assert!((values[0] - 0.15).abs() < 0.05, "air–tissue boundary at {}", values[0]);
    assert!((values[1] - 0.65).abs() < 0.05, "tissue–bone boundary at {}", values[1]);
    // σ: the smoothstep over two voxels h = 2/127 has a standard deviation of its derivative of
    // 2h/√20 ≈ 0.0071 world units (world units of the [−1, 1] box); central differences widen it
    // by about a voxel. Anything between half and four times that is the right scale.
    let sigma = s.sigma.unwrap();
    assert!(sigma > 0.0035 && sigma < 0.03, "σ = {sigma}");
    // The raw curve b(p(v)) itself: one peak each, near zero inside the three materials.
    let p = peaks(&s.curve, 0.3);
    assert_eq!(p.len(), 2, "peaks of b(p(v)) at {p:?}");
    let at = |v: f64| {
        s.curve
            .iter()
            .min_by(|a, b| (a[0] - v).abs().total_cmp(&(b[0] - v).abs()))
            .unwrap()[1]
    };
    for v in [0.0, 0.3, 1.0] {
        assert!(at(v) < 0.05, "opacity {} inside the material at {v}", at(v));
    }
    // The transfer function made from it: zero inside the materials, a tent on each boundary.
    let tf = s.transfer(colormap::default_map(), (0.0, 1.0), 1.0 / 64.0).unwrap();
    for v in [0.0, 0.3, 1.0] {
        assert!(tf.eval(v).1 < 0.05, "opacity {} at {v}", tf.eval(v).1);
    }
    for b in &s.boundaries {
        assert!(tf.eval(b.value).1 >= 0.2);
    }
    assert_ne!(
        tf.color_at(values[0]),
        tf.color_at(values[1]),
        "each boundary its own colour"
    );
}

#[test]
fn the_spectrum_suggestion_finds_the_same_two_boundaries() {
    let vol = tissue_bone();
    let params = volstudio::spectrum::SpectrumParams {
        isovalues: 256,
        range: None,
        components: false,
    };
    let sp = volstudio::spectrum::compute(&vol, 0, &params, &Default::default()).unwrap();
    let s = suggest::from_spectrum(&sp);
    let values: Vec<f64> = s.boundaries.iter().map(|b| b.value).collect();
    assert_eq!(values.len(), 2, "boundaries {values:?}");
    assert!((values[0] - 0.15).abs() < 0.05, "{values:?}");
    assert!((values[1] - 0.65).abs() < 0.05, "{values:?}");
}

#[test]
fn a_constant_volume_suggests_nothing() {
    let vol = volstudio::volume::synth::from_spec("constant").unwrap();
    assert!(suggest::kindlmann_durkin(&vol, 0).boundaries.is_empty());
}

/// A preset designed on 0…2 whose opacity points sit at 0.5 and 1.5.
fn on_0_to_2() -> Preset {
    let mut p = Preset::default();
    let t = &mut p.params.transfer;
    t.data_range = Some(DataRange {
        lo: 0.0,
        hi: 2.0,
        unit: None,
    });
    t.one_d.opacity[0].value = 0.5;
    t.one_d.opacity[1].value = 1.5;
    p.params.optics.isovalue = 1.0;
    p
}

#[test]
fn a_volume_of_another_range_gets_the_function_rescaled_linearly() {
    let mut p = on_0_to_2();
    // The engine's range: 0…255 (u8 CT).
    let mut vol = volstudio::volume::synth::from_spec("marschner-lobb-u8:16").unwrap();
    vol.stats.min = 0.0;
    vol.stats.max = 255.0;
    let f = fit::follow(&mut p.params, &vol);
    assert!(matches!(f, fit::Followed::Rescaled(_)), "{f:?}");
    let o = &p.params.transfer.one_d.opacity;
    assert!(
        (o[0].value - 63.75).abs() < 1e-9 && (o[1].value - 191.25).abs() < 1e-9,
        "{o:?}"
    );
    assert!((p.params.optics.isovalue - 127.5).abs() < 1e-9);
    let r = p.params.transfer.data_range.as_ref().unwrap();
    assert_eq!((r.lo, r.hi), (0.0, 255.0));
    // Following the same volume again moves nothing.
    assert_eq!(fit::follow(&mut p.params, &vol), fit::Followed::Fits);
}

#[test]
fn a_hounsfield_preset_on_a_hounsfield_ct_stays_put() {
    let mut p = on_0_to_2();
    p.params.transfer.data_range = Some(DataRange {
        lo: -1000.0,
        hi: 2000.0,
        unit: Some("HU".into()),
    });
    let vol = volstudio::volume::synth::from_spec("ct-head:32").unwrap();
    assert_eq!(vol.value_unit.as_deref(), Some("HU"));
    let before = p.params.transfer.one_d.clone();
    assert_eq!(fit::follow(&mut p.params, &vol), fit::Followed::SameUnit("HU".into()));
    assert_eq!(p.params.transfer.one_d, before);
}

#[test]
fn a_preset_without_a_recorded_range_takes_its_points_span() {
    let mut p = on_0_to_2();
    p.params.transfer.data_range = None;
    // Colour points at 0 and 1, opacity at 0.5 and 1.5: the span is 0…1.5.
    assert_eq!(fit::design_range(&p.params), Some((0.0, 1.5)));
}

#[test]
fn the_percentile_range_ignores_outliers() {
    // 1000 values 0…999 and two outliers far out: the 1–99 % range is about 10…989.
    let mut v: Vec<f32> = (0..1000).map(|i| i as f32).collect();
    v.extend([1e6, -1e6]);
    let vol = volstudio::volume::Volume::new("t", [1002, 1, 1], 1, volstudio::volume::VoxelData::from_vec(v));
    let (lo, hi) = fit::percentile_range(&vol, 0.01);
    // Bins are 2e6/4096 ≈ 488 wide: the quantiles are interpolated inside one bin.
    assert!(lo > -500.0 && lo < 500.0 && hi > 500.0 && hi < 1500.0, "{lo}…{hi}");
    assert_eq!(fit::data_range(&vol), (-1e6, 1e6));
}
