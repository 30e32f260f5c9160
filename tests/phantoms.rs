//! The built-in phantoms against their formulas.

use crate::support::{assert_close, open};
use volstudio::volume::synth::{self, marschner_lobb, marschner_lobb_gradient, SHEPP_LOGAN};
use volstudio::volume::VoxelType;

fn coord(i: usize, n: usize) -> f64 {
    -1.0 + 2.0 * i as f64 / (n - 1) as f64
}

#[test]
fn sphere_radial2_and_constant_match_their_formulas_at_every_sample() {
    let n = 17;
    for (name, f) in [
        (
            "sphere",
            &(|x: f64, y: f64, z: f64| (x * x + y * y + z * z).sqrt()) as &dyn Fn(f64, f64, f64) -> f64,
        ),
        ("radial2", &|x, y, z| x * x + y * y + z * z),
        ("constant", &|_, _, _| 1.0),
    ] {
        let v = open(&format!("synth:{name}:{n}"));
        assert_eq!((v.dims, v.voxel_type()), ([n; 3], VoxelType::F32));
        assert_close(v.spacing[0], 2.0 / 16.0, 1e-15, "spacing 2/(N-1)");
        assert_eq!(v.origin, [-1.0; 3]);
        for z in 0..n {
            for y in 0..n {
                for x in 0..n {
                    let want = f(coord(x, n), coord(y, n), coord(z, n));
                    assert_close(v.value(x, y, z, 0), want, 1e-6, name);
                }
            }
        }
    }
}

#[test]
fn marschner_lobb_defaults_to_41_and_matches_spec_values() {
    let v = open("synth:marschner-lobb");
    assert_eq!(v.dims, [41; 3], "SPEC §8: spacing 0.05, 41 samples");
    assert_close(v.spacing[0], 0.05, 1e-15, "spacing");
    for (i, j, k) in [(0, 0, 0), (20, 20, 20), (7, 33, 12), (40, 3, 29)] {
        let want = marschner_lobb(coord(i, 41), coord(j, 41), coord(k, 41));
        assert_close(v.value(i, j, k, 0), want, 1e-6, "ML sample");
    }
    assert!(v.stats.min >= 0.0 && v.stats.max <= 1.0);
    // SPEC §8.4: the analytic gradient at (0.3, −0.2, 0.1) and at r = 0.
    let g = marschner_lobb_gradient(0.3, -0.2, 0.1);
    for (a, b) in g.iter().zip([1.0218751, -0.6812500, -0.6205829]) {
        assert_close(*a, b, 1e-6, "ML analytic gradient");
    }
    let g0 = marschner_lobb_gradient(0.0, 0.0, 0.3);
    assert_close(g0[0], 0.0, 1e-12, "r = 0");
    assert_close(g0[2], -0.5598359, 1e-6, "r = 0");
    // And the analytic gradient agrees with finite differences of the signal.
    let h = 1e-6;
    let fd = (marschner_lobb(0.3 + h, -0.2, 0.1) - marschner_lobb(0.3 - h, -0.2, 0.1)) / (2.0 * h);
    assert_close(fd, g[0], 1e-5, "finite difference");
}

#[test]
fn shepp_logan_mass_equals_the_sum_of_its_ellipsoids() {
    let n = 129;
    let v = open(&format!("synth:shepp-logan:{n}"));
    // ∫ f dV = Σ ρ · (4/3)π abc; the antialiased edges are symmetric, so the sampled integral
    // converges at second order. At h = 1/64 the error is well under 0.5 %.
    let exact: f64 = SHEPP_LOGAN
        .iter()
        .map(|(_, ax, _, rho)| rho * 4.0 / 3.0 * std::f64::consts::PI * ax[0] * ax[1] * ax[2])
        .sum();
    let h = v.spacing[0];
    let sampled: f64 = crate::support::sum(&v) * h * h * h;
    assert_close(sampled, exact, 0.005 * exact, "mass");
    // Centre: skull (2) + brain (−0.98) = 1.02; the corner is air; the range is the skull's 2.
    assert_close(v.value(64, 64, 64, 0), 1.02, 1e-6, "centre");
    assert_eq!(v.value(0, 0, 0, 0), 0.0);
    assert_close(v.stats.max, 2.0, 1e-6, "max");
    assert_eq!(
        open("synth:shepp-logan").dims,
        [256; 3],
        "the studio's default volume is 256³"
    );
}

#[test]
fn torus_and_tissue_bone_are_antialiased_indicators() {
    let t = open("synth:torus:65");
    assert_close(t.value(32 + 19, 32, 32, 0), 1.0, 1e-6, "inside the tube (x ≈ 0.6)");
    assert_eq!(t.value(32, 32, 32, 0), 0.0, "the hole");
    // Across the tube surface the value falls through (0, 1) over about one voxel each side.
    let partial = (0..65)
        .filter(|&i| {
            let x = t.value(i, 32, 32, 0);
            x > 0.0 && x < 1.0
        })
        .count();
    assert!(
        (2..=8).contains(&partial),
        "{partial} partial voxels along a line through 4 surfaces"
    );
    let b = open("synth:tissue-bone:65");
    assert_close(b.value(32, 32, 32, 0), 1.0, 1e-6, "bone core");
    assert_close(b.value(32 + 19, 32, 32, 0), 0.3, 1e-6, "tissue at r ≈ 0.6");
    assert_eq!(b.value(0, 32, 32, 0), 0.0, "air");
}

#[test]
fn unknown_phantoms_and_sizes_are_refused() {
    let e = synth::from_spec("teapot").unwrap_err().to_string();
    assert!(
        e.contains("synth:teapot") && e.contains("NAME") && e.contains("shepp-logan"),
        "{e}"
    );
    let e = synth::from_spec("sphere:1").unwrap_err().to_string();
    assert!(e.contains("`N`") && e.contains("2 to 1024"), "{e}");
    assert!(synth::from_spec("sphere:100000").is_err());
}

#[test]
fn the_ct_anatomy_head_has_its_tissues_where_its_description_puts_them() {
    // The phantom in RAS (+x right, +y anterior, +z superior), in Hounsfield units; each point
    // well inside its tissue (more than a voxel from an edge at N = 128: the edges are two-voxel smoothsteps).
    let v = volstudio::volume::synth::from_spec("ct-anatomy:128").unwrap();
    assert_eq!(v.value_unit.as_deref(), Some("HU"));
    let n = 128;
    let at = |x: f64, y: f64, z: f64| {
        let i = |c: f64| ((c + 1.0) / 2.0 * (n - 1) as f64).round() as usize;
        v.value(i(x), i(y), i(z), 0)
    };
    let cases = [
        ("air outside", [0.9, 0.9, 0.9], -1000.0),
        ("skull vault", [0.0, -0.02, 0.855], 1000.0),
        ("brain", [0.25, -0.2, 0.1], 35.0),
        ("right lateral ventricle", [0.1, -0.02, 0.3], 8.0),
        ("left eye", [-0.2, 0.6, 0.12], 15.0),
        ("nose", [0.0, 0.78, 0.05], 40.0),
        ("spine", [0.0, -0.22, -0.8], 700.0),
        ("neck", [0.2, -0.05, -0.8], 40.0),
    ];
    for (what, p, hu) in cases {
        let f = at(p[0], p[1], p[2]);
        assert!((f - hu).abs() < 1.0, "{what} at {p:?}: {f} HU, expected {hu}");
    }
    // The face is anterior: the nose tip is the volume's most anterior tissue.
    assert!(at(0.0, 0.83, -0.05) > -500.0 && at(0.0, -0.83, -0.05) < -500.0);
}

#[test]
fn synth_writes_a_phantom_file_of_any_shape_sample_for_sample_and_grows_it_over_time() {
    let dir = tempfile::tempdir().unwrap();
    // f32 at 33³: the file holds exactly the built-in phantom's samples.
    let f = dir.path().join("tb.nrrd");
    let out = crate::support::volstudio(&[
        "synth",
        "tissue-bone",
        "--dims",
        "33,33,33",
        "--type",
        "f32",
        "--out",
        f.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let file = open(f.to_str().unwrap());
    let mem = open("synth:tissue-bone:33");
    assert_eq!(file.dims, [33, 33, 33]);
    assert!((0..mem.voxel_count()).all(|i| file.data.get_f64(i) == mem.data.get_f64(i)));
    // Anisotropic u16 over time: each axis spans [−1, 1] in its own spacing; the sphere's
    // f = |x|/s(t), s from ½ to 1, on codes round(f/√3 · 65535).
    let g = dir.path().join("grow.nrrd");
    let out = crate::support::volstudio(&[
        "synth",
        "sphere",
        "--dims",
        "9,5,17,3",
        "--type",
        "u16",
        "--out",
        g.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let v = open(g.to_str().unwrap());
    assert_eq!((v.dims, v.timesteps, v.voxel_type()), ([9, 5, 17], 3, VoxelType::U16));
    assert_close(v.spacing[0], 2.0 / 8.0, 1e-12, "x spacing");
    assert_close(v.spacing[2], 2.0 / 16.0, 1e-12, "z spacing");
    let n = v.voxel_count();
    for (t, s) in [(0, 0.5), (1, 0.75), (2, 1.0)] {
        for i in [0, 4 + 9 * 2 + 45 * 8, 3 + 9 + 45 * 11] {
            let p = [i % 9, (i / 9) % 5, i / 45];
            let r = ((coord(p[0], 9)).powi(2) + coord(p[1], 5).powi(2) + coord(p[2], 17).powi(2)).sqrt() / s;
            let code = ((r / 3f64.sqrt()).clamp(0.0, 1.0) * 65535.0).round();
            assert_eq!(v.data.get_f64(t * n + i), code, "timestep {t}, voxel {p:?}");
        }
    }
    // Refusals name the field, and leave no file.
    let bad = dir.path().join("bad.nrrd");
    for (args, field) in [
        (vec!["synth", "nope", "--dims", "4,4,4"], "NAME"),
        (vec!["synth", "sphere", "--dims", "1,4,4"], "dims"),
        (vec!["synth", "sphere", "--dims", "4,4,4", "--type", "u32"], "type"),
    ] {
        let mut a = args.clone();
        a.extend(["--out", bad.to_str().unwrap()]);
        let out = crate::support::volstudio(&a);
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && e.contains(&format!("field `{field}`")), "{e}");
        assert!(!bad.exists());
    }
}
