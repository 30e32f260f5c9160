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
    let [v0, v1, v2, v3] = v;
    if w < v0 {
        return (0.0, 0.0);
    }
    if w >= v3 {
        return (1.0, 0.0);
    }
    // Here v0 ≤ w < v3, so v3 − v0 > 0. Each branch divides once, by a product of the
    // non-negative differences that bound its numerator.
    let d30 = v3 - v0;
    if w < v1 {
        // Triangle cross-section near v0: F = (w−v0)³ / ((v1−v0)(v2−v0)(v3−v0)).
        let t = w - v0;
        let q = t * t / ((v1 - v0) * (v2 - v0) * d30);
        return (q * t, 3.0 * q);
    }
    if w >= v2 {
        // Triangle cross-section near v3: F = 1 − (v3−w)³ / ((v3−v0)(v3−v1)(v3−v2)).
        let t = v3 - w;
        let q = t * t / (d30 * (v3 - v1) * (v3 - v2));
        return (1.0 - q * t, 3.0 * q);
    }
    // Quadrilateral cross-section, v1 ≤ w < v2 (so v2 > v1). With a = v1−v0, L = v2−v1,
    // b = v3−v1, u = w−v1, s = u/L ∈ [0, 1):
    // F = a²/(d20 d30) + 3[a u (1 − s/2) + u² (1/2 − s/3)]/(d30 d20) + 3 u s (b/2 − u/3)/(d30 b)
    // M = 3[(w−v0)(1 − s)/d20 + (v3−w) s/b]/d30, every term non-negative.
    let (a, l, b, d20) = (v1 - v0, v2 - v1, v3 - v1, v2 - v0);
    let u = w - v1;
    let r = 1.0 / (l * d20 * b * d30);
    let s = u * (d20 * b * d30) * r;
    let (inv_d30d20, inv_d30b) = (l * b * r, l * d20 * r);
    let f = (a * a + 3.0 * (a * u * (1.0 - 0.5 * s) + u * u * (0.5 - s / 3.0))) * inv_d30d20 + 3.0 * u * s * (0.5 * b - u / 3.0) * inv_d30b;
    let m = 3.0 * ((w - v0) * (1.0 - s) * inv_d30d20 + (v3 - w) * s * inv_d30b);
    (f.min(1.0), m)
}

/// Sorts four values ascending (a fixed 5-comparator network).
#[inline]
pub fn sort4(mut v: [f64; 4]) -> [f64; 4] {
    #[inline]
    fn cs(v: &mut [f64; 4], i: usize, j: usize) {
        if v[j] < v[i] {
            v.swap(i, j);
        }
    }
    cs(&mut v, 0, 1);
    cs(&mut v, 2, 3);
    cs(&mut v, 0, 2);
    cs(&mut v, 1, 3);
    cs(&mut v, 1, 2);
    v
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

