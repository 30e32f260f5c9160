//! `volstudio spectrum VOLUME [--isovalues K] [--range LO:HI] [--timestep T | --all-timesteps]
//! [--json|--csv]`.

use super::VolumeArgs;
use crate::spectrum::{compute, compute_timesteps, Control, Spectrum, SpectrumParams};
use clap::Args;
use std::io::Write;

#[derive(Debug, Args)]
pub struct SpectrumArgs {
    #[command(flatten)]
    pub volume: VolumeArgs,
    /// Number of isovalues K, evenly spaced over the range.
    #[arg(long, short = 'k', default_value_t = 256)]
    pub isovalues: usize,
    /// Isovalue range in data units (default: the volume's value range).
    #[arg(long, value_name = "LO:HI", value_parser = parse_range, allow_hyphen_values = true)]
    pub range: Option<(f64, f64)>,
    /// Timestep of a 4D volume.
    #[arg(long, default_value_t = 0, conflicts_with = "all_timesteps")]
    pub timestep: usize,
    /// The spectrum of every timestep, over one grid of isovalues (the range defaults to the
    /// value range over all timesteps): JSON arrays are indexed [timestep][isovalue], CSV rows
    /// start with the timestep.
    #[arg(long)]
    pub all_timesteps: bool,
    /// Skip the isosurface component counts (the contour tree).
    #[arg(long)]
    pub no_components: bool,
    /// Print one JSON object with arrays of length K.
    #[arg(long, conflicts_with = "csv")]
    pub json: bool,
    /// Print CSV, one row per isovalue.
    #[arg(long)]
    pub csv: bool,
}

fn parse_range(s: &str) -> Result<(f64, f64), String> {
    let (a, b) = s
        .split_once(':')
        .ok_or_else(|| format!("expected LO:HI, found {s:?}"))?;
    let lo: f64 = a.trim().parse().map_err(|_| format!("LO of {s:?} is not a number"))?;
    let hi: f64 = b.trim().parse().map_err(|_| format!("HI of {s:?} is not a number"))?;
    if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
        return Err(format!("expected finite LO ≤ HI, found {s:?}"));
    }
    Ok((lo, hi))
}

pub fn run(a: &SpectrumArgs) -> anyhow::Result<()> {
    let v = a.volume.load(None)?;
    if !a.no_components {
        let budget = crate::distributed::serial::budget_bytes();
        if let Some(why) = crate::spectrum::components_over_budget(&v, budget) {
            anyhow::bail!("{why}: pass --no-components for the area, volumes and gradient integral, which stream");
        }
    }
    let p = SpectrumParams {
        isovalues: a.isovalues,
        range: a.range,
        components: !a.no_components,
    };
    if a.all_timesteps {
        return all_timesteps(a, &v, &p);
    }
    let t0 = std::time::Instant::now();
    let s = compute(&v, a.timestep, &p, &Control::default())?;
    let secs = t0.elapsed().as_secs_f64();
    let comps = |i: usize| s.components.as_ref().map(|c| c[i].to_string()).unwrap_or_default();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    if a.json {
        writeln!(out, "{}", serde_json::to_string(&s)?)?;
    } else if a.csv {
        writeln!(
            out,
            "isovalue,area,volume_below,volume_above,gradient_integral,components"
        )?;
        for i in 0..s.isovalues.len() {
            writeln!(
                out,
                "{},{},{},{},{},{}",
                s.isovalues[i],
                s.area[i],
                s.volume_below[i],
                s.volume_above[i],
                s.gradient_integral[i],
                comps(i)
            )?;
        }
    } else {
        writeln!(
            out,
            "contour spectrum of {} (timestep {}), {} isovalues in {secs:.3} s",
            v.name,
            a.timestep,
            s.isovalues.len()
        )?;
        writeln!(
            out,
            "{:>14} {:>14} {:>14} {:>14} {:>14} {:>10}",
            "isovalue", "area", "volume below", "volume above", "gradient int.", "components"
        )?;
        for i in 0..s.isovalues.len() {
            writeln!(
                out,
                "{:>14.6} {:>14.6} {:>14.6} {:>14.6} {:>14.6} {:>10}",
                s.isovalues[i],
                s.area[i],
                s.volume_below[i],
                s.volume_above[i],
                s.gradient_integral[i],
                comps(i)
            )?;
        }
        if s.skipped_cells > 0 {
            writeln!(
                out,
                "note: {} cells with NaN or infinite corners were left out",
                s.skipped_cells
            )?;
        }
    }
    out.flush()?;
    Ok(())
}

/// `--all-timesteps`.
fn all_timesteps(a: &SpectrumArgs, v: &crate::volume::Volume, p: &SpectrumParams) -> anyhow::Result<()> {
    let t0 = std::time::Instant::now();
    let all = compute_timesteps(v, p, &Control::default())?;
    let secs = t0.elapsed().as_secs_f64();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    let per = |f: fn(&Spectrum) -> &Vec<f64>| all.iter().map(|s| f(s).clone()).collect::<Vec<_>>();
    if a.json {
        let components: Option<Vec<Vec<u64>>> = all.iter().map(|s| s.components.clone()).collect();
        let j = serde_json::json!({
            "volume": v.name,
            "timesteps": all.len(),
            "isovalues": all.first().map(|s| s.isovalues.clone()).unwrap_or_default(),
            "area": per(|s| &s.area),
            "volume_below": per(|s| &s.volume_below),
            "volume_above": per(|s| &s.volume_above),
            "gradient_integral": per(|s| &s.gradient_integral),
            "components": components,
            "skipped_cells": all.iter().map(|s| s.skipped_cells).collect::<Vec<_>>(),
        });
        writeln!(out, "{j}")?;
    } else {
        if !a.csv {
            writeln!(
                out,
                "contour spectra of {} over {} timesteps, {} isovalues each, in {secs:.3} s",
                v.name,
                all.len(),
                p.isovalues
            )?;
        }
        writeln!(
            out,
            "timestep,isovalue,area,volume_below,volume_above,gradient_integral,components"
        )?;
        for (t, s) in all.iter().enumerate() {
            for i in 0..s.isovalues.len() {
                let c = s.components.as_ref().map(|c| c[i].to_string()).unwrap_or_default();
                writeln!(
                    out,
                    "{t},{},{},{},{},{},{c}",
                    s.isovalues[i], s.area[i], s.volume_below[i], s.volume_above[i], s.gradient_integral[i]
                )?;
            }
        }
    }
    out.flush()?;
    Ok(())
}
