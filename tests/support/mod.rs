//! Helpers shared by the test modules: the real-data folder, one volume opener, a GPU device,
//! image comparison, the studio's test harness.

pub mod device;
pub mod images;
pub mod studio;

use std::path::PathBuf;
use volstudio::volume::{load, LoadOptions, Volume};

/// `../shared/data` beside the project. Absent on a user's fresh clone: the test is skipped
/// loudly; absent when `CI` is set: the test fails.
pub fn data_dir() -> Option<PathBuf> {
    let d = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    if d.is_dir() {
        Some(d)
    } else if std::env::var_os("CI").is_some() {
        panic!("CI is set but the real-data folder {} is missing", d.display());
    } else {
        eprintln!(
            "SKIPPED (no {}): this test needs the real volumes of shared/data",
            d.display()
        );
        None
    }
}

/// Returns from the test (skipping loudly) when the data folder is absent.
macro_rules! need_data {
    () => {
        match $crate::support::data_dir() {
            Some(d) => d,
            None => return,
        }
    };
}
pub(crate) use need_data;

/// Opens a volume (a file, a folder or `synth:NAME[:N]`) as it is stored.
pub fn open(spec: &str) -> Volume {
    load(spec, &LoadOptions::default()).unwrap_or_else(|e| panic!("{spec}: {e}"))
}

/// Opens a volume and reorients it to RAS+, as the renderers and the studio see it.
pub fn open_ras(spec: &str) -> Volume {
    open(spec).reoriented_to_ras()
}

/// Sum of all samples in data units (all timesteps).
pub fn sum(v: &Volume) -> f64 {
    (0..v.data.len()).map(|i| v.to_data_units(v.data.get_f64(i))).sum()
}

pub fn assert_close(a: f64, b: f64, tol: f64, what: &str) {
    assert!((a - b).abs() <= tol, "{what}: {a} vs {b} (tolerance {tol})");
}

/// Copies files into a fresh folder under new names.
pub fn copy_into_folder(files: &[(&std::path::Path, &str)]) -> tempfile::TempDir {
    let d = tempfile::tempdir().unwrap();
    for (src, name) in files {
        std::fs::copy(src, d.path().join(name)).unwrap();
    }
    d
}

/// A folder of two DICOM series from `shared/data`: two CT images (`a.dcm`, `b.dcm`) and one MR
/// (`c.dcm`).
pub fn two_series_folder(data: &std::path::Path) -> tempfile::TempDir {
    copy_into_folder(&[
        (&data.join("slicer_cthead_dicom/CTHead1.dcm"), "a.dcm"),
        (&data.join("slicer_cthead_dicom/CTHead2.dcm"), "b.dcm"),
        (&data.join("dcmqa_ge_epi_dicom/dicom/0001.dcm"), "c.dcm"),
    ])
}

/// Samples as little-endian bytes, as a file would hold them.
pub fn le_bytes(v: &[u16]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// A gzip stream of `b`.
pub fn gzip(b: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(b).unwrap();
    e.finish().unwrap()
}

/// Runs the volstudio binary with `args`.
pub fn volstudio(args: &[&str]) -> std::process::Output {
    std::process::Command::new(env!("CARGO_BIN_EXE_volstudio"))
        .args(args)
        .output()
        .expect("run volstudio")
}
