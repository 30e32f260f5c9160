//! The spectrum over time, in the contour spectrum tab of a 4D volume: every timestep's spectrum
//! as an isovalue × time heat map of A, V, G or β₀ on a linear or log colour scale, computed in
//! the background with progress and cached per volume; a click on a cell shows that timestep and
//! places a transfer-function feature at that isovalue.

use super::StudioApp;
use crate::spectrum::time::{heat, Quantity, TimeSeriesJob};
use crate::spectrum::Spectrum;
use crate::volume::Volume;
use eframe::egui;
use std::sync::{Arc, Weak};

/// The heat map's settings and state.
#[derive(Default)]
pub struct HeatView {
    /// The tab shows the heat map instead of one timestep's curves.
    pub on: bool,
    pub quantity: Quantity,
    /// A log colour scale (decades from the smallest positive value).
    pub log: bool,
    /// The job under way, and the volume it is of.
    job: Option<(Weak<Volume>, TimeSeriesJob)>,
    /// Finished spectra per volume (by identity): geometry, and with components.
    cache: Vec<(Weak<Volume>, bool, Arc<Vec<Spectrum>>)>,
    /// Counting components over time was cancelled for this volume.
    components_cancelled: Option<Weak<Volume>>,
    /// The spectra shown.
    pub spectra: Option<Arc<Vec<Spectrum>>>,
    /// Where the map was drawn last frame.
    pub rect: Option<egui::Rect>,
    /// The map's texture and what it shows (spectra, quantity, log).
    texture: Option<((usize, Quantity, bool), egui::TextureHandle)>,
}

impl HeatView {
    fn cached(&self, v: &Arc<Volume>, components: bool) -> Option<Arc<Vec<Spectrum>>> {
        self.cache
            .iter()
            .find(|(w, c, _)| *c == components && w.upgrade().is_some_and(|w| Arc::ptr_eq(&w, v)))
            .map(|e| e.2.clone())
    }

    /// The job's volume is `v`.
    fn job_of(&self, v: &Arc<Volume>) -> bool {
        self.job
            .as_ref()
            .is_some_and(|(w, _)| w.upgrade().is_some_and(|w| Arc::ptr_eq(&w, v)))
    }
}

impl StudioApp {
    /// Starts, polls and caches the spectra over time of the volume shown.
    pub fn poll_heat(&mut self) {
        let v = self.volume.clone();
        let h = &mut self.heat;
        if h.job.is_some() && !h.job_of(&v) {
            h.job = None; // another volume's: dropping cancels it
        }
        if let Some((_, job)) = &mut h.job {
            if let Some(r) = job.try_take() {
                let components = job.components;
                h.job = None;
                match r {
                    Ok(s) => {
                        h.cache.retain(|(w, ..)| w.strong_count() > 0);
                        h.cache.push((Arc::downgrade(&v), components, Arc::new(s)));
                    }
                    Err(crate::spectrum::SpectrumError::Cancelled) => {
                        if components {
                            h.components_cancelled = Some(Arc::downgrade(&v));
                        }
                    }
                    Err(e) => self.error = Some(format!("contour spectrum over time: {e}")),
                }
            }
        }
        let h = &mut self.heat;
        let full = h.cached(&v, true);
        let geometry = h.cached(&v, false);
        h.spectra = full.clone().or(geometry.clone());
        if h.job.is_some() {
            return;
        }
        let cancelled = h
            .components_cancelled
            .as_ref()
            .is_some_and(|w| w.upgrade().is_some_and(|w| Arc::ptr_eq(&w, &v)));
        match (geometry, full) {
            (None, None) => {
                h.job = Some((
                    Arc::downgrade(&v),
                    TimeSeriesJob::spawn(v.clone(), Self::spectrum_params()),
                ));
            }
            (Some(g), None) if h.quantity == Quantity::Components && !cancelled => {
                h.job = Some((Arc::downgrade(&v), TimeSeriesJob::spawn_components(v.clone(), g)));
            }
            _ => {}
        }
    }

    /// The quantity and the scale, beside the "over time" switch.
    pub(super) fn heat_controls_ui(&mut self, ui: &mut egui::Ui) {
        for q in Quantity::ALL {
            if ui.selectable_label(self.heat.quantity == q, q.label()).clicked() {
                self.heat.quantity = q;
                if q == Quantity::Components {
                    self.heat.components_cancelled = None;
                }
            }
        }
        ui.checkbox(&mut self.heat.log, "log scale");
    }

    /// The heat map: progress while it is computed, then the map with a read-out of the cell under
    /// the pointer; a click shows that timestep and places a feature at that isovalue.
    pub(super) fn heat_ui(&mut self, ui: &mut egui::Ui) {
        self.poll_heat();
        let n = self.volume.timesteps;
        if let Some((_, job)) = &self.heat.job {
            let what = if job.components {
                "counting components of every timestep"
            } else {
                "computing the spectrum of every timestep"
            };
            ui.horizontal(|ui| {
                ui.add(
                    egui::ProgressBar::new(job.progress())
                        .desired_width(260.0)
                        .text(format!("{what}… {} of {n}", job.timesteps_done())),
                );
                if ui.button("Cancel").clicked() {
                    job.cancel();
                }
            });
            ui.ctx().request_repaint_after(super::PROGRESS_REPAINT);
        }
        let Some(spectra) = self.heat.spectra.clone() else {
            return;
        };
        let q = self.heat.quantity;
        let Some(map) = heat(&spectra, q, self.heat.log) else {
            if self.heat.job.is_none() {
                ui.label("β₀ is not counted: choose it again to count the components of every timestep");
            }
            return;
        };
        let ws = &spectra[0].isovalues;
        let key = (Arc::as_ptr(&spectra) as usize, q, self.heat.log);
        if self.heat.texture.as_ref().is_none_or(|(k, _)| *k != key) {
            let cmap =
                crate::transfer::colormap::by_name("viridis").unwrap_or(crate::transfer::colormap::default_map());
            let mut rgb = Vec::with_capacity(3 * map.k * map.timesteps);
            // Row 0 of the image is the last timestep: time runs up the map.
            for r in 0..map.timesteps {
                let t = map.timesteps - 1 - r;
                for i in 0..map.k {
                    let c = map.cells[t * map.k + i];
                    let px = if c.is_nan() {
                        [40, 40, 40]
                    } else {
                        cmap.at(c).map(|x| (srgb(x) * 255.0).round().clamp(0.0, 255.0) as u8)
                    };
                    rgb.extend(px);
                }
            }
            let image = egui::ColorImage::from_rgb([map.k, map.timesteps], &rgb);
            let tex = ui
                .ctx()
                .load_texture("spectrum over time", image, egui::TextureOptions::NEAREST);
            self.heat.texture = Some((key, tex));
        }
        let tex = self.heat.texture.as_ref().expect("made above").1.id();
        let scale = if self.heat.log {
            format!("log scale {} … {}", show(map.lo), show(map.hi))
        } else {
            format!("0 … {}", show(map.hi))
        };
        let hover_id = egui::Id::unique("heat-hover");
        let hovered: Option<(usize, usize)> = ui.ctx().data(|d| d.get_temp(hover_id)).flatten();
        ui.label(match hovered {
            Some((t, i)) => {
                let v = q.of(&spectra[t]).map(|v| show(v[i])).unwrap_or_default();
                format!(
                    "t = {t} · w = {} · {} = {v} · click: show timestep {t} and place a feature at w",
                    show(ws[i]),
                    q.label()
                )
            }
            None => format!(
                "{} over isovalue (across) and timestep (up), {scale}; hover to read, click to place",
                q.label()
            ),
        });
        // The isovalue axis's ends above the map, so that the map takes the height left and
        // the panel keeps its size.
        ui.horizontal(|ui| {
            ui.label(format!("w = {}", show(ws[0])));
            ui.with_layout(egui::Layout::right_to_left(egui::Align::Center), |ui| {
                ui.label(format!(
                    "w = {} · t = 0 at the bottom, {} at the top",
                    show(ws[ws.len() - 1]),
                    n - 1
                ));
            });
        });
        let size = ui.available_size();
        let (rect, resp) = ui.allocate_exact_size(size.max(egui::vec2(64.0, 32.0)), egui::Sense::click());
        let painter = ui.painter_at(rect);
        painter.image(
            tex,
            rect,
            egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
            egui::Color32::WHITE,
        );
        // The timestep shown, outlined.
        let row_h = rect.height() / n as f32;
        let y = rect.bottom() - (self.timestep as f32 + 1.0) * row_h;
        painter.rect_stroke(
            egui::Rect::from_min_size(egui::pos2(rect.left(), y), egui::vec2(rect.width(), row_h)),
            0.0,
            egui::Stroke::new(1.5, egui::Color32::WHITE),
            egui::StrokeKind::Inside,
        );
        let cell = |p: egui::Pos2| -> (usize, usize) {
            let i = (((p.x - rect.left()) / rect.width() * map.k as f32) as usize).min(map.k - 1);
            let r = (((p.y - rect.top()) / rect.height() * n as f32) as usize).min(n - 1);
            (n - 1 - r, i)
        };
        let under = resp.hover_pos().map(cell);
        ui.ctx().data_mut(|d| d.insert_temp(hover_id, under));
        self.heat.rect = Some(rect);
        if let Some((t, i)) = resp.clicked().then(|| resp.interact_pointer_pos().map(cell)).flatten() {
            self.timestep = t;
            self.place_feature(ws[i], 0.6);
            self.status = format!("timestep {t}; opacity feature placed at isovalue {}", show(ws[i]));
        }
    }
}

/// The sRGB encoding of a linear colour channel (IEC 61966-2-1), as the map's colours show.
fn srgb(c: f64) -> f64 {
    let c = c.clamp(0.0, 1.0);
    if c <= 0.0031308 {
        12.92 * c
    } else {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    }
}

fn show(v: f64) -> String {
    crate::design::fit::show(v)
}
