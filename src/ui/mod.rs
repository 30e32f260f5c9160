//! The studio (eframe/egui): the only module where the model, the renderers and egui meet.
//! UI widgets edit the [`Preset`] (model types only); a worker thread renders the latest preset —
//! on the GPU ray marcher where the preset runs on it, else on the CPU reference — at a reduced
//! size while the user drags, and at full size when idle.

use eframe::egui;
pub mod browser;
pub mod difference;
pub mod memory;
mod panels;
pub mod tf2d_editor;
pub mod tf_editor;

use crate::preset::Preset;
use crate::render::Image;
use crate::volume::Volume;
use std::sync::mpsc;
use std::sync::Arc;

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

struct Request {
    volume: Arc<Volume>,
    timestep: usize,
    generation: u64,
    preset: Preset,
    /// The difference view's B and gain.
    compare: Option<(Preset, f64)>,
    width: usize,
    height: usize,
    renderer: ViewRenderer,
    /// A preview while the camera or a slider moves (the halo field may stay that of the last
    /// view).
    preview: bool,
    /// Woken when an image is ready, so the window need not poll (on a software GPU, every
    /// repaint of the window takes the cores the renderer needs).
    repaint: egui::Context,
}

/// Which renderer draws the viewport (a studio setting, not part of the preset).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum ViewRenderer {
    /// The GPU ray marcher (the CPU reference where it lacks a feature, said in the status).
    #[default]
    RayMarch,
    /// The lecture's texture-slicing renderer.
    Slices,
    /// The CPU reference.
    Cpu,
}

struct Rendered {
    /// The request's generation (what the play loop waits for).
    generation: u64,
    image: Image,
    seconds: f64,
    renderer: String,
    /// For a difference view: A compared with B.
    difference: Option<crate::render::image::ImageError>,
    /// An image of the Monte Carlo samples so far; the frame goes on.
    partial: bool,
    /// A preview's step (voxels), which its time adapts ([`next_preview_step`]).
    preview_step: Option<f64>,
}

/// The studio's state.
pub struct StudioApp {
    pub volume: Arc<Volume>,
    pub volume_spec: String,
    pub preset: Preset,
    /// Where the preset was loaded from or last saved to.
    pub preset_path: String,
    pub volume_path: String,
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
    /// Edits while the pointer is held (a drag of the camera, a slider, a point) or the wheel
    /// zooms are one undo step.
    coalescing: bool,
    /// What is remembered between runs, and where (nowhere unless [`StudioApp::with_memory`]).
    pub memory: memory::Memory,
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
    pub spectrum: Option<Arc<crate::spectrum::Spectrum>>,
    pub spectrum_cache: crate::spectrum::job::SpectrumCache,
    /// Which curves the spectrum plot shows: area, volume below, gradient integral, components.
    pub spectrum_curves: [bool; 4],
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
    /// A volume being opened: its spec, since when, and the reader's result.
    #[allow(clippy::type_complexity)]
    load_job: Option<(
        String,
        std::time::Instant,
        mpsc::Receiver<Result<(Volume, crate::volume::histogram::Histogram), String>>,
    )>,
    /// The difference settings as of the last frame, to notice changes.
    last_difference: (bool, f64, Option<Preset>),
    /// "Paste preset" asked the window for the clipboard; the next paste is a preset.
    awaiting_paste: bool,
    /// The screenshot export's settings.
    pub shot: Shot,
    /// A screenshot being rendered and written in the background: (path, its result).
    shot_job: Option<(String, mpsc::Receiver<Result<String, String>>)>,
    /// A native file dialog open on its own thread (so the window keeps drawing): what it is
    /// for, and the path chosen (`None`: cancelled, or no dialog on this desktop).
    dialog: Option<(Dialog, mpsc::Receiver<Option<std::path::PathBuf>>)>,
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
}

/// Screenshot export settings (the Screenshot menu).
#[derive(Clone, Debug, PartialEq)]
pub struct Shot {
    pub path: String,
    /// The viewport's size instead of `width × height`.
    pub viewport_size: bool,
    pub width: usize,
    pub height: usize,
    pub transparent: bool,
}

impl Default for Shot {
    fn default() -> Self {
        Shot {
            path: "screenshot.png".into(),
            viewport_size: false,
            width: 1920,
            height: 1080,
            transparent: false,
        }
    }
}

/// How often the window redraws to show a background job's progress (loading, the spectrum, the
/// 2D histogram, thumbnails, an open file dialog). Not faster: on a software GPU (lavapipe) a
/// repaint of the 1280×800 window costs tens of milliseconds of the cores that the job, and the
/// view's renderer, need.
pub const PROGRESS_REPAINT: std::time::Duration = std::time::Duration::from_millis(250);

/// The longest the window waits for a preview in flight before it paints without it
/// ([`StudioApp::pump`]): a bound, so that a slow preview (a large volume, the CPU reference)
/// never stalls the window for more than this.
pub const PREVIEW_WAIT: std::time::Duration = std::time::Duration::from_millis(150);

/// What a preview should take (seconds): the studio's goal is 50 ms, less the window's upload
/// and paint.
pub const PREVIEW_TARGET: f64 = 0.04;

/// How long (seconds) after the wheel's last turn the zoom counts as ended: the view renders
/// previews while the wheel turns (egui spreads each notch over several frames) and refines
/// once, this long after it stops; the whole zoom is one undo step.
pub const WHEEL_SETTLE: f64 = 0.2;

/// The coarsest preview step (voxels): beyond it a preview misses thin features altogether.
pub const MAX_PREVIEW_STEP: f64 = 4.0;

/// The range of a preview's step for a preset's step: at least the Preview level's 1 voxel and
/// the preset's own, at most [`MAX_PREVIEW_STEP`] (or the preset's step, if coarser).
pub fn preview_step_bounds(preset_step: f64) -> (f64, f64) {
    let least = if preset_step.is_finite() {
        preset_step.max(1.0)
    } else {
        1.0
    };
    (least, MAX_PREVIEW_STEP.max(least))
}

/// The next preview's step from the last one's: its time scales about as 1/step (the samples a
/// ray takes), so the step that would have met [`PREVIEW_TARGET`] is step × seconds / target;
/// the next one goes half way there (in the logarithm), so that one slow frame (the window
/// painting meanwhile) does not swing it, within `least..=most`. The sample-distance adjustment
/// VTK's volume mappers make to meet an interactive frame rate, from measured frame times.
pub fn next_preview_step(step: f64, seconds: f64, least: f64, most: f64) -> f64 {
    let Some(ideal) = step_meeting_target(step, seconds) else {
        return least;
    };
    (step * ideal).sqrt().clamp(least, most)
}

/// The step at which a frame that took `seconds` at `step` voxels would take [`PREVIEW_TARGET`],
/// its time taken as proportional to 1/step; None for a broken step or time.
fn step_meeting_target(step: f64, seconds: f64) -> Option<f64> {
    (step.is_finite() && step > 0.0 && seconds.is_finite() && seconds > 0.0).then(|| step * seconds / PREVIEW_TARGET)
}

/// What a preview (a quarter of the width and height, no jitter) costs against the full frame at
/// the same step, its time taken as proportional to 1/step: under Xvfb at 256³, previews at
/// 1.9–3.1 voxels took 42–59 ms after a full frame of 0.48 s at 1 voxel, 0.23–0.27 of it (a
/// sixteenth of the rays, but far less coherent ones, and the frame's fixed costs stay).
pub const PREVIEW_FRACTION: f64 = 0.25;

/// The previews' step after a full frame (at `full_step` voxels, `seconds` long): raised to the
/// step at which a preview would meet [`PREVIEW_TARGET`] if it cost [`PREVIEW_FRACTION`] of that
/// frame, so that the first preview of a drag is not the slowest; never lowered (the previews' own
/// times, [`next_preview_step`], are the better measure, and lower it as they come), within
/// `least..=most`.
pub fn preview_step_after_full_frame(current: f64, full_step: f64, seconds: f64, least: f64, most: f64) -> f64 {
    let current = if current.is_finite() {
        current.clamp(least, most)
    } else {
        least
    };
    let Some(ideal) = step_meeting_target(full_step, seconds * PREVIEW_FRACTION) else {
        return current;
    };
    ideal.clamp(least, most).max(current)
}

/// The largest screenshot edge (16384: 1 GiB of f64 pixels at most, and every GPU's tiling works).
pub const MAX_SHOT_EDGE: usize = 16384;

impl StudioApp {
    /// The studio on a volume and a preset.
    pub fn new(volume: Volume, volume_spec: &str, preset: Preset, preset_path: &str, mode: RenderMode) -> StudioApp {
        let volume = volume.reoriented_to_ras();
        let histogram = crate::volume::histogram::histogram_1d(&volume, 0, 256);
        let (tx, rx) = if mode == RenderMode::Background {
            let (tx, rx_req) = mpsc::channel::<Request>();
            let (tx_out, rx) = mpsc::channel::<Rendered>();
            std::thread::Builder::new()
                .name("volstudio-render".into())
                .spawn(move || worker(rx_req, tx_out))
                .ok();
            (Some(tx), Some(rx))
        } else {
            (None, None)
        };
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
            coalescing: false,
            memory: memory::Memory::default(),
            memory_path: None,
            interacting: false,
            last_wheel: None,
            preview_step: 1.0,
            viewport_size: (256, 256),
            bottom: BottomTab::Opacity,
            spectrum_job: None,
            components_job: None,
            components_cancelled: false,
            spectrum: None,
            spectrum_cache: Default::default(),
            spectrum_curves: [true, true, true, true],
            tf_editor: Default::default(),
            tf2d_editor: Default::default(),
            browser: browser::Browser::with_dirs(None),
            difference: Default::default(),
            async_loading: mode == RenderMode::Background,
            load_job: None,
            timestep: 0,
            playing: false,
            play_fps: 5.0,
            last_step: std::time::Instant::now(),
            displayed_generation: 0,
            last_difference: (false, 0.0, None),
            awaiting_paste: false,
            shot: Shot::default(),
            shot_job: None,
            dialog: None,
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

    /// The spectrum parameters the panel uses (the geometry; components come second).
    pub fn spectrum_params() -> crate::spectrum::SpectrumParams {
        crate::spectrum::SpectrumParams {
            isovalues: 256,
            range: None,
            components: false,
        }
    }

    /// Drives the spectrum panel's two background stages: the geometric spectrum first (shown as
    /// soon as it is there), then its component counts; both of the timestep shown and cached per
    /// volume and timestep (a job for a timestep no longer shown is cancelled).
    pub fn poll_spectrum(&mut self) {
        use crate::spectrum::job::SpectrumJob;
        let geometry = Self::spectrum_params();
        let full = crate::spectrum::SpectrumParams {
            components: true,
            ..geometry.clone()
        };
        let t = self.timestep;
        if self.spectrum_job.as_ref().is_some_and(|j| j.timestep != t) {
            self.spectrum_job = None; // dropping cancels it
        }
        if self.components_job.as_ref().is_some_and(|j| j.timestep != t) {
            self.components_job = None;
        }
        if let Some(job) = &mut self.spectrum_job {
            if let Some(r) = job.try_take() {
                self.spectrum_job = None;
                match r {
                    Ok(s) => self.spectrum = Some(self.spectrum_cache.insert(&self.volume, t, geometry, s)),
                    Err(crate::spectrum::SpectrumError::Cancelled) => {}
                    Err(e) => self.error = Some(format!("contour spectrum: {e}")),
                }
            }
            return;
        }
        if let Some(job) = &mut self.components_job {
            if let Some(r) = job.try_take() {
                self.components_job = None;
                match r {
                    Ok(s) => self.spectrum = Some(self.spectrum_cache.insert(&self.volume, t, full, s)),
                    Err(crate::spectrum::SpectrumError::Cancelled) => self.components_cancelled = true,
                    Err(e) => {
                        self.components_cancelled = true;
                        self.error = Some(format!("isosurface components: {e}"));
                    }
                }
            }
            return;
        }
        if let Some(s) = self.spectrum_cache.get(&self.volume, t, &full) {
            self.spectrum = Some(s);
        } else if let Some(s) = self.spectrum_cache.get(&self.volume, t, &geometry) {
            if !self.components_cancelled {
                self.components_job = Some(SpectrumJob::spawn_components(self.volume.clone(), t, s.clone()));
            }
            self.spectrum = Some(s);
        } else {
            self.spectrum = None;
            self.spectrum_job = Some(SpectrumJob::spawn(self.volume.clone(), t, geometry));
        }
    }

    /// Places a narrow opacity tent (±1 % of the value range, peak `peak`) at an isovalue,
    /// replacing the points it covers; with the 2D function on, a triangle widget there.
    pub fn place_feature(&mut self, w: f64, peak: f64) {
        let (lo, hi) = (self.histogram.lo, self.histogram.hi);
        let d = ((hi - lo) * 0.01).max(1e-12);
        if self.preset.params.transfer.kind == crate::render::params::TransferKind::TwoD {
            // In 2D: a boundary widget (a triangle over every gradient magnitude) coloured as the
            // 1D function colours that value.
            let t = &mut self.preset.params.transfer;
            let color = t.one_d.color_at(w);
            t.two_d.widgets.push(crate::transfer::Widget {
                shape: crate::transfer::WidgetShape::Triangle {
                    value: w,
                    half_width: 2.0 * d,
                    gradient_min: 0.0,
                    gradient_max: 1.0,
                },
                color,
                opacity: peak.clamp(0.0, 1.0),
            });
            self.tf2d_editor.selected = Some(t.two_d.widgets.len() - 1);
            return;
        }
        let tf = &mut self.preset.params.transfer.one_d;
        tf.opacity.retain(|q| (q.value - w).abs() > d);
        for (v, a) in [(w - d, 0.0), (w, peak.clamp(0.0, 1.0)), (w + d, 0.0)] {
            tf.opacity.push(crate::transfer::OpacityPoint { value: v, opacity: a });
        }
        tf.opacity.sort_by(|a, b| a.value.total_cmp(&b.value));
    }

    /// Puts a whole new preset in place as one undoable edit (a load or a drop).
    fn replace_preset(&mut self, p: Preset) {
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
            }
            Err(e) => self.error = Some(e.to_string()),
        }
    }

    /// A file or folder dropped onto the window: a preset (`.json`) loads; a PNG made by the
    /// studio or `volstudio render` restores the preset embedded in it (and its volume, where that
    /// opens); anything else opens as a volume. Errors name the file and keep the current work.
    pub fn drop_path(&mut self, path: &std::path::Path) {
        let shown = path.display().to_string();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(|e| e.to_ascii_lowercase())
            .unwrap_or_default();
        match ext.as_str() {
            "json" => self.load_preset(&shown),
            "png" => {
                let text = match crate::render::image::png_text(path) {
                    Ok(t) => t,
                    Err(e) => {
                        self.error = Some(format!("{shown}: {e}"));
                        return;
                    }
                };
                let get = |k: &str| text.iter().find(|(key, _)| key == k).map(|(_, v)| v.clone());
                let Some(json) = get(crate::render::image::PNG_PRESET_KEY) else {
                    self.error = Some(format!("{shown}: no volstudio preset in this PNG (it carries one when the studio or `volstudio render` wrote it)"));
                    return;
                };
                match Preset::from_json(&json, &shown) {
                    Ok(l) => {
                        if let Some(spec) = get(crate::render::image::PNG_VOLUME_KEY).filter(|s| *s != self.volume_spec)
                        {
                            self.open_volume(&spec);
                        }
                        self.replace_preset(l.preset);
                        if self.error.is_none() {
                            self.status = format!("restored the preset of {shown}");
                        }
                    }
                    Err(e) => self.error = Some(e.to_string()),
                }
            }
            _ => self.open_volume(&shown),
        }
    }

    /// Saves the preset atomically.
    pub fn save_preset(&mut self, path: &str) {
        match self
            .preset
            .validate()
            .map_err(|(f, m)| format!("field `{f}`: {m}"))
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

    /// Opens a volume; on error the current one stays. With `async_loading` (the studio) the
    /// file is read on a worker thread while the window keeps drawing, with the time so far and
    /// a Cancel button; a newer open replaces a pending one.
    pub fn open_volume(&mut self, spec: &str) {
        let load = |spec: &str| -> Result<(Volume, crate::volume::histogram::Histogram), String> {
            let v = crate::volume::load(spec, &Default::default())
                .map_err(|e| e.to_string())?
                .reoriented_to_ras();
            let h = crate::volume::histogram::histogram_1d(&v, 0, 256);
            Ok((v, h))
        };
        if !self.async_loading {
            match load(spec) {
                Ok((v, h)) => self.install_volume(spec, v, h),
                Err(e) => self.error = Some(e),
            }
            return;
        }
        let (tx, rx) = mpsc::channel();
        let owned = spec.to_string();
        std::thread::Builder::new()
            .name("volstudio-load".into())
            .spawn(move || {
                let _ = tx.send(load(&owned));
            })
            .ok();
        self.load_job = Some((spec.to_string(), std::time::Instant::now(), rx));
        self.status = format!("opening {spec}…");
    }

    /// Whether a volume is being opened in the background.
    pub fn loading(&self) -> Option<&str> {
        self.load_job.as_ref().map(|j| j.0.as_str())
    }

    /// How long the volume being opened has taken so far.
    pub fn loading_seconds(&self) -> f64 {
        self.load_job
            .as_ref()
            .map(|j| j.1.elapsed().as_secs_f64())
            .unwrap_or(0.0)
    }

    /// Stops waiting for the volume being opened: the current one stays. (The reader finishes
    /// on its thread and its result is dropped.)
    pub fn cancel_loading(&mut self) {
        if let Some((spec, _, _)) = self.load_job.take() {
            self.status = format!("cancelled opening {spec}");
        }
    }

    fn poll_loading(&mut self, ctx: &egui::Context) {
        let Some((spec, _, rx)) = &self.load_job else { return };
        match rx.try_recv() {
            Ok(r) => {
                let spec = spec.clone();
                self.load_job = None;
                match r {
                    Ok((v, h)) => self.install_volume(&spec, v, h),
                    Err(e) => {
                        self.error = Some(e);
                        self.status.clear();
                    }
                }
            }
            Err(mpsc::TryRecvError::Empty) => ctx.request_repaint_after(PROGRESS_REPAINT),
            Err(mpsc::TryRecvError::Disconnected) => {
                self.error = Some(format!("{spec}: the reader stopped without a result"));
                self.load_job = None;
            }
        }
    }

    /// Puts a loaded volume in place.
    fn install_volume(&mut self, spec: &str, v: Volume, histogram: crate::volume::histogram::Histogram) {
        self.histogram = histogram;
        self.volume = Arc::new(v);
        self.volume_spec = spec.to_string();
        // Dropping a job cancels it.
        self.spectrum_job = None;
        self.components_job = None;
        self.components_cancelled = false;
        self.spectrum = None;
        self.timestep = 0;
        self.playing = false;
        self.generation += 1;
        self.error = None;
        self.status = format!("opened {spec}");
        self.remember_volume(spec);
    }

    /// Exports the view at `w × h` with the preset and volume embedded, rendered off-screen at
    /// the preset's full quality (on the GPU where it runs the preset, else the CPU reference),
    /// optionally on a transparent background; in the background while the studio runs, written
    /// atomically.
    pub fn screenshot(&mut self, path: &str, w: usize, h: usize, transparent: bool) {
        if w == 0 || h == 0 || w > MAX_SHOT_EDGE || h > MAX_SHOT_EDGE {
            self.error = Some(format!(
                "{path}: screenshot size {w}×{h}: expected 1 to {MAX_SHOT_EDGE} pixels a side"
            ));
            return;
        }
        let mut preset = self.preset.clone();
        preset.params.transparent_background = transparent || preset.params.transparent_background;
        let (volume, spec, file, t) = (
            self.volume.clone(),
            self.volume_spec.clone(),
            path.to_string(),
            self.timestep,
        );
        let export = move || -> Result<String, String> {
            let p = &preset.params;
            let (img, how) = match crate::gpu::render(&volume, t, p, w, h) {
                Ok((img, None)) => (img, "GPU".to_string()),
                Ok((img, Some(notice))) => (img, format!("GPU; {notice}")),
                Err(_) => (
                    crate::render::cpu::render(&volume, t, p, w, h),
                    "CPU reference".to_string(),
                ),
            };
            img.save_png(
                std::path::Path::new(&file),
                &[
                    (crate::render::image::PNG_PRESET_KEY, &preset.to_json()),
                    (crate::render::image::PNG_VOLUME_KEY, &spec),
                ],
            )
            .map(|()| {
                format!(
                    "saved {file} ({w}×{h}, {how}{})",
                    if p.transparent_background { ", transparent" } else { "" }
                )
            })
            .map_err(|e| format!("{file}: {e}"))
        };
        if self.mode != RenderMode::Background {
            match export() {
                Ok(m) => self.status = m,
                Err(e) => self.error = Some(e),
            }
            return;
        }
        let (tx, rx) = mpsc::channel();
        match std::thread::Builder::new().name("screenshot".into()).spawn(move || {
            let _ = tx.send(export());
        }) {
            Ok(_) => {
                self.status = format!("rendering {path} ({w}×{h})…");
                self.shot_job = Some((path.to_string(), rx));
            }
            Err(e) => self.error = Some(format!("{path}: could not start the export: {e}")),
        }
    }

    /// Takes a finished background screenshot's result.
    fn poll_screenshot(&mut self) {
        if let Some((path, rx)) = &self.shot_job {
            match rx.try_recv() {
                Ok(Ok(m)) => {
                    self.status = m;
                    self.shot_job = None;
                }
                Ok(Err(e)) => {
                    self.error = Some(e);
                    self.shot_job = None;
                }
                Err(mpsc::TryRecvError::Disconnected) => {
                    self.error = Some(format!("{path}: the export stopped without a result"));
                    self.shot_job = None;
                }
                Err(mpsc::TryRecvError::Empty) => {}
            }
        }
    }

    /// Asks the window for the clipboard's text; it arrives as a paste and is taken as a preset.
    pub fn request_paste(&mut self, ctx: &egui::Context) {
        self.awaiting_paste = true;
        ctx.send_viewport_cmd(egui::ViewportCommand::RequestPaste);
    }

    /// The viewport's size in pixels.
    pub fn viewport_pixels(&self) -> (usize, usize) {
        self.viewport_size
    }

    /// Opens a native file dialog (rfd: the desktop portal, else zenity) on its own thread.
    pub fn open_dialog(&mut self, kind: Dialog) {
        if self.dialog.is_some() {
            return;
        }
        let dir = std::env::current_dir().unwrap_or_default();
        let (tx, rx) = mpsc::channel();
        let preset_name = std::path::Path::new(&self.preset_path)
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "preset.json".into());
        let spawned = std::thread::Builder::new().name("file dialog".into()).spawn(move || {
            let d = rfd::FileDialog::new().set_directory(&dir);
            let chosen = match kind {
                Dialog::OpenVolume => d
                    .set_title("Open a volume")
                    .add_filter(
                        "volumes",
                        &[
                            "nrrd", "nhdr", "mha", "mhd", "nii", "gz", "hdr", "img", "dcm", "vtk", "vti", "dat", "raw",
                            "slc", "png", "tif", "tiff",
                        ],
                    )
                    .add_filter("all files", &["*"])
                    .pick_file(),
                Dialog::OpenFolder => d.set_title("Open a DICOM series or slice stack").pick_folder(),
                Dialog::LoadPreset => d
                    .set_title("Load a preset")
                    .add_filter("presets and screenshots", &["json", "png"])
                    .pick_file(),
                Dialog::SavePresetAs => d
                    .set_title("Save the preset as")
                    .add_filter("presets", &["json"])
                    .set_file_name(preset_name)
                    .save_file(),
            };
            let _ = tx.send(chosen);
        });
        match spawned {
            Ok(_) => self.dialog = Some((kind, rx)),
            Err(e) => self.error = Some(format!("the file dialog could not open: {e}")),
        }
    }

    /// Whether a native file dialog is open.
    pub fn dialog_open(&self) -> bool {
        self.dialog.is_some()
    }

    /// Acts on a file dialog's choice (nothing when it was cancelled).
    pub fn finish_dialog(&mut self, kind: Dialog, chosen: Option<std::path::PathBuf>) {
        let Some(path) = chosen else {
            self.status = "no file chosen (where the desktop has no file dialog, type the path in the field)".into();
            return;
        };
        let p = path.to_string_lossy().into_owned();
        match kind {
            Dialog::OpenVolume | Dialog::OpenFolder => {
                self.volume_path = p.clone();
                self.open_volume(&p);
            }
            Dialog::LoadPreset => self.drop_path(&path),
            Dialog::SavePresetAs => {
                let p = if path.extension().is_none() {
                    format!("{p}.json")
                } else {
                    p
                };
                self.save_preset(&p);
            }
        }
    }

    fn poll_dialog(&mut self) {
        if let Some((kind, rx)) = &self.dialog {
            let kind = *kind;
            match rx.try_recv() {
                Ok(chosen) => {
                    self.dialog = None;
                    self.finish_dialog(kind, chosen);
                }
                Err(mpsc::TryRecvError::Disconnected) => self.dialog = None,
                Err(mpsc::TryRecvError::Empty) => {}
            }
        }
    }

    /// Whether a screenshot is being exported.
    pub fn exporting(&self) -> bool {
        self.shot_job.is_some()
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
                }
                Err((f, m)) => {
                    self.error = Some(format!("field `{f}`: {m} (edit kept back)"));
                    self.preset = self.last.clone();
                }
            }
        }
    }

    /// The whole window's contents.
    pub fn ui_contents(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        if ctx.input(|i| i.modifiers.command && i.modifiers.shift && i.key_pressed(egui::Key::Z)) {
            self.redo();
        } else if ctx.input(|i| i.modifiers.command && i.key_pressed(egui::Key::Z)) {
            self.undo();
        }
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
        self.poll_dialog();
        self.poll_loading(&ctx);
        if self.dialog.is_some() {
            ctx.request_repaint_after(PROGRESS_REPAINT);
        }
        let dropped: Vec<std::path::PathBuf> =
            ctx.input(|i| i.raw.dropped_files.iter().map(|f| f.path().to_path_buf()).collect());
        for path in dropped {
            self.drop_path(&path);
        }
        panels::top_bar_ui(self, ui);
        egui::Panel::left("controls")
            .frame(unfilled(egui::Frame::side_top_panel(&ctx.global_style())))
            .resizable(true)
            .default_size(340.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| panels::controls_ui(self, ui));
            });
        egui::Panel::bottom("transfer")
            .frame(unfilled(egui::Frame::side_top_panel(&ctx.global_style())))
            .resizable(true)
            .default_size(230.0)
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.selectable_value(&mut self.bottom, BottomTab::Opacity, "Opacity editor");
                    ui.selectable_value(&mut self.bottom, BottomTab::TwoD, "2D editor (value × gradient)");
                    ui.selectable_value(&mut self.bottom, BottomTab::Spectrum, "Contour spectrum");
                });
                match self.bottom {
                    BottomTab::Opacity => tf_editor::transfer_ui(self, ui),
                    BottomTab::TwoD => tf2d_editor::transfer_2d_ui(self, ui),
                    BottomTab::Spectrum => panels::spectrum_ui(self, ui),
                }
            });
        egui::CentralPanel::default()
            .frame(unfilled(egui::Frame::central_panel(&ctx.global_style())))
            .show(ui, |ui| self.viewport_ui(ui));
        browser::browser_ui(self, &ctx);
        // A drag, or a zoom until the wheel settles, is one undo step.
        let held = ctx.input(|i| i.pointer.any_down()) || self.interacting;
        self.after_edits(held);
        let d = &self.difference;
        let now = (d.on, d.gain, d.on.then(|| d.b_of(&self.preset)));
        if now != self.last_difference {
            self.last_difference = now;
            self.generation += 1;
        }
        // Before `pump`, which may wait for a preview: a stale estimate must not run meanwhile.
        self.cancel_stale_accuracy();
        self.pump(&ctx);
        self.pump_accuracy(&ctx);
    }

    /// The timestep slider with play/pause, for a time-varying volume.
    fn timestep_ui(&mut self, ui: &mut egui::Ui) {
        let n = self.volume.timesteps;
        if n <= 1 {
            return;
        }
        let before = self.timestep;
        ui.horizontal(|ui| {
            if ui
                .button(if self.playing { "Pause" } else { "Play" })
                .on_hover_text(
                    "step through the timesteps, each as soon as its frame is shown (at most the rate beside)",
                )
                .clicked()
            {
                self.playing = !self.playing;
                self.last_step = std::time::Instant::now();
            }
            ui.add(egui::Slider::new(&mut self.timestep, 0..=n - 1).text(format!("timestep of {n}")));
            ui.add(
                egui::DragValue::new(&mut self.play_fps)
                    .range(0.1..=60.0)
                    .speed(0.1)
                    .suffix(" /s"),
            );
        });
        if self.playing {
            let due = self.last_step.elapsed().as_secs_f64() >= 1.0 / self.play_fps.max(0.1);
            let shown = self.displayed_generation == self.generation || self.mode == RenderMode::Off;
            if due && shown {
                self.timestep = (self.timestep + 1) % n;
                self.last_step = std::time::Instant::now();
            }
            ui.ctx().request_repaint_after(std::time::Duration::from_millis(15));
        }
        if self.timestep != before {
            // The transfer-function editor's histogram follows the timestep (over the range of
            // all of them, so the axis stays put); the spectrum and the 2D histogram follow too.
            self.histogram = crate::volume::histogram::histogram_1d(&self.volume, self.timestep, 256);
            self.generation += 1;
        }
    }

    fn viewport_ui(&mut self, ui: &mut egui::Ui) {
        let avail = ui.available_size();
        let size = (
            (avail.x.max(16.0)) as usize,
            (avail.y.max(16.0) - 20.0).max(16.0) as usize,
        );
        if size != self.viewport_size {
            self.viewport_size = size;
            self.generation += 1;
        }
        ui.label(format!(
            "{} · {:.0} ms · {} · {}",
            self.renderer_name,
            self.frame_seconds * 1000.0,
            self.accuracy_text(),
            self.volume_spec
        ));
        self.timestep_ui(ui);
        let (rect, response) =
            ui.allocate_exact_size(egui::vec2(size.0 as f32, size.1 as f32), egui::Sense::click_and_drag());
        if let Some(d) = &self.display {
            ui.painter().add(eframe::egui_wgpu::Callback::new_paint_callback(
                rect,
                ViewportPaint(d.clone()),
            ));
        } else if let Some(t) = &self.texture {
            ui.painter().image(
                t.id(),
                rect,
                egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
                egui::Color32::WHITE,
            );
        }
        if ui.ctx().input(|i| !i.raw.hovered_files.is_empty()) {
            ui.painter()
                .rect_filled(rect, 0.0, egui::Color32::from_black_alpha(160));
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "Drop a volume, a preset (.json) or a volstudio screenshot (.png)",
                egui::FontId::proportional(18.0),
                egui::Color32::WHITE,
            );
        }
        // Orbit with the primary button, zoom with the wheel: previews while either moves the
        // camera, the full frame when it stops.
        if response.dragged() {
            let d = response.drag_delta();
            let c = &mut self.preset.params.camera;
            c.azimuth_deg -= d.x as f64 * 0.5;
            c.elevation_deg = (c.elevation_deg + d.y as f64 * 0.5).clamp(-89.0, 89.0);
        }
        let now = ui.input(|i| i.time);
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                let c = &mut self.preset.params.camera;
                c.distance = (c.distance * (1.0 - scroll as f64 * 0.002)).clamp(0.5, 100.0);
                self.last_wheel = Some(now);
            }
        }
        let wheeling = self.last_wheel.is_some_and(|t| now - t < WHEEL_SETTLE);
        if response.dragged() || wheeling {
            self.interacting = true;
            if wheeling {
                // Nothing else may come to end the zoom: look again once it has settled.
                ui.ctx()
                    .request_repaint_after(std::time::Duration::from_secs_f64(WHEEL_SETTLE));
            }
        } else if self.interacting {
            // The drag or the zoom ended: render again at full size.
            self.interacting = false;
            self.last_wheel = None;
            self.generation += 1;
        }
    }

    /// Whether the camera is moving (the view shows previews).
    pub fn interacting(&self) -> bool {
        self.interacting
    }

    /// Remembers the session in `path` (recent files now, the last volume and preset on exit).
    pub fn with_memory(mut self, path: std::path::PathBuf, m: memory::Memory) -> StudioApp {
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

    fn remember_volume(&mut self, spec: &str) {
        memory::Memory::remember(&mut self.memory.recent_volumes, spec);
        self.persist();
    }

    fn remember_preset(&mut self, path: &str) {
        memory::Memory::remember(&mut self.memory.recent_presets, path);
        self.persist();
    }

    /// Renders the view again (a setting outside the preset changed).
    pub fn request_render(&mut self) {
        self.generation += 1;
    }

    /// Sends render requests and takes finished images.
    fn pump(&mut self, ctx: &egui::Context) {
        let (w, h) = self.viewport_size;
        // A cheaper preview while the camera moves: a quarter of the width and height, a step of
        // at least the Preview level's 1 voxel that grows where previews take longer than
        // PREVIEW_TARGET (`next_preview_step`), no jitter; the full frame when it stops.
        let (rw, rh) = if self.interacting {
            ((w / 4).max(8), (h / 4).max(8))
        } else {
            (w, h)
        };
        let preset = if self.interacting {
            let (least, most) = preview_step_bounds(self.preset.params.quality.step_voxels);
            self.preview_step = self.preview_step.clamp(least, most);
            preview_preset(&self.preset, self.preview_step)
        } else {
            self.preset.clone()
        };
        if self.generation != self.shown_generation && self.mode != RenderMode::Off {
            match self.mode {
                RenderMode::Background => {
                    if let Some(tx) = &self.tx {
                        let compare = self
                            .difference
                            .on
                            .then(|| (self.difference.b_of(&preset), self.difference.gain));
                        let _ = tx.send(Request {
                            volume: self.volume.clone(),
                            timestep: self.timestep,
                            generation: self.generation,
                            preset,
                            compare,
                            width: rw,
                            height: rh,
                            renderer: self.renderer,
                            preview: self.interacting,
                            repaint: ctx.clone(),
                        });
                    }
                    self.shown_generation = self.generation;
                }
                RenderMode::Synchronous => {
                    let (sw, sh) = (rw.min(48), rh.min(48));
                    let started = std::time::Instant::now();
                    let t = self.timestep;
                    let image = crate::render::cpu::render(&self.volume, t, &self.preset.params, sw, sh);
                    let (image, difference) = if self.difference.on {
                        let b = crate::render::cpu::render(
                            &self.volume,
                            t,
                            &self.difference.b_of(&self.preset).params,
                            sw,
                            sh,
                        );
                        let (d, e) = difference::difference_image(&image, &b, self.difference.gain);
                        (d, Some(e))
                    } else {
                        (image, None)
                    };
                    self.show(
                        ctx,
                        Rendered {
                            generation: self.generation,
                            image,
                            seconds: started.elapsed().as_secs_f64(),
                            renderer: "CPU reference".into(),
                            difference,
                            partial: false,
                            preview_step: None,
                        },
                    );
                    self.shown_generation = self.generation;
                }
                RenderMode::Off => {}
            }
        }
        let mut latest = None;
        if let Some(rx) = &self.rx {
            // While the camera moves, the window paints at the pace of the previews: it waits a
            // little for the one in flight instead of painting again without it. On a software
            // GPU each repaint costs tens of milliseconds of the cores the preview needs, and
            // the pointer's motion arrives faster than either (at 256³, four interleaved drags:
            // previews took a median 0.07–0.17 s a drag this way, 0.11–0.14 s painting on every
            // motion; 0.06–0.08 s headless). The motion meanwhile adds up into the next drag.
            // It waits for the preview of the view just asked for, not the older one that may
            // arrive first: painting on that one, the window would paint while the newest
            // preview renders, the two sharing the cores, and stay in that phase (under Xvfb at
            // 256³ previews took 0.12 s in it against 0.02 s).
            let wanted = self.shown_generation;
            let wait = if self.interacting && self.displayed_generation < wanted {
                PREVIEW_WAIT
            } else {
                std::time::Duration::ZERO
            };
            latest = newest_until(rx, |r: &Rendered| r.generation >= wanted && !r.partial, wait);
        }
        if let Some(r) = latest {
            self.show(ctx, r);
        }
        // No polling: the worker wakes the window with each image, and the accuracy estimate
        // when it is done.
    }

    /// Stops an estimate for an older view at once (within a pixel of its render), so that it
    /// never takes the cores from the frames of the view the user has moved to; while the camera
    /// moves no new one starts ([`StudioApp::pump_accuracy`]).
    fn cancel_stale_accuracy(&mut self) {
        if let Some((g, _, cancel)) = &self.accuracy_job {
            if *g != self.generation {
                cancel.store(true, std::sync::atomic::Ordering::Relaxed);
            }
        }
    }

    /// Keeps the accuracy readout current: one background estimate at a time, at 64 pixels
    /// across; an estimate for an older view has been stopped ([`StudioApp::cancel_stale_accuracy`],
    /// before `pump`) and restarts for the current one once its frame has shown.
    fn pump_accuracy(&mut self, ctx: &egui::Context) {
        use std::sync::atomic::AtomicBool;
        if self.mode == RenderMode::Off || self.interacting {
            return;
        }
        if let Some((g, rx, _)) = &self.accuracy_job {
            match rx.try_recv() {
                Ok(psnr) => {
                    if *g == self.generation {
                        self.accuracy = Some((*g, psnr));
                    }
                    self.accuracy_job = None;
                }
                Err(mpsc::TryRecvError::Disconnected) => self.accuracy_job = None,
                Err(mpsc::TryRecvError::Empty) => return,
            }
        }
        if self.accuracy.is_some_and(|(g, _)| g == self.generation) {
            return;
        }
        // After the view's own frame: on a software GPU both compete for the same cores, and
        // the frame is what the user waits for.
        if self.mode == RenderMode::Background && self.displayed_generation != self.generation {
            return;
        }
        let (vw, vh) = self.viewport_size;
        let w = if self.mode == RenderMode::Synchronous { 12 } else { 64 };
        let h = (w * vh / vw.max(1)).clamp(4, 2 * w);
        let (vol, p, g, t) = (
            self.volume.clone(),
            self.preset.params.clone(),
            self.generation,
            self.timestep,
        );
        let cache = self.accuracy_scene.clone();
        let estimate = move |cancel: &AtomicBool| -> Option<f64> {
            // One estimate at a time holds the scene; a cancelled one still running stops
            // within a pixel of its render (`render_unless`). Preparing the volume (gradients
            // above all) took seconds at 256³ and shared the cores with the view's next frame.
            let mut cache = cache.lock().unwrap_or_else(|e| e.into_inner());
            let scene = match &mut *cache {
                Some((v, st, scene)) if Arc::ptr_eq(v, &vol) && *st == t => {
                    scene.set_params(&vol, t, &p, w, h);
                    scene
                }
                slot => {
                    &mut slot
                        .insert((vol.clone(), t, crate::render::cpu::Scene::new(&vol, t, &p, w, h)))
                        .2
                }
            };
            let current = scene.render_unless(w, h, cancel)?;
            scene.set_params(&vol, t, &p.converged(), w, h);
            let reference = scene.render_unless(w, h, cancel)?;
            Some(crate::render::image::compare(&current, &reference).psnr)
        };
        if self.mode == RenderMode::Synchronous {
            self.accuracy = estimate(&AtomicBool::new(false)).map(|psnr| (g, psnr));
            return;
        }
        let (tx, rx) = mpsc::channel();
        let cancel = Arc::new(AtomicBool::new(false));
        let c = cancel.clone();
        let wake = ctx.clone();
        if std::thread::Builder::new()
            .name("accuracy".into())
            .spawn(move || {
                if let Some(psnr) = estimate(&c) {
                    let _ = tx.send(psnr);
                }
                // The window does not poll: done or cancelled, it looks again, to show the result
                // or to start the estimate of the view it now shows. The sender goes first, so that
                // a cancelled estimate reads as finished (disconnected), not as still running.
                drop(tx);
                wake.request_repaint();
            })
            .is_ok()
        {
            self.accuracy_job = Some((g, rx, cancel));
        }
    }

    /// The readout's text: "≈ 43 dB vs converged", or that it is being estimated.
    pub fn accuracy_text(&self) -> String {
        match self.accuracy {
            Some((g, psnr)) if g == self.generation => {
                if psnr.is_finite() {
                    format!("≈ {psnr:.0} dB vs converged")
                } else {
                    "= converged".into()
                }
            }
            _ => "accuracy: estimating…".into(),
        }
    }

    fn show(&mut self, ctx: &egui::Context, r: Rendered) {
        if self.display_on_window {
            let serial = self.display.as_ref().map_or(0, |d| d.serial + 1);
            self.display = Some(Arc::new(DisplayImage {
                serial,
                width: r.image.width as u32,
                height: r.image.height as u32,
                rgba: crate::gpu::display::premultiplied_rgba8(&r.image),
            }));
        } else {
            let rgba = r.image.to_rgba8();
            let img = egui::ColorImage::from_rgba_unmultiplied([r.image.width, r.image.height], &rgba);
            match &mut self.texture {
                Some(t) => t.set(img, egui::TextureOptions::LINEAR),
                None => self.texture = Some(ctx.load_texture("viewport", img, egui::TextureOptions::LINEAR)),
            }
        }
        self.frame_seconds = r.seconds;
        let (least, most) = preview_step_bounds(self.preset.params.quality.step_voxels);
        if let Some(step) = r.preview_step {
            self.preview_step = next_preview_step(step, r.seconds, least, most);
        } else if !r.partial && r.difference.is_none() {
            self.preview_step = preview_step_after_full_frame(
                self.preview_step,
                self.preset.params.quality.step_voxels,
                r.seconds,
                least,
                most,
            );
        }
        if !r.partial {
            self.displayed_generation = r.generation;
        }
        self.renderer_name = match &r.difference {
            Some(_) => format!(
                "|A − B| ×{:.0} (B: {}) · {}",
                self.difference.gain,
                self.difference.b_name(),
                r.renderer
            ),
            None => r.renderer,
        };
        if let Some(step) = r.preview_step {
            self.renderer_name
                .push_str(&format!(" · preview, step {step:.1} voxels"));
        }
        self.difference.stats = r.difference;
        self.last_image = Some(r.image);
    }
}

/// The worker's renderers and the scenes it has prepared (for A and for the difference view's B).
struct ViewRenderers {
    gpu: Result<crate::gpu::GpuContext, String>,
    rm: crate::gpu::RayMarcher,
    sl: crate::gpu::slicer::Slicer,
    /// (volume, timestep, scene) per slot.
    scenes: [Option<(Arc<Volume>, usize, crate::render::cpu::Scene)>; 2],
    /// (volume, timestep, its downsampling and the notice) where the volume is over the
    /// device's 3D texture limit: made once, not again for every edit.
    fitted: Option<(Arc<Volume>, usize, Arc<Volume>, String)>,
}

impl ViewRenderers {
    /// Renders `p` (a preview's parameters, [`preview_preset`]) at [`WARM_SIZE`]² with the ray
    /// marcher through slot 0's scene, where that scene is of `volume`'s timestep `t`, and drops
    /// the image: the pipeline of its feature set is then built and compiled, so the first
    /// preview costs what the others do. The scene is not changed; the frame is a few
    /// milliseconds where the variant is compiled already.
    fn warm_preview(&mut self, volume: &Arc<Volume>, t: usize, p: &crate::render::params::RenderParams) {
        let (Ok(ctx), Some((v, st, scene))) = (&self.gpu, &self.scenes[0]) else {
            return;
        };
        if Arc::ptr_eq(v, volume) && *st == t {
            let _ = self.rm.render(ctx, scene, p, WARM_SIZE, WARM_SIZE);
        }
    }

    /// Renders `p` with the renderer asked for (the CPU reference where the GPU lacks a feature
    /// or is lost, saying why) and names the renderer used. `slot` keeps a prepared scene per
    /// setting: while only the camera or the image size changes, an orbit re-renders without
    /// preparing the volume again.
    #[allow(clippy::too_many_arguments)]
    fn render(
        &mut self,
        volume: &Arc<Volume>,
        t: usize,
        p: &crate::render::params::RenderParams,
        w: usize,
        h: usize,
        which: ViewRenderer,
        slot: usize,
        preview: bool,
        progress: &mut dyn FnMut(&Image, u32) -> bool,
    ) -> (Image, String) {
        let cpu = |why: String| {
            (
                crate::render::cpu::render(volume, t, p, w, h),
                if why.is_empty() {
                    "CPU reference".to_string()
                } else {
                    format!("CPU reference ({why})")
                },
            )
        };
        let ctx = match (&self.gpu, which) {
            (_, ViewRenderer::Cpu) => return cpu(String::new()),
            (Err(e), _) => return cpu(format!("no GPU: {e}")),
            (Ok(ctx), _) => ctx,
        };
        let scene = &mut self.scenes[slot];
        let same_volume = scene
            .as_ref()
            .is_some_and(|(v, st, _)| Arc::ptr_eq(v, volume) && *st == t);
        let same = same_volume
            && scene.as_ref().is_some_and(|(_, _, s)| {
                let mut a = s.params.clone();
                a.camera = p.camera.clone();
                a == *p
            });
        let fits =
            crate::volume::resample::fitted_dims(volume.dims, ctx.device.limits().max_texture_dimension_3d as usize)
                == volume.dims;
        if !fits
            && !self
                .fitted
                .as_ref()
                .is_some_and(|(v, st, _, _)| Arc::ptr_eq(v, volume) && *st == t)
        {
            let (small, notice) = crate::gpu::fitted_to_device(ctx, volume, t).expect("over the limit, checked above");
            self.fitted = Some((volume.clone(), t, Arc::new(small), notice));
        }
        // What the scene is prepared from: the timestep itself, or its downsampling.
        let (from, ft, notice): (&Volume, usize, Option<&str>) = match &self.fitted {
            Some((_, _, small, n)) if !fits => (small, 0, Some(n)),
            _ => (volume, t, None),
        };
        if same {
            let s = &mut scene.as_mut().expect("checked above").2;
            if preview {
                s.set_camera_keeping_halos(&p.camera, w, h);
            } else {
                s.set_camera(&p.camera, w, h);
            }
        } else if same_volume {
            // Other parameters of the same timestep: the values (and usually the gradients) stay.
            scene.as_mut().expect("checked above").2.set_params(from, ft, p, w, h);
        } else {
            *scene = Some((volume.clone(), t, crate::render::cpu::Scene::new(from, ft, p, w, h)));
        }
        let s = &scene.as_ref().expect("prepared above").2;
        let (r, name) = if which == ViewRenderer::Slices {
            (self.sl.render(ctx, s, p, w, h), "GPU slices")
        } else {
            (self.rm.render_progressive(ctx, s, p, w, h, progress), "GPU ray march")
        };
        match r {
            Ok(img) => (
                img,
                format!(
                    "{name} ({}){}",
                    ctx.adapter_info.name,
                    notice.map(|n| format!(" · {n}")).unwrap_or_default()
                ),
            ),
            // A feature the GPU lacks, or a lost device: the reference draws, the status says why.
            Err(e) => cpu(e.to_string()),
        }
    }
}

/// The accuracy estimate's scene: the volume and timestep it was prepared from, and the scene.
type AccuracyScene = Arc<std::sync::Mutex<Option<(Arc<Volume>, usize, crate::render::cpu::Scene)>>>;

/// The newest of the messages waiting on `rx` (the older ones are dropped), if any.
fn newest_waiting<T>(rx: &mpsc::Receiver<T>) -> Option<T> {
    rx.try_iter().last()
}

/// The newest of the messages that arrive on `rx` until one `is_wanted` arrives or `timeout`
/// passes, and any waiting then (none: `None`).
pub fn newest_until<T>(
    rx: &mpsc::Receiver<T>,
    is_wanted: impl Fn(&T) -> bool,
    timeout: std::time::Duration,
) -> Option<T> {
    let deadline = std::time::Instant::now() + timeout;
    let mut latest = None;
    loop {
        let left = deadline.saturating_duration_since(std::time::Instant::now());
        if left.is_zero() {
            break;
        }
        match rx.recv_timeout(left) {
            Ok(r) => {
                let done = is_wanted(&r);
                latest = Some(r);
                if done {
                    break;
                }
            }
            Err(_) => break,
        }
    }
    newest_waiting(rx).or(latest)
}

/// A preview's preset: `preset` at `step` voxels, without jitter, and for Monte Carlo a couple
/// of samples per pixel (the full count when the camera stops).
pub fn preview_preset(preset: &Preset, step: f64) -> Preset {
    let mut p = preset.clone();
    p.params.quality.step_voxels = step;
    p.params.quality.jitter = false;
    p.params.optics.samples_per_pixel = p.params.optics.samples_per_pixel.min(2);
    p
}

/// The side of the frame that [`ViewRenderers::warm_preview`] renders.
pub const WARM_SIZE: usize = 8;

/// What the window asked for while a preview rendered ([`after_preview`]).
#[derive(Debug, PartialEq)]
pub enum Next<T> {
    /// A full frame: the preview is not shown. On a software GPU every repaint of the window
    /// costs tens of milliseconds of the cores the full frame needs (under Xvfb at 256³ the
    /// window's painting took about 0.8 of the two cores for the first 0.25 s of the full frame
    /// after a drag), and the full frame replaces the preview within a second.
    FullFrame(T),
    /// Another preview: this one is shown meanwhile (dropping it would leave the view as it was
    /// while the camera keeps moving).
    Preview(T),
    Nothing,
}

/// The newest of the requests waiting after a preview (older ones are dropped, as the worker
/// always renders the newest), and whether it supersedes the preview: a full frame does.
pub fn after_preview<T>(rx: &mpsc::Receiver<T>, is_preview: impl Fn(&T) -> bool) -> Next<T> {
    match newest_waiting(rx) {
        Some(q) if !is_preview(&q) => Next::FullFrame(q),
        Some(q) => Next::Preview(q),
        None => Next::Nothing,
    }
}

/// Renders the newest request, skipping older ones. Multiple scattering on the GPU shows its
/// image after each pass of samples, and a newer request ends it between passes.
fn worker(rx: mpsc::Receiver<Request>, tx: mpsc::Sender<Rendered>) {
    let mut r = ViewRenderers {
        gpu: crate::gpu::GpuContext::new().map_err(|e| e.to_string()),
        rm: crate::gpu::RayMarcher::new(),
        sl: crate::gpu::slicer::Slicer::new(),
        scenes: [None, None],
        fitted: None,
    };
    let mut next: Option<Request> = None;
    loop {
        let mut req = match next.take() {
            Some(q) => q,
            None => match rx.recv() {
                Ok(q) => q,
                Err(_) => return,
            },
        };
        if let Some(newer) = newest_waiting(&rx) {
            req = newer;
        }
        let t = std::time::Instant::now();
        let (w, h) = (req.width, req.height);
        let params = &req.preset.params;
        let total = if params.optics.model == crate::render::params::OpticalModel::MultipleScattering {
            params
                .optics
                .samples_per_pixel
                .clamp(1, crate::render::cpu::MAX_SAMPLES_PER_PIXEL)
        } else {
            1
        };
        let shows_passes = req.compare.is_none() && total > 1;
        let mut progress = |img: &Image, done: u32| -> bool {
            if !shows_passes || done >= total {
                return true;
            }
            let partial = Rendered {
                generation: req.generation,
                image: img.clone(),
                seconds: t.elapsed().as_secs_f64(),
                renderer: format!("GPU ray march · {done} of {total} samples"),
                difference: None,
                partial: true,
                preview_step: None,
            };
            if tx.send(partial).is_err() {
                return false;
            }
            req.repaint.request_repaint();
            match rx.try_recv() {
                Ok(newer) => {
                    next = Some(newer);
                    false
                }
                Err(_) => true,
            }
        };
        let (image, renderer) = r.render(
            &req.volume,
            req.timestep,
            params,
            w,
            h,
            req.renderer,
            0,
            req.preview,
            &mut progress,
        );
        if next.is_some() {
            continue; // superseded between passes: the newer request renders instead
        }
        if req.preview {
            match after_preview(&rx, |q| q.preview) {
                Next::FullFrame(newer) => {
                    // The camera stopped while this preview rendered: the full frame follows
                    // at once, and the window is not woken to paint a view it is leaving.
                    next = Some(newer);
                    continue;
                }
                Next::Preview(newer) => next = Some(newer),
                Next::Nothing => {}
            }
        }
        let (image, difference) = match &req.compare {
            None => (image, None),
            Some((b, gain)) => {
                let (ib, _) = r.render(
                    &req.volume,
                    req.timestep,
                    &b.params,
                    w,
                    h,
                    req.renderer,
                    1,
                    req.preview,
                    &mut |_, _| true,
                );
                let (d, e) = difference::difference_image(&image, &ib, *gain);
                (d, Some(e))
            }
        };
        let preview_step = req.preview.then_some(params.quality.step_voxels);
        if tx
            .send(Rendered {
                generation: req.generation,
                image,
                seconds: t.elapsed().as_secs_f64(),
                renderer,
                difference,
                partial: false,
                preview_step,
            })
            .is_err()
        {
            return;
        }
        req.repaint.request_repaint();
        // Idle after a full frame: the previews' shader variant (no jitter) is compiled now, not
        // at the first preview of the next drag (a software GPU compiles a variant at its first
        // dispatch: the first preview after start took 0.29 s at 229 × 121 against 20–50 ms).
        if !req.preview && req.compare.is_none() && req.renderer == ViewRenderer::RayMarch {
            match rx.try_recv() {
                Ok(q) => next = Some(q),
                Err(mpsc::TryRecvError::Empty) => r.warm_preview(
                    &req.volume,
                    req.timestep,
                    &preview_preset(&req.preset, params.quality.step_voxels).params,
                ),
                Err(mpsc::TryRecvError::Disconnected) => return,
            }
        }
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

/// A viewport image for the window's [`crate::gpu::display::ImageDisplay`]: uploaded once, when
/// its serial is new.
pub struct DisplayImage {
    serial: u64,
    width: u32,
    height: u32,
    /// [`crate::gpu::display::premultiplied_rgba8`].
    rgba: Vec<u8>,
}

/// egui-wgpu's paint callback for the viewport: uploads a new image in `prepare` and draws it
/// over the callback's rectangle in `paint`.
struct ViewportPaint(Arc<DisplayImage>);

impl eframe::egui_wgpu::CallbackTrait for ViewportPaint {
    fn prepare(
        &self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        _screen: &eframe::egui_wgpu::ScreenDescriptor,
        _encoder: &mut wgpu::CommandEncoder,
        resources: &mut eframe::egui_wgpu::CallbackResources,
    ) -> Vec<wgpu::CommandBuffer> {
        if let Some(d) = resources.get_mut::<crate::gpu::display::ImageDisplay>() {
            d.upload(device, queue, self.0.serial, self.0.width, self.0.height, &self.0.rgba);
        }
        Vec::new()
    }

    fn paint(
        &self,
        _info: egui::PaintCallbackInfo,
        pass: &mut wgpu::RenderPass<'static>,
        resources: &eframe::egui_wgpu::CallbackResources,
    ) {
        if let Some(d) = resources.get::<crate::gpu::display::ImageDisplay>() {
            d.draw(pass);
        }
    }
}

/// A panel frame without its fill: the window is cleared with the panel colour
/// ([`StudioApp::clear_color`]), and on a software GPU (lavapipe) a fill is not free: one over the
/// whole 1280×800 window measured about 60 ms of CPU per repaint, time the renderer needs.
pub fn unfilled(frame: egui::Frame) -> egui::Frame {
    frame.fill(egui::Color32::TRANSPARENT)
}

/// Opens the studio window.
pub fn run(
    volume: Volume,
    spec: &str,
    preset: Preset,
    preset_path: &str,
    memory: Option<(std::path::PathBuf, memory::Memory, Option<String>)>,
) -> anyhow::Result<()> {
    let mut app = StudioApp::new(volume, spec, preset, preset_path, RenderMode::Background);
    let size = memory
        .as_ref()
        .and_then(|m| m.1.window)
        .filter(|s| s[0] >= 400.0 && s[1] >= 300.0 && s[0] <= 10000.0 && s[1] <= 10000.0)
        .unwrap_or([1280.0, 800.0]);
    if let Some((path, m, note)) = memory {
        app = app.with_memory(path, m);
        if let Some(n) = note {
            app.status = n;
        }
    }
    let options = eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default()
            .with_inner_size(size)
            .with_title("volstudio"),
        ..Default::default()
    };
    eframe::run_native(
        "volstudio",
        options,
        Box::new(move |cc| {
            // The viewport's image is drawn by a pipeline of its own on the window's device.
            if let Some(rs) = &cc.wgpu_render_state {
                rs.renderer
                    .write()
                    .callback_resources
                    .insert(crate::gpu::display::ImageDisplay::new(&rs.device, rs.target_format));
                app.display_on_window = true;
            }
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow::anyhow!("the studio window could not open: {e}"))
}
