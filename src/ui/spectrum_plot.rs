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
        self.poll_spectrum();
        let plot = SpectrumPlot {
            spectrum: self.spectrum.as_ref(),
            job: self.spectrum_job.as_ref(),
            components_job: self.components_job.as_ref(),
            components_cancelled: &mut self.components_cancelled,
            curves: &mut self.spectrum_curves,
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
/// again), and which curves are on.
pub struct SpectrumPlot<'a> {
    pub spectrum: Option<&'a std::sync::Arc<Spectrum>>,
    pub job: Option<&'a SpectrumJob>,
    pub components_job: Option<&'a SpectrumJob>,
    pub components_cancelled: &'a mut bool,
    /// Area, volume below, gradient integral, components.
    pub curves: &'a mut [bool; 4],
}

impl SpectrumPlot<'_> {
    /// Area, volume below, gradient integral and — counted after them, cancellable — the
    /// isosurface's connected components against isovalue, each normalised to its maximum and
    /// switchable; hover shows the values. Returns the isovalue clicked, if any.
    pub fn ui(self, ui: &mut egui::Ui) -> Option<f64> {
        spectrum_ui(self, ui)
    }
}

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
        } else if *app.components_cancelled && ui.button("Count components").clicked() {
            *app.components_cancelled = false;
        }
        ui.label("— click to place an opacity feature at that isovalue");
    });
    let norm = |v: &[f64]| -> Vec<[f64; 2]> {
        let m = v.iter().cloned().fold(0.0, f64::max).max(1e-300);
        s.isovalues.iter().zip(v).map(|(w, y)| [*w, y / m]).collect()
    };
    let counts: Option<Vec<f64>> = s.components.as_ref().map(|c| c.iter().map(|&x| x as f64).collect());
    let mut curves = vec![
        (
            norm(&s.area),
            "area",
            egui::Color32::from_rgb(90, 170, 250),
            app.curves[0],
        ),
        (
            norm(&s.volume_below),
            "volume below",
            egui::Color32::from_rgb(120, 220, 120),
            app.curves[1],
        ),
        (
            norm(&s.gradient_integral),
            "gradient integral",
            egui::Color32::from_rgb(250, 120, 90),
            app.curves[2],
        ),
    ];
    if let Some(c) = &counts {
        curves.push((
            norm(c),
            "components",
            egui::Color32::from_rgb(200, 140, 240),
            app.curves[3],
        ));
    }
    let resp = egui_plot::Plot::new("spectrum")
        .height(ui.available_height().max(60.0))
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .include_y(0.0)
        .include_y(1.0)
        .label_formatter({
            let s = s.clone();
            move |pos| match pos {
                egui_plot::HoverPosition::NearDataPoint { plot_name, index, .. } => {
                    let i = (*index).min(s.isovalues.len().saturating_sub(1));
                    let w = s.isovalues[i];
                    Some(match *plot_name {
                        "components" => {
                            format!("components\nw = {w:.4}\n{}", s.components.as_ref().map_or(0, |c| c[i]))
                        }
                        "area" => format!("area\nw = {w:.4}\n{:.5}", s.area[i]),
                        "volume below" => format!("volume below\nw = {w:.4}\n{:.5}", s.volume_below[i]),
                        _ => format!("gradient integral\nw = {w:.4}\n{:.5}", s.gradient_integral[i]),
                    })
                }
                egui_plot::HoverPosition::Elsewhere { position } => Some(format!("w = {:.4}", position.x)),
            }
        })
        .show(ui, |pui| {
            for (pts, name, c, shown) in curves {
                if shown {
                    pui.line(egui_plot::Line::new(name, pts).color(c));
                }
            }
            pui.pointer_coordinate()
        });
    resp.response.clicked().then_some(resp.inner).flatten().map(|p| p.x)
}
