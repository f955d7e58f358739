//! Per-slot angles between the same frame of a file and its retargeted copy
//! on another skeleton (eval::crossrig), and both rigs' landmarks.
//! `cargo run --release --example pair_diff -- SOURCE TARGET [OUT.bvh]`
use posedb::clip::Clip;
use posedb::descriptor::LAYOUT;
use std::path::Path;
fn main() {
    let a: Vec<String> = std::env::args().skip(1).collect();
    let (s, t) = (
        Clip::open(Path::new(&a[0])).unwrap(),
        Clip::open(Path::new(&a[1])).unwrap(),
    );
    let c = posedb::eval::crossrig::retargeted(&s, &t, Path::new("copy")).unwrap();
    if let Some(o) = a.get(2) {
        std::fs::write(o, posedb::format::bvh::write::to_string(&c.bvh)).unwrap();
    }
    let w = posedb::align::direction_weights(&Default::default());
    let mut per = vec![Vec::new(); LAYOUT.len()];
    for f in (0..s.frame_count()).step_by(s.frame_count().div_ceil(30)) {
        let (x, y) = (s.directions(f), c.directions(f));
        let th = posedb::align::yaw(&x, &y, &w);
        let r = glam::Mat3::from_rotation_y(th);
        for k in 0..LAYOUT.len() {
            if x[k] != glam::Vec3::ZERO && y[k] != glam::Vec3::ZERO {
                per[k].push(x[k].dot(r * y[k]).clamp(-1.0, 1.0).acos().to_degrees());
            }
        }
    }
    for (k, sl) in LAYOUT.iter().enumerate() {
        let mut v = per[k].clone();
        v.sort_by(f32::total_cmp);
        if !v.is_empty() {
            println!(
                "{:>14} {:>10}: median {:5.1} max {:5.1} deg",
                sl.bone.name(),
                sl.group.name(),
                v[v.len() / 2],
                v[v.len() - 1]
            );
        }
    }
    let n = |cl: &Clip, i: usize| cl.bvh.hierarchy.nodes[i].name.clone();
    for (lab, cl) in [("source", &s), ("copy", &c)] {
        let l = &cl.analysis.landmarks;
        println!(
            "{lab}: hips {:?} knees {:?} ankles {:?} sh {:?} el {:?} wr {:?} skull {} top {} feet {} hands {}",
            l.hips.map(|i| n(cl, i)),
            l.knees.map(|i| n(cl, i)),
            l.ankles.map(|i| n(cl, i)),
            l.shoulders.map(|i| n(cl, i)),
            l.elbows.map(|i| n(cl, i)),
            l.wrists.map(|i| n(cl, i)),
            n(cl, l.skull),
            n(cl, l.head_top),
            l.feet[0].len(),
            l.hands[0].len()
        );
    }
}
