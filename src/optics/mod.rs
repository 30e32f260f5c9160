//! Optical models as plain functions (SPEC §1, §3, §5, §6): opacity correction, compositing of
//! associated colours, Max's closed forms, Blinn's gaseous layer, the phase functions and the
//! volume-illustration terms. f64 throughout; every function is total (no NaN for any finite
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

/// φ(x) = (1 − e^{−x})/x with φ(0) = 1 (SPEC §3.3).
#[inline]
pub fn phi(x: f64) -> f64 {
    if x.abs() < 1e-12 {
        1.0 - 0.5 * x
    } else {
        -(-x).exp_m1() / x
    }
}

/// Emission–absorption over length D with constant extinction τ and constant source g, seen
/// through background I0: I = I0 e^{−τD} + g D φ(τD) (Max 1995).
pub fn emission_absorption_constant(i0: f64, tau: f64, g: f64, d: f64) -> f64 {
    let x = tau * d;
    i0 * (-x).exp() + g * d * phi(x)
}

/// Transmittance for extinction varying linearly from τ0 to τD over D: exp(−D(τ0 + τD)/2).
pub fn transmittance_linear(tau0: f64, tau_d: f64, d: f64) -> f64 {
    (-d * 0.5 * (tau0 + tau_d)).exp()
}

/// Blinn 1982's single-scattering brightness of a layer of optical depth τ: albedo ω0, phase Φ
/// (sphere-average 1), μ = cos(normal, eye), μ0 = cos(normal, light), both clamped ≥ 1e-4:
/// B = ω0 Φ μ0/(μ + μ0) (1 − exp(−τ(1/μ + 1/μ0))); also the transparency exp(−τ/μ).
pub fn blinn_layer(omega0: f64, phase: f64, mu: f64, mu0: f64, tau: f64) -> (f64, f64) {
    let (mu, mu0) = (mu.abs().max(1e-4), mu0.abs().max(1e-4));
    let b = omega0 * phase * mu0 / (mu + mu0) * -(-(tau * (1.0 / mu + 1.0 / mu0))).exp_m1();
    (b, (-tau / mu).exp())
}

/// A ray integral I = ∫₀ᴰ c(s) τ(s) exp(−∫₀ˢ τ) ds (front at s = 0, no background) by N steps of
/// a quadrature scheme (SPEC §4.1), for measuring convergence orders.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Quadrature {
    /// Sample at each segment's front end: α = 1 − e^{−τ ds}, Ĉ = c α (first order).
    LeftRiemann,
    /// Sample at each segment's midpoint (second order).
    Midpoint,
    /// Average τ and c of both segment ends (second order).
    Trapezoid,
}

pub fn ray_integral(tau: impl Fn(f64) -> f64, c: impl Fn(f64) -> f64, d: f64, n: usize, q: Quadrature) -> f64 {
    let ds = d / n as f64;
    let mut acc = FrontToBack::default();
    for i in 0..n {
        let (s0, s1) = (i as f64 * ds, (i + 1) as f64 * ds);
        let (t, col) = match q {
            Quadrature::LeftRiemann => (tau(s0), c(s0)),
            Quadrature::Midpoint => {
                let m = 0.5 * (s0 + s1);
                (tau(m), c(m))
            }
            Quadrature::Trapezoid => (0.5 * (tau(s0) + tau(s1)), 0.5 * (c(s0) + c(s1))),
        };
        let a = -(-t * ds).exp_m1();
        acc.add(Rgba { c: [col * a; 3], a });
    }
    acc.c[0]
}
