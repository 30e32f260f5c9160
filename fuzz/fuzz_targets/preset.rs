//! Fuzzes the preset parser through `volstudio::volume::from_bytes::fuzz_preset`.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| volstudio::volume::from_bytes::fuzz_preset(data));
