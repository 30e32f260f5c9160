//! Bad input: each case gives an error naming the file and the field with
//! what was expected and what was found — no panic, no hang, no allocation beyond what the file
//! can hold.

use std::io::Write;
use std::path::Path;
use volstudio::volume::{load, Endian, LoadOptions, RawOptions, VoxelType};

fn err(p: &Path) -> String {
    match load(p.to_str().unwrap(), &LoadOptions::default()) {
        Ok(v) => panic!("{} loaded as {:?} but should fail", p.display(), v.dims),
        Err(e) => e.to_string(),
    }
}

fn assert_mentions(e: &str, parts: &[&str]) {
    for p in parts {
        assert!(e.contains(p), "error {e:?} should mention {p:?}");
    }
}

fn nrrd(dir: &Path, name: &str, fields: &str, data: &[u8]) -> std::path::PathBuf {
    let p = dir.join(name);
    let mut f = std::fs::File::create(&p).unwrap();
    write!(f, "NRRD0004\n{fields}\n").unwrap();
    f.write_all(data).unwrap();
    p
}

#[test]
fn truncated_files_name_the_file_and_the_size_field() {
    let d = tempfile::tempdir().unwrap();
    let p = nrrd(
        d.path(),
        "t.nrrd",
        "type: ushort\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: raw\n",
        &[0u8; 40],
    );
    assert_mentions(
        &err(&p),
        &["t.nrrd", "`sizes`", "48 bytes", "only 40 bytes", "truncated"],
    );
    // A NIfTI shorter than its header.
    let p = d.path().join("short.nii");
    std::fs::write(&p, [0u8; 100]).unwrap();
    assert_mentions(&err(&p), &["short.nii", "`header`", "348 bytes"]);
}

#[test]
fn a_header_that_lies_about_its_dims_is_caught() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("v.raw");
    std::fs::write(&p, [0u8; 1000]).unwrap();
    let opt = LoadOptions {
        raw: Some(RawOptions {
            voxel_type: VoxelType::U16,
            dims: vec![10, 10, 10],
            endian: Endian::Little,
            spacing: None,
            skip: 0,
        }),
        ..Default::default()
    };
    let e = load(p.to_str().unwrap(), &opt).unwrap_err().to_string();
    assert_mentions(&e, &["v.raw", "--dims", "2000 bytes", "1000 bytes"]);
    // A VTK file whose POINT_DATA disagrees with DIMENSIONS.
    let p = d.path().join("l.vtk");
    std::fs::write(&p, "# vtk DataFile Version 3.0\nx\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 2 2 2\nPOINT_DATA 9\nSCALARS s float\nLOOKUP_TABLE default\n1 2 3 4 5 6 7 8\n").unwrap();
    assert_mentions(&err(&p), &["l.vtk", "POINT_DATA", "8", "9"]);
    // A MetaImage with too little data for DimSize.
    std::fs::write(d.path().join("m.raw"), [1u8; 10]).unwrap();
    let p = d.path().join("m.mhd");
    std::fs::write(
        &p,
        "NDims = 3\nDimSize = 4 4 4\nElementType = MET_UCHAR\nElementDataFile = m.raw\n",
    )
    .unwrap();
    assert_mentions(&err(&p), &["m.raw", "DimSize", "64 bytes", "10 bytes"]);
}

#[test]
fn headers_claiming_a_billion_voxels_fail_before_allocating() {
    let d = tempfile::tempdir().unwrap();
    let t = std::time::Instant::now();
    let p = nrrd(
        d.path(),
        "big.nrrd",
        "type: uchar\ndimension: 3\nsizes: 1000 1000 1000\nencoding: raw\n",
        &[0u8; 16],
    );
    assert_mentions(&err(&p), &["big.nrrd", "1000000000 bytes", "only 16 bytes"]);
    // Compressed: 8·10⁹ bytes cannot come out of a few hundred compressed bytes.
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(&[0u8; 4096]).unwrap();
    let p = nrrd(
        d.path(),
        "bigz.nrrd",
        "type: uchar\ndimension: 3\nsizes: 2000 2000 2000\nencoding: gzip\n",
        &gz.finish().unwrap(),
    );
    assert_mentions(&err(&p), &["bigz.nrrd", "cannot inflate"]);
    // Sizes whose product overflows.
    let p = nrrd(
        d.path(),
        "ovf.nrrd",
        "type: double\ndimension: 3\nsizes: 4294967296 4294967296 4294967296\nencoding: raw\n",
        &[],
    );
    assert_mentions(&err(&p), &["ovf.nrrd", "`sizes`"]);
    // A SLC and a VTK claiming 10⁹ voxels.
    let p = d.path().join("big.slc");
    std::fs::write(&p, b"11111\n1000 1000 1000 8\n1 1 1\n1 6 0 1\n1 1 X\0\0\0").unwrap();
    assert_mentions(&err(&p), &["big.slc", "dims"]);
    let p = d.path().join("big.vtk");
    std::fs::write(&p, "# vtk DataFile Version 3.0\nx\nBINARY\nDATASET STRUCTURED_POINTS\nDIMENSIONS 1000 1000 1000\nSCALARS s float\nLOOKUP_TABLE default\n").unwrap();
    assert_mentions(&err(&p), &["big.vtk", "DIMENSIONS", "4000000000 bytes"]);
    assert!(
        t.elapsed().as_secs_f64() < 2.0,
        "refusals must be immediate, took {:?}",
        t.elapsed()
    );
}

#[test]
fn unknown_types_are_named() {
    let d = tempfile::tempdir().unwrap();
    let p = nrrd(
        d.path(),
        "c.nrrd",
        "type: complex\ndimension: 3\nsizes: 1 1 1\nencoding: raw\n",
        &[0u8; 8],
    );
    assert_mentions(&err(&p), &["c.nrrd", "`type`", "complex", "uint16"]);
    let p = d.path().join("c.mha");
    std::fs::write(
        &p,
        "NDims = 3\nDimSize = 1 1 1\nElementType = MET_COMPLEX\nElementDataFile = LOCAL\n\0\0\0\0",
    )
    .unwrap();
    assert_mentions(&err(&p), &["c.mha", "ElementType", "MET_COMPLEX"]);
    let p = d.path().join("c.vtk");
    std::fs::write(
        &p,
        "# vtk DataFile Version 3.0\nx\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 1 1 1\nSCALARS s vtkIdType\n1\n",
    )
    .unwrap();
    assert_mentions(&err(&p), &["c.vtk", "SCALARS type", "vtkIdType"]);
    let p = d.path().join("unknown.xyz");
    std::fs::write(&p, "hello").unwrap();
    assert_mentions(&err(&p), &["unknown.xyz", "unknown format", "--raw"]);
}

#[test]
fn corrupted_gzip_streams_are_reported() {
    let d = tempfile::tempdir().unwrap();
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(&[7u8; 4096]).unwrap();
    let mut bytes = gz.finish().unwrap();
    let mid = bytes.len() / 2;
    bytes[mid..].iter_mut().for_each(|b| *b ^= 0x5A);
    let p = nrrd(
        d.path(),
        "bad.nrrd",
        "type: uchar\ndimension: 3\nsizes: 16 16 16\nencoding: gzip\n",
        &bytes,
    );
    assert_mentions(&err(&p), &["bad.nrrd", "damaged", "checksum"]);
    let p = d.path().join("bad.nii.gz");
    std::fs::write(&p, b"\x1f\x8b\x08\x00garbage-garbage-garbage").unwrap();
    assert_mentions(&err(&p), &["bad.nii.gz", "damaged", "checksum"]);
}

#[test]
fn an_empty_folder_is_an_error() {
    let d = tempfile::tempdir().unwrap();
    assert_mentions(&err(d.path()), &[d.path().to_str().unwrap(), "empty folder"]);
    assert_mentions(&err(&d.path().join("missing.nrrd")), &["missing.nrrd", "no such file"]);
}

/// Appends one explicit-VR little-endian element (padded to even length).
fn el(o: &mut Vec<u8>, g: u16, e: u16, vr: &[u8; 2], v: &[u8]) {
    let mut v = v.to_vec();
    if v.len() % 2 == 1 {
        v.push(if vr == b"UI" { 0 } else { b' ' });
    }
    o.extend(g.to_le_bytes());
    o.extend(e.to_le_bytes());
    o.extend(vr);
    if matches!(vr, b"OB" | b"OW" | b"OF" | b"OD") {
        o.extend([0, 0]);
        o.extend((v.len() as u32).to_le_bytes());
    } else {
        o.extend((v.len() as u16).to_le_bytes());
    }
    o.extend(v);
}

/// A minimal explicit-VR little-endian DICOM image.
fn dicom(rows: u16, cols: u16, z: f64, instance: u32, pixels: &[i16], slope: &str) -> Vec<u8> {
    let mut o = vec![0u8; 128];
    o.extend(b"DICM");
    el(&mut o, 0x0002, 0x0010, b"UI", b"1.2.840.10008.1.2.1");
    el(&mut o, 0x0008, 0x0060, b"CS", b"CT");
    el(&mut o, 0x0020, 0x000E, b"UI", b"1.2.3.4");
    el(&mut o, 0x0020, 0x0013, b"IS", instance.to_string().as_bytes());
    el(&mut o, 0x0020, 0x0032, b"DS", format!("0\\0\\{z}").as_bytes());
    el(&mut o, 0x0020, 0x0037, b"DS", b"1\\0\\0\\0\\1\\0");
    el(&mut o, 0x0028, 0x0002, b"US", &1u16.to_le_bytes());
    el(&mut o, 0x0028, 0x0010, b"US", &rows.to_le_bytes());
    el(&mut o, 0x0028, 0x0011, b"US", &cols.to_le_bytes());
    el(&mut o, 0x0028, 0x0030, b"DS", b"0.5\\0.5");
    el(&mut o, 0x0028, 0x0100, b"US", &16u16.to_le_bytes());
    el(&mut o, 0x0028, 0x0101, b"US", &16u16.to_le_bytes());
    el(&mut o, 0x0028, 0x0103, b"US", &1u16.to_le_bytes());
    el(&mut o, 0x0028, 0x1052, b"DS", b"-1024");
    el(&mut o, 0x0028, 0x1053, b"DS", slope.as_bytes());
    let px: Vec<u8> = pixels.iter().flat_map(|p| p.to_le_bytes()).collect();
    el(&mut o, 0x7FE0, 0x0010, b"OW", &px);
    o
}

#[test]
fn dicom_series_sorted_by_position_rescaled_to_hounsfield() {
    let d = tempfile::tempdir().unwrap();
    // Instances in reverse order of position; the reader must sort by ImagePositionPatient.
    for (k, z) in [(0u32, 4.0), (1, 2.0), (2, 0.0)] {
        let px: Vec<i16> = (0..12).map(|i| i + 100 * (2 - k as i16)).collect();
        std::fs::write(d.path().join(format!("im{k}.dcm")), dicom(3, 4, z, k + 1, &px, "1")).unwrap();
    }
    let v = load(d.path().to_str().unwrap(), &LoadOptions::default()).unwrap();
    assert_eq!((v.dims, v.voxel_type()), ([4, 3, 3], VoxelType::I16));
    assert_eq!(v.spacing, [0.5, 0.5, 2.0]);
    assert_eq!(v.value_unit.as_deref(), Some("HU"));
    assert_eq!(
        v.value(1, 2, 0, 0),
        9.0 - 1024.0,
        "z = 0 slice (instance 3), pixel 9, intercept −1024"
    );
    assert_eq!(v.value(1, 2, 2, 0), 209.0 - 1024.0);
    assert_eq!(v.stats.min, -1024.0);
}

#[test]
fn dicom_images_of_another_size_are_another_stack_named_in_a_note() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("a.dcm"), dicom(4, 4, 0.0, 1, &[7; 16], "1")).unwrap();
    std::fs::write(d.path().join("b.dcm"), dicom(4, 4, 1.0, 2, &[7; 16], "1")).unwrap();
    std::fs::write(d.path().join("c.dcm"), dicom(5, 4, 2.0, 3, &[0; 20], "1")).unwrap();
    // One series, two image sizes: the larger stack opens, the note names the other.
    let v = load(d.path().to_str().unwrap(), &LoadOptions::default()).unwrap();
    assert_eq!(v.dims, [4, 4, 2]);
    assert!(
        v.notes
            .iter()
            .any(|n| n.contains("2 series") && n.contains("c.dcm") && n.contains("4×5")),
        "{:?}",
        v.notes
    );
    std::fs::remove_file(d.path().join("b.dcm")).unwrap();
    std::fs::remove_file(d.path().join("c.dcm")).unwrap();
    // Pixel data shorter than Rows × Columns.
    std::fs::write(d.path().join("a.dcm"), dicom(4, 4, 0.0, 1, &[0; 10], "1")).unwrap();
    assert_mentions(&err(d.path()), &["a.dcm", "PixelData", "32 bytes", "20 bytes"]);
}

#[test]
fn nan_voxels_are_counted_and_excluded_from_the_range() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("n.raw");
    let vals = [1.0f32, f32::NAN, 3.0, f32::INFINITY, -2.0, f32::NAN, 0.5, 7.0];
    std::fs::write(&p, vals.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>()).unwrap();
    let opt = LoadOptions {
        raw: Some(RawOptions {
            voxel_type: VoxelType::F32,
            dims: vec![2, 2, 2],
            endian: Endian::Little,
            spacing: None,
            skip: 0,
        }),
        ..Default::default()
    };
    let v = load(p.to_str().unwrap(), &opt).unwrap();
    assert_eq!((v.stats.nan_count, v.stats.inf_count), (2, 1));
    assert_eq!((v.stats.min, v.stats.max), (-2.0, 7.0));
    let h = volstudio::volume::histogram::histogram_1d(&v, 0, 9);
    assert_eq!(h.total(), 5, "NaN and Inf are not counted");
}

/// An enhanced multi-frame DICOM: 3 frames, positions in the per-frame functional groups
/// (sequences of undefined length), listed out of order.
#[test]
fn dicom_multi_frame_with_per_frame_positions() {
    fn seq_start(o: &mut Vec<u8>, g: u16, e: u16) {
        o.extend(g.to_le_bytes());
        o.extend(e.to_le_bytes());
        o.extend(b"SQ");
        o.extend([0, 0]);
        o.extend(0xFFFF_FFFFu32.to_le_bytes());
    }
    fn item(o: &mut Vec<u8>, body: &[u8]) {
        o.extend(0xFFFEu16.to_le_bytes());
        o.extend(0xE000u16.to_le_bytes());
        o.extend(0xFFFF_FFFFu32.to_le_bytes());
        o.extend(body);
        o.extend(0xFFFEu16.to_le_bytes());
        o.extend(0xE00Du16.to_le_bytes());
        o.extend(0u32.to_le_bytes());
    }
    fn seq_end(o: &mut Vec<u8>) {
        o.extend(0xFFFEu16.to_le_bytes());
        o.extend(0xE0DDu16.to_le_bytes());
        o.extend(0u32.to_le_bytes());
    }
    let mut o = vec![0u8; 128];
    o.extend(b"DICM");
    el(&mut o, 0x0002, 0x0010, b"UI", b"1.2.840.10008.1.2.1");
    el(&mut o, 0x0008, 0x0060, b"CS", b"MR");
    el(&mut o, 0x0028, 0x0002, b"US", &1u16.to_le_bytes());
    el(&mut o, 0x0028, 0x0008, b"IS", b"3");
    el(&mut o, 0x0028, 0x0010, b"US", &2u16.to_le_bytes());
    el(&mut o, 0x0028, 0x0011, b"US", &2u16.to_le_bytes());
    el(&mut o, 0x0028, 0x0100, b"US", &16u16.to_le_bytes());
    el(&mut o, 0x0028, 0x0103, b"US", &0u16.to_le_bytes());
    // Shared groups: orientation and pixel measures.
    seq_start(&mut o, 0x5200, 0x9229);
    let mut shared = Vec::new();
    seq_start(&mut shared, 0x0020, 0x9116);
    let mut iop = Vec::new();
    el(&mut iop, 0x0020, 0x0037, b"DS", b"1\\0\\0\\0\\1\\0");
    item(&mut shared, &iop);
    seq_end(&mut shared);
    seq_start(&mut shared, 0x0028, 0x9110);
    let mut pm = Vec::new();
    el(&mut pm, 0x0028, 0x0030, b"DS", b"0.7\\0.7");
    item(&mut shared, &pm);
    seq_end(&mut shared);
    item(&mut o, &shared);
    seq_end(&mut o);
    // Per-frame positions: frame 0 at z = 4, frame 1 at z = 0, frame 2 at z = 2.
    seq_start(&mut o, 0x5200, 0x9230);
    for z in ["4", "0", "2"] {
        let mut fg = Vec::new();
        seq_start(&mut fg, 0x0020, 0x9113);
        let mut pp = Vec::new();
        el(&mut pp, 0x0020, 0x0032, b"DS", format!("0\\0\\{z}").as_bytes());
        item(&mut fg, &pp);
        seq_end(&mut fg);
        let mut it = Vec::new();
        item(&mut it, &fg);
        o.extend(it);
    }
    seq_end(&mut o);
    // Frame k holds the value 10·(k+1) in all 4 pixels.
    let px: Vec<u8> = [10u16, 20, 30]
        .iter()
        .flat_map(|&v| std::iter::repeat_n(v, 4))
        .flat_map(|v| v.to_le_bytes())
        .collect();
    el(&mut o, 0x7FE0, 0x0010, b"OW", &px);
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("mf.dcm");
    std::fs::write(&p, o).unwrap();
    let v = load(p.to_str().unwrap(), &LoadOptions::default()).unwrap();
    assert_eq!((v.dims, v.voxel_type()), ([2, 2, 3], VoxelType::U16));
    assert_eq!(
        v.spacing,
        [0.7, 0.7, 2.0],
        "in-plane from the shared group, z from the frame positions"
    );
    // Sorted by position: z = 0 (frame 1), 2 (frame 2), 4 (frame 0).
    assert_eq!(
        [v.value(0, 0, 0, 0), v.value(1, 1, 1, 0), v.value(0, 1, 2, 0)],
        [20.0, 30.0, 10.0]
    );
    assert_eq!(v.value_unit, None, "MR values have no unit");
}

/// A DICOM image from its elements (any order; written sorted by tag, after a file meta group
/// without a group length, as some writers leave it).
fn dicom_of(elements: &[(u16, u16, &[u8; 2], Vec<u8>)]) -> Vec<u8> {
    let mut o = vec![0u8; 128];
    o.extend(b"DICM");
    el(&mut o, 0x0002, 0x0010, b"UI", b"1.2.840.10008.1.2.1");
    let mut e = elements.to_vec();
    e.sort_by_key(|x| (x.0, x.1));
    for (g, n, vr, v) in e {
        el(&mut o, g, n, vr, &v);
    }
    o
}

/// The elements of a 2 × 3 greyscale image at z, with the given instance and pixel elements.
fn image_elements(
    z: f64,
    instance: u32,
    pixels: Vec<(u16, u16, &'static [u8; 2], Vec<u8>)>,
) -> Vec<(u16, u16, &'static [u8; 2], Vec<u8>)> {
    let mut e = vec![
        (0x0020, 0x000E, b"UI", b"1.2.3.4".to_vec()),
        (0x0020, 0x0013, b"IS", instance.to_string().into_bytes()),
        (0x0020, 0x0032, b"DS", format!("0\\0\\{z}").into_bytes()),
        (0x0020, 0x0037, b"DS", b"1\\0\\0\\0\\1\\0".to_vec()),
        (0x0028, 0x0002, b"US", 1u16.to_le_bytes().to_vec()),
        (0x0028, 0x0004, b"CS", b"MONOCHROME2".to_vec()),
        (0x0028, 0x0010, b"US", 2u16.to_le_bytes().to_vec()),
        (0x0028, 0x0011, b"US", 3u16.to_le_bytes().to_vec()),
    ];
    e.extend(pixels);
    e
}

fn u16_pixels(px: &[u16]) -> Vec<(u16, u16, &'static [u8; 2], Vec<u8>)> {
    vec![
        (0x0028, 0x0100, b"US", 16u16.to_le_bytes().to_vec()),
        (0x0028, 0x0101, b"US", 16u16.to_le_bytes().to_vec()),
        (0x0028, 0x0103, b"US", 0u16.to_le_bytes().to_vec()),
        (0x7FE0, 0x0010, b"OW", px.iter().flat_map(|p| p.to_le_bytes()).collect()),
    ]
}

#[test]
fn dicom_float_and_one_bit_pixel_data() {
    let d = tempfile::tempdir().unwrap();
    let vals = [0.5f32, -1.25, 3.0e6, 0.0, 7.75, -0.001];
    let float = vec![(
        0x7FE0,
        0x0008,
        b"OF",
        vals.iter().flat_map(|v| v.to_le_bytes()).collect(),
    )];
    let p = d.path().join("f.dcm");
    std::fs::write(&p, dicom_of(&image_elements(0.0, 1, float))).unwrap();
    let v = load(p.to_str().unwrap(), &LoadOptions::default()).unwrap();
    assert_eq!(
        v.data,
        volstudio::volume::VoxelData::F32(vals.to_vec().into()),
        "FloatPixelData"
    );
    std::fs::remove_file(&p).unwrap();
    let dbl = [1.0f64 / 3.0, -2.5, 1e-300, 4.0, 5.0, 6.0];
    let double = vec![(
        0x7FE0,
        0x0009,
        b"OD",
        dbl.iter().flat_map(|v| v.to_le_bytes()).collect(),
    )];
    std::fs::write(&p, dicom_of(&image_elements(0.0, 1, double))).unwrap();
    let v = load(p.to_str().unwrap(), &LoadOptions::default()).unwrap();
    assert_eq!(
        v.data,
        volstudio::volume::VoxelData::F64(dbl.to_vec().into()),
        "DoubleFloatPixelData"
    );
    std::fs::remove_file(&p).unwrap();
    // BitsAllocated 1: six samples in one byte, the first in the least significant bit
    // (PS3.5 §8.1.1): 0b10_1101 is 1, 0, 1, 1, 0, 1.
    let bits = vec![
        (0x0028, 0x0100, b"US", 1u16.to_le_bytes().to_vec()),
        (0x0028, 0x0101, b"US", 1u16.to_le_bytes().to_vec()),
        (0x0028, 0x0102, b"US", 0u16.to_le_bytes().to_vec()),
        (0x7FE0, 0x0010, b"OB", vec![0b0010_1101, 0]),
    ];
    std::fs::write(&p, dicom_of(&image_elements(0.0, 1, bits))).unwrap();
    let v = load(p.to_str().unwrap(), &LoadOptions::default()).unwrap();
    assert_eq!(
        v.data,
        volstudio::volume::VoxelData::U8(vec![1, 0, 1, 1, 0, 1].into()),
        "BitsAllocated 1"
    );
}

#[test]
fn dicom_images_at_one_position_are_timesteps_only_where_something_tells_them_apart() {
    let d = tempfile::tempdir().unwrap();
    let write = |name: &str, z: f64, instance: u32, px: &[u16], extra: &[(u16, u16, &'static [u8; 2], Vec<u8>)]| {
        let mut e = image_elements(z, instance, u16_pixels(px));
        e.extend(extra.iter().cloned());
        std::fs::write(d.path().join(name), dicom_of(&e)).unwrap();
    };
    let spec = d.path().to_str().unwrap();
    // Two different images at one position, one InstanceNumber, no temporal attribute: refused,
    // naming both files.
    write("a.dcm", 0.0, 1, &[1; 6], &[]);
    write("b.dcm", 0.0, 1, &[2; 6], &[]);
    assert_mentions(
        &err(d.path()),
        &["a.dcm", "b.dcm", "ImagePositionPatient", "same position"],
    );
    // The same pixels twice: one image, the other set aside with a note.
    write("b.dcm", 0.0, 1, &[1; 6], &[]);
    let v = load(spec, &LoadOptions::default()).unwrap();
    assert_eq!((v.dims, v.timesteps), ([3, 2, 1], 1));
    assert!(
        v.notes.iter().any(|n| n.contains("identical") && n.contains("b.dcm")),
        "{:?}",
        v.notes
    );
    // TemporalPositionIdentifier tells them apart: two timesteps, in its order.
    let tpi = |k: u32| [(0x0020, 0x0100, b"IS", k.to_string().into_bytes())];
    write("a.dcm", 0.0, 1, &[1; 6], &tpi(2));
    write("b.dcm", 0.0, 1, &[2; 6], &tpi(1));
    let v = load(spec, &LoadOptions::default()).unwrap();
    assert_eq!((v.dims, v.timesteps), ([3, 2, 1], 2));
    assert_eq!(
        (v.value(0, 0, 0, 0), v.value(0, 0, 0, 1)),
        (2.0, 1.0),
        "TemporalPositionIdentifier order"
    );
    // Without one, distinct InstanceNumbers on distinct pixels (GE fMRI) are timesteps, noted.
    write("a.dcm", 0.0, 2, &[1; 6], &[]);
    write("b.dcm", 0.0, 1, &[2; 6], &[]);
    let v = load(spec, &LoadOptions::default()).unwrap();
    assert_eq!(v.timesteps, 2);
    assert_eq!(
        (v.value(0, 0, 0, 0), v.value(0, 0, 0, 1)),
        (2.0, 1.0),
        "InstanceNumber order"
    );
    assert!(v.notes.iter().any(|n| n.contains("InstanceNumber")), "{:?}", v.notes);
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(bytes).unwrap();
    gz.finish().unwrap()
}

fn zlib(bytes: &[u8]) -> Vec<u8> {
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    z.write_all(bytes).unwrap();
    z.finish().unwrap()
}

/// A stream whose data decode but whose checksum does not: only reading it to its end tells.
#[test]
fn compressed_streams_are_verified_to_their_end() {
    let d = tempfile::tempdir().unwrap();
    let samples: Vec<u8> = (0..4096u32).map(|i| (i * 7 % 251) as u8).collect();
    let head = "type: uchar\ndimension: 3\nsizes: 16 16 16\nencoding: gzip\n";
    // gzip: CRC-32 (the trailer's first 4 bytes) flipped.
    let mut bad_crc = gzip(&samples);
    let n = bad_crc.len();
    bad_crc[n - 8] ^= 1;
    assert_mentions(
        &err(&nrrd(d.path(), "crc.nrrd", head, &bad_crc)),
        &["crc.nrrd", "gzip", "checksum"],
    );
    // ISIZE (the last 4 bytes) wrong.
    let mut bad_len = gzip(&samples);
    bad_len[n - 1] ^= 1;
    assert_mentions(
        &err(&nrrd(d.path(), "isize.nrrd", head, &bad_len)),
        &["isize.nrrd", "checksum"],
    );
    // The same in a .nii.gz, whose reader inflates the whole file.
    let mut nii = vec![0u8; 352];
    nii[..4].copy_from_slice(&348i32.to_le_bytes());
    for (k, v) in [(40, 3i16), (42, 16), (44, 16), (46, 16), (48, 1), (70, 2), (72, 8)] {
        nii[k..k + 2].copy_from_slice(&v.to_le_bytes());
    }
    nii[108..112].copy_from_slice(&352f32.to_le_bytes());
    nii[344..348].copy_from_slice(b"n+1\0");
    nii.extend(&samples);
    let mut gz = gzip(&nii);
    let p = d.path().join("ok.nii.gz");
    std::fs::write(&p, &gz).unwrap();
    assert_eq!(
        load(p.to_str().unwrap(), &LoadOptions::default()).unwrap().dims,
        [16, 16, 16]
    );
    let m = gz.len();
    gz[m - 6] ^= 0x40;
    let p = d.path().join("crc.nii.gz");
    std::fs::write(&p, &gz).unwrap();
    assert_mentions(&err(&p), &["crc.nii.gz", "CRC-32", "checksum"]);
    // Trailing bytes after the last member are an error; a second member is read.
    let mut trailing = gzip(&samples);
    trailing.extend(b"junk");
    assert_mentions(
        &err(&nrrd(d.path(), "trail.nrrd", head, &trailing)),
        &["trail.nrrd", "4 bytes follow the end of the gzip stream"],
    );
    let mut two = gzip(&samples[..1000]);
    two.extend(gzip(&samples[1000..]));
    let v = load(
        nrrd(d.path(), "two.nrrd", head, &two).to_str().unwrap(),
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(
        v.data,
        volstudio::volume::VoxelData::U8(samples.clone().into()),
        "two gzip members, one stream"
    );
    // zlib (MetaImage CompressedData): the Adler-32 flipped, then bytes after the stream.
    let mha = |name: &str, stream: &[u8]| {
        let p = d.path().join(name);
        let mut f = std::fs::File::create(&p).unwrap();
        write!(
            f,
            "NDims = 3\nDimSize = 16 16 16\nElementType = MET_UCHAR\nCompressedData = True\nElementDataFile = LOCAL\n"
        )
        .unwrap();
        f.write_all(stream).unwrap();
        p
    };
    let mut adler = zlib(&samples);
    let k = adler.len();
    adler[k - 1] ^= 1;
    assert_mentions(&err(&mha("adler.mha", &adler)), &["adler.mha", "zlib", "Adler-32"]);
    let mut after = zlib(&samples);
    after.extend(b"xy");
    assert_mentions(
        &err(&mha("after.mha", &after)),
        &["after.mha", "2 bytes follow the end of the zlib stream"],
    );
}

fn vti(dir: &Path, name: &str, body: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, body).unwrap();
    p
}

#[test]
fn vti_is_parsed_as_xml_not_searched_for_substrings() {
    let d = tempfile::tempdir().unwrap();
    let doc = |pd: &str, cd: &str| {
        format!(
            "<?xml version=\"1.0\"?>\n<!-- a <PointData> in a comment -->\n\
             <VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\">\n\
             <ImageData WholeExtent=\"0 1 0 1 0 0\" Origin=\"0 0 0\" Spacing=\"1 1 1\">\n\
             <Piece Extent=\"0 1 0 1 0 0\">\n<CellData>{cd}</CellData>\n<PointData>{pd}</PointData>\n\
             </Piece>\n</ImageData>\n</VTKFile>\n"
        )
    };
    let cells = "<DataArray type=\"UInt8\" Name=\"cells\" format=\"ascii\">9</DataArray>";
    // `>` inside an attribute value, and a cell array listed before the point array.
    let points = "<DataArray type=\"UInt8\" Name=\"a>b\" format=\"ascii\">1 2 3 4</DataArray>";
    let v = load(
        vti(d.path(), "gt.vti", &doc(points, cells)).to_str().unwrap(),
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(v.data, volstudio::volume::VoxelData::U8(vec![1, 2, 3, 4].into()));
    // Empty point data: the cell array is not taken for the samples.
    let e = err(&vti(d.path(), "cells.vti", &doc("", cells)));
    assert_mentions(&e, &["cells.vti", "PointData", "a DataArray"]);
    // Unclosed and mismatched elements are malformed XML, named by byte.
    let cut = doc(points, cells);
    let e = err(&vti(d.path(), "cut.vti", &cut[..cut.len() - 30]));
    assert_mentions(&e, &["cut.vti"]);
    let e = err(&vti(d.path(), "mismatch.vti", &cut.replace("</Piece>", "</Peace>")));
    assert_mentions(&e, &["mismatch.vti", "malformed XML"]);
}

#[test]
fn vtk_bit_scalars_are_unpacked_most_significant_bit_first() {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join("bits.vtk");
    let mut f = std::fs::File::create(&p).unwrap();
    f.write_all(b"# vtk DataFile Version 3.0\nbits\nBINARY\nDATASET STRUCTURED_POINTS\nDIMENSIONS 5 2 1\nSPACING 1 1 1\nORIGIN 0 0 0\nPOINT_DATA 10\nSCALARS mask bit 1\nLOOKUP_TABLE default\n").unwrap();
    // vtkBitArray: sample 0 in bit 7 of byte 0; 10 samples in 2 bytes.
    f.write_all(&[0b1011_0001, 0b1100_0000]).unwrap();
    drop(f);
    let v = load(p.to_str().unwrap(), &LoadOptions::default()).unwrap();
    assert_eq!(
        v.data,
        volstudio::volume::VoxelData::U8(vec![1, 0, 1, 1, 0, 0, 0, 1, 1, 1].into())
    );
}

/// Encapsulated Uncompressed (1.2.840.10008.1.2.1.98): pixel data in fragments, not compressed.
#[test]
fn dicom_encapsulated_uncompressed_pixel_data() {
    let d = tempfile::tempdir().unwrap();
    let px: Vec<u16> = vec![1, 2, 300, 4000, 5, 65535];
    let mut e = image_elements(0.0, 1, u16_pixels(&px));
    e.retain(|x| (x.0, x.1) != (0x7FE0, 0x0010));
    let mut o = vec![0u8; 128];
    o.extend(b"DICM");
    el(&mut o, 0x0002, 0x0010, b"UI", b"1.2.840.10008.1.2.1.98");
    e.sort_by_key(|x| (x.0, x.1));
    for (g, n, vr, v) in e {
        el(&mut o, g, n, vr, &v);
    }
    let item = |o: &mut Vec<u8>, body: &[u8]| {
        o.extend([0xFE, 0xFF, 0x00, 0xE0]);
        o.extend((body.len() as u32).to_le_bytes());
        o.extend(body);
    };
    o.extend([0xE0, 0x7F, 0x10, 0x00]);
    o.extend(b"OB\0\0");
    o.extend(0xFFFF_FFFFu32.to_le_bytes());
    item(&mut o, &[]);
    item(&mut o, &px.iter().flat_map(|p| p.to_le_bytes()).collect::<Vec<u8>>());
    o.extend([0xFE, 0xFF, 0xDD, 0xE0, 0, 0, 0, 0]);
    let p = d.path().join("enc.dcm");
    std::fs::write(&p, o).unwrap();
    let v = load(p.to_str().unwrap(), &LoadOptions::default()).unwrap();
    assert_eq!(v.data, volstudio::volume::VoxelData::U16(px.into()));
}
