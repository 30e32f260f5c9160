//! Format variants the shared data lacks, written here byte by byte: every reader must give back the
//! field f(x, y, z) = x + 10 y + 100 z on a 4 × 3 × 2 grid.

use crate::support::{gzip, le_bytes};
use std::io::Write;
use std::path::Path;
use volstudio::volume::{load, LoadOptions, Volume, VoxelType};

const DIMS: [usize; 3] = [4, 3, 2];

fn field() -> Vec<u16> {
    let mut v = Vec::new();
    for z in 0..DIMS[2] {
        for y in 0..DIMS[1] {
            for x in 0..DIMS[0] {
                v.push((x + 10 * y + 100 * z) as u16);
            }
        }
    }
    v
}

fn assert_field(v: &Volume) {
    assert_eq!(v.dims, DIMS, "{}", v.name);
    for z in 0..2 {
        for y in 0..3 {
            for x in 0..4 {
                assert_eq!(
                    v.value(x, y, z, 0),
                    (x + 10 * y + 100 * z) as f64,
                    "{} voxel ({x},{y},{z})",
                    v.name
                );
            }
        }
    }
}

fn open(p: &Path) -> Volume {
    crate::support::open(&p.display().to_string())
}

fn be_bytes(v: &[u16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_be_bytes()).collect()
}

fn zlib(b: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(b).unwrap();
    e.finish().unwrap()
}

#[test]
fn nrrd_attached_raw_gzip_ascii_big_endian_lps() {
    let dir = tempfile::tempdir().unwrap();
    let hdr = |enc: &str, endian: &str| {
        format!(
            "NRRD0004\n# comment\ntype: ushort\ndimension: 3\nspace: left-posterior-superior\nsizes: 4 3 2\n\
             space directions: (0.5,0,0) (0,0.75,0) (0,0,2)\nspace origin: (10,20,30)\nendian: {endian}\nencoding: {enc}\n\n"
        )
    };
    let cases: Vec<(&str, Vec<u8>)> = vec![
        (
            "raw.nrrd",
            [hdr("raw", "little").into_bytes(), le_bytes(&field())].concat(),
        ),
        ("be.nrrd", [hdr("raw", "big").into_bytes(), be_bytes(&field())].concat()),
        (
            "gz.nrrd",
            [hdr("gzip", "little").into_bytes(), gzip(&le_bytes(&field()))].concat(),
        ),
        (
            "ascii.nrrd",
            [
                hdr("ascii", "little").into_bytes(),
                field().iter().map(|x| format!("{x} ")).collect::<String>().into_bytes(),
            ]
            .concat(),
        ),
    ];
    for (name, bytes) in cases {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        let v = open(&p);
        assert_field(&v);
        assert_eq!(v.spacing, [0.5, 0.75, 2.0], "{name}");
        // LPS (10, 20, 30) is RAS (-10, -20, 30); the i axis (LPS +x) points left.
        assert_eq!(v.origin, [-10.0, -20.0, 30.0], "{name}");
        assert_eq!(v.axes[0], [-1.0, 0.0, 0.0], "{name}");
    }
}

#[test]
fn nrrd_detached_list_of_slice_files() {
    let dir = tempfile::tempdir().unwrap();
    let f = field();
    std::fs::write(dir.path().join("s0.raw"), le_bytes(&f[..12])).unwrap();
    std::fs::write(dir.path().join("s1.raw"), le_bytes(&f[12..])).unwrap();
    let p = dir.path().join("v.nhdr");
    std::fs::write(&p, "NRRD0004\ntype: uint16\ndimension: 3\nsizes: 4 3 2\nendian: little\nencoding: raw\ndata file: LIST\ns0.raw\ns1.raw\n").unwrap();
    assert_field(&open(&p));
}

#[test]
fn metaimage_local_mha_and_big_endian_mhd() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.mha");
    let head = "ObjectType = Image\nNDims = 3\nDimSize = 4 3 2\nElementSpacing = 1 2 3\nElementType = MET_USHORT\nElementDataFile = LOCAL\n";
    std::fs::write(&p, [head.as_bytes(), &le_bytes(&field())].concat()).unwrap();
    let v = open(&p);
    assert_field(&v);
    assert_eq!(v.spacing, [1.0, 2.0, 3.0]);
    std::fs::write(dir.path().join("b.raw"), be_bytes(&field())).unwrap();
    let p = dir.path().join("b.mhd");
    std::fs::write(
        &p,
        "NDims = 3\nDimSize = 4 3 2\nElementType = MET_USHORT\nElementByteOrderMSB = True\nElementDataFile = b.raw\n",
    )
    .unwrap();
    assert_field(&open(&p));
    // zlib-compressed LOCAL data.
    let p = dir.path().join("z.mha");
    let head = "NDims = 3\nDimSize = 4 3 2\nElementType = MET_USHORT\nCompressedData = True\nElementDataFile = LOCAL\n";
    std::fs::write(&p, [head.as_bytes(), &zlib(&le_bytes(&field()))].concat()).unwrap();
    assert_field(&open(&p));
}

/// A NIfTI-1 header with the fields volstudio reads.
fn nifti_header(
    big: bool,
    datatype: i16,
    bitpix: i16,
    slope: f32,
    inter: f32,
    magic: &[u8; 4],
    vox_offset: f32,
) -> Vec<u8> {
    let mut h = vec![0u8; 348];
    let put16 = |h: &mut Vec<u8>, o: usize, v: i16| {
        h[o..o + 2].copy_from_slice(&if big { v.to_be_bytes() } else { v.to_le_bytes() })
    };
    let put32 = |h: &mut Vec<u8>, o: usize, v: i32| {
        h[o..o + 4].copy_from_slice(&if big { v.to_be_bytes() } else { v.to_le_bytes() })
    };
    let putf = |h: &mut Vec<u8>, o: usize, v: f32| {
        h[o..o + 4].copy_from_slice(&if big { v.to_be_bytes() } else { v.to_le_bytes() })
    };
    put32(&mut h, 0, 348);
    for (i, d) in [3i16, 4, 3, 2, 1, 1, 1, 1].iter().enumerate() {
        put16(&mut h, 40 + 2 * i, *d);
    }
    put16(&mut h, 70, datatype);
    put16(&mut h, 72, bitpix);
    for (i, p) in [1.0f32, 0.5, 0.5, 0.5, 1.0, 1.0, 1.0, 1.0].iter().enumerate() {
        putf(&mut h, 76 + 4 * i, *p);
    }
    putf(&mut h, 108, vox_offset);
    putf(&mut h, 112, slope);
    putf(&mut h, 116, inter);
    h[123] = 2; // mm
                // qform: a 180° rotation about z (quatern d = 1): i → -x (left), j → -y (posterior).
    put16(&mut h, 252, 1);
    putf(&mut h, 264, 1.0);
    h[344..348].copy_from_slice(magic);
    h
}

#[test]
fn nifti_big_endian_with_rescale_qform_and_hdr_img_pair() {
    let dir = tempfile::tempdir().unwrap();
    // Raw i16 samples r = x + 10y + 100z; data units 2r − 5.
    let raw: Vec<u8> = field().iter().flat_map(|&x| (x as i16).to_be_bytes()).collect();
    let p = dir.path().join("be.nii");
    std::fs::write(
        &p,
        [nifti_header(true, 4, 16, 2.0, -5.0, b"n+1\0", 352.0), vec![0; 4], raw].concat(),
    )
    .unwrap();
    let v = open(&p);
    assert_eq!(v.voxel_type(), VoxelType::I16, "samples stay i16");
    assert_eq!(v.value(3, 2, 1, 0), 2.0 * 123.0 - 5.0, "scl_slope 2, scl_inter -5");
    assert_eq!((v.stats.min, v.stats.max), (-5.0, 2.0 * 123.0 - 5.0));
    assert_eq!(v.spacing, [0.5, 0.5, 0.5]);
    assert!(
        v.axes[0][0] < -0.999 && v.axes[1][1] < -0.999 && v.axes[2][2] > 0.999,
        "{:?}",
        v.axes
    );
    // The same as a .hdr/.img pair (little endian, no rescale), and gzipped.
    std::fs::write(
        dir.path().join("pair.hdr"),
        nifti_header(false, 512, 16, 0.0, 0.0, b"ni1\0", 0.0),
    )
    .unwrap();
    std::fs::write(dir.path().join("pair.img"), le_bytes(&field())).unwrap();
    assert_field(&open(&dir.path().join("pair.hdr")));
    let gz = [
        nifti_header(false, 512, 16, 1.0, 0.0, b"n+1\0", 352.0),
        vec![0; 4],
        le_bytes(&field()),
    ]
    .concat();
    std::fs::write(dir.path().join("v.nii.gz"), gzip(&gz)).unwrap();
    assert_field(&open(&dir.path().join("v.nii.gz")));
}

#[test]
fn vtk_legacy_ascii_with_spacing() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("a.vtk");
    let body: String = field().iter().map(|x| format!("{x}\n")).collect();
    std::fs::write(&p, format!("# vtk DataFile Version 3.0\nt\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 4 3 2\nSPACING 1 1 2.5\nORIGIN 1 2 3\nPOINT_DATA 24\nSCALARS s unsigned_short 1\nLOOKUP_TABLE default\n{body}")).unwrap();
    let v = open(&p);
    assert_field(&v);
    assert_eq!((v.spacing, v.origin), ([1.0, 1.0, 2.5], [1.0, 2.0, 3.0]));
}

#[test]
fn vti_ascii_binary_and_appended_raw() {
    use base64::Engine;
    let dir = tempfile::tempdir().unwrap();
    let b = le_bytes(&field());
    let head = |extra: &str, fmt: &str| {
        format!(
            "<?xml version=\"1.0\"?>\n<VTKFile type=\"ImageData\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\"{extra}>\n\
             <ImageData WholeExtent=\"0 3 0 2 0 1\" Origin=\"0 0 0\" Spacing=\"1 1 1\">\n<Piece Extent=\"0 3 0 2 0 1\">\n\
             <PointData Scalars=\"s\">\n<DataArray type=\"UInt16\" Name=\"s\" {fmt}>"
        )
    };
    let tail = "</DataArray>\n</PointData>\n</Piece>\n</ImageData>\n";
    // ASCII.
    let ascii = format!(
        "{}{}{tail}</VTKFile>\n",
        head("", "format=\"ascii\""),
        field().iter().map(|x| format!("{x} ")).collect::<String>()
    );
    // Uncompressed base64: [UInt64 byte count][bytes] encoded together.
    let mut raw = (b.len() as u64).to_le_bytes().to_vec();
    raw.extend(&b);
    let bin = format!(
        "{}{}{tail}</VTKFile>\n",
        head("", "format=\"binary\""),
        base64::engine::general_purpose::STANDARD.encode(&raw)
    );
    // Compressed appended raw: [nblocks, blocksize, last, csize][zlib block].
    let z = zlib(&b);
    let mut app = Vec::new();
    for x in [1u64, b.len() as u64, b.len() as u64, z.len() as u64] {
        app.extend(x.to_le_bytes());
    }
    app.extend(&z);
    let mut appended = format!(
        "{}{tail}<AppendedData encoding=\"raw\">\n_",
        head(
            " compressor=\"vtkZLibDataCompressor\"",
            "format=\"appended\" offset=\"0\"/"
        )
    )
    .replace("/></DataArray>", "/>")
    .into_bytes();
    appended.extend(&app);
    appended.extend(b"\n</AppendedData>\n</VTKFile>\n");
    for (name, bytes) in [
        ("a.vti", ascii.into_bytes()),
        ("b.vti", bin.into_bytes()),
        ("c.vti", appended),
    ] {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        assert_field(&open(&p));
    }
}

#[test]
fn png_stack_16_bit_sorted_numerically() {
    let dir = tempfile::tempdir().unwrap();
    let f = field();
    // Written as slice_9 and slice_10 so that lexical order would be wrong.
    for (z, name) in [(0usize, "slice_9.png"), (1, "slice_10.png")] {
        let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(4, 3, f[z * 12..(z + 1) * 12].to_vec()).unwrap();
        img.save(dir.path().join(name)).unwrap();
    }
    let v = open(dir.path());
    assert_eq!(v.voxel_type(), VoxelType::U16);
    assert_field(&v);
    let g = load(
        dir.path().join("slice_*.png").to_str().unwrap(),
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(g.data, v.data);
}

#[test]
fn raw_4d_file_with_skip() {
    use volstudio::volume::{Endian, RawOptions};
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("v.bin");
    let f = field();
    std::fs::write(&p, [vec![0xAB; 7], le_bytes(&f), le_bytes(&f)].concat()).unwrap();
    let opt = LoadOptions {
        raw: Some(RawOptions {
            voxel_type: VoxelType::U16,
            dims: vec![4, 3, 2, 2],
            endian: Endian::Little,
            spacing: None,
            skip: 7,
        }),
        ..Default::default()
    };
    let v = load(p.to_str().unwrap(), &opt).unwrap();
    assert_eq!(v.timesteps, 2);
    assert_field(&v);
    assert_eq!(v.value(1, 2, 1, 1), 121.0);
}

#[test]
fn reorienting_to_ras_flips_and_permutes_axes() {
    let dir = tempfile::tempdir().unwrap();
    // Index axes: i → -S (inferior), j → +R, k → -A. Reoriented: x → R, y → A, z → S.
    let p = dir.path().join("o.nrrd");
    let head = "NRRD0004\ntype: ushort\ndimension: 3\nspace: right-anterior-superior\nsizes: 4 3 2\n\
                space directions: (0,0,-1) (2,0,0) (0,-3,0)\nspace origin: (0,0,0)\nendian: little\nencoding: raw\n\n";
    std::fs::write(&p, [head.as_bytes(), &le_bytes(&field())].concat()).unwrap();
    let v = open(&p);
    let r = v.clone().reoriented_to_ras();
    assert_eq!(r.dims, [3, 2, 4]);
    assert_eq!(r.spacing, [2.0, 3.0, 1.0]);
    assert_eq!(r.axes, [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    // Every voxel keeps its world position.
    for k in 0..2 {
        for j in 0..3 {
            for i in 0..4 {
                let world = [2.0 * j as f64, -3.0 * k as f64, -(i as f64)];
                let idx = [0, 1, 2].map(|a| ((world[a] - r.origin[a]) / r.spacing[a]).round() as usize);
                assert_eq!(
                    r.value(idx[0], idx[1], idx[2], 0),
                    v.value(i, j, k, 0),
                    "voxel ({i},{j},{k})"
                );
            }
        }
    }
}

#[test]
fn uncompressed_native_samples_are_mapped_from_their_file_and_read_as_a_copy_would() {
    use volstudio::volume::io::reading_into_memory;
    let dir = tempfile::tempdir().unwrap();
    let samples: Vec<u16> = (0..6 * 5 * 4 * 2).map(|i| (i * 97 % 65536) as u16).collect();
    let le: Vec<u8> = samples.iter().flat_map(|x| x.to_le_bytes()).collect();
    let be: Vec<u8> = samples.iter().flat_map(|x| x.to_be_bytes()).collect();
    let nrrd = |name: &str, pad: usize, endian: &str, body: &[u8]| {
        let p = dir.path().join(name);
        let mut f = format!("NRRD0004\ntype: uint16\ndimension: 4\nsizes: 6 5 4 2\nkinds: domain domain domain time\nendian: {endian}\nencoding: raw\n#{}\n\n", " ".repeat(pad)).into_bytes();
        f.extend_from_slice(body);
        std::fs::write(&p, f).unwrap();
        p.to_str().unwrap().to_string()
    };
    let header = "NRRD0004\ntype: uint16\ndimension: 4\nsizes: 6 5 4 2\nkinds: domain domain domain time\nendian: little\nencoding: raw\n#\n\n".len();
    // A header of even length: the u16 samples start aligned and are mapped.
    let even = nrrd("even.nrrd", header % 2, "little", &le);
    // Odd: a u16 slice there would be misaligned, so they are read.
    let odd = nrrd("odd.nrrd", 1 - header % 2, "little", &le);
    // Big-endian: not the machine's order, so read and swapped.
    let big = nrrd("big.nrrd", header % 2, "big", &be);
    let mapped = volstudio::volume::load(&even, &Default::default()).unwrap();
    assert!(mapped.data.is_mapped(), "{:?}", mapped.data);
    let read = reading_into_memory(|| volstudio::volume::load(&even, &Default::default()).unwrap());
    assert!(!read.data.is_mapped());
    for v in [&mapped, &read, &crate::support::open(&odd), &crate::support::open(&big)] {
        assert_eq!((v.dims, v.timesteps), ([6, 5, 4], 2));
        assert!((0..samples.len()).all(|i| v.data.get_f64(i) == samples[i] as f64));
        assert_eq!(v.stats, read.stats);
    }
    assert!(!crate::support::open(&odd).data.is_mapped() && !crate::support::open(&big).data.is_mapped());
    // Playback asks the system to read the next timestep ahead: of a mapping only, and of a
    // timestep there is; the samples read the same after.
    assert!(mapped.prefetch_timestep(1) && !mapped.prefetch_timestep(2) && !read.prefetch_timestep(1));
    assert!((0..samples.len()).all(|i| mapped.data.get_f64(i) == samples[i] as f64));
    // A pass lets the pages it has read go; they read the same again. Once the mapping has been
    // written, its pages are this process's own and stay.
    mapped.data.release(0..samples.len());
    assert!((0..samples.len()).all(|i| mapped.data.get_f64(i) == samples[i] as f64));
    let mut edited = volstudio::volume::load(&even, &Default::default()).unwrap();
    let volstudio::volume::VoxelData::U16(s) = &mut edited.data else {
        panic!("{:?}", edited.data)
    };
    s.as_mut_slice()[7] = 12345;
    edited.data.release(0..samples.len());
    assert!(edited.data.is_mapped() && edited.data.get_f64(7) == 12345.0);
    assert_eq!(edited.data.get_f64(8), samples[8] as f64);
    // The same picture and spectrum from the mapping as from memory.
    let sp = |v: &Volume| {
        volstudio::spectrum::compute(v, 1, &Default::default(), &Default::default())
            .unwrap()
            .area
    };
    assert_eq!(sp(&mapped), sp(&read));
    let p = volstudio::render::params::RenderParams::default();
    let (a, b) = (mapped.reoriented_to_ras(), read.reoriented_to_ras());
    assert_eq!(
        volstudio::render::cpu::render(&a, 1, &p, 24, 24).pixels,
        volstudio::render::cpu::render(&b, 1, &p, 24, 24).pixels
    );
    // A truncated file is refused by name before anything is mapped.
    let short = dir.path().join("short.nrrd");
    let bytes = std::fs::read(&even).unwrap();
    std::fs::write(&short, &bytes[..bytes.len() - 3]).unwrap();
    let e = volstudio::volume::load(short.to_str().unwrap(), &Default::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("short.nrrd") && e.contains("sizes"), "{e}");
}
