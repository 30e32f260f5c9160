//! The contour spectrum tab: area, enclosed volume, gradient integral and component count per
//! isovalue (egui_plot), hover read-outs, and a click that places a feature at that isovalue.

use super::StudioApp;
use eframe::egui;

/// The opacity curve over the log histogram: click to add a point, drag to move the nearest,
/// right-click to delete it.
/// The contour spectrum of the volume (computed in the background with a progress bar): area,
/// volume below, gradient integral and — counted after them, cancellable — the isosurface's
/// connected components against isovalue, each normalised to its maximum and switchable; hover
/// shows the values; a click places a narrow opacity tent at that isovalue.
pub fn spectrum_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    app.poll_spectrum();
    if let Some(job) = &app.spectrum_job {
        ui.add(egui::ProgressBar::new(job.progress()).text("computing the contour spectrum…"));
        if ui.button("Cancel spectrum").clicked() {
            job.cancel();
        }
        ui.ctx().request_repaint_after(super::PROGRESS_REPAINT);
        return;
    }
    let Some(s) = app.spectrum.clone() else { return };
    ui.horizontal(|ui| {
        ui.checkbox(&mut app.spectrum_curves[0], "area A(w)");
        ui.checkbox(&mut app.spectrum_curves[1], "volume below V(w)");
        ui.checkbox(&mut app.spectrum_curves[2], "gradient integral G(w)");
        if let Some(job) = &app.components_job {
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
            ui.checkbox(&mut app.spectrum_curves[3], "components β₀(w)")
                .on_hover_text(
                    "connected components of the isosurface {f = w}, from the contour tree's join and split sweeps",
                );
        } else if app.components_cancelled && ui.button("Count components").clicked() {
            app.components_cancelled = false;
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
            app.spectrum_curves[0],
        ),
        (
            norm(&s.volume_below),
            "volume below",
            egui::Color32::from_rgb(120, 220, 120),
            app.spectrum_curves[1],
        ),
        (
            norm(&s.gradient_integral),
            "gradient integral",
            egui::Color32::from_rgb(250, 120, 90),
            app.spectrum_curves[2],
        ),
    ];
    if let Some(c) = &counts {
        curves.push((
            norm(c),
            "components",
            egui::Color32::from_rgb(200, 140, 240),
            app.spectrum_curves[3],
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
    if resp.response.clicked() {
        if let Some(p) = resp.inner {
            app.place_feature(p.x, 0.6);
            let what = if app.preset.params.transfer.kind == crate::render::params::TransferKind::TwoD {
                "2D triangle widget"
            } else {
                "opacity feature"
            };
            app.status = format!("{what} placed at isovalue {:.4}", p.x);
        }
    }
}
