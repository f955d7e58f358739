//! Applies each re-rig transform of the evaluation (and all at once) to
//! files and reports whether the copy analyses, which branches it ignores,
//! and how far its frames are from the original's (median and largest
//! distance over 30 frames); for a copy whose median is above 0.005, the
//! directions that differ most.
//!
//! cargo run --release --example rerig_check -- FILE... (RERIG_OUT=DIR
//! writes each copy as a BVH file there)
use posedb::align::{direction_weights, distance, yaw};
use posedb::clip::Clip;
use posedb::descriptor::LAYOUT;
use posedb::eval::crossrig::{rerig_transforms, rerigged};
use std::path::Path;

fn main() {
    let w = direction_weights(&Default::default());
    for a in std::env::args().skip(1) {
        let c = Clip::open(Path::new(&a)).expect("a file that analyses");
        println!("== {a}");
        for (row, steps) in rerig_transforms(1) {
            let r = match rerigged(&c, &steps) {
                Ok(r) => r,
                Err(e) => {
                    println!("  {row:<36} FAILED {e}");
                    continue;
                }
            };
            if let Ok(dir) = std::env::var("RERIG_OUT") {
                let stem = Path::new(&a)
                    .file_stem()
                    .expect("a file name")
                    .to_string_lossy();
                let name = row.trim_start_matches("rerig: ").replace(' ', "_");
                let text = posedb::format::bvh::write::to_string(&r.bvh);
                std::fs::write(format!("{dir}/{stem}_{name}.bvh"), text).expect("written");
            }
            let mut d: Vec<f32> = (0..c.frame_count())
                .step_by(c.frame_count().div_ceil(30))
                .map(|f| distance(&c.directions(f), &r.directions(f), &w))
                .collect();
            d.sort_by(f32::total_cmp);
            let ignored: Vec<String> = r
                .analysis
                .ignored
                .iter()
                .map(|i| format!("{} ({})", r.bvh.hierarchy.nodes[i.node].name, i.kind.name()))
                .collect();
            let median = d[d.len() / 2];
            println!(
                "  {row:<36} median {median:.5} max {:.5} sides {} ignored {ignored:?}",
                d[d.len() - 1],
                r.analysis.sides.cue.name()
            );
            if median > 0.005 {
                let f = c.frame_count() / 2;
                let (x, y) = (c.directions(f), r.directions(f));
                let turn = glam::Mat3::from_rotation_y(yaw(&x, &y, &w));
                let mut diffs: Vec<(f32, usize)> = (0..x.len())
                    .map(|k| (x[k].distance(turn * y[k]), k))
                    .collect();
                diffs.sort_by(|p, q| q.0.total_cmp(&p.0));
                let worst: Vec<String> = diffs
                    .iter()
                    .take(3)
                    .map(|&(e, k)| {
                        format!(
                            "{} {} {e:.3}",
                            LAYOUT[k].group.name(),
                            LAYOUT[k].bone.name()
                        )
                    })
                    .collect();
                println!("      most different at frame {f}: {}", worst.join(", "));
            }
        }
    }
}
