//! `volstudio tf suggest VOLUME [--from derivatives|spectrum] [--colormap NAME] [--preset BASE]
//! [--out P.json] [--json]`: a suggested boundary-emphasising transfer function.

use super::VolumeArgs;
use crate::design::{fit, suggest};
use crate::transfer::{colormap, Colormap};
use clap::{Args, Subcommand, ValueEnum};
use std::io::Write;

#[derive(Debug, Args)]
pub struct TfArgs {
    #[command(subcommand)]
    pub command: TfCommand,
}

#[derive(Debug, Subcommand)]
pub enum TfCommand {
    /// Suggest a transfer function that shows the volume's boundaries: one opacity tent per
    /// boundary, after Kindlmann & Durkin 1998 (default) or from the contour spectrum.
    Suggest(SuggestArgs),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum From {
    /// Kindlmann & Durkin: the position function p(v) = −σ² h(v) / g(v) from the mean first and
    /// second derivative along the gradient per value.
    Derivatives,
    /// The peaks of the mean gradient on the isosurface, G(w) / A(w).
    Spectrum,
}

/// A built-in colour map by its name, compared without case, spaces or punctuation
/// (`cool-to-warm` for ParaView's "Cool to Warm").
fn parse_colormap(s: &str) -> Result<&'static Colormap, String> {
    colormap::by_name(s).ok_or_else(|| {
        format!(
            "unknown colormap {s:?}: `volstudio preset --colormaps` lists the {} built in",
            colormap::all().len()
        )
    })
}

#[derive(Debug, Args)]
pub struct SuggestArgs {
    #[command(flatten)]
    pub volume: VolumeArgs,
    /// What the boundaries are found from.
    #[arg(long, value_enum, default_value = "derivatives")]
    pub from: From,
    /// The colour map the boundaries take their colours from, by name: grey, viridis, inferno,
    /// magma, plasma, cividis, turbo or any of ParaView's (`cool-to-warm`).
    #[arg(long, default_value = "viridis", value_parser = parse_colormap)]
    pub colormap: &'static Colormap,
    /// The preset whose other settings (camera, optics, shading) the written preset keeps; the
    /// built-in default if omitted.
    #[arg(long)]
    pub preset: Option<std::path::PathBuf>,
    /// Write the preset with the suggested function here (atomically).
    #[arg(long)]
    pub out: Option<std::path::PathBuf>,
    /// Print the suggestion (method, σ, boundaries, the 1D function) as JSON.
    #[arg(long)]
    pub json: bool,
    /// Timestep of a 4D volume.
    #[arg(long, default_value_t = 0)]
    pub timestep: usize,
}

pub fn run(a: &TfArgs) -> anyhow::Result<()> {
    match &a.command {
        TfCommand::Suggest(s) => run_suggest(s),
    }
}

fn run_suggest(a: &SuggestArgs) -> anyhow::Result<()> {
    let mut preset = super::render::preset_with_overrides(a.preset.as_deref(), &[])?;
    let spec = a.volume.spec(None);
    let vol = a.volume.load(None)?.reoriented_to_ras();
    super::check_timestep(&vol, a.timestep)?;
    let s = match a.from {
        From::Derivatives => suggest::kindlmann_durkin(&vol, a.timestep),
        From::Spectrum => {
            let p = crate::spectrum::SpectrumParams {
                components: false,
                ..Default::default()
            };
            suggest::from_spectrum(&crate::spectrum::compute(&vol, a.timestep, &p, &Default::default())?)
        }
    };
    if !s.apply(&mut preset.params, a.colormap, &vol) {
        anyhow::bail!(
            "{spec}: no boundary found to suggest a transfer function from (a constant or nearly constant volume?)"
        );
    }
    preset.name = format!("suggested ({})", s.method);
    preset.description = format!(
        "boundaries of {spec} suggested by `volstudio tf suggest --from {:?}`",
        a.from
    )
    .to_lowercase();
    preset.volume = Some(spec.clone());
    // Written, not printed: a closed pipe (`… | head`) is an error `main` takes as the reader's
    // choice, where `println!` would panic.
    let mut o = std::io::stdout().lock();
    if a.json {
        let out = serde_json::json!({
            "volume": spec,
            "method": s.method,
            "sigma": s.sigma,
            "boundaries": s.boundaries,
            "one_d": preset.params.transfer.one_d,
        });
        writeln!(o, "{}", serde_json::to_string_pretty(&out)?)?;
    } else {
        match s.sigma {
            Some(sg) => writeln!(
                o,
                "{spec}: {} boundaries ({}, σ = {} {})",
                s.boundaries.len(),
                s.method,
                fit::show(sg),
                vol.spacing_unit.as_deref().unwrap_or("(the spacing's length unit)")
            )?,
            None => writeln!(o, "{spec}: {} boundaries ({})", s.boundaries.len(), s.method)?,
        }
        for b in &s.boundaries {
            writeln!(
                o,
                "  at {:>10}  tent {}…{}  strength {}",
                fit::show(b.value),
                fit::show(b.lo),
                fit::show(b.hi),
                fit::show(b.strength)
            )?;
        }
    }
    if let Some(out) = &a.out {
        preset
            .validate()
            .map_err(|e| anyhow::anyhow!("the suggested preset: {e}"))?;
        preset.save(out)?;
        if !a.json {
            writeln!(o, "wrote {}", out.display())?;
        }
    }
    Ok(())
}
