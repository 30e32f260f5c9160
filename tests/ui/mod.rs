//! The studio driven like a user, with egui_kittest: switch an illustration technique on and move
//! its slider, add a transfer-function point by clicking the editor, undo and redo, save and load a
//! preset, and see a rendered viewport.

use eframe::egui;
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use volstudio::ui::{RenderMode, StudioApp};

use crate::support::studio::{harness, studio, WINDOW};

mod editing;
mod files;
mod story;
mod views;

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

/// The screen position of data value `v` at opacity `a` in the opacity editor as drawn last frame.
fn tf_pos(h: &Harness<'static, StudioApp>, v: f64, a: f64) -> egui::Pos2 {
    h.state()
        .tf_editor
        .plot
        .as_ref()
        .expect("the editor was drawn")
        .position_from_point(&egui_plot::PlotPoint::new(v, a))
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
