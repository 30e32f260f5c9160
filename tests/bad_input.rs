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
    assert_mentions(&err(&p), &["bad.nrrd", "corrupted"]);
    let p = d.path().join("bad.nii.gz");
    std::fs::write(&p, b"\x1f\x8b\x08\x00garbage-garbage-garbage").unwrap();
    assert_mentions(&err(&p), &["bad.nii.gz", "corrupted"]);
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
    if matches!(vr, b"OB" | b"OW") {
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
fn dicom_slices_of_mixed_sizes_name_the_odd_file() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("a.dcm"), dicom(4, 4, 0.0, 1, &[0; 16], "1")).unwrap();
    std::fs::write(d.path().join("b.dcm"), dicom(5, 4, 1.0, 2, &[0; 20], "1")).unwrap();
    let e = err(d.path());
    assert_mentions(&e, &["b.dcm", "`Rows`", "expected 4", "found 5"]);
    // Pixel data shorter than Rows × Columns.
    std::fs::remove_file(d.path().join("b.dcm")).unwrap();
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
