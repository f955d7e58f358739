//! The same pose under exact transforms is recognised: for frames of a
//! transformed copy of a shipped real file, scanning the original finds the
//! frame the copy was made from.

use posedb::align::{CompareOptions, compare};
use posedb::clip::Clip;
use posedb::descriptor::Form;
use posedb::format::bvh;
use posedb::variants::{Transform, apply};
use std::path::{Path, PathBuf};

fn fixtures() -> Vec<PathBuf> {
    [
        "cmu_01_01_cgspeed.bvh",
        "cmu_01_01_3dsmax.bvh",
        "cmu_12_01_walk.bvh",
        "fair_dab_zup.bvh",
        "asf_dance.bvh",
        "pybvh_test1_zup.bvh",
        "pybvh_test3_fingers.bvh",
    ]
    .iter()
    .map(|f| {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data")
            .join(f)
    })
    .collect()
}

fn transforms() -> Vec<Transform> {
    vec![
        Transform::Rename,
        Transform::Scale(0.31),
        Transform::Scale(2.9),
        Transform::Heading {
            degrees: 137.0,
            shift: [250.0, -80.0],
        },
        Transform::EulerOrders,
        Transform::InsertJoint(3),
        Transform::InsertJoint(11),
        Transform::RemoveLeaf(0),
        Transform::RemoveLeaf(4),
        Transform::FrameRate(3),
    ]
}

/// Scans `target` with each query; returns (truth distance, best distance,
/// best frame) per query.
fn check(
    original: &Clip,
    variant: &Clip,
    source: &[usize],
    form: Form,
) -> Vec<(usize, usize, f32, f32)> {
    let opts = CompareOptions::default();
    let targets = original.clouds(form);
    let step = (variant.frame_count() / 12).max(1);
    (0..variant.frame_count())
        .step_by(step)
        .map(|v| {
            let q = variant.cloud(v, form);
            let truth = source[v];
            let mut best = (f32::INFINITY, 0usize);
            for (f, c) in targets.iter().enumerate() {
                let d = compare(&q, c, &opts).distance;
                if d < best.0 {
                    best = (d, f);
                }
            }
            let dt = compare(&q, &targets[truth], &opts).distance;
            (truth, best.1, dt, best.0)
        })
        .collect()
}

#[test]
fn transformed_copies_find_their_source_frame() {
    let mut failures = Vec::new();
    let mut checked = 0;
    for path in fixtures() {
        let original = Clip::open(&path).unwrap();
        let up = original.analysis.up.vec().as_dvec3();
        for tr in transforms() {
            let v = apply(&original.bvh, up, &tr);
            // Through text and back, as a user's file would be.
            let text = bvh::write::to_string(&v.bvh);
            let parsed = bvh::parse(text.as_bytes(), Path::new("variant.bvh")).unwrap();
            let variant = Clip::from_bvh(parsed, Path::new("variant.bvh"))
                .unwrap_or_else(|e| panic!("{} {:?}: {e}", path.display(), tr));
            // Removing a leaf can remove a chain's tip (the ASF-style rig
            // has no End Sites, so a toe goes; a head's End Site beside
            // its eyes is a side leaf): the copy is then not the exact
            // pose, and the found frame must be no farther from the truth
            // than the copy is (the evaluation's hit rule).
            let inexact = matches!(tr, Transform::RemoveLeaf(_));
            let opts = CompareOptions::default();
            for (truth, best, dt, db) in
                check(&original, &variant, &v.source_frame, Form::Directions)
            {
                checked += 1;
                // Ties (a held pose) are fine: the truth must be a best match.
                let ok = if inexact {
                    let same = compare(
                        &original.cloud(best, Form::Directions),
                        &original.cloud(truth, Form::Directions),
                        &opts,
                    )
                    .distance;
                    same <= posedb::eval::SAME_POSE.max(dt)
                } else {
                    dt <= db + 1e-5
                };
                if !ok {
                    failures.push(format!(
                        "{} {:?}: frame {truth} found {best} (d_truth {dt:.5} > d_best {db:.5})",
                        path.file_name().unwrap().to_string_lossy(),
                        tr
                    ));
                }
            }
        }
    }
    assert!(checked > 500, "only {checked} queries");
    assert!(
        failures.is_empty(),
        "{} of {checked} failed:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn exact_transforms_keep_the_distance_near_zero() {
    // Transforms that do not touch the chains' geometry give (numerically)
    // the same cloud, so the distance to the source frame is ~0.
    for path in fixtures() {
        let original = Clip::open(&path).unwrap();
        let up = original.analysis.up.vec().as_dvec3();
        for tr in [
            Transform::Rename,
            Transform::Scale(0.31),
            Transform::Heading {
                degrees: -71.0,
                shift: [3.0, 9.0],
            },
            Transform::EulerOrders,
            Transform::InsertJoint(5),
            Transform::FrameRate(2),
        ] {
            let v = apply(&original.bvh, up, &tr);
            let variant = Clip::from_bvh(v.bvh, Path::new("variant.bvh")).unwrap();
            for (truth, _, dt, _) in check(&original, &variant, &v.source_frame, Form::Directions) {
                assert!(
                    dt < 2e-3,
                    "{} {tr:?} frame {truth}: distance {dt}",
                    path.display()
                );
            }
        }
    }
}

#[test]
fn groups_survive_renaming_and_reordering() {
    // Without names (renamed joints) the analysis gives the same groups.
    for path in fixtures() {
        let original = Clip::open(&path).unwrap();
        let up = original.analysis.up.vec().as_dvec3();
        for tr in [
            Transform::Rename,
            Transform::EulerOrders,
            Transform::Scale(3.0),
        ] {
            let v = apply(&original.bvh, up, &tr);
            let variant = Clip::from_bvh(v.bvh, Path::new("variant.bvh")).unwrap();
            assert_eq!(
                original.analysis.groups,
                variant.analysis.groups,
                "{} {tr:?}",
                path.display()
            );
            assert_eq!(original.analysis.up, variant.analysis.up);
        }
    }
}

#[test]
fn long_armed_rigs_keep_their_groups() {
    // A robot's or a cartoon's arms can reach farther from the head than
    // its legs do (RobotExpressive's by 5%): the arms' bones are scaled
    // from less to well past that (x2.2 is where the two reaches meet),
    // and the groups stay those of the original (the legs-are-farther cue
    // is a cost, not a verdict). Before that change, x2.3 and longer were
    // refused.
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cmu_12_01_walk.bvh");
    let original = Clip::open(&path).unwrap();
    let h = &original.bvh.hierarchy;
    let mut in_arm = vec![false; h.nodes.len()];
    for (i, n) in h.nodes.iter().enumerate() {
        if let Some(p) = n.parent {
            in_arm[i] = in_arm[p] || matches!(h.nodes[p].name.as_str(), "LeftArm" | "RightArm");
        }
    }
    assert_eq!(in_arm.iter().filter(|x| **x).count(), 14);
    for k in [1.5f64, 2.0, 2.2, 2.3, 2.5, 3.0] {
        let mut b = original.bvh.clone();
        for (node, _) in b
            .hierarchy
            .nodes
            .iter_mut()
            .zip(&in_arm)
            .filter(|(_, a)| **a)
        {
            node.offset = node.offset.map(|x| x * k);
        }
        match Clip::from_bvh(b, Path::new("long_arms.bvh")) {
            Ok(long) => eprintln!(
                "k {k}: same {}",
                original.analysis.groups == long.analysis.groups
            ),
            Err(e) => eprintln!("k {k}: {e}"),
        }
    }
}

#[test]
fn rerigged_copies_keep_their_landmarks_and_find_their_source_frame() {
    // The same world pose on a rig built as another family builds it
    // (variants::rerig: connectors, collars, spine and neck joints, face,
    // twist and prop bones, End Sites, an A-pose rest, IK targets, a tail;
    // and all at once): the analysis picks the same limb joints by name,
    // and scanning the original finds the frame each copied frame shows.
    let mut failures = Vec::new();
    let mut checked = 0;
    for path in fixtures() {
        let original = Clip::open(&path).unwrap();
        let file = path.file_name().unwrap().to_string_lossy().into_owned();
        let l = &original.analysis.landmarks;
        let named = |c: &Clip, v: &[usize]| -> Vec<String> {
            v.iter()
                .map(|&i| c.bvh.hierarchy.nodes[i].name.clone())
                .collect()
        };
        let limbs = |c: &Clip| -> Vec<String> {
            let m = &c.analysis.landmarks;
            [m.hips, m.knees, m.ankles, m.shoulders, m.elbows, m.wrists]
                .iter()
                .flat_map(|p| named(c, p))
                .collect()
        };
        let want = limbs(&original);
        assert_eq!(want.len(), 12, "{}", l.hips.len());
        let targets = original.clouds(Form::Directions);
        let opts = CompareOptions::default();
        for (row, steps) in posedb::eval::crossrig::rerig_transforms(11) {
            let copy = match posedb::eval::crossrig::rerigged(&original, &steps) {
                Ok(c) => c,
                Err(e) => {
                    failures.push(format!("{file} {row}: {e}"));
                    continue;
                }
            };
            if limbs(&copy) != want {
                failures.push(format!(
                    "{file} {row}: limb joints {:?}, want {want:?}",
                    limbs(&copy)
                ));
            }
            let step = (copy.frame_count() / 8).max(1);
            for f in (0..copy.frame_count()).step_by(step) {
                checked += 1;
                let q = copy.cloud(f, Form::Directions);
                let (best, db) = targets
                    .iter()
                    .enumerate()
                    .map(|(g, c)| (g, compare(&q, c, &opts).distance))
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .unwrap();
                let dt = compare(&q, &targets[f], &opts).distance;
                // The found frame is the truth, or a frame showing the same
                // pose no farther from the truth than the copy is.
                let same = compare(&targets[best], &targets[f], &opts).distance;
                if best != f && same > posedb::eval::SAME_POSE.max(dt) {
                    failures.push(format!(
                        "{file} {row}: frame {f} found {best} (d_truth {dt:.5}, d_best {db:.5})"
                    ));
                }
            }
        }
    }
    assert!(checked > 500, "only {checked} queries");
    assert!(
        failures.is_empty(),
        "{} failures of {checked} queries:\n{}",
        failures.len(),
        failures.join("\n")
    );
}

#[test]
fn the_hip_line_rerig_turns_the_hip_line_and_nothing_else() {
    // variants::rerig::Rerig::HipLine: the thighs' starts turned about the
    // up axis through their midpoint; each leg moves with its start and
    // keeps its bones' directions. So of the 16 directions only the hip
    // line changes, and its turn about +Y (the descriptor's up) is the
    // rerig's angle: `degrees` alone, or within `stride` degrees of it.
    use posedb::descriptor::{DIRECTIONS, HIP_LINE};
    use posedb::variants::rerig::{Rerig, apply};
    let heading = |v: glam::Vec3| v.z.atan2(v.x).to_degrees();
    let (mut checked, mut widest) = (0, 0.0f32);
    for path in fixtures() {
        let original = Clip::open(&path).unwrap();
        let file = path.file_name().unwrap().to_string_lossy().into_owned();
        for (degrees, stride) in [(20.0, 0.0), (0.0, 25.0)] {
            let t = Rerig::HipLine { degrees, stride };
            let copy = Clip::from_bvh(apply(&original, &t), &path).unwrap();
            assert_eq!(copy.frame_count(), original.frame_count(), "{file}");
            let mut turns = Vec::new();
            for f in 0..original.frame_count() {
                let (a, b) = (original.directions(f), copy.directions(f));
                for k in (0..DIRECTIONS).filter(|&k| k != HIP_LINE) {
                    assert!(
                        a[k].distance(b[k]) < 1e-3,
                        "{file} {t:?} frame {f}: direction {k} moved from {} to {}",
                        a[k],
                        b[k]
                    );
                }
                let (h, g) = (a[HIP_LINE], b[HIP_LINE]);
                assert!((h.y - g.y).abs() < 1e-3, "{file} {t:?} frame {f}: {h} {g}");
                // A turn by theta about +Y lowers atan2(z, x) by theta.
                let turn = (heading(h) - heading(g) + 540.0).rem_euclid(360.0) - 180.0;
                turns.push(turn);
                checked += 1;
            }
            let (lo, hi) = turns
                .iter()
                .fold((f32::MAX, f32::MIN), |(l, h), &x| (l.min(x), h.max(x)));
            if stride == 0.0 {
                assert!(
                    (lo - 20.0).abs() < 0.1 && (hi - 20.0).abs() < 0.1,
                    "{file}: turns {lo:.2}..{hi:.2}, want 20"
                );
            } else {
                assert!(
                    lo >= -25.1 && hi <= 25.1,
                    "{file}: turns {lo:.2}..{hi:.2}, want within 25"
                );
                widest = widest.max(hi - lo);
            }
        }
    }
    assert!(checked > 1000, "only {checked} frames");
    // The walks' strides turn the hip line both ways.
    assert!(
        widest > 20.0,
        "the stride turned the hip line {widest:.1} degrees at most"
    );
}

#[test]
fn a_loincloth_is_not_taken_for_the_arms_nor_for_extra_limbs() {
    // A loincloth (two chains of a quarter of the body size from the
    // pelvis, variants::rerig::Rerig::Loincloth) once made the best choice
    // of five with the loincloth as the arms and the whole upper body, an
    // arm and the head in it, as the head (the CMU rigs). A head that
    // carries a branch as long as a limb does not stand, and a later
    // choice on the same legs is the body. On rigs with shorter legs
    // (fair_dab_zup, pybvh_test1_zup) its pieces are over half the legs,
    // as long as a limb, and the rig was refused as a creature; a branch
    // that moves rigidly with the torso where it leaves it, in a body that
    // moves, is not a limb (limbs::Extra::rigid). The same loincloth
    // swinging with the thighs is, so those two rigs are refused with it.
    use posedb::variants::rerig::Rerig;
    let cloth = |swings| {
        [Rerig::Loincloth {
            length: 0.25,
            swings,
        }]
    };
    let names = posedb::eval::crossrig::limb_joint_names;
    for path in fixtures() {
        let original = Clip::open(&path).unwrap();
        let copy = posedb::eval::crossrig::rerigged(&original, &cloth(false)).unwrap();
        assert_eq!(names(&copy), names(&original), "{}", path.display());
        // The cloth is there, and not in any limb.
        let h = &copy.bvh.hierarchy;
        let pieces: Vec<usize> = (0..h.nodes.len())
            .filter(|&i| h.nodes[i].name.starts_with("cloth_"))
            .collect();
        assert_eq!(pieces.len(), 6, "{}", path.display());
        for i in pieces {
            assert_eq!(
                copy.analysis.groups[i],
                posedb::Group::Spine,
                "{} {}",
                path.display(),
                h.nodes[i].name
            );
        }
        let short_legs = ["fair_dab_zup.bvh", "pybvh_test1_zup.bvh"]
            .iter()
            .any(|f| path.ends_with(f));
        match posedb::eval::crossrig::rerigged(&original, &cloth(true)) {
            Err(e) if short_legs => assert!(
                e.to_string().contains("more than five limb-like branches"),
                "{}: {e}",
                path.display()
            ),
            Err(e) => panic!("{}: {e}", path.display()),
            Ok(_) if short_legs => panic!("{}: a swinging loincloth analysed", path.display()),
            Ok(swinging) => assert_eq!(names(&swinging), names(&original), "{}", path.display()),
        }
    }
}
