//! Resource bounds: a 1 GB BVH file ingests streamed (`ingest::
//! STREAM_BYTES`): its text is never held whole, so the peak is well under
//! the file's size (what remains grows with the frames: their descriptors
//! and the index built over them); and a file over the cap of the commands
//! that read a file whole (`bvh::MAX_FILE_BYTES`) is refused before it is
//! read. The peak resident memory comes from the command's own `--json`
//! report (`peak_rss_bytes`, Linux `VmHWM`).

mod common;
use common::{data, json_of};

use assert_cmd::Command;
use std::io::Write;

#[test]
fn a_1_gb_file_ingests_with_bounded_memory() {
    let src = std::fs::read_to_string(data("cmu_12_01_walk.bvh")).unwrap();
    let src = src.replace("\r\n", "\n");
    let (head, motion) = src.split_once("MOTION\n").unwrap();
    let lines: Vec<&str> = motion
        .lines()
        .skip(2)
        .filter(|l| !l.trim().is_empty())
        .collect();
    let block: String = lines.iter().map(|l| format!("{l}\n")).collect();
    let reps = (1usize << 30).div_ceil(block.len());
    let frames = reps * lines.len();
    let dir = tempfile::tempdir().unwrap();
    let big = dir.path().join("big.bvh");
    {
        let mut w = std::io::BufWriter::new(std::fs::File::create(&big).unwrap());
        write!(w, "{head}MOTION\nFrames: {frames}\nFrame Time: 0.0083333\n").unwrap();
        for _ in 0..reps {
            w.write_all(block.as_bytes()).unwrap();
        }
    }
    let size = std::fs::metadata(&big).unwrap().len();
    assert!(size >= 1 << 30);
    let out = Command::cargo_bin("posedb")
        .unwrap()
        .args(["ingest", big.to_str().unwrap(), "--json", "--db"])
        .arg(dir.path().join("store.redb"))
        .timeout(std::time::Duration::from_secs(600))
        .output()
        .unwrap();
    let v = json_of(&out);
    assert_eq!(v["frames"].as_u64(), Some(frames as u64));
    let peak = v["peak_rss_bytes"].as_u64().expect("peak RSS on Linux");
    eprintln!(
        "1 GB ingest: {size} bytes, {frames} frames, peak RSS {peak} bytes ({:.2}x the file), {:.1} s",
        peak as f64 / size as f64,
        v["seconds"].as_f64().unwrap()
    );
    // Measured: 0.41x (438 MB for 1.35M frames; held whole, before
    // streaming, 1.49 GB, 1.4x).
    assert!(
        (peak as f64) < 0.6 * size as f64,
        "peak RSS {peak} for a file of {size}"
    );
}

#[test]
fn a_file_over_the_cap_is_refused_before_it_is_read() {
    let dir = tempfile::tempdir().unwrap();
    let huge = dir.path().join("huge.bvh");
    // Sparse: no disk is used.
    let f = std::fs::File::create(&huge).unwrap();
    f.set_len(posedb::format::bvh::MAX_FILE_BYTES + 1).unwrap();
    drop(f);
    let out = Command::cargo_bin("posedb")
        .unwrap()
        .args(["skeleton", huge.to_str().unwrap()])
        .timeout(std::time::Duration::from_secs(30))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("huge.bvh: cannot read: the file is 2147483649 bytes; files over 2147483648 bytes (2 GiB) are refused"),
        "{err}"
    );
}
