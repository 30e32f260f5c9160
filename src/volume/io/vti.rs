//! VTK XML ImageData `.vti`: inline ASCII or base64 arrays, appended raw or base64 data, with or
//! without zlib compression (`vtkZLibDataCompressor`), UInt32 or UInt64 block headers.

use super::{check_spacing, checked_count, parse_ascii_samples, parse_numbers, unit};
use crate::volume::{Endian, Volume, VolumeError, VoxelData, VoxelType};
use base64::Engine;
use std::io::Read;
use std::path::Path;

/// An element of the document's XML part: its name, its ancestors' names, attributes, and the
/// byte range of its text content (inline arrays).
struct Element {
    name: String,
    parent: Option<String>,
    attrs: Vec<(String, String)>,
    content: std::ops::Range<usize>,
}

impl Element {
    fn attr(&self, k: &str) -> Option<&str> {
        self.attrs.iter().find(|(a, _)| a == k).map(|(_, v)| v.as_str())
    }
}

/// The XML part of a `.vti`, parsed by quick-xml up to `<AppendedData>` (whose raw content is not
/// XML), and the byte after the `_` that starts the appended data, if any.
struct Document {
    elements: Vec<Element>,
    appended: Option<(Element, usize)>,
}

impl Document {
    fn parse(path: &Path, doc: &[u8]) -> Result<Document, VolumeError> {
        use quick_xml::events::{BytesStart, Event};
        let xml_error = |pos: u64, e: &dyn std::fmt::Display| {
            VolumeError::invalid(path, format!("malformed XML at byte {pos}: {e}"))
        };
        let mut reader = quick_xml::Reader::from_reader(doc);
        let mut stack: Vec<usize> = Vec::new();
        let mut elements: Vec<Element> = Vec::new();
        let element = |e: &BytesStart, parent: Option<String>, at: usize| -> Result<Element, VolumeError> {
            let mut attrs = Vec::new();
            for a in e.attributes() {
                let a = a.map_err(|err| xml_error(at as u64, &err))?;
                let raw = String::from_utf8_lossy(&a.value);
                let value = quick_xml::escape::unescape(&raw)
                    .map_err(|err| xml_error(at as u64, &err))?
                    .into_owned();
                attrs.push((String::from_utf8_lossy(a.key.as_ref()).into_owned(), value));
            }
            Ok(Element {
                name: String::from_utf8_lossy(e.name().as_ref()).into_owned(),
                parent,
                attrs,
                content: at..at,
            })
        };
        loop {
            let before = reader.buffer_position() as usize;
            let event = reader
                .read_event()
                .map_err(|e| xml_error(reader.error_position(), &e))?;
            let at = reader.buffer_position() as usize;
            let parent = stack.last().map(|&i| elements[i].name.clone());
            match event {
                Event::Start(e) => {
                    let el = element(&e, parent, at)?;
                    if el.name == "AppendedData" {
                        let us = doc[at..]
                            .iter()
                            .position(|&c| c == b'_')
                            .ok_or_else(|| VolumeError::field(path, "AppendedData", "`_` before the data", "none"))?;
                        return Ok(Document {
                            elements,
                            appended: Some((el, at + us + 1)),
                        });
                    }
                    stack.push(elements.len());
                    elements.push(el);
                }
                Event::Empty(e) => elements.push(element(&e, parent, at)?),
                Event::End(_) => {
                    if let Some(i) = stack.pop() {
                        elements[i].content.end = before;
                    }
                }
                Event::Eof => break,
                _ => {}
            }
        }
        if let Some(&i) = stack.last() {
            return Err(VolumeError::field(
                path,
                &elements[i].name,
                format!("a closing </{}>", elements[i].name),
                "the end of the file (truncated)",
            ));
        }
        Ok(Document {
            elements,
            appended: None,
        })
    }

    /// The first element `name` whose parent is `parent`.
    fn child(&self, parent: &str, name: &str) -> Option<&Element> {
        self.elements
            .iter()
            .find(|e| e.name == name && e.parent.as_deref() == Some(parent))
    }
}

fn vti_type(path: &Path, s: &str) -> Result<VoxelType, VolumeError> {
    Ok(match s {
        "Int8" | "Char" => VoxelType::I8,
        "UInt8" | "UnsignedChar" => VoxelType::U8,
        "Int16" | "Short" => VoxelType::I16,
        "UInt16" | "UnsignedShort" => VoxelType::U16,
        "Int32" | "Int" => VoxelType::I32,
        "UInt32" | "UnsignedInt" => VoxelType::U32,
        "Float32" | "Float" => VoxelType::F32,
        "Float64" | "Double" => VoxelType::F64,
        other => {
            return Err(VolumeError::field(
                path,
                "DataArray type",
                "Int8 … UInt32, Float32 or Float64",
                other,
            ))
        }
    })
}

pub fn read(path: &Path) -> Result<Volume, VolumeError> {
    let doc = super::read_all(path)?;
    let xml = Document::parse(path, &doc)?;
    let file = xml
        .elements
        .first()
        .filter(|e| e.name == "VTKFile")
        .ok_or_else(|| VolumeError::field(path, "VTKFile", "a <VTKFile> root element", "none"))?;
    if file.attr("type") != Some("ImageData") {
        return Err(VolumeError::unsupported(
            path,
            format!("VTKFile type {:?}", file.attr("type").unwrap_or("")),
            "volstudio reads ImageData (.vti)",
        ));
    }
    let endian = match file.attr("byte_order") {
        Some("BigEndian") => Endian::Big,
        _ => Endian::Little,
    };
    let header64 = match file.attr("header_type") {
        Some("UInt64") => true,
        None | Some("UInt32") => false,
        Some(o) => return Err(VolumeError::field(path, "header_type", "UInt32 or UInt64", o)),
    };
    let compressed = match file.attr("compressor") {
        None | Some("") => false,
        Some("vtkZLibDataCompressor") => true,
        Some(o) => {
            return Err(VolumeError::unsupported(
                path,
                format!("compressor {o}"),
                "re-save with zlib or no compression",
            ))
        }
    };
    let img = xml
        .child("VTKFile", "ImageData")
        .ok_or_else(|| VolumeError::field(path, "ImageData", "an <ImageData> element", "none"))?;
    let ext: Vec<i64> = super::parse_n(path, "WholeExtent", img.attr("WholeExtent").unwrap_or(""), 6)?;
    let dims: Vec<usize> = (0..3)
        .map(|a| {
            let d = ext[2 * a + 1]
                .checked_sub(ext[2 * a])
                .and_then(|d| d.checked_add(1))
                .unwrap_or(-1);
            usize::try_from(d)
                .map_err(|_| VolumeError::field(path, "WholeExtent", "min ≤ max on each axis", format!("{ext:?}")))
        })
        .collect::<Result<_, _>>()?;
    let n = checked_count(path, "WholeExtent", &dims)?;
    let pieces = xml.elements.iter().filter(|e| e.name == "Piece").count();
    let piece = xml
        .child("ImageData", "Piece")
        .ok_or_else(|| VolumeError::field(path, "Piece", "a <Piece> element", "none"))?;
    let several = || {
        VolumeError::unsupported(
            path,
            "an ImageData file of several pieces",
            "volstudio reads single-piece .vti files",
        )
    };
    if pieces > 1 {
        return Err(several());
    }
    if let Some(pe) = piece.attr("Extent") {
        let pe: Vec<i64> = super::parse_n(path, "Piece Extent", pe, 6)?;
        if pe != ext {
            return Err(several());
        }
    }
    let pd = xml
        .child("Piece", "PointData")
        .ok_or_else(|| VolumeError::field(path, "PointData", "point data", "none"))?;
    let wanted = pd.attr("Scalars").map(str::to_string);
    // Only the point data's arrays: a CellData array is not the volume's samples.
    let arr = xml
        .elements
        .iter()
        .filter(|e| e.name == "DataArray" && e.parent.as_deref() == Some("PointData"))
        .find(|a| match &wanted {
            Some(w) => a.attr("Name") == Some(w.as_str()),
            None => true,
        })
        .ok_or_else(|| {
            VolumeError::field(
                path,
                "PointData",
                match &wanted {
                    Some(w) => format!("the scalar array {w:?}"),
                    None => "a DataArray".to_string(),
                },
                "none",
            )
        })?;
    let ty = vti_type(path, arr.attr("type").unwrap_or(""))?;
    if let Some(c) = arr.attr("NumberOfComponents").filter(|c| *c != "1") {
        return Err(VolumeError::unsupported(
            path,
            format!("a DataArray of {c} components"),
            "volstudio reads scalar volumes",
        ));
    }
    let nbytes = n * ty.size();
    let data = match arr.attr("format").unwrap_or("ascii") {
        "ascii" => parse_ascii_samples(
            path,
            "DataArray",
            &String::from_utf8_lossy(&doc[arr.content.clone()]),
            ty,
            n,
        )?,
        "binary" => {
            let text: Vec<u8> = doc[arr.content.clone()]
                .iter()
                .copied()
                .filter(|c| !c.is_ascii_whitespace())
                .collect();
            decode_base64_array(path, &text, header64, compressed, endian, ty, n)?
        }
        "appended" => {
            let offset: usize = arr.attr("offset").and_then(|s| s.trim().parse().ok()).ok_or_else(|| {
                VolumeError::field(path, "offset", "a byte offset", arr.attr("offset").unwrap_or("nothing"))
            })?;
            let (app, us) = xml
                .appended
                .as_ref()
                .ok_or_else(|| VolumeError::field(path, "AppendedData", "an <AppendedData> element", "none"))?;
            let us = *us - 1;
            let base = us + 1 + offset;
            if base > doc.len() {
                return Err(VolumeError::field(
                    path,
                    "offset",
                    format!("at most {}", doc.len() - us - 1),
                    offset,
                ));
            }
            match app.attr("encoding") {
                Some("base64") => {
                    let end = doc[base..]
                        .windows(15)
                        .position(|w| w == b"</AppendedData>")
                        .map_or(doc.len(), |p| base + p);
                    let text: Vec<u8> = doc[base..end]
                        .iter()
                        .copied()
                        .filter(|c| !c.is_ascii_whitespace())
                        .collect();
                    decode_base64_array(path, &text, header64, compressed, endian, ty, n)?
                }
                _ => decode_blocks(path, &doc[base..], header64, compressed, endian, ty, n, nbytes)?,
            }
        }
        o => return Err(VolumeError::field(path, "format", "ascii, binary or appended", o)),
    };
    let mut v = Volume::new(super::raw::display_name(path), [dims[0], dims[1], dims[2]], 1, data);
    if let Some(s) = img.attr("Spacing") {
        v.spacing = check_spacing(path, "Spacing", &parse_numbers::<f64>(path, "Spacing", s)?)?;
    }
    if let Some(o) = img.attr("Origin") {
        let o: Vec<f64> = super::parse_n(path, "Origin", o, 3)?;
        // The origin is that of extent index 0; our first voxel is at the extent's minimum.
        v.origin = [o[0], o[1], o[2]];
    }
    if let Some(d) = img.attr("Direction") {
        let d: Vec<f64> = super::parse_n(path, "Direction", d, 9)?;
        for a in 0..3 {
            if let Some(u) = unit([d[a], d[3 + a], d[6 + a]]) {
                v.axes[a] = u;
            }
        }
    }
    for a in 0..3 {
        for c in 0..3 {
            v.origin[c] += ext[2 * a] as f64 * v.spacing[a] * v.axes[a][c];
        }
    }
    Ok(v)
}

fn b64(path: &Path, text: &[u8]) -> Result<Vec<u8>, VolumeError> {
    base64::engine::general_purpose::STANDARD
        .decode(text)
        .map_err(|e| VolumeError::invalid(path, format!("bad base64 in DataArray: {e}")))
}

fn decode_base64_array(
    path: &Path,
    text: &[u8],
    header64: bool,
    compressed: bool,
    endian: Endian,
    ty: VoxelType,
    n: usize,
) -> Result<VoxelData, VolumeError> {
    let hsize: usize = if header64 { 8 } else { 4 };
    if !compressed {
        let raw = b64(path, text)?;
        return decode_blocks(path, &raw, header64, false, endian, ty, n, n * ty.size());
    }
    // The block header is base64-encoded on its own: read its first word (the block count) first.
    let first = b64(path, text.get(..(hsize.div_ceil(3) * 4)).unwrap_or(text))?;
    let nblocks = read_uint(&first, 0, header64, endian) as usize;
    if nblocks > text.len() {
        return Err(VolumeError::field(
            path,
            "DataArray header",
            "a block count the data can hold",
            nblocks,
        ));
    }
    let hbytes = (3 + nblocks) * hsize;
    let hchars = hbytes.div_ceil(3) * 4;
    let header = b64(
        path,
        text.get(..hchars).ok_or_else(|| {
            VolumeError::field(
                path,
                "DataArray",
                format!("a header of {hbytes} bytes"),
                "less (truncated)",
            )
        })?,
    )?;
    let body = b64(path, &text[hchars..])?;
    let mut all = header[..hbytes].to_vec();
    all.extend_from_slice(&body);
    decode_blocks(path, &all, header64, true, endian, ty, n, n * ty.size())
}

fn read_uint(b: &[u8], at: usize, header64: bool, endian: Endian) -> u64 {
    let k = if header64 { 8 } else { 4 };
    let Some(s) = b.get(at..at + k) else { return 0 };
    let mut a = [0u8; 8];
    match endian {
        Endian::Little => a[..k].copy_from_slice(s),
        Endian::Big => {
            a[..k].copy_from_slice(s);
            a[..k].reverse();
        }
    }
    u64::from_le_bytes(a)
}

/// Decodes `[header][data]` bytes: an uncompressed `[nbytes][bytes]`, or a compressed
/// `[nblocks][blocksize][lastsize][csize…][zlib blocks…]`.
#[allow(clippy::too_many_arguments)]
fn decode_blocks(
    path: &Path,
    b: &[u8],
    header64: bool,
    compressed: bool,
    endian: Endian,
    ty: VoxelType,
    n: usize,
    nbytes: usize,
) -> Result<VoxelData, VolumeError> {
    let k = if header64 { 8 } else { 4 };
    let mut data = super::alloc_checked(
        path,
        ty,
        n,
        if compressed {
            b.len() as u64 * super::MAX_DEFLATE_RATIO
        } else {
            b.len() as u64
        },
    )?;
    let out = data.as_bytes_mut();
    if !compressed {
        let declared = read_uint(b, 0, header64, endian) as usize;
        if declared != nbytes {
            return Err(VolumeError::field(
                path,
                "DataArray size",
                format!("{nbytes} bytes (WholeExtent × {})", ty.name()),
                declared,
            ));
        }
        let src = b.get(k..k + nbytes).ok_or_else(|| {
            VolumeError::field(
                path,
                "DataArray",
                format!("{nbytes} bytes"),
                format!("{} bytes (truncated)", b.len().saturating_sub(k)),
            )
        })?;
        out.copy_from_slice(src);
    } else {
        let nblocks = read_uint(b, 0, header64, endian) as usize;
        let bsize = read_uint(b, k, header64, endian) as usize;
        let last = read_uint(b, 2 * k, header64, endian) as usize;
        let total = if nblocks == 0 {
            0
        } else {
            (nblocks - 1) * bsize + if last == 0 { bsize } else { last }
        };
        if total != nbytes {
            return Err(VolumeError::field(
                path,
                "DataArray size",
                format!("{nbytes} bytes (WholeExtent × {})", ty.name()),
                format!("{total} bytes in {nblocks} blocks"),
            ));
        }
        let mut src = (3 + nblocks) * k;
        let mut dst = 0;
        for i in 0..nblocks {
            let c = read_uint(b, (3 + i) * k, header64, endian) as usize;
            let usize_ = if i + 1 == nblocks && last != 0 { last } else { bsize };
            let block = b.get(src..src + c).ok_or_else(|| {
                VolumeError::field(
                    path,
                    "DataArray",
                    format!("compressed block {i} of {c} bytes"),
                    "less (truncated)",
                )
            })?;
            let mut z = flate2::read::ZlibDecoder::new(block);
            let damaged = |e: std::io::Error| {
                VolumeError::invalid(
                    path,
                    format!("zlib block {i} is damaged: its data or its checksum (Adler-32) does not verify: {e}"),
                )
            };
            z.read_exact(&mut out[dst..dst + usize_]).map_err(damaged)?;
            // Read on to the stream's end, where its Adler-32 is checked.
            let more = std::io::copy(&mut z, &mut std::io::sink()).map_err(damaged)?;
            if more > 0 {
                return Err(VolumeError::field(
                    path,
                    "DataArray",
                    format!("compressed block {i} inflating to {usize_} bytes"),
                    format!("{} bytes", usize_ as u64 + more),
                ));
            }
            src += c;
            dst += usize_;
        }
    }
    data.fix_endian(endian);
    Ok(data)
}
