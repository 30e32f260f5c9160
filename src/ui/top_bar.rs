//! The top bar: the menu bar ([`super::menu`]), the volume and preset paths, the Series menu of
//! a DICOM folder, the preset browser's switch, undo and redo; the status line under it.

use super::StudioApp;
use eframe::egui;

/// The DICOM series of the open folder: the one shown is checked; another opens in its place.
fn series_menu(app: &mut StudioApp, ui: &mut egui::Ui) {
    let shown = app
        .dicom_series_chosen
        .clone()
        .unwrap_or_else(|| app.dicom_series[0].uid.clone());
    let mut pick = None;
    ui.menu_button(format!("Series ({})", app.dicom_series.len()), |ui| {
        for s in &app.dicom_series {
            let label = format!(
                "{}  {}  {}×{}, {} images  ({})",
                s.modality.as_deref().unwrap_or("–"),
                s.description.as_deref().unwrap_or("(no description)"),
                s.cols,
                s.rows,
                s.images,
                s.uid
            );
            if ui.selectable_label(s.uid == shown, label).clicked() {
                pick = Some(s.uid.clone());
                ui.close();
            }
        }
    })
    .response
    .on_hover_text("this folder holds several DICOM series; choose the one to open");
    if let Some(uid) = pick.filter(|u| *u != shown) {
        let spec = app.volume_spec.clone();
        app.open_volume_series(&spec, Some(uid));
    }
}

pub fn top_bar_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    egui::Panel::top("top")
        .frame(super::unfilled(egui::Frame::side_top_panel(&ui.ctx().global_style())))
        .show(ui, |ui| {
            // Wraps onto a second row where the window is narrow, rather than cutting buttons off.
            ui.horizontal_wrapped(|ui| {
                super::menu::menu_bar_ui(app, ui);
                ui.separator();
                let l = ui.label("Volume");
                let field = ui
                    .add(
                        egui::TextEdit::singleline(&mut app.volume_path)
                            .desired_width(250.0)
                            .hint_text("file, folder or synth:NAME[:N]"),
                    )
                    .labelled_by(l.id)
                    .on_hover_text(
                        "type a path and press Enter or Open volume; File ▸ Open volume… (Ctrl+O) for the file dialog",
                    );
                let entered = field.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
                if ui
                    .button("Open volume")
                    .on_hover_text("the path in the field")
                    .clicked()
                    || entered
                {
                    let p = app.volume_path.clone();
                    app.open_volume(&p);
                }
                if !app.dicom_series.is_empty() {
                    series_menu(app, ui);
                }
                ui.separator();
                let l = ui.label("Preset");
                ui.add(egui::TextEdit::singleline(&mut app.preset_path).desired_width(150.0))
                    .labelled_by(l.id);
                if ui
                    .button("Load preset")
                    .on_hover_text("the preset file in the field")
                    .clicked()
                {
                    let p = app.preset_path.clone();
                    app.load_preset(&p);
                }
                if ui
                    .button("Save preset")
                    .on_hover_text("to the path in the field, atomically (Ctrl+S)")
                    .clicked()
                {
                    let p = app.preset_path.clone();
                    app.save_preset(&p);
                }
                if ui
                    .selectable_label(app.browser.open, "Preset browser")
                    .on_hover_text("every shipped preset and yours, with thumbnails on the current volume")
                    .clicked()
                {
                    app.toggle_browser();
                }
                ui.separator();
                if ui
                    .add_enabled(app.can_undo(), egui::Button::new("Undo"))
                    .on_hover_text("Ctrl+Z")
                    .clicked()
                {
                    app.undo();
                }
                if ui
                    .add_enabled(app.can_redo(), egui::Button::new("Redo"))
                    .on_hover_text("Ctrl+Shift+Z or Ctrl+Y")
                    .clicked()
                {
                    app.redo();
                }
            });
            if let Some(spec) = app.loading().map(str::to_string) {
                ui.horizontal(|ui| {
                    ui.spinner();
                    ui.label(format!("opening {spec}… {:.1} s", app.loading_seconds()));
                    if ui.button("Cancel opening").clicked() {
                        app.cancel_loading();
                    }
                });
            }
            if let Some(e) = &app.error {
                ui.colored_label(egui::Color32::from_rgb(220, 60, 60), e);
            } else if !app.status.is_empty() && app.loading().is_none() {
                ui.label(&app.status);
            }
        });
}

/// The screenshot export: file, size (the viewport's, a preset one or any), transparency.
pub(super) fn screenshot_menu_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let (vw, vh) = app.viewport_pixels();
    ui.horizontal(|ui| {
        let l = ui.label("file");
        ui.add(egui::TextEdit::singleline(&mut app.shot.path).desired_width(180.0))
            .labelled_by(l.id);
    });
    ui.radio_value(&mut app.shot.viewport_size, true, format!("viewport size ({vw}×{vh})"));
    ui.radio_value(&mut app.shot.viewport_size, false, "this size:");
    ui.add_enabled_ui(!app.shot.viewport_size, |ui| {
        ui.horizontal(|ui| {
            for (w, h, name) in [(1920, 1080, "1080p"), (3840, 2160, "4K"), (7680, 4320, "8K")] {
                if ui
                    .selectable_label(app.shot.width == w && app.shot.height == h, name)
                    .clicked()
                {
                    (app.shot.width, app.shot.height) = (w, h);
                }
            }
        });
        ui.horizontal(|ui| {
            ui.add(
                egui::DragValue::new(&mut app.shot.width)
                    .range(1..=super::MAX_SHOT_EDGE)
                    .suffix(" px"),
            );
            ui.label("×");
            ui.add(
                egui::DragValue::new(&mut app.shot.height)
                    .range(1..=super::MAX_SHOT_EDGE)
                    .suffix(" px"),
            );
        });
    });
    ui.checkbox(&mut app.shot.transparent, "transparent background");
    if ui
        .button("Save screenshot")
        .on_hover_text("rendered off-screen at full quality; the preset and volume are embedded in the PNG")
        .clicked()
    {
        let (w, h) = if app.shot.viewport_size {
            (vw, vh)
        } else {
            (app.shot.width, app.shot.height)
        };
        let s = app.shot.clone();
        app.screenshot(&s.path, w, h, s.transparent);
        ui.close();
    }
}
