//! The classification table (exact at every knot, in either buffer), the texture filter's
//! probe, and empty-space skipping: none of them changes a pixel.

use super::*;

#[test]
fn the_texture_filter_is_used_only_where_exact_and_matches_the_shaders_own() {
    let Some(mut ctx) = device() else { return };
    let filterable = ctx.device.features().contains(wgpu::Features::FLOAT32_FILTERABLE);
    let forced = std::env::var("VOLSTUDIO_FILTER").is_ok_and(|v| v.eq_ignore_ascii_case("manual"));
    if filterable {
        let e = volstudio::gpu::filter_error(&ctx).unwrap();
        eprintln!(
            "texture filter error on {}: {e:.2e} (exact below {:.0e})",
            ctx.adapter_info.name,
            volstudio::gpu::FILTER_EXACT
        );
        assert_eq!(ctx.exact_filtering, !forced && e < volstudio::gpu::FILTER_EXACT);
    } else {
        assert!(
            !ctx.exact_filtering,
            "no float32 filtering, yet the texture filter is in use"
        );
    }
    if !ctx.exact_filtering {
        // CI's lavapipe filters exactly (f32 weights): there the comparison must run.
        assert!(
            std::env::var_os("CI").is_none() || forced,
            "CI is set but {} does not filter exactly: the texture-filter comparison cannot run",
            ctx.adapter_info.name
        );
        eprintln!("SKIPPED the comparison: this device reconstructs in the shader only");
        return;
    }
    // Where the texture filter is exact, both paths give the same image (f32 rounding apart),
    // for values, gradients and halos, in the ray marcher and the slicer.
    let v = open("synth:tissue-bone:24");
    let mut p = RenderParams::default();
    p.shading.model = ShadingModel::BlinnPhong;
    p.illustration.halos = true;
    p.illustration.boundary = true;
    p.camera.distance = 5.0;
    let scene = Scene::new(&v, 0, &p, 48, 40);
    let mut images = Vec::new();
    for exact in [true, false] {
        ctx.exact_filtering = exact;
        let mut rm = RayMarcher::new();
        let mut sl = volstudio::gpu::slicer::Slicer::new();
        images.push((
            rm.render(&ctx, &scene, &p, 48, 40).unwrap(),
            sl.render(&ctx, &scene, &p, 48, 40).unwrap(),
        ));
    }
    for (a, b, what) in [
        (&images[0].0, &images[1].0, "ray march"),
        (&images[0].1, &images[1].1, "slices"),
    ] {
        let e = compare(a, b);
        // f32 rounding of the texture coordinates and of the weights, over ~100 samples.
        assert!(
            e.mean_abs < 1e-5 && e.max_abs < 1e-3,
            "{what}: texture filter vs shader filter {e:?}"
        );
        assert!(a.pixels.iter().any(|q| q[0] > 0.05), "{what}: the image is not blank");
    }
}

/// On a CPU device a classification table of up to `LUT_UNIFORM_ENTRIES` goes in a uniform
/// buffer (a gather on lavapipe, where a storage-buffer load is a loop over the lanes): the same
/// table, so the same pixels as from the storage buffer, for 1D, separable and 2D tables and the
/// pre-classified orders; a table too large for it stays in the storage buffer.
#[test]
fn the_classification_table_in_a_uniform_buffer_changes_no_pixel() {
    let Some(ctx) = device() else { return };
    let v = open("synth:tissue-bone:24");
    let mut on = RayMarcher::new();
    let mut off = RayMarcher::new();
    off.lut_uniform = false;
    let mut uniform = 0;
    for p in variants() {
        let Ok(f) = Features::of(&p) else { continue };
        if f.has(Feature::MODEL_PATH) {
            continue; // Monte Carlo: compared statistically elsewhere
        }
        let scene = Scene::new(&v, 0, &p, 24, 20);
        let (lo, hi) = scene.value_range();
        let table = volstudio::transfer::lut::ClassTable::of(&p, lo, hi);
        let used = volstudio::gpu::lut_uniform(&ctx, &table);
        assert_eq!(
            used,
            ctx.adapter_info.device_type == wgpu::DeviceType::Cpu
                && table.entries.len() <= volstudio::gpu::LUT_UNIFORM_ENTRIES,
            "{} entries",
            table.entries.len()
        );
        uniform += used as usize;
        let a = on.render(&ctx, &scene, &p, 24, 20).unwrap();
        let b = off.render(&ctx, &scene, &p, 24, 20).unwrap();
        assert!(
            a.pixels
                .iter()
                .flatten()
                .zip(b.pixels.iter().flatten())
                .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan())),
            "{:?}: the uniform buffer's table changed pixels",
            f.0
        );
    }
    if ctx.adapter_info.device_type == wgpu::DeviceType::Cpu {
        assert!(
            uniform > 30,
            "only {uniform} variants put the table in the uniform buffer"
        );
    }
    // A table of more entries than fit stays in the storage buffer.
    let mut p = RenderParams::default();
    p.quality.lut_size = volstudio::gpu::LUT_UNIFORM_ENTRIES + 1;
    assert!(!volstudio::gpu::lut_uniform(
        &ctx,
        &volstudio::transfer::lut::ClassTable::of(&p, 0.0, 1.0)
    ));
}

/// A 1D table of `n` cells from entry `base` read at x ∈ [0, 1] as the shader's `knotted`
/// (shaders/lib/classify.wgsl) reads it, from the layout `gpu::knotted` and `ClassTable` document,
/// in f64.
fn read_table(t: &volstudio::transfer::lut::ClassTable, base: usize, n: usize, x: f64) -> [f64; 4] {
    let e = &t.entries;
    let x = x.clamp(0.0, 1.0) * n as f64;
    let c = (x.floor() as usize).min(n - 1);
    let f = x - c as f64;
    if t.even {
        return std::array::from_fn(|i| {
            e[base + c][i] as f64 + (e[base + c + 1][i] as f64 - e[base + c][i] as f64) * f
        });
    }
    let p = e[base + 2 * n + 1 + c / 4][c % 4] as f64;
    let knot = base + n + 1 + c;
    let (a, b, s) = if f < p {
        (base + c, knot, f / p)
    } else {
        (knot, base + c + 1, (f - p) / (1.0 - p).max(1e-6))
    };
    let s = s.clamp(0.0, 1.0);
    std::array::from_fn(|i| e[a][i] as f64 + (e[b][i] as f64 - e[a][i] as f64) * s)
}

/// The largest difference between a 1D table's read and the transfer function over [lo, hi]:
/// at 20 001 even values, at every knot and a hair either side of it.
fn table_error(
    t: &volstudio::transfer::lut::ClassTable,
    tf: &volstudio::transfer::TransferFunction1D,
    lo: f64,
    hi: f64,
) -> f64 {
    let knots = tf
        .opacity
        .iter()
        .map(|k| k.value)
        .chain(tf.color.iter().map(|k| k.value));
    let xs: Vec<f64> = (0..=20000)
        .map(|i| lo + (hi - lo) * i as f64 / 20000.0)
        .chain(knots.flat_map(|k| [k - 1e-9, k, k + 1e-9]))
        .filter(|v| *v >= lo && *v <= hi)
        .collect();
    let mut worst = 0.0f64;
    for v in xs {
        let got = read_table(t, 0, t.nv, (v - lo) / (hi - lo));
        let (c, a) = tf.eval(v);
        for (g, w) in got.iter().zip([c[0], c[1], c[2], a]) {
            worst = worst.max((g - w).abs());
        }
    }
    worst
}

#[test]
fn the_classification_table_is_exact_at_every_knot_of_the_transfer_function() {
    use volstudio::gpu::LUT_UNIFORM_ENTRIES;
    use volstudio::transfer::lut::{aligned_cells, knotted_len, table_cells, ClassTable, MAX_LUT_CELLS};
    use volstudio::transfer::{ColorPoint, ColorSpace, OpacityPoint};
    // The default preset: Shepp–Logan's regions sit at its knots 0.005 apart over a range of 2.
    // An evenly spaced table read linearly cuts the corner at each knot (27 235 entries, 64 across
    // that gap, measured 45.9 dB on the 256³ phantom). Its knots are multiples of 0.005 and its
    // gradient-opacity knots of 1/255, so 1200 and 510 cells put them all on cell boundaries: the
    // even table reads the function to f32 rounding everywhere, and fits the uniform buffer.
    let p = Preset::load(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/presets/default.json"
    )))
    .unwrap()
    .preset
    .params;
    let tf = &p.transfer.one_d;
    let (lo, hi) = (0.0, 2.0);
    let t = ClassTable::of(&p, lo, hi);
    assert!(
        t.separable && t.even && t.nv == 1200 && t.ng == 510,
        "{} + {} cells",
        t.nv,
        t.ng
    );
    assert_eq!(t.entries.len(), t.nv + 1 + t.ng + 1);
    assert!(t.entries.len() <= LUT_UNIFORM_ENTRIES, "{} entries", t.entries.len());
    let e = table_error(&t, tf, lo, hi);
    assert!(e < 1e-6, "the default's table is off by {e}");
    // The same number of entries evenly spaced misses the lesions' opacity at 1.03 by 6e-3.
    let even = tf.bake(lo, hi, t.entries.len());
    let x = (1.03 - lo) / (hi - lo) * (even.len() - 1) as f64;
    let i = x.floor() as usize;
    let read = even[i][3] as f64 + (even[i + 1][3] as f64 - even[i][3] as f64) * (x - i as f64);
    assert!(
        (read - tf.eval(1.03).1).abs() > 1e-3,
        "an even table read {read} at 1.03"
    );
    // γ(|∇f|), in the α of the second table, at its knots and between.
    let base = t.len_of(t.nv);
    for g in (0..=1000)
        .map(|i| i as f64 / 1000.0)
        .chain([10.0 / 255.0, 31.0 / 255.0])
    {
        let got = read_table(&t, base, t.ng, g)[3];
        assert!((got - tf.gradient_factor(g)).abs() < 1e-6, "γ({g}) = {got}");
    }
    // Occupancy's per-entry opacity bounds the product α(v)·γ(g) over each cell: the largest
    // γ is 1.
    let vo = t.value_opacity();
    assert_eq!(vo.len(), t.nv + 1);
    for i in 0..=200_000 {
        let v = lo + (hi - lo) * i as f64 / 200_000.0;
        let c = (((v - lo) / (hi - lo) * t.nv as f64).floor() as usize).min(t.nv - 1);
        let a = tf.eval(v).1;
        assert!(
            a <= vo[c][3].max(vo[c + 1][3]) as f64 + 1e-6,
            "α({v}) = {a} over cell {c}'s {:?}",
            (vo[c][3], vo[c + 1][3])
        );
    }
    // Knots anywhere (a user's dragged points): random values, steps one cell wide, knots on the
    // cells' boundaries and outside the range; RGB and α both exact.
    let mut seed = 12345u64;
    let mut rnd = || {
        seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for case in 0..40 {
        let (lo, hi) = (-1000.0 + 10.0 * case as f64, 3071.0);
        let mut values: Vec<f64> = (0..3 + case % 9)
            .map(|_| lo - 100.0 + (hi - lo + 200.0) * rnd())
            .collect();
        if case % 4 == 0 {
            let w = values[0];
            values.push(w + (hi - lo) / 1024.0); // exactly one cell of the preset's size apart
            values.push(lo + (hi - lo) * 0.25); // on a boundary
        }
        values.sort_by(f64::total_cmp);
        let mut q = RenderParams::default();
        q.transfer.one_d.opacity = values.iter().map(|&v| OpacityPoint::new(v, rnd())).collect();
        q.transfer.one_d.color = values
            .iter()
            .rev()
            .step_by(2)
            .map(|&v| ColorPoint::new(v + 1.5, [rnd(), rnd(), rnd()]))
            .rev()
            .collect();
        let t = ClassTable::of(&q, lo, hi);
        assert!(
            !t.even && t.entries.len() == knotted_len(t.nv),
            "case {case}: {} cells, even: {}",
            t.nv,
            t.even
        );
        let e = table_error(&t, &q.transfer.one_d, lo, hi);
        assert!(e < 1e-5, "case {case}: off by {e} with knots {values:?}");
        // The same knots moved onto boundaries of 1024 cells: an even table.
        for k in q.transfer.one_d.opacity.iter_mut() {
            k.value = lo + ((k.value - lo) / (hi - lo) * 1024.0).round() / 1024.0 * (hi - lo);
        }
        for k in q.transfer.one_d.color.iter_mut() {
            k.value = lo + ((k.value - lo) / (hi - lo) * 512.0).round() / 512.0 * (hi - lo);
        }
        q.transfer.one_d.opacity.dedup_by(|a, b| a.value == b.value);
        q.transfer.one_d.color.dedup_by(|a, b| a.value == b.value);
        let t = ClassTable::of(&q, lo, hi);
        assert!(t.even && t.nv == 1024, "case {case}: {} cells, even: {}", t.nv, t.even);
        let e = table_error(&t, &q.transfer.one_d, lo, hi);
        assert!(e < 1e-5, "case {case}, even: off by {e}");
    }
    assert_eq!(
        aligned_cells(&[0.5, 0.985, 1.035, 1.7, 2.0, -1.0], 0.0, 2.0, 1024, 2048),
        Some(1200)
    );
    assert_eq!(aligned_cells(&[0.5, 0.9851], 0.0, 2.0, 1024, 2048), None);
    // CIELAB colour is curved between knots: read linearly between 1024 cells it is still close.
    let mut q = RenderParams::default();
    q.transfer.one_d.color_space = ColorSpace::Lab;
    q.transfer.one_d.color = vec![
        ColorPoint::new(0.0, [0.0, 0.0, 1.0]),
        ColorPoint::new(1.0, [1.0, 1.0, 0.0]),
    ];
    let e = table_error(&ClassTable::of(&q, 0.0, 1.0), &q.transfer.one_d, 0.0, 1.0);
    assert!(e < 1e-4, "CIELAB read off by {e}");
    // Cells: at least the preset's, no cell two knots; extreme ranges and gaps capped, never
    // overflowing; knots outside the range or repeated, and NaN, do not count.
    // (2 / 0.005 is 400 and a little in f64, and one cell more.)
    assert_eq!(
        table_cells([0.5, 1.02, 1.03, 1.035, 1.7].into_iter(), 0.0, 2.0, 16),
        402
    );
    assert_eq!(table_cells([0.0, 1.0, 2.0, 2.0, 9.0].into_iter(), 0.0, 2.0, 1024), 1024);
    assert_eq!(table_cells([0.0, 1e-300].into_iter(), 0.0, 1e300, 2), MAX_LUT_CELLS);
    assert_eq!(table_cells([f64::NAN, 0.5].into_iter(), 0.0, 1.0, 16), 16);
    // The largest lut_size a preset may set is honoured.
    let mut q = RenderParams::default();
    q.quality.lut_size = MAX_LUT_CELLS;
    assert_eq!(ClassTable::of(&q, 0.0, 1.0).nv, MAX_LUT_CELLS);
    // Past the cap a cell keeps the knot farthest from its chord, exact there.
    let mut q = RenderParams::default();
    q.transfer.one_d.opacity = vec![
        OpacityPoint::new(0.5, 0.0),
        OpacityPoint::new(0.5 + 1e-9, 0.01),
        OpacityPoint::new(0.5 + 2e-9, 1.0),
    ];
    let t = ClassTable::of(&q, 0.0, 1.0);
    assert_eq!(t.nv, MAX_LUT_CELLS);
    let at = |v: f64| read_table(&t, 0, t.nv, v)[3];
    assert!(
        at(0.5 + 2e-9) > 0.999 && at(0.5) < 1e-3 && at(0.25) == 0.0 && at(0.75) == 1.0,
        "{} {} {}",
        at(0.5),
        at(0.5 + 2e-9),
        at(0.75)
    );
}

#[test]
fn skipping_empty_bricks_changes_no_pixel() {
    let Some(ctx) = device() else { return };
    // Two scenes where most bricks are empty: tissue and bone with the tissue transparent, and a
    // slab of ones in zeros whose faces sit one voxel past a brick boundary, so that the first
    // sample after an empty brick already counts (a skip that goes one sample too far shows).
    // Every compositing order, classification, both projections and jitter: skipping must leave
    // each pixel as it was (the same samples are taken, less those that add exactly nothing).
    let tissue = open("synth:tissue-bone:40");
    let n = 32;
    let slab: Vec<f32> = (0..n * n * n)
        .map(|i| {
            if (9..=22).contains(&(i % n)) && (5..=26).contains(&(i / n % n)) {
                1.0
            } else {
                0.0
            }
        })
        .collect();
    let mut slab = Volume::new("slab", [n; 3], 1, volstudio::volume::VoxelData::F32(slab.into()));
    slab.update_stats();
    let ramp = |lo: f64, peak: f64| {
        vec![
            volstudio::transfer::OpacityPoint::new(0.0, 0.0),
            volstudio::transfer::OpacityPoint::new(lo, 0.0),
            volstudio::transfer::OpacityPoint::new(1.0, peak),
        ]
    };
    // One with skipping, one without, and one skipping with the occupancy bits in a storage
    // buffer (on a CPU device the first has them in a uniform buffer, `skip_uniform`), each
    // keeping its pipelines across the variants.
    let mut marchers = [RayMarcher::new(), RayMarcher::new(), RayMarcher::new()];
    marchers[1].skip_empty = false;
    marchers[2].skip_uniform = false;
    let cpu_device = ctx.adapter_info.device_type == wgpu::DeviceType::Cpu;
    assert_eq!(volstudio::gpu::skip_uniform(&ctx, 125), cpu_device);
    assert!(
        !volstudio::gpu::skip_uniform(&ctx, volstudio::gpu::SKIP_UNIFORM_WORDS * 32 + 1),
        "more bricks than the uniform buffer holds"
    );
    // Brick k's flag is bit k % 32 of word k / 32.
    assert_eq!(
        volstudio::gpu::occupancy_bits(&[
            1, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1
        ]),
        vec![0x8000_0009, 1]
    );
    let mut count = 0;
    // The slab is faint, so that what lies behind it (in either direction) shows.
    for (v, opacity) in [(&tissue, ramp(0.8, 0.6)), (&slab, ramp(0.05, 0.05))] {
        let orders = variants().into_iter().flat_map(|p| {
            let mut q = p.clone();
            q.optics.compositing = Compositing::BackToFront;
            [p, q]
        });
        for (i, mut p) in orders.enumerate() {
            if !volstudio::gpu::skip_applies(&Features::of(&p).unwrap()) {
                continue;
            }
            p.transfer.one_d.opacity = opacity.clone();
            if p.transfer.one_d.gradient_opacity.is_some() {
                p.transfer.one_d.gradient_opacity = Some(vec![
                    volstudio::transfer::OpacityPoint::new(0.0, 0.5),
                    volstudio::transfer::OpacityPoint::new(0.5, 1.0),
                ]);
            }
            // A 2D function with the same empty range: a box and a triangle over the top values.
            use volstudio::transfer::{Widget, WidgetShape};
            let lo = opacity[1].value;
            p.transfer.two_d.widgets = vec![
                Widget {
                    shape: WidgetShape::Box {
                        value_min: lo,
                        value_max: 1.0,
                        gradient_min: 0.0,
                        gradient_max: 1.0,
                    },
                    color: [0.9, 0.4, 0.2],
                    opacity: opacity[2].opacity * 0.5,
                },
                Widget {
                    shape: WidgetShape::Triangle {
                        value: 1.0,
                        half_width: 1.0 - lo,
                        gradient_min: 0.0,
                        gradient_max: 0.5,
                    },
                    color: [0.2, 0.5, 1.0],
                    opacity: opacity[2].opacity,
                },
            ];
            p.camera.distance = 4.0;
            // All round, so that rays cross the slab's faces both ways along each axis.
            p.camera.azimuth_deg = 45.0 * (i / 2 % 8) as f64;
            // Grey, so that absorption-only images are not black on black.
            p.background = [0.5, 0.5, 0.5];
            p.quality.jitter = i % 2 == 0;
            if i % 3 == 0 {
                p.camera.projection = Projection::Orthographic;
            }
            let scene = Scene::new(v, 0, &p, 40, 36);
            let images: Vec<_> = marchers
                .iter_mut()
                .map(|rm| rm.render(&ctx, &scene, &p, 40, 36).unwrap())
                .collect();
            let e = compare(&images[0], &images[1]);
            // The same samples in the same order: equal up to the f32 rounding of a skipped
            // brick's exit parameter, which cannot move a sample that counts.
            assert!(
                e.max_abs < 1e-6,
                "{} variant {i}: skipping changed the image: {e:?}",
                v.name
            );
            // The same bits from either buffer.
            assert!(
                images[0]
                    .pixels
                    .iter()
                    .flatten()
                    .zip(images[2].pixels.iter().flatten())
                    .all(|(x, y)| x.to_bits() == y.to_bits()),
                "{} variant {i}: the uniform buffer's occupancy changed pixels",
                v.name
            );
            assert!(
                images[0].pixels.iter().any(|q| (q[0] - 0.5).abs() > 0.02),
                "{} variant {i}: nothing but background",
                v.name
            );
            count += 1;
        }
    }
    assert!(count >= 40, "only {count} variants skip");
}

#[test]
fn an_all_zero_transfer_function_leaves_every_brick_empty_and_the_background() {
    // SPEC §11.4: rays through a volume whose transfer function is zero everywhere touch no
    // samples. Every brick is empty (so the ray marcher's skip loop steps from brick to brick
    // without one sample), and the image is the background exactly; one opaque entry anywhere
    // in the data's range makes some brick occupied again.
    let Some(ctx) = device() else { return };
    let v = open("synth:tissue-bone:40");
    let mut p = RenderParams::default();
    p.transfer.one_d.opacity = vec![volstudio::transfer::OpacityPoint::new(0.0, 0.0)];
    p.background = [0.2, 0.3, 0.4];
    let scene = Scene::new(&v, 0, &p, 24, 24);
    let (lo, hi) = scene.value_range();
    let grid = volstudio::gpu::skip_bricks(&scene);
    let occupied = |p: &RenderParams| {
        let table = volstudio::transfer::lut::ClassTable::of(p, lo, hi);
        volstudio::gpu::occupancy(&grid, &table.entries, lo, hi)
            .iter()
            .filter(|&&o| o != 0)
            .count()
    };
    assert_eq!(occupied(&p), 0, "a zero transfer function left bricks occupied");
    assert!(volstudio::gpu::skip_applies(&Features::of(&p).unwrap()));
    let img = RayMarcher::new().render(&ctx, &scene, &p, 24, 24).unwrap();
    assert!(
        img.pixels
            .iter()
            .all(|q| (0..3).all(|k| (q[k] - p.background[k]).abs() < 1e-7)),
        "not the background: {:?}",
        img.pixels[12 + 24 * 12]
    );
    let mut q = p.clone();
    q.transfer.one_d.opacity = vec![
        volstudio::transfer::OpacityPoint::new(lo + 0.6 * (hi - lo), 0.0),
        volstudio::transfer::OpacityPoint::new(lo + 0.7 * (hi - lo), 0.5),
        volstudio::transfer::OpacityPoint::new(lo + 0.8 * (hi - lo), 0.0),
    ];
    assert!(occupied(&q) > 0, "an opaque range occupies no brick");
}
