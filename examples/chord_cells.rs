//! The far-query candidate source on one store (`KeyIndex::nearest_by_chords`):
//! for speed queries of each half, the share of the exhaustive scan's top
//! 10 among the cell scan's first `TAKE` (default `FAR_CANDIDATES`), and the scan's median
//! time, by the share of the index scanned.
//!
//! cargo run --release --example chord_cells -- STORE.redb [QUERIES_PER_HALF [TAKE [SEED]]]
//!
//! (seed 1 gives the evaluation's speed queries).
use posedb::advanced::Internals;
use posedb::align::direction_weights;
use posedb::db::PoseDb;
use posedb::query::{FAR_CANDIDATES, QueryPose, SearchOptions};
use std::path::Path;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let store = args.get(1).expect("STORE.redb");
    let per_half: usize = args.get(2).map_or(20, |s| s.parse().expect("N"));
    let take: usize = args
        .get(3)
        .map_or(FAR_CANDIDATES, |s| s.parse().expect("TAKE"));
    let seed: u64 = args.get(4).map_or(1, |s| s.parse().expect("SEED"));
    let db = PoseDb::open_read_only(Path::new(store)).expect("store");
    let snap = db.snapshot().expect("snapshot");
    let t = Instant::now();
    let index = db.index_for(&snap).expect("index");
    println!(
        "{} frames, {} cells (index ready in {:.1} s)",
        index.len(),
        index.cells().len(),
        t.elapsed().as_secs_f64()
    );
    let w = direction_weights(&Default::default());
    let exact = SearchOptions {
        exact: true,
        ..Default::default()
    };
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    let queries = posedb::eval::speed_queries(&srcs, 2 * per_half, seed ^ posedb::eval::SPEED_SEED);
    let shares = [0.015f64, 0.03, 0.047];
    for held in [false, true] {
        let mut found = [0usize; 4];
        let mut times: [Vec<f64>; 4] = Default::default();
        let mut total = 0usize;
        for sq in queries.iter().filter(|q| q.held_out == held).take(per_half) {
            let pose = QueryPose::of_frame(sq.clip, sq.frame);
            let truth: Vec<u32> = posedb::query::search(&snap, None, &pose, &exact)
                .expect("scan")
                .matches
                .iter()
                .filter_map(|m| index.item_of(m.gid))
                .collect();
            total += truth.len();
            for (i, &share) in shares.iter().enumerate() {
                let t = Instant::now();
                let got = index.nearest_by_chords(
                    pose.directions(),
                    &w,
                    (share * index.len() as f64) as usize,
                    take,
                );
                times[i].push(t.elapsed().as_secs_f64() * 1e3);
                let mut items: Vec<u32> = got.into_iter().map(|x| x.1).collect();
                items.sort_unstable();
                found[i] += truth
                    .iter()
                    .filter(|it| items.binary_search(it).is_ok())
                    .count();
            }
        }
        println!(
            "{}:",
            if held {
                "skeletons not in the store"
            } else {
                "stored skeletons"
            }
        );
        for (i, share) in shares.iter().enumerate() {
            times[i].sort_by(f64::total_cmp);
            println!(
                "  scan {:>4.1}%: exact top 10 among the first {take} {:.3}; median {:.2} ms",
                share * 100.0,
                found[i] as f64 / total.max(1) as f64,
                times[i][times[i].len() / 2]
            );
        }
    }
}
