//! The kd-tree's cost by depth: for the speed queries of skeletons not in
//! the store and of stored ones, the median time of `nearest(n)`.
//!
//! cargo run --release --example nearest_cost -- STORE.redb
use posedb::advanced::Internals;
use posedb::db::PoseDb;
use posedb::query::QueryPose;
use std::path::Path;
use std::time::Instant;

fn main() {
    let store = std::env::args().nth(1).expect("STORE.redb");
    let db = PoseDb::open_read_only(Path::new(&store)).unwrap();
    let snap = db.snapshot().unwrap();
    let index = db.index_for(&snap).unwrap();
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    for held in [false, true] {
        let qs: Vec<QueryPose> = posedb::eval::speed_queries(&srcs, 200, 7)
            .into_iter()
            .filter(|q| q.held_out == held)
            .take(40)
            .map(|q| QueryPose::of_frame(q.clip, q.frame))
            .collect();
        for n in [100usize, 400, 800, 1600, 3200, 6400, 12800, 25600] {
            let mut t: Vec<f64> = qs
                .iter()
                .map(|q| {
                    let k = index.key_of(q.directions());
                    let s = Instant::now();
                    std::hint::black_box(index.nearest(&k, n));
                    s.elapsed().as_secs_f64() * 1e3
                })
                .collect();
            t.sort_by(f64::total_cmp);
            println!("held_out {held} n {n}: median {:.3} ms", t[t.len() / 2]);
        }
    }
}
