//! Colour interpolation as VTK does it, the maths behind 3D Slicer's and ParaView's transfer
//! functions, so that a preset imported from them looks as it does there.
//!
//! VTK works on the display (sRGB-encoded) components. Its CIELAB (`vtkMath::RGBToLab`) uses
//! four-digit sRGB matrices and the white point (0.9505, 1, 1.089), and scales an out-of-gamut
//! result down by its largest component; its HSV wraps hue the short way round; its diverging
//! space is Moreland's Msh (2009), with a white inserted between distinct saturated ends. None of
//! these are exact inverses of the IEC 61966-2-1 definitions ([`super::rgb_to_lab`]), and the
//! differences reach 0.08 of a component near the gamut's edge: a ParaView map interpolated in
//! exact CIELAB would not be ParaView's map. The segment shaping (midpoint and sharpness, a
//! modified Hermite curve) is `vtkPiecewiseFunction::GetTable`'s and
//! `vtkColorTransferFunction::GetTable`'s.

use std::f64::consts::PI;

/// sRGB decoding, as `vtkMath::RGBToXYZ` does it.
pub fn decode(c: f64) -> f64 {
    if c > 0.04045 {
        ((c + 0.055) / 1.055).powf(2.4)
    } else {
        c / 12.92
    }
}

/// A linear colour component as the display value a peer's file gets: clamped, encoded, and
/// rounded to 1e-12 so that a decoded 1 is written as 1 again (not 0.9999999999999999).
pub fn written(c: f64) -> f64 {
    (encode(c.clamp(0.0, 1.0)) * 1e12).round() / 1e12
}

/// sRGB encoding, as `vtkMath::XYZToRGB` does it (no clipping).
pub fn encode(c: f64) -> f64 {
    if c > 0.0031308 {
        1.055 * c.powf(1.0 / 2.4) - 0.055
    } else {
        12.92 * c
    }
}

const WHITE: [f64; 3] = [0.9505, 1.0, 1.089];

/// `vtkMath::RGBToLab` of a display colour.
pub fn rgb_to_lab(c: [f64; 3]) -> [f64; 3] {
    let [r, g, b] = c.map(decode);
    let xyz = [
        r * 0.4124 + g * 0.3576 + b * 0.1805,
        r * 0.2126 + g * 0.7152 + b * 0.0722,
        r * 0.0193 + g * 0.1192 + b * 0.9505,
    ];
    let f = |t: f64| {
        if t > 0.008856 {
            t.powf(1.0 / 3.0)
        } else {
            7.787 * t + 16.0 / 116.0
        }
    };
    let [x, y, z] = [0, 1, 2].map(|i| f(xyz[i] / WHITE[i]));
    [116.0 * y - 16.0, 500.0 * (x - y), 200.0 * (y - z)]
}

/// `vtkMath::LabToRGB`: a display colour, scaled into the gamut and clamped at 0 as VTK does.
pub fn lab_to_rgb(lab: [f64; 3]) -> [f64; 3] {
    let y = (lab[0] + 16.0) / 116.0;
    let (x, z) = (lab[1] / 500.0 + y, y - lab[2] / 200.0);
    let inv = |t: f64| {
        if t.powi(3) > 0.008856 {
            t.powi(3)
        } else {
            (t - 16.0 / 116.0) / 7.787
        }
    };
    let [x, y, z] = [inv(x) * WHITE[0], inv(y) * WHITE[1], inv(z) * WHITE[2]];
    let rgb = [
        x * 3.2406 + y * -1.5372 + z * -0.4986,
        x * -0.9689 + y * 1.8758 + z * 0.0415,
        x * 0.0557 + y * -0.2040 + z * 1.0570,
    ]
    .map(encode);
    let max = rgb[0].max(rgb[1]).max(rgb[2]);
    let scaled = if max > 1.0 { rgb.map(|c| c / max) } else { rgb };
    scaled.map(|c| c.max(0.0))
}

/// `vtkMath::RGBToHSV` (hue in [0, 1)), quirks and all: green never lowers the minimum when it
/// raised the maximum.
pub fn rgb_to_hsv([r, g, b]: [f64; 3]) -> [f64; 3] {
    let (mut max, mut min) = (r, r);
    if g > max {
        max = g;
    } else if g < min {
        min = g;
    }
    if b > max {
        max = b;
    } else if b < min {
        min = b;
    }
    let v = max;
    let s = if v > 0.0 { (max - min) / max } else { 0.0 };
    let h = if s > 0.0 {
        let h = if r == max {
            (g - b) / (max - min) / 6.0
        } else if g == max {
            1.0 / 3.0 + (b - r) / (max - min) / 6.0
        } else {
            2.0 / 3.0 + (r - g) / (max - min) / 6.0
        };
        if h < 0.0 {
            h + 1.0
        } else {
            h
        }
    } else {
        0.0
    };
    [h, s, v]
}

/// `vtkMath::HSVToRGB`.
pub fn hsv_to_rgb([h, s, v]: [f64; 3]) -> [f64; 3] {
    let sixth = 1.0 / 6.0;
    let [r, g, b] = if h > sixth && h <= 2.0 * sixth {
        [(2.0 * sixth - h) / sixth, 1.0, 0.0]
    } else if h > 2.0 * sixth && h <= 0.5 {
        [0.0, 1.0, (h - 2.0 * sixth) / sixth]
    } else if h > 0.5 && h <= 4.0 * sixth {
        [0.0, (4.0 * sixth - h) / sixth, 1.0]
    } else if h > 4.0 * sixth && h <= 5.0 * sixth {
        [(h - 4.0 * sixth) / sixth, 0.0, 1.0]
    } else if h > 5.0 * sixth && h <= 1.0 {
        [1.0, 0.0, (1.0 - h) / sixth]
    } else {
        [1.0, h / sixth, 0.0]
    };
    [r, g, b].map(|c| (s * c + (1.0 - s)) * v)
}

/// Two HSV colours with hue unwrapped the short way round (VTK's `HSVWrap`, on by default).
pub fn hsv_pair(a: [f64; 3], b: [f64; 3]) -> ([f64; 3], [f64; 3]) {
    let (mut h1, mut h2) = (rgb_to_hsv(a), rgb_to_hsv(b));
    if (h1[0] - h2[0]).abs() > 0.5 {
        if h1[0] > h2[0] {
            h1[0] -= 1.0;
        } else {
            h2[0] -= 1.0;
        }
    }
    (h1, h2)
}

/// An interpolated HSV colour back to RGB, hue brought back into [0, 1).
pub fn hsv_back(mut hsv: [f64; 3]) -> [f64; 3] {
    if hsv[0] < 0.0 {
        hsv[0] += 1.0;
    }
    hsv_to_rgb(hsv)
}

fn lab_to_msh([l, a, b]: [f64; 3]) -> [f64; 3] {
    let m = (l * l + a * a + b * b).sqrt();
    let s = if m > 0.001 { (l / m).acos() } else { 0.0 };
    let h = if s > 0.001 { b.atan2(a) } else { 0.0 };
    [m, s, h]
}

fn msh_to_lab([m, s, h]: [f64; 3]) -> [f64; 3] {
    [m * s.cos(), m * s.sin() * h.cos(), m * s.sin() * h.sin()]
}

/// The signed smallest angle from `a2` to `a1`, in [−π, π].
fn angle_diff(a1: f64, a2: f64) -> f64 {
    let mut d = a1 - a2;
    if d >= 0.0 {
        while d >= 2.0 * PI {
            d -= 2.0 * PI;
        }
        if d > PI {
            d = 2.0 * PI - d;
        }
    } else {
        while d <= -2.0 * PI {
            d += 2.0 * PI;
        }
        if d < -PI {
            d += 2.0 * PI;
        }
    }
    d
}

/// A hue for an unsaturated end that keeps the perceptual change of the ramp near constant.
fn adjust_hue(msh: [f64; 3], unsat_m: f64) -> f64 {
    if msh[0] >= unsat_m - 0.1 {
        return msh[2];
    }
    let spin = msh[1] * (unsat_m * unsat_m - msh[0] * msh[0]).sqrt() / (msh[0] * msh[1].sin());
    if msh[2] > -0.3 * PI {
        msh[2] + spin
    } else {
        msh[2] - spin
    }
}

/// Moreland's diverging interpolation between two display colours at `s` ∈ [0, 1].
pub fn diverging(mut s: f64, c1: [f64; 3], c2: [f64; 3]) -> [f64; 3] {
    let mut m1 = lab_to_msh(rgb_to_lab(c1));
    let mut m2 = lab_to_msh(rgb_to_lab(c2));
    if m1[1] > 0.05 && m2[1] > 0.05 && angle_diff(m1[2], m2[2]).abs() > 0.33 * PI {
        let mid = m1[0].max(m2[0]).max(88.0);
        if s < 0.5 {
            m2 = [mid, 0.0, 0.0];
            s *= 2.0;
        } else {
            m1 = [mid, 0.0, 0.0];
            s = 2.0 * s - 1.0;
        }
    }
    if m1[1] < 0.05 && m2[1] > 0.05 {
        m1[2] = adjust_hue(m2, m1[0]);
    } else if m2[1] < 0.05 && m1[1] > 0.05 {
        m2[2] = adjust_hue(m1, m2[0]);
    }
    let msh = [
        (1.0 - s) * m1[0] + s * m2[0],
        (1.0 - s) * m1[1] + s * m2[1],
        m1[2] + s * angle_diff(m2[2], m1[2]),
    ];
    lab_to_rgb(msh_to_lab(msh))
}

/// How a segment between two points is traversed at fraction `t` of its length: VTK's midpoint
/// (where the value is halfway, as a fraction of the segment) and sharpness (0 linear, 1 a step).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shaped {
    /// Linear at this fraction.
    Linear(f64),
    /// A step: the first point's value (false) or the second's (true).
    Step(bool),
    /// VTK's modified Hermite curve: the weights of the two values and of their difference,
    /// and the compressed fraction (what the diverging space interpolates at).
    Hermite { h1: f64, h2: f64, ht: f64, s: f64 },
}

/// VTK's midpoint adjustment of `t`; the midpoint is kept off the ends (1e-5) as VTK keeps it.
fn midpoint_adjusted(t: f64, midpoint: f64) -> f64 {
    let m = midpoint.clamp(1e-5, 1.0 - 1e-5);
    if t < m {
        0.5 * t / m
    } else {
        0.5 + 0.5 * (t - m) / (1.0 - m)
    }
}

/// The Hermite weights at the adjusted fraction `s` for `sharpness`.
fn hermite(s: f64, sharpness: f64) -> Shaped {
    let e = 1.0 + 10.0 * sharpness;
    let s = if s < 0.5 {
        0.5 * (2.0 * s).powf(e)
    } else if s > 0.5 {
        1.0 - 0.5 * (2.0 * (1.0 - s)).powf(e)
    } else {
        s
    };
    let (ss, sss) = (s * s, s * s * s);
    let h1 = 2.0 * sss - 3.0 * ss + 1.0;
    let h2 = -2.0 * sss + 3.0 * ss;
    let h3 = sss - 2.0 * ss + s;
    let h4 = sss - ss;
    Hermite {
        h1,
        h2,
        ht: (h3 + h4) * (1.0 - sharpness),
        s,
    }
}

use Shaped::Hermite;

/// The shape of a colour segment (`vtkColorTransferFunction`): a sharpness above 0.99 is a step.
pub fn color_shape(t: f64, midpoint: f64, sharpness: f64) -> Shaped {
    let s = midpoint_adjusted(t, midpoint);
    if sharpness > 0.99 {
        Shaped::Step(s >= 0.5)
    } else if sharpness < 0.01 {
        Shaped::Linear(s)
    } else {
        hermite(s, sharpness)
    }
}

/// The shape of an opacity segment (`vtkPiecewiseFunction`): there a sharpness above 0.99 goes
/// on to the Hermite curve (VTK's step assignment is overwritten), nearly but not quite a step.
pub fn opacity_shape(t: f64, midpoint: f64, sharpness: f64) -> Shaped {
    let s = midpoint_adjusted(t, midpoint);
    if sharpness < 0.01 {
        Shaped::Linear(s)
    } else {
        hermite(s, sharpness)
    }
}

impl Shaped {
    /// The shaped value between `a` and `b` (a Hermite value clamped between them, as VTK's
    /// piecewise function clamps it).
    pub fn scalar(self, a: f64, b: f64) -> f64 {
        match self {
            Shaped::Linear(s) => (1.0 - s) * a + s * b,
            Shaped::Step(second) => {
                if second {
                    b
                } else {
                    a
                }
            }
            Hermite { h1, h2, ht, .. } => (h1 * a + h2 * b + ht * (b - a)).clamp(a.min(b), a.max(b)),
        }
    }

    /// The shaped point between two colours in some space, unclamped.
    pub fn triple(self, a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
        match self {
            Shaped::Linear(s) => [0, 1, 2].map(|i| (1.0 - s) * a[i] + s * b[i]),
            Shaped::Step(second) => {
                if second {
                    b
                } else {
                    a
                }
            }
            Hermite { h1, h2, ht, .. } => [0, 1, 2].map(|i| h1 * a[i] + h2 * b[i] + ht * (b[i] - a[i])),
        }
    }

    /// Whether a point's midpoint and sharpness shape its segment (anything but ½ and 0, the
    /// plain linear fraction).
    pub fn is_curved(midpoint: f64, sharpness: f64) -> bool {
        midpoint != 0.5 || sharpness != 0.0
    }
}
