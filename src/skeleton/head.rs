//! Stage 6: the head and the spine. The head's tip is its highest leaf
//! (not its farthest: an eye, a jaw or a face bone may reach farther than
//! the top of the head), the skull the joint the head turns about, and the
//! spine the path from the pelvis to where the head attaches.

use super::limbs::Limb;
use super::median;
use super::tree::BoneTree;
use crate::format::bvh::Hierarchy;
use glam::Vec3;

/// A branch of a head joint counts toward a hub (eyes, jaw, face bones,
/// the top of the head) when it reaches at least this share of the head's
/// chain, so that a zero-length helper or a one-bone stub does not.
pub const HUB_BRANCH: f32 = 0.03;

/// A bone at most this share of the head's chain long is a zero-length
/// end (the `End Site` of a rig whose head joint is its top).
pub const ZERO_END: f32 = 1e-6;

/// A spine shorter than this share of the leg is no spine (every limb
/// hangs from one node): the head's first bone gives its direction.
pub const MIN_SPINE_OF_LEG: f32 = 0.02;

/// The length of the bone between adjacent nodes `a` and `b`.
fn bone(h: &Hierarchy, tree: &BoneTree, a: usize, b: usize) -> f32 {
    if h.nodes[b].parent == Some(a) {
        tree.len[b]
    } else {
        tree.len[a]
    }
}

/// Moves the head's tip to its highest leaf along the torso axis (pelvis
/// to the head's attachment), on average over the samples, and its path
/// and length with it.
pub fn raise_tip(tree: &BoneTree, head: &mut Limb, pelvis: usize, samples: &[Vec<Vec3>]) {
    let chest = head.attach;
    let height = |v: usize| -> f32 {
        samples
            .iter()
            .map(|s| (s[v] - s[chest]).dot((s[chest] - s[pelvis]).normalize_or_zero()))
            .sum()
    };
    let tip = head
        .members
        .iter()
        .copied()
        .filter(|&m| tree.children[m].iter().all(|&c| !tree.in_body[c]))
        .max_by(|&x, &y| height(x).total_cmp(&height(y)).then(y.cmp(&x)));
    if let Some(tip) = tip
        && tip != head.tip
    {
        let path = tree.path(chest, tip);
        head.length = path
            .windows(2)
            .map(|w| median(samples.iter().map(|s| s[w[0]].distance(s[w[1]])).collect()))
            .sum();
        head.tip = tip;
        head.path = path;
    }
}

/// The skull: the first hub of the head's chain (eyes, jaw or face bones
/// branch there), else the joint below the head's top. A rig whose head
/// joint is its top (a zero-length end) has that joint as its skull, unless
/// that joint is the neck's base (its only bone is the neck).
pub fn skull(h: &Hierarchy, tree: &BoneTree, head: &Limb, reach: &[f32]) -> usize {
    let path = &head.path;
    if path.len() < 3 {
        return *path.last().expect("a path");
    }
    let min_branch = HUB_BRANCH * head.length;
    if let Some(&hub) = path[1..path.len() - 1].iter().find(|&&v| {
        tree.children[v]
            .iter()
            .filter(|&&c| tree.in_body[c] && reach[c] + tree.len[c] >= min_branch)
            .count()
            >= 2
    }) {
        return hub;
    }
    let zero = |k: usize| bone(h, tree, path[k - 1], path[k]) <= ZERO_END * head.length;
    let mut e = path.len() - 1;
    while e > 1 && zero(e) {
        e -= 1;
    }
    // The neck's base: the first node past a bone of some length.
    let first = (1..path.len()).find(|&k| !zero(k)).unwrap_or(1);
    if e <= first {
        return path[e.max(1)];
    }
    if e - 1 == first && !h.nodes[path[e]].end_site {
        path[e]
    } else {
        path[e - 1]
    }
}

/// The neck's base: the first node of the head's chain past a bone of some
/// length from where the head attaches, or the attachment itself when that
/// node is the skull (a rig without a neck).
pub fn neck_base(h: &Hierarchy, tree: &BoneTree, head: &Limb, skull: usize) -> usize {
    let path = &head.path;
    let base = (1..path.len())
        .find(|&k| bone(h, tree, path[k - 1], path[k]) > ZERO_END * head.length)
        .map_or(path[0], |k| path[k]);
    if base == skull { path[0] } else { base }
}

/// The spine's chain from the pelvis to the head's attachment, and its
/// length (median over the samples). A star skeleton (no spine to speak
/// of) borrows the head's first bone.
pub fn spine(
    tree: &BoneTree,
    pelvis: usize,
    head: &Limb,
    leg_len: f32,
    samples: &[Vec<Vec3>],
) -> (Vec<usize>, f32) {
    let mut path = tree.path(pelvis, head.attach);
    let length_in =
        |s: &[Vec3], p: &[usize]| -> f32 { p.windows(2).map(|w| s[w[0]].distance(s[w[1]])).sum() };
    if path.len() < 2 || length_in(&samples[0], &path) < MIN_SPINE_OF_LEG * leg_len {
        path = vec![pelvis, head.path[1]];
    }
    let len = median(samples.iter().map(|s| length_in(s, &path)).collect());
    (path, len)
}
