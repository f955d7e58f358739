//! Prototype of a candidate source for queries of skeletons not in the
//! store: an inverted file (k-means cells, scanned nearest cell first) over
//! (a) the 12-number keys, (b) the 48 turned, weighted coordinates the keys
//! project, (c) cells of the keys probed and ranked by the 48 coordinates.
//! For 40 such speed queries, how many of the exhaustive scan's top 10 are
//! among the top `n` of `scan` items scanned, and the time (f32, no SIMD
//! tuning: an upper bound on a real implementation's cost).
//!
//! cargo run --release --example ivf_proto -- STORE.redb [CELLS]
use posedb::advanced::Internals;
use posedb::db::PoseDb;
use posedb::index::hip_flat;
use posedb::query::{QueryPose, SearchOptions};
use rayon::prelude::*;
use std::path::Path;
use std::time::Instant;

fn d2(a: &[f32], b: &[f32]) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

struct Ivf {
    dim: usize,
    cents: Vec<f32>,
    lists: Vec<Vec<u32>>,
}

fn kmeans(data: &[f32], dim: usize, c: usize, iters: usize) -> Ivf {
    let n = data.len() / dim;
    let step = (n / (c * 40)).max(1);
    let sample: Vec<usize> = (0..n).step_by(step).collect();
    let mut cents: Vec<f32> = (0..c)
        .flat_map(|j| data[sample[j * sample.len() / c] * dim..][..dim].to_vec())
        .collect();
    let assign = |cents: &[f32], idx: &[usize]| -> Vec<u32> {
        idx.par_iter()
            .map(|&i| {
                let x = &data[i * dim..][..dim];
                let mut best = (f32::INFINITY, 0u32);
                for j in 0..c {
                    let d = d2(x, &cents[j * dim..][..dim]);
                    if d < best.0 {
                        best = (d, j as u32);
                    }
                }
                best.1
            })
            .collect()
    };
    for _ in 0..iters {
        let a = assign(&cents, &sample);
        let mut sum = vec![0.0f64; c * dim];
        let mut cnt = vec![0usize; c];
        for (&i, &j) in sample.iter().zip(&a) {
            cnt[j as usize] += 1;
            for k in 0..dim {
                sum[j as usize * dim + k] += data[i * dim + k] as f64;
            }
        }
        for j in 0..c {
            if cnt[j] > 0 {
                for k in 0..dim {
                    cents[j * dim + k] = (sum[j * dim + k] / cnt[j] as f64) as f32;
                }
            }
        }
    }
    let all: Vec<usize> = (0..n).collect();
    let a = assign(&cents, &all);
    let mut lists = vec![Vec::new(); c];
    for (i, &j) in a.iter().enumerate() {
        lists[j as usize].push(i as u32);
    }
    Ivf { dim, cents, lists }
}

impl Ivf {
    /// The `n` nearest items found scanning cells until `scan` items.
    fn nearest(&self, data: &[f32], q: &[f32], n: usize, scan: usize) -> Vec<u32> {
        let dim = self.dim;
        let mut cells: Vec<(f32, usize)> = (0..self.lists.len())
            .map(|j| (d2(q, &self.cents[j * dim..][..dim]), j))
            .collect();
        cells.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut got: Vec<(f32, u32)> = Vec::new();
        for &(_, j) in &cells {
            for &i in &self.lists[j] {
                got.push((d2(q, &data[i as usize * dim..][..dim]), i));
            }
            if got.len() >= scan {
                break;
            }
        }
        let m = n.min(got.len());
        got.select_nth_unstable_by(m.saturating_sub(1), |a, b| a.0.total_cmp(&b.0));
        got.truncate(m);
        got.into_iter().map(|x| x.1).collect()
    }
}

fn main() {
    let store = std::env::args().nth(1).expect("STORE.redb");
    let c: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1024);
    let db = PoseDb::open_read_only(Path::new(&store)).expect("store");
    let snap = db.snapshot().expect("snapshot");
    let index = db.index_for(&snap).expect("index");
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    let dirs: Vec<_> = (0..index.len() as u32)
        .into_par_iter()
        .map(|it| index.directions(it))
        .collect();
    let keys: Vec<f32> = dirs.par_iter().flat_map_iter(|d| index.key_of(d)).collect();
    let flats: Vec<f32> = dirs.par_iter().flat_map_iter(hip_flat).collect();
    let exact = SearchOptions {
        exact: true,
        ..Default::default()
    };
    let queries = posedb::eval::speed_queries(&srcs, 200, 1 ^ posedb::eval::SPEED_SEED);
    let held: Vec<_> = queries.iter().filter(|q| q.held_out).take(40).collect();
    let truths: Vec<Vec<u32>> = held
        .iter()
        .map(|sq| {
            let pose = QueryPose::of_frame(sq.clip, sq.frame);
            let t = posedb::query::search(&snap, None, &pose, &exact).expect("scan");
            t.matches
                .iter()
                .filter_map(|m| index.item_of(m.gid))
                .collect()
        })
        .collect();
    {
        let t = Instant::now();
        let ivf = kmeans(&keys, 12, c, 8);
        // Each cell's mean in the 48 coordinates.
        let mut cents48 = vec![0.0f32; c * 48];
        for (j, l) in ivf.lists.iter().enumerate() {
            for &i in l {
                for k in 0..48 {
                    cents48[j * 48 + k] += flats[i as usize * 48 + k] / l.len() as f32;
                }
            }
        }
        let hy = Ivf {
            dim: 48,
            cents: cents48,
            lists: ivf.lists,
        };
        println!(
            "hybrid: {c} cells built in {:.1} s",
            t.elapsed().as_secs_f64()
        );
        let grid = [
            (400, 10_000),
            (800, 20_000),
            (1600, 20_000),
            (800, 50_000),
            (1600, 50_000),
            (3200, 100_000),
        ];
        let query = |p: &QueryPose| hip_flat(p.directions()).to_vec();
        report(&hy, &flats, &grid, &held, &truths, &query);
    }
    for (name, data, dim) in [("key12", &keys, 12usize), ("flat48", &flats, 48)] {
        let t = Instant::now();
        let ivf = kmeans(data, dim, c, 8);
        println!(
            "{name}: {c} cells built in {:.1} s",
            t.elapsed().as_secs_f64()
        );
        let grid = [
            (400, 20_000),
            (800, 20_000),
            (800, 50_000),
            (1600, 50_000),
            (3200, 100_000),
            (6400, 100_000),
        ];
        let query = |p: &QueryPose| -> Vec<f32> {
            if dim == 12 {
                index.key_of(p.directions()).to_vec()
            } else {
                hip_flat(p.directions()).to_vec()
            }
        };
        report(&ivf, data, &grid, &held, &truths, &query);
    }
}

/// For each (n, scan) of `grid`: the share of the exact answers among the
/// top n of `scan` items scanned, and the median time.
fn report(
    ivf: &Ivf,
    data: &[f32],
    grid: &[(usize, usize)],
    held: &[&posedb::eval::SpeedQuery<'_>],
    truths: &[Vec<u32>],
    query: &dyn Fn(&QueryPose) -> Vec<f32>,
) {
    for &(n, scan) in grid {
        let (mut hits, mut total, mut ms) = (0, 0, Vec::new());
        for (sq, truth) in held.iter().zip(truths) {
            let q = query(&QueryPose::of_frame(sq.clip, sq.frame));
            let t = Instant::now();
            let got = ivf.nearest(data, &q, n, scan);
            ms.push(t.elapsed().as_secs_f64() * 1e3);
            hits += truth.iter().filter(|i| got.contains(i)).count();
            total += truth.len();
        }
        ms.sort_by(f64::total_cmp);
        println!(
            "  top {n} of {scan} scanned: exact answers among them {:.3}, median {:.2} ms",
            hits as f64 / total as f64,
            ms[ms.len() / 2]
        );
    }
}
