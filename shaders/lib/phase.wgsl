// shaders/lib/phase.wgsl: the phase function's table.
// #if PHASE
// The phase function (single and multiple scattering, Blinn's gaseous layer, SPEC §5):
// Φ(cos θ) = 4π p(cos θ) tabulated at u.scatter.y cosines evenly over [−1, 1] (any phase function,
// mixtures and tables included), read linearly.
@group(0) @binding(9) var<storage, read> phase_table: array<f32>;

fn phase(cos_theta: f32) -> f32 {
    let n = u32(u.scatter.y);
    let t = clamp((cos_theta + 1.0) * 0.5, 0.0, 1.0) * f32(n - 1u);
    let i = min(u32(floor(t)), n - 2u);
    return mix(phase_table[i], phase_table[i + 1u], t - f32(i));
}
// #endif
