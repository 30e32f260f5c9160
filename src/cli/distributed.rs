//! `render`, `bench` and `animate` with `--distributed`: every rank of `mpirun -np N volstudio …`
//! runs the same command; each reads and renders its brick, and rank 0 writes the result
//! (docs/distributed.md).

use super::animate::AnimateArgs;
use super::bench::{median, BenchArgs};
use super::render::{preset_with_overrides, RenderArgs, Renderer};
use super::VolumeArgs;
use crate::animation::{Motion, Output, Writer};
use crate::distributed::{self, agree, Comm, DistributedError, Source};
use crate::preset::Preset;
use crate::render::image::{PNG_PRESET_KEY, PNG_VOLUME_KEY};
use anyhow::Context;

/// This process's MPI world.
#[cfg(feature = "mpi")]
fn world() -> anyhow::Result<distributed::mpi::World> {
    Ok(distributed::mpi::World::init()?)
}

#[cfg(not(feature = "mpi"))]
fn world() -> anyhow::Result<NoMpi> {
    anyhow::bail!(
        "--distributed: this volstudio was built without MPI; build it with `cargo build --release --features mpi` \
         (Debian: apt-get install libopenmpi-dev openmpi-bin libclang-dev) and run it under `mpirun -np N`"
    )
}

/// Stands in for the MPI world in a build without it (never made).
#[cfg(not(feature = "mpi"))]
enum NoMpi {}

#[cfg(not(feature = "mpi"))]
impl Comm for NoMpi {
    fn rank(&self) -> usize {
        match *self {}
    }
    fn size(&self) -> usize {
        match *self {}
    }
    fn send(&self, _: usize, _: &[u8]) -> Result<(), String> {
        match *self {}
    }
    fn recv(&self, _: usize) -> Result<Vec<u8>, String> {
        match *self {}
    }
}

/// Ends a distributed command so that rank 0's report is seen: where a phase failed, rank 0
/// prints which ranks failed and why, then releases the others, which wait for it (a rank that
/// exited first would have `mpirun` end the job before rank 0 had printed). The error returned
/// is then [`DistributedError::Stopped`] on every rank, which exits with status 2 silently.
fn reported(comm: &dyn Comm, r: anyhow::Result<()>) -> anyhow::Result<()> {
    let Err(e) = r else { return Ok(()) };
    match e.downcast_ref::<DistributedError>() {
        Some(DistributedError::Failed { .. }) if comm.rank() == 0 => {
            eprintln!("error: {e:#}");
            for q in 1..comm.size() {
                let _ = comm.send(q, b"reported");
            }
            Err(DistributedError::Stopped.into())
        }
        Some(DistributedError::Stopped) => {
            let _ = comm.recv(0);
            Err(e)
        }
        _ => Err(e),
    }
}

/// What `--distributed` refuses before anything is read.
fn check_common(renderer: Option<Renderer>, fit: bool) -> anyhow::Result<()> {
    if matches!(renderer, Some(Renderer::Gpu | Renderer::Slices)) {
        anyhow::bail!("--distributed renders each brick with the CPU reference: leave out --renderer or give `cpu`");
    }
    if fit {
        anyhow::bail!(
            "--fit-tf with --distributed: fitting needs the whole volume's histogram; fit once without \
             --distributed, save the preset (`volstudio preset`), and render that"
        );
    }
    Ok(())
}

fn source(v: &VolumeArgs, preset: &Preset) -> anyhow::Result<Source> {
    Ok(Source::new(&v.spec(Some(preset)), &v.load_options()?)?)
}

/// The largest of each of this rank's numbers over the ranks, and each rank's `own` by rank.
fn gathered(comm: &dyn Comm, most: &[f64], own: f64) -> anyhow::Result<(Vec<f64>, Vec<f64>)> {
    let mut v = most.to_vec();
    let mut per = vec![f64::NEG_INFINITY; comm.size()];
    per[comm.rank()] = own;
    v.extend(per);
    let r = comm.all_max(&v).map_err(|e| anyhow::anyhow!(e))?;
    Ok((r[..most.len()].to_vec(), r[most.len()..].to_vec()))
}

/// `render --distributed`.
pub fn render(a: &RenderArgs) -> anyhow::Result<()> {
    check_common(a.renderer, a.fit_tf.is_some())?;
    let preset = preset_with_overrides(a.preset.as_deref(), &[a.set.clone(), a.clip.overrides()?].concat())?;
    preset.validate()?;
    let comm = world()?;
    reported(&comm, render_on(&comm, a, &preset))
}

fn render_on(comm: &dyn Comm, a: &RenderArgs, preset: &Preset) -> anyhow::Result<()> {
    let src = source(&a.volume, preset)?;
    let (w, h) = a.size;
    let t0 = std::time::Instant::now();
    let rank = distributed::prepare(comm, &src, &preset.params, a.timestep, w, h)?;
    let frame = rank.frame(comm)?;
    let (most, bytes) = gathered(
        comm,
        &[
            rank.read_s,
            frame.render_s,
            frame.traffic.rounds_s,
            frame.traffic.gather_s,
        ],
        frame.traffic.round_bytes as f64,
    )?;
    let saved = match &frame.image {
        Some(img) => img
            .save_png(
                &a.out,
                &[
                    (PNG_PRESET_KEY, &preset.to_json()),
                    (PNG_VOLUME_KEY, &a.volume.spec(Some(preset))),
                ],
            )
            .with_context(|| format!("writing {}", a.out.display()))
            .map_err(|e| format!("{e:#}")),
        None => Ok(()),
    };
    agree(comm, "writing the image", saved)?;
    if comm.rank() == 0 {
        for n in &rank.notes {
            eprintln!("note: {n}");
        }
        let image_bytes = (w * h * 16) as f64;
        let p = comm.size() as f64;
        eprintln!(
            "rendered {} distributed over {} ranks ({}) at {w}x{h} in {:.2} s → {}\n  slowest rank: read {:.2} s, render {:.2} s, \
             composite {:.3} s, gather {:.3} s; sent per rank {} bytes (binary swap's A(1 − 1/p) = {:.0})",
            rank.name,
            comm.size(),
            preset.name,
            t0.elapsed().as_secs_f64(),
            a.out.display(),
            most[0],
            most[1],
            most[2],
            most[3],
            bytes.iter().map(|b| format!("{b:.0}")).collect::<Vec<_>>().join(", "),
            image_bytes * (1.0 - 1.0 / p)
        );
    }
    Ok(())
}

/// `bench --distributed`: the preset's view turned `--turn` degrees a frame, `--frames` timed
/// after a first; per frame the slowest rank's render, compositing and gathering times.
pub fn bench(a: &BenchArgs) -> anyhow::Result<()> {
    check_common(Some(a.renderer).filter(|r| *r != Renderer::Gpu), a.fit_tf.is_some())?;
    let preset = preset_with_overrides(a.preset.as_deref(), &[a.set.clone(), a.clip.overrides()?].concat())?;
    preset.validate()?;
    let comm = world()?;
    reported(&comm, bench_on(&comm, a, &preset))
}

fn bench_on(comm: &dyn Comm, a: &BenchArgs, preset: &Preset) -> anyhow::Result<()> {
    let src = source(&a.volume, preset)?;
    let (w, h) = a.size;
    let mut rank = distributed::prepare(comm, &src, &preset.params, 0, w, h)?;
    let mut cam = preset.params.camera.clone();
    let mut rows = Vec::new();
    for i in 0..=a.frames {
        if i > 0 {
            cam.azimuth_deg += a.turn;
            rank.set_camera(&cam);
        }
        let t = std::time::Instant::now();
        let f = rank.frame(comm)?;
        let wall = t.elapsed().as_secs_f64();
        let (most, bytes) = gathered(
            comm,
            &[wall, f.render_s, f.traffic.rounds_s, f.traffic.gather_s],
            f.traffic.round_bytes as f64,
        )?;
        let (_, renders) = gathered(comm, &[], f.render_s)?;
        if i > 0 {
            rows.push((most, bytes, renders));
        }
    }
    if comm.rank() != 0 {
        return Ok(());
    }
    let med = |k: usize| median(&mut rows.iter().map(|r| r.0[k]).collect::<Vec<_>>());
    let p = comm.size();
    let bytes: Vec<f64> = rows.first().map(|r| r.1.clone()).unwrap_or_default();
    // Each rank's median render time: how evenly the bricks share the work.
    let per_rank: Vec<f64> = (0..p)
        .map(|q| median(&mut rows.iter().map(|r| r.2[q]).collect::<Vec<_>>()))
        .collect();
    let model = (w * h * 16) as f64 * (1.0 - 1.0 / p as f64);
    let radices = rank.decomposition.radices.clone();
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "volume": rank.name, "preset": preset.name, "ranks": p, "radices": radices,
                "width": w, "height": h, "frames": rows.len(),
                "fps": 1.0 / med(0), "frame_s": med(0), "render_s": med(1), "composite_s": med(2), "gather_s": med(3),
                "read_s": rank.read_s, "prepare_s": rank.prepare_s, "voxels_per_rank": rank.voxels,
                "round_bytes_per_rank": bytes, "binary_swap_bytes": model, "render_s_per_rank": per_rank,
            })
        );
    } else {
        for n in &rank.notes {
            eprintln!("note: {n}");
        }
        println!(
            "{} ({}) at {w}x{h} on {p} ranks (radices {radices:?}), medians of {} frames:",
            rank.name,
            preset.name,
            rows.len()
        );
        println!(
            "  {:.2} frames/s: frame {:.3} s = render {:.3} s (slowest rank) + composite {:.4} s + gather {:.4} s",
            1.0 / med(0),
            med(0),
            med(1),
            med(2),
            med(3)
        );
        println!(
            "  render time per rank: {} s",
            per_rank
                .iter()
                .map(|t| format!("{t:.3}"))
                .collect::<Vec<_>>()
                .join(", ")
        );
        println!(
            "  bytes sent per rank per frame in the rounds: {} (A(1 − 1/p) = {model:.0})",
            bytes.iter().map(|b| format!("{b:.0}")).collect::<Vec<_>>().join(", ")
        );
        println!(
            "  read {:.2} s, prepare {:.2} s, {} voxels a rank (with halo)",
            rank.read_s, rank.prepare_s, rank.voxels
        );
    }
    Ok(())
}

/// `animate --distributed`: the frames rendered distributed, written by rank 0.
pub fn animate(a: &AnimateArgs, anim: &crate::animation::Animation, preset: &Preset) -> anyhow::Result<()> {
    check_common(None, a.fit_tf.is_some())?;
    let comm = world()?;
    reported(&comm, animate_on(&comm, a, anim, preset))
}

fn animate_on(
    comm: &dyn Comm,
    a: &AnimateArgs,
    anim: &crate::animation::Animation,
    preset: &Preset,
) -> anyhow::Result<()> {
    let src = source(&a.volume, preset)?;
    let (w, h) = a.size;
    let header = agree(comm, "reading the header", src.header())?;
    // The animation asks a volume only for its timesteps.
    let stand_in = crate::volume::Volume::new(
        header.name.clone(),
        [1, 1, 1],
        header.timesteps,
        crate::volume::VoxelData::U8(vec![0; header.timesteps].into()),
    );
    agree(
        comm,
        "checking the animation",
        anim.check(preset, &stand_in).map_err(|e| e.to_string()),
    )?;
    let n = anim.frame_count(&stand_in);
    let spec = a.volume.spec(Some(preset));
    let mut writer = agree(
        comm,
        "creating the output",
        if comm.rank() == 0 {
            Output::of(&a.out)
                .and_then(|o| Writer::create(o, n, w, h, a.fps, &spec))
                .map(Some)
                .map_err(|e| e.to_string())
        } else {
            Ok(None)
        },
    )?;
    let t0 = std::time::Instant::now();
    let mut rank: Option<(usize, distributed::Rank)> = None;
    for i in 0..n {
        let (p, t) = anim.frame(preset, &stand_in, i)?;
        p.validate()?;
        match &mut rank {
            Some((rt, r)) if *rt == t && i > 0 && matches!(anim.motion, Motion::Turntable { .. } | Motion::Path(_)) => {
                r.set_camera(&p.params.camera)
            }
            _ => rank = Some((t, distributed::prepare(comm, &src, &p.params, t, w, h)?)),
        }
        let f = rank.as_ref().expect("prepared above").1.frame(comm)?;
        let pushed = match (&mut writer, &f.image) {
            (Some(wr), Some(img)) => wr.push(img, &p).map_err(|e| e.to_string()),
            _ => Ok(()),
        };
        agree(comm, "writing a frame", pushed)?;
        if comm.rank() == 0 {
            let el = t0.elapsed().as_secs_f64();
            eprint!("\rframe {}/{n}, {el:.1} s   ", i + 1);
        }
    }
    if let Some(wr) = writer {
        let path = wr.finish()?;
        eprintln!(
            "\nwrote {n} frames of {} distributed over {} ranks at {w}x{h} in {:.1} s → {}",
            header.name,
            comm.size(),
            t0.elapsed().as_secs_f64(),
            path.display()
        );
    }
    Ok(())
}
