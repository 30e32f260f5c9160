//! Opening a VOLUME argument: a file, a folder, a glob, a built-in phantom `synth:NAME[:N]`, or a
//! headless raw file or slice stack described by `--raw` options. The format is chosen from the
//! extension and confirmed by magic bytes.

use super::io::{self, dicom, stack};
use super::{synth, Endian, Volume, VolumeError, VoxelType};
use std::path::{Path, PathBuf};

/// How to read headerless raw data (`--raw TYPE --dims X,Y[,Z[,T]] [--endian] [--spacing] [--skip]`).
#[derive(Clone, Debug, PartialEq)]
pub struct RawOptions {
    pub voxel_type: VoxelType,
    /// X,Y for a slice stack (Z from the file count); X,Y,Z or X,Y,Z,T for one file.
    pub dims: Vec<usize>,
    pub endian: Endian,
    /// World units per voxel; 1 if not given.
    pub spacing: Option<[f64; 3]>,
    /// Bytes to skip at the start of each file.
    pub skip: u64,
}

/// Options for [`load`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadOptions {
    pub raw: Option<RawOptions>,
    /// The DICOM series to open from a folder holding several (a SeriesInstanceUID).
    pub series: Option<String>,
}

/// Opens a volume. `spec` is a path, a folder, a glob (`slices/*.png`) or `synth:NAME[:N]`.
pub fn load(spec: &str, opt: &LoadOptions) -> Result<Volume, VolumeError> {
    if let Some(rest) = spec.strip_prefix("synth:") {
        return synth::from_spec(rest);
    }
    let is_glob = spec.contains(['*', '?', '[']);
    let path = Path::new(spec);
    if let Some(raw) = &opt.raw {
        let files = if is_glob {
            expand_glob(spec)?
        } else if path.is_dir() {
            list_dir(path)?
        } else {
            vec![path.to_path_buf()]
        };
        return if files.len() == 1 && raw.dims.len() >= 3 {
            io::raw::read_file(&files[0], raw)
        } else {
            io::raw::read_stack(&files, raw)
        };
    }
    if is_glob {
        let files = expand_glob(spec)?;
        return read_file_list(&files, spec, opt);
    }
    if path.is_dir() {
        if path.join("index.json").is_file() {
            return io::vtkjs::read(path);
        }
        let files = list_dir(path)?;
        return read_file_list(&files, spec, opt);
    }
    if !path.exists() {
        return Err(VolumeError::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder"),
        ));
    }
    read_file(path, opt)
}

/// The formats volstudio reads from a single file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    Nrrd,
    MetaImage,
    Nifti,
    Dicom,
    VtkLegacy,
    Vti,
    Slc,
    VoreenDat,
    Image,
}

/// Chooses the format of a file from its extension, then from its first bytes.
pub fn detect_format(path: &Path) -> Result<Format, VolumeError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_default();
    let by_ext = if name.ends_with(".nrrd") || name.ends_with(".nhdr") {
        Some(Format::Nrrd)
    } else if name.ends_with(".mhd") || name.ends_with(".mha") {
        Some(Format::MetaImage)
    } else if name.ends_with(".nii") || name.ends_with(".nii.gz") || name.ends_with(".hdr") {
        Some(Format::Nifti)
    } else if name.ends_with(".dcm") || name.ends_with(".ima") {
        Some(Format::Dicom)
    } else if name.ends_with(".vtk") {
        Some(Format::VtkLegacy)
    } else if name.ends_with(".vti") {
        Some(Format::Vti)
    } else if name.ends_with(".slc") {
        Some(Format::Slc)
    } else if name.ends_with(".dat") {
        Some(Format::VoreenDat)
    } else if stack::is_image(path) {
        Some(Format::Image)
    } else {
        None
    };
    if let Some(f) = by_ext {
        return Ok(f);
    }
    // By magic bytes.
    use std::io::Read;
    let mut head = vec![0u8; 512];
    let k = io::open(path)?.read(&mut head).map_err(|e| VolumeError::io(path, e))?;
    head.truncate(k);
    let text = String::from_utf8_lossy(&head);
    Ok(if head.starts_with(b"NRRD") {
        Format::Nrrd
    } else if text.to_ascii_lowercase().starts_with("# vtk datafile") {
        Format::VtkLegacy
    } else if text.contains("<VTKFile") {
        Format::Vti
    } else if head.starts_with(b"11111") {
        Format::Slc
    } else if head.len() >= 132 && &head[128..132] == b"DICM" {
        Format::Dicom
    } else if head.len() >= 348 && (head[..4] == 348i32.to_le_bytes() || head[..4] == 348i32.to_be_bytes()) {
        Format::Nifti
    } else if text.contains("NDims") || text.starts_with("ObjectType") {
        Format::MetaImage
    } else if text.contains("ObjectFileName") {
        Format::VoreenDat
    } else if head.starts_with(b"\x89PNG") || head.starts_with(b"II*\0") || head.starts_with(b"MM\0*") {
        Format::Image
    } else {
        let stem = path.with_extension("");
        let siblings: Vec<String> = ["nhdr", "mhd", "dat"]
            .iter()
            .map(|e| stem.with_extension(e))
            .filter(|p| p.exists())
            .map(|p| p.display().to_string())
            .collect();
        let hint = if siblings.is_empty() {
            "for headerless raw data give --raw TYPE --dims X,Y,Z [--endian big|little] [--spacing X,Y,Z] [--skip BYTES]".to_string()
        } else {
            format!("open its header instead: {}", siblings.join(", "))
        };
        return Err(VolumeError::unsupported(path, "a file of unknown format", hint));
    })
}

/// Whether `spec` is one file whose samples [`io::region`] reads by region: headerless raw with
/// `--raw TYPE --dims X,Y,Z[,T]`, NRRD, MetaImage or NIfTI (the reader may still refuse a layout
/// it does not cover).
pub fn regional(spec: &str, opt: &LoadOptions) -> bool {
    let path = Path::new(spec);
    if spec.starts_with("synth:") || spec.contains(['*', '?', '[']) || !path.is_file() {
        return false;
    }
    match &opt.raw {
        Some(raw) => raw.dims.len() >= 3,
        None => matches!(
            detect_format(path),
            Ok(Format::Nrrd | Format::MetaImage | Format::Nifti)
        ),
    }
}

/// Reads the one file `spec` names, for [`io::region`] ([`regional`] says which).
pub fn read_one(spec: &str, opt: &LoadOptions) -> Result<Volume, VolumeError> {
    let path = Path::new(spec);
    match &opt.raw {
        Some(raw) => io::raw::read_file(path, raw),
        None => read_file(path, opt),
    }
}

fn read_file(path: &Path, opt: &LoadOptions) -> Result<Volume, VolumeError> {
    match detect_format(path)? {
        Format::Nrrd => io::nrrd::read(path),
        Format::MetaImage => io::metaimage::read(path),
        Format::Nifti => io::nifti::read(path),
        Format::VtkLegacy => io::vtk::read(path),
        Format::Vti => io::vti::read(path),
        Format::Slc => io::slc::read(path),
        Format::VoreenDat => io::raw::read_voreen_dat(path),
        Format::Image => stack::read(&[path.to_path_buf()], &io::raw::display_name(path)),
        Format::Dicom => {
            // One file of a series: read the series in its folder.
            let dir = path
                .parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new("."));
            dicom::read_named(path, &list_dir(dir)?, opt.series.as_deref())
        }
    }
}

fn read_file_list(files: &[PathBuf], spec: &str, opt: &LoadOptions) -> Result<Volume, VolumeError> {
    let name = Path::new(spec.split(['*', '?', '[']).next().unwrap_or(spec));
    let name = io::raw::display_name(name);
    if files.iter().all(|p| dicom::is_dicom(p)) {
        return dicom::read_series(files, &name, opt.series.as_deref());
    }
    if files.iter().all(|p| stack::is_image(p)) {
        return stack::read(files, &name);
    }
    let dicoms: Vec<PathBuf> = files.iter().filter(|p| dicom::is_dicom(p)).cloned().collect();
    if !dicoms.is_empty() {
        return dicom::read_series(&dicoms, &name, opt.series.as_deref());
    }
    let images: Vec<PathBuf> = files.iter().filter(|p| stack::is_image(p)).cloned().collect();
    if images.len() > 1 {
        return stack::read(&images, &name);
    }
    if files.len() == 1 {
        return read_file(&files[0], opt);
    }
    Err(VolumeError::unsupported(
        spec,
        format!(
            "a folder or glob of {} files that are neither DICOM nor PNG/TIFF slices",
            files.len()
        ),
        "for raw slices give --raw TYPE --dims X,Y [--endian big|little] [--spacing X,Y,Z] [--skip BYTES]",
    ))
}

/// The DICOM series (stacks of one size and orientation) that `spec` (a folder, a file of one, or a
/// glob) holds, largest first: what `--series UID` chooses from.
pub fn dicom_series(spec: &str) -> Result<Vec<dicom::SeriesInfo>, VolumeError> {
    let path = Path::new(spec);
    let files = if spec.contains(['*', '?', '[']) {
        expand_glob(spec)?
    } else if path.is_dir() {
        list_dir(path)?
    } else {
        list_dir(
            path.parent()
                .filter(|p| !p.as_os_str().is_empty())
                .unwrap_or(Path::new(".")),
        )?
    };
    let series = dicom::list_series(&files)?;
    if series.is_empty() {
        return Err(VolumeError::field(spec, "folder", "DICOM images", "none"));
    }
    Ok(series)
}

/// The regular, non-hidden files of a folder, sorted numerically; an empty folder is an error.
pub fn list_dir(dir: &Path) -> Result<Vec<PathBuf>, VolumeError> {
    let rd = std::fs::read_dir(dir).map_err(|e| VolumeError::io(dir, e))?;
    let mut files = Vec::new();
    for e in rd {
        let e = e.map_err(|e| VolumeError::io(dir, e))?;
        let p = e.path();
        let hidden = p.file_name().is_some_and(|n| n.to_string_lossy().starts_with('.'));
        if !hidden && p.is_file() {
            files.push(p);
        }
    }
    if files.is_empty() {
        return Err(VolumeError::field(dir, "folder", "volume files", "an empty folder"));
    }
    io::sort_numerically(&mut files);
    Ok(files)
}

fn expand_glob(pattern: &str) -> Result<Vec<PathBuf>, VolumeError> {
    let paths = glob::glob(pattern).map_err(|e| VolumeError::field(pattern, "glob", "a valid pattern", e))?;
    let mut files: Vec<PathBuf> = paths.filter_map(Result::ok).filter(|p| p.is_file()).collect();
    if files.is_empty() {
        return Err(VolumeError::field(pattern, "glob", "matching files", "no match"));
    }
    io::sort_numerically(&mut files);
    Ok(files)
}
