//! How deep in key order the exact top 10 lies: for queries against a grown
//! store, the rank (by key distance) of the worst of the exhaustive scan's
//! 10 answers, for several keys (PCA of 8 to 24 dimensions, L2 or L1, and
//! L1 over all 114 coordinates). A key that ranks the true answers shallow
//! lets the kd-tree stop early. Run `cargo bench --bench eval` first (it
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
    let variants: Vec<(&str, usize, bool)> = vec![
        ("pca12 L2", 12, false),
        ("pca12 L1", 12, true),
        ("pca8 L2", 8, false),
        ("pca16 L2", 16, false),
        ("pca24 L2", 24, false),
        ("pca16 L1", 16, true),
        ("pca24 L1", 24, true),
        ("flat L1", 0, true),
    ];
    let mut need: Vec<Vec<usize>> = vec![Vec::new(); variants.len()];
    for q in 0..nq {
        let pool = if q % 2 == 1 { &hc } else { &sc };
        let c = &pool[(rng.next_u64() % pool.len() as u64) as usize];
        let f = (rng.next_u64() % c.frame_count() as u64) as usize;
        let pose = QueryPose::new(&c.describer.directions(&c.positions(f)));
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
        for (vi, &(_, dims, l1)) in variants.iter().enumerate() {
            let project = |x: &[f32; 114]| -> Vec<f32> {
                if dims == 0 {
                    return x.to_vec();
                }
                (0..dims)
                    .map(|j| (0..114).map(|i| full.1[j][i] * (x[i] - full.0[i])).sum())
                    .collect()
            };
            let qk = project(&qf);
            let d: Vec<f32> = flats
                .par_iter()
                .map(|x| {
                    let k = project(x);
                    k.iter()
                        .zip(&qk)
                        .map(|(a, b)| if l1 { (a - b).abs() } else { (a - b) * (a - b) })
                        .sum()
                })
                .collect();
            let worst = tgids
                .iter()
                .map(|g| {
                    let i = gids.binary_search(g).unwrap();
                    d.iter().filter(|&&x| x < d[i]).count()
                })
                .max()
                .unwrap();
            need[vi].push(worst);
            line += &format!(" {worst}");
        }
        println!("{line}");
    }
    for (vi, v) in variants.iter().enumerate() {
        let mut x = need[vi].clone();
        x.sort();
        println!(
            "{:10} median {} p90 {} max {}",
            v.0,
            x[x.len() / 2],
            x[x.len() * 9 / 10],
            x[x.len() - 1]
        );
    }
}

fn full_pca(flats: &[[f32; 114]]) -> (Vec<f32>, Vec<Vec<f32>>) {
    let v: Vec<posedb::index::Flat> = flats.to_vec();
    let p = Projection::fit_rows(&v, 24);
    let rows = p.basis.chunks(114).map(|r| r.to_vec()).collect();
    (p.mean, rows)
}
