//! The fuzzers' findings (`fuzz/run.sh`), replayed: every input that crashed a reader, hung it or
//! made it over-allocate is kept under `tests/data/fuzz/TARGET/`.

use std::path::Path;

/// Every input the fuzzers (`fuzz/run.sh`) found a crash, hang or over-allocation with, kept
/// under `tests/data/fuzz/TARGET/`: each must now read to a volume or to an error naming a file.
#[test]
fn fuzz_findings_stay_fixed() {
    use volstudio::volume::from_bytes::{fuzz_one, fuzz_preset, ByteFormat};
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz");
    let mut replayed = 0;
    for dir in std::fs::read_dir(&root).unwrap() {
        let dir = dir.unwrap().path();
        let target = dir.file_name().unwrap().to_str().unwrap().to_string();
        for f in std::fs::read_dir(&dir).unwrap() {
            let bytes = std::fs::read(f.unwrap().path()).unwrap();
            match (target.as_str(), ByteFormat::from_name(&target)) {
                ("preset", _) => fuzz_preset(&bytes),
                (_, Some(format)) => fuzz_one(format, &bytes),
                (other, None) => panic!("tests/data/fuzz/{other}: no such fuzz target"),
            }
            replayed += 1;
        }
    }
    assert!(replayed > 0, "no fuzz findings under {}", root.display());
}
