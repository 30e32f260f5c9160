//! Fuzzes the voreen reader through `volstudio::volume::from_bytes` (`fuzz/run.sh` runs it).
#![no_main]

use volstudio::volume::from_bytes::{fuzz_one, ByteFormat};

libfuzzer_sys::fuzz_target!(|data: &[u8]| fuzz_one(ByteFormat::VoreenDat, data));
