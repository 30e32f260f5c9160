//! DICOM through dicom-rs: every transfer syntax reads the uncompressed values (fixtures made by
//! dcmtk and gdcm from the Slicer CT head, `tests/data/dicom_fixtures.sh`), the stored-value
//! rules (HighBit, MONOCHROME1, padding, float and 1-bit pixels), and the series rules.

use crate::support::{copy_into_folder as folder, need_data, open};
use std::path::{Path, PathBuf};
use volstudio::volume::{dicom_series, load, LoadOptions, Volume, VoxelData};

/// The fixtures of `tests/data/dicom_fixtures.sh`, made once per test run into a temporary
/// folder. `None` (skipping loudly) where dcmtk or gdcm is missing; a failure under `CI`, whose
/// `.ci/run` installs them.
fn fixtures(data: &Path) -> Option<&'static Path> {
    static DIR: std::sync::OnceLock<Option<tempfile::TempDir>> = std::sync::OnceLock::new();
    let dir = DIR.get_or_init(|| {
        let tools = [
            "dcmconv", "dcmcjpeg", "dcmcjpls", "dcmcrle", "gdcmconv", "gdcmimg", "convert",
        ];
        if let Some(t) = tools.iter().find(|t| which(t).is_none()) {
            if std::env::var_os("CI").is_some() {
                panic!("CI is set but {t} is missing (apt-get install dcmtk libgdcm-tools imagemagick)");
            }
            eprintln!("SKIPPED (no {t}): the DICOM fixtures need dcmtk, gdcm and ImageMagick");
            return None;
        }
        let d = tempfile::tempdir().unwrap();
        let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/dicom_fixtures.sh");
        let out = std::process::Command::new("bash")
            .arg(script)
            .arg(data.join("slicer_cthead_dicom/CTHead40.dcm"))
            .arg(d.path())
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        Some(d)
    });
    dir.as_ref().map(|d| d.path())
}

fn which(tool: &str) -> Option<PathBuf> {
    std::env::var_os("PATH")?
        .to_str()?
        .split(':')
        .map(|d| Path::new(d).join(tool))
        .find(|p| p.is_file())
}

fn fixture(dir: &Path, name: &str) -> Volume {
    open(dir.join(name).join("image.dcm").to_str().unwrap())
}

/// Opens one file copied alone into a fresh folder (in its own folder it opens its series).
fn alone(src: &Path) -> Volume {
    let name = src.file_name().unwrap().to_str().unwrap();
    let f = folder(&[(src, name)]);
    open(f.path().join(name).to_str().unwrap())
}

/// Sample-for-sample equality, with a short message (the arrays are long).
fn assert_same(a: &Volume, b: &Volume, what: &str) {
    assert_eq!(a.data.len(), b.data.len(), "{what}: sample counts");
    let first = (0..a.data.len()).find(|&i| a.data.get_f64(i) != b.data.get_f64(i));
    assert!(
        first.is_none(),
        "{what}: sample {} is {} vs {}",
        first.unwrap(),
        a.data.get_f64(first.unwrap()),
        b.data.get_f64(first.unwrap())
    );
    assert_eq!(a.data.voxel_type(), b.data.voxel_type(), "{what}: voxel type");
}

fn values(v: &Volume) -> Vec<f64> {
    (0..v.data.len()).map(|i| v.to_data_units(v.data.get_f64(i))).collect()
}

#[test]
fn every_lossless_transfer_syntax_reads_the_uncompressed_values() {
    let d = need_data!();
    let Some(fx) = fixtures(&d) else { return };
    let source = alone(&d.join("slicer_cthead_dicom/CTHead40.dcm"));
    assert_eq!(
        (source.dims, source.stats.min, source.stats.max),
        ([64, 64, 1], 0.0, 3926.0)
    );
    for name in [
        "implicit",
        "big-endian",
        "deflated",
        "jpeg-lossless-sv1",
        "jpeg-lossless",
        "jpeg-ls",
        "rle",
        "jpeg2000",
    ] {
        let v = fixture(fx, name);
        assert_eq!(v.dims, source.dims, "{name}");
        assert_same(&v, &source, name);
        assert_eq!((v.value_scale, v.value_offset), (1.0, 0.0), "{name}");
    }
    let eight = fixture(fx, "8bit");
    assert_eq!(eight.data.voxel_type(), volstudio::volume::VoxelType::U8);
    for name in ["8bit-jpeg-lossless", "8bit-rle", "8bit-jpeg2000"] {
        assert_same(&fixture(fx, name), &eight, name);
    }
}

#[test]
fn lossy_transfer_syntaxes_stay_within_their_codecs_error() {
    let d = need_data!();
    let Some(fx) = fixtures(&d) else { return };
    let eight = values(&fixture(fx, "8bit"));
    let psnr = |name: &str| {
        let v = values(&fixture(fx, name));
        let mse = v.iter().zip(&eight).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / v.len() as f64;
        let max = v.iter().zip(&eight).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        (10.0 * (255.0f64.powi(2) / mse.max(1e-12)).log10(), max)
    };
    // JPEG-LS near-lossless states its bound: every sample within NEAR (2) of the original.
    let (_, max) = psnr("8bit-jpeg-ls-near");
    assert!(max <= 2.0, "JPEG-LS NEAR=2: a sample is {max} off");
    // JPEG (quality 90, dcmcjpeg's default) and JPEG 2000 (gdcm -q 40) state no per-sample
    // bound; 30 dB PSNR is far below what either reaches on this image and far above what a
    // mis-decoded one (wrong sign, shifted bits, swapped bytes) would.
    for name in ["8bit-jpeg-baseline", "8bit-jpeg-extended", "8bit-jpeg2000-lossy"] {
        let (db, max) = psnr(name);
        assert!(db > 30.0, "{name}: PSNR {db:.1} dB (max error {max})");
    }
}

#[test]
fn stored_values_follow_high_bit_monochrome1_and_padding() {
    let d = need_data!();
    let Some(fx) = fixtures(&d) else { return };
    let eight = values(&fixture(fx, "8bit"));
    // BitsStored 4, HighBit 7: the stored value is the top nibble.
    let hb = values(&fixture(fx, "8bit-highbit"));
    for (k, (&a, &b)) in hb.iter().zip(&eight).enumerate() {
        assert_eq!(a, ((b as u32) >> 4) as f64, "sample {k}");
    }
    // MONOCHROME1: inverted within the 8 stored bits, so that larger is brighter.
    let m1 = fixture(fx, "8bit-monochrome1");
    assert!(m1.notes.iter().any(|n| n.contains("MONOCHROME1")), "{:?}", m1.notes);
    for (&a, &b) in values(&m1).iter().zip(&eight) {
        assert_eq!(a, 255.0 - b);
    }
    // PixelPaddingValue 0: padding takes the smallest real value.
    let pad = fixture(fx, "8bit-padding");
    let zeros = eight.iter().filter(|&&x| x == 0.0).count();
    let floor = eight
        .iter()
        .copied()
        .filter(|&x| x != 0.0)
        .fold(f64::INFINITY, f64::min);
    assert!(zeros > 0);
    assert!(
        pad.notes.iter().any(|n| n.contains(&format!("{zeros} padding voxels"))),
        "{:?}",
        pad.notes
    );
    for (&a, &b) in values(&pad).iter().zip(&eight) {
        assert_eq!(a, if b == 0.0 { floor } else { b });
    }
}

#[test]
fn a_slice_stored_twice_is_one_image_whatever_its_byte_order() {
    let d = need_data!();
    let src = d.join("slicer_cthead_dicom/CTHead40.dcm");
    let single = alone(&src);
    let copy = folder(&[(&src, "CTHead40.dcm"), (&src, "copy.dcm")]);
    let v = open(copy.path().to_str().unwrap());
    assert_eq!((v.dims, v.timesteps), ([64, 64, 1], 1), "{:?}", v.notes);
    assert_same(&v, &single, "the folder of a file and its copy");
    assert!(
        v.notes
            .iter()
            .any(|n| n.contains("duplicate") && n.contains("copy.dcm")),
        "{:?}",
        v.notes
    );
    let Some(fx) = fixtures(&d) else { return };
    let be = fx.join("big-endian/image.dcm");
    let mixed = folder(&[(&src, "a.dcm"), (&be, "b.dcm")]);
    for spec in [
        mixed.path().to_path_buf(),
        mixed.path().join("a.dcm"),
        mixed.path().join("b.dcm"),
    ] {
        let v = open(spec.to_str().unwrap());
        assert_eq!((v.dims, v.timesteps), ([64, 64, 1], 1), "{}", spec.display());
        assert_eq!((v.stats.min, v.stats.max), (0.0, 3926.0), "{}", spec.display());
        assert_same(&v, &single, &spec.display().to_string());
    }
}

#[test]
fn a_folder_of_two_series_opens_the_largest_lists_both_and_chooses_by_uid() {
    let d = need_data!();
    let ct = d.join("slicer_cthead_dicom");
    let ge = d.join("dcmqa_ge_epi_dicom/dicom");
    let f = folder(&[
        (&ct.join("CTHead10.dcm"), "ct10.dcm"),
        (&ct.join("CTHead11.dcm"), "ct11.dcm"),
        (&ct.join("CTHead12.dcm"), "ct12.dcm"),
        (&ge.join("0001.dcm"), "ge1.dcm"),
        (&ge.join("0002.dcm"), "ge2.dcm"),
    ]);
    let spec = f.path().to_str().unwrap();
    let series = dicom_series(spec).unwrap();
    assert_eq!(series.len(), 2, "{series:?}");
    assert_eq!((series[0].files, series[1].files), (3, 2));
    let v = open(spec);
    assert_eq!(v.dims, [64, 64, 3]);
    assert_eq!(v.value_unit.as_deref(), Some("HU"), "the CT series, the larger");
    assert!(
        v.notes
            .iter()
            .any(|n| n.contains("2 series") && n.contains(&series[1].uid)),
        "{:?}",
        v.notes
    );
    let opt = LoadOptions {
        series: Some(series[1].uid.clone()),
        ..Default::default()
    };
    let g = load(spec, &opt).unwrap();
    assert_eq!(
        (g.dims, g.value_unit.as_deref()),
        ([64, 64, 2], None),
        "the chosen GE series"
    );
    // A named file opens its own series, not the folder's largest.
    let named = open(f.path().join("ge2.dcm").to_str().unwrap());
    assert_same(&named, &g, "ge2.dcm named");
    let bad = LoadOptions {
        series: Some("1.2.3.nope".into()),
        ..Default::default()
    };
    let e = load(spec, &bad).unwrap_err().to_string();
    assert!(e.contains("1.2.3.nope") && e.contains(&series[0].uid), "{e}");
}

#[test]
fn each_file_decodes_alone_as_it_does_in_its_series() {
    let d = need_data!();
    let dir = d.join("slicer_cthead_dicom");
    let series = open(dir.to_str().unwrap());
    // Slice k of the series (sorted by position) is one file; read alone it holds the same values.
    let per = 64 * 64;
    let VoxelData::I16(all) = &series.data else {
        panic!("i16 series")
    };
    for name in ["CTHead1.dcm", "CTHead47.dcm", "CTHead93.dcm"] {
        let one = alone(&dir.join(name));
        let VoxelData::I16(mine) = &one.data else {
            panic!("i16 file")
        };
        let at = (0..series.dims[2]).find(|&z| &all[z * per..(z + 1) * per] == mine.as_slice());
        assert!(at.is_some(), "{name} alone is no slice of its series");
    }
}
