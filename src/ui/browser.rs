//! The preset browser: every preset in the shipped `presets/` folder and in the user's own
//! folder, each with a thumbnail of what it does to the current volume, or to the volume it names
//! (rendered in the background, on the GPU where the preset runs there, else the CPU reference). A click loads
//! the preset (one undo step); the current preset can be saved into the user's folder.

use super::StudioApp;
use crate::preset::Preset;
use crate::render::Image;
use crate::volume::Volume;
use eframe::egui;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};

/// Thumbnail edge in pixels.
pub const THUMB: usize = 96;
/// Thumbnails per row.
const COLUMNS: usize = 6;
/// Monte Carlo samples per pixel at most in a thumbnail (multiple scattering is costly).
const THUMB_SPP: u32 = 4;

/// The thumbnails' worker: its results by file, and its stop flag.
type ThumbnailJob = (mpsc::Receiver<(PathBuf, Image)>, Arc<AtomicBool>);

/// The browser's groups.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Group {
    /// The shipped presets (the `presets/` folder, else those built into the binary).
    Shipped,
    /// The user's own.
    Mine,
    /// Converted from 3D Slicer's and ParaView's presets.
    Imported,
}

/// One preset file.
#[derive(Clone, Debug)]
pub struct Entry {
    /// The file, or `builtin:NAME.json` for a preset built into the binary.
    pub path: PathBuf,
    pub group: Group,
    /// The preset, or why it did not load (named by file and field).
    pub preset: Result<Preset, String>,
}

/// The browser's window state.
#[derive(Default)]
pub struct Browser {
    pub open: bool,
    pub entries: Vec<Entry>,
    /// The shipped presets' folder (`presets/` in the working directory, else the source tree's).
    pub shipped_dir: Option<PathBuf>,
    /// The user's presets folder (beside the studio's state file).
    pub user_dir: Option<PathBuf>,
    /// The name to save the current preset under.
    pub name: String,
    /// Also open the volume a preset names when loading it.
    pub open_volume_too: bool,
    /// Render each thumbnail on the volume its preset names (where that opens) instead of the
    /// current volume.
    pub on_named: bool,
    /// Thumbnails by file, for the volume they were rendered on (by address).
    thumbs: HashMap<PathBuf, egui::TextureHandle>,
    thumbs_for: Option<(usize, bool)>,
    job: Option<ThumbnailJob>,
    /// How many thumbnails have arrived since the last scan.
    pub thumbnails: usize,
}

/// The `.json` files of `dir`, sorted by name.
fn presets_in(dir: &Path, group: Group) -> Vec<Entry> {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut paths: Vec<PathBuf> = rd
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e.eq_ignore_ascii_case("json")))
        .collect();
    paths.sort();
    paths
        .into_iter()
        .map(|path| Entry {
            preset: Preset::load(&path).map(|l| l.preset).map_err(|e| e.to_string()),
            path,
            group,
        })
        .collect()
}

impl Browser {
    /// The folders: `presets/` where the studio runs (else the source tree's), and `presets/`
    /// beside the state file.
    pub fn with_dirs(state_file: Option<&Path>) -> Browser {
        let shipped = [
            PathBuf::from("presets"),
            Path::new(env!("CARGO_MANIFEST_DIR")).join("presets"),
        ]
        .into_iter()
        .find(|d| d.is_dir());
        Browser {
            shipped_dir: shipped,
            user_dir: state_file.and_then(|p| p.parent()).map(|d| d.join("presets")),
            ..Browser::default()
        }
    }

    /// Where imported presets are kept: `imported/` in the user's folder.
    pub fn imported_dir(&self) -> Option<PathBuf> {
        self.user_dir.as_ref().map(|d| d.join("imported"))
    }

    /// Reads the folders again (the built-in presets where no `presets/` folder is found) and
    /// renders the thumbnails anew.
    pub fn rescan(&mut self) {
        self.entries.clear();
        match &self.shipped_dir {
            Some(d) => self.entries.extend(presets_in(d, Group::Shipped)),
            None => self
                .entries
                .extend(crate::preset::shipped::all().into_iter().map(|(path, preset)| Entry {
                    path: PathBuf::from(path),
                    group: Group::Shipped,
                    preset,
                })),
        }
        if let Some(d) = &self.user_dir {
            self.entries.extend(presets_in(d, Group::Mine));
        }
        if let Some(d) = self.imported_dir() {
            self.entries.extend(presets_in(&d, Group::Imported));
        }
        self.thumbs_for = None;
    }

    /// Starts rendering the thumbnails of every loaded entry on `volume` (cancelling a run in
    /// progress).
    fn start_thumbnails(&mut self, volume: &Arc<Volume>, gpu_options: crate::gpu::GpuOptions) {
        if let Some((_, cancel)) = self.job.take() {
            cancel.store(true, Ordering::Relaxed);
        }
        self.thumbs.clear();
        self.thumbnails = 0;
        self.thumbs_for = Some((Arc::as_ptr(volume) as usize, self.on_named));
        let on_named = self.on_named;
        let items: Vec<(PathBuf, Preset)> = self
            .entries
            .iter()
            .filter_map(|e| e.preset.as_ref().ok().map(|p| (e.path.clone(), p.clone())))
            .collect();
        let (tx, rx) = mpsc::channel();
        let cancel = Arc::new(AtomicBool::new(false));
        let stop = cancel.clone();
        let volume = volume.clone();
        std::thread::Builder::new()
            .name("volstudio-thumbnails".into())
            .spawn(move || {
                let gpu = crate::gpu::GpuContext::new(&gpu_options).ok();
                let mut rm = crate::gpu::RayMarcher::new();
                let mut named: HashMap<String, Option<Arc<Volume>>> = HashMap::new();
                // A prepared scene per volume, taking each preset's parameters in turn: the values,
                // the gradients (per estimator) and the GPU's textures are made once.
                let mut scenes: HashMap<usize, crate::render::scene::Scene> = HashMap::new();
                for (path, mut p) in items {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let own = p.volume.as_ref().filter(|_| on_named).and_then(|spec| {
                        named
                            .entry(spec.clone())
                            .or_insert_with(|| {
                                crate::volume::load(spec, &Default::default())
                                    .ok()
                                    .map(|v| Arc::new(v.reoriented_to_ras()))
                            })
                            .clone()
                    });
                    let volume = own.as_ref().unwrap_or(&volume);
                    p.params.optics.samples_per_pixel = p.params.optics.samples_per_pixel.min(THUMB_SPP);
                    p.params.transparent_background = false;
                    // As loading it would: the functions follow the volume's range.
                    crate::design::fit::follow(&mut p.params, volume);
                    let p = &p.params;
                    let on_gpu = gpu
                        .as_ref()
                        .filter(|_| crate::gpu::features::Features::of(p).is_ok())
                        .and_then(|ctx| {
                            let scene = match scenes.entry(Arc::as_ptr(volume) as usize) {
                                std::collections::hash_map::Entry::Occupied(e) => {
                                    let s = e.into_mut();
                                    s.set_params(volume, 0, p, THUMB, THUMB);
                                    s
                                }
                                std::collections::hash_map::Entry::Vacant(e) => {
                                    e.insert(crate::render::scene::Scene::new(volume, 0, p, THUMB, THUMB))
                                }
                            };
                            rm.render(ctx, scene, p, THUMB, THUMB).ok()
                        });
                    let img = on_gpu.unwrap_or_else(|| crate::render::cpu::render(volume, 0, p, THUMB, THUMB));
                    if tx.send((path, img)).is_err() {
                        return;
                    }
                }
            })
            .ok();
        self.job = Some((rx, cancel));
    }

    /// Takes the thumbnails that have arrived.
    fn poll(&mut self, ctx: &egui::Context) {
        let Some((rx, _)) = &self.job else { return };
        let mut done = false;
        loop {
            match rx.try_recv() {
                Ok((path, img)) => {
                    let rgba = img.to_rgba8();
                    let image = egui::ColorImage::from_rgba_unmultiplied([img.width, img.height], &rgba);
                    let t = ctx.load_texture(format!("thumb {}", path.display()), image, egui::TextureOptions::LINEAR);
                    self.thumbs.insert(path, t);
                    self.thumbnails += 1;
                }
                Err(mpsc::TryRecvError::Empty) => break,
                Err(mpsc::TryRecvError::Disconnected) => {
                    done = true;
                    break;
                }
            }
        }
        if done {
            self.job = None;
        } else {
            ctx.request_repaint_after(super::PROGRESS_REPAINT);
        }
    }
}

/// The browser window (when open).
pub fn browser_ui(app: &mut StudioApp, ctx: &egui::Context) {
    if !app.browser.open {
        if let Some((_, cancel)) = app.browser.job.take() {
            cancel.store(true, Ordering::Relaxed);
            app.browser.thumbs_for = None;
        }
        return;
    }
    if app.browser.thumbs_for != Some((Arc::as_ptr(&app.volume) as usize, app.browser.on_named)) {
        let v = app.volume.clone();
        app.browser.start_thumbnails(&v, app.gpu_options);
    }
    app.browser.poll(ctx);
    let mut open = true;
    let mut load: Option<(PathBuf, Option<String>)> = None;
    let mut save: Option<PathBuf> = None;
    let mut rescan = false;
    let b = &mut app.browser;
    egui::Window::new("Preset browser")
        .open(&mut open)
        .default_size([620.0, 560.0])
        .show(ctx, |ui| {
            ui.horizontal(|ui| {
                ui.label("thumbnails on");
                ui.radio_value(
                    &mut b.on_named,
                    false,
                    format!("the current volume ({})", app.volume_spec),
                );
                ui.radio_value(&mut b.on_named, true, "the volume each preset names");
            });
            ui.label("Click a thumbnail to load its preset (one undo step).");
            ui.horizontal(|ui| {
                ui.checkbox(&mut b.open_volume_too, "also open the volume a preset names");
                if ui.button("Rescan").clicked() {
                    rescan = true;
                }
            });
            ui.horizontal(|ui| {
                let l = ui.label("save the current preset to my presets as");
                ui.add(
                    egui::TextEdit::singleline(&mut b.name)
                        .desired_width(160.0)
                        .hint_text("name"),
                )
                .labelled_by(l.id);
                let valid = !b.name.trim().is_empty() && !b.name.contains(['/', '\\']) && b.user_dir.is_some();
                if ui.add_enabled(valid, egui::Button::new("Save to my presets")).clicked() {
                    let name = b.name.trim().trim_end_matches(".json");
                    save = b.user_dir.as_ref().map(|d| d.join(format!("{name}.json")));
                }
            });
            ui.separator();
            egui::ScrollArea::vertical().show(ui, |ui| {
                let imported = b.imported_dir();
                for (group, heading) in [
                    (
                        Group::Shipped,
                        Some(b.shipped_dir.as_ref().map_or_else(
                            || "Shipped (built in)".to_string(),
                            |d| format!("Shipped ({})", d.display()),
                        )),
                    ),
                    (Group::Mine, b.user_dir.as_ref().map(|d| format!("Mine ({})", d.display()))),
                    (
                        Group::Imported,
                        imported.as_ref().map(|d| format!("Imported from 3D Slicer and ParaView ({})", d.display())),
                    ),
                ] {
                    let Some(heading) = heading else { continue };
                    ui.strong(heading);
                    let entries: Vec<&Entry> = b.entries.iter().filter(|e| e.group == group).collect();
                    if entries.is_empty() {
                        ui.label(match group {
                            Group::Mine => "none yet: save one above",
                            Group::Imported => "none yet: drop a Slicer presets.xml or .vp, or a ParaView colour-map .json, on the window",
                            Group::Shipped => "none",
                        });
                    }
                    for row in entries.chunks(COLUMNS) {
                        ui.horizontal(|ui| {
                            for e in row {
                                let stem = e
                                    .path
                                    .file_stem()
                                    .map(|s| s.to_string_lossy().to_string())
                                    .unwrap_or_default();
                                ui.vertical(|ui| {
                                    ui.set_width(THUMB as f32 + 8.0);
                                    match &e.preset {
                                        Ok(p) => {
                                            let size = egui::vec2(THUMB as f32, THUMB as f32);
                                            let button = match b.thumbs.get(&e.path) {
                                                Some(t) => egui::Button::image(egui::Image::new((t.id(), size))),
                                                None => egui::Button::new("rendering…").min_size(size),
                                            };
                                            let tip = format!(
                                                "{}\n{}{}",
                                                p.name,
                                                p.description,
                                                p.volume
                                                    .as_ref()
                                                    .map(|v| format!("\nmade for {v}"))
                                                    .unwrap_or_default()
                                            );
                                            if ui.add(button).on_hover_text(tip).clicked() {
                                                load = Some((e.path.clone(), p.volume.clone()));
                                            }
                                        }
                                        Err(err) => {
                                            ui.add_sized(
                                                [THUMB as f32, THUMB as f32],
                                                egui::Label::new(
                                                    egui::RichText::new("does not load")
                                                        .color(egui::Color32::from_rgb(220, 60, 60)),
                                                ),
                                            )
                                            .on_hover_text(err);
                                        }
                                    }
                                    // The name loads the preset as the thumbnail does.
                                    if ui
                                        .add(
                                            egui::Label::new(egui::RichText::new(stem).small())
                                                .truncate()
                                                .sense(egui::Sense::click()),
                                        )
                                        .clicked()
                                    {
                                        if let Ok(p) = &e.preset {
                                            load = Some((e.path.clone(), p.volume.clone()));
                                        }
                                    }
                                });
                            }
                        });
                    }
                    ui.add_space(8.0);
                }
            });
        });
    app.browser.open = open;
    if let Some((path, volume)) = load {
        if app.browser.open_volume_too {
            if let Some(v) = volume.filter(|v| *v != app.volume_spec) {
                app.volume_path = v.clone();
                app.open_volume(&v);
            }
        }
        app.load_preset(&path.display().to_string());
    }
    if let Some(path) = save {
        if let Some(d) = path.parent() {
            if let Err(e) = std::fs::create_dir_all(d) {
                app.error = Some(format!("{}: {e}", d.display()));
                return;
            }
        }
        app.save_preset(&path.display().to_string());
        rescan = true;
    }
    if rescan {
        app.browser.rescan();
    }
}
