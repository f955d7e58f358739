//! The far-query candidate source on one store (`KeyIndex::nearest_by_chords`):
//! for speed queries of each half, the share of the exhaustive scan's top
//! 10 among the cell scan's first `TAKE` (a comma-separated list; default
//! 400), and the scan's median time, by the share of the index
//! scanned (percentages, comma-separated; default 1.5, 3 and 4.7) and at
//! the search's own `FAR_SCAN_CELLS` cells.
//!
//! cargo run --release --example chord_cells -- STORE.redb [QUERIES_PER_HALF [TAKE,... [SEED [PERCENT,...]]]]
//!
//! (seed 1 gives the evaluation's speed queries).
use posedb::advanced::Internals;
use posedb::align::direction_weights;
use posedb::db::PoseDb;
use posedb::query::{QueryPose, SearchOptions};
use std::path::Path;
use std::time::Instant;

/// The first frames of the scan's ranking counted when no TAKE is given.
const TAKE: usize = 400;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let store = args.get(1).expect("STORE.redb");
    let per_half: usize = args.get(2).map_or(20, |s| s.parse().expect("N"));
    let takes: Vec<usize> = args.get(3).map_or(vec![TAKE], |s| {
        s.split(',').map(|t| t.parse().expect("TAKE")).collect()
    });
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
    let searched = posedb::query::far_scan_frames(index.as_ref()) as f64 / index.len() as f64;
    let mut shares: Vec<f64> = args.get(5).map_or(vec![0.015, 0.03, 0.047], |s| {
        s.split(',')
            .map(|p| p.parse::<f64>().expect("PERCENT") / 100.0)
            .collect()
    });
    shares.push(searched.min(1.0));
    let most = takes.iter().copied().max().unwrap_or(TAKE);
    for held in [false, true] {
        let mut found = vec![vec![0usize; takes.len()]; shares.len()];
        let mut times: Vec<Vec<f64>> = vec![Vec::new(); shares.len()];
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
                    most,
                );
                times[i].push(t.elapsed().as_secs_f64() * 1e3);
                // Best first: the first `take` are the best `take`.
                for (j, &take) in takes.iter().enumerate() {
                    let mut items: Vec<u32> = got.iter().take(take).map(|x| x.1).collect();
                    items.sort_unstable();
                    found[i][j] += truth
                        .iter()
                        .filter(|it| items.binary_search(it).is_ok())
                        .count();
                }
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
            let among: Vec<String> = takes
                .iter()
                .zip(&found[i])
                .map(|(take, &f)| format!("{take}: {:.3}", f as f64 / total.max(1) as f64))
                .collect();
            println!(
                "  scan {:>4.1}%: exact top 10 among the first {}; median {:.2} ms",
                share * 100.0,
                among.join(", "),
                times[i][times[i].len() / 2]
            );
        }
    }
}
