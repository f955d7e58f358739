//! The largest relative spread of a bone's length over the analysis's
//! sampled frames, per file (bones longer than 2% of the skeleton's extent,
//! subtrees of at most a quarter of the nodes).
use posedb::clip::Clip;
fn main() {
    let mut all = Vec::new();
    for a in std::env::args().skip(1) {
        let Ok(c) = Clip::open(std::path::Path::new(&a)) else {
            continue;
        };
        let h = &c.bvh.hierarchy;
        let n = c.frame_count();
        let frames: Vec<usize> = (0..n.min(64))
            .map(|s| {
                if n <= 1 {
                    0
                } else {
                    s * (n - 1) / (n.min(64) - 1).max(1)
                }
            })
            .collect();
        let pos: Vec<Vec<glam::Vec3>> = frames.iter().map(|&f| c.positions(f)).collect();
        let (lo, hi) = pos[0].iter().fold(
            (glam::Vec3::splat(f32::MAX), glam::Vec3::splat(f32::MIN)),
            |(a, b), p| (a.min(*p), b.max(*p)),
        );
        let ext = (hi - lo).length();
        let mut sub = vec![1usize; h.nodes.len()];
        for i in (0..h.nodes.len()).rev() {
            if let Some(p) = h.nodes[i].parent {
                sub[p] += sub[i];
            }
        }
        let mut worst = (0.0f32, String::new(), 0.0f32);
        for (i, node) in h.nodes.iter().enumerate() {
            let Some(p) = node.parent else { continue };
            if sub[i] as f32 > 0.25 * h.nodes.len() as f32 {
                continue;
            }
            let l: Vec<f32> = pos.iter().map(|s| s[i].distance(s[p])).collect();
            let (mn, mx) = l
                .iter()
                .fold((f32::MAX, 0.0f32), |(a, b), &x| (a.min(x), b.max(x)));
            let mut sl = l.clone();
            sl.sort_by(f32::total_cmp);
            let med = sl[sl.len() / 2];
            if med > 0.02 * ext && (mx - mn) / med > worst.0 {
                worst = ((mx - mn) / med, node.name.clone(), (mx - mn) / ext);
            }
        }
        all.push((worst.0, a.clone(), worst.1.clone(), worst.2));
    }
    all.sort_by(|a, b| b.0.total_cmp(&a.0));
    for r in all.iter().take(8) {
        println!("{:.4} (travel {:.4} of extent) {} {}", r.0, r.3, r.2, r.1);
    }
}
