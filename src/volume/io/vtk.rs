//! Legacy VTK `STRUCTURED_POINTS` files (ASCII and BINARY, which is big-endian; the old
//! `ASPECT_RATIO` keyword of version 1.0 as well as `SPACING`), with `POINT_DATA` `SCALARS`.

use super::{check_spacing, checked_count, file_len, parse_ascii_samples, read_samples, Encoding};
use crate::volume::{Endian, Volume, VolumeError, VoxelData, VoxelType};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

fn vtk_type(path: &Path, s: &str) -> Result<VoxelType, VolumeError> {
    Ok(match s {
        // `bit` is unpacked to 0/1 bytes after reading (see `unpack_bits`).
        "unsigned_char" | "bit" => VoxelType::U8,
        "char" | "signed_char" => VoxelType::I8,
        "unsigned_short" => VoxelType::U16,
        "short" => VoxelType::I16,
        "unsigned_int" => VoxelType::U32,
        "int" => VoxelType::I32,
        "float" => VoxelType::F32,
        "double" => VoxelType::F64,
        other => {
            return Err(VolumeError::field(
                path,
                "SCALARS type",
                "unsigned_char, char, unsigned_short, short, unsigned_int, int, float or double",
                other,
            ))
        }
    })
}

pub fn read(path: &Path) -> Result<Volume, VolumeError> {
    let len = file_len(path)?;
    let mut f = super::open(path)?;
    let mut head = Vec::new();
    (&mut f)
        .take(1 << 16)
        .read_to_end(&mut head)
        .map_err(|e| VolumeError::io(path, e))?;
    let mut pos = 0usize;
    let next_line = |pos: &mut usize| -> Option<String> {
        if *pos >= head.len() {
            return None;
        }
        let end = head[*pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map(|e| *pos + e)
            .unwrap_or(head.len());
        let l = String::from_utf8_lossy(&head[*pos..end]).trim().to_string();
        *pos = end + 1;
        Some(l)
    };
    let magic = next_line(&mut pos).unwrap_or_default();
    if !magic.to_ascii_lowercase().starts_with("# vtk datafile version") {
        return Err(VolumeError::field(
            path,
            "header",
            "`# vtk DataFile Version x.x`",
            magic,
        ));
    }
    let _title = next_line(&mut pos);
    // Version 1.0 writers leave blank lines between the header lines.
    let mut mode = String::new();
    while let Some(l) = next_line(&mut pos) {
        if !l.is_empty() {
            mode = l.to_ascii_uppercase();
            break;
        }
    }
    let binary = match mode.as_str() {
        "BINARY" => true,
        "ASCII" => false,
        other => return Err(VolumeError::field(path, "file type", "ASCII or BINARY", other)),
    };
    let mut dims = None;
    let mut spacing = [1.0; 3];
    let mut origin = [0.0; 3];
    let mut ty = None;
    let mut bits = false;
    let mut npoints = None;
    while let Some(line) = next_line(&mut pos) {
        if line.is_empty() {
            continue;
        }
        let mut words = line.split_whitespace();
        let kw = words.next().unwrap_or("").to_ascii_uppercase();
        let rest: String = words.collect::<Vec<_>>().join(" ");
        match kw.as_str() {
            "DATASET" if !rest.eq_ignore_ascii_case("STRUCTURED_POINTS") => {
                return Err(VolumeError::unsupported(
                    path,
                    format!("DATASET {rest}"),
                    "volstudio reads STRUCTURED_POINTS (image data)",
                ));
            }
            "DIMENSIONS" => dims = Some(super::parse_n::<usize>(path, "DIMENSIONS", &rest, 3)?),
            "SPACING" | "ASPECT_RATIO" => {
                let s: Vec<f64> = super::parse_n(path, &kw, &rest, 3)?;
                spacing = check_spacing(path, &kw, &s)?;
            }
            "ORIGIN" => {
                let o: Vec<f64> = super::parse_n(path, "ORIGIN", &rest, 3)?;
                origin = [o[0], o[1], o[2]];
            }
            "POINT_DATA" => {
                npoints = Some(
                    rest.trim()
                        .parse::<usize>()
                        .map_err(|_| VolumeError::field(path, "POINT_DATA", "a point count", &rest))?,
                )
            }
            "CELL_DATA" => {
                return Err(VolumeError::unsupported(
                    path,
                    "CELL_DATA",
                    "volstudio reads point data",
                ))
            }
            "SCALARS" => {
                let parts: Vec<&str> = rest.split_whitespace().collect();
                let name = parts.get(1).copied().unwrap_or("float");
                bits = name == "bit";
                ty = Some(vtk_type(path, name)?);
                if let Some(c) = parts.get(2) {
                    if *c != "1" {
                        return Err(VolumeError::unsupported(
                            path,
                            format!("SCALARS with {c} components"),
                            "volstudio reads scalar volumes",
                        ));
                    }
                }
                // LOOKUP_TABLE is optional; the samples start after it.
                let save = pos;
                match next_line(&mut pos) {
                    Some(l) if l.to_ascii_uppercase().starts_with("LOOKUP_TABLE") => {}
                    _ => pos = save,
                }
                break;
            }
            "FIELD" | "VECTORS" | "NORMALS" | "TENSORS" | "COLOR_SCALARS" | "TEXTURE_COORDINATES" => {
                return Err(VolumeError::unsupported(
                    path,
                    format!("{kw} before SCALARS"),
                    "volstudio reads the first SCALARS array",
                ))
            }
            _ => {}
        }
    }
    let dims = dims.ok_or_else(|| VolumeError::field(path, "DIMENSIONS", "three sizes", "nothing"))?;
    let ty = ty.ok_or_else(|| VolumeError::field(path, "SCALARS", "a scalar array", "nothing"))?;
    let n = checked_count(path, "DIMENSIONS", &dims)?;
    if let Some(np) = npoints {
        if np != n {
            return Err(VolumeError::field(
                path,
                "POINT_DATA",
                format!("{n} (the DIMENSIONS product)"),
                np,
            ));
        }
    }
    let start = pos as u64;
    f.seek(SeekFrom::Start(start)).map_err(|e| VolumeError::io(path, e))?;
    let data = if binary && bits {
        // vtkBitArray: n bits packed into bytes, the first sample in the most significant bit.
        let packed = read_samples(
            path,
            "DIMENSIONS",
            f,
            len.saturating_sub(start),
            VoxelType::U8,
            n.div_ceil(8),
            Endian::Big,
            Encoding::Raw,
            false,
        )?;
        let VoxelData::U8(b) = packed else {
            unreachable!("read as u8")
        };
        VoxelData::U8((0..n).map(|k| (b[k / 8] >> (7 - k % 8)) & 1).collect())
    } else if binary {
        read_samples(
            path,
            "DIMENSIONS",
            f,
            len.saturating_sub(start),
            ty,
            n,
            Endian::Big,
            Encoding::Raw,
            false,
        )?
    } else {
        let mut text = String::new();
        f.read_to_string(&mut text).map_err(|e| VolumeError::io(path, e))?;
        parse_ascii_samples(path, "DIMENSIONS", &text, ty, n)?
    };
    let mut v = Volume::new(super::raw::display_name(path), [dims[0], dims[1], dims[2]], 1, data);
    v.spacing = spacing;
    v.origin = origin;
    Ok(v)
}
