//! The glTF and FBX readers: on the shipped fixtures (`tests/data/formats`),
//! and (tests named `shared_data_`) on `../shared/data/formats`.

mod common;

use posedb::clip::Clip;
use posedb::format::{MotionBytes, ReadError, read_motion};
use posedb::kinematics::Kinematics;
use posedb::skeleton::Group;
use posedb::{PoseDb, QueryPose, SearchOptions};
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    common::data(&format!("formats/{name}"))
}

/// Global positions of every frame, by forward kinematics of the BVH the
/// reader built.
fn positions(path: &Path) -> Vec<Vec<glam::Vec3>> {
    let b = read_motion(path).unwrap();
    let kin = Kinematics::new(&b.hierarchy);
    let mut p = Vec::new();
    (0..b.motion.frame_count)
        .map(|f| {
            kin.positions(b.motion.frame(f), &mut p);
            p.clone()
        })
        .collect()
}

#[test]
fn three_fbx_encodings_of_one_clip_give_the_same_poses() {
    let a = positions(&fixture("maya_game_sausage_7500_ascii_wiggle.fbx"));
    let b = positions(&fixture("maya_game_sausage_6100_ascii_wiggle.fbx"));
    let c = positions(&fixture("maya_game_sausage_6100_binary_wiggle.fbx"));
    assert!(a.len() > 10, "{} frames", a.len());
    let size = a[0]
        .iter()
        .map(|p| p.distance(a[0][0]))
        .fold(0.0f32, f32::max);
    assert!(size > 0.0);
    for other in [&b, &c] {
        assert_eq!(other.len(), a.len());
        for (f, (x, y)) in a.iter().zip(other.iter()).enumerate() {
            assert_eq!(x.len(), y.len());
            for (j, (p, q)) in x.iter().zip(y).enumerate() {
                assert!(
                    p.distance(*q) < 1e-3 * size,
                    "frame {f} joint {j}: {p} vs {q}"
                );
            }
        }
    }
    // And the joints move: the clip is not its rest pose.
    let moved = a
        .iter()
        .flat_map(|f| f.iter().zip(&a[0]).map(|(p, q)| p.distance(*q)))
        .fold(0.0f32, f32::max);
    assert!(moved > 0.05 * size, "moved {moved} of {size}");
}

#[test]
fn a_gltf_clip_is_analysed_ingested_and_exported() {
    let file = fixture("RiggedFigure.glb");
    let clip = Clip::open(&file).unwrap();
    let groups = &clip.analysis.groups;
    let h = &clip.bvh.hierarchy;
    let group_of = |name: &str| {
        let i = h.nodes.iter().position(|n| n.name == name).unwrap();
        groups[i]
    };
    assert_eq!(group_of("leg_joint_L_2"), Group::LeftLeg);
    assert_eq!(group_of("leg_joint_R_2"), Group::RightLeg);
    assert_eq!(group_of("arm_joint_L_2"), Group::LeftArm);
    assert_eq!(group_of("arm_joint_R_2"), Group::RightArm);
    assert_eq!(group_of("neck_joint_2"), Group::Head);

    let dir = tempfile::tempdir().unwrap();
    let mut db = PoseDb::open(dir.path().join("s.redb")).unwrap();
    let r = db.ingest(std::slice::from_ref(&file)).unwrap();
    assert_eq!(r.added, 1, "{:?}", r.skipped);
    // Re-ingest is a no-op.
    let again = db.ingest(std::slice::from_ref(&file)).unwrap();
    assert_eq!((again.added, again.unchanged), (0, 1));
    let clips = db.clips().unwrap();
    assert_eq!(
        clips[0].name, "RiggedFigure.glb",
        "one animation: the plain name"
    );
    let frames = clips[0].frames;
    // Exported to BVH, every frame finds itself at distance ~0.
    let ex = db.export("RiggedFigure.glb", 0, 0.0, 1e6).unwrap();
    assert_eq!(ex.bvh.motion.frame_count as u32, frames);
    let out = dir.path().join("x.bvh");
    std::fs::write(&out, posedb::format::bvh::write::to_string(&ex.bvh)).unwrap();
    let back = Clip::open(&out).unwrap();
    for f in 0..frames as usize {
        let found = db
            .query(&QueryPose::of_frame(&back, f), &SearchOptions::default())
            .unwrap();
        let best = &found.matches[0];
        assert_eq!(best.frame as usize, f);
        assert!(best.distance < 1e-3, "frame {f}: {}", best.distance);
    }
}

#[test]
fn an_animation_is_picked_by_name_or_index_and_a_wrong_one_is_named() {
    let file = fixture("maya_game_sausage_7500_ascii_wiggle.fbx");
    let m = MotionBytes::read(&file).unwrap();
    let takes = m.takes().unwrap();
    assert_eq!(takes.takes.len(), 1);
    let name = takes.takes[0].name.clone();
    assert_eq!(name, "wiggle");
    let by_name = read_motion(Path::new(&format!("{}#wiggle", file.display()))).unwrap();
    let by_index = read_motion(Path::new(&format!("{}#0", file.display()))).unwrap();
    assert_eq!(by_name, by_index);
    let e = read_motion(Path::new(&format!("{}#walk", file.display()))).unwrap_err();
    assert!(matches!(e, ReadError::NoSuchAnimation { .. }), "{e}");
    assert!(
        e.to_string()
            .contains("no animation `walk`; it has `wiggle`"),
        "{e}"
    );
}

#[test]
fn bad_gltf_and_fbx_files_are_one_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let glb = std::fs::read(fixture("RiggedFigure.glb")).unwrap();
    let fbx = std::fs::read(fixture("maya_game_sausage_6100_binary_wiggle.fbx")).unwrap();
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("truncated.glb", glb[..glb.len() / 2].to_vec(), "glTF:"),
        ("magic.glb", [b"glTX".as_slice(), &glb[4..]].concat(), "glTF:"),
        ("notjson.gltf", b"{ this is not json".to_vec(), "glTF:"),
        (
            "nobuffer.gltf",
            br#"{"asset":{"version":"2.0"},"buffers":[{"uri":"missing.bin","byteLength":4}]}"#.to_vec(),
            "missing.bin",
        ),
        (
            "noanim.gltf",
            br#"{"asset":{"version":"2.0"},"nodes":[{"name":"a","children":[1]},{"name":"b"}],"scenes":[{"nodes":[0]}]}"#
                .to_vec(),
            "no animation",
        ),
        ("truncated.fbx", fbx[..fbx.len() / 3].to_vec(), "FBX:"),
        ("magic.fbx", b"Kaydara FBX Binary  \0garbage".to_vec(), "FBX:"),
    ];
    for (name, bytes, says) in &cases {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        // (A file without animation is read as its rest pose: this one's
        // is two joints, not a humanoid.)
        let e = Clip::open(&p).unwrap_err().to_string();
        assert!(e.contains(name), "{name}: {e}");
        let says = if *name == "noanim.gltf" {
            "humanoid"
        } else {
            says
        };
        assert!(e.contains(says), "{name}: {e}");
    }
    // Ingest reports each, "no animation" included, and goes on.
    let mut db = PoseDb::open(dir.path().join("s.redb")).unwrap();
    let r = db.ingest(&[dir.path().to_path_buf()]).unwrap();
    assert_eq!(r.added, 0);
    assert_eq!(r.skipped.len(), 7, "{:?}", r.skipped);
    for (name, _, says) in &cases {
        let s = r
            .skipped
            .iter()
            .find(|s| s.path.ends_with(name))
            .unwrap_or_else(|| panic!("{name} not reported"));
        assert!(s.reason.contains(says), "{name}: {}", s.reason);
    }
}

fn shared_formats() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data/formats");
    if dir.is_dir() {
        return Some(dir);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!(
            "{} is missing, and CI=true: the shared data must be there",
            dir.display()
        );
    }
    eprintln!("SKIPPED: {} not found", dir.display());
    None
}

#[test]
fn shared_data_formats_humanoids_analyse_and_the_quadruped_is_refused() {
    let Some(dir) = shared_formats() else { return };
    // Every animation of each file is a take.
    for (file, takes) in [
        ("gltf/RobotExpressive.glb", 14),
        ("gltf/CesiumMan.glb", 1),
        ("gltf/Fox.glb", 3),
        ("fbx/maya_kenney_character_7700_binary.fbx", 1),
    ] {
        let m = MotionBytes::read(&dir.join(file)).unwrap();
        assert_eq!(m.takes().unwrap().takes.len(), takes, "{file}");
    }
    // Groups right by the joint names.
    for (file, left_knee, right_elbow, head) in [
        (
            "gltf/CesiumMan.glb",
            "leg_joint_L_2",
            "Skeleton_arm_joint_R__2_",
            "Skeleton_neck_joint_2",
        ),
        (
            "fbx/maya_kenney_character_7700_binary.fbx",
            "LeftLeg",
            "RightForeArm",
            "Head",
        ),
    ] {
        let clip = Clip::open(&dir.join(file)).unwrap();
        let h = &clip.bvh.hierarchy;
        let at = |n: &str| h.nodes.iter().position(|x| x.name == n).unwrap();
        let l = &clip.analysis.landmarks;
        assert_eq!(l.knees[0], at(left_knee), "{file}");
        assert_eq!(l.elbows[1], at(right_elbow), "{file}");
        assert_eq!(clip.analysis.groups[at(head)], Group::Head, "{file}");
    }
    // RobotExpressive: palm bones that start at the elbow joint, legs
    // without feet, IK feet and pole targets on a floor root, arms that
    // reach farther than its legs. Every animation, Death included: its
    // head flies off (a bone of moving length), which alone took its pole
    // targets for legs; the file's takes are analysed as one rig
    // (`clip::analyse_takes`).
    let robot = dir.join("gltf/RobotExpressive.glb");
    for take in MotionBytes::read(&robot).unwrap().takes().unwrap().takes {
        let p = PathBuf::from(format!("{}#{}", robot.display(), take.name));
        let clip = Clip::open(&p).unwrap();
        let h = &clip.bvh.hierarchy;
        let at = |n: &str| h.nodes.iter().position(|x| x.name == n).unwrap();
        let l = &clip.analysis.landmarks;
        assert_eq!(
            l.knees,
            [at("LowerLeg.L"), at("LowerLeg.R")],
            "{}",
            take.name
        );
        assert_eq!(
            l.elbows,
            [at("LowerArm.L"), at("LowerArm.R")],
            "{}",
            take.name
        );
        assert_eq!(l.wrists, [at("Palm2.L"), at("Palm2.R")], "{}", take.name);
        assert_eq!(
            clip.analysis.groups[at("Head")],
            Group::Head,
            "{}",
            take.name
        );
    }
    // Ingest analyses the takes as one rig too: every stored take's
    // skeleton has the head where the names say.
    {
        use posedb::advanced::Internals;
        let tmp = tempfile::tempdir().unwrap();
        let mut db = PoseDb::open(tmp.path().join("s.redb")).unwrap();
        let r = db.ingest(std::slice::from_ref(&robot)).unwrap();
        assert_eq!(r.added, 14, "{:?}", r.skipped);
        let snap = db.snapshot().unwrap();
        let skeletons = snap.skeletons().unwrap();
        for c in snap.clips() {
            let s = &skeletons[&c.record.skeleton];
            let head = s.joints.iter().position(|j| j == "Head").unwrap();
            let knee = s.joints.iter().position(|j| j == "LowerLeg.L").unwrap();
            assert_eq!(s.groups[head], Group::Head as u8, "{}", c.record.name);
            assert_eq!(s.groups[knee], Group::LeftLeg as u8, "{}", c.record.name);
        }
    }
    // The Blender barbarian: its IK feet and pole targets are left out by
    // themselves; its swords (under the hands, longer than its stubby
    // arms) and its loincloth (two pieces from the pelvis, the front one
    // over half the legs and swaying) once refused it unless named with
    // `--ignore-joints`. Now the choice of five whose head is the head
    // stands with the loincloth's piece left over (it could not pair with
    // a leg), and the groups are right either way.
    let barbarian = dir.join("fbx/blender_293_barbarian_7400_binary.fbx");
    let named = posedb::skeleton::AnalysisOptions {
        ignore_joints: vec!["arme*".into(), "pagne*".into()],
    };
    for opts in [posedb::skeleton::AnalysisOptions::default(), named] {
        let clip = Clip::open_with(&barbarian, &opts).unwrap();
        let h = &clip.bvh.hierarchy;
        let at = |n: &str| h.nodes.iter().position(|x| x.name == n).unwrap();
        for (joint, g) in [
            ("jambe_gauche", Group::LeftLeg),
            ("pied_gauche", Group::LeftLeg),
            ("pied_droit", Group::RightLeg),
            ("bras_gauche", Group::LeftArm),
            ("main_gauche", Group::LeftArm),
            ("main_droite", Group::RightArm),
            ("tête", Group::Head),
            ("torse", Group::Spine),
            ("pagne_avant", Group::Spine),
            ("pagne_arrière", Group::Spine),
        ] {
            assert_eq!(clip.analysis.groups[at(joint)], g, "{joint} {opts:?}");
        }
        let left_out: Vec<&str> = clip
            .analysis
            .ignored
            .iter()
            .map(|g| h.nodes[g.node].name.as_str())
            .collect();
        for helper in [
            "pied_gauche.001",
            "pied_droit.001",
            "jambe_gauche.001",
            "jambe_droite.001",
            "pagne_avant",
        ] {
            assert!(left_out.contains(&helper), "{helper}: {left_out:?}");
        }
    }
    // The quadruped, in each of its animations.
    for take in ["Survey", "Walk", "Run"] {
        let p = PathBuf::from(format!("{}#{take}", dir.join("gltf/Fox.glb").display()));
        let e = Clip::open(&p).unwrap_err().to_string();
        assert!(e.contains("four legs"), "{take}: {e}");
    }
    // A rest pose only: analysed from that one pose (and said so); not
    // ingested.
    let hik = dir.join("fbx/maya_human_ik_7400_ascii.fbx");
    let clip = Clip::open(&hik).unwrap();
    let (name, rate) = clip.take.clone().unwrap();
    assert_eq!(name, "rest pose");
    assert!(rate.contains("no animation curve"), "{rate}");
    let h = &clip.bvh.hierarchy;
    let at = |n: &str| h.nodes.iter().position(|x| x.name == n).unwrap();
    assert_eq!(clip.analysis.landmarks.knees[0], at("Character1_LeftLeg"));
    assert_eq!(
        clip.analysis.landmarks.wrists[1],
        at("Character1_RightHand")
    );
    let tmp = tempfile::tempdir().unwrap();
    let mut db = PoseDb::open(tmp.path().join("s.redb")).unwrap();
    let r = db.ingest(std::slice::from_ref(&hik)).unwrap();
    assert_eq!(r.added, 0);
    assert!(
        r.skipped[0].reason.contains("no animation curve"),
        "{:?}",
        r.skipped
    );
}

/// World positions of every frame of each take of an FBX file, by forward
/// kinematics of the BVH the reader built, with how it was sampled.
fn fbx_take_positions(
    takes: &posedb::format::Takes,
) -> Vec<(String, String, Vec<Vec<glam::Vec3>>)> {
    takes
        .takes
        .iter()
        .map(|t| {
            let kin = Kinematics::new(&t.bvh.hierarchy);
            let mut p = Vec::new();
            let frames = (0..t.bvh.motion.frame_count)
                .map(|f| {
                    kin.positions(t.bvh.motion.frame(f), &mut p);
                    p.clone()
                })
                .collect();
            (t.name.clone(), t.rate.clone(), frames)
        })
        .collect()
}

/// ufbx's bake of each FBX stack (the fast path) against ufbx's
/// evaluation of the scene at every frame (its oracle): the same takes,
/// frames and joint positions, on the shipped FBX fixtures and every FBX
/// file of `../shared/data/formats`.
#[test]
fn shared_data_fbx_bake_gives_the_poses_of_frame_by_frame_evaluation() {
    let Some(dir) = shared_formats() else { return };
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir.join("fbx"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    files.extend(
        [
            "maya_game_sausage_7500_ascii_wiggle.fbx",
            "maya_game_sausage_6100_ascii_wiggle.fbx",
            "maya_game_sausage_6100_binary_wiggle.fbx",
        ]
        .map(fixture),
    );
    files.sort();
    let (mut baked, mut takes) = (0, 0);
    for file in &files {
        let bytes = std::fs::read(file).unwrap();
        let fast = posedb::format::fbx::takes(&bytes, file).unwrap();
        let slow = posedb::format::fbx::takes_evaluated(&bytes, file).unwrap();
        assert_eq!(fast.skipped, slow.skipped, "{}", file.display());
        let (a, b) = (fbx_take_positions(&fast), fbx_take_positions(&slow));
        assert_eq!(a.len(), b.len(), "{}", file.display());
        takes += a.len();
        for ((name, rate, x), (other, _, y)) in a.iter().zip(&b) {
            assert_eq!(name, other);
            assert_eq!(x.len(), y.len(), "{} {name}", file.display());
            baked += usize::from(rate.contains("baked by ufbx"));
            let size = y[0]
                .iter()
                .map(|p| p.distance(y[0][0]))
                .fold(0.0f32, f32::max);
            let worst = x
                .iter()
                .zip(y)
                .flat_map(|(f, g)| f.iter().zip(g).map(|(p, q)| p.distance(*q)))
                .fold(0.0f32, f32::max);
            eprintln!("{} {name}: {rate}; worst {worst} of {size}", file.display());
            assert!(
                worst <= 1e-4 * size,
                "{} {name}: a joint {worst} from ufbx's evaluation (rig size {size})",
                file.display()
            );
        }
    }
    // The fast path is the one compared: every stack of these files is
    // baked (none has a scaled rig that inherits scale unusually).
    assert_eq!(baked, takes);
    assert!(takes >= 5, "{takes} takes");
}

/// The takes of one rig share the analysis most of them agree on
/// (`clip::analyse_takes`): a take whose own analysis fails gets the
/// majority's; with no majority, each take keeps its own (here: the
/// failure); takes of another hierarchy do not vote.
#[test]
fn takes_of_one_rig_share_the_majoritys_analysis() {
    let good = read_motion(&common::data("cmu_01_01_cgspeed.bvh")).unwrap();
    let opts = posedb::skeleton::AnalysisOptions::default();
    // A take whose joints fly off to 1e20: refused on its own.
    let mut bad = good.clone();
    bad.motion.values.iter_mut().for_each(|v| *v = 1e20);
    let kin = Kinematics::for_motion(&bad.hierarchy, &bad.motion);
    assert!(posedb::skeleton::analyse_with_options(&bad, &kin, &opts).is_err());
    let clip = Clip::from_bvh(good.clone(), Path::new("good.bvh")).unwrap();
    let takes = |bvhs: &[&posedb::format::Bvh]| {
        posedb::clip::analyse_takes(bvhs, &posedb::clip::kinematics_of(bvhs), &opts)
    };
    let got = takes(&[&good, &bad, &good]);
    let shared = got[1].as_ref().expect("the majority's analysis");
    assert_eq!(shared.landmarks, clip.analysis.landmarks);
    assert_eq!(shared.groups, clip.analysis.groups);
    assert!(got.iter().all(|a| a.is_ok()));
    // No majority: one good take of two.
    let got = takes(&[&good, &bad]);
    assert!(got[0].is_ok() && got[1].is_err());
    // Takes of another hierarchy (a joint renamed) neither vote nor change:
    // two of them beside one good take leave the failure alone, and they
    // keep their own analyses.
    let mut other = good.clone();
    other.hierarchy.nodes[0].name.push_str("_other");
    let got = takes(&[&good, &other, &other, &bad]);
    assert!(got[0].is_ok() && got[1].is_ok() && got[2].is_ok() && got[3].is_err());
    let got = takes(&[&good, &good, &other, &bad]);
    assert!(got.iter().all(|a| a.is_ok()));
}
