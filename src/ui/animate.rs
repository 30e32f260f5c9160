//! File ▸ Animation…: a turntable, a camera path through views the user adds, a sweep of a
//! preset field, or a 4D volume's timesteps, exported in the background at the preset's full
//! quality ([`crate::animation::export`]) with a progress bar, the time left and Cancel; the view
//! stays usable meanwhile.

use super::*;
use crate::animation::{Animation, Motion, Output};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// What the animation moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Turntable,
    Path,
    Sweep,
    Timesteps,
}

/// The dialog's settings.
#[derive(Clone, Debug, PartialEq)]
pub struct AnimSettings {
    pub path: String,
    pub kind: Kind,
    pub frames: usize,
    pub width: usize,
    pub height: usize,
    pub fps: f64,
    pub degrees: f64,
    /// The camera path's views, added from the view one at a time.
    pub views: Vec<crate::render::params::Camera>,
    pub field: String,
    pub from: f64,
    pub to: f64,
}

impl Default for AnimSettings {
    fn default() -> Self {
        AnimSettings {
            path: "turntable.gif".into(),
            kind: Kind::Turntable,
            frames: 72,
            width: 640,
            height: 480,
            fps: 24.0,
            degrees: 360.0,
            views: Vec::new(),
            field: "optics.isovalue".into(),
            from: 0.2,
            to: 0.8,
        }
    }
}

/// An export running in the background.
pub struct AnimJob {
    pub path: String,
    pub done: Arc<AtomicUsize>,
    pub total: usize,
    pub cancel: Arc<AtomicBool>,
    pub started: std::time::Instant,
    pub rx: mpsc::Receiver<Result<String, String>>,
}

impl AnimSettings {
    pub fn animation(&self) -> Animation {
        let motion = match self.kind {
            Kind::Turntable => Motion::Turntable {
                axis: None,
                degrees: self.degrees,
            },
            Kind::Path => Motion::Path(self.views.clone()),
            Kind::Sweep => Motion::Sweep {
                field: self.field.clone(),
                from: self.from,
                to: self.to,
            },
            Kind::Timesteps => Motion::Timesteps,
        };
        Animation {
            motion,
            frames: self.frames,
        }
    }
}

/// The File menu's Animation… submenu.
pub(super) fn animation_menu_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let a = &mut app.anim;
    ui.horizontal(|ui| {
        let l = ui.label("file");
        ui.add(egui::TextEdit::singleline(&mut a.path).desired_width(200.0))
            .labelled_by(l.id)
            .on_hover_text(
                "a folder (ending in /) for numbered PNGs, or .gif, .png (animated), .mp4 or .webm (with ffmpeg)",
            );
    });
    ui.horizontal(|ui| {
        ui.radio_value(&mut a.kind, Kind::Turntable, "turntable");
        ui.radio_value(&mut a.kind, Kind::Path, "camera path");
        ui.radio_value(&mut a.kind, Kind::Sweep, "sweep");
        ui.add_enabled_ui(app.volume.timesteps > 1, |ui| {
            ui.radio_value(&mut a.kind, Kind::Timesteps, "timesteps")
        });
    });
    match a.kind {
        Kind::Turntable => {
            ui.add(
                egui::DragValue::new(&mut a.degrees)
                    .range(-3600.0..=3600.0)
                    .suffix("° about the view-up axis"),
            );
        }
        Kind::Path => {
            ui.label(format!("{} views (the path runs through them in order)", a.views.len()));
            ui.horizontal(|ui| {
                if ui.button("add the current view").clicked() {
                    a.views.push(app.preset.params.camera.clone());
                }
                if ui
                    .add_enabled(!a.views.is_empty(), egui::Button::new("clear"))
                    .clicked()
                {
                    a.views.clear();
                }
            });
        }
        Kind::Sweep => {
            ui.horizontal(|ui| {
                let l = ui.label("field");
                ui.add(egui::TextEdit::singleline(&mut a.field).desired_width(200.0))
                    .labelled_by(l.id)
                    .on_hover_text(
                        "a numeric preset field by dotted path, e.g. optics.isovalue or transfer.one_d.opacity.2.value",
                    );
            });
            ui.horizontal(|ui| {
                ui.label("from");
                ui.add(egui::DragValue::new(&mut a.from).speed(0.01));
                ui.label("to");
                ui.add(egui::DragValue::new(&mut a.to).speed(0.01));
            });
        }
        Kind::Timesteps => {
            ui.label(format!("{} timesteps, one frame each", app.volume.timesteps));
        }
    }
    ui.add_enabled_ui(a.kind != Kind::Timesteps, |ui| {
        ui.add(
            egui::DragValue::new(&mut a.frames)
                .range(1..=crate::animation::MAX_FRAMES)
                .suffix(" frames"),
        );
    });
    ui.horizontal(|ui| {
        ui.add(
            egui::DragValue::new(&mut a.width)
                .range(1..=super::MAX_SHOT_EDGE)
                .suffix(" px"),
        );
        ui.label("×");
        ui.add(
            egui::DragValue::new(&mut a.height)
                .range(1..=super::MAX_SHOT_EDGE)
                .suffix(" px"),
        );
        ui.add(egui::DragValue::new(&mut a.fps).range(1.0..=240.0).suffix(" fps"));
    });
    if ui
        .button("Export animation")
        .on_hover_text(
            "rendered in the background at the preset's full quality; each PNG of a sequence carries its preset",
        )
        .clicked()
    {
        app.start_animation();
        ui.close();
    }
}

impl StudioApp {
    /// Starts exporting the animation the dialog describes, off the window's thread.
    pub fn start_animation(&mut self) {
        let s = self.anim.clone();
        let anim = s.animation();
        if let Err(e) = anim.check(&self.preset, &self.volume) {
            self.error = Some(format!("animation: {e}"));
            return;
        }
        let out = match Output::of(std::path::Path::new(&s.path)) {
            Ok(o) => o,
            Err(e) => {
                self.error = Some(e.to_string());
                return;
            }
        };
        let (preset, volume, spec, gpu) = (
            self.preset.clone(),
            self.volume.clone(),
            self.volume_spec.clone(),
            self.gpu_options,
        );
        let done = Arc::new(AtomicUsize::new(0));
        let cancel = Arc::new(AtomicBool::new(false));
        let total = anim.frame_count(&volume);
        let (tx, rx) = mpsc::channel();
        let (d, c) = (done.clone(), cancel.clone());
        let path = s.path.clone();
        let run = move || {
            let r = crate::animation::export(
                &anim,
                &preset,
                &volume,
                &spec,
                (s.width, s.height),
                s.fps,
                out,
                Some(&gpu),
                &c,
                &mut |n, _| d.store(n, Ordering::Relaxed),
            );
            let _ = tx.send(match r {
                Ok(p) => Ok(format!(
                    "saved {} ({total} frames, {}×{})",
                    p.display(),
                    s.width,
                    s.height
                )),
                Err(crate::animation::AnimationError::Cancelled) => Ok(format!("{path}: cancelled, nothing written")),
                Err(e) => Err(format!("animation: {e}")),
            });
        };
        match std::thread::Builder::new().name("animation".into()).spawn(run) {
            Ok(_) => {
                self.status = format!("exporting {} ({total} frames)…", self.anim.path);
                self.anim_job = Some(AnimJob {
                    path: self.anim.path.clone(),
                    done,
                    total,
                    cancel,
                    started: std::time::Instant::now(),
                    rx,
                });
            }
            Err(e) => self.error = Some(format!("{}: could not start the export: {e}", self.anim.path)),
        }
    }

    /// The export's progress window (progress, time left, Cancel), and its result when it ends.
    pub(super) fn animation_progress_ui(&mut self, ctx: &egui::Context) {
        let Some(job) = &self.anim_job else { return };
        match job.rx.try_recv() {
            Ok(Ok(m)) => {
                self.status = m;
                self.anim_job = None;
                return;
            }
            Ok(Err(e)) => {
                self.error = Some(e);
                self.anim_job = None;
                return;
            }
            Err(mpsc::TryRecvError::Disconnected) => {
                self.error = Some(format!("{}: the export stopped without a result", job.path));
                self.anim_job = None;
                return;
            }
            Err(mpsc::TryRecvError::Empty) => {}
        }
        let done = job.done.load(Ordering::Relaxed);
        let elapsed = job.started.elapsed().as_secs_f64();
        let left = if done > 0 {
            format!("about {:.0} s left", elapsed / done as f64 * (job.total - done) as f64)
        } else {
            "starting…".into()
        };
        let mut cancel = false;
        egui::Window::new("Exporting animation")
            .collapsible(false)
            .resizable(false)
            .anchor(egui::Align2::RIGHT_BOTTOM, [-12.0, -12.0])
            .show(ctx, |ui| {
                ui.label(&job.path);
                ui.add(
                    egui::ProgressBar::new(done as f32 / job.total.max(1) as f32)
                        .text(format!("frame {done} of {} · {left}", job.total)),
                );
                cancel = ui.button("Cancel").clicked();
            });
        if cancel {
            job.cancel.store(true, Ordering::Relaxed);
        }
        ctx.request_repaint_after(PROGRESS_REPAINT);
    }
}
