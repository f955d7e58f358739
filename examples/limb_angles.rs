//! Per node of each arm and leg chain: the bend angle's range over the
//! frames (degrees) and the bone length before it, to see which joints
//! articulate: cargo run --release --example limb_angles -- FILE...
use posedb::clip::Clip;
use std::path::Path;
fn main() {
    for a in std::env::args().skip(1) {
        let c = Clip::open(Path::new(&a)).unwrap();
        println!("== {a}");
        let h = &c.bvh.hierarchy;
        let pos: Vec<Vec<glam::Vec3>> = (0..c.frame_count())
            .step_by(c.frame_count().div_ceil(64))
            .map(|f| c.positions(f))
            .collect();
        for g in [0usize, 2] {
            let chain = &c.analysis.chains[g];
            let mut line = Vec::new();
            for k in 1..chain.len() - 1 {
                let (p, v, n) = (chain[k - 1], chain[k], chain[k + 1]);
                let (mut lo, mut hi) = (f32::MAX, 0.0f32);
                for s in &pos {
                    let (x, y) = (
                        (s[v] - s[p]).normalize_or_zero(),
                        (s[n] - s[v]).normalize_or_zero(),
                    );
                    if x == glam::Vec3::ZERO || y == glam::Vec3::ZERO {
                        continue;
                    }
                    let ang = x.dot(y).clamp(-1.0, 1.0).acos().to_degrees();
                    lo = lo.min(ang);
                    hi = hi.max(ang);
                }
                let len = pos[0][v].distance(pos[0][p]) / c.analysis.size;
                line.push(format!(
                    "{}[{:.2}] {:.0}-{:.0}",
                    h.nodes[v].name, len, lo, hi
                ));
            }
            println!("  {}", line.join(" | "));
        }
    }
}
