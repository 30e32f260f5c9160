//! DICOM series: a folder (or list) of single- or multi-frame files, sorted by ImagePositionPatient
//! along the slice normal, RescaleSlope/Intercept, spacing from PixelSpacing and slice positions,
//! 4D series (several files at one position become timesteps).
//!
//! A small parser of our own for the uncompressed transfer syntaxes (implicit VR little endian,
//! explicit VR little and big endian, deflated explicit VR little endian), kept here instead of
//! dicom-rs to keep the build lean; compressed pixel data (JPEG, JPEG 2000, RLE) is reported as
//! unsupported with the transfer syntax named.

use super::{lps_to_ras, unit};
use crate::volume::{Endian, Volume, VolumeError, VoxelData, VoxelType};
use glam::DVec3;
use std::path::{Path, PathBuf};

type Tag = (u16, u16);

const PIXEL_DATA: Tag = (0x7FE0, 0x0010);

#[derive(Debug, Clone)]
enum Value {
    Bytes(std::ops::Range<usize>),
    Items(Vec<DataSet>),
}

#[derive(Debug, Clone, Default)]
struct DataSet {
    elems: Vec<(Tag, Value)>,
}

struct Parser<'a> {
    path: &'a Path,
    buf: &'a [u8],
    explicit: bool,
    big: bool,
}

impl Parser<'_> {
    fn err(&self, msg: impl Into<String>) -> VolumeError {
        VolumeError::invalid(self.path, msg.into())
    }
    fn u16(&self, p: usize) -> Result<u16, VolumeError> {
        let b = self
            .buf
            .get(p..p + 2)
            .ok_or_else(|| self.err(format!("truncated at byte {p}")))?;
        Ok(if self.big {
            u16::from_be_bytes([b[0], b[1]])
        } else {
            u16::from_le_bytes([b[0], b[1]])
        })
    }
    fn u32(&self, p: usize) -> Result<u32, VolumeError> {
        let b = self
            .buf
            .get(p..p + 4)
            .ok_or_else(|| self.err(format!("truncated at byte {p}")))?;
        let a = [b[0], b[1], b[2], b[3]];
        Ok(if self.big {
            u32::from_be_bytes(a)
        } else {
            u32::from_le_bytes(a)
        })
    }

    /// Parses elements from `pos` to `end` (or to a delimiter when `end` is None). Returns the data
    /// set and the position after it.
    fn dataset(&self, mut pos: usize, end: Option<usize>, depth: u32) -> Result<(DataSet, usize), VolumeError> {
        if depth > 16 {
            return Err(self.err("sequences nested deeper than 16 levels"));
        }
        let mut ds = DataSet::default();
        let limit = end.unwrap_or(self.buf.len());
        while pos + 8 <= limit {
            let tag = (self.u16(pos)?, self.u16(pos + 2)?);
            if tag == (0xFFFE, 0xE00D) || tag == (0xFFFE, 0xE0DD) {
                return Ok((ds, pos + 8));
            }
            let (vr, len, hdr) = if tag.0 == 0xFFFE {
                (*b"  ", self.u32(pos + 4)?, 8)
            } else if self.explicit {
                let vr = [self.buf[pos + 4], self.buf[pos + 5]];
                if matches!(
                    &vr,
                    b"OB"
                        | b"OD"
                        | b"OF"
                        | b"OL"
                        | b"OW"
                        | b"SQ"
                        | b"UC"
                        | b"UR"
                        | b"UT"
                        | b"UN"
                        | b"OV"
                        | b"SV"
                        | b"UV"
                ) {
                    (vr, self.u32(pos + 8)?, 12)
                } else {
                    (vr, self.u16(pos + 6)? as u32, 8)
                }
            } else {
                (*b"  ", self.u32(pos + 4)?, 8)
            };
            pos += hdr;
            if len == 0xFFFF_FFFF {
                if tag == PIXEL_DATA {
                    return Err(VolumeError::unsupported(
                        self.path,
                        "encapsulated (compressed) pixel data",
                        "decompress the series first, e.g. `gdcmconv --raw` or `dcmdjpeg`",
                    ));
                }
                // A sequence of undefined length (SQ, or UN / implicit VR holding one).
                let (items, p) = self.items(pos, None, depth)?;
                ds.elems.push((tag, Value::Items(items)));
                pos = p;
                continue;
            }
            let len = len as usize;
            let stop = pos.checked_add(len).filter(|&s| s <= self.buf.len()).ok_or_else(|| {
                if tag == PIXEL_DATA {
                    VolumeError::field(
                        self.path,
                        "PixelData",
                        format!("{len} bytes"),
                        format!("{} bytes left in the file (truncated)", self.buf.len() - pos),
                    )
                } else {
                    self.err(format!(
                        "element ({:04X},{:04X}) of {len} bytes runs past the end of the file (truncated)",
                        tag.0, tag.1
                    ))
                }
            })?;
            if &vr == b"SQ" {
                let (items, _) = self.items(pos, Some(stop), depth)?;
                ds.elems.push((tag, Value::Items(items)));
            } else {
                ds.elems.push((tag, Value::Bytes(pos..stop)));
            }
            pos = stop;
        }
        Ok((ds, pos))
    }

    fn items(&self, mut pos: usize, end: Option<usize>, depth: u32) -> Result<(Vec<DataSet>, usize), VolumeError> {
        let mut items = Vec::new();
        let limit = end.unwrap_or(self.buf.len());
        while pos + 8 <= limit {
            let tag = (self.u16(pos)?, self.u16(pos + 2)?);
            let len = self.u32(pos + 4)?;
            pos += 8;
            match tag {
                (0xFFFE, 0xE0DD) => return Ok((items, pos)),
                (0xFFFE, 0xE000) => {
                    if len == 0xFFFF_FFFF {
                        let (ds, p) = self.dataset(pos, None, depth + 1)?;
                        items.push(ds);
                        pos = p;
                    } else {
                        let stop = pos
                            .checked_add(len as usize)
                            .filter(|&s| s <= self.buf.len())
                            .ok_or_else(|| self.err("sequence item runs past the end of the file (truncated)"))?;
                        let (ds, _) = self.dataset(pos, Some(stop), depth + 1)?;
                        items.push(ds);
                        pos = stop;
                    }
                }
                _ => return Err(self.err(format!("expected a sequence item, found ({:04X},{:04X})", tag.0, tag.1))),
            }
        }
        Ok((items, limit.max(pos)))
    }
}

/// One parsed file: its bytes, data set and byte order.
struct File {
    path: PathBuf,
    buf: Vec<u8>,
    ds: DataSet,
    big: bool,
}

impl DataSet {
    fn get(&self, t: Tag) -> Option<&Value> {
        self.elems.iter().find(|(k, _)| *k == t).map(|(_, v)| v)
    }
    fn items(&self, t: Tag) -> &[DataSet] {
        match self.get(t) {
            Some(Value::Items(v)) => v,
            _ => &[],
        }
    }
}

impl File {
    fn bytes_in<'a>(&'a self, ds: &DataSet, t: Tag) -> Option<&'a [u8]> {
        match ds.get(t) {
            Some(Value::Bytes(r)) => Some(&self.buf[r.clone()]),
            _ => None,
        }
    }
    fn str_in(&self, ds: &DataSet, t: Tag) -> Option<String> {
        self.bytes_in(ds, t).map(|b| {
            String::from_utf8_lossy(b)
                .trim_matches(|c: char| c == '\0' || c.is_whitespace())
                .to_string()
        })
    }
    fn str(&self, t: Tag) -> Option<String> {
        self.str_in(&self.ds, t)
    }
    fn us(&self, t: Tag) -> Option<u16> {
        let b = self.bytes_in(&self.ds, t)?;
        (b.len() >= 2).then(|| {
            if self.big {
                u16::from_be_bytes([b[0], b[1]])
            } else {
                u16::from_le_bytes([b[0], b[1]])
            }
        })
    }
    fn nums_in(&self, ds: &DataSet, t: Tag) -> Option<Vec<f64>> {
        let s = self.str_in(ds, t)?;
        let v: Option<Vec<f64>> = s.split('\\').map(|x| x.trim().parse::<f64>().ok()).collect();
        v.filter(|v| !v.is_empty() && v.iter().all(|x| x.is_finite()))
    }
    fn nums(&self, t: Tag) -> Option<Vec<f64>> {
        self.nums_in(&self.ds, t)
    }
    /// A value from the top level, or from the shared or first per-frame functional group
    /// (enhanced multi-frame files keep geometry there).
    fn nums_fg(&self, seq: Tag, t: Tag) -> Option<Vec<f64>> {
        self.nums(t).or_else(|| {
            for g in [(0x5200, 0x9229), (0x5200, 0x9230)] {
                for item in self.ds.items(g).iter().take(1) {
                    for inner in item.items(seq) {
                        if let Some(v) = self.nums_in(inner, t) {
                            return Some(v);
                        }
                    }
                }
            }
            None
        })
    }
    /// Per-frame positions of an enhanced multi-frame file.
    fn frame_positions(&self) -> Vec<[f64; 3]> {
        let mut out = Vec::new();
        for item in self.ds.items((0x5200, 0x9230)) {
            for pp in item.items((0x0020, 0x9113)) {
                if let Some(v) = self.nums_in(pp, (0x0020, 0x0032)).filter(|v| v.len() == 3) {
                    out.push([v[0], v[1], v[2]]);
                }
            }
        }
        out
    }
}

/// True if the file starts like a DICOM Part 10 file.
pub fn is_dicom(path: &Path) -> bool {
    use std::io::Read;
    let mut b = [0u8; 132];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut b)).is_ok() && &b[128..132] == b"DICM"
}

fn parse_file(path: &Path) -> Result<File, VolumeError> {
    let buf = super::read_all(path)?;
    if buf.len() < 132 || &buf[128..132] != b"DICM" {
        return Err(VolumeError::field(
            path,
            "preamble",
            "`DICM` at byte 128 (a DICOM Part 10 file)",
            "something else",
        ));
    }
    // File meta information: always explicit VR little endian, group 0002.
    let meta = Parser {
        path,
        buf: &buf,
        explicit: true,
        big: false,
    };
    let mut pos = 132;
    let mut ts = String::new();
    while pos + 8 <= buf.len() && meta.u16(pos)? == 0x0002 {
        let vr = [buf[pos + 4], buf[pos + 5]];
        let (len, hdr) = if matches!(&vr, b"OB" | b"OW" | b"UN" | b"SQ" | b"UT") {
            (meta.u32(pos + 8)? as usize, 12)
        } else {
            (meta.u16(pos + 6)? as usize, 8)
        };
        let elem = meta.u16(pos + 2)?;
        let end = (pos + hdr + len).min(buf.len());
        if elem == 0x0010 {
            ts = String::from_utf8_lossy(&buf[pos + hdr..end])
                .trim_matches(|c: char| c == '\0' || c.is_whitespace())
                .to_string();
        }
        pos = end;
    }
    let (explicit, big, body) = match ts.as_str() {
        "1.2.840.10008.1.2" => (false, false, None),
        "1.2.840.10008.1.2.1" | "" => (true, false, None),
        "1.2.840.10008.1.2.2" => (true, true, None),
        "1.2.840.10008.1.2.1.99" => {
            use std::io::Read;
            let mut out = Vec::new();
            flate2::read::DeflateDecoder::new(&buf[pos..])
                .read_to_end(&mut out)
                .map_err(|e| VolumeError::invalid(path, format!("corrupted deflated data set: {e}")))?;
            (true, false, Some(out))
        }
        other => {
            return Err(VolumeError::unsupported(
                path,
                format!("transfer syntax {other} (compressed pixel data)"),
                "decompress the series first, e.g. `gdcmconv --raw` or `dcmdjpeg`",
            ))
        }
    };
    let (buf, start) = match body {
        Some(b) => (b, 0),
        None => (buf, pos),
    };
    let p = Parser {
        path,
        buf: &buf,
        explicit,
        big,
    };
    let (ds, _) = p.dataset(start, None, 0)?;
    Ok(File {
        path: path.to_path_buf(),
        ds,
        buf,
        big,
    })
}

struct Slice {
    file: usize,
    frame: usize,
    pos: [f64; 3],
    along: f64,
    temporal: f64,
    instance: i64,
}

/// Reads a DICOM series from its files (any order).
pub fn read_series(paths: &[PathBuf], name: &str) -> Result<Volume, VolumeError> {
    let first_path = paths
        .first()
        .ok_or_else(|| VolumeError::invalid(name, "no DICOM files"))?;
    let mut files = Vec::new();
    for p in paths {
        let f = parse_file(p)?;
        if f.ds.get(PIXEL_DATA).is_some() {
            files.push(f);
        }
    }
    if files.is_empty() {
        return Err(VolumeError::field(
            first_path,
            "PixelData",
            "DICOM images",
            "no file with pixel data",
        ));
    }
    // Keep the largest series if the folder holds several.
    let series_of = |f: &File| f.str((0x0020, 0x000E)).unwrap_or_default();
    let mut counts: Vec<(String, usize)> = Vec::new();
    for f in &files {
        let s = series_of(f);
        match counts.iter_mut().find(|(k, _)| *k == s) {
            Some(c) => c.1 += 1,
            None => counts.push((s, 1)),
        }
    }
    let mut notes = Vec::new();
    if counts.len() > 1 {
        counts.sort_by_key(|b| std::cmp::Reverse(b.1));
        let keep = counts[0].0.clone();
        notes.push(format!(
            "the folder holds {} series; reading the largest ({} files, SeriesInstanceUID {keep})",
            counts.len(),
            counts[0].1
        ));
        files.retain(|f| series_of(f) == keep);
    }

    let f0 = &files[0];
    let req = |f: &File, t: Tag, field: &str| {
        f.us(t)
            .ok_or_else(|| VolumeError::field(&f.path, field, "a value", "nothing"))
    };
    let rows = req(f0, (0x0028, 0x0010), "Rows")? as usize;
    let cols = req(f0, (0x0028, 0x0011), "Columns")? as usize;
    let bits = req(f0, (0x0028, 0x0100), "BitsAllocated")?;
    let stored = f0.us((0x0028, 0x0101)).unwrap_or(bits);
    let signed = f0.us((0x0028, 0x0103)).unwrap_or(0) == 1;
    let spp = f0.us((0x0028, 0x0002)).unwrap_or(1);
    if spp != 1 {
        return Err(VolumeError::unsupported(
            &f0.path,
            format!("SamplesPerPixel = {spp} (colour images)"),
            "volstudio reads scalar volumes",
        ));
    }
    let ty = match (bits, signed) {
        (8, false) => VoxelType::U8,
        (8, true) => VoxelType::I8,
        (16, false) => VoxelType::U16,
        (16, true) => VoxelType::I16,
        (32, false) => VoxelType::U32,
        (32, true) => VoxelType::I32,
        _ => return Err(VolumeError::field(&f0.path, "BitsAllocated", "8, 16 or 32", bits)),
    };
    let iop = f0
        .nums_fg((0x0020, 0x9116), (0x0020, 0x0037))
        .filter(|v| v.len() == 6)
        .unwrap_or(vec![1.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let row_dir = unit([iop[0], iop[1], iop[2]])
        .ok_or_else(|| VolumeError::field(&f0.path, "ImageOrientationPatient", "unit vectors", format!("{iop:?}")))?;
    let col_dir = unit([iop[3], iop[4], iop[5]])
        .ok_or_else(|| VolumeError::field(&f0.path, "ImageOrientationPatient", "unit vectors", format!("{iop:?}")))?;
    let normal = unit(DVec3::from(row_dir).cross(col_dir.into()).to_array()).ok_or_else(|| {
        VolumeError::field(
            &f0.path,
            "ImageOrientationPatient",
            "two independent directions",
            format!("{iop:?}"),
        )
    })?;
    let ps = f0
        .nums_fg((0x0028, 0x9110), (0x0028, 0x0030))
        .filter(|v| v.len() == 2)
        .unwrap_or(vec![1.0, 1.0]);
    let thickness = f0
        .nums_fg((0x0028, 0x9110), (0x0018, 0x0088))
        .or(f0.nums_fg((0x0028, 0x9110), (0x0018, 0x0050)))
        .map(|v| v[0].abs())
        .filter(|&t| t > 0.0);

    let mut slices = Vec::new();
    for (fi, f) in files.iter().enumerate() {
        // Every file must match the first in size and type.
        for (t, field, want) in [
            ((0x0028, 0x0010), "Rows", rows as u16),
            ((0x0028, 0x0011), "Columns", cols as u16),
            ((0x0028, 0x0100), "BitsAllocated", bits),
        ] {
            let got = f.us(t);
            if got != Some(want) {
                return Err(VolumeError::field(
                    &f.path,
                    field,
                    format!("{want} (as in {})", f0.path.display()),
                    got.map(|g| g.to_string()).unwrap_or("nothing".into()),
                ));
            }
        }
        let frames: usize = f.str((0x0028, 0x0008)).and_then(|s| s.parse().ok()).unwrap_or(1).max(1);
        let ipp = f
            .nums((0x0020, 0x0032))
            .filter(|v| v.len() == 3)
            .map(|v| [v[0], v[1], v[2]]);
        let fpos = f.frame_positions();
        let instance = f
            .str((0x0020, 0x0013))
            .and_then(|s| s.parse().ok())
            .unwrap_or(fi as i64);
        let temporal = f
            .nums((0x0020, 0x0100))
            .map(|v| v[0])
            .or_else(|| f.str((0x0008, 0x0032)).and_then(|s| dicom_time_s(&s)))
            .unwrap_or(instance as f64);
        for fr in 0..frames {
            let pos = if fpos.len() == frames {
                fpos[fr]
            } else {
                let base = ipp.unwrap_or([0.0, 0.0, instance as f64 * thickness.unwrap_or(1.0)]);
                let dz = thickness.unwrap_or(1.0) * fr as f64;
                [
                    base[0] + normal[0] * dz,
                    base[1] + normal[1] * dz,
                    base[2] + normal[2] * dz,
                ]
            };
            slices.push(Slice {
                file: fi,
                frame: fr,
                pos,
                along: DVec3::from(pos).dot(normal.into()),
                temporal,
                instance,
            });
        }
    }
    // Sort by position along the normal, then by time.
    slices.sort_by(|a, b| {
        a.along
            .total_cmp(&b.along)
            .then(a.temporal.total_cmp(&b.temporal))
            .then(a.instance.cmp(&b.instance))
    });
    // Group equal positions (tolerance: 1 % of the in-plane spacing) into timesteps.
    let tol = 0.01 * ps[0].abs().min(ps[1].abs()).max(1e-6);
    let mut groups: Vec<Vec<&Slice>> = Vec::new();
    for s in &slices {
        match groups.last_mut() {
            Some(g) if (s.along - g[0].along).abs() <= tol => g.push(s),
            _ => groups.push(vec![s]),
        }
    }
    let t = groups[0].len();
    if let Some(g) = groups.iter().find(|g| g.len() != t) {
        return Err(VolumeError::field(
            &files[g[0].file].path,
            "ImagePositionPatient",
            format!("{t} images at every slice position (a 4D series)"),
            format!("{} images at position {:?}", g.len(), g[0].pos),
        ));
    }
    let nz = groups.len();
    let z_spacing = if nz > 1 {
        let d = (groups[nz - 1][0].along - groups[0][0].along) / (nz - 1) as f64;
        let irregular = groups
            .windows(2)
            .any(|w| ((w[1][0].along - w[0][0].along) - d).abs() > 0.01 * d.abs().max(1e-9));
        if irregular {
            notes.push("slice positions are not evenly spaced; using their mean spacing".into());
        }
        d
    } else {
        thickness.unwrap_or(1.0)
    };

    // Copy the frames.
    let per = rows * cols;
    let n = super::checked_count(first_path, "Rows×Columns×slices", &[cols, rows, nz, t])?;
    let mut data = super::alloc(first_path, ty, n)?;
    let esize = ty.size();
    let mut slopes = Vec::with_capacity(files.len());
    for f in &files {
        let s = f
            .nums_fg((0x0028, 0x9145), (0x0028, 0x1053))
            .map(|v| v[0])
            .unwrap_or(1.0);
        let i = f
            .nums_fg((0x0028, 0x9145), (0x0028, 0x1052))
            .map(|v| v[0])
            .unwrap_or(0.0);
        slopes.push((s, i));
    }
    {
        let out = data.as_bytes_mut();
        for (z, g) in groups.iter().enumerate() {
            for (ti, s) in g.iter().enumerate() {
                let f = &files[s.file];
                let pd = f.bytes_in(&f.ds, PIXEL_DATA).unwrap_or(&[]);
                let need = per * esize;
                let off = s.frame * need;
                let src = pd.get(off..off + need).ok_or_else(|| {
                    VolumeError::field(
                        &f.path,
                        "PixelData",
                        format!("{} bytes for frame {}", need, s.frame + 1),
                        format!("{} bytes", pd.len()),
                    )
                })?;
                let dst = (ti * nz + z) * need;
                out[dst..dst + need].copy_from_slice(src);
            }
        }
    }
    let file_endian = if f0.big { Endian::Big } else { Endian::Little };
    data.fix_endian(file_endian);
    mask_stored_bits(&mut data, stored, signed);

    let mut v = Volume::new(name, [cols, rows, nz], t, data);
    v.spacing = [
        ps[1].abs().max(1e-12),
        ps[0].abs().max(1e-12),
        z_spacing.abs().max(1e-12),
    ];
    v.axes = [
        lps_to_ras(row_dir),
        lps_to_ras(col_dir),
        lps_to_ras(if z_spacing < 0.0 { normal.map(|c| -c) } else { normal }),
    ];
    v.origin = lps_to_ras(groups[0][0].pos);
    v.spacing_unit = Some("mm".into());
    let (s0, i0) = slopes[0];
    if slopes.iter().all(|&(s, i)| s == s0 && i == i0) {
        v.value_scale = s0;
        v.value_offset = i0;
    } else {
        // Per-file rescale (PET, some MR): apply it and keep f32 values.
        notes.push("RescaleSlope/Intercept differ between files: samples converted to f32 data units".into());
        let mut out = vec![0f32; n];
        for (z, g) in groups.iter().enumerate() {
            for (ti, s) in g.iter().enumerate() {
                let (sl, ic) = slopes[s.file];
                let base = (ti * nz + z) * per;
                for k in 0..per {
                    out[base + k] = (v.data.get_f64(base + k) * sl + ic) as f32;
                }
            }
        }
        v.data = VoxelData::F32(out);
    }
    if f0.str((0x0008, 0x0060)).as_deref() == Some("CT") {
        v.value_unit = Some("HU".into());
    }
    if t > 1 {
        let dt = f0.nums((0x0018, 0x0080)).map(|v| v[0] / 1000.0); // RepetitionTime, ms
        v.time_step_s = dt.filter(|d| *d > 0.0);
    }
    v.notes = notes;
    v.update_stats();
    Ok(v)
}

/// DICOM TM (HHMMSS.frac) to seconds.
fn dicom_time_s(s: &str) -> Option<f64> {
    let s = s.trim();
    if s.len() < 6 {
        return None;
    }
    let h: f64 = s.get(0..2)?.parse().ok()?;
    let m: f64 = s.get(2..4)?.parse().ok()?;
    let sec: f64 = s.get(4..)?.parse().ok()?;
    Some(h * 3600.0 + m * 60.0 + sec)
}

/// Clears bits above BitsStored (unsigned) or sign-extends from it (signed).
fn mask_stored_bits(data: &mut VoxelData, stored: u16, signed: bool) {
    match data {
        VoxelData::U16(v) if stored < 16 && !signed => {
            let m = (1u32 << stored) as u16 - 1;
            v.iter_mut().for_each(|x| *x &= m);
        }
        VoxelData::I16(v) if stored < 16 && signed && stored > 0 => {
            let sh = 16 - stored as u32;
            v.iter_mut().for_each(|x| *x = (*x << sh) >> sh);
        }
        _ => {}
    }
}
