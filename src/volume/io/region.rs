//! Reading a box of a volume file rather than all of it: one rank's brick of a distributed
//! render (`crate::distributed`). The raw, NRRD, MetaImage and NIfTI readers parse their headers
//! as always; where a region is asked for, the samples they would read are read only over the
//! region (uncompressed: the region's rows, each read where it lies in the file; compressed: the
//! stream inflated to its end, as its checksum needs, keeping the region's rows), and the volume
//! they return is the region with the file's geometry. A layout the region reader does not cover
//! (several data files, permuted axes, text samples, another format) is refused with
//! [`NOT_REGIONAL`] in the message, and the caller reads the whole file.
//!
//! The request travels in a thread-local, set for the duration of one reader call, so that the
//! readers keep one code path for whole and region reads.

use super::{corrupt_stream, Encoding, Gunzip};
use crate::volume::{Endian, Volume, VolumeError, VoxelData, VoxelType};
use std::cell::RefCell;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Marks the refusal of a layout the region reader does not cover.
pub const NOT_REGIONAL: &str = "no region read for this layout";

#[derive(Clone, Debug)]
struct Request {
    lo: [usize; 3],
    hi: [usize; 3],
    /// The file's sample grid (x, y, z, t; x fastest), as its reader announced it.
    layout: Option<[usize; 4]>,
    /// Where uncompressed samples start in which file.
    at: Option<(PathBuf, u64)>,
    /// Only the header is wanted: no sample is read.
    probe: bool,
}

thread_local! {
    static REQUEST: RefCell<Option<Request>> = const { RefCell::new(None) };
}

/// What a region read gives: the region (all timesteps) and the whole file's grid.
#[derive(Debug)]
pub struct RegionRead {
    pub volume: Volume,
    /// The whole file's samples per axis and its timesteps.
    pub dims: [usize; 3],
    pub timesteps: usize,
}

/// Runs `read` (a reader's whole-file function) for the voxels [lo, hi) of the file's grid,
/// clamped to it. The volume returned has the region's dims and its first voxel's origin.
pub fn read(
    lo: [usize; 3],
    hi: [usize; 3],
    read: impl FnOnce() -> Result<Volume, VolumeError>,
) -> Result<RegionRead, VolumeError> {
    request(lo, hi, false, read)
}

/// The file's header without its samples: a volume of one voxel (per timestep, value 0) with
/// the file's geometry, and the file's grid.
pub fn probe(read: impl FnOnce() -> Result<Volume, VolumeError>) -> Result<RegionRead, VolumeError> {
    request([0; 3], [1; 3], true, read)
}

fn request(
    lo: [usize; 3],
    hi: [usize; 3],
    probe: bool,
    read: impl FnOnce() -> Result<Volume, VolumeError>,
) -> Result<RegionRead, VolumeError> {
    struct Reset;
    impl Drop for Reset {
        fn drop(&mut self) {
            REQUEST.with(|r| *r.borrow_mut() = None);
        }
    }
    REQUEST.with(|r| {
        *r.borrow_mut() = Some(Request {
            lo,
            hi,
            layout: None,
            at: None,
            probe,
        })
    });
    let _reset = Reset;
    let mut volume = read()?;
    let req = REQUEST.with(|r| r.borrow().clone()).expect("set above");
    let Some(l) = req.layout else {
        return Err(VolumeError::unsupported(
            &volume.name,
            NOT_REGIONAL,
            "the reader read no samples",
        ));
    };
    let (a, _) = clamp(&req, l);
    // The region's first voxel.
    for (k, &ak) in a.iter().enumerate() {
        for c in 0..3 {
            volume.origin[c] += volume.axes[k][c] * volume.spacing[k] * ak as f64;
        }
    }
    Ok(RegionRead {
        volume,
        dims: [l[0], l[1], l[2]],
        timesteps: l[3],
    })
}

fn clamp(req: &Request, l: [usize; 4]) -> ([usize; 3], [usize; 3]) {
    let hi = [0, 1, 2].map(|k| req.hi[k].min(l[k]).max(1));
    let lo = [0, 1, 2].map(|k| req.lo[k].min(hi[k] - 1));
    (lo, hi)
}

/// Whether a region is being read (the readers refuse what they cannot read by region).
pub(super) fn active() -> bool {
    REQUEST.with(|r| r.borrow().is_some())
}

/// The refusal of a layout the region reader does not cover.
pub(super) fn refuse(path: &Path, what: &str) -> VolumeError {
    VolumeError::unsupported(path, NOT_REGIONAL, what)
}

/// A reader announces the grid of the samples it is about to read (x fastest), and, for
/// uncompressed samples, the file and byte offset where they start.
pub(super) fn layout(dims: [usize; 3], t: usize, at: Option<(&Path, u64)>) {
    if let Some((p, o)) = at {
        SOURCE.with(|s| *s.borrow_mut() = Some((p.to_path_buf(), o)));
    }
    REQUEST.with(|r| {
        if let Some(q) = r.borrow_mut().as_mut() {
            q.layout = Some([dims[0], dims[1], dims[2], t]);
            q.at = at.map(|(p, o)| (p.to_path_buf(), o));
        }
    })
}

thread_local! {
    /// The file and offset of the uncompressed samples a reader is about to read, for
    /// [`super::read_samples`] to map them (region request or not).
    static SOURCE: RefCell<Option<(PathBuf, u64)>> = const { RefCell::new(None) };
}

/// Where the samples `read_samples` is about to read from `path` start, where the reader said so.
pub(super) fn take_source(path: &Path) -> Option<u64> {
    SOURCE
        .with(|s| s.borrow_mut().take())
        .filter(|(p, _)| p == path)
        .map(|(_, o)| o)
}

/// A reader says where its uncompressed samples start, once it knows.
pub(super) fn at(path: &Path, offset: u64) {
    SOURCE.with(|s| *s.borrow_mut() = Some((path.to_path_buf(), offset)));
    REQUEST.with(|r| {
        if let Some(q) = r.borrow_mut().as_mut() {
            q.at = Some((path.to_path_buf(), offset));
        }
    })
}

/// The dims of the volume a reader returns: the region's where one is read.
pub(super) fn dims(dims: [usize; 3]) -> [usize; 3] {
    REQUEST.with(|r| match r.borrow().as_ref() {
        Some(q) => {
            let l = q.layout.unwrap_or([dims[0], dims[1], dims[2], 1]);
            let (a, b) = clamp(q, l);
            [0, 1, 2].map(|k| b[k] - a[k])
        }
        None => dims,
    })
}

/// In place of [`super::read_samples`] while a region is read ([`active`]): the region's
/// samples of the `n` the reader asked for.
#[allow(clippy::too_many_arguments)]
pub(super) fn samples<R: Read>(
    path: &Path,
    size_field: &str,
    reader: R,
    available: u64,
    ty: VoxelType,
    n: usize,
    endian: Endian,
    encoding: Encoding,
) -> Result<VoxelData, VolumeError> {
    let req = REQUEST.with(|r| r.borrow().clone()).expect("a region is being read");
    {
        let Some(l) = req.layout.filter(|l| l.iter().product::<usize>() == n) else {
            return Err(refuse(path, "samples split over several files or not on one grid"));
        };
        let (lo, hi) = clamp(&req, l);
        let size = ty.size();
        let need = super::check_fits(path, size_field, ty, n, available, encoding)?;
        let row = (hi[0] - lo[0]) * size;
        let rows = (hi[1] - lo[1]) * (hi[2] - lo[2]) * l[3];
        let mut data = super::alloc(path, ty, rows * (hi[0] - lo[0]))?;
        if req.probe {
            return Ok(data);
        }
        let truncated = || {
            VolumeError::field(
                path,
                size_field,
                format!("{need} bytes of samples ({n} × {})", ty.name()),
                "the data ends early (truncated file, or the header is wrong)",
            )
        };
        // Byte offsets of the region's rows in the sample stream, in stream order.
        let offsets = (0..l[3]).flat_map(|t| {
            (lo[2]..hi[2]).flat_map(move |z| {
                (lo[1]..hi[1]).map(move |y| (((t * l[2] + z) * l[1] + y) * l[0] + lo[0]) as u64 * size as u64)
            })
        });
        let out = data.as_bytes_mut();
        match (encoding, &req.at) {
            (Encoding::Raw, Some((file, start))) => {
                let mut f = super::open(file)?;
                for (i, off) in offsets.enumerate() {
                    f.seek(SeekFrom::Start(start + off))
                        .map_err(|e| VolumeError::io(file, e))?;
                    f.read_exact(&mut out[i * row..(i + 1) * row])
                        .map_err(|e| match e.kind() {
                            std::io::ErrorKind::UnexpectedEof => truncated(),
                            _ => VolumeError::io(file, e),
                        })?;
                }
            }
            (Encoding::Raw, None) => return Err(refuse(path, "uncompressed samples at no known offset")),
            _ => {
                let corrupt = |e: std::io::Error| corrupt_stream(path, encoding, e);
                let mut r: Box<dyn Read> = match encoding {
                    Encoding::Inflating | Encoding::Raw => Box::new(reader),
                    Encoding::Gzip => Box::new(Gunzip::new(std::io::BufReader::with_capacity(
                        1 << 20,
                        reader.take(available),
                    ))),
                    Encoding::Zlib => Box::new(flate2::bufread::ZlibDecoder::new(std::io::BufReader::with_capacity(
                        1 << 20,
                        reader.take(available),
                    ))),
                };
                let mut at = 0u64;
                for (i, off) in offsets.enumerate() {
                    let skip = std::io::copy(&mut (&mut r).take(off - at), &mut std::io::sink()).map_err(corrupt)?;
                    if skip < off - at {
                        return Err(truncated());
                    }
                    r.read_exact(&mut out[i * row..(i + 1) * row])
                        .map_err(|e| match e.kind() {
                            std::io::ErrorKind::UnexpectedEof => truncated(),
                            _ => corrupt(e),
                        })?;
                    at = off + row as u64;
                }
                // To the stream's end, where its checksum is checked.
                std::io::copy(&mut r, &mut std::io::sink()).map_err(corrupt)?;
            }
        }
        data.fix_endian(endian);
        Ok(data)
    }
}
