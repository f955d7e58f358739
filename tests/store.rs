//! The database: ingest, incremental re-ingest, replacement, removal, and
//! the indexed search against its oracle, the exhaustive exact scan.

mod common;
use common::{data, posedb, refused};
use posedb::advanced::Internals;

use posedb::align::Weights;
use posedb::clip::Clip;
use posedb::db::{PoseDb, pose_of_file};
use posedb::format::bvh;
use posedb::query::{QueryPose, SearchOptions};
use posedb::store::{Store, StoreError};
use posedb::variants::{Transform, apply};
use std::path::Path;

const HUMANOIDS: [&str; 7] = [
    "cmu_01_01_cgspeed.bvh",
    "cmu_01_01_3dsmax.bvh",
    "cmu_12_01_walk.bvh",
    "fair_dab_zup.bvh",
    "asf_dance.bvh",
    "pybvh_test1_zup.bvh",
    "pybvh_test3_fingers.bvh",
];

/// A folder of variants of the fixtures (another heading, size and some
/// noise), so the store holds several copies of every pose.
fn grown_folder(dir: &Path, copies: usize) {
    for (i, name) in HUMANOIDS.iter().enumerate() {
        let clip = Clip::open(&data(name)).unwrap();
        let up = clip.analysis.up.vec().as_dvec3();
        for c in 0..copies {
            let seed = (i * 100 + c) as u64;
            let mut b = apply(
                &clip.bvh,
                up,
                &Transform::Heading {
                    degrees: 37.0 * c as f64,
                    shift: [c as f64 * 10.0, -(c as f64)],
                },
            )
            .bvh;
            b = apply(&b, up, &Transform::Scale(0.5 + 0.3 * c as f64)).bvh;
            b = apply(&b, up, &Transform::Noise { degrees: 1.5, seed }).bvh;
            let sub = dir.join(format!("copy{c}"));
            std::fs::create_dir_all(&sub).unwrap();
            std::fs::write(sub.join(name), bvh::write::to_string(&b)).unwrap();
        }
    }
}

/// A store at `dir/s.redb` of [`grown_folder`]'s `copies` (in
/// `dir/lib`), ingested: the folder and the open store.
fn grown_store(dir: &Path, copies: usize) -> (std::path::PathBuf, PoseDb) {
    let lib = dir.join("lib");
    grown_folder(&lib, copies);
    let mut db = PoseDb::open(dir.join("s.redb")).unwrap();
    db.ingest(std::slice::from_ref(&lib)).unwrap();
    (lib, db)
}

/// Same matches, same distances.
fn same(a: &posedb::query::SearchResult, b: &posedb::query::SearchResult) -> Result<(), String> {
    let key = |r: &posedb::query::SearchResult| -> Vec<(String, u32)> {
        r.matches
            .iter()
            .map(|m| (m.clip.clone(), m.frame))
            .collect()
    };
    if key(a) != key(b) {
        return Err(format!("{:?}\nvs\n{:?}", key(a), key(b)));
    }
    for (x, y) in a.matches.iter().zip(&b.matches) {
        if (x.distance - y.distance).abs() > 1e-6 {
            return Err(format!("{} vs {}", x.distance, y.distance));
        }
    }
    Ok(())
}

/// How many of the exact scan's matches (`slow`) the indexed search
/// (`fast`) also lists, asserting that no match of `fast` is nearer than
/// the scan's at its rank (every reported distance is exact, so the index
/// can miss a match but never invent one).
fn hits_never_beating_the_scan(
    fast: &posedb::query::SearchResult,
    slow: &posedb::query::SearchResult,
    what: &str,
) -> usize {
    for (x, y) in fast.matches.iter().zip(&slow.matches) {
        assert!(
            x.distance >= y.distance - 1e-6,
            "{what}: {x:?} beats the scan's {y:?}"
        );
    }
    let key = |m: &posedb::query::Match| (m.clip_id, m.frame);
    fast.matches
        .iter()
        .filter(|m| slow.matches.iter().any(|t| key(t) == key(m)))
        .count()
}

/// Asserts the moment rule of `r`'s matches (a search with the collapse
/// on), from exact distances read from the store: every frame of a
/// match's clip within a moment of it that is nearer than the match lies
/// within a moment of a listed match at least as near (the greedy collapse
/// dropped it for that one). Returns how many frames it compared.
fn moments_are_their_best(
    db: &PoseDb,
    pose: &QueryPose,
    weights: &Weights,
    r: &posedb::query::SearchResult,
    what: &str,
) -> usize {
    let snap = db.snapshot().unwrap();
    let w = posedb::align::direction_weights(weights);
    let mut compared = 0;
    for m in &r.matches {
        let (clip, _) = snap.locate(m.gid).unwrap();
        let radius = posedb::query::moment_frames(clip.record.frame_time) as u64;
        let gids = clip.gids();
        let near: Vec<u64> = (m.gid.saturating_sub(radius).max(gids.start)
            ..(m.gid + radius + 1).min(gids.end))
            .collect();
        for (g, d) in snap.frames(&near).unwrap() {
            let dist = posedb::align::distance(pose.directions(), &d, &w);
            compared += 1;
            if g == m.gid || dist >= m.distance {
                continue;
            }
            let covered = r.matches.iter().any(|c| {
                c.gid != m.gid
                    && c.clip_id == m.clip_id
                    && c.distance <= dist
                    && c.gid.abs_diff(g) <= radius
            });
            assert!(
                covered,
                "{what}: frame {g} ({dist}) is nearer than the listed {} ({}) within its moment",
                m.gid, m.distance
            );
        }
    }
    compared
}

/// Fixtures whose skeletons [`store_without_two`] leaves out of its store.
const LEFT_OUT: [&str; 2] = ["asf_dance.bvh", "pybvh_test1_zup.bvh"];

/// A store in `dir` of four grown copies of the fixtures, less the two
/// [`LEFT_OUT`]: queries of those are of skeletons not in the store.
fn store_without_two(dir: &Path) -> PoseDb {
    let lib = dir.join("lib");
    grown_folder(&lib, 4);
    for c in 0..4 {
        for name in LEFT_OUT {
            std::fs::remove_file(lib.join(format!("copy{c}")).join(name)).unwrap();
        }
    }
    let mut db = PoseDb::open(dir.join("s.redb")).unwrap();
    let report = db.ingest(&[lib]).unwrap();
    assert_eq!(report.added, 20);
    assert!(report.skipped.is_empty(), "{:?}", report.skipped);
    db
}

#[test]
fn a_far_querys_rounds_start_at_the_candidate_budget() {
    // Queries of skeletons not in the store take their candidates from the
    // cells, in rounds that start at the budget: a smaller budget scores
    // fewer frames, and both give the exact scan's answers (none better
    // than the scan's at its rank, recall at least 0.99).
    let dir = tempfile::tempdir().unwrap();
    let db = store_without_two(dir.path());
    let (mut few, mut many, mut hits, mut total) = (0usize, 0usize, 0usize, 0usize);
    for name in LEFT_OUT {
        let clip = Clip::open(&data(name)).unwrap();
        for f in (0..clip.frame_count()).step_by(23) {
            let pose = QueryPose::of_frame(&clip, f);
            let exact = SearchOptions {
                exact: true,
                ..SearchOptions::default()
            };
            let slow = db.query(&pose, &exact).unwrap();
            for (budget, scored) in [(100, &mut few), (400, &mut many)] {
                let opts = SearchOptions {
                    candidates: budget,
                    ..SearchOptions::default()
                };
                let fast = db.query(&pose, &opts).unwrap();
                assert!(fast.indexed);
                *scored += fast.candidates;
                hits += hits_never_beating_the_scan(&fast, &slow, &format!("{name} {f}"));
                total += slow.matches.len();
            }
        }
    }
    eprintln!("frames scored: {few} from 100, {many} from 400; recall {hits} of {total}");
    assert!(total >= 200, "{total}");
    assert!(few * 10 < many * 9, "{few} against {many}");
    assert!(hits as f64 >= 0.99 * total as f64, "{hits} of {total}");
}

#[test]
fn indexed_search_agrees_with_the_exact_scan() {
    // The oracle: the exhaustive exact scan. The indexed search reranks a
    // candidate subset by the same exact distance, so it can miss a match
    // but never invent one: every distance it reports is an exact distance,
    // and at each rank it is at least the scan's.
    let dir = tempfile::tempdir().unwrap();
    let db = store_without_two(dir.path());
    let (mut hits, mut total, mut checked) = (0usize, 0usize, 0usize);
    let (mut candidates, mut frames_total, mut in_moments) = (0usize, 0usize, 0usize);
    for name in HUMANOIDS {
        let clip = Clip::open(&data(name)).unwrap();
        for f in (0..clip.frame_count()).step_by(23) {
            let pose = QueryPose::of_frame(&clip, f);
            for (k, collapse, weights) in [
                (10, true, Weights::default()),
                (5, false, Weights::default()),
                (10, true, Weights([2.0, 2.0, 1.0, 1.0, 0.5, 0.5])),
            ] {
                let opts = SearchOptions {
                    k,
                    weights,
                    collapse,
                    ..SearchOptions::default()
                };
                let fast = db.query(&pose, &opts).unwrap();
                let slow = db
                    .query(
                        &pose,
                        &SearchOptions {
                            exact: true,
                            ..opts.clone()
                        },
                    )
                    .unwrap();
                assert!(fast.indexed && !slow.indexed);
                assert_eq!(fast.matches.len(), k);
                if collapse {
                    for r in [&fast, &slow] {
                        let what = format!("{name} {f}");
                        in_moments += moments_are_their_best(&db, &pose, &opts.weights, r, &what);
                    }
                }
                hits += hits_never_beating_the_scan(&fast, &slow, &format!("{name} {f}"));
                total += slow.matches.len();
                checked += 1;
                candidates += fast.candidates;
                frames_total += slow.candidates;
            }
        }
    }
    let recall = hits as f64 / total as f64;
    eprintln!(
        "{checked} queries: recall {recall:.4}, {candidates} candidates of {frames_total} frames"
    );
    assert!(checked > 150, "{checked}");
    // Every listed match's moment was read back: a few frames each.
    assert!(
        in_moments > checked * 10 * 4,
        "{in_moments} frames of moments"
    );
    // The target, with the default budget, on queries of which two
    // skeletons in seven are not in the store (measured 1.000 here; the
    // 1M-frame evaluation reports it at scale, BENCHMARKS.md).
    assert!(recall >= 0.99, "recall@k {recall}");
    // The index prunes (on a store this small, not by much: it takes up to
    // 64 times the budget while the answer still changes).
    assert!(
        candidates * 10 < frames_total * 9,
        "{candidates} of {frames_total}"
    );
}

/// The index build reads the store in runs of clips at once: the runs
/// cover the clips in order, and the keys, gids and codes, and the
/// projection's sample, are those of one plain read of the store in order,
/// for any number of runs (one, a few, more than the clips).
#[test]
fn the_index_builds_runs_read_what_one_plain_read_does() {
    use posedb::index::cells::{CODE_BYTES, encode_code};
    let dir = tempfile::tempdir().unwrap();
    let (_, db) = grown_store(dir.path(), 3);
    let path = db.path().to_path_buf();
    drop(db);
    let store = Store::open_read_only(&path).unwrap();
    let snap = store.snapshot().unwrap();
    let clips = snap.clips().len();
    assert!(clips >= 20, "{clips}");
    let n = snap.frame_count() as usize;
    // Every frame in store order, read plainly: clip by clip, each clip's
    // chunks as one range.
    let ids: Vec<u64> = snap.clips().iter().map(|c| c.id).collect();
    let mut frames = Vec::new();
    snap.for_each_chunk_of(&ids, |clip, first, chunk| {
        for f in 0..chunk.len() {
            let gid = clip.record.first_gid + first as u64 + f as u64;
            frames.push((gid as u32, chunk.get(f)));
        }
    })
    .unwrap();
    assert_eq!(frames.len(), n);
    for samples in [n, 97] {
        let step = n.div_ceil(samples);
        let sample: Vec<_> = frames.iter().step_by(step).map(|f| f.1).collect();
        let want = posedb::index::Projection::fit_poses(&sample);
        for parts in [1, 2, 5, clips, 3 * clips] {
            let got = posedb::index::fit_projection_in(&snap, parts, samples).unwrap();
            assert_eq!(got, want, "samples {samples}, parts {parts}");
        }
    }
    let proj = posedb::index::fit_projection(&snap).unwrap();
    for parts in [1, 2, 5, clips, 3 * clips] {
        let runs = snap.clip_runs(parts);
        assert!(!runs.is_empty() && runs.len() <= parts, "{parts}: {runs:?}");
        assert_eq!(runs[0].start, 0);
        assert_eq!(runs.last().unwrap().end, clips);
        assert!(runs.windows(2).all(|w| w[0].end == w[1].start));
        assert!(runs.iter().all(|r| !r.is_empty()));
        let got = posedb::index::collect_keys_in(&snap, &proj, parts).unwrap();
        assert_eq!(got.gids.len(), n);
        for (i, (gid, d)) in frames.iter().enumerate() {
            assert_eq!(got.gids[i], *gid, "parts {parts}, frame {i}");
            assert_eq!(got.keys[i], proj.key_of(d), "parts {parts}, frame {i}");
            assert_eq!(
                got.codes[i * CODE_BYTES..][..CODE_BYTES],
                encode_code(d),
                "parts {parts}, frame {i}"
            );
        }
    }
}

/// An ingest that changed the store compacts it, beside the index's build:
/// nothing is left to compact after it, the index is current, and a
/// re-ingest of the same folder (nothing changed) leaves the file as it is.
#[test]
fn an_ingest_leaves_its_store_compacted_and_indexed() {
    let dir = tempfile::tempdir().unwrap();
    let (lib, mut db) = grown_store(dir.path(), 2);
    let len = std::fs::metadata(db.path()).unwrap().len();
    assert!(!db.compact().unwrap(), "the ingest left pages to compact");
    let snap = db.snapshot().unwrap();
    let index = posedb::index::load(&db.index_path()).unwrap().unwrap();
    assert_eq!(index.generation(), snap.generation());
    drop(snap);
    let again = db.ingest(&[lib]).unwrap();
    assert_eq!(again.unchanged, HUMANOIDS.len() * 2);
    assert_eq!(std::fs::metadata(db.path()).unwrap().len(), len);
}

#[test]
fn clip_names_never_collide() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    for d in [&a, &b] {
        std::fs::create_dir_all(d).unwrap();
        std::fs::copy(data("cmu_12_01_walk.bvh"), d.join("walk.bvh")).unwrap();
    }
    let mut db = PoseDb::open(dir.path().join("s.redb")).unwrap();
    // Two files of one ingest with the same name: the second is skipped.
    let r = db.ingest(&[a.clone(), b.clone()]).unwrap();
    assert_eq!((r.added, r.skipped.len()), (1, 1));
    assert!(
        r.skipped[0].reason.contains("same clip name `walk.bvh`"),
        "{:?}",
        r.skipped
    );
    // A later ingest of another file with a stored name does not replace it.
    let r = db.ingest(&[b]).unwrap();
    assert_eq!((r.added, r.replaced, r.skipped.len()), (0, 0, 1));
    assert!(
        r.skipped[0].reason.contains("already stored"),
        "{:?}",
        r.skipped
    );
    let c = &db.clips().unwrap()[0];
    assert!(c.source.ends_with("a/walk.bvh"), "{}", c.source);
}

#[test]
fn collapsed_matches_are_distinct_moments() {
    let dir = tempfile::tempdir().unwrap();
    let mut db = PoseDb::open(dir.path().join("s.redb")).unwrap();
    db.ingest(&[data("cmu_12_01_walk.bvh")]).unwrap();
    let opts = SearchOptions::default();
    let r = db
        .query_file(&data("cmu_12_01_walk.bvh"), 100, &opts)
        .unwrap();
    assert_eq!(r.matches[0].frame, 100);
    assert!(r.matches[0].distance < 1e-6);
    for (i, a) in r.matches.iter().enumerate() {
        for b in &r.matches[i + 1..] {
            assert!(
                (a.time - b.time).abs() > 0.25,
                "{} and {}",
                a.frame,
                b.frame
            );
        }
    }
    let all = db
        .query_file(
            &data("cmu_12_01_walk.bvh"),
            100,
            &SearchOptions {
                collapse: false,
                ..opts
            },
        )
        .unwrap();
    // Without the collapse the neighbours of frame 100 come next.
    assert!(
        all.matches[1].frame.abs_diff(100) <= 2,
        "{:?}",
        all.matches[1]
    );
}

#[test]
fn ingest_stores_files_in_the_walk_order_and_the_same_folder_gives_the_same_index() {
    // Files are prepared in parallel and used to be committed in the order
    // they finished, so two ingests of one folder gave other gids and
    // another index. They are committed in the walk's order now.
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    grown_folder(&lib, 3);
    let (walked, _) = posedb::ingest::walk(std::slice::from_ref(&lib));
    assert!(walked.len() >= 20, "{} files", walked.len());
    let mut indexes = Vec::new();
    for run in 0..2 {
        let path = dir.path().join(format!("s{run}.redb"));
        let mut db = PoseDb::open(&path).unwrap();
        let r = db.ingest(std::slice::from_ref(&lib)).unwrap();
        assert_eq!(r.added, walked.len(), "{:?}", r.skipped);
        let snap = db.snapshot().unwrap();
        let mut by_gid: Vec<(u64, String)> = snap
            .clips()
            .iter()
            .map(|c| (c.record.first_gid, c.record.name.clone()))
            .collect();
        by_gid.sort();
        let names: Vec<&str> = by_gid.iter().map(|(_, n)| n.as_str()).collect();
        let want: Vec<&str> = walked.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, want, "run {run}");
        drop(snap);
        drop(db);
        indexes.push(std::fs::read(dir.path().join(format!("s{run}.redb.kdtree"))).unwrap());
    }
    assert!(
        indexes[0] == indexes[1],
        "the two ingests built different indexes"
    );
}

#[test]
fn reingest_is_a_no_op_and_changes_replace() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    std::fs::create_dir_all(lib.join("sub")).unwrap();
    for name in ["cmu_12_01_walk.bvh", "fair_dab_zup.bvh"] {
        std::fs::copy(data(name), lib.join("sub").join(name)).unwrap();
    }
    std::fs::copy(data("rotation_first_root.bvh"), lib.join("bad.BVH")).unwrap();
    std::fs::write(lib.join("notes.txt"), "not a bvh").unwrap();
    let path = dir.path().join("s.redb");
    let mut db = PoseDb::open(&path).unwrap();
    let r1 = db.ingest(std::slice::from_ref(&lib)).unwrap();
    assert_eq!((r1.files, r1.added, r1.skipped.len()), (3, 2, 1));
    assert!(r1.skipped[0].reason.contains("bad.BVH") && r1.skipped[0].reason.contains("humanoid"));
    let names: Vec<String> = db.clips().unwrap().into_iter().map(|c| c.name).collect();
    assert_eq!(names, ["sub/cmu_12_01_walk.bvh", "sub/fair_dab_zup.bvh"]);
    let g1 = db.snapshot().unwrap().generation();
    let r2 = db.ingest(std::slice::from_ref(&lib)).unwrap();
    assert_eq!((r2.added, r2.replaced, r2.unchanged), (0, 0, 2));
    assert_eq!(db.snapshot().unwrap().generation(), g1, "nothing written");
    // A changed file replaces its clip.
    let walk = Clip::open(&data("cmu_12_01_walk.bvh")).unwrap();
    let half = apply(
        &walk.bvh,
        walk.analysis.up.vec().as_dvec3(),
        &Transform::FrameRate(2),
    );
    std::fs::write(
        lib.join("sub/cmu_12_01_walk.bvh"),
        bvh::write::to_string(&half.bvh),
    )
    .unwrap();
    let r3 = db.ingest(std::slice::from_ref(&lib)).unwrap();
    assert_eq!((r3.added, r3.replaced, r3.unchanged), (0, 1, 1));
    let clips = db.clips().unwrap();
    assert_eq!(clips.len(), 2);
    assert_eq!(clips[0].frames, 120);
    // Removal takes the clip out of the answers.
    assert!(db.remove("sub/cmu_12_01_walk.bvh").unwrap());
    assert!(!db.remove("sub/cmu_12_01_walk.bvh").unwrap());
    let r = db
        .query_file(&data("cmu_12_01_walk.bvh"), 10, &SearchOptions::default())
        .unwrap();
    assert!(r.matches.iter().all(|m| m.clip == "sub/fair_dab_zup.bvh"));
    let info = db.info().unwrap();
    assert_eq!((info.clips, info.frames, info.skeletons), (1, 200, 1));
    assert!(info.index_current);
}

/// A snapshot takes the clip records of the last one at the same
/// generation: after each write (an ingest, a replacement, a removal) the
/// next snapshot's clips are those a handle opened afresh reads, and a
/// snapshot taken before keeps its own.
#[test]
fn snapshots_see_every_change_to_the_clips() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    std::fs::create_dir_all(&lib).unwrap();
    std::fs::copy(data("cmu_12_01_walk.bvh"), lib.join("walk.bvh")).unwrap();
    let path = dir.path().join("s.redb");
    let mut db = PoseDb::open(&path).unwrap();
    let records = |snap: &posedb::store::Snapshot| -> Vec<(u64, String, u32, u64)> {
        snap.clips()
            .iter()
            .map(|c| {
                let r = &c.record;
                (c.id, r.name.clone(), r.frame_count, r.first_gid)
            })
            .collect()
    };
    // What a fresh handle reads, the writer dropped for it.
    let fresh = |db: PoseDb| {
        drop(db);
        let ro = Store::open_read_only(&path).unwrap();
        let r = records(&ro.snapshot().unwrap());
        drop(ro);
        (PoseDb::open(&path).unwrap(), r)
    };
    db.ingest(std::slice::from_ref(&lib)).unwrap();
    let first = db.snapshot().unwrap();
    let before = records(&first);
    assert_eq!(before.len(), 1);
    assert_eq!(
        records(&db.snapshot().unwrap()),
        before,
        "the same generation"
    );
    std::fs::copy(data("fair_dab_zup.bvh"), lib.join("dab.bvh")).unwrap();
    db.ingest(std::slice::from_ref(&lib)).unwrap();
    let added = records(&db.snapshot().unwrap());
    assert_eq!(added.len(), 2);
    assert_eq!(records(&first), before, "an older snapshot keeps its clips");
    drop(first);
    let (mut db, want) = fresh(db);
    assert_eq!(added, want);
    // A replacement: the same name, other frames.
    let walk = Clip::open(&data("cmu_12_01_walk.bvh")).unwrap();
    let half = apply(
        &walk.bvh,
        walk.analysis.up.vec().as_dvec3(),
        &Transform::FrameRate(2),
    );
    std::fs::write(lib.join("walk.bvh"), bvh::write::to_string(&half.bvh)).unwrap();
    db.ingest(std::slice::from_ref(&lib)).unwrap();
    let replaced = records(&db.snapshot().unwrap());
    assert_ne!(replaced, added);
    let (mut db, want) = fresh(db);
    assert_eq!(replaced, want);
    assert!(db.remove("walk.bvh").unwrap());
    let removed = records(&db.snapshot().unwrap());
    assert_eq!(removed.len(), 1);
    let (_db, want) = fresh(db);
    assert_eq!(removed, want);
}

#[test]
fn a_stale_index_still_gives_exact_answers() {
    // Clips stored after the index was built are scanned; removed clips'
    // frames in the index are skipped.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.redb");
    let mut db = PoseDb::open(&path).unwrap();
    db.ingest(&[data("cmu_12_01_walk.bvh"), data("fair_dab_zup.bvh")])
        .unwrap();
    drop(db);
    // Add and remove through the store alone: the index file is left stale.
    let store = Store::open(&path).unwrap();
    let clip = Clip::open(&data("cmu_01_01_3dsmax.bvh")).unwrap();
    store
        .put_clip(posedb::ingest::prepare(
            &clip,
            &Default::default(),
            "late.bvh",
            [1; 32],
            0,
        ))
        .unwrap();
    assert!(store.remove_clip("fair_dab_zup.bvh").unwrap());
    drop(store);
    let db = PoseDb::open_read_only(&path).unwrap();
    assert!(!db.info().unwrap().index_current);
    let pose = pose_of_file(&data("cmu_01_01_cgspeed.bvh"), 150).unwrap();
    let fast = db.query(&pose, &SearchOptions::default()).unwrap();
    let slow = db
        .query(
            &pose,
            &SearchOptions {
                exact: true,
                ..Default::default()
            },
        )
        .unwrap();
    same(&fast, &slow).unwrap();
    assert_eq!(fast.unindexed, 360);
    assert_eq!(fast.matches[0].clip, "late.bvh");
    assert_eq!(fast.matches[0].frame, 149);
    assert!(fast.matches.iter().all(|m| m.clip != "fair_dab_zup.bvh"));
}

#[test]
fn an_index_file_of_another_format_is_refused_and_rebuilt() {
    // Builds of c7121c6 wrote index format 8 (sub-cells, reverted before
    // it landed); format 6 is the one before 7. A file whose format number
    // is not this build's is not read: the store reports its index stale,
    // a query answers from an index built from the store (and writes the
    // file again), and so does an ingest that changes nothing.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.redb");
    let files = [data("cmu_12_01_walk.bvh"), data("fair_dab_zup.bvh")];
    let mut db = PoseDb::open(&path).unwrap();
    db.ingest(&files).unwrap();
    let file = db.index_path();
    let written = std::fs::read(&file).unwrap();
    assert!(db.info().unwrap().index_current);
    let pose = pose_of_file(&data("cmu_01_01_cgspeed.bvh"), 150).unwrap();
    let exact = SearchOptions {
        exact: true,
        ..Default::default()
    };
    let slow = db.query(&pose, &exact).unwrap();
    let other_format = |n: u32| {
        let mut bytes = written.clone();
        bytes[8..12].copy_from_slice(&n.to_le_bytes());
        std::fs::write(&file, &bytes).unwrap();
    };
    for n in [6u32, 8] {
        other_format(n);
        let e = posedb::index::load(&file).err().expect("refused");
        assert!(e.to_string().contains(&format!("format {n} ")), "{e}");
        assert!(!db.info().unwrap().index_current, "format {n}");
        db.ingest(&files).unwrap();
        assert!(db.info().unwrap().index_current, "format {n}");
        assert_eq!(std::fs::read(&file).unwrap(), written, "format {n}");
        other_format(n);
        let fast = db.query(&pose, &SearchOptions::default()).unwrap();
        same(&fast, &slow).unwrap();
        assert_eq!(fast.unindexed, 0, "format {n}");
        assert_eq!(std::fs::read(&file).unwrap(), written, "format {n}");
    }
}

#[test]
fn bad_stores_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    // Missing.
    let missing = dir.path().join("none.redb");
    let e = PoseDb::open_read_only(&missing).err().unwrap();
    assert!(e.to_string().contains("no store there"), "{e}");
    // Not a store at all.
    let junk = dir.path().join("junk.redb");
    std::fs::write(
        &junk,
        b"this is not a database, just some text\n".repeat(100),
    )
    .unwrap();
    let e = PoseDb::open_read_only(&junk).err().unwrap();
    assert!(e.to_string().contains("not a posedb store"), "{e}");
    // A redb file of someone else's.
    let other = dir.path().join("other.redb");
    {
        let db = redb::Database::create(&other).unwrap();
        let tx = db.begin_write().unwrap();
        {
            let def: redb::TableDefinition<&str, u64> = redb::TableDefinition::new("x");
            tx.open_table(def).unwrap().insert("a", 1).unwrap();
        }
        tx.commit().unwrap();
    }
    let e = PoseDb::open_read_only(&other).err().unwrap();
    assert!(e.to_string().contains("not a posedb store"), "{e}");
    // A store of another schema version names both versions.
    let future = dir.path().join("future.redb");
    drop(PoseDb::open(&future).unwrap());
    {
        let db = redb::Database::create(&future).unwrap();
        let tx = db.begin_write().unwrap();
        {
            let meta: redb::TableDefinition<&str, &[u8]> = redb::TableDefinition::new("meta");
            tx.open_table(meta)
                .unwrap()
                .insert("schema_version", 99u32.to_le_bytes().as_slice())
                .unwrap();
        }
        tx.commit().unwrap();
    }
    match Store::open_read_only(&future) {
        Err(StoreError::Version {
            found: 99,
            supported: 3,
            ..
        }) => {}
        other => panic!("{:?}", other.err()),
    }
    let e = PoseDb::open(&future).err().unwrap().to_string();
    assert!(
        e.contains("schema version 99") && e.contains("version 3"),
        "{e}"
    );
}

#[test]
fn a_second_writer_is_told_the_store_is_busy() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("s.redb");
    let _writer = PoseDb::open(&path).unwrap();
    let (walk, db) = (
        data("cmu_12_01_walk.bvh"),
        path.to_str().unwrap().to_owned(),
    );
    let err = refused(&["ingest", walk.to_str().unwrap(), "--db", &db]);
    assert!(err.contains("store is busy"), "{err}");
    // A reader may still open it while the writer holds it.
    let out = posedb().args(["info", "--db", &db]).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn a_committed_store_of_schema_version_3_still_opens_and_answers() {
    // tests/data/store_v3.redb was written by `posedb ingest
    // tests/data/pybvh_test1_zup.bvh` at schema version 3. If the format
    // changes, this test fails until the version is bumped and the fixture
    // regenerated (schema.md's log says how).
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("store_v3.redb");
    std::fs::copy(data("store_v3.redb"), &copy).unwrap();
    let db = PoseDb::open_read_only(&copy).unwrap();
    let info = db.info().unwrap();
    assert_eq!(
        (info.clips, info.frames, info.skeletons, info.schema_version),
        (1, 75, 1, 3)
    );
    let clips = db.clips().unwrap();
    assert_eq!(clips[0].name, "pybvh_test1_zup.bvh");
    // The stored bytes are what today's code computes for the same file.
    let clip = Clip::open(&data("pybvh_test1_zup.bvh")).unwrap();
    let fresh = posedb::ingest::describe_frames(&clip);
    let snap = db.snapshot().unwrap();
    let mut stored = Vec::new();
    snap.for_each_chunk(|_, _, b| stored.extend_from_slice(b.bytes()))
        .unwrap();
    assert_eq!(
        stored, fresh,
        "descriptor bytes changed: bump the schema version"
    );
    // And it answers (the index is rebuilt in memory: none is committed).
    let r = db
        .query_file(&data("pybvh_test1_zup.bvh"), 30, &SearchOptions::default())
        .unwrap();
    assert_eq!((r.matches[0].frame, r.matches[0].distance), (30, 0.0));
}

#[test]
fn stores_of_schema_versions_1_and_2_are_refused_by_version() {
    // tests/data/store_v1.redb and store_v2.redb: the same file ingested at
    // schema versions 1 and 2 (descriptor versions 1 and 2).
    for v in [1, 2] {
        let dir = tempfile::tempdir().unwrap();
        let name = format!("store_v{v}.redb");
        let copy = dir.path().join(&name);
        std::fs::copy(data(&name), &copy).unwrap();
        let e = PoseDb::open_read_only(&copy).err().unwrap().to_string();
        assert!(
            e.contains(&format!(
                "{name}: the store has schema version {v}; this posedb reads version 3"
            )),
            "{e}"
        );
    }
}

#[test]
fn every_filter_gives_the_exact_scans_answer() {
    use posedb::query::Filter;
    let dir = tempfile::tempdir().unwrap();
    let mut db = PoseDb::open(dir.path().join("s.redb")).unwrap();
    let files: Vec<std::path::PathBuf> = [
        "cmu_01_01_3dsmax.bvh",
        "cmu_01_01_cgspeed.bvh",
        "cmu_12_01_walk.bvh",
        "fair_dab_zup.bvh",
        "asf_dance.bvh",
        "pybvh_test1_zup.bvh",
        "pybvh_test3_fingers.bvh",
    ]
    .iter()
    .map(|n| data(n))
    .collect();
    db.ingest(&files).unwrap();
    let clips = db.clips().unwrap();
    let walk = clips
        .iter()
        .find(|c| c.name == "cmu_12_01_walk.bvh")
        .unwrap();
    let own = posedb::format::MotionBytes::read(&data("cmu_01_01_cgspeed.bvh"))
        .unwrap()
        .hash();
    let filters = [
        Filter {
            clips: vec!["cmu_*".into()],
            ..Default::default()
        },
        Filter {
            skeleton: Some(walk.skeleton),
            ..Default::default()
        },
        Filter {
            exclude_content: vec![own],
            ..Default::default()
        },
        Filter {
            exclude_names: vec!["cmu_01_01_3dsmax.bvh".into()],
            per_clip: Some(1),
            ..Default::default()
        },
        Filter {
            per_clip: Some(2),
            min_similarity: Some(0.7),
            ..Default::default()
        },
        Filter {
            clips: vec!["nothing*".into()],
            ..Default::default()
        },
        // Few frames: served by a scan of those clips, not the index.
        Filter {
            clips: vec!["pybvh_test1*".into()],
            ..Default::default()
        },
    ];
    let query = Clip::open(&data("cmu_01_01_cgspeed.bvh")).unwrap();
    for f in &filters {
        for frame in [0, 120, 200, 330] {
            let pose = QueryPose::of_frame(&query, frame);
            let opts = |exact| SearchOptions {
                k: 8,
                exact,
                filter: f.clone(),
                ..Default::default()
            };
            let fast = db.query(&pose, &opts(false)).unwrap();
            let slow = db.query(&pose, &opts(true)).unwrap();
            let key = |r: &posedb::SearchResult| {
                r.matches
                    .iter()
                    .map(|m| (m.clip.clone(), m.frame, m.distance))
                    .collect::<Vec<_>>()
            };
            assert_eq!(key(&fast), key(&slow), "{f:?} frame {frame}");
            let few = f.clips == ["pybvh_test1*"] || f.clips == ["nothing*"];
            assert_eq!(fast.indexed, !few, "{f:?}");
            // And each filter does what it says.
            let mut per: std::collections::HashMap<&str, usize> = Default::default();
            for m in &slow.matches {
                let c = clips.iter().find(|c| c.name == m.clip).unwrap();
                assert!(
                    f.clips.is_empty() || posedb::glob::any(&f.clips, &m.clip),
                    "{f:?}: {}",
                    m.clip
                );
                assert!(
                    f.skeleton.is_none_or(|s| s == c.skeleton),
                    "{f:?}: {}",
                    m.clip
                );
                assert!(!(f.exclude_content.contains(&own) && m.clip == "cmu_01_01_cgspeed.bvh"));
                assert!(!f.exclude_names.contains(&m.clip), "{f:?}: {}", m.clip);
                assert!(f.min_similarity.is_none_or(|s| m.similarity >= s));
                *per.entry(&m.clip).or_default() += 1;
            }
            if let Some(n) = f.per_clip {
                assert!(per.values().all(|&v| v <= n), "{f:?}: {per:?}");
            }
            if f.clips == ["nothing*"] {
                assert!(slow.matches.is_empty());
            } else if f.min_similarity.is_none() {
                assert!(!slow.matches.is_empty(), "{f:?}");
            }
        }
    }
}

#[test]
fn a_pose_given_as_joint_positions_finds_its_frame() {
    let dir = tempfile::tempdir().unwrap();
    let mut db = PoseDb::open(dir.path().join("s.redb")).unwrap();
    db.ingest(&[
        data("cmu_01_01_3dsmax.bvh"),
        data("cmu_12_01_walk.bvh"),
        data("fair_dab_zup.bvh"),
    ])
    .unwrap();
    // Keypoints of another rig of the same capture: its joints only (no
    // End Sites), as a pose estimator gives them, with the tree.
    let src = Clip::open(&data("cmu_01_01_cgspeed.bvh")).unwrap();
    let h = &src.bvh.hierarchy;
    let joints: Vec<usize> = h.joints().map(|(i, _)| i).collect();
    let index_of = |i: usize| joints.iter().position(|&j| j == i);
    let parents: Vec<Option<usize>> = joints
        .iter()
        .map(|&i| h.nodes[i].parent.and_then(index_of))
        .collect();
    let names: Vec<String> = joints.iter().map(|&i| h.nodes[i].name.clone()).collect();
    let mut hits = 0;
    let frames = [40, 120, 200, 280, 340];
    for f in frames {
        let p = src.positions(f);
        let pos: Vec<[f32; 3]> = joints.iter().map(|&i| p[i].to_array()).collect();
        let r = db
            .query_positions(
                &pos,
                &parents,
                Some(&names),
                None,
                &SearchOptions::default(),
            )
            .unwrap();
        let m = &r.matches[0];
        // cgspeed frame f is 3dsMax frame f - 1.
        if m.clip == "cmu_01_01_3dsmax.bvh" && (m.frame as i64 - (f as i64 - 1)).abs() <= 2 {
            hits += 1;
        }
    }
    assert_eq!(hits, frames.len());
    // Bad trees are errors, not panics.
    let pos = vec![[0.0f32; 3]; 3];
    for parents in [
        vec![None, None, Some(0)],
        vec![Some(1), Some(2), Some(0)],
        vec![None, Some(7), Some(0)],
    ] {
        let e = db
            .query_positions(&pos, &parents, None, None, &SearchOptions::default())
            .unwrap_err();
        assert!(e.to_string().contains("<positions>"), "{e}");
    }
}
