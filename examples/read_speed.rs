//! Read speed per format: each file read and turned into its takes (BVH
//! channels) repeatedly for about a second; frames per second and MB/s
//! (median of 5 rounds).
//!
//! cargo run --release --example read_speed -- FILE...
use posedb::format::MotionBytes;
use std::path::Path;
use std::time::Instant;

fn main() {
    for a in std::env::args().skip(1) {
        let p = Path::new(&a);
        let mut rates = Vec::new();
        let mut size = 0;
        let mut frames = 0;
        for _ in 0..5 {
            let t = Instant::now();
            let mut n = 0u64;
            while t.elapsed().as_secs_f64() < 0.2 {
                let m = MotionBytes::read(p).expect("readable");
                size = m.bytes.len();
                let takes = m.takes().expect("parsed");
                frames = takes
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
        println!(
            "{a}: {frames} frames, {:.0} frames/s, {:.1} MB/s",
            per_s * frames as f64,
            per_s * size as f64 / 1e6
        );
    }
}
