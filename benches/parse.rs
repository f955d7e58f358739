//! Parse throughput (MB/s of BVH text), posedb vs the bvh_anim crate, on the
//! shipped fixtures; plus forward kinematics and descriptors per frame, and
//! the skeleton analysis per file (paid once for every file ingested).
//!
//! cargo bench --bench parse

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use posedb::clip::Clip;
use posedb::descriptor::Form;
use std::hint::black_box;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn parse(c: &mut Criterion) {
    let mut g = c.benchmark_group("parse");
    for name in ["cmu_01_01_cgspeed.bvh", "pybvh_test3_fingers.bvh"] {
        let bytes = std::fs::read(fixture(name)).unwrap();
        g.throughput(Throughput::Bytes(bytes.len() as u64));
        g.bench_function(format!("posedb/{name}"), |b| {
            b.iter(|| posedb::format::bvh::parse(black_box(&bytes), Path::new(name)).unwrap())
        });
        // The peer: bvh_anim 0.4 (it cannot read every file; skip those).
        if bvh_anim::from_bytes(&bytes[..]).is_ok() {
            g.bench_function(format!("bvh_anim/{name}"), |b| {
                b.iter(|| bvh_anim::from_bytes(black_box(&bytes[..])).unwrap())
            });
        }
    }
    g.finish();
}

fn describe(c: &mut Criterion) {
    let clip = Clip::open(&fixture("cmu_01_01_cgspeed.bvh")).unwrap();
    let frames = clip.frame_count() as u64;
    let mut g = c.benchmark_group("describe");
    g.throughput(Throughput::Elements(frames));
    g.bench_function("fk+directions/frame (31 joints)", |b| {
        b.iter(|| clip.clouds(black_box(Form::Directions)))
    });
    g.finish();
}

fn analyse(c: &mut Criterion) {
    let mut g = c.benchmark_group("analyse");
    for name in [
        "cmu_01_01_cgspeed.bvh",
        "pybvh_test3_fingers.bvh",
        "fair_dab_zup.bvh",
    ] {
        let bvh = posedb::format::bvh::read_file(&fixture(name)).unwrap();
        let kin = posedb::kinematics::Kinematics::for_motion(&bvh.hierarchy, &bvh.motion);
        g.bench_function(format!("file/{name}"), |b| {
            b.iter(|| posedb::skeleton::analyse_with(black_box(&bvh), &kin).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, parse, describe, analyse);
criterion_main!(benches);
