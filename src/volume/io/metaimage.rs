//! MetaImage (ITK) `.mhd` + data file and `.mha` (data after the header): `ElementDataFile` LOCAL,
//! a file name, `LIST` of slice files or a `%d` pattern; `CompressedData` (zlib); byte order;
//! `TransformMatrix` and `Offset` (LPS, ITK's convention).

use super::{check_spacing, checked_count, file_len, lps_to_ras, parse_numbers, read_samples, unit, Encoding};
use crate::volume::{Endian, Volume, VolumeError, VoxelType};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

fn met_type(path: &Path, s: &str) -> Result<VoxelType, VolumeError> {
    Ok(match s {
        "MET_UCHAR" => VoxelType::U8,
        "MET_CHAR" => VoxelType::I8,
        "MET_USHORT" => VoxelType::U16,
        "MET_SHORT" => VoxelType::I16,
        "MET_UINT" | "MET_ULONG" => VoxelType::U32,
        "MET_INT" | "MET_LONG" => VoxelType::I32,
        "MET_FLOAT" => VoxelType::F32,
        "MET_DOUBLE" => VoxelType::F64,
        other => {
            return Err(VolumeError::field(
                path,
                "ElementType",
                "MET_UCHAR, MET_CHAR, MET_USHORT, MET_SHORT, MET_UINT, MET_INT, MET_FLOAT or MET_DOUBLE",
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
        .take(1 << 20)
        .read_to_end(&mut head)
        .map_err(|e| VolumeError::io(path, e))?;
    let mut fields: Vec<(String, String)> = Vec::new();
    let mut pos = 0usize;
    let mut list_files: Vec<String> = Vec::new();
    let mut data_file = None;
    while pos < head.len() {
        let end = head[pos..]
            .iter()
            .position(|&b| b == b'\n')
            .map(|e| pos + e)
            .unwrap_or(head.len());
        let line = String::from_utf8_lossy(&head[pos..end]).trim().to_string();
        pos = (end + 1).min(head.len());
        if data_file.as_deref().is_some_and(|d: &str| d.starts_with("LIST")) {
            if !line.is_empty() {
                list_files.extend(line.split_whitespace().map(String::from));
            }
            continue;
        }
        if line.is_empty() {
            continue;
        }
        let Some((k, v)) = line.split_once('=') else {
            return Err(VolumeError::field(path, "header line", "`Key = Value`", line));
        };
        let (k, v) = (k.trim().to_string(), v.trim().to_string());
        if k == "ElementDataFile" {
            data_file = Some(v);
            if !data_file.as_deref().is_some_and(|d| d.starts_with("LIST")) {
                break;
            }
        } else {
            fields.push((k, v));
        }
    }
    let get = |k: &str| {
        fields
            .iter()
            .find(|(f, _)| f.eq_ignore_ascii_case(k))
            .map(|(_, v)| v.as_str())
    };
    let data_file =
        data_file.ok_or_else(|| VolumeError::field(path, "ElementDataFile", "LOCAL or a file name", "nothing"))?;
    let ndims: usize = get("NDims")
        .and_then(|s| s.parse().ok())
        .ok_or_else(|| VolumeError::field(path, "NDims", "2, 3 or 4", get("NDims").unwrap_or("nothing")))?;
    if !(2..=4).contains(&ndims) {
        return Err(VolumeError::field(path, "NDims", "2, 3 or 4", ndims));
    }
    let sizes: Vec<usize> = super::parse_n(path, "DimSize", get("DimSize").unwrap_or(""), ndims)?;
    let n = checked_count(path, "DimSize", &sizes)?;
    let ty = met_type(path, get("ElementType").unwrap_or("(none)"))?;
    if let Some(c) = get("ElementNumberOfChannels") {
        if c.trim() != "1" {
            return Err(VolumeError::unsupported(
                path,
                format!("ElementNumberOfChannels = {c}"),
                "volstudio reads scalar volumes",
            ));
        }
    }
    let msb = get("ElementByteOrderMSB")
        .or(get("BinaryDataByteOrderMSB"))
        .map(|s| s.eq_ignore_ascii_case("true"));
    let endian = if msb == Some(true) { Endian::Big } else { Endian::Little };
    let compressed = get("CompressedData").is_some_and(|s| s.eq_ignore_ascii_case("true"));
    let enc = if compressed { Encoding::Zlib } else { Encoding::Raw };
    let dir = path.parent().unwrap_or(Path::new("."));

    if super::region::active() {
        let mut d = [1usize; 4];
        d[..sizes.len()].copy_from_slice(&sizes);
        super::region::layout([d[0], d[1], d[2]], d[3], None);
    }
    let data = if data_file.eq_ignore_ascii_case("LOCAL") {
        let header_size: i64 = get("HeaderSize").and_then(|s| s.parse().ok()).unwrap_or(-2);
        let start = if header_size >= 0 {
            header_size as u64
        } else {
            pos as u64
        };
        let need = n as u64 * ty.size() as u64;
        let start = if header_size == -1 {
            len.saturating_sub(need)
        } else {
            start
        };
        f.seek(SeekFrom::Start(start)).map_err(|e| VolumeError::io(path, e))?;
        super::region::at(path, start);
        read_samples(path, "DimSize", f, len.saturating_sub(start), ty, n, endian, enc, false)?
    } else {
        let files: Vec<PathBuf> = if data_file.starts_with("LIST") {
            list_files.iter().map(|s| dir.join(s)).collect()
        } else if data_file.contains('%') {
            let parts: Vec<&str> = data_file.split_whitespace().collect();
            let nums: Vec<i64> = parts[1..].iter().filter_map(|s| s.parse().ok()).collect();
            if nums.len() < 2 {
                return Err(VolumeError::field(
                    path,
                    "ElementDataFile",
                    "`pattern min max [step]`",
                    &data_file,
                ));
            }
            let step = nums.get(2).copied().unwrap_or(1).max(1);
            // Every file holds at least one sample: more files than samples is a lying header.
            let count = nums[1]
                .checked_sub(nums[0])
                .map(|d| d / step + 1)
                .filter(|&c| c >= 1 && c as u64 <= n as u64);
            let Some(count) = count else {
                return Err(VolumeError::field(
                    path,
                    "ElementDataFile",
                    format!("`pattern min max [step]` naming 1 to {n} files (one per slice at most)"),
                    &data_file,
                ));
            };
            (0..count)
                .map(|k| dir.join(super::nrrd::format_c_int(parts[0], nums[0] + k * step)))
                .collect()
        } else {
            vec![dir.join(&data_file)]
        };
        if files.is_empty() || n % files.len() != 0 {
            return Err(VolumeError::field(
                path,
                "ElementDataFile",
                format!("a number of files dividing {n} samples"),
                files.len(),
            ));
        }
        let per = n / files.len();
        let mut parts = Vec::new();
        for p in &files {
            let plen = file_len(p)?;
            // CompressedDataSize is not trusted: files VTK wrote understate it (frogtissue.mhd
            // says 260020 bytes of a 262087-byte stream); the zlib stream's own end and Adler-32
            // are what is checked.
            let avail = plen;
            let fh = super::open(p)?;
            super::region::at(p, 0);
            parts.push(read_samples(
                p,
                "DimSize",
                fh,
                avail,
                ty,
                per,
                endian,
                enc,
                !compressed && files.len() == 1,
            )?);
        }
        super::nrrd::concat(parts)
    };
    let (dims, t) = match sizes.as_slice() {
        [x, y] => ([*x, *y, 1], 1),
        [x, y, z] => ([*x, *y, *z], 1),
        [x, y, z, t] => ([*x, *y, *z], *t),
        _ => unreachable!("ndims checked above"),
    };
    let mut v = Volume::new(super::raw::display_name(path), super::region::dims(dims), t, data);
    if let Some(s) = get("ElementSpacing").or(get("ElementSize")) {
        let sp: Vec<f64> = parse_numbers(path, "ElementSpacing", s)?;
        if sp.len() < ndims.min(3) {
            return Err(VolumeError::field(
                path,
                "ElementSpacing",
                format!("{ndims} numbers"),
                s,
            ));
        }
        v.spacing = check_spacing(
            path,
            "ElementSpacing",
            &sp[..ndims.min(3)]
                .iter()
                .copied()
                .chain([1.0])
                .take(3)
                .collect::<Vec<_>>(),
        )?;
    }
    if let Some(m) = get("TransformMatrix").or(get("Rotation")).or(get("Orientation")) {
        let m: Vec<f64> = parse_numbers(path, "TransformMatrix", m)?;
        let d = ndims.min(3);
        if m.len() == d * d && d == 3 {
            for a in 0..3 {
                let col = [m[a * 3], m[a * 3 + 1], m[a * 3 + 2]];
                v.axes[a] = lps_to_ras(unit(col).ok_or_else(|| {
                    VolumeError::field(
                        path,
                        "TransformMatrix",
                        "non-zero direction vectors",
                        format!("{col:?}"),
                    )
                })?);
            }
        }
    }
    if let Some(o) = get("Offset").or(get("Position")).or(get("Origin")) {
        let o: Vec<f64> = parse_numbers(path, "Offset", o)?;
        if o.len() >= 3 && o.iter().all(|x| x.is_finite()) {
            v.origin = lps_to_ras([o[0], o[1], o[2]]);
        }
    }
    v.spacing_unit = Some("mm".into());
    Ok(v)
}
