//! How deep in key order the exact top 10 lies: for queries against a grown
//! store, the rank (by key distance) of the worst of the exhaustive scan's
//! 10 answers, for several keys: the principal axes of the whole pose (12
//! and 24 dimensions), of the lower body (legs and spine) and of the upper
//! body (arms and head) alone, and the union of the two halves (a true
//! answer counts at the better of its two ranks: what a search taking
//! candidates from two trees would need). A key that ranks the true answers
//! shallow lets the kd-tree stop early. Run `cargo bench --bench eval` first (it
//! writes the store), then
//!
//! cargo run --release --example key_depth -- STORE.redb [QUERIES]

use posedb::clip::Clip;
use posedb::db::PoseDb;
use posedb::descriptor::POINTS;
use posedb::index::{Projection, aligned_flat, frame_cloud};
use posedb::query::{QueryPose, SearchOptions};
use posedb::variants::Rng;
use rayon::prelude::*;
use std::path::Path;

fn main() {
    let arg = std::env::args().nth(1).unwrap_or_else(|| {
        eprintln!("usage: key_depth STORE.redb [QUERIES]");
        std::process::exit(2)
    });
    let db_path = Path::new(&arg);
    let db = PoseDb::open_read_only(db_path).unwrap();
    let snap = db.snapshot().unwrap();
    let mapped = posedb::index::load(&posedb::index::index_path(db_path))
        .unwrap()
        .unwrap();
    let proj = mapped.projection().clone();
    let mut flats: Vec<[f32; 114]> = Vec::new();
    let mut gids: Vec<u64> = Vec::new();
    let (mut dirs, mut cloud) = (Vec::with_capacity(POINTS), Vec::with_capacity(POINTS));
    snap.for_each_chunk(|clip, first, bytes| {
        for (k, frame) in bytes
            .chunks_exact(posedb::store::codec::FRAME_BYTES)
            .enumerate()
        {
            frame_cloud(frame, &mut dirs, &mut cloud);
            flats.push(aligned_flat(&cloud, &proj.reference));
            gids.push(clip.record.first_gid + first as u64 + k as u64);
        }
    })
    .unwrap();
    eprintln!("{} flats", flats.len());
    // Full PCA basis from a sample.
    let sample: Vec<[f32; 114]> = flats.iter().step_by(10).copied().collect();
    let full = full_pca(&sample);
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    let (hc, sc): (Vec<_>, Vec<_>) = srcs.into_iter().partition(|s| s.held_out);
    let hc: Vec<Clip> = hc.into_iter().map(|s| s.clip).collect();
    let sc: Vec<Clip> = sc.into_iter().map(|s| s.clip).collect();
    let mut rng = Rng::new(99);
    let nq: usize = std::env::args()
        .nth(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(40);
    // Points of each half (legs 0..16 and spine 32..35; arms 16..32 and
    // head 35..38).
    let lower = |p: usize| p < 16 || (32..35).contains(&p);
    let masked = |keep: &dyn Fn(usize) -> bool| -> Basis {
        let m: Vec<[f32; 114]> = sample
            .iter()
            .map(|f| {
                let mut g = *f;
                for (k, x) in g.iter_mut().enumerate() {
                    if !keep(k / 3) {
                        *x = 0.0;
                    }
                }
                g
            })
            .collect();
        full_pca(&m)
    };
    let low = masked(&lower);
    let up = masked(&|p| !lower(p));
    let keys: Vec<(&str, &Basis, usize)> = vec![
        ("whole pca12", &full, 12),
        ("whole pca24", &full, 24),
        ("lower pca12", &low, 12),
        ("upper pca12", &up, 12),
    ];
    let variants: Vec<&str> = keys
        .iter()
        .map(|k| k.0)
        .chain(["lower+upper", "whole+lower+upper"])
        .collect();
    let mut need: Vec<Vec<usize>> = vec![Vec::new(); variants.len()];
    for q in 0..nq {
        let pool = if q % 2 == 1 { &hc } else { &sc };
        let c = &pool[(rng.next_u64() % pool.len() as u64) as usize];
        let f = (rng.next_u64() % c.frame_count() as u64) as usize;
        let pose = QueryPose::of_frame(c, f);
        let exact = posedb::query::search(
            &snap,
            None,
            &pose,
            &SearchOptions {
                exact: true,
                ..Default::default()
            },
        )
        .unwrap();
        let tgids: Vec<u64> = exact.matches.iter().map(|m| m.gid).collect();
        let qf = aligned_flat(pose.cloud(), &proj.reference);
        let mut line = format!(
            "q{q} {}:{} d10 {:.4}",
            c.path.file_name().unwrap().to_string_lossy(),
            f,
            exact.matches.last().unwrap().distance
        );
        // Per key, the rank of each true answer.
        let mut ranks: Vec<Vec<usize>> = Vec::new();
        for &(_, basis, dims) in &keys {
            let project = |x: &[f32; 114]| -> Vec<f32> {
                (0..dims)
                    .map(|j| (0..114).map(|i| basis.1[j][i] * (x[i] - basis.0[i])).sum())
                    .collect()
            };
            let qk = project(&qf);
            let d: Vec<f32> = flats
                .par_iter()
                .map(|x| {
                    project(x)
                        .iter()
                        .zip(&qk)
                        .map(|(a, b)| (a - b) * (a - b))
                        .sum()
                })
                .collect();
            ranks.push(
                tgids
                    .iter()
                    .map(|g| {
                        let i = gids.binary_search(g).unwrap();
                        d.iter().filter(|&&x| x < d[i]).count()
                    })
                    .collect(),
            );
        }
        let union = |ks: &[usize]| -> usize {
            (0..tgids.len())
                .map(|t| ks.iter().map(|&k| ranks[k][t]).min().unwrap())
                .max()
                .unwrap()
        };
        let worst: Vec<usize> = (0..keys.len())
            .map(|k| union(&[k]))
            .chain([union(&[2, 3]), union(&[0, 2, 3])])
            .collect();
        for (vi, w) in worst.into_iter().enumerate() {
            need[vi].push(w);
            line += &format!(" {w}");
        }
        println!("{line}");
    }
    for (vi, v) in variants.iter().enumerate() {
        let mut x = need[vi].clone();
        x.sort();
        println!(
            "{:18} median {} p90 {} max {}",
            v,
            x[x.len() / 2],
            x[x.len() * 9 / 10],
            x[x.len() - 1]
        );
    }
}

/// A mean and principal axes (rows).
type Basis = (Vec<f32>, Vec<Vec<f32>>);

fn full_pca(flats: &[[f32; 114]]) -> Basis {
    let v: Vec<posedb::index::Flat> = flats.to_vec();
    let p = Projection::fit_rows(&v, 24);
    let rows = p.basis.chunks(114).map(|r| r.to_vec()).collect();
    (p.mean, rows)
}
