//! The cross-rig part of the evaluation: pairs of the same motion on rigs of
//! different families (real files retargeted by joint names, see
//! [`crate::variants::retarget`]), split into the pairs the descriptor was
//! designed on and pairs it was not (held out until the design was fixed),
//! the re-rig transforms of the invariance table, and rest poses of
//! T-posed rigs of different families.

use crate::clip::Clip;
use crate::descriptor::Directions;
use crate::kinematics::locals::{Local, decode, world};
use crate::variants::rerig::Rerig;
use crate::variants::retarget::{RigMap, retarget};
use glam::{DQuat, Quat};
use std::path::Path;

/// Whether a pair was used while designing the descriptor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    /// Looked at while designing (tuned on).
    Design,
    /// Not looked at until the design was fixed (then looked at: the
    /// retargeting bugs and two analysis bugs they showed were fixed, see
    /// the closing note of issue 11).
    HeldOut,
    /// Added after the design and those fixes, run once and reported as
    /// found: nothing was changed for them.
    Fresh,
}

impl Split {
    pub fn name(self) -> &'static str {
        match self {
            Split::Design => "design",
            Split::HeldOut => "held out",
            Split::Fresh => "fresh",
        }
    }
}

/// One retargeted pair: a real file's motion (`source`) on the skeleton of
/// another real file of another family (`target`), paths relative to the
/// data folder.
pub struct RigPair {
    pub source: &'static str,
    pub target: &'static str,
    pub split: Split,
}

/// Motion sources and target skeletons, by family. Every pair of a source
/// and a target of another family is used.
const DESIGN_SOURCES: [(&str, &str); 4] = [
    ("cmu mb", "cmu_asfamc_fairmotion/01_01.bvh"),
    (
        "bandai",
        "bandai_namco_ds1/data/dataset-1_dash_normal_001.bvh",
    ),
    (
        "mixamo",
        "animated_drawings/hist/mixamo/Boxing_mixamo.com.bvh",
    ),
    (
        "daz",
        "cmu_daz_makehuman_rgbdacq/02_03_dazfriendly_2018.bvh",
    ),
];
const DESIGN_TARGETS: [(&str, &str); 6] = [
    (
        "hybrid",
        "cmu_daz_makehuman_rgbdacq/02_03_makehuman_hybrid.bvh",
    ),
    ("daz", "cmu_daz_makehuman_rgbdacq/DAZFriendlyCMU.bvh"),
    ("cmu mb", "cmu_daz_makehuman_rgbdacq/DAZFriendlyCGSPEED.bvh"),
    ("mixamo", "bvhpython_20tab/test_freebvh.bvh"),
    (
        "bandai",
        "bandai_namco_ds1/data/dataset-1_bow_angry_001.bvh",
    ),
    ("neuron", "perception_neuron_meifeng3/down_1Char00.bvh"),
];
const HELD_OUT_SOURCES: [(&str, &str); 6] = [
    ("neuron", "perception_neuron_meifeng3/down_1Char00.bvh"),
    ("fair", "animated_drawings/hist/5yr_old/jumping.bvh"),
    ("rokoko", "animated_drawings/head/rokoko/jesse_dance.bvh"),
    (
        "asf-named",
        "animated_drawings/hist/cmu_new2/frontkick001.bvh",
    ),
    ("mocapbank", "bvhpython_20tab/test_mocapbank.bvh"),
    ("cmu 3dsmax", "cmu_3dsmax_bvh11/131_02.bvh"),
];
const HELD_OUT_TARGETS: [(&str, &str); 7] = [
    ("makehuman", "cmu_daz_makehuman_rgbdacq/makehuman.bvh"),
    ("fair", "animated_drawings/head/fair1/dab.bvh"),
    (
        "asf-named",
        "animated_drawings/hist/cmu_new2/motorcycle.bvh",
    ),
    ("pybvh60", "pybvh_fixtures/bvh_test3.bvh"),
    ("rokoko", "animated_drawings/head/rokoko/jesse_dance.bvh"),
    ("mocapbank", "bvhpython_20tab/test_mocapbank.bvh"),
    ("cmu mb", "xia_cmu_skeleton_dme/example.bvh"),
];

const FRESH_SOURCES: [(&str, &str); 5] = [
    ("mixamo", "ganimator/Joe/Walk-In-Circle.bvh"),
    ("cmu", "xia_cmu_skeleton_dme/xia_test/old_13_000.bvh"),
    ("daz", "ganimator/Eight/08_01_trimmed.bvh"),
    ("fair", "animated_drawings/head/fair1/zombie.bvh"),
    ("cmu", "cmu_daz_makehuman_rgbdacq/102_01cc.bvh"),
];
const FRESH_TARGETS: [(&str, &str); 5] = [
    ("biovision", "cmu_daz_makehuman_rgbdacq/example.bvh"),
    ("pybvh23", "pybvh_fixtures/bvh_test2.bvh"),
    ("mixamo", "ganimator/Walking/walking.bvh"),
    (
        "hybrid",
        "cmu_daz_makehuman_rgbdacq/makeHumanCMUDefaultHybridSkeleton.bvh",
    ),
    ("pybvh24", "pybvh_fixtures/standard_skeleton.bvh"),
];

/// Every retargeted pair of the evaluation.
pub fn rig_pairs() -> Vec<RigPair> {
    let mut out = Vec::new();
    for (split, sources, targets) in [
        (Split::Design, &DESIGN_SOURCES[..], &DESIGN_TARGETS[..]),
        (Split::HeldOut, &HELD_OUT_SOURCES[..], &HELD_OUT_TARGETS[..]),
        (Split::Fresh, &FRESH_SOURCES[..], &FRESH_TARGETS[..]),
    ] {
        for &(sf, s) in sources {
            for &(tf, t) in targets {
                if sf != tf {
                    out.push(RigPair {
                        source: s,
                        target: t,
                        split,
                    });
                }
            }
        }
    }
    out
}

/// The rotation from a clip's file axes to +Y up.
fn up_of(c: &Clip) -> DQuat {
    Quat::from_mat3(&c.analysis.to_canonical).as_dquat()
}

/// `source`'s motion on `target`'s skeleton, analysed; `name` names it in
/// errors.
pub fn retargeted(source: &Clip, target: &Clip, name: &Path) -> Result<Clip, String> {
    let sm = RigMap::by_names(&source.bvh.hierarchy)
        .map_err(|e| format!("{}: {e}", source.path.display()))?;
    let tm = RigMap::by_names(&target.bvh.hierarchy)
        .map_err(|e| format!("{}: {e}", target.path.display()))?;
    let b = retarget(
        &source.bvh,
        &sm,
        up_of(source),
        &target.bvh,
        &tm,
        up_of(target),
    );
    Clip::from_bvh(b, name).map_err(|e| e.to_string())
}

/// The re-rig transforms of the invariance table, and all of them at once.
pub fn rerig_transforms(seed: u64) -> Vec<(&'static str, Vec<Rerig>)> {
    let single = vec![
        Rerig::HipConnectors { up: true },
        Rerig::HipConnectors { up: false },
        Rerig::Collars { higher: true },
        Rerig::Collars { higher: false },
        Rerig::SpineJoints {
            count: 1,
            bend: 0.0,
        },
        Rerig::SpineJoints {
            count: 5,
            bend: 0.15,
        },
        Rerig::NeckJoints { count: 1 },
        Rerig::NeckJoints { count: 3 },
        Rerig::FaceBones,
        Rerig::TwistBones { in_chain: true },
        Rerig::TwistBones { in_chain: false },
        Rerig::EndSites { seed },
        Rerig::APose,
        Rerig::Prop {
            side: 1,
            length: 1.0,
        },
        Rerig::IkTargets,
        Rerig::Tail,
        Rerig::HipLine {
            degrees: 20.0,
            stride: 0.0,
        },
        Rerig::HipLine {
            degrees: 0.0,
            stride: 25.0,
        },
    ];
    let mut out: Vec<(&'static str, Vec<Rerig>)> = single
        .iter()
        .map(|t| (rerig_row(t), vec![t.clone()]))
        .collect();
    out.push((
        "rerig: all at once",
        vec![
            Rerig::HipConnectors { up: true },
            Rerig::Collars { higher: false },
            Rerig::SpineJoints {
                count: 3,
                bend: 0.1,
            },
            Rerig::NeckJoints { count: 2 },
            Rerig::FaceBones,
            Rerig::TwistBones { in_chain: true },
            Rerig::EndSites { seed: seed ^ 1 },
            Rerig::APose,
            Rerig::Prop {
                side: 0,
                length: 0.8,
            },
            Rerig::IkTargets,
        ],
    ));
    out
}

/// Accessories of a game character that no rig of the evaluation has, as
/// the Blender barbarian of `../shared/data/formats` has them (issue 13): a
/// loincloth (rigid with the pelvis, as a retargeted capture leaves it, or
/// swinging with the thighs), props about half the body size in both
/// hands, and those with IK targets on a floor root. The analysis was not
/// designed for them and fails some (on the shipped files: a swinging
/// loincloth over half the legs is refused as limb-like, props in both
/// hands make `asf_dance.bvh` unanalysable; a prop gripped at a wrist that
/// is a leaf joint has its arm's hinge put on it;
/// `examples/accessory_check.rs` counts them on the shared data), so they
/// are rows of the evaluation's invariance table, which reports how often,
/// and not of `tests/invariance.rs`'s test of every row of
/// [`rerig_transforms`] (its loincloth test covers both kinds on every
/// fixture).
pub fn accessory_transforms() -> Vec<(&'static str, Vec<Rerig>)> {
    let cloth = |swings| Rerig::Loincloth {
        length: 0.25,
        swings,
    };
    let props = || (0..2).map(|side| Rerig::Prop { side, length: 0.5 });
    vec![
        ("rerig: loincloth", vec![cloth(false)]),
        (
            "rerig: loincloth swinging with the thighs",
            vec![cloth(true)],
        ),
        ("rerig: props in both hands", props().collect()),
        (
            "rerig: props in both hands, IK targets and a loincloth",
            props().chain([Rerig::IkTargets, cloth(false)]).collect(),
        ),
    ]
}

/// The names of a clip's limb joints (hips, knees, ankles, shoulders,
/// elbows, wrists, each pair left then right): a re-rigged copy keeps the
/// original's names, so an analysis that found the same limbs gives the
/// same list.
pub fn limb_joint_names(c: &Clip) -> Vec<String> {
    let m = &c.analysis.landmarks;
    [m.hips, m.knees, m.ankles, m.shoulders, m.elbows, m.wrists]
        .iter()
        .flatten()
        .map(|&i| c.bvh.hierarchy.nodes[i].name.clone())
        .collect()
}

/// The invariance row of a re-rig transform.
fn rerig_row(t: &Rerig) -> &'static str {
    match t {
        Rerig::HipConnectors { up: true } => "rerig: hip connectors up",
        Rerig::HipConnectors { up: false } => "rerig: hip connectors down",
        Rerig::Collars { higher: true } => "rerig: collars higher",
        Rerig::Collars { higher: false } => "rerig: collars lower",
        Rerig::SpineJoints { count: 1, .. } => "rerig: spine of 1 joint",
        Rerig::SpineJoints { .. } => "rerig: spine of 5 joints, bent",
        Rerig::NeckJoints { count: 1 } => "rerig: neck of 1 joint",
        Rerig::NeckJoints { .. } => "rerig: neck of 3 joints",
        Rerig::FaceBones => "rerig: face bones and jaw",
        Rerig::TwistBones { in_chain: true } => "rerig: twist bones in the limbs",
        Rerig::TwistBones { in_chain: false } => "rerig: twist bones beside the limbs",
        Rerig::EndSites { .. } => "rerig: other End Site lengths",
        Rerig::APose => "rerig: A-pose rest",
        Rerig::Prop { .. } => "rerig: prop under a wrist",
        Rerig::IkTargets => "rerig: IK targets",
        Rerig::Tail => "rerig: tail",
        Rerig::Loincloth { .. } => "rerig: loincloth",
        Rerig::HipLine { stride, .. } if *stride == 0.0 => "rerig: hip line turned 20 degrees",
        Rerig::HipLine { .. } => "rerig: hip line turning with the stride",
    }
}

/// Applies re-rig transforms in turn (each re-analysing the result).
pub fn rerigged(clip: &Clip, steps: &[Rerig]) -> Result<Clip, String> {
    let mut cur = clip.clone();
    for t in steps {
        let b = crate::variants::rerig::apply(&cur, t);
        cur = Clip::from_bvh(b, &clip.path).map_err(|e| format!("{}: {e}", t.name()))?;
    }
    Ok(cur)
}

/// Files whose rest pose (every rotation zero) is a T-pose, with their
/// family: rest poses of different families are the same pose.
/// (MakeHuman's CMU hybrid skeleton file is not among them: its rest is an
/// A-pose with bent elbows.)
pub const T_POSES: [(&str, &str); 6] = [
    ("cmu mb", "cmu_daz_makehuman_rgbdacq/DAZFriendlyCGSPEED.bvh"),
    ("daz", "cmu_daz_makehuman_rgbdacq/DAZFriendlyCMU.bvh"),
    ("mixamo", "bvhpython_20tab/test_freebvh.bvh"),
    ("neuron", "perception_neuron_meifeng3/down_1Char00.bvh"),
    ("fair", "animated_drawings/head/fair1/dab.bvh"),
    ("pybvh24", "pybvh_fixtures/standard_skeleton.bvh"),
];

/// A clip's rest pose (every rotation zero, each bone's translation as in
/// the first frame) described with the clip's own analysis.
pub fn rest_directions(clip: &Clip) -> Directions {
    let l = decode(&clip.bvh);
    let frame: Vec<Local> = l.frames[0]
        .iter()
        .map(|x| Local {
            t: x.t,
            r: DQuat::IDENTITY,
        })
        .collect();
    let pos: Vec<glam::Vec3> = world(&l.nodes, &frame)
        .into_iter()
        .map(|w| w.1.as_vec3())
        .collect();
    clip.describer.directions(&pos)
}

/// The evaluation's stored motion on re-rigged skeletons: the first `n` of
/// `queries` of stored skeletons, each on its clip re-rigged by the next
/// row of [`rerig_transforms`]`(seed)`, as (the re-rigged clip, the frame,
/// the row's name). A clip a re-rig refuses is left out.
pub fn rerigged_queries(
    queries: &[super::SpeedQuery],
    n: usize,
    seed: u64,
) -> Vec<(Clip, usize, &'static str)> {
    let rows = rerig_transforms(seed);
    queries
        .iter()
        .filter(|q| !q.held_out)
        .take(n)
        .enumerate()
        .filter_map(|(i, q)| {
            let (row, steps) = &rows[i % rows.len()];
            Some((rerigged(q.clip, steps).ok()?, q.frame, *row))
        })
        .collect()
}
