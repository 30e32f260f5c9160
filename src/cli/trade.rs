//! `volstudio trade VOLUME --preset P [--size WxH] [--json] [--plot FILE.png]`: the speed/accuracy
//! trade, measured. Renders the converged CPU reference of the scene, then the scene over the
//! quality knobs — the step sweep for each classification, then each other knob at the preset's
//! step — and reports the error against the reference and the time per frame, the Pareto front,
//! and the measured convergence order of each step sweep.

use super::render::{parse_size, preset_with_overrides};
use super::VolumeArgs;
use crate::render::image::{compare, Image};
use crate::render::params::*;
use crate::volume::gradient::GradientMethod;
use clap::Args;
use serde::Serialize;

#[derive(Debug, Args)]
pub struct TradeArgs {
    #[command(flatten)]
    pub volume: VolumeArgs,
    #[arg(long)]
    pub preset: Option<std::path::PathBuf>,
    #[arg(long, default_value = "128x128", value_parser = parse_size)]
    pub size: (usize, usize),
    #[arg(long = "set", value_name = "PATH=JSON")]
    pub set: Vec<String>,
    /// Fit the transfer functions to the volume's range first: `data` or `percentile` (1–99 %).
    #[arg(long, value_enum, value_name = "data|percentile")]
    pub fit_tf: Option<super::render::FitTf>,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Plot error against time (log–log) as a PNG.
    #[arg(long, value_name = "FILE.png")]
    pub plot: Option<std::path::PathBuf>,
    /// Also time the GPU ray marcher and the slicing renderer where the preset runs on them
    /// (with --stress: also render each case on the GPU).
    #[arg(long)]
    pub gpu: bool,
    /// Instead of the trade, run N generated extreme cases (render::stress) and report how many
    /// ran and failed; exits 1 on any failure.
    #[arg(long, value_name = "N")]
    pub stress: Option<usize>,
    /// The first seed of --stress.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

/// One measured configuration.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub label: String,
    pub renderer: String,
    pub step_voxels: f64,
    pub seconds: f64,
    pub rmse: f64,
    pub max_abs: f64,
    pub psnr: f64,
    /// Mean CIE76 ΔE over the pixels.
    pub delta_e: f64,
    pub pareto: bool,
}

/// Mean CIE76 ΔE between two images' display colours (clamped to [0, 1]).
pub fn delta_e(a: &Image, b: &Image) -> f64 {
    let lab =
        |p: &[f64; 4]| crate::transfer::rgb_to_lab([p[0].clamp(0.0, 1.0), p[1].clamp(0.0, 1.0), p[2].clamp(0.0, 1.0)]);
    let s: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .map(|(x, y)| {
            let (p, q) = (lab(x), lab(y));
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .sum();
    s / a.pixels.len().max(1) as f64
}

/// Marks the rows no other row beats in both time and RMSE.
pub fn mark_pareto(rows: &mut [Row]) {
    for i in 0..rows.len() {
        rows[i].pareto = !(0..rows.len()).any(|j| {
            j != i
                && rows[j].seconds <= rows[i].seconds
                && rows[j].rmse <= rows[i].rmse
                && (rows[j].seconds < rows[i].seconds || rows[j].rmse < rows[i].rmse)
        });
    }
}

/// Least-squares slope of log(error) against log(step).
pub fn order(points: &[(f64, f64)]) -> f64 {
    let pts: Vec<(f64, f64)> = points
        .iter()
        .filter(|(s, e)| *s > 0.0 && *e > 0.0)
        .map(|(s, e)| (s.ln(), e.ln()))
        .collect();
    let n = pts.len() as f64;
    if n < 2.0 {
        return f64::NAN;
    }
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    sxy / sxx
}

pub const STEPS: [f64; 5] = [2.0, 1.0, 0.5, 0.25, 0.125];

/// Measures the trade for a volume and preset.
/// Each step sweep's measured convergence order, by the sweep's name.
pub type Orders = Vec<(String, f64)>;

/// One knob changed from the preset: its label and the change.
type Knob = (String, Box<dyn Fn(&mut RenderParams)>);

pub fn measure(
    vol: &crate::volume::Volume,
    base: &RenderParams,
    w: usize,
    h: usize,
    gpu: Option<&crate::gpu::GpuOptions>,
) -> anyhow::Result<(Vec<Row>, Orders)> {
    let reference = crate::render::cpu::render(vol, 0, &base.converged(), w, h);
    let mut rows = Vec::new();
    let run = |label: String, p: &RenderParams, rows: &mut Vec<Row>| -> anyhow::Result<()> {
        let t = std::time::Instant::now();
        let img = crate::render::cpu::render(vol, 0, p, w, h);
        let seconds = t.elapsed().as_secs_f64();
        let e = compare(&img, &reference);
        rows.push(Row {
            label,
            renderer: "cpu".into(),
            step_voxels: p.quality.step_voxels,
            seconds,
            rmse: e.rmse,
            max_abs: e.max_abs,
            psnr: e.psnr,
            delta_e: delta_e(&img, &reference),
            pareto: false,
        });
        Ok(())
    };
    let mut orders = Vec::new();
    for (class, name) in [
        (Classification::PostClassified, "post-classified"),
        (Classification::PreIntegrated, "pre-integrated"),
    ] {
        let mut pts = Vec::new();
        for s in STEPS {
            let mut p = base.clone();
            p.optics.classification = class;
            p.quality.step_voxels = s;
            p.quality.jitter = false;
            run(format!("{name}, step {s}"), &p, &mut rows)?;
            pts.push((s, rows.last().map(|r| r.rmse).unwrap_or(f64::NAN)));
        }
        orders.push((format!("{name} step sweep"), order(&pts)));
        // The asymptotic order, from the three finest steps (the coarsest are pre-asymptotic).
        orders.push((
            format!("{name} step sweep, finest three steps"),
            order(&pts[pts.len() - 3..]),
        ));
    }
    let knobs: Vec<Knob> = vec![
        (
            "opacity correction off".into(),
            Box::new(|p: &mut RenderParams| p.optics.opacity_correction = false),
        ),
        (
            "tricubic B-spline".into(),
            Box::new(|p: &mut RenderParams| p.quality.reconstruction = Reconstruction::TricubicBSpline),
        ),
        (
            "Catmull–Rom".into(),
            Box::new(|p: &mut RenderParams| p.quality.reconstruction = Reconstruction::CatmullRom),
        ),
        (
            "Sobel gradients".into(),
            Box::new(|p: &mut RenderParams| p.quality.gradient = GradientMethod::Sobel),
        ),
        (
            "B-spline gradients".into(),
            Box::new(|p: &mut RenderParams| p.quality.gradient = GradientMethod::BSpline),
        ),
        (
            "jitter on".into(),
            Box::new(|p: &mut RenderParams| p.quality.jitter = true),
        ),
        (
            "jitter off".into(),
            Box::new(|p: &mut RenderParams| p.quality.jitter = false),
        ),
    ];
    for (label, f) in &knobs {
        let mut p = base.clone();
        f(&mut p);
        run(format!("{label}, step {}", p.quality.step_voxels), &p, &mut rows)?;
    }
    // The named quality levels on this scene, against their targets.
    for level in QualityLevel::ALL {
        if let Some(target) = level.target_psnr() {
            let mut p = base.clone();
            level.apply(&mut p);
            run(
                format!(
                    "level {} (target ≥ {target:.0} dB), step {}",
                    level.name(),
                    p.quality.step_voxels
                ),
                &p,
                &mut rows,
            )?;
        }
    }
    if let Some(options) = gpu.filter(|_| crate::gpu::features::Features::of(base).is_ok()) {
        let ctx = crate::gpu::GpuContext::new(options)?;
        let mut rm = crate::gpu::RayMarcher::new();
        let mut sl = crate::gpu::slicer::Slicer::new();
        let slices = crate::gpu::features::slices_features(base).is_ok();
        for s in STEPS {
            let mut p = base.clone();
            p.quality.step_voxels = s;
            let scene = crate::render::scene::Scene::new(vol, 0, &p, w, h);
            let mut time =
                |label: &str, f: &mut dyn FnMut() -> Result<Image, crate::gpu::GpuError>| -> anyhow::Result<()> {
                    f()?; // warm: upload and pipeline
                    let t = std::time::Instant::now();
                    let img = f()?;
                    let seconds = t.elapsed().as_secs_f64();
                    let e = compare(&img, &reference);
                    rows.push(Row {
                        label: format!("{label}, step {s}"),
                        renderer: format!("gpu ({})", ctx.adapter_info.name),
                        step_voxels: s,
                        seconds,
                        rmse: e.rmse,
                        max_abs: e.max_abs,
                        psnr: e.psnr,
                        delta_e: delta_e(&img, &reference),
                        pareto: false,
                    });
                    Ok(())
                };
            time("GPU ray march", &mut || rm.render(&ctx, &scene, &p, w, h))?;
            if slices {
                time("GPU slices", &mut || sl.render(&ctx, &scene, &p, w, h))?;
            }
        }
    }
    mark_pareto(&mut rows);
    Ok((rows, orders))
}

pub fn run(a: &TradeArgs, gpu: &crate::gpu::GpuOptions) -> anyhow::Result<()> {
    if let Some(n) = a.stress {
        return stress(a, n, gpu);
    }
    let mut preset = preset_with_overrides(a.preset.as_deref(), &a.set)?;
    let vol = a.volume.load(Some(&preset))?.reoriented_to_ras();
    super::render::fit_preset(&mut preset, &vol, a.fit_tf);
    let (w, h) = a.size;
    let (rows, orders) = measure(&vol, &preset.params, w, h, a.gpu.then_some(gpu))?;
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(
                &serde_json::json!({"volume": vol.name, "preset": preset.name, "width": w, "height": h, "rows": rows, "orders": orders.iter().map(|(k, v)| serde_json::json!({"sweep": k, "order": v})).collect::<Vec<_>>()})
            )?
        );
    } else {
        println!(
            "speed/accuracy of {} on {} at {w}×{h}, against the converged CPU reference",
            preset.name, vol.name
        );
        println!("| configuration | renderer | time/frame | RMSE | max abs | PSNR (dB) | ΔE | Pareto |");
        println!("|---|---|---|---|---|---|---|---|");
        for r in &rows {
            println!(
                "| {} | {} | {:.4} s | {:.2e} | {:.2e} | {:.1} | {:.3} | {} |",
                r.label,
                r.renderer,
                r.seconds,
                r.rmse,
                r.max_abs,
                r.psnr,
                r.delta_e,
                if r.pareto { "★" } else { "" }
            );
        }
        for (k, o) in &orders {
            println!("measured order of the {k}: {o:.2}");
        }
        for level in QualityLevel::ALL {
            let (Some(target), Some(r)) = (
                level.target_psnr(),
                rows.iter()
                    .find(|r| r.label.starts_with(&format!("level {} ", level.name()))),
            ) else {
                continue;
            };
            println!(
                "quality level {}: {:.1} dB against a target of {target:.0} dB ({})",
                level.name(),
                r.psnr,
                if r.psnr >= target { "met" } else { "missed" }
            );
        }
    }
    if let Some(path) = &a.plot {
        plot(&rows, path)?;
    }
    Ok(())
}

fn stress(a: &TradeArgs, n: usize, gpu: &crate::gpu::GpuOptions) -> anyhow::Result<()> {
    let t = std::time::Instant::now();
    let ctx = if a.gpu {
        Some(crate::gpu::GpuContext::new(gpu)?)
    } else {
        None
    };
    let mut rm = crate::gpu::RayMarcher::new();
    let report = crate::cli::stress::run(a.seed, n, 6, ctx.as_ref().map(|c| (c, &mut rm)));
    if a.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        for f in &report.failures {
            println!("FAILED {f}");
        }
        println!(
            "{} cases (seeds {}..{}) in {:.1} s: {} rendered on the CPU{}, {} refused by validation naming the field, {} failed",
            report.cases,
            a.seed,
            a.seed + n as u64,
            t.elapsed().as_secs_f64(),
            report.rendered,
            if a.gpu { format!(" ({} also on the GPU)", report.gpu_rendered) } else { String::new() },
            report.refused,
            report.failures.len()
        );
    }
    if !report.failures.is_empty() {
        std::process::exit(1);
    }
    Ok(())
}

/// A log–log scatter of RMSE (up) against time (right): Pareto points red, others grey, the front
/// joined; grid lines every decade.
pub fn plot(rows: &[Row], path: &std::path::Path) -> anyhow::Result<()> {
    let (w, h, m) = (640usize, 480usize, 40.0f64);
    let pts: Vec<(f64, f64, bool)> = rows
        .iter()
        .filter(|r| r.seconds > 0.0 && r.rmse > 0.0)
        .map(|r| (r.seconds.log10(), r.rmse.log10(), r.pareto))
        .collect();
    anyhow::ensure!(!pts.is_empty(), "nothing to plot");
    let (x0, x1) = (
        pts.iter().map(|p| p.0).fold(f64::INFINITY, f64::min).floor(),
        pts.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max).ceil(),
    );
    let (y0, y1) = (
        pts.iter().map(|p| p.1).fold(f64::INFINITY, f64::min).floor(),
        pts.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max).ceil(),
    );
    let sx = |x: f64| m + (x - x0) / (x1 - x0).max(1e-9) * (w as f64 - 2.0 * m);
    let sy = |y: f64| h as f64 - m - (y - y0) / (y1 - y0).max(1e-9) * (h as f64 - 2.0 * m);
    let mut img = Image {
        width: w,
        height: h,
        pixels: vec![[1.0, 1.0, 1.0, 1.0]; w * h],
    };
    let mut put = |x: f64, y: f64, c: [f64; 3]| {
        let (xi, yi) = (x.round() as isize, y.round() as isize);
        if xi >= 0 && yi >= 0 && (xi as usize) < w && (yi as usize) < h {
            img.pixels[xi as usize + w * yi as usize] = [c[0], c[1], c[2], 1.0];
        }
    };
    for d in (x0 as i64)..=(x1 as i64) {
        for y in (m as usize)..(h - m as usize) {
            put(sx(d as f64), y as f64, [0.85; 3]);
        }
    }
    for d in (y0 as i64)..=(y1 as i64) {
        for x in (m as usize)..(w - m as usize) {
            put(x as f64, sy(d as f64), [0.85; 3]);
        }
    }
    for t in 0..(w - 2 * m as usize) {
        put(m + t as f64, h as f64 - m, [0.0; 3]);
    }
    for t in 0..(h - 2 * m as usize) {
        put(m, m + t as f64, [0.0; 3]);
    }
    // Decade labels and axis titles in a 3×5 pixel font, drawn at twice its size.
    let mut text = |x: f64, y: f64, s: &str| {
        for (i, ch) in s.chars().enumerate() {
            let rows = glyph(ch);
            for (r, bits) in rows.iter().enumerate() {
                for c in 0..3 {
                    if bits >> (2 - c) & 1 == 1 {
                        for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                            put(x + (i * 8 + c * 2) as f64 + dx, y + (r * 2) as f64 + dy, [0.1; 3]);
                        }
                    }
                }
            }
        }
    };
    for d in (x0 as i64)..=(x1 as i64) {
        let label = format!("1e{d}");
        text(sx(d as f64) - 4.0 * label.len() as f64, h as f64 - m + 6.0, &label);
    }
    for d in (y0 as i64)..=(y1 as i64) {
        let label = format!("1e{d}");
        text(2.0, sy(d as f64) - 5.0, &label);
    }
    text(w as f64 / 2.0 - 100.0, h as f64 - 14.0, "time per frame (s)");
    text(m + 6.0, 6.0, "rmse (linear rgb)");
    let mut front: Vec<&(f64, f64, bool)> = pts.iter().filter(|p| p.2).collect();
    front.sort_by(|a, b| a.0.total_cmp(&b.0));
    for win in front.windows(2) {
        for k in 0..=200 {
            let t = k as f64 / 200.0;
            put(
                sx(win[0].0 + (win[1].0 - win[0].0) * t),
                sy(win[0].1 + (win[1].1 - win[0].1) * t),
                [0.9, 0.5, 0.5],
            );
        }
    }
    for p in &pts {
        let c = if p.2 { [0.85, 0.1, 0.1] } else { [0.4, 0.4, 0.4] };
        for dy in -3..=3 {
            for dx in -3..=3 {
                if dx * dx + dy * dy <= 9 {
                    put(sx(p.0) + dx as f64, sy(p.1) + dy as f64, c);
                }
            }
        }
    }
    img.save_png(
        path,
        &[(
            "volstudio-plot",
            "log10 RMSE (up) against log10 seconds per frame (right); red: Pareto front; grid: decades",
        )],
    )?;
    Ok(())
}

/// A 3×5 glyph (rows top to bottom, bit 2 = left column) for the plot's few characters.
fn glyph(c: char) -> [u8; 5] {
    match c {
        '0' => [7, 5, 5, 5, 7],
        '1' => [2, 6, 2, 2, 7],
        '2' => [7, 1, 7, 4, 7],
        '3' => [7, 1, 7, 1, 7],
        '4' => [5, 5, 7, 1, 1],
        '5' => [7, 4, 7, 1, 7],
        '6' => [7, 4, 7, 5, 7],
        '7' => [7, 1, 1, 1, 1],
        '8' => [7, 5, 7, 5, 7],
        '9' => [7, 5, 7, 1, 7],
        '-' => [0, 0, 7, 0, 0],
        '.' => [0, 0, 0, 0, 2],
        '(' => [1, 2, 2, 2, 1],
        ')' => [4, 2, 2, 2, 4],
        'a' => [0, 7, 1, 7, 7],
        'b' => [4, 4, 7, 5, 7],
        'e' => [7, 5, 7, 4, 7],
        'f' => [3, 4, 7, 4, 4],
        'g' => [7, 5, 7, 1, 7],
        'i' => [2, 0, 2, 2, 2],
        'l' => [6, 2, 2, 2, 7],
        'm' => [0, 7, 7, 5, 5],
        'n' => [0, 6, 5, 5, 5],
        'p' => [7, 5, 7, 4, 4],
        'r' => [0, 7, 4, 4, 4],
        's' => [7, 4, 7, 1, 7],
        't' => [2, 7, 2, 2, 3],
        _ => [0; 5],
    }
}
