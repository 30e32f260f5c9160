//! The studio driven like a user, with egui_kittest: switch an illustration technique on and move
//! its slider, add a transfer-function point by clicking the editor, undo and redo, save and load a
//! preset, and see a rendered viewport.

use eframe::egui;
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use volstudio::ui::{RenderMode, StudioApp};

fn harness(mode: RenderMode) -> Harness<'static, StudioApp> {
    let app = StudioApp::with_defaults(mode);
    Harness::builder()
        .with_size([1280.0, 800.0])
        .build_ui_state(|ui, app: &mut StudioApp| app.ui_contents(ui), app)
}

#[test]
fn switching_on_boundary_enhancement_and_moving_its_slider_changes_the_preset() {
    let mut h = harness(RenderMode::Off);
    h.run();
    assert!(!h.state().preset.params.illustration.boundary);
    h.get_by_label("Boundary enhancement").click();
    h.run();
    assert!(
        h.state().preset.params.illustration.boundary,
        "the checkbox switches the technique on"
    );
    let before = h.state().preset.params.illustration.k_gs;
    h.get_by_role_and_label(egui::accesskit::Role::Slider, "k_gs · gradient scale")
        .focus();
    h.run();
    h.key_press(egui::Key::ArrowRight);
    h.run();
    assert!(
        h.state().preset.params.illustration.k_gs > before,
        "the slider moved k_gs ({before} → {})",
        h.state().preset.params.illustration.k_gs
    );
}

#[test]
fn clicking_the_transfer_function_editor_adds_an_opacity_point() {
    let mut h = harness(RenderMode::Off);
    h.run();
    let n = h.state().preset.params.transfer.one_d.opacity.len();
    // The editor fills the bottom panel: press and release inside it.
    let at = egui::pos2(900.0, 720.0);
    h.hover_at(at);
    h.run();
    h.drag_at(at);
    h.drop_at(at);
    h.run();
    assert_eq!(
        h.state().preset.params.transfer.one_d.opacity.len(),
        n + 1,
        "one new opacity point"
    );
    let tf = &h.state().preset.params.transfer.one_d;
    assert!(
        tf.opacity.windows(2).all(|w| w[0].value <= w[1].value),
        "points stay sorted"
    );
}

#[test]
fn undo_and_redo_every_edit() {
    let mut h = harness(RenderMode::Off);
    h.run();
    h.get_by_label("Boundary enhancement").click();
    h.run();
    assert!(h.state().preset.params.illustration.boundary);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert!(!h.state().preset.params.illustration.boundary, "Ctrl+Z undoes");
    h.key_press_modifiers(egui::Modifiers::COMMAND | egui::Modifiers::SHIFT, egui::Key::Z);
    h.run();
    assert!(h.state().preset.params.illustration.boundary, "Ctrl+Shift+Z redoes");
    // The Undo button does the same.
    h.get_by_label("Undo").click();
    h.run();
    assert!(!h.state().preset.params.illustration.boundary, "the Undo button undoes");
}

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
fn the_viewport_shows_a_rendered_image() {
    let mut h = harness(RenderMode::Synchronous);
    h.run();
    let img = h.state().last_image.as_ref().expect("a rendered viewport");
    assert!(img.is_finite() && img.width > 0);
    assert!(h.state().renderer_name.contains("CPU"));
}

/// Runs frames until `done` holds for the app (a background job finished), for at most 4 s.
fn run_until(h: &mut Harness<'static, StudioApp>, done: impl Fn(&StudioApp) -> bool) {
    for _ in 0..400 {
        h.run();
        if done(h.state()) {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

#[test]
fn clicking_the_contour_spectrum_places_a_feature_at_that_isovalue() {
    let v = volstudio::volume::synth::from_spec("sphere:24").unwrap();
    let app = StudioApp::new(
        v,
        "synth:sphere:24",
        volstudio::preset::studio_default(),
        "p.json",
        RenderMode::Off,
    );
    let mut h = Harness::builder()
        .with_size([1280.0, 800.0])
        .build_ui_state(|ui, app: &mut StudioApp| app.ui_contents(ui), app);
    h.run();
    h.get_by_label("Contour spectrum").click();
    h.run();
    // The spectrum runs in the background with a progress bar; wait for it.
    run_until(&mut h, |app| app.spectrum.is_some());
    let s = h.state().spectrum.clone().expect("the spectrum finished");
    assert_eq!(s.isovalues.len(), 256);
    // The geometry shows first; the component counts follow in a second background stage.
    run_until(&mut h, |app| {
        app.spectrum.as_ref().is_some_and(|s| s.components.is_some())
    });
    h.run();
    let comps = h
        .state()
        .spectrum
        .as_ref()
        .and_then(|s| s.components.clone())
        .expect("components counted");
    // |x| on the box: one sphere inside, then eight corner pieces once w passes the faces.
    assert_eq!(comps[128], 1);
    assert_eq!(*comps.iter().max().unwrap(), 8);
    h.get_by_label("components β₀(w)");
    let before = h.state().preset.params.transfer.one_d.opacity.clone();
    let at = egui::pos2(820.0, 730.0);
    h.hover_at(at);
    h.run();
    h.drag_at(at);
    h.drop_at(at);
    h.run();
    let after = &h.state().preset.params.transfer.one_d.opacity;
    assert_ne!(&before, after, "{}", h.state().status);
    // A tent: a peak with zero on both sides, within the volume's range.
    let peak = after.iter().find(|q| q.opacity == 0.6).expect("the tent's peak");
    let (lo, hi) = (h.state().histogram.lo, h.state().histogram.hi);
    assert!(peak.value > lo && peak.value < hi);
    assert!(
        after.iter().any(|q| q.opacity == 0.0 && q.value < peak.value)
            && after.iter().any(|q| q.opacity == 0.0 && q.value > peak.value)
    );
    assert!(h.state().status.contains("isovalue"));
}

#[test]
fn a_camera_drag_is_one_undo_step() {
    let mut h = harness(RenderMode::Off);
    h.run();
    let before = h.state().preset.params.camera.clone();
    let start = egui::pos2(800.0, 300.0);
    h.hover_at(start);
    h.run();
    h.drag_at(start);
    h.run();
    for i in 1..=6 {
        h.hover_at(start + egui::vec2(12.0 * i as f32, 4.0 * i as f32));
        h.run();
    }
    h.drop_at(start + egui::vec2(72.0, 24.0));
    h.run();
    let after = h.state().preset.params.camera.clone();
    assert!(after.azimuth_deg != before.azimuth_deg, "the drag orbits the camera");
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert_eq!(
        h.state().preset.params.camera,
        before,
        "one Ctrl+Z undoes the whole drag"
    );
    h.key_press_modifiers(egui::Modifiers::COMMAND | egui::Modifiers::SHIFT, egui::Key::Z);
    h.run();
    assert_eq!(h.state().preset.params.camera, after, "and one redo brings it back");
}

/// The wheel zooms with previews while it turns (egui spreads a notch over several frames) and
/// the full frame once it has settled; the whole zoom is one undo step.
#[test]
fn a_wheel_zoom_previews_while_it_turns_and_is_one_undo_step() {
    use volstudio::ui::WHEEL_SETTLE;
    let app = StudioApp::with_defaults(RenderMode::Off);
    let mut h = Harness::builder()
        .with_size([1280.0, 800.0])
        .with_step_dt(0.05)
        .build_ui_state(|ui, app: &mut StudioApp| app.ui_contents(ui), app);
    h.run();
    let before = h.state().preset.params.camera.distance;
    h.hover_at(egui::pos2(800.0, 300.0));
    h.step();
    assert!(!h.state().interacting());
    for notch in 0..3 {
        h.event(egui::Event::MouseWheel {
            unit: egui::MouseWheelUnit::Line,
            delta: egui::vec2(0.0, 1.0),
            phase: egui::TouchPhase::Move,
            source: egui::MouseWheelSource::Wheel,
            modifiers: egui::Modifiers::NONE,
        });
        h.step();
        assert!(
            h.state().interacting(),
            "notch {notch}: the view previews while the wheel turns"
        );
    }
    // 1 s of frames at 50 ms: the smooth scroll runs out, then the zoom settles.
    for _ in 0..20 {
        h.step();
    }
    // The 1 s of frames above outlasts the settle time (checked when the tests compile).
    const { assert!(WHEEL_SETTLE < 0.5) };
    assert!(!h.state().interacting(), "the full frame once the wheel has settled");
    let zoomed = h.state().preset.params.camera.distance;
    assert!(zoomed < before, "the wheel zooms in: {before} → {zoomed}");
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert_eq!(
        h.state().preset.params.camera.distance,
        before,
        "one Ctrl+Z undoes the whole zoom"
    );
}

#[test]
fn choosing_a_quality_level_sets_its_knobs_and_the_readout_shows_the_accuracy() {
    use volstudio::render::params::QualityLevel;
    let mut h = harness(RenderMode::Synchronous);
    h.run();
    h.get_by_role_and_label(egui::accesskit::Role::ComboBox, "quality level")
        .click();
    h.run();
    h.get_by_label("high (≥ 48 dB)").click();
    h.run();
    let p = &h.state().preset.params;
    assert_eq!(p.quality.level, Some(QualityLevel::High));
    assert!(QualityLevel::High.matches(p) && p.quality.step_voxels == 0.125);
    h.run();
    let text = h.state().accuracy_text();
    assert!(text.contains("dB vs converged"), "{text}");
    // Moving a knob leaves the level ("custom") in the same undo step.
    h.state_mut().preset.params.quality.step_voxels = 0.3;
    h.run();
    assert_eq!(h.state().preset.params.quality.level, None);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert_eq!(
        h.state().preset.params.quality.level,
        Some(QualityLevel::High),
        "undo restores knobs and level together"
    );
}

/// A file dropped onto the window, as egui-winit hands it over.
#[derive(Debug)]
struct Dropped(std::path::PathBuf);

impl egui::DroppedFile for Dropped {
    fn path(&self) -> &std::path::Path {
        &self.0
    }
    fn bytes(&self) -> Result<Vec<u8>, String> {
        std::fs::read(&self.0).map_err(|e| e.to_string())
    }
}

fn drop_file(h: &mut Harness<'static, StudioApp>, path: &std::path::Path) {
    h.input_mut()
        .dropped_files
        .push(std::sync::Arc::new(Dropped(path.to_path_buf())));
    h.run();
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
fn choosing_a_colormap_sets_the_colour_points_over_the_data_range() {
    let mut h = harness(RenderMode::Off);
    h.run();
    h.get_by_role_and_label(egui::accesskit::Role::ComboBox, "colormap")
        .click();
    h.run();
    h.get_by_label("viridis").click();
    h.run();
    let (lo, hi) = (h.state().histogram.lo, h.state().histogram.hi);
    let tf = &h.state().preset.params.transfer.one_d;
    assert_eq!(tf.color.len(), 9, "viridis has nine stops");
    assert!((tf.color[0].value - lo).abs() < 1e-9 && (tf.color[8].value - hi).abs() < 1e-9);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert_ne!(h.state().preset.params.transfer.one_d.color.len(), 9, "undone");
}

#[test]
fn recent_files_and_the_last_session_are_remembered() {
    use volstudio::ui::memory::Memory;
    let d = tempfile::tempdir().unwrap();
    let path = d.path().join("config/volstudio/state.json");
    let app = StudioApp::with_defaults(RenderMode::Off).with_memory(path.clone(), Memory::default());
    let mut h = Harness::builder()
        .with_size([1280.0, 800.0])
        .build_ui_state(|ui, app: &mut StudioApp| app.ui_contents(ui), app);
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
    h.get_by_label("Recent volumes").click();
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
fn the_phase_function_and_the_lights_are_editable() {
    use volstudio::optics::phase::Phase;
    let mut h = harness(RenderMode::Off);
    h.run();
    h.get_by_role_and_label(egui::accesskit::Role::ComboBox, "phase function")
        .click();
    h.run();
    h.get_by_label("Henyey–Greenstein").click();
    h.run();
    assert!(
        matches!(h.state().preset.params.optics.phase, Phase::HenyeyGreenstein { .. }),
        "{:?}",
        h.state().preset.params.optics.phase
    );
    h.get_by_role_and_label(egui::accesskit::Role::Slider, "g · anisotropy")
        .focus();
    h.run();
    h.key_press(egui::Key::ArrowRight);
    h.run();
    let Phase::HenyeyGreenstein { g } = h.state().preset.params.optics.phase else {
        panic!()
    };
    assert!(g > 0.5, "the slider moves g ({g})");
    let n = h.state().preset.params.shading.lights.len();
    h.get_by_label("Shading").click();
    h.run();
    h.get_by_label("add a light").click();
    h.run();
    assert_eq!(h.state().preset.params.shading.lights.len(), n + 1);
    h.get_by_label(&format!("remove light {}", n + 1)).click();
    h.run();
    assert_eq!(h.state().preset.params.shading.lights.len(), n);
}

#[test]
fn copy_the_preset_as_json_and_paste_it_back() {
    let mut h = harness(RenderMode::Off);
    h.run();
    h.state_mut().preset.params.illustration.silhouette = true;
    h.run();
    h.get_by_label("Clipboard").click();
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

/// The screen position of data value `v` at opacity `a` in the opacity editor as drawn last frame.
fn tf_pos(h: &Harness<'static, StudioApp>, v: f64, a: f64) -> egui::Pos2 {
    h.state()
        .tf_editor
        .plot
        .as_ref()
        .expect("the editor was drawn")
        .position_from_point(&egui_plot::PlotPoint::new(v, a))
}

#[test]
fn drag_opacity_points_draw_the_curve_and_edit_colour_stops() {
    let mut h = harness(RenderMode::Off);
    h.run();
    let tf0 = h.state().preset.params.transfer.one_d.clone();
    let (lo, hi) = (h.state().histogram.lo, h.state().histogram.hi);
    // Drag the third opacity point: it moves (no point is added) and is selected.
    let q = tf0.opacity[2].clone();
    let (from, to) = (tf_pos(&h, q.value, q.opacity), tf_pos(&h, q.value, 0.9));
    h.drag_at(from);
    h.run();
    h.hover_at(to);
    h.run();
    h.drop_at(to);
    h.run();
    let tf = h.state().preset.params.transfer.one_d.clone();
    assert_eq!(tf.opacity.len(), tf0.opacity.len(), "a drag moves, it does not add");
    assert!(
        (tf.opacity[2].opacity - 0.9).abs() < 0.05,
        "moved to 0.9: {:?}",
        tf.opacity[2]
    );
    assert_eq!(h.state().tf_editor.opacity, Some(2));
    // Delete removes the selected point.
    h.key_press(egui::Key::Delete);
    h.run();
    assert_eq!(
        h.state().preset.params.transfer.one_d.opacity.len(),
        tf0.opacity.len() - 1
    );
    // Shift+drag draws: the points the stroke passes over give way to the drawn ones.
    let (a, b) = (lo + 0.2 * (hi - lo), lo + 0.45 * (hi - lo));
    let inside_before = h
        .state()
        .preset
        .params
        .transfer
        .one_d
        .opacity
        .iter()
        .filter(|q| q.value > a && q.value < b)
        .count();
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::SHIFT));
    h.drag_at(tf_pos(&h, a, 0.3));
    h.run();
    for k in 1..=5 {
        let v = a + (b - a) * k as f64 / 5.0;
        h.hover_at(tf_pos(&h, v, 0.3));
        h.run();
    }
    h.drop_at(tf_pos(&h, b, 0.3));
    h.event(egui::Event::ModifiersChanged(egui::Modifiers::NONE));
    h.run();
    let tf = h.state().preset.params.transfer.one_d.clone();
    let drawn: Vec<_> = tf
        .opacity
        .iter()
        .filter(|q| q.value > a - 0.02 * (hi - lo) && q.value <= b + 0.02 * (hi - lo))
        .collect();
    assert!(
        drawn.len() >= 3 && drawn.iter().all(|q| (q.opacity - 0.3).abs() < 0.05),
        "drawn at 0.3 (there were {inside_before} points): {drawn:?}"
    );
    assert!(
        tf.opacity.windows(2).all(|w| w[0].value <= w[1].value),
        "points stay sorted"
    );
    // The colour strip: a click adds a stop with the colour the function had there, selected.
    let strip = h.state().tf_editor.strip.expect("the strip was drawn");
    let n = tf.color.len();
    let v = lo + 0.3 * (hi - lo);
    assert!(
        tf.color.iter().all(|c| (c.value - v).abs() > 0.05 * (hi - lo)),
        "no stop there yet"
    );
    let want = tf.eval(v).0;
    let at = egui::pos2(tf_pos(&h, v, 0.0).x, strip.center().y);
    h.hover_at(at);
    h.run();
    h.drag_at(at);
    h.drop_at(at);
    h.run();
    let tf = h.state().preset.params.transfer.one_d.clone();
    assert_eq!(tf.color.len(), n + 1, "a colour stop was added");
    let i = h.state().tf_editor.color.expect("and selected");
    assert!((tf.color[i].value - v).abs() < 0.01 * (hi - lo));
    assert!(
        tf.color[i].color.iter().zip(want).all(|(c, w)| (c - w).abs() < 0.05),
        "{:?} vs {want:?}",
        tf.color[i].color
    );
    // Drag it along the strip, then right-click it away.
    let to = egui::pos2(tf_pos(&h, lo + 0.35 * (hi - lo), 0.0).x, strip.center().y);
    h.drag_at(at);
    h.run();
    h.hover_at(to);
    h.run();
    h.drop_at(to);
    h.run();
    let moved = h.state().preset.params.transfer.one_d.color[i].value;
    assert!(moved > v, "the stop moved right: {moved} vs {v}");
    h.hover_at(to);
    h.run();
    h.event(egui::Event::PointerButton {
        pos: to,
        button: egui::PointerButton::Secondary,
        pressed: true,
        modifiers: egui::Modifiers::NONE,
    });
    h.event(egui::Event::PointerButton {
        pos: to,
        button: egui::PointerButton::Secondary,
        pressed: false,
        modifiers: egui::Modifiers::NONE,
    });
    h.run();
    assert_eq!(
        h.state().preset.params.transfer.one_d.color.len(),
        n,
        "right-click removed the stop"
    );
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

/// The screen position of (value, normalised gradient) in the 2D editor as drawn last frame.
fn tf2d_pos(h: &Harness<'static, StudioApp>, v: f64, g: f64) -> egui::Pos2 {
    h.state()
        .tf2d_editor
        .plot
        .as_ref()
        .expect("the 2D editor was drawn")
        .position_from_point(&egui_plot::PlotPoint::new(v, g))
}

fn drag_from_to(h: &mut Harness<'static, StudioApp>, from: egui::Pos2, to: egui::Pos2) {
    h.hover_at(from);
    h.run();
    h.drag_at(from);
    h.run();
    h.hover_at(egui::pos2(0.5 * (from.x + to.x), 0.5 * (from.y + to.y)));
    h.run();
    h.hover_at(to);
    h.run();
    h.drop_at(to);
    h.run();
}

#[test]
fn the_2d_editor_adds_moves_resizes_and_removes_widgets() {
    use volstudio::transfer::WidgetShape;
    let v = volstudio::volume::synth::from_spec("sphere:32").unwrap();
    let app = StudioApp::new(
        v,
        "synth:sphere:32",
        volstudio::preset::studio_default(),
        "p.json",
        RenderMode::Off,
    );
    let mut h = Harness::builder()
        .with_size([1280.0, 800.0])
        .build_ui_state(|ui, app: &mut StudioApp| app.ui_contents(ui), app);
    h.run();
    h.get_by_label("2D editor (value × gradient)").click();
    h.run();
    // The value × |∇f| histogram is computed in the background.
    run_until(&mut h, |app| app.tf2d_editor.histogram.is_some());
    let hist = h.state().tf2d_editor.histogram.clone().expect("the 2D histogram").1;
    assert_eq!(hist.counts.iter().sum::<u64>(), 32 * 32 * 32, "every voxel binned");
    assert_eq!(
        h.state().preset.params.transfer.kind,
        volstudio::render::params::TransferKind::OneD
    );
    let (lo, hi) = (h.state().histogram.lo, h.state().histogram.hi);
    let span = hi - lo;
    // A click with the Gaussian tool adds one there, selected, and switches the 2D function on.
    h.get_by_label("Gaussian").click();
    h.run();
    let (v0, g0) = (lo + 0.4 * span, 0.5);
    let at = tf2d_pos(&h, v0, g0);
    h.hover_at(at);
    h.run();
    h.drag_at(at);
    h.drop_at(at);
    h.run();
    let t = h.state().preset.params.transfer.clone();
    assert_eq!(
        t.kind,
        volstudio::render::params::TransferKind::TwoD,
        "adding a widget renders with it"
    );
    assert_eq!(t.two_d.widgets.len(), 1);
    assert_eq!(h.state().tf2d_editor.selected, Some(0));
    let WidgetShape::Gaussian {
        value,
        gradient,
        sigma_value,
        sigma_gradient,
    } = t.two_d.widgets[0].shape
    else {
        panic!("a Gaussian: {:?}", t.two_d.widgets[0])
    };
    assert!(
        (value - v0).abs() < 0.01 * span && (gradient - g0).abs() < 0.02,
        "at the click: {value} {gradient}"
    );
    // Drag its value-σ handle outwards: σ grows to the pointer.
    let from = tf2d_pos(&h, value + sigma_value, gradient);
    let to = tf2d_pos(&h, value + 2.5 * sigma_value, gradient);
    drag_from_to(&mut h, from, to);
    let WidgetShape::Gaussian {
        value: v1,
        sigma_value: s1,
        sigma_gradient: sg1,
        ..
    } = h.state().preset.params.transfer.two_d.widgets[0].shape
    else {
        panic!()
    };
    assert!((s1 - 2.5 * sigma_value).abs() < 0.02 * span, "σ {sigma_value} → {s1}");
    assert_eq!(v1, value, "resizing does not move it");
    assert_eq!(sg1, sigma_gradient);
    // Drag its body: it moves by the pointer's travel.
    // (Grabbed half a σ left of its centre, far from both handles on this short plot.)
    let from = tf2d_pos(&h, value - 0.5 * s1, gradient);
    let to = tf2d_pos(&h, value - 0.5 * s1 + 0.1 * span, gradient - 0.2);
    drag_from_to(&mut h, from, to);
    let WidgetShape::Gaussian {
        value: v2,
        gradient: g2,
        sigma_value: s2,
        ..
    } = h.state().preset.params.transfer.two_d.widgets[0].shape
    else {
        panic!()
    };
    assert!(
        (v2 - (value + 0.1 * span)).abs() < 0.01 * span && (g2 - (gradient - 0.2)).abs() < 0.02,
        "moved to {v2} {g2}"
    );
    assert_eq!(s2, s1, "moving does not resize");
    // A box elsewhere; its corner handle resizes it.
    h.get_by_label("box").click();
    h.run();
    let at = tf2d_pos(&h, lo + 0.85 * span, 0.2);
    h.hover_at(at);
    h.run();
    h.drag_at(at);
    h.drop_at(at);
    h.run();
    assert_eq!(h.state().preset.params.transfer.two_d.widgets.len(), 2);
    let WidgetShape::Box {
        value_max,
        gradient_max,
        ..
    } = h.state().preset.params.transfer.two_d.widgets[1].shape
    else {
        panic!()
    };
    let (from, to) = (
        tf2d_pos(&h, value_max, gradient_max),
        tf2d_pos(&h, value_max + 0.05 * span, 0.6),
    );
    drag_from_to(&mut h, from, to);
    let WidgetShape::Box {
        value_max: vm,
        gradient_max: gm,
        ..
    } = h.state().preset.params.transfer.two_d.widgets[1].shape
    else {
        panic!()
    };
    assert!(
        (vm - (value_max + 0.05 * span)).abs() < 0.01 * span && (gm - 0.6).abs() < 0.02,
        "corner to {vm} {gm}"
    );
    // The selected widget's opacity is a field in the header.
    assert!(h.query_by_label("opacity").is_some());
    // Right-click removes the widget under the pointer; undo brings it back.
    let at = tf2d_pos(&h, v2, g2);
    h.hover_at(at);
    h.run();
    h.event(egui::Event::PointerButton {
        pos: at,
        button: egui::PointerButton::Secondary,
        pressed: true,
        modifiers: egui::Modifiers::NONE,
    });
    h.event(egui::Event::PointerButton {
        pos: at,
        button: egui::PointerButton::Secondary,
        pressed: false,
        modifiers: egui::Modifiers::NONE,
    });
    h.run();
    assert_eq!(
        h.state().preset.params.transfer.two_d.widgets.len(),
        1,
        "right-click removed the Gaussian"
    );
    assert!(matches!(
        h.state().preset.params.transfer.two_d.widgets[0].shape,
        WidgetShape::Box { .. }
    ));
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert_eq!(
        h.state().preset.params.transfer.two_d.widgets.len(),
        2,
        "undo restores it"
    );
    // With the 2D function on, a click on the contour spectrum places a triangle widget.
    h.state_mut().place_feature(lo + 0.5 * span, 0.6);
    let w = h.state().preset.params.transfer.two_d.widgets.last().unwrap().clone();
    assert!(
        matches!(w.shape, WidgetShape::Triangle { value, .. } if (value - (lo + 0.5 * span)).abs() < 1e-9),
        "{w:?}"
    );
    // Switching the 2D function off keeps the widgets.
    h.get_by_label("render with the 2D function").click();
    h.run();
    assert_eq!(
        h.state().preset.params.transfer.kind,
        volstudio::render::params::TransferKind::OneD
    );
    assert_eq!(h.state().preset.params.transfer.two_d.widgets.len(), 3);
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
    let mut h = Harness::builder()
        .with_size([1280.0, 800.0])
        .build_ui_state(|ui, app: &mut StudioApp| app.ui_contents(ui), app);
    h.run();
    h.get_by_label("Preset browser").click();
    h.run();
    let shipped = h.state().browser.entries.iter().filter(|e| !e.user).count();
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
    assert!(h.state().browser.entries.iter().any(|e| e.user && e.path == saved));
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
fn the_difference_view_shows_a_minus_b_for_a_second_setting_or_a_snapshot() {
    use volstudio::render::params::Classification;
    let v = volstudio::volume::synth::from_spec("tissue-bone:24").unwrap();
    // Without the default's gradient-opacity modulation, which hides the material boundaries
    // where the two interpolation orders differ.
    let mut preset = volstudio::preset::studio_default();
    preset.params.transfer.one_d.gradient_opacity = None;
    let mut h = Harness::builder().with_size([1280.0, 800.0]).build_ui_state(
        |ui, app: &mut StudioApp| app.ui_contents(ui),
        StudioApp::new(v, "synth:tissue-bone:24", preset, "p.json", RenderMode::Synchronous),
    );
    h.run();
    h.get_by_label("Difference view").click();
    h.run();
    h.get_by_label("show |A − B| (A: the current settings)").click();
    h.run();
    // The lecture's comparison: A separate, B opacity-weighted interpolation.
    h.get_by_label("Separate − opacity-weighted").click();
    h.run();
    h.run();
    let app = h.state();
    assert_eq!(app.preset.params.optics.classification, Classification::PreSeparate);
    let e = app.difference.stats.clone().expect("a difference was rendered");
    assert!(e.mean_abs > 1e-4, "the two interpolation orders differ: {e:?}");
    // The image shown is |A − B| × gain of the two renders (the synchronous view is the CPU
    // reference at up to 48 pixels).
    let shown = app.last_image.clone().unwrap();
    let (w, hh) = (shown.width, shown.height);
    let a = volstudio::render::cpu::render(&app.volume, 0, &app.preset.params, w, hh);
    let b = volstudio::render::cpu::render(&app.volume, 0, &app.difference.b_of(&app.preset).params, w, hh);
    assert_eq!(
        app.difference.b_of(&app.preset).params.optics.classification,
        Classification::PreOpacityWeighted
    );
    let want = volstudio::ui::difference::difference_image(&a, &b, app.difference.gain).0;
    assert_eq!(shown.pixels, want.pixels);
    assert!(app.renderer_name.contains("|A − B|"), "{}", app.renderer_name);
    // A snapshot of the current settings as B: no difference; an edit of A shows again.
    h.get_by_label("Take snapshot as B").click();
    h.run();
    h.run();
    let e = h.state().difference.stats.clone().unwrap();
    assert_eq!(e.max_abs, 0.0, "A against its own snapshot");
    assert!(h
        .state()
        .last_image
        .as_ref()
        .unwrap()
        .pixels
        .iter()
        .all(|p| p[0] == 0.0 && p[1] == 0.0 && p[2] == 0.0));
    h.get_by_label("opacity correction 1 − (1 − α)^(ds/ds0)").click();
    h.run();
    h.run();
    assert!(
        h.state().difference.stats.as_ref().unwrap().max_abs > 0.0,
        "the edit shows in the difference"
    );
    // Off: the plain view again.
    h.get_by_label("show |A − B| (A: the current settings)").click();
    h.run();
    h.run();
    assert!(h.state().difference.stats.is_none());
}

#[test]
fn a_time_varying_volume_gets_a_timestep_slider_and_plays() {
    // Three timesteps: a ball of value 1 growing from radius 3 to 7 voxels in a 16³ box.
    let n = 16usize;
    let mut data = Vec::new();
    for t in 0..3 {
        let r = 3.0 + 2.0 * t as f64;
        for i in 0..n * n * n {
            let (x, y, z) = ((i % n) as f64 - 7.5, (i / n % n) as f64 - 7.5, (i / n / n) as f64 - 7.5);
            data.push(if (x * x + y * y + z * z).sqrt() < r {
                1.0f32
            } else {
                0.0
            });
        }
    }
    let mut v = volstudio::volume::Volume::new("growing", [n; 3], 3, volstudio::volume::VoxelData::F32(data));
    v.update_stats();
    let mut h = Harness::builder().with_size([1280.0, 800.0]).build_ui_state(
        |ui, app: &mut StudioApp| app.ui_contents(ui),
        StudioApp::new(
            v,
            "growing",
            volstudio::preset::studio_default(),
            "p.json",
            RenderMode::Synchronous,
        ),
    );
    h.run();
    h.run();
    let first = h.state().last_image.clone().unwrap();
    // The slider steps to timestep 1: the view shows that timestep, as the reference draws it.
    h.get_by_role_and_label(egui::accesskit::Role::Slider, "timestep of 3")
        .focus();
    h.run();
    h.key_press(egui::Key::ArrowRight);
    h.run();
    h.run();
    assert_eq!(h.state().timestep, 1);
    let shown = h.state().last_image.clone().unwrap();
    assert_ne!(shown.pixels, first.pixels, "another timestep, another image");
    let want = volstudio::render::cpu::render(
        &h.state().volume,
        1,
        &h.state().preset.params,
        shown.width,
        shown.height,
    );
    assert_eq!(shown.pixels, want.pixels);
    assert!(!h.state().can_undo(), "moving in time is not an edit of the preset");
    // The editor's histogram and the contour spectrum are of the timestep shown (the ball has
    // grown: more voxels at 1, a larger isosurface), over the range of all timesteps.
    let vol = h.state().volume.clone();
    let hist = |t| volstudio::volume::histogram::histogram_1d(&vol, t, 256).counts;
    assert_eq!(h.state().histogram.counts, hist(1));
    assert_ne!(hist(1), hist(0));
    h.get_by_label("Contour spectrum").click();
    step_until(&mut h, |a| a.spectrum.as_ref().is_some_and(|s| s.components.is_some()));
    let geometry =
        |t| volstudio::spectrum::compute(&vol, t, &StudioApp::spectrum_params(), &Default::default()).unwrap();
    let shown = h.state().spectrum.clone().expect("the spectrum of timestep 1");
    assert_eq!(shown.area, geometry(1).area);
    assert_ne!(geometry(1).area, geometry(0).area);
    h.get_by_label("Opacity editor").click();
    h.run();
    // Play steps through the timesteps (wrapping round) as frames arrive; Pause stops.
    h.get_by_label("Play").click();
    h.state_mut().play_fps = 60.0;
    let mut seen = std::collections::BTreeSet::new();
    for _ in 0..60 {
        h.run();
        seen.insert(h.state().timestep);
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert_eq!(seen.len(), 3, "played every timestep: {seen:?}");
    h.get_by_label("Pause").click();
    h.run();
    let t = h.state().timestep;
    for _ in 0..5 {
        h.run();
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert_eq!(h.state().timestep, t, "paused");
}

#[test]
fn opening_a_volume_runs_in_the_background_and_can_be_cancelled() {
    let mut app = StudioApp::with_defaults(RenderMode::Off);
    app.async_loading = true;
    // (Steps, not runs: the spinner repaints while a volume opens.)
    let mut h = Harness::builder()
        .with_size([1280.0, 800.0])
        .build_ui_state(|ui, app: &mut StudioApp| app.ui_contents(ui), app);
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

/// Steps frames (a spinner keeps repainting, so `run` would not settle) until `done`, for at most 4 s.
fn step_until(h: &mut Harness<'static, StudioApp>, done: impl Fn(&StudioApp) -> bool) {
    for _ in 0..400 {
        h.step();
        if done(h.state()) {
            return;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

#[test]
fn gradient_opacity_modulation_is_switched_and_shaped_in_the_window() {
    use volstudio::transfer::OpacityPoint;
    let mut h = harness(RenderMode::Synchronous);
    h.run();
    h.get_by_label("Gradient-opacity modulation").click();
    h.run();
    // The default preset suppresses boundaries; switched off, then on again (γ = 1).
    assert_eq!(
        h.state()
            .preset
            .params
            .transfer
            .one_d
            .gradient_opacity
            .as_ref()
            .map(|g| g.len()),
        Some(3),
        "on in the default"
    );
    h.get_by_label("modulate opacity by |grad f|").click();
    h.run();
    assert!(h.state().preset.params.transfer.one_d.gradient_opacity.is_none(), "off");
    h.get_by_label("modulate opacity by |grad f|").click();
    h.run();
    assert_eq!(
        h.state().preset.params.transfer.one_d.gradient_opacity.as_deref(),
        Some(
            &[
                OpacityPoint {
                    value: 0.0,
                    opacity: 1.0
                },
                OpacityPoint {
                    value: 1.0,
                    opacity: 1.0
                }
            ][..]
        ),
        "on: γ = 1, the image as before"
    );
    h.get_by_label("suppress boundaries").click();
    h.run();
    h.run();
    let g = h.state().preset.params.transfer.one_d.gradient_opacity.clone().unwrap();
    assert_eq!(
        g.iter().map(|q| (q.value, q.opacity)).collect::<Vec<_>>(),
        vec![(0.0, 1.0), (10.0 / 255.0, 1.0), (31.0 / 255.0, 0.0)]
    );
    // The view renders it (as the reference does), and each step is one undo.
    let shown = h.state().last_image.clone().unwrap();
    let want = volstudio::render::cpu::render(
        &h.state().volume,
        0,
        &h.state().preset.params,
        shown.width,
        shown.height,
    );
    assert_eq!(shown.pixels, want.pixels);
    h.get_by_label("add point").click();
    h.run();
    assert_eq!(
        h.state()
            .preset
            .params
            .transfer
            .one_d
            .gradient_opacity
            .as_ref()
            .unwrap()
            .len(),
        4
    );
    h.get_by_label("Undo").click();
    h.run();
    assert_eq!(
        h.state()
            .preset
            .params
            .transfer
            .one_d
            .gradient_opacity
            .as_ref()
            .unwrap()
            .len(),
        3,
        "undo removes the point"
    );
    h.get_by_label("modulate opacity by |grad f|").click();
    h.run();
    assert!(
        h.state().preset.params.transfer.one_d.gradient_opacity.is_none(),
        "off again"
    );
}

/// While the camera moves the window waits for the preview of the view it just asked for: an
/// older preview arriving first does not end the wait (painting on it, the window would paint
/// while the newest renders), the wait is bounded, and what has arrived is shown either way.
#[test]
fn the_window_waits_for_the_newest_preview_not_the_one_before_it() {
    use std::sync::mpsc;
    use std::time::{Duration, Instant};
    use volstudio::ui::newest_until;
    let (tx, rx) = mpsc::channel::<u32>();
    let sender = std::thread::spawn(move || {
        tx.send(1).unwrap();
        std::thread::sleep(Duration::from_millis(60));
        tx.send(2).unwrap();
        std::thread::sleep(Duration::from_millis(400));
        tx.send(3).unwrap();
    });
    let t = Instant::now();
    assert_eq!(
        newest_until(&rx, |&g| g >= 2, Duration::from_secs(5)),
        Some(2),
        "the older one does not end the wait"
    );
    assert!(
        t.elapsed() >= Duration::from_millis(50),
        "returned after {:?}, before the wanted one was sent",
        t.elapsed()
    );
    let t = Instant::now();
    assert_eq!(
        newest_until(&rx, |&g| g >= 3, Duration::from_millis(30)),
        None,
        "nothing came within the bound"
    );
    assert!(
        t.elapsed() < Duration::from_millis(300),
        "the bound holds: {:?}",
        t.elapsed()
    );
    assert_eq!(
        newest_until(&rx, |&g| g >= 3, Duration::ZERO),
        None,
        "no wait: only what is waiting"
    );
    sender.join().unwrap();
    assert_eq!(newest_until(&rx, |&g| g >= 3, Duration::ZERO), Some(3));
}

/// A preview that finishes after the camera has stopped is not shown when the full frame is
/// already asked for (the window would repaint for a view it is leaving, on the cores the full
/// frame needs); one followed by another preview is shown meanwhile. The worker renders the
/// newest request, so the older ones waiting are dropped either way.
#[test]
fn a_preview_overtaken_by_the_full_frame_is_dropped_and_one_overtaken_by_a_preview_is_shown() {
    use std::sync::mpsc;
    use volstudio::ui::{after_preview, Next};
    // (generation, is a preview)
    let (tx, rx) = mpsc::channel::<(u32, bool)>();
    let is_preview = |q: &(u32, bool)| q.1;
    assert_eq!(after_preview(&rx, is_preview), Next::Nothing);
    tx.send((2, true)).unwrap();
    tx.send((3, false)).unwrap();
    assert_eq!(
        after_preview(&rx, is_preview),
        Next::FullFrame((3, false)),
        "the camera stopped"
    );
    tx.send((4, false)).unwrap();
    tx.send((5, true)).unwrap();
    assert_eq!(
        after_preview(&rx, is_preview),
        Next::Preview((5, true)),
        "moving again: the newest is a preview"
    );
    assert_eq!(after_preview(&rx, is_preview), Next::Nothing, "nothing left waiting");
}

/// While the camera moves, the previews' step adapts to their measured time (as VTK's mappers
/// adjust their sample distance to meet an interactive rate): toward the step that meets
/// `PREVIEW_TARGET`, never finer than 1 voxel or the preset's step, never coarser than
/// `MAX_PREVIEW_STEP`, and not swung by one slow frame; a full frame raises it beforehand to what
/// its time suggests.
#[test]
fn the_preview_step_adapts_to_the_previews_time_within_its_bounds() {
    use volstudio::ui::{
        next_preview_step, preview_step_after_full_frame, preview_step_bounds, MAX_PREVIEW_STEP, PREVIEW_FRACTION,
        PREVIEW_TARGET,
    };
    assert_eq!(preview_step_bounds(0.5), (1.0, MAX_PREVIEW_STEP));
    assert_eq!(preview_step_bounds(2.0), (2.0, MAX_PREVIEW_STEP));
    assert_eq!(
        preview_step_bounds(6.0),
        (6.0, 6.0),
        "a preset coarser than the cap keeps its step"
    );
    assert_eq!(preview_step_bounds(f64::NAN), (1.0, MAX_PREVIEW_STEP));
    // A scene whose preview takes 10 ms plus 100 ms per voxel of step⁻¹ (110 ms at 1 voxel):
    // the target is met at 100 / (40 − 10) = 3.33 voxels.
    let cost = |step: f64| 0.01 + 0.1 / step;
    let (least, most) = preview_step_bounds(1.0);
    let mut step = least;
    let mut steps = vec![step];
    for _ in 0..12 {
        step = next_preview_step(step, cost(step), least, most);
        steps.push(step);
    }
    assert!(
        steps.windows(2).all(|w| w[1] >= w[0] - 1e-12),
        "it approaches from below without overshooting back: {steps:?}"
    );
    assert!(
        (cost(step) - PREVIEW_TARGET).abs() < 0.002,
        "after 12 previews {:.1} ms at {step:.2} voxels",
        cost(step) * 1e3
    );
    // A cheap scene stays at the finest step; one that cannot meet the target stops at the cap.
    assert_eq!(next_preview_step(1.0, 0.005, least, most), least);
    assert_eq!(next_preview_step(most, 1.0, least, most), most);
    // One frame four times too slow (the window painting meanwhile) doubles the step, not four times.
    assert!((next_preview_step(1.5, 4.0 * PREVIEW_TARGET, least, most) - 3.0).abs() < 1e-12);
    // Nothing measured (a zero or broken time): the finest step.
    assert_eq!(next_preview_step(3.0, f64::NAN, least, most), least);
    assert_eq!(next_preview_step(3.0, 0.0, least, most), least);
    // A full frame raises the step to where a preview, PREVIEW_FRACTION of it, meets the target.
    let full = 0.45;
    let seeded = preview_step_after_full_frame(1.0, 1.0, full, least, most);
    assert!(
        (seeded * PREVIEW_TARGET - full * PREVIEW_FRACTION).abs() < 1e-12,
        "{seeded}"
    );
    assert!(
        seeded > 2.0 && seeded < most,
        "0.45 s at 1 voxel: a first preview at {seeded:.2} voxels"
    );
    assert_eq!(
        preview_step_after_full_frame(3.5, 1.0, full, least, most),
        3.5,
        "never lowered"
    );
    assert_eq!(
        preview_step_after_full_frame(1.0, 1.0, 0.05, least, most),
        1.0,
        "a fast frame leaves it"
    );
    assert_eq!(preview_step_after_full_frame(1.0, 1.0, 30.0, least, most), most);
    assert_eq!(preview_step_after_full_frame(2.0, 1.0, f64::NAN, least, most), 2.0);
    assert_eq!(
        preview_step_after_full_frame(f64::NAN, 1.0, f64::NAN, least, most),
        least
    );
}
