//! `volstudio preset`: `--default`, `--schema`, `--check P`, `--list [--json]` (the built-in
//! presets), `--colormaps`, `--import FILE [--name NAME] [--volume V] --out P.json` (3D Slicer's
//! presets.xml or .vp, ParaView's colour-map JSON), `--export slicer|slicer-vp|paraview P
//! [--volume V] --out FILE`.

use crate::preset::{peer, shipped, Preset};
use clap::{Args, ValueEnum};
use std::io::Write;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum PeerFormat {
    /// 3D Slicer's presets.xml (one VolumeProperty).
    Slicer,
    /// 3D Slicer's single-property .vp file.
    SlicerVp,
    /// ParaView's (and vtk.js's) colour-map preset JSON.
    Paraview,
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("what").required(true).args(["default", "schema", "check", "list", "colormaps", "import", "export"])))]
pub struct PresetArgs {
    /// Print the default preset.
    #[arg(long)]
    pub default: bool,
    /// Print the JSON Schema of the preset format.
    #[arg(long)]
    pub schema: bool,
    /// Load, validate and report on a preset file (or `builtin:NAME`).
    #[arg(long, value_name = "FILE")]
    pub check: Option<PathBuf>,
    /// List the presets built into this binary (load one as `builtin:NAME.json`).
    #[arg(long)]
    pub list: bool,
    /// With --list: as JSON (name, file, description, volume).
    #[arg(long, requires = "list")]
    pub json: bool,
    /// List the built-in colour maps (name, colour space, points, source).
    #[arg(long)]
    pub colormaps: bool,
    /// Convert a 3D Slicer presets.xml or .vp, or a ParaView colour-map .json, into volstudio
    /// presets (written with --out).
    #[arg(long, value_name = "FILE", requires = "out")]
    pub import: Option<PathBuf>,
    /// With --import: the preset of that name in a file of several.
    #[arg(long, requires = "import")]
    pub name: Option<String>,
    /// Write a preset in a peer's format: `--export slicer|slicer-vp|paraview P.json --out FILE`.
    #[arg(long, value_name = "FORMAT", requires_all = ["preset", "out"])]
    pub export: Option<PeerFormat>,
    /// With --export: the preset to write (a file or `builtin:NAME`).
    #[arg(value_name = "P.json")]
    pub preset: Option<PathBuf>,
    /// The volume the conversion is for: its largest gradient magnitude converts Slicer's
    /// absolute |∇f|, its size the opacity unit distance, its range a normalised colour map.
    #[arg(long, value_name = "VOLUME")]
    pub volume: Option<String>,
    /// Where --import and --export write (atomically): a file, or for --import of several
    /// presets without --name, an existing folder.
    #[arg(long, value_name = "PATH")]
    pub out: Option<PathBuf>,
}

fn target(volume: &Option<String>) -> anyhow::Result<Option<peer::Target>> {
    Ok(match volume {
        None => None,
        Some(spec) => {
            let vol = crate::volume::load(spec, &Default::default())?.reoriented_to_ras();
            Some(peer::Target::of(&vol, spec))
        }
    })
}

fn write(path: &Path, text: &str) -> anyhow::Result<()> {
    crate::atomic_write::write_atomic(path, |w| w.write_all(text.as_bytes()))
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

pub fn run(a: &PresetArgs) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    if a.default {
        writeln!(out, "{}", crate::preset::studio_default().to_json())?;
    } else if a.schema {
        writeln!(out, "{}", serde_json::to_string_pretty(&Preset::schema())?)?;
    } else if let Some(p) = &a.check {
        let l = Preset::load(p)?;
        for w in &l.warnings {
            writeln!(out, "warning: unknown field `{w}` ignored")?;
        }
        writeln!(
            out,
            "{}: valid preset {:?} (version {})",
            p.display(),
            l.preset.name,
            l.preset.version
        )?;
    } else if a.list {
        let all = shipped::all();
        if a.json {
            let list: Vec<serde_json::Value> = all
                .iter()
                .map(|(f, p)| match p {
                    Ok(p) => {
                        serde_json::json!({"file": f, "name": p.name, "description": p.description, "volume": p.volume})
                    }
                    Err(e) => serde_json::json!({"file": f, "error": e}),
                })
                .collect();
            writeln!(out, "{}", serde_json::to_string_pretty(&list)?)?;
        } else {
            for (f, p) in &all {
                match p {
                    Ok(p) => writeln!(out, "{f:<44} {}", p.description.lines().next().unwrap_or(&p.name))?,
                    Err(e) => writeln!(out, "{f:<44} does not load: {e}")?,
                }
            }
        }
    } else if a.colormaps {
        for m in crate::transfer::colormap::all() {
            writeln!(
                out,
                "{:<44} {:<20} {:>4} points  {}",
                m.name,
                m.space.name(),
                m.points.len(),
                m.source
            )?;
        }
    } else if let (Some(file), Some(dst)) = (&a.import, &a.out) {
        let t = target(&a.volume)?;
        let imp = peer::import_file(file, &crate::preset::studio_default(), t.as_ref())?;
        for n in &imp.notes {
            eprintln!("note: {n}");
        }
        let chosen: Vec<&Preset> = match &a.name {
            Some(n) => {
                let p = imp.presets.iter().find(|p| &p.name == n).ok_or_else(|| {
                    let names: Vec<&str> = imp.presets.iter().map(|p| p.name.as_str()).collect();
                    anyhow::anyhow!("{}: no preset named {n:?}; it has {}", file.display(), names.join(", "))
                })?;
                vec![p]
            }
            None => imp.presets.iter().collect(),
        };
        for p in &chosen {
            p.validate()
                .map_err(|e| anyhow::anyhow!("{}: {}: field `{}`: {}", file.display(), p.name, e.field, e.message))?;
        }
        if let [one] = chosen.as_slice() {
            if dst.is_dir() {
                one.save(&dst.join(format!("{}.json", peer::file_stem(&one.name))))?;
            } else {
                one.save(dst)?;
            }
            writeln!(out, "{}: {:?} written to {}", file.display(), one.name, dst.display())?;
        } else if dst.is_dir() {
            for p in &chosen {
                p.save(&dst.join(format!("{}.json", peer::file_stem(&p.name))))?;
            }
            writeln!(
                out,
                "{}: {} presets written into {}",
                file.display(),
                chosen.len(),
                dst.display()
            )?;
        } else {
            let names: Vec<&str> = chosen.iter().map(|p| p.name.as_str()).collect();
            anyhow::bail!(
                "{}: {} presets ({}): choose one with --name, or give --out an existing folder for all",
                file.display(),
                chosen.len(),
                names.join(", ")
            );
        }
    } else if let (Some(format), Some(src), Some(dst)) = (a.export, &a.preset, &a.out) {
        let p = Preset::load(src)?.preset;
        let t = target(&a.volume)?;
        let f = match format {
            PeerFormat::Slicer => peer::ExportFormat::SlicerXml,
            PeerFormat::SlicerVp => peer::ExportFormat::SlicerVp,
            PeerFormat::Paraview => peer::ExportFormat::ParaView,
        };
        let (text, notes) = peer::export(f, &p, t.as_ref()).map_err(anyhow::Error::msg)?;
        for n in &notes {
            eprintln!("note: {n}");
        }
        write(dst, &text)?;
        writeln!(out, "{}: written for {format:?} to {}", src.display(), dst.display())?;
    }
    Ok(())
}
