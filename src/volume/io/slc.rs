//! SLC (VolVis "slice") files: an ASCII header, a 3-plane RGB icon, then per slice either raw bytes
//! or `"<n> X"` followed by n bytes of run-length code (`b & 0x7f` = count, 0 ends the slice; the
//! high bit set means copy the next count bytes, else repeat the next byte count times).

use super::checked_count;
use crate::volume::{Volume, VolumeError, VoxelData};
use std::path::Path;

struct Cursor<'a> {
    b: &'a [u8],
    p: usize,
}

impl Cursor<'_> {
    fn token(&mut self) -> Option<&str> {
        while self.p < self.b.len() && self.b[self.p].is_ascii_whitespace() {
            self.p += 1;
        }
        let s = self.p;
        while self.p < self.b.len() && !self.b[self.p].is_ascii_whitespace() {
            self.p += 1;
        }
        (self.p > s).then(|| std::str::from_utf8(&self.b[s..self.p]).unwrap_or(""))
    }
    fn num<T: std::str::FromStr>(&mut self, path: &Path, field: &str) -> Result<T, VolumeError> {
        let t = self.token().unwrap_or("").to_string();
        t.parse().map_err(|_| {
            VolumeError::field(
                path,
                field,
                "a number",
                if t.is_empty() { "end of file".into() } else { t },
            )
        })
    }
    fn expect_x(&mut self, path: &Path, field: &str) -> Result<(), VolumeError> {
        while self.p < self.b.len() && self.b[self.p] == b' ' {
            self.p += 1;
        }
        if self.b.get(self.p) == Some(&b'X') {
            self.p += 1;
            Ok(())
        } else {
            Err(VolumeError::field(
                path,
                field,
                "`X`",
                self.b
                    .get(self.p)
                    .map(|c| format!("{:?}", *c as char))
                    .unwrap_or("end of file".into()),
            ))
        }
    }
}

pub fn read(path: &Path) -> Result<Volume, VolumeError> {
    let b = super::read_all(path)?;
    let mut c = Cursor { b: &b, p: 0 };
    let magic: u32 = c.num(path, "magic")?;
    if magic != 11111 {
        return Err(VolumeError::field(path, "magic", "11111", magic));
    }
    let (x, y, z): (usize, usize, usize) = (c.num(path, "x size")?, c.num(path, "y size")?, c.num(path, "z size")?);
    let bits: u32 = c.num(path, "bits per voxel")?;
    if bits != 8 {
        return Err(VolumeError::field(path, "bits per voxel", "8", bits));
    }
    let sp: [f64; 3] = [
        c.num(path, "x spacing")?,
        c.num(path, "y spacing")?,
        c.num(path, "z spacing")?,
    ];
    let _unit: i32 = c.num(path, "unit type")?;
    let _origin: i32 = c.num(path, "data origin")?;
    let _model: i32 = c.num(path, "data model")?;
    let compression: i32 = c.num(path, "data compression")?;
    let (iw, ih): (usize, usize) = (c.num(path, "icon width")?, c.num(path, "icon height")?);
    c.expect_x(path, "icon")?;
    let icon = iw
        .checked_mul(ih)
        .and_then(|v| v.checked_mul(3))
        .ok_or_else(|| VolumeError::field(path, "icon size", "a small icon", format!("{iw}×{ih}")))?;
    c.p =
        c.p.checked_add(icon)
            .filter(|&p| p <= b.len())
            .ok_or_else(|| VolumeError::field(path, "icon", format!("{icon} bytes"), "a shorter file (truncated)"))?;
    let n = checked_count(path, "dims", &[x, y, z])?;
    let per = x * y;
    // RLE can expand at most 127:1 per two bytes; a raw slice is `per` bytes.
    let bound = if compression == 1 {
        (b.len() as u64).saturating_mul(64)
    } else {
        b.len() as u64
    };
    if n as u64 > bound {
        return Err(VolumeError::field(
            path,
            "dims",
            format!("{n} voxels"),
            format!("a file of {} bytes that cannot hold them", b.len()),
        ));
    }
    let mut out = vec![0u8; n];
    for k in 0..z {
        let dst = &mut out[k * per..(k + 1) * per];
        let field = format!("slice {}", k + 1);
        if compression == 1 {
            let size: usize = c.num(path, &field)?;
            c.expect_x(path, &field)?;
            let src = b.get(c.p..c.p + size).ok_or_else(|| {
                VolumeError::field(path, &field, format!("{size} bytes"), "a shorter file (truncated)")
            })?;
            c.p += size;
            rle_decode(src, dst)
                .map_err(|m| VolumeError::field(path, &field, format!("{per} voxels of run-length code"), m))?;
        } else if compression == 0 {
            let src = b.get(c.p..c.p + per).ok_or_else(|| {
                VolumeError::field(path, &field, format!("{per} bytes"), "a shorter file (truncated)")
            })?;
            dst.copy_from_slice(src);
            c.p += per;
        } else {
            return Err(VolumeError::field(
                path,
                "data compression",
                "0 (none) or 1 (run-length)",
                compression,
            ));
        }
    }
    let mut v = Volume::new(super::raw::display_name(path), [x, y, z], 1, VoxelData::U8(out.into()));
    v.spacing = super::check_spacing(path, "spacing", &sp)?;
    Ok(v)
}

fn rle_decode(src: &[u8], dst: &mut [u8]) -> Result<(), String> {
    let (mut i, mut o) = (0usize, 0usize);
    while i < src.len() {
        let b = src[i];
        i += 1;
        let count = (b & 0x7f) as usize;
        if count == 0 {
            break;
        }
        if o + count > dst.len() {
            return Err(format!("more than {} voxels", dst.len()));
        }
        if b & 0x80 != 0 {
            let s = src.get(i..i + count).ok_or("a copy run past the end of the slice")?;
            dst[o..o + count].copy_from_slice(s);
            i += count;
        } else {
            let v = *src.get(i).ok_or("a repeat run past the end of the slice")?;
            dst[o..o + count].fill(v);
            i += 1;
        }
        o += count;
    }
    if o != dst.len() {
        return Err(format!("{o} voxels"));
    }
    Ok(())
}
