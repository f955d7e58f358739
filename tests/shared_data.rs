//! Tests on the real files in `../shared/data/bvh` (beside the repository).
//! Their names start with `shared_data_`. Without that folder they skip with
//! a message, except under CI (`CI=true`), where a missing folder fails.

use posedb::align::CompareOptions;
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
        if let Err(e) = posedb::format::read_motion(f) {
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

#[test]
fn shared_data_cross_skeleton_pairs_find_the_matching_frame() {
    let Some(d) = shared() else { return };
    let mut report = Vec::new();
    for p in posedb::eval::index_pairs() {
        let a = Clip::open(&d.join(p.a)).unwrap();
        let b = Clip::open(&d.join(p.b)).unwrap();
        let s = posedb::eval::score_pair(
            &a,
            &b,
            &p.truth,
            Form::Directions,
            &CompareOptions::default(),
        );
        report.push(format!(
            "{}: within2 {:.3} median {} ({} queries)",
            p.name, s.within2, s.median_error, s.queries
        ));
        assert!(
            s.within2 >= 0.95 && s.median_error <= 1 && s.queries >= 60,
            "{}",
            report.join("\n")
        );
    }
    eprintln!("{}", report.join("\n"));
}

#[test]
fn shared_data_an_amc_frame_and_the_bvh_frame_of_the_same_capture_agree() {
    let Some(d) = shared() else { return };
    let dir = d.join("cmu_asfamc_fairmotion");
    let amc = Clip::open(&dir.join("01_01.amc")).unwrap();
    let bvh = Clip::open(&dir.join("01_01.bvh")).unwrap();
    assert_eq!(amc.frame_count() + 1, bvh.frame_count());
    let opts = CompareOptions::default();
    let mut worst = 0.0f32;
    for k in (0..amc.frame_count()).step_by(97) {
        let a = amc.cloud(k, Form::Directions);
        let b = bvh.cloud(k + 1, Form::Directions);
        worst = worst.max(posedb::compare(&a, &b, &opts).distance);
    }
    // The remaining difference: the BVH's hand End Sites are not the ASF's
    // bone ends (the hands' directions differ by up to 25 degrees); every
    // other bone agrees within a degree. 0.05 is below the 0.001% quantile
    // of random pose pairs of different clips (descriptor version 3).
    assert!(worst < 0.05, "worst distance {worst}");
}

#[test]
fn shared_data_landmarks_are_the_joints_the_names_say() {
    // The analysis picks landmarks without names; `variants::retarget`'s
    // name map (the evaluation's, never the product's) picks them by name.
    // On every analysed file whose names the map reads, they agree joint
    // for joint on hips, knees, ankles, shoulders, elbows and wrists.
    let Some(dir) = shared() else { return };
    let (mut checked, mut problems) = (0, Vec::new());
    for f in bvh_files(&dir) {
        let Ok(clip) = Clip::open(&f) else { continue };
        let h = &clip.bvh.hierarchy;
        let Ok(m) = posedb::variants::retarget::RigMap::by_names(h) else {
            continue;
        };
        checked += 1;
        let l = &clip.analysis.landmarks;
        for (what, got, want) in [
            ("hips", l.hips, m.hips),
            ("knees", l.knees, m.knees),
            ("ankles", l.ankles, m.ankles),
            ("shoulders", l.shoulders, m.shoulders),
            ("elbows", l.elbows, m.elbows),
            ("wrists", l.wrists, m.wrists),
        ] {
            if got != want {
                let n = |v: [usize; 2]| v.map(|i| h.nodes[i].name.clone());
                problems.push(format!(
                    "{}: {what} {:?}, by name {:?}",
                    f.display(),
                    n(got),
                    n(want)
                ));
            }
        }
    }
    assert!(checked >= 120, "only {checked} files with readable names");
    // The one known exception: MakeHuman's rest pose alone (one frame, no
    // motion) cannot tell its upper-leg twist joint from the hip, both
    // bends being held still; its motion files (the `_makehuman_hybrid`
    // clips) move and are analysed right.
    let known = ["makehuman.bvh: hips"];
    let (expected, problems): (Vec<_>, Vec<_>) = problems
        .into_iter()
        .partition(|p| known.iter().any(|k| p.contains(k)));
    assert_eq!(
        expected.len(),
        known.len(),
        "known exceptions now: {expected:?}"
    );
    assert!(
        problems.is_empty(),
        "{} of {checked} files:\n{}",
        problems.len(),
        problems.join("\n")
    );
}

/// Each shared file of two frames or more, re-rigged by `steps`, keeps the
/// original's hips, knees, ankles, shoulders, elbows and wrists (by name),
/// except the `known` failures, which are asserted to fail (so that a fix
/// shows).
fn rerig_keeps_every_limb_joint(steps: &[posedb::variants::rerig::Rerig], known: &[&str]) {
    let Some(dir) = shared() else { return };
    let names = posedb::eval::crossrig::limb_joint_names;
    let (mut checked, mut problems) = (0, Vec::new());
    for f in bvh_files(&dir) {
        let Ok(clip) = Clip::open(&f) else { continue };
        if clip.frame_count() < 2 {
            continue;
        }
        let Ok(copy) = posedb::eval::crossrig::rerigged(&clip, steps) else {
            problems.push(format!("{}: the copy does not analyse", f.display()));
            continue;
        };
        checked += 1;
        let (want, got) = (names(&clip), names(&copy));
        let is_known = known.iter().any(|k| f.ends_with(k));
        if is_known && got == want {
            problems.push(format!("{}: known failure now right: update", f.display()));
        } else if !is_known && got != want {
            problems.push(format!("{}: {got:?}, want {want:?}", f.display()));
        }
    }
    assert!(checked > 100, "only {checked} files");
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn shared_data_twist_bones_in_the_limbs_keep_every_limb_joint() {
    // variants::rerig's twist bones inside the limbs (half-way along the
    // upper arms, forearms, thighs and shanks, in line with the bone). A
    // twist joint is not a hinge: before it was told apart
    // (skeleton::hinge's `inside_a_bone`), Bandai's rigs, whose hands end
    // in a zero-length End Site, took the forearm's twist joint for the
    // wrist (58 of 140 files). Two files still do: their hands never bend
    // against the forearm in the sampled frames, so the motion cannot tell
    // the wrist from the twist joint.
    rerig_keeps_every_limb_joint(
        &[posedb::variants::rerig::Rerig::TwistBones { in_chain: true }],
        &["dataset-1_bye_sad_001.bvh", "Joe/traj-example.bvh"],
    );
}

#[test]
fn shared_data_props_in_both_hands_keep_every_limb_joint() {
    // A rigid prop of half the body size gripped in each hand
    // (variants::rerig's Prop). In rigs whose hands have no fingers
    // (Bandai's zero-length End Sites, Xia's, Joe's), the longest pair of
    // tips was the props', and the shoulder, elbow and wrist were all put
    // on the prop (83 of 140 files wrong). A tip past a rigid branch longer
    // than a hand is not the limb's (skeleton::limbs' `not_held`). Known
    // failures: five rigs whose wrist is a leaf joint, so the prop's tip is
    // the only one (the hinge is put on the prop, or the arms are not
    // found), and the Biovision example, whose two frames cannot show what
    // moves rigidly.
    let props: Vec<_> = (0..2)
        .map(|side| posedb::variants::rerig::Rerig::Prop { side, length: 0.5 })
        .collect();
    rerig_keeps_every_limb_joint(
        &props,
        &[
            "cmu_new2/dance.bvh",
            "cmu_new2/frontkick001.bvh",
            "cmu_new2/motorcycle.bvh",
            "cmu_new3/cartwheel_clean.bvh",
            "Joe/traj-example.bvh",
            "cmu_daz_makehuman_rgbdacq/example.bvh",
        ],
    );
}
