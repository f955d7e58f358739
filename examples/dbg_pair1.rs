use posedb::align::{compare, CompareOptions};
use posedb::clip::Clip;
use posedb::descriptor::Form;
use std::path::Path;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let ca = Clip::open(Path::new(&a[1])).unwrap();
    let cb = Clip::open(Path::new(&a[2])).unwrap();
    let off: i64 = a[3].parse().unwrap();
    let form = Form::from_name(&a[4]).unwrap();
    let cla = ca.clouds(form); let clb = cb.clouds(form);
    let opts = CompareOptions::default();
    let step = (ca.frame_count() / 60).max(1);
    for fa in (0..ca.frame_count()).step_by(step) {
        let t = fa as i64 + off; if t < 0 || t as usize >= cb.frame_count() { continue; }
        let mut best = (f32::INFINITY, 0usize);
        for (fb, c) in clb.iter().enumerate() { let d = compare(&cla[fa], c, &opts).distance; if d < best.0 { best = (d, fb); } }
        let dt = compare(&cla[fa], &clb[t as usize], &opts);
        if (best.1 as i64 - t).abs() > 2 {
            let g: Vec<String> = dt.groups.iter().map(|g| format!("{:.4}", g.distance)).collect();
            println!("frame {fa} truth {t} best {} d_best {:.4} d_truth {:.4} groups {:?}", best.1, best.0, dt.distance, g);
        }
    }
}
