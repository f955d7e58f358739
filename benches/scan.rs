//! The far queries' cell scan (`posedb::index::cells`): the mean chord of
//! a query to every frame's code, lowest over the query's four lines (the
//! scan's), per code, and at the middle turn and the own hip line alone
//! (the first pass of the scan before 2026-12-25, third session); and a
//! far query's whole cell scan on every core, which keeps the best `n` of
//! its scores (here with no runs it could skip). The codes are the shipped
//! fixtures' frames, repeated (each repeat jittered) to 150,000 (a far
//! query's scan at 1M frames: `query::FAR_SCAN_CELLS` cells of about
//! 1,000 frames).
//!
//! cargo bench --bench scan

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use glam::Vec3;
use posedb::clip::Clip;
use posedb::descriptor::{Directions, base_weights};
use posedb::index::cells::{CENTRE, CODE_BYTES, Cells, ChordQuery, encode_code, nearest_in_order};
use std::hint::black_box;
use std::path::Path;

/// Frames scanned per far query at 1M frames.
const SCANNED: usize = 150_000;

fn poses() -> Vec<Directions> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    ["cmu_12_01_walk.bvh", "asf_dance.bvh", "fair_dab_zup.bvh"]
        .iter()
        .flat_map(|name| {
            let clip = Clip::open(&dir.join(name)).unwrap();
            (0..clip.frame_count())
                .map(|f| clip.directions(f))
                .collect::<Vec<_>>()
        })
        .collect()
}

/// A code scan: scores of consecutive codes, appended.
type Kernel = fn(&ChordQuery, &[u8], &mut Vec<f32>);

fn scan(c: &mut Criterion) {
    let poses = poses();
    // Each repeat jittered (every direction moved by up to about 0.05), so
    // that codes and scores are not repeated as in no real store.
    let mut seed = 1u64;
    let mut jitter = move || {
        seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((seed >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.06
    };
    let codes: Vec<u8> = poses
        .iter()
        .cycle()
        .take(SCANNED)
        .flat_map(|d| {
            let moved: Directions = d.map(|v| {
                if v == Vec3::ZERO {
                    v
                } else {
                    (v + Vec3::new(jitter(), jitter(), jitter())).normalize()
                }
            });
            encode_code(&moved)
        })
        .collect();
    let w = base_weights();
    // A query from another clip than most codes'.
    let q = ChordQuery::new(&poses[poses.len() / 2], &w);
    let mut g = c.benchmark_group("scan");
    g.throughput(Throughput::Elements(SCANNED as u64));
    let kernels: [(&str, Kernel); 2] = [
        ("mean chord, every line, one core", ChordQuery::score_run),
        (
            "mean chord, middle turn and own line, one core",
            ChordQuery::score_run_at_hip,
        ),
    ];
    for (name, kernel) in kernels {
        g.bench_function(name, |b| {
            let mut out = Vec::with_capacity(SCANNED);
            b.iter(|| {
                out.clear();
                kernel(&q, black_box(&codes), &mut out);
                out.len()
            })
        });
    }
    // The same codes as 150 cells of 1,000, in a shuffled order, scanned
    // on every core for the best 6,400 (`query::FAR_MAX_CANDIDATES`).
    // Cells of no runs the first pass could skip: the scan of every code.
    let cells = Cells::unarranged(
        vec![0.0; 150 * CENTRE],
        (0..=150u32).map(|c| c * 1_000).collect(),
    );
    let order: Vec<u32> = (0..150u32).map(|c| (c * 7) % 150).collect();
    g.bench_function("cell scan, best 6,400, all cores", |b| {
        b.iter(|| {
            nearest_in_order(&q, &cells, black_box(&codes), &[], &order, SCANNED, 6_400).len()
        })
    });
    g.finish();
    assert_eq!(codes.len(), SCANNED * CODE_BYTES);
}

criterion_group!(benches, scan);
criterion_main!(benches);
