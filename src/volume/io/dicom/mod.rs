//! DICOM series: which files form one image, and how they stack into a volume.
//!
//! Parsing and pixel decoding are dicom-rs's ([`file`]); the series rules, the geometry, the
//! rescale and the errors that name the file and field are volstudio's:
//! - files are grouped by SeriesInstanceUID, and within a series by image size and orientation
//!   (a *stack*); a named file opens its own stack, a multi-frame object opens as itself;
//! - a folder holding several stacks opens the largest, with a note listing the others
//!   ([`list_series`] lists them, `--series UID` chooses);
//! - exact duplicates (the same SOPInstanceUID, or the same position, time and pixels) are
//!   dropped with a note;
//! - images at one position become timesteps only where a temporal attribute tells them apart
//!   (TemporalPositionIdentifier, TriggerTime, AcquisitionNumber, AcquisitionTime), or, failing
//!   those, distinct InstanceNumbers on distinct pixels (GE's fMRI series); otherwise the files
//!   are named as conflicting;
//! - every file is decoded on its own, so it reads the same alone or in a series, whatever its
//!   transfer syntax or byte order.

pub mod file;

pub use file::is_dicom;

use super::{lps_to_ras, unit};
use crate::volume::{Volume, VolumeError, VoxelData};
use file::{Header, Temporal};
use glam::DVec3;
use std::path::{Path, PathBuf};

/// A file's name, for notes.
fn short(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.display().to_string())
}

/// One stack of a folder: images of one series with one size and orientation.
#[derive(Clone, Debug, PartialEq)]
pub struct SeriesInfo {
    /// SeriesInstanceUID (empty where the files have none).
    pub uid: String,
    pub number: Option<i64>,
    pub description: Option<String>,
    pub modality: Option<String>,
    pub rows: usize,
    pub cols: usize,
    /// Files in the stack (duplicates included).
    pub files: usize,
    /// Frames in those files.
    pub images: usize,
    /// The first file, by name.
    pub first: PathBuf,
}

impl std::fmt::Display for SeriesInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}  #{}  {}  {}  {}×{}  {} files, {} images  ({})",
            if self.uid.is_empty() {
                "(no SeriesInstanceUID)"
            } else {
                &self.uid
            },
            self.number.map(|n| n.to_string()).unwrap_or("–".into()),
            self.modality.as_deref().unwrap_or("–"),
            self.description.as_deref().unwrap_or(""),
            self.cols,
            self.rows,
            self.files,
            self.images,
            short(&self.first),
        )
    }
}

/// The headers of a folder's files, and what was set aside.
struct Scan {
    headers: Vec<Header>,
    notes: Vec<String>,
}

/// Reads every file's header. A file that is not readable is an error when `strict` (it is the
/// file the user named, or the only one); otherwise it is set aside with a note.
fn scan(paths: &[PathBuf], strict: Option<&Path>) -> Result<Scan, VolumeError> {
    let mut headers = Vec::new();
    let mut unreadable = Vec::new();
    let mut non_images = 0;
    let mut first_error = None;
    for p in paths {
        match file::header(p) {
            Ok(Some(h)) => headers.push(h),
            Ok(None) => non_images += 1,
            Err(e) if paths.len() == 1 || strict == Some(p.as_path()) => return Err(e),
            Err(e) => {
                unreadable.push(e.to_string());
                first_error.get_or_insert(e);
            }
        }
    }
    if headers.is_empty() && non_images == 0 {
        if let Some(e) = first_error {
            return Err(e);
        }
    }
    let mut notes = Vec::new();
    if non_images > 0 {
        notes.push(format!(
            "{non_images} DICOM files without an image (reports, presentation states) set aside"
        ));
    }
    if !unreadable.is_empty() {
        notes.push(format!(
            "{} files that do not read as DICOM set aside: {}",
            unreadable.len(),
            unreadable.iter().take(3).cloned().collect::<Vec<_>>().join("; ")
        ));
    }
    Ok(Scan { headers, notes })
}

/// Series, size and orientation (to 1e-4): the files of one stack share these.
type StackKey = (String, usize, usize, Option<[i64; 6]>);

fn stack_key(h: &Header) -> StackKey {
    (
        h.series.clone(),
        h.rows,
        h.cols,
        h.orientation.map(|o| o.map(|c| (c * 1e4).round() as i64)),
    )
}

/// Groups the headers into stacks, largest first (ties by first file name).
fn stacks(headers: &[Header]) -> Vec<Vec<usize>> {
    let mut out: Vec<(StackKey, Vec<usize>)> = Vec::new();
    for (i, h) in headers.iter().enumerate() {
        let k = stack_key(h);
        match out.iter_mut().find(|(key, _)| *key == k) {
            Some((_, v)) => v.push(i),
            None => out.push((k, vec![i])),
        }
    }
    let images = |v: &Vec<usize>| v.iter().map(|&i| headers[i].frames).sum::<usize>();
    out.sort_by(|a, b| images(&b.1).cmp(&images(&a.1)).then(a.1[0].cmp(&b.1[0])));
    out.into_iter().map(|(_, v)| v).collect()
}

fn info(headers: &[Header], stack: &[usize]) -> SeriesInfo {
    let h = &headers[stack[0]];
    SeriesInfo {
        uid: h.series.clone(),
        number: h.series_number,
        description: h.series_description.clone(),
        modality: h.modality.clone(),
        rows: h.rows,
        cols: h.cols,
        files: stack.len(),
        images: stack.iter().map(|&i| headers[i].frames).sum(),
        first: h.path.clone(),
    }
}

/// The DICOM files among `paths`.
fn dicom_files(paths: &[PathBuf]) -> Vec<PathBuf> {
    paths.iter().filter(|p| is_dicom(p)).cloned().collect()
}

/// Lists the stacks of a set of files (a folder's), largest first.
pub fn list_series(paths: &[PathBuf]) -> Result<Vec<SeriesInfo>, VolumeError> {
    let scan = scan(&dicom_files(paths), None)?;
    Ok(stacks(&scan.headers).iter().map(|s| info(&scan.headers, s)).collect())
}

/// Opens the stack `chosen` names (a SeriesInstanceUID), or the largest, from a set of files.
pub fn read_series(paths: &[PathBuf], name: &str, chosen: Option<&str>) -> Result<Volume, VolumeError> {
    let paths = dicom_files(paths);
    let first = paths
        .first()
        .cloned()
        .ok_or_else(|| VolumeError::invalid(name, "no DICOM files"))?;
    let Scan { mut headers, mut notes } = scan(&paths, None)?;
    sort_by_name(&mut headers);
    let all = stacks(&headers);
    if all.is_empty() {
        return Err(VolumeError::field(
            &first,
            "PixelData",
            "DICOM images",
            "no file with an image",
        ));
    }
    let pick = match chosen {
        Some(uid) => {
            let i = all.iter().position(|s| headers[s[0]].series == uid).ok_or_else(|| {
                let have: Vec<String> = all.iter().map(|s| info(&headers, s).to_string()).collect();
                VolumeError::field(
                    name,
                    "--series",
                    "a SeriesInstanceUID of the folder",
                    format!("{uid}; the folder holds:\n  {}", have.join("\n  ")),
                )
            })?;
            let same = all.iter().filter(|s| headers[s[0]].series == uid).count();
            if same > 1 {
                notes.push(format!(
                    "series {uid} holds {same} stacks of different size or orientation; reading the largest"
                ));
            }
            i
        }
        None => 0,
    };
    if all.len() > 1 && chosen.is_none() {
        let others: Vec<String> = all[1..].iter().map(|s| info(&headers, s).to_string()).collect();
        notes.push(format!(
            "the folder holds {} series; reading the largest ({}); choose another with --series UID: {}",
            all.len(),
            info(&headers, &all[0]),
            others.join("; ")
        ));
    }
    let stack: Vec<Header> = all[pick].iter().map(|&i| headers[i].clone()).collect();
    assemble(stack, name, notes)
}

/// Orders headers as their files sort (numerically): which of two duplicates is kept must not
/// depend on the order a folder lists its files.
fn sort_by_name(headers: &mut [Header]) {
    let mut order: Vec<PathBuf> = headers.iter().map(|h| h.path.clone()).collect();
    super::sort_numerically(&mut order);
    headers.sort_by_key(|h| order.iter().position(|p| *p == h.path));
}

/// Opens the stack a named file belongs to, among the DICOM files of its folder. A multi-frame
/// object, or an image alone in its stack, opens as itself.
pub fn read_named(path: &Path, folder: &[PathBuf], chosen: Option<&str>) -> Result<Volume, VolumeError> {
    let dir_name = super::raw::display_name(path.parent().unwrap_or(Path::new(".")));
    if chosen.is_some() {
        return read_series(folder, &dir_name, chosen);
    }
    let me = file::header(path)?.ok_or_else(|| {
        VolumeError::field(
            path,
            "Rows",
            "an image (Rows, Columns, PixelData)",
            "a DICOM object without one",
        )
    })?;
    if me.frames > 1 {
        return assemble(vec![me], &super::raw::display_name(path), Vec::new());
    }
    let key = stack_key(&me);
    let others: Vec<PathBuf> = dicom_files(folder)
        .into_iter()
        .filter(|p| !same_file(p, path))
        .collect();
    let Scan { mut headers, notes } = scan(&others, None)?;
    sort_by_name(&mut headers);
    // The named file first: of duplicates, it is the one read.
    let mut stack = vec![me];
    stack.extend(headers.into_iter().filter(|h| stack_key(h) == key && h.frames == 1));
    let name = if stack.len() == 1 {
        super::raw::display_name(path)
    } else {
        dir_name
    };
    assemble(stack, &name, notes)
}

fn same_file(a: &Path, b: &Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => a == b,
    }
}

/// One image of the stack: a frame of a file, placed.
struct Slice {
    file: usize,
    frame: usize,
    pos: [f64; 3],
    along: f64,
    temporal: Temporal,
    instance: Option<i64>,
}

/// Stacks the files of one stack into a volume.
fn assemble(mut stack: Vec<Header>, name: &str, mut notes: Vec<String>) -> Result<Volume, VolumeError> {
    // The same SOP instance twice (a copy, or one file in two transfer syntaxes) is one image.
    let mut dropped = Vec::new();
    let mut k = 0;
    while k < stack.len() {
        let dup = stack[k]
            .sop_instance
            .as_ref()
            .and_then(|uid| stack[..k].iter().find(|h| h.sop_instance.as_ref() == Some(uid)));
        if let Some(first) = dup {
            dropped.push(format!("{} (as {})", short(&stack[k].path), short(&first.path)));
            stack.remove(k);
        } else {
            k += 1;
        }
    }
    if !dropped.is_empty() {
        notes.push(format!(
            "{} duplicate files with the SOPInstanceUID of another set aside: {}",
            dropped.len(),
            dropped.join(", ")
        ));
    }
    let h0 = stack[0].clone();
    for h in &stack[1..] {
        for (field, want, got) in [
            ("BitsAllocated", h0.bits_allocated, h.bits_allocated),
            ("PixelRepresentation", h0.signed as u16, h.signed as u16),
            ("FloatPixelData", h0.float.is_some() as u16, h.float.is_some() as u16),
        ] {
            if want != got {
                return Err(VolumeError::field(
                    &h.path,
                    field,
                    format!("{want} (as in {})", h0.path.display()),
                    got,
                ));
            }
        }
    }
    let mut pixels = Vec::with_capacity(stack.len());
    for h in &stack {
        pixels.push(file::decode(h, &mut notes)?);
    }

    let iop = h0.orientation.unwrap_or_else(|| {
        notes.push("no ImageOrientationPatient: axial orientation assumed".into());
        [1.0, 0.0, 0.0, 0.0, 1.0, 0.0]
    });
    let bad_iop = || {
        VolumeError::field(
            &h0.path,
            "ImageOrientationPatient",
            "two unit directions",
            format!("{iop:?}"),
        )
    };
    let row_dir = unit([iop[0], iop[1], iop[2]]).ok_or_else(bad_iop)?;
    let col_dir = unit([iop[3], iop[4], iop[5]]).ok_or_else(bad_iop)?;
    let normal = unit(DVec3::from(row_dir).cross(col_dir.into()).to_array()).ok_or_else(bad_iop)?;
    let ps = h0.pixel_spacing.unwrap_or([1.0, 1.0]);
    if !(ps[0].abs() > 0.0 && ps[1].abs() > 0.0) {
        return Err(VolumeError::field(
            &h0.path,
            "PixelSpacing",
            "two positive spacings",
            format!("{ps:?}"),
        ));
    }
    let thickness = h0.thickness;

    let mut slices = Vec::new();
    for (fi, h) in stack.iter().enumerate() {
        let per_frame = h.frame_positions.len() == h.frames;
        for fr in 0..h.frames {
            let pos = if per_frame {
                h.frame_positions[fr]
            } else {
                let dz = thickness.unwrap_or(1.0);
                let base = h
                    .position
                    .unwrap_or([0.0, 0.0, h.instance.unwrap_or(fi as i64) as f64 * dz]);
                (DVec3::from(base) + DVec3::from(normal) * dz * fr as f64).to_array()
            };
            let mut temporal = h.temporal.clone();
            if let Some(Some(t)) = h.frame_temporal.get(fr).filter(|_| h.frame_temporal.len() == h.frames) {
                temporal.position = Some(*t);
            }
            slices.push(Slice {
                file: fi,
                frame: fr,
                pos,
                along: DVec3::from(pos).dot(normal.into()),
                temporal,
                instance: h.instance,
            });
        }
    }
    let per = h0.rows * h0.cols;
    let frame_of = |s: &Slice| -> &[u8] {
        let b = pixels[s.file].as_bytes();
        let w = b.len() / (stack[s.file].frames * per);
        &b[s.frame * per * w..(s.frame + 1) * per * w]
    };
    slices.sort_by(|a, b| {
        a.along
            .total_cmp(&b.along)
            .then(
                a.temporal
                    .sort_key()
                    .partial_cmp(&b.temporal.sort_key())
                    .unwrap_or(std::cmp::Ordering::Equal),
            )
            .then(a.instance.cmp(&b.instance))
            .then(a.file.cmp(&b.file))
            .then(a.frame.cmp(&b.frame))
    });
    // Equal positions (to 1 % of the in-plane spacing) form one group: its images are timesteps.
    let tol = 0.01 * ps[0].abs().min(ps[1].abs()).max(1e-6);
    let mut groups: Vec<Vec<&Slice>> = Vec::new();
    for s in &slices {
        match groups.last_mut() {
            Some(g) if (s.along - g[0].along).abs() <= tol => g.push(s),
            _ => groups.push(vec![s]),
        }
    }
    let mut same_pixels = Vec::new();
    let mut by_instance = false;
    for g in &mut groups {
        let mut kept: Vec<&Slice> = Vec::with_capacity(g.len());
        for &s in g.iter() {
            let Some(&k) = kept.iter().find(|k| k.temporal == s.temporal) else {
                kept.push(s);
                continue;
            };
            let (a, b) = (&stack[k.file], &stack[s.file]);
            if frame_of(k) == frame_of(s) && a.rescale == b.rescale {
                same_pixels.push(format!("{} (as {})", short(&b.path), short(&a.path)));
            } else if k.instance.is_some() && s.instance.is_some() && k.instance != s.instance {
                by_instance = true;
                kept.push(s);
            } else {
                return Err(VolumeError::field(
                    &b.path,
                    "ImagePositionPatient",
                    format!(
                        "one image at {:?} per time point, or a temporal attribute (TemporalPositionIdentifier, TriggerTime, AcquisitionNumber, AcquisitionTime, InstanceNumber) telling {} and it apart",
                        s.pos,
                        a.path.display()
                    ),
                    "a different image at the same position with the same time",
                ));
            }
        }
        *g = kept;
    }
    if !same_pixels.is_empty() {
        notes.push(format!(
            "{} images identical to another at the same position and time set aside: {}",
            same_pixels.len(),
            same_pixels.join(", ")
        ));
    }
    if by_instance {
        notes.push("images at one position differ only in InstanceNumber: read as timesteps in that order".into());
    }
    let t = groups[0].len();
    if let Some(g) = groups.iter().find(|g| g.len() != t) {
        return Err(VolumeError::field(
            &stack[g[0].file].path,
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
            notes.push("slice positions are not evenly spaced (a missing slice?); using their mean spacing".into());
        }
        d
    } else {
        thickness.unwrap_or(1.0)
    };

    let ty = h0.voxel_type();
    let n = super::checked_count(&h0.path, "Rows×Columns×slices", &[h0.cols, h0.rows, nz, t])?;
    let mut data = super::alloc(&h0.path, ty, n)?;
    {
        let out = data.as_bytes_mut();
        let need = per * ty.size();
        for (z, g) in groups.iter().enumerate() {
            for (ti, s) in g.iter().enumerate() {
                let dst = (ti * nz + z) * need;
                out[dst..dst + need].copy_from_slice(frame_of(s));
            }
        }
    }

    let mut v = Volume::new(name, [h0.cols, h0.rows, nz], t, data);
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
    let (s0, i0) = h0.rescale;
    if stack.iter().all(|h| h.rescale == h0.rescale) {
        v.value_scale = s0;
        v.value_offset = i0;
    } else {
        // Per-file rescale (PET, some MR): apply it and keep f32 values.
        notes.push("RescaleSlope/Intercept differ between files: samples converted to f32 data units".into());
        let mut out = vec![0f32; n];
        for (z, g) in groups.iter().enumerate() {
            for (ti, s) in g.iter().enumerate() {
                let (sl, ic) = stack[s.file].rescale;
                let base = (ti * nz + z) * per;
                for k in 0..per {
                    out[base + k] = (v.data.get_f64(base + k) * sl + ic) as f32;
                }
            }
        }
        v.data = VoxelData::F32(out.into());
    }
    if h0.modality.as_deref() == Some("CT") {
        v.value_unit = Some("HU".into());
    }
    if t > 1 {
        v.time_step_s = h0.repetition_ms.map(|ms| ms / 1000.0).filter(|d| *d > 0.0);
    }
    v.notes = notes;
    v.update_stats();
    Ok(v)
}
