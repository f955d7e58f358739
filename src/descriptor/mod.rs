//! Pose features (descriptor version 3): pure functions of an
//! [`Analysis`] and a frame's global positions; no IO.
//!
//! The default form, [`Form::Directions`], is [`DIRECTIONS`] unit vectors in
//! the *canonical frame* (the file's up axis turned to +Y by a proper
//! rotation): one per landmark bone (thigh, shank, foot; upper arm,
//! forearm, hand; the torso from the hips' midpoint to the shoulders'; the
//! hip and shoulder lines; the neck, from its base to the skull), each from
//! one landmark of the analysis to another. What lies
//! above the skull is not measured: rigs disagree on it (a head-top End
//! Site, eyes, a brow, a jaw or none), and measured, it moved the same pose
//! on a rig with face bones by up to 1.5 (chord) in that direction
//! (`examples/rerig_check.rs`). Two poses are compared bone by bone after the
//! best turn about the up axis ([`crate::align`]), each bone weighted by
//! its canonical length ([`LAYOUT`]), so a bone's difference counts once,
//! in proportion to its size, instead of moving every point below it; and
//! joints that are not landmarks (connector bones from the pelvis to the
//! hips, collars, extra spine and neck joints, twist and face bones) do
//! not enter at all. Proportions, size, heading and floor position do not
//! either: only directions are compared.
//!
//! The paper's forms, for comparison ([`Form::Positions`],
//! [`Form::Joints`]), are point clouds relative to the hips' midpoint in
//! units of the skeleton's size, compared after Kovar's turn and floor
//! shift.

pub mod packing;
pub mod similarity;

use crate::skeleton::{Analysis, Group};
use glam::{Mat3, Vec3};

/// Version of the descriptor (stored in the store's `meta` and checked on
/// open; schema.md section 2).
pub const DESCRIPTOR_VERSION: u32 = 3;

/// The landmark bones.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Bone {
    Thigh,
    Shank,
    Foot,
    UpperArm,
    Forearm,
    Hand,
    Torso,
    HipLine,
    ShoulderLine,
    Neck,
}

impl Bone {
    pub fn name(self) -> &'static str {
        match self {
            Bone::Thigh => "thigh",
            Bone::Shank => "shank",
            Bone::Foot => "foot",
            Bone::UpperArm => "upper_arm",
            Bone::Forearm => "forearm",
            Bone::Hand => "hand",
            Bone::Torso => "torso",
            Bone::HipLine => "hip_line",
            Bone::ShoulderLine => "shoulder_line",
            Bone::Neck => "neck",
        }
    }
}

/// One direction of the descriptor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Slot {
    pub bone: Bone,
    pub group: Group,
    /// The bone's canonical length, as a share of the body size: its
    /// weight in the distance (see [`LAYOUT`]).
    pub weight: f32,
}

const fn slot(bone: Bone, group: Group, weight: f32) -> Slot {
    Slot {
        bone,
        group,
        weight,
    }
}

/// Directions per pose.
pub const DIRECTIONS: usize = 16;

/// A pose: its directions in [`LAYOUT`] order (canonical frame; a bone of
/// no length is the zero vector).
pub type Directions = [Vec3; DIRECTIONS];

/// The layout, group by group. Weights are canonical bone lengths as
/// shares of the body size (mean leg + spine + head length): the medians
/// over the 17 distinct rigs of `shared/data/bvh` (`cargo run --release
/// --example bone_fractions -- $(find ../shared/data/bvh -name '*.bvh')`),
/// the two sides averaged, rounded to 0.01. Anatomical proportions, not
/// fitted to any pair of files.
pub const LAYOUT: [Slot; DIRECTIONS] = [
    slot(Bone::Thigh, Group::LeftLeg, 0.22),
    slot(Bone::Shank, Group::LeftLeg, 0.22),
    slot(Bone::Foot, Group::LeftLeg, 0.09),
    slot(Bone::Thigh, Group::RightLeg, 0.22),
    slot(Bone::Shank, Group::RightLeg, 0.22),
    slot(Bone::Foot, Group::RightLeg, 0.09),
    slot(Bone::UpperArm, Group::LeftArm, 0.14),
    slot(Bone::Forearm, Group::LeftArm, 0.13),
    slot(Bone::Hand, Group::LeftArm, 0.06),
    slot(Bone::UpperArm, Group::RightArm, 0.14),
    slot(Bone::Forearm, Group::RightArm, 0.13),
    slot(Bone::Hand, Group::RightArm, 0.06),
    slot(Bone::Torso, Group::Spine, 0.24),
    slot(Bone::HipLine, Group::Spine, 0.09),
    slot(Bone::ShoulderLine, Group::Spine, 0.17),
    slot(Bone::Neck, Group::Head, 0.08),
];

/// Start of each group's directions in [`LAYOUT`], plus the end.
pub const fn group_offsets() -> [usize; 7] {
    let mut o = [0usize; 7];
    let mut k = 0;
    while k < DIRECTIONS {
        o[LAYOUT[k].group as usize + 1] += 1;
        k += 1;
    }
    let mut g = 0;
    while g < 6 {
        o[g + 1] += o[g];
        g += 1;
    }
    o
}

/// The base weight of each direction (its canonical length).
pub fn base_weights() -> [f32; DIRECTIONS] {
    std::array::from_fn(|k| LAYOUT[k].weight)
}

/// The position in [`LAYOUT`] of a bone of a group.
pub const fn slot_of(bone: Bone, group: Group) -> usize {
    let mut k = 0;
    while k < DIRECTIONS {
        if LAYOUT[k].bone as usize == bone as usize && LAYOUT[k].group as usize == group as usize {
            return k;
        }
        k += 1;
    }
    panic!("no such slot")
}

/// The hip line (right hip to left hip): it fixes a pose's heading in the
/// index key and the pictures.
pub const HIP_LINE: usize = slot_of(Bone::HipLine, Group::Spine);

/// A pose with each missing extremity (a zero hand or foot: a rig without
/// those bones) replaced by the direction of the bone it hangs from,
/// its likeliest direction. For the index key only, whose coordinates must
/// all be filled; the distance skips missing bones instead.
pub fn filled(d: &Directions) -> Directions {
    let mut out = *d;
    for (k, s) in LAYOUT.iter().enumerate() {
        if out[k] != Vec3::ZERO {
            continue;
        }
        let parent = match s.bone {
            Bone::Hand => Some(slot_of(Bone::Forearm, s.group)),
            Bone::Foot => Some(slot_of(Bone::Shank, s.group)),
            _ => None,
        };
        if let Some(p) = parent {
            out[k] = d[p];
        }
    }
    out
}

/// The three cloud forms `compare` can use.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Form {
    /// Landmark bone directions weighted by canonical length (the default,
    /// what the store holds).
    #[default]
    Directions,
    /// The landmark points at their real positions, relative to the hips'
    /// midpoint, in size units: the paper's size-normalised cloud.
    Positions,
    /// Every node of each group (the paper exactly), truncated to the
    /// shorter group when counts differ.
    Joints,
}

impl Form {
    pub const ALL: [Form; 3] = [Form::Directions, Form::Positions, Form::Joints];

    pub fn name(self) -> &'static str {
        match self {
            Form::Directions => "directions",
            Form::Positions => "positions",
            Form::Joints => "joints",
        }
    }

    pub fn from_name(s: &str) -> Option<Form> {
        Form::ALL.into_iter().find(|f| f.name() == s)
    }
}

/// Whether a cloud holds unit directions (turned only) or points (turned
/// and shifted along the floor).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CloudKind {
    Directions,
    Points,
}

/// A pose as per-group points or directions, with a weight per element.
#[derive(Clone, Debug, PartialEq)]
pub struct Cloud {
    pub kind: CloudKind,
    pub points: Vec<Vec3>,
    /// The weight of each element before group weights (directions: the
    /// bone's canonical length; points: 1).
    pub weights: Vec<f32>,
    /// Group `g` is `points[offsets[g]..offsets[g + 1]]`.
    pub offsets: [usize; 7],
}

impl Cloud {
    pub fn group(&self, g: Group) -> &[Vec3] {
        &self.points[self.offsets[g.index()]..self.offsets[g.index() + 1]]
    }

    /// A points cloud, group by group (`group(g)` for `Group::index` g),
    /// every point weighted 1.
    fn of_points(mut group: impl FnMut(usize) -> Vec<Vec3>) -> Cloud {
        let mut points = Vec::new();
        let mut offsets = [0usize; 7];
        for g in 0..6 {
            points.extend(group(g));
            offsets[g + 1] = points.len();
        }
        Cloud {
            kind: CloudKind::Points,
            weights: vec![1.0; points.len()],
            points,
            offsets,
        }
    }

    /// The cloud of a pose's directions.
    pub fn of_directions(d: &Directions) -> Cloud {
        Cloud {
            kind: CloudKind::Directions,
            points: d.to_vec(),
            weights: base_weights().to_vec(),
            offsets: group_offsets(),
        }
    }
}

/// A zero-length bone (in size units) is the zero vector, not a direction.
pub const ZERO_BONE: f32 = 1e-6;

/// Precomputed landmark lists for one analysed skeleton.
#[derive(Clone, Debug)]
pub struct Describer {
    /// Per direction: the nodes whose mean is its start and its end.
    ends: Vec<(Vec<usize>, Vec<usize>)>,
    /// Per group: every node of the group, in hierarchy order (Joints).
    members: [Vec<usize>; 6],
    /// Positions form: per group, the landmark point lists.
    points: [Vec<Vec<usize>>; 6],
    hips: [usize; 2],
    to_canonical: Mat3,
    inv_size: f32,
}

/// Mean position of nodes (the first node's position for one node).
#[inline]
fn mean(pos: &[Vec3], nodes: &[usize]) -> Vec3 {
    match nodes {
        [] => Vec3::ZERO,
        [one] => pos[*one],
        many => many.iter().map(|&i| pos[i]).sum::<Vec3>() / many.len() as f32,
    }
}

impl Describer {
    pub fn new(an: &Analysis) -> Describer {
        let l = &an.landmarks;
        let hips = vec![l.hips[0], l.hips[1]];
        let shoulders = vec![l.shoulders[0], l.shoulders[1]];
        // An empty hand or foot (nothing below the wrist) ends at the wrist:
        // a zero-length bone.
        let or_self = |v: &[usize], j: usize| if v.is_empty() { vec![j] } else { v.to_vec() };
        let ends: Vec<(Vec<usize>, Vec<usize>)> = LAYOUT
            .iter()
            .map(|s| {
                let side = match s.group {
                    Group::LeftLeg | Group::LeftArm => 0,
                    _ => 1,
                };
                match s.bone {
                    Bone::Thigh => (vec![l.hips[side]], vec![l.knees[side]]),
                    Bone::Shank => (vec![l.knees[side]], vec![l.ankles[side]]),
                    Bone::Foot => (vec![l.ankles[side]], or_self(&l.feet[side], l.ankles[side])),
                    Bone::UpperArm => (vec![l.shoulders[side]], vec![l.elbows[side]]),
                    Bone::Forearm => (vec![l.elbows[side]], vec![l.wrists[side]]),
                    Bone::Hand => (
                        vec![l.wrists[side]],
                        or_self(&l.hands[side], l.wrists[side]),
                    ),
                    Bone::Torso => (hips.clone(), shoulders.clone()),
                    Bone::HipLine => (vec![l.hips[1]], vec![l.hips[0]]),
                    Bone::ShoulderLine => (vec![l.shoulders[1]], vec![l.shoulders[0]]),
                    Bone::Neck => (vec![l.neck_base], vec![l.skull]),
                }
            })
            .collect();
        let mut members: [Vec<usize>; 6] = Default::default();
        for (i, g) in an.groups.iter().enumerate() {
            members[g.index()].push(i);
        }
        let limb = |side: usize, legs: bool| -> Vec<Vec<usize>> {
            if legs {
                vec![
                    vec![l.hips[side]],
                    vec![l.knees[side]],
                    vec![l.ankles[side]],
                    or_self(&l.feet[side], l.ankles[side]),
                ]
            } else {
                vec![
                    vec![l.shoulders[side]],
                    vec![l.elbows[side]],
                    vec![l.wrists[side]],
                    or_self(&l.hands[side], l.wrists[side]),
                ]
            }
        };
        let points = [
            limb(0, true),
            limb(1, true),
            limb(0, false),
            limb(1, false),
            vec![shoulders.clone()],
            vec![vec![l.skull], vec![l.head_top]],
        ];
        Describer {
            ends,
            members,
            points,
            hips: l.hips,
            to_canonical: an.to_canonical,
            inv_size: if an.size > 0.0 { 1.0 / an.size } else { 1.0 },
        }
    }

    /// The nodes [`Describer::directions`] reads.
    pub fn direction_nodes(&self) -> Vec<usize> {
        let mut nodes: Vec<usize> = self
            .ends
            .iter()
            .flat_map(|(a, b)| a.iter().chain(b))
            .copied()
            .collect();
        nodes.sort_unstable();
        nodes.dedup();
        nodes
    }

    /// The directions of a frame (global positions of every node).
    pub fn directions(&self, pos: &[Vec3]) -> Directions {
        std::array::from_fn(|k| {
            let (a, b) = &self.ends[k];
            let d = self.to_canonical * (mean(pos, b) - mean(pos, a));
            // Rounding-level lengths are zero-length bones, not directions;
            // so are overflowed (non-finite) ones.
            if d.is_finite() && d.length() * self.inv_size > ZERO_BONE {
                d.normalize()
            } else {
                Vec3::ZERO
            }
        })
    }

    /// The cloud of a frame in the given form.
    pub fn cloud(&self, pos: &[Vec3], form: Form) -> Cloud {
        let origin = 0.5 * (pos[self.hips[0]] + pos[self.hips[1]]);
        let place = |p: Vec3| self.to_canonical * (p - origin) * self.inv_size;
        match form {
            Form::Directions => Cloud::of_directions(&self.directions(pos)),
            Form::Positions => Cloud::of_points(|g| {
                self.points[g]
                    .iter()
                    .map(|nodes| place(mean(pos, nodes)))
                    .collect()
            }),
            Form::Joints => {
                Cloud::of_points(|g| self.members[g].iter().map(|&m| place(pos[m])).collect())
            }
        }
    }

    /// The length of each landmark bone in a frame, as a share of the size
    /// measure (how [`LAYOUT`]'s weights were measured).
    pub fn bone_fractions(&self, pos: &[Vec3]) -> [f32; DIRECTIONS] {
        std::array::from_fn(|k| {
            let (a, b) = &self.ends[k];
            mean(pos, a).distance(mean(pos, b)) * self.inv_size
        })
    }
}

/// Canonical lengths of each direction for drawing (the weights: canonical
/// bone lengths).
pub fn canonical_lengths() -> [f32; DIRECTIONS] {
    base_weights()
}

/// The length the pictures give the head above the skull (size units).
const HEAD_DRAWN: f32 = 0.09;

/// A stick figure of a pose: the landmark points walked from the hips'
/// midpoint with canonical lengths (for pictures), as polylines per group.
pub fn stick_figure(d: &Directions) -> [Vec<Vec3>; 6] {
    let len = canonical_lengths();
    let at = |b: Bone, g: Group| slot_of(b, g);
    let step = |k: usize| d[k] * len[k];
    let half_hip = 0.5 * step(HIP_LINE);
    let torso = step(at(Bone::Torso, Group::Spine));
    let half_sh = 0.5 * step(at(Bone::ShoulderLine, Group::Spine));
    let chain = |start: Vec3, bones: [usize; 3]| -> Vec<Vec3> {
        let mut p = start;
        let mut out = vec![p];
        for k in bones {
            p += step(k);
            out.push(p);
        }
        out
    };
    let leg = |g: Group, start: Vec3| {
        chain(
            start,
            [at(Bone::Thigh, g), at(Bone::Shank, g), at(Bone::Foot, g)],
        )
    };
    let arm = |g: Group, start: Vec3| {
        chain(
            start,
            [
                at(Bone::UpperArm, g),
                at(Bone::Forearm, g),
                at(Bone::Hand, g),
            ],
        )
    };
    let neck = step(at(Bone::Neck, Group::Head));
    let skull = torso + neck;
    // The head itself is not measured (rigs disagree on what is above the
    // skull): drawn as the neck's continuation.
    let top = skull + neck.normalize_or_zero() * HEAD_DRAWN;
    [
        leg(Group::LeftLeg, half_hip),
        leg(Group::RightLeg, -half_hip),
        arm(Group::LeftArm, torso + half_sh),
        arm(Group::RightArm, torso - half_sh),
        vec![
            -half_hip,
            half_hip,
            Vec3::ZERO,
            torso,
            torso - half_sh,
            torso + half_sh,
        ],
        vec![torso, skull, top],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_groups_are_contiguous_and_complete() {
        let off = group_offsets();
        assert_eq!(off[6], DIRECTIONS);
        for g in Group::ALL {
            for (k, slot) in LAYOUT
                .iter()
                .enumerate()
                .take(off[g.index() + 1])
                .skip(off[g.index()])
            {
                assert_eq!(slot.group, g, "slot {k}");
            }
        }
        assert_eq!(LAYOUT[HIP_LINE].bone, Bone::HipLine);
        assert!(LAYOUT.iter().all(|s| s.weight > 0.0));
    }

    #[test]
    fn a_stick_figure_stands_on_its_directions() {
        let mut d = [Vec3::NEG_Y; DIRECTIONS];
        for g in [Group::Spine, Group::Head] {
            d[group_offsets()[g.index()]..group_offsets()[g.index() + 1]].fill(Vec3::Y);
        }
        d[HIP_LINE] = Vec3::X;
        d[slot_of(Bone::ShoulderLine, Group::Spine)] = Vec3::X;
        let f = stick_figure(&d);
        let len = canonical_lengths();
        let leg: f32 = (0..3).map(|k| len[k]).sum();
        assert!((f[0].last().unwrap().y + leg).abs() < 1e-6);
        assert!(f[0][0].x > 0.0 && f[1][0].x < 0.0);
    }
}
