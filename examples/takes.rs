//! Lists the animations of a motion file (each a clip when ingested) and
//! prints the joint tree the reader built, with each joint's rest offset
//! length: for looking at a glTF or FBX file the analysis refuses.
//!
//! cargo run --release --example takes -- FILE...
use posedb::format::MotionBytes;
use std::path::Path;

fn main() {
    for a in std::env::args().skip(1) {
        println!("== {a}");
        let takes = match MotionBytes::read(Path::new(&a)).and_then(|m| m.takes()) {
            Ok(t) => t,
            Err(e) => {
                println!("  {e}");
                continue;
            }
        };
        for t in &takes.takes {
            println!(
                "  take `{}`: {} frames, {}",
                t.name, t.bvh.motion.frame_count, t.rate
            );
        }
        for (n, r) in &takes.skipped {
            println!("  skipped `{n}`: {r}");
        }
        if let Some(t) = takes.takes.first() {
            let nodes = &t.bvh.hierarchy.nodes;
            for n in nodes {
                let mut depth = 0;
                let mut p = n.parent;
                while let Some(q) = p {
                    depth += 1;
                    p = nodes[q].parent;
                }
                let len = n.offset.iter().map(|v| v * v).sum::<f64>().sqrt();
                println!("  {:indent$}{} ({len:.3})", "", n.name, indent = 2 * depth);
            }
        }
    }
}
