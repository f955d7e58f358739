//! The ASF/AMC reader on arbitrary bytes (ASF, NUL, AMC; see
//! `posedb::fuzz_checks::asf_amc`).
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| posedb::fuzz_checks::asf_amc(data));
