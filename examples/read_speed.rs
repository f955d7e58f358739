//! Read speed per format: each file read and turned into its takes (BVH
//! channels) repeatedly for about a second; frames per second and MB/s
//! (median of 5 rounds). An FBX file is also read with every stack
//! evaluated by ufbx frame by frame (`format::fbx::takes_evaluated`, the
//! bake's oracle and the reader before 2026-12-21), in the same run.
//!
//! cargo run --release --example read_speed -- FILE...
use posedb::format::{MotionBytes, Takes};
use std::path::Path;
use std::time::Instant;

/// Frames per second and MB/s of `read` on `p`: the median of 5 rounds of
/// about 0.2 s, each reading the file from disk and turning it into takes.
fn measure(p: &Path, read: &dyn Fn(&MotionBytes) -> Takes) -> (usize, f64, f64) {
    let mut rates = Vec::new();
    let (mut size, mut frames) = (0, 0);
    for _ in 0..5 {
        let t = Instant::now();
        let mut n = 0u64;
        while t.elapsed().as_secs_f64() < 0.2 {
            let m = MotionBytes::read(p).expect("readable");
            size = m.bytes.len();
            frames = read(&m)
                .takes
                .iter()
                .map(|t| t.bvh.motion.frame_count)
                .sum::<usize>();
            n += 1;
        }
        rates.push(n as f64 / t.elapsed().as_secs_f64());
    }
    rates.sort_by(f64::total_cmp);
    let per_s = rates[2];
    (frames, per_s * frames as f64, per_s * size as f64 / 1e6)
}

fn main() {
    for a in std::env::args().skip(1) {
        let p = Path::new(&a);
        let (frames, fps, mbs) = measure(p, &|m| m.takes().expect("parsed"));
        println!("{a}: {frames} frames, {fps:.0} frames/s, {mbs:.1} MB/s");
        if a.to_lowercase().ends_with(".fbx") {
            let (_, fps, mbs) = measure(p, &|m| {
                posedb::format::fbx::takes_evaluated(&m.bytes, p).expect("parsed")
            });
            println!("{a}, evaluated frame by frame: {fps:.0} frames/s, {mbs:.1} MB/s");
        }
    }
}
