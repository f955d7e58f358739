//! The cost of a query through the Rust library, for comparison with the
//! Python package (`python/bench_query.py` runs the same queries): the
//! median over `N` queries of stored frames (`PoseDb::query_stored`, k 10),
//! with `--clips PATTERN...` as the search's clip filter when given (as
//! `posedb query --clips`).
//!
//! cargo run --release --example query_cost -- STORE [N [PATTERN...]]
use posedb::{PoseDb, SearchOptions};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let db = PoseDb::open_read_only(&args[1]).expect("a store");
    let n: usize = args.get(2).map_or(200, |s| s.parse().expect("N"));
    let clips = db.clips().expect("clips");
    let mut opts = SearchOptions::default();
    opts.filter.clips = args.iter().skip(3).cloned().collect();
    let mut times = Vec::with_capacity(n);
    for i in 0..n {
        let c = &clips[i % clips.len()];
        let frame = (i as u32 * 7919) % c.frames;
        let t = Instant::now();
        let r = db.query_stored(&c.name, frame, &opts).expect("a query");
        times.push(t.elapsed().as_secs_f64() * 1e3);
        assert!(!r.matches.is_empty());
    }
    times.sort_by(f64::total_cmp);
    println!(
        "rust: {n} queries, median {:.3} ms, p90 {:.3} ms",
        times[n / 2],
        times[n * 9 / 10]
    );
}
