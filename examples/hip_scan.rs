//! Prototype of the candidate source for queries of skeletons not in the
//! store that `far_depth` points to: every stored frame as 8-bit codes of
//! its directions turned to its hip line, scanned with the weighted sum of
//! chords against the query turned the same way (no alignment search).
//! For speed queries of each half: the share of the exhaustive scan's top
//! 10 among the first `n` frames of that scan, and its cost (every frame
//! scanned, one thread and all threads). An inverted file would scan a
//! share of the frames; this measures the ranking and the cost per frame.
//!
//! cargo run --release --example hip_scan -- STORE.redb [QUERIES_PER_HALF]
use posedb::advanced::Internals;
use posedb::align::direction_weights;
use posedb::db::PoseDb;
use posedb::descriptor::{DIRECTIONS, Directions};
use posedb::index::cells::hip_turned;
use posedb::query::{QueryPose, SearchOptions};
use rayon::prelude::*;
use std::path::Path;
use std::time::Instant;

/// Bytes of one frame's codes.
const CODE: usize = 3 * DIRECTIONS;

fn encode(d: &Directions) -> [i8; CODE] {
    let t = hip_turned(d);
    let mut out = [0i8; CODE];
    for (k, v) in t.iter().enumerate() {
        for (j, x) in v.to_array().into_iter().enumerate() {
            out[3 * k + j] = (x * 127.0).round().clamp(-127.0, 127.0) as i8;
        }
    }
    out
}

/// The weighted sum of chords of a query (turned, scaled by 127) against
/// one frame's codes; a direction missing on either side does not count
/// (its weight is 0 in `w` for the query; a stored one is all zeros).
fn score(q: &[f32; CODE], w: &[f32; DIRECTIONS], c: &[i8]) -> f32 {
    let mut s = 0.0f32;
    for k in 0..DIRECTIONS {
        let (x, y, z) = (c[3 * k] as f32, c[3 * k + 1] as f32, c[3 * k + 2] as f32);
        let present = if x == 0.0 && y == 0.0 && z == 0.0 {
            0.0
        } else {
            1.0
        };
        let (dx, dy, dz) = (q[3 * k] - x, q[3 * k + 1] - y, q[3 * k + 2] - z);
        s += present * w[k] * (dx * dx + dy * dy + dz * dz).sqrt();
    }
    s
}

/// Frames per block of the column layout.
const LANES: usize = 16;

/// The codes in blocks of [`LANES`] frames, each block coordinate-major
/// (`[coordinate][lane]`), so that one frame's score is one lane of a
/// vector loop over the block.
fn columns(codes: &[i8]) -> Vec<i8> {
    let n = codes.len() / CODE;
    let blocks = n.div_ceil(LANES);
    let mut out = vec![0i8; blocks * LANES * CODE];
    for i in 0..n {
        let (b, l) = (i / LANES, i % LANES);
        for j in 0..CODE {
            out[b * LANES * CODE + j * LANES + l] = codes[i * CODE + j];
        }
    }
    out
}

/// [`score`] of a block's [`LANES`] frames.
fn score_block(q: &[f32; CODE], w: &[f32; DIRECTIONS], block: &[i8], out: &mut [f32; LANES]) {
    let mut acc = [0.0f32; LANES];
    for k in 0..DIRECTIONS {
        let xs = &block[(3 * k) * LANES..][..LANES];
        let ys = &block[(3 * k + 1) * LANES..][..LANES];
        let zs = &block[(3 * k + 2) * LANES..][..LANES];
        for l in 0..LANES {
            let (x, y, z) = (xs[l] as f32, ys[l] as f32, zs[l] as f32);
            let (dx, dy, dz) = (q[3 * k] - x, q[3 * k + 1] - y, q[3 * k + 2] - z);
            let c = (dx * dx + dy * dy + dz * dz).sqrt();
            let present = (x * x + y * y + z * z) > 0.0;
            acc[l] += if present { w[k] * c } else { 0.0 };
        }
    }
    *out = acc;
}

/// The items of the `n` lowest scores.
fn top(scores: &[f32], n: usize) -> Vec<u32> {
    let mut v: Vec<(f32, u32)> = scores
        .iter()
        .enumerate()
        .map(|(i, &s)| (s, i as u32))
        .collect();
    let m = n.min(v.len());
    v.select_nth_unstable_by(m.saturating_sub(1), |a, b| a.0.total_cmp(&b.0));
    v.truncate(m);
    v.into_iter().map(|x| x.1).collect()
}

fn main() {
    let store = std::env::args().nth(1).expect("STORE.redb");
    let per_half: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(20);
    let db = PoseDb::open_read_only(Path::new(&store)).expect("store");
    let snap = db.snapshot().expect("snapshot");
    let index = db.index_for(&snap).expect("index");
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    let t = Instant::now();
    let codes: Vec<i8> = (0..index.len() as u32)
        .into_par_iter()
        .flat_map_iter(|it| encode(&index.directions(it)))
        .collect();
    println!(
        "{} frames: codes ({} bytes a frame) built in {:.2} s",
        index.len(),
        CODE,
        t.elapsed().as_secs_f64()
    );
    let cols = columns(&codes);
    let wd = direction_weights(&Default::default());
    let exact = SearchOptions {
        exact: true,
        ..Default::default()
    };
    let queries = posedb::eval::speed_queries(&srcs, 4 * per_half, 1 ^ posedb::eval::SPEED_SEED);
    let depths = [50usize, 100, 200, 400, 800];
    for held in [false, true] {
        let mut found = vec![0usize; depths.len()];
        let (mut total, mut one, mut all) = (0usize, Vec::new(), Vec::new());
        let (mut col_one, mut col_all) = (Vec::new(), Vec::new());
        for sq in queries.iter().filter(|q| q.held_out == held).take(per_half) {
            let pose = QueryPose::of_frame(sq.clip, sq.frame);
            let truth: Vec<u32> = posedb::query::search(&snap, None, &pose, &exact)
                .expect("scan")
                .matches
                .iter()
                .filter_map(|m| index.item_of(m.gid))
                .collect();
            let qt = hip_turned(pose.directions());
            let mut q = [0.0f32; CODE];
            let mut w = [0.0f32; DIRECTIONS];
            for k in 0..DIRECTIONS {
                for (j, x) in qt[k].to_array().into_iter().enumerate() {
                    q[3 * k + j] = x * 127.0;
                }
                w[k] = if qt[k] == glam::Vec3::ZERO {
                    0.0
                } else {
                    wd[k]
                };
            }
            let t = Instant::now();
            let scores: Vec<f32> = codes.chunks_exact(CODE).map(|c| score(&q, &w, c)).collect();
            one.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let par: Vec<f32> = codes
                .par_chunks_exact(CODE)
                .map(|c| score(&q, &w, c))
                .collect();
            let ranked = top(&par, *depths.last().expect("depths"));
            all.push(t.elapsed().as_secs_f64() * 1e3);
            assert_eq!(scores, par);
            let block_scores = |b: &[i8]| {
                let mut o = [0.0f32; LANES];
                score_block(&q, &w, b, &mut o);
                o
            };
            let t = Instant::now();
            let by_col: Vec<f32> = cols
                .chunks_exact(LANES * CODE)
                .flat_map(block_scores)
                .collect();
            col_one.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let by_col_par: Vec<f32> = cols
                .par_chunks_exact(LANES * CODE)
                .flat_map_iter(block_scores)
                .collect();
            col_all.push(t.elapsed().as_secs_f64() * 1e3);
            // The column layout scores what the row layout does (up to the
            // order of the additions: the same here, direction by direction).
            for (a, b) in scores.iter().zip(&by_col) {
                assert!((a - b).abs() <= 1e-3 * a.abs().max(1.0), "{a} {b}");
            }
            assert_eq!(by_col, by_col_par);
            for (f, &n) in found.iter_mut().zip(&depths) {
                let mut first = top(&scores, n);
                first.sort_unstable();
                *f += truth
                    .iter()
                    .filter(|i| first.binary_search(i).is_ok())
                    .count();
            }
            std::hint::black_box(ranked);
            total += truth.len();
        }
        for v in [&mut one, &mut all, &mut col_one, &mut col_all] {
            v.sort_by(f64::total_cmp);
        }
        println!(
            "{}: {} queries; scan median {:.1} ms one thread, {:.1} ms all threads (with the top {})",
            if held {
                "skeletons not in the store"
            } else {
                "stored skeletons"
            },
            one.len(),
            one[one.len() / 2],
            all[all.len() / 2],
            depths.last().expect("depths"),
        );
        println!(
            "  columns of {LANES} frames: {:.1} ms one thread, {:.1} ms all threads",
            col_one[col_one.len() / 2],
            col_all[col_all.len() / 2],
        );
        for (f, n) in found.iter().zip(&depths) {
            println!(
                "  exact top 10 among the scan's first {n}: {:.3}",
                *f as f64 / total.max(1) as f64
            );
        }
    }
}
