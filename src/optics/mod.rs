//! Optical models as plain functions (SPEC §1, §3, §5, §6): opacity correction, compositing of
//! associated colours, emission-only weighting, Blinn's gaseous layer, the phase functions and
//! the volume-illustration terms (Max's closed forms are tested through the renderers,
//! tests/render/oracles.rs). f64 throughout; every function is total (no NaN for any finite
//! input, `safe_pow` defines 0^0 = 1).

pub mod illustration;
pub mod phase;

/// α' = 1 − (1 − α)^r for a step of r reference distances, as `−expm1(r·ln1p(−α))` (SPEC §3.3:
/// exact for tiny α; r = 0 gives 0 even for α = 1). α is clamped to [0, 1], r to ≥ 0.
#[inline]
pub fn opacity_correct(alpha: f64, r: f64) -> f64 {
    let a = if alpha.is_nan() { 0.0 } else { alpha.clamp(0.0, 1.0) };
    let r = if r.is_nan() { 0.0 } else { r.max(0.0) };
    if r == 0.0 {
        return 0.0;
    }
    if a >= 1.0 {
        return 1.0;
    }
    (-(r * (-a).ln_1p()).exp_m1()).clamp(0.0, 1.0)
}

/// The optical depth of a segment of opacity α per unit of α, −ln(1 − α)/α (1 at α = 0), with α
/// clamped to [0, 1 − 2⁻²⁴] (an opaque segment's depth is infinite; this caps it near 16.6).
/// Emission-only compositing weights a segment's associated colour Cα by it, so that it adds
/// C·τ·ds, Max's source term g = Cτ integrated over the segment, exactly at any step (Cα alone is
/// C(1 − e^{−τ ds}), which saturates as the step grows: the image darkened with coarser steps).
#[inline]
pub fn depth_per_opacity(alpha: f64) -> f64 {
    let a = if alpha.is_nan() {
        0.0
    } else {
        alpha.clamp(0.0, 1.0 - 1.0 / 16_777_216.0)
    };
    if a < 1e-8 {
        1.0 + 0.5 * a
    } else {
        -(-a).ln_1p() / a
    }
}

/// `x^e` with the base clamped to ≥ 0 and 0^0 := 1 (SPEC §0 rule 3), never NaN for finite e ≥ 0.
#[inline]
pub fn safe_pow(x: f64, e: f64) -> f64 {
    if e == 0.0 {
        return 1.0;
    }
    let x = if x.is_nan() { 0.0 } else { x.max(0.0) };
    let r = x.powf(e);
    if r.is_finite() {
        r
    } else {
        f64::MAX
    }
}

/// An associated (premultiplied) RGBA sample or accumulation.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Rgba {
    pub c: [f64; 3],
    pub a: f64,
}

impl Rgba {
    /// Porter–Duff *over*: self in front of `back`.
    #[inline]
    pub fn over(self, back: Rgba) -> Rgba {
        let t = 1.0 - self.a;
        Rgba {
            c: [
                self.c[0] + t * back.c[0],
                self.c[1] + t * back.c[1],
                self.c[2] + t * back.c[2],
            ],
            a: self.a + t * back.a,
        }
    }
}

/// Front-to-back accumulation keeping transmittance (SPEC §0 rule 5).
#[derive(Clone, Copy, Debug)]
pub struct FrontToBack {
    pub c: [f64; 3],
    pub t: f64,
}

impl Default for FrontToBack {
    fn default() -> Self {
        FrontToBack { c: [0.0; 3], t: 1.0 }
    }
}

impl FrontToBack {
    /// Adds an associated sample behind what is accumulated.
    #[inline]
    pub fn add(&mut self, s: Rgba) {
        for k in 0..3 {
            self.c[k] += self.t * s.c[k];
        }
        self.t *= 1.0 - s.a;
    }
    pub fn result(&self) -> Rgba {
        Rgba {
            c: self.c,
            a: 1.0 - self.t,
        }
    }
}

/// Back-to-front compositing of associated samples listed front first.
pub fn composite_back_to_front(samples: &[Rgba]) -> Rgba {
    let mut acc = Rgba::default();
    for s in samples.iter().rev() {
        acc = s.over(acc);
    }
    acc
}

/// Front-to-back compositing of associated samples listed front first.
pub fn composite_front_to_back(samples: &[Rgba]) -> Rgba {
    let mut acc = FrontToBack::default();
    for s in samples {
        acc.add(*s);
    }
    acc.result()
}

/// Blinn 1982's single-scattering brightness of a layer of optical depth τ: albedo ω0, phase Φ
/// (sphere-average 1), μ = cos(normal, eye), μ0 = cos(normal, light), both clamped ≥ 1e-4:
/// B = ω0 Φ μ0/(μ + μ0) (1 − exp(−τ(1/μ + 1/μ0))); also the transparency exp(−τ/μ).
pub fn blinn_layer(omega0: f64, phase: f64, mu: f64, mu0: f64, tau: f64) -> (f64, f64) {
    let (mu, mu0) = (mu.abs().max(1e-4), mu0.abs().max(1e-4));
    let b = omega0 * phase * mu0 / (mu + mu0) * -(-(tau * (1.0 / mu + 1.0 / mu0))).exp_m1();
    (b, (-tau / mu).exp())
}
