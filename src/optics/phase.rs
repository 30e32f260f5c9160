//! Phase functions (SPEC §5). `p(cos θ)` is the probability density over the sphere (∫ p dΩ = 1);
//! θ is the scattering angle (0 = forward). Blinn's sphere-average-1 form is `Φ = 4π p`.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The largest |g| of Henyey–Greenstein accepted (SPEC §5.1: the formula degenerates at |g| = 1).
pub const MAX_HG_G: f64 = 1.0 - 1e-3;

/// A phase function, or a weighted sum of them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(tag = "type", rename_all = "kebab-case")]
pub enum Phase {
    Isotropic,
    /// Φ = 1 + x1 cos θ, |x1| ≤ 1.
    Linear {
        x1: f64,
    },
    /// Lambert sphere (back-scattering): Φ = (8/3π)(sin θ − θ cos θ).
    LambertSphere,
    /// Φ = (3/4)(1 + cos² θ).
    Rayleigh,
    /// Henyey–Greenstein, g > 0 forward.
    HenyeyGreenstein {
        g: f64,
    },
    /// Φ tabulated at evenly spaced θ from 0 to π (normalised on use).
    Tabulated {
        values: Vec<f64>,
    },
    /// Σ wᵢ pᵢ / Σ wᵢ.
    Mixture {
        terms: Vec<WeightedPhase>,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
pub struct WeightedPhase {
    pub weight: f64,
    pub phase: Phase,
}

impl Phase {
    /// The density p(cos θ), 1/sr.
    pub fn p(&self, cos_theta: f64) -> f64 {
        let x = cos_theta.clamp(-1.0, 1.0);
        match self {
            Phase::Isotropic => 1.0 / (4.0 * PI),
            Phase::Linear { x1 } => (1.0 + x1.clamp(-1.0, 1.0) * x) / (4.0 * PI),
            Phase::LambertSphere => {
                let th = x.acos();
                8.0 / (3.0 * PI) * (th.sin() - th * x) / (4.0 * PI)
            }
            Phase::Rayleigh => 0.75 * (1.0 + x * x) / (4.0 * PI),
            Phase::HenyeyGreenstein { g } => hg(g.clamp(-MAX_HG_G, MAX_HG_G), x),
            Phase::Tabulated { values } => tabulated(values, x),
            Phase::Mixture { terms } => {
                let w: f64 = terms.iter().map(|t| t.weight.max(0.0)).sum();
                if w <= 0.0 {
                    return 1.0 / (4.0 * PI);
                }
                terms.iter().map(|t| t.weight.max(0.0) * t.phase.p(x)).sum::<f64>() / w
            }
        }
    }

    /// Samples cos θ from p, with ξ ∈ [0, 1). HG is inverted analytically (SPEC §5.3); the others
    /// by inverting a 2048-bin tabulated CDF.
    pub fn sample_cos(&self, xi: f64) -> f64 {
        match self {
            Phase::Isotropic => 1.0 - 2.0 * xi,
            Phase::HenyeyGreenstein { g } => {
                let g = g.clamp(-MAX_HG_G, MAX_HG_G);
                if g.abs() < 1e-3 {
                    1.0 - 2.0 * xi
                } else {
                    let s = (1.0 - g * g) / (1.0 - g + 2.0 * g * xi);
                    ((1.0 + g * g - s * s) / (2.0 * g)).clamp(-1.0, 1.0)
                }
            }
            _ => {
                const N: usize = 2048;
                // CDF over cos θ from −1 to 1 (p integrated over azimuth: 2π p dcosθ).
                let mut cdf = vec![0.0; N + 1];
                for i in 0..N {
                    let c = -1.0 + 2.0 * (i as f64 + 0.5) / N as f64;
                    cdf[i + 1] = cdf[i] + self.p(c).max(0.0) * 2.0 * PI * 2.0 / N as f64;
                }
                let total = cdf[N].max(1e-300);
                let target = xi * total;
                let i = cdf.partition_point(|&v| v < target).clamp(1, N);
                let (a, b) = (cdf[i - 1], cdf[i]);
                let t = if b > a { (target - a) / (b - a) } else { 0.5 };
                -1.0 + 2.0 * (i as f64 - 1.0 + t) / N as f64
            }
        }
    }
}

/// Henyey–Greenstein density with the cancellation-free denominator of SPEC §5.3.
pub fn hg(g: f64, x: f64) -> f64 {
    let d = if g >= 0.0 {
        (1.0 - g) * (1.0 - g) + 2.0 * g * (1.0 - x)
    } else {
        (1.0 + g) * (1.0 + g) - 2.0 * g * (1.0 + x)
    };
    (1.0 - g * g) / (4.0 * PI * d.max(1e-12).powf(1.5))
}

fn tabulated(values: &[f64], x: f64) -> f64 {
    if values.is_empty() {
        return 1.0 / (4.0 * PI);
    }
    let eval = |th: f64| {
        let f = th / PI * (values.len() - 1) as f64;
        let i = (f.floor() as usize).min(values.len() - 1);
        let j = (i + 1).min(values.len() - 1);
        let t = f - i as f64;
        (values[i] * (1.0 - t) + values[j] * t).max(0.0)
    };
    // Normalise: (1/2)∫ Φ sin θ dθ = 1, exactly for the piecewise-linear table:
    // ∫ (v0 + m(θ − θ0)) sin θ dθ = [−(v0 + m(θ − θ0)) cos θ + m sin θ] over each piece.
    let h = PI / (values.len().max(2) - 1) as f64;
    let mut integral = 0.0;
    for i in 0..values.len().saturating_sub(1) {
        let (t0, t1) = (i as f64 * h, (i + 1) as f64 * h);
        let (v0, v1) = (values[i].max(0.0), values[i + 1].max(0.0));
        let m = (v1 - v0) / h;
        let f = |t: f64| -(v0 + m * (t - t0)) * t.cos() + m * t.sin();
        integral += f(t1) - f(t0);
    }
    let avg = if values.len() == 1 {
        values[0].max(0.0)
    } else {
        0.5 * integral
    };
    if avg <= 0.0 {
        return 1.0 / (4.0 * PI);
    }
    eval(x.acos()) / avg / (4.0 * PI)
}
