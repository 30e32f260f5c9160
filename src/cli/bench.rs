//! `volstudio bench VOLUME --preset P [--size WxH] [--frames N] [--renderer gpu|cpu] [--json]`:
//! time per frame with the camera turning as in a turntable, first-frame time (upload and pipeline
//! creation included), samples per second; `--explain` lists what the preset computes and why.

use super::render::{parse_size, preset_with_overrides, Renderer};
use super::VolumeArgs;
use crate::render::params::RenderParams;
use crate::render::scene::Scene;
use clap::Args;

#[derive(Debug, Args)]
pub struct BenchArgs {
    #[command(flatten)]
    pub volume: VolumeArgs,
    #[arg(long)]
    pub preset: Option<std::path::PathBuf>,
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    pub size: (usize, usize),
    /// Frames timed after the first; the camera turns 360°/frames… by `--turn` degrees a frame.
    #[arg(long, default_value_t = 10)]
    pub frames: usize,
    /// Azimuth step per frame (degrees).
    #[arg(long, default_value_t = 36.0)]
    pub turn: f64,
    #[arg(long, value_enum, default_value_t = Renderer::Gpu)]
    pub renderer: Renderer,
    #[arg(long = "set", value_name = "PATH=JSON")]
    pub set: Vec<String>,
    #[command(flatten)]
    pub clip: super::render::ClipArgs,
    /// Fit the transfer functions to the volume's range first: `data` or `percentile` (1–99 %).
    #[arg(long, value_enum, value_name = "data|percentile")]
    pub fit_tf: Option<super::render::FitTf>,
    #[arg(long)]
    pub json: bool,
    /// List what this preset computes (derived data, shader features) and why, then exit.
    #[arg(long)]
    pub explain: bool,
    /// For each switchable shader feature: the frame time with it off against a renderer built
    /// from a shader source without its code at all (goal ≤ 2 %), and with it on; side by side,
    /// interleaved, medians over --frames.
    #[arg(long)]
    pub feature_cost: bool,
    /// Ray-march without empty-space skipping (to see what it saves).
    #[arg(long)]
    pub no_skip: bool,
    /// Also render the first frame's view with the converged CPU reference at the same size and
    /// report the PSNR of the timed renderer's image against it (speed and accuracy side by side).
    #[arg(long)]
    pub accuracy: bool,
    /// Write the first frame (the preset's own view) here as raw little-endian f32 RGBA, top row
    /// first, width × height × 4 values: the image whose accuracy a benchmark measures, with no
    /// 8-bit rounding (benches/vtk_compare.py reads it).
    #[arg(long, value_name = "FILE.f32")]
    pub image: Option<std::path::PathBuf>,
    /// Time distributed frames on the ranks of `mpirun -np N` (a build with `--features mpi`):
    /// frames a second, the slowest rank's render time, compositing and gathering times, and the
    /// bytes each rank sends.
    #[arg(long)]
    pub distributed: bool,
}

fn feature_cost(
    a: &BenchArgs,
    vol: &crate::volume::Volume,
    base: &RenderParams,
    gpu: &crate::gpu::GpuOptions,
) -> anyhow::Result<()> {
    let (w, h) = a.size;
    let ctx = crate::gpu::GpuContext::new(gpu)?;
    println!(
        "feature cost on {} ({:?}), {} at {w}×{h}, medians of {} frames each, in rotating order",
        ctx.adapter_info.name,
        ctx.adapter_info.device_type,
        vol.name,
        3 * a.frames.max(1)
    );
    println!("| feature | off | built without it | off / without | on | on / off | identical shader |");
    println!("|---|---|---|---|---|---|---|");
    for (name, label, set) in crate::gpu::features::switchable() {
        let (mut off, mut on) = (base.clone(), base.clone());
        set(&mut off, false);
        set(&mut on, true);
        let (Ok(f_off), Ok(_)) = (
            crate::gpu::features::Features::of(&off),
            crate::gpu::features::Features::of(&on),
        ) else {
            println!("| {label} | (the preset does not run on the GPU) | | | | | |");
            continue;
        };
        let identical =
            crate::gpu::compose::raymarch_source(&f_off) == crate::gpu::compose::raymarch_source_without(&f_off, name);
        // One renderer per configuration, so that each keeps its own uploaded volume.
        let (mut rm, mut rm_on, mut without) = (
            crate::gpu::RayMarcher::new(),
            crate::gpu::RayMarcher::new(),
            crate::gpu::RayMarcher::without_feature(name),
        );
        let (s_off, s_on) = (Scene::new(vol, 0, &off, w, h), Scene::new(vol, 0, &on, w, h));
        // Warm: uploads and pipelines.
        rm.render(&ctx, &s_off, &off, w, h)?;
        without.render(&ctx, &s_off, &off, w, h)?;
        rm_on.render(&ctx, &s_on, &on, w, h)?;
        // The three renders in a rotating order, so that none always follows the same one.
        let mut times: [Vec<f64>; 3] = Default::default();
        for i in 0..3 * a.frames.max(1) {
            for j in 0..3 {
                let which = (i + j) % 3;
                let t = std::time::Instant::now();
                match which {
                    0 => rm.render(&ctx, &s_off, &off, w, h)?,
                    1 => without.render(&ctx, &s_off, &off, w, h)?,
                    _ => rm_on.render(&ctx, &s_on, &on, w, h)?,
                };
                times[which].push(t.elapsed().as_secs_f64());
            }
        }
        let [mut t_off, mut t_without, mut t_on] = times;
        let (m_off, m_without, m_on) = (median(&mut t_off), median(&mut t_without), median(&mut t_on));
        println!(
            "| {label} | {m_off:.4} s | {m_without:.4} s | {:.3} | {m_on:.4} s | {:.2} | {} |",
            m_off / m_without,
            m_on / m_off,
            if identical { "yes" } else { "NO" }
        );
    }
    Ok(())
}

/// The middle of `v` once sorted (the upper of the two middles of an even count; NaN if empty).
pub(super) fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        f64::NAN
    } else {
        v[v.len() / 2]
    }
}

/// What a frame computes and why.
pub fn explain(p: &RenderParams) -> Vec<String> {
    let mut out = Vec::new();
    let il = &p.illustration;
    if p.needs_gradients() {
        let mut why = Vec::new();
        if p.shading.model != crate::render::params::ShadingModel::None {
            why.push("shading");
        }
        for (on, n) in [
            (il.boundary, "boundary enhancement"),
            (il.silhouette, "silhouettes"),
            (il.oriented_fading, "oriented fading"),
            (il.boundary_color, "boundary colour"),
            (il.halos, "halos"),
            (il.tone, "tone shading"),
        ] {
            if on {
                why.push(n);
            }
        }
        if p.transfer.kind == crate::render::params::TransferKind::TwoD {
            why.push("the 2D transfer function");
        }
        if p.transfer.one_d.gradient_opacity.is_some() {
            why.push("gradient opacity");
        }
        if p.optics.model == crate::render::params::OpticalModel::Isosurface {
            why.push("isosurface normals");
        }
        out.push(format!(
            "gradients ({:?}): needed by {}",
            p.quality.gradient,
            why.join(", ")
        ));
    } else {
        out.push("gradients: not computed (no enabled term needs them)".into());
    }
    out.push(if il.halos {
        "halo field: computed per view (halos on)".into()
    } else {
        "halo field: not computed (halos off)".into()
    });
    out.push(
        if p.optics.classification == crate::render::params::Classification::PreIntegrated {
            "pre-integration: segments integrated between transfer-function knots".into()
        } else {
            "pre-integration: off".into()
        },
    );
    match crate::gpu::features::Features::of(p) {
        Ok(f) => out.push(format!("GPU shader variant: {}", f.names().join(" "))),
        Err(e) => out.push(format!("GPU: {e}")),
    }
    out
}

pub fn run(a: &BenchArgs, gpu: &crate::gpu::GpuOptions) -> anyhow::Result<()> {
    if a.distributed {
        return super::distributed::bench(a);
    }
    let mut preset = preset_with_overrides(a.preset.as_deref(), &[a.set.clone(), a.clip.overrides()?].concat())?;
    if a.explain {
        for l in explain(&preset.params) {
            println!("{l}");
        }
        return Ok(());
    }
    if a.feature_cost {
        let vol = a.volume.load(Some(&preset))?.reoriented_to_ras();
        super::render::fit_preset(&mut preset, &vol, a.fit_tf);
        return feature_cost(a, &vol, &preset.params, gpu);
    }
    let vol = a.volume.load(Some(&preset))?.reoriented_to_ras();
    super::render::fit_preset(&mut preset, &vol, a.fit_tf);
    let (w, h) = a.size;
    let mut p = preset.params.clone();
    let mut times = Vec::new();
    let mut gpu_times = Vec::new();
    let t_first;
    let mut device;
    // Where the ray marcher's occupancy bits go (`gpu::skip_uniform`).
    let mut occupancy_buffer = "storage";
    let first_image;
    match a.renderer {
        Renderer::Gpu | Renderer::Slices => {
            let slices = a.renderer == Renderer::Slices;
            if slices {
                crate::gpu::features::slices_features(&p)?;
            } else {
                crate::gpu::features::Features::of(&p)?;
            }
            let t0 = std::time::Instant::now();
            let ctx = crate::gpu::GpuContext::new(gpu)?;
            let filter = if ctx.exact_filtering {
                "texture units' trilinear filter (exact on this device)"
            } else {
                "trilinear in the shader (8 loads)"
            };
            let name = format!(
                "{} ({:?}){}",
                ctx.adapter_info.name,
                ctx.adapter_info.device_type,
                if slices { ", texture slicing" } else { "" }
            );
            let (mut rm, mut sl) = (crate::gpu::RayMarcher::new(), crate::gpu::slicer::Slicer::new());
            rm.skip_empty = !a.no_skip;
            let params = p.clone();
            let mut scene = Scene::new(&vol, 0, &params, w, h);
            let format = crate::gpu::values_format(&ctx, &scene, false);
            let packed = !slices
                && crate::gpu::features::Features::of(&p)
                    .is_ok_and(|f| crate::gpu::packed_applies(&ctx, &scene, &f, false));
            let (lo, hi) = scene.value_range();
            let table = crate::transfer::lut::ClassTable::of(&p, lo, hi);
            let layout = if table.two_d {
                format!("{} × {} bilinear", table.nv, table.ng)
            } else {
                format!(
                    "{} {} cells{}",
                    if table.even { "even" } else { "knotted" },
                    table.nv,
                    if table.separable {
                        format!(" + {}", table.ng)
                    } else {
                        String::new()
                    }
                )
            };
            let lut = format!(
                "classification table of {} entries ({layout}) in a {} buffer",
                table.entries.len(),
                if !slices && crate::gpu::lut_uniform(&ctx, &table) {
                    "uniform"
                } else {
                    "storage"
                }
            );
            device = if packed {
                let bits = crate::gpu::packed_values_bits(&scene, ctx.uploads_f32(false));
                format!("{name}; values from the packed buffer ({}, {} loads a sample); gradients and halos: {filter}; {lut}", if bits == 32 { "f32".to_string() } else { format!("{bits}-bit codes") }, match bits { 8 => 2, 16 => 4, _ => 8 })
            } else {
                format!("{name}; reconstruction: {filter}; values texture {format:?}; {lut}")
            };
            let bricks: usize = crate::volume::bricks::BrickGrid::bricks_per_axis(scene.dims(), crate::gpu::BRICK)
                .iter()
                .product();
            if crate::gpu::skip_uniform(&ctx, bricks) {
                occupancy_buffer = "uniform";
            }
            let mut draw = |scene: &Scene| {
                if slices {
                    sl.render(&ctx, scene, &params, w, h).map(|i| (i, None))
                } else {
                    rm.render(&ctx, scene, &params, w, h).map(|i| (i, rm.last_gpu_seconds))
                }
            };
            first_image = Some(draw(&scene)?.0);
            t_first = t0.elapsed().as_secs_f64();
            for _ in 0..a.frames {
                p.camera.azimuth_deg += a.turn;
                let t = std::time::Instant::now();
                scene.set_camera(&p.camera, w, h);
                let gpu = draw(&scene)?.1;
                times.push(t.elapsed().as_secs_f64());
                gpu_times.extend(gpu);
            }
            if let Some(b) = &rm.last_bricks {
                // Through the brick pool: its textures, never the packed buffer.
                device = format!(
                    "{name}; reconstruction: {filter}; values texture {format:?}; {}; {lut}",
                    b.line()
                );
            }
        }
        Renderer::Cpu => {
            device = format!("CPU reference, {} threads", rayon::current_num_threads());
            let t0 = std::time::Instant::now();
            first_image = Some(crate::render::cpu::render(&vol, 0, &p, w, h));
            t_first = t0.elapsed().as_secs_f64();
            for _ in 0..a.frames {
                p.camera.azimuth_deg += a.turn;
                let t = std::time::Instant::now();
                crate::render::cpu::render(&vol, 0, &p, w, h);
                times.push(t.elapsed().as_secs_f64());
            }
        }
    }
    if let (Some(path), Some(img)) = (&a.image, &first_image) {
        let bytes: Vec<u8> = img
            .pixels
            .iter()
            .flat_map(|q| q.iter().flat_map(|&c| (c as f32).to_le_bytes()))
            .collect();
        crate::atomic_write::write_atomic(path, |w| w.write_all(&bytes))
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    }
    let med = median(&mut times);
    // GPU time from timestamp queries where the device has them (the ray marcher).
    let gpu_med = (!gpu_times.is_empty()).then(|| median(&mut gpu_times));
    // Samples per frame: rays × (diagonal / step), an upper bound for rays through the box.
    let scene = Scene::new(&vol, 0, &preset.params, w, h);
    let diag = 2.0 * (scene.half_extents().to_array().iter().map(|x| x * x).sum::<f64>()).sqrt();
    let samples = (w * h) as f64 * diag / scene.step();
    // The first frame (the preset's own view) against the converged reference of that view.
    let accuracy = match (a.accuracy, &first_image) {
        (true, Some(img)) => Some(crate::render::image::compare(
            img,
            &crate::render::cpu::render(&vol, 0, &preset.params.converged(), w, h),
        )),
        _ => None,
    };
    if a.json {
        println!(
            "{}",
            serde_json::json!({"device": device, "renderer": format!("{:?}", a.renderer).to_lowercase(), "width": w, "height": h, "frames": a.frames, "first_frame_s": t_first, "median_frame_s": med, "median_gpu_s": gpu_med, "fps": 1.0 / med, "samples_per_s_upper_bound": samples / med, "psnr_db": accuracy.as_ref().map(|e| e.psnr), "rmse": accuracy.as_ref().map(|e| e.rmse)})
        );
    } else {
        println!("device         {device}");
        println!("scene          {} with {} at {w}×{h}", vol.name, preset.name);
        println!("first frame    {t_first:.3} s (device, upload, pipeline, halo/gradient preparation)");
        println!(
            "frame (median) {med:.4} s over {} frames turning {}° each ({:.1} fps)",
            a.frames,
            a.turn,
            1.0 / med
        );
        println!("samples/s      ≤ {:.3e}", samples / med);
        if a.renderer == Renderer::Gpu {
            let (lo, hi) = scene.value_range();
            let table = crate::transfer::lut::ClassTable::of(&preset.params, lo, hi);
            let empty = crate::gpu::empty_fraction(&crate::gpu::occupancy(
                &crate::gpu::skip_bricks(&scene),
                &table.value_opacity(),
                lo,
                hi,
            ));
            let applies =
                crate::gpu::features::Features::of(&preset.params).is_ok_and(|f| crate::gpu::skip_applies(&f));
            let what = if a.no_skip {
                "not skipped (--no-skip)"
            } else if !applies {
                "not skipped (only the emission–absorption family without halos skips)"
            } else if empty < crate::gpu::SKIP_WORTHWHILE {
                "not skipped (too few)"
            } else if a.renderer == Renderer::Gpu {
                &format!("skipped (one bit a brick in a {occupancy_buffer} buffer)")
            } else {
                "skipped"
            };
            println!(
                "empty space    {:.0} % of the {}³-voxel bricks carry no opacity: {what}",
                100.0 * empty,
                crate::gpu::BRICK
            );
        }
        match gpu_med {
            Some(g) => println!("GPU time       {g:.4} s median per frame from timestamp queries (compute passes only; the frame time above adds upload of uniforms, readback and waiting)"),
            None => println!("note           wall time per frame after a finish, readback included (this device or renderer has no timestamp queries)"),
        }
        if let Some(e) = &accuracy {
            println!("accuracy       PSNR {:.1} dB, RMSE {:.2e}, max {:.2e} against the converged CPU reference of the first frame's view", e.psnr, e.rmse, e.max_abs);
        }
    }
    Ok(())
}
