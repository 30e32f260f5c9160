//! Files like a user: save and load, drop, recent lists and the last session, the clipboard,
//! screenshots, file dialogs, the preset browser, opening a volume in the background.

use super::*;

#[test]
fn save_and_load_a_preset() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("mine.json");
    let mut h = harness(RenderMode::Off);
    h.run();
    h.state_mut().preset_path = path.to_str().unwrap().to_string();
    h.get_by_label("Silhouette enhancement").click();
    h.run();
    h.get_by_label("Save preset").click();
    h.run();
    assert!(path.exists(), "{}", h.state().status);
    // Change it, then load the saved one back.
    h.get_by_label("Silhouette enhancement").click();
    h.run();
    assert!(!h.state().preset.params.illustration.silhouette);
    h.get_by_label("Load preset").click();
    h.run();
    assert!(
        h.state().preset.params.illustration.silhouette,
        "the saved preset is back"
    );
    // A broken preset shows an error and keeps the current work.
    std::fs::write(&path, "{ not json").unwrap();
    h.get_by_label("Load preset").click();
    h.run();
    assert!(
        h.state().error.as_deref().unwrap_or("").contains("mine.json"),
        "{:?}",
        h.state().error
    );
    assert!(h.state().preset.params.illustration.silhouette);
}

#[test]
fn dropping_a_preset_or_a_screenshot_restores_it() {
    let d = tempfile::tempdir().unwrap();
    let mut h = harness(RenderMode::Off);
    h.run();
    // A preset file.
    let mut p = volstudio::preset::studio_default();
    p.params.illustration.tone = true;
    let json = d.path().join("toned.json");
    p.save(&json).unwrap();
    drop_file(&mut h, &json);
    assert!(
        h.state().preset.params.illustration.tone,
        "the dropped preset is loaded: {:?}",
        h.state().error
    );
    // A screenshot carries its preset: change the look, save a screenshot, change it back, drop.
    h.state_mut().preset.params.illustration.halos = true;
    h.run();
    let png = d.path().join("shot.png");
    h.state_mut().screenshot(png.to_str().unwrap(), 8, 6, false);
    h.state_mut().preset.params.illustration.halos = false;
    h.run();
    drop_file(&mut h, &png);
    assert!(
        h.state().preset.params.illustration.halos,
        "the screenshot's preset is back: {:?}",
        h.state().error
    );
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert!(
        !h.state().preset.params.illustration.halos,
        "and a drop is one undo step"
    );
    // A PNG without a preset, and a broken file, are errors that name the file; the work stays.
    let plain = d.path().join("plain.png");
    image::RgbaImage::new(2, 2).save(&plain).unwrap();
    drop_file(&mut h, &plain);
    assert!(
        h.state().error.as_deref().unwrap_or("").contains("plain.png"),
        "{:?}",
        h.state().error
    );
    assert!(h.state().preset.params.illustration.tone);
    let bad = d.path().join("broken.nrrd");
    std::fs::write(&bad, "NRRD0004\ntype: float\n").unwrap();
    drop_file(&mut h, &bad);
    assert!(
        h.state().error.as_deref().unwrap_or("").contains("broken.nrrd"),
        "{:?}",
        h.state().error
    );
    assert_eq!(
        h.state().volume_spec,
        "synth:shepp-logan:128",
        "the current volume stays"
    );
}

#[test]
fn recent_files_and_the_last_session_are_remembered() {
    use volstudio::session::Memory;
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("config/volstudio/state.json");
    let app = StudioApp::with_defaults(RenderMode::Off).with_memory(path.clone(), Memory::default());
    let mut h = studio(app);
    h.run();
    h.state_mut().open_volume("synth:sphere:8");
    h.state_mut().open_volume("synth:torus:8");
    h.run();
    let (m, note) = Memory::load(&path);
    assert!(note.is_none());
    assert_eq!(
        m.recent_volumes,
        vec!["synth:torus:8".to_string(), "synth:sphere:8".to_string()],
        "most recent first"
    );
    // The Recent volumes menu reopens one.
    h.get_by_label("File").click();
    h.run();
    h.get_by_label("Open recent").hover();
    h.run();
    h.get_by_label("synth:sphere:8").click();
    h.run();
    assert_eq!(h.state().volume_spec, "synth:sphere:8");
    // The last preset is written on exit (persist), and reads back as a preset.
    h.state_mut().preset.params.illustration.k_gs = 7.25;
    h.run();
    h.state_mut().persist();
    let (m, _) = Memory::load(&path);
    let back = volstudio::preset::Preset::from_value(m.preset.unwrap(), "memory")
        .unwrap()
        .preset;
    assert_eq!(back.params.illustration.k_gs, 7.25);
    assert_eq!(m.volume.as_deref(), Some("synth:sphere:8"));
    assert!(
        std::fs::read_dir(path.parent().unwrap()).unwrap().count() == 1,
        "no temporary file left"
    );
    // A broken memory file is a fresh start with a note, never an error.
    std::fs::write(&path, "{ broken").unwrap();
    let (m, note) = Memory::load(&path);
    assert_eq!(m, Memory::default());
    assert!(note.unwrap().contains("state.json"));
    // The list keeps ten, without duplicates.
    let mut list = Vec::new();
    for i in 0..12 {
        Memory::remember(&mut list, &format!("v{}", i % 11));
    }
    assert_eq!(list.len(), 10);
    assert_eq!(list[0], "v0");
}

#[test]
fn copy_the_preset_as_json_and_paste_it_back() {
    let mut h = harness(RenderMode::Off);
    h.run();
    h.state_mut().preset.params.illustration.silhouette = true;
    h.run();
    h.get_by_label("Edit").click();
    h.run();
    h.get_by_label("Copy preset as JSON").click();
    h.step();
    let copied = h.output().platform_output.commands.iter().find_map(|c| match c {
        egui::OutputCommand::CopyText(t) => Some(t.clone()),
        _ => None,
    });
    let copied = copied.expect("the preset went to the clipboard");
    h.run();
    assert!(h.state().status.contains("clipboard"), "{}", h.state().status);
    let shared = volstudio::preset::Preset::from_json(&copied, "clipboard")
        .unwrap()
        .preset;
    assert_eq!(shared, h.state().preset, "the clipboard holds this preset");
    // Change the look, then paste (Ctrl+V outside a text field): the copied preset is back, as
    // one undo step.
    h.state_mut().preset.params.illustration.silhouette = false;
    h.run();
    h.event(egui::Event::Paste(copied.clone()));
    h.run();
    assert!(
        h.state().preset.params.illustration.silhouette,
        "pasted: {:?}",
        h.state().error
    );
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert!(
        !h.state().preset.params.illustration.silhouette,
        "a paste is one undo step"
    );
    // Something else on the clipboard is refused, naming the clipboard and the field; the work stays.
    let bad = copied.replace("\"silhouette\": true", "\"silhouette\": 7");
    h.event(egui::Event::Paste(bad));
    h.run();
    let e = h.state().error.clone().unwrap_or_default();
    assert!(e.contains("clipboard") && e.contains("silhouette"), "{e}");
    assert!(!h.state().preset.params.illustration.silhouette);
}

#[test]
fn screenshots_at_any_size_with_a_transparent_background() {
    let d = tempfile::tempdir().unwrap();
    let mut h = harness(RenderMode::Off);
    h.run();
    let png = d.path().join("clear.png");
    h.state_mut().screenshot(png.to_str().unwrap(), 24, 16, true);
    let img = image::open(&png).unwrap().to_rgba8();
    assert_eq!(img.dimensions(), (24, 16));
    // The corner is background: fully transparent; the phantom in the middle is not.
    assert_eq!(img.get_pixel(0, 0)[3], 0, "transparent background");
    assert!(img.get_pixel(12, 8)[3] > 0);
    assert!(
        !h.state().preset.params.transparent_background,
        "the export leaves the preset as it was"
    );
    // Absurd sizes are refused by name; nothing is written.
    let big = d.path().join("big.png");
    h.state_mut().screenshot(big.to_str().unwrap(), 100_000, 10, false);
    assert!(
        h.state().error.as_deref().unwrap_or("").contains("100000×10"),
        "{:?}",
        h.state().error
    );
    assert!(!big.exists());
}

#[test]
fn a_file_dialogs_choice_opens_loads_or_saves() {
    // The native dialog itself belongs to the desktop; what the studio does with its answer is ours.
    let d = tempfile::tempdir().unwrap();
    let mut h = harness(RenderMode::Off);
    h.run();
    use volstudio::ui::Dialog;
    h.state_mut().preset.params.illustration.tone = true;
    let stem = d.path().join("toned");
    h.state_mut().finish_dialog(Dialog::SavePresetAs, Some(stem.clone()));
    let saved = d.path().join("toned.json");
    assert!(saved.exists(), "saved with .json added: {:?}", h.state().error);
    h.state_mut().preset.params.illustration.tone = false;
    h.state_mut().finish_dialog(Dialog::LoadPreset, Some(saved));
    h.run();
    assert!(
        h.state().preset.params.illustration.tone,
        "loaded: {:?}",
        h.state().error
    );
    h.state_mut()
        .finish_dialog(Dialog::OpenVolume, Some("synth:sphere:16".into()));
    assert_eq!(h.state().volume.dims, [16; 3]);
    h.state_mut().finish_dialog(Dialog::OpenVolume, None);
    assert!(h.state().status.contains("no file chosen"));
    assert_eq!(h.state().volume.dims, [16; 3], "a cancelled dialog changes nothing");
}

#[test]
fn the_preset_browser_shows_thumbnails_loads_and_saves_presets() {
    let user = tempfile::tempdir().unwrap();
    let v = volstudio::volume::synth::from_spec("sphere:24").unwrap();
    let mut app = StudioApp::new(
        v,
        "synth:sphere:24",
        volstudio::preset::studio_default(),
        "p.json",
        RenderMode::Off,
    );
    app.browser.user_dir = Some(user.path().join("presets"));
    let mut h = studio(app);
    h.run();
    h.get_by_label("Preset browser").click();
    h.run();
    let shipped = h
        .state()
        .browser
        .entries
        .iter()
        .filter(|e| e.group == volstudio::ui::browser::Group::Shipped)
        .count();
    assert!(shipped >= 20, "the shipped presets are listed: {shipped}");
    assert!(
        h.state().browser.entries.iter().all(|e| e.preset.is_ok()),
        "every shipped preset loads"
    );
    // Thumbnails arrive in the background, one per preset.
    run_until(&mut h, |app| app.browser.thumbnails >= 2);
    assert!(
        h.state().browser.thumbnails >= 2,
        "thumbnails rendered: {}",
        h.state().browser.thumbnails
    );
    // Clicking a preset's name (in the first row, in view) loads it, as one undo step.
    h.get_by_label("ct-bone").click();
    h.run();
    assert_eq!(h.state().preset.name, "ct-bone", "{:?}", h.state().error);
    let want =
        volstudio::preset::Preset::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/ct-bone.json"))
            .unwrap()
            .preset;
    // Its functions follow the sphere's range (0.08…1.73, no unit; the preset is in Hounsfield
    // units): rescaled, said on the status line; one Undo gives the preset as its file has it.
    let stats = h.state().volume.stats;
    let r = h.state().preset.params.transfer.data_range.clone().unwrap();
    assert_eq!((r.lo, r.hi, r.unit), (stats.min, stats.max, None));
    assert!(h.state().status.contains("rescaled"), "{}", h.state().status);
    h.state_mut().undo();
    h.run();
    assert_eq!(h.state().preset.params, want.params);
    // Save the current preset into the user's folder: it appears under "Mine".
    h.get_by_role_and_label(
        egui::accesskit::Role::TextInput,
        "save the current preset to my presets as",
    )
    .focus();
    h.run();
    h.get_by_role_and_label(
        egui::accesskit::Role::TextInput,
        "save the current preset to my presets as",
    )
    .type_text("my look");
    h.run();
    h.get_by_label("Save to my presets").click();
    h.run();
    let saved = user.path().join("presets/my look.json");
    assert!(saved.exists(), "{:?} / {:?}", h.state().error, h.state().status);
    assert!(h
        .state()
        .browser
        .entries
        .iter()
        .any(|e| e.group == volstudio::ui::browser::Group::Mine && e.path == saved));
    assert_eq!(
        volstudio::preset::Preset::load(&saved).unwrap().preset.params,
        h.state().preset.params
    );
    // A broken file in the folder is listed as not loading, naming why; the rest still work.
    std::fs::write(
        user.path().join("presets/broken.json"),
        "{ \"version\": 1, \"camera\": 3 }",
    )
    .unwrap();
    h.get_by_label("Rescan").click();
    h.run();
    let broken = h
        .state()
        .browser
        .entries
        .iter()
        .find(|e| e.path.ends_with("broken.json"))
        .expect("listed");
    let err = broken.preset.as_ref().unwrap_err();
    assert!(err.contains("broken.json") && err.contains("camera"), "{err}");
    assert!(h.query_by_label("does not load").is_some());
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert_eq!(
        h.state().preset.name,
        volstudio::preset::studio_default().name,
        "undo returns to the preset before the load"
    );
}

#[test]
fn opening_a_volume_runs_in_the_background_and_can_be_cancelled() {
    let mut app = StudioApp::with_defaults(RenderMode::Off);
    app.async_loading = true;
    // (Steps, not runs: the spinner repaints while a volume opens.)
    let mut h = studio(app);
    h.step();
    // Opened on a worker: the window shows it is opening, then the volume is in place.
    h.state_mut().open_volume("synth:sphere:48");
    assert_eq!(h.state().loading(), Some("synth:sphere:48"));
    h.step();
    assert!(
        h.query_by_label("Cancel opening").is_some(),
        "a Cancel button while it opens"
    );
    step_until(&mut h, |app| app.loading().is_none());
    assert_eq!(h.state().volume_spec, "synth:sphere:48");
    assert_eq!(h.state().volume.dims, [48; 3]);
    assert_eq!(
        h.state().histogram.counts.iter().sum::<u64>(),
        48 * 48 * 48,
        "its histogram came with it"
    );
    // Cancel: the current volume stays, whatever the reader does afterwards.
    h.state_mut().open_volume("synth:marschner-lobb:64");
    h.step();
    h.get_by_label("Cancel opening").click();
    h.step();
    assert!(h.state().loading().is_none());
    for _ in 0..20 {
        h.step();
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert_eq!(h.state().volume_spec, "synth:sphere:48", "cancelled: the volume stays");
    assert!(h.state().status.contains("cancelled"), "{}", h.state().status);
    // A file that does not open: the error names it, and the volume stays.
    h.state_mut().open_volume("/nonexistent/scan.nrrd");
    step_until(&mut h, |app| app.loading().is_none());
    assert!(
        h.state()
            .error
            .as_deref()
            .is_some_and(|e| e.contains("/nonexistent/scan.nrrd")),
        "{:?}",
        h.state().error
    );
    assert_eq!(h.state().volume_spec, "synth:sphere:48");
}

/// A folder of two DICOM series opens the larger; the Series menu lists both and opens the other;
/// a damaged file then leaves it in place with the reason shown.
#[test]
fn the_series_menu_chooses_among_a_folders_dicom_series() {
    let d = crate::support::need_data!();
    let t = crate::support::two_series_folder(&d);
    let mut h = studio(StudioApp::with_defaults(RenderMode::Off));
    h.state_mut().open_volume(t.path().to_str().unwrap());
    h.run();
    assert_eq!(h.state().volume.dims, [64, 64, 2], "the CT series, the larger");
    assert_eq!(h.state().dicom_series.len(), 2);
    h.get_by_label("Series (2)").click();
    h.run();
    let mr = h.state().dicom_series[1].uid.clone();
    let entry = h
        .get_all_by(|n| n.label().is_some_and(|l| l.contains(&mr)))
        .next()
        .expect("the MR series in the menu");
    entry.click();
    h.run();
    assert_eq!(h.state().dicom_series_chosen.as_deref(), Some(mr.as_str()));
    assert_eq!(h.state().volume.dims, [64, 64, 1], "the MR series, chosen");
    assert_eq!(h.state().volume.value_unit, None);
    // A damaged gzip volume: the error names the file and the checksum; the series stays.
    let bad = t.path().join("bad.nii.gz");
    let mut gz = std::fs::read(d.join("vrd_fuel/fuel.nii.gz")).unwrap();
    let n = gz.len();
    gz[n - 8] ^= 1;
    std::fs::write(&bad, gz).unwrap();
    h.state_mut().open_volume(bad.to_str().unwrap());
    h.run();
    let e = h.state().error.clone().unwrap_or_default();
    assert!(e.contains("bad.nii.gz") && e.contains("checksum"), "{e}");
    assert_eq!(h.state().volume.dims, [64, 64, 1], "the volume stays");
}

#[test]
fn an_animation_exports_in_the_background_from_the_file_menu_and_cancels_cleanly() {
    let d = tempfile::tempdir().unwrap();
    let mut h = harness(RenderMode::Off);
    h.run();
    let gif = d.path().join("turn.gif");
    {
        let a = &mut h.state_mut().anim;
        a.path = gif.to_str().unwrap().into();
        (a.frames, a.width, a.height) = (6, 32, 24);
    }
    h.get_by_label("File").click();
    h.run();
    h.get_by_label("Animation…").hover();
    h.run();
    h.get_by_label("Export animation").click();
    h.run();
    assert!(h.state().anim_job.is_some(), "no export started: {:?}", h.state().error);
    for _ in 0..3000 {
        h.run();
        if h.state().anim_job.is_none() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(
        h.state().status.contains("saved"),
        "{} / {:?}",
        h.state().status,
        h.state().error
    );
    use image::AnimationDecoder;
    let dec = image::codecs::gif::GifDecoder::new(std::io::BufReader::new(std::fs::File::open(&gif).unwrap())).unwrap();
    assert_eq!(dec.into_frames().count(), 6);
    // Cancelled at once: nothing under the name, nothing left beside it.
    let other = d.path().join("cancelled.png");
    h.state_mut().anim.path = other.to_str().unwrap().into();
    h.state_mut().anim.frames = 200;
    h.state_mut().start_animation();
    h.state()
        .anim_job
        .as_ref()
        .unwrap()
        .cancel
        .store(true, std::sync::atomic::Ordering::Relaxed);
    for _ in 0..3000 {
        h.run();
        if h.state().anim_job.is_none() {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    assert!(h.state().status.contains("cancelled"), "{}", h.state().status);
    assert!(!other.exists());
    assert_eq!(
        std::fs::read_dir(d.path()).unwrap().count(),
        1,
        "a partial file was left"
    );
    // A bad request is refused naming what was wrong.
    h.state_mut().anim.frames = 0;
    h.state_mut().start_animation();
    assert!(
        h.state().error.as_deref().unwrap_or("").contains("frames"),
        "{:?}",
        h.state().error
    );
}
