//! Runs the indexed search over many queries on a store, for a profiler:
//!
//! perf record -g target/release/examples/profile_query STORE.redb [N [BUDGET [held-out]]]
//!
//! (a grown store: `cargo bench --bench eval` leaves them in
//! target/posedb-eval-work/). `held-out`: only frames of skeletons not in
//! the store. Prints the mean time and frames scored.
use posedb::advanced::Internals;
use posedb::db::PoseDb;
use posedb::query::{QueryPose, SearchOptions};
use std::path::Path;

fn main() {
    let store = std::env::args().nth(1).expect("STORE.redb");
    let n: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(200);
    let budget: usize = std::env::args()
        .nth(3)
        .and_then(|s| s.parse().ok())
        .unwrap_or(posedb::query::DEFAULT_CANDIDATES);
    let (mut srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    if std::env::args().nth(4).as_deref() == Some("held-out") {
        srcs.retain(|s| s.held_out);
    }
    let db = PoseDb::open_read_only(Path::new(&store)).unwrap();
    let snap = db.snapshot().unwrap();
    let index = db.index_for(&snap).unwrap();
    let mut rng = posedb::variants::Rng::new(5);
    let poses: Vec<QueryPose> = (0..n)
        .map(|_| {
            let s = &srcs[(rng.next_u64() % srcs.len() as u64) as usize].clip;
            let f = (rng.next_u64() % s.frame_count() as u64) as usize;
            QueryPose::of_frame(s, f)
        })
        .collect();
    let opts = SearchOptions {
        candidates: budget,
        ..SearchOptions::default()
    };
    let t = std::time::Instant::now();
    let mut scored = 0;
    for p in &poses {
        let r = posedb::query::search(&snap, Some(index.as_ref()), p, &opts);
        scored += r.unwrap().candidates;
    }
    eprintln!(
        "{n} queries, {:.2} ms each, {} frames scored each",
        t.elapsed().as_secs_f64() * 1e3 / n as f64,
        scored / n
    );
}
