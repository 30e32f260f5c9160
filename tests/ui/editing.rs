//! Editing like a user: sliders, transfer-function points and curves, colour stops, the camera,
//! quality levels, lights, gradient-opacity modulation; each edit one undo step.

use super::*;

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
        .with_size(WINDOW)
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
    // Where the estimate's own scene would be over its limit, it renders the volume in bricks
    // within the limit instead of holding a second copy of a large volume: the same estimate.
    let one_scene = h.state().accuracy.expect("estimated").1;
    let voxels = h.state().volume.voxel_count() as u64;
    h.state_mut().accuracy_limit_bytes = 4 * voxels; // a quarter of the shaded scene's 16 a voxel
    h.state_mut().accuracy = None;
    h.run();
    let in_bricks = h.state().accuracy.expect("estimated in bricks").1;
    assert!(
        (in_bricks - one_scene).abs() < 1e-6,
        "{in_bricks} dB in bricks, {one_scene} dB in one scene"
    );
    // Where no split fits, there is none, and the readout says why.
    h.state_mut().accuracy_limit_bytes = voxels / 1000;
    h.state_mut().preset.params.quality.jitter ^= true;
    h.run();
    h.run();
    let text = h.state().accuracy_text();
    assert!(
        text.contains("not estimated") && text.contains("bricks fits a budget"),
        "{text}"
    );
}

#[test]
fn choosing_a_colormap_sets_the_colour_points_over_the_data_range() {
    let mut h = harness(RenderMode::Off);
    h.run();
    h.get_by_label("colormap…").click();
    h.run();
    h.get_by_label("viridis").click();
    h.run();
    let (lo, hi) = (h.state().histogram.lo, h.state().histogram.hi);
    let tf = &h.state().preset.params.transfer.one_d;
    assert_eq!(tf.color.len(), 256, "viridis's 256 published entries");
    assert!((tf.color[0].value - lo).abs() < 1e-9 && (tf.color[255].value - hi).abs() < 1e-9);
    h.key_press_modifiers(egui::Modifiers::COMMAND, egui::Key::Z);
    h.run();
    assert_ne!(h.state().preset.params.transfer.one_d.color.len(), 256, "undone");
    // The search field finds one of ParaView's 124 maps by name; it keeps its colour space.
    h.get_by_label("colormap…").click();
    h.run();
    h.get_by_role_and_label(egui::accesskit::Role::TextInput, "find")
        .type_text("cool to warm");
    h.run();
    h.get_by_label("Cool to Warm").click();
    h.run();
    let tf = &h.state().preset.params.transfer.one_d;
    assert_eq!(tf.color_space, volstudio::transfer::ColorSpace::VtkDiverging);
    assert_eq!(tf.color.len(), 3);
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
        Some(&[OpacityPoint::new(0.0, 1.0), OpacityPoint::new(1.0, 1.0)][..]),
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
