//! Stages 2 to 4: the body's long branches, the five of them that make the
//! best humanoid (two mirror pairs and a head), the limbs cut from the tree
//! at their attachments, and the branches left over (props, tails, IK
//! helpers), reported rather than used.

use super::AnalysisError;
use super::hinge::angle_range;
use super::tree::BoneTree;
use crate::format::bvh::Hierarchy;
use std::collections::HashMap;

/// Long branches considered: the first this many of the long-path
/// decomposition. A humanoid has five; a prop, a weapon, a tail and a
/// second prop still leave the five among the first eight.
pub const MAX_BRANCHES: usize = 8;

/// Pair cost of two limbs attached at different nodes (a mirror pair hangs
/// from one hub in every rig seen; a limb and the head, or two legs of a
/// creature, often do not).
pub const ATTACH_MISMATCH: f32 = 0.3;

/// Weight of the joint-count difference in the pair cost, against the
/// relative length difference (twist and helper joints make counts differ
/// between the two sides of some rigs; lengths rarely differ by 5%).
pub const COUNT_WEIGHT: f32 = 0.2;

/// Weight of the head's distance (along the tree, as a share of the torso)
/// from where the arms attach: the head hangs by the arms, a tail by the
/// legs.
pub const HEAD_ATTACH_WEIGHT: f32 = 0.5;

/// Weight of the legs attaching farther from the hierarchy's root than the
/// arms: every humanoid rig of the working set is rooted at or below the
/// hips. It breaks the tie of a body with a tail, whose legs and tail hang
/// from one hub as the arms and head hang from another.
pub const ROOT_SIDE_WEIGHT: f32 = 0.3;

/// Weight of the share of the long branches' length a choice of five
/// leaves out: the five limbs are the longest branches unless a prop or a
/// tail is among them, so mirror-symmetric face bones (eyes, brows) do not
/// make a second pair.
pub const LEFT_OUT_WEIGHT: f32 = 0.5;

/// Two limbs of a mirror pair may differ in length by this share of the
/// longer at most.
pub const MIRROR_TOLERANCE: f32 = 0.35;

/// Relative difference of the two pairs' distances to the head tip below
/// which the tree cannot tell legs from arms (a star skeleton): the
/// distances in the frames decide.
pub const LEGS_TREE_MARGIN: f32 = 0.05;

/// An extra branch is limb-like when longer than this share of the shorter
/// of head and arm, and than [`LIMB_LIKE_OF_LEG`] of the leg: as long as a
/// limb, not a finger, an eye, a jaw or MakeHuman's breast bones (0.29 of
/// the leg); the working set's crab has extra legs of 0.89 of its legs, the
/// test quadruped 1.0.
pub const LIMB_LIKE_OF_HEAD_ARM: f32 = 0.6;
/// See [`LIMB_LIKE_OF_HEAD_ARM`].
pub const LIMB_LIKE_OF_LEG: f32 = 0.5;

/// Weight of labelling against the distance cue (legs are the pair farther
/// from the head tip: along the tree, or through the air in the frames
/// when the tree's distances are within [`LEGS_TREE_MARGIN`]), per relative
/// difference of the two distances: the cue is a cost, not a verdict, so a
/// rig with long arms (RobotExpressive's reach 5.5 from the head tip, its
/// legs 5.2: 5% apart) is still labelled by where the head hangs and which
/// pair is nearer the root. In the working set's humanoids the legs are
/// 25-40% farther, more than the head and root cues together would
/// overturn (`tests/invariance.rs::long_armed_rigs_keep_their_groups`).
pub const LEGS_FAR_WEIGHT: f32 = 1.0;

/// Among tip pairs whose pair cost is within this of the best, the longest
/// is taken (the two hands of a rig are alike and any finger pair matches;
/// the longest finger is the limb's tip, as before tips were reselected).
pub const TIP_COST_SLACK: f32 = 0.05;

/// A limb: the part of the tree cut off where its path meets the others.
#[derive(Clone, Debug)]
pub struct Limb {
    pub tip: usize,
    /// Where it meets the rest of the body.
    pub attach: usize,
    /// From `attach` (included) to `tip`.
    pub path: Vec<usize>,
    /// Along the bones.
    pub length: f32,
    /// Every node of the limb (the component holding the tip once
    /// `attach` is removed).
    pub members: Vec<usize>,
}

/// A long branch the analysis does not use.
#[derive(Clone, Debug, PartialEq)]
pub struct Extra {
    /// Its end (a leaf).
    pub tip: usize,
    /// The node where it leaves the five limbs or the torso.
    pub from: usize,
    /// From `from` to `tip` along the bones.
    pub length: f32,
    /// The nodes from `from` to `tip`.
    pub path: Vec<usize>,
}

impl Extra {
    /// Whether the branch moves rigidly with the body where it leaves it:
    /// the angle at `from` between each other child of `from` and each
    /// node of the branch changes by at most
    /// [`super::hinge::COLLINEAR_DEGREES`] over the samples (at least
    /// three). Cloth, hair or a weapon on the back that a retargeted
    /// capture leaves at rest does; a creature's extra legs, which walk, do
    /// not.
    pub fn rigid(&self, tree: &BoneTree, samples: &[Vec<glam::Vec3>]) -> bool {
        if samples.len() < 3 {
            return false;
        }
        let limit = super::hinge::COLLINEAR_DEGREES.to_radians();
        let from = self.from;
        // Its children in the body: they move rigidly with it.
        let body: Vec<usize> = tree.children[from]
            .iter()
            .copied()
            .filter(|u| tree.in_body[*u] && !self.path.contains(u))
            .collect();
        !body.is_empty()
            && body.iter().all(|&r| {
                self.path[1..].iter().all(|&v| {
                    let (lo, hi) = angle_range(samples, |s| (s[r] - s[from], s[v] - s[from]));
                    hi - lo <= limit
                })
            })
    }
}

/// The five limbs, not yet sided.
#[derive(Clone, Debug)]
pub struct Body {
    pub legs: [Limb; 2],
    pub arms: [Limb; 2],
    pub head: Limb,
    pub extras: Vec<Extra>,
}

/// The first [`MAX_BRANCHES`] long branches: the two leaves farthest apart
/// (the diameter, e.g. a foot and a hand), then each time the leaf
/// farthest from every path chosen so far, with that distance.
pub fn long_branches(tree: &BoneTree, leaves: &[usize], root: usize) -> Vec<(usize, f32)> {
    let farthest = |dist: &[f32], taken: &[bool]| -> Option<usize> {
        leaves
            .iter()
            .copied()
            .filter(|&l| !taken[l])
            .max_by(|&a, &b| dist[a].total_cmp(&dist[b]).then(b.cmp(&a)))
    };
    let n = tree.adj.len();
    let none = vec![false; n];
    let Some(a) = farthest(&tree.from(root).dist, &none) else {
        return Vec::new();
    };
    let from_a = tree.from(a);
    let Some(b) = farthest(&from_a.dist, &none) else {
        return vec![(a, 0.0)];
    };
    let diameter = from_a.dist[b];
    let mut in_set = vec![false; n];
    let mut set: Vec<usize> = from_a.path(b);
    for &v in &set {
        in_set[v] = true;
    }
    let mut picks = vec![(a, diameter), (b, diameter)];
    while picks.len() < MAX_BRANCHES {
        let paths = tree.distances(&set);
        let Some(l) = farthest(&paths.dist, &in_set) else {
            break;
        };
        picks.push((l, paths.dist[l]));
        for v in paths.path(l) {
            if !in_set[v] {
                in_set[v] = true;
                set.push(v);
            }
        }
    }
    picks
}

/// The limbs of the tree spanned by `tips`: each cut where its path from
/// the tip meets the others.
fn cut_limbs(h: &Hierarchy, tree: &BoneTree, tips: &[usize]) -> Result<Vec<Limb>, AnalysisError> {
    let n = tree.adj.len();
    let mut steiner = vec![false; n];
    let from0 = tree.from(tips[0]);
    for &t in tips {
        from0.mark(t, &mut steiner);
    }
    let sdeg = |v: usize| tree.adj[v].iter().filter(|(u, _)| steiner[*u]).count();
    let mut limbs = Vec::with_capacity(tips.len());
    for &t in tips {
        let mut path = vec![t];
        let (mut prev, mut v) = (usize::MAX, t);
        loop {
            let Some(u) = tree.adj[v]
                .iter()
                .map(|&(u, _)| u)
                .find(|&u| steiner[u] && u != prev)
            else {
                return Err(AnalysisError::Disconnected);
            };
            prev = v;
            v = u;
            path.push(v);
            if sdeg(v) >= 3 || tips.contains(&v) {
                break;
            }
        }
        path.reverse();
        let attach = path[0];
        limbs.push(limb(h, tree, attach, path));
    }
    Ok(limbs)
}

/// The limb hanging from `attach` along `path` (attach first).
fn limb(h: &Hierarchy, tree: &BoneTree, attach: usize, path: Vec<usize>) -> Limb {
    let n = tree.adj.len();
    let length = tree.path_length(&path, |i| h.nodes[i].parent);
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
    Limb {
        tip: *path.last().expect("a path"),
        attach,
        path,
        length,
        members,
    }
}

/// How unlike a mirror pair two limbs are, from their lengths, joint
/// counts and attachments.
fn pair_cost(x: (f32, usize, usize), y: (f32, usize, usize)) -> f32 {
    let ((lx, nx, ax), (ly, ny, ay)) = (x, y);
    let dl = (lx - ly).abs() / lx.max(ly).max(1e-9);
    let (nx, ny) = (nx as f32, ny as f32);
    let dn = (nx - ny).abs() / nx.max(ny);
    let da = if ax == ay { 0.0 } else { ATTACH_MISMATCH };
    dl + COUNT_WEIGHT * dn + da
}

/// A tip a limb may end at: one of its leaves, with the length and node
/// count of the path from the attachment to it.
#[derive(Clone, Copy, Debug)]
struct TipOption {
    tip: usize,
    length: f32,
    count: usize,
}

/// Every leaf of a limb as a possible tip; with `inner`, also the nodes on
/// its path (for a rig whose wrist is a leaf but for a prop hanging from
/// it).
fn tip_options(tree: &BoneTree, l: &Limb, inner: bool) -> Vec<TipOption> {
    let from = tree.from(l.attach);
    let on_path = |m: usize| inner && l.path.contains(&m);
    l.members
        .iter()
        .copied()
        .filter(|&m| tree.children[m].iter().all(|&c| !tree.in_body[c]) || on_path(m))
        .map(|t| TipOption {
            tip: t,
            length: from.dist[t],
            // The path from the attachment, attachment included.
            count: from.hops[t].checked_add(1).unwrap_or(1),
        })
        .collect()
}

/// A limb's tip options without those past a held prop: a tip whose path
/// leaves another option's path at a node `v`, reaches past `v` farther
/// than a hand reaches past its wrist ([`super::HAND_REACH`] of the other
/// option's length), and moves rigidly past `v` (no bend after `v` changes
/// over the samples, while the limb's bends do) is something the hand
/// holds (a sword, a prop gripped at a wrist without fingers), not the
/// limb. `None` when the frames cannot tell (a limb that does not move,
/// fewer than three samples).
fn not_held(
    tree: &BoneTree,
    l: &Limb,
    options: Vec<TipOption>,
    samples: &[Vec<glam::Vec3>],
) -> Option<Vec<TipOption>> {
    if samples.len() < 3 {
        return None;
    }
    if options.len() < 2 {
        return Some(options);
    }
    let from = tree.from(l.attach);
    let paths: Vec<Vec<usize>> = options.iter().map(|o| from.path(o.tip)).collect();
    let bends: Vec<Option<usize>> = paths.iter().map(|p| last_bend(p, samples)).collect();
    if bends.iter().all(Option::is_none) {
        return None;
    }
    // Where each option's path last bends (0: nowhere).
    let bent_at = |x: usize| bends[x].unwrap_or(0);
    let held = |x: usize| {
        (0..options.len()).any(|y| {
            if y == x {
                return false;
            }
            let (px, py) = (&paths[x], &paths[y]);
            let shared = px.iter().zip(py).take_while(|(a, b)| a == b).count();
            let Some(k) = shared.checked_sub(1) else {
                return false;
            };
            let past = options[x].length - from.dist[px[k]];
            past > super::HAND_REACH * options[y].length && bent_at(x) <= k
        })
    };
    let kept: Vec<TipOption> = (0..options.len())
        .filter(|&x| !held(x))
        .map(|x| options[x])
        .collect();
    Some(if kept.is_empty() { options } else { kept })
}

/// The last position of `path` (attachment first) whose bend changes over
/// the samples by more than [`super::hinge::COLLINEAR_DEGREES`]; `None`
/// when none does (or the samples are too few to tell).
pub fn last_bend(path: &[usize], samples: &[Vec<glam::Vec3>]) -> Option<usize> {
    if samples.len() < 3 {
        return None;
    }
    let limit = super::hinge::COLLINEAR_DEGREES.to_radians();
    (1..path.len().saturating_sub(1)).rev().find(|&k| {
        let (lo, hi) = angle_range(samples, |s| {
            (s[path[k]] - s[path[k - 1]], s[path[k + 1]] - s[path[k]])
        });
        hi - lo > limit
    })
}

/// A limb's tip options, and those of them not past a held prop
/// ([`not_held`]).
#[derive(Clone)]
struct TipSet {
    all: Vec<TipOption>,
    /// `None` when the frames cannot tell.
    unheld: Option<Vec<TipOption>>,
}

impl TipSet {
    /// Whether some tip is past a held prop.
    fn holds(&self) -> bool {
        self.unheld
            .as_ref()
            .is_some_and(|u| u.len() < self.all.len())
    }

    /// The options to pair with `other`'s: those not past a held prop
    /// when this limb holds one and `other` holds one too or cannot tell
    /// (a mirror pair holds alike; a head's top past the head joint,
    /// beside its face bones, is not a prop for an arm's sake).
    fn beside(&self, other: &TipSet) -> &[TipOption] {
        match &self.unheld {
            Some(u) if self.holds() && (other.holds() || other.unheld.is_none()) => u,
            _ => &self.all,
        }
    }
}

/// Each limb's tip options by attachment, first node and whether inner
/// nodes are options.
type HeldCache = HashMap<(usize, usize, bool), TipSet>;

/// The tips of two limbs that make them most alike as a mirror pair (a
/// prop under one wrist is then not that arm's tip), preferring the longest
/// among near-equal pairs; with the pair's cost.
fn best_tips(
    a: &[TipOption],
    b: &[TipOption],
    attach: (usize, usize),
) -> (f32, TipOption, TipOption) {
    let mut best = f32::INFINITY;
    for x in a {
        for y in b {
            best = best.min(pair_cost(
                (x.length, x.count, attach.0),
                (y.length, y.count, attach.1),
            ));
        }
    }
    let mut pick: Option<(f32, TipOption, TipOption)> = None;
    for x in a {
        for y in b {
            let c = pair_cost((x.length, x.count, attach.0), (y.length, y.count, attach.1));
            if c <= best + TIP_COST_SLACK
                && pick.is_none_or(|p| x.length + y.length > p.1.length + p.2.length)
            {
                pick = Some((c, *x, *y));
            }
        }
    }
    pick.map_or((f32::INFINITY, a[0], b[0]), |(_, x, y)| (best, x, y))
}

/// A labelling of five limbs: head, legs pair, arms pair (indices), with
/// the tips chosen for the pairs.
struct Labelling {
    cost: f32,
    head: usize,
    legs: [usize; 2],
    arms: [usize; 2],
    leg_tips: [usize; 2],
    arm_tips: [usize; 2],
}

/// The best labelling of five limbs; legs are the pair farther from the
/// head tip along the tree (by the frames when the tree cannot tell).
/// `total` is the long branches' summed length (for [`LEFT_OUT_WEIGHT`]).
/// `air` keeps the frames' distance cue of each head tip and pair of tips
/// (the same ones come back in many choices of five).
fn label(
    tree: &BoneTree,
    limbs: &[Limb],
    samples: &[Vec<glam::Vec3>],
    from_root: &[f32],
    total: f32,
    air: &mut HashMap<(usize, usize, usize), f32>,
    held: &mut HeldCache,
) -> Labelling {
    let mut tips = |l: &Limb, inner: bool| -> TipSet {
        // A limb is its attachment and first node (the same ones come back
        // in many choices of five).
        held.entry((l.attach, l.path[1], inner))
            .or_insert_with(|| {
                let all = tip_options(tree, l, inner);
                let unheld = not_held(tree, l, all.clone(), samples);
                TipSet { all, unheld }
            })
            .clone()
    };
    let pair_tips = |a: &TipSet, b: &TipSet, attach| best_tips(a.beside(b), b.beside(a), attach);
    let options: Vec<TipSet> = limbs.iter().map(|l| tips(l, false)).collect();
    let mut pairs = vec![vec![(f32::INFINITY, 0usize, 0usize); 5]; 5];
    for i in 0..5 {
        for j in (i + 1)..5 {
            let attach = (limbs[i].attach, limbs[j].attach);
            let (mut c, mut x, mut y) = pair_tips(&options[i], &options[j], attach);
            // No mirror-like pair of leaves: the longer limb may end inside
            // (a leaf wrist with a prop below it).
            // What is cut off below the inner tip is left out, as a branch
            // left out of the five is (a limb cut at the elbow to match
            // the head is not preferred to two whole arms).
            if (x.length - y.length).abs() > MIRROR_TOLERANCE * x.length.max(y.length) {
                let longer = if x.length > y.length { i } else { j };
                // The longer limb is not cut inside what its hand holds,
                // whatever the other limb holds.
                let inner = tips(&limbs[longer], true);
                let cut = inner.unheld.as_deref().unwrap_or(&inner.all);
                let other = &options[if longer == i { j } else { i }];
                let other = other.beside(&inner);
                (c, x, y) = if longer == i {
                    best_tips(cut, other, attach)
                } else {
                    best_tips(other, cut, attach)
                };
                let kept = if longer == i { x.length } else { y.length };
                c += LEFT_OUT_WEIGHT * (limbs[longer].length - kept).max(0.0) / total;
            }
            pairs[i][j] = (c, x.tip, y.tip);
            pairs[j][i] = (c, y.tip, x.tip);
        }
    }
    let mut best = Labelling {
        cost: f32::INFINITY,
        head: 0,
        legs: [1, 2],
        arms: [3, 4],
        leg_tips: [limbs[1].tip, limbs[2].tip],
        arm_tips: [limbs[3].tip, limbs[4].tip],
    };
    for head in 0..5 {
        let rest: Vec<usize> = (0..5).filter(|&k| k != head).collect();
        let from_head = &tree.from(limbs[head].tip).dist;
        let from_attach = &tree.from(limbs[head].attach).dist;
        for (p, q) in [((0, 1), (2, 3)), ((0, 2), (1, 3)), ((0, 3), (1, 2))] {
            let (p, q) = ([rest[p.0], rest[p.1]], [rest[q.0], rest[q.1]]);
            let c = pairs[p[0]][p[1]].0 + pairs[q[0]][q[1]].0;
            // With the tips each pair would have (a prop's tip is not an
            // arm's).
            let tips = |x: [usize; 2]| (pairs[x[0]][x[1]].1, pairs[x[0]][x[1]].2);
            let far = |x: [usize; 2]| from_head[tips(x).0] + from_head[tips(x).1];
            let (dp, dq) = (far(p), far(q));
            // The tree's cue (legs farther from the head) when it is clear;
            // else the frames' (the same distance through the air, over the
            // samples). Labelling against it costs its relative margin.
            let mut mean_d = |x: [usize; 2]| -> f32 {
                let (a, b) = tips(x);
                let h = limbs[head].tip;
                // The sum is the same either way round (a + b = b + a).
                *air.entry((h, a.min(b), a.max(b))).or_insert_with(|| {
                    samples
                        .iter()
                        .map(|s| s[a].distance(s[h]) + s[b].distance(s[h]))
                        .sum()
                })
            };
            let (cue_p, cue_q) = if (dp - dq).abs() > LEGS_TREE_MARGIN * dp.max(dq) {
                (dp, dq)
            } else {
                (mean_d(p), mean_d(q))
            };
            let margin = (cue_p - cue_q).abs() / cue_p.max(cue_q).max(f32::MIN_POSITIVE);
            for legs_first in [true, false] {
                let against = if (cue_p > cue_q) == legs_first {
                    0.0
                } else {
                    margin
                };
                let (legs, arms) = if legs_first { (p, q) } else { (q, p) };
                // The head hangs where the arms do; a tail hangs by the legs.
                let to_arms =
                    from_attach[limbs[arms[0]].attach].min(from_attach[limbs[arms[1]].attach]);
                let torso = from_attach[limbs[legs[0]].attach] + to_arms;
                let c = c
                    + LEGS_FAR_WEIGHT * against
                    + HEAD_ATTACH_WEIGHT * if torso > 0.0 { to_arms / torso } else { 0.0 };
                let c = if from_root[limbs[legs[0]].attach] > from_root[limbs[arms[0]].attach] {
                    c + ROOT_SIDE_WEIGHT
                } else {
                    c
                };
                if c < best.cost {
                    let (lp, ap) = (pairs[legs[0]][legs[1]], pairs[arms[0]][arms[1]]);
                    best = Labelling {
                        cost: c,
                        head,
                        legs,
                        arms,
                        leg_tips: [lp.1, lp.2],
                        arm_tips: [ap.1, ap.2],
                    };
                }
            }
        }
    }
    best
}

/// The choices of five (with different legs) tried in turn when a choice
/// does not stand as a humanoid (its legs do not hang opposite the spine,
/// or limb-like branches are left over): RobotExpressive's two IK pole
/// targets hang from its floor root as long as legs and pair up better
/// than its legs.
pub const BODY_CANDIDATES: usize = 3;

/// The choices of five limbs that make the best humanoids among the long
/// branches, by pair of legs (at most [`BODY_CANDIDATES`] pairs, the pair
/// of the best choice first), each pair's choices best first.
pub fn bodies(
    h: &Hierarchy,
    tree: &BoneTree,
    branches: &[(usize, f32)],
    samples: &[Vec<glam::Vec3>],
    root: usize,
) -> Result<Vec<Vec<Choice>>, AnalysisError> {
    if branches.len() < 5 || branches[4].1 <= 0.0 {
        return Err(AnalysisError::TooFewBranches);
    }
    let k = branches.len();
    let from_root = &tree.from(root).dist;
    let total: f32 = branches
        .iter()
        .map(|b| b.1)
        .sum::<f32>()
        .max(f32::MIN_POSITIVE);
    let mut ranked: Vec<(f32, Vec<Limb>, Labelling)> = Vec::new();
    let (mut air, mut held) = (HashMap::new(), HashMap::new());
    // Every choice of five (at most C(8, 5) = 56).
    for mask in 0u32..(1 << k) {
        if mask.count_ones() != 5 {
            continue;
        }
        let tips: Vec<usize> = (0..k)
            .filter(|&i| mask & (1 << i) != 0)
            .map(|i| branches[i].0)
            .collect();
        let limbs = cut_limbs(h, tree, &tips)?;
        let lab = label(tree, &limbs, samples, from_root, total, &mut air, &mut held);
        let left_out: f32 = (0..k)
            .filter(|&i| mask & (1 << i) == 0)
            .map(|i| branches[i].1)
            .sum();
        ranked.push((lab.cost + LEFT_OUT_WEIGHT * left_out / total, limbs, lab));
    }
    // Best first; among costs within 1e-6 of each other the first choice
    // (lowest mask) leads, as when only the best was kept.
    let lead = ranked
        .iter()
        .enumerate()
        .fold(None::<(usize, f32)>, |b, (i, r)| match b {
            Some((_, c)) if r.0 >= c - 1e-6 => b,
            _ => Some((i, r.0)),
        })
        .map(|(i, _)| i);
    if let Some(i) = lead {
        let first = ranked.remove(i);
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0));
        ranked.insert(0, first);
    }
    // A limb runs from the torso out, never through the hierarchy's root
    // (the root is the pelvis, a node of the torso, or a floor node below
    // the pelvis whose other branches are IK helpers): choices that do are
    // tried only when no other is left.
    let through_root = |limbs: &[Limb]| limbs.iter().any(|l| l.members.contains(&root));
    if ranked.iter().any(|(_, l, _)| !through_root(l)) {
        ranked.retain(|(_, l, _)| !through_root(l));
    }
    if ranked.is_empty() {
        return Err(AnalysisError::TooFewBranches);
    }
    // The choices on each of the first BODY_CANDIDATES pairs of legs (what
    // decides whether the body stands), best first; their bodies are made
    // when tried.
    let mut out: Vec<([usize; 2], Vec<Choice>)> = Vec::new();
    for (_, limbs, lab) in ranked {
        let mut legs = lab.leg_tips;
        legs.sort_unstable();
        let choice = Choice { limbs, lab };
        match out.iter().position(|(l, _)| *l == legs) {
            Some(i) => out[i].1.push(choice),
            None if out.len() < BODY_CANDIDATES => out.push((legs, vec![choice])),
            None => {}
        }
    }
    Ok(out.into_iter().map(|(_, choices)| choices).collect())
}

/// One labelled choice of five limbs.
pub struct Choice {
    limbs: Vec<Limb>,
    lab: Labelling,
}

impl Choice {
    /// Its body, with the branches left over; an error when its pairs are
    /// not mirror-like once their tips are chosen.
    pub fn body(
        &self,
        h: &Hierarchy,
        tree: &BoneTree,
        branches: &[(usize, f32)],
    ) -> Result<Body, AnalysisError> {
        body_of(h, tree, branches, &self.limbs, &self.lab)
    }
}

/// The body of one labelled choice of five.
fn body_of(
    h: &Hierarchy,
    tree: &BoneTree,
    branches: &[(usize, f32)],
    limbs: &[Limb],
    lab: &Labelling,
) -> Result<Body, AnalysisError> {
    let retip = |l: &Limb, tip: usize| limb(h, tree, l.attach, tree.path(l.attach, tip));
    let legs = [
        retip(&limbs[lab.legs[0]], lab.leg_tips[0]),
        retip(&limbs[lab.legs[1]], lab.leg_tips[1]),
    ];
    let arms = [
        retip(&limbs[lab.arms[0]], lab.arm_tips[0]),
        retip(&limbs[lab.arms[1]], lab.arm_tips[1]),
    ];
    for pair in [&legs, &arms] {
        let (lx, ly) = (pair[0].length, pair[1].length);
        if (lx - ly).abs() > MIRROR_TOLERANCE * lx.max(ly) {
            return Err(AnalysisError::NoMirrorPair { a: lx, b: ly });
        }
    }
    let head = limbs[lab.head].clone();
    // The long branches not used, each from where it leaves the five
    // limbs' paths (or the torso between them).
    let used: Vec<usize> = [&legs[0], &legs[1], &arms[0], &arms[1], &head]
        .iter()
        .map(|l| l.tip)
        .collect();
    let mut on_body = vec![false; tree.adj.len()];
    let from_pelvis = tree.from(legs[0].attach);
    for &t in &used {
        from_pelvis.mark(t, &mut on_body);
    }
    let onto: Vec<usize> = (0..on_body.len()).filter(|&v| on_body[v]).collect();
    let paths = tree.distances(&onto);
    let mut extras = Vec::new();
    for &(tip, _) in branches {
        if used.contains(&tip) {
            continue;
        }
        let path = paths.path(tip);
        extras.push(Extra {
            tip,
            from: path[0],
            length: paths.dist[tip],
            path,
        });
    }
    Ok(Body {
        legs,
        arms,
        head,
        extras,
    })
}
