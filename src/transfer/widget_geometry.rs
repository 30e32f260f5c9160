//! The geometry of a 2D transfer function's widgets as an editor handles them (Kniss, Kindlmann &
//! Hansen's box, triangle and Gaussian): a new widget of a shape at a point, its handles, what a
//! drag of one does, whether a point is inside, and its outline. In data coordinates: value and
//! normalised gradient magnitude.

use super::{Widget, WidgetShape};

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
