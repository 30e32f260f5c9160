//! Derived fields: gradients (SPEC §8), histograms, the brick grid, bilateral and MLCA (SPEC §9).

use crate::support::{assert_close, open};
use volstudio::volume::bricks::BrickGrid;
use volstudio::volume::filter::{self, Bilateral};
use volstudio::volume::gradient::{self, GradientMethod};
use volstudio::volume::histogram::{histogram_1d, histogram_2d};
use volstudio::volume::synth::marschner_lobb_gradient;
use volstudio::volume::{Volume, VoxelData};

fn f32_volume(dims: [usize; 3], spacing: [f64; 3], mut f: impl FnMut(f64, f64, f64) -> f64) -> Volume {
    let mut d = Vec::new();
    for z in 0..dims[2] {
        for y in 0..dims[1] {
            for x in 0..dims[0] {
                d.push(f(x as f64 * spacing[0], y as f64 * spacing[1], z as f64 * spacing[2]) as f32);
            }
        }
    }
    let mut v = Volume::new("test", dims, 1, VoxelData::F32(d.into()));
    v.spacing = spacing;
    v
}

const METHODS: [GradientMethod; 3] = [
    GradientMethod::CentralDifference,
    GradientMethod::Sobel,
    GradientMethod::BSpline,
];

#[test]
fn every_gradient_estimator_is_exact_on_linear_fields_including_borders_and_anisotropy() {
    let v = f32_volume([7, 6, 5], [0.5, 1.0, 2.0], |x, y, z| 2.0 * x + 3.0 * y - z);
    for m in METHODS {
        let g = gradient::compute(&v, 0, m);
        for (i, gi) in g.data.iter().enumerate() {
            for (c, want) in [2.0, 3.0, -1.0].iter().enumerate() {
                assert_close(gi[c] as f64, *want, 1e-4, &format!("{m:?} voxel {i} component {c}"));
            }
        }
        assert_close(g.max_magnitude as f64, 14f64.sqrt(), 1e-4, "max |∇f|");
        // Packed to 4 bytes a voxel: direction within 1/127 per component, magnitude within 1/255.
        let p = gradient::compute_packed(&v, 0, m);
        let q = p.gradient(17);
        for (c, want) in [2.0f32, 3.0, -1.0].iter().enumerate() {
            assert!((q[c] - want).abs() < 0.04, "{m:?} packed {q:?}");
        }
    }
}

#[test]
fn value_rescale_enters_the_gradient() {
    let mut v = f32_volume([5, 5, 5], [1.0; 3], |x, _, _| x);
    v.value_scale = 4.0;
    let g = gradient::compute(&v, 0, GradientMethod::CentralDifference);
    assert_close(g.data[62][0] as f64, 4.0, 1e-6, "data units per world unit");
}

#[test]
fn central_differences_are_exact_on_quadratics_in_the_interior() {
    let v = f32_volume([9, 9, 9], [0.25; 3], |x, y, z| x * x - 2.0 * y * y + z * x);
    let g = gradient::compute(&v, 0, GradientMethod::CentralDifference);
    for z in 1..8 {
        for y in 1..8 {
            for x in 1..8 {
                let (px, py, pz) = (x as f64 * 0.25, y as f64 * 0.25, z as f64 * 0.25);
                let gi = g.data[x + 9 * (y + 9 * z)];
                assert_close(gi[0] as f64, 2.0 * px + pz, 1e-4, "d/dx");
                assert_close(gi[1] as f64, -4.0 * py, 1e-4, "d/dy");
                assert_close(gi[2] as f64, px, 1e-4, "d/dz");
            }
        }
    }
}

#[test]
fn sobel_equals_the_mean_of_the_eight_trilinear_cell_gradients() {
    // SPEC §8.1's identity, on pseudo-random data.
    let mut s = 12345u64;
    let v = f32_volume([6, 6, 6], [1.0; 3], |_, _, _| {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (s >> 40) as f64 / (1u64 << 24) as f64
    });
    let f = |x: usize, y: usize, z: usize| v.value(x, y, z, 0);
    // Gradient of the trilinear interpolant at the centre of cell (i, j, k).
    let cell = |i: usize, j: usize, k: usize| -> [f64; 3] {
        let mut g = [0.0; 3];
        for b in 0..2 {
            for c in 0..2 {
                g[0] += (f(i + 1, j + b, k + c) - f(i, j + b, k + c)) / 4.0;
                g[1] += (f(i + b, j + 1, k + c) - f(i + b, j, k + c)) / 4.0;
                g[2] += (f(i + b, j + c, k + 1) - f(i + b, j + c, k)) / 4.0;
            }
        }
        g
    };
    let sob = gradient::compute(&v, 0, GradientMethod::Sobel);
    for z in 1..5 {
        for y in 1..5 {
            for x in 1..5 {
                let mut m = [0.0; 3];
                for (a, b, c) in [
                    (0, 0, 0),
                    (1, 0, 0),
                    (0, 1, 0),
                    (1, 1, 0),
                    (0, 0, 1),
                    (1, 0, 1),
                    (0, 1, 1),
                    (1, 1, 1),
                ] {
                    let g = cell(x - 1 + a, y - 1 + b, z - 1 + c);
                    (0..3).for_each(|k| m[k] += g[k] / 8.0);
                }
                let s = sob.data[x + 6 * (y + 6 * z)];
                (0..3).for_each(|k| assert_close(s[k] as f64, m[k], 1e-5, "Sobel vs mean of cell gradients"));
            }
        }
    }
}

#[test]
fn marschner_lobb_angular_errors_match_spec_regression_values() {
    // SPEC §8.4: on ML at 41³, interior points (2-voxel border excluded), angular error against the
    // analytic gradient: CD mean 22.64°, RMS 26.98°; Sobel mean 26.69°, RMS 30.99°.
    let v = open("synth:marschner-lobb:41");
    for (m, mean_want, rms_want) in [
        (GradientMethod::CentralDifference, 22.64, 26.98),
        (GradientMethod::Sobel, 26.69, 30.99),
    ] {
        let g = gradient::compute(&v, 0, m);
        let (mut s, mut s2, mut n) = (0.0, 0.0, 0.0);
        for z in 2..39 {
            for y in 2..39 {
                for x in 2..39 {
                    let c = |i: usize| -1.0 + 0.05 * i as f64;
                    let a = marschner_lobb_gradient(c(x), c(y), c(z));
                    let e = g.data[x + 41 * (y + 41 * z)].map(|q| q as f64);
                    let dot = a[0] * e[0] + a[1] * e[1] + a[2] * e[2];
                    let na = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                    let ne = (e[0] * e[0] + e[1] * e[1] + e[2] * e[2]).sqrt();
                    let ang = (dot / (na * ne)).clamp(-1.0, 1.0).acos().to_degrees();
                    s += ang;
                    s2 += ang * ang;
                    n += 1.0;
                }
            }
        }
        assert_close(s / n, mean_want, 0.05, &format!("{m:?} mean angular error (°)"));
        assert_close((s2 / n).sqrt(), rms_want, 0.05, &format!("{m:?} RMS angular error (°)"));
    }
}

#[test]
fn flat_and_nan_regions_give_finite_zero_gradients() {
    let mut v = f32_volume([5, 5, 5], [1.0; 3], |_, _, _| 3.0);
    if let VoxelData::F32(d) = &mut v.data {
        d[62] = f32::NAN;
    }
    v.update_stats();
    assert_eq!(v.stats.nan_count, 1);
    assert_eq!((v.stats.min, v.stats.max), (3.0, 3.0), "NaN excluded from the range");
    for m in METHODS {
        let g = gradient::compute(&v, 0, m);
        assert!(g.data.iter().all(|x| x.iter().all(|c| c.is_finite())), "{m:?}");
        assert_eq!(g.max_magnitude, 0.0);
        let p = gradient::compute_packed(&v, 0, m);
        assert!(p.data.iter().all(|x| x[3] == 0));
    }
}

#[test]
fn histograms_count_every_finite_sample_once() {
    // f = x + 8y on an 8×8×8 grid: the values 0…63, each 8 times.
    let v = f32_volume([8, 8, 8], [1.0; 3], |x, y, _| x + 8.0 * y);
    let h = histogram_1d(&v, 0, 64);
    assert_eq!((h.lo, h.hi), (0.0, 63.0));
    assert_eq!(h.total(), 512);
    assert!(h.counts.iter().all(|&c| c == 8), "{:?}", h.counts);
    let h4 = histogram_1d(&v, 0, 4);
    assert_eq!(h4.counts, vec![128; 4]);
    // 2D: the gradient is (1, 8, 0) everywhere (exact for a linear field), so every sample lands in
    // the top |∇f| bin.
    let h2 = histogram_2d(&v, 0, GradientMethod::CentralDifference, 4, 5);
    assert_eq!(h2.counts.iter().sum::<u64>(), 512);
    assert_eq!(h2.counts[4 * 4..].iter().sum::<u64>(), 512);
    assert_close(h2.gradient_hi, 65f64.sqrt(), 1e-5, "gradient axis");
}

#[test]
fn the_2d_histogram_without_the_gradient_field_counts_what_the_field_gives() {
    // A curved field, every estimator: the counts the streamed passes make are those of
    // binning the whole field `gradient::compute` holds (a value x's bin is
    // ⌊(x − lo)·bins/(hi − lo)⌋, the top edge in the last bin).
    let v = f32_volume([19, 13, 150], [1.0, 0.7, 1.3], |x, y, z| {
        (0.3 * x).sin() * (0.2 * y).cos() + 0.01 * z * z
    });
    let bin = |x: f64, lo: f64, hi: f64, bins: usize| (((x - lo) * (bins as f64 / (hi - lo))) as usize).min(bins - 1);
    for method in [
        GradientMethod::CentralDifference,
        GradientMethod::Sobel,
        GradientMethod::BSpline,
    ] {
        let g = gradient::compute(&v, 0, method);
        let h = histogram_2d(&v, 0, method, 16, 12);
        assert_eq!(h.gradient_hi, g.max_magnitude as f64, "{method:?}");
        let mut counts = vec![0u64; 16 * 12];
        for i in 0..v.voxel_count() {
            let x = v.to_data_units(v.data.get_f64(i));
            let m = (g.data[i].iter().map(|c| c * c).sum::<f32>() as f64).sqrt();
            counts[bin(x, h.value_lo, h.value_hi, 16) + 16 * bin(m, 0.0, h.gradient_hi, 12)] += 1;
        }
        assert_eq!(h.counts, counts, "{method:?}");
    }
}

#[test]
fn brick_grid_ranges_include_the_halo() {
    let v = f32_volume([32, 16, 16], [1.0; 3], |x, _, _| x);
    let b = BrickGrid::build(&v, 0, 16, 1);
    assert_eq!(b.bricks, [2, 1, 1]);
    assert_eq!(
        b.ranges,
        vec![[0.0, 16.0], [15.0, 31.0]],
        "one voxel of halo on each side"
    );
    let empty = b.empty_mask(|lo, hi| hi >= 20.0 && lo <= 40.0);
    assert_eq!(empty, vec![true, false]);
}

fn step_line(v: &[f32]) -> Volume {
    Volume::new("step", [v.len(), 1, 1], 1, VoxelData::F32(v.to_vec().into()))
}

#[test]
fn bilateral_matches_spec_oracles() {
    // SPEC §9.4: 1D step [0,0,0,1,1,1], σ_d = 1, R = 1.
    let v = step_line(&[0.0, 0.0, 0.0, 1.0, 1.0, 1.0]);
    let sharp = filter::bilateral(
        &v,
        0,
        Bilateral {
            sigma_spatial: 1.0,
            sigma_range: 0.1,
            radius: 1,
        },
    )
    .unwrap();
    let want = [0.0, 0.0, 7.3e-23, 1.0, 1.0, 1.0];
    for (i, w) in want.iter().enumerate() {
        assert_close(sharp.value(i, 0, 0, 0), *w, 1e-7, "σ_r = 0.1");
    }
    assert!(sharp.value(2, 0, 0, 0) > 0.0 && sharp.value(2, 0, 0, 0) < 1e-21);
    let blur = filter::bilateral(
        &v,
        0,
        Bilateral {
            sigma_spatial: 1.0,
            sigma_range: f64::INFINITY,
            radius: 1,
        },
    )
    .unwrap();
    for (i, w) in [0.0, 0.0, 0.2740686, 0.7259314, 1.0, 1.0].iter().enumerate() {
        assert_close(blur.value(i, 0, 0, 0), *w, 1e-6, "σ_r = ∞");
    }
    // Constant volumes are unchanged; invalid sigmas and radii are refused with the field named.
    let c = open("synth:constant:8");
    let out = filter::bilateral(&c, 0, Bilateral::default()).unwrap();
    assert!((0..out.data.len()).all(|i| out.data.get_f64(i) == 1.0));
    for bad in [
        Bilateral {
            sigma_spatial: 0.0,
            ..Default::default()
        },
        Bilateral {
            sigma_range: f64::NAN,
            ..Default::default()
        },
        Bilateral {
            radius: 0,
            ..Default::default()
        },
    ] {
        let e = filter::bilateral(&c, 0, bad).unwrap_err().to_string();
        assert!(e.contains("sigma") || e.contains("radius"), "{e}");
    }
}

#[test]
fn mlca_reproduces_the_27_tap_kernel_and_keeps_linear_fields() {
    let mut d = vec![0f32; 7 * 7 * 7];
    d[3 + 7 * (3 + 7 * 3)] = 64.0;
    let v = Volume::new("delta", [7; 3], 1, VoxelData::F32(d.into()));
    let out = filter::mlca(&v, 0, 1);
    let w = [1.0, 2.0, 1.0];
    for z in 0..7 {
        for y in 0..7 {
            for x in 0..7 {
                let (dx, dy, dz) = (x as isize - 3, y as isize - 3, z as isize - 3);
                let want = if dx.abs() <= 1 && dy.abs() <= 1 && dz.abs() <= 1 {
                    w[(dx + 1) as usize] * w[(dy + 1) as usize] * w[(dz + 1) as usize]
                } else {
                    0.0
                };
                assert_close(
                    out.value(x, y, z, 0),
                    want,
                    1e-5,
                    &format!("MLCA delta response at ({x},{y},{z})"),
                );
            }
        }
    }
    let lin = f32_volume([6, 5, 4], [1.0; 3], |x, y, z| 1.0 + 2.0 * x - y + 0.5 * z);
    let out = filter::mlca(&lin, 0, 3);
    for i in 0..lin.data.len() {
        assert_close(out.data.get_f64(i), lin.data.get_f64(i), 1e-5, "linear field invariant");
    }
}

#[test]
fn downsampling_keeps_the_box_and_linear_fields_and_averages_away_detail_finer_than_the_new_grid() {
    use volstudio::volume::resample::{downsampled, fitted_dims};
    assert_eq!(fitted_dims([300, 20, 5000], 2048), [300, 20, 2048]);
    // A ramp in data units (raw u16 with a rescale), shrunk along x and z: the world box, origin
    // and orientation stay, and a linear field is reproduced at every sample away from the ends
    // (the tent is symmetric), where the mirrored ends bias it by at most one new spacing's ramp.
    let dims = [41, 3, 61];
    let raw: Vec<u16> = (0..dims[0] * dims[1] * dims[2])
        .map(|i| (i % dims[0] + 2 * (i / (dims[0] * dims[1]))) as u16)
        .collect();
    let mut v = Volume::new("ramp", dims, 1, VoxelData::U16(raw.into()));
    v.spacing = [0.5, 1.0, 0.25];
    v.origin = [-3.0, 1.0, 2.0];
    v.value_scale = 2.0;
    v.value_offset = -10.0;
    v.update_stats();
    let d = downsampled(&v, 0, [11, 3, 16]);
    assert_eq!(d.dims, [11, 3, 16]);
    assert_eq!(d.origin, v.origin);
    for a in 0..3 {
        assert_close(d.extent()[a], v.extent()[a], 1e-12, "the world box is kept");
    }
    assert!(
        d.notes
            .last()
            .is_some_and(|n| n.contains("41 × 3 × 61") && n.contains("11 × 3 × 16")),
        "{:?}",
        d.notes
    );
    for z in 1..15 {
        for x in 1..10 {
            let (sx, sz) = (x as f64 * 4.0, z as f64 * 4.0);
            assert_close(
                d.value(x, 1, z, 0),
                2.0 * (sx + 2.0 * sz) - 10.0,
                1e-3,
                "a linear field at an interior sample",
            );
        }
    }
    // Alternating ±1 along x, the finest detail the source holds, shrunk 2:1: the tent's taps
    // (¼, ½, ¼) cancel it exactly, where point sampling would keep ±1 (aliasing).
    let alt = f32_volume(
        [9, 1, 1],
        [1.0; 3],
        |x, _, _| if (x as usize) % 2 == 0 { 1.0 } else { -1.0 },
    );
    let d = downsampled(&alt, 0, [5, 1, 1]);
    for x in 1..4 {
        assert_close(d.value(x, 0, 0, 0), 0.0, 1e-6, "alternating detail averaged away");
    }
    // NaN samples stay out of a mean; a window of NaN alone is NaN.
    let holes = f32_volume(
        [9, 1, 1],
        [1.0; 3],
        |x, _, _| {
            if x >= 6.0 || x == 3.0 {
                f64::NAN
            } else {
                5.0
            }
        },
    );
    let d = downsampled(&holes, 0, [5, 1, 1]);
    assert_close(d.value(1, 0, 0, 0), 5.0, 1e-6, "a NaN neighbour is left out");
    assert_eq!(d.value(2, 0, 0, 0), 5.0);
    assert!(d.value(4, 0, 0, 0).is_nan(), "a window of NaN alone");
}
