//! What `hip_pass` and `pq_pass` measure a first pass against, for one
//! query: the frames the far scan covers and its exhaustive answers among
//! them. Included by both (`#[path]`), and by `ring_bound` for
//! [`far_scan`]; not an example of its own.
use posedb::index::KeyIndex;
use posedb::query::{QueryPose, SearchOptions};
use posedb::store::Snapshot;
use std::collections::HashSet;

/// For one query of the far scan.
pub struct FarTruth {
    /// Every frame the scan covers, best first by the mean chord at every
    /// turn (a scan asked for all it covers takes no first pass).
    pub all: Vec<(f32, u32)>,
    /// The exhaustive scan's top 10 that the first `asked` of `all` hold.
    pub truth: Vec<u32>,
    /// The first `top` of `all`.
    pub top: Vec<u32>,
}

pub fn far_truth(
    snap: &Snapshot,
    index: &dyn KeyIndex,
    pose: &QueryPose,
    scan: usize,
    asked: usize,
    top: usize,
) -> FarTruth {
    let w = posedb::align::direction_weights(&Default::default());
    let all = index.nearest_by_chords(pose.directions(), &w, scan, scan);
    let first: HashSet<u32> = all.iter().take(asked).map(|x| x.1).collect();
    let exact = SearchOptions {
        exact: true,
        ..Default::default()
    };
    let truth = posedb::query::search(snap, None, pose, &exact)
        .expect("scan")
        .matches
        .iter()
        .filter_map(|m| index.item_of(m.gid))
        .filter(|it| first.contains(it))
        .collect();
    let top = all.iter().take(top).map(|x| x.1).collect();
    FarTruth { all, truth, top }
}

/// The frames the search's far scan covers (`Rerank::cell_rounds`).
pub fn far_scan(index: &dyn KeyIndex) -> usize {
    posedb::query::far_scan_frames(index)
}
