//! Transfer functions in data units (so a CT preset in Hounsfield units works on every CT):
//! a 1D function of colour control points (interpolated in linear RGB or CIELAB) and an opacity
//! curve whose opacities hold for a reference ray length `ds0` (SPEC §3), optionally modulated by
//! gradient magnitude; a 2D function of widgets over (value, |∇f|). Both bake to lookup tables.

pub mod colormap;
pub mod lut;
pub mod preintegration;
pub mod vtk_color;
pub mod widget_geometry;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

/// A colour control point: linear RGB at a data value. `midpoint` and `sharpness` shape the
/// segment to the next point as VTK's do (3D Slicer's and ParaView's): the fraction of the
/// segment where the colour is halfway, and 0 (linear) to 1 (a step).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct ColorPoint {
    pub value: f64,
    pub color: [f64; 3],
    #[serde(default = "half", skip_serializing_if = "is_half")]
    pub midpoint: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub sharpness: f64,
}

/// An opacity control point: opacity per reference distance `ds0` at a data value, with VTK's
/// segment shape to the next point ([`ColorPoint`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct OpacityPoint {
    pub value: f64,
    pub opacity: f64,
    #[serde(default = "half", skip_serializing_if = "is_half")]
    pub midpoint: f64,
    #[serde(default, skip_serializing_if = "is_zero")]
    pub sharpness: f64,
}

fn half() -> f64 {
    0.5
}

fn is_half(x: &f64) -> bool {
    *x == 0.5
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl ColorPoint {
    /// A point on a linear segment.
    pub fn new(value: f64, color: [f64; 3]) -> ColorPoint {
        ColorPoint {
            value,
            color,
            midpoint: 0.5,
            sharpness: 0.0,
        }
    }
}

impl OpacityPoint {
    /// A point on a linear segment.
    pub fn new(value: f64, opacity: f64) -> OpacityPoint {
        OpacityPoint {
            value,
            opacity,
            midpoint: 0.5,
            sharpness: 0.0,
        }
    }
}

/// How colours are interpolated between points. `Rgb` and `Lab` are exact and work on linear RGB;
/// the `vtk-` spaces are VTK's, on the display (sRGB-encoded) colour with `vtkMath`'s conversions
/// ([`vtk_color`]): what 3D Slicer and ParaView show for the same points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum ColorSpace {
    /// Interpolate the linear RGB components linearly.
    Rgb,
    /// Interpolate in CIELAB (perceptually even ramps), converting back to linear RGB.
    Lab,
    /// VTK's RGB: the sRGB-encoded components linearly (Slicer's and ParaView's "RGB").
    VtkRgb,
    /// VTK's CIELAB (ParaView's "Lab").
    VtkLab,
    /// VTK's HSV, hue the short way round (ParaView's "HSV").
    VtkHsv,
    /// Moreland's diverging Msh interpolation as VTK implements it (ParaView's "Diverging").
    VtkDiverging,
}

impl ColorSpace {
    pub const ALL: [ColorSpace; 6] = [
        ColorSpace::Rgb,
        ColorSpace::Lab,
        ColorSpace::VtkRgb,
        ColorSpace::VtkLab,
        ColorSpace::VtkHsv,
        ColorSpace::VtkDiverging,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ColorSpace::Rgb => "linear RGB",
            ColorSpace::Lab => "CIELAB",
            ColorSpace::VtkRgb => "sRGB (VTK)",
            ColorSpace::VtkLab => "Lab (VTK)",
            ColorSpace::VtkHsv => "HSV (VTK)",
            ColorSpace::VtkDiverging => "diverging Msh (VTK)",
        }
    }

    /// The colour of a segment from `a` to `b` (linear RGB) at shape `s`.
    fn between(self, a: [f64; 3], b: [f64; 3], s: vtk_color::Shaped) -> [f64; 3] {
        use vtk_color as v;
        let hermite = matches!(s, v::Shaped::Hermite { .. });
        let display = |c: [f64; 3]| c.map(v::encode);
        let out = match self {
            ColorSpace::Rgb => s.triple(a, b),
            ColorSpace::Lab => lab_to_rgb(s.triple(rgb_to_lab(a), rgb_to_lab(b))),
            ColorSpace::VtkRgb => s.triple(display(a), display(b)).map(|c| v::decode(clamp_if(c, true))),
            ColorSpace::VtkLab => v::lab_to_rgb(s.triple(v::rgb_to_lab(display(a)), v::rgb_to_lab(display(b))))
                .map(|c| v::decode(clamp_if(c, hermite))),
            ColorSpace::VtkHsv => {
                let (h1, h2) = v::hsv_pair(display(a), display(b));
                v::hsv_back(s.triple(h1, h2)).map(|c| v::decode(clamp_if(c, hermite)))
            }
            ColorSpace::VtkDiverging => {
                let at = match s {
                    v::Shaped::Linear(t) | v::Shaped::Hermite { s: t, .. } => t,
                    v::Shaped::Step(second) => return if second { b } else { a },
                };
                v::diverging(at, display(a), display(b)).map(|c| v::decode(clamp_if(c, hermite)))
            }
        };
        if hermite && matches!(self, ColorSpace::Rgb | ColorSpace::Lab) {
            out.map(|c| c.clamp(0.0, 1.0))
        } else {
            out
        }
    }
}

/// VTK clamps a display component to [0, 1] after a Hermite segment; a linear one stays as its
/// space gives it (VTK's RGB never leaves the range between its two points, which are in it).
fn clamp_if(c: f64, clamp: bool) -> f64 {
    if clamp {
        c.clamp(0.0, 1.0)
    } else {
        c
    }
}

/// A 1D transfer function.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct TransferFunction1D {
    /// Colour points, sorted by value; constant beyond the ends.
    pub color: Vec<ColorPoint>,
    pub color_space: ColorSpace,
    /// Opacity points, sorted by value; constant beyond the ends.
    pub opacity: Vec<OpacityPoint>,
    /// The ray length (world units) for which the opacities hold.
    pub opacity_unit_distance: f64,
    /// A factor over normalised gradient magnitude |∇f| ∈ [0, 1] (points with `value` = |∇f|),
    /// multiplying the opacity; off if `None`.
    pub gradient_opacity: Option<Vec<OpacityPoint>>,
}

impl Default for TransferFunction1D {
    /// Grey ramp over [0, 1], opacity ramp from 0.1 to 0.9.
    fn default() -> Self {
        TransferFunction1D {
            color: vec![ColorPoint::new(0.0, [0.0; 3]), ColorPoint::new(1.0, [1.0; 3])],
            color_space: ColorSpace::Rgb,
            opacity: vec![OpacityPoint::new(0.1, 0.0), OpacityPoint::new(0.9, 0.8)],
            opacity_unit_distance: 1.0 / 64.0,
            gradient_opacity: None,
        }
    }
}

/// The segment of sorted points (`x_of` reads a point's value) that holds `x`: `Err(i)` beyond
/// the ends (point `i`'s value holds), else `Ok((i, t))` from point `i` to `i + 1` at fraction
/// `t`. A value on a point starts the segment after it. No allocation (it runs for every sample of
/// every ray).
#[inline]
fn segment<P>(pts: &[P], x_of: impl Fn(&P) -> f64, x: f64) -> Option<Result<(usize, f64), usize>> {
    match pts.len() {
        0 => None,
        1 => Some(Err(0)),
        n => {
            if !(x > x_of(&pts[0])) {
                return Some(Err(0));
            }
            if x >= x_of(&pts[n - 1]) {
                return Some(Err(n - 1));
            }
            let i = pts.partition_point(|p| x_of(p) <= x).clamp(1, n - 1);
            let (x0, x1) = (x_of(&pts[i - 1]), x_of(&pts[i]));
            let t = if x1 > x0 { (x - x0) / (x1 - x0) } else { 1.0 };
            Some(Ok((i - 1, t)))
        }
    }
}

/// Evaluates an opacity curve: piecewise linear, or VTK's curve where a point's midpoint or
/// sharpness says so (`vtkPiecewiseFunction`); constant beyond the ends.
pub fn opacity_at(points: &[OpacityPoint], x: f64) -> f64 {
    match segment(points, |p| p.value, x) {
        None => 0.0,
        Some(Err(i)) => points[i].opacity,
        Some(Ok((i, t))) => {
            let (a, b) = (&points[i], &points[i + 1]);
            if vtk_color::Shaped::is_curved(a.midpoint, a.sharpness) {
                vtk_color::opacity_shape(t, a.midpoint, a.sharpness).scalar(a.opacity, b.opacity)
            } else {
                a.opacity + (b.opacity - a.opacity) * t
            }
        }
    }
}

/// Whether every segment of these points is linear (midpoint ½, sharpness 0).
pub fn all_linear<'a>(shapes: impl IntoIterator<Item = (f64, f64)> + 'a) -> bool {
    shapes.into_iter().all(|(m, s)| !vtk_color::Shaped::is_curved(m, s))
}

impl TransferFunction1D {
    /// Straight colour and reference-distance opacity at a data value.
    pub fn eval(&self, value: f64) -> ([f64; 3], f64) {
        (self.color_at(value), opacity_at(&self.opacity, value).clamp(0.0, 1.0))
    }

    pub fn color_at(&self, value: f64) -> [f64; 3] {
        let n = self.color.len();
        // On the last point VTK ends its last segment (at fraction 1, through the colour space's
        // conversions) rather than returning the point's colour as beyond it.
        let seg = if n >= 2 && value == self.color[n - 1].value && self.color[n - 2].value < value {
            Some(Ok((n - 2, 1.0)))
        } else {
            segment(&self.color, |p| p.value, value)
        };
        match seg {
            None => [0.0; 3],
            Some(Err(i)) => self.color[i].color,
            Some(Ok((i, t))) => {
                let (a, b) = (&self.color[i], &self.color[i + 1]);
                if self.color_space == ColorSpace::Rgb && !vtk_color::Shaped::is_curved(a.midpoint, a.sharpness) {
                    return lerp3(a.color, b.color, t);
                }
                let s = vtk_color::color_shape(t, a.midpoint, a.sharpness);
                self.color_space.between(a.color, b.color, s)
            }
        }
    }

    /// Whether colour and opacity are linear between their points (a table of boundaries read
    /// linearly is exact where every point lies on one).
    pub fn linear_between_knots(&self) -> bool {
        self.color_space == ColorSpace::Rgb
            && all_linear(self.color.iter().map(|p| (p.midpoint, p.sharpness)))
            && all_linear(self.opacity.iter().map(|p| (p.midpoint, p.sharpness)))
    }

    /// The gradient-magnitude factor at normalised |∇f| (1 when off).
    pub fn gradient_factor(&self, g: f64) -> f64 {
        self.gradient_opacity
            .as_ref()
            .map(|p| opacity_at(p, g).max(0.0))
            .unwrap_or(1.0)
    }

    /// Bakes `n` entries over [lo, hi] (entry i at lo + (hi − lo)·i/(n − 1)): straight RGB and α.
    pub fn bake(&self, lo: f64, hi: f64, n: usize) -> Vec<[f32; 4]> {
        let n = n.max(2);
        (0..n)
            .map(|i| {
                let v = lo + (hi - lo) * i as f64 / (n - 1) as f64;
                let (c, a) = self.eval(v);
                [c[0] as f32, c[1] as f32, c[2] as f32, a as f32]
            })
            .collect()
    }
}

pub fn lerp3(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

/// Linear sRGB to XYZ (D65).
const RGB_TO_XYZ: [[f64; 3]; 3] = [
    [0.4124564, 0.3575761, 0.1804375],
    [0.2126729, 0.7151522, 0.0721750],
    [0.0193339, 0.1191920, 0.9503041],
];

/// The exact inverse of [`RGB_TO_XYZ`] (so that RGB → Lab → RGB round-trips to rounding).
fn xyz_to_rgb_matrix() -> [[f64; 3]; 3] {
    let m = RGB_TO_XYZ;
    let det = m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
        + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0]);
    let c = |r: usize, k: usize| {
        let (r1, r2, k1, k2) = ((r + 1) % 3, (r + 2) % 3, (k + 1) % 3, (k + 2) % 3);
        m[r1][k1] * m[r2][k2] - m[r1][k2] * m[r2][k1]
    };
    // inverse[i][j] = cofactor(j, i) / det
    std::array::from_fn(|i| std::array::from_fn(|j| c(j, i) / det))
}

/// Linear RGB (D65) to CIELAB.
pub fn rgb_to_lab(c: [f64; 3]) -> [f64; 3] {
    let m = RGB_TO_XYZ;
    let x = m[0][0] * c[0] + m[0][1] * c[1] + m[0][2] * c[2];
    let y = m[1][0] * c[0] + m[1][1] * c[1] + m[1][2] * c[2];
    let z = m[2][0] * c[0] + m[2][1] * c[1] + m[2][2] * c[2];
    let f = |t: f64| {
        if t > 216.0 / 24389.0 {
            t.cbrt()
        } else {
            (24389.0 / 27.0 * t + 16.0) / 116.0
        }
    };
    let (fx, fy, fz) = (f(x / 0.95047), f(y), f(z / 1.08883));
    [116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)]
}

/// CIELAB to linear RGB (D65), unclamped.
pub fn lab_to_rgb(l: [f64; 3]) -> [f64; 3] {
    let fy = (l[0] + 16.0) / 116.0;
    let (fx, fz) = (fy + l[1] / 500.0, fy - l[2] / 200.0);
    let inv = |t: f64| {
        if t * t * t > 216.0 / 24389.0 {
            t * t * t
        } else {
            (116.0 * t - 16.0) * 27.0 / 24389.0
        }
    };
    let (x, y, z) = (inv(fx) * 0.95047, inv(fy), inv(fz) * 1.08883);
    let m = xyz_to_rgb_matrix();
    [0, 1, 2].map(|r| m[r][0] * x + m[r][1] * y + m[r][2] * z)
}

/// The shape of a 2D widget over (value, normalised |∇f| ∈ [0, 1]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum WidgetShape {
    /// Constant inside [value_min, value_max] × [gradient_min, gradient_max].
    Box {
        value_min: f64,
        value_max: f64,
        gradient_min: f64,
        gradient_max: f64,
    },
    /// Kniss-style triangle: apex at (value, 0), widening to ±half_width at |∇f| = gradient_max;
    /// opacity falls linearly from the centre line to the edges.
    Triangle {
        value: f64,
        half_width: f64,
        gradient_min: f64,
        gradient_max: f64,
    },
    /// An axis-aligned Gaussian ellipse.
    Gaussian {
        value: f64,
        gradient: f64,
        sigma_value: f64,
        sigma_gradient: f64,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct Widget {
    pub shape: WidgetShape,
    pub color: [f64; 3],
    /// Peak opacity per reference distance.
    pub opacity: f64,
}

/// A 2D transfer function. Overlapping widgets combine as independent layers: the opacity is
/// `1 − Π(1 − α_i)` and the colour the α-weighted mean of the widgets' colours.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(default)]
pub struct TransferFunction2D {
    pub widgets: Vec<Widget>,
    pub opacity_unit_distance: f64,
}

impl Default for TransferFunction2D {
    fn default() -> Self {
        TransferFunction2D {
            widgets: Vec::new(),
            opacity_unit_distance: 1.0 / 64.0,
        }
    }
}

impl Widget {
    /// This widget's opacity at (value, g).
    pub fn alpha(&self, v: f64, g: f64) -> f64 {
        let a = match self.shape {
            WidgetShape::Box {
                value_min,
                value_max,
                gradient_min,
                gradient_max,
            } => f64::from(v >= value_min && v <= value_max && g >= gradient_min && g <= gradient_max),
            WidgetShape::Triangle {
                value,
                half_width,
                gradient_min,
                gradient_max,
            } => {
                if g < gradient_min || g > gradient_max || gradient_max <= 0.0 {
                    0.0
                } else {
                    let w = half_width * g / gradient_max;
                    if w <= 0.0 {
                        f64::from(v == value)
                    } else {
                        (1.0 - (v - value).abs() / w).max(0.0)
                    }
                }
            }
            WidgetShape::Gaussian {
                value,
                gradient,
                sigma_value,
                sigma_gradient,
            } => {
                let dv = (v - value) / sigma_value.max(1e-300);
                let dg = (g - gradient) / sigma_gradient.max(1e-300);
                (-0.5 * (dv * dv + dg * dg)).exp()
            }
        };
        (a * self.opacity).clamp(0.0, 1.0)
    }
}

impl TransferFunction2D {
    /// Straight colour and reference opacity at (value, normalised |∇f|).
    pub fn eval(&self, v: f64, g: f64) -> ([f64; 3], f64) {
        let (mut t, mut wsum, mut c) = (1.0, 0.0, [0.0; 3]);
        for w in &self.widgets {
            let a = w.alpha(v, g);
            if a > 0.0 {
                t *= 1.0 - a;
                wsum += a;
                for k in 0..3 {
                    c[k] += a * w.color[k];
                }
            }
        }
        if wsum > 0.0 {
            c = c.map(|x| x / wsum);
        }
        (c, 1.0 - t)
    }

    /// Bakes an `nv × ng` table (value fastest) over [lo, hi] × [0, 1].
    pub fn bake(&self, lo: f64, hi: f64, nv: usize, ng: usize) -> Vec<[f32; 4]> {
        let (nv, ng) = (nv.max(2), ng.max(2));
        let mut out = Vec::with_capacity(nv * ng);
        for j in 0..ng {
            let g = j as f64 / (ng - 1) as f64;
            for i in 0..nv {
                let v = lo + (hi - lo) * i as f64 / (nv - 1) as f64;
                let (c, a) = self.eval(v, g);
                out.push([c[0] as f32, c[1] as f32, c[2] as f32, a as f32]);
            }
        }
        out
    }
}

pub use colormap::Colormap;

/// The sRGB transfer function, decoded (IEC 61966-2-1).
pub fn srgb_to_linear(c: f64) -> f64 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// The value range a transfer function was designed on, in data units, with the unit where it is
/// calibrated (`"HU"` for CT in Hounsfield units). A preset records it so that the function can
/// follow a volume of another range ([`crate::transfer::Remap`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct DataRange {
    pub lo: f64,
    pub hi: f64,
    /// The values' unit where calibrated (`"HU"`), else `None`: a bare number.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit: Option<String>,
}

/// A linear map of data values from one range onto another, `to.0 + (v − from.0)·scale`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Remap {
    pub from: (f64, f64),
    pub to: (f64, f64),
}

impl Remap {
    /// The map of `from` onto `to`; `None` where either range is empty or not finite.
    pub fn new(from: (f64, f64), to: (f64, f64)) -> Option<Remap> {
        let ok = |(a, b): (f64, f64)| a.is_finite() && b.is_finite() && b > a;
        (ok(from) && ok(to)).then_some(Remap { from, to })
    }

    /// Data units of `to` per data unit of `from`.
    pub fn scale(&self) -> f64 {
        (self.to.1 - self.to.0) / (self.from.1 - self.from.0)
    }

    /// A value mapped.
    pub fn value(&self, v: f64) -> f64 {
        self.to.0 + (v - self.from.0) * self.scale()
    }

    /// A width (a distance along the value axis) mapped.
    pub fn width(&self, w: f64) -> f64 {
        w * self.scale()
    }
}

impl TransferFunction1D {
    /// The span of its colour and opacity points' values; `None` without two distinct values.
    pub fn knot_span(&self) -> Option<(f64, f64)> {
        let vals = self
            .color
            .iter()
            .map(|p| p.value)
            .chain(self.opacity.iter().map(|p| p.value));
        span_of(vals)
    }

    /// Moves every colour and opacity point by `m` (the gradient factor is over normalised |∇f|,
    /// which a value map does not change).
    pub fn remap(&mut self, m: &Remap) {
        for p in &mut self.color {
            p.value = m.value(p.value);
        }
        for p in &mut self.opacity {
            p.value = m.value(p.value);
        }
    }
}

impl TransferFunction2D {
    /// The span of its widgets' value extents; `None` without widgets.
    pub fn knot_span(&self) -> Option<(f64, f64)> {
        span_of(self.widgets.iter().flat_map(|w| {
            let (a, b) = match w.shape {
                WidgetShape::Box {
                    value_min, value_max, ..
                } => (value_min, value_max),
                WidgetShape::Triangle { value, half_width, .. } => (value - half_width, value + half_width),
                WidgetShape::Gaussian { value, sigma_value, .. } => {
                    (value - 2.0 * sigma_value, value + 2.0 * sigma_value)
                }
            };
            [a, b]
        }))
    }

    /// Moves and scales every widget along the value axis by `m` (the |∇f| axis is normalised).
    pub fn remap(&mut self, m: &Remap) {
        for w in &mut self.widgets {
            match &mut w.shape {
                WidgetShape::Box {
                    value_min, value_max, ..
                } => {
                    (*value_min, *value_max) = (m.value(*value_min), m.value(*value_max));
                }
                WidgetShape::Triangle { value, half_width, .. } => {
                    (*value, *half_width) = (m.value(*value), m.width(*half_width));
                }
                WidgetShape::Gaussian { value, sigma_value, .. } => {
                    (*value, *sigma_value) = (m.value(*value), m.width(*sigma_value));
                }
            }
        }
    }
}

/// The least and greatest of finite values, where they differ.
fn span_of(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    let (lo, hi) = vals
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
    (hi > lo).then_some((lo, hi))
}
