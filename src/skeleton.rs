//! Topological analysis: which joints are the legs, arms, spine and head of
//! any humanoid skeleton, found without using joint names.
//!
//! # The method (see ARCHITECTURE.md for the reasons)
//!
//! 1. **Bone lengths** are measured in the motion (the median over up to 64
//!    evenly spaced frames of each node's distance to its parent), so they
//!    hold for joints with position channels and are independent of how the
//!    rest pose is oriented.
//! 2. **Limbs by a long-path decomposition** of the joint tree, with bone
//!    lengths as the metric: the two leaves farthest apart (the diameter,
//!    e.g. a foot and a hand), then, four times, the leaf farthest from
//!    everything chosen so far. A humanoid has exactly five long branches
//!    (two legs, two arms, the head); fingers, toes, twist joints, eyes and
//!    jaws are short branches off them and come later. Each limb is the part
//!    of the tree cut off at the point where its path meets the others (its
//!    *attachment*), so hand and face hubs stay inside their limb and a root
//!    on the floor above the hips stays in the spine.
//! 3. **Which branch is which, from the tree alone**: the four limbs form two
//!    mirror pairs (similar length and joint count, same attachment); the
//!    fifth is the head. The pair farther from the head along the tree are
//!    the legs.
//! 4. **Up axis** (one of +-X, +-Y, +-Z): the axis of head-minus-feet, taken
//!    from the OFFSET rest pose when that pose is anatomical (spine and legs
//!    opposite), and from the mean over sampled frames otherwise or when the
//!    frames clearly disagree (Bandai and Rokoko rest poses point every bone
//!    along +X; the motion stands the body up).
//! 5. **Left and right** from the facing direction: in every sampled frame
//!    the feet point forward (the toe tip is ahead of the shin), which gives
//!    `forward`; `left = up x forward` in the right-handed BVH frame, and the
//!    limb of a pair whose side point lies further along `left` is the left
//!    one. The knees (which bend forward) add to the foot cue. Names are used
//!    only when these cues are too weak to decide.
//! 6. **Humanoid checks**: at least five long branches, a sixth clearly
//!    shorter than the head, mirror pairs of similar length, and legs that
//!    hang opposite the spine (a quadruped's legs are at right angles to its
//!    spine). A skeleton that fails is refused with the reason.

use crate::format::bvh::{Bvh, Hierarchy};
use crate::kinematics::Kinematics;
use glam::{Mat3, Vec3};
use std::fmt;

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
#[error("cannot analyse as a humanoid: {reason}")]
pub struct AnalysisError {
    pub reason: String,
}

fn refuse<T>(reason: impl Into<String>) -> Result<T, AnalysisError> {
    Err(AnalysisError {
        reason: reason.into(),
    })
}

/// Votes of one cue over the sampled frames.
#[derive(Default)]
struct Vote {
    sum: f32,
    abs: f32,
}

impl Vote {
    fn add(&mut self, v: f32, weight: f32) {
        let v = v.clamp(-weight, weight);
        self.sum += v;
        self.abs += weight;
    }

    fn confidence(&self) -> f32 {
        if self.abs > 0.0 {
            self.sum.abs() / self.abs
        } else {
            0.0
        }
    }

    fn agrees(&self, min: f32) -> bool {
        self.abs > 0.0 && self.confidence() > min
    }
}

/// How left and right were decided.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SideCue {
    /// The knees' hinge axis (flexed knees point forward).
    Knees,
    /// The feet point forward (straight legs, e.g. a T-pose).
    Feet,
    /// The facing cue was too weak; joint names decided.
    Names,
    /// Neither cue decided; the labels may be swapped.
    Guess,
}

/// The result of the analysis.
#[derive(Clone, Debug)]
pub struct Analysis {
    /// Group of every node (End Sites included), indexed like
    /// `Hierarchy::nodes`.
    pub groups: Vec<Group>,
    /// Per group (indexed by `Group::index`): the chain of node indices from
    /// the attachment (included) to the tip. For the spine: pelvis to the
    /// head's attachment.
    pub chains: [Vec<usize>; 6],
    /// Per group, landmark nodes on its chain, attachment first, tip last:
    /// legs `[pelvis, hip, knee, ankle, toe tip]`, arms `[chest, shoulder,
    /// elbow, wrist, finger tip]`, spine `[pelvis, chest]`, head
    /// `[neck base, head tip]`. The descriptor samples each span between
    /// landmarks separately, which makes it blind to limb proportions.
    pub landmarks: [Vec<usize>; 6],
    /// The body centre: where the legs attach.
    pub pelvis: usize,
    /// Up axis of the file.
    pub up: Axis,
    /// Rotation from file axes to the canonical frame (+Y up).
    pub to_canonical: Mat3,
    /// Facing direction in frame 0 (file axes, unit, horizontal).
    pub facing: Vec3,
    /// Size measure: mean leg length + spine length + head length, along the
    /// chains, in file units.
    pub size: f32,
    pub side_cue: SideCue,
    /// |sum of per-frame side votes| / sum of their magnitudes, for the legs
    /// (best of knees and feet) and the arms: 1 = every frame agrees.
    pub side_confidence: [f32; 2],
}

/// Frames used for the analysis: up to this many, evenly spaced.
pub const SAMPLE_FRAMES: usize = 64;

/// Analyses a parsed file.
pub fn analyse(bvh: &Bvh) -> Result<Analysis, AnalysisError> {
    analyse_with(bvh, &Kinematics::for_motion(&bvh.hierarchy, &bvh.motion))
}

/// As [`analyse`], with the file's forward kinematics already built.
pub fn analyse_with(bvh: &Bvh, kin: &Kinematics) -> Result<Analysis, AnalysisError> {
    let m = &bvh.motion;
    let mut samples: Vec<Vec<Vec3>> = Vec::new();
    if m.frame_count == 0 {
        samples.push(kin.rest_positions());
    } else {
        let n = m.frame_count.min(SAMPLE_FRAMES);
        for s in 0..n {
            let f = if n == 1 {
                0
            } else {
                s * (m.frame_count - 1) / (n - 1)
            };
            let mut p = Vec::new();
            kin.positions(m.frame(f), &mut p);
            samples.push(p);
        }
    }
    analyse_samples(&bvh.hierarchy, &kin.rest_positions(), &samples)
}

fn median(mut v: Vec<f32>) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    v[mid]
}

/// Undirected weighted tree over the nodes.
struct Tree {
    adj: Vec<Vec<(usize, f32)>>,
}

impl Tree {
    /// Distances from a set of sources to every node (a tree: one path each),
    /// and the predecessor on that path.
    fn distances(&self, sources: &[usize]) -> (Vec<f32>, Vec<usize>) {
        let n = self.adj.len();
        let mut dist = vec![f32::INFINITY; n];
        let mut pred = vec![usize::MAX; n];
        let mut stack: Vec<usize> = Vec::new();
        for &s in sources {
            dist[s] = 0.0;
            pred[s] = s;
            stack.push(s);
        }
        // Visited is `pred`, not a finite distance: a sum of huge lengths
        // can overflow to infinity.
        while let Some(u) = stack.pop() {
            for &(v, w) in &self.adj[u] {
                if pred[v] == usize::MAX {
                    dist[v] = dist[u] + w;
                    pred[v] = u;
                    stack.push(v);
                }
            }
        }
        (dist, pred)
    }
}

/// Name hint for a side: `Some(true)` for left.
pub fn name_side(name: &str) -> Option<bool> {
    let lower = name.to_ascii_lowercase();
    // Strip a namespace such as "mixamorig:".
    let base_l = lower.rsplit(':').next().unwrap_or(&lower);
    let base = name.rsplit(':').next().unwrap_or(name);
    let has = |w: &str| base_l.contains(w);
    if has("left") {
        return Some(true);
    }
    if has("right") {
        return Some(false);
    }
    for (suffix, left) in [
        ("_l", true),
        (".l", true),
        ("-l", true),
        ("_r", false),
        (".r", false),
        ("-r", false),
    ] {
        if base_l.ends_with(suffix) || base_l.contains(&format!("{suffix}_")) {
            return Some(left);
        }
    }
    if base_l.starts_with("l_") || base_l.starts_with("l.") {
        return Some(true);
    }
    if base_l.starts_with("r_") || base_l.starts_with("r.") {
        return Some(false);
    }
    // CMU / Daz style: "LHipJoint", "lhumerus", "rShldr", "lFoot".
    let mut chars = base.chars();
    match (chars.next(), chars.next()) {
        (Some('L'), Some(c)) if c.is_ascii_uppercase() => Some(true),
        (Some('R'), Some(c)) if c.is_ascii_uppercase() => Some(false),
        (Some('l'), Some(c)) if c.is_ascii_uppercase() => Some(true),
        (Some('r'), Some(c)) if c.is_ascii_uppercase() => Some(false),
        (Some('l'), Some(_)) | (Some('r'), Some(_)) => {
            const PARTS: [&str; 18] = [
                "hip", "femur", "tibia", "foot", "toe", "clavicle", "humerus", "radius", "wrist",
                "hand", "finger", "thumb", "shoulder", "elbow", "knee", "collar", "shldr", "thigh",
            ];
            if PARTS.iter().any(|p| base_l[1..].starts_with(p)) {
                Some(base_l.starts_with('l'))
            } else {
                None
            }
        }
        _ => None,
    }
}

struct Limb {
    tip: usize,
    attach: usize,
    /// Path from attach (included) to tip.
    path: Vec<usize>,
    length: f32,
    members: Vec<usize>,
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

/// The three joints of a limb's hinge: hip, knee and ankle, or shoulder,
/// elbow and wrist, as positions in `path` (attachment first, tip last).
///
/// Bones that stay collinear (within 3 degrees) in every sampled frame are
/// merged into one *segment*, so inserted mid-bone joints and twist joints
/// do not split a bone. When the limb has a distal hub (a hand with fingers,
/// a foot with toes: `distal_hub`, a position in `path`), that hub is the
/// wrist or ankle and the two segments before it are the upper and lower
/// limb. Otherwise the upper and lower limb are the consecutive pair of
/// segments, each at least 18% of the chain and within a factor 2 of each
/// other, whose middle joint is nearest the middle of the chain (knees and
/// elbows sit at 45-65% of the arc in every rig seen; a clavicle can be as
/// long as a forearm, and a hand End Site as long as 60% of it). When the limb is straight in every frame (a
/// one-frame T-pose), upper and lower limb form one segment of over 60% of
/// the chain; it is then split at its arc midpoint.
fn hinge_joints(path: &[usize], samples: &[Vec<Vec3>], distal_hub: Option<usize>) -> [usize; 3] {
    let seg_len = |a: usize, b: usize| {
        median(
            samples
                .iter()
                .map(|s| s[path[a]].distance(s[path[b]]))
                .collect(),
        )
    };
    let last = path.len() - 1;
    let fallback = [0, last / 2, last];
    // Path positions with a bone of non-zero length before them.
    let mut nodes = vec![0usize];
    for k in 1..path.len() {
        let prev = *nodes.last().expect("non-empty");
        if samples
            .iter()
            .any(|s| s[path[k]].distance(s[path[prev]]) > 1e-6)
        {
            nodes.push(k);
        }
    }
    if nodes.len() < 3 {
        return fallback;
    }
    // Articulations: where the chain bends in some frame (and the hub).
    let mut joints = vec![nodes[0]];
    for w in nodes.windows(3) {
        let bends = samples.iter().any(|s| {
            let a = (s[path[w[1]]] - s[path[w[0]]]).normalize_or_zero();
            let b = (s[path[w[2]]] - s[path[w[1]]]).normalize_or_zero();
            a.dot(b) < 3.0f32.to_radians().cos()
        });
        if bends || Some(w[1]) == distal_hub {
            joints.push(w[1]);
        }
    }
    joints.push(*nodes.last().expect("non-empty"));
    let total: f32 = joints.windows(2).map(|w| seg_len(w[0], w[1])).sum();
    let split = |a: usize, b: usize| -> [usize; 3] {
        // The node nearest the arc midpoint between path positions a and b.
        let half = 0.5 * seg_len(a, b);
        let mut best = (f32::INFINITY, a);
        let mut acc = 0.0;
        for w in nodes.windows(2).filter(|w| w[0] >= a && w[1] <= b) {
            acc += seg_len(w[0], w[1]);
            let d = (acc - half).abs();
            if w[1] < b && d < best.0 {
                best = (d, w[1]);
            }
        }
        if best.1 == a {
            [a, (a + b) / 2, b]
        } else {
            [a, best.1, b]
        }
    };
    if let Some(hub) = distal_hub
        && let Some(h) = joints.iter().position(|&j| j == hub)
    {
        if h >= 2 {
            let (l1, l2) = (
                seg_len(joints[h - 2], joints[h - 1]),
                seg_len(joints[h - 1], hub),
            );
            if l1.max(l2) < 2.0 * l1.min(l2) {
                return [joints[h - 2], joints[h - 1], hub];
            }
        }
        let to_hub: f32 = joints[..=h].windows(2).map(|w| seg_len(w[0], w[1])).sum();
        if h >= 1 && seg_len(joints[h - 1], hub) > 0.6 * to_hub {
            return split(joints[h - 1], hub);
        }
    }
    let mut best: Option<(usize, f32)> = None;
    let mut arc = 0.0;
    for k in 2..joints.len() {
        let (l1, l2) = (
            seg_len(joints[k - 2], joints[k - 1]),
            seg_len(joints[k - 1], joints[k]),
        );
        arc += l1;
        let off_centre = (arc / total - 0.5).abs();
        if l1 >= 0.18 * total
            && l2 >= 0.18 * total
            && l1.max(l2) < 2.0 * l1.min(l2)
            && best.is_none_or(|(_, o)| off_centre < o)
        {
            best = Some((k, off_centre));
        }
    }
    if let Some((k, _)) = best {
        return [joints[k - 2], joints[k - 1], joints[k]];
    }
    // Merged upper and lower limb: the longest segment.
    let k = (1..joints.len())
        .max_by(|&x, &y| {
            seg_len(joints[x - 1], joints[x]).total_cmp(&seg_len(joints[y - 1], joints[y]))
        })
        .expect("two joints");
    if seg_len(joints[k - 1], joints[k]) > 0.6 * total {
        return split(joints[k - 1], joints[k]);
    }
    fallback
}

fn horizontal(v: Vec3) -> Vec3 {
    Vec3::new(v.x, 0.0, v.z)
}

/// Joint coordinates beyond this refuse the analysis (their squares and
/// sums would overflow `f32`).
const MAX_COORDINATE: f32 = 1e15;

/// The analysis on given positions: `rest` is the OFFSET-only pose, `samples`
/// are sampled frames (at least one).
pub fn analyse_samples(
    h: &Hierarchy,
    rest: &[Vec3],
    samples: &[Vec<Vec3>],
) -> Result<Analysis, AnalysisError> {
    let n = h.nodes.len();
    if samples.is_empty() {
        return refuse("no frames to analyse");
    }
    if rest
        .iter()
        .chain(samples.iter().flatten())
        .any(|p| !p.is_finite() || p.abs().max_element() > MAX_COORDINATE)
    {
        return refuse(
            "joint positions beyond 1e15 (absurd OFFSET or position values): not a skeleton",
        );
    }
    // Bone lengths, measured in the motion.
    let mut len = vec![0.0f32; n];
    for (i, node) in h.nodes.iter().enumerate() {
        if let Some(p) = node.parent {
            len[i] = median(samples.iter().map(|s| s[i].distance(s[p])).collect());
        }
    }
    let mut adj: Vec<Vec<(usize, f32)>> = vec![Vec::new(); n];
    for (i, node) in h.nodes.iter().enumerate() {
        if let Some(p) = node.parent {
            adj[i].push((p, len[i]));
            adj[p].push((i, len[i]));
        }
    }
    let tree = Tree { adj };
    let children = h.children();

    // The body tree: the ROOT with the most nodes.
    let roots: Vec<usize> = (0..n).filter(|&i| h.nodes[i].parent.is_none()).collect();
    let (root_dist, _) = tree.distances(&roots[..1]);
    let mut body_root = roots[0];
    let mut best = root_dist.iter().filter(|d| d.is_finite()).count();
    for &r in &roots[1..] {
        let (d, _) = tree.distances(&[r]);
        let c = d.iter().filter(|d| d.is_finite()).count();
        if c > best {
            best = c;
            body_root = r;
        }
    }
    let (from_root, _) = tree.distances(&[body_root]);
    let in_body: Vec<bool> = from_root.iter().map(|d| d.is_finite()).collect();
    let leaves: Vec<usize> = (0..n)
        .filter(|&i| in_body[i] && children[i].is_empty() && h.nodes[i].parent.is_some())
        .collect();
    if leaves.len() < 5 {
        return refuse(format!(
            "the skeleton has {} end point(s); a humanoid needs at least 5 (two legs, two arms, a head)",
            leaves.len()
        ));
    }

    // Long-path decomposition.
    let farthest = |dist: &[f32]| -> usize {
        *leaves
            .iter()
            .max_by(|&&a, &&b| dist[a].total_cmp(&dist[b]).then(b.cmp(&a)))
            .expect("leaves")
    };
    let a = farthest(&from_root);
    let (from_a, pred_a) = tree.distances(&[a]);
    let b = farthest(&from_a);
    let diameter = from_a[b];
    if diameter <= 0.0 {
        return refuse("every bone has zero length");
    }
    let mut in_set = vec![false; n];
    let mut set: Vec<usize> = Vec::new();
    {
        let mut v = b;
        loop {
            in_set[v] = true;
            set.push(v);
            if v == a {
                break;
            }
            v = pred_a[v];
        }
    }
    let mut picks = vec![a, b];
    let mut branch_len = vec![diameter, diameter];
    while picks.len() < 6 {
        let (dist, pred) = tree.distances(&set);
        let cand = leaves
            .iter()
            .copied()
            .filter(|&l| !in_set[l])
            .max_by(|&x, &y| dist[x].total_cmp(&dist[y]).then(y.cmp(&x)));
        let Some(l) = cand else { break };
        branch_len.push(dist[l]);
        picks.push(l);
        let mut v = l;
        while !in_set[v] {
            in_set[v] = true;
            set.push(v);
            v = pred[v];
        }
    }
    if picks.len() < 5 || branch_len[4] <= 0.0 {
        return refuse(
            "fewer than 5 limb-like branches (two legs, two arms and a head are needed)",
        );
    }

    // The Steiner tree of the five limb tips.
    let tips = &picks[..5];
    let mut steiner = vec![false; n];
    {
        let (_, pred0) = tree.distances(&[tips[0]]);
        for &t in &tips[1..] {
            let mut v = t;
            while v != tips[0] {
                steiner[v] = true;
                v = pred0[v];
            }
            steiner[tips[0]] = true;
        }
    }
    let sdeg = |v: usize| tree.adj[v].iter().filter(|(u, _)| steiner[*u]).count();
    let mut limbs: Vec<Limb> = Vec::new();
    for &t in tips {
        // Walk from the tip until a branch point of the Steiner tree.
        let mut path = vec![t];
        let mut prev = usize::MAX;
        let mut v = t;
        loop {
            let next = tree.adj[v]
                .iter()
                .map(|&(u, _)| u)
                .find(|&u| steiner[u] && u != prev);
            let Some(u) = next else {
                return refuse("the limbs do not meet (disconnected hierarchy)");
            };
            prev = v;
            v = u;
            path.push(v);
            if sdeg(v) >= 3 || tips.contains(&v) {
                break;
            }
        }
        let attach = v;
        path.reverse();
        let length: f32 = path
            .windows(2)
            .map(|w| {
                let (x, y) = (w[0], w[1]);
                if h.nodes[y].parent == Some(x) {
                    len[y]
                } else {
                    len[x]
                }
            })
            .sum();
        // Members: the component holding the tip once `attach` is removed.
        let first = path[1];
        let mut members = vec![first];
        let mut stack = vec![first];
        let mut seen = vec![false; n];
        seen[attach] = true;
        seen[first] = true;
        while let Some(u) = stack.pop() {
            for &(w, _) in &tree.adj[u] {
                if !seen[w] {
                    seen[w] = true;
                    members.push(w);
                    stack.push(w);
                }
            }
        }
        limbs.push(Limb {
            tip: t,
            attach,
            path,
            length,
            members,
        });
    }

    // Head and the two pairs: the labelling with the most mirror-like pairs.
    let pair_cost = |i: usize, j: usize| -> f32 {
        let (x, y) = (&limbs[i], &limbs[j]);
        let dl = (x.length - y.length).abs() / x.length.max(y.length).max(1e-9);
        let (nx, ny) = (x.path.len() as f32, y.path.len() as f32);
        let dn = (nx - ny).abs() / nx.max(ny);
        let da = if x.attach == y.attach { 0.0 } else { 0.3 };
        dl + 0.2 * dn + da
    };
    let mut best_cfg = (f32::INFINITY, 0usize, [0usize; 4]);
    for head in 0..5 {
        let rest_idx: Vec<usize> = (0..5).filter(|&k| k != head).collect();
        for (p, q) in [((0, 1), (2, 3)), ((0, 2), (1, 3)), ((0, 3), (1, 2))] {
            let (a1, a2, b1, b2) = (rest_idx[p.0], rest_idx[p.1], rest_idx[q.0], rest_idx[q.1]);
            let c = pair_cost(a1, a2) + pair_cost(b1, b2);
            if c < best_cfg.0 {
                best_cfg = (c, head, [a1, a2, b1, b2]);
            }
        }
    }
    let (_, head_i, [p1, p2, q1, q2]) = best_cfg;
    for (x, y) in [(p1, p2), (q1, q2)] {
        let (lx, ly) = (limbs[x].length, limbs[y].length);
        if (lx - ly).abs() > 0.35 * lx.max(ly) {
            return refuse(format!(
                "no mirror pair of limbs: the best pair has lengths {lx:.3} and {ly:.3}"
            ));
        }
    }
    // Legs: the pair farther from the head tip along the tree.
    let (from_head, _) = tree.distances(&[limbs[head_i].tip]);
    let dp = from_head[limbs[p1].tip] + from_head[limbs[p2].tip];
    let dq = from_head[limbs[q1].tip] + from_head[limbs[q2].tip];
    let legs_first = if (dp - dq).abs() > 0.05 * dp.max(dq) {
        dp > dq
    } else {
        // A star skeleton: fall back to distances in the frames.
        let mean_d = |x: usize| -> f32 {
            samples
                .iter()
                .map(|s| s[limbs[x].tip].distance(s[limbs[head_i].tip]))
                .sum::<f32>()
        };
        mean_d(p1) + mean_d(p2) > mean_d(q1) + mean_d(q2)
    };
    let (legs, arms) = if legs_first {
        ([p1, p2], [q1, q2])
    } else {
        ([q1, q2], [p1, p2])
    };
    let leg_len = 0.5 * (limbs[legs[0]].length + limbs[legs[1]].length);
    let arm_len = 0.5 * (limbs[arms[0]].length + limbs[arms[1]].length);
    let head_len = limbs[head_i].length;
    if branch_len.len() > 5 {
        let sixth = branch_len[5];
        if sixth > 0.6 * head_len.min(arm_len) && sixth > 0.25 * leg_len {
            return refuse(format!(
                "more than five limb-like branches (a sixth of length {:.3} beside legs of {:.3} and a head of {:.3}): not a humanoid (a quadruped, a creature, or a prop as long as a limb?)",
                sixth, leg_len, head_len
            ));
        }
    }

    let pelvis = limbs[legs[0]].attach;
    let chest = limbs[head_i].attach;
    // The head's tip: not the farthest leaf (an eye, a jaw or a face bone may
    // be farther than the top of the head) but the leaf of the head group
    // highest along the torso axis (pelvis to neck base), on average.
    {
        let head = &mut limbs[head_i];
        let tip = head
            .members
            .iter()
            .copied()
            .filter(|&m| children[m].is_empty())
            .max_by(|&x, &y| {
                let height = |v: usize| -> f32 {
                    samples
                        .iter()
                        .map(|s| (s[v] - s[chest]).dot((s[chest] - s[pelvis]).normalize_or_zero()))
                        .sum()
                };
                height(x).total_cmp(&height(y)).then(y.cmp(&x))
            });
        if let Some(tip) = tip
            && tip != head.tip
        {
            let (_, pred) = tree.distances(&[chest]);
            let mut path = vec![tip];
            let mut v = tip;
            while v != chest {
                v = pred[v];
                path.push(v);
            }
            path.reverse();
            head.length = path
                .windows(2)
                .map(|w| median(samples.iter().map(|s| s[w[0]].distance(s[w[1]])).collect()))
                .sum();
            head.tip = tip;
            head.path = path;
        }
    }
    // Spine chain: pelvis to the head's attachment.
    let (_, pred_p) = tree.distances(&[pelvis]);
    let mut spine_path = vec![chest];
    {
        let mut v = chest;
        while v != pelvis {
            v = pred_p[v];
            spine_path.push(v);
        }
        spine_path.reverse();
    }
    let spine_len: f32 = spine_path
        .windows(2)
        .map(|w| samples[0][w[0]].distance(samples[0][w[1]]))
        .sum();
    if spine_path.len() < 2 || spine_len < 0.02 * leg_len {
        // Star-like: borrow the head's first bone for the spine direction.
        spine_path = vec![pelvis, limbs[head_i].path[1]];
    }
    let spine_len: f32 = median(
        samples
            .iter()
            .map(|s| {
                spine_path
                    .windows(2)
                    .map(|w| s[w[0]].distance(s[w[1]]))
                    .sum()
            })
            .collect(),
    );

    // Up axis.
    let head_tip = limbs[head_i].tip;
    let leg_tips = [limbs[legs[0]].tip, limbs[legs[1]].tip];
    let up_vec = |p: &[Vec3]| -> Vec3 { p[head_tip] - 0.5 * (p[leg_tips[0]] + p[leg_tips[1]]) };
    let anatomical = |p: &[Vec3]| -> f32 {
        // cos of the angle between pelvis->head and pelvis->feet.
        let s = (p[head_tip] - p[pelvis]).normalize_or_zero();
        let l = (0.5 * (p[leg_tips[0]] + p[leg_tips[1]]) - p[pelvis]).normalize_or_zero();
        s.dot(l)
    };
    let mut mean_up = Vec3::ZERO;
    let mut mean_cos = 0.0;
    for s in samples {
        mean_up += up_vec(s).normalize_or_zero();
        mean_cos += anatomical(s);
    }
    mean_up /= samples.len() as f32;
    mean_cos /= samples.len() as f32;
    if mean_cos > -0.35 {
        return refuse(format!(
            "the limbs taken for legs do not hang opposite the spine (mean angle {:.0} degrees between pelvis->head and pelvis->feet; a humanoid has about 180, a quadruped about 90): a lone hand or head, or a quadruped?",
            mean_cos.clamp(-1.0, 1.0).acos().to_degrees()
        ));
    }
    let frames_up = Axis::nearest(mean_up);
    let strength = mean_up[frames_up.index].abs();
    let rest_ok = anatomical(rest) < -0.85 && up_vec(rest).length() > 0.0;
    let up = if rest_ok {
        let rest_up = Axis::nearest(up_vec(rest));
        if rest_up != frames_up && strength > 0.6 {
            frames_up
        } else {
            rest_up
        }
    } else {
        frames_up
    };
    let to_can = canonical_rotation(up);

    // Left and right.
    // Left and right. Three cues, in order of trust:
    //
    // * knees: a knee bends one way only, so for either leg
    //   (knee - hip) x (ankle - knee) points to the body's left whenever the
    //   knee is flexed, whatever the pose or heading (sprinting, lying,
    //   upside down);
    // * feet, for straight legs (T-pose frames): the toe tip is ahead of the
    //   shin, giving `forward`, and `left = up x forward`;
    // * names, only when neither cue decides.
    //
    // The legs' side points are the hip joints: the end of the first bone of
    // each leg chain with a length (hip bones are lateral in every rig). The
    // arms are sided against that hip line: the shoulder line stays within
    // 90 degrees of the hip line in human poses.
    let hip_point = |c: &[Vec3], path: &[usize]| -> Vec3 {
        let first = path
            .windows(2)
            .find(|w| c[w[0]].distance(c[w[1]]) > 1e-6)
            .map(|w| w[1])
            .unwrap_or(path[0]);
        c[first]
    };
    let arm_point = |c: &[Vec3], path: &[usize]| -> Vec3 {
        (point_at(c, path, 0.25) + point_at(c, path, 0.35) + point_at(c, path, 0.5)) / 3.0
    };
    // Reach of each node's subtree (longest way down to a leaf), to tell a
    // hand or foot hub (several real branches) from a joint carrying a
    // zero-length twist or helper bone.
    let mut reach = vec![0.0f32; n];
    for i in (0..n).rev() {
        if let Some(p) = h.nodes[i].parent {
            reach[p] = reach[p].max(reach[i] + len[i]);
        }
    }
    let hinge_of = |limb: usize| -> [usize; 3] {
        let path = &limbs[limb].path;
        let min_branch = 0.03 * limbs[limb].length;
        let hub = (1..path.len() - 1).rev().find(|&k| {
            children[path[k]]
                .iter()
                .filter(|&&c| reach[c] + len[c] >= min_branch)
                .count()
                >= 2
        });
        hinge_joints(path, samples, hub).map(|k| path[k])
    };
    let knees = [hinge_of(legs[0]), hinge_of(legs[1])];
    let mut knee = Vote::default();
    let mut foot = Vote::default();
    let mut arm = Vote::default();
    let mut flexion = 0.0f32;
    let mut facing0 = Vec3::ZERO;
    for (si, s) in samples.iter().enumerate() {
        let c: Vec<Vec3> = s.iter().map(|&p| to_can * p).collect();
        let ll = hip_point(&c, &limbs[legs[0]].path) - hip_point(&c, &limbs[legs[1]].path);
        let mut hinge = Vec3::ZERO;
        let mut fwd = Vec3::ZERO;
        for (k, &lg) in legs.iter().enumerate() {
            let path = &limbs[lg].path;
            let [hip, kn, ankle] = knees[k];
            let (t, sh) = (c[kn] - c[hip], c[ankle] - c[kn]);
            let denom = t.length() * sh.length();
            if denom > 0.0 {
                let hcr = t.cross(sh) / denom;
                hinge += hcr;
                flexion += 0.5 * hcr.length();
            }
            let tip = c[*path.last().expect("path")];
            let shin = point_at(&c, path, 0.7);
            fwd += horizontal(tip - shin).normalize_or_zero();
        }
        let lln = ll.normalize_or_zero();
        knee.add(hinge.dot(lln), hinge.length());
        let left_dir = Vec3::Y.cross(fwd);
        foot.add(left_dir.dot(horizontal(lln)), left_dir.length());
        let la =
            horizontal(arm_point(&c, &limbs[arms[0]].path) - arm_point(&c, &limbs[arms[1]].path));
        // Positive when arms[0] is on the side of legs[0].
        arm.add(horizontal(lln).normalize_or_zero().dot(la), la.length());
        if si == 0 {
            // Facing from the decided cue is computed below; keep both.
            facing0 = if hinge.length() > 0.1 {
                hinge.cross(Vec3::Y) * ll.dot(hinge).signum()
            } else {
                fwd
            };
        }
    }
    flexion /= samples.len() as f32;
    let name_vote = |limb: &Limb| -> i32 {
        limb.members
            .iter()
            .chain(std::iter::once(&limb.tip))
            .filter_map(|&m| name_side(&h.nodes[m].name))
            .map(|l| if l { 1 } else { -1 })
            .sum()
    };
    let names_say = |pair: [usize; 2]| -> Option<bool> {
        let v = name_vote(&limbs[pair[0]]) - name_vote(&limbs[pair[1]]);
        (v != 0).then_some(v > 0)
    };
    let mut side_cue;
    // Measured on every humanoid file in shared/data/bvh: the knee cue was
    // right in every clip with a mean flexion above 0.08 (sine of the knee
    // angle) and wrong in two near-straight-legged ones (retargeted,
    // slightly hyperextended knees); the foot cue was wrong in 20 clips, all
    // of them runs, dashes and crouches where the knees decide.
    let leg0_left = if flexion > 0.15 && knee.agrees(0.3) {
        side_cue = SideCue::Knees;
        knee.sum > 0.0
    } else if foot.agrees(0.3) {
        side_cue = SideCue::Feet;
        foot.sum > 0.0
    } else if knee.agrees(0.3) {
        side_cue = SideCue::Knees;
        knee.sum > 0.0
    } else if let Some(l) = names_say(legs) {
        side_cue = SideCue::Names;
        l
    } else {
        side_cue = SideCue::Guess;
        knee.sum + foot.sum >= 0.0
    };
    let arm0_left = if arm.agrees(0.15) {
        (arm.sum > 0.0) == leg0_left
    } else if let Some(l) = names_say(arms) {
        if side_cue != SideCue::Guess {
            side_cue = SideCue::Names;
        }
        l
    } else {
        side_cue = SideCue::Guess;
        (arm.sum >= 0.0) == leg0_left
    };
    let side_confidence = [knee.confidence().max(foot.confidence()), arm.confidence()];
    // facing0 is "forward" only up to the sign fixed by which leg is left.
    let facing0 = {
        let c: Vec<Vec3> = samples[0].iter().map(|&p| to_can * p).collect();
        let (l, r) = if leg0_left {
            (legs[0], legs[1])
        } else {
            (legs[1], legs[0])
        };
        let lat = horizontal(hip_point(&c, &limbs[l].path) - hip_point(&c, &limbs[r].path));
        let f = lat.cross(Vec3::Y);
        if f.length() > 0.0 { f } else { facing0 }
    };
    let (ll, rl) = if leg0_left {
        (legs[0], legs[1])
    } else {
        (legs[1], legs[0])
    };
    let (la, ra) = if arm0_left {
        (arms[0], arms[1])
    } else {
        (arms[1], arms[0])
    };

    let mut groups = vec![Group::Spine; n];
    let mut chains: [Vec<usize>; 6] = Default::default();
    let mut landmarks: [Vec<usize>; 6] = Default::default();
    for (limb, g) in [
        (ll, Group::LeftLeg),
        (rl, Group::RightLeg),
        (la, Group::LeftArm),
        (ra, Group::RightArm),
        (head_i, Group::Head),
    ] {
        for &m in &limbs[limb].members {
            groups[m] = g;
        }
        chains[g.index()] = limbs[limb].path.clone();
        let path = &limbs[limb].path;
        landmarks[g.index()] = if g == Group::Head {
            vec![path[0], *path.last().expect("path")]
        } else {
            let [p, m, d] = hinge_of(limb);
            vec![path[0], p, m, d, *path.last().expect("path")]
        };
    }
    landmarks[Group::Spine.index()] = vec![spine_path[0], *spine_path.last().expect("spine")];
    chains[Group::Spine.index()] = spine_path.clone();

    let size = leg_len + spine_len + head_len;

    let facing_can = facing0.normalize_or_zero();
    let facing = to_can.transpose() * facing_can;
    Ok(Analysis {
        groups,
        chains,
        landmarks,
        pelvis,
        up,
        to_canonical: to_can,
        facing,
        size,
        side_cue,
        side_confidence,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn name_hints() {
        for (n, want) in [
            ("LeftUpLeg", Some(true)),
            ("mixamorig:RightHand", Some(false)),
            ("LHipJoint", Some(true)),
            ("rShldr", Some(false)),
            ("lhumerus", Some(true)),
            ("UpperArm_L", Some(true)),
            ("foot.r", Some(false)),
            ("Hips", None),
            ("lowerback", None),
            ("Spine", None),
            ("RightInHandIndex", Some(false)),
        ] {
            assert_eq!(name_side(n), want, "{n}");
        }
    }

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
