//! The evaluation's accessory re-rigs (`eval::crossrig::accessory_transforms`)
//! on every source clip of the shared data: how many copies are analysed,
//! and how many of those have the original's limb joints (hips, knees,
//! ankles, shoulders, elbows, wrists, by name), per row.
//!
//! cargo run --release --example accessory_check -- ../shared/data/bvh
use posedb::clip::Clip;
use posedb::eval::crossrig::{accessory_transforms, rerigged};
use std::path::Path;

fn limbs(c: &Clip) -> Vec<String> {
    let m = &c.analysis.landmarks;
    [m.hips, m.knees, m.ankles, m.shoulders, m.elbows, m.wrists]
        .iter()
        .flatten()
        .map(|&i| c.bvh.hierarchy.nodes[i].name.clone())
        .collect()
}

fn main() {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or("../shared/data/bvh".into());
    let (srcs, _) = posedb::eval::sources(Path::new(&dir));
    for (row, steps) in accessory_transforms() {
        let (mut analysed, mut right) = (0, 0);
        let mut wrong: Vec<String> = Vec::new();
        for s in &srcs {
            if let Ok(copy) = rerigged(&s.clip, &steps) {
                analysed += 1;
                if limbs(&copy) == limbs(&s.clip) {
                    right += 1;
                } else {
                    wrong.push(s.clip.path.display().to_string());
                }
            }
        }
        println!(
            "{row}: {} clips, {analysed} analysed, {right} with the original's limb joints",
            srcs.len()
        );
        for w in wrong.iter().take(5) {
            println!("  wrong: {w}");
        }
    }
}
