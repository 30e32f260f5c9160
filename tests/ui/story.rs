//! A new user's first ten minutes on their own scan, as user stories: the transfer function
//! follows a volume of another range, Suggest proposes one, a click in the spectrum places a
//! feature, the preset is saved and reloads; the menus' shortcuts, the standard views, panel
//! sizes that persist, and a session that survives a crash.

use super::*;
use egui::{Key, Modifiers};
use volstudio::session::Memory;

/// The tissue–bone phantom in units of 0…1000 (air 0, tissue 300, bone 1000): a "scan" whose
/// range is not the default preset's 0…2.
fn scan() -> volstudio::volume::Volume {
    let mut v = volstudio::volume::synth::from_spec("tissue-bone:48").unwrap();
    v.value_scale = 1000.0;
    v.update_stats();
    v
}

#[test]
fn a_scan_of_another_range_gets_the_function_rescaled_then_suggested_then_a_feature_then_saved() {
    let d = tempfile::tempdir().unwrap();
    let mut h = harness(RenderMode::Off);
    h.run();
    let before = h.state().preset.params.transfer.one_d.clone();
    // Open the scan (as the loader hands it over; `open_volume` would read a file).
    h.state_mut().install_scan("scan.nii", scan());
    h.run();
    let tf = h.state().preset.params.transfer.one_d.clone();
    assert!(h.state().status.contains("rescaled"), "{}", h.state().status);
    // The default preset was designed on 0…2: every point scaled by 500.
    for (a, b) in before.opacity.iter().zip(&tf.opacity) {
        assert!((b.value - 500.0 * a.value).abs() < 1e-9, "{} → {}", a.value, b.value);
    }
    // One Undo reverts the rescale, Redo puts it back.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run();
    assert_eq!(h.state().preset.params.transfer.one_d, before);
    h.key_press_modifiers(Modifiers::COMMAND, Key::Y);
    h.run();
    assert_eq!(h.state().preset.params.transfer.one_d, tf);
    // Edit ▸ Suggest: one tent per boundary, at 150 and 650 (within 50), one undo step.
    h.get_by_label("Edit").click();
    h.run();
    h.get_by_label("Suggest transfer function (Kindlmann & Durkin)").click();
    h.run();
    assert!(
        h.state().status.contains("suggested 2 boundaries"),
        "{}",
        h.state().status
    );
    let s = h.state().preset.params.transfer.one_d.clone();
    let peaks: Vec<f64> = s.opacity.iter().filter(|q| q.opacity > 0.0).map(|q| q.value).collect();
    assert_eq!(peaks.len(), 2, "{:?}", s.opacity);
    assert!(
        (peaks[0] - 150.0).abs() < 50.0 && (peaks[1] - 650.0).abs() < 50.0,
        "{peaks:?}"
    );
    assert!(s.eval(300.0).1 < 0.05 && s.eval(0.0).1 < 0.05 && s.eval(1000.0).1 < 0.05);
    // Click in the spectrum's opacity lane at isovalue 400: a tent is placed there.
    h.get_by_label("Contour spectrum").click();
    h.run();
    // Once the components are counted too (a lane more), the layout holds still.
    run_until(&mut h, |app| {
        app.spectrum.as_ref().is_some_and(|s| s.components.is_some())
    });
    h.run();
    h.run();
    let lanes = h.state().spectrum_lanes.expect("the lanes were drawn");
    assert!(
        lanes.height() >= 200.0,
        "the spectrum's lanes are {} points tall",
        lanes.height()
    );
    let tr = h.state().spectrum_transform.expect("the opacity lane was drawn");
    let at = tr.position_from_point(&egui_plot::PlotPoint::new(400.0, 0.5));
    h.hover_at(at);
    h.run();
    h.drag_at(at);
    h.drop_at(at);
    h.run();
    let o = &h.state().preset.params.transfer.one_d.opacity;
    let tent = o.iter().find(|q| q.opacity == 0.6).expect("a tent placed");
    assert!((tent.value - 400.0).abs() < 10.0, "placed at {}", tent.value);
    // Ctrl+S saves it to the preset path, with the range it was designed on; it reloads as saved.
    let path = d.path().join("mine.json");
    h.state_mut().preset_path = path.display().to_string();
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run();
    let saved = volstudio::preset::Preset::load(&path).expect("saved").preset;
    assert_eq!(saved.params, h.state().preset.params);
    let r = saved.params.transfer.data_range.clone().unwrap();
    assert_eq!((r.lo, r.hi), (0.0, 1000.0));
    let edited = h.state().preset.params.clone();
    h.state_mut().undo();
    h.run();
    h.state_mut().load_preset(&path.display().to_string());
    h.run();
    assert_eq!(h.state().preset.params, edited, "{}", h.state().status);
}

#[test]
fn the_editors_start_tall_enough_and_a_dragged_border_persists() {
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("state.json");
    let app = StudioApp::with_defaults(RenderMode::Off).with_memory(path.clone(), Memory::default());
    let mut h = studio(app);
    h.run();
    h.run();
    let plot = h.state().tf_editor.plot.expect("the opacity editor was drawn");
    assert!(
        plot.frame().height() >= 200.0,
        "the opacity plot is {} tall at 1280×800",
        plot.frame().height()
    );
    // Drag the border between the view and the bottom panel up by 100 points.
    let top = plot.frame().top();
    let border = h.get_by_label("Opacity editor").rect().top() - 8.0;
    assert!(border < top);
    let from = egui::pos2(800.0, border + 2.0);
    let camera = h.state().preset.params.camera.clone();
    drag_from_to(&mut h, from, egui::pos2(800.0, border - 98.0));
    h.run();
    assert_eq!(h.state().preset.params.camera, camera, "the drag resized, not orbited");
    let sizes = h.state().memory.panels.expect("the panel sizes are remembered");
    assert!(
        (sizes[1] - (volstudio::ui::BOTTOM_PANEL + 100.0)).abs() < 4.0,
        "{sizes:?}"
    );
    h.state_mut().persist();
    // A new studio on that memory starts with the panel as it was left.
    let (m, _) = Memory::load(&path);
    let mut h2 = studio(StudioApp::with_defaults(RenderMode::Off).with_memory(path.clone(), m));
    h2.run();
    h2.run();
    let tall = h2.state().tf_editor.plot.unwrap().frame().height();
    assert!((tall - plot.frame().height() - 100.0).abs() < 4.0, "{tall}");
}

#[test]
fn the_menus_and_their_shortcuts_act() {
    let d = tempfile::tempdir().unwrap();
    let mut h = harness(RenderMode::Off);
    h.run();
    // A fresh start shows the preset's own quality settings, not "custom".
    assert_eq!(h.state().quality_name(), "the preset's");
    h.state_mut().preset.params.quality.step_voxels = 0.3;
    h.run();
    assert_eq!(h.state().quality_name(), "custom");
    // View ▸ Quality level ▸ balanced.
    h.get_by_label("View").click();
    h.run();
    h.get_by_label("Quality level").click();
    h.run();
    h.get_by_label("balanced").click();
    h.run();
    assert_eq!(h.state().quality_name(), "balanced");
    // Ctrl+Z undoes it, Ctrl+Shift+Z and Ctrl+Y redo.
    h.key_press_modifiers(Modifiers::COMMAND, Key::Z);
    h.run();
    assert_eq!(h.state().quality_name(), "custom");
    h.key_press_modifiers(Modifiers::COMMAND | Modifiers::SHIFT, Key::Z);
    h.run();
    assert_eq!(h.state().quality_name(), "balanced");
    // File ▸ Save preset (Ctrl+S) writes the path in the field.
    let path = d.path().join("p.json");
    h.state_mut().preset_path = path.display().to_string();
    h.get_by_label("File").click();
    h.run();
    h.get_by_label("Save preset").click();
    h.run();
    assert!(path.exists(), "{}", h.state().status);
    std::fs::remove_file(&path).unwrap();
    h.key_press_modifiers(Modifiers::COMMAND, Key::S);
    h.run();
    assert!(path.exists(), "Ctrl+S saved: {}", h.state().status);
    // View ▸ Standard view ▸ Anterior puts the eye in front of the face (+y in RAS).
    h.get_by_label("View").click();
    h.run();
    h.get_by_label("Standard view").click();
    h.run();
    h.get_by_label("Anterior").click();
    h.run();
    let eye = eye_of(&h.state().preset.params.camera);
    assert!(eye.y > 0.99 * eye.length() && h.state().status.contains("anterior"));
    // Help ▸ Keyboard shortcuts opens a window listing them.
    h.get_by_label("Help").click();
    h.run();
    h.get_by_label("Keyboard shortcuts").click();
    h.run();
    h.get_by_label("Ctrl+Shift+Z, Ctrl+Y");
}

fn eye_of(c: &volstudio::render::params::Camera) -> glam::DVec3 {
    volstudio::render::camera::View::new(c, 100, 100).eye - glam::DVec3::from(c.target)
}

#[test]
fn the_six_standard_views_look_from_their_anatomical_sides() {
    // RAS: +x the patient's right, +y anterior, +z superior. Each view's eye is on its side; up is
    // superior for the four side views; superior and inferior views have anterior at the top,
    // and the inferior view shows the patient's right on the screen's left.
    let mut h = harness(RenderMode::Off);
    h.run();
    let want = [
        ("Anterior", glam::DVec3::Y, glam::DVec3::Z),
        ("Posterior", -glam::DVec3::Y, glam::DVec3::Z),
        ("Left", -glam::DVec3::X, glam::DVec3::Z),
        ("Right", glam::DVec3::X, glam::DVec3::Z),
        ("Superior", glam::DVec3::Z, glam::DVec3::Y),
        ("Inferior", -glam::DVec3::Z, glam::DVec3::Y),
    ];
    for (name, side, up) in want {
        h.state_mut().standard_view(name);
        let c = h.state().preset.params.camera.clone();
        let v = volstudio::render::camera::View::new(&c, 100, 100);
        let eye = eye_of(&c).normalize();
        assert!(eye.dot(side) > 0.999, "{name}: eye direction {eye}");
        assert!(v.up.dot(up) > 0.99, "{name}: up {}", v.up);
        if name == "Inferior" {
            assert!(v.right.dot(-glam::DVec3::X) > 0.99, "inferior: right {}", v.right);
        }
    }
}

#[test]
fn an_edit_is_on_disk_seconds_later_without_a_clean_exit() {
    // What a `kill -9` leaves: the state file as the autosave wrote it, no exit hook run.
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("state.json");
    let mut app = StudioApp::with_defaults(RenderMode::Off).with_memory(path.clone(), Memory::default());
    app.autosave_after = std::time::Duration::from_millis(50);
    let mut h = studio(app);
    h.run();
    h.get_by_label("Silhouette enhancement").click();
    h.run();
    assert!(h.state().preset.params.illustration.silhouette);
    let saved = |p: &std::path::Path| {
        Memory::load(p)
            .0
            .preset
            .and_then(|v| volstudio::preset::Preset::from_value(v, "state").ok())
            .map(|l| l.preset)
    };
    // Not at once (every edit would write a file), but within the delay.
    std::thread::sleep(std::time::Duration::from_millis(80));
    h.run();
    let p = saved(&path).expect("the session was written");
    assert!(p.params.illustration.silhouette, "the last edit is on disk");
    assert_eq!(Memory::load(&path).0.volume.as_deref(), Some("synth:shepp-logan:128"));
    // Dropping the studio without `persist` or `on_exit` (the process killed) and starting
    // another on that file restores the edit, as `volstudio` with no arguments does.
    drop(h);
    let restored = saved(&path).unwrap();
    assert_eq!(restored.params, p.params);
}

#[test]
fn the_studio_killed_with_sigkill_comes_back_with_its_last_edit() {
    // The real window under Xvfb: the studio opens a u8 volume (0…255) with the default preset
    // (designed on 0…2), whose function it rescales on the first frame, an edit; two seconds
    // later the session is on disk; then the process is killed (SIGKILL, no exit hook) and the
    // file it left must restore that edit.
    use std::process::{Command, Stdio};
    let Some(xvfb) = ["/usr/bin/Xvfb", "/usr/local/bin/Xvfb"]
        .into_iter()
        .find(|p| std::path::Path::new(p).exists())
    else {
        if std::env::var_os("CI").is_some() {
            panic!("CI is set but Xvfb is missing (apt-get install xvfb)");
        }
        eprintln!("SKIPPED: this test needs Xvfb (apt-get install xvfb)");
        return;
    };
    let d = tempfile::tempdir().unwrap();
    let display = format!(":{}", 300 + std::process::id() % 400);
    let mut x = Command::new(xvfb)
        .args([display.as_str(), "-screen", "0", "1280x800x24", "-nolisten", "tcp"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start Xvfb");
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let state = d.path().join("state.json");
    let runtime = d.path().join("xdg");
    std::fs::create_dir_all(&runtime).unwrap();
    let mut studio = Command::new(env!("CARGO_BIN_EXE_volstudio"))
        .arg("synth:marschner-lobb-u8:16")
        .env("DISPLAY", &display)
        .env("XDG_RUNTIME_DIR", &runtime)
        .env("VOLSTUDIO_STATE", &state)
        .env_remove("WAYLAND_DISPLAY")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the studio");
    let rescaled = |m: &Memory| {
        m.preset
            .clone()
            .and_then(|v| volstudio::preset::Preset::from_value(v, "state").ok())
            .and_then(|l| l.preset.params.transfer.data_range)
            .is_some_and(|r| r.lo == 0.0 && r.hi == 255.0)
    };
    let t0 = std::time::Instant::now();
    let mut written = false;
    while t0.elapsed() < std::time::Duration::from_secs(60) {
        if let Ok(Some(status)) = studio.try_wait() {
            let mut err = String::new();
            std::io::Read::read_to_string(studio.stderr.as_mut().unwrap(), &mut err).ok();
            let _ = x.kill();
            panic!("the studio exited ({status}) before it was killed: {err}");
        }
        if state.exists() && rescaled(&Memory::load(&state).0) {
            written = true;
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(200));
    }
    studio.kill().unwrap(); // SIGKILL
    let _ = studio.wait();
    let _ = x.kill();
    let _ = x.wait();
    assert!(written, "no session with the rescaled function within 60 s");
    let (m, note) = Memory::load(&state);
    assert!(note.is_none(), "{note:?}");
    assert_eq!(m.volume.as_deref(), Some("synth:marschner-lobb-u8:16"));
    assert!(rescaled(&m), "the edit survived the kill");
}

#[test]
fn a_see_through_function_is_edited_on_the_log_opacity_axis() {
    // The silhouette preset's opacities are 5e-5 to 3e-3: on the linear axis they lie on the
    // floor, on the log axis (1e-5 to 1) they spread over its lower half and can be grabbed.
    let p = volstudio::preset::Preset::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("presets/illustration-silhouette-boundary.json"),
    )
    .unwrap()
    .preset;
    let v = volstudio::volume::synth::from_spec("ct-anatomy:24").unwrap();
    let mut h = studio(StudioApp::new(v, "synth:ct-anatomy:24", p, "p.json", RenderMode::Off));
    h.run();
    h.get_by_label("log opacity").click();
    h.run();
    h.run();
    let pos = |h: &Harness<'static, StudioApp>, i: usize| {
        let app = h.state();
        let q = &app.preset.params.transfer.one_d.opacity[i];
        app.tf_editor
            .plot
            .as_ref()
            .unwrap()
            .position_from_point(&egui_plot::PlotPoint::new(
                q.value,
                app.tf_editor.opacity_to_plot(q.opacity),
            ))
    };
    let frame = *h.state().tf_editor.plot.unwrap().frame();
    // Point 3 (80 HU, 1e-4) is a fifth of the axis above its floor, well clear of the zeros.
    let p3 = pos(&h, 3);
    assert!(frame.bottom() - p3.y > 0.15 * frame.height(), "{p3:?} in {frame:?}");
    // Drag it up by one decade (a fifth of the axis): 1e-4 → 1e-3.
    let to = egui::pos2(p3.x, p3.y - 0.2 * frame.height() * (1.0 / 1.07));
    drag_from_to(&mut h, p3, to);
    let a = h.state().preset.params.transfer.one_d.opacity[3].opacity;
    assert!(a > 5e-4 && a < 2e-3, "dragged to {a}");
}
