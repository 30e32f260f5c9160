//! NIfTI-1 `.nii`, `.nii.gz` and `.hdr`/`.img` pairs: both byte orders, scl_slope/scl_inter, 3D and
//! 4D, orientation from the sform (preferred) or the qform quaternion (NIfTI world is RAS+).
//!
//! Written here rather than with the `nifti` crate so that every size is checked against the file
//! before anything is allocated, samples stay in their native type, and errors name the field.

use super::{checked_count, file_len, read_samples, unit, Encoding};
use crate::volume::{Endian, Volume, VolumeError, VoxelType};
use std::io::Read;
use std::path::Path;

/// The fields of a NIfTI-1 header that volstudio uses.
#[derive(Clone, Debug)]
struct Header {
    endian: Endian,
    dim: [i16; 8],
    datatype: i16,
    pixdim: [f32; 8],
    vox_offset: f32,
    scl_slope: f32,
    scl_inter: f32,
    xyzt_units: u8,
    qform_code: i16,
    sform_code: i16,
    quatern: [f32; 3],
    qoffset: [f32; 3],
    srow: [[f32; 4]; 3],
    magic: [u8; 4],
}

fn parse_header(path: &Path, h: &[u8; 348]) -> Result<Header, VolumeError> {
    let le = i32::from_le_bytes([h[0], h[1], h[2], h[3]]);
    let be = i32::from_be_bytes([h[0], h[1], h[2], h[3]]);
    let endian = if le == 348 {
        Endian::Little
    } else if be == 348 {
        Endian::Big
    } else if le == 540 || be == 540 {
        return Err(VolumeError::unsupported(
            path,
            "NIfTI-2",
            "convert to NIfTI-1, e.g. with `nifti_tool -copy_image`",
        ));
    } else {
        return Err(VolumeError::field(path, "sizeof_hdr", "348 (NIfTI-1)", le));
    };
    let i16_at = |o: usize| match endian {
        Endian::Little => i16::from_le_bytes([h[o], h[o + 1]]),
        Endian::Big => i16::from_be_bytes([h[o], h[o + 1]]),
    };
    let f32_at = |o: usize| {
        let b = [h[o], h[o + 1], h[o + 2], h[o + 3]];
        match endian {
            Endian::Little => f32::from_le_bytes(b),
            Endian::Big => f32::from_be_bytes(b),
        }
    };
    let mut dim = [0i16; 8];
    let mut pixdim = [0f32; 8];
    for i in 0..8 {
        dim[i] = i16_at(40 + 2 * i);
        pixdim[i] = f32_at(76 + 4 * i);
    }
    let mut srow = [[0f32; 4]; 3];
    for (r, row) in srow.iter_mut().enumerate() {
        for (c, x) in row.iter_mut().enumerate() {
            *x = f32_at(280 + 16 * r + 4 * c);
        }
    }
    Ok(Header {
        endian,
        dim,
        datatype: i16_at(70),
        pixdim,
        vox_offset: f32_at(108),
        scl_slope: f32_at(112),
        scl_inter: f32_at(116),
        xyzt_units: h[123],
        qform_code: i16_at(252),
        sform_code: i16_at(254),
        quatern: [f32_at(256), f32_at(260), f32_at(264)],
        qoffset: [f32_at(268), f32_at(272), f32_at(276)],
        srow,
        magic: [h[344], h[345], h[346], h[347]],
    })
}

fn voxel_type(path: &Path, code: i16) -> Result<VoxelType, VolumeError> {
    Ok(match code {
        2 => VoxelType::U8,
        4 => VoxelType::I16,
        8 => VoxelType::I32,
        16 => VoxelType::F32,
        64 => VoxelType::F64,
        256 => VoxelType::I8,
        512 => VoxelType::U16,
        768 => VoxelType::U32,
        1 | 32 | 128 | 1024 | 1280 | 1536 | 1792 | 2048 | 2304 => {
            return Err(VolumeError::unsupported(
                path,
                format!("NIfTI datatype {code}"),
                "volstudio reads scalar u8, i8, u16, i16, u32, i32, f32 and f64 volumes",
            ))
        }
        other => return Err(VolumeError::field(path, "datatype", "a NIfTI-1 datatype code", other)),
    })
}

fn is_gz(path: &Path) -> bool {
    path.to_string_lossy().to_ascii_lowercase().ends_with(".gz")
}

/// Reads a NIfTI-1 file.
pub fn read(path: &Path) -> Result<Volume, VolumeError> {
    let len = file_len(path)?;
    let gz = is_gz(path);
    let file = super::open(path)?;
    let mut reader: Box<dyn Read> = if gz {
        Box::new(super::Gunzip::new(std::io::BufReader::new(file)))
    } else {
        Box::new(std::io::BufReader::new(file))
    };
    let mut hb = [0u8; 348];
    reader.read_exact(&mut hb).map_err(|e| {
        if e.kind() == std::io::ErrorKind::UnexpectedEof {
            VolumeError::field(path, "header", "348 bytes", "a shorter file (truncated)")
        } else if gz {
            super::corrupt_stream(path, Encoding::Inflating, e)
        } else {
            VolumeError::io(path, e)
        }
    })?;
    let h = parse_header(path, &hb)?;
    let nd = h.dim[0];
    if !(1..=7).contains(&nd) {
        return Err(VolumeError::field(path, "dim[0]", "1 to 7", nd));
    }
    let mut sizes = [1usize; 7];
    for i in 0..nd as usize {
        let d = h.dim[i + 1];
        if d < 1 {
            return Err(VolumeError::field(path, format!("dim[{}]", i + 1), "≥ 1", d));
        }
        sizes[i] = d as usize;
    }
    if sizes[4..].iter().any(|&d| d > 1) {
        return Err(VolumeError::unsupported(
            path,
            format!("a {nd}-D NIfTI with dim[5..] > 1 ({:?})", &h.dim[1..=nd as usize]),
            "volstudio reads 3D and 4D scalar volumes",
        ));
    }
    let ty = voxel_type(path, h.datatype)?;
    let n = checked_count(path, "dim", &sizes[..4])?;
    let single = &h.magic == b"n+1\0";
    super::region::layout([sizes[0], sizes[1], sizes[2]], sizes[3], None);
    let pair = &h.magic == b"ni1\0" || !single;
    let data = if single {
        if !(h.vox_offset.is_finite() && h.vox_offset >= 348.0) {
            return Err(VolumeError::field(
                path,
                "vox_offset",
                "≥ 348 in a single .nii file",
                h.vox_offset,
            ));
        }
        let skip = h.vox_offset as u64 - 348;
        std::io::copy(&mut (&mut reader).take(skip), &mut std::io::sink()).map_err(|e| VolumeError::io(path, e))?;
        if gz {
            read_samples(path, "dim", reader, len, ty, n, h.endian, Encoding::Inflating, false)?
        } else {
            super::region::at(path, h.vox_offset as u64);
            read_samples(
                path,
                "dim",
                reader,
                len.saturating_sub(h.vox_offset as u64),
                ty,
                n,
                h.endian,
                Encoding::Raw,
                false,
            )?
        }
    } else {
        debug_assert!(pair);
        // .hdr/.img pair (also Analyze 7.5): the samples are in the .img beside the header.
        let s = path.to_string_lossy();
        let base = s.trim_end_matches(".gz");
        let base = base.strip_suffix(".hdr").or(base.strip_suffix(".HDR")).unwrap_or(base);
        let img = [".img", ".img.gz", ".IMG"]
            .iter()
            .map(|e| std::path::PathBuf::from(format!("{base}{e}")))
            .find(|p| p.exists())
            .ok_or_else(|| {
                VolumeError::field(
                    path,
                    "magic",
                    "n+1 (single file), or an .img file beside the .hdr",
                    String::from_utf8_lossy(&h.magic),
                )
            })?;
        let ilen = file_len(&img)?;
        let f = super::open(&img)?;
        let mut r: Box<dyn Read> = if is_gz(&img) {
            Box::new(super::Gunzip::new(std::io::BufReader::new(f)))
        } else {
            Box::new(f)
        };
        let off = if h.vox_offset.is_finite() && h.vox_offset > 0.0 {
            h.vox_offset as u64
        } else {
            0
        };
        std::io::copy(&mut (&mut r).take(off), &mut std::io::sink()).map_err(|e| VolumeError::io(&img, e))?;
        let (avail, enc) = if is_gz(&img) {
            (ilen, Encoding::Inflating)
        } else {
            super::region::at(&img, off);
            (ilen.saturating_sub(off), Encoding::Raw)
        };
        read_samples(&img, "dim", r, avail, ty, n, h.endian, enc, false)?
    };
    let mut v = Volume::new(
        super::raw::display_name(path),
        super::region::dims([sizes[0], sizes[1], sizes[2]]),
        sizes[3],
        data,
    );
    if h.scl_slope.is_finite() && h.scl_slope != 0.0 && h.scl_inter.is_finite() {
        v.value_scale = h.scl_slope as f64;
        v.value_offset = h.scl_inter as f64;
        v.update_stats();
    }
    for a in 0..3 {
        let p = h.pixdim[a + 1].abs() as f64;
        v.spacing[a] = if p.is_finite() && p > 0.0 { p } else { 1.0 };
    }
    if h.sform_code > 0 {
        for a in 0..3 {
            let col = [h.srow[0][a] as f64, h.srow[1][a] as f64, h.srow[2][a] as f64];
            let len = (col[0] * col[0] + col[1] * col[1] + col[2] * col[2]).sqrt();
            if let Some(u) = unit(col) {
                v.axes[a] = u;
                v.spacing[a] = len;
            }
        }
        v.origin = [h.srow[0][3] as f64, h.srow[1][3] as f64, h.srow[2][3] as f64];
        if !v.origin.iter().all(|o| o.is_finite()) {
            return Err(VolumeError::field(
                path,
                "srow_x/y/z[3]",
                "a finite origin",
                format!("{:?}", v.origin),
            ));
        }
    } else if h.qform_code > 0 {
        let [b, c, d] = h.quatern.map(|x| x as f64);
        let a = (1.0 - (b * b + c * c + d * d)).max(0.0).sqrt();
        let r = [
            [
                a * a + b * b - c * c - d * d,
                2.0 * (b * c - a * d),
                2.0 * (b * d + a * c),
            ],
            [
                2.0 * (b * c + a * d),
                a * a + c * c - b * b - d * d,
                2.0 * (c * d - a * b),
            ],
            [
                2.0 * (b * d - a * c),
                2.0 * (c * d + a * b),
                a * a + d * d - c * c - b * b,
            ],
        ];
        let qfac = if h.pixdim[0] < 0.0 { -1.0 } else { 1.0 };
        for ax in 0..3 {
            let s = if ax == 2 { qfac } else { 1.0 };
            if let Some(u) = unit([r[0][ax] * s, r[1][ax] * s, r[2][ax] * s]) {
                v.axes[ax] = u;
            }
        }
        v.origin = h.qoffset.map(|x| x as f64);
        if !v.origin.iter().all(|o| o.is_finite()) {
            return Err(VolumeError::field(
                path,
                "qoffset_x/y/z",
                "a finite origin",
                format!("{:?}", v.origin),
            ));
        }
    }
    v.spacing_unit = match h.xyzt_units & 0x07 {
        1 => Some("m".into()),
        2 => Some("mm".into()),
        3 => Some("µm".into()),
        _ => None,
    };
    if v.timesteps > 1 {
        let dt = h.pixdim[4] as f64;
        let scale = match h.xyzt_units & 0x38 {
            16 => 1e-3,
            24 => 1e-6,
            _ => 1.0,
        };
        if dt.is_finite() && dt > 0.0 {
            v.time_step_s = Some(dt * scale);
        }
    }
    Ok(v)
}
