//! File readers, one module per format, and the helpers they share: checked voxel counts, sample
//! reading that refuses to allocate more than a file can hold, and decompression.

pub mod dicom;
pub mod metaimage;
pub mod nifti;
pub mod nrrd;
pub mod raw;
pub mod region;
pub mod slc;
pub mod stack;
pub mod vti;
pub mod vtk;
pub mod vtkjs;

use super::{Endian, VolumeError, VoxelData, VoxelType};
use std::io::Read;
use std::path::Path;

/// The largest ratio of inflated to deflated size that deflate can reach (RFC 1951 worst case is
/// 1032:1); a compressed stream claiming more than this is lying about its size.
pub const MAX_DEFLATE_RATIO: u64 = 1032;

/// Checks the header's dimensions: each at least 1, and the product representable.
/// Returns the number of samples.
pub fn checked_count(path: &Path, field: &str, dims: &[usize]) -> Result<usize, VolumeError> {
    let mut n: usize = 1;
    for &d in dims {
        if d == 0 {
            return Err(VolumeError::field(path, field, "every size ≥ 1", format!("{dims:?}")));
        }
        n = n
            .checked_mul(d)
            .ok_or_else(|| VolumeError::field(path, field, "a voxel count that fits in memory", format!("{dims:?}")))?;
    }
    Ok(n)
}

/// Bytes needed for `n` samples of `ty`, with overflow checked.
pub fn checked_bytes(path: &Path, field: &str, n: usize, ty: VoxelType) -> Result<u64, VolumeError> {
    (n as u64)
        .checked_mul(ty.size() as u64)
        .ok_or_else(|| VolumeError::field(path, field, "a byte count that fits in 64 bits", n))
}

/// Length of a file in bytes.
pub fn file_len(path: &Path) -> Result<u64, VolumeError> {
    std::fs::metadata(path)
        .map(|m| m.len())
        .map_err(|e| VolumeError::io(path, e))
}

pub fn open(path: &Path) -> Result<std::fs::File, VolumeError> {
    std::fs::File::open(path).map_err(|e| VolumeError::io(path, e))
}

pub fn read_all(path: &Path) -> Result<Vec<u8>, VolumeError> {
    std::fs::read(path).map_err(|e| VolumeError::io(path, e))
}

/// Allocates `n` zeroed samples, as an error (not an abort) when memory is short.
pub fn alloc(path: &Path, ty: VoxelType, n: usize) -> Result<VoxelData, VolumeError> {
    VoxelData::zeroed(ty, n).map_err(|_| VolumeError::OutOfMemory {
        path: path.to_path_buf(),
        bytes: n as u128 * ty.size() as u128,
    })
}

/// How the sample bytes of a file are encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Encoding {
    Raw,
    /// gzip (RFC 1952) stream.
    Gzip,
    /// zlib (RFC 1950) stream.
    Zlib,
    /// The reader already inflates a compressed file of `available` bytes (a `.nii.gz`).
    Inflating,
}

/// The bytes `n` samples of `ty` take, once checked against what the file can hold: `available`
/// bytes, or what a compressed stream of that many bytes can inflate to.
fn check_fits(
    path: &Path,
    size_field: &str,
    ty: VoxelType,
    n: usize,
    available: u64,
    encoding: Encoding,
) -> Result<u64, VolumeError> {
    let need = checked_bytes(path, size_field, n, ty)?;
    let bound = match encoding {
        Encoding::Raw => available,
        Encoding::Gzip | Encoding::Zlib | Encoding::Inflating => {
            available.saturating_mul(MAX_DEFLATE_RATIO).saturating_add(1024)
        }
    };
    if need > bound {
        return Err(match encoding {
            Encoding::Raw => VolumeError::field(
                path,
                size_field,
                format!("{need} bytes of samples ({n} × {})", ty.name()),
                format!("only {available} bytes in the file (truncated, or the header is wrong)"),
            ),
            _ => VolumeError::field(
                path,
                size_field,
                format!("{need} bytes of samples ({n} × {})", ty.name()),
                format!("a compressed stream of {available} bytes, which cannot inflate to more than {bound} bytes"),
            ),
        });
    }
    Ok(need)
}

/// Whether uncompressed samples in native byte order are memory-mapped from their file
/// ([`crate::volume::Samples`]) rather than read into memory: on unless `VOLSTUDIO_MMAP=off`
/// ([`set_mapping`]) or within [`reading_into_memory`].
pub fn mapping() -> bool {
    MAPPING.load(std::sync::atomic::Ordering::Relaxed) && !INTO_MEMORY.with(|c| c.get())
}

static MAPPING: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(true);

thread_local! {
    static INTO_MEMORY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Maps files (the default) or reads them into memory, for the whole process (the CLI and the
/// studio set it from `VOLSTUDIO_MMAP` at start).
pub fn set_mapping(on: bool) {
    MAPPING.store(on, std::sync::atomic::Ordering::Relaxed);
}

/// Runs `f` with every file it reads on this thread read into memory, not mapped.
pub fn reading_into_memory<R>(f: impl FnOnce() -> R) -> R {
    struct Reset(bool);
    impl Drop for Reset {
        fn drop(&mut self) {
            INTO_MEMORY.with(|c| c.set(self.0));
        }
    }
    let _reset = Reset(INTO_MEMORY.with(|c| c.replace(true)));
    f()
}

/// Reads `n` samples of `ty` from `reader` (positioned at the first sample byte), where the file
/// offers `available` bytes from there on (compressed bytes for a compressed encoding). Checks the
/// size before allocating; converts to native byte order. With `exact`, data left over after the
/// samples is an error (the header lies about the dims).
#[allow(clippy::too_many_arguments)]
pub fn read_samples<R: Read>(
    path: &Path,
    size_field: &str,
    reader: R,
    available: u64,
    ty: VoxelType,
    n: usize,
    endian: Endian,
    encoding: Encoding,
    exact: bool,
) -> Result<VoxelData, VolumeError> {
    if region::active() {
        return region::samples(path, size_field, reader, available, ty, n, endian, encoding);
    }
    let source = region::take_source(path);
    let need = check_fits(path, size_field, ty, n, available, encoding)?;
    if let Some(offset) = source.filter(|_| encoding == Encoding::Raw && mapping()) {
        let native = endian == Endian::native() || ty.size() == 1;
        if native && (!exact || available == need) {
            let file = open(path)?;
            if let Some(d) = VoxelData::map(&file, offset, ty, n) {
                return Ok(d);
            }
        }
    }
    let mut data = alloc(path, ty, n)?;
    let truncated = |got: u64| {
        VolumeError::field(
            path,
            size_field,
            format!("{need} bytes of samples ({n} × {})", ty.name()),
            format!("the data ends after {got} bytes (truncated file, or the header is wrong)"),
        )
    };
    let corrupt = |e: std::io::Error| corrupt_stream(path, encoding, e);
    {
        let buf = data.as_bytes_mut();
        let mut fill = |r: &mut dyn Read| -> Result<(), VolumeError> {
            let mut got = 0usize;
            while got < buf.len() {
                match r.read(&mut buf[got..]) {
                    Ok(0) => return Err(truncated(got as u64)),
                    Ok(k) => got += k,
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                    Err(e) if encoding == Encoding::Raw => return Err(VolumeError::io(path, e)),
                    Err(e) => return Err(corrupt(e)),
                }
            }
            if encoding != Encoding::Raw {
                // Read a compressed stream to its end: only there are its checksum (gzip CRC-32 and
                // ISIZE, zlib Adler-32) and what follows it checked.
                let surplus = std::io::copy(r, &mut std::io::sink()).map_err(corrupt)?;
                if exact && surplus > 0 {
                    return Err(VolumeError::field(
                        path,
                        size_field,
                        format!("exactly {need} bytes of samples ({n} × {})", ty.name()),
                        format!("{surplus} bytes more than that in the stream (the header is wrong)"),
                    ));
                }
            } else if exact {
                let mut one = [0u8; 1];
                match r.read(&mut one) {
                    Ok(0) => {}
                    Ok(_) => {
                        return Err(VolumeError::field(
                            path,
                            size_field,
                            format!("exactly {need} bytes of samples ({n} × {})", ty.name()),
                            "more data than that (the header is wrong)",
                        ))
                    }
                    Err(e) => return Err(VolumeError::io(path, e)),
                }
            }
            Ok(())
        };
        match encoding {
            Encoding::Raw => fill(&mut std::io::BufReader::with_capacity(1 << 20, reader).take(available))?,
            Encoding::Inflating => fill(&mut { reader })?,
            Encoding::Gzip => {
                let r = std::io::BufReader::with_capacity(1 << 20, reader.take(available));
                let mut d = Gunzip::new(r);
                fill(&mut d)?
            }
            Encoding::Zlib => {
                let r = std::io::BufReader::with_capacity(1 << 20, reader.take(available));
                let mut d = flate2::bufread::ZlibDecoder::new(r);
                fill(&mut d)?;
                // A zlib stream ends with its Adler-32; bytes after it are not part of the image.
                let mut rest = d.into_inner();
                let trailing = std::io::copy(&mut rest, &mut std::io::sink()).map_err(|e| VolumeError::io(path, e))?;
                if trailing > 0 {
                    return Err(VolumeError::invalid(
                        path,
                        format!("{trailing} bytes follow the end of the zlib stream (a damaged or concatenated file)"),
                    ));
                }
            }
        }
    }
    data.fix_endian(endian);
    Ok(data)
}

/// Bytes after the last gzip member that do not start another.
#[derive(Debug)]
struct TrailingData(u64);

impl std::fmt::Display for TrailingData {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} bytes follow the end of the gzip stream (a damaged or padded file)",
            self.0
        )
    }
}

impl std::error::Error for TrailingData {}

/// A gzip stream: members back to back (RFC 1952 §2.2), each verified against its CRC-32 and
/// length when read to its end. Data after the last member that is not another member is an
/// error, not silently ignored.
pub struct Gunzip<R: std::io::BufRead> {
    member: Option<flate2::bufread::GzDecoder<R>>,
}

impl<R: std::io::BufRead> Gunzip<R> {
    pub fn new(r: R) -> Self {
        Gunzip {
            member: Some(flate2::bufread::GzDecoder::new(r)),
        }
    }
}

impl<R: std::io::BufRead> Read for Gunzip<R> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        loop {
            let Some(d) = self.member.as_mut() else { return Ok(0) };
            let k = d.read(buf)?;
            if k > 0 || buf.is_empty() {
                return Ok(k);
            }
            let Some(mut r) = self.member.take().map(|d| d.into_inner()) else {
                return Ok(0);
            };
            let rest = r.fill_buf()?;
            if rest.is_empty() {
                return Ok(0);
            }
            if rest[0] == 0x1f {
                self.member = Some(flate2::bufread::GzDecoder::new(r));
                continue;
            }
            let mut trailing = 0u64;
            loop {
                let n = r.fill_buf()?.len();
                if n == 0 {
                    break;
                }
                trailing += n as u64;
                r.consume(n);
            }
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidData,
                TrailingData(trailing),
            ));
        }
    }
}

/// The error for a compressed stream that does not decode: its data or its checksum is damaged.
pub fn corrupt_stream(path: &Path, encoding: Encoding, e: std::io::Error) -> VolumeError {
    if let Some(t) = e.get_ref().and_then(|x| x.downcast_ref::<TrailingData>()) {
        return VolumeError::invalid(path, t.to_string());
    }
    let (what, check) = match encoding {
        Encoding::Gzip | Encoding::Inflating => ("gzip", "CRC-32 and length"),
        Encoding::Zlib => ("zlib", "Adler-32"),
        Encoding::Raw => return VolumeError::io(path, e),
    };
    let e = if e.kind() == std::io::ErrorKind::UnexpectedEof {
        "the stream ends early (truncated)".to_string()
    } else {
        e.to_string()
    };
    VolumeError::invalid(
        path,
        format!("the {what} stream is damaged: its data or its checksum ({check}) does not verify: {e}"),
    )
}

/// Parses whitespace-separated numbers of a header field.
pub fn parse_numbers<T: std::str::FromStr>(path: &Path, field: &str, value: &str) -> Result<Vec<T>, VolumeError> {
    value
        .split(|c: char| c.is_whitespace() || c == ',' || c == '\\')
        .filter(|s| !s.is_empty())
        .map(|s| {
            s.parse::<T>()
                .map_err(|_| VolumeError::field(path, field, "numbers", value.trim()))
        })
        .collect()
}

/// Parses exactly `k` numbers.
pub fn parse_n<T: std::str::FromStr + Copy>(
    path: &Path,
    field: &str,
    value: &str,
    k: usize,
) -> Result<Vec<T>, VolumeError> {
    let v = parse_numbers::<T>(path, field, value)?;
    if v.len() != k {
        return Err(VolumeError::field(
            path,
            field,
            format!("{k} numbers"),
            format!("{:?}", value.trim()),
        ));
    }
    Ok(v)
}

/// Checks that spacings are finite and positive; returns them as absolute values with the signs
/// (a negative spacing flips its axis).
pub fn check_spacing(path: &Path, field: &str, s: &[f64]) -> Result<[f64; 3], VolumeError> {
    let mut out = [1.0; 3];
    for (a, &v) in s.iter().take(3).enumerate() {
        if !v.is_finite() || v == 0.0 {
            return Err(VolumeError::field(
                path,
                field,
                "finite non-zero spacings",
                format!("{s:?}"),
            ));
        }
        out[a] = v.abs();
    }
    Ok(out)
}

/// Normalises a direction vector; `None` if it is zero or not finite.
pub fn unit(v: [f64; 3]) -> Option<[f64; 3]> {
    let v = glam::DVec3::from(v);
    let n = v.length();
    (n.is_finite() && n > 0.0).then(|| (v / n).to_array())
}

/// LPS (DICOM, ITK, NRRD `left-posterior-superior`) to RAS: negate x and y.
pub fn lps_to_ras(v: [f64; 3]) -> [f64; 3] {
    [-v[0], -v[1], v[2]]
}

/// Sorts paths by the numbers in their file names (`CThead.2` before `CThead.10`), then by name.
pub fn sort_numerically(paths: &mut [std::path::PathBuf]) {
    fn key(p: &Path) -> (Vec<u64>, String) {
        let name = p
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let mut nums = Vec::new();
        let mut cur: Option<u64> = None;
        for c in name.chars() {
            if let Some(d) = c.to_digit(10) {
                cur = Some(cur.unwrap_or(0).saturating_mul(10).saturating_add(d as u64));
            } else if let Some(n) = cur.take() {
                nums.push(n);
            }
        }
        if let Some(n) = cur {
            nums.push(n);
        }
        // The prefix without digits groups files of one series together.
        let prefix: String = name.chars().filter(|c| !c.is_ascii_digit()).collect();
        let mut k = vec![];
        k.extend(nums);
        (k, prefix)
    }
    paths.sort_by(|a, b| {
        let (na, pa) = key(a);
        let (nb, pb) = key(b);
        pa.cmp(&pb).then(na.cmp(&nb)).then(a.cmp(b))
    });
}

/// Reorders samples stored with axes of sizes `sizes` (first fastest) so that new axis `k` is old
/// axis `order[k]` (the new first axis varies fastest).
pub fn permute_axes(data: VoxelData, sizes: [usize; 4], order: [usize; 4]) -> VoxelData {
    if order == [0, 1, 2, 3] {
        return data;
    }
    let mut stride = [1usize; 4];
    for a in 1..4 {
        stride[a] = stride[a - 1] * sizes[a - 1];
    }
    let ns = order.map(|a| sizes[a]);
    let st = order.map(|a| stride[a]);
    crate::with_samples!(&data, v => {
        let mut out = Vec::with_capacity(v.len());
        for l in 0..ns[3] {
            for k in 0..ns[2] {
                for j in 0..ns[1] {
                    let base = l * st[3] + k * st[2] + j * st[1];
                    for i in 0..ns[0] {
                        out.push(v[base + i * st[0]]);
                    }
                }
            }
        }
        VoxelData::from_vec(out)
    })
}

/// Parses ASCII samples (whitespace or comma separated) into `n` samples of `ty`.
pub fn parse_ascii_samples(
    path: &Path,
    field: &str,
    text: &str,
    ty: VoxelType,
    n: usize,
) -> Result<VoxelData, VolumeError> {
    fn p<T: std::str::FromStr>(
        path: &Path,
        field: &str,
        it: &mut dyn Iterator<Item = &str>,
        n: usize,
    ) -> Result<Vec<T>, VolumeError> {
        let mut out = Vec::new();
        out.try_reserve_exact(n).map_err(|_| VolumeError::OutOfMemory {
            path: path.into(),
            bytes: n as u128,
        })?;
        for tok in it.take(n) {
            out.push(
                tok.parse::<T>()
                    .map_err(|_| VolumeError::field(path, field, "a number", tok))?,
            );
        }
        if out.len() != n {
            return Err(VolumeError::field(
                path,
                field,
                format!("{n} ASCII samples"),
                format!("{} samples (truncated)", out.len()),
            ));
        }
        Ok(out)
    }
    let mut it = text
        .split(|c: char| c.is_whitespace() || c == ',')
        .filter(|s| !s.is_empty());
    // Cheap upper bound first: each sample needs at least two bytes (a digit and a separator).
    if (text.len() as u64).div_ceil(2) < n as u64 {
        return Err(VolumeError::field(
            path,
            field,
            format!("{n} ASCII samples"),
            format!("only {} bytes of text", text.len()),
        ));
    }
    let it = &mut it as &mut dyn Iterator<Item = &str>;
    Ok(match ty {
        VoxelType::U8 => VoxelData::U8(p(path, field, it, n)?.into()),
        VoxelType::I8 => VoxelData::I8(p(path, field, it, n)?.into()),
        VoxelType::U16 => VoxelData::U16(p(path, field, it, n)?.into()),
        VoxelType::I16 => VoxelData::I16(p(path, field, it, n)?.into()),
        VoxelType::U32 => VoxelData::U32(p(path, field, it, n)?.into()),
        VoxelType::I32 => VoxelData::I32(p(path, field, it, n)?.into()),
        VoxelType::F32 => VoxelData::F32(p(path, field, it, n)?.into()),
        VoxelType::F64 => VoxelData::F64(p(path, field, it, n)?.into()),
    })
}

/// Allocates `n` samples after checking that the source can hold them (`bound` bytes at most).
pub fn alloc_checked(path: &Path, ty: VoxelType, n: usize, bound: u64) -> Result<VoxelData, VolumeError> {
    let need = checked_bytes(path, "size", n, ty)?;
    if need > bound {
        return Err(VolumeError::field(
            path,
            "size",
            format!("{need} bytes of samples ({n} × {})", ty.name()),
            format!("a source that can hold at most {bound} bytes"),
        ));
    }
    alloc(path, ty, n)
}
