//! The evaluation's accessory re-rigs (`eval::crossrig::accessory_transforms`)
//! on every source clip of the shared data: how many copies are analysed,
//! and how many of those have the original's limb joints (hips, knees,
//! ankles, shoulders, elbows, wrists, by name), per row.
//!
//! cargo run --release --example accessory_check -- ../shared/data/bvh
use posedb::eval::crossrig::{accessory_transforms, limb_joint_names, rerigged};
use std::path::Path;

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
                if limb_joint_names(&copy) == limb_joint_names(&s.clip) {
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
