//! NRRD (teem): attached `.nrrd` and detached `.nhdr` headers (`data file:` and the old `datafile:`,
//! also `LIST` and format-string forms), raw, gzip and ASCII encodings, endianness, spacings,
//! space directions and origin, 3D and 4D (a non-spatial axis such as a DWI gradient list becomes
//! the timestep axis wherever it is stored).

use super::{
    checked_count, file_len, lps_to_ras, parse_ascii_samples, parse_numbers, permute_axes, read_samples, unit, Encoding,
};
use crate::volume::{Endian, Volume, VolumeError, VoxelData, VoxelType};
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};

struct Header {
    fields: Vec<(String, String)>,
    /// Byte offset of the data in an attached file.
    data_offset: u64,
}

fn parse_header(path: &Path, bytes: &[u8]) -> Result<Header, VolumeError> {
    if !bytes.starts_with(b"NRRD000") {
        return Err(VolumeError::field(
            path,
            "magic",
            "NRRD000x",
            String::from_utf8_lossy(&bytes[..bytes.len().min(8)]),
        ));
    }
    let mut fields = Vec::new();
    let mut pos = 0usize;
    let mut first = true;
    loop {
        let end = bytes[pos..].iter().position(|&b| b == b'\n').map(|e| pos + e);
        let line_end = end.unwrap_or(bytes.len());
        let line = String::from_utf8_lossy(&bytes[pos..line_end])
            .trim_end_matches('\r')
            .to_string();
        pos = end.map(|e| e + 1).unwrap_or(bytes.len());
        if first {
            first = false;
        } else if line.is_empty() {
            break;
        } else if !line.starts_with('#') {
            if let Some((k, v)) = line.split_once(": ") {
                fields.push((k.trim().to_ascii_lowercase(), v.trim().to_string()));
            } else if let Some((k, v)) = line.split_once(":=") {
                fields.push((format!("kv:{}", k.trim()), v.to_string()));
            } else if let Some((k, v)) = line.split_once(':') {
                fields.push((k.trim().to_ascii_lowercase(), v.trim().to_string()));
            } else if let Some(last) = fields.last_mut().filter(|(k, _)| k == "data file" || k == "datafile") {
                // Lines after `data file: LIST` name the files.
                last.1.push('\n');
                last.1.push_str(line.trim());
            } else {
                return Err(VolumeError::field(path, "header line", "`field: value`", line));
            }
        }
        if end.is_none() {
            break;
        }
    }
    Ok(Header {
        fields,
        data_offset: pos as u64,
    })
}

impl Header {
    fn get(&self, k: &str) -> Option<&str> {
        self.fields.iter().find(|(f, _)| f == k).map(|(_, v)| v.as_str())
    }
}

fn nrrd_type(path: &Path, s: &str) -> Result<VoxelType, VolumeError> {
    Ok(match s.to_ascii_lowercase().as_str() {
        "signed char" | "int8" | "int8_t" => VoxelType::I8,
        "uchar" | "unsigned char" | "uint8" | "uint8_t" => VoxelType::U8,
        "short" | "short int" | "signed short" | "signed short int" | "int16" | "int16_t" => VoxelType::I16,
        "ushort" | "unsigned short" | "unsigned short int" | "uint16" | "uint16_t" => VoxelType::U16,
        "int" | "signed int" | "int32" | "int32_t" => VoxelType::I32,
        "uint" | "unsigned int" | "uint32" | "uint32_t" => VoxelType::U32,
        "float" => VoxelType::F32,
        "double" => VoxelType::F64,
        other => {
            return Err(VolumeError::field(
                path,
                "type",
                "one of int8, uint8, int16, uint16, int32, uint32, float, double",
                other,
            ))
        }
    })
}

/// Reads an NRRD file (attached or detached header).
pub fn read(path: &Path) -> Result<Volume, VolumeError> {
    // The header is text at the start; read at most 1 MiB of it (DWI headers list hundreds of gradients).
    let len = file_len(path)?;
    let mut f = super::open(path)?;
    let mut head = vec![0u8; len.min(1 << 20) as usize];
    f.read_exact(&mut head).map_err(|e| VolumeError::io(path, e))?;
    let h = parse_header(path, &head)?;

    let ty = nrrd_type(
        path,
        h.get("type")
            .ok_or_else(|| VolumeError::field(path, "type", "a sample type", "nothing"))?,
    )?;
    let dim: usize = h
        .get("dimension")
        .ok_or_else(|| VolumeError::field(path, "dimension", "2, 3 or 4", "nothing"))?
        .parse()
        .map_err(|_| VolumeError::field(path, "dimension", "2, 3 or 4", h.get("dimension").unwrap_or("")))?;
    if !(2..=4).contains(&dim) {
        return Err(VolumeError::field(path, "dimension", "2, 3 or 4", dim));
    }
    let sizes: Vec<usize> = super::parse_n(path, "sizes", h.get("sizes").unwrap_or(""), dim)?;
    let n = checked_count(path, "sizes", &sizes)?;
    let endian = match h.get("endian").map(|s| s.to_ascii_lowercase()) {
        Some(e) if e == "big" => Endian::Big,
        Some(e) if e == "little" => Endian::Little,
        None if ty.size() == 1 => Endian::Little,
        None => {
            return Err(VolumeError::field(
                path,
                "endian",
                "little or big for multi-byte samples",
                "nothing",
            ))
        }
        Some(e) => return Err(VolumeError::field(path, "endian", "little or big", e)),
    };
    let encoding = h.get("encoding").unwrap_or("").to_ascii_lowercase();

    // Which axes are spatial: from `kinds`, else from `none` in `space directions`, else the first three.
    let kinds: Option<Vec<String>> = h
        .get("kinds")
        .map(|k| k.split_whitespace().map(|s| s.to_ascii_lowercase()).collect());
    let dirs = h
        .get("space directions")
        .map(|s| parse_directions(path, s))
        .transpose()?;
    let mut spatial: Vec<bool> = (0..dim).map(|a| a < 3).collect();
    if let Some(k) = &kinds {
        if k.len() == dim {
            spatial = k.iter().map(|s| matches!(s.as_str(), "domain" | "space")).collect();
        }
    } else if let Some(d) = &dirs {
        if d.len() == dim {
            spatial = d.iter().map(Option::is_some).collect();
        }
    }
    let spatial_axes: Vec<usize> = (0..dim).filter(|&a| spatial[a]).collect();
    let other_axes: Vec<usize> = (0..dim).filter(|&a| !spatial[a]).collect();
    if spatial_axes.len() > 3 || other_axes.len() > 1 || (dim == 4 && spatial_axes.len() != 3) {
        return Err(VolumeError::field(
            path,
            "kinds",
            "up to three spatial axes and at most one list/time axis",
            h.get("kinds").unwrap_or("(none)"),
        ));
    }

    // Read the samples.
    if super::region::active() {
        if !spatial_axes
            .iter()
            .chain(other_axes.iter())
            .enumerate()
            .all(|(i, &a)| i == a)
        {
            return Err(super::region::refuse(
                path,
                "axes stored in another order than x, y, z, t",
            ));
        }
        let mut d = [1usize; 3];
        spatial_axes.iter().enumerate().for_each(|(i, &a)| d[i] = sizes[a]);
        super::region::layout(d, other_axes.first().map(|&a| sizes[a]).unwrap_or(1), None);
    }
    let data_file = h.get("data file").or(h.get("datafile"));
    let data = match data_file {
        None => read_part(path, &mut f, h.data_offset, len, ty, n, endian, &encoding, &h)?,
        Some(df) => read_detached(path, df, ty, n, endian, &encoding, &h, &sizes)?,
    };

    // Permute to x, y, z, t.
    let mut sizes4 = [1usize; 4];
    sizes4[..dim].copy_from_slice(&sizes);
    let mut order = [0usize; 4];
    let mut k = 0;
    for &a in spatial_axes.iter().chain(other_axes.iter()) {
        order[k] = a;
        k += 1;
    }
    for a in dim..4 {
        order[k] = a;
        k += 1;
    }
    let data = permute_axes(data, sizes4, order);
    let mut dims = [1usize; 3];
    for (i, &a) in spatial_axes.iter().enumerate() {
        dims[i] = sizes[a];
    }
    let t = other_axes.first().map(|&a| sizes[a]).unwrap_or(1);
    let mut v = Volume::new(super::raw::display_name(path), super::region::dims(dims), t, data);

    // Geometry.
    let to_ras: fn([f64; 3]) -> [f64; 3] = match h.get("space").map(|s| s.to_ascii_lowercase()).as_deref() {
        Some("left-posterior-superior") | Some("lps") => lps_to_ras,
        Some("left-anterior-superior") | Some("las") => |v| [-v[0], v[1], v[2]],
        _ => |v| v,
    };
    if let Some(d) = dirs {
        if d.len() != dim {
            return Err(VolumeError::field(
                path,
                "space directions",
                format!("{dim} entries"),
                d.len(),
            ));
        }
        for (i, &a) in spatial_axes.iter().enumerate() {
            let vec = d[a]
                .ok_or_else(|| VolumeError::field(path, "space directions", "a vector for a spatial axis", "none"))?;
            let len = (vec[0] * vec[0] + vec[1] * vec[1] + vec[2] * vec[2]).sqrt();
            let u = unit(vec)
                .ok_or_else(|| VolumeError::field(path, "space directions", "non-zero vectors", format!("{vec:?}")))?;
            v.spacing[i] = len;
            v.axes[i] = to_ras(u);
        }
    } else if let Some(s) = h.get("spacings") {
        let sp: Vec<f64> = parse_numbers::<String>(path, "spacings", s)?
            .iter()
            .map(|t| t.parse::<f64>().unwrap_or(f64::NAN))
            .collect();
        if sp.len() != dim {
            return Err(VolumeError::field(path, "spacings", format!("{dim} numbers"), s));
        }
        for (i, &a) in spatial_axes.iter().enumerate() {
            let x = sp[a];
            if x.is_finite() && x != 0.0 {
                v.spacing[i] = x.abs();
                if x < 0.0 {
                    v.axes[i] = v.axes[i].map(|c| -c);
                }
            } else if !x.is_nan() {
                return Err(VolumeError::field(path, "spacings", "finite non-zero spacings", s));
            }
        }
    }
    if let Some(o) = h.get("space origin") {
        let o: Vec<f64> = parse_numbers(path, "space origin", &o.replace(['(', ')'], " "))?;
        if o.len() != 3 || o.iter().any(|x| !x.is_finite()) {
            return Err(VolumeError::field(
                path,
                "space origin",
                "(x,y,z)",
                h.get("space origin").unwrap_or(""),
            ));
        }
        v.origin = to_ras([o[0], o[1], o[2]]);
    }
    if let Some(u) = h.get("space units") {
        v.spacing_unit = u.split_whitespace().next().map(|s| s.trim_matches('"').to_string());
    }
    Ok(v)
}

fn parse_directions(path: &Path, s: &str) -> Result<Vec<Option<[f64; 3]>>, VolumeError> {
    let mut out = Vec::new();
    for tok in s.split_whitespace() {
        if tok == "none" {
            out.push(None);
            continue;
        }
        let nums: Vec<f64> = parse_numbers(path, "space directions", &tok.replace(['(', ')'], " "))?;
        if nums.len() != 3 || nums.iter().any(|x| !x.is_finite()) {
            return Err(VolumeError::field(
                path,
                "space directions",
                "(x,y,z) vectors or none",
                tok,
            ));
        }
        out.push(Some([nums[0], nums[1], nums[2]]));
    }
    Ok(out)
}

fn encoding_of(path: &Path, e: &str) -> Result<Option<Encoding>, VolumeError> {
    Ok(match e {
        "raw" => Some(Encoding::Raw),
        "gzip" | "gz" => Some(Encoding::Gzip),
        "ascii" | "text" | "txt" => None,
        "bzip2" | "bz2" => {
            return Err(VolumeError::unsupported(
                path,
                "encoding bzip2",
                "re-save with `unu save -e gzip`",
            ))
        }
        other => return Err(VolumeError::field(path, "encoding", "raw, gzip or ascii", other)),
    })
}

#[allow(clippy::too_many_arguments)]
fn read_part(
    path: &Path,
    f: &mut std::fs::File,
    offset: u64,
    len: u64,
    ty: VoxelType,
    n: usize,
    endian: Endian,
    encoding: &str,
    h: &Header,
) -> Result<VoxelData, VolumeError> {
    let enc = encoding_of(path, encoding)?;
    let line_skip: usize = h
        .get("line skip")
        .or(h.get("lineskip"))
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let byte_skip: i64 = h
        .get("byte skip")
        .or(h.get("byteskip"))
        .and_then(|s| s.parse().ok())
        .unwrap_or(0);
    let mut start = offset;
    if line_skip > 0 {
        f.seek(SeekFrom::Start(start)).map_err(|e| VolumeError::io(path, e))?;
        let mut buf = Vec::new();
        f.take(1 << 20)
            .read_to_end(&mut buf)
            .map_err(|e| VolumeError::io(path, e))?;
        let mut k = 0;
        for _ in 0..line_skip {
            k += buf[k..]
                .iter()
                .position(|&b| b == b'\n')
                .map(|p| p + 1)
                .unwrap_or(buf.len() - k);
        }
        start += k as u64;
    }
    let need = n as u64 * ty.size() as u64;
    if byte_skip == -1 {
        if enc != Some(Encoding::Raw) {
            return Err(VolumeError::field(
                path,
                "byte skip",
                "-1 only with raw encoding",
                encoding,
            ));
        }
        start = len.checked_sub(need).ok_or_else(|| {
            VolumeError::field(
                path,
                "sizes",
                format!("{need} bytes of samples"),
                format!("a file of {len} bytes"),
            )
        })?;
    } else if byte_skip > 0 {
        start += byte_skip as u64;
    }
    let avail = len.saturating_sub(start);
    f.seek(SeekFrom::Start(start)).map_err(|e| VolumeError::io(path, e))?;
    super::region::at(path, start);
    match enc {
        Some(e) => read_samples(path, "sizes", f, avail, ty, n, endian, e, false),
        None if super::region::active() => Err(super::region::refuse(path, "samples written as text")),
        None => {
            let mut text = String::new();
            f.read_to_string(&mut text).map_err(|e| VolumeError::io(path, e))?;
            parse_ascii_samples(path, "sizes", &text, ty, n)
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn read_detached(
    path: &Path,
    df: &str,
    ty: VoxelType,
    n: usize,
    endian: Endian,
    encoding: &str,
    h: &Header,
    sizes: &[usize],
) -> Result<VoxelData, VolumeError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut lines = df.lines();
    let first = lines.next().unwrap_or("").trim();
    let files: Vec<PathBuf> = if first.starts_with("LIST") {
        lines
            .map(|l| dir.join(l.trim()))
            .filter(|p| !p.as_os_str().is_empty())
            .collect()
    } else {
        let parts: Vec<&str> = first.split_whitespace().collect();
        if parts.len() >= 4 && parts[0].contains('%') {
            let (lo, hi, step): (i64, i64, i64) = (
                parts[1]
                    .parse()
                    .map_err(|_| VolumeError::field(path, "data file", "min max step", first))?,
                parts[2]
                    .parse()
                    .map_err(|_| VolumeError::field(path, "data file", "min max step", first))?,
                parts[3]
                    .parse()
                    .map_err(|_| VolumeError::field(path, "data file", "min max step", first))?,
            );
            let count = hi
                .checked_sub(lo)
                .and_then(|d| d.checked_div(step))
                .filter(|&c| (0..=1_000_000).contains(&c));
            let Some(count) = count else {
                return Err(VolumeError::field(
                    path,
                    "data file",
                    "min max step naming at most a million files",
                    first,
                ));
            };
            (0..=count)
                .map(|k| dir.join(format_c_int(parts[0], lo + k * step)))
                .collect()
        } else {
            vec![dir.join(first)]
        }
    };
    if files.is_empty() {
        return Err(VolumeError::field(path, "data file", "at least one file", "none"));
    }
    if files.len() == 1 {
        let p = &files[0];
        let len = file_len(p)?;
        let mut f = super::open(p)?;
        return read_part(p, &mut f, 0, len, ty, n, endian, encoding, h);
    }
    // Several files: each holds an equal share along the slowest axis.
    let slow = *sizes.last().unwrap_or(&1);
    if slow % files.len() != 0 {
        return Err(VolumeError::field(
            path,
            "data file",
            format!("a number of files dividing {slow}"),
            files.len(),
        ));
    }
    let per = n / files.len();
    let mut parts = Vec::with_capacity(files.len());
    for p in &files {
        let len = file_len(p)?;
        let mut f = super::open(p)?;
        parts.push(read_part(p, &mut f, 0, len, ty, per, endian, encoding, h)?);
    }
    Ok(concat(parts))
}

/// Concatenates sample buffers of one type.
pub fn concat(parts: Vec<VoxelData>) -> VoxelData {
    let mut it = parts.into_iter();
    let Some(mut first) = it.next() else {
        return VoxelData::U8(Vec::new().into());
    };
    for p in it {
        match (&mut first, p) {
            (VoxelData::U8(a), VoxelData::U8(b)) => a.extend(b),
            (VoxelData::I8(a), VoxelData::I8(b)) => a.extend(b),
            (VoxelData::U16(a), VoxelData::U16(b)) => a.extend(b),
            (VoxelData::I16(a), VoxelData::I16(b)) => a.extend(b),
            (VoxelData::U32(a), VoxelData::U32(b)) => a.extend(b),
            (VoxelData::I32(a), VoxelData::I32(b)) => a.extend(b),
            (VoxelData::F32(a), VoxelData::F32(b)) => a.extend(b),
            (VoxelData::F64(a), VoxelData::F64(b)) => a.extend(b),
            _ => unreachable!("concat: parts of one volume share a type"),
        }
    }
    first
}

/// Formats an integer with a C `%d`, `%03d`-style pattern (the only conversion NRRD uses).
pub(crate) fn format_c_int(pattern: &str, i: i64) -> String {
    let Some(p) = pattern.find('%') else {
        return pattern.to_string();
    };
    let rest = &pattern[p + 1..];
    let Some(d) = rest.find('d') else {
        return pattern.to_string();
    };
    let spec = &rest[..d];
    let width: usize = spec.trim_start_matches('0').parse().unwrap_or(0);
    let s = if spec.starts_with('0') {
        format!("{i:0width$}")
    } else {
        format!("{i:width$}")
    };
    format!("{}{}{}", &pattern[..p], s, &rest[d + 1..])
}
