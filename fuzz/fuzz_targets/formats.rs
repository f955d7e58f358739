//! The glTF and FBX readers on arbitrary bytes (first byte: which reader;
//! see `posedb::fuzz_checks::gltf_fbx`).
#![no_main]
libfuzzer_sys::fuzz_target!(|data: &[u8]| posedb::fuzz_checks::gltf_fbx(data));
