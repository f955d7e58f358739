//! The numbers behind the analysis's humanoid and left/right thresholds,
//! per file: the mean cosine between pelvis->head and pelvis->feet over the
//! frames (`skeleton::up::OPPOSITE_LEGS_COS`; for a refused file, the
//! analysis's own error), the mean knee flexion (sine of the knee angle,
//! both legs, every frame: `skeleton::sides::KNEE_FLEXION`), the side cue
//! taken, its confidence, and whether the joint names agree.
//!
//! cargo run --release --example side_cues -- $(find ../shared/data/bvh -name '*.bvh')
use posedb::clip::Clip;
use std::path::Path;

fn main() {
    println!(
        "{:<70} {:>8} {:>8} {:>6} {:>6} {:>6} names",
        "file", "legs_cos", "flexion", "cue", "legs", "arms"
    );
    for a in std::env::args().skip(1) {
        let c = match Clip::open(Path::new(&a)) {
            Ok(c) => c,
            Err(e) => {
                println!("{a:<70} refused: {e}");
                continue;
            }
        };
        let an = &c.analysis;
        let l = &an.landmarks;
        let head_tip = *an.chains[posedb::skeleton::Group::Head.index()]
            .last()
            .expect("chain");
        let leg_tips = [0, 1].map(|g| *an.chains[g].last().expect("chain"));
        let (mut cos, mut flex, mut n) = (0.0f64, 0.0f64, 0usize);
        for f in 0..c.frame_count() {
            let p = c.positions(f);
            let s = (p[head_tip] - p[an.pelvis]).normalize_or_zero();
            let feet = (0.5 * (p[leg_tips[0]] + p[leg_tips[1]]) - p[an.pelvis]).normalize_or_zero();
            cos += s.dot(feet) as f64;
            for k in 0..2 {
                let (u, v) = (p[l.knees[k]] - p[l.hips[k]], p[l.ankles[k]] - p[l.knees[k]]);
                let d = u.length() * v.length();
                if d > 0.0 {
                    flex += 0.5 * (u.cross(v).length() / d) as f64;
                }
            }
            n += 1;
        }
        let n = n.max(1) as f64;
        println!(
            "{a:<70} {:>8.3} {:>8.3} {:>6} {:>6.2} {:>6.2} {:?}",
            cos / n,
            flex / n,
            an.sides.cue.name(),
            an.sides.confidence[0],
            an.sides.confidence[1],
            an.sides.names_agree
        );
    }
}
