//! Sort-last distributed rendering: N ranks (MPI processes, or threads of one process), one
//! image. The volume is split by a k-d decomposition shaped by the compositing schedule
//! (`kd`); each rank reads only its brick and a halo (`source`), renders it with the CPU
//! reference into a partial image of premultiplied colour and opacity (the samples its brick
//! owns, at the positions the whole ray takes them: `render::brick`), and the partial images are
//! composited by radix-k, binary swap for powers of two (`composite`), and gathered at rank 0.
//!
//! The image equals the single-process render's: each sample of a ray is taken by exactly one
//! rank, the whole volume's value range and gradient normaliser are agreed on by reduction, and
//! partial pixels combine in front-to-back order exactly as a ray's samples do (to f32 rounding
//! in transit). Early termination stops a rank's own stretch of a ray, not the whole ray's, so
//! with it on the two differ by at most the threshold times the brightest colour behind.
//!
//! Shadow rays and multiple scattering cross bricks, so those models are refused. Every phase
//! that may fail on one rank (reading, preparing, rendering) ends in an agreement: a failure
//! anywhere stops every rank, and rank 0 reports each failed rank's message.

pub mod comm;
pub mod composite;
pub mod kd;
#[cfg(feature = "mpi")]
pub mod mpi;
pub mod serial;
pub mod source;

pub use comm::{Comm, Threads};
pub use source::Source;

use crate::render::brick::{halo_voxels, BrickFrame};
use crate::render::image::Image;
use crate::render::params::{Camera, OpticalModel, RenderParams};
use crate::render::scene::Scene;
use crate::volume::Volume;
use rayon::prelude::*;

/// What stops a distributed render.
#[derive(Debug, thiserror::Error)]
pub enum DistributedError {
    /// The preset needs what crosses bricks.
    #[error("--distributed: {0}")]
    Refused(String),
    /// A phase failed on some ranks: each one's number and message (on rank 0).
    #[error("{phase} failed on {} of {ranks} ranks:\n  {}", failed.len(), failed.iter().map(|(q, m)| format!("rank {q}: {m}")).collect::<Vec<_>>().join("\n  "))]
    Failed {
        phase: String,
        ranks: usize,
        failed: Vec<(usize, String)>,
    },
    /// Another rank failed: this one stops without a message of its own (rank 0 reports it).
    #[error("stopped: another rank failed (rank 0 reports it)")]
    Stopped,
    /// The ranks could not talk.
    #[error("{phase}: {message}")]
    Comm { phase: String, message: String },
}

fn comm_err(phase: &str) -> impl Fn(String) -> DistributedError + '_ {
    move |message| DistributedError::Comm {
        phase: phase.into(),
        message,
    }
}

/// Ends a phase on every rank: Ok everywhere, or an error everywhere, rank 0's naming each
/// failed rank and its message ([`DistributedError::Failed`]), the others'
/// [`DistributedError::Stopped`].
pub fn agree<T>(comm: &dyn Comm, phase: &str, r: Result<T, String>) -> Result<T, DistributedError> {
    let (n, me) = (comm.size(), comm.rank());
    let mut flags = vec![0.0; n];
    flags[me] = if r.is_err() { 1.0 } else { 0.0 };
    let flags = comm.all_max(&flags).map_err(comm_err(phase))?;
    let r = match r {
        Ok(v) if flags.iter().all(|f| *f == 0.0) => return Ok(v),
        r => r.err(),
    };
    if me != 0 {
        if let Some(e) = &r {
            comm.send(0, e.as_bytes()).map_err(comm_err(phase))?;
        }
        return Err(DistributedError::Stopped);
    }
    let mut failed = Vec::new();
    for (q, f) in flags.iter().enumerate() {
        if *f == 0.0 {
            continue;
        }
        let msg = if q == 0 {
            r.clone().unwrap_or_default()
        } else {
            String::from_utf8_lossy(&comm.recv(q).map_err(comm_err(phase))?).into_owned()
        };
        failed.push((q, msg));
    }
    Err(DistributedError::Failed {
        phase: phase.into(),
        ranks: n,
        failed,
    })
}

/// Runs `f`, turning a panic into an error message.
fn guarded<T>(f: impl FnOnce() -> Result<T, String>) -> Result<T, String> {
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)).unwrap_or_else(|p| {
        let msg = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_else(|| "a panic".into());
        Err(format!("panicked: {msg}"))
    })
}

/// Why `params` cannot be rendered distributed, if it cannot.
pub fn refusal(params: &RenderParams) -> Option<String> {
    match params.optics.model {
        OpticalModel::SingleScatteringShadows => Some(
            "optics.model single-scattering-shadows: shadow rays cross the bricks; render it in one process".into(),
        ),
        OpticalModel::MultipleScattering => {
            Some("optics.model multiple-scattering: scattered paths cross the bricks; render it in one process".into())
        }
        _ => None,
    }
}

/// One rank, ready to render frames of its brick.
pub struct Rank {
    pub decomposition: kd::Decomposition,
    scene: Scene,
    width: usize,
    height: usize,
    /// Voxels this rank holds (brick and halo, one timestep).
    pub voxels: usize,
    /// Seconds to read the brick and to prepare its scene.
    pub read_s: f64,
    pub prepare_s: f64,
    /// What rank 0 should tell the user.
    pub notes: Vec<String>,
    /// The whole volume's name.
    pub name: String,
}

/// One distributed frame, as one rank saw it.
pub struct Frame {
    /// The image, on rank 0.
    pub image: Option<Image>,
    pub render_s: f64,
    pub traffic: composite::Traffic,
}

/// Reads this rank's brick of timestep `t` of `source` and prepares it for `params` at
/// `width × height`.
pub fn prepare(
    comm: &dyn Comm,
    source: &Source,
    params: &RenderParams,
    t: usize,
    width: usize,
    height: usize,
) -> Result<Rank, DistributedError> {
    if let Some(why) = refusal(params) {
        return Err(DistributedError::Refused(why));
    }
    let (me, n) = (comm.rank(), comm.size());
    let t_read = std::time::Instant::now();
    let header = agree(comm, "reading the header", guarded(|| source.header()))?;
    let decomposition = agree(
        comm,
        "splitting the volume",
        kd::Decomposition::new(header.dims, n).and_then(|d| {
            if t >= header.timesteps {
                Err(format!(
                    "--timestep {t}: {} has {} timesteps",
                    header.name, header.timesteps
                ))
            } else {
                Ok(d)
            }
        }),
    )?;
    let (lo, hi) = decomposition.read_box(me, halo_voxels(params));
    let brick = agree(
        comm,
        "reading the brick",
        guarded(|| {
            let b = source.read_brick(&header, lo, hi)?;
            let want = [0, 1, 2].map(|k| hi[k] - lo[k]);
            if b.dims != want {
                return Err(format!(
                    "{}: read {:?} voxels of the brick, expected {want:?}",
                    header.name, b.dims
                ));
            }
            Ok(b)
        }),
    )?;
    let read_s = t_read.elapsed().as_secs_f64();
    let t_prep = std::time::Instant::now();
    // The whole volume's value range: the extremes of the voxels the ranks own.
    let (own_lo, own_hi) = decomposition.bricks[me];
    let (vmin, vmax) = owned_range(
        &brick,
        [0, 1, 2].map(|k| own_lo[k] - lo[k]),
        [0, 1, 2].map(|k| own_hi[k] - lo[k]),
    );
    let r = comm
        .all_max(&[-vmin, vmax])
        .map_err(comm_err("reducing the value range"))?;
    let value_range = if -r[0] <= r[1] { (-r[0], r[1]) } else { (0.0, 0.0) };
    let frame = BrickFrame {
        dims: header.dims,
        spacing: header.spacing,
        offset: lo,
        owned: decomposition.owned(me),
        value_range,
    };
    let mut scene = agree(
        comm,
        "preparing the brick",
        guarded(|| Ok(Scene::new_brick(&brick, t, params, width, height, &frame))),
    )?;
    let g = comm
        .all_max(&[scene.owned_gradient_max()])
        .map_err(comm_err("reducing the gradient normaliser"))?;
    scene.set_gradient_normaliser(g[0]);
    let prepare_s = t_prep.elapsed().as_secs_f64();
    let voxels = brick.voxel_count();
    drop(brick);
    Ok(Rank {
        decomposition,
        scene,
        width,
        height,
        voxels,
        read_s,
        prepare_s,
        notes: header.note.into_iter().collect(),
        name: header.name,
    })
}

/// The least and greatest finite values in data units of the voxels [lo, hi) of `v`, over its
/// timesteps ((+∞, −∞) where there are none).
fn owned_range(v: &Volume, lo: [usize; 3], hi: [usize; 3]) -> (f64, f64) {
    let (mut a, mut b) = (f64::INFINITY, f64::NEG_INFINITY);
    let n = v.voxel_count();
    for t in 0..v.timesteps {
        for z in lo[2]..hi[2] {
            for y in lo[1]..hi[1] {
                for x in lo[0]..hi[0] {
                    let raw = v.data.get_f64(t * n + v.index(x, y, z));
                    if raw.is_finite() {
                        let d = v.to_data_units(raw);
                        a = a.min(d);
                        b = b.max(d);
                    }
                }
            }
        }
    }
    (a, b)
}

impl Rank {
    /// Moves the camera (turntables): the brick stays, the view-dependent fields follow.
    pub fn set_camera(&mut self, camera: &Camera) {
        self.scene.set_camera(camera, self.width, self.height);
    }

    /// Renders this rank's partial image, composites it with the others' and gathers the frame
    /// at rank 0.
    pub fn frame(&self, comm: &dyn Comm) -> Result<Frame, DistributedError> {
        let (w, h) = (self.width, self.height);
        // This rank's own time, before the agreement waits for the others.
        let (partial, render_s) = agree(
            comm,
            "rendering",
            guarded(|| {
                let t0 = std::time::Instant::now();
                let p = (0..w * h)
                    .into_par_iter()
                    .map(|i| self.scene.partial(i % w, i / w, w, h).map(|x| x as f32))
                    .collect::<Vec<_>>();
                Ok((p, t0.elapsed().as_secs_f64()))
            }),
        )?;
        let s = &self.scene;
        let view = s.view();
        let eye = s.voxel_coords_of(view.eye);
        let perspective = view.projection == crate::render::params::Projection::Perspective;
        let order = |i: usize| {
            let split = &self.decomposition.splits[comm.rank()][i];
            let e = perspective.then_some(eye[split.axis]);
            kd::front_to_back(split, e, view.forward[split.axis])
        };
        let model = s.params.optics.model;
        let (pixels, traffic) = agree(
            comm,
            "compositing",
            composite::composite(comm, &self.decomposition, model, order, w, h, partial),
        )?;
        let image = pixels.map(|p| Image {
            width: w,
            height: h,
            pixels: p.into_par_iter().map(|q| s.finish(q.map(f64::from))).collect(),
        });
        Ok(Frame {
            image,
            render_s,
            traffic,
        })
    }
}

/// Renders timestep `t` of `source` on `n` ranks as threads of this process: the distributed
/// algorithm without MPI (tests; a machine without MPI).
pub fn render_threads(
    n: usize,
    source: &Source,
    params: &RenderParams,
    t: usize,
    width: usize,
    height: usize,
) -> Result<Image, DistributedError> {
    let results = Threads::run(n.max(1), |c| {
        let rank = prepare(c, source, params, t, width, height)?;
        rank.frame(c).map(|f| f.image)
    });
    let first = results.into_iter().next().expect("one rank at least");
    first?.ok_or_else(|| comm_err("gathering")("rank 0 gathered no image".into()))
}
