//! Which queries the indexed search gets wrong, and how deep their answers
//! lie: the evaluation's speed queries (same seed: half of skeletons not in
//! the store) against a grown store, each searched exhaustively and through
//! the index at a candidate budget. Per query: the key rank of the deepest
//! of the exhaustive scan's answers (how many keys are nearer the query's),
//! the k-th distance, answers found, frames scored and time; for a miss, the
//! answers lost and the ones listed instead. Run `cargo bench --bench eval`
//! first (it leaves the stores in target/posedb-eval-work/), then
//!
//! cargo run --release --example miss_list -- STORE.redb [BUDGET]
use posedb::advanced::Internals;
use posedb::db::PoseDb;
use posedb::index::{Key, key_distance};
use posedb::query::{QueryPose, SearchOptions};
use std::path::Path;

fn main() {
    let store = std::env::args().nth(1).unwrap_or_else(|| {
        eprintln!("usage: miss_list STORE.redb [BUDGET]");
        std::process::exit(2)
    });
    let budget: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(posedb::query::DEFAULT_CANDIDATES);
    let db = PoseDb::open_read_only(Path::new(&store)).expect("store");
    let snap = db.snapshot().expect("snapshot");
    let index = db.index_for(&snap).expect("index");
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    // Every item's key, for the ranks.
    let keys: Vec<Key> = (0..index.len() as u32)
        .map(|it| index.key_of(&index.directions(it)))
        .collect();
    let opts = SearchOptions {
        candidates: budget,
        ..Default::default()
    };
    let exact = SearchOptions {
        exact: true,
        ..Default::default()
    };
    let (mut hits, mut total, mut times) = (0, 0, Vec::new());
    // benches/eval's speed queries (its default seed).
    let queries = posedb::eval::speed_queries(&srcs, 100, 1 ^ posedb::eval::SPEED_SEED);
    for (q, sq) in queries.iter().enumerate() {
        let (c, f, held_out) = (sq.clip, sq.frame, sq.held_out);
        let pose = QueryPose::of_frame(c, f);
        let truth = posedb::query::search(&snap, None, &pose, &exact).expect("scan");
        let t = std::time::Instant::now();
        let got = posedb::query::search(&snap, Some(index.as_ref()), &pose, &opts).expect("search");
        let ms = t.elapsed().as_secs_f64() * 1e3;
        times.push(ms);
        let qk = index.key_of(pose.directions());
        let kd: Vec<f32> = keys.iter().map(|k| key_distance(k, &qk)).collect();
        let depth = truth
            .matches
            .iter()
            .filter_map(|m| index.item_of(m.gid))
            .map(|i| kd.iter().filter(|&&x| x < kd[i as usize]).count())
            .max()
            .unwrap_or(0);
        let found = truth
            .matches
            .iter()
            .filter(|m| got.matches.iter().any(|x| x.gid == m.gid))
            .count();
        hits += found;
        total += truth.matches.len();
        println!(
            "q{q:<3} {} {}:{f} depth {depth} d{} {:.4} found {found}/{} scored {} {ms:.2} ms{}",
            if held_out { "held-out" } else { "stored  " },
            c.path.file_name().unwrap_or_default().to_string_lossy(),
            truth.matches.len(),
            truth.matches.last().map_or(f32::NAN, |m| m.distance),
            truth.matches.len(),
            got.candidates,
            if found < truth.matches.len() {
                " MISS"
            } else {
                ""
            }
        );
        if found < truth.matches.len() {
            for m in &truth.matches {
                if !got.matches.iter().any(|x| x.gid == m.gid) {
                    println!("     lost   {}:{} d {:.5}", m.clip, m.frame, m.distance);
                }
            }
            for m in &got.matches {
                if !truth.matches.iter().any(|x| x.gid == m.gid) {
                    println!("     listed {}:{} d {:.5}", m.clip, m.frame, m.distance);
                }
            }
        }
    }
    times.sort_by(f64::total_cmp);
    println!(
        "budget {budget}: recall@10 {:.3}, median {:.2} ms",
        hits as f64 / total.max(1) as f64,
        times[times.len() / 2]
    );
}
