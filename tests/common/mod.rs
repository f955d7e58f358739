//! Helpers of the integration tests (each test file includes this module
//! and uses a part of it).
#![allow(dead_code)]

use assert_cmd::Command;
use serde_json::Value;
use std::path::PathBuf;
use std::time::Duration;

/// A shipped fixture, `tests/data/NAME`.
pub fn data(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// The `posedb` binary, with a time limit so that no input hangs a test.
pub fn posedb() -> Command {
    let mut c = Command::cargo_bin("posedb").unwrap();
    c.timeout(Duration::from_secs(60));
    c
}

/// Runs `posedb ARGS` (which must succeed) and parses its JSON output.
pub fn json(args: &[&str]) -> Value {
    json_of(&posedb().args(args).output().unwrap())
}

/// The JSON a finished command printed; it must have succeeded (its
/// standard error is the failure message).
pub fn json_of(out: &std::process::Output) -> Value {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// Runs `posedb ARGS`, which must be refused with exit code 1; returns its
/// standard error.
pub fn refused(args: &[&str]) -> String {
    let out = posedb().args(args).output().unwrap();
    assert_eq!(out.status.code(), Some(1), "{args:?}");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Runs `posedb ingest -q --db DB FILES...`, which must succeed.
pub fn ingest_quietly(db: &str, files: &[&std::path::Path]) {
    let mut args = vec!["ingest", "-q", "--db", db];
    args.extend(files.iter().map(|f| f.to_str().unwrap()));
    let out = posedb().args(&args).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
