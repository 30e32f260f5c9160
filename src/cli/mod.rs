//! The headless command line: argument types shared by the subcommands and the dispatcher.

mod animate;
mod bench;
mod distributed;
mod info;
mod preset;
pub mod render;
mod spectrum;
pub mod stress;
mod synth;
mod tf;
pub mod trade;

use crate::volume::{Endian, LoadOptions, RawOptions, VoxelType};
use clap::{Args, Parser, Subcommand};

/// volstudio: a studio for direct volume rendering.
#[derive(Debug, Parser)]
#[command(name = "volstudio", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    /// With no subcommand: open the studio on this volume (the built-in Shepp–Logan phantom if
    /// omitted).
    pub volume: Option<String>,
    /// With no subcommand: the preset to open the studio with.
    #[arg(long)]
    pub preset: Option<std::path::PathBuf>,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Print a volume's dimensions, spacing, voxel type, value range, NaN/Inf count and memory.
    Info(info::InfoArgs),
    /// Contour spectrum: isosurface area, volume below/above, gradient integral and component
    /// count for K isovalues at once.
    Spectrum(spectrum::SpectrumArgs),
    /// Render a volume with a preset to PNG.
    Render(render::RenderArgs),
    /// Presets: the default, the schema, a check; the built-in presets and colour maps; import
    /// from 3D Slicer and ParaView, export for them.
    Preset(preset::PresetArgs),
    /// Time frames of a preset on the GPU (or CPU) with the camera turning; --explain lists what
    /// the preset computes.
    Bench(bench::BenchArgs),
    /// Export an animation: a turntable, a camera path through views, a sweep of a preset field
    /// or a 4D volume's timesteps, as numbered PNGs, a GIF, an animated PNG or (with ffmpeg) video.
    Animate(animate::AnimateArgs),
    /// Measure the speed/accuracy trade of a preset's quality knobs against its converged
    /// reference: a table with the Pareto front, convergence orders and an optional plot.
    Trade(trade::TradeArgs),
    /// Transfer-function design: `tf suggest VOLUME` proposes a boundary-emphasising function.
    Tf(tf::TfArgs),
    /// Write a phantom of any size (and timesteps) to an NRRD file, a few slices at a time, so
    /// that a volume larger than memory can be made: `synth NAME --dims X,Y,Z[,T] --out FILE`.
    Synth(synth::SynthArgs),
}

/// The VOLUME argument every subcommand takes, with the options for headerless raw data.
#[derive(Debug, Args, Clone)]
pub struct VolumeArgs {
    /// A file, a folder (DICOM series, slice stack), a glob (quoted), or a built-in phantom
    /// `synth:NAME[:N]` (sphere, radial2, marschner-lobb, shepp-logan, torus, tissue-bone, constant).
    /// Default: the volume the preset names, else the Shepp–Logan phantom.
    pub volume: Option<String>,
    /// Read headerless raw samples of this type: u8, i8, u16, i16, u32, i32, f32 or f64.
    #[arg(long, value_name = "TYPE", value_parser = parse_type)]
    pub raw: Option<VoxelType>,
    /// Raw dimensions: X,Y for a stack of slice files, X,Y,Z[,T] for one file.
    #[arg(long, value_name = "X,Y[,Z[,T]]", value_delimiter = ',', requires = "raw")]
    pub dims: Vec<usize>,
    /// Byte order of raw samples.
    #[arg(long, value_name = "big|little", default_value = "little", value_parser = parse_endian)]
    pub endian: Endian,
    /// Raw voxel spacing in world units.
    #[arg(long, value_name = "X,Y,Z", value_delimiter = ',', num_args = 1)]
    pub spacing: Vec<f64>,
    /// Bytes to skip at the start of each raw file.
    #[arg(long, value_name = "BYTES", default_value_t = 0)]
    pub skip: u64,
    /// The DICOM series to open (its SeriesInstanceUID) where a folder holds several; with no
    /// UID, `info` lists the folder's series.
    #[arg(long, value_name = "UID", num_args = 0..=1, default_missing_value = "")]
    pub series: Option<String>,
}

fn parse_type(s: &str) -> Result<VoxelType, String> {
    VoxelType::parse(s)
        .ok_or_else(|| format!("unknown voxel type {s:?}: expected one of u8, i8, u16, i16, u32, i32, f32, f64"))
}

fn parse_endian(s: &str) -> Result<Endian, String> {
    match s {
        "big" | "be" => Ok(Endian::Big),
        "little" | "le" => Ok(Endian::Little),
        _ => Err(format!("expected big or little, found {s:?}")),
    }
}

impl VolumeArgs {
    pub fn load_options(&self) -> anyhow::Result<LoadOptions> {
        let raw = match self.raw {
            None => {
                if !self.dims.is_empty() {
                    anyhow::bail!("--dims needs --raw TYPE");
                }
                None
            }
            Some(voxel_type) => {
                if !(2..=4).contains(&self.dims.len()) {
                    anyhow::bail!("--raw needs --dims X,Y (slice stack) or X,Y,Z[,T] (one file)");
                }
                let spacing = match self.spacing.as_slice() {
                    [] => None,
                    [x, y, z] => Some([*x, *y, *z]),
                    s => anyhow::bail!("--spacing needs three numbers X,Y,Z, found {s:?}"),
                };
                Some(RawOptions {
                    voxel_type,
                    dims: self.dims.clone(),
                    endian: self.endian,
                    spacing,
                    skip: self.skip,
                })
            }
        };
        let series = match self.series.as_deref() {
            Some("") => {
                anyhow::bail!("--series needs a SeriesInstanceUID here (`volstudio info FOLDER --series` lists them)")
            }
            other => other.map(str::to_string),
        };
        Ok(LoadOptions { raw, series })
    }

    /// The volume to load: VOLUME, else the one `preset` names, else the Shepp–Logan phantom.
    pub fn spec(&self, preset: Option<&crate::preset::Preset>) -> String {
        self.volume
            .clone()
            .or_else(|| preset.and_then(|p| p.volume.clone()))
            .unwrap_or_else(|| "synth:shepp-logan".into())
    }

    /// Loads the volume ([`VolumeArgs::spec`]).
    pub fn load(&self, preset: Option<&crate::preset::Preset>) -> anyhow::Result<crate::volume::Volume> {
        Ok(crate::volume::load(&self.spec(preset), &self.load_options()?)?)
    }
}

/// Refuses a `--timestep` past the volume's last.
pub fn check_timestep(vol: &crate::volume::Volume, t: usize) -> anyhow::Result<()> {
    if t >= vol.timesteps {
        anyhow::bail!("--timestep {t}: {} has {} timesteps", vol.name, vol.timesteps);
    }
    Ok(())
}

/// Runs a parsed command line.
pub fn run(cli: Cli) -> anyhow::Result<()> {
    // The environment is read here, once, and nowhere below.
    let gpu = crate::gpu::GpuOptions::from_env();
    match cli.command {
        Some(Command::Info(a)) => info::run(&a),
        Some(Command::Synth(a)) => synth::run(&a),
        Some(Command::Spectrum(a)) => spectrum::run(&a),
        Some(Command::Render(a)) => render::run(&a, &gpu),
        Some(Command::Preset(a)) => preset::run(&a),
        Some(Command::Bench(a)) => bench::run(&a, &gpu),
        Some(Command::Animate(a)) => animate::run(&a, &gpu),
        Some(Command::Trade(a)) => trade::run(&a, &gpu),
        Some(Command::Tf(a)) => tf::run(&a),
        None => {
            use crate::session::Memory;
            const DEFAULT: &str = "synth:shepp-logan:128";
            let memory_path = Memory::default_path();
            let (memory, mut note) = memory_path.as_deref().map(Memory::load).unwrap_or_default();
            // No VOLUME and no --preset: the last session's, where there is one.
            let restore = cli.volume.is_none() && cli.preset.is_none();
            // --preset P without VOLUME: the volume P names (a file it names that is gone falls
            // back to the default phantom, with a note).
            let named = match (&cli.volume, &cli.preset) {
                (None, Some(p)) => crate::preset::Preset::load(p).ok().and_then(|l| l.preset.volume),
                _ => None,
            };
            let mut spec = cli
                .volume
                .clone()
                .or_else(|| if restore { memory.volume.clone() } else { named.clone() })
                .unwrap_or_else(|| DEFAULT.into());
            let volume = match crate::volume::load(&spec, &Default::default()) {
                Ok(v) => v,
                Err(e) if (restore || named.is_some()) && spec != DEFAULT => {
                    let whose = if restore {
                        "the last session's volume"
                    } else {
                        "the preset's volume"
                    };
                    note = Some(format!("{whose} did not open ({e}); showing the default phantom"));
                    spec = DEFAULT.into();
                    crate::volume::load(&spec, &Default::default())?
                }
                Err(e) => return Err(e.into()),
            };
            let last = if restore {
                memory
                    .preset
                    .clone()
                    .and_then(|v| crate::preset::Preset::from_value(v, "the last session").ok())
                    .map(|l| l.preset)
            } else {
                None
            };
            let (preset, path) = match (&cli.preset, last) {
                (Some(p), _) => (crate::preset::Preset::load(p)?.preset, p.display().to_string()),
                (None, Some(p)) => (p, "last-session.json".into()),
                (None, None) => (crate::preset::studio_default(), "presets/default.json".into()),
            };
            crate::ui::run(
                volume,
                &spec,
                preset,
                &path,
                memory_path.map(|p| (p, memory, note)),
                gpu,
            )
        }
    }
}
