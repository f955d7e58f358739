//! Whether the triangle inequality could skip codes in the far scan's
//! first pass, measured before building it. Per direction, the chord from
//! the query to a code is at least the chord from the query to the code's
//! cell centre less the chord from the centre to the code, so a code's
//! mean chord at the hip turn is at least its centre's (over the code's
//! directions) less its own mean chord to the centre, `r`. With a cell's
//! codes stored by `r`, the codes that bound says cannot reach the first
//! pass's bar would be a run of the cell, skipped whole.
//!
//! For queries of skeletons not in the store, over the frames the search's
//! cell scan covers: how many codes the bound skips against the bar the
//! first pass ends with (the 25,600th lowest at the hip turn) and against
//! the bar of the nearest cells holding 25,600 codes (what a scan could
//! know before the rest); and whether the bound ever exceeds a code's
//! score (it must not).
//!
//! cargo run --release --example ring_bound -- STORE.redb [QUERIES [SEED]]
use posedb::advanced::Internals;
use posedb::align::direction_weights;
use posedb::db::PoseDb;
use posedb::descriptor::DIRECTIONS;
use posedb::index::cells::{CODE_BYTES, ChordQuery, hip_turned, pattern_of, radius};
use posedb::query::{FAR_MAX_CANDIDATES, QueryPose};
use std::path::Path;

#[path = "common/far_truth.rs"]
#[allow(dead_code)]
mod far_truth;
use far_truth::far_scan;

/// The first pass's keep when this was measured: 4 times the items asked
/// for (`cells::HIP_PASS_FACTOR`, gone since the scan scores every line
/// at once).
const HIP_PASS_FACTOR: usize = 4;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let store = args.get(1).expect("STORE.redb");
    let n: usize = args.get(2).map_or(40, |s| s.parse().expect("QUERIES"));
    let seed: u64 = args.get(3).map_or(7, |s| s.parse().expect("SEED"));
    let db = PoseDb::open_read_only(Path::new(store)).expect("store");
    let snap = db.snapshot().expect("snapshot");
    let index = db.index_for(&snap).expect("index");
    let w = direction_weights(&Default::default());
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    let queries = posedb::eval::speed_queries(&srcs, 2 * n, seed ^ posedb::eval::SPEED_SEED);
    let scan = far_scan(index.as_ref());
    let keep = HIP_PASS_FACTOR * FAR_MAX_CANDIDATES;
    let (cells, codes) = (index.cells(), index.codes());
    let at =
        |it: usize, j: usize, k: usize| codes[it * CODE_BYTES + j * DIRECTIONS + k] as i8 as f32;
    // Each item's mean chord to its cell's centre, in code units, with
    // the default weights over its own directions.
    let mut r = vec![0.0f32; index.len()];
    let code = |it: usize| &codes[it * CODE_BYTES..][..CODE_BYTES];
    let full: Vec<bool> = (0..index.len())
        .map(|it| pattern_of(code(it)) == (1 << DIRECTIONS) - 1)
        .collect();
    println!(
        "codes with every direction: {:.2}%",
        100.0 * full.iter().filter(|&&f| f).count() as f64 / full.len() as f64
    );
    for c in 0..cells.len() {
        for it in cells.items(c) {
            r[it] = radius(code(it), cells.centre(c));
        }
    }
    let (mut total, mut skip_final, mut skip_early, mut cell_skip, mut broken) = (0, 0, 0, 0, 0);
    let mut asked = 0;
    const TOPS: [usize; 3] = [1_000, 6_400, 25_600];
    let mut prog_skip = [0usize; 3];
    let mut broken3 = 0;
    for sq in queries.iter().filter(|q| q.held_out).take(n) {
        asked += 1;
        let pose = QueryPose::of_frame(sq.clip, sq.frame);
        let d = pose.directions();
        let cq = ChordQuery::new(d, &w);
        let order = cq.cell_order(cells);
        let t = hip_turned(d);
        let qv: Vec<[f32; 3]> = t
            .iter()
            .map(|v| [v.x * 127.0, v.y * 127.0, v.z * 127.0])
            .collect();
        let wq: Vec<f32> = (0..DIRECTIONS)
            .map(|k| if d[k] == glam::Vec3::ZERO { 0.0 } else { w[k] })
            .collect();
        // The scanned cells, as the search takes them.
        let mut taken = Vec::new();
        let mut held = 0;
        for &c in &order {
            if held >= scan {
                break;
            }
            held += cells.items(c as usize).len();
            taken.push(c as usize);
        }
        // Per item: its score at the hip turn and its bound.
        let mut scored: Vec<(usize, f32, f32)> = Vec::new();
        let mut items3: Vec<usize> = Vec::new();
        for &c in &taken {
            let m = cells.centre(c);
            for it in cells.items(c) {
                let s = cq.score_at_hip(&codes[it * CODE_BYTES..][..CODE_BYTES]);
                let (mut num, mut den) = (0.0f32, 0.0f32);
                for k in 0..DIRECTIONS {
                    let v = [at(it, 0, k), at(it, 1, k), at(it, 2, k)];
                    if v == [0.0; 3] || wq[k] == 0.0 {
                        continue;
                    }
                    let b: f32 = (0..3)
                        .map(|j| (qv[k][j] - m[j * DIRECTIONS + k] * 127.0).powi(2))
                        .sum();
                    num += wq[k] * b.sqrt();
                    den += wq[k];
                }
                let centre = if den > 0.0 { num / den / 127.0 } else { 0.0 };
                let bound = centre - r[it] / 127.0;
                if bound > s + 1e-4 {
                    broken += 1;
                }
                scored.push((c, s, bound));
                items3.push(it);
            }
        }
        // Progressive, at every turn: cells in order, the best `top` so
        // far kept, a code skipped when its bound (the centre's score at
        // its best turn less r) is above the current bar.
        for (slot, &top) in TOPS.iter().enumerate() {
            let mut kept: Vec<f32> = Vec::new();
            let mut bar = f32::INFINITY;
            let mut i = 0;
            let mut done = 0;
            while i < scored.len() {
                let c = scored[i].0;
                let m = cells.centre(c);
                let cs = cq.score_centre(m);
                while i < scored.len() && scored[i].0 == c {
                    let it = items3[i];
                    let bound = cs - r[it] / 127.0;
                    if bound > bar && full[it] {
                        prog_skip[slot] += 1;
                    } else {
                        let s3 = cq.score(&codes[it * CODE_BYTES..][..CODE_BYTES]);
                        if full[it] && s3 + 1e-4 < bound {
                            broken3 += 1;
                        }
                        kept.push(s3);
                    }
                    i += 1;
                }
                done += 1;
                if kept.len() >= 2 * top {
                    kept.select_nth_unstable_by(top - 1, f32::total_cmp);
                    kept.truncate(top);
                    bar = kept[top - 1];
                } else if kept.len() >= top && done % 4 == 0 {
                    let mut t = kept.clone();
                    bar = *t.select_nth_unstable_by(top - 1, f32::total_cmp).1;
                }
            }
        }
        let mut s: Vec<f32> = scored.iter().map(|x| x.1).collect();
        let k = keep.min(s.len()) - 1;
        let bar = *s.select_nth_unstable_by(k, f32::total_cmp).1;
        // The early bar: the nearest cells' own 25,600th.
        let mut early: Vec<f32> = Vec::new();
        let mut j = 0;
        while early.len() < keep && j < scored.len() {
            let c = scored[j].0;
            while j < scored.len() && scored[j].0 == c {
                early.push(scored[j].1);
                j += 1;
            }
        }
        let e = keep.min(early.len()) - 1;
        let ebar = *early.select_nth_unstable_by(e, f32::total_cmp).1;
        total += scored.len();
        skip_final += scored.iter().filter(|x| x.2 > bar).count();
        skip_early += scored[j..].iter().filter(|x| x.2 > ebar).count();
        // Whole cells by their least bound.
        for &c in &taken {
            let least = scored
                .iter()
                .filter(|x| x.0 == c)
                .map(|x| x.2)
                .fold(f32::INFINITY, f32::min);
            if least > ebar {
                cell_skip += cells.items(c).len();
            }
        }
    }
    println!(
        "{} frames, {asked} far queries (seed {seed}), {} codes scanned in all; bound above a score: {broken}",
        index.len(),
        total
    );
    for (t, k) in TOPS.iter().zip(prog_skip) {
        println!(
            "progressive at every turn, best {t}: skipped {:.1}% (bound above a score: {broken3})",
            100.0 * k as f64 / total as f64
        );
    }
    println!(
        "skipped against the final bar {:.1}%, against the early bar (after the first {keep}) {:.1}%, whole cells {:.1}%",
        100.0 * skip_final as f64 / total as f64,
        100.0 * skip_early as f64 / total as f64,
        100.0 * cell_skip as f64 / total as f64
    );
}
