//! The 2D transfer-function editor (Kniss, Kindlmann & Hansen): box, triangle and Gaussian
//! widgets over the log density of the value × |∇f| histogram. Click empty space to add a widget of
//! the chosen shape, drag a widget to move it or its handles to resize it, right-click or Delete to
//! remove it; the selected widget's numbers, colour and opacity are in the header. The gradient
//! axis is |∇f| normalised by its largest value, as the renderers classify it.

use super::StudioApp;
use crate::render::params::TransferKind;
use crate::transfer::{Widget, WidgetShape};
use crate::volume::histogram::Histogram2d;
use eframe::egui;
use std::sync::{mpsc, Arc};

/// How close (in points on screen) the pointer must be to grab a handle.
const GRAB_RADIUS: f32 = 10.0;
/// Bins of the histogram image: values × gradient magnitudes.
pub const BINS: (usize, usize) = (256, 128);

/// The shape a click on empty space adds.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Tool {
    Box,
    #[default]
    Triangle,
    Gaussian,
}

/// What a drag of a widget changes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Handle {
    /// The whole widget moves.
    Body,
    /// A box's corner: 0 (min, min), 1 (max, min), 2 (max, max), 3 (min, max).
    Corner(u8),
    /// A triangle's upper right corner: half width and top gradient.
    TriangleTop,
    /// A triangle's lower cut-off (gradient_min), on its centre line.
    TriangleBottom,
    /// A Gaussian's 1σ point along the value axis, and along the gradient axis.
    SigmaValue,
    SigmaGradient,
}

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

/// A widget of `tool`'s shape at value `v`, normalised gradient `g`, sized for a value range of
/// `span`.
pub fn new_widget(tool: Tool, v: f64, g: f64, span: f64, index: usize) -> Widget {
    const PALETTE: [[f64; 3]; 6] = [
        [0.9, 0.35, 0.2],
        [0.25, 0.55, 1.0],
        [0.35, 0.85, 0.35],
        [0.95, 0.8, 0.25],
        [0.75, 0.35, 0.9],
        [0.9, 0.9, 0.9],
    ];
    let g = g.clamp(0.0, 1.0);
    let shape = match tool {
        Tool::Box => WidgetShape::Box {
            value_min: v - 0.04 * span,
            value_max: v + 0.04 * span,
            gradient_min: (g - 0.1).max(0.0),
            gradient_max: (g + 0.1).min(1.0),
        },
        // A boundary: all gradient magnitudes, widening upwards.
        Tool::Triangle => WidgetShape::Triangle {
            value: v,
            half_width: 0.08 * span,
            gradient_min: 0.0,
            gradient_max: 1.0,
        },
        Tool::Gaussian => WidgetShape::Gaussian {
            value: v,
            gradient: g,
            sigma_value: 0.03 * span,
            sigma_gradient: 0.1,
        },
    };
    Widget {
        shape,
        color: PALETTE[index % PALETTE.len()],
        opacity: 0.5,
    }
}

/// A widget's handles in data coordinates (value, normalised gradient).
pub fn handles(w: &Widget) -> Vec<(Handle, [f64; 2])> {
    match w.shape {
        WidgetShape::Box {
            value_min,
            value_max,
            gradient_min,
            gradient_max,
        } => vec![
            (Handle::Corner(0), [value_min, gradient_min]),
            (Handle::Corner(1), [value_max, gradient_min]),
            (Handle::Corner(2), [value_max, gradient_max]),
            (Handle::Corner(3), [value_min, gradient_max]),
        ],
        WidgetShape::Triangle {
            value,
            half_width,
            gradient_min,
            gradient_max,
        } => vec![
            (Handle::TriangleTop, [value + half_width, gradient_max]),
            (Handle::TriangleBottom, [value, gradient_min]),
        ],
        WidgetShape::Gaussian {
            value,
            gradient,
            sigma_value,
            sigma_gradient,
        } => vec![
            (Handle::SigmaValue, [value + sigma_value, gradient]),
            (Handle::SigmaGradient, [value, gradient + sigma_gradient]),
        ],
    }
}

/// Drags handle `h` of `w` from data point `from` to `to`. Sizes stay positive and gradients in
/// [0, 1].
pub fn drag(w: &mut Widget, h: Handle, from: [f64; 2], to: [f64; 2]) {
    let (dv, dg) = (to[0] - from[0], to[1] - from[1]);
    let g = to[1].clamp(0.0, 1.0);
    match (&mut w.shape, h) {
        (
            WidgetShape::Box {
                value_min,
                value_max,
                gradient_min,
                gradient_max,
            },
            Handle::Body,
        ) => {
            *value_min += dv;
            *value_max += dv;
            let dg = dg.clamp(-*gradient_min, 1.0 - *gradient_max);
            *gradient_min += dg;
            *gradient_max += dg;
        }
        (
            WidgetShape::Box {
                value_min,
                value_max,
                gradient_min,
                gradient_max,
            },
            Handle::Corner(c),
        ) => {
            if c == 0 || c == 3 {
                *value_min = to[0].min(*value_max);
            } else {
                *value_max = to[0].max(*value_min);
            }
            if c < 2 {
                *gradient_min = g.min(*gradient_max);
            } else {
                *gradient_max = g.max(*gradient_min);
            }
        }
        (
            WidgetShape::Triangle {
                value,
                gradient_min,
                gradient_max,
                ..
            },
            Handle::Body,
        ) => {
            *value += dv;
            let dg = dg.clamp(-*gradient_min, 1.0 - *gradient_max);
            *gradient_min += dg;
            *gradient_max += dg;
        }
        (
            WidgetShape::Triangle {
                value,
                half_width,
                gradient_min,
                gradient_max,
            },
            Handle::TriangleTop,
        ) => {
            *half_width = (to[0] - *value).abs();
            *gradient_max = g.max(*gradient_min).max(1e-3);
        }
        (
            WidgetShape::Triangle {
                gradient_min,
                gradient_max,
                ..
            },
            Handle::TriangleBottom,
        ) => {
            *gradient_min = g.min(*gradient_max);
        }
        (WidgetShape::Gaussian { value, gradient, .. }, Handle::Body) => {
            *value += dv;
            *gradient = (*gradient + dg).clamp(0.0, 1.0);
        }
        (WidgetShape::Gaussian { value, sigma_value, .. }, Handle::SigmaValue) => {
            *sigma_value = (to[0] - *value).abs().max(1e-12);
        }
        (
            WidgetShape::Gaussian {
                gradient,
                sigma_gradient,
                ..
            },
            Handle::SigmaGradient,
        ) => {
            *sigma_gradient = (to[1] - *gradient).abs().max(1e-4);
        }
        _ => {}
    }
}

/// Whether data point `p` lies on widget `w` (inside a box or triangle, within a Gaussian's 1σ).
pub fn contains(w: &Widget, p: [f64; 2]) -> bool {
    let [v, g] = p;
    match w.shape {
        WidgetShape::Box {
            value_min,
            value_max,
            gradient_min,
            gradient_max,
        } => v >= value_min && v <= value_max && g >= gradient_min && g <= gradient_max,
        WidgetShape::Triangle {
            value,
            half_width,
            gradient_min,
            gradient_max,
        } => {
            g >= gradient_min
                && g <= gradient_max
                && gradient_max > 0.0
                && (v - value).abs() <= half_width * g / gradient_max
        }
        WidgetShape::Gaussian {
            value,
            gradient,
            sigma_value,
            sigma_gradient,
        } => {
            let (a, b) = (
                (v - value) / sigma_value.max(1e-300),
                (g - gradient) / sigma_gradient.max(1e-300),
            );
            a * a + b * b <= 1.0
        }
    }
}

/// A widget's outline in data coordinates (a Gaussian's at 1σ).
pub fn outline(w: &Widget) -> Vec<[f64; 2]> {
    match w.shape {
        WidgetShape::Box {
            value_min,
            value_max,
            gradient_min,
            gradient_max,
        } => vec![
            [value_min, gradient_min],
            [value_max, gradient_min],
            [value_max, gradient_max],
            [value_min, gradient_max],
        ],
        WidgetShape::Triangle {
            value,
            half_width,
            gradient_min,
            gradient_max,
        } => {
            let at = |g: f64| half_width * g / gradient_max.max(1e-12);
            let lo = at(gradient_min);
            vec![
                [value - lo, gradient_min],
                [value + lo, gradient_min],
                [value + half_width, gradient_max],
                [value - half_width, gradient_max],
            ]
        }
        WidgetShape::Gaussian {
            value,
            gradient,
            sigma_value,
            sigma_gradient,
        } => (0..48)
            .map(|k| std::f64::consts::TAU * k as f64 / 48.0)
            .map(|t| [value + sigma_value * t.cos(), gradient + sigma_gradient * t.sin()])
            .collect(),
    }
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
                let g = crate::volume::gradient::compute(&v, t, estimator);
                let _ = tx.send(crate::volume::histogram::histogram_2d(&v, t, &g, BINS.0, BINS.1));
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

/// The editor: a header (whether the 2D function renders, the shape to add, the selected
/// widget's numbers) and the plot.
pub fn transfer_2d_ui(app: &mut StudioApp, ui: &mut egui::Ui) {
    let (lo, hi) = (app.histogram.lo, app.histogram.hi);
    let span = if hi > lo { hi - lo } else { 1.0 };
    let estimator = app.preset.params.quality.gradient;
    let hist = app.tf2d_editor.histogram_for(&app.volume, app.timestep, estimator);
    let ed = &mut app.tf2d_editor;
    let t = &mut app.preset.params.transfer;
    ed.selected = ed.selected.filter(|&i| i < t.two_d.widgets.len());
    header_ui(ui, ed, t, span);
    let (x0, x1) = if hi > lo { (lo, hi) } else { (lo - 0.5, lo + 0.5) };
    let texture = hist
        .as_ref()
        .map(|h| ed.texture(ui.ctx(), histogram_key(&app.volume, app.timestep), h));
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

fn header_ui(ui: &mut egui::Ui, ed: &mut Tf2dEditor, t: &mut crate::render::params::Transfer, span: f64) {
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
