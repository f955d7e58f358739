//! The index build's phases on a store, timed (fit, keys, tree, write):
//!
//! cargo run --release --example index_phases -- STORE.redb
use posedb::store::Store;
use std::path::Path;
use std::time::Instant;

fn main() {
    let path = std::env::args().nth(1).expect("STORE.redb");
    let store = Store::open_read_only(Path::new(&path)).expect("store");
    let snap = store.snapshot().expect("snapshot");
    let t = Instant::now();
    let proj = posedb::index::fit_projection(&snap).expect("fit");
    let fit = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let c = posedb::index::collect_keys(&snap, &proj).expect("keys");
    let keys = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let built = posedb::index::build(&snap).expect("build");
    let all = t.elapsed().as_secs_f64();
    let t = Instant::now();
    posedb::index::write(Path::new("/tmp/exp/phases.kdtree"), &built, 0).expect("write");
    let write = t.elapsed().as_secs_f64();
    println!(
        "{} frames: fit {fit:.2} s, keys {keys:.2} s, build (fit+keys+tree) {all:.2} s, write {write:.2} s",
        c.keys.len()
    );
}
