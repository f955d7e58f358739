//! The canonical bone lengths of the descriptor (`descriptor::LAYOUT`'s
//! weights): for each distinct rig among the files given (by joint count and
//! root name), the median over its frames of each landmark bone's length as
//! a share of the body size; then the median over the rigs.
//!
//! cargo run --release --example bone_fractions -- $(find ../shared/data/bvh -name '*.bvh')
use posedb::clip::Clip;
use posedb::descriptor::{DIRECTIONS, LAYOUT};
use std::collections::BTreeMap;

fn median(v: &mut [f32]) -> f32 {
    v.sort_by(f32::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let mut rigs: BTreeMap<String, [f32; DIRECTIONS]> = BTreeMap::new();
    for a in std::env::args().skip(1) {
        let Ok(c) = Clip::open(std::path::Path::new(&a)) else {
            continue;
        };
        let key = format!(
            "{}-{}",
            c.bvh.hierarchy.nodes.len(),
            c.bvh.hierarchy.nodes[0].name
        );
        if c.frame_count() < 10 || rigs.contains_key(&key) {
            continue;
        }
        let mut per: Vec<Vec<f32>> = vec![Vec::new(); DIRECTIONS];
        for f in (0..c.frame_count()).step_by(c.frame_count().div_ceil(50)) {
            for (k, x) in c
                .describer
                .bone_fractions(&c.positions(f))
                .iter()
                .enumerate()
            {
                per[k].push(*x);
            }
        }
        rigs.insert(key, std::array::from_fn(|k| median(&mut per[k])));
    }
    println!("{} rigs", rigs.len());
    for (k, s) in LAYOUT.iter().enumerate() {
        let mut v: Vec<f32> = rigs.values().map(|r| r[k]).filter(|x| *x > 0.0).collect();
        if v.is_empty() {
            continue;
        }
        let (lo, hi) = (
            v.iter().copied().fold(f32::INFINITY, f32::min),
            v.iter().copied().fold(0.0, f32::max),
        );
        println!(
            "{:>14} {:>10}: median {:.3} (min {:.3}, max {:.3}, {} rigs)",
            s.bone.name(),
            s.group.name(),
            median(&mut v),
            lo,
            hi,
            v.len()
        );
    }
}
