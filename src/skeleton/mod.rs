//! Topological analysis: which joints are the legs, arms, spine and head of
//! any humanoid skeleton, and which of them are the landmarks the pose
//! descriptor measures, found without using joint names.
//!
//! # Stages (one module each, in order)
//!
//! 1. [`tree`]: bone lengths measured in the motion (the median over up to
//!    [`SAMPLE_FRAMES`] evenly spaced frames of each node's distance to its
//!    parent), so they hold for joints with position channels and do not
//!    depend on how the rest pose is oriented. Bones whose length moves
//!    (IK targets, prop handles) and joints the caller asks to ignore are
//!    cut off with their subtrees.
//! 2. [`limbs::long_branches`]: a long-path decomposition of the body tree
//!    with bone lengths as the metric: the two leaves farthest apart, then
//!    each time the leaf farthest from everything chosen so far. A humanoid
//!    has five long branches; fingers, toes, twist joints, eyes and jaws are
//!    short ones off them; props, weapons and tails are extra long ones.
//! 3. [`limbs::bodies`]: of the first [`limbs::MAX_BRANCHES`] branches, the
//!    five that make the best humanoid: two mirror pairs (similar length and
//!    joint count, same attachment) and a head that hangs where the arms do;
//!    the pair farther from the head along the tree are the legs. Each limb
//!    is the part of the tree cut off where its path meets the others, so
//!    hand and face hubs stay inside their limb and a root on the floor
//!    above the hips stays in the spine. The tips of each pair are then
//!    reselected among the limb's leaves to match each other, so a prop
//!    under one wrist is not that arm's tip. The branches left over are
//!    reported ([`Ignored`]); two or more limb-like ones on the torso make
//!    a creature, which is refused, and one inside the head means the head
//!    is the upper body (an arm and the real head in it): the next choices
//!    on the same legs are tried.
//! 4. [`hinge`]: the hinge of each limb (hip, knee, ankle; shoulder, elbow,
//!    wrist) from where the chain bends in the motion.
//! 5. [`head`]: the head's tip (its highest leaf), the skull (the joint the
//!    head turns about) and the spine (pelvis to where the head attaches).
//! 6. [`up`]: the up axis, and the check that the legs hang opposite the
//!    spine (a quadruped's legs are at right angles to it).
//! 7. [`sides`]: left and right from the knees' hinge axis, the feet, and
//!    (only where those are unsure) the names.

pub mod head;
pub mod hinge;
pub mod limbs;
pub mod names;
pub mod sides;
pub mod tree;
pub mod up;

pub use names::name_side;

use crate::format::bvh::{Bvh, Frames, Hierarchy, spaced};
use crate::kinematics::Kinematics;
use glam::{Mat3, Vec3};
use std::fmt;
use tree::BoneTree;

/// The six body groups.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Group {
    LeftLeg = 0,
    RightLeg = 1,
    LeftArm = 2,
    RightArm = 3,
    Spine = 4,
    Head = 5,
}

impl Group {
    pub const ALL: [Group; 6] = [
        Group::LeftLeg,
        Group::RightLeg,
        Group::LeftArm,
        Group::RightArm,
        Group::Spine,
        Group::Head,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Group::LeftLeg => "left_leg",
            Group::RightLeg => "right_leg",
            Group::LeftArm => "left_arm",
            Group::RightArm => "right_arm",
            Group::Spine => "spine",
            Group::Head => "head",
        }
    }

    pub fn from_name(s: &str) -> Option<Group> {
        Group::ALL.into_iter().find(|g| g.name() == s)
    }

    pub fn index(self) -> usize {
        self as usize
    }
}

impl fmt::Display for Group {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A signed coordinate axis of the file.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Axis {
    /// 0 = X, 1 = Y, 2 = Z.
    pub index: usize,
    pub positive: bool,
}

impl Axis {
    pub fn vec(self) -> Vec3 {
        let v = crate::kinematics::axis_vec(self.index);
        if self.positive { v } else { -v }
    }

    /// The signed axis nearest to `v`.
    pub fn nearest(v: Vec3) -> Axis {
        let a = v.abs();
        let index = if a.x >= a.y && a.x >= a.z {
            0
        } else if a.y >= a.z {
            1
        } else {
            2
        };
        Axis {
            index,
            positive: v[index] >= 0.0,
        }
    }
}

impl fmt::Display for Axis {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}{}",
            if self.positive { '+' } else { '-' },
            ['X', 'Y', 'Z'][self.index]
        )
    }
}

/// Why a skeleton cannot be analysed as a humanoid.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum AnalysisError {
    #[error("cannot analyse as a humanoid: no frames to analyse")]
    NoFrames,
    #[error(
        "cannot analyse as a humanoid: joint positions beyond 1e15 (absurd OFFSET or position values): not a skeleton"
    )]
    AbsurdCoordinates,
    #[error(
        "cannot analyse as a humanoid: the skeleton has {found} end point(s); a humanoid needs at least 5 (two legs, two arms, a head)"
    )]
    TooFewEndPoints { found: usize },
    #[error("cannot analyse as a humanoid: every bone has zero length")]
    ZeroLength,
    #[error(
        "cannot analyse as a humanoid: fewer than 5 limb-like branches (two legs, two arms and a head are needed)"
    )]
    TooFewBranches,
    #[error("cannot analyse as a humanoid: the limbs do not meet (disconnected hierarchy)")]
    Disconnected,
    #[error(
        "cannot analyse as a humanoid: no mirror pair of limbs: the best pair has lengths {a:.3} and {b:.3}"
    )]
    NoMirrorPair { a: f32, b: f32 },
    #[error(
        "cannot analyse as a humanoid: more than five limb-like branches ({extra} more on the body, the longest {length:.3} beside legs of {leg:.3}): not a humanoid (a quadruped or a creature? `--ignore-joints` leaves branches out)"
    )]
    ExtraLimbs { extra: usize, length: f32, leg: f32 },
    #[error(
        "cannot analyse as a humanoid: the limb taken for the head carries a branch as long as a limb ({length:.3}, beside legs of {leg:.3}): the arms or the head hang elsewhere (`--ignore-joints` leaves branches out)"
    )]
    HeadCarriesLimb { length: f32, leg: f32 },
    #[error(
        "cannot analyse as a humanoid: it stands on four legs (at rest, the limbs taken for arms reach the floor with the legs, and the spine lies level): a quadruped"
    )]
    OnFourLegs,
    #[error(
        "cannot analyse as a humanoid: the limbs taken for legs do not hang opposite the spine (mean angle {degrees:.0} degrees between pelvis->head and pelvis->feet; a humanoid has about 180, a quadruped about 90): a lone hand or head, or a quadruped?"
    )]
    LegsNotOpposite { degrees: f32 },
}

/// How left and right were decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SideCue {
    /// The knees' hinge axis (flexed knees point forward).
    Knees,
    /// The feet point forward (straight legs, e.g. a T-pose).
    Feet,
    /// The geometric cues were unsure or silent; joint names decided.
    Names,
    /// Neither cue decided; the labels may be swapped.
    Guess,
}

impl SideCue {
    pub fn name(self) -> &'static str {
        match self {
            SideCue::Knees => "knees",
            SideCue::Feet => "feet",
            SideCue::Names => "names",
            SideCue::Guess => "guess",
        }
    }
}

/// How left and right were decided, and how sure.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sides {
    pub cue: SideCue,
    /// |sum of per-frame side votes| / sum of their magnitudes, for the legs
    /// (best of knees and feet) and the arms: 1 = every frame agrees.
    pub confidence: [f32; 2],
    /// Whether the joint names agree with the decision (`None`: the names
    /// do not say).
    pub names_agree: Option<bool>,
}

/// The joints the descriptor measures (`[left, right]` pairs).
#[derive(Clone, Debug, PartialEq)]
pub struct Landmarks {
    pub hips: [usize; 2],
    pub knees: [usize; 2],
    pub ankles: [usize; 2],
    /// The nodes below each ankle whose mean ends the foot (toes; a long
    /// branch under the ankle is not the foot).
    pub feet: [Vec<usize>; 2],
    pub shoulders: [usize; 2],
    pub elbows: [usize; 2],
    pub wrists: [usize; 2],
    /// The nodes below each wrist whose mean ends the hand (fingers; a
    /// prop or weapon under the wrist is not the hand).
    pub hands: [Vec<usize>; 2],
    /// Where the neck starts (the head's chain's first joint past a bone of
    /// some length; the head's attachment for a rig without a neck).
    pub neck_base: usize,
    /// The joint the head turns about.
    pub skull: usize,
    /// The top of the head (the skull itself when the rig has nothing
    /// above it).
    pub head_top: usize,
}

/// Why a branch of the skeleton is not used.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IgnoredKind {
    /// A long branch beyond the five limbs (a prop, a weapon, a tail).
    ExtraBranch,
    /// A bone whose length moves in the motion (an IK target, a handle).
    MovingBone,
    /// Named by the caller (`--ignore-joints`).
    Requested,
    /// Under a wrist or ankle but too long to be part of the hand or foot.
    NotHandOrFoot,
    /// A small branch lying on a bone (a twist bone beside it).
    BesideBone,
}

impl IgnoredKind {
    pub fn name(self) -> &'static str {
        match self {
            IgnoredKind::ExtraBranch => "extra branch",
            IgnoredKind::MovingBone => "bone of moving length",
            IgnoredKind::Requested => "ignored by request",
            IgnoredKind::NotHandOrFoot => "too long for the hand or foot",
            IgnoredKind::BesideBone => "helper on a bone",
        }
    }
}

/// A branch the analysis leaves out.
#[derive(Clone, Debug, PartialEq)]
pub struct Ignored {
    /// Its first node (the whole subtree below is left out, for
    /// `ExtraBranch` the path from where it leaves the body to its tip).
    pub node: usize,
    /// Its end.
    pub tip: usize,
    pub kind: IgnoredKind,
    /// Along the bones, file units.
    pub length: f32,
}

/// The result of the analysis.
#[derive(Clone, Debug)]
pub struct Analysis {
    /// Group of every node (End Sites included), indexed like
    /// `Hierarchy::nodes`; a left-out node has the group of the body node
    /// it hangs from.
    pub groups: Vec<Group>,
    /// Per group (indexed by `Group::index`): the chain of node indices from
    /// the attachment (included) to the tip. For the spine: pelvis to the
    /// head's attachment.
    pub chains: [Vec<usize>; 6],
    pub landmarks: Landmarks,
    /// The body centre: where the legs attach.
    pub pelvis: usize,
    /// Where the head attaches.
    pub chest: usize,
    /// Up axis of the file.
    pub up: Axis,
    /// Rotation from file axes to the canonical frame (+Y up).
    pub to_canonical: Mat3,
    /// Facing direction in frame 0 (file axes, unit, horizontal).
    pub facing: Vec3,
    /// Size measure: mean leg length + spine length + head length, along the
    /// chains, in file units.
    pub size: f32,
    pub sides: Sides,
    /// Branches left out, in node order.
    pub ignored: Vec<Ignored>,
}

/// Options of the analysis.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct AnalysisOptions {
    /// Joints (with everything below them) left out: name patterns
    /// ([`crate::glob`]).
    pub ignore_joints: Vec<String>,
}

/// Frames used for the analysis: up to this many, evenly spaced.
pub const SAMPLE_FRAMES: usize = 64;

/// Joint coordinates beyond this refuse the analysis (their squares and
/// sums would overflow `f32`).
const MAX_COORDINATE: f32 = 1e15;

/// A node below a wrist (ankle) belongs to the hand (foot) when its subtree
/// reaches at most this share of the limb's length (attachment to tip,
/// along the bones) from the wrist: a hand is a fifth to a quarter of the
/// arm and a foot a sixth of the leg in the working set's rigs (a third with
/// End Sites three times as long); a prop, a weapon or a rope is longer.
pub const HAND_REACH: f32 = 0.45;

/// A branch of the hand (foot) hub counts toward the hub when it reaches
/// this share of the limb's length (a zero-length helper does not).
pub const HUB_BRANCH: f32 = 0.03;

/// Analyses a parsed file.
pub fn analyse(bvh: &Bvh) -> Result<Analysis, AnalysisError> {
    analyse_with(bvh, &Kinematics::for_motion(&bvh.hierarchy, &bvh.motion))
}

/// As [`analyse`], with the file's forward kinematics already built.
pub fn analyse_with(bvh: &Bvh, kin: &Kinematics) -> Result<Analysis, AnalysisError> {
    analyse_with_options(bvh, kin, &AnalysisOptions::default())
}

/// As [`analyse_with`], with options.
pub fn analyse_with_options(
    bvh: &Bvh,
    kin: &Kinematics,
    opts: &AnalysisOptions,
) -> Result<Analysis, AnalysisError> {
    analyse_frames(&bvh.hierarchy, kin, &bvh.motion, opts)
}

/// As [`analyse_with_options`], reading only the frames
/// [`analysis_frames`] names (a file streamed past holds no others).
pub fn analyse_frames(
    h: &Hierarchy,
    kin: &Kinematics,
    m: &dyn Frames,
    opts: &AnalysisOptions,
) -> Result<Analysis, AnalysisError> {
    let mut samples: Vec<Vec<Vec3>> = Vec::new();
    if m.count() == 0 {
        samples.push(kin.rest_positions());
    }
    for f in spaced(m.count(), SAMPLE_FRAMES) {
        let mut p = Vec::new();
        kin.positions(m.frame(f), &mut p);
        samples.push(p);
    }
    analyse_samples(h, &kin.rest_positions(), &samples, opts)
}

/// Every frame the analysis of a motion of `count` frames reads, with the
/// forward kinematics it builds ([`Kinematics::for_frames`]): ascending.
pub fn analysis_frames(count: usize) -> Vec<usize> {
    let mut v: Vec<usize> = spaced(count, SAMPLE_FRAMES)
        .chain(spaced(count, crate::kinematics::WORLD_TEST_FRAMES))
        .collect();
    v.sort_unstable();
    v.dedup();
    v
}

pub(crate) fn median(mut v: Vec<f32>) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    v[mid]
}

/// A point at `frac` of the arc length along `path` in `pos`.
pub fn point_at(pos: &[Vec3], path: &[usize], frac: f32) -> Vec3 {
    let total: f32 = path.windows(2).map(|w| pos[w[0]].distance(pos[w[1]])).sum();
    if total <= 0.0 || path.len() < 2 {
        return pos[path[0]];
    }
    let target = frac.clamp(0.0, 1.0) * total;
    let mut acc = 0.0;
    for w in path.windows(2) {
        let d = pos[w[0]].distance(pos[w[1]]);
        if acc + d >= target && d > 0.0 {
            let t = (target - acc) / d;
            return pos[w[0]].lerp(pos[w[1]], t);
        }
        acc += d;
    }
    pos[*path.last().expect("non-empty path")]
}

/// Rotation taking `up` to +Y (a proper rotation, so handedness is kept).
pub fn canonical_rotation(up: Axis) -> Mat3 {
    use std::f32::consts::FRAC_PI_2;
    match (up.index, up.positive) {
        (1, true) => Mat3::IDENTITY,
        (1, false) => Mat3::from_rotation_x(std::f32::consts::PI),
        (2, true) => Mat3::from_rotation_x(-FRAC_PI_2),
        (2, false) => Mat3::from_rotation_x(FRAC_PI_2),
        (0, true) => Mat3::from_rotation_z(FRAC_PI_2),
        _ => Mat3::from_rotation_z(-FRAC_PI_2),
    }
}

/// A side branch whose every node stays this close (a share of the limb's
/// length) to the limb's next bone in every sampled frame lies on that bone:
/// a twist or helper bone beside it (Unreal's `upperarm_twist_01`), not a
/// hand or foot branching off.
pub const ON_BONE: f32 = 0.02;

/// Whether the subtree of `c` (a child of path node `j`) lies on the bone
/// from `j` to `next` in every sample.
fn on_bone(
    h: &Hierarchy,
    tree: &BoneTree,
    c: usize,
    j: usize,
    next: usize,
    tol: f32,
    samples: &[Vec<Vec3>],
) -> bool {
    let mut nodes = vec![c];
    let mut k = 0;
    while k < nodes.len() {
        let v = nodes[k];
        nodes.extend(
            tree.children[v]
                .iter()
                .copied()
                .filter(|&x| tree.in_body[x]),
        );
        k += 1;
    }
    let _ = h;
    samples.iter().all(|s| {
        let (a, b) = (s[j], s[next]);
        let ab = b - a;
        let l2 = ab.length_squared();
        nodes.iter().all(|&v| {
            let t = if l2 > 0.0 {
                ((s[v] - a).dot(ab) / l2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            s[v].distance(a + ab * t) <= tol
        })
    })
}

/// The distal hub of a limb (a hand with fingers, a foot with toes): the
/// last joint of its path before the tip with two or more real branches
/// (not lying on the limb's next bone), as a position in the path.
fn distal_hub(
    h: &Hierarchy,
    tree: &BoneTree,
    path: &[usize],
    length: f32,
    reach: &[f32],
    samples: &[Vec<Vec3>],
) -> Option<usize> {
    let min_branch = HUB_BRANCH * length;
    (1..path.len() - 1).rev().find(|&k| {
        let (j, next) = (path[k], path[k + 1]);
        tree.children[j]
            .iter()
            .filter(|&&c| {
                tree.in_body[c]
                    && reach[c] + tree.len[c] >= min_branch
                    && (c == next || !on_bone(h, tree, c, j, next, ON_BONE * length, samples))
            })
            .count()
            >= 2
    })
}

/// The nodes of a hand or foot: below the wrist (ankle), reaching at most
/// [`HAND_REACH`] times the limb's length from it; and the roots of the
/// branches left out.
fn distal(
    h: &Hierarchy,
    tree: &BoneTree,
    wrist: usize,
    limb: &limbs::Limb,
) -> (Vec<usize>, Vec<Ignored>) {
    let (tip, members) = (limb.tip, &limb.members);
    let from = tree.from(wrist);
    let limit = HAND_REACH * limb.length.max(f32::MIN_POSITIVE);
    let n = h.nodes.len();
    let mut member = vec![false; n];
    for &m in members {
        member[m] = true;
    }
    // Farthest distance from the wrist within each node's subtree.
    let mut far = vec![0.0f32; n];
    for i in (0..n).rev() {
        if member[i] && from.dist[i].is_finite() {
            far[i] = far[i].max(from.dist[i]);
            if let Some(p) = h.nodes[i].parent {
                far[p] = far[p].max(far[i]);
            }
        }
    }
    let mut on_tip_path = vec![false; n];
    for v in from.path(tip) {
        on_tip_path[v] = true;
    }
    let mut below = vec![false; n];
    below[wrist] = true;
    let (mut keep, mut left_out) = (Vec::new(), Vec::new());
    let mut cut = vec![false; n];
    for (i, node) in h.nodes.iter().enumerate() {
        let Some(p) = node.parent else { continue };
        if !(below[p] && member[i]) {
            continue;
        }
        below[i] = true;
        if cut[p] {
            cut[i] = true;
        } else if !on_tip_path[i] && far[i] > limit {
            cut[i] = true;
            left_out.push(Ignored {
                node: i,
                tip: i,
                kind: IgnoredKind::NotHandOrFoot,
                length: far[i] - from.dist[p],
            });
        } else {
            keep.push(i);
        }
    }
    (keep, left_out)
}

/// A choice of five limbs that stands as a humanoid, with what the later
/// stages need of it.
struct Stood {
    legs: [limbs::Limb; 2],
    arms: [limbs::Limb; 2],
    head: limbs::Limb,
    extras: Vec<limbs::Extra>,
    /// Per node: inside one of the five limbs.
    in_limb: Vec<bool>,
    pelvis: usize,
    chest: usize,
    leg_len: f32,
    head_len: f32,
    spine_path: Vec<usize>,
    spine_len: f32,
    up: Axis,
}

/// Stages 5 and 6 for one choice of five: the head's tip, the spine, the
/// up axis; refused when limb-like branches are left on the torso (a
/// creature), the legs do not hang opposite the spine, or it stands on
/// four legs. A branch that leaves the body through the hierarchy's root,
/// below the pelvis (a floor root's IK targets and pole targets), is not
/// on the torso, and in a body that moves neither is a branch rigid with
/// the torso ([`limbs::Extra::rigid`]). A choice other than the best
/// (`second`) must leave no limb-like branch that could pair with a leg:
/// a quadruped's tail and hind leg make a pair of legs that stands, with
/// the other hind leg left over (a loincloth's piece, half the leg, may
/// be left over: the Blender barbarian's).
fn stand(
    tree: &BoneTree,
    body: limbs::Body,
    body_root: usize,
    rest: &[Vec3],
    samples: &[Vec<Vec3>],
    second: bool,
) -> Result<Stood, AnalysisError> {
    let limbs::Body {
        legs,
        arms,
        mut head,
        extras,
    } = body;
    let pelvis = legs[0].attach;
    let chest = head.attach;
    head::raise_tip(tree, &mut head, pelvis, samples);
    let leg_len = 0.5 * (legs[0].length + legs[1].length);
    let arm_len = 0.5 * (arms[0].length + arms[1].length);
    let head_len = head.length;
    // Extra branches on the torso (not inside a limb) as long as a limb.
    let mut in_limb = vec![false; tree.adj.len()];
    for l in [&legs[0], &legs[1], &arms[0], &arms[1], &head] {
        for &m in &l.members {
            in_limb[m] = true;
        }
    }
    // As long as a limb: not a finger, an eye, a jaw or a breast bone.
    let limb_long = |e: &&limbs::Extra| {
        e.length > limbs::LIMB_LIKE_OF_HEAD_ARM * head_len.min(arm_len)
            && e.length > limbs::LIMB_LIKE_OF_LEG * leg_len
    };
    // In a body that moves, a branch rigid with the torso where it leaves
    // it (a loincloth, a cape) is not a limb.
    let moving = legs
        .iter()
        .any(|l| limbs::last_bend(&l.path, samples).is_some());
    let limb_like: Vec<&limbs::Extra> = extras
        .iter()
        .filter(|e| {
            let below_pelvis = e.from != body_root && e.path.contains(&body_root);
            !in_limb[e.from] && !below_pelvis && limb_long(e)
        })
        .filter(|e| !moving || !e.rigid(tree, samples))
        .collect();
    // A branch as long as a limb inside the head: the limb taken for the
    // head is the upper body, with an arm and the real head in it (a
    // loincloth taken for the arms hangs from the legs' hub, and so does
    // that "head").
    if let Some(e) = extras
        .iter()
        .filter(|e| head.members.contains(&e.from))
        .filter(limb_long)
        .max_by(|a, b| a.length.total_cmp(&b.length))
    {
        return Err(AnalysisError::HeadCarriesLimb {
            length: e.length,
            leg: leg_len,
        });
    }
    let creature = |extra: usize| AnalysisError::ExtraLimbs {
        extra,
        length: limb_like.iter().map(|e| e.length).fold(0.0, f32::max),
        leg: leg_len,
    };
    // In a choice other than the best, a branch left over that could pair
    // with a leg (a quadruped's other hind leg) refuses it; a shorter one
    // (a loincloth's piece, half the leg) does not.
    let pairs_with_leg = |e: &&limbs::Extra| e.length >= (1.0 - limbs::MIRROR_TOLERANCE) * leg_len;
    if limb_like.len() >= 2 || (second && limb_like.iter().any(pairs_with_leg)) {
        return Err(creature(limb_like.len()));
    }
    let (spine_path, spine_len) = head::spine(tree, pelvis, &head, leg_len, samples);
    let up = match up::up_axis(rest, samples, pelvis, head.tip, [legs[0].tip, legs[1].tip]) {
        Ok(up) => up,
        // A fifth limb-like branch and legs that do not hang: a quadruped.
        Err(AnalysisError::LegsNotOpposite { .. }) if !limb_like.is_empty() => {
            return Err(creature(limb_like.len()));
        }
        Err(e) => return Err(e),
    };
    if up::stands_on_four(
        rest,
        pelvis,
        head.tip,
        [legs[0].tip, legs[1].tip],
        [arms[0].tip, arms[1].tip],
        leg_len,
    ) {
        return Err(AnalysisError::OnFourLegs);
    }
    Ok(Stood {
        legs,
        arms,
        head,
        extras,
        in_limb,
        pelvis,
        chest,
        leg_len,
        head_len,
        spine_path,
        spine_len,
        up,
    })
}

/// The body's root (the ROOT with the most body nodes) and its leaves; at
/// least five leaves.
fn body_leaves(h: &Hierarchy, tree: &BoneTree) -> Result<(usize, Vec<usize>), AnalysisError> {
    let n = h.nodes.len();
    let children = &tree.children;
    let roots: Vec<usize> = (0..n)
        .filter(|&i| h.nodes[i].parent.is_none() && tree.in_body[i])
        .collect();
    let Some(&first_root) = roots.first() else {
        return Err(AnalysisError::TooFewEndPoints { found: 0 });
    };
    let count = |r: usize| tree.from(r).dist.iter().filter(|d| d.is_finite()).count();
    let body_root = roots
        .iter()
        .copied()
        .max_by_key(|&r| (count(r), std::cmp::Reverse(r)))
        .unwrap_or(first_root);
    let reachable = &tree.from(body_root).dist;
    let leaves: Vec<usize> = (0..n)
        .filter(|&i| {
            reachable[i].is_finite()
                && h.nodes[i].parent.is_some()
                && children[i].iter().all(|&c| !tree.in_body[c])
        })
        .collect();
    if leaves.len() < 5 {
        return Err(AnalysisError::TooFewEndPoints {
            found: leaves.len(),
        });
    }

    Ok((body_root, leaves))
}

/// The best choice of five that stands as a humanoid ([`stand`]); else the
/// best one's reason.
fn stand_best(
    h: &Hierarchy,
    tree: &BoneTree,
    branches: &[(usize, f32)],
    body_root: usize,
    rest: &[Vec3],
    samples: &[Vec<Vec3>],
) -> Result<Stood, AnalysisError> {
    let mut first_err: Option<AnalysisError> = None;
    for (k, choices) in limbs::bodies(h, tree, branches, samples, body_root)?
        .into_iter()
        .enumerate()
    {
        for (j, choice) in choices.iter().enumerate() {
            let body = match choice.body(h, tree, branches) {
                Ok(b) => b,
                // The best choice's reason is the answer (no mirror pair).
                Err(e) if k == 0 && j == 0 => return Err(e),
                // Another choice without a mirror pair is not tried.
                Err(_) => break,
            };
            match stand(tree, body, body_root, rest, samples, k > 0 || j > 0) {
                Ok(s) => return Ok(s),
                Err(e) => {
                    let retry = matches!(
                        e,
                        AnalysisError::ExtraLimbs { .. }
                            | AnalysisError::LegsNotOpposite { .. }
                            | AnalysisError::HeadCarriesLimb { .. }
                    );
                    // Only a head that carries a limb makes the same legs'
                    // next choice (another head or arms) worth a try.
                    let same_legs = matches!(e, AnalysisError::HeadCarriesLimb { .. });
                    first_err.get_or_insert(e);
                    if !retry {
                        return Err(first_err.unwrap_or(AnalysisError::TooFewBranches));
                    }
                    if !same_legs {
                        break;
                    }
                }
            }
        }
    }
    Err(first_err.unwrap_or(AnalysisError::TooFewBranches))
}

/// What was left out, into `ignored`: each cut subtree (moving helpers,
/// requested joints) with its farthest node, along the bones from where it
/// leaves the body, and the long branches on the torso.
fn report_left_out(
    h: &Hierarchy,
    tree: &BoneTree,
    moving: &[(usize, IgnoredKind)],
    requested: &[bool],
    extras: &[limbs::Extra],
    in_limb: &[bool],
    ignored: &mut Vec<Ignored>,
) {
    let n = h.nodes.len();
    let branch = |i: usize| -> (usize, f32) {
        let mut dist = vec![f32::NAN; n];
        dist[i] = tree.len[i];
        let mut far = (i, tree.len[i]);
        for k in i + 1..n {
            if let Some(p) = h.nodes[k].parent
                && !dist[p].is_nan()
            {
                dist[k] = dist[p] + tree.len[k];
                if dist[k] > far.1 {
                    far = (k, dist[k]);
                }
            }
        }
        far
    };
    for &(i, kind) in moving {
        let (tip, length) = branch(i);
        ignored.push(Ignored {
            node: i,
            tip,
            kind,
            length,
        });
    }
    for (i, &req) in requested.iter().enumerate() {
        if req && h.nodes[i].parent.is_none_or(|p| !requested[p]) {
            let (tip, length) = branch(i);
            ignored.push(Ignored {
                node: i,
                tip,
                kind: IgnoredKind::Requested,
                length,
            });
        }
    }
    for e in extras.iter().filter(|e| !in_limb[e.from]) {
        // A long branch on the torso (inside a limb it is a finger, a toe,
        // a face bone, or left out of the hand or foot and reported there):
        // its first node past where it leaves the body.
        let path = &e.path;
        if ignored.iter().any(|g| path.contains(&g.node)) {
            continue;
        }
        // The first node the path reaches going down the hierarchy (a
        // branch of a floor root leaves the body up through the root).
        let node = path
            .windows(2)
            .find(|w| h.nodes[w[1]].parent == Some(w[0]))
            .map_or(e.tip, |w| w[1]);
        ignored.push(Ignored {
            node,
            tip: e.tip,
            kind: IgnoredKind::ExtraBranch,
            length: e.length,
        });
    }
}

/// Stage 7 for the two legs and arms: which of each pair is the left.
fn decide_sides(
    h: &Hierarchy,
    legs: &[limbs::Limb; 2],
    arms: &[limbs::Limb; 2],
    knees: [[usize; 3]; 2],
    samples: &[Vec<Vec3>],
    to_can: Mat3,
) -> sides::SideDecision {
    let names_of = |l: &limbs::Limb| -> Vec<&str> {
        l.members
            .iter()
            .chain(std::iter::once(&l.tip))
            .map(|&m| h.nodes[m].name.as_str())
            .collect()
    };
    let (ln, an) = (
        [names_of(&legs[0]), names_of(&legs[1])],
        [names_of(&arms[0]), names_of(&arms[1])],
    );
    sides::decide(
        &sides::SideInput {
            leg_paths: [&legs[0].path, &legs[1].path],
            arm_paths: [&arms[0].path, &arms[1].path],
            knees,
            leg_names: names::names_side_pair([&ln[0], &ln[1]]),
            arm_names: names::names_side_pair([&an[0], &an[1]]),
        },
        samples,
        to_can,
    )
}

/// Every node's group and each group's chain, from the five limbs (left
/// leg, right leg, left arm, right arm, head) and the spine; a left-out
/// node takes the group of the body node it hangs from.
fn groups_of(
    h: &Hierarchy,
    tree: &BoneTree,
    limbs: [&limbs::Limb; 5],
    spine_path: Vec<usize>,
) -> (Vec<Group>, [Vec<usize>; 6]) {
    let n = h.nodes.len();
    let mut groups = vec![Group::Spine; n];
    let mut chains: [Vec<usize>; 6] = Default::default();
    for (limb, g) in limbs.into_iter().zip([
        Group::LeftLeg,
        Group::RightLeg,
        Group::LeftArm,
        Group::RightArm,
        Group::Head,
    ]) {
        for &m in &limb.members {
            groups[m] = g;
        }
        chains[g.index()] = limb.path.clone();
    }
    chains[Group::Spine.index()] = spine_path;
    for i in 0..n {
        if !tree.in_body[i]
            && let Some(p) = h.nodes[i].parent
        {
            groups[i] = groups[p];
        }
    }
    (groups, chains)
}

/// The landmarks, from the legs and arms (left first) with their hinges
/// and the head; and the branches left out of the hands and feet.
fn landmarks_of(
    h: &Hierarchy,
    tree: &BoneTree,
    legs: [(&limbs::Limb, [usize; 3]); 2],
    arms: [(&limbs::Limb, [usize; 3]); 2],
    head: &limbs::Limb,
    reach: &[f32],
) -> (Landmarks, Vec<Ignored>) {
    let mut ignored: Vec<Ignored> = Vec::new();
    let (mut feet, mut hands): ([Vec<usize>; 2], [Vec<usize>; 2]) = Default::default();
    for k in 0..2 {
        let (f, fo) = distal(h, tree, legs[k].1[2], legs[k].0);
        let (hd, ho) = distal(h, tree, arms[k].1[2], arms[k].0);
        feet[k] = f;
        hands[k] = hd;
        ignored.extend(fo);
        ignored.extend(ho);
    }
    let skull = head::skull(h, tree, head, reach);
    let neck_base = head::neck_base(h, tree, head, skull);
    let landmarks = Landmarks {
        hips: [legs[0].1[0], legs[1].1[0]],
        knees: [legs[0].1[1], legs[1].1[1]],
        ankles: [legs[0].1[2], legs[1].1[2]],
        feet,
        shoulders: [arms[0].1[0], arms[1].1[0]],
        elbows: [arms[0].1[1], arms[1].1[1]],
        wrists: [arms[0].1[2], arms[1].1[2]],
        hands,
        neck_base,
        skull,
        head_top: head.tip,
    };
    (landmarks, ignored)
}

/// The analysis on given positions: `rest` is the OFFSET-only pose,
/// `samples` are sampled frames (at least one).
pub fn analyse_samples(
    h: &Hierarchy,
    rest: &[Vec3],
    samples: &[Vec<Vec3>],
    opts: &AnalysisOptions,
) -> Result<Analysis, AnalysisError> {
    if samples.is_empty() {
        return Err(AnalysisError::NoFrames);
    }
    if rest
        .iter()
        .chain(samples.iter().flatten())
        .any(|p| !p.is_finite() || p.abs().max_element() > MAX_COORDINATE)
    {
        return Err(AnalysisError::AbsurdCoordinates);
    }
    // Children sharing a head branch from it.
    let rejoined = tree::rejoin_shared_heads(h, samples);
    let h = rejoined.as_ref().unwrap_or(h);

    // 1. The bone tree, without requested and moving branches.
    let requested: Vec<bool> = h
        .nodes
        .iter()
        .map(|node| {
            !opts.ignore_joints.is_empty() && crate::glob::any(&opts.ignore_joints, &node.name)
        })
        .collect();
    let (tree, moving) = BoneTree::new(h, samples, &requested);
    let (body_root, leaves) = body_leaves(h, &tree)?;

    // 2-3. Long branches and the five limbs.
    let branches = limbs::long_branches(&tree, &leaves, body_root);
    if branches.len() < 2 || branches[0].1 <= 0.0 {
        return Err(AnalysisError::ZeroLength);
    }
    let stood = stand_best(h, &tree, &branches, body_root, rest, samples);
    let Stood {
        legs,
        arms,
        head,
        extras,
        in_limb,
        pelvis,
        chest,
        leg_len,
        head_len,
        spine_path,
        spine_len,
        up,
    } = stood?;
    let to_can = canonical_rotation(up);

    // 4. Hinges.
    let reach = tree.reach(h);
    let hinge_of = |l: &limbs::Limb, straight: [f32; 3]| -> [usize; 3] {
        let hub = distal_hub(h, &tree, &l.path, l.length, &reach, samples);
        let tip_is_end_site = h.nodes[l.tip].end_site;
        hinge::hinge_joints(&l.path, rest, samples, hub, straight, tip_is_end_site)
            .map(|k| l.path[k])
    };
    let leg_hinges = legs.each_ref().map(|l| hinge_of(l, hinge::LEG_FRACTIONS));
    let arm_hinges = arms.each_ref().map(|l| hinge_of(l, hinge::ARM_FRACTIONS));

    // 7. Sides.
    let side = decide_sides(h, &legs, &arms, leg_hinges, samples, to_can);
    let (l, r) = if side.leg0_left { (0, 1) } else { (1, 0) };
    let (la, ra) = if side.arm0_left { (0, 1) } else { (1, 0) };

    // Groups, chains, landmarks.
    let (groups, chains) = groups_of(
        h,
        &tree,
        [&legs[l], &legs[r], &arms[la], &arms[ra], &head],
        spine_path,
    );
    let (landmarks, mut ignored) = landmarks_of(
        h,
        &tree,
        [(&legs[l], leg_hinges[l]), (&legs[r], leg_hinges[r])],
        [(&arms[la], arm_hinges[la]), (&arms[ra], arm_hinges[ra])],
        &head,
        &reach,
    );
    report_left_out(
        h,
        &tree,
        &moving,
        &requested,
        &extras,
        &in_limb,
        &mut ignored,
    );
    ignored.sort_by_key(|g| g.node);
    ignored.dedup_by_key(|g| g.node);

    let size = leg_len + spine_len + head_len;
    let facing = to_can.transpose() * side.facing;
    Ok(Analysis {
        groups,
        chains,
        landmarks,
        pelvis,
        chest,
        up,
        to_canonical: to_can,
        facing,
        size,
        sides: Sides {
            cue: side.cue,
            confidence: side.confidence,
            names_agree: side.names_agree,
        },
        ignored,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn canonical_rotation_takes_up_to_y_and_keeps_handedness() {
        for index in 0..3 {
            for positive in [true, false] {
                let up = Axis { index, positive };
                let r = canonical_rotation(up);
                assert!((r * up.vec()).abs_diff_eq(Vec3::Y, 1e-6), "{up}");
                assert!((r.determinant() - 1.0).abs() < 1e-6);
            }
        }
    }
}
