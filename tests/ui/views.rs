//! What the window shows: the rendered view, the contour spectrum, the 2D editor, the difference
//! view, a time-varying volume.

use super::*;

#[test]
fn the_viewport_shows_a_rendered_image() {
    let mut h = harness(RenderMode::Synchronous);
    h.run();
    let img = h.state().last_image.as_ref().expect("a rendered viewport");
    assert!(img.is_finite() && img.width > 0);
    assert!(h.state().renderer_name.contains("CPU"));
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
    let mut h = studio(app);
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
    let mut h = studio(app);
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
fn the_difference_view_shows_a_minus_b_for_a_second_setting_or_a_snapshot() {
    use volstudio::render::params::Classification;
    let v = volstudio::volume::synth::from_spec("tissue-bone:24").unwrap();
    // Without the default's gradient-opacity modulation, which hides the material boundaries
    // where the two interpolation orders differ.
    let mut preset = volstudio::preset::studio_default();
    preset.params.transfer.one_d.gradient_opacity = None;
    let mut h = studio(StudioApp::new(
        v,
        "synth:tissue-bone:24",
        preset,
        "p.json",
        RenderMode::Synchronous,
    ));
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
    let e = app.difference.stats.expect("a difference was rendered");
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
    let e = h.state().difference.stats.unwrap();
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
    let mut v = volstudio::volume::Volume::new("growing", [n; 3], 3, volstudio::volume::VoxelData::F32(data.into()));
    v.update_stats();
    let mut h = studio(StudioApp::new(
        v,
        "growing",
        volstudio::preset::studio_default(),
        "p.json",
        RenderMode::Synchronous,
    ));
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
fn the_spectrum_over_time_is_a_heat_map_whose_click_shows_that_timestep_and_places_a_feature() {
    // Four timesteps of a smooth ball whose radius grows from 3 to 6 voxels in a 16³ box.
    let n = 16usize;
    let mut data = Vec::new();
    for t in 0..4 {
        let r = 3.0 + t as f64;
        for i in 0..n * n * n {
            let (x, y, z) = ((i % n) as f64 - 7.5, (i / n % n) as f64 - 7.5, (i / n / n) as f64 - 7.5);
            data.push((r - (x * x + y * y + z * z).sqrt()).clamp(-1.0, 1.0) as f32 * 0.5 + 0.5);
        }
    }
    let mut v = volstudio::volume::Volume::new("growing", [n; 3], 4, volstudio::volume::VoxelData::F32(data.into()));
    v.update_stats();
    let mut h = studio(StudioApp::new(
        v,
        "growing",
        volstudio::preset::studio_default(),
        "p.json",
        RenderMode::Off,
    ));
    h.run();
    h.get_by_label("Contour spectrum").click();
    // The one timestep's spectrum runs in the background first; wait for it, as above.
    step_until(&mut h, |a| a.spectrum.as_ref().is_some_and(|s| s.components.is_some()));
    h.get_by_label("over time").click();
    step_until(&mut h, |a| a.heat.spectra.is_some());
    h.run();
    // The map's rows are every timestep's spectrum on one grid, as computed alone.
    let vol = h.state().volume.clone();
    let spectra = h.state().heat.spectra.clone().expect("computed");
    let alone =
        volstudio::spectrum::compute_timesteps(&vol, &StudioApp::spectrum_params(), &Default::default()).unwrap();
    assert_eq!(spectra.len(), 4);
    for t in 0..4 {
        assert_eq!(spectra[t].area, alone[t].area, "timestep {t}");
    }
    // The area at the ball's surface grows with time: the map gets brighter upward.
    let mid = spectra[0].isovalues.len() / 2;
    assert!((1..4).all(|t| spectra[t].area[mid] > spectra[t - 1].area[mid]));
    // A click on the cell of timestep 2 at a quarter of the isovalue range.
    let rect = h.state().heat.rect.expect("the map was drawn");
    let at = egui::pos2(
        rect.left() + 0.25 * rect.width(),
        rect.bottom() - 2.5 / 4.0 * rect.height(),
    );
    let before = h.state().preset.params.transfer.one_d.opacity.len();
    h.hover_at(at);
    h.run();
    h.drag_at(at);
    h.drop_at(at);
    h.run();
    assert_eq!(h.state().timestep, 2);
    let k = spectra[0].isovalues.len();
    let w = spectra[0].isovalues[k / 4];
    let tf = &h.state().preset.params.transfer.one_d;
    assert!(tf.opacity.len() > before, "a feature was placed");
    assert!(
        tf.eval(w).1 > 0.5,
        "opaque at the clicked isovalue {w}: {:?}",
        tf.opacity
    );
    assert!(h.state().can_undo(), "placing the feature is an edit");
    // β₀ is counted over time on demand, and a log scale shows it.
    h.get_by_label("β₀").click();
    h.get_by_label("log scale").click();
    step_until(&mut h, |a| {
        a.heat
            .spectra
            .as_ref()
            .is_some_and(|s| s.iter().all(|s| s.components.is_some()))
    });
    let s = h.state().heat.spectra.clone().unwrap();
    assert_eq!(s[3].components.as_ref().unwrap()[mid], 1, "one ball, one component");
}
