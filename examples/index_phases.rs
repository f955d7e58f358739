//! The index build's phases on a store, timed (fit, keys and codes, cells
//! and tree, write; and the cells' fit and assignment alone, run once more
//! on the same codes):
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
    let n = c.keys.len();
    let t = Instant::now();
    let w = posedb::descriptor::base_weights();
    let (centres, _) = posedb::index::cells::fit_and_assign(&c.codes, &w);
    let cells = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let built = posedb::index::build_from(c, snap.next_gid(), proj).expect("build");
    let rest = t.elapsed().as_secs_f64();
    let dir = tempfile::tempdir().expect("temporary folder");
    let t = Instant::now();
    posedb::index::write(&dir.path().join("phases.kdtree"), &built, 0).expect("write");
    let write = t.elapsed().as_secs_f64();
    println!(
        "{n} frames: fit {fit:.2} s, keys and codes {keys:.2} s, cells and tree {rest:.2} s (of which the cells' fit and assignment about {cells:.2} s, {} cells), write {write:.2} s",
        centres.len() / posedb::index::cells::CENTRE
    );
}
