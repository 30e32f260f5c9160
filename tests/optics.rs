//! Optics as plain functions against SPEC's oracles: compositing (§1), Wittenbrink's worked example
//! (§2), opacity correction (§3), pre-integration tables (§4), phase functions and Blinn (§5), the
//! illustration terms (§6). Max's closed forms go through the renderers (tests/render/oracles.rs).

use crate::support::assert_close;
use glam::DVec3;
use volstudio::optics::illustration as il;
use volstudio::optics::phase::Phase;
use volstudio::optics::*;
use volstudio::render::cpu::blend_preclassified;
use volstudio::transfer::preintegration::PreIntegrationTable;

fn rnd(seed: &mut u64) -> f64 {
    *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*seed >> 11) as f64 / (1u64 << 53) as f64
}

#[test]
fn front_to_back_equals_back_to_front_and_over_is_associative() {
    let mut s = 7u64;
    let samples: Vec<Rgba> = (0..50)
        .map(|_| {
            let a = rnd(&mut s);
            Rgba { c: [0.7 * a; 3], a }
        })
        .collect();
    let f = composite_front_to_back(&samples);
    let b = composite_back_to_front(&samples);
    assert!(
        (f.c[0] - b.c[0]).abs() <= 5e-16 && (f.a - b.a).abs() <= 5e-16,
        "{f:?} vs {b:?}"
    );
    // Constant straight colour telescopes: Σ C αᵢ Πⱼ<ᵢ(1 − αⱼ) = C (1 − Π(1 − αᵢ)).
    let t: f64 = samples.iter().map(|x| 1.0 - x.a).product();
    assert_close(f.c[0], 0.7 * (1.0 - t), 1e-15, "telescoping");
    let (x, y, z) = (samples[0], samples[1], samples[2]);
    let l = x.over(y).over(z);
    let r = x.over(y.over(z));
    assert_close(l.c[0], r.c[0], 1e-15, "associativity (up to rounding)");
    // N identical samples: 1 − (1 − α)^N; α = 0.1, N = 10 → 0.6513215599.
    let ten = vec![Rgba { c: [0.1; 3], a: 0.1 }; 10];
    assert_close(composite_front_to_back(&ten).a, 0.6513215599, 1e-10, "10 × 0.1");
}

#[test]
fn wittenbrink_worked_example() {
    // SPEC §2.2: v0 = (C 0, α 0), v1 = (C 1, α 1), samples at t = 0, 0.5, 1.
    let at = |t: f64, ow: bool| {
        let (c, a) = blend_preclassified(&[(1.0 - t, [0.0; 3], 0.0), (t, [1.0; 3], 1.0)], ow);
        Rgba { c: c.map(|x| x * a), a }
    };
    for (ow, c12, c123) in [(false, 0.25, 0.75), (true, 0.5, 1.0)] {
        let s: Vec<Rgba> = [0.0, 0.5, 1.0].iter().map(|&t| at(t, ow)).collect();
        assert_close(
            composite_front_to_back(&s[..2]).c[0],
            c12,
            1e-15,
            &format!("C12 (opacity-weighted {ow})"),
        );
        assert_close(composite_front_to_back(&s[..2]).a, 0.5, 1e-15, "α12");
        assert_close(
            composite_front_to_back(&s).c[0],
            c123,
            1e-15,
            &format!("C123 (opacity-weighted {ow})"),
        );
    }
    // Changing the colour of the α = 0 voxel changes nothing with opacity weighting…
    let ow = blend_preclassified(&[(0.5, [0.9, 0.1, 0.3], 0.0), (0.5, [1.0; 3], 1.0)], true);
    assert_eq!(ow.0, [1.0; 3]);
    // …but bleeds into separate interpolation.
    let sep = blend_preclassified(&[(0.5, [0.9, 0.1, 0.3], 0.0), (0.5, [1.0; 3], 1.0)], false);
    assert_ne!(sep.0, [1.0; 3]);
}

#[test]
fn opacity_correction_values_and_precision() {
    assert_close(opacity_correct(0.5, 2.0), 0.75, 1e-15, "α 0.5, r 2");
    assert_close(opacity_correct(0.5, 0.5), 0.2928932188, 1e-10, "α 0.5, r 0.5");
    assert_close(opacity_correct(0.1, 0.5), 0.0513167019, 1e-10, "α 0.1, r 0.5");
    // SPEC §3.3: naive f32 gives 0 for α = 1e-9, r = 1e-3; the true value is 1e-12.
    assert_close(opacity_correct(1e-9, 1e-3), 1e-12, 1e-18, "tiny α");
    assert_eq!(opacity_correct(1.0, 0.0), 0.0, "zero-length step, even at α = 1");
    assert_eq!(opacity_correct(1.0, 0.3), 1.0);
    for (a, r) in [
        (f64::NAN, 1.0),
        (2.0, 1.0),
        (-1.0, 1.0),
        (0.5, f64::INFINITY),
        (0.5, -3.0),
    ] {
        let x = opacity_correct(a, r);
        assert!(x.is_finite() && (0.0..=1.0).contains(&x), "α {a}, r {r} → {x}");
    }
    assert_eq!(safe_pow(0.0, 0.0), 1.0, "0^0 := 1");
    assert_eq!(safe_pow(-0.5, 0.5), 0.0, "negative bases clamp to 0");
}

#[test]
fn preintegration_tables_incremental_equals_brute_force() {
    let mut s = 99u64;
    for _ in 0..3 {
        let lut: Vec<[f32; 4]> = (0..48)
            .map(|_| {
                [
                    rnd(&mut s) as f32,
                    rnd(&mut s) as f32,
                    rnd(&mut s) as f32,
                    (rnd(&mut s) * 0.99) as f32,
                ]
            })
            .collect();
        let r = 0.7;
        let a = PreIntegrationTable::incremental(&lut, r);
        let b = PreIntegrationTable::brute_force(&lut, r);
        for (x, y) in a.entries.iter().zip(&b.entries) {
            for k in 0..4 {
                assert!((x[k] - y[k]).abs() < 1e-5, "{x:?} vs {y:?}");
            }
        }
        // Diagonal = one sample with opacity correction.
        for i in 0..48 {
            let want = opacity_correct(lut[i][3] as f64, r);
            assert_close(a.entries[i + 48 * i][3], want, 1e-12, "diagonal α");
        }
        // Opacity is symmetric in (s_f, s_b); colour is not.
        assert_close(
            a.entries[3 + 48 * 20][3],
            a.entries[20 + 48 * 3][3],
            1e-9,
            "α symmetric",
        );
    }
    // Runs of entries that are opaque but not quite: each removal from a window divides by
    // 1 − α (here ~1e-3), and successive ones multiply the rounding error, until a rebuild; a
    // CT-like ramp to α = 0.6 over a long segment (r = 8) gave errors of 0.2 in rendered pixels.
    let lut: Vec<[f32; 4]> = (0..256)
        .map(|i| {
            let a = if i < 13 { 0.0 } else { 0.6 * (i - 13) as f32 / 242.0 };
            [0.1 + 0.9 * i as f32 / 255.0, 0.5, 0.9 - 0.8 * i as f32 / 255.0, a]
        })
        .collect();
    for r in [2.0, 8.0, 30.0] {
        let a = PreIntegrationTable::incremental(&lut, r);
        let b = PreIntegrationTable::brute_force(&lut, r);
        let worst = a
            .entries
            .iter()
            .zip(&b.entries)
            .map(|(x, y)| (0..4).map(|k| (x[k] - y[k]).abs()).fold(0.0, f64::max))
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "r = {r}: incremental vs brute force, worst {worst:e}");
    }
    // Nearly opaque entries take the direct path instead of dividing by 1 − α.
    let lut = vec![[1.0, 0.5, 0.2, 1.0f32]; 8];
    let t = PreIntegrationTable::incremental(&lut, 1.0);
    assert!(t.entries.iter().all(|e| e.iter().all(|x| x.is_finite())));
}

/// The sphere average (1/2)∫ Φ sin θ dθ with Φ = 4π p, by the midpoint rule.
fn sphere_average(p: &Phase) -> f64 {
    let n = 200_000;
    let h = std::f64::consts::PI / n as f64;
    (0..n)
        .map(|i| {
            let th = (i as f64 + 0.5) * h;
            4.0 * std::f64::consts::PI * p.p(th.cos()) * th.sin()
        })
        .sum::<f64>()
        * h
        * 0.5
}

#[test]
fn phase_functions_integrate_to_one_with_spec_values() {
    use std::f64::consts::PI;
    let all = [
        Phase::Isotropic,
        Phase::Linear { x1: 0.7 },
        Phase::Rayleigh,
        Phase::HenyeyGreenstein { g: 0.0 },
        Phase::HenyeyGreenstein { g: 0.5 },
        Phase::HenyeyGreenstein { g: 0.9 },
        Phase::HenyeyGreenstein { g: -0.9 },
        Phase::LambertSphere,
        Phase::Tabulated {
            values: vec![3.0, 2.0, 1.0, 0.5, 0.2],
        },
        Phase::Mixture {
            terms: vec![
                volstudio::optics::phase::WeightedPhase {
                    weight: 2.0,
                    phase: Phase::Rayleigh,
                },
                volstudio::optics::phase::WeightedPhase {
                    weight: 1.0,
                    phase: Phase::HenyeyGreenstein { g: 0.6 },
                },
            ],
        },
    ];
    for p in &all {
        assert_close(sphere_average(p), 1.0, 1e-6, &format!("{p:?}"));
    }
    // HG g = 0.99 is peaked: integrate more finely near θ = 0.
    let hg99 = Phase::HenyeyGreenstein { g: 0.99 };
    let n = 2_000_000;
    let avg: f64 = (0..n)
        .map(|i| {
            let x = -1.0 + 2.0 * (i as f64 + 0.5) / n as f64;
            hg99.p(x)
        })
        .sum::<f64>()
        * 2.0
        / n as f64
        * 2.0
        * PI;
    assert_close(avg, 1.0, 1e-4, "HG 0.99");
    assert_close(Phase::HenyeyGreenstein { g: 0.5 }.p(1.0), 0.4774648293, 1e-9, "HG p(0)");
    assert_close(
        Phase::HenyeyGreenstein { g: 0.5 }.p(-1.0),
        0.0176838826,
        1e-9,
        "HG p(π)",
    );
    assert_close(Phase::Rayleigh.p(1.0), 0.1193662073, 1e-9, "Rayleigh p(0)");
    assert_close(Phase::Rayleigh.p(0.0), 0.0596831037, 1e-9, "Rayleigh p(π/2)");
    // Lambert sphere: maximal at back-scattering (θ = π), (8/3)/(4π).
    assert_close(Phase::LambertSphere.p(-1.0), 0.2122065908, 1e-9, "Lambert back");
    assert!(Phase::LambertSphere.p(-1.0) > Phase::LambertSphere.p(0.0) && Phase::LambertSphere.p(1.0) < 1e-12);
    // Mean cosine of HG is g, and sampling reproduces it.
    for g in [0.3, 0.8, -0.5] {
        let p = Phase::HenyeyGreenstein { g };
        let n = 100_000;
        let mean: f64 = (0..n)
            .map(|i| {
                let x = -1.0 + 2.0 * (i as f64 + 0.5) / n as f64;
                x * p.p(x)
            })
            .sum::<f64>()
            * 2.0
            / n as f64
            * 2.0
            * PI;
        assert_close(mean, g, 1e-4, "HG mean cosine");
        let sampled: f64 = (0..n).map(|i| p.sample_cos((i as f64 + 0.5) / n as f64)).sum::<f64>() / n as f64;
        assert_close(sampled, g, 1e-3, "HG sampled mean cosine");
    }
    // Tabulated sampling has the same mean as its density.
    let r = Phase::Rayleigh;
    let sampled: f64 = (0..20000)
        .map(|i| r.sample_cos((i as f64 + 0.5) / 20000.0))
        .sum::<f64>()
        / 20000.0;
    assert_close(sampled, 0.0, 2e-3, "Rayleigh mean cosine 0");
    // |g| → 1 stays finite (clamped).
    assert!(Phase::HenyeyGreenstein { g: 1.0 }.p(1.0).is_finite());
    assert!(Phase::HenyeyGreenstein { g: -1.0 }.sample_cos(0.3).is_finite());
}

#[test]
fn blinn_layer_values() {
    // SPEC §5.4.
    let (b, _) = blinn_layer(1.0, 1.0, 1.0, 1.0, 1.0);
    assert_close(b, 0.4323323584, 1e-10, "B(τ = 1)");
    assert_close(blinn_layer(1.0, 1.0, 1.0, 1.0, 1e6).0, 0.5, 1e-12, "thick limit");
    assert_close(blinn_layer(1.0, 1.0, 1.0, 1.0, 0.01).0, 0.0099007, 1e-7, "thin: ≈ τ/μ");
    let (b, t) = blinn_layer(1.0, 1.0, 0.0, 0.0, 1.0);
    assert!(b.is_finite() && t.is_finite(), "grazing angles clamp");
}

#[test]
fn illustration_terms_match_spec_values_and_identities() {
    // SPEC §6.4.
    assert_close(il::boundary_factor(0.7, 10.0, 2.0, 1.0), 10.7, 1e-12, "|∇f| = 1");
    assert_close(il::boundary_factor(0.7, 10.0, 2.0, 0.5), 3.2, 1e-12, "|∇f| = 0.5");
    assert_close(il::silhouette_factor(0.9, 50.0, 0.25, 0.0), 50.9, 1e-12, "n ⟂ V");
    assert_close(il::silhouette_factor(0.9, 50.0, 0.25, 1.0), 0.9, 1e-12, "n ∥ V");
    assert_close(il::silhouette_factor(0.9, 50.0, 0.0, 1.0), 50.9, 1e-12, "k_se = 0");
    assert_close(
        il::silhouette_factor(0.9, 50.0, 0.25, 1.0 + 1e-12),
        0.9,
        1e-12,
        "|n·V| > 1 by rounding",
    );
    let c = il::distance_blend([1.0, 0.5, 0.0], [0.0, 0.0, 1.0], 1.0, 0.5, 0.25);
    assert_eq!(c, [0.5, 0.25, 0.5], "d = 0.25, k_ds 1, k_de 0.5 → half way");
    let l = DVec3::new(0.0, 0.0, 1.0);
    let t = |n: [f64; 3]| il::tone_light([0.0; 3], n.into(), l, 1.0, 0.6, 0.3, 0.3);
    assert_eq!(t([0.0, 0.0, 1.0]), [0.3, 0.3, 0.0], "n = L: warm");
    assert_eq!(t([0.0, 0.0, -1.0]), [0.0, 0.0, 0.3], "n = −L: cool");
    assert_eq!(t([1.0, 0.0, 0.0]), [0.15, 0.15, 0.15], "n ⟂ L: the mean");
    // Halo: one neighbour at distance 1, gradient pointing at P_i, ⟂ V, |∇f(P_i)| = 0 → 1.
    for (hpe, hse) in [(1.0, 2.0), (0.3, 7.0), (0.0, 0.0)] {
        let h = il::halo(il::halo_neighbour(DVec3::X, DVec3::X, DVec3::Z, hpe, hse), 0.0);
        assert_close(h, 1.0, 1e-12, "halo oracle");
    }
    assert_eq!(
        il::halo_neighbour(DVec3::X, -DVec3::X, DVec3::Z, 1.0, 1.0),
        0.0,
        "pointing away"
    );
    assert_eq!(
        il::halo_neighbour(DVec3::X, DVec3::ZERO, DVec3::Z, 1.0, 1.0),
        0.0,
        "never the sample itself"
    );
    // Identities: boundary (1, 0), silhouette (1, 0), distance k_ds 0, HSV 0/0.
    assert_eq!(il::boundary_factor(1.0, 0.0, 2.0, 0.37), 1.0);
    assert_eq!(il::silhouette_factor(1.0, 0.0, 0.25, 0.2), 1.0);
    assert_eq!(
        il::distance_blend([0.2, 0.4, 0.6], [1.0; 3], 0.0, 0.5, 0.8),
        [0.2, 0.4, 0.6]
    );
    let c = [0.2, 0.4, 0.6];
    let h = il::boundary_hsv(c, 0.8, 0.0, 0.0, 1.0);
    (0..3).for_each(|k| assert_close(h[k], c[k], 1e-12, "HSV identity"));
    // 0^0 at the extremes stays 1, never NaN.
    assert_eq!(il::boundary_factor(0.0, 1.0, 0.0, 0.0), 1.0);
    assert_eq!(il::oriented_fading(0.0, 1.0), 1.0);
}
