//! The fuzz corpus (`fuzz/corpus/`, minimised after the long runs, with
//! every input that once failed kept as `regression-*`) replayed through the
//! fuzz targets' own checks (`posedb::fuzz_checks`), so that nothing the
//! fuzzer found can come back unnoticed.

use std::path::Path;

fn replay(target: &str, check: fn(&[u8])) -> usize {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz/corpus")
        .join(target);
    let mut n = 0;
    let mut entries: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for p in entries {
        let data = std::fs::read(&p).unwrap();
        let r = std::panic::catch_unwind(|| check(&data));
        assert!(r.is_ok(), "{} fails the {target} check", p.display());
        n += 1;
    }
    n
}

#[test]
fn the_parse_corpus_passes_the_reader_checks() {
    let n = replay("parse", posedb::fuzz_checks::parse_and_write);
    assert!(n >= 30, "only {n} inputs");
}

#[test]
fn the_describe_corpus_passes_the_end_to_end_checks() {
    let n = replay("describe", posedb::fuzz_checks::parse_analyse_describe);
    assert!(n >= 30, "only {n} inputs");
}

#[test]
fn the_asf_corpus_passes_the_asf_amc_checks() {
    let n = replay("asf", posedb::fuzz_checks::asf_amc);
    assert!(n >= 1, "only {n} inputs");
}

#[test]
fn the_formats_corpus_passes_the_gltf_and_fbx_checks() {
    let n = replay("formats", posedb::fuzz_checks::gltf_fbx);
    assert!(n >= 6, "only {n} inputs");
}

#[test]
fn mutated_gltf_and_fbx_files_pass_the_gltf_and_fbx_checks() {
    // Without a nightly toolchain for cargo-fuzz: the fixtures with bytes
    // overwritten and cut, deterministic (seeded), through the same check.
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/formats");
    let mut rng = posedb::variants::Rng::new(0xF0F);
    for (which, name) in [
        (0u8, "RiggedFigure.glb"),
        (1, "maya_game_sausage_6100_binary_wiggle.fbx"),
        (1, "maya_game_sausage_7500_ascii_wiggle.fbx"),
    ] {
        let file = std::fs::read(dir.join(name)).unwrap();
        for round in 0..40 {
            let mut data = vec![which];
            data.extend_from_slice(&file);
            for _ in 0..1 + round % 8 {
                let at = 1 + (rng.next_u64() as usize) % (data.len() - 1);
                data[at] = rng.next_u64() as u8;
            }
            if round % 3 == 0 {
                let keep = 1 + (rng.next_u64() as usize) % (data.len() - 1);
                data.truncate(keep);
            }
            let r = std::panic::catch_unwind(|| posedb::fuzz_checks::gltf_fbx(&data));
            assert!(r.is_ok(), "{name}, round {round}: a mutated file panics");
        }
    }
}
