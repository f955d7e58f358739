//! The far probe (`query::FAR_PROBE_CELLS`) on one store: for the
//! evaluation's speed queries of each half and for stored frames on
//! re-rigged skeletons, the lowest mean chord among the frames of the
//! first 1, 2, 4, ... 32 cells nearest the query (the spread over the
//! queries, and how many are beyond `FAR_MATCH`, so the probe calls them
//! far), and the median time of ranking the cells and of the probe itself.
//!
//! cargo run --release --example far_probe -- STORE.redb [QUERIES_PER_GROUP [SEED]]
//!
//! (seed 1 gives the evaluation's speed queries).
use posedb::advanced::Internals;
use posedb::align::direction_weights;
use posedb::db::PoseDb;
use posedb::eval::quantile;
use posedb::index::cells::{CODE_BYTES, ChordQuery, any_within};
use posedb::query::{FAR_MATCH, FAR_PROBE_CELLS, QueryPose};
use std::path::Path;
use std::time::Instant;

const FIRST: [usize; 6] = [1, 2, 4, 8, 16, 32];

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let store = args.get(1).expect("STORE.redb");
    let n: usize = args.get(2).map_or(40, |s| s.parse().expect("QUERIES"));
    let seed: u64 = args.get(3).map_or(1, |s| s.parse().expect("SEED"));
    let db = PoseDb::open_read_only(Path::new(store)).expect("store");
    let snap = db.snapshot().expect("snapshot");
    let index = db.index_for(&snap).expect("index");
    let (cells, codes) = (index.cells(), index.codes());
    println!("{} frames, {} cells", index.len(), cells.len());
    let w = direction_weights(&Default::default());
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    let queries = posedb::eval::speed_queries(&srcs, 2 * n, seed ^ posedb::eval::SPEED_SEED);
    let rerigged = posedb::eval::crossrig::rerigged_queries(&queries, n, seed);
    let of_half = |held: bool| -> Vec<QueryPose> {
        queries
            .iter()
            .filter(|q| q.held_out == held)
            .take(n)
            .map(|q| QueryPose::of_frame(q.clip, q.frame))
            .collect()
    };
    let groups = [
        ("stored skeletons", of_half(false)),
        ("skeletons not in the store", of_half(true)),
        (
            "stored clips re-rigged",
            rerigged
                .iter()
                .map(|(c, f, _)| QueryPose::of_frame(c, *f))
                .collect(),
        ),
    ];
    for (name, poses) in &groups {
        let mut lowest = vec![Vec::new(); FIRST.len()];
        let (mut t_order, mut t_probe) = (Vec::new(), Vec::new());
        for pose in poses {
            let t = Instant::now();
            let q = ChordQuery::new(pose.directions(), &w);
            let order = q.cell_order(cells);
            t_order.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let near = any_within(
                &q,
                cells,
                codes,
                &order[..FAR_PROBE_CELLS.min(order.len())],
                FAR_MATCH,
            );
            t_probe.push(t.elapsed().as_secs_f64() * 1e3);
            std::hint::black_box(near);
            let mut best = f32::INFINITY;
            for (i, &c) in order.iter().take(FIRST[FIRST.len() - 1]).enumerate() {
                for it in cells.items(c as usize) {
                    best = best.min(q.score(&codes[it * CODE_BYTES..(it + 1) * CODE_BYTES]));
                }
                if let Some(j) = FIRST.iter().position(|&f| f == i + 1) {
                    lowest[j].push(best as f64);
                }
            }
        }
        println!(
            "{name}: {} queries; ranking the cells median {:.3} ms, the probe of {FAR_PROBE_CELLS} cells median {:.3} ms",
            poses.len(),
            quantile(&mut t_order, 0.5),
            quantile(&mut t_probe, 0.5)
        );
        for (first, v) in FIRST.iter().zip(&mut lowest) {
            let far = v.iter().filter(|&&d| d > FAR_MATCH as f64).count();
            println!(
                "  first {first:>2} cells: lowest mean chord min {:.3} p10 {:.3} median {:.3} p90 {:.3} max {:.3}; beyond {FAR_MATCH}: {far}",
                quantile(&mut v.clone(), 0.0),
                quantile(&mut v.clone(), 0.1),
                quantile(&mut v.clone(), 0.5),
                quantile(&mut v.clone(), 0.9),
                quantile(v, 1.0),
            );
        }
    }
}
