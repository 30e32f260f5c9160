//! One DICOM file through dicom-rs: the header that the series rules and the geometry need, and
//! its pixels decoded to stored values, the same whatever the transfer syntax or byte order.
//!
//! dicom-rs parses the file and decodes encapsulated pixel data (JPEG baseline, extended and
//! lossless, JPEG-LS, JPEG 2000, RLE, deflate). What it leaves to the caller is done here, on the
//! decoded samples: HighBit/BitsStored masking and sign extension, BitsAllocated 1 unpacking,
//! pixel padding, MONOCHROME1 inversion, and float pixel data.

use crate::volume::{VolumeError, VoxelData, VoxelType};
use dicom_core::Tag;
use dicom_dictionary_std::tags;
use dicom_object::{DefaultDicomObject, InMemDicomObject, OpenFileOptions};
use dicom_pixeldata::PixelDecoder;
use std::path::{Path, PathBuf};

/// The largest ratio of decoded to file size accepted before decoding (JPEG-LS and JPEG 2000 can
/// code a flat image in a few bytes, so this is loose; it stops a lying header from allocating).
const MAX_DECODE_RATIO: u64 = 4096;
/// Decoded sizes below this are always allowed.
const MIN_DECODE_BOUND: u64 = 64 << 20;

/// What a series' temporal attributes say about one image; images at one position are told apart
/// in time by these, in this order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Temporal {
    /// TemporalPositionIdentifier (0020,0100), or TemporalPositionIndex (0020,9128) of a frame.
    pub position: Option<i64>,
    /// TriggerTime (0018,1060), ms.
    pub trigger_ms: Option<f64>,
    /// AcquisitionNumber (0020,0012).
    pub acquisition: Option<i64>,
    /// AcquisitionTime (0008,0032), seconds since midnight.
    pub time_s: Option<f64>,
}

impl Temporal {
    pub fn sort_key(&self) -> (i64, f64, i64, f64) {
        (
            self.position.unwrap_or(i64::MIN),
            self.trigger_ms.unwrap_or(f64::NEG_INFINITY),
            self.acquisition.unwrap_or(i64::MIN),
            self.time_s.unwrap_or(f64::NEG_INFINITY),
        )
    }
}

/// The float pixel data elements (7FE0,0008) and (7FE0,0009).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FloatPixels {
    F32,
    F64,
}

/// The header of one image file.
#[derive(Clone, Debug)]
pub struct Header {
    pub path: PathBuf,
    pub transfer_syntax: String,
    pub sop_instance: Option<String>,
    /// SeriesInstanceUID; empty where the file has none.
    pub series: String,
    pub series_number: Option<i64>,
    pub series_description: Option<String>,
    pub modality: Option<String>,
    pub rows: usize,
    pub cols: usize,
    pub frames: usize,
    pub bits_allocated: u16,
    pub bits_stored: u16,
    pub high_bit: u16,
    pub signed: bool,
    pub samples_per_pixel: u16,
    pub photometric: String,
    pub float: Option<FloatPixels>,
    /// ImageOrientationPatient (top level or functional groups).
    pub orientation: Option<[f64; 6]>,
    /// ImagePositionPatient of the file (single-frame images).
    pub position: Option<[f64; 3]>,
    /// Per-frame positions of an enhanced multi-frame object.
    pub frame_positions: Vec<[f64; 3]>,
    /// Per-frame temporal position index of an enhanced multi-frame object.
    pub frame_temporal: Vec<Option<i64>>,
    /// PixelSpacing: row spacing, column spacing (mm).
    pub pixel_spacing: Option<[f64; 2]>,
    /// SpacingBetweenSlices, else SliceThickness (mm).
    pub thickness: Option<f64>,
    /// RescaleSlope, RescaleIntercept.
    pub rescale: (f64, f64),
    /// PixelPaddingValue and PixelPaddingRangeLimit, as stored values.
    pub padding: Option<(i64, Option<i64>)>,
    pub instance: Option<i64>,
    pub temporal: Temporal,
    pub repetition_ms: Option<f64>,
}

/// True if the file starts like a DICOM Part 10 file (`DICM` after the 128-byte preamble).
pub fn is_dicom(path: &Path) -> bool {
    use std::io::Read;
    let mut b = [0u8; 132];
    std::fs::File::open(path).and_then(|mut f| f.read_exact(&mut b)).is_ok() && &b[128..132] == b"DICM"
}

fn parse_error(path: &Path, e: impl std::fmt::Display) -> VolumeError {
    VolumeError::invalid(path, format!("not a readable DICOM file: {e}"))
}

/// The explicit VRs with a 2-byte length (PS3.5 Table 7.1-2); every other, an unknown or damaged
/// one included, has a 2-byte reserved field and a 4-byte length (dicom-rs reads an unknown VR as
/// UN), so the length checks below read headers as dicom-rs will.
const SHORT_VRS: [&[u8; 2]; 21] = [
    b"AE", b"AS", b"AT", b"CS", b"DA", b"DS", b"DT", b"FL", b"FD", b"IS", b"LO", b"LT", b"PN", b"SH", b"SL", b"SS",
    b"ST", b"TM", b"UI", b"UL", b"US",
];

fn long_vr(vr: &[u8]) -> bool {
    !SHORT_VRS.iter().any(|v| &v[..] == vr)
}

/// The file from its `DICM` on, with a FileMetaInformationGroupLength (0002,0000) put in where
/// the writer left it out (dicom-rs needs it; older writers omit it).
fn with_group_length(bytes: &[u8]) -> std::borrow::Cow<'_, [u8]> {
    let body = &bytes[128..];
    if body.get(4..8) == Some(&[2, 0, 0, 0]) {
        return body.into();
    }
    let meta = Walker::meta(body);
    let mut p = 4;
    while body.get(p..p + 2) == Some(&[2, 0]) && p + 8 <= body.len() {
        let Some((_, len, hdr)) = meta.explicit_header(p, body.len()) else {
            break;
        };
        p = p.saturating_add(hdr).saturating_add(len as usize);
    }
    let group = (p.min(body.len()) - 4) as u32;
    let mut out = Vec::with_capacity(body.len() + 12);
    out.extend_from_slice(b"DICM");
    out.extend_from_slice(&[2, 0, 0, 0, b'U', b'L', 4, 0]);
    out.extend_from_slice(&group.to_le_bytes());
    out.extend_from_slice(&body[4..]);
    out.into()
}

const UNDEFINED: u32 = 0xFFFF_FFFF;

/// Checks every defined value length against the bytes that follow it, before dicom-rs reads
/// the file: it reserves a value's length before reading it, so a header that lies (a 3 GB
/// length in a 2 kB file, found by the fuzzer) would allocate what the file cannot hold.
/// `body` starts at `DICM` with a group length in place.
fn check_lengths(path: &Path, body: &[u8]) -> Result<(), VolumeError> {
    let lie = |at: usize, len: u64, left: usize| {
        if left > usize::MAX - 8 {
            return VolumeError::field(
                path,
                format!("value length at byte {}", at + 128),
                format!("a multiple of {} bytes (its VR's unit)", usize::MAX - left),
                len,
            );
        }
        if len == u64::MAX {
            return VolumeError::field(
                path,
                "SQ",
                format!("sequences nested at most {left} deep"),
                format!("deeper at byte {}", at + 128),
            );
        }
        VolumeError::field(
            path,
            format!("value length at byte {}", at + 128),
            format!("at most the {left} bytes that follow"),
            len,
        )
    };
    // The meta group: explicit VR little endian, its transfer syntax read on the way. Like
    // dicom-rs, read whole elements until the group length (0002,0000) is covered: the data set
    // starts where they end, whatever their group.
    let group = body
        .get(12..16)
        .map_or(0, |l| u32::from_le_bytes([l[0], l[1], l[2], l[3]]) as usize);
    let mut p = 16;
    let mut ts = String::new();
    let meta = Walker::meta(body);
    while p - 16 < group && p + 8 <= body.len() {
        let Some((_, len, hdr)) = meta.explicit_header(p, body.len()) else {
            break;
        };
        let left = body.len() - (p + hdr).min(body.len());
        if len as usize > left {
            return Err(lie(p, len as u64, left));
        }
        if body[p + 2..p + 4] == [0x10, 0] {
            ts = String::from_utf8_lossy(&body[p + hdr..p + hdr + len as usize])
                .trim_end_matches(['\0', ' '])
                .to_string();
        }
        p += hdr + len as usize;
    }
    let (explicit, big) = match ts.as_str() {
        "1.2.840.10008.1.2" => (false, false),
        "1.2.840.10008.1.2.2" => (true, true),
        _ => (true, false),
    };
    if ts == "1.2.840.10008.1.2.1.99" {
        // Deflated: walk the inflated data set (inflated within the deflate ratio's bound).
        use std::io::Read;
        let limit = (body.len() as u64).saturating_mul(super::super::MAX_DEFLATE_RATIO);
        let mut inflated = Vec::new();
        let _ = flate2::read::DeflateDecoder::new(&body[p.min(body.len())..])
            .take(limit)
            .read_to_end(&mut inflated);
        let walker = Walker {
            buf: &inflated,
            explicit,
            big,
        };
        return walker
            .data_set(0, inflated.len(), 0)
            .map(|_| ())
            .map_err(|(at, len, left)| {
                if len == u64::MAX || left > usize::MAX - 8 {
                    return lie(at, len, left);
                }
                VolumeError::field(
                    path,
                    format!("value length at byte {at} of the inflated data set"),
                    format!("at most the {left} bytes that follow"),
                    len,
                )
            });
    }
    let walker = Walker {
        buf: body,
        explicit,
        big,
    };
    walker
        .data_set(p, body.len(), 0)
        .map(|_| ())
        .map_err(|(at, len, left)| lie(at, len, left))
}

/// Walks a data set's element headers without reading values (see [`check_lengths`]).
struct Walker<'a> {
    buf: &'a [u8],
    explicit: bool,
    big: bool,
}

/// A lying length: where, the length, the bytes left (a length of `u64::MAX`: nesting too deep,
/// the limit in place of the bytes left; bytes left of `usize::MAX - u`: a length that is not a
/// multiple of the VR's unit `u`).
type Lie = (usize, u64, usize);

impl Walker<'_> {
    fn u16(&self, p: usize) -> u16 {
        let b = [self.buf[p], self.buf[p + 1]];
        if self.big {
            u16::from_be_bytes(b)
        } else {
            u16::from_le_bytes(b)
        }
    }
    fn u32(&self, p: usize) -> u32 {
        let b = [self.buf[p], self.buf[p + 1], self.buf[p + 2], self.buf[p + 3]];
        if self.big {
            u32::from_be_bytes(b)
        } else {
            u32::from_le_bytes(b)
        }
    }

    /// The file meta group's reader: explicit VR little endian, whatever the data set's syntax.
    fn meta(buf: &[u8]) -> Walker<'_> {
        Walker {
            buf,
            explicit: true,
            big: false,
        }
    }

    /// The explicit-VR element header at `p` (with `p + 8 <= end`): its VR, value length and
    /// header size; `None` where a long header runs past `end`.
    fn explicit_header(&self, p: usize, end: usize) -> Option<([u8; 2], u32, usize)> {
        let vr = [self.buf[p + 4], self.buf[p + 5]];
        if long_vr(&vr) {
            (p + 12 <= end).then(|| (vr, self.u32(p + 8), 12))
        } else {
            Some((vr, self.u16(p + 6) as u32, 8))
        }
    }

    /// Elements from `p` to `end`, or to an item or sequence delimiter; returns where it stopped.
    fn data_set(&self, mut p: usize, end: usize, depth: u32) -> Result<usize, Lie> {
        use dicom_core::dictionary::{DataDictionary, VirtualVr};
        if depth > 64 {
            // dicom-rs builds nested sequences by recursion: refuse what would exhaust the stack.
            return Err((p, u64::MAX, 64));
        }
        while p + 8 <= end {
            let (g, e) = (self.u16(p), self.u16(p + 2));
            if g == 0xFFFE {
                // An item or delimiter out of place: dicom-rs reports it; its length is 4 bytes.
                if e == 0xE00D || e == 0xE0DD {
                    return Ok(p + 8);
                }
                let len = self.u32(p + 4);
                p += 8;
                if len != UNDEFINED {
                    if len as usize > end - p {
                        return Err((p - 8, len as u64, end - p));
                    }
                    p += len as usize;
                }
                continue;
            }
            let (vr, len, hdr) = if self.explicit {
                match self.explicit_header(p, end) {
                    Some(h) => h,
                    None => return Ok(end),
                }
            } else {
                let vr = dicom_dictionary_std::StandardDataDictionary
                    .by_tag(Tag(g, e))
                    .and_then(|d| match d.vr {
                        VirtualVr::Exact(v) => Some(v.to_bytes()),
                        _ => None,
                    })
                    .unwrap_or(*b"  ");
                (vr, self.u32(p + 4), 8)
            };
            let at = p;
            // dicom-rs reads numbers in whole units: a length that is not a multiple of the VR's
            // unit makes it read past the value and out of step with the file.
            let unit = match &vr {
                b"US" | b"SS" | b"OW" => 2,
                b"UL" | b"SL" | b"FL" | b"AT" | b"OF" | b"OL" => 4,
                b"FD" | b"SV" | b"UV" | b"OD" | b"OV" => 8,
                _ => 1,
            };
            if len != UNDEFINED && len % unit != 0 {
                return Err((at, len as u64, usize::MAX - unit as usize));
            }
            p += hdr;
            let pixels = (g, e) == (0x7FE0, 0x0010);
            if len == UNDEFINED {
                // A sequence, or encapsulated pixel data: items up to a sequence delimiter.
                p = self.items(p, end, depth, !pixels)?;
                continue;
            }
            if len as usize > end - p {
                return Err((at, len as u64, end - p));
            }
            if &vr == b"SQ" {
                self.items(p, p + len as usize, depth, true)?;
            }
            p += len as usize;
        }
        Ok(end)
    }

    /// The items of a sequence (data sets when `nested`, else pixel fragments).
    fn items(&self, mut p: usize, end: usize, depth: u32, nested: bool) -> Result<usize, Lie> {
        while p + 8 <= end {
            let (g, e, len) = (self.u16(p), self.u16(p + 2), self.u32(p + 4));
            p += 8;
            match (g, e) {
                (0xFFFE, 0xE0DD) => return Ok(p),
                (0xFFFE, 0xE000) if len == UNDEFINED && nested => p = self.data_set(p, end, depth + 1)?,
                (0xFFFE, 0xE000) if len == UNDEFINED => return Ok(end),
                (0xFFFE, 0xE000) => {
                    if len as usize > end - p {
                        return Err((p - 8, len as u64, end - p));
                    }
                    if nested {
                        self.data_set(p, p + len as usize, depth + 1)?;
                    }
                    p += len as usize;
                }
                // Not an item: the sequence ended without its delimiter; go on from there.
                _ => return Ok(p - 8),
            }
        }
        Ok(end)
    }
}

/// Opens the file: all of it, or up to (not including) its pixel data.
fn open(path: &Path, header_only: bool) -> Result<DefaultDicomObject, VolumeError> {
    let bytes = super::super::read_all(path)?;
    if bytes.len() < 132 || &bytes[128..132] != b"DICM" {
        return Err(VolumeError::field(
            path,
            "preamble",
            "`DICM` at byte 128 (a DICOM Part 10 file)",
            "something else",
        ));
    }
    let body = with_group_length(&bytes);
    check_lengths(path, &body)?;
    let options = OpenFileOptions::new().read_preamble(dicom_object::file::ReadPreamble::Never);
    let options = if header_only {
        // Float pixel data (7FE0,0008/0009) sits before PixelData: a header pass sees whether
        // there is one (and reads it; such files are rare and small).
        options.read_until(tags::PIXEL_DATA)
    } else {
        options
    };
    options.from_reader(&body[..]).map_err(|e| parse_error(path, e))
}

fn open_header(path: &Path) -> Result<DefaultDicomObject, VolumeError> {
    open(path, true)
}

fn elem_str(o: &InMemDicomObject, t: Tag) -> Option<String> {
    let s = o.get(t)?.to_str().ok()?;
    let s = s.trim_matches(|c: char| c == '\0' || c.is_whitespace());
    (!s.is_empty()).then(|| s.to_string())
}

fn elem_int(o: &InMemDicomObject, t: Tag) -> Option<i64> {
    o.get(t)?.to_int::<i64>().ok()
}

fn elem_f64s(o: &InMemDicomObject, t: Tag) -> Option<Vec<f64>> {
    let v = o.get(t)?.to_multi_float64().ok()?;
    (!v.is_empty() && v.iter().all(|x| x.is_finite())).then_some(v)
}

fn items(o: &InMemDicomObject, t: Tag) -> &[InMemDicomObject] {
    o.get(t).and_then(|e| e.items()).unwrap_or(&[])
}

/// A value from the top level, else from the shared or the first per-frame functional group's
/// `seq` (enhanced multi-frame objects keep geometry there).
fn functional<T>(o: &InMemDicomObject, seq: Tag, f: impl Fn(&InMemDicomObject) -> Option<T>) -> Option<T> {
    f(o).or_else(|| {
        [
            tags::SHARED_FUNCTIONAL_GROUPS_SEQUENCE,
            tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE,
        ]
        .into_iter()
        .find_map(|g| {
            let group = items(o, g).first()?;
            f(items(group, seq).first()?)
        })
    })
}

/// DICOM TM (HHMMSS.frac, or HH:MM:SS) to seconds since midnight.
pub fn dicom_time_s(s: &str) -> Option<f64> {
    let s: String = s.trim().chars().filter(|c| *c != ':').collect();
    if s.len() < 2 {
        return None;
    }
    let h: f64 = s.get(0..2)?.parse().ok()?;
    let m: f64 = s.get(2..4).map(str::parse).transpose().ok()?.unwrap_or(0.0);
    let sec: f64 = s
        .get(4..)
        .filter(|x| !x.is_empty())
        .map(str::parse)
        .transpose()
        .ok()?
        .unwrap_or(0.0);
    Some(h * 3600.0 + m * 60.0 + sec)
}

/// Reads the header of one file; `Ok(None)` for a DICOM object that is not an image (a report, a
/// presentation state: no Rows or Columns).
pub fn header(path: &Path) -> Result<Option<Header>, VolumeError> {
    let obj = open_header(path)?;
    let o: &InMemDicomObject = &obj;
    let (Some(rows), Some(cols)) = (elem_int(o, tags::ROWS), elem_int(o, tags::COLUMNS)) else {
        return Ok(None);
    };
    let field = |f: &str, want: &str, got: i64| VolumeError::field(path, f, want, got);
    if !(1..=65535).contains(&rows) {
        return Err(field("Rows", "1 to 65535", rows));
    }
    if !(1..=65535).contains(&cols) {
        return Err(field("Columns", "1 to 65535", cols));
    }
    let float = if o.get(tags::FLOAT_PIXEL_DATA).is_some() {
        Some(FloatPixels::F32)
    } else if o.get(tags::DOUBLE_FLOAT_PIXEL_DATA).is_some() {
        Some(FloatPixels::F64)
    } else {
        None
    };
    let bits_allocated = match float {
        Some(FloatPixels::F32) => 32,
        Some(FloatPixels::F64) => 64,
        None => {
            let b = elem_int(o, tags::BITS_ALLOCATED)
                .ok_or_else(|| VolumeError::field(path, "BitsAllocated", "a value", "nothing"))?;
            if ![1, 8, 16, 32].contains(&b) {
                return Err(field("BitsAllocated", "1, 8, 16 or 32", b));
            }
            b as u16
        }
    };
    let bits_stored = elem_int(o, tags::BITS_STORED).unwrap_or(bits_allocated as i64);
    if !(1..=bits_allocated as i64).contains(&bits_stored) {
        return Err(field(
            "BitsStored",
            &format!("1 to BitsAllocated ({bits_allocated})"),
            bits_stored,
        ));
    }
    let high_bit = elem_int(o, tags::HIGH_BIT).unwrap_or(bits_stored - 1);
    if !(bits_stored - 1..bits_allocated as i64).contains(&high_bit) {
        return Err(field(
            "HighBit",
            &format!(
                "BitsStored − 1 ({}) to BitsAllocated − 1 ({})",
                bits_stored - 1,
                bits_allocated - 1
            ),
            high_bit,
        ));
    }
    let frames = match elem_int(o, tags::NUMBER_OF_FRAMES) {
        None => 1,
        Some(f) if (1..=1 << 24).contains(&f) => f as usize,
        Some(f) => return Err(field("NumberOfFrames", "1 to 16777216", f)),
    };
    let orientation = functional(o, tags::PLANE_ORIENTATION_SEQUENCE, |g| {
        elem_f64s(g, tags::IMAGE_ORIENTATION_PATIENT).filter(|v| v.len() == 6)
    })
    .map(|v| [v[0], v[1], v[2], v[3], v[4], v[5]]);
    let pixel_spacing = functional(o, tags::PIXEL_MEASURES_SEQUENCE, |g| {
        elem_f64s(g, tags::PIXEL_SPACING).filter(|v| v.len() == 2)
    })
    .map(|v| [v[0], v[1]]);
    let thickness = functional(o, tags::PIXEL_MEASURES_SEQUENCE, |g| {
        elem_f64s(g, tags::SPACING_BETWEEN_SLICES).or_else(|| elem_f64s(g, tags::SLICE_THICKNESS))
    })
    .map(|v| v[0].abs())
    .filter(|&t| t > 0.0);
    let slope = functional(o, tags::PIXEL_VALUE_TRANSFORMATION_SEQUENCE, |g| {
        elem_f64s(g, tags::RESCALE_SLOPE)
    })
    .map(|v| v[0])
    .filter(|&s| s != 0.0)
    .unwrap_or(1.0);
    let intercept = functional(o, tags::PIXEL_VALUE_TRANSFORMATION_SEQUENCE, |g| {
        elem_f64s(g, tags::RESCALE_INTERCEPT)
    })
    .map(|v| v[0])
    .unwrap_or(0.0);
    let mut frame_positions = Vec::new();
    let mut frame_temporal = Vec::new();
    for item in items(o, tags::PER_FRAME_FUNCTIONAL_GROUPS_SEQUENCE) {
        if let Some(v) = items(item, tags::PLANE_POSITION_SEQUENCE)
            .first()
            .and_then(|p| elem_f64s(p, tags::IMAGE_POSITION_PATIENT))
            .filter(|v| v.len() == 3)
        {
            frame_positions.push([v[0], v[1], v[2]]);
        }
        frame_temporal.push(
            items(item, tags::FRAME_CONTENT_SEQUENCE)
                .first()
                .and_then(|c| elem_int(c, tags::TEMPORAL_POSITION_INDEX)),
        );
    }
    let signed = elem_int(o, tags::PIXEL_REPRESENTATION) == Some(1);
    let padding = elem_int(o, tags::PIXEL_PADDING_VALUE).map(|p| {
        let limit = elem_int(o, tags::PIXEL_PADDING_RANGE_LIMIT);
        // Both are US or SS by PixelRepresentation; a parser may have read an SS as US.
        let fix = |v: i64| {
            if signed && bits_allocated == 16 && v > i16::MAX as i64 {
                v - 65536
            } else {
                v
            }
        };
        (fix(p), limit.map(fix))
    });
    Ok(Some(Header {
        path: path.to_path_buf(),
        transfer_syntax: obj
            .meta()
            .transfer_syntax()
            .trim_end_matches(|c: char| c == '\0' || c.is_whitespace())
            .to_string(),
        sop_instance: elem_str(o, tags::SOP_INSTANCE_UID),
        series: elem_str(o, tags::SERIES_INSTANCE_UID).unwrap_or_default(),
        series_number: elem_int(o, tags::SERIES_NUMBER),
        series_description: elem_str(o, tags::SERIES_DESCRIPTION),
        modality: elem_str(o, tags::MODALITY),
        rows: rows as usize,
        cols: cols as usize,
        frames,
        bits_allocated,
        bits_stored: bits_stored as u16,
        high_bit: high_bit as u16,
        signed,
        samples_per_pixel: elem_int(o, tags::SAMPLES_PER_PIXEL).unwrap_or(1).clamp(0, 65535) as u16,
        photometric: elem_str(o, tags::PHOTOMETRIC_INTERPRETATION).unwrap_or_else(|| "MONOCHROME2".into()),
        float,
        orientation,
        position: elem_f64s(o, tags::IMAGE_POSITION_PATIENT)
            .filter(|v| v.len() == 3)
            .map(|v| [v[0], v[1], v[2]]),
        frame_positions,
        frame_temporal,
        pixel_spacing,
        thickness,
        rescale: (slope, intercept),
        padding,
        instance: elem_int(o, tags::INSTANCE_NUMBER),
        temporal: Temporal {
            position: elem_int(o, tags::TEMPORAL_POSITION_IDENTIFIER),
            trigger_ms: elem_f64s(o, tags::TRIGGER_TIME).map(|v| v[0]),
            acquisition: elem_int(o, tags::ACQUISITION_NUMBER),
            time_s: elem_str(o, tags::ACQUISITION_TIME).and_then(|s| dicom_time_s(&s)),
        },
        repetition_ms: elem_f64s(o, tags::REPETITION_TIME).map(|v| v[0]),
    }))
}

impl Header {
    /// The voxel type the decoded samples are held in.
    pub fn voxel_type(&self) -> VoxelType {
        match (self.float, self.bits_allocated, self.signed) {
            (Some(FloatPixels::F32), ..) => VoxelType::F32,
            (Some(FloatPixels::F64), ..) => VoxelType::F64,
            (None, 1 | 8, false) => VoxelType::U8,
            (None, 1 | 8, true) => VoxelType::I8,
            (None, 16, false) => VoxelType::U16,
            (None, 16, true) => VoxelType::I16,
            (None, _, false) => VoxelType::U32,
            (None, _, true) => VoxelType::I32,
        }
    }

    /// Samples in all frames, with overflow checked.
    fn samples(&self) -> Result<usize, VolumeError> {
        super::super::checked_count(
            &self.path,
            "Rows×Columns×NumberOfFrames",
            &[self.rows, self.cols, self.frames],
        )
    }
}

/// Decodes all frames of the file to stored values (masked, sign-extended, padding replaced,
/// MONOCHROME1 inverted), frame after frame. Notes what it changed.
pub fn decode(h: &Header, notes: &mut Vec<String>) -> Result<VoxelData, VolumeError> {
    let path = h.path.as_path();
    if h.samples_per_pixel != 1 {
        return Err(VolumeError::unsupported(
            path,
            format!("SamplesPerPixel = {} ({})", h.samples_per_pixel, h.photometric),
            "volstudio reads scalar (greyscale) volumes",
        ));
    }
    if !h.photometric.starts_with("MONOCHROME") {
        return Err(VolumeError::unsupported(
            path,
            format!("PhotometricInterpretation {}", h.photometric),
            "volstudio reads MONOCHROME1 and MONOCHROME2 images",
        ));
    }
    let n = h.samples()?;
    let ty = h.voxel_type();
    let need = super::super::checked_bytes(path, "Rows×Columns×NumberOfFrames", n, ty)?;
    let file_len = super::super::file_len(path)?;
    let bound = file_len.saturating_mul(MAX_DECODE_RATIO).max(MIN_DECODE_BOUND);
    if need > bound {
        return Err(VolumeError::field(
            path,
            "Rows×Columns×NumberOfFrames",
            format!("a size a {file_len}-byte file can hold"),
            format!("{} × {} × {} samples ({need} bytes)", h.rows, h.cols, h.frames),
        ));
    }
    let mut obj = open(path, false)?;
    if let Some(f) = h.float {
        return decode_float(h, &obj, f, n);
    }
    let ts = h.transfer_syntax.clone();
    let pd = obj
        .get(tags::PIXEL_DATA)
        .ok_or_else(|| VolumeError::field(path, "PixelData", "pixel data", "nothing"))?;
    let native = matches!(pd.value(), dicom_core::DicomValue::Primitive(_));
    let raw: Vec<u8> = if native {
        // Uncompressed: the samples as dicom-rs read them, in native byte order.
        let bytes = pd
            .to_bytes()
            .map_err(|e| VolumeError::field(path, "PixelData", "pixel samples", e))?;
        if h.bits_allocated == 1 {
            unpack_bits(path, &bytes, n)?
        } else {
            bytes.into_owned()
        }
    } else if h.bits_allocated == 1 {
        return Err(VolumeError::unsupported(
            path,
            format!("BitsAllocated 1 in transfer syntax {ts}"),
            "1-bit images are read uncompressed",
        ));
    } else {
        // The codecs want every image pixel attribute; where a writer left one out, give them
        // the value the header was read with (BitsStored = BitsAllocated, HighBit = BitsStored
        // − 1, unsigned, one sample, MONOCHROME2).
        use dicom_core::{PrimitiveValue as P, VR};
        let defaults = [
            (
                tags::PHOTOMETRIC_INTERPRETATION,
                VR::CS,
                P::from(h.photometric.as_str()),
            ),
            (tags::SAMPLES_PER_PIXEL, VR::US, P::from(h.samples_per_pixel)),
            (tags::BITS_STORED, VR::US, P::from(h.bits_stored)),
            (tags::HIGH_BIT, VR::US, P::from(h.high_bit)),
            (tags::PIXEL_REPRESENTATION, VR::US, P::from(h.signed as u16)),
        ];
        for (tag, vr, value) in defaults {
            if obj.get(tag).is_none() {
                obj.put(dicom_object::mem::InMemElement::new(tag, vr, value));
            }
        }
        if ts == RLE_LOSSLESS {
            check_rle(h, &obj)?;
        }
        let decoded = guarded(path, &ts, || obj.decode_pixel_data().map(|d| d.into_data()))?;
        decoded.map_err(|e| decode_error(path, &ts, e))?
    };
    let width = if h.bits_allocated == 1 {
        1
    } else {
        h.bits_allocated as usize / 8
    };
    if raw.len() < n * width {
        return Err(VolumeError::field(
            path,
            "PixelData",
            format!(
                "{} bytes ({} × {} × {} samples of {} bits)",
                n * width,
                h.rows,
                h.cols,
                h.frames,
                h.bits_allocated
            ),
            format!("{} bytes (truncated)", raw.len()),
        ));
    }
    // Stored values: shift HighBit down, keep BitsStored bits, extend the sign.
    let shift = (h.high_bit + 1 - h.bits_stored) as u32;
    let bits = h.bits_stored as u32;
    let mask: u64 = if bits >= 64 { u64::MAX } else { (1u64 << bits) - 1 };
    let stored = |k: usize| -> i64 {
        let w = match width {
            1 => raw[k] as u64,
            2 => u16::from_le_bytes([raw[2 * k], raw[2 * k + 1]]) as u64,
            _ => u32::from_le_bytes([raw[4 * k], raw[4 * k + 1], raw[4 * k + 2], raw[4 * k + 3]]) as u64,
        };
        let v = (w >> shift) & mask;
        if h.signed && bits < 64 && v >> (bits - 1) & 1 == 1 {
            v as i64 - (1i64 << bits)
        } else {
            v as i64
        }
    };
    let mut values: Vec<i64> = (0..n).map(stored).collect();

    // Padding marks voxels outside the scanned object: they take the smallest real value, so they
    // neither stretch the histogram nor show as a wall.
    let mut padded = 0usize;
    let mut is_pad = vec![false; 0];
    if let Some((p, limit)) = h.padding {
        let (lo, hi) = match limit {
            Some(l) => (p.min(l), p.max(l)),
            None => (p, p),
        };
        is_pad = values.iter().map(|&v| (lo..=hi).contains(&v)).collect();
        padded = is_pad.iter().filter(|&&b| b).count();
    }
    if h.photometric == "MONOCHROME1" {
        // Larger stored values are darker in MONOCHROME1: invert within the stored range so that
        // larger means brighter, as everywhere else in volstudio.
        let (lo, hi) = if h.signed {
            (-(1i64 << (bits - 1)), (1i64 << (bits - 1)) - 1)
        } else {
            (0, mask as i64)
        };
        values.iter_mut().for_each(|v| *v = lo + hi - *v);
        notes.push(format!(
            "{}: MONOCHROME1, stored values inverted within {lo}…{hi} so that larger is brighter",
            super::short(path)
        ));
    }
    if padded > 0 {
        let fill = values.iter().zip(&is_pad).filter(|(_, &p)| !p).map(|(&v, _)| v).min();
        if let Some(fill) = fill {
            values
                .iter_mut()
                .zip(&is_pad)
                .filter(|(_, &p)| p)
                .for_each(|(v, _)| *v = fill);
            notes.push(format!(
                "{}: {padded} padding voxels (PixelPaddingValue) set to the smallest stored value, {fill}",
                super::short(path)
            ));
        }
    }
    // Every value lies in the stored range, which the voxel type holds.
    let v = values.iter();
    Ok(match ty {
        VoxelType::U8 => VoxelData::U8(v.map(|&x| x as u8).collect()),
        VoxelType::I8 => VoxelData::I8(v.map(|&x| x as i8).collect()),
        VoxelType::U16 => VoxelData::U16(v.map(|&x| x as u16).collect()),
        VoxelType::I16 => VoxelData::I16(v.map(|&x| x as i16).collect()),
        VoxelType::U32 => VoxelData::U32(v.map(|&x| x as u32).collect()),
        VoxelType::I32 => VoxelData::I32(v.map(|&x| x as i32).collect()),
        VoxelType::F32 | VoxelType::F64 => unreachable!("float pixel data is decoded by decode_float"),
    })
}

const RLE_LOSSLESS: &str = "1.2.840.10008.1.2.5";

thread_local! {
    static IN_CODEC: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether this thread is inside a codec call whose panics volstudio catches and reports as an
/// error naming the file (the fuzz targets let such panics unwind instead of aborting).
pub fn in_codec() -> bool {
    IN_CODEC.with(|c| c.get())
}

/// Runs a codec of a dependency: a panic in it (a bug on damaged input) becomes an error that
/// names the file, not a crash of the studio.
fn guarded<T>(path: &Path, ts: &str, f: impl FnOnce() -> T) -> Result<T, VolumeError> {
    IN_CODEC.with(|c| c.set(true));
    let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(f));
    IN_CODEC.with(|c| c.set(false));
    r.map_err(|p| {
        let msg = p
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default();
        VolumeError::field(
            path,
            "PixelData",
            format!("pixel data decodable as {ts}"),
            format!("data its decoder fails on ({msg})"),
        )
    })
}

/// Checks an RLE Lossless pixel sequence (PS3.5 Annex G) before dicom-rs decodes it: dicom-rs
/// 0.10.1 indexes past a segment that decodes short, and reads the 64-byte header unchecked.
fn check_rle(h: &Header, obj: &DefaultDicomObject) -> Result<(), VolumeError> {
    let path = h.path.as_path();
    let Some(dicom_core::DicomValue::PixelSequence(seq)) = obj.get(tags::PIXEL_DATA).map(|e| e.value()) else {
        return Ok(());
    };
    let bad = |frame: usize, what: String| {
        VolumeError::field(
            path,
            "PixelData",
            format!("RLE frame {frame}: {what}"),
            "something else",
        )
    };
    let per_segment = h.rows * h.cols;
    let segments = (h.bits_allocated as usize / 8).max(1) * h.samples_per_pixel as usize;
    if seq.fragments().len() < h.frames {
        return Err(VolumeError::field(
            path,
            "PixelData",
            format!("{} RLE fragments (one per frame)", h.frames),
            seq.fragments().len(),
        ));
    }
    for (f, frag) in seq.fragments().iter().take(h.frames).enumerate() {
        let frag: &[u8] = frag;
        if frag.len() < 64 {
            return Err(bad(f, "a 64-byte RLE header".into()));
        }
        let word =
            |i: usize| u32::from_le_bytes([frag[4 * i], frag[4 * i + 1], frag[4 * i + 2], frag[4 * i + 3]]) as usize;
        let count = word(0);
        if count != segments {
            return Err(bad(f, format!("{segments} segments, not {count}")));
        }
        for s in 0..count {
            let start = word(1 + s);
            let end = if s + 1 < count { word(2 + s) } else { frag.len() };
            if !(64 <= start && start <= end && end <= frag.len()) {
                return Err(bad(
                    f,
                    format!("segment {s} within the fragment ({start}…{end} of {})", frag.len()),
                ));
            }
            let n = packbits_len(&frag[start..end]);
            if n < per_segment {
                return Err(bad(f, format!("segment {s} of {per_segment} bytes, not {n}")));
            }
        }
    }
    Ok(())
}

/// The length a PackBits segment decodes to (PS3.5 G.3.2), counting the repeats and literals its
/// bytes hold in full.
fn packbits_len(seg: &[u8]) -> usize {
    let (mut i, mut n) = (0, 0usize);
    while i < seg.len() {
        let c = seg[i] as i8;
        i += 1;
        match c {
            0..=127 => {
                let k = c as usize + 1;
                if i + k > seg.len() {
                    break;
                }
                n += k;
                i += k;
            }
            -127..=-1 => {
                if i >= seg.len() {
                    break;
                }
                n += 1 + (-(c as isize)) as usize;
                i += 1;
            }
            -128 => {}
        }
    }
    n
}

fn decode_error(path: &Path, ts: &str, e: dicom_pixeldata::Error) -> VolumeError {
    let msg = e.to_string();
    if msg.to_ascii_lowercase().contains("unsupported transfer syntax") || msg.contains("nknown transfer syntax") {
        VolumeError::unsupported(
            path,
            format!("transfer syntax {ts}"),
            "volstudio decodes uncompressed, deflate, RLE, JPEG, JPEG-LS and JPEG 2000 pixel data",
        )
    } else {
        VolumeError::field(path, "PixelData", format!("pixel data decodable as {ts}"), msg)
    }
}

/// Unpacks BitsAllocated 1 samples: bit k of the stream (least significant bit first in each
/// byte, frames back to back without padding) is sample k.
fn unpack_bits(path: &Path, bytes: &[u8], n: usize) -> Result<Vec<u8>, VolumeError> {
    if bytes.len() < n.div_ceil(8) {
        return Err(VolumeError::field(
            path,
            "PixelData",
            format!("{} bytes for {n} one-bit samples", n.div_ceil(8)),
            format!("{} bytes (truncated)", bytes.len()),
        ));
    }
    Ok((0..n).map(|k| (bytes[k / 8] >> (k % 8)) & 1).collect())
}

fn decode_float(h: &Header, obj: &DefaultDicomObject, f: FloatPixels, n: usize) -> Result<VoxelData, VolumeError> {
    let path = h.path.as_path();
    let (tag, name) = match f {
        FloatPixels::F32 => (tags::FLOAT_PIXEL_DATA, "FloatPixelData"),
        FloatPixels::F64 => (tags::DOUBLE_FLOAT_PIXEL_DATA, "DoubleFloatPixelData"),
    };
    let e = obj
        .get(tag)
        .ok_or_else(|| VolumeError::field(path, name, "pixel data", "nothing"))?;
    let short = |got: usize| {
        VolumeError::field(
            path,
            name,
            format!("{n} samples ({} × {} × {})", h.rows, h.cols, h.frames),
            format!("{got} (truncated)"),
        )
    };
    let bad = |e: dicom_core::value::ConvertValueError| VolumeError::field(path, name, "float samples", e);
    Ok(match f {
        FloatPixels::F32 => {
            let mut v = e.to_multi_float32().map_err(bad)?;
            if v.len() < n {
                return Err(short(v.len()));
            }
            v.truncate(n);
            VoxelData::F32(v.into())
        }
        FloatPixels::F64 => {
            let mut v = e.to_multi_float64().map_err(bad)?;
            if v.len() < n {
                return Err(short(v.len()));
            }
            v.truncate(n);
            VoxelData::F64(v.into())
        }
    })
}
