//! The contour spectrum tab: area, enclosed volume, gradient integral and component count per
//! isovalue (egui_plot), hover read-outs, and a click that places a feature at that isovalue.

use super::StudioApp;
use crate::spectrum::job::SpectrumJob;
use crate::spectrum::Spectrum;
use eframe::egui;

impl StudioApp {
    /// The Contour spectrum tab: the jobs polled, the plot, and a narrow opacity tent (or, with
    /// the 2D function on, a triangle widget) placed where the plot is clicked.
    pub(super) fn spectrum_tab_ui(&mut self, ui: &mut egui::Ui) {
        if self.volume.timesteps > 1 {
            ui.horizontal(|ui| {
                ui.checkbox(&mut self.heat.on, "over time")
                    .on_hover_text("every timestep's spectrum as an isovalue × time heat map");
                if self.heat.on {
                    self.heat_controls_ui(ui);
                }
            });
            if self.heat.on {
                self.heat_ui(ui);
                return;
            }
        }
        self.poll_spectrum();
        let plot = SpectrumPlot {
            spectrum: self.spectrum.as_ref(),
            job: self.spectrum_job.as_ref(),
            components_job: self.components_job.as_ref(),
            components_cancelled: &mut self.components_cancelled,
            components_over_budget: self.components_over_budget.as_deref(),
            curves: &mut self.spectrum_curves,
            opacity: &self.preset.params.transfer.one_d.opacity,
            transform: &mut self.spectrum_transform,
            area: &mut self.spectrum_lanes,
        };
        if let Some(w) = plot.ui(ui) {
            self.place_feature(w, 0.6);
            let what = if self.preset.params.transfer.kind == crate::render::params::TransferKind::TwoD {
                "2D triangle widget"
            } else {
                "opacity feature"
            };
            self.status = format!("{what} placed at isovalue {w:.4}");
        }
    }
}

/// The contour spectrum plot and what it shows: the spectrum once computed, the jobs computing it
/// (progress bars and Cancel), whether the component count was cancelled (a button starts it
/// again), which curves are on, and the current opacity function (drawn beneath them).
pub struct SpectrumPlot<'a> {
    pub spectrum: Option<&'a std::sync::Arc<Spectrum>>,
    pub job: Option<&'a SpectrumJob>,
    pub components_job: Option<&'a SpectrumJob>,
    pub components_cancelled: &'a mut bool,
    pub components_over_budget: Option<&'a str>,
    /// Area, volume below, gradient integral, components.
    pub curves: &'a mut [bool; 4],
    /// The 1D opacity points.
    pub opacity: &'a [crate::transfer::OpacityPoint],
    /// Where the opacity lane was drawn (screen ↔ isovalue), for tests and clicks.
    pub transform: &'a mut Option<egui_plot::PlotTransform>,
    /// Where the lanes were drawn, all together.
    pub area: &'a mut Option<egui::Rect>,
}

impl SpectrumPlot<'_> {
    /// Area, volume below, gradient integral and — counted after them, cancellable — the
    /// isosurface's connected components against isovalue, each in a lane of its own with its own
    /// axis, and the opacity function in a lane beneath; the lanes share the isovalue axis and
    /// the cursor, and a line above reads every curve at the isovalue under the pointer. Returns
    /// the isovalue clicked, if any.
    pub fn ui(self, ui: &mut egui::Ui) -> Option<f64> {
        spectrum_ui(self, ui)
    }
}

/// The width of every lane's value axis, so that the lanes' isovalue axes line up.
const Y_AXIS_WIDTH: f32 = 56.0;

fn spectrum_ui(app: SpectrumPlot, ui: &mut egui::Ui) -> Option<f64> {
    if let Some(job) = app.job {
        ui.add(egui::ProgressBar::new(job.progress()).text("computing the contour spectrum…"));
        if ui.button("Cancel spectrum").clicked() {
            job.cancel();
        }
        ui.ctx().request_repaint_after(super::PROGRESS_REPAINT);
        return None;
    }
    let s = app.spectrum?.clone();
    ui.horizontal(|ui| {
        ui.checkbox(&mut app.curves[0], "area A(w)");
        ui.checkbox(&mut app.curves[1], "volume below V(w)");
        ui.checkbox(&mut app.curves[2], "gradient integral G(w)");
        if let Some(job) = app.components_job {
            ui.add(
                egui::ProgressBar::new(job.progress())
                    .desired_width(140.0)
                    .text("counting components…"),
            );
            if ui.button("Cancel components").clicked() {
                job.cancel();
            }
            ui.ctx().request_repaint_after(super::PROGRESS_REPAINT);
        } else if s.components.is_some() {
            ui.checkbox(&mut app.curves[3], "components β₀(w)").on_hover_text(
                "connected components of the isosurface {f = w}, from the contour tree's join and split sweeps",
            );
        } else if *app.components_cancelled {
            let b = match app.components_over_budget {
                Some(why) => ui
                    .button("Count components (over the memory budget)")
                    .on_hover_text(format!("not counted by itself: {why}")),
                None => ui.button("Count components"),
            };
            if b.clicked() {
                *app.components_cancelled = false;
            }
        }
        ui.label("— click to place an opacity feature at that isovalue");
    });
    let n = s.isovalues.len();
    let (lo, hi) = match (s.isovalues.first(), s.isovalues.last()) {
        (Some(&a), Some(&b)) if b > a => (a, b),
        (Some(&a), _) => (a - 0.5, a + 0.5),
        _ => return None,
    };
    // The isovalue under the pointer, from last frame's lanes (egui_plot links the cursor).
    let hover_id = egui::Id::unique("spectrum-hover");
    let hovered: Option<f64> = ui.ctx().data(|d| d.get_temp(hover_id)).flatten();
    let index = |w: f64| (((w - lo) / (hi - lo) * (n - 1) as f64).round().max(0.0) as usize).min(n - 1);
    ui.label(match hovered {
        Some(w) => {
            let i = index(w);
            let comps = s
                .components
                .as_ref()
                .map(|c| format!(" · β₀ = {}", c[i]))
                .unwrap_or_default();
            format!(
                "w = {} · A = {} · V = {} · G = {}{comps} · opacity = {:.3}",
                show(s.isovalues[i]),
                show(s.area[i]),
                show(s.volume_below[i]),
                show(s.gradient_integral[i]),
                crate::transfer::opacity_at(app.opacity, w)
            )
        }
        None => "hover for A, V, G and β₀ at an isovalue".to_string(),
    });
    let counts: Option<Vec<f64>> = s.components.as_ref().map(|c| c.iter().map(|&x| x as f64).collect());
    let series = |v: &[f64]| -> Vec<[f64; 2]> { s.isovalues.iter().zip(v).map(|(w, y)| [*w, *y]).collect() };
    let mut lanes: Vec<(Vec<[f64; 2]>, &str, egui::Color32)> = Vec::new();
    let shown = *app.curves;
    if shown[0] {
        lanes.push((series(&s.area), "area A", egui::Color32::from_rgb(90, 170, 250)));
    }
    if shown[1] {
        lanes.push((
            series(&s.volume_below),
            "volume below V",
            egui::Color32::from_rgb(120, 220, 120),
        ));
    }
    if shown[2] {
        lanes.push((
            series(&s.gradient_integral),
            "gradient integral G",
            egui::Color32::from_rgb(250, 120, 90),
        ));
    }
    if let (Some(c), true) = (&counts, shown[3]) {
        lanes.push((series(c), "components β₀", egui::Color32::from_rgb(200, 140, 240)));
    }
    let total = lanes.len() + 1;
    let gap = ui.spacing().item_spacing.y;
    let lane_h = ((ui.available_height() - gap * total as f32) / total as f32).max(36.0);
    let group = egui::Id::unique("spectrum-lanes");
    let mut clicked = None;
    let mut pointer = None;
    let mut area: Option<egui::Rect> = None;
    let mut lane = |ui: &mut egui::Ui, name: &str, last: bool, build: &mut dyn FnMut(&mut egui_plot::PlotUi)| {
        let resp = egui_plot::Plot::new(("spectrum", name.to_string()))
            .height(lane_h)
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
            .allow_boxed_zoom(false)
            .allow_double_click_reset(false)
            .show_x(false)
            .show_y(false)
            .default_x_bounds(lo, hi)
            .include_y(0.0)
            .y_axis_min_width(Y_AXIS_WIDTH)
            .y_axis_formatter(|m, _| compact(m.value))
            .show_axes([last, true])
            .link_axis(group, [true, false])
            .link_cursor(group, [true, false])
            .legend(egui_plot::Legend::default().position(egui_plot::Corner::LeftTop))
            .show(ui, |pui| {
                build(pui);
                pui.pointer_coordinate()
            });
        if let Some(p) = resp.inner {
            pointer = Some(p.x);
        }
        if resp.response.clicked() {
            clicked = resp.inner.map(|p| p.x);
        }
        let r = resp.response.rect;
        area = Some(area.map_or(r, |a| a.union(r)));
        resp.transform
    };
    for (pts, name, c) in lanes {
        lane(ui, name, false, &mut |pui| {
            pui.line(egui_plot::Line::new(name, pts.clone()).color(c))
        });
    }
    // The opacity function beneath, over the same isovalues: where a click would add a tent.
    let mut op: Vec<[f64; 2]> = app.opacity.iter().map(|q| [q.value, q.opacity]).collect();
    if let (Some(f), Some(l)) = (op.first().copied(), op.last().copied()) {
        op.insert(0, [lo.min(f[0]), f[1]]);
        op.push([hi.max(l[0]), l[1]]);
    }
    let t = lane(ui, "opacity", true, &mut |pui| {
        pui.line(
            egui_plot::Line::new("opacity", op.clone())
                .color(egui::Color32::from_rgb(240, 170, 60))
                .fill(0.0),
        );
    });
    *app.transform = Some(t);
    *app.area = area;
    ui.ctx().data_mut(|d| d.insert_temp(hover_id, pointer));
    clicked
}

/// An axis label short enough for [`Y_AXIS_WIDTH`] (so that the lanes' isovalue axes line
/// up whatever their values): `1e7`, `2.5e-3`, `340`, `0.25`.
fn compact(v: f64) -> String {
    if v == 0.0 {
        "0".into()
    } else if v.abs() >= 1e4 || v.abs() < 1e-2 {
        format!("{v:.0e}")
    } else {
        let s = format!("{v:.2}");
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    }
}

/// A number for the read-out: four significant digits.
fn show(v: f64) -> String {
    crate::design::fit::show(v)
}
