//! A damaged store is an error, never a panic: a store file cut short, or
//! with bytes flipped at seeded places, makes `info`, `list` and `query`
//! (exact, and indexed with the index built from the store)
//! exit 0 (the damage missed what they read) or 1 with a message naming the
//! store, and never crash (exit 101 or a signal) or hang.

mod common;
use common::{data, posedb};

use std::path::Path;

/// Runs the read commands on `db`; returns a complaint if one crashed.
fn survey(db: &Path, what: &str) -> Option<String> {
    let q = data("cmu_12_01_walk.bvh");
    // The indexed query builds the index (there is no index file), which
    // reads every frame of the store.
    let runs: [Vec<&str>; 4] = [
        vec!["info", "--json"],
        vec!["list", "--json"],
        vec!["query", q.to_str().unwrap(), "--frame", "50", "--exact"],
        vec!["query", q.to_str().unwrap(), "--frame", "50"],
    ];
    for args in runs {
        let out = posedb().args(&args).arg("--db").arg(db).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        let code = out.status.code();
        let ok = match code {
            Some(0) => true,
            Some(1) => err.contains(&db.display().to_string()) && err.lines().count() == 1,
            _ => false,
        };
        if !ok || err.contains("panicked") {
            return Some(format!("{what}: `{}` exit {code:?}: {err}", args.join(" ")));
        }
    }
    None
}

#[test]
fn damaged_stores_are_errors_never_crashes() {
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("good.redb");
    for f in [
        "cmu_12_01_walk.bvh",
        "cmu_01_01_cgspeed.bvh",
        "fair_dab_zup.bvh",
    ] {
        posedb()
            .args(["ingest", data(f).to_str().unwrap(), "--db"])
            .arg(&good)
            .assert()
            .success();
    }
    let bytes = std::fs::read(&good).unwrap();
    let mut problems = Vec::new();
    let mut seed = 0x9e3779b97f4a7c15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        seed
    };
    let mut errors = 0;
    for case in 0..24 {
        let mut b = bytes.clone();
        let what = if case < 4 {
            // Cut to 1/8, 2/8, ... of its length.
            b.truncate(bytes.len() * (case + 1) / 8);
            format!("cut to {} bytes", b.len())
        } else {
            let n = 1 + (next() % 8) as usize;
            for _ in 0..n {
                let at = (next() % b.len() as u64) as usize;
                b[at] ^= 1 << (next() % 8);
            }
            format!("{n} bits flipped (case {case})")
        };
        let db = dir.path().join(format!("damaged{case}.redb"));
        std::fs::write(&db, &b).unwrap();
        // No index file: a query reads the store itself.
        if let Some(p) = survey(&db, &what) {
            problems.push(p);
        }
        let out = posedb().args(["info", "--db"]).arg(&db).output().unwrap();
        errors += usize::from(out.status.code() == Some(1));
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    // The cuts at least must be detected.
    assert!(errors >= 4, "only {errors} damaged stores were noticed");
}
