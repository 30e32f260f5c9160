//! Image stacks: numbered PNG or TIFF slices (8- or 16-bit grey; colour images are converted to
//! 8-bit luminance), one slice per file, through the `image` crate.

use crate::volume::{Volume, VolumeError, VoxelData};
use std::path::{Path, PathBuf};

/// True for file names the stack reader takes.
pub fn is_image(p: &Path) -> bool {
    matches!(
        p.extension()
            .map(|e| e.to_string_lossy().to_ascii_lowercase())
            .as_deref(),
        Some("png") | Some("tif") | Some("tiff")
    )
}

enum Slice {
    L8(Vec<u8>),
    L16(Vec<u16>),
}

fn read_slice(p: &Path) -> Result<(u32, u32, Slice), VolumeError> {
    let img = image::ImageReader::open(p)
        .map_err(|e| VolumeError::io(p, e))?
        .with_guessed_format()
        .map_err(|e| VolumeError::io(p, e))?
        .decode()
        .map_err(|e| VolumeError::invalid(p, format!("cannot decode image: {e}")))?;
    let (w, h) = (img.width(), img.height());
    Ok(match img {
        image::DynamicImage::ImageLuma16(b) => (w, h, Slice::L16(b.into_raw())),
        image::DynamicImage::ImageLumaA16(_)
        | image::DynamicImage::ImageRgb16(_)
        | image::DynamicImage::ImageRgba16(_) => (w, h, Slice::L16(img.to_luma16().into_raw())),
        other => (w, h, Slice::L8(other.to_luma8().into_raw())),
    })
}

/// Reads numbered image files (already sorted) as the z slices of a volume.
pub fn read(files: &[PathBuf], name: &str) -> Result<Volume, VolumeError> {
    let first = files
        .first()
        .ok_or_else(|| VolumeError::invalid(name, "no image files"))?;
    let (w, h, s0) = read_slice(first)?;
    let per = w as usize * h as usize;
    let mut data = match s0 {
        Slice::L8(v) => VoxelData::U8(v.into()),
        Slice::L16(v) => VoxelData::U16(v.into()),
    };
    for p in &files[1..] {
        let (wi, hi, s) = read_slice(p)?;
        if (wi, hi) != (w, h) {
            return Err(VolumeError::field(
                p,
                "image size",
                format!("{w}×{h} (as {})", first.display()),
                format!("{wi}×{hi}"),
            ));
        }
        match (&mut data, s) {
            (VoxelData::U8(d), Slice::L8(v)) => d.extend(v),
            (VoxelData::U16(d), Slice::L16(v)) => d.extend(v),
            _ => {
                return Err(VolumeError::field(
                    p,
                    "bit depth",
                    format!("the bit depth of {}", first.display()),
                    "another bit depth",
                ))
            }
        }
    }
    debug_assert_eq!(data.len(), per * files.len());
    Ok(Volume::new(name, [w as usize, h as usize, files.len()], 1, data))
}
