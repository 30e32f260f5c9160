//! `volstudio render VOLUME --preset P --out F.png [--size WxH] [--renderer gpu|slices|cpu]
//! [--set PATH=JSON]...` (`volstudio preset` is in `preset.rs`).

use super::VolumeArgs;
use crate::preset::Preset;
use crate::render::image::{PNG_PRESET_KEY, PNG_VOLUME_KEY};
use anyhow::Context;
use clap::{Args, ValueEnum};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Renderer {
    /// The f64 CPU reference renderer.
    Cpu,
    /// The wgpu ray marcher.
    Gpu,
    /// The texture-slicing renderer.
    Slices,
}

#[derive(Debug, Args)]
pub struct RenderArgs {
    #[command(flatten)]
    pub volume: VolumeArgs,
    /// Preset JSON file (the built-in default if omitted).
    #[arg(long)]
    pub preset: Option<std::path::PathBuf>,
    /// Output PNG (the preset and volume name are embedded as text chunks).
    #[arg(long, short)]
    pub out: std::path::PathBuf,
    /// Image size.
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    pub size: (usize, usize),
    /// Renderer. Without it: the GPU ray marcher, or the CPU reference (with a note saying why)
    /// where there is no GPU adapter or the GPU lacks a feature of the preset.
    #[arg(long, value_enum)]
    pub renderer: Option<Renderer>,
    /// Override a preset field by dotted path, e.g. `--set optics.model='"absorption-only"'`.
    #[arg(long = "set", value_name = "PATH=JSON")]
    pub set: Vec<String>,
    /// Timestep of a 4D volume.
    #[arg(long, default_value_t = 0)]
    pub timestep: usize,
    /// Map the transfer functions from the range they were designed on onto the volume's whole
    /// value range (`data`) or its 1st to 99th percentile (`percentile`) before rendering.
    #[arg(long, value_enum, value_name = "data|percentile")]
    pub fit_tf: Option<FitTf>,
}

/// `--fit-tf`: which range the transfer functions are fitted to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum FitTf {
    /// The volume's least to greatest value.
    Data,
    /// Its 1st to 99th percentile.
    Percentile,
}

/// Applies `--fit-tf` to a preset for a volume, saying on stderr what moved.
pub fn fit_preset(preset: &mut Preset, vol: &crate::volume::Volume, fit: Option<FitTf>) {
    use crate::design::fit;
    let Some(f) = fit else { return };
    let target = match f {
        FitTf::Data => fit::FitTarget::Data,
        FitTf::Percentile => fit::FitTarget::Percentile,
    };
    match fit::fit_volume(&mut preset.params, vol, target) {
        Some(m) => eprintln!(
            "note: transfer function fitted from {} to {}",
            fit::show_range(m.from),
            fit::show_range(m.to)
        ),
        None => eprintln!(
            "note: --fit-tf: the transfer function has no range to fit, or the volume is constant; left as it is"
        ),
    }
}

pub fn parse_size(s: &str) -> Result<(usize, usize), String> {
    let (w, h) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("expected WxH, found {s:?}"))?;
    let (w, h): (usize, usize) = (
        w.trim().parse().map_err(|_| format!("bad width in {s:?}"))?,
        h.trim().parse().map_err(|_| format!("bad height in {s:?}"))?,
    );
    if !(1..=16384).contains(&w) || !(1..=16384).contains(&h) {
        return Err(format!("width and height must be 1 to 16384, found {w}x{h}"));
    }
    Ok((w, h))
}

/// Loads a preset (or the default) and applies `--set` overrides; prints warnings to stderr.
pub fn preset_with_overrides(path: Option<&std::path::Path>, sets: &[String]) -> anyhow::Result<Preset> {
    let (mut preset, origin) = match path {
        Some(p) => {
            let l = Preset::load(p)?;
            for w in &l.warnings {
                eprintln!("warning: {}: unknown field `{w}` ignored", p.display());
            }
            (l.preset, p.display().to_string())
        }
        None => (crate::preset::studio_default(), "(default preset)".to_string()),
    };
    for s in sets {
        let (k, v) = s
            .split_once('=')
            .with_context(|| format!("--set {s:?}: expected PATH=JSON"))?;
        preset = preset.set(k.trim(), v.trim(), &origin)?;
    }
    Ok(preset)
}

pub fn run(a: &RenderArgs, gpu: &crate::gpu::GpuOptions) -> anyhow::Result<()> {
    let mut preset = preset_with_overrides(a.preset.as_deref(), &a.set)?;
    // Refuse what a GPU renderer asked for by name cannot do, before loading the volume.
    match a.renderer {
        Some(Renderer::Gpu) => drop(crate::gpu::features::Features::of(&preset.params)?),
        Some(Renderer::Slices) => drop(crate::gpu::features::slices_features(&preset.params)?),
        Some(Renderer::Cpu) | None => {}
    }
    let vol = a.volume.load(Some(&preset))?.reoriented_to_ras();
    fit_preset(&mut preset, &vol, a.fit_tf);
    super::check_timestep(&vol, a.timestep)?;
    let (w, h) = a.size;
    let t0 = std::time::Instant::now();
    let noted = |(img, notice): (crate::render::image::Image, Option<String>)| {
        if let Some(n) = notice {
            eprintln!("note: {n}");
        }
        img
    };
    let (img, used) = match a.renderer {
        Some(Renderer::Gpu) => (
            noted(crate::gpu::render(gpu, &vol, a.timestep, &preset.params, w, h)?),
            Renderer::Gpu,
        ),
        Some(Renderer::Slices) => (
            noted(crate::gpu::slicer::render(gpu, &vol, a.timestep, &preset.params, w, h)?),
            Renderer::Slices,
        ),
        Some(Renderer::Cpu) => (
            crate::render::cpu::render(&vol, a.timestep, &preset.params, w, h),
            Renderer::Cpu,
        ),
        None => match crate::gpu::render(gpu, &vol, a.timestep, &preset.params, w, h) {
            Ok(r) => (noted(r), Renderer::Gpu),
            Err(e) => {
                eprintln!("note: rendering with the CPU reference: {e}");
                (
                    crate::render::cpu::render(&vol, a.timestep, &preset.params, w, h),
                    Renderer::Cpu,
                )
            }
        },
    };
    let secs = t0.elapsed().as_secs_f64();
    img.save_png(
        &a.out,
        &[
            (PNG_PRESET_KEY, &preset.to_json()),
            (PNG_VOLUME_KEY, &a.volume.spec(Some(&preset))),
        ],
    )
    .with_context(|| format!("writing {}", a.out.display()))?;
    eprintln!(
        "rendered {} with {:?} ({}) at {w}x{h} in {secs:.2} s → {}",
        vol.name,
        used,
        preset.name,
        a.out.display()
    );
    Ok(())
}
