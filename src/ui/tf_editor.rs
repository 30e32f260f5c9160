//! The 1D transfer-function editor: the opacity curve over the log-scaled histogram (click to add
//! a point, drag to move it, right-click or Delete to remove it, Shift+drag to draw the curve) and
//! the colour strip under it (click to add a colour stop, drag to move it, right-click to remove
//! it, the colour picker for the selected one), values in data units.

use crate::transfer::{ColorPoint, OpacityPoint, TransferFunction1D};
use crate::volume::histogram::Histogram;
use eframe::egui;

/// How close (in points on screen) the pointer must be to grab a control point.
const GRAB_RADIUS: f32 = 10.0;

/// What the editor has selected and what a drag is doing.
#[derive(Clone, Debug)]
pub struct TfEditor {
    /// The selected opacity point (an index into `opacity`).
    pub opacity: Option<usize>,
    /// The selected colour stop (an index into `color`).
    pub color: Option<usize>,
    drag: Option<Drag>,
    /// Where the opacity plot was drawn last frame (screen ↔ data values), and the colour strip.
    pub plot: Option<egui_plot::PlotTransform>,
    pub strip: Option<egui::Rect>,
    /// The colormap chosen last (viridis until one is): suggestions colour their boundaries from it.
    pub colormap: &'static crate::transfer::Colormap,
    /// The opacity axis is logarithmic ([`LOG_DECADES`] decades down from 1), for functions whose
    /// opacities are far below 1 (a see-through illustration preset's 1e-4).
    pub log_opacity: bool,
    /// The name typed into the colour-map menu's search field.
    pub colormap_filter: String,
}

/// Decades the logarithmic opacity axis spans: 1e-5 to 1 (below 1e-5 sits on the axis's floor).
pub const LOG_DECADES: f64 = 5.0;

impl TfEditor {
    /// Where opacity `a` is drawn on the plot's vertical axis (0 to 1 either way).
    pub fn opacity_to_plot(&self, a: f64) -> f64 {
        if self.log_opacity {
            ((a.max(0.0).log10() + LOG_DECADES) / LOG_DECADES).clamp(0.0, 1.0)
        } else {
            a
        }
    }

    /// The opacity at height `y` of the plot's vertical axis (the floor of the log axis is 0).
    pub fn opacity_from_plot(&self, y: f64) -> f64 {
        if self.log_opacity {
            if y <= 0.0 {
                0.0
            } else {
                10f64.powf(LOG_DECADES * (y.min(1.0) - 1.0))
            }
        } else {
            y.clamp(0.0, 1.0)
        }
    }
}

impl Default for TfEditor {
    fn default() -> Self {
        TfEditor {
            opacity: None,
            color: None,
            drag: None,
            plot: None,
            strip: None,
            colormap: crate::transfer::colormap::default_map(),
            log_opacity: false,
            colormap_filter: String::new(),
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Drag {
    Opacity(usize),
    Color(usize),
    /// Shift+drag draws the curve; the value last drawn at.
    Draw(f64),
}

impl TfEditor {
    /// The editor of `tf` over the volume's histogram `h`: a header with the selected point's
    /// numbers and the colormaps, the opacity plot and the colour strip. Returns whether `tf`
    /// changed.
    pub fn ui(&mut self, ui: &mut egui::Ui, tf: &mut TransferFunction1D, h: &Histogram) -> bool {
        let before = tf.clone();
        transfer_ui(self, ui, tf, h);
        *tf != before
    }
}

fn transfer_ui(ed: &mut TfEditor, ui: &mut egui::Ui, tf: &mut TransferFunction1D, h: &Histogram) {
    let (lo, hi) = (h.lo, h.hi);
    ed.opacity = ed.opacity.filter(|&i| i < tf.opacity.len());
    ed.color = ed.color.filter(|&i| i < tf.color.len());
    header_ui(ui, ed, tf, lo, hi);
    let strip_height = 22.0;
    let max = h.counts.iter().copied().max().unwrap_or(1).max(1) as f64;
    let width = (h.hi - h.lo) / h.counts.len().max(1) as f64;
    // The histogram as one skyline mesh (two points per bin, no outlines): on a software GPU
    // every 4×4 pixel block a triangle touches costs, and 256 bars, each with an outline and
    // anti-aliased edges, cost many times this mesh per repaint of the window.
    let (mut xs, mut ys) = (
        Vec::with_capacity(2 * h.counts.len()),
        Vec::with_capacity(2 * h.counts.len()),
    );
    for (i, &c) in h.counts.iter().enumerate() {
        let y = (1.0 + c as f64).ln() / (1.0 + max).ln();
        let centre = h.bin_centre(i);
        xs.extend([centre - 0.5 * width, centre + 0.5 * width]);
        ys.extend([y, y]);
    }
    let zeros = vec![0.0; xs.len()];
    let pts: Vec<[f64; 2]> = tf
        .opacity
        .iter()
        .map(|q| [q.value, ed.opacity_to_plot(q.opacity)])
        .collect();
    // The curve as the renderer sees it: linear in opacity between the points, so on the log axis
    // it is drawn through samples, not as straight segments between them.
    let curved = !crate::transfer::all_linear(tf.opacity.iter().map(|q| (q.midpoint, q.sharpness)));
    let curve: Vec<[f64; 2]> = if (ed.log_opacity || curved) && hi > lo {
        (0..=512)
            .map(|i| {
                let v = lo + (hi - lo) * i as f64 / 512.0;
                [v, ed.opacity_to_plot(crate::transfer::opacity_at(&tf.opacity, v))]
            })
            .collect()
    } else {
        pts.clone()
    };
    let log = ed.log_opacity;
    let selected: Vec<[f64; 2]> = ed.opacity.map(|i| vec![pts[i]]).unwrap_or_default();
    // Fixed bounds (the data range, opacity 0 to 1), so that the axes hold still while a point
    // moves; a new range (another volume) is a new plot.
    let (x0, x1) = if hi > lo { (lo, hi) } else { (lo - 0.5, lo + 0.5) };
    let mut plot = egui_plot::Plot::new(("tf1d", x0.to_bits(), x1.to_bits()))
        // Exactly the room left above the strip: any less and the panel shrinks frame by frame.
        .height((ui.available_height() - strip_height - ui.spacing().item_spacing.y).max(60.0))
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .allow_boxed_zoom(false)
        .allow_double_click_reset(false)
        .default_x_bounds(x0, x1)
        .default_y_bounds(-0.02, 1.05);
    if log {
        // A line and a label per decade.
        plot = plot
            .y_grid_spacer(|_| {
                (0..=LOG_DECADES as usize)
                    .map(|k| egui_plot::GridMark {
                        value: k as f64 / LOG_DECADES,
                        step_size: 1.0 / LOG_DECADES,
                    })
                    .collect()
            })
            .y_axis_formatter(|m, _| format!("1e{:.0}", LOG_DECADES * (m.value - 1.0)));
    }
    let resp = plot.show(ui, |pui| {
        pui.add(
            egui_plot::FilledArea::new("histogram", &xs, &zeros, &ys)
                .fill_color(egui::Color32::from_gray(80))
                .allow_hover(false),
        );
        pui.line(egui_plot::Line::new("opacity", curve).color(egui::Color32::from_rgb(240, 170, 60)));
        pui.points(
            egui_plot::Points::new("points", pts.clone())
                .radius(4.0)
                .color(egui::Color32::from_rgb(250, 200, 80)),
        );
        pui.points(
            egui_plot::Points::new("selected", selected)
                .radius(6.0)
                .filled(false)
                .color(egui::Color32::WHITE),
        );
        pui.pointer_coordinate()
    });
    let tr = resp.transform;
    ed.plot = Some(tr);
    opacity_interaction(ui, ed, tf, &resp.response, resp.inner, &tr);
    color_strip_ui(ui, ed, tf, &tr, strip_height);
    // Delete removes the selected point, unless a text field has the keys.
    let typing = ui.ctx().memory(|m| m.focused().is_some());
    if !typing && ui.input(|i| i.key_pressed(egui::Key::Delete) || i.key_pressed(egui::Key::Backspace)) {
        if let Some(i) = ed.opacity.take() {
            if tf.opacity.len() > 1 {
                tf.opacity.remove(i);
            }
        } else if let Some(i) = ed.color.take() {
            if tf.color.len() > 1 {
                tf.color.remove(i);
            }
        }
    }
}

/// The selected opacity point's value and opacity, the selected colour stop's value and colour,
/// and the colormaps.
fn header_ui(ui: &mut egui::Ui, ed: &mut TfEditor, tf: &mut TransferFunction1D, lo: f64, hi: f64) {
    ui.horizontal(|ui| {
        // One height whatever is selected, so that the plot below keeps its place and scale.
        ui.set_height(ui.spacing().interact_size.y + 4.0);
        let speed = ((hi - lo) / 1000.0).max(1e-9);
        match ed.opacity {
            Some(i) => {
                let l = ui.label("opacity point: value");
                let (a, b) = neighbours(tf.opacity.iter().map(|q| q.value), i);
                ui.add(egui::DragValue::new(&mut tf.opacity[i].value).range(a..=b).speed(speed).max_decimals(6)).labelled_by(l.id);
                let l = ui.label("opacity");
                ui.add(egui::DragValue::new(&mut tf.opacity[i].opacity).range(0.0..=1.0).speed(0.005).max_decimals(4)).labelled_by(l.id);
                if i + 1 < tf.opacity.len() {
                    let q = &mut tf.opacity[i];
                    segment_menu(ui, &mut q.midpoint, &mut q.sharpness);
                }
            }
            None => {
                // Short, so that the header never widens the panel (which would move the plot
                // under a dragged point).
                ui.label("opacity over the log histogram").on_hover_text(
                    "opacity per opacity unit distance, values in data units — click: add a point, drag: move it, right-click or Delete: remove it, Shift+drag: draw the curve; the strip below holds the colour stops",
                );
            }
        }
        ui.separator();
        if let Some(i) = ed.color {
            let l = ui.label("colour stop: value");
            let (a, b) = neighbours(tf.color.iter().map(|c| c.value), i);
            ui.add(egui::DragValue::new(&mut tf.color[i].value).range(a..=b).speed(speed).max_decimals(6)).labelled_by(l.id);
            let mut c = tf.color[i].color.map(|x| x as f32);
            let l = ui.label("colour");
            if ui.color_edit_button_rgb(&mut c).labelled_by(l.id).on_hover_text("the stop's colour (linear RGB)").changed() {
                tf.color[i].color = c.map(|x| x as f64);
            }
            if i + 1 < tf.color.len() {
                let q = &mut tf.color[i];
                segment_menu(ui, &mut q.midpoint, &mut q.sharpness);
            }
        }
        ui.checkbox(&mut ed.log_opacity, "log opacity")
            .on_hover_text("a logarithmic opacity axis, 1e-5 to 1: for see-through functions whose opacities lie far below 1");
        colormap_menu(ui, ed, tf, lo, hi);
    });
}

/// The shape of the segment after a point, as 3D Slicer and ParaView shape theirs: the midpoint
/// (where it is halfway) and the sharpness (0 linear, 1 a step).
fn segment_menu(ui: &mut egui::Ui, midpoint: &mut f64, sharpness: &mut f64) {
    ui.menu_button("shape…", |ui| {
        ui.label("the segment to the next point");
        ui.add(egui::Slider::new(midpoint, 0.0..=1.0).text("midpoint"))
            .on_hover_text("where along the segment the value is halfway (0.5: the middle)");
        ui.add(egui::Slider::new(sharpness, 0.0..=1.0).text("sharpness"))
            .on_hover_text("0: linear; towards 1 a steeper S-curve; above 0.99 a step (VTK's shaping)");
        if ui.button("linear").clicked() {
            (*midpoint, *sharpness) = (0.5, 0.0);
        }
    });
}

/// The built-in colour maps, each with its swatch, filtered by a name typed in; and the colour
/// space the stops interpolate in.
fn colormap_menu(ui: &mut egui::Ui, ed: &mut TfEditor, tf: &mut TransferFunction1D, lo: f64, hi: f64) {
    ui.menu_button("colormap…", |ui| {
        ui.set_min_width(300.0);
        let l = ui.label("find");
        ui.add(egui::TextEdit::singleline(&mut ed.colormap_filter).hint_text("name, e.g. viridis, cool to warm"))
            .labelled_by(l.id);
        let filter = crate::transfer::colormap::plain(&ed.colormap_filter);
        egui::ScrollArea::vertical().max_height(360.0).show(ui, |ui| {
            for m in crate::transfer::colormap::all() {
                if !filter.is_empty() && !crate::transfer::colormap::plain(&m.name).contains(&filter) {
                    continue;
                }
                let r = ui.horizontal(|ui| {
                    let (rect, _) = ui.allocate_exact_size(egui::vec2(96.0, 14.0), egui::Sense::hover());
                    let mut mesh = egui::Mesh::default();
                    const N: usize = 48;
                    for k in 0..N {
                        let c = m.at((k as f64 + 0.5) / N as f64);
                        let x0 = rect.left() + rect.width() * k as f32 / N as f32;
                        let x1 = rect.left() + rect.width() * (k + 1) as f32 / N as f32;
                        let col: egui::Color32 = egui::Rgba::from_rgb(c[0] as f32, c[1] as f32, c[2] as f32).into();
                        mesh.add_colored_rect(egui::Rect::from_x_y_ranges(x0..=x1, rect.y_range()), col);
                    }
                    ui.painter().add(egui::Shape::mesh(mesh));
                    ui.selectable_label(std::ptr::eq(ed.colormap, m), &m.name)
                        .on_hover_text(format!("{} points, {}; {}", m.points.len(), m.space.name(), m.source))
                });
                if r.inner.clicked() {
                    m.apply(tf, lo, hi);
                    ed.color = None;
                    ed.colormap = m;
                    ui.close();
                }
            }
        });
        ui.separator();
        egui::ComboBox::from_label("interpolate in")
            .selected_text(tf.color_space.name())
            .show_ui(ui, |ui| {
                for s in crate::transfer::ColorSpace::ALL {
                    ui.selectable_value(&mut tf.color_space, s, s.name());
                }
            });
    });
}

/// The values point `i` may move between: its neighbours' (points stay sorted and keep their
/// indices while dragged).
fn neighbours(values: impl Iterator<Item = f64>, i: usize) -> (f64, f64) {
    let v: Vec<f64> = values.collect();
    let a = if i > 0 { v[i - 1] } else { f64::NEG_INFINITY };
    let b = if i + 1 < v.len() { v[i + 1] } else { f64::INFINITY };
    (a, b)
}

/// The index of the point nearest to `pos` on screen, if within [`GRAB_RADIUS`].
fn grab(points: impl Iterator<Item = egui::Pos2>, pos: egui::Pos2) -> Option<usize> {
    points
        .enumerate()
        .map(|(i, p)| (i, p.distance(pos)))
        .filter(|(_, d)| *d <= GRAB_RADIUS)
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(i, _)| i)
}

fn opacity_interaction(
    ui: &egui::Ui,
    ed: &mut TfEditor,
    tf: &mut TransferFunction1D,
    r: &egui::Response,
    at: Option<egui_plot::PlotPoint>,
    tr: &egui_plot::PlotTransform,
) {
    let screen: Vec<egui::Pos2> = tf
        .opacity
        .iter()
        .map(|q| tr.position_from_point(&egui_plot::PlotPoint::new(q.value, ed.opacity_to_plot(q.opacity))))
        .collect();
    let pointer = r.interact_pointer_pos().or(r.hover_pos());
    let near = pointer.and_then(|p| grab(screen.iter().copied(), p));
    // A drag grabs the point where the button went down (the pointer has moved on by the time
    // the drag is recognised).
    let origin = ui.input(|i| i.pointer.press_origin());
    if r.drag_started() {
        ed.drag = if ui.input(|i| i.modifiers.shift) {
            origin.map(|p| Drag::Draw(tr.value_from_position(p).x))
        } else {
            origin.and_then(|p| grab(screen.iter().copied(), p)).map(Drag::Opacity)
        };
        if let Some(Drag::Opacity(i)) = ed.drag {
            (ed.opacity, ed.color) = (Some(i), None);
        }
    }
    if r.dragged() {
        if let Some(p) = at {
            match ed.drag {
                Some(Drag::Opacity(i)) if i < tf.opacity.len() => {
                    let (a, b) = neighbours(tf.opacity.iter().map(|q| q.value), i);
                    tf.opacity[i].value = p.x.clamp(a, b);
                    tf.opacity[i].opacity = ed.opacity_from_plot(p.y);
                }
                Some(Drag::Draw(last)) => {
                    draw_opacity(tf, last, p.x, ed.opacity_from_plot(p.y));
                    ed.drag = Some(Drag::Draw(p.x));
                    ed.opacity = None;
                }
                _ => {}
            }
        }
    }
    if r.drag_stopped() {
        ed.drag = None;
    }
    if r.clicked() {
        match near {
            Some(i) => (ed.opacity, ed.color) = (Some(i), None),
            None => {
                if let Some(p) = at {
                    let a = ed.opacity_from_plot(p.y);
                    ed.opacity = Some(add_opacity_point(tf, p.x, a));
                    ed.color = None;
                }
            }
        }
    } else if r.secondary_clicked() {
        if let Some(i) = near {
            if tf.opacity.len() > 1 {
                tf.opacity.remove(i);
                ed.opacity = None;
            }
        }
    }
}

/// Draws the curve from value `from` to `to`: the points between are replaced by one at `to`.
pub fn draw_opacity(tf: &mut TransferFunction1D, from: f64, to: f64, opacity: f64) {
    let (a, b) = (from.min(to), from.max(to));
    tf.opacity.retain(|q| !(q.value > a && q.value < b) && q.value != to);
    add_opacity_point(tf, to, opacity);
}

/// Adds an opacity point at a data value, keeping the points sorted; its index.
pub fn add_opacity_point(tf: &mut TransferFunction1D, value: f64, opacity: f64) -> usize {
    let i = tf.opacity.partition_point(|q| q.value <= value);
    tf.opacity.insert(i, OpacityPoint::new(value, opacity));
    i
}

/// Adds a colour stop at a data value with the colour the function has there; its index.
pub fn add_color_stop(tf: &mut TransferFunction1D, value: f64) -> usize {
    let color = tf.eval(value).0;
    let i = tf.color.partition_point(|c| c.value <= value);
    tf.color.insert(i, ColorPoint::new(value, color));
    i
}

/// The colour strip: the function's colour across the plot's value axis, its stops as handles.
fn color_strip_ui(
    ui: &mut egui::Ui,
    ed: &mut TfEditor,
    tf: &mut TransferFunction1D,
    tr: &egui_plot::PlotTransform,
    height: f32,
) {
    let frame = *tr.frame();
    let (rect, r) = ui.allocate_exact_size(egui::vec2(ui.available_width(), height), egui::Sense::click_and_drag());
    let rect = egui::Rect::from_x_y_ranges(frame.x_range(), rect.y_range());
    ed.strip = Some(rect);
    let painter = ui.painter_at(rect);
    let value_at = |x: f32| tr.value_from_position(egui::pos2(x, frame.center().y)).x;
    // One mesh of flat segments, without the anti-aliased edges a rectangle each would have: on a
    // software GPU those thin edge triangles cost some 25 times the mesh per repaint.
    const SEGMENTS: usize = 128;
    let mut mesh = egui::Mesh::default();
    for k in 0..SEGMENTS {
        let x0 = rect.left() + rect.width() * k as f32 / SEGMENTS as f32;
        let x1 = rect.left() + rect.width() * (k + 1) as f32 / SEGMENTS as f32;
        let c = tf.eval(value_at(0.5 * (x0 + x1))).0;
        // Stops hold linear RGB; egui's Rgba is linear and converts to sRGB for display.
        let col: egui::Color32 = egui::Rgba::from_rgb(c[0] as f32, c[1] as f32, c[2] as f32).into();
        mesh.add_colored_rect(egui::Rect::from_x_y_ranges(x0..=x1, rect.y_range()), col);
    }
    painter.add(egui::Shape::mesh(mesh));
    let screen: Vec<egui::Pos2> = tf
        .color
        .iter()
        .map(|c| egui::pos2(tr.position_from_point_x(c.value), rect.center().y))
        .collect();
    for (i, (p, c)) in screen.iter().zip(&tf.color).enumerate() {
        let fill: egui::Color32 = egui::Rgba::from_rgb(c.color[0] as f32, c.color[1] as f32, c.color[2] as f32).into();
        let stroke = if ed.color == Some(i) {
            egui::Stroke::new(2.5, egui::Color32::WHITE)
        } else {
            egui::Stroke::new(1.0, egui::Color32::BLACK)
        };
        painter.circle(*p, 6.0, fill, stroke);
    }
    let r = r.on_hover_text("colour stops — click: add, drag: move, right-click or Delete: remove");
    let pointer = r.interact_pointer_pos().or(r.hover_pos());
    let near = pointer.and_then(|p| grab(screen.iter().copied(), p));
    if r.drag_started() {
        let grabbed = ui
            .input(|i| i.pointer.press_origin())
            .and_then(|p| grab(screen.iter().copied(), p));
        ed.drag = grabbed.map(Drag::Color);
        if grabbed.is_some() {
            (ed.color, ed.opacity) = (grabbed, None);
        }
    }
    if r.dragged() {
        if let (Some(Drag::Color(i)), Some(p)) = (ed.drag, pointer) {
            if i < tf.color.len() {
                let (a, b) = neighbours(tf.color.iter().map(|c| c.value), i);
                tf.color[i].value = value_at(p.x).clamp(a, b);
            }
        }
    }
    if r.drag_stopped() {
        ed.drag = None;
    }
    if r.clicked() {
        match (near, pointer) {
            (Some(i), _) => (ed.color, ed.opacity) = (Some(i), None),
            (None, Some(p)) => {
                ed.color = Some(add_color_stop(tf, value_at(p.x)));
                ed.opacity = None;
            }
            _ => {}
        }
    } else if r.secondary_clicked() {
        if let Some(i) = near {
            if tf.color.len() > 1 {
                tf.color.remove(i);
                ed.color = None;
            }
        }
    }
}
