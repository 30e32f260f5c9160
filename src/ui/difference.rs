//! The difference view: the view (A) against a second setting (B) — the current settings with
//! another classification or compositing order (the lecture's comparison of Levoy's separate and
//! Wittenbrink's opacity-weighted interpolation), or a snapshot taken earlier — shown as
//! |A − B| times a gain on black, with the mean and largest difference and the PSNR.

use super::StudioApp;
use crate::preset::Preset;
use crate::render::image::{compare, ImageError};
use crate::render::params::{Classification, Compositing};
use crate::render::Image;
use eframe::egui;

/// What A is compared with.
#[derive(Clone, Debug, PartialEq)]
pub enum Against {
    /// The current settings with this classification.
    Classification(Classification),
    /// The current settings with this compositing order.
    Compositing(Compositing),
    /// A preset taken with "Take snapshot".
    Snapshot(Box<Preset>),
}

/// The difference view's settings and its last statistics.
#[derive(Clone, Debug, PartialEq)]
pub struct Difference {
    pub on: bool,
    pub against: Against,
    /// |A − B| is multiplied by this for display.
    pub gain: f64,
    /// Of the last difference shown.
    pub stats: Option<ImageError>,
}

impl Default for Difference {
    fn default() -> Self {
        Difference {
            on: false,
            against: Against::Classification(Classification::PreOpacityWeighted),
            gain: 10.0,
            stats: None,
        }
    }
}

impl Difference {
    /// B for the current preset `a`.
    pub fn b_of(&self, a: &Preset) -> Preset {
        let mut b = a.clone();
        match &self.against {
            Against::Classification(c) => b.params.optics.classification = *c,
            Against::Compositing(c) => b.params.optics.compositing = *c,
            Against::Snapshot(p) => {
                // The snapshot's settings seen from the current camera and at the current size.
                b = (**p).clone();
                b.params.camera = a.params.camera.clone();
            }
        }
        b
    }

    /// A short name of B.
    pub fn b_name(&self) -> String {
        match &self.against {
            Against::Classification(c) => format!("{c:?}"),
            Against::Compositing(c) => format!("{c:?}"),
            Against::Snapshot(p) => format!("snapshot of {}", p.name),
        }
    }
}

/// |A − B| per colour channel times `gain`, on black, and the comparison of A with B.
pub fn difference_image(a: &Image, b: &Image, gain: f64) -> (Image, ImageError) {
    let e = compare(a, b);
    let pixels = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(p, q)| [0, 1, 2].map(|k| ((p[k] - q[k]).abs() * gain).min(1.0)))
        .map(|c| [c[0], c[1], c[2], 1.0])
        .collect();
    (
        Image {
            width: a.width,
            height: a.height,
            pixels,
        },
        e,
    )
}

/// The controls (left panel).
pub fn difference_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let d = &mut app.difference;
    ui.checkbox(&mut d.on, "show |A − B| (A: the current settings)")
        .on_hover_text("the view minus a second setting B, times the gain; black where they agree");
    ui.add_enabled_ui(d.on, |ui| {
        egui::ComboBox::from_label("B").selected_text(d.b_name()).show_ui(ui, |ui| {
            for c in [Classification::PostClassified, Classification::PreSeparate, Classification::PreOpacityWeighted, Classification::PreIntegrated] {
                let label = format!("classification {c:?}");
                if ui.selectable_label(d.against == Against::Classification(c), label).clicked() {
                    d.against = Against::Classification(c);
                }
            }
            for c in [Compositing::FrontToBack, Compositing::BackToFront] {
                if ui.selectable_label(d.against == Against::Compositing(c), format!("compositing {c:?}")).clicked() {
                    d.against = Against::Compositing(c);
                }
            }
        });
        ui.horizontal(|ui| {
            if ui.button("Take snapshot as B").on_hover_text("B becomes the settings as they are now; edit A and see what changed").clicked() {
                d.against = Against::Snapshot(Box::new(app.preset.clone()));
            }
            if ui.button("Separate − opacity-weighted").on_hover_text("the lecture's comparison: A with Levoy's separate interpolation, B with Wittenbrink's opacity-weighted").clicked() {
                app.preset.params.optics.classification = Classification::PreSeparate;
                d.against = Against::Classification(Classification::PreOpacityWeighted);
            }
        });
        ui.add(egui::Slider::new(&mut d.gain, 1.0..=1000.0).logarithmic(true).text("gain"));
        if let Some(e) = &d.stats {
            ui.label(format!("mean |Δ| {:.2e}, max {:.2e}, PSNR {:.1} dB", e.mean_abs, e.max_abs, e.psnr));
        }
    });
}
