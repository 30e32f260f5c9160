//! Background jobs of the studio: opening a volume, the contour spectrum, screenshots, the
//! desktop's file dialogs, and dropped files. Each runs off the window's thread and is polled.

use super::*;

/// How often the window redraws to show a background job's progress (loading, the spectrum, the
/// 2D histogram, thumbnails, an open file dialog). Not faster: on a software GPU (lavapipe) a
/// repaint of the 1280×800 window costs tens of milliseconds of the cores that the job, and the
/// view's renderer, need.
pub const PROGRESS_REPAINT: std::time::Duration = std::time::Duration::from_millis(250);

/// The largest screenshot edge (16384: 1 GiB of f64 pixels at most, and every GPU's tiling works).
pub const MAX_SHOT_EDGE: usize = 16384;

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

impl StudioApp {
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
            // Over the memory budget the count waits to be asked for, saying why (asked once).
            if !self.components_cancelled && self.components_over_budget.is_none() {
                let budget = crate::distributed::serial::budget_bytes();
                self.components_over_budget = crate::spectrum::components_over_budget(&self.volume, budget);
                self.components_cancelled = self.components_over_budget.is_some();
            }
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
            tf.opacity.push(crate::transfer::OpacityPoint::new(v, a));
        }
        tf.opacity.sort_by(|a, b| a.value.total_cmp(&b.value));
    }

    /// Opens a volume; on error the current one stays. With `async_loading` (the studio) the
    /// file is read on a worker thread while the window keeps drawing, with the time so far and
    /// a Cancel button; a newer open replaces a pending one.
    pub fn open_volume(&mut self, spec: &str) {
        self.open_volume_series(spec, None);
    }

    /// Opens a volume, choosing the DICOM series `series` (a SeriesInstanceUID) where the folder
    /// holds several; the series of the folder are listed for the top bar's Series menu.
    pub fn open_volume_series(&mut self, spec: &str, series: Option<String>) {
        let load = move |spec: &str| -> Result<Opened, String> {
            let options = crate::volume::LoadOptions {
                series: series.clone(),
                ..Default::default()
            };
            let v = crate::volume::load(spec, &options).map_err(|e| e.to_string())?;
            Ok(Opened::of(v, series_choices(spec), series.clone()))
        };
        if !self.async_loading {
            match load(spec) {
                Ok(o) => self.install_volume(spec, o),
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

    pub(super) fn poll_loading(&mut self, ctx: &egui::Context) {
        let Some((spec, _, rx)) = &self.load_job else { return };
        match rx.try_recv() {
            Ok(r) => {
                let spec = spec.clone();
                self.load_job = None;
                match r {
                    Ok(o) => self.install_volume(&spec, o),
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

    /// Puts a volume already in memory in place as if it had been opened from `spec` (tests;
    /// a tool that made the volume itself).
    pub fn install_scan(&mut self, spec: &str, v: crate::volume::Volume) {
        self.install_volume(spec, Opened::of(v, Vec::new(), None));
    }

    /// Puts a loaded volume in place.
    pub(super) fn install_volume(&mut self, spec: &str, opened: Opened) {
        let Opened {
            volume: v,
            histogram,
            series,
            chosen,
        } = opened;
        self.histogram = histogram;
        self.volume = Arc::new(v);
        self.dicom_series = series;
        self.dicom_series_chosen = chosen;
        self.volume_spec = spec.to_string();
        // Dropping a job cancels it.
        self.spectrum_job = None;
        self.components_job = None;
        self.components_cancelled = false;
        self.components_over_budget = None;
        self.spectrum = None;
        self.timestep = 0;
        self.playing = false;
        self.generation += 1;
        self.error = None;
        self.status = format!("opened {spec}");
        self.follow_loaded();
        self.remember_volume(spec);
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
        let peer_json = ext == "json"
            && std::fs::read_to_string(path)
                .ok()
                .and_then(|t| crate::preset::peer::Format::detect(path, &t))
                .is_some();
        match ext.as_str() {
            "xml" | "vp" => self.import_peer(path),
            "json" if peer_json => self.import_peer(path),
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
                        self.follow_loaded();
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
        let (volume, spec, file, t, gpu_options) = (
            self.volume.clone(),
            self.volume_spec.clone(),
            path.to_string(),
            self.timestep,
            self.gpu_options,
        );
        let export = move || -> Result<String, String> {
            let p = &preset.params;
            let (img, how) = match crate::gpu::render(&gpu_options, &volume, t, p, w, h) {
                Ok((img, None)) => (img, "GPU".to_string()),
                Ok((img, Some(notice))) => (img, format!("GPU; {notice}")),
                Err(_) => match crate::distributed::serial::render(&volume, t, p, w, h)? {
                    (img, None) => (img, "CPU reference".to_string()),
                    (img, Some(note)) => (img, format!("CPU reference; {note}")),
                },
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
    pub(super) fn poll_screenshot(&mut self) {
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

    /// Whether a screenshot is being exported.
    pub fn exporting(&self) -> bool {
        self.shot_job.is_some()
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
                    .set_title("Load or import a preset")
                    .add_filter(
                        "presets, screenshots, Slicer's and ParaView's presets",
                        &["json", "png", "xml", "vp"],
                    )
                    .pick_file(),
                Dialog::SavePresetAs => d
                    .set_title("Save the preset as")
                    .add_filter("presets", &["json"])
                    .set_file_name(preset_name)
                    .save_file(),
                Dialog::Export(f) => d
                    .set_title("Export the preset")
                    .add_filter(f.extension(), &[f.extension()])
                    .set_file_name(format!("{}.{}", preset_name.trim_end_matches(".json"), f.extension()))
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
            Dialog::Export(f) => {
                let path = if path.extension().is_none() {
                    path.with_extension(f.extension())
                } else {
                    path
                };
                self.export_peer(f, &path);
            }
        }
    }

    pub(super) fn poll_dialog(&mut self) {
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
}

/// A volume read by the loader, with what the studio shows beside it.
pub(super) struct Opened {
    volume: Volume,
    histogram: crate::volume::histogram::Histogram,
    /// The folder's DICOM series where it holds several (the top bar's Series menu).
    series: Vec<crate::volume::io::dicom::SeriesInfo>,
    /// The series asked for, if one was.
    chosen: Option<String>,
}

impl Opened {
    /// A volume as read, made ready to install: reoriented to RAS, with its histogram.
    fn of(v: Volume, series: Vec<crate::volume::io::dicom::SeriesInfo>, chosen: Option<String>) -> Opened {
        let volume = v.reoriented_to_ras();
        let histogram = crate::volume::histogram::histogram_1d(&volume, 0, 256);
        Opened {
            volume,
            histogram,
            series,
            chosen,
        }
    }
}

/// The DICOM series `spec` (a folder, or a file in one) offers to choose from: empty unless there
/// are several.
pub(super) fn series_choices(spec: &str) -> Vec<crate::volume::io::dicom::SeriesInfo> {
    let path = std::path::Path::new(spec);
    if !(path.is_dir() || crate::volume::io::dicom::is_dicom(path)) {
        return Vec::new();
    }
    let all = crate::volume::dicom_series(spec).unwrap_or_default();
    if all.len() > 1 {
        all
    } else {
        Vec::new()
    }
}
