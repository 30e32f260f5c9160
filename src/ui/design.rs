//! Transfer functions from the data, in the studio: following a volume's range when a volume
//! opens or a preset loads, the Fit buttons, and Suggest (Kindlmann & Durkin's boundary
//! emphasis, or the contour spectrum's mean-gradient peaks). Each is one undo step.

use super::{BottomTab, StudioApp};
use crate::design::{fit, suggest};
use eframe::egui;

/// Which suggestion to make.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SuggestFrom {
    /// Kindlmann & Durkin 1998, from the volume's first and second derivatives.
    Derivatives,
    /// The peaks of the contour spectrum's mean gradient G/A (computed first where needed).
    Spectrum,
}

impl StudioApp {
    /// Rescales the transfer functions onto the current volume's range where the preset was
    /// designed on another ([`fit::follow`]); says so on the status line.
    pub fn follow_volume(&mut self) {
        let f = fit::follow(&mut self.preset.params, &self.volume);
        if let Some(s) = f.describe() {
            self.status = s;
        }
    }

    /// Fits the transfer functions to the volume's whole range or its 1–99 % range.
    pub fn fit_transfer(&mut self, target: fit::FitTarget) {
        match fit::fit_volume(&mut self.preset.params, &self.volume, target) {
            Some(m) => {
                let what = match target {
                    fit::FitTarget::Data => "the data range",
                    fit::FitTarget::Percentile => "the 1–99 % range",
                };
                self.status = format!(
                    "transfer function fitted to {what}: {} onto {}",
                    fit::show_range(m.from),
                    fit::show_range(m.to)
                );
            }
            None => self.error = Some("the transfer function has no range to fit (fewer than two distinct point values), or the volume is constant".into()),
        }
    }

    /// Replaces the 1D function with a suggested one (the 2D function is kept but switched off).
    /// From the spectrum, where it is not computed yet, it is started and the suggestion is made
    /// when it arrives.
    pub fn suggest_transfer(&mut self, from: SuggestFrom) {
        let s = match from {
            SuggestFrom::Derivatives => {
                let t0 = std::time::Instant::now();
                let s = suggest::kindlmann_durkin(&self.volume, self.timestep);
                let secs = t0.elapsed().as_secs_f64();
                (s, format!(" ({secs:.1} s)"))
            }
            SuggestFrom::Spectrum => match self.spectrum.clone() {
                Some(sp) => (suggest::from_spectrum(&sp), String::new()),
                None => {
                    self.suggest_pending = true;
                    self.bottom = BottomTab::Spectrum;
                    self.status = "computing the contour spectrum for the suggestion…".into();
                    return;
                }
            },
        };
        let (s, took) = s;
        if s.apply(&mut self.preset.params, self.tf_editor.colormap, &self.volume) {
            self.tf_editor.opacity = None;
            self.tf_editor.color = None;
            let at: Vec<String> = s.boundaries.iter().map(|b| fit::show(b.value)).collect();
            let how = match from {
                SuggestFrom::Derivatives => format!(
                    "Kindlmann & Durkin, σ = {} {}",
                    s.sigma.map(fit::show).unwrap_or_default(),
                    self.volume.spacing_unit.as_deref().unwrap_or("length units")
                ),
                SuggestFrom::Spectrum => "peaks of the mean gradient G/A".into(),
            };
            self.status = format!(
                "suggested {} boundar{} at {} ({how}){took}; Undo reverts it",
                at.len(),
                if at.len() == 1 { "y" } else { "ies" },
                at.join(", ")
            );
            self.error = None;
        } else {
            self.error = Some(
                "no boundary found to suggest a transfer function from (a constant or nearly constant volume?)".into(),
            );
        }
    }

    /// Makes a suggestion from the spectrum asked for before it was there.
    pub(super) fn poll_suggestion(&mut self) {
        if self.suggest_pending && self.spectrum.is_some() && self.spectrum_job.is_none() {
            self.suggest_pending = false;
            self.suggest_transfer(SuggestFrom::Spectrum);
        }
    }

    /// The row of design buttons beside the bottom panel's tabs.
    pub(super) fn design_row_ui(&mut self, ui: &mut egui::Ui) {
        if ui
            .button("Fit to data range")
            .on_hover_text(
                "map the transfer function from the range it was designed on onto this volume's whole value range",
            )
            .clicked()
        {
            self.fit_transfer(fit::FitTarget::Data);
        }
        if ui
            .button("Fit to 1–99 %")
            .on_hover_text(
                "map the transfer function onto the 1st to 99th percentile of this volume's values (outliers ignored)",
            )
            .clicked()
        {
            self.fit_transfer(fit::FitTarget::Percentile);
        }
        ui.menu_button("Suggest", |ui| {
            if ui
                .button("boundaries from the derivatives (Kindlmann & Durkin)")
                .on_hover_text("one opacity tent per material boundary, from the mean first and second derivative along the gradient per value")
                .clicked()
            {
                self.suggest_transfer(SuggestFrom::Derivatives);
                ui.close();
            }
            if ui
                .button("boundaries from the contour spectrum")
                .on_hover_text("one opacity tent at each peak of the mean gradient on the isosurface, G(w)/A(w)")
                .clicked()
            {
                self.suggest_transfer(SuggestFrom::Spectrum);
                ui.close();
            }
        })
        .response
        .on_hover_text("propose a boundary-emphasising transfer function from the data (one undo step); colours from the colormap last chosen");
    }
}
