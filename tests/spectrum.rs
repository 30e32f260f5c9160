//! The contour spectrum against SPEC §7.5's oracles, analytic fields, the coarea identities, a
//! brute-force marching-tetrahedra area on real data, and component counts.

use crate::support::{assert_close, need_data, open};
use std::sync::Arc;
use volstudio::spectrum::decomposition::CELL_TETS;
use volstudio::spectrum::job::{SpectrumCache, SpectrumJob};
use volstudio::spectrum::tet::{cdf_density, sort4, triangle};
use volstudio::spectrum::topology::contour_tree;
use volstudio::spectrum::{compute, Control, SpectrumError, SpectrumParams};
use volstudio::volume::{Volume, VoxelData};

fn params(k: usize, range: Option<(f64, f64)>, components: bool) -> SpectrumParams {
    SpectrumParams {
        isovalues: k,
        range,
        components,
    }
}

fn grid(dims: [usize; 3], spacing: [f64; 3], f: impl Fn(f64, f64, f64) -> f64) -> Volume {
    let mut d = Vec::new();
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                d.push(f(x as f64 * spacing[0], y as f64 * spacing[1], z as f64 * spacing[2]));
            }
        }
    }
    let mut v = Volume::new("grid", dims, 1, VoxelData::F64(d.into()));
    v.spacing = spacing;
    v
}

#[test]
fn unit_tetrahedron_oracle_with_repeated_knots() {
    // SPEC §7.5: (0,0,0),(1,0,0),(0,1,0),(0,0,1), f = x + y + z, knots 0,1,1,1.
    let (vol, g) = (1.0 / 6.0, 3f64.sqrt());
    for w in [0.1, 0.37, 0.5, 0.93] {
        let (f, m) = cdf_density([0.0, 1.0, 1.0, 1.0], w);
        assert_close(g * vol * m, 3f64.sqrt() / 2.0 * w * w, 1e-14, "A(w) = (√3/2) w²");
        assert_close(vol * f, w * w * w / 6.0, 1e-15, "V(w) = w³/6");
        assert_close(g * g * vol * m, 1.5 * w * w, 1e-14, "G(w) = (3/2) w²");
        assert_close(vol * m, g * vol * m / 3f64.sqrt(), 1e-15, "V' = A/√3");
    }
}

#[test]
fn unit_triangle_oracle() {
    // SPEC §7.5: (0,0),(1,0),(0,1), f = x + y: L = √2 w, enclosed area w²/2, G = 2w.
    for w in [0.2, 0.5, 0.8] {
        let (l, a, g) = triangle([0.0, 1.0, 1.0], 0.5, 2f64.sqrt(), w);
        assert_close(l, 2f64.sqrt() * w, 1e-14, "L(w)");
        assert_close(a, w * w / 2.0, 1e-14, "enclosed area");
        assert_close(g, 2.0 * w, 1e-14, "G(w)");
    }
}

/// The cross-section area of the plane f = w through a tetrahedron, by clipping its edges.
fn section_area(p: [[f64; 3]; 4], f: [f64; 4], w: f64) -> f64 {
    let mut pts = Vec::new();
    for i in 0..4 {
        for j in i + 1..4 {
            if (f[i] < w) != (f[j] < w) {
                let t = (w - f[i]) / (f[j] - f[i]);
                pts.push([0, 1, 2].map(|c| p[i][c] + t * (p[j][c] - p[i][c])));
            }
        }
    }
    let sub = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let norm = |a: [f64; 3]| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    match pts.len() {
        3 => 0.5 * norm(cross(sub(pts[1], pts[0]), sub(pts[2], pts[0]))),
        4 => {
            // A convex quadrilateral: pts from edges (0 of one side); order it around its centroid.
            let c = [0, 1, 2].map(|k| pts.iter().map(|q| q[k]).sum::<f64>() / 4.0);
            let n = cross(sub(pts[1], pts[0]), sub(pts[2], pts[0]));
            let (u, v) = {
                let u = sub(pts[0], c);
                (u, cross(n, u))
            };
            let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
            pts.sort_by(|a, b| {
                let (da, db) = (sub(*a, c), sub(*b, c));
                dot(da, v).atan2(dot(da, u)).total_cmp(&dot(db, v).atan2(dot(db, u)))
            });
            0.5 * norm(cross(sub(pts[1], pts[0]), sub(pts[2], pts[0])))
                + 0.5 * norm(cross(sub(pts[2], pts[0]), sub(pts[3], pts[0])))
        }
        _ => 0.0,
    }
}

#[test]
fn random_tetrahedra_match_geometric_cross_sections() {
    let mut s = 42u64;
    let mut rnd = || {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    for _ in 0..200 {
        let p: [[f64; 3]; 4] = std::array::from_fn(|_| [rnd(), rnd(), rnd()]);
        let f: [f64; 4] = std::array::from_fn(|_| rnd() * 4.0 - 1.0);
        // Volume and gradient of the linear interpolant.
        let e = [0, 1, 2].map(|i| [p[i + 1][0] - p[0][0], p[i + 1][1] - p[0][1], p[i + 1][2] - p[0][2]]);
        let det = e[0][0] * (e[1][1] * e[2][2] - e[1][2] * e[2][1]) - e[0][1] * (e[1][0] * e[2][2] - e[1][2] * e[2][0])
            + e[0][2] * (e[1][0] * e[2][1] - e[1][1] * e[2][0]);
        if det.abs() < 1e-3 {
            continue;
        }
        // ∇f solves E ∇f = Δf (rows of E are the edge vectors); Cramer's rule.
        let df = [f[1] - f[0], f[2] - f[0], f[3] - f[0]];
        let det3 = |m: [[f64; 3]; 3]| {
            m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
        };
        let g = [0, 1, 2].map(|k| {
            let mut m = e;
            (0..3).for_each(|i| m[i][k] = df[i]);
            det3(m) / det
        });
        let gm = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        let vol = det.abs() / 6.0;
        let sv = sort4(f);
        for q in 1..8 {
            let w = sv[0] + (sv[3] - sv[0]) * q as f64 / 8.0 + 1e-7;
            let (_, m) = cdf_density(sv, w);
            let a = section_area(p, f, w);
            assert_close(
                gm * vol * m,
                a,
                1e-9 * (1.0 + a),
                "B-spline area vs clipped cross-section",
            );
        }
    }
}

#[test]
fn degenerate_knots_give_a_monotone_cdf_and_a_unit_integral_density() {
    for v in [
        [0.0, 0.0, 1.0, 1.0],
        [0.0, 1.0, 1.0, 1.0],
        [0.0, 0.0, 0.0, 1.0],
        [0.0, 1e-12, 1.0, 1.0 + 1e-12],
        [0.0, 0.5, 0.5 + 1e-15, 1.0],
    ] {
        let n = 20000;
        let (mut prev, mut integral) = (0.0, 0.0);
        for i in 0..n {
            let w = (i as f64 + 0.5) / n as f64;
            let (f, m) = cdf_density(v, w);
            assert!(
                f.is_finite() && m.is_finite() && m >= 0.0 && (0.0..=1.0).contains(&f),
                "{v:?} at {w}: {f} {m}"
            );
            assert!(f >= prev - 1e-12, "{v:?}: F not monotone at {w}");
            prev = f;
            integral += m / n as f64;
        }
        assert_close(integral, 1.0, 2e-3, &format!("∫M for knots {v:?}"));
        // Continuity at the inner knots.
        for &k in &v[1..3] {
            let (a, _) = cdf_density(v, k - 1e-9);
            let (b, _) = cdf_density(v, k + 1e-9);
            assert_close(a, b, 1e-6, &format!("F continuous at {k} for {v:?}"));
        }
    }
    // A constant tetrahedron: no area, a volume step at its value.
    assert_eq!(cdf_density([0.5; 4], 0.4), (0.0, 0.0));
    assert_eq!(cdf_density([0.5; 4], 0.5), (1.0, 0.0));
}

#[test]
fn linear_field_on_an_anisotropic_box_is_exact() {
    // f = x on [0, 3]×[0, 1.5]×[0, 2] sampled at spacing (0.5, 0.25, 1): A = 3, V = 3w, G = A.
    let v = grid([7, 7, 3], [0.5, 0.25, 1.0], |x, _, _| x);
    let s = compute(&v, 0, &params(31, Some((0.0, 3.0)), false), &Control::default()).unwrap();
    for i in 1..30 {
        let w = s.isovalues[i];
        assert_close(s.area[i], 3.0, 1e-12, &format!("A({w})"));
        assert_close(s.volume_below[i], 3.0 * w, 1e-12, &format!("V({w})"));
        assert_close(s.volume_above[i], 9.0 - 3.0 * w, 1e-12, "volume above");
        assert_close(s.gradient_integral[i], 3.0, 1e-12, "G");
    }
    assert_close(s.total_volume, 9.0, 1e-12, "|Ω|");
    // The corner of the unit cube under f = x + y + z: V = w³/6, A = (√3/2) w² for w < 1.
    let c = grid([2, 2, 2], [1.0; 3], |x, y, z| x + y + z);
    let s = compute(&c, 0, &params(31, Some((0.0, 3.0)), false), &Control::default()).unwrap();
    for i in 1..10 {
        let w = s.isovalues[i];
        assert_close(s.volume_below[i], w * w * w / 6.0, 1e-14, "corner volume");
        assert_close(s.area[i], 3f64.sqrt() / 2.0 * w * w, 1e-14, "corner area");
    }
}

#[test]
fn wide_tetrahedra_use_the_polynomial_path_and_agree_with_direct_evaluation() {
    // A coarse grid with many isovalues makes every tetrahedron span dozens of isovalues, which
    // go through the difference arrays; compare with isovalues few enough for direct evaluation.
    let v = grid([4, 4, 4], [1.0; 3], |x, y, z| (x * 0.7 + y * y * 0.3 - z * 0.2).sin());
    let fine = compute(&v, 0, &params(4001, None, false), &Control::default()).unwrap();
    let coarse = compute(&v, 0, &params(5, None, false), &Control::default()).unwrap();
    for i in 0..5 {
        let j = i * 1000;
        assert_close(fine.isovalues[j], coarse.isovalues[i], 1e-12, "isovalue grid");
        for (a, b, what) in [
            (fine.area[j], coarse.area[i], "A"),
            (fine.volume_below[j], coarse.volume_below[i], "V"),
            (fine.gradient_integral[j], coarse.gradient_integral[i], "G"),
        ] {
            assert_close(a, b, 1e-7 * (1.0 + b.abs()), what);
        }
    }
}

#[test]
fn every_isovalue_equals_a_sum_over_all_tetrahedra() {
    // An independent sum, tetrahedron by tetrahedron, of |σ|F(w), |∇f||σ|M(w) and |∇f|²|σ|M(w)
    // (cdf_density; the gradient solved from the tetrahedron's corner positions), against the
    // one-pass spectrum. A smooth field plus noise makes tetrahedra span 0, 1, 2, …, dozens of
    // isovalues, so every path (skipped cells, batched spans, long spans, the polynomial
    // arrays) and many full batches are exercised; anisotropic spacing checks the world units.
    let mut seed = 12345u64;
    let mut noise = move || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let (dims, h) = ([17usize, 13, 11], [0.5, 0.8, 1.3]);
    let mut v = grid(dims, h, |x, y, z| (0.4 * x + 0.3 * y).sin() + 0.2 * z);
    if let VoxelData::F64(d) = &mut v.data {
        d.iter_mut().for_each(|x| *x += 0.15 * noise());
    }
    v.update_stats();
    for k in [37, 300] {
        let s = compute(&v, 0, &params(k, None, false), &Control::default()).unwrap();
        let (mut a, mut vb, mut g) = (vec![0.0; k], vec![0.0; k], vec![0.0; k]);
        let value = |p: [usize; 3]| match &v.data {
            VoxelData::F64(d) => d[p[0] + dims[0] * (p[1] + dims[1] * p[2])],
            _ => unreachable!(),
        };
        for z in 0..dims[2] - 1 {
            for y in 0..dims[1] - 1 {
                for x in 0..dims[0] - 1 {
                    let corner = |b: usize| [x + (b & 1), y + ((b >> 1) & 1), z + ((b >> 2) & 1)];
                    for (ti, t) in CELL_TETS[(x + y + z) & 1].iter().enumerate() {
                        let p: Vec<[f64; 3]> = t
                            .iter()
                            .map(|&b| corner(b))
                            .map(|c| [c[0] as f64 * h[0], c[1] as f64 * h[1], c[2] as f64 * h[2]])
                            .collect();
                        let f: Vec<f64> = t.iter().map(|&b| value(corner(b))).collect();
                        let e: Vec<[f64; 3]> = (1..4)
                            .map(|i| [p[i][0] - p[0][0], p[i][1] - p[0][1], p[i][2] - p[0][2]])
                            .collect();
                        let df = [f[1] - f[0], f[2] - f[0], f[3] - f[0]];
                        // Cramer's rule for E g = df.
                        let det3 = |m: [[f64; 3]; 3]| {
                            m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                                - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                                + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
                        };
                        let m = [e[0], e[1], e[2]];
                        let det = det3(m);
                        let grad: Vec<f64> = (0..3)
                            .map(|c| {
                                det3(std::array::from_fn(|r| {
                                    std::array::from_fn(|q| if q == c { df[r] } else { m[r][q] })
                                })) / det
                            })
                            .collect();
                        let gm = grad.iter().map(|x| x * x).sum::<f64>().sqrt();
                        let vol = det.abs() / 6.0;
                        assert_close(
                            vol,
                            h[0] * h[1] * h[2] / if ti == 4 { 3.0 } else { 6.0 },
                            1e-12,
                            "tetrahedron volume",
                        );
                        let sv = sort4([f[0], f[1], f[2], f[3]]);
                        for i in 0..k {
                            let (cf, dm) = cdf_density(sv, s.isovalues[i]);
                            vb[i] += vol * cf;
                            a[i] += gm * vol * dm;
                            g[i] += gm * gm * vol * dm;
                        }
                    }
                }
            }
        }
        for i in 0..k {
            let tol = |x: f64| 1e-9 * (1.0 + x.abs());
            assert_close(
                s.volume_below[i],
                vb[i],
                tol(vb[i]),
                &format!("K={k}: V at {}", s.isovalues[i]),
            );
            assert_close(s.area[i], a[i], tol(a[i]), &format!("K={k}: A at {}", s.isovalues[i]));
            assert_close(
                s.gradient_integral[i],
                g[i],
                tol(g[i]),
                &format!("K={k}: G at {}", s.isovalues[i]),
            );
        }
    }
}

#[test]
fn sphere_distance_field_converges_at_second_order() {
    // f = |x|: A = 4πw², V = (4/3)πw³, G → A (|∇f| = 1).
    let w = 0.5;
    let mut errs = Vec::new();
    for n in [17, 33, 65] {
        let v = open(&format!("synth:sphere:{n}"));
        let s = compute(&v, 0, &params(1, Some((w, w)), false), &Control::default()).unwrap();
        let pi = std::f64::consts::PI;
        let (ea, ev, eg) = (
            (s.area[0] - 4.0 * pi * w * w).abs() / (4.0 * pi * w * w),
            (s.volume_below[0] - 4.0 / 3.0 * pi * w.powi(3)).abs() / (4.0 / 3.0 * pi * w.powi(3)),
            (s.gradient_integral[0] - s.area[0]).abs() / s.area[0],
        );
        errs.push((ea, ev, eg));
    }
    for k in 0..2 {
        let ratio_a = errs[k].0 / errs[k + 1].0;
        let ratio_v = errs[k].1 / errs[k + 1].1;
        assert!(
            ratio_a > 3.0 && ratio_v > 3.0,
            "errors should fall about 4× per halving of h: {errs:?}"
        );
    }
    eprintln!("sphere distance field, relative errors (A, V, G) on 17³, 33³, 65³: {errs:?}");
    // The PL interpolant's error on 65³ (h = 1/32), measured: A 1.02e-3, V 1.93e-3, G 9.6e-5;
    // bounded at 1.5× those (a first-order method is ~30× off there).
    assert!(errs[2].0 < 1.5e-3 && errs[2].1 < 3e-3 && errs[2].2 < 1.5e-4, "{errs:?}");
}

#[test]
fn radial2_equals_marching_tetrahedra_and_converges_at_second_order() {
    // The PL interpolant of r² on n cells per axis of [-1, 1]³ at w = 0.5 (analytic 2π): biased
    // low as SPEC §7.5 says, second order, identical to brute-force marching tetrahedra.
    // (SPEC §7.5 lists −38.0 %, −9.98 %, −2.58 % for its own Kuhn set-up; Kuhn tetrahedra on these
    // grids gave −5.42 %, −1.32 %, −0.32 %, so those figures are not reproduced.)
    let mut errs = Vec::new();
    for n in [8usize, 16, 32] {
        let v = open(&format!("synth:radial2:{}", n + 1));
        let s = compute(&v, 0, &params(1, Some((0.5, 0.5)), false), &Control::default()).unwrap();
        let mt = marching_tetrahedra_area(&v, 0.5);
        assert_close(
            s.area[0],
            mt,
            1e-10 * mt,
            &format!("A(0.5) vs marching tetrahedra on {n} cells"),
        );
        errs.push(1.0 - s.area[0] / (2.0 * std::f64::consts::PI));
    }
    assert!(errs.iter().all(|&e| e > 0.0), "biased low: {errs:?}");
    for k in 0..2 {
        let order = (errs[k] / errs[k + 1]).log2();
        assert_close(order, 2.0, 0.15, &format!("convergence order {errs:?}"));
    }
    let v = open("synth:radial2:129");
    let s = compute(&v, 0, &params(1, Some((0.25, 0.25)), false), &Control::default()).unwrap();
    let (w, pi) = (0.25f64, std::f64::consts::PI);
    eprintln!(
        "radial2 at 129³, w = 0.25: relative errors A {:.3e}, V {:.3e}, G {:.3e}",
        s.area[0] / (4.0 * pi * w) - 1.0,
        s.volume_below[0] / (4.0 / 3.0 * pi * w.powf(1.5)) - 1.0,
        s.gradient_integral[0] / (8.0 * pi * w.powf(1.5)) - 1.0
    );
    // Measured on 129³: A −4.1e-4, V −7.3e-4, G −7.2e-4 (relative); bounded at about 1.5×.
    assert_close(s.area[0], 4.0 * pi * w, 6e-4 * 4.0 * pi * w, "A = 4πw");
    assert_close(
        s.volume_below[0],
        4.0 / 3.0 * pi * w.powf(1.5),
        1.1e-3 * 4.0 / 3.0 * pi * w.powf(1.5),
        "V = (4/3)π w^{3/2}",
    );
    assert_close(
        s.gradient_integral[0],
        8.0 * pi * w.powf(1.5),
        1.1e-3 * 8.0 * pi * w.powf(1.5),
        "G = 8π w^{3/2}",
    );
}

#[test]
fn coarea_identities_hold() {
    // ∫A dw = ∫|∇f_PL| dV and ∫G dw = ∫|∇f_PL|² dV, the right sides summed here tet by tet.
    let v = open("synth:marschner-lobb:17");
    let k = 20001;
    let s = compute(&v, 0, &params(k, None, false), &Control::default()).unwrap();
    let dw = s.isovalues[1] - s.isovalues[0];
    let trap = |y: &[f64]| dw * (y.iter().sum::<f64>() - 0.5 * (y[0] + y[k - 1]));
    let h = v.spacing[0];
    let (mut ga, mut gg) = (0.0, 0.0);
    for z in 0..16 {
        for y in 0..16 {
            for x in 0..16 {
                let c = |b: usize| v.value(x + (b & 1), y + ((b >> 1) & 1), z + ((b >> 2) & 1), 0);
                let pos = |b: usize| [(b & 1) as f64 * h, ((b >> 1) & 1) as f64 * h, ((b >> 2) & 1) as f64 * h];
                for t in &CELL_TETS[(x + y + z) % 2] {
                    // ∇f of the tetrahedron by Cramer's rule on its edge vectors, and its volume.
                    let e = [1, 2, 3].map(|i| [0, 1, 2].map(|k| pos(t[i])[k] - pos(t[0])[k]));
                    let df = [1, 2, 3].map(|i| c(t[i]) - c(t[0]));
                    let det3 = |m: [[f64; 3]; 3]| {
                        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
                            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
                            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
                    };
                    let det = det3(e);
                    let g = [0, 1, 2].map(|k| {
                        let mut m = e;
                        (0..3).for_each(|i| m[i][k] = df[i]);
                        det3(m) / det
                    });
                    let g2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
                    ga += g2.sqrt() * det.abs() / 6.0;
                    gg += g2 * det.abs() / 6.0;
                }
            }
        }
    }
    assert_close(trap(&s.area), ga, 1e-4 * ga, "∫A dw = ∫|∇f| dV");
    assert_close(trap(&s.gradient_integral), gg, 1e-4 * gg, "∫G dw = ∫|∇f|² dV");
    assert_close(
        s.volume_below[k - 1],
        8.0,
        1e-9,
        "V(max) = |Ω| (a sum of 24 576 tetrahedra)",
    );
    assert_close(s.volume_below[0], 0.0, 1e-9, "V(min) = 0");
}

/// Marching tetrahedra on the same decomposition: the sum of the clipped cross-sections.
fn marching_tetrahedra_area(v: &Volume, w: f64) -> f64 {
    let [nx, ny, nz] = v.dims;
    let h = v.spacing;
    let mut total = 0.0;
    for z in 0..nz - 1 {
        for y in 0..ny - 1 {
            for x in 0..nx - 1 {
                let corner = |b: usize| {
                    [
                        (b & 1) as f64 * h[0],
                        ((b >> 1) & 1) as f64 * h[1],
                        ((b >> 2) & 1) as f64 * h[2],
                    ]
                };
                let val = |b: usize| v.value(x + (b & 1), y + ((b >> 1) & 1), z + ((b >> 2) & 1), 0);
                for ids in &CELL_TETS[(x + y + z) % 2] {
                    total += section_area(ids.map(corner), ids.map(val), w);
                }
            }
        }
    }
    total
}

#[test]
fn agrees_with_brute_force_marching_tetrahedra_on_real_data() {
    let d = need_data!();
    let v = open(d.join("voreen_nucleon/nucleon.nrrd").to_str().unwrap());
    // Isovalues off the integer sample values, so that no vertex lies on the surface.
    let ws = [20.5, 60.5, 100.5, 150.5, 200.5];
    let s = compute(&v, 0, &params(5, Some((20.5, 220.5)), false), &Control::default()).unwrap();
    for (i, w) in ws.iter().enumerate().take(4) {
        let want = marching_tetrahedra_area(&v, *w);
        let j = s.isovalues.iter().position(|x| (x - w).abs() < 1e-9);
        if let Some(j) = j {
            assert_close(s.area[j], want, 1e-9 * want, &format!("A({w})"));
        } else {
            let one = compute(&v, 0, &params(1, Some((*w, *w)), false), &Control::default()).unwrap();
            assert_close(one.area[0], want, 1e-9 * want, &format!("A({w}) (#{i})"));
        }
        assert!(want > 0.0);
    }
}

#[test]
fn components_count_separate_and_merged_surfaces() {
    // Two spheres around (±0.4, 0, 0): two surfaces below the merge value 0.4, one above.
    let n = 41;
    let c = |i: usize| -1.0 + 2.0 * i as f64 / (n - 1) as f64;
    let mut d = Vec::new();
    for z in 0..n {
        for y in 0..n {
            for x in 0..n {
                let (px, py, pz) = (c(x), c(y), c(z));
                let r1 = ((px - 0.4).powi(2) + py * py + pz * pz).sqrt();
                let r2 = ((px + 0.4).powi(2) + py * py + pz * pz).sqrt();
                d.push(r1.min(r2));
            }
        }
    }
    let v = Volume::new("two spheres", [n; 3], 1, VoxelData::F64(d.into()));
    let s = compute(
        &v,
        0,
        &SpectrumParams {
            isovalues: 3,
            range: Some((0.2, 0.55)),
            components: true,
        },
        &Control::default(),
    )
    .unwrap();
    let comps = s.components.unwrap();
    assert_eq!(comps[0], 2, "w = 0.2: two spheres");
    assert_eq!(comps[2], 1, "w = 0.55: merged");
    // One sphere |x| in the box: one surface until it leaves through the faces; past √2 only the
    // eight corners remain.
    let v = open("synth:sphere:33");
    let s = compute(
        &v,
        0,
        &SpectrumParams {
            isovalues: 3,
            range: Some((0.5, 1.55)),
            components: true,
        },
        &Control::default(),
    )
    .unwrap();
    assert_eq!(s.components.unwrap(), vec![1, 1, 8]);
}

/// Components from the arcs of the explicit contour tree: an arc (a, b) with f(a) < w ≤ f(b) is
/// one component of {f = w} (an oracle independent of the β₀ count that `compute` uses).
fn components_from_tree(values: &[f64], dims: [usize; 3], isovalues: &[f64]) -> Vec<u64> {
    let arcs = contour_tree(values, dims, &Control::default()).unwrap();
    isovalues
        .iter()
        .map(|&w| {
            arcs.iter()
                .filter(|&&(a, b)| {
                    let (fa, fb) = (values[a as usize], values[b as usize]);
                    fa.min(fb) < w && w <= fa.max(fb)
                })
                .count() as u64
        })
        .collect()
}

#[test]
fn components_agree_with_the_explicit_contour_tree_on_noise() {
    // Noise has hundreds of maxima, minima and saddles, so any slip in the sweeps shows. Integer
    // data with few levels makes ties everywhere (simulation of simplicity), a negative rescale
    // reverses the order, and NaN voxels leave holes that do not cut the domain.
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let dims = [13, 11, 9];
    let n = dims[0] * dims[1] * dims[2];
    let raw: Vec<u8> = (0..n).map(|_| (rnd() % 7) as u8).collect();
    let mut cases = Vec::new();
    let mut v = Volume::new("u8 noise", dims, 1, VoxelData::U8(raw.clone().into()));
    v.update_stats();
    cases.push(v);
    let mut v = Volume::new("u8 noise, negative rescale", dims, 1, VoxelData::U8(raw.into()));
    (v.value_scale, v.value_offset) = (-2.5, 100.0);
    v.update_stats();
    cases.push(v);
    let mut f: Vec<f32> = (0..n).map(|_| (rnd() % 1000) as f32 / 999.0 - 0.5).collect();
    for i in [0, 77, 500, n - 1] {
        f[i] = f32::NAN;
    }
    let mut v = Volume::new("f32 noise with NaN", dims, 1, VoxelData::F32(f.into()));
    v.update_stats();
    cases.push(v);
    for v in &cases {
        let s = compute(v, 0, &params(97, None, true), &Control::default()).unwrap();
        let values: Vec<f64> = (0..n)
            .map(|i| v.data.get_f64(i) * v.value_scale + v.value_offset)
            .collect();
        let want = components_from_tree(&values, dims, &s.isovalues);
        assert_eq!(s.components.as_ref().unwrap(), &want, "{}", v.name);
        assert!(
            want.iter().max().unwrap() > &10,
            "{}: noise has many components",
            v.name
        );
    }
}

#[test]
fn small_integer_samples_give_the_same_spectrum_as_their_float_values() {
    // 8- and 16-bit samples take their isovalue indices from a table; the same values as f64
    // take the search. Same values and indices, same sums, bit for bit.
    let dims = [9, 8, 7];
    let n = dims[0] * dims[1] * dims[2];
    let i16s: Vec<i16> = (0..n).map(|i| ((i * 7919) % 65536) as i16).collect();
    let u8s: Vec<u8> = (0..n).map(|i| ((i * 31) % 256) as u8).collect();
    let cases = [
        (
            VoxelData::I16(i16s.clone().into()),
            i16s.iter().map(|&x| x as f64).collect::<Vec<_>>(),
            -2.5,
            100.0,
        ),
        (
            VoxelData::U8(u8s.clone().into()),
            u8s.iter().map(|&x| x as f64).collect(),
            0.75,
            -3.0,
        ),
    ];
    for (data, f, scale, offset) in cases {
        let mut a = Volume::new("ints", dims, 1, data);
        let mut b = Volume::new("floats", dims, 1, VoxelData::F64(f.into()));
        for v in [&mut a, &mut b] {
            (v.value_scale, v.value_offset) = (scale, offset);
            v.update_stats();
        }
        let (sa, sb) = [&a, &b]
            .map(|v| compute(v, 0, &params(300, None, false), &Control::default()).unwrap())
            .into();
        assert_eq!(sa.area, sb.area);
        assert_eq!(sa.volume_below, sb.volume_below);
        assert_eq!(sa.gradient_integral, sb.gradient_integral);
        assert!(sa.area.iter().sum::<f64>() > 0.0);
    }
}

#[test]
fn nan_cells_constant_and_thin_volumes() {
    let mut v = grid([4, 4, 4], [1.0; 3], |x, _, _| x);
    if let VoxelData::F64(d) = &mut v.data {
        d[0] = f64::NAN;
    }
    v.update_stats();
    let s = compute(&v, 0, &params(7, None, true), &Control::default()).unwrap();
    assert_eq!(s.skipped_cells, 1);
    assert_close(s.total_volume, 26.0, 1e-12, "27 cells less the one with a NaN corner");
    assert!(s
        .area
        .iter()
        .chain(&s.volume_below)
        .chain(&s.gradient_integral)
        .all(|x| x.is_finite()));
    let c = open("synth:constant:8");
    let s = compute(&c, 0, &params(4, None, true), &Control::default()).unwrap();
    assert!(s.area.iter().all(|&a| a == 0.0));
    assert_close(s.volume_below[0], 8.0, 1e-12, "everything is ≤ the constant");
    let thin = grid([5, 5, 1], [1.0; 3], |x, y, _| x + y);
    let s = compute(&thin, 0, &params(4, None, true), &Control::default()).unwrap();
    assert!(s.area.iter().all(|&a| a == 0.0) && s.total_volume == 0.0);
    assert!(compute(&thin, 0, &params(0, None, false), &Control::default()).is_err());
    let e = compute(&thin, 0, &params(4, Some((f64::NAN, 1.0)), false), &Control::default()).unwrap_err();
    assert!(e.to_string().contains("range"), "{e}");
}

#[test]
fn background_job_reports_progress_cancels_and_caches() {
    let v = Arc::new(open("synth:sphere:64"));
    let job = SpectrumJob::spawn(v.clone(), 0, params(64, None, true));
    let s = job.wait().unwrap();
    assert_eq!(s.isovalues.len(), 64);
    let mut cache = SpectrumCache::default();
    let p = params(64, None, true);
    assert!(cache.get(&v, 0, &p).is_none());
    cache.insert(&v, 0, p.clone(), s.clone());
    assert_eq!(*cache.get(&v, 0, &p).unwrap(), s);
    let other = Arc::new(open("synth:sphere:64"));
    assert!(cache.get(&other, 0, &p).is_none(), "another volume object never hits");
    // A cancelled job stops with Cancelled.
    let big = Arc::new(open("synth:sphere:160"));
    let job = SpectrumJob::spawn(big.clone(), 0, params(256, None, true));
    job.cancel();
    assert_eq!(job.wait().unwrap_err(), SpectrumError::Cancelled);
    // The components as a second stage on a finished geometry: the same counts as computing
    // both at once, progress that ends at 1, and a cancel that stops it.
    let geometry = Arc::new(compute(&v, 0, &params(64, None, false), &Control::default()).unwrap());
    assert!(geometry.components.is_none());
    let mut job = SpectrumJob::spawn_components(v.clone(), 0, geometry.clone());
    while !job.is_finished() {
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    assert_eq!(job.progress(), 1.0);
    assert_eq!(job.try_take().unwrap().unwrap(), s);
    let g = Arc::new(compute(&big, 0, &params(256, None, false), &Control::default()).unwrap());
    let job = SpectrumJob::spawn_components(big, 0, g);
    job.cancel();
    assert_eq!(job.wait().unwrap_err(), SpectrumError::Cancelled);
}

/// A sphere that grows with time: f_t(x) = |x| / s(t) on [−1, 1]³ (n³ voxels), s(t) from ½ to
/// 1 over `steps` timesteps, so the isosurface f = w is a sphere of radius w·s(t), linear in t.
fn growing_sphere(n: usize, steps: usize) -> (Volume, Vec<f64>) {
    let h = 2.0 / (n - 1) as f64;
    let s: Vec<f64> = (0..steps).map(|t| 0.5 + 0.5 * t as f64 / (steps - 1) as f64).collect();
    let mut d = Vec::with_capacity(n * n * n * steps);
    for st in &s {
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let p = [x, y, z].map(|i| -1.0 + i as f64 * h);
                    d.push(((p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() / st) as f32);
                }
            }
        }
    }
    let mut v = Volume::new("growing sphere", [n; 3], steps, VoxelData::F32(d.into()));
    v.spacing = [h; 3];
    (v, s)
}

#[test]
fn the_spectrum_over_time_follows_a_growing_sphere() {
    // A(w, t) = 4π (w·s(t))² within the PL interpolant's error: on 65³ (h = 1/32) the sphere
    // test above measured 1.02e-3 relative at radius ½; the error grows as (h/r)², so at the
    // smallest radius here (0.3) about 2.8e-3: bounded at 1.5× that.
    let (v, s) = growing_sphere(65, 5);
    let w = 0.6;
    let all =
        volstudio::spectrum::compute_timesteps(&v, &params(3, Some((0.2, w)), false), &Control::default()).unwrap();
    assert_eq!(all.len(), 5);
    let mut worst: f64 = 0.0;
    for (t, sp) in all.iter().enumerate() {
        assert_eq!(sp.isovalues, all[0].isovalues, "one isovalue grid for every timestep");
        let r = w * s[t];
        let want = 4.0 * std::f64::consts::PI * r * r;
        let e = (sp.area[2] - want).abs() / want;
        worst = worst.max(e);
        assert!(
            e < 4.2e-3,
            "timestep {t}: A = {}, 4πr² = {want} (r = {r}), relative {e:e}",
            sp.area[2]
        );
    }
    eprintln!("growing sphere: worst relative area error {worst:e}");
    // The area at a fixed isovalue grows as t² would make it: the oracle is not met by chance.
    assert!(all[4].area[2] > 3.9 * all[0].area[2]);
}

#[test]
fn spectrum_all_timesteps_prints_arrays_by_timestep_then_isovalue() {
    let (v, _) = growing_sphere(17, 3);
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("grow.nrrd");
    let data: Vec<u8> = match &v.data {
        VoxelData::F32(d) => d.iter().flat_map(|x| x.to_le_bytes()).collect(),
        _ => unreachable!(),
    };
    let head = format!(
        "NRRD0004\ntype: float\ndimension: 4\nsizes: 17 17 17 3\nkinds: domain domain domain list\nendian: little\nencoding: raw\nspacings: {h} {h} {h} nan\n\n",
        h = v.spacing[0]
    );
    std::fs::write(&p, [head.into_bytes(), data].concat()).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_volstudio"))
        .args(["spectrum", p.to_str().unwrap(), "--all-timesteps", "-k", "8", "--json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(j["timesteps"], 3);
    let read = volstudio::volume::load(p.to_str().unwrap(), &Default::default()).unwrap();
    for t in 0..3 {
        let s = compute(&read, t, &params(8, None, true), &Control::default()).unwrap();
        for (key, want) in [
            ("area", &s.area),
            ("volume_below", &s.volume_below),
            ("gradient_integral", &s.gradient_integral),
        ] {
            let got: Vec<f64> = serde_json::from_value(j[key][t].clone()).unwrap();
            assert_eq!(&got, want, "{key}[{t}]");
        }
        let comps: Vec<u64> = serde_json::from_value(j["components"][t].clone()).unwrap();
        assert_eq!(Some(comps), s.components, "components[{t}]");
    }
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_volstudio"))
        .args(["spectrum", p.to_str().unwrap(), "--all-timesteps", "--timestep", "1"])
        .output()
        .unwrap();
    assert!(
        !o.status.success(),
        "--timestep and --all-timesteps together are refused"
    );
}

#[test]
fn one_volume_gives_one_spectrum_to_the_last_bit_on_any_number_of_threads() {
    // The slabs' sums are associated the same way whatever the threads did, so that two runs,
    // or two machines, print the same numbers (as a committed output compares them).
    let mut v = grid([23, 19, 150], [0.7, 1.0, 1.3], |x, y, z| {
        (0.31 * x).sin() * (0.17 * y).cos() + 0.05 * z + (0.9 * x * y).sin() * 0.2
    });
    v.update_stats();
    let on = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| compute(&v, 0, &params(300, None, false), &Control::default()).unwrap())
    };
    let one = on(1);
    assert!(one.area.iter().sum::<f64>() > 0.0);
    for threads in [2, 3, 8] {
        let s = on(threads);
        assert_eq!(s.area, one.area, "{threads} threads");
        assert_eq!(s.volume_below, one.volume_below, "{threads} threads");
        assert_eq!(s.gradient_integral, one.gradient_integral, "{threads} threads");
        assert_eq!(
            s.total_volume.to_bits(),
            one.total_volume.to_bits(),
            "{threads} threads"
        );
    }
}
