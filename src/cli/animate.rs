//! `volstudio animate VOLUME --preset P (--turntable N | --keyframe AZ,EL[,DIST]… --frames N |
//! --sweep PATH=A:B --frames N | --timesteps) --out DIR/|x.gif|x.png|x.mp4|x.webm`.

use super::render::{fit_preset, numbers, parse_size, preset_with_overrides, ClipArgs, FitTf};
use super::VolumeArgs;
use crate::animation::{export, Animation, Motion, Output};
use clap::Args;

#[derive(Debug, Args)]
pub struct AnimateArgs {
    #[command(flatten)]
    pub volume: VolumeArgs,
    /// Preset JSON file (the built-in default if omitted).
    #[arg(long)]
    pub preset: Option<std::path::PathBuf>,
    /// A folder (`DIR/`) for numbered PNGs (each with its preset embedded), or `.gif`, `.png`
    /// (animated PNG), `.mp4` or `.webm` (through ffmpeg, which must be on PATH).
    #[arg(long, short)]
    pub out: std::path::PathBuf,
    #[arg(long, default_value = "512x512", value_parser = parse_size)]
    pub size: (usize, usize),
    /// Frames a second (GIF, animated PNG, video).
    #[arg(long, default_value_t = 24.0)]
    pub fps: f64,
    /// A turntable of N frames: 360° about the view-up axis (or --axis) in equal steps.
    #[arg(long, value_name = "N")]
    pub turntable: Option<usize>,
    /// The turntable's axis through the camera's target (world frame), e.g. `1,0,0`.
    #[arg(long, value_name = "X,Y,Z", allow_hyphen_values = true)]
    pub axis: Option<String>,
    /// The turntable's angle in degrees (a turn that is not 360° ends on its last angle).
    #[arg(long, default_value_t = 360.0, allow_hyphen_values = true)]
    pub degrees: f64,
    /// A view of a camera path: azimuth, elevation (degrees) and optionally the distance (else
    /// the preset's); two or more, in order, with --frames.
    #[arg(long, value_name = "AZ,EL[,DIST]", allow_hyphen_values = true)]
    pub keyframe: Vec<String>,
    /// Sweep a numeric preset field from A to B, e.g. `optics.isovalue=0.2:0.8` or
    /// `transfer.one_d.opacity.2.value=100:300`, with --frames.
    #[arg(long, value_name = "PATH=A:B")]
    pub sweep: Option<String>,
    /// Every timestep of a 4D volume.
    #[arg(long)]
    pub timesteps: bool,
    /// Frames of a camera path or a sweep.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Override a preset field by dotted path (as `render --set`).
    #[arg(long = "set", value_name = "PATH=JSON")]
    pub set: Vec<String>,
    #[command(flatten)]
    pub clip: ClipArgs,
    /// Map the transfer functions onto the volume's range first (as `render --fit-tf`).
    #[arg(long, value_enum, value_name = "data|percentile")]
    pub fit_tf: Option<FitTf>,
    /// Render with the CPU reference (else the GPU ray marcher where it draws the preset).
    #[arg(long)]
    pub cpu: bool,
    /// Render each frame on the ranks of `mpirun -np N` (a build with `--features mpi`); rank 0
    /// writes the animation.
    #[arg(long)]
    pub distributed: bool,
}

pub fn run(a: &AnimateArgs, gpu: &crate::gpu::GpuOptions) -> anyhow::Result<()> {
    let mut preset = preset_with_overrides(a.preset.as_deref(), &[a.set.clone(), a.clip.overrides()?].concat())?;
    let chosen = [
        a.turntable.is_some(),
        !a.keyframe.is_empty(),
        a.sweep.is_some(),
        a.timesteps,
    ];
    anyhow::ensure!(
        chosen.iter().filter(|&&c| c).count() == 1,
        "choose one of --turntable N, --keyframe (two or more, with --frames), --sweep PATH=A:B (with --frames) or --timesteps"
    );
    let frames = |what: &str| a.frames.ok_or_else(|| anyhow::anyhow!("{what} needs --frames N"));
    let anim = if let Some(n) = a.turntable {
        let axis = a
            .axis
            .as_deref()
            .map(|t| numbers("--axis", t, &[3]))
            .transpose()?
            .map(|v| [v[0], v[1], v[2]]);
        Animation {
            motion: Motion::Turntable {
                axis,
                degrees: a.degrees,
            },
            frames: n,
        }
    } else if !a.keyframe.is_empty() {
        let views = a
            .keyframe
            .iter()
            .map(|k| {
                let v = numbers("--keyframe", k, &[2, 3])?;
                Ok(crate::render::params::Camera {
                    azimuth_deg: v[0],
                    elevation_deg: v[1],
                    distance: v.get(2).copied().unwrap_or(preset.params.camera.distance),
                    ..preset.params.camera.clone()
                })
            })
            .collect::<anyhow::Result<Vec<_>>>()?;
        Animation {
            motion: Motion::Path(views),
            frames: frames("--keyframe")?,
        }
    } else if let Some(s) = &a.sweep {
        let (field, range) = s
            .split_once('=')
            .ok_or_else(|| anyhow::anyhow!("--sweep {s}: expected PATH=A:B"))?;
        let (from, to) = range
            .split_once(':')
            .ok_or_else(|| anyhow::anyhow!("--sweep {s}: expected PATH=A:B"))?;
        let num = |x: &str| {
            x.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| anyhow::anyhow!("--sweep {s}: {x:?} is not a number"))
        };
        Animation {
            motion: Motion::Sweep {
                field: field.trim().into(),
                from: num(from)?,
                to: num(to)?,
            },
            frames: frames("--sweep")?,
        }
    } else {
        Animation {
            motion: Motion::Timesteps,
            frames: 0,
        }
    };
    if a.distributed {
        return super::distributed::animate(a, &anim, &preset);
    }
    let out = Output::of(&a.out)?;
    let vol = a.volume.load(Some(&preset))?.reoriented_to_ras();
    fit_preset(&mut preset, &vol, a.fit_tf);
    let spec = a.volume.spec(Some(&preset));
    let t0 = std::time::Instant::now();
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let mut progress = |done: usize, total: usize| {
        let el = t0.elapsed().as_secs_f64();
        let left = el / done as f64 * (total - done) as f64;
        eprint!("\rframe {done}/{total}, {el:.1} s, about {left:.0} s left   ");
    };
    let path = export(
        &anim,
        &preset,
        &vol,
        &spec,
        a.size,
        a.fps,
        out,
        (!a.cpu).then_some(gpu),
        &cancel,
        &mut progress,
    )?;
    eprintln!(
        "\nwrote {} frames of {} ({}) at {}x{} in {:.1} s → {}",
        anim.frame_count(&vol),
        vol.name,
        preset.name,
        a.size.0,
        a.size.1,
        t0.elapsed().as_secs_f64(),
        path.display()
    );
    Ok(())
}
