//! Presets of the peers: 3D Slicer's presets.xml and .vp, ParaView's colour-map JSON, and the
//! colour maps built in. Oracles: VTK's own evaluation of the same functions
//! (`tests/data/vtk_oracle.json`, made once by `tests/data/vtk_oracle.py` with VTK 9.7.2), the
//! peers' files themselves (a round trip gives their numbers back), matplotlib's published
//! tables, and renders on a CT phantom in Hounsfield units.

use crate::support::{need_data, open_ras};
use serde_json::Value;
use std::path::Path;
use volstudio::preset::peer::{import_file, Target};
use volstudio::preset::{paraview, slicer, Preset};
use volstudio::transfer::{colormap, vtk_color, ColorPoint, ColorSpace, OpacityPoint, TransferFunction1D};

/// VTK's values against volstudio's: to 1e-4, the bound; the oracle is rounded to 1e-7
/// and both evaluate the same formulas in f64, so what is left is VTK's float steps.
const VTK_TOL: f64 = 1e-4;

fn oracle() -> Value {
    let text = include_str!("data/vtk_oracle.json");
    serde_json::from_str(text).unwrap()
}

fn grid(o: &Value) -> Vec<f64> {
    let (lo, hi, n) = (
        o["lo"].as_f64().unwrap(),
        o["hi"].as_f64().unwrap(),
        o["n"].as_u64().unwrap() as usize,
    );
    (0..n).map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64).collect()
}

fn triple(v: &Value) -> [f64; 3] {
    [0, 1, 2].map(|k| v[k].as_f64().unwrap())
}

/// The display colour volstudio gives at `x`.
fn display(tf: &TransferFunction1D, x: f64) -> [f64; 3] {
    tf.color_at(x).map(vtk_color::encode)
}

fn assert_color(got: [f64; 3], want: [f64; 3], what: &str) {
    let d = (0..3).map(|k| (got[k] - want[k]).abs()).fold(0.0, f64::max);
    assert!(d <= VTK_TOL, "{what}: volstudio {got:?}, VTK {want:?} (|Δ| {d:e})");
}

#[test]
fn built_in_colour_maps_are_their_published_tables() {
    let all = colormap::all();
    // grey, six matplotlib maps, ParaView's 124 RGBPoints maps.
    assert_eq!(all.len(), 131);
    let viridis = colormap::by_name("viridis").unwrap();
    assert_eq!(viridis.points.len(), 256);
    // matplotlib's _viridis_data, first and last entries.
    assert_eq!(&viridis.points[0][1..], &[0.267004, 0.004874, 0.329415]);
    assert_eq!(&viridis.points[255][1..], &[0.993248, 0.906157, 0.143936]);
    let turbo = colormap::by_name("turbo").unwrap();
    assert_eq!(&turbo.points[0][1..], &[0.18995, 0.07176, 0.23217]);
    for name in ["inferno", "magma", "plasma", "cividis"] {
        assert_eq!(colormap::by_name(name).unwrap().points.len(), 256, "{name}");
    }
    // Moreland's cool–warm, in his diverging space, by any spelling of its name.
    let cw = colormap::by_name("cool-to-warm").unwrap();
    assert_eq!((cw.name.as_str(), cw.space), ("Cool to Warm", ColorSpace::VtkDiverging));
    // Sorted, in range, each a ramp over the data range given.
    for m in all {
        assert!(m.points.windows(2).all(|w| w[0][0] <= w[1][0]), "{}: sorted", m.name);
        assert!(
            m.points.iter().all(|p| p[1..].iter().all(|c| (0.0..=1.0).contains(c))),
            "{}",
            m.name
        );
        let mut tf = TransferFunction1D::default();
        m.apply(&mut tf, -1000.0, 3000.0);
        assert_eq!(tf.color.first().unwrap().value, -1000.0, "{}", m.name);
        assert!((tf.color.last().unwrap().value - 3000.0).abs() < 1e-9, "{}", m.name);
        // The display colours come back from the linear ones (of two points at one position, the
        // second, as VTK keeps it).
        let distinct: Vec<&[f64; 4]> = m
            .points
            .iter()
            .enumerate()
            .filter(|(i, p)| m.points.get(i + 1).is_none_or(|q| q[0] != p[0]))
            .map(|(_, p)| p)
            .collect();
        assert_eq!(tf.color.len(), distinct.len(), "{}", m.name);
        for (p, q) in tf.color.iter().zip(distinct) {
            assert_color(p.color.map(vtk_color::encode), [q[1], q[2], q[3]], &m.name);
        }
    }
}

#[test]
fn paraview_maps_interpolate_as_vtk_does_in_each_colour_space() {
    let o = oracle();
    let mut spaces = std::collections::HashSet::new();
    for e in o["paraview"].as_array().unwrap() {
        let name = e["name"].as_str().unwrap();
        let m = colormap::by_name(name).unwrap_or_else(|| panic!("{name} is built in"));
        let mut tf = TransferFunction1D::default();
        let (lo, hi) = (e["lo"].as_f64().unwrap(), e["hi"].as_f64().unwrap());
        m.apply(&mut tf, lo, hi);
        spaces.insert(e["space"].as_str().unwrap().to_string());
        for (x, want) in grid(e).into_iter().zip(e["color"].as_array().unwrap()) {
            assert_color(display(&tf, x), triple(want), &format!("{name} at {x}"));
        }
    }
    assert_eq!(spaces.len(), 4, "RGB, Lab, HSV and Diverging were all checked");
}

#[test]
fn midpoint_and_sharpness_shape_segments_as_vtk_does() {
    let o = oracle();
    let s = &o["shaped"];
    let xs = grid(s);
    let opacity: Vec<OpacityPoint> = s["opacity_points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| OpacityPoint {
            value: p[0].as_f64().unwrap(),
            opacity: p[1].as_f64().unwrap(),
            midpoint: p[2].as_f64().unwrap(),
            sharpness: p[3].as_f64().unwrap(),
        })
        .collect();
    for (x, want) in xs.iter().zip(s["opacity"].as_array().unwrap()) {
        let got = volstudio::transfer::opacity_at(&opacity, *x);
        assert!(
            (got - want.as_f64().unwrap()).abs() <= VTK_TOL,
            "opacity at {x}: {got} vs {want}"
        );
    }
    let color: Vec<ColorPoint> = s["color_points"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| ColorPoint {
            value: p[0].as_f64().unwrap(),
            color: [1, 2, 3].map(|k| vtk_color::decode(p[k].as_f64().unwrap())),
            midpoint: p[4].as_f64().unwrap(),
            sharpness: p[5].as_f64().unwrap(),
        })
        .collect();
    for (space, cs) in [
        ("RGB", ColorSpace::VtkRgb),
        ("Lab", ColorSpace::VtkLab),
        ("HSV", ColorSpace::VtkHsv),
        ("Diverging", ColorSpace::VtkDiverging),
    ] {
        let tf = TransferFunction1D {
            color: color.clone(),
            color_space: cs,
            ..TransferFunction1D::default()
        };
        for (x, want) in xs.iter().zip(s["color"][space].as_array().unwrap()) {
            assert_color(display(&tf, *x), triple(want), &format!("{space} at {x}"));
        }
    }
}

/// The CT phantom, a head of 220 mm in Hounsfield units.
fn ct_target() -> (volstudio::volume::Volume, Target) {
    let vol = open_ras("synth:ct-head:64");
    let t = Target::of(&vol, "synth:ct-head:64");
    (vol, t)
}

fn presets_xml(d: &Path) -> std::path::PathBuf {
    d.join("peer_presets/slicer/presets.xml")
}

#[test]
fn slicer_presets_import_as_vtk_evaluates_them_and_export_their_numbers() {
    let d = need_data!();
    let path = presets_xml(&d);
    let (_, t) = ct_target();
    let base = volstudio::preset::studio_default();
    let imported = import_file(&path, &base, Some(&t)).unwrap();
    assert_eq!(imported.presets.len(), 25);
    let o = oracle();
    for (p, e) in imported.presets.iter().zip(o["slicer"].as_array().unwrap()) {
        assert_eq!(p.name, e["name"].as_str().unwrap());
        p.validate().unwrap_or_else(|e| panic!("{}: {e:?}", p.name));
        let tf = &p.params.transfer.one_d;
        assert_eq!(tf.color_space, ColorSpace::VtkRgb);
        // Opacity per Slicer's 1 mm: the phantom's 220 mm side is 2 world units.
        assert!((tf.opacity_unit_distance - t.world_per_unit).abs() < 1e-12);
        for ((x, a), c) in grid(e)
            .into_iter()
            .zip(e["opacity"].as_array().unwrap())
            .zip(e["color"].as_array().unwrap())
        {
            let got = volstudio::transfer::opacity_at(&tf.opacity, x);
            assert!(
                (got - a.as_f64().unwrap()).abs() <= VTK_TOL,
                "{} opacity at {x}",
                p.name
            );
            assert_color(display(tf, x), triple(c), &format!("{} at {x}", p.name));
        }
    }
    // Export gives Slicer's numbers back, to 1e-6.
    let text = std::fs::read_to_string(&path).unwrap();
    let original = slicer::parse_xml(&text, "presets.xml").unwrap();
    let mut notes = Vec::new();
    let props: Vec<slicer::VolumeProperty> = imported
        .presets
        .iter()
        .map(|p| slicer::VolumeProperty::from_preset(p, Some(&t), &mut notes).unwrap())
        .collect();
    let again = slicer::parse_xml(&slicer::to_xml(&props), "exported.xml").unwrap();
    assert!(notes.is_empty(), "an exact round trip needs no notes: {notes:?}");
    for (a, b) in original.iter().zip(&again) {
        assert_eq!(a.name, b.name);
        let close = |x: &[f64], y: &[f64], what: &str| {
            assert_eq!(x.len(), y.len(), "{} {what}", a.name);
            for (u, v) in x.iter().zip(y) {
                assert!((u - v).abs() <= 1e-6, "{} {what}: {u} vs {v}", a.name);
            }
        };
        close(
            a.scalar_opacity.as_flattened(),
            b.scalar_opacity.as_flattened(),
            "scalar opacity",
        );
        close(a.color.as_flattened(), b.color.as_flattened(), "colour");
        close(
            &[a.ambient, a.diffuse, a.specular, a.specular_power],
            &[b.ambient, b.diffuse, b.specular, b.specular_power],
            "shading",
        );
        assert_eq!(a.shade, b.shade);
        // Every preset's gradient opacity is 1 throughout: off in volstudio, 1 throughout again.
        assert!(a
            .gradient_opacity
            .iter()
            .chain(&b.gradient_opacity)
            .all(|q| q[1] == 1.0));
    }
}

#[test]
fn a_slicer_vp_file_round_trips_and_a_bad_one_names_its_line() {
    // The example of Slicer's developer guide (Docs/developer_guide/modules/volumerendering.md).
    let vp = "1\n1\n0.9\n0.1\n0.2\n10\n14 -3024 0 -86.9767 0 45.3791 0.169643 139.919 0.589286 347.907 0.607143 1224.16 0.607143 3071 0.616071\n4 0 1 255 1\n28 -3024 0 0 0 -86.9767 0 0.25098 1 45.3791 1 0 0 139.919 1 0.894893 0.894893 347.907 1 1 0.25098 1224.16 1 1 1 3071 0.827451 0.658824 1\n";
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("CT-Muscle-Mine.vp");
    std::fs::write(&path, vp).unwrap();
    let (_, t) = ct_target();
    let base = volstudio::preset::studio_default();
    let imp = import_file(&path, &base, Some(&t)).unwrap();
    let p = &imp.presets[0];
    assert_eq!(p.name, "CT-Muscle-Mine");
    assert_eq!(
        p.params.shading.model,
        volstudio::render::params::ShadingModel::BlinnPhong
    );
    assert_eq!((p.params.shading.diffuse, p.params.shading.ambient), (0.9, 0.1));
    let mut notes = Vec::new();
    let back = slicer::VolumeProperty::from_preset(p, Some(&t), &mut notes)
        .unwrap()
        .to_vp();
    assert_eq!(back, vp, "the same nine lines, number for number");
    // A count that lies, a word for a number, a short file: each named by line.
    for (bad, line) in [
        (vp.replace("14 -3024", "16 -3024"), "line 7"),
        (vp.replace("0.9\n", "nine\n"), "line 3"),
        ("1\n1\n".to_string(), "9 lines"),
    ] {
        std::fs::write(&path, &bad).unwrap();
        let e = import_file(&path, &base, Some(&t)).unwrap_err().to_string();
        assert!(e.contains("CT-Muscle-Mine.vp") && e.contains(line), "{e}");
    }
}

#[test]
fn paraview_colour_maps_round_trip_through_their_colour_spaces() {
    let d = need_data!();
    let path = d.join("peer_presets/paraview_colormaps/ColorMaps.json");
    let (_, t) = ct_target();
    let base = volstudio::preset::studio_default();
    let imp = import_file(&path, &base, Some(&t)).unwrap();
    // 124 RGBPoints maps and the IndexedColors label maps.
    let original: Vec<Value> = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let with_colours: Vec<&Value> = original
        .iter()
        .filter(|e| e.get("RGBPoints").is_some() || e.get("IndexedColors").is_some())
        .collect();
    assert_eq!(imp.presets.len(), with_colours.len());
    let rgb_maps: Vec<(&Value, &Preset)> = with_colours
        .iter()
        .zip(&imp.presets)
        .filter(|(e, _)| e.get("RGBPoints").is_some())
        .map(|(e, p)| (*e, p))
        .collect();
    assert_eq!(rgb_maps.len(), 124);
    let refs: Vec<&Preset> = rgb_maps.iter().map(|(_, p)| *p).collect();
    let (json, _) = paraview::export(&refs, Some(&t)).unwrap();
    let exported: Vec<Value> = serde_json::from_str(&json).unwrap();
    for ((e, p), x) in rgb_maps.iter().zip(&exported) {
        assert_eq!(x["Name"], e["Name"]);
        let space = e.get("ColorSpace").and_then(Value::as_str).unwrap_or("RGB");
        let space = if space == "CIELAB" { "Lab" } else { space };
        assert_eq!(x["ColorSpace"], space, "{}", p.name);
        assert_eq!(x["AbsoluteRange"], true);
        let mut a: Vec<f64> = e["RGBPoints"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        // VTK keeps the last of two points at one position (AddRGBPoint replaces); so does import.
        let mut k = 4;
        while k < a.len() {
            if a[k] == a[k - 4] {
                a.drain(k - 4..k);
            } else {
                k += 4;
            }
        }
        let b: Vec<f64> = x["RGBPoints"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        assert_eq!(a.len(), b.len(), "{}", p.name);
        // Positions were stretched over the CT's range: normalise both to compare.
        let norm = |v: &[f64], i: usize| (v[i] - v[0]) / (v[v.len() - 4] - v[0]);
        for i in 0..a.len() {
            let (u, w) = if i % 4 == 0 {
                (norm(&a, i), norm(&b, i))
            } else {
                (a[i], b[i])
            };
            assert!((u - w).abs() <= 1e-6, "{} entry {i}: {u} vs {w}", p.name);
        }
        if let Some(n) = e.get("NanColor") {
            for k in 0..3 {
                assert_eq!(x["NanColor"][k].as_f64(), n[k].as_f64(), "{} NanColor", p.name);
            }
        }
    }
    // A label map on a label volume: each tissue of the frog takes its label's colour.
    let frog = open_ras(d.join("vtk_frogtissue/frogtissue.mhd").to_str().unwrap());
    let labels = serde_json::json!([{
        "Name": "frog tissues",
        "IndexedColors": [0, 0, 0, 0.9, 0.3, 0.3, 0.3, 0.9, 0.3, 0.3, 0.3, 0.9],
        "Annotations": ["0", "background", "1", "blood", "2", "brain", "4", "eye"],
    }]);
    let dir = tempfile::tempdir().unwrap();
    let lp = dir.path().join("labels.json");
    std::fs::write(&lp, labels.to_string()).unwrap();
    let ft = Target::of(&frog, "frogtissue");
    let lab = import_file(&lp, &base, Some(&ft)).unwrap();
    let tf = &lab.presets[0].params.transfer.one_d;
    for (v, c) in [(1.0, [0.9, 0.3, 0.3]), (2.0, [0.3, 0.9, 0.3]), (4.0, [0.3, 0.3, 0.9])] {
        // At the label, and a little off it as interpolation gives: the label's colour.
        for x in [v - 0.3, v, v + 0.3] {
            assert_color(display(tf, x), c, &format!("label {v} at {x}"));
        }
        assert!(tf.eval(v).1 > 0.0);
    }
    assert_eq!(tf.eval(0.0).1, 0.0, "the background is empty");
}

#[test]
fn every_slicer_ct_preset_shows_something_on_a_ct_and_ct_bone_the_skull() {
    let d = need_data!();
    let (vol, t) = ct_target();
    let base = volstudio::preset::studio_default();
    let imp = import_file(&presets_xml(&d), &base, Some(&t)).unwrap();
    let mut shown = 0;
    for p in imp.presets.iter().filter(|p| p.name.starts_with("CT-")) {
        let mut params = p.params.clone();
        params.camera.elevation_deg = 0.0;
        params.camera.azimuth_deg = 0.0;
        params.quality.step_voxels = 1.0;
        // α is then the accumulated opacity alone: background is α 0.
        params.transparent_background = true;
        let img = volstudio::render::cpu::render(&vol, 0, &params, 32, 32);
        let alpha: f64 = img.pixels.iter().map(|q| q[3]).sum::<f64>() / img.pixels.len() as f64;
        assert!(alpha > 0.01, "{}: the image is background (mean α {alpha})", p.name);
        shown += 1;
        if p.name == "CT-Bone" {
            // The skull, a shell of 1000 HU around 0–80 HU of brain: the same volume with the
            // skull turned to brain renders darker and redder (CT-Bone's colours rise from dark red
            // at −16 HU to cream at 641 HU); the corners see air.
            let mut no_skull = vol.clone();
            if let volstudio::volume::VoxelData::F32(v) = &mut no_skull.data {
                v.iter_mut().filter(|x| **x > 200.0).for_each(|x| *x = 40.0);
            }
            no_skull.update_stats();
            let bare = volstudio::render::cpu::render(&no_skull, 0, &params, 32, 32);
            let green =
                |im: &volstudio::render::Image| im.pixels.iter().map(|q| q[1]).sum::<f64>() / im.pixels.len() as f64;
            assert!(
                green(&img) > 1.5 * green(&bare),
                "CT-Bone: the skull's cream ({}) against the brain alone ({})",
                green(&img),
                green(&bare)
            );
            assert!(img.pixels[0][3] < 1e-6 && img.pixels[31][3] < 1e-6, "corners see air");
        }
    }
    assert_eq!(shown, 20);
}

#[test]
fn the_built_in_presets_are_the_shipped_folder() {
    let mut files: Vec<String> = std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("presets"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|f| f.ends_with(".json"))
        .collect();
    files.sort();
    let built: Vec<&str> = volstudio::preset::shipped::SHIPPED.iter().map(|(f, _)| *f).collect();
    assert_eq!(
        built, files,
        "src/preset/shipped.rs lists every file of presets/, in order"
    );
    for (f, p) in volstudio::preset::shipped::all() {
        p.unwrap_or_else(|e| panic!("{f}: {e}"));
    }
    let l = Preset::load(Path::new("builtin:ct-bone")).unwrap();
    assert_eq!(l.preset.name, "ct-bone");
    let e = Preset::load(Path::new("builtin:no-such")).unwrap_err().to_string();
    assert!(e.contains("builtin:no-such") && e.contains("--list"), "{e}");
}

#[test]
fn every_earlier_shape_of_a_version_1_preset_still_loads() {
    // The default preset as each release that changed the format shipped it (and two more of the
    // first release's), in tests/data/preset_history.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/preset_history");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        let l = Preset::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(
            l.warnings.is_empty(),
            "{}: unknown fields {:?}",
            path.display(),
            l.warnings
        );
        assert_eq!(l.preset.version, 1);
        // What it said survives a save and a load in today's format.
        let again = Preset::from_json(&l.preset.to_json(), "again").unwrap().preset;
        assert_eq!(again, l.preset, "{}", path.display());
        // It renders: today's defaults fill what it did not say.
        let vol = open_ras("synth:shepp-logan:24");
        let img = volstudio::render::cpu::render(&vol, 0, &l.preset.params, 8, 8);
        assert!(img.pixels.iter().all(|p| p.iter().all(|c| c.is_finite())));
        n += 1;
    }
    assert!(n >= 7);
}

#[test]
fn the_command_line_imports_and_exports_peer_presets() {
    let d = need_data!();
    let bin = env!("CARGO_BIN_EXE_volstudio");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("bone.json");
    let xml = presets_xml(&d);
    let run = |args: &[&str]| std::process::Command::new(bin).args(args).output().unwrap();
    let o = run(&[
        "preset",
        "--import",
        xml.to_str().unwrap(),
        "--name",
        "CT-Bone",
        "--volume",
        "synth:ct-head:32",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(Preset::load(&out).unwrap().preset.name, "CT-Bone");
    // Several presets need --name or a folder; the message lists them.
    let o = run(&[
        "preset",
        "--import",
        xml.to_str().unwrap(),
        "--out",
        tmp.path().join("x.json").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("CT-AAA"));
    let vp = tmp.path().join("bone.vp");
    let o = run(&[
        "preset",
        "--export",
        "slicer-vp",
        out.to_str().unwrap(),
        "--volume",
        "synth:ct-head:32",
        "--out",
        vp.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&vp).unwrap();
    assert_eq!(
        text.lines().nth(6),
        Some("8 -3024 0 -16.4458 0 641.385 0.715686 3071 0.705882")
    );
    let pv = tmp.path().join("bone-pv.json");
    let o = run(&[
        "preset",
        "--export",
        "paraview",
        out.to_str().unwrap(),
        "--out",
        pv.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let j: Value = serde_json::from_str(&std::fs::read_to_string(&pv).unwrap()).unwrap();
    assert_eq!(j[0]["RGBPoints"][4], -16.4458);
    let o = run(&["preset", "--list", "--json"]);
    let j: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j.as_array().unwrap().len(), volstudio::preset::shipped::SHIPPED.len());
}
