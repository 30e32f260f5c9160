//! Fuzzes the DICOM reader through `volstudio::volume::from_bytes` (`fuzz/run.sh` runs it).
//!
//! A panic inside a codec of dicom-rs is caught by volstudio and reported as an error naming the
//! file; libFuzzer's panic hook would abort on it first, so it is told to let those unwind.
#![no_main]

use volstudio::volume::from_bytes::{fuzz_one, ByteFormat};

libfuzzer_sys::fuzz_target!(
    init: {
        let abort = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if !volstudio::volume::io::dicom::file::in_codec() {
                abort(info)
            }
        }));
    },
    |data: &[u8]| fuzz_one(ByteFormat::Dicom, data)
);
