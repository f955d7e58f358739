//! The far scan's first pass (`index::cells::HIP_PASS_FACTOR`) on one
//! store: for queries of skeletons not in the store, over the frames the
//! search's cell scan covers, how many of (a) the exhaustive scan's top 10
//! that the best 6,400 by the mean chord at every turn hold, and (b) those
//! 6,400's first 400, are among the first `M` by the mean chord at the hip
//! turn alone, for `M` of 1, 2 and 4 times 6,400.
//!
//! cargo run --release --example hip_pass -- STORE.redb [QUERIES [SEED]]
//!
//! (seed 1 gives the evaluation's speed queries).
use posedb::advanced::Internals;
use posedb::align::direction_weights;
use posedb::db::PoseDb;
use posedb::index::cells::{CODE_BYTES, ChordQuery, best};
use posedb::query::FAR_MAX_CANDIDATES;
use posedb::query::QueryPose;
use std::collections::HashSet;
use std::path::Path;

#[path = "common/far_truth.rs"]
mod far_truth;
use far_truth::{FarTruth, far_scan, far_truth};

/// The first frames of the every-turn ranking counted in (b).
const FIRST: usize = 400;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let store = args.get(1).expect("STORE.redb");
    let n: usize = args.get(2).map_or(40, |s| s.parse().expect("QUERIES"));
    let seed: u64 = args.get(3).map_or(7, |s| s.parse().expect("SEED"));
    let db = PoseDb::open_read_only(Path::new(store)).expect("store");
    let snap = db.snapshot().expect("snapshot");
    let index = db.index_for(&snap).expect("index");
    let w = direction_weights(&Default::default());
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    let queries = posedb::eval::speed_queries(&srcs, 2 * n, seed ^ posedb::eval::SPEED_SEED);
    let scan = far_scan(index.as_ref());
    let asked = FAR_MAX_CANDIDATES;
    let takes = [asked, 2 * asked, 4 * asked];
    let (mut truths, mut tops) = (0usize, 0usize);
    let (mut truth_kept, mut top_kept) = ([0usize; 3], [0usize; 3]);
    let codes = index.codes();
    for sq in queries.iter().filter(|q| q.held_out).take(n) {
        let pose = QueryPose::of_frame(sq.clip, sq.frame);
        let d = pose.directions();
        let FarTruth {
            all,
            truth,
            top: top400,
        } = far_truth(&snap, index.as_ref(), &pose, scan, asked, FIRST);
        let q = ChordQuery::new(d, &w);
        let at_hip: Vec<(f32, u32)> = all
            .iter()
            .map(|&(_, it)| {
                let c = &codes[it as usize * CODE_BYTES..][..CODE_BYTES];
                (q.score_at_hip(c), it)
            })
            .collect();
        let ranked = best(at_hip, *takes.last().expect("takes"));
        for (j, &m) in takes.iter().enumerate() {
            let kept: HashSet<u32> = ranked.iter().take(m).map(|x| x.1).collect();
            truth_kept[j] += truth.iter().filter(|it| kept.contains(it)).count();
            top_kept[j] += top400.iter().filter(|it| kept.contains(it)).count();
        }
        truths += truth.len();
        tops += top400.len();
    }
    println!(
        "{} frames, {n} queries of skeletons not in the store (seed {seed}), {scan} frames scanned each",
        index.len()
    );
    for (j, m) in takes.iter().enumerate() {
        println!(
            "first {m} at the hip turn: {}/{truths} of the exact top 10 held by the first {asked}, {}/{tops} of the first {}",
            truth_kept[j], top_kept[j], FIRST
        );
    }
}
