//! Reading a volume from bytes in memory, one format at a time: what the fuzz targets
//! (`fuzz/`) and their regression tests call. The readers work on paths (detached headers name
//! their data files), so the bytes are written to a fresh temporary folder first.
//!
//! Formats with two files take one input cut at the first [`SPLIT`] marker: the header before it,
//! the data file after it (named as the seeds' headers name it).

use super::{load, LoadOptions, Volume, VolumeError};
use std::path::Path;

/// Separates a header from its data file in one input.
pub const SPLIT: &[u8] = b"\0--volstudio-split--\0";

/// The inputs [`read_bytes`] takes, one per reader.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ByteFormat {
    /// `.nrrd` (attached data), or `.nhdr` + `data.raw` when split.
    Nrrd,
    /// `.mha`, or `.mhd` + `data.raw` when split.
    MetaImage,
    /// `.nii`; the first byte chooses: even, the rest as `.nii`; odd, the rest gzipped into a
    /// `.nii.gz` (so that the fuzzer explores the reader behind the decompressor, not only gzip).
    Nifti,
    /// One `.dcm` file alone in its folder.
    Dicom,
    /// Legacy `.vtk`.
    Vtk,
    /// XML `.vti`.
    Vti,
    /// `.slc`.
    Slc,
    /// A vtk.js folder: `index.json`, and `data/data.bin` when split.
    VtkJs,
    /// Voreen `.dat` + `data.raw` (split).
    VoreenDat,
    /// One PNG or TIFF slice (by magic bytes).
    Image,
}

impl ByteFormat {
    pub const ALL: [ByteFormat; 10] = [
        ByteFormat::Nrrd,
        ByteFormat::MetaImage,
        ByteFormat::Nifti,
        ByteFormat::Dicom,
        ByteFormat::Vtk,
        ByteFormat::Vti,
        ByteFormat::Slc,
        ByteFormat::VtkJs,
        ByteFormat::VoreenDat,
        ByteFormat::Image,
    ];

    /// The fuzz target's name.
    pub fn name(self) -> &'static str {
        match self {
            ByteFormat::Nrrd => "nrrd",
            ByteFormat::MetaImage => "metaimage",
            ByteFormat::Nifti => "nifti",
            ByteFormat::Dicom => "dicom",
            ByteFormat::Vtk => "vtk",
            ByteFormat::Vti => "vti",
            ByteFormat::Slc => "slc",
            ByteFormat::VtkJs => "vtkjs",
            ByteFormat::VoreenDat => "voreen",
            ByteFormat::Image => "image",
        }
    }

    pub fn from_name(name: &str) -> Option<ByteFormat> {
        ByteFormat::ALL.into_iter().find(|f| f.name() == name)
    }
}

fn split(data: &[u8]) -> (&[u8], Option<&[u8]>) {
    match data.windows(SPLIT.len()).position(|w| w == SPLIT) {
        Some(i) => (&data[..i], Some(&data[i + SPLIT.len()..])),
        None => (data, None),
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), VolumeError> {
    std::fs::write(path, bytes).map_err(|e| VolumeError::io(path, e))
}

/// Reads `data` as `format` through the same readers a file takes.
pub fn read_bytes(format: ByteFormat, data: &[u8]) -> Result<Volume, VolumeError> {
    let dir = tempfile::tempdir().map_err(|e| VolumeError::io(std::env::temp_dir(), e))?;
    let d = dir.path();
    let (head, tail) = split(data);
    let target = match format {
        ByteFormat::Nrrd | ByteFormat::MetaImage => {
            let ext = match (format, tail.is_some()) {
                (ByteFormat::Nrrd, false) => "nrrd",
                (ByteFormat::Nrrd, true) => "nhdr",
                (_, false) => "mha",
                (_, true) => "mhd",
            };
            if let Some(t) = tail {
                write(&d.join("data.raw"), t)?;
            }
            let p = d.join(format!("volume.{ext}"));
            write(&p, head)?;
            p
        }
        ByteFormat::Nifti => {
            let (mode, rest) = data.split_first().map(|(m, r)| (*m, r)).unwrap_or((0, &[]));
            if mode % 2 == 0 {
                let p = d.join("volume.nii");
                write(&p, rest)?;
                p
            } else {
                use std::io::Write;
                let mut z = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
                z.write_all(rest).map_err(|e| VolumeError::io(d, e))?;
                let p = d.join("volume.nii.gz");
                write(&p, &z.finish().map_err(|e| VolumeError::io(d, e))?)?;
                p
            }
        }
        ByteFormat::Dicom => {
            let p = d.join("image.dcm");
            write(&p, data)?;
            p
        }
        ByteFormat::Vtk | ByteFormat::Vti | ByteFormat::Slc => {
            let ext = match format {
                ByteFormat::Vtk => "vtk",
                ByteFormat::Vti => "vti",
                _ => "slc",
            };
            let p = d.join(format!("volume.{ext}"));
            write(&p, data)?;
            p
        }
        ByteFormat::VtkJs => {
            let root = d.join("volume.vti");
            std::fs::create_dir_all(root.join("data")).map_err(|e| VolumeError::io(&root, e))?;
            write(&root.join("index.json"), head)?;
            if let Some(t) = tail {
                write(&root.join("data").join("data.bin"), t)?;
            }
            root
        }
        ByteFormat::VoreenDat => {
            write(&d.join("data.raw"), tail.unwrap_or(&[]))?;
            let p = d.join("volume.dat");
            write(&p, head)?;
            p
        }
        ByteFormat::Image => {
            let ext = if data.starts_with(b"\x89PNG") { "png" } else { "tif" };
            let p = d.join(format!("slice.{ext}"));
            write(&p, data)?;
            p
        }
    };
    let spec = target.to_string_lossy().into_owned();
    load(&spec, &LoadOptions::default())
}

/// What must hold of any volume a reader returns, whatever its input: as many samples as its
/// dims say, positive finite spacing, unit axes, finite statistics that bound the samples.
pub fn check_invariants(v: &Volume) -> Result<(), String> {
    let n = v.dims.iter().product::<usize>() * v.timesteps;
    if v.dims.contains(&0) || v.timesteps == 0 {
        return Err(format!("empty dims {:?} × {}", v.dims, v.timesteps));
    }
    if v.data.len() != n {
        return Err(format!(
            "{} samples for dims {:?} × {} timesteps",
            v.data.len(),
            v.dims,
            v.timesteps
        ));
    }
    if !v.spacing.iter().all(|s| s.is_finite() && *s > 0.0) {
        return Err(format!("spacing {:?}", v.spacing));
    }
    if !v.origin.iter().all(|o| o.is_finite()) {
        return Err(format!("origin {:?}", v.origin));
    }
    for a in &v.axes {
        let len = a.iter().map(|c| c * c).sum::<f64>().sqrt();
        if !((len - 1.0).abs() < 1e-6) {
            return Err(format!("axis {a:?} is not a unit vector"));
        }
    }
    if !(v.value_scale.is_finite() && v.value_offset.is_finite()) {
        return Err(format!("rescale {} · raw + {}", v.value_scale, v.value_offset));
    }
    let finite = n as u64 - v.stats.nan_count - v.stats.inf_count;
    if finite > 0 && !(v.stats.min.is_finite() && v.stats.max.is_finite() && v.stats.min <= v.stats.max) {
        return Err(format!(
            "range {} … {} over {finite} finite samples",
            v.stats.min, v.stats.max
        ));
    }
    Ok(())
}

/// One fuzz input: reading must return a volume that keeps [`check_invariants`] or an error that
/// names a file; anything else (a panic, a hang, an allocation beyond the input's means) is the
/// fuzzer's finding.
pub fn fuzz_one(format: ByteFormat, data: &[u8]) {
    match read_bytes(format, data) {
        Ok(v) => {
            if let Err(e) = check_invariants(&v) {
                panic!("{}: a volume that breaks an invariant: {e}", format.name());
            }
        }
        Err(e) => assert!(
            !e.path().as_os_str().is_empty() && !e.to_string().is_empty(),
            "an error that names no file: {e}"
        ),
    }
}

/// One preset fuzz input: parsing must return a preset that validates or round-trips, or an
/// error; never a panic.
pub fn fuzz_preset(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    if let Ok(loaded) = crate::preset::Preset::from_json(text, "fuzz input") {
        let again = crate::preset::Preset::from_json(&loaded.preset.to_json(), "round trip");
        assert!(
            again.is_ok(),
            "a loaded preset does not load again after saving: {:?}",
            again.err()
        );
    }
}
