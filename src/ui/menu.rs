//! The menu bar (File, Edit, View, Help), the keyboard shortcuts people expect, and the Help
//! windows. Every entry calls the same method a button or a test does.

use super::{Dialog, StudioApp, SuggestFrom, ViewRenderer};
use crate::design::fit::FitTarget;
use crate::render::params::QualityLevel;
use eframe::egui;
use egui::{Key, KeyboardShortcut, Modifiers};

/// The shortcuts, for the menus' labels and the Help window.
pub const OPEN: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::O);
pub const SAVE: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::S);
pub const SAVE_AS: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND.plus(Modifiers::SHIFT), Key::S);
pub const QUIT: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::Q);
pub const UNDO: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::Z);
pub const REDO: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND.plus(Modifiers::SHIFT), Key::Z);
pub const REDO_Y: KeyboardShortcut = KeyboardShortcut::new(Modifiers::COMMAND, Key::Y);

/// The six standard views in the volume's anatomical frame (the studio shows every volume
/// reoriented to RAS: +x the patient's right, +y anterior, +z superior): name, azimuth and
/// elevation of the eye in degrees. Superior looks down with anterior at the top; inferior looks
/// up with anterior at the top and the patient's right on the screen's left, as radiologists read
/// an axial slice.
pub const STANDARD_VIEWS: [(&str, f64, f64); 6] = [
    ("Anterior", 90.0, 0.0),
    ("Posterior", -90.0, 0.0),
    ("Left", 180.0, 0.0),
    ("Right", 0.0, 0.0),
    ("Superior", -90.0, 90.0),
    ("Inferior", 90.0, -90.0),
];

/// What the Help menu has open.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct HelpWindows {
    pub shortcuts: bool,
    pub about: bool,
}

/// Every shortcut, for the Help window: keys, what they do.
const SHORTCUTS: [(&str, &str); 12] = [
    ("Ctrl+O", "open a volume (file dialog)"),
    ("Ctrl+S", "save the preset to its path"),
    ("Ctrl+Shift+S", "save the preset as… (file dialog)"),
    ("Ctrl+Q", "quit (the session is kept)"),
    ("Ctrl+Z", "undo"),
    ("Ctrl+Shift+Z, Ctrl+Y", "redo"),
    ("Ctrl+V", "paste a preset (outside a text field)"),
    ("Enter in the volume field", "open the path typed"),
    ("drag in the view", "orbit"),
    ("mouse wheel over the view", "zoom"),
    ("Delete / Backspace", "remove the selected point, stop or widget"),
    ("Shift+drag in the opacity editor", "draw the opacity curve"),
];

impl StudioApp {
    /// Takes this frame's shortcuts. Undo, redo and paste are left to a focused text field.
    pub(super) fn shortcuts(&mut self, ctx: &egui::Context) {
        let typing = ctx.memory(|m| m.focused().is_some());
        // The Shift variants first: a plain shortcut matches them too.
        let take = |sc: &KeyboardShortcut| ctx.input_mut(|i| i.consume_shortcut(sc));
        if take(&SAVE_AS) {
            self.open_dialog(Dialog::SavePresetAs);
        }
        if take(&SAVE) {
            let p = self.preset_path.clone();
            self.save_preset(&p);
        }
        if take(&OPEN) {
            self.open_dialog(Dialog::OpenVolume);
        }
        if take(&QUIT) {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
        if !typing {
            if take(&REDO) || take(&REDO_Y) {
                self.redo();
            } else if take(&UNDO) {
                self.undo();
            }
        }
    }

    /// Opens or closes the preset browser.
    pub fn toggle_browser(&mut self) {
        self.browser.open = !self.browser.open;
        if self.browser.open {
            self.browser.rescan();
        }
    }

    /// Puts the camera at a standard view ([`STANDARD_VIEWS`]), keeping its distance; one undo step.
    pub fn standard_view(&mut self, name: &str) {
        if let Some(&(n, az, el)) = STANDARD_VIEWS.iter().find(|v| v.0 == name) {
            let c = &mut self.preset.params.camera;
            c.azimuth_deg = az;
            c.elevation_deg = el;
            c.target = [0.0; 3];
            self.status = format!("{} view", n.to_lowercase());
        }
    }

    /// The default camera again; one undo step.
    pub fn reset_camera(&mut self) {
        self.preset.params.camera = crate::render::params::Camera::default();
        self.status = "camera reset".into();
    }
}

/// An entry with its shortcut shown at the right.
fn entry(ui: &mut egui::Ui, text: &str, sc: Option<&KeyboardShortcut>) -> bool {
    let mut b = egui::Button::new(text);
    if let Some(sc) = sc {
        b = b.shortcut_text(ui.ctx().format_shortcut(sc));
    }
    ui.add(b).clicked()
}

/// A submenu of recent entries (disabled while empty); the one clicked, if any.
fn recent_menu(ui: &mut egui::Ui, label: &str, entries: &[String]) -> Option<String> {
    let mut chosen = None;
    ui.add_enabled_ui(!entries.is_empty(), |ui| {
        ui.menu_button(label, |ui| {
            for e in entries {
                if ui.button(e).clicked() {
                    chosen = Some(e.clone());
                    ui.close();
                }
            }
        });
    });
    chosen
}

/// File, Edit, View and Help.
pub fn menu_bar_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    ui.menu_button("File", |ui| file_menu(app, ui));
    ui.menu_button("Edit", |ui| edit_menu(app, ui));
    ui.menu_button("View", |ui| view_menu(app, ui));
    ui.menu_button("Help", |ui| {
        if ui.button("Keyboard shortcuts").clicked() {
            app.help.shortcuts = true;
            ui.close();
        }
        if ui.button("About volstudio").clicked() {
            app.help.about = true;
            ui.close();
        }
    });
}

fn file_menu(app: &mut StudioApp, ui: &mut egui::Ui) {
    let free = !app.dialog_open();
    ui.add_enabled_ui(free, |ui| {
        if entry(ui, "Open volume…", Some(&OPEN)) {
            app.open_dialog(Dialog::OpenVolume);
            ui.close();
        }
        if entry(ui, "Open folder (DICOM series, slice stack)…", None) {
            app.open_dialog(Dialog::OpenFolder);
            ui.close();
        }
    });
    if let Some(v) = recent_menu(ui, "Open recent", &app.memory.recent_volumes.clone()) {
        app.volume_path = v.clone();
        app.open_volume(&v);
        ui.close();
    }
    ui.separator();
    ui.add_enabled_ui(free, |ui| {
        if entry(ui, "Load preset…", None) {
            app.open_dialog(Dialog::LoadPreset);
            ui.close();
        }
    });
    if let Some(p) = recent_menu(ui, "Recent presets", &app.memory.recent_presets.clone()) {
        app.preset_path = p.clone();
        app.load_preset(&p);
        ui.close();
    }
    if entry(ui, "Save preset", Some(&SAVE)) {
        let p = app.preset_path.clone();
        app.save_preset(&p);
        ui.close();
    }
    ui.add_enabled_ui(free, |ui| {
        if entry(ui, "Save preset as…", Some(&SAVE_AS)) {
            app.open_dialog(Dialog::SavePresetAs);
            ui.close();
        }
        if entry(
            ui,
            "Import preset (volstudio, 3D Slicer .xml/.vp, ParaView .json, screenshot PNG)…",
            None,
        ) {
            app.open_dialog(Dialog::LoadPreset);
            ui.close();
        }
        if entry(ui, "Export preset as JSON…", None) {
            app.open_dialog(Dialog::SavePresetAs);
            ui.close();
        }
        for (label, f) in [
            ("Export for 3D Slicer (.vp)…", super::peers::ExportFormat::SlicerVp),
            (
                "Export for 3D Slicer (presets.xml)…",
                super::peers::ExportFormat::SlicerXml,
            ),
            (
                "Export for ParaView and vtk.js (.json)…",
                super::peers::ExportFormat::ParaView,
            ),
        ] {
            if entry(ui, label, None) {
                app.open_dialog(Dialog::Export(f));
                ui.close();
            }
        }
    });
    ui.add_enabled_ui(!app.exporting(), |ui| {
        ui.menu_button("Screenshot…", |ui| super::top_bar::screenshot_menu_ui(app, ui));
    });
    ui.add_enabled_ui(app.anim_job.is_none(), |ui| {
        ui.menu_button("Animation…", |ui| super::animate::animation_menu_ui(app, ui));
    });
    ui.separator();
    if entry(ui, "Quit", Some(&QUIT)) {
        ui.ctx().send_viewport_cmd(egui::ViewportCommand::Close);
        ui.close();
    }
}

fn edit_menu(app: &mut StudioApp, ui: &mut egui::Ui) {
    ui.add_enabled_ui(app.can_undo(), |ui| {
        if entry(ui, "Undo", Some(&UNDO)) {
            app.undo();
            ui.close();
        }
    });
    ui.add_enabled_ui(app.can_redo(), |ui| {
        if entry(ui, "Redo", Some(&REDO)) {
            app.redo();
            ui.close();
        }
    });
    ui.separator();
    if ui.button("Copy preset as JSON").clicked() {
        ui.ctx().copy_text(app.preset_json());
        app.status = "preset copied to the clipboard as JSON".into();
        ui.close();
    }
    if ui
        .button("Paste preset")
        .on_hover_text("or Ctrl+V outside a text field")
        .clicked()
    {
        app.request_paste(ui.ctx());
        ui.close();
    }
    ui.separator();
    if ui.button("Fit transfer function to data range").clicked() {
        app.fit_transfer(FitTarget::Data);
        ui.close();
    }
    if ui.button("Fit transfer function to 1–99 %").clicked() {
        app.fit_transfer(FitTarget::Percentile);
        ui.close();
    }
    if ui.button("Suggest transfer function (Kindlmann & Durkin)").clicked() {
        app.suggest_transfer(SuggestFrom::Derivatives);
        ui.close();
    }
    if ui
        .button("Suggest transfer function from the contour spectrum")
        .clicked()
    {
        app.suggest_transfer(SuggestFrom::Spectrum);
        ui.close();
    }
}

fn view_menu(app: &mut StudioApp, ui: &mut egui::Ui) {
    ui.menu_button("Renderer", |ui| {
        for (r, name) in [
            (ViewRenderer::RayMarch, "GPU ray marcher"),
            (ViewRenderer::Slices, "GPU texture slicing"),
            (ViewRenderer::Cpu, "CPU reference"),
        ] {
            if ui.radio(app.renderer == r, name).clicked() {
                app.renderer = r;
                app.request_render();
                ui.close();
            }
        }
    });
    ui.menu_button("Quality level", |ui| {
        for l in QualityLevel::ALL {
            if ui.radio(l.matches(&app.preset.params), l.name()).clicked() {
                l.apply(&mut app.preset.params);
                ui.close();
            }
        }
    });
    ui.separator();
    if ui.button("Reset camera").clicked() {
        app.reset_camera();
        ui.close();
    }
    ui.menu_button("Standard view", |ui| {
        for (name, _, _) in STANDARD_VIEWS {
            if ui.button(name).clicked() {
                app.standard_view(name);
                ui.close();
            }
        }
    })
    .response
    .on_hover_text("from the volume's orientation: anterior, posterior, left, right, superior, inferior");
    ui.separator();
    let o = &mut app.memory.overlay;
    ui.checkbox(&mut o.bounding_box, "Bounding box");
    ui.checkbox(&mut o.axes, "Axes (R, A, S)");
    ui.separator();
    if ui.selectable_label(app.browser.open, "Preset browser").clicked() {
        app.toggle_browser();
        ui.close();
    }
}

/// The Help menu's windows.
pub fn help_ui(app: &mut StudioApp, ctx: &egui::Context) {
    let mut open = app.help.shortcuts;
    egui::Window::new("Keyboard shortcuts")
        .open(&mut open)
        .resizable(false)
        .show(ctx, |ui| {
            egui::Grid::new("shortcuts").striped(true).show(ui, |ui| {
                for (k, what) in SHORTCUTS {
                    ui.strong(k);
                    ui.label(what);
                    ui.end_row();
                }
            });
        });
    app.help.shortcuts = open;
    let mut open = app.help.about;
    egui::Window::new("About volstudio")
        .open(&mut open)
        .resizable(false)
        .show(ctx, |ui| {
            ui.heading(format!("volstudio {}", env!("CARGO_PKG_VERSION")));
            ui.label(env!("CARGO_PKG_DESCRIPTION"));
            ui.label("Licensed MIT or Apache-2.0. The README is the user's manual; docs/ holds what was measured.");
        });
    app.help.about = open;
}
