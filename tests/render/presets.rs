//! Shipped presets, the format's compatibility, transfer-function widgets and colour maps, the
//! quality levels.

use super::*;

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
fn srgb_decodes_as_iec_61966_2_1_says() {
    use volstudio::transfer::srgb_to_linear;
    assert_close(
        srgb_to_linear(0.5),
        0.21404114048223255,
        1e-12,
        "sRGB 0.5 decodes to 0.214",
    );
    // viridis's midpoint (entry 128 of 256) is matplotlib's #21918c.
    let m = volstudio::transfer::colormap::by_name("viridis").unwrap();
    let c = m
        .at(128.0 / 255.0)
        .map(|x| (volstudio::transfer::vtk_color::encode(x) * 255.0).round() as u8);
    assert_eq!(c, [33, 145, 140]);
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
fn every_illustration_preset_shows_its_technique_on_its_volume() {
    // Switching a preset's technique off must change its image plainly (the CT presets on the
    // Shepp–Logan head showed an opaque ball whatever the technique). PSNR of the image with the
    // technique against without it, both on the CPU reference at 32×32 on the head at 48³: the
    // same comparison at 200×200 on the GPU gave 15 to 30 dB.
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets");
    for (name, technique) in [
        ("illustration-boundary", "boundary"),
        ("illustration-silhouette-boundary", "silhouette"),
        ("illustration-distance", "distance_color"),
        ("illustration-halos", "halos"),
        ("illustration-tone", "tone"),
        ("illustration-boundary-color-up", "boundary_color"),
        ("illustration-boundary-color-down", "boundary_color"),
        ("illustration-sketch", "silhouette"),
    ] {
        let p = Preset::load(&dir.join(format!("{name}.json"))).unwrap().preset;
        assert_eq!(p.volume.as_deref(), Some("synth:ct-anatomy:128"), "{name}");
        let vol = open("synth:ct-anatomy:48");
        let mut on = p.params.clone();
        on.optics.samples_per_pixel = on.optics.samples_per_pixel.min(4);
        let off = p
            .set(&format!("illustration.{technique}"), "false", name)
            .unwrap()
            .params;
        let mut off = off;
        off.optics.samples_per_pixel = on.optics.samples_per_pixel;
        let (a, b) = (render(&vol, 0, &on, 32, 32), render(&vol, 0, &off, 32, 32));
        let e = volstudio::render::image::compare(&a, &b);
        eprintln!("{name}: with against without {technique}: {:.1} dB", e.psnr);
        assert!(e.psnr < 35.0, "{name}: {technique} barely shows ({:.1} dB)", e.psnr);
    }
}
