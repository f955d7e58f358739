//! The BVH reader on arbitrary bytes (see `posedb::fuzz_checks`).
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| posedb::fuzz_checks::parse_and_write(data));
