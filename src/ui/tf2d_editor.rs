//! The 2D transfer-function editor (Kniss, Kindlmann & Hansen): box, triangle and Gaussian
//! widgets over the log density of the value × |∇f| histogram. Click empty space to add a widget of
//! the chosen shape, drag a widget to move it or its handles to resize it, right-click or Delete to
//! remove it; the selected widget's numbers, colour and opacity are in the header. The gradient
//! axis is |∇f| normalised by its largest value, as the renderers classify it.

use crate::render::params::{Transfer, TransferKind};
pub use crate::transfer::widget_geometry::{contains, drag, handles, new_widget, outline, Handle, Tool};
use crate::transfer::{Widget, WidgetShape};
use crate::volume::histogram::Histogram2d;
use eframe::egui;
use std::sync::{mpsc, Arc};

/// How close (in points on screen) the pointer must be to grab a handle.
const GRAB_RADIUS: f32 = 10.0;
/// Bins of the histogram image: values × gradient magnitudes.
pub const BINS: (usize, usize) = (256, 128);

/// The editor's selection, drag and histogram.
#[derive(Default)]
pub struct Tf2dEditor {
    pub selected: Option<usize>,
    pub tool: Tool,
    drag: Option<(usize, Handle, [f64; 2])>,
    /// Where the plot was drawn last frame (screen ↔ data), for tests.
    pub plot: Option<egui_plot::PlotTransform>,
    /// The histogram of the volume shown (by the volume's address), once computed.
    pub histogram: Option<(usize, Arc<Histogram2d>)>,
    job: Option<(usize, mpsc::Receiver<Histogram2d>)>,
    texture: Option<(usize, egui::TextureHandle)>,
}

/// A widget's linear RGB colour as an sRGB colour with `alpha`.
fn color32(c: [f64; 3], alpha: u8) -> egui::Color32 {
    let s: egui::Color32 = egui::Rgba::from_rgb(c[0] as f32, c[1] as f32, c[2] as f32).into();
    egui::Color32::from_rgba_unmultiplied(s.r(), s.g(), s.b(), alpha)
}

/// A histogram's key: the volume's address and the timestep.
fn histogram_key(volume: &Arc<crate::volume::Volume>, t: usize) -> usize {
    (Arc::as_ptr(volume) as usize).wrapping_add(t.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

impl Tf2dEditor {
    /// The histogram of `app`'s volume: computed on a worker thread (gradients, then the bins)
    /// and kept; `None` until it is there.
    fn histogram_for(
        &mut self,
        volume: &Arc<crate::volume::Volume>,
        t: usize,
        estimator: crate::volume::gradient::GradientMethod,
    ) -> Option<Arc<Histogram2d>> {
        let key = histogram_key(volume, t);
        if let Some((k, h)) = &self.histogram {
            if *k == key {
                return Some(h.clone());
            }
        }
        if let Some((k, rx)) = &self.job {
            if *k == key {
                if let Ok(h) = rx.try_recv() {
                    let h = Arc::new(h);
                    self.histogram = Some((key, h.clone()));
                    self.job = None;
                    return Some(h);
                }
                return None;
            }
        }
        let (tx, rx) = mpsc::channel();
        let v = volume.clone();
        std::thread::Builder::new()
            .name("volstudio-histogram-2d".into())
            .spawn(move || {
                let _ = tx.send(crate::volume::histogram::histogram_2d(&v, t, estimator, BINS.0, BINS.1));
            })
            .ok();
        self.job = Some((key, rx));
        None
    }

    /// The histogram as a texture: log density, the gradient axis upwards.
    fn texture(&mut self, ctx: &egui::Context, key: usize, h: &Histogram2d) -> egui::TextureId {
        if let Some((k, t)) = &self.texture {
            if *k == key {
                return t.id();
            }
        }
        let max = h.counts.iter().copied().max().unwrap_or(1).max(1) as f64;
        let (w, hh) = (h.bins_value, h.bins_gradient);
        let mut pixels = Vec::with_capacity(w * hh);
        for row in 0..hh {
            let j = hh - 1 - row;
            for i in 0..w {
                let d = (1.0 + h.counts[i + w * j] as f64).ln() / (1.0 + max).ln();
                pixels.push(egui::Color32::from_gray((20.0 + 200.0 * d.sqrt()) as u8));
            }
        }
        let image = egui::ColorImage::new([w, hh], pixels);
        let t = ctx.load_texture("histogram-2d", image, egui::TextureOptions::NEAREST);
        let id = t.id();
        self.texture = Some((key, t));
        id
    }
}

/// What the 2D editor draws over: a timestep of a volume, the value range of its axis, and the
/// gradient estimator its value × |∇f| histogram is computed with.
pub struct Over<'a> {
    pub volume: &'a Arc<crate::volume::Volume>,
    pub timestep: usize,
    /// The value axis, in data units.
    pub range: (f64, f64),
    pub gradient: crate::volume::gradient::GradientMethod,
}

impl Tf2dEditor {
    /// The editor of `transfer`'s 2D function: a header (whether the 2D function renders, the
    /// shape to add, the selected widget's numbers) and the plot over `over`'s histogram, which is
    /// computed in the background once per volume and timestep. Returns whether `transfer`
    /// changed.
    pub fn ui(&mut self, ui: &mut egui::Ui, transfer: &mut Transfer, over: &Over) -> bool {
        let before = transfer.clone();
        transfer_2d_ui(self, ui, transfer, over);
        *transfer != before
    }
}

fn transfer_2d_ui(ed: &mut Tf2dEditor, ui: &mut egui::Ui, t: &mut Transfer, over: &Over) {
    let (lo, hi) = over.range;
    let span = if hi > lo { hi - lo } else { 1.0 };
    let hist = ed.histogram_for(over.volume, over.timestep, over.gradient);
    ed.selected = ed.selected.filter(|&i| i < t.two_d.widgets.len());
    header_ui(ui, ed, t, span);
    let (x0, x1) = if hi > lo { (lo, hi) } else { (lo - 0.5, lo + 0.5) };
    let texture = hist
        .as_ref()
        .map(|h| ed.texture(ui.ctx(), histogram_key(over.volume, over.timestep), h));
    if hist.is_none() {
        ui.ctx().request_repaint_after(super::PROGRESS_REPAINT);
    }
    let active = t.kind == TransferKind::TwoD;
    let widgets = t.two_d.widgets.clone();
    let selected = ed.selected;
    let resp = egui_plot::Plot::new(("tf2d", x0.to_bits(), x1.to_bits()))
        .height(ui.available_height().max(60.0))
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .allow_double_click_reset(false)
        .default_x_bounds(x0, x1)
        .default_y_bounds(0.0, 1.0)
        .x_axis_label("value")
        .y_axis_label("gradient magnitude / max")
        .show(ui, |pui| {
            if let Some(id) = texture {
                pui.image(egui_plot::PlotImage::new(
                    "histogram",
                    id,
                    egui_plot::PlotPoint::new(0.5 * (x0 + x1), 0.5),
                    egui::vec2((x1 - x0) as f32, 1.0),
                ));
            } else {
                pui.text(egui_plot::Text::new(
                    "computing",
                    egui_plot::PlotPoint::new(0.5 * (x0 + x1), 0.5),
                    "computing the value × gradient histogram…",
                ));
            }
            for (i, w) in widgets.iter().enumerate() {
                let alpha = (40.0 + 140.0 * w.opacity.clamp(0.0, 1.0)) as u8;
                let outline: Vec<[f64; 2]> = outline(w);
                let stroke = if Some(i) == selected {
                    egui::Stroke::new(2.0, egui::Color32::WHITE)
                } else {
                    egui::Stroke::new(1.0, color32(w.color, 255))
                };
                pui.polygon(
                    egui_plot::Polygon::new(format!("widget {i}"), outline)
                        .fill_color(color32(w.color, if active { alpha } else { alpha / 3 }))
                        .stroke(stroke)
                        .allow_hover(false),
                );
                if Some(i) == selected {
                    let hs: Vec<[f64; 2]> = handles(w).into_iter().map(|(_, p)| p).collect();
                    pui.points(
                        egui_plot::Points::new("handles", hs)
                            .radius(4.5)
                            .color(egui::Color32::WHITE),
                    );
                }
            }
            pui.pointer_coordinate()
        });
    let tr = resp.transform;
    ed.plot = Some(tr);
    interaction(ui, ed, t, &resp.response, resp.inner, &tr, span);
    let typing = ui.ctx().memory(|m| m.focused().is_some());
    if !typing && ui.input(|i| i.key_pressed(egui::Key::Delete) || i.key_pressed(egui::Key::Backspace)) {
        if let Some(i) = ed.selected.take() {
            t.two_d.widgets.remove(i);
        }
    }
}

fn header_ui(ui: &mut egui::Ui, ed: &mut Tf2dEditor, t: &mut Transfer, span: f64) {
    let row = ui.spacing().interact_size.y + 4.0;
    ui.horizontal(|ui| {
        ui.set_height(row);
        let mut on = t.kind == TransferKind::TwoD;
        if ui
            .checkbox(&mut on, "render with the 2D function")
            .on_hover_text("classify by value and gradient magnitude with these widgets instead of the 1D function")
            .changed()
        {
            t.kind = if on { TransferKind::TwoD } else { TransferKind::OneD };
        }
        ui.separator();
        ui.label("click adds:");
        ui.selectable_value(&mut ed.tool, Tool::Triangle, "triangle")
            .on_hover_text("a boundary (Kniss): apex at zero gradient, widening upwards");
        ui.selectable_value(&mut ed.tool, Tool::Box, "box");
        ui.selectable_value(&mut ed.tool, Tool::Gaussian, "Gaussian");
        ui.separator();
        ui.label("drag: move · handles: resize · right-click or Delete: remove")
            .on_hover_text("overlapping widgets combine as layers: α = 1 − Π(1 − αᵢ), colour the α-weighted mean");
    });
    ui.horizontal(|ui| {
        ui.set_height(row);
        let Some(i) = ed.selected else {
            ui.label(if t.two_d.widgets.is_empty() {
                "no widgets yet: click the histogram to add one"
            } else {
                "click a widget to edit it"
            });
            return;
        };
        let speed = (span / 1000.0).max(1e-9);
        let w = &mut t.two_d.widgets[i];
        let field = |ui: &mut egui::Ui, name: &str, x: &mut f64, s: f64, range: std::ops::RangeInclusive<f64>| {
            let l = ui.label(name);
            ui.add(egui::DragValue::new(x).speed(s).range(range).max_decimals(5))
                .labelled_by(l.id);
        };
        let any = f64::NEG_INFINITY..=f64::INFINITY;
        match &mut w.shape {
            WidgetShape::Box {
                value_min,
                value_max,
                gradient_min,
                gradient_max,
            } => {
                field(ui, "value from", value_min, speed, f64::NEG_INFINITY..=*value_max);
                field(ui, "to", value_max, speed, *value_min..=f64::INFINITY);
                field(ui, "gradient from", gradient_min, 0.002, 0.0..=*gradient_max);
                field(ui, "to", gradient_max, 0.002, *gradient_min..=1.0);
            }
            WidgetShape::Triangle {
                value,
                half_width,
                gradient_min,
                gradient_max,
            } => {
                field(ui, "value", value, speed, any);
                field(ui, "half width", half_width, speed, 0.0..=f64::INFINITY);
                field(ui, "gradient from", gradient_min, 0.002, 0.0..=*gradient_max);
                field(ui, "to", gradient_max, 0.002, *gradient_min..=1.0);
            }
            WidgetShape::Gaussian {
                value,
                gradient,
                sigma_value,
                sigma_gradient,
            } => {
                field(ui, "value", value, speed, any);
                field(ui, "gradient", gradient, 0.002, 0.0..=1.0);
                field(ui, "σ value", sigma_value, speed, 1e-12..=f64::INFINITY);
                field(ui, "σ gradient", sigma_gradient, 0.002, 1e-4..=1.0);
            }
        }
        field(ui, "opacity", &mut w.opacity, 0.005, 0.0..=1.0);
        let mut c = w.color.map(|x| x as f32);
        let l = ui.label("colour");
        if ui
            .color_edit_button_rgb(&mut c)
            .labelled_by(l.id)
            .on_hover_text("the widget's colour (linear RGB)")
            .changed()
        {
            w.color = c.map(|x| x as f64);
        }
        if ui.button("remove").clicked() {
            t.two_d.widgets.remove(i);
            ed.selected = None;
        }
    });
}

/// The topmost widget under data point `p`.
fn hit(widgets: &[Widget], p: [f64; 2]) -> Option<usize> {
    (0..widgets.len()).rev().find(|&i| contains(&widgets[i], p))
}

#[allow(clippy::too_many_arguments)]
fn interaction(
    ui: &egui::Ui,
    ed: &mut Tf2dEditor,
    t: &mut crate::render::params::Transfer,
    r: &egui::Response,
    at: Option<egui_plot::PlotPoint>,
    tr: &egui_plot::PlotTransform,
    span: f64,
) {
    let widgets = &mut t.two_d.widgets;
    let data = |p: egui::Pos2| {
        let q = tr.value_from_position(p);
        [q.x, q.y]
    };
    // The selected widget's handle within reach of screen point `p`.
    let grab_handle = |widgets: &[Widget], selected: Option<usize>, p: egui::Pos2| -> Option<Handle> {
        let i = selected?;
        handles(&widgets[i])
            .into_iter()
            .map(|(h, q)| {
                (
                    h,
                    tr.position_from_point(&egui_plot::PlotPoint::new(q[0], q[1]))
                        .distance(p),
                )
            })
            .filter(|(_, d)| *d <= GRAB_RADIUS)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(h, _)| h)
    };
    if r.drag_started() {
        // The drag grabs what lay under the point where the button went down.
        let origin = ui.input(|i| i.pointer.press_origin());
        ed.drag = origin.and_then(|o| {
            if let (Some(h), Some(i)) = (grab_handle(widgets, ed.selected, o), ed.selected) {
                return Some((i, h, data(o)));
            }
            hit(widgets, data(o)).map(|i| (i, Handle::Body, data(o)))
        });
        if let Some((i, _, _)) = ed.drag {
            ed.selected = Some(i);
        }
    }
    if r.dragged() {
        if let (Some((i, h, last)), Some(p)) = (ed.drag, at) {
            if i < widgets.len() {
                drag(&mut widgets[i], h, last, [p.x, p.y]);
                ed.drag = Some((i, h, [p.x, p.y]));
            }
        }
    }
    if r.drag_stopped() {
        ed.drag = None;
    }
    let pointer = r.interact_pointer_pos().or(r.hover_pos());
    if r.clicked() {
        if let Some(p) = pointer {
            if grab_handle(widgets, ed.selected, p).is_some() {
                // A click on a handle keeps the selection.
            } else if let Some(i) = hit(widgets, data(p)) {
                ed.selected = Some(i);
            } else if let Some(q) = at {
                widgets.push(new_widget(ed.tool, q.x, q.y, span, widgets.len()));
                ed.selected = Some(widgets.len() - 1);
                // A widget is added to be seen.
                t.kind = TransferKind::TwoD;
            }
        }
    } else if r.secondary_clicked() {
        if let Some(i) = pointer.and_then(|p| hit(widgets, data(p))) {
            widgets.remove(i);
            ed.selected = None;
        }
    }
}
