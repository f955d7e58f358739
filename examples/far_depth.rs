//! Why the exact answers of queries of skeletons not in the store lie deep
//! in key order: for each such speed query, the rank of its exact best
//! match among all stored frames by (a) the 12-number key, (b) the full 48
//! turned, weighted coordinates the key projects, (c) the aligned distance
//! computed from the compact copies, (d) the same weighted mean chord
//! with both poses turned so that their hip lines point along +X (one
//! fixed turn each, no alignment search: what a scan of hip-turned codes
//! could rank by).
//!
//! cargo run --release --example far_depth -- STORE.redb [QUERIES]
use posedb::advanced::Internals;
use posedb::align::{direction_weights, distance, pair_weight};
use posedb::db::PoseDb;
use posedb::descriptor::{DIRECTIONS, Directions};
use posedb::index::cells::hip_turned;
use posedb::index::{hip_flat, key_distance};
use posedb::query::{QueryPose, SearchOptions};
use std::path::Path;

/// The weighted mean chord of two poses at no further turn.
fn fixed_turn(a: &Directions, b: &Directions, w: &[f32; DIRECTIONS]) -> f32 {
    let (mut num, mut den) = (0.0f32, 0.0f32);
    for k in 0..DIRECTIONS {
        let wk = pair_weight(a[k], b[k], w[k]);
        num += wk * a[k].distance(b[k]);
        den += wk;
    }
    if den > 0.0 { num / den } else { 0.0 }
}

fn main() {
    let store = std::env::args().nth(1).expect("STORE.redb");
    let nq: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let db = PoseDb::open_read_only(Path::new(&store)).expect("store");
    let snap = db.snapshot().expect("snapshot");
    let index = db.index_for(&snap).expect("index");
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    let dirs: Vec<_> = (0..index.len() as u32)
        .map(|it| index.directions(it))
        .collect();
    let keys: Vec<_> = dirs.iter().map(|d| index.key_of(d)).collect();
    let flats: Vec<_> = dirs.iter().map(hip_flat).collect();
    let turned: Vec<_> = dirs.iter().map(hip_turned).collect();
    let w = direction_weights(&Default::default());
    let exact = SearchOptions {
        exact: true,
        ..Default::default()
    };
    let queries = posedb::eval::speed_queries(&srcs, 200, 1 ^ posedb::eval::SPEED_SEED);
    let rank = |v: &[f32], i: usize| v.iter().filter(|&&x| x < v[i]).count();
    for sq in queries.iter().filter(|q| q.held_out).take(nq) {
        let pose = QueryPose::of_frame(sq.clip, sq.frame);
        let q = pose.directions();
        let truth = posedb::query::search(&snap, None, &pose, &exact).expect("scan");
        let qk = index.key_of(q);
        let qf = hip_flat(q);
        let kd: Vec<f32> = keys.iter().map(|k| key_distance(k, &qk)).collect();
        let fd: Vec<f32> = flats
            .iter()
            .map(|f| f.iter().zip(&qf).map(|(a, b)| (a - b) * (a - b)).sum())
            .collect();
        let ad: Vec<f32> = dirs.iter().map(|d| distance(q, d, &w)).collect();
        let qt = hip_turned(q);
        let td: Vec<f32> = turned.iter().map(|d| fixed_turn(&qt, d, &w)).collect();
        let deepest = |v: &[f32]| {
            truth
                .matches
                .iter()
                .filter_map(|m| index.item_of(m.gid))
                .map(|i| rank(v, i as usize))
                .max()
                .unwrap_or(0)
        };
        let nearest_key = kd.iter().cloned().fold(f32::INFINITY, f32::min).sqrt();
        let best = truth
            .matches
            .first()
            .and_then(|m| index.item_of(m.gid))
            .unwrap() as usize;
        println!(
            "{}:{} d10 {:.3} | deepest of top 10 by key {} flat48 {} aligned {} hip-turned chords {} | best: key dist {:.3} (nearest key {:.3}), flat48 {:.3}",
            sq.clip.path.file_name().unwrap().to_string_lossy(),
            sq.frame,
            truth.matches.last().map_or(0.0, |m| m.distance),
            deepest(&kd),
            deepest(&fd),
            deepest(&ad),
            deepest(&td),
            kd[best].sqrt(),
            nearest_key,
            fd[best].sqrt(),
        );
    }
}
