//! Where a rank's brick comes from: a phantom generated over the brick alone, a file read over
//! the brick alone (raw, NRRD, MetaImage, NIfTI: `volume::io::region`), or, for what has no
//! region reader (DICOM series, slice stacks, VTK files, permuted NRRD axes), the whole volume
//! read and cut, which the rank's notes say.

use crate::volume::{self, io::region, LoadOptions, Volume, VoxelData};
use std::sync::Arc;

/// A volume to render distributed.
#[derive(Clone, Debug)]
pub enum Source {
    /// A built-in phantom `synth:NAME:N`.
    Synth { name: String, n: usize },
    /// A VOLUME argument with its load options.
    File { spec: String, options: LoadOptions },
    /// A volume in memory, already in RAS order (tests, one process).
    Whole(Arc<Volume>),
}

/// The whole volume's grid in RAS order, and how the file's grid maps to it.
#[derive(Clone, Debug)]
pub struct Header {
    pub name: String,
    pub dims: [usize; 3],
    pub timesteps: usize,
    pub spacing: [f64; 3],
    /// RAS axis w is the file's axis perm[w], reversed where flip[w].
    perm: [usize; 3],
    flip: [bool; 3],
    file_dims: [usize; 3],
    /// The whole volume, where it had to be read whole.
    whole: Option<Arc<Volume>>,
    /// Why, where it had to.
    pub note: Option<String>,
}

impl Source {
    /// The source for a VOLUME argument.
    pub fn new(spec: &str, options: &LoadOptions) -> Result<Source, volume::VolumeError> {
        Ok(match spec.strip_prefix("synth:") {
            Some(rest) => {
                let (name, n) = volume::synth::parse_spec(rest)?;
                Source::Synth { name: name.into(), n }
            }
            None => Source::File {
                spec: spec.into(),
                options: options.clone(),
            },
        })
    }

    /// Reads the header (the whole volume where there is no region reader).
    pub fn header(&self) -> Result<Header, String> {
        let whole = |v: Arc<Volume>, note: Option<String>| Header {
            name: v.name.clone(),
            dims: v.dims,
            timesteps: v.timesteps,
            spacing: v.spacing,
            perm: [0, 1, 2],
            flip: [false; 3],
            file_dims: v.dims,
            whole: Some(v),
            note,
        };
        match self {
            Source::Whole(v) => Ok(whole(v.clone(), None)),
            Source::Synth { name, n } => {
                let v = volume::synth::generate_region(name, *n, [0; 3], [1; 3]).ok_or("unknown phantom")?;
                Ok(Header {
                    name: v.name.clone(),
                    dims: [*n; 3],
                    timesteps: 1,
                    spacing: v.spacing,
                    perm: [0, 1, 2],
                    flip: [false; 3],
                    file_dims: [*n; 3],
                    whole: None,
                    note: None,
                })
            }
            Source::File { spec, options } => {
                let read_whole = |why: String| -> Result<Header, String> {
                    let v = volume::load(spec, options)
                        .map_err(|e| e.to_string())?
                        .reoriented_to_ras();
                    Ok(whole(
                        Arc::new(v),
                        Some(format!("every rank read all of {spec}: {why}")),
                    ))
                };
                if !volume::regional(spec, options) {
                    return read_whole("the format has no region reader".into());
                }
                match region::probe(|| volume::read_one(spec, options)) {
                    Ok(p) => {
                        let (perm, flip) = p.volume.ras_permutation();
                        Ok(Header {
                            name: p.volume.name.clone(),
                            dims: perm.map(|a| p.dims[a]),
                            timesteps: p.timesteps,
                            spacing: perm.map(|a| p.volume.spacing[a]),
                            perm,
                            flip,
                            file_dims: p.dims,
                            whole: None,
                            note: None,
                        })
                    }
                    Err(e) if e.to_string().contains(region::NOT_REGIONAL) => read_whole(e.to_string()),
                    Err(e) => Err(e.to_string()),
                }
            }
        }
    }

    /// The voxels [lo, hi) of the RAS grid, all timesteps, with their geometry.
    pub fn read_brick(&self, h: &Header, lo: [usize; 3], hi: [usize; 3]) -> Result<Volume, String> {
        if let Some(v) = &h.whole {
            return Ok(crop(v, lo, hi));
        }
        match self {
            Source::Synth { name, n } => {
                volume::synth::generate_region(name, *n, lo, hi).ok_or("unknown phantom".into())
            }
            Source::File { spec, options } => {
                let (mut flo, mut fhi) = ([0; 3], [0; 3]);
                for w in 0..3 {
                    let a = h.perm[w];
                    let n = h.file_dims[a];
                    (flo[a], fhi[a]) = if h.flip[w] {
                        (n - hi[w], n - lo[w])
                    } else {
                        (lo[w], hi[w])
                    };
                }
                let r = region::read(flo, fhi, || volume::read_one(spec, options)).map_err(|e| e.to_string())?;
                Ok(r.volume.reoriented_to_ras())
            }
            Source::Whole(v) => Ok(crop(v, lo, hi)),
        }
    }
}

/// The voxels [lo, hi) of timestep `t` of `v` alone (a volume of one timestep), with the origin
/// at the first; the pages of `v`'s mapped samples it read are let go (one process rendering
/// the bricks in turn, `super::serial`, so that only one brick's samples stay resident).
pub(crate) fn crop_timestep(v: &Volume, t: usize, lo: [usize; 3], hi: [usize; 3]) -> Volume {
    let (n, slab) = (v.voxel_count(), v.dims[0] * v.dims[1]);
    let out = crop_of(v, t..t + 1, lo, hi);
    v.data.release(t * n + lo[2] * slab..t * n + hi[2] * slab);
    out
}

/// The voxels [lo, hi) of every timestep of `v`, with the origin at the first.
fn crop(v: &Volume, lo: [usize; 3], hi: [usize; 3]) -> Volume {
    crop_of(v, 0..v.timesteps, lo, hi)
}

/// The voxels [lo, hi) of timesteps `ts` of `v`, with the origin at the first voxel.
fn crop_of(v: &Volume, ts: std::ops::Range<usize>, lo: [usize; 3], hi: [usize; 3]) -> Volume {
    let d = [0, 1, 2].map(|k| hi[k] - lo[k]);
    let n = v.voxel_count();
    let data = crate::with_samples!(&v.data, s => {
        let mut out = Vec::with_capacity(d[0] * d[1] * d[2] * ts.len());
        for t in ts.clone() {
            for z in lo[2]..hi[2] {
                for y in lo[1]..hi[1] {
                    let a = t * n + v.index(lo[0], y, z);
                    out.extend_from_slice(&s[a..a + d[0]]);
                }
            }
        }
        VoxelData::from_vec(out)
    });
    let mut origin = v.origin;
    for (k, &l) in lo.iter().enumerate() {
        for (c, o) in origin.iter_mut().enumerate() {
            *o += v.axes[k][c] * v.spacing[k] * l as f64;
        }
    }
    Volume {
        name: v.name.clone(),
        dims: d,
        timesteps: ts.len(),
        spacing: v.spacing,
        origin,
        axes: v.axes,
        value_scale: v.value_scale,
        value_offset: v.value_offset,
        value_unit: v.value_unit.clone(),
        spacing_unit: v.spacing_unit.clone(),
        time_step_s: v.time_step_s,
        data,
        stats: v.stats,
        notes: Vec::new(),
    }
}
