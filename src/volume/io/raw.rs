//! Headerless raw volumes: one file (x, y, z[, t]) or a stack of numbered slice files, described by
//! [`RawOptions`]; and Voreen `.dat` headers, which describe a raw file beside them.

use super::{check_spacing, checked_count, file_len, open, read_samples, Encoding};
use crate::volume::{Endian, RawOptions, Volume, VolumeError, VoxelData, VoxelType};
use std::io::{Seek, SeekFrom};
use std::path::{Path, PathBuf};

/// Reads one raw file holding X·Y·Z(·T) samples after `skip` bytes.
pub fn read_file(path: &Path, opt: &RawOptions) -> Result<Volume, VolumeError> {
    let (dims, t) = match opt.dims.as_slice() {
        [x, y, z] => ([*x, *y, *z], 1),
        [x, y, z, t] => ([*x, *y, *z], *t),
        [x, y] => ([*x, *y, 1], 1),
        d => {
            return Err(VolumeError::field(
                path,
                "--dims",
                "X,Y,Z or X,Y,Z,T for one raw file",
                format!("{d:?}"),
            ))
        }
    };
    let n = checked_count(path, "--dims", &[dims[0], dims[1], dims[2], t])?;
    let len = file_len(path)?;
    let avail = len.checked_sub(opt.skip).ok_or_else(|| {
        VolumeError::field(
            path,
            "--skip",
            format!("at most the file length ({len} bytes)"),
            opt.skip,
        )
    })?;
    let need = n as u64 * opt.voxel_type.size() as u64;
    if avail != need {
        return Err(VolumeError::field(
            path,
            "--dims",
            format!("{need} bytes after the skip ({} × {})", n, opt.voxel_type.name()),
            format!("{avail} bytes (file of {len} bytes, skip {})", opt.skip),
        ));
    }
    let mut f = open(path)?;
    f.seek(SeekFrom::Start(opt.skip))
        .map_err(|e| VolumeError::io(path, e))?;
    super::region::layout(dims, t, Some((path, opt.skip)));
    let data = read_samples(
        path,
        "--dims",
        f,
        avail,
        opt.voxel_type,
        n,
        opt.endian,
        Encoding::Raw,
        true,
    )?;
    finish(path, dims, t, data, opt)
}

/// Reads numbered slice files (already sorted) of X·Y samples each, after `skip` bytes each.
pub fn read_stack(files: &[PathBuf], opt: &RawOptions) -> Result<Volume, VolumeError> {
    let first = files
        .first()
        .ok_or_else(|| VolumeError::invalid("(slice stack)", "no slice files"))?;
    let [x, y] = match opt.dims.as_slice() {
        [x, y] => [*x, *y],
        [x, y, z] if *z == files.len() => [*x, *y],
        d => {
            return Err(VolumeError::field(
                first,
                "--dims",
                format!(
                    "X,Y (or X,Y,{}) for a stack of {} slice files",
                    files.len(),
                    files.len()
                ),
                format!("{d:?}"),
            ))
        }
    };
    let per = checked_count(first, "--dims", &[x, y])?;
    let n = checked_count(first, "--dims", &[x, y, files.len()])?;
    let ty = opt.voxel_type;
    let need = per as u64 * ty.size() as u64;
    // Check every file's size before allocating anything.
    for f in files {
        let len = file_len(f)?;
        if len != need + opt.skip {
            return Err(VolumeError::field(
                f,
                "slice size",
                format!(
                    "{} bytes ({x}×{y} × {} + skip {})",
                    need + opt.skip,
                    ty.name(),
                    opt.skip
                ),
                format!("{len} bytes"),
            ));
        }
    }
    let mut data = super::alloc(first, ty, n)?;
    {
        let bytes = data.as_bytes_mut();
        let chunk = need as usize;
        use rayon::prelude::*;
        bytes
            .par_chunks_mut(chunk)
            .zip(files.par_iter())
            .try_for_each(|(dst, f)| -> Result<(), VolumeError> {
                use std::io::Read;
                let mut h = open(f)?;
                h.seek(SeekFrom::Start(opt.skip)).map_err(|e| VolumeError::io(f, e))?;
                h.read_exact(dst).map_err(|e| VolumeError::io(f, e))
            })?;
    }
    data.fix_endian(opt.endian);
    let dir = first.parent().map(Path::to_path_buf).unwrap_or_default();
    let mut v = finish(&dir, [x, y, files.len()], 1, data, opt)?;
    v.name = stack_name(first);
    Ok(v)
}

fn stack_name(first: &Path) -> String {
    let name = first
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let stem: String = name
        .trim_end_matches(|c: char| c.is_ascii_digit())
        .trim_end_matches(['.', '_', '-'])
        .into();
    if stem.is_empty() {
        first
            .parent()
            .and_then(|p| p.file_name())
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or(name)
    } else {
        stem
    }
}

fn finish(path: &Path, dims: [usize; 3], t: usize, data: VoxelData, opt: &RawOptions) -> Result<Volume, VolumeError> {
    let mut v = Volume::new(display_name(path), super::region::dims(dims), t, data);
    if let Some(s) = opt.spacing {
        v.spacing = check_spacing(path, "--spacing", &s)?;
    }
    Ok(v)
}

pub fn display_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// Reads a Voreen `.dat` header (`ObjectFileName`, `Resolution`, `SliceThickness`, `Format`) and the
/// raw file it names.
pub fn read_voreen_dat(path: &Path) -> Result<Volume, VolumeError> {
    let text = std::fs::read_to_string(path).map_err(|e| VolumeError::io(path, e))?;
    let mut object = None;
    let mut res = None;
    let mut thick = None;
    let mut format = None;
    for line in text.lines() {
        let line = line.trim();
        if line.starts_with('#') || line.is_empty() {
            continue;
        }
        let Some((k, v)) = line.split_once(':') else { continue };
        let v = v.trim();
        match k.trim().to_ascii_lowercase().as_str() {
            "objectfilename" => object = Some(v.to_string()),
            "resolution" => res = Some(super::parse_n::<usize>(path, "Resolution", v, 3)?),
            "slicethickness" => thick = Some(super::parse_n::<f64>(path, "SliceThickness", v, 3)?),
            "format" => format = Some(v.to_string()),
            "objectmodel" if !v.eq_ignore_ascii_case("I") => {
                return Err(VolumeError::field(path, "ObjectModel", "I (one intensity channel)", v))
            }
            _ => {}
        }
    }
    let object = object.ok_or_else(|| VolumeError::field(path, "ObjectFileName", "a raw file name", "nothing"))?;
    let res = res.ok_or_else(|| VolumeError::field(path, "Resolution", "three sizes", "nothing"))?;
    let format = format.ok_or_else(|| VolumeError::field(path, "Format", "UCHAR, USHORT, FLOAT, ...", "nothing"))?;
    let ty = match format.to_ascii_uppercase().as_str() {
        "UCHAR" => VoxelType::U8,
        "CHAR" => VoxelType::I8,
        "USHORT" | "USHORT_12" => VoxelType::U16,
        "SHORT" => VoxelType::I16,
        "UINT" => VoxelType::U32,
        "INT" => VoxelType::I32,
        "FLOAT" => VoxelType::F32,
        "DOUBLE" => VoxelType::F64,
        other => {
            return Err(VolumeError::field(
                path,
                "Format",
                "UCHAR, CHAR, USHORT, SHORT, UINT, INT, FLOAT or DOUBLE",
                other,
            ))
        }
    };
    let raw = path.parent().unwrap_or(Path::new(".")).join(&object);
    let opt = RawOptions {
        voxel_type: ty,
        dims: res,
        endian: Endian::Little,
        spacing: thick.map(|t| [t[0], t[1], t[2]]),
        skip: 0,
    };
    let mut v = read_file(&raw, &opt)?;
    v.name = display_name(path);
    Ok(v)
}
