//! The brick pool (`volstudio::gpu::bricked`): where every occupied brick fits, the bricked frame
//! is the monolithic one for every variant; a volume over the 3D texture limit renders at full
//! resolution; over the budget, a level of detail that refines where the voxels are largest on
//! screen.

use super::*;
use volstudio::gpu::PackedUse;

/// A device whose 3D textures are limited to `limit` a side and whose volume textures to
/// `budget` MiB, reading values from textures (the packed buffer is a monolithic path only).
fn limited(limit: u32, budget: Option<u64>) -> Option<GpuContext> {
    let mut options = volstudio::gpu::GpuOptions::from_env();
    options.max_texture_3d = Some(limit);
    options.budget_mib = budget;
    let mut ctx = GpuContext::new(&options).ok().or_else(device)?;
    ctx.packed_values = PackedUse::Never;
    Some(ctx)
}

#[test]
fn where_every_brick_fits_the_bricked_frame_is_the_monolithic_one_for_every_variant() {
    // A 64 limit gives slots of 16³, bricks of 12³: 3 × 3 × 3 bricks over 36³ voxels, so most
    // samples' neighbourhoods cross a brick face. The monolithic 36³ textures fit the limit.
    let Some(mut ctx) = limited(64, None) else { return };
    let v = open("synth:tissue-bone:36");
    let (w, h) = (40, 40);
    let mut empties = 0;
    // With the shader's own filter, and with the texture units' where this device has them exact.
    let hw = ctx.exact_filtering;
    for filter in [false, hw] {
        ctx.exact_filtering = filter;
        let mut mono = RayMarcher::new();
        let mut bricked = RayMarcher::new();
        bricked.volumes.force_bricks = true;
        for (i, p) in variants().into_iter().enumerate() {
            // The page table in a uniform buffer (a CPU device's default) and a storage one.
            bricked.pages_uniform = i % 2 == 0;
            let scene = Scene::new(&v, 0, &p, w, h);
            let a = mono.render(&ctx, &scene, &p, w, h).unwrap();
            assert!(mono.last_bricks.is_none());
            let b = bricked.render(&ctx, &scene, &p, w, h).unwrap();
            let r = bricked.last_bricks.clone().expect("drawn bricked");
            assert_eq!(r.bricks, [3, 3, 3], "variant {i}");
            assert!(r.full_resolution(), "variant {i}: {}", r.line());
            empties += r.empty;
            // The shader's own filter: the same texels, the same fractions (a level-0 brick's
            // are the point's own, exactly), the same loads, so the same image bit for bit. The
            // texture units' filter takes its coordinate over the pool's size instead of the
            // volume's, rounded in f32 (some 1e-5 of a texel at 2^-24 of a 128-texel pool);
            // over a ray's hundred samples and emission's unbounded sums that is 2.3e-5 at
            // most (measured); 1e-4 bounds it, 40× below a level of an 8-bit image.
            let e = compare(&b, &a);
            let tol = if filter { 1e-4 } else { 0.0 };
            assert!(
                e.max_abs <= tol,
                "variant {i} ({:?}, texture filter {filter}): bricked differs from monolithic by {:.3e} (mean {:.3e})",
                Features::of(&p).map(|f| f.names()),
                e.max_abs,
                e.mean_abs
            );
        }
    }
    assert!(
        empties > 0,
        "the air around the phantom is left out of the pool somewhere"
    );
}

#[test]
fn over_the_budget_a_level_of_detail_refines_where_the_voxels_are_largest_on_screen() {
    // 256³ under a 128 limit: slots of 32³, at most 4³ = 64 of them, for 10³ bricks of 28³ at
    // full resolution: every path of the pool (the pyramid, the choice, the page table's
    // levels) on any device.
    let Some(ctx) = limited(128, None) else { return };
    let v = open("synth:tissue-bone:256");
    let mut p = RenderParams::default();
    // Close to the +x face, looking along −x: the bricks of high x are near and large.
    p.camera.azimuth_deg = 0.0;
    p.camera.elevation_deg = 0.0;
    p.camera.distance = 1.6;
    let (w, h) = (64, 64);
    let scene = Scene::new(&v, 0, &p, w, h);
    let mut rm = RayMarcher::new();
    let img = rm.render(&ctx, &scene, &p, w, h).unwrap();
    let r = rm.last_bricks.clone().expect("bricked");
    eprintln!("{}", r.line());
    assert_eq!(r.bricks, [10, 10, 10]);
    assert!(!r.full_resolution() && r.slots <= 64, "{}", r.line());
    assert!(r.line().contains("a level of detail"), "{}", r.line());
    // The near half (high x) shows finer levels than the far half.
    let mean_level = |near: bool| {
        let l: Vec<f64> = (0..1000)
            .filter(|&i| r.level_of[i] != volstudio::gpu::bricked::EMPTY && ((i % 10) >= 5) == near)
            .map(|i| r.level_of[i] as f64)
            .collect();
        l.iter().sum::<f64>() / l.len() as f64
    };
    assert!(
        mean_level(true) < mean_level(false),
        "near {} far {}",
        mean_level(true),
        mean_level(false)
    );
    // A level of detail is an approximation of the reference, not a different picture: the
    // phantom's tissue and bone are broad, so a mean error of a few levels of 255 at most.
    let cpu = cpu_render(&v, 0, &p, w, h);
    let e = compare(&img, &cpu);
    eprintln!(
        "level of detail vs reference: mean {:.2e}, p99 {:.2e}",
        e.mean_abs, e.p99
    );
    assert!(img.is_finite() && e.mean_abs < 0.02, "mean {:.3e}", e.mean_abs);
    // The same view again: every brick it shows is in the pool already.
    rm.render(&ctx, &scene, &p, w, h).unwrap();
    assert_eq!(rm.last_bricks.as_ref().unwrap().uploaded, 0);
}

#[test]
fn a_volume_over_the_memory_budget_is_bricked_and_its_empty_bricks_never_uploaded() {
    // 64³ voxels of f32 with gradients: 5 MiB of monolithic textures against a 2 MiB budget.
    let Some(ctx) = limited(64, Some(2)) else { return };
    let v = open("synth:tissue-bone:64");
    let mut p = RenderParams::default();
    p.shading.model = ShadingModel::BlinnPhong;
    // Air (below 0.2) transparent: the bricks around the phantom are empty.
    p.transfer.one_d.opacity = vec![
        volstudio::transfer::OpacityPoint::new(0.0, 0.0),
        volstudio::transfer::OpacityPoint::new(0.2, 0.0),
        volstudio::transfer::OpacityPoint::new(0.5, 0.3),
        volstudio::transfer::OpacityPoint::new(1.0, 0.6),
    ];
    let (w, h) = (48, 48);
    let scene = Scene::new(&v, 0, &p, w, h);
    let mut rm = RayMarcher::new();
    let img = rm.render(&ctx, &scene, &p, w, h).unwrap();
    let r = rm.last_bricks.clone().expect("bricked: over the budget");
    eprintln!("{}", r.line());
    assert!(r.pool_bytes <= 2 << 20, "{}", r.line());
    assert!(r.empty > 0, "{}", r.line());
    // 24 slots for 187 occupied bricks: a level of detail, close to the reference as above.
    assert!(!r.full_resolution());
    let e = compare(&img, &cpu_render(&v, 0, &p, w, h));
    eprintln!(
        "level of detail vs reference: mean {:.2e}, p99 {:.2e}",
        e.mean_abs, e.p99
    );
    assert!(img.is_finite() && e.mean_abs < 0.02, "mean {:.3e}", e.mean_abs);
    // A budget the monolithic textures fit: not bricked.
    let Some(ctx) = limited(64, Some(8)) else { return };
    rm.render(&ctx, &Scene::new(&v, 0, &p, w, h), &p, w, h).unwrap();
    assert!(rm.last_bricks.is_none());
}

/// A u16 phantom written to disk and opened as a volume over the memory budget is: mapped from
/// its file.
fn mapped_phantom(dir: &std::path::Path, name: &str, dims: [usize; 3]) -> std::sync::Arc<Volume> {
    let path = dir.join(format!("{name}.nrrd"));
    let shape = volstudio::volume::synth::FileShape { dims, timesteps: 1 };
    volstudio::volume::synth::write_nrrd(name, shape, "u16", &path, &mut |_, _| {}).unwrap();
    let v = open(path.to_str().unwrap());
    assert!(v.data.is_mapped(), "{:?}", v.data);
    std::sync::Arc::new(v)
}

#[test]
fn a_streamed_scene_draws_what_the_scene_in_memory_draws_for_every_variant() {
    // Bricks of 12³ over 37 × 30 × 26 voxels: faces of partial bricks on every axis, so the
    // bricks cut from the file meet the volume's faces and each other everywhere.
    let Some(ctx) = limited(64, None) else { return };
    let dir = tempfile::tempdir().unwrap();
    let v = mapped_phantom(dir.path(), "tissue-bone", [37, 30, 26]);
    let (w, h) = (40, 40);
    let mut in_memory = RayMarcher::new();
    in_memory.volumes.force_bricks = true;
    let mut streamed = RayMarcher::new();
    let mut more = variants();
    // The estimators whose stencils reach across the faces too.
    for g in [
        volstudio::volume::gradient::GradientMethod::Sobel,
        volstudio::volume::gradient::GradientMethod::BSpline,
    ] {
        let mut p = RenderParams::default();
        p.shading.model = ShadingModel::BlinnPhong;
        p.quality.gradient = g;
        more.push(p);
    }
    let mut refused = 0;
    for (i, p) in more.into_iter().enumerate() {
        let s = Scene::streamed(v.clone(), 0, &p, w, h);
        assert!(
            s.values().is_empty() && s.gradients().is_none(),
            "variant {i}: nothing held"
        );
        if p.illustration.halos {
            let e = streamed.render(&ctx, &s, &p, w, h).unwrap_err().to_string();
            assert!(e.contains("halos") && e.contains("CPU reference"), "{e}");
            refused += 1;
            continue;
        }
        let m = Scene::new(&v, 0, &p, w, h);
        assert_eq!(s.gradient_normaliser(), m.gradient_normaliser(), "variant {i}");
        // Boxes cut from the file are the whole volume's voxels, gradients included: inside,
        // at the faces of the volume, and one voxel wide.
        let g = m.gradients().is_some();
        for (lo, hi) in [
            ([5, 7, 3], [17, 19, 15]),
            ([0, 0, 0], [37, 30, 1]),
            ([36, 29, 20], [37, 30, 26]),
            ([9, 9, 9], [10, 10, 10]),
        ] {
            assert!(
                s.block(lo, hi, g) == m.block(lo, hi, g),
                "variant {i}: box {lo:?}..{hi:?}"
            );
        }
        let a = in_memory.render(&ctx, &m, &p, w, h).unwrap();
        let b = streamed.render(&ctx, &s, &p, w, h).unwrap();
        let (ra, rb) = (
            in_memory.last_bricks.clone().unwrap(),
            streamed.last_bricks.clone().unwrap(),
        );
        assert_eq!(ra, rb, "variant {i}");
        // The same texels in the same slots: the same image, bit for bit.
        let e = compare(&b, &a);
        assert!(
            e.max_abs == 0.0,
            "variant {i} ({:?}): streamed differs from in memory by {:.3e}",
            Features::of(&p).map(|f| f.names()),
            e.max_abs
        );
    }
    assert!(refused > 0, "a halo variant is refused");
}

#[test]
fn a_streamed_scene_over_the_budget_shows_the_same_level_of_detail_as_in_memory() {
    // 150³ under a 128 limit: slots of 32³ (bricks of 28³, 6³ of them), and a budget of 10 MiB
    // holds 16 slots of values and gradients: a pyramid of four levels, most bricks coarse.
    let Some(ctx) = limited(128, Some(10)) else { return };
    let dir = tempfile::tempdir().unwrap();
    let v = mapped_phantom(dir.path(), "tissue-bone", [150, 150, 150]);
    let mut p = RenderParams::default();
    p.shading.model = ShadingModel::BlinnPhong;
    p.camera.azimuth_deg = 30.0;
    p.camera.distance = 2.2;
    let (w, h) = (48, 48);
    let mut a_rm = RayMarcher::new();
    let a = a_rm.render(&ctx, &Scene::new(&v, 0, &p, w, h), &p, w, h).unwrap();
    let mut b_rm = RayMarcher::new();
    let b = b_rm
        .render(&ctx, &Scene::streamed(v.clone(), 0, &p, w, h), &p, w, h)
        .unwrap();
    let (ra, rb) = (a_rm.last_bricks.unwrap(), b_rm.last_bricks.unwrap());
    eprintln!("{}", rb.line());
    assert!(!rb.full_resolution() && rb.shown.len() >= 3, "{}", rb.line());
    assert_eq!(ra, rb);
    // Every level's bricks averaged from the file as the whole level is: bit for bit.
    let e = compare(&b, &a);
    assert!(
        e.max_abs == 0.0,
        "streamed level of detail differs by {:.3e}",
        e.max_abs
    );
}
