//! Tests on the real files in `../shared/data/bvh` (beside the repository).
//! Their names start with `shared_data_`. Without that folder they skip with
//! a message, except under CI (`CI=true`), where a missing folder fails.

use posedb::align::{CompareOptions, compare};
use posedb::bvh;
use posedb::clip::Clip;
use posedb::descriptor::Form;
use posedb::skeleton::{Group, name_side};
use std::path::{Path, PathBuf};

fn shared() -> Option<PathBuf> {
    let dir = std::env::var_os("POSEDB_SHARED_BVH")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/bvh"));
    if dir.is_dir() {
        return Some(dir);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!(
            "{} is missing, and CI=true: the shared data must be there",
            dir.display()
        );
    }
    eprintln!(
        "SKIPPED: {} not found (set POSEDB_SHARED_BVH)",
        dir.display()
    );
    None
}

/// Every `.bvh` file below `dir`, sorted: the walk `ingest` uses.
fn bvh_files(dir: &Path) -> Vec<PathBuf> {
    let (found, _) = posedb::ingest::walk(&[dir.to_path_buf()]);
    let mut out: Vec<PathBuf> = found.into_iter().map(|f| f.path).collect();
    out.sort();
    out
}

/// Files the SOURCE.txt notes call broken or not a whole humanoid body.
fn expected_refusal(p: &Path) -> Option<&'static str> {
    let s = p.to_string_lossy();
    if s.ends_with("cmu_daz_makehuman_rgbdacq/head.bvh") {
        Some("parse") // "BROKEN FILE": 213 channels declared, 219 values
    } else if s.ends_with("lhand.bvh") || s.ends_with("rhand.bvh") {
        Some("hand-only skeleton")
    } else if s.contains("Crabnew") {
        Some("crab")
    } else if s.ends_with("full_precision_frame_time.bvh") || s.ends_with("rotation_first_root.bvh")
    {
        Some("2- and 4-joint fixtures")
    } else {
        None
    }
}

#[test]
fn shared_data_every_file_parses_except_the_broken_one() {
    let Some(dir) = shared() else { return };
    let files = bvh_files(&dir);
    assert!(files.len() >= 140, "{} files", files.len());
    let mut failed = Vec::new();
    for f in &files {
        if let Err(e) = bvh::read_file(f) {
            failed.push((f.clone(), e.to_string()));
        }
    }
    assert_eq!(failed.len(), 1, "{failed:#?}");
    assert!(failed[0].0.ends_with("cmu_daz_makehuman_rgbdacq/head.bvh"));
    // The message names the file and the line.
    assert!(failed[0].1.contains("head.bvh:8:"), "{}", failed[0].1);
}

fn words_for(g: Group) -> &'static [&'static str] {
    match g {
        Group::LeftLeg | Group::RightLeg => &[
            "leg", "thigh", "knee", "foot", "toe", "femur", "tibia", "shin", "ankle", "hip",
        ],
        Group::LeftArm | Group::RightArm => &[
            "arm", "hand", "wrist", "elbow", "humerus", "radius", "shldr", "shoulder", "collar",
            "clavicle", "finger", "thumb",
        ],
        Group::Head => &["head", "neck"],
        Group::Spine => &[],
    }
}

#[test]
fn shared_data_groups_match_the_joint_names() {
    let Some(dir) = shared() else { return };
    let mut analysed = 0;
    let mut problems = Vec::new();
    for f in bvh_files(&dir) {
        let clip = match Clip::open(&f) {
            Ok(c) => c,
            Err(e) => {
                if expected_refusal(&f).is_none() {
                    problems.push(format!("{}: refused: {e}", f.display()));
                }
                continue;
            }
        };
        if let Some(why) = expected_refusal(&f) {
            problems.push(format!("{}: analysed, but it is a {why}", f.display()));
            continue;
        }
        analysed += 1;
        let h = &clip.bvh.hierarchy;
        for g in Group::ALL {
            let want_left = match g {
                Group::LeftLeg | Group::LeftArm => Some(true),
                Group::RightLeg | Group::RightArm => Some(false),
                _ => None,
            };
            let names: Vec<&str> = h
                .joints()
                .filter(|(i, _)| clip.analysis.groups[*i] == g)
                .map(|(_, n)| n.name.as_str())
                .collect();
            // No joint of a left group has a right name, and vice versa.
            if let Some(w) = want_left {
                for n in &names {
                    if name_side(n) == Some(!w) {
                        problems.push(format!("{}: {n} in {g}", f.display()));
                    }
                }
            }
            // Each group holds a joint whose name says what it is.
            let words = words_for(g);
            if !words.is_empty()
                && !names.iter().any(|n| {
                    let l = n.to_ascii_lowercase();
                    words.iter().any(|w| l.contains(w))
                })
            {
                problems.push(format!("{}: {g} = {names:?}", f.display()));
            }
        }
    }
    assert!(analysed >= 135, "only {analysed} humanoid files analysed");
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// For sampled frames of `a`, scan `b`: share within 2 frames of the truth
/// and the median error.
fn pair(a: &Path, b: &Path, truth: impl Fn(usize) -> i64) -> (f64, i64, usize) {
    let ca = Clip::open(a).unwrap();
    let cb = Clip::open(b).unwrap();
    let (qa, tb) = (ca.clouds(Form::Directions), cb.clouds(Form::Directions));
    let opts = CompareOptions::default();
    let step = (ca.frame_count() / 80).max(1);
    let mut errs = Vec::new();
    for f in (0..ca.frame_count()).step_by(step) {
        let t = truth(f);
        if t < 0 || t as usize >= cb.frame_count() {
            continue;
        }
        let best = tb
            .iter()
            .enumerate()
            .map(|(k, c)| (compare(&qa[f], c, &opts).distance, k))
            .min_by(|x, y| x.0.total_cmp(&y.0))
            .unwrap()
            .1;
        errs.push((best as i64 - t).abs());
    }
    errs.sort();
    let within = errs.iter().filter(|&&e| e <= 2).count() as f64 / errs.len() as f64;
    (within, errs[errs.len() / 2], errs.len())
}

#[test]
fn shared_data_cross_skeleton_pairs_find_the_matching_frame() {
    let Some(d) = shared() else { return };
    type Truth = Box<dyn Fn(usize) -> i64>;
    let cases: Vec<(&str, &str, Truth)> = vec![
        // INDEX.txt 1: cgspeed line k == 3dsMax line k-1.
        (
            "cmu_asfamc_fairmotion/01_01.bvh",
            "animated_drawings/hist/cmu/01_01.bvh",
            Box::new(|f| f as i64 - 1),
        ),
        (
            "animated_drawings/hist/cmu/01_01.bvh",
            "cmu_asfamc_fairmotion/01_01.bvh",
            Box::new(|f| f as i64 + 1),
        ),
        // INDEX.txt 2: 43 vs 165 joints, same frames.
        (
            "cmu_daz_makehuman_rgbdacq/02_03_dazfriendly_2018.bvh",
            "cmu_daz_makehuman_rgbdacq/02_03_makehuman_hybrid.bvh",
            Box::new(|f| f as i64),
        ),
        (
            "cmu_daz_makehuman_rgbdacq/02_03_makehuman_hybrid.bvh",
            "cmu_daz_makehuman_rgbdacq/02_03_dazfriendly_2018.bvh",
            Box::new(|f| f as i64),
        ),
        // INDEX.txt 3: CMU units vs metres.
        (
            "cmu_3dsmax_bvh11/scaled_131_02.bvh",
            "cmu_3dsmax_bvh11/131_02.bvh",
            Box::new(|f| f as i64),
        ),
        // INDEX.txt 4: 30 fps == every 4th frame of 120 fps.
        (
            "animated_drawings/head/cmu1/jumping_jacks.bvh",
            "animated_drawings/hist/cmu/jumpingjacks.bvh",
            Box::new(|f| 4 * f as i64),
        ),
    ];
    let mut report = Vec::new();
    for (a, b, t) in &cases {
        let (within, median, n) = pair(&d.join(a), &d.join(b), t);
        report.push(format!(
            "{a} -> {b}: within2 {within:.3} median {median} ({n} queries)"
        ));
        assert!(within >= 0.95 && median <= 1, "{}", report.join("\n"));
    }
    eprintln!("{}", report.join("\n"));
}
