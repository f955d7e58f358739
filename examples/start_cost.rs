//! Where a one-off query's time goes, as `posedb query` spends it: opening
//! the store, its snapshot (the clip list), loading the index file, reading
//! the query file, the search, and dropping the snapshot and index.
//!
//! cargo run --release --example start_cost -- STORE.redb QUERY.bvh [FRAME]
use posedb::advanced::Internals;
use posedb::db::PoseDb;
use std::path::Path;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let store = args.get(1).expect("STORE.redb");
    let file = args.get(2).expect("QUERY.bvh");
    let frame: usize = args.get(3).map_or(0, |s| s.parse().expect("FRAME"));
    let t = Instant::now();
    let mut marks = Vec::new();
    let mut mark = |what: &'static str| marks.push((what, t.elapsed().as_secs_f64() * 1e3));
    let db = PoseDb::open_read_only(Path::new(store)).expect("store");
    mark("open");
    let snap = db.snapshot().expect("snapshot");
    mark("snapshot");
    let index = db.index_for(&snap).expect("index");
    mark("index");
    let clip = posedb::Clip::open(Path::new(file)).expect("query file");
    let pose = posedb::QueryPose::of_frame(&clip, frame.min(clip.frame_count() - 1));
    mark("query file");
    let found = posedb::query::search(&snap, Some(index.as_ref()), &pose, &Default::default())
        .expect("search");
    mark("search");
    drop(index);
    drop(snap);
    mark("drop");
    let mut last = 0.0;
    for (what, at) in &marks {
        print!("{what} {:.1} ms, ", at - last);
        last = *at;
    }
    println!("total {last:.1} ms ({} matches)", found.matches.len());
}
