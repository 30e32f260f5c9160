//! The contour spectrum of one simplex, in closed form (SPEC §7.1, Curry–Schoenberg): for a linear
//! function on a tetrahedron with vertex values v0 ≤ v1 ≤ v2 ≤ v3, the fraction of its volume below
//! w is the integral of a cubic B-spline density M with knots v0..v3, and the isosurface area is
//! `|∇f| · |σ| · M(w)`.
//!
//! The formulas are written as sums of non-negative terms and ratios in [0, 1], so that repeated or
//! nearly repeated knots (flat regions, integer data) never divide by zero or cancel.

/// The fraction `F(w)` of the tetrahedron's volume where f ≤ w, and the density `M(w) = F'(w)`
/// (right limits at the knots). `v` must be sorted ascending.
#[inline]
pub fn cdf_density(v: [f64; 4], w: f64) -> (f64, f64) {
    if w < v[0] {
        (0.0, 0.0)
    } else if w >= v[3] {
        (1.0, 0.0)
    } else if w < v[1] {
        Piece::lower(v).eval(v, w)
    } else if w >= v[2] {
        Piece::upper(v).eval(v, w)
    } else {
        Piece::middle(v).eval(v, w)
    }
}

/// One knot interval of F with its reciprocals computed once, for evaluating many isovalues of
/// that interval without branches or divisions (the spectrum's hot loop). Each constructor divides
/// once, by a product of the non-negative differences that bound the numerators, so no formula
/// cancels.
#[derive(Clone, Copy, Debug)]
pub enum Piece {
    /// v0 ≤ w < v1: F = (w−v0)³ / ((v1−v0)(v2−v0)(v3−v0)), a triangle cross-section.
    Lower { inv: f64 },
    /// v1 ≤ w < v2, a quadrilateral: with a = v1−v0, L = v2−v1, b = v3−v1, u = w−v1, s = u/L,
    /// F = a²/(d20 d30) + 3[a u (1 − s/2) + u² (1/2 − s/3)]/(d30 d20) + 3 u s (b/2 − u/3)/(d30 b),
    /// M = 3[(w−v0)(1 − s)/d20 + (v3−w) s/b]/d30; every term is non-negative.
    Middle { inv_l: f64, inv_d30d20: f64, inv_d30b: f64 },
    /// v2 ≤ w < v3: F = 1 − (v3−w)³ / ((v3−v0)(v3−v1)(v3−v2)).
    Upper { inv: f64 },
}

impl Piece {
    #[inline]
    pub fn lower(v: [f64; 4]) -> Piece {
        Piece::Lower {
            inv: 1.0 / ((v[1] - v[0]) * (v[2] - v[0]) * (v[3] - v[0])),
        }
    }
    #[inline]
    pub fn upper(v: [f64; 4]) -> Piece {
        Piece::Upper {
            inv: 1.0 / ((v[3] - v[0]) * (v[3] - v[1]) * (v[3] - v[2])),
        }
    }
    #[inline]
    pub fn middle(v: [f64; 4]) -> Piece {
        let (l, d20, b, d30) = (v[2] - v[1], v[2] - v[0], v[3] - v[1], v[3] - v[0]);
        let r = 1.0 / (l * d20 * b * d30);
        Piece::Middle {
            inv_l: d20 * b * d30 * r,
            inv_d30d20: l * b * r,
            inv_d30b: l * d20 * r,
        }
    }

    /// (F(w), M(w)) for w inside this piece's interval.
    #[inline(always)]
    pub fn eval(&self, v: [f64; 4], w: f64) -> (f64, f64) {
        match *self {
            Piece::Lower { inv } => {
                let t = w - v[0];
                let q = t * t * inv;
                (q * t, 3.0 * q)
            }
            Piece::Upper { inv } => {
                let t = v[3] - w;
                let q = t * t * inv;
                (1.0 - q * t, 3.0 * q)
            }
            Piece::Middle {
                inv_l,
                inv_d30d20,
                inv_d30b,
            } => {
                let (a, b, u) = (v[1] - v[0], v[3] - v[1], w - v[1]);
                let s = u * inv_l;
                let f = (a * a + 3.0 * (a * u * (1.0 - 0.5 * s) + u * u * (0.5 - s / 3.0))) * inv_d30d20
                    + 3.0 * u * s * (0.5 * b - u / 3.0) * inv_d30b;
                let m = 3.0 * ((w - v[0]) * (1.0 - s) * inv_d30d20 + (v[3] - w) * s * inv_d30b);
                (f.min(1.0), m)
            }
        }
    }
}

/// Sorts four values ascending: a 5-comparator network of branch-free min/max (the inputs of the
/// spectrum are never NaN), since data-dependent branches mispredict half the time here.
#[inline(always)]
pub fn sort4(v: [f64; 4]) -> [f64; 4] {
    // Plain comparisons rather than f64::min/max, whose NaN rules cost three extra instructions
    // per comparator (minsd/maxsd, vminpd/vmaxpd when vectorised).
    let mn = |a: f64, b: f64| if a < b { a } else { b };
    let mx = |a: f64, b: f64| if a < b { b } else { a };
    let (a, b) = (mn(v[0], v[1]), mx(v[0], v[1]));
    let (c, d) = (mn(v[2], v[3]), mx(v[2], v[3]));
    let (lo, m1) = (mn(a, c), mx(a, c));
    let (m2, hi) = (mn(b, d), mx(b, d));
    [lo, mn(m1, m2), mx(m1, m2), hi]
}

/// The level-set length `L(w)`, the enclosed area below w and the gradient integral `G(w)` of a
/// linear function on a triangle of area `area` with gradient magnitude `grad` (the 2-D contour
/// spectrum, SPEC §7.1; degree-1 B-spline). `v` sorted ascending.
pub fn triangle(v: [f64; 3], area: f64, grad: f64, w: f64) -> (f64, f64, f64) {
    let [v0, v1, v2] = v;
    if w < v0 || w >= v2 {
        return (0.0, if w >= v2 { area } else { 0.0 }, 0.0);
    }
    let d20 = v2 - v0;
    // The density of f over the triangle (a hat with knots v0, v1, v2) and its integral.
    let (cdf, m) = if w < v1 {
        let t = w - v0;
        let d10 = v1 - v0;
        ((t / d10) * (t / d20), 2.0 * (t / d10) / d20)
    } else {
        let t = v2 - w;
        let d21 = v2 - v1;
        (1.0 - (t / d21) * (t / d20), 2.0 * (t / d21) / d20)
    };
    (grad * area * m, area * cdf, grad * grad * area * m)
}
