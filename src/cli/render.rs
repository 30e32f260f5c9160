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

/// `--crop` and `--clip`: the preset's `clip` fields, as `--set` would set them.
#[derive(Debug, Args, Default)]
pub struct ClipArgs {
    /// Keep the box X0,X1,Y0,Y1,Z0,Z1 of the volume, in its normalised [0, 1] coordinates (0 at
    /// the first voxel, 1 at the last); `--set clip.crop=[[X0,X1],[Y0,Y1],[Z0,Z1]]`.
    #[arg(long, value_name = "X0,X1,Y0,Y1,Z0,Z1")]
    pub crop: Option<String>,
    /// Keep the side NX,NY,NZ points to of the plane n·x = D (world units: the box's longest side
    /// spans [−1, 1]); repeatable, at most 6; replaces the preset's planes.
    #[arg(long, value_name = "NX,NY,NZ,D", allow_hyphen_values = true)]
    pub clip: Vec<String>,
}

/// The finite numbers of a comma-separated argument, as many as one of `counts`, or an error
/// naming the argument.
pub fn numbers(arg: &str, text: &str, counts: &[usize]) -> anyhow::Result<Vec<f64>> {
    let expected = counts.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(" or ");
    let v: Vec<f64> = text
        .split(',')
        .map(|x| x.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
        .collect::<Option<_>>()
        .ok_or_else(|| anyhow::anyhow!("{arg} {text}: expected {expected} numbers separated by commas"))?;
    anyhow::ensure!(
        counts.contains(&v.len()),
        "{arg} {text}: expected {expected} numbers, found {}",
        v.len()
    );
    Ok(v)
}

impl ClipArgs {
    /// The `--set` overrides these stand for, or an error naming the argument.
    pub fn overrides(&self) -> anyhow::Result<Vec<String>> {
        let mut out = Vec::new();
        if let Some(c) = &self.crop {
            let v = numbers("--crop", c, &[6])?;
            for (k, axis) in ["x", "y", "z"].iter().enumerate() {
                let (lo, hi) = (v[2 * k], v[2 * k + 1]);
                anyhow::ensure!(
                    (0.0..=1.0).contains(&lo) && (0.0..=1.0).contains(&hi),
                    "--crop {c}: the {axis} range [{lo}, {hi}] must lie in [0, 1] (the volume's normalised coordinates)"
                );
                anyhow::ensure!(
                    lo <= hi,
                    "--crop {c}: the {axis} range [{lo}, {hi}] has its lower end last"
                );
            }
            out.push(format!(
                "clip.crop=[[{},{}],[{},{}],[{},{}]]",
                v[0], v[1], v[2], v[3], v[4], v[5]
            ));
        }
        if !self.clip.is_empty() {
            anyhow::ensure!(
                self.clip.len() <= crate::render::params::MAX_CLIP_PLANES,
                "--clip: at most {} planes, found {}",
                crate::render::params::MAX_CLIP_PLANES,
                self.clip.len()
            );
            let mut planes = Vec::new();
            for c in &self.clip {
                let v = numbers("--clip", c, &[4])?;
                anyhow::ensure!(
                    v[..3].iter().map(|x| x * x).sum::<f64>() > 1e-24,
                    "--clip {c}: the normal must not be zero (it says which side is kept)"
                );
                planes.push(format!(
                    "{{\"normal\":[{},{},{}],\"offset\":{}}}",
                    v[0], v[1], v[2], v[3]
                ));
            }
            out.push(format!("clip.planes=[{}]", planes.join(",")));
        }
        Ok(out)
    }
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
    #[command(flatten)]
    pub clip: ClipArgs,
    /// Timestep of a 4D volume.
    #[arg(long, default_value_t = 0)]
    pub timestep: usize,
    /// Map the transfer functions from the range they were designed on onto the volume's whole
    /// value range (`data`) or its 1st to 99th percentile (`percentile`) before rendering.
    #[arg(long, value_enum, value_name = "data|percentile")]
    pub fit_tf: Option<FitTf>,
    /// Render on the ranks of `mpirun -np N` (a build with `--features mpi`): each reads and
    /// renders a brick of the volume with the CPU reference; rank 0 writes the image.
    #[arg(long)]
    pub distributed: bool,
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
    if a.distributed {
        return super::distributed::render(a);
    }
    let mut preset = preset_with_overrides(a.preset.as_deref(), &[a.set.clone(), a.clip.overrides()?].concat())?;
    // Refuse what a GPU renderer asked for by name cannot do, before loading the volume.
    match a.renderer {
        Some(Renderer::Gpu) => drop(crate::gpu::features::Features::of(&preset.params)?),
        Some(Renderer::Slices) => drop(crate::gpu::features::slices_features(&preset.params)?),
        Some(Renderer::Cpu) | None => {}
    }
    let vol = std::sync::Arc::new(a.volume.load(Some(&preset))?.reoriented_to_ras());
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
    // The CPU reference within its memory budget (in bricks where the whole scene is over it).
    let cpu = || crate::distributed::serial::render(&vol, a.timestep, &preset.params, w, h).map_err(anyhow::Error::msg);
    let (img, used) = match a.renderer {
        Some(Renderer::Gpu) => (
            noted(crate::gpu::render(gpu, &vol, a.timestep, &preset.params, w, h)?),
            Renderer::Gpu,
        ),
        Some(Renderer::Slices) => (
            noted(crate::gpu::slicer::render(gpu, &vol, a.timestep, &preset.params, w, h)?),
            Renderer::Slices,
        ),
        Some(Renderer::Cpu) => (noted(cpu()?), Renderer::Cpu),
        None => match crate::gpu::render(gpu, &vol, a.timestep, &preset.params, w, h) {
            Ok(r) => (noted(r), Renderer::Gpu),
            Err(e) => {
                eprintln!("note: rendering with the CPU reference: {e}");
                (noted(cpu()?), Renderer::Cpu)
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
