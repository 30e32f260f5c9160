//! The `volstudio` binary: `info` in text and JSON, and exit status 2 with the file named on error.

use crate::support::volstudio;

#[test]
fn info_json_has_the_documented_fields() {
    let out = volstudio(&["info", "synth:sphere:9", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["dims"], serde_json::json!([9, 9, 9]));
    assert_eq!(j["timesteps"], 1);
    assert_eq!(j["spacing"], serde_json::json!([0.25, 0.25, 0.25]));
    assert_eq!(j["voxel_type"], "f32");
    assert_eq!(j["min"], 0.0);
    assert!((j["max"].as_f64().unwrap() - 3f64.sqrt()).abs() < 1e-6);
    assert_eq!(j["nan_count"], 0);
}

#[test]
fn info_text_on_the_default_volume() {
    let out = volstudio(&["info"]);
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    for want in ["synth:shepp-logan:256", "256 × 256 × 256", "f32", "64.0 MiB"] {
        assert!(s.contains(want), "{want:?} missing from\n{s}");
    }
}

#[test]
fn raw_flags_read_headerless_data() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("v.bin");
    std::fs::write(&p, (0u16..24).flat_map(|x| x.to_be_bytes()).collect::<Vec<u8>>()).unwrap();
    let out = volstudio(&[
        "info",
        p.to_str().unwrap(),
        "--raw",
        "u16",
        "--dims",
        "4,3,2",
        "--endian",
        "big",
        "--spacing",
        "1,2,3",
        "--json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!((j["max"].as_f64(), j["voxel_type"].as_str()), (Some(23.0), Some("u16")));
    assert_eq!(j["spacing"], serde_json::json!([1.0, 2.0, 3.0]));
}

#[test]
fn errors_exit_with_status_2_and_name_the_file() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("broken.nrrd");
    std::fs::write(
        &p,
        "NRRD0004\ntype: float\ndimension: 3\nsizes: 10 10 10\nendian: little\nencoding: raw\n\n1234",
    )
    .unwrap();
    let out = volstudio(&["info", p.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("broken.nrrd") && e.contains("sizes") && e.contains("truncated"),
        "{e}"
    );
    let out = volstudio(&["info", "x.raw", "--raw", "q7", "--dims", "1,1,1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown voxel type"));
}

#[test]
fn spectrum_json_and_csv() {
    let out = volstudio(&["spectrum", "synth:sphere:17", "--isovalues", "12", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    for key in [
        "isovalues",
        "area",
        "volume_below",
        "volume_above",
        "gradient_integral",
        "components",
    ] {
        assert_eq!(j[key].as_array().map(|a| a.len()), Some(12), "{key}");
    }
    let out = volstudio(&[
        "spectrum",
        "synth:sphere:17",
        "-k",
        "4",
        "--range",
        "0.2:0.8",
        "--csv",
        "--no-components",
    ]);
    let s = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = s.lines().collect();
    assert_eq!(
        lines[0],
        "isovalue,area,volume_below,volume_above,gradient_integral,components"
    );
    assert_eq!(lines.len(), 5);
    assert!(lines[1].starts_with("0.2,"), "{}", lines[1]);
    let out = volstudio(&["spectrum", "synth:sphere:17", "--range", "3:1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("LO ≤ HI"));
}

#[test]
fn render_uses_the_gpu_by_default_and_says_when_it_falls_back() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("r.png");
    let o = volstudio(&[
        "render",
        "synth:sphere:8",
        "--out",
        out.to_str().unwrap(),
        "--size",
        "8x8",
    ]);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    // With a GPU adapter (always under CI): the ray marcher. Without one: the reference, with a note.
    if std::env::var_os("CI").is_some() || !err.contains("note:") {
        assert!(err.contains("with Gpu"), "{err}");
    } else {
        assert!(err.contains("with Cpu") && err.contains("no GPU adapter"), "{err}");
    }
    // A preset the GPU cannot render: the reference draws it, and the note names the feature.
    let o = volstudio(&[
        "render",
        "synth:sphere:8",
        "--out",
        out.to_str().unwrap(),
        "--size",
        "8x8",
        "--set",
        "transfer.kind=\"two-d\"",
        "--set",
        "optics.classification=\"pre-integrated\"",
    ]);
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("note: rendering with the CPU reference") && err.contains("with Cpu"),
        "{err}"
    );
    assert!(image::open(&out).is_ok());
}

#[test]
fn the_cpu_reference_over_its_memory_budget_renders_in_bricks_the_same_image() {
    let d = tempfile::tempdir().unwrap();
    let run = |out: &str, budget: Option<&str>, more: &[&str]| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_volstudio"));
        c.args([
            "render",
            "synth:tissue-bone:72",
            "--renderer",
            "cpu",
            "--size",
            "24x24",
            "--out",
        ])
        .arg(d.path().join(out))
        .args(more);
        if let Some(b) = budget {
            c.env("VOLSTUDIO_CPU_BUDGET_MIB", b);
        }
        let o = c.output().unwrap();
        (o.status, String::from_utf8_lossy(&o.stderr).into_owned())
    };
    // 72³ voxels shaded take 6 MiB prepared: over a 1 MiB budget.
    let (status, whole) = run("whole.png", None, &[]);
    assert!(status.success() && !whole.contains("bricks"), "{whole}");
    let (status, bricked) = run("bricks.png", Some("1"), &[]);
    assert!(status.success(), "{bricked}");
    assert!(
        bricked.contains("bricks in turn") && bricked.contains("VOLSTUDIO_CPU_BUDGET_MIB"),
        "{bricked}"
    );
    let png = |f: &str| image::open(d.path().join(f)).unwrap().to_rgba8();
    assert_eq!(png("whole.png"), png("bricks.png"));
    // A model whose paths cross the bricks is refused over the budget, saying why.
    let (status, err) = run("ms.png", Some("1"), &["--set", "optics.model=\"multiple-scattering\""]);
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(
        err.contains("over its budget of 1 MiB") && err.contains("scattered paths"),
        "{err}"
    );
}

#[test]
fn the_ray_marcher_over_the_memory_budget_streams_the_volume_and_draws_the_same_image() {
    let d = tempfile::tempdir().unwrap();
    let run = |out: &str, budget: Option<&str>, more: &[&str]| {
        let mut c = std::process::Command::new(env!("CARGO_BIN_EXE_volstudio"));
        c.args(["render", "synth:tissue-bone:72", "--size", "24x24", "--out"])
            .arg(d.path().join(out))
            .args(more)
            // Bricked in memory too (72 voxels a side over a texture limit of 64), so the two
            // frames go through the same pool and can be compared bit for bit; the pool's
            // budget set, as on a CPU device it is no more than the memory budget by default.
            .env("VOLSTUDIO_MAX_TEXTURE_3D", "64")
            .env("VOLSTUDIO_GPU_BUDGET_MIB", "64");
        if let Some(b) = budget {
            c.env("VOLSTUDIO_CPU_BUDGET_MIB", b);
        }
        let o = c.output().unwrap();
        (o.status, String::from_utf8_lossy(&o.stderr).into_owned())
    };
    let gpu = ["--renderer", "gpu"];
    let (status, held) = run("held.png", None, &gpu);
    assert!(
        status.success() && held.contains("bricked") && !held.contains("streamed"),
        "{held}"
    );
    // 72³ voxels shaded take 6 MiB prepared: over a 1 MiB budget, streamed from the volume.
    let (status, streamed) = run("streamed.png", Some("1"), &gpu);
    assert!(status.success(), "{streamed}");
    assert!(
        streamed.contains("streamed from the volume") && streamed.contains("VOLSTUDIO_CPU_BUDGET_MIB"),
        "{streamed}"
    );
    let png = |f: &str| image::open(d.path().join(f)).unwrap().to_rgba8();
    assert_eq!(png("held.png"), png("streamed.png"));
    // On a CPU device (lavapipe, CI's) the pool is in the machine's memory: with no budget of
    // its own it keeps within the memory budget.
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_volstudio"))
        .args([
            "render",
            "synth:tissue-bone:72",
            "--size",
            "24x24",
            "--renderer",
            "gpu",
            "--out",
        ])
        .arg(d.path().join("cap.png"))
        .env("VOLSTUDIO_CPU_BUDGET_MIB", "3")
        .env("VOLSTUDIO_MAX_TEXTURE_3D", "64")
        .env("VOLSTUDIO_ADAPTER", "software")
        .output()
        .unwrap();
    let note = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success() && note.contains("budget 3 MiB)"), "{note}");
    // Halos need the whole field: the ray marcher asked for by name refuses, saying why; left
    // to choose, the CPU reference draws it in bricks.
    let halos = ["--set", "illustration.halos=true"];
    let (status, err) = run("halos.png", Some("1"), &[&gpu[..], &halos[..]].concat());
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(err.contains("halos on a volume streamed from its file"), "{err}");
    let (status, note) = run("halos.png", Some("1"), &halos);
    assert!(status.success() && note.contains("bricks in turn"), "{note}");
}

#[test]
fn the_component_count_over_the_memory_budget_is_refused_and_the_geometry_streams() {
    // 48³ voxels: 1.3 MiB for the component count, over a 1 MiB budget.
    let run = |more: &[&str]| {
        let o = std::process::Command::new(env!("CARGO_BIN_EXE_volstudio"))
            .args(["spectrum", "synth:sphere:48", "--isovalues", "8", "--json"])
            .args(more)
            .env("VOLSTUDIO_CPU_BUDGET_MIB", "1")
            .output()
            .unwrap();
        (
            o.status,
            String::from_utf8_lossy(&o.stdout).into_owned(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let (status, _, err) = run(&[]);
    assert_eq!(status.code(), Some(2), "{err}");
    assert!(
        err.contains("12 bytes a voxel")
            && err.contains("over the memory budget of 1 MiB")
            && err.contains("--no-components"),
        "{err}"
    );
    let (status, out, err) = run(&["--no-components"]);
    assert!(status.success(), "{err}");
    let j: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(j["area"].as_array().map(|a| a.len()), Some(8), "{out}");
}

#[test]
fn render_writes_a_png_carrying_the_preset_and_applies_set() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("r.png");
    let preset = concat!(env!("CARGO_MANIFEST_DIR"), "/presets/optics-mip.json");
    let o = volstudio(&[
        "render",
        "synth:shepp-logan:24",
        "--preset",
        preset,
        "--out",
        out.to_str().unwrap(),
        "--size",
        "20x10",
        "--set",
        "background=[0.5,0,0]",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(&out).unwrap().to_rgba8();
    assert_eq!((img.width(), img.height()), (20, 10));
    assert_eq!(img.get_pixel(0, 0).0, [128, 0, 0, 255], "the background set with --set");
    let text = volstudio::render::image::png_text(&out).unwrap();
    let json = &text
        .iter()
        .find(|(k, _)| k == volstudio::render::image::PNG_PRESET_KEY)
        .unwrap()
        .1;
    let p = volstudio::preset::Preset::from_json(json, "png").unwrap().preset;
    assert_eq!(p.params.background, [0.5, 0.0, 0.0]);
    assert_eq!(p.name, "optics-mip");
    assert!(text
        .iter()
        .any(|(k, v)| k == volstudio::render::image::PNG_VOLUME_KEY && v == "synth:shepp-logan:24"));
    // Without VOLUME, the volume the preset names.
    let o = volstudio(&[
        "render",
        "--preset",
        preset,
        "--out",
        out.to_str().unwrap(),
        "--size",
        "8x8",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let named = volstudio::preset::Preset::load(std::path::Path::new(preset))
        .unwrap()
        .preset
        .volume
        .unwrap();
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(said.contains(&format!("rendered {named} ")), "{said}");
    let text = volstudio::render::image::png_text(&out).unwrap();
    assert!(
        text.iter()
            .any(|(k, v)| k == volstudio::render::image::PNG_VOLUME_KEY && v == &named),
        "{text:?}"
    );
    // An unknown path is refused with status 2; so is an unavailable renderer.
    let o = volstudio(&[
        "render",
        "synth:sphere:8",
        "--out",
        out.to_str().unwrap(),
        "--set",
        "optics.colour=1",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("optics.colour"));
    // Multiple scattering is the one model the slicer refuses (by name, with the reason).
    let paths = concat!(env!("CARGO_MANIFEST_DIR"), "/presets/optics-multiple-scattering.json");
    let o = volstudio(&[
        "render",
        "synth:sphere:8",
        "--preset",
        paths,
        "--out",
        out.to_str().unwrap(),
        "--renderer",
        "slices",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("slicing renderer"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let o = volstudio(&[
        "render",
        "synth:sphere:8",
        "--out",
        out.to_str().unwrap(),
        "--renderer",
        "gpu",
        "--set",
        "transfer.kind=\"two-d\"",
        "--set",
        "optics.classification=\"pre-integrated\"",
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("does not support pre-integration with a 2D transfer function"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
}

#[test]
fn preset_default_and_schema() {
    let o = volstudio(&["preset", "--default"]);
    assert!(o.status.success());
    let p = volstudio::preset::Preset::from_json(&String::from_utf8_lossy(&o.stdout), "stdout").unwrap();
    assert_eq!(p.preset.version, 1);
    let o = volstudio(&["preset", "--schema"]);
    let s: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        s["properties"]["optics"].is_object() || s.to_string().contains("\"optics\""),
        "{s}"
    );
}

#[test]
fn bench_explain_lists_what_a_preset_computes() {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/presets/illustration-halos.json");
    let o = volstudio(&["bench", "--preset", p, "--explain"]);
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("needed by shading, boundary enhancement, silhouettes, halos"),
        "{s}"
    );
    assert!(s.contains("halo field: computed per view"));
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/presets/optics-mip.json");
    let s = String::from_utf8_lossy(&volstudio(&["bench", "--preset", p, "--explain"]).stdout).to_string();
    assert!(
        s.contains("gradients: not computed") && s.contains("halo field: not computed"),
        "{s}"
    );
}

/// The issue's case: `engine.nii.gz` with 256 bytes zeroed in the middle of its gzip stream
/// (`dd if=/dev/zero … seek=400000 conv=notrunc`; `gzip -t` says "crc error") is refused.
#[test]
fn a_damaged_gzip_volume_exits_2_naming_the_checksum() {
    let d = crate::support::need_data!();
    let t = tempfile::tempdir().unwrap();
    let p = t.path().join("engine.nii.gz");
    let mut bytes = std::fs::read(d.join("vrd_engine/engine.nii.gz")).unwrap();
    bytes[400_000..400_256].fill(0);
    std::fs::write(&p, bytes).unwrap();
    let out = volstudio(&["info", p.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(e.contains("engine.nii.gz") && e.contains("checksum"), "{e}");
}

#[test]
fn info_series_lists_a_folders_dicom_series() {
    let d = crate::support::need_data!();
    let t = crate::support::two_series_folder(&d);
    let dir = t.path().to_str().unwrap();
    let out = volstudio(&["info", dir, "--series", "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let list = j.as_array().unwrap();
    assert_eq!(list.len(), 2);
    assert_eq!(
        (list[0]["files"].as_u64(), list[0]["modality"].as_str()),
        (Some(2), Some("CT"))
    );
    assert_eq!(
        (list[1]["files"].as_u64(), list[1]["modality"].as_str()),
        (Some(1), Some("MR"))
    );
    // --series UID opens the one named.
    let uid = list[1]["uid"].as_str().unwrap();
    let out = volstudio(&["info", dir, "--series", uid, "--json"]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["dims"], serde_json::json!([64, 64, 1]));
    assert_eq!(v["value_unit"], serde_json::Value::Null, "the MR series, not the CT");
}

#[test]
fn tf_suggest_writes_a_preset_with_a_tent_per_boundary_and_fit_tf_rescales() {
    let d = tempfile::tempdir().unwrap();
    let out_p = d.path().join("s.json");
    let out = volstudio(&[
        "tf",
        "suggest",
        "synth:tissue-bone:48",
        "--json",
        "--out",
        out_p.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let j: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(j["method"], "kindlmann-durkin");
    let b: Vec<f64> = j["boundaries"]
        .as_array()
        .unwrap()
        .iter()
        .map(|b| b["value"].as_f64().unwrap())
        .collect();
    assert!(
        b.len() == 2 && (b[0] - 0.15).abs() < 0.05 && (b[1] - 0.65).abs() < 0.05,
        "{b:?}"
    );
    let p = volstudio::preset::Preset::load(&out_p).unwrap().preset;
    assert_eq!(p.volume.as_deref(), Some("synth:tissue-bone:48"));
    assert_eq!(
        p.params.transfer.one_d,
        serde_json::from_value(j["one_d"].clone()).unwrap()
    );
    // The same from the spectrum.
    let out = volstudio(&["tf", "suggest", "synth:tissue-bone:48", "--from", "spectrum"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("2 boundaries (contour-spectrum)"));
    // A constant volume has no boundary: exit 2 with the volume named.
    let out = volstudio(&["tf", "suggest", "synth:constant:8"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("synth:constant:8"));
    // --fit-tf data maps the suggestion (designed on 0…1) onto the ct-head's range (air at
    // −1000 HU; at 16³ the thin skull is smoothed below 1000).
    let png = d.path().join("r.png");
    let out = volstudio(&[
        "render",
        "synth:ct-head:16",
        "--preset",
        out_p.to_str().unwrap(),
        "--fit-tf",
        "data",
        "--renderer",
        "cpu",
        "--size",
        "8x8",
        "--out",
        png.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("fitted from 0…1.000 to -1000…"), "{err}");
}

#[test]
fn crop_and_clip_flags_are_the_preset_fields_and_bad_ones_are_named() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    let base = ["render", "synth:tissue-bone:24", "--renderer", "cpu", "--size", "24x24"];
    let flags = [
        &base[..],
        &[
            "--out",
            a.to_str().unwrap(),
            "--crop",
            "0,1,0,0.5,0.2,1",
            "--clip",
            "1,0,0,-0.2",
        ],
    ]
    .concat();
    let o = volstudio(&flags);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let set = [
        &base[..],
        &[
            "--out",
            b.to_str().unwrap(),
            "--set",
            "clip.crop=[[0,1],[0,0.5],[0.2,1]]",
            "--set",
            r#"clip.planes=[{"normal":[1,0,0],"offset":-0.2}]"#,
        ],
    ]
    .concat();
    let o = volstudio(&set);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let pixels = |p: &std::path::Path| image::open(p).unwrap().to_rgba8().into_raw();
    assert_eq!(pixels(&a), pixels(&b), "--crop/--clip and --set clip.… differ");
    let uncut = dir.path().join("c.png");
    assert!(volstudio(&[&base[..], &["--out", uncut.to_str().unwrap()]].concat())
        .status
        .success());
    assert_ne!(pixels(&a), pixels(&uncut), "the crop cut nothing");
    for (args, says) in [
        (vec!["--crop", "0.6,0.2,0,1,0,1"], "lower end last"),
        (vec!["--crop", "0,1,0,1"], "expected 6 numbers"),
        (vec!["--crop", "0,1.5,0,1,0,1"], "must lie in [0, 1]"),
        (vec!["--clip", "0,0,0,0.5"], "must not be zero"),
        (vec!["--clip", "1,x,0,0"], "expected 4 numbers"),
        (vec!["--set", "clip.crop=[[0.7,0.1],[0,1],[0,1]]"], "clip.crop.0"),
    ] {
        let o = volstudio(&[&base[..], &["--out", a.to_str().unwrap()], &args[..]].concat());
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(says), "{args:?}: {err}");
    }
}
