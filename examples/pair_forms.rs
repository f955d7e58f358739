//! The cloud forms and alignments on the real same-capture pairs of
//! `../shared/data/bvh/INDEX.txt`: for sampled frames of A, scan B; the
//! share of answers within 2 frames of the truth and the median error.
//!
//! cargo run --release --example pair_forms
use posedb::align::{Align, CompareOptions, Weights, compare};
use posedb::clip::Clip;
use posedb::descriptor::Form;
use std::path::Path;
fn main() {
    let d = "../shared/data/bvh/";
    // (A, B, map frame a -> b)
    type Truth = Box<dyn Fn(usize) -> i64>;
    let pairs: Vec<(&str, &str, Truth)> = vec![
        (
            "cmu_asfamc_fairmotion/01_01.bvh",
            "animated_drawings/hist/cmu/01_01.bvh",
            Box::new(|a| a as i64 - 1),
        ),
        (
            "cmu_daz_makehuman_rgbdacq/02_03_dazfriendly_2018.bvh",
            "cmu_daz_makehuman_rgbdacq/02_03_makehuman_hybrid.bvh",
            Box::new(|a| a as i64),
        ),
        (
            "cmu_daz_makehuman_rgbdacq/02_03_makehuman_hybrid.bvh",
            "cmu_daz_makehuman_rgbdacq/02_03_dazfriendly_2018.bvh",
            Box::new(|a| a as i64),
        ),
        (
            "cmu_3dsmax_bvh11/131_01.bvh",
            "cmu_3dsmax_bvh11/scaled_131_01.bvh",
            Box::new(|a| a as i64),
        ),
        (
            "animated_drawings/head/cmu1/jumping_jacks.bvh",
            "animated_drawings/hist/cmu/jumpingjacks.bvh",
            Box::new(|a| 4 * a as i64),
        ),
    ];
    let forms = [Form::Directions, Form::Positions, Form::Joints];
    let aligns = [Align::Global, Align::PerGroup];
    for (a, b, map) in &pairs {
        let ca = Clip::open(Path::new(&format!("{d}{a}"))).unwrap();
        let cb = Clip::open(Path::new(&format!("{d}{b}"))).unwrap();
        for form in forms {
            for al in aligns {
                let cla = ca.clouds(form);
                let clb = cb.clouds(form);
                let opts = CompareOptions {
                    align: al,
                    weights: Weights::default(),
                };
                let mut ok = 0;
                let mut n = 0;
                let mut errs = Vec::new();
                let mut dist_truth = Vec::new();
                let step = (ca.frame_count() / 60).max(1);
                for fa in (0..ca.frame_count()).step_by(step) {
                    let t = map(fa);
                    if t < 0 || t as usize >= cb.frame_count() {
                        continue;
                    }
                    let mut best = (f32::INFINITY, 0usize);
                    for (fb, c) in clb.iter().enumerate() {
                        let dd = compare(&cla[fa], c, &opts).distance;
                        if dd < best.0 {
                            best = (dd, fb);
                        }
                    }
                    dist_truth.push(compare(&cla[fa], &clb[t as usize], &opts).distance);
                    let e = (best.1 as i64 - t).abs();
                    errs.push(e);
                    if e <= 2 {
                        ok += 1;
                    }
                    n += 1;
                }
                errs.sort();
                dist_truth.sort_by(f32::total_cmp);
                println!(
                    "{:60} {:10} {:9} within2 {:.3} ({}/{}) median_err {} median_d_truth {:.4}",
                    format!("{a} -> {b}"),
                    form.name(),
                    al.name(),
                    ok as f32 / n as f32,
                    ok,
                    n,
                    errs[errs.len() / 2],
                    dist_truth[dist_truth.len() / 2]
                );
            }
        }
    }
}
