//! The studio (eframe/egui): the only module where the model, the renderers and egui meet.
//! UI widgets edit the [`Preset`] (model types only); a worker thread renders the latest preset —
//! on the GPU ray marcher where the preset runs on it, else on the CPU reference — at a reduced
//! size while the user drags, and at full size when idle.

//!
//! Files: this one holds the app's state, its edits and undo, and the window's layout; `launch`
//! opens the window; `worker` renders off the window's thread and `preview` decides the previews'
//! step; `accuracy` estimates the readout; `jobs` runs loading, the spectrum, screenshots and
//! dialogs; `viewport` draws the view; `top_bar`, `controls` and `spectrum_plot` are the panels, and the
//! editors and the preset browser have a file each.

mod accuracy;
pub mod animate;
pub mod browser;
mod controls;
mod design;
pub mod difference;
mod jobs;
mod launch;
mod menu;
pub mod peers;
mod preview;
mod spectrum_plot;
mod spectrum_time;
pub mod tf2d_editor;
pub mod tf_editor;
mod top_bar;
mod viewport;
mod worker;

pub use design::SuggestFrom;
pub use jobs::{Shot, MAX_SHOT_EDGE, PROGRESS_REPAINT};
pub use launch::run;
pub use preview::*;
pub use viewport::DisplayImage;
use worker::newest_until;
pub use worker::ViewRenderer;

use accuracy::AccuracyScene;
use eframe::egui;
use worker::{worker, Rendered, Request};

use crate::gpu::GpuOptions;
use crate::preset::Preset;
use crate::render::Image;
use crate::volume::Volume;
use std::sync::mpsc;
use std::sync::Arc;

/// The left panel's width and the bottom panel's height, in points, until the user moves them.
pub const LEFT_PANEL: f32 = 340.0;
pub const BOTTOM_PANEL: f32 = 330.0;

/// How long after an edit the session is written.
pub const AUTOSAVE_AFTER: std::time::Duration = std::time::Duration::from_secs(2);

/// How the viewport is rendered.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RenderMode {
    /// On a worker thread (the studio).
    Background,
    /// Inline at a small size (tests).
    Synchronous,
    /// Not at all (UI tests that do not look at the image).
    Off,
}

/// The studio's state.
pub struct StudioApp {
    pub volume: Arc<Volume>,
    pub volume_spec: String,
    pub preset: Preset,
    /// Where the preset was loaded from or last saved to.
    pub preset_path: String,
    pub volume_path: String,
    /// The options every GPU device of the studio is created with.
    pub gpu_options: GpuOptions,
    undo: Vec<Preset>,
    redo: Vec<Preset>,
    /// The preset as of the last frame, to notice edits.
    last: Preset,
    pub status: String,
    pub error: Option<String>,
    pub histogram: crate::volume::histogram::Histogram,
    mode: RenderMode,
    generation: u64,
    shown_generation: u64,
    texture: Option<egui::TextureHandle>,
    /// Where the window has a wgpu device: the image for [`crate::gpu::display::ImageDisplay`]
    /// (in egui-wgpu's callback resources), drawn instead of `texture`.
    display: Option<Arc<DisplayImage>>,
    /// Whether the window paints the viewport with [`crate::gpu::display::ImageDisplay`].
    display_on_window: bool,
    pub last_image: Option<Image>,
    tx: Option<mpsc::Sender<Request>>,
    rx: Option<mpsc::Receiver<Rendered>>,
    pub frame_seconds: f64,
    pub renderer_name: String,
    /// The renderer asked for.
    pub renderer: ViewRenderer,
    /// The accuracy readout: (generation it is for, PSNR in dB of the view's settings against
    /// their converged reference, at reduced resolution on the CPU).
    pub accuracy: Option<(u64, f64)>,
    accuracy_job: Option<(u64, mpsc::Receiver<f64>, Arc<std::sync::atomic::AtomicBool>)>,
    /// The accuracy estimate's prepared scene, kept between estimates: a new view or setting of
    /// the same timestep takes new parameters instead of preparing the volume again.
    accuracy_scene: AccuracyScene,
    /// The largest scene the accuracy estimate prepares, in bytes ([`ACCURACY_SCENE_LIMIT`]): it
    /// holds a second copy of the timestep's values and gradients beside the view's.
    pub accuracy_limit_bytes: u64,
    /// Why the view of this generation has no accuracy estimate, where it has none.
    accuracy_unavailable: Option<(u64, String)>,
    /// Edits while the pointer is held (a drag of the camera, a slider, a point) or the wheel
    /// zooms are one undo step.
    coalescing: bool,
    /// What is remembered between runs, and where (nowhere unless [`StudioApp::with_memory`]).
    pub memory: crate::session::Memory,
    memory_path: Option<std::path::PathBuf>,
    /// Whether the camera is moving (a drag, or the wheel within [`WHEEL_SETTLE`]): the view
    /// renders previews meanwhile.
    interacting: bool,
    /// When (egui's input time) the wheel last zoomed the view.
    last_wheel: Option<f64>,
    /// The previews' step in voxels, adapted to their measured time ([`next_preview_step`]).
    preview_step: f64,
    viewport_size: (usize, usize),
    /// What the bottom panel shows.
    pub bottom: BottomTab,
    /// The geometric spectrum (A, V, G) being computed.
    pub spectrum_job: Option<crate::spectrum::job::SpectrumJob>,
    /// Then the component counts of the spectrum shown.
    pub components_job: Option<crate::spectrum::job::SpectrumJob>,
    /// The user cancelled counting components of this volume (not restarted until the volume changes).
    pub components_cancelled: bool,
    /// Why the component count was not started: it would be over the memory budget (the user
    /// may still ask for it).
    pub components_over_budget: Option<String>,
    pub spectrum: Option<Arc<crate::spectrum::Spectrum>>,
    pub spectrum_cache: crate::spectrum::job::SpectrumCache,
    /// Which curves the spectrum plot shows: area, volume below, gradient integral, components.
    pub spectrum_curves: [bool; 4],
    /// Where the spectrum's opacity lane was drawn last frame (screen ↔ isovalue).
    pub spectrum_transform: Option<egui_plot::PlotTransform>,
    /// Where the spectrum's lanes were drawn last frame, all together.
    pub spectrum_lanes: Option<egui::Rect>,
    /// The spectrum over time of a 4D volume (`spectrum_time`): the heat map's settings, its
    /// job, the spectra of every timestep and where the map was drawn.
    pub heat: spectrum_time::HeatView,
    /// The transfer-function editor's selection and drag.
    pub tf_editor: tf_editor::TfEditor,
    /// The 2D editor's selection, drag and histogram.
    pub tf2d_editor: tf2d_editor::Tf2dEditor,
    /// The preset browser window.
    pub browser: browser::Browser,
    /// The timestep shown of a time-varying volume.
    pub timestep: usize,
    /// Playing the timesteps, at `play_fps` a second at most (each waits for its frame).
    pub playing: bool,
    pub play_fps: f64,
    last_step: std::time::Instant,
    /// The generation of the frame on screen.
    displayed_generation: u64,
    /// The difference view's settings (a studio setting, not part of the preset).
    pub difference: difference::Difference,
    /// Open volumes on a worker thread (the studio; tests may choose).
    pub async_loading: bool,
    /// The DICOM series of the open folder, where it holds several (largest first).
    pub dicom_series: Vec<crate::volume::io::dicom::SeriesInfo>,
    /// The series chosen from the Series menu; `None`: the largest.
    pub dicom_series_chosen: Option<String>,
    /// A volume being opened: its spec, since when, and the reader's result.
    #[allow(clippy::type_complexity)]
    load_job: Option<(String, std::time::Instant, mpsc::Receiver<Result<jobs::Opened, String>>)>,
    /// The difference settings as of the last frame, to notice changes.
    last_difference: (bool, f64, Option<Preset>),
    /// "Paste preset" asked the window for the clipboard; the next paste is a preset.
    awaiting_paste: bool,
    /// The screenshot export's settings.
    pub shot: Shot,
    /// The animation export's settings, and the export running in the background.
    pub anim: animate::AnimSettings,
    pub anim_job: Option<animate::AnimJob>,
    /// The crop box's draggable faces over the view (the crop panel's switch).
    pub crop_handles: bool,
    /// A screenshot being rendered and written in the background: (path, its result).
    shot_job: Option<(String, mpsc::Receiver<Result<String, String>>)>,
    /// A native file dialog open on its own thread (so the window keeps drawing): what it is
    /// for, and the path chosen (`None`: cancelled, or no dialog on this desktop).
    dialog: Option<(Dialog, mpsc::Receiver<Option<std::path::PathBuf>>)>,
    /// "Suggest from the contour spectrum" waits for the spectrum.
    suggest_pending: bool,
    /// The Help menu's windows.
    pub help: menu::HelpWindows,
    /// The quality settings of the preset as it was put in place: the quality-level menu names
    /// them "as the preset" until a knob moves.
    preset_quality: (crate::render::params::Quality, crate::render::params::Classification),
    /// When the last edit not yet written to the session was made (autosave).
    unsaved_since: Option<std::time::Instant>,
    /// How long after an edit the session is written (a few seconds; tests shorten it).
    pub autosave_after: std::time::Duration,
}

/// The bottom panel's tabs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BottomTab {
    /// The 1D opacity editor with the colour strip.
    Opacity,
    /// The 2D editor of widgets over value × |∇f|.
    TwoD,
    Spectrum,
}

/// What a native file dialog was opened for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Dialog {
    OpenVolume,
    OpenFolder,
    LoadPreset,
    SavePresetAs,
    /// Export the preset in a peer's format.
    Export(peers::ExportFormat),
}

impl StudioApp {
    /// The studio on a volume and a preset, with the GPU's default options.
    pub fn new(volume: Volume, volume_spec: &str, preset: Preset, preset_path: &str, mode: RenderMode) -> StudioApp {
        StudioApp::with_gpu_options(volume, volume_spec, preset, preset_path, mode, GpuOptions::default())
    }

    /// As [`StudioApp::new`], with the options every GPU device of the studio is created with.
    pub fn with_gpu_options(
        volume: Volume,
        volume_spec: &str,
        preset: Preset,
        preset_path: &str,
        mode: RenderMode,
        gpu_options: GpuOptions,
    ) -> StudioApp {
        let volume = volume.reoriented_to_ras();
        let histogram = crate::volume::histogram::histogram_1d(&volume, 0, 256);
        let (tx, rx) = if mode == RenderMode::Background {
            let (tx, rx_req) = mpsc::channel::<Request>();
            let (tx_out, rx) = mpsc::channel::<Rendered>();
            std::thread::Builder::new()
                .name("volstudio-render".into())
                .spawn(move || worker(rx_req, tx_out, gpu_options))
                .ok();
            (Some(tx), Some(rx))
        } else {
            (None, None)
        };
        let quality = (preset.params.quality.clone(), preset.params.optics.classification);
        StudioApp {
            volume: Arc::new(volume),
            volume_spec: volume_spec.to_string(),
            last: preset.clone(),
            preset,
            preset_path: preset_path.to_string(),
            volume_path: volume_spec.to_string(),
            undo: Vec::new(),
            redo: Vec::new(),
            status: String::new(),
            error: None,
            histogram,
            mode,
            generation: 1,
            shown_generation: 0,
            texture: None,
            display: None,
            display_on_window: false,
            last_image: None,
            tx,
            rx,
            frame_seconds: 0.0,
            renderer_name: String::new(),
            renderer: ViewRenderer::default(),
            accuracy: None,
            accuracy_job: None,
            accuracy_scene: AccuracyScene::default(),
            accuracy_limit_bytes: accuracy::ACCURACY_SCENE_LIMIT,
            accuracy_unavailable: None,
            coalescing: false,
            memory: crate::session::Memory::default(),
            gpu_options,
            memory_path: None,
            interacting: false,
            last_wheel: None,
            preview_step: 1.0,
            viewport_size: (256, 256),
            bottom: BottomTab::Opacity,
            spectrum_job: None,
            components_job: None,
            components_cancelled: false,
            components_over_budget: None,
            spectrum: None,
            spectrum_cache: Default::default(),
            spectrum_curves: [true, true, true, true],
            spectrum_transform: None,
            spectrum_lanes: None,
            heat: Default::default(),
            tf_editor: Default::default(),
            tf2d_editor: Default::default(),
            browser: browser::Browser::with_dirs(None),
            difference: Default::default(),
            async_loading: mode == RenderMode::Background,
            load_job: None,
            dicom_series: Vec::new(),
            dicom_series_chosen: None,
            timestep: 0,
            playing: false,
            play_fps: 5.0,
            last_step: std::time::Instant::now(),
            displayed_generation: 0,
            last_difference: (false, 0.0, None),
            awaiting_paste: false,
            shot: Shot::default(),
            shot_job: None,
            anim: Default::default(),
            anim_job: None,
            crop_handles: false,
            dialog: None,
            suggest_pending: false,
            help: Default::default(),
            preset_quality: quality,
            unsaved_since: None,
            autosave_after: AUTOSAVE_AFTER,
        }
    }

    /// The studio on the built-in default volume and preset.
    pub fn with_defaults(mode: RenderMode) -> StudioApp {
        let v = crate::volume::synth::from_spec("shepp-logan:128").expect("built-in phantom");
        StudioApp::new(
            v,
            "synth:shepp-logan:128",
            crate::preset::studio_default(),
            "presets/default.json",
            mode,
        )
    }

    pub fn undo(&mut self) {
        if let Some(p) = self.undo.pop() {
            self.redo.push(std::mem::replace(&mut self.preset, p));
            self.last = self.preset.clone();
            self.generation += 1;
        }
    }

    pub fn redo(&mut self) {
        if let Some(p) = self.redo.pop() {
            self.undo.push(std::mem::replace(&mut self.preset, p));
            self.last = self.preset.clone();
            self.generation += 1;
        }
    }

    pub fn can_undo(&self) -> bool {
        !self.undo.is_empty()
    }

    pub fn can_redo(&self) -> bool {
        !self.redo.is_empty()
    }

    /// Puts a whole new preset in place as one undoable edit (a load or a drop).
    fn replace_preset(&mut self, p: Preset) {
        self.preset_quality = (p.params.quality.clone(), p.params.optics.classification);
        self.undo.push(std::mem::replace(&mut self.preset, p));
        self.redo.clear();
        self.last = self.preset.clone();
        self.generation += 1;
    }

    /// Loads a preset file; on error the current preset stays and the error is shown.
    pub fn load_preset(&mut self, path: &str) {
        match Preset::load(std::path::Path::new(path)) {
            Ok(l) => {
                self.replace_preset(l.preset);
                self.preset_path = path.to_string();
                self.error = None;
                self.status = if l.warnings.is_empty() {
                    format!("loaded {path}")
                } else {
                    format!("loaded {path}; unknown fields ignored: {}", l.warnings.join(", "))
                };
                self.remember_preset(path);
                self.follow_loaded();
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// After a preset is put in place: its functions follow the current volume, a second undo
    /// step (so that Undo first reverts the rescale, then the load); the status line keeps what
    /// was loaded and adds what moved.
    fn follow_loaded(&mut self) {
        let loaded = std::mem::take(&mut self.status);
        self.follow_volume();
        self.status = if self.status.is_empty() {
            loaded
        } else {
            format!("{loaded}; {}", self.status)
        };
    }

    /// Saves the preset atomically.
    pub fn save_preset(&mut self, path: &str) {
        match self
            .preset
            .validate()
            .map_err(|e| e.to_string())
            .and_then(|_| self.preset.save(std::path::Path::new(path)).map_err(|e| e.to_string()))
        {
            Ok(()) => {
                self.preset_path = path.to_string();
                self.status = format!("saved {path}");
                self.error = None;
                self.remember_preset(path);
            }
            Err(e) => self.error = Some(format!("{path}: {e}")),
        }
    }

    /// Asks the window for the clipboard's text; it arrives as a paste and is taken as a preset.
    pub fn request_paste(&mut self, ctx: &egui::Context) {
        self.awaiting_paste = true;
        ctx.send_viewport_cmd(egui::ViewportCommand::RequestPaste);
    }

    /// The preset as JSON, for the clipboard.
    pub fn preset_json(&self) -> String {
        self.preset.to_json()
    }

    /// Puts a preset pasted as JSON in place (one undoable edit); a bad one is refused with the
    /// field named and the current preset kept.
    pub fn paste_preset(&mut self, text: &str) {
        match Preset::from_json(text, "clipboard") {
            Ok(l) => {
                let name = l.preset.name.clone();
                self.replace_preset(l.preset);
                self.error = None;
                self.status = format!("pasted preset “{name}”");
                self.follow_loaded();
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// Notices edits made by the widgets this frame: validates, records undo, asks for a render.
    /// Edits made while the pointer is held down or the camera moves (`held`) join one undo step.
    fn after_edits(&mut self, held: bool) {
        if !held {
            self.coalescing = false;
        }
        // A knob moved away from the named level: the level no longer describes the preset.
        if let Some(l) = self.preset.params.quality.level {
            if !l.matches(&self.preset.params) {
                self.preset.params.quality.level = None;
            }
        }
        if self.preset != self.last {
            match self.preset.validate() {
                Ok(()) => {
                    let before = std::mem::replace(&mut self.last, self.preset.clone());
                    if !self.coalescing {
                        self.undo.push(before);
                        self.redo.clear();
                        self.coalescing = held;
                    }
                    self.generation += 1;
                    self.error = None;
                    self.unsaved_since.get_or_insert_with(std::time::Instant::now);
                }
                Err(e) => {
                    self.error = Some(format!("{e} (edit kept back)"));
                    self.preset = self.last.clone();
                }
            }
        }
    }

    /// The whole window's contents.
    pub fn ui_contents(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        self.shortcuts(&ctx);
        // A paste outside a text field (or after "Paste preset") is a preset.
        let pasted: Vec<String> = ctx.input(|i| {
            i.events
                .iter()
                .filter_map(|e| {
                    if let egui::Event::Paste(t) = e {
                        Some(t.clone())
                    } else {
                        None
                    }
                })
                .collect()
        });
        let typing = ctx.memory(|m| m.focused().is_some());
        for text in pasted {
            if self.awaiting_paste || !typing {
                self.awaiting_paste = false;
                self.paste_preset(&text);
            }
        }
        self.poll_screenshot();
        self.animation_progress_ui(&ctx);
        self.poll_dialog();
        self.poll_loading(&ctx);
        self.poll_suggestion();
        if self.dialog.is_some() {
            ctx.request_repaint_after(PROGRESS_REPAINT);
        }
        let dropped: Vec<std::path::PathBuf> =
            ctx.input(|i| i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).collect());
        for path in dropped {
            self.drop_path(&path);
        }
        top_bar::top_bar_ui(self, ui);
        // The panels' sizes as the user left them (the session keeps them), else the defaults:
        // at 1280×800 the bottom panel leaves the opacity plot and the spectrum over 200 points.
        let [left_w, bottom_h] = self.memory.panels.unwrap_or([LEFT_PANEL, BOTTOM_PANEL]);
        let left = egui::Panel::left("controls")
            .frame(unfilled(egui::Frame::side_top_panel(&ctx.global_style())))
            .resizable(true)
            .default_size(left_w)
            .size_range(200.0..=900.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| controls::controls_ui(self, ui));
            });
        let bottom = egui::Panel::bottom("transfer")
            .frame(unfilled(egui::Frame::side_top_panel(&ctx.global_style())))
            .resizable(true)
            .default_size(bottom_h)
            .size_range(120.0..=900.0)
            .show(ui, |ui| {
                // The panel keeps the size it was given whatever a tab draws (a resizable panel
                // otherwise shrinks to its contents: a progress bar would collapse it).
                ui.set_min_height(ui.available_height());
                ui.horizontal(|ui| {
                    ui.selectable_value(&mut self.bottom, BottomTab::Opacity, "Opacity editor");
                    ui.selectable_value(&mut self.bottom, BottomTab::TwoD, "2D editor (value × gradient)");
                    ui.selectable_value(&mut self.bottom, BottomTab::Spectrum, "Contour spectrum");
                    ui.separator();
                    self.design_row_ui(ui);
                });
                match self.bottom {
                    BottomTab::Opacity => {
                        self.tf_editor
                            .ui(ui, &mut self.preset.params.transfer.one_d, &self.histogram);
                    }
                    BottomTab::TwoD => {
                        let over = tf2d_editor::Over {
                            volume: &self.volume,
                            timestep: self.timestep,
                            range: (self.histogram.lo, self.histogram.hi),
                            gradient: self.preset.params.quality.gradient,
                        };
                        self.tf2d_editor.ui(ui, &mut self.preset.params.transfer, &over);
                    }
                    BottomTab::Spectrum => self.spectrum_tab_ui(ui),
                }
            });
        let sizes = [left.response.rect.width(), bottom.response.rect.height()];
        // Recorded once the pointer lets go of a border (not at every point of the drag).
        let moved = self.memory.panels.is_some() || sizes != [LEFT_PANEL, BOTTOM_PANEL];
        if moved && self.memory.panels != Some(sizes) && !ctx.input(|i| i.pointer.any_down()) {
            self.memory.panels = Some(sizes);
            self.unsaved_since.get_or_insert_with(std::time::Instant::now);
        }
        egui::CentralPanel::default()
            .frame(unfilled(egui::Frame::central_panel(&ctx.global_style())))
            .show(ui, |ui| self.viewport_ui(ui));
        browser::browser_ui(self, &ctx);
        menu::help_ui(self, &ctx);
        // A drag, or a zoom until the wheel settles, is one undo step.
        let held = ctx.input(|i| i.pointer.any_down()) || self.interacting;
        self.after_edits(held);
        let d = &self.difference;
        let now = (d.on, d.gain, d.on.then(|| d.b_of(&self.preset)));
        if now != self.last_difference {
            self.last_difference = now;
            self.generation += 1;
        }
        self.autosave(held, &ctx);
        // Before `pump`, which may wait for a preview: a stale estimate must not run meanwhile.
        self.cancel_stale_accuracy();
        self.pump(&ctx);
        self.pump_accuracy(&ctx);
    }

    /// Whether the quality settings are the preset's as it was put in place (no knob moved).
    pub fn quality_as_loaded(&self) -> bool {
        let p = &self.preset.params;
        self.preset_quality.0 == p.quality && self.preset_quality.1 == p.optics.classification
    }

    /// The measured quality level whose knobs the preset's are, if any.
    pub fn quality_level(&self) -> Option<crate::render::params::QualityLevel> {
        crate::render::params::QualityLevel::ALL
            .into_iter()
            .find(|l| l.matches(&self.preset.params))
    }

    /// The quality level's name as the left panel shows it: a level where the knobs are one's,
    /// the preset's own settings until a knob moves, else "custom".
    pub fn quality_name(&self) -> String {
        match self.quality_level() {
            Some(l) => l.name().to_string(),
            None if self.quality_as_loaded() => "the preset's".into(),
            None => "custom".into(),
        }
    }

    /// Whether the camera is moving (the view shows previews).
    pub fn interacting(&self) -> bool {
        self.interacting
    }

    /// Remembers the session in `path` (recent files now, the last volume and preset on exit).
    pub fn with_memory(mut self, path: std::path::PathBuf, m: crate::session::Memory) -> StudioApp {
        self.memory = m;
        self.browser.user_dir = browser::Browser::with_dirs(Some(&path)).user_dir;
        self.memory_path = Some(path);
        self
    }

    /// Writes what is remembered: the current volume and preset, the window, the recent files.
    pub fn persist(&mut self) {
        let Some(path) = self.memory_path.clone() else { return };
        self.memory.volume = Some(self.volume_spec.clone());
        self.memory.preset = serde_json::from_str(&self.preset.to_json()).ok();
        if let Err(e) = self.memory.save(&path) {
            self.status = format!("{}: not saved ({e})", path.display());
        }
    }

    /// Writes the session [`StudioApp::autosave_after`] after the last edit (not while the
    /// pointer is held), so that a crash or a `kill -9` loses at most those seconds: the
    /// volume, the preset with its camera, the panels. Atomic, like every save.
    fn autosave(&mut self, held: bool, ctx: &egui::Context) {
        if let Some(t) = self.unsaved_since {
            if !held && t.elapsed() >= self.autosave_after {
                self.unsaved_since = None;
                self.persist();
            } else {
                // egui draws only on input: a frame must come when the save is due.
                ctx.request_repaint_after(self.autosave_after.saturating_sub(t.elapsed()));
            }
        }
    }

    fn remember_volume(&mut self, spec: &str) {
        crate::session::Memory::remember(&mut self.memory.recent_volumes, spec);
        self.persist();
    }

    fn remember_preset(&mut self, path: &str) {
        crate::session::Memory::remember(&mut self.memory.recent_presets, path);
        self.persist();
    }

    /// Renders the view again (a setting outside the preset changed).
    pub fn request_render(&mut self) {
        self.generation += 1;
    }
}

impl eframe::App for StudioApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        if let Some(r) = ui.ctx().input(|i| i.viewport().inner_rect) {
            self.memory.window = Some([r.width(), r.height()]);
        }
        self.ui_contents(ui);
    }

    /// The panel colour: the panels are unfilled ([`unfilled`]), so the clear is their background.
    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        visuals.panel_fill.to_normalized_gamma_f32()
    }

    fn on_exit(&mut self) {
        self.persist();
    }
}

/// A panel frame without its fill: the window is cleared with the panel colour
/// ([`StudioApp::clear_color`]), and on a software GPU (lavapipe) a fill is not free: a fill of
/// the whole window costs as much CPU per repaint as the rest of the window's drawing.
pub fn unfilled(frame: egui::Frame) -> egui::Frame {
    frame.fill(egui::Color32::TRANSPARENT)
}
