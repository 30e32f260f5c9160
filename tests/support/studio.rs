//! The studio in egui_kittest's harness, at the 1280×800 window the studio opens with.

use egui_kittest::Harness;
use volstudio::ui::{RenderMode, StudioApp};

/// The window's size in the tests (the studio's default window).
pub const WINDOW: [f32; 2] = [1280.0, 800.0];

/// A harness around `app`'s whole window.
pub fn studio(app: StudioApp) -> Harness<'static, StudioApp> {
    Harness::builder()
        .with_size(WINDOW)
        .build_ui_state(|ui, app: &mut StudioApp| app.ui_contents(ui), app)
}

/// A harness around the studio on its default volume and preset.
pub fn harness(mode: RenderMode) -> Harness<'static, StudioApp> {
    studio(StudioApp::with_defaults(mode))
}
