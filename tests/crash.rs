//! Crash safety and concurrency, with real processes: `posedb ingest` killed
//! with SIGKILL at seeded random moments, and queries from other processes
//! while an ingest runs.

mod common;
use common::{data, json_of};

use posedb::clip::Clip;
use posedb::db::PoseDb;
use posedb::descriptor::packing::FRAME_BYTES;
use posedb::format::bvh;
use posedb::store::CHUNK_FRAMES;
use posedb::store::Store;
use posedb::variants::{Rng, Transform, apply};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_posedb"))
}

/// A library of `copies` variants of four fixtures (~1,150 frames each).
fn library(dir: &Path, copies: usize) -> usize {
    let mut files = 0;
    for name in [
        "cmu_01_01_cgspeed.bvh",
        "cmu_12_01_walk.bvh",
        "fair_dab_zup.bvh",
        "pybvh_test3_fingers.bvh",
    ] {
        let clip = Clip::open(&data(name)).unwrap();
        let up = clip.analysis.up.vec().as_dvec3();
        for c in 0..copies {
            let b = apply(
                &clip.bvh,
                up,
                &Transform::Heading {
                    degrees: c as f64 * 13.0,
                    shift: [c as f64, 0.0],
                },
            )
            .bvh;
            let sub = dir.join(format!("c{c:03}"));
            std::fs::create_dir_all(&sub).unwrap();
            std::fs::write(sub.join(name), bvh::write::to_string(&b)).unwrap();
            files += 1;
        }
    }
    files
}

/// Runs `posedb ARGS --db DB` to completion, asserting it succeeded.
fn run_ok(db: &Path, args: &[&std::ffi::OsStr]) {
    let out = Command::new(bin())
        .args(args)
        .arg("--db")
        .arg(db)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Every stored clip is whole: its descriptor chunks exist, in number and
/// size, for exactly its frame count. Returns name -> frames.
fn check_whole(path: &Path) -> BTreeMap<String, u32> {
    if !path.exists() {
        // Killed before the new store was whole: none is there (the caller
        // checks that none was expected).
        return BTreeMap::new();
    }
    let store = Store::open_read_only(path).expect("the store opens after a kill");
    let snap = store.snapshot().unwrap();
    let mut bytes_per_clip: HashMap<u64, usize> = HashMap::new();
    snap.for_each_chunk(|c, _, b| *bytes_per_clip.entry(c.id).or_default() += b.bytes().len())
        .expect("every chunk has the size its clip implies");
    let mut chunks = 0u64;
    let mut out = BTreeMap::new();
    for c in snap.clips() {
        let frames = c.record.frame_count as usize;
        assert_eq!(
            bytes_per_clip.get(&c.id).copied().unwrap_or(0),
            frames * FRAME_BYTES,
            "{} is not whole",
            c.record.name
        );
        chunks += frames.div_ceil(CHUNK_FRAMES) as u64;
        out.insert(c.record.name.clone(), c.record.frame_count);
    }
    assert_eq!(
        snap.chunk_count().unwrap(),
        chunks,
        "no chunk of a clip that is not stored"
    );
    out
}

#[test]
fn killed_ingests_leave_whole_clips_and_resume() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    let files = library(&lib, 60);
    let db = dir.path().join("s.redb");
    let mut rng = Rng::new(2024);
    let mut stored: BTreeMap<String, u32> = BTreeMap::new();
    let mut kills = 0;
    let mut completed = 0;
    for round in 0..60 {
        if kills >= 20 {
            break;
        }
        let mut child = Command::new(bin())
            .args(["ingest", "-q"])
            .arg(&lib)
            .arg("--db")
            .arg(&db)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let wait = Duration::from_millis(rng.range(5.0, 300.0) as u64);
        std::thread::sleep(wait);
        let finished = child.try_wait().unwrap().is_some();
        if !finished {
            child.kill().unwrap(); // SIGKILL
            kills += 1;
        }
        child.wait().unwrap();
        let now = check_whole(&db);
        // Nothing stored before is lost.
        for (name, frames) in &stored {
            assert_eq!(now.get(name), Some(frames), "round {round}: {name} lost");
        }
        stored = now;
        if stored.len() == files {
            // All in: start a fresh store to kill more ingests mid-way.
            completed += 1;
            std::fs::remove_file(&db).unwrap();
            let _ = std::fs::remove_file(posedb::index::index_path(&db));
            stored.clear();
        }
    }
    assert!(kills >= 20, "only {kills} ingests were killed mid-way");
    eprintln!("{kills} kills, {completed} complete sets");
    // The next ingest completes the set, and a query works.
    run_ok(&db, &["ingest".as_ref(), "-q".as_ref(), lib.as_os_str()]);
    let all = check_whole(&db);
    assert_eq!(all.len(), files);
    let pdb = PoseDb::open_read_only(&db).unwrap();
    assert!(pdb.info().unwrap().index_current);
    let r = pdb
        .query_file(&data("cmu_12_01_walk.bvh"), 50, &Default::default())
        .unwrap();
    assert!(r.matches[0].distance < 1e-3, "{:?}", r.matches[0]);
}

#[test]
fn queries_from_other_processes_while_an_ingest_runs() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    let files = library(&lib, 25);
    let db = dir.path().join("s.redb");
    // A store with one clip, so readers have something to open.
    let seed = Command::new(bin())
        .args(["ingest", "-q"])
        .arg(data("cmu_12_01_walk.bvh"))
        .arg("--db")
        .arg(&db)
        .output()
        .unwrap();
    assert!(seed.status.success());
    let mut ingest = Command::new(bin())
        .args(["ingest", "-q"])
        .arg(&lib)
        .arg("--db")
        .arg(&db)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let mut answered = 0;
    let mut grew = Vec::new();
    while ingest.try_wait().unwrap().is_none() && start.elapsed() < Duration::from_secs(120) {
        let out = Command::new(bin())
            .args(["query"])
            .arg(data("fair_dab_zup.bvh"))
            .args(["--frame", "30", "--json", "--db"])
            .arg(&db)
            .output()
            .unwrap();
        let v = json_of(&out);
        let m = v["matches"].as_array().unwrap();
        assert!(!m.is_empty());
        // Every answer names a stored, whole clip.
        let listed = Command::new(bin())
            .args(["list", "--json", "--db"])
            .arg(&db)
            .output()
            .unwrap();
        let l = json_of(&listed);
        let clips = l["clips"].as_array().unwrap();
        for x in m {
            assert!(clips.iter().any(|c| c["clip"] == x["clip"]), "{x}");
        }
        grew.push(clips.len());
        answered += 1;
    }
    assert!(ingest.wait().unwrap().success());
    assert!(
        answered >= 2,
        "only {answered} queries ran during the ingest"
    );
    assert!(grew.windows(2).all(|w| w[0] <= w[1]), "{grew:?}");
    assert_eq!(check_whole(&db).len(), files + 1);
}

/// A store held open read-only by this process sees what other processes
/// commit: its snapshots reuse the clip records read at the same store
/// generation (`store::ClipCache`), and each commit by any process raises
/// the generation, so a clip ingested or removed elsewhere is listed,
/// queried and gone in the open handle as in a fresh one.
#[test]
fn a_store_held_open_sees_the_clips_other_processes_commit() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.redb");
    let run = |args: &[&std::ffi::OsStr]| run_ok(&db, args);
    let walk = data("cmu_12_01_walk.bvh");
    let dab = data("fair_dab_zup.bvh");
    run(&["ingest".as_ref(), "-q".as_ref(), walk.as_os_str()]);
    let held = PoseDb::open_read_only(&db).unwrap();
    let names =
        |db: &PoseDb| -> Vec<String> { db.clips().unwrap().into_iter().map(|c| c.name).collect() };
    let first = names(&held);
    assert_eq!(first.len(), 1, "{first:?}");
    let opts = posedb::SearchOptions::default();
    // The held handle's snapshots now hold the clip records of this
    // generation.
    assert!(held.query_stored(&first[0], 10, &opts).is_ok());
    assert_eq!(names(&held), first);

    run(&["ingest".as_ref(), "-q".as_ref(), dab.as_os_str()]);
    let both = names(&held);
    assert_eq!(both.len(), 2, "{both:?}");
    assert_eq!(both, names(&PoseDb::open_read_only(&db).unwrap()));
    let added = both.iter().find(|n| !first.contains(n)).unwrap().clone();
    let r = held.query_stored(&added, 30, &opts).unwrap();
    assert_eq!(r.matches[0].clip, added, "{:?}", r.matches[0]);
    assert!(r.matches[0].distance < 1e-3, "{:?}", r.matches[0]);

    run(&["remove".as_ref(), added.as_ref()]);
    assert_eq!(names(&held), first);
    match held.query_stored(&added, 30, &opts) {
        Err(posedb::db::Error::UnknownClip { name }) => assert_eq!(name, added),
        other => panic!(
            "a removed clip queried: {:?}",
            other.map(|r| r.matches.len())
        ),
    }
    let r = held.query_stored(&first[0], 10, &opts).unwrap();
    assert!(
        r.matches.iter().all(|m| m.clip == first[0]),
        "{:?}",
        r.matches
    );
}
