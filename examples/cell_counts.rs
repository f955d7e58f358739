//! How the indexed search's answers depend on the index's cell count: the
//! store's index built in memory at each of COUNTS cells (the default
//! `cells::cell_count` for `default`), then the evaluation's speed queries
//! (its seed unless SEED is given) of each half searched through it, with
//! recall@10 and recall@1 against the exact scan (run once per query) and
//! the median milliseconds and frames scored:
//!
//! cargo run --release --example cell_counts -- STORE.redb [QUERIES [COUNTS [SEED]]]
//!
//! COUNTS is a comma-separated list, `default,1100,1300` by default. On
//! the evaluation's dense store from clip 0 this is the sweep that showed
//! a far query's answers hanging on the count (docs/benchmarks-extra.md,
//! "Cells of about 1,000 frames beyond 1M").
use posedb::eval::quantile;
use posedb::query::{Match, QueryPose, SearchOptions};
use posedb::store::Store;
use std::path::Path;
use std::time::Instant;

/// A query: whether its skeleton is held out of the store, the pose, and
/// the exact scan's matches (clip id, frame).
type Asked = (bool, QueryPose, Vec<(u64, u32)>);

fn main() {
    let args: Vec<String> = std::env::args().collect();
    posedb::threads::work_on_calling_thread().expect("the query threads");
    let path = args.get(1).expect("STORE.redb");
    let n: usize = args.get(2).map_or(200, |s| s.parse().expect("QUERIES"));
    let counts: Vec<Option<usize>> = args
        .get(3)
        .map_or("default,1100,1300", String::as_str)
        .split(',')
        .map(|c| (c != "default").then(|| c.parse().expect("COUNTS")))
        .collect();
    let seed: u64 = args.get(4).map_or(1, |s| s.parse().expect("SEED"));
    let store = Store::open_read_only(Path::new(path)).expect("store");
    let snap = store.snapshot().expect("snapshot");
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    let queries = posedb::eval::speed_queries(&srcs, n, seed ^ posedb::eval::SPEED_SEED);
    let exact = SearchOptions {
        exact: true,
        ..SearchOptions::default()
    };
    let key = |m: &Match| (m.clip_id, m.frame);
    let asked: Vec<Asked> = queries
        .iter()
        .map(|q| {
            let pose = QueryPose::of_frame(q.clip, q.frame);
            let truth = posedb::query::search(&snap, None, &pose, &exact).expect("scan");
            (q.held_out, pose, truth.matches.iter().map(key).collect())
        })
        .collect();
    println!(
        "{path}: {} frames, {} queries",
        snap.frame_count(),
        asked.len()
    );
    let opts = SearchOptions::default();
    for count in counts {
        let t = Instant::now();
        let read = posedb::index::read_for_build(&snap).expect("the store's frames");
        let index = match count {
            Some(c) => read.build_with_cells(c),
            None => read.build(),
        }
        .expect("index");
        let built = t.elapsed().as_secs_f64();
        let cells = posedb::index::KeyIndex::cells(&index).len();
        for (held, name) in [(false, "stored skeletons"), (true, "not in the store")] {
            let (mut ms, mut scored) = (Vec::new(), Vec::new());
            let (mut hits, mut total, mut first, mut count) = (0, 0, 0, 0);
            for (_, pose, truth) in asked.iter().filter(|a| a.0 == held) {
                let t = Instant::now();
                let got = posedb::query::search(&snap, Some(&index), pose, &opts).expect("search");
                ms.push(t.elapsed().as_secs_f64() * 1e3);
                scored.push(got.candidates as f64);
                hits += truth
                    .iter()
                    .filter(|&&t| got.matches.iter().any(|g| key(g) == t))
                    .count();
                total += truth.len();
                first += usize::from(got.matches.first().map(key) == truth.first().copied());
                count += 1;
            }
            println!(
                "{cells} cells (built in {built:.1} s), {name}: {count} queries; recall@10 {:.3}, recall@1 {:.3}; median {:.2} ms; frames scored median {:.0}",
                hits as f64 / total.max(1) as f64,
                first as f64 / count.max(1) as f64,
                quantile(&mut ms, 0.5),
                quantile(&mut scored, 0.5),
            );
        }
    }
}
