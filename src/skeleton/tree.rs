//! Stage 1: the bone tree. Bone lengths measured in the motion, the
//! undirected weighted tree the later stages walk, and the one walk up a
//! predecessor array every stage needs ([`Paths::path`]).

use super::{IgnoredKind, median};
use crate::format::bvh::Hierarchy;
use glam::Vec3;
use std::cell::OnceCell;

/// A bone whose length varies by more than this share of its median over
/// the sampled frames is not a bone but a moving helper (an IK target or a
/// prop handle written with position channels): its subtree is left out of
/// the body. Measured on every file of `shared/data/bvh` (`cargo run
/// --release --example bone_spread -- FILES`): limb and extremity bones vary
/// by rounding only except Perception Neuron's, whose per-frame translations
/// move a foot bone by 10% (2.6% of the skeleton's extent); an IK foot
/// target parented to a floor root travels a stride (over 100%).
pub const VIRTUAL_BONE_SPREAD: f32 = 0.25;

/// ... and when its length's range over the samples is more than this share
/// of the skeleton's extent: Perception Neuron's wobble of a centimetre or
/// two is over a quarter of a short bone's length (a hip connector).
pub const VIRTUAL_MIN_TRAVEL: f32 = 0.05;

/// A virtual bone is only cut off when its subtree holds at most this share
/// of the nodes: a root that carries the whole body by animated translation
/// (root motion) is not a helper.
pub const VIRTUAL_MAX_SHARE: f32 = 0.25;

/// A small subtree (at most this many nodes) that copies other joints (each
/// node at another's place in every sampled frame, within
/// [`SHADOW_TOLERANCE`] of the skeleton's extent; not at its parent's) is
/// an IK target or a helper (game rigs' `ik_hand_r`, `ik_foot_l`, whether
/// they move or stand still): it is left out of the body.
pub const COPY_MAX_NODES: usize = 4;

/// See [`COPY_MAX_NODES`].
pub const SHADOW_TOLERANCE: f32 = 5e-3;

/// Whether the subtree of node `i` is a copy: every joint of it
/// (`in_subtree`) at the place of a node outside the subtree and its
/// ancestry, in every sample, `i` itself at a node deeper in the hierarchy
/// than it (`depth`); its leaves other than `i` (End Sites, Blender's leaf
/// `_end` bones) may point anywhere (a Blender IK foot target's tail
/// points along the foot, the foot bone ends elsewhere).
/// An IK target and its End Site copy a wrist, hanging nearer the root
/// than the wrist does; a real ankle's toe copies nothing, and a wrist
/// whose End Site sits on it is deeper than the IK target copying it.
/// `grid` buckets the first sample's positions by `tol`.
fn is_copy(
    h: &Hierarchy,
    i: usize,
    in_subtree: &[bool],
    samples: &[Vec<Vec3>],
    tol: f32,
    grid: &Grid,
    depth: &[usize],
) -> bool {
    let mut ancestors = Vec::new();
    let mut v = i;
    while let Some(p) = h.nodes[v].parent {
        ancestors.push(p);
        v = p;
    }
    let mut members = vec![i];
    let mut k = 0;
    while k < members.len() {
        let u = members[k];
        members.extend((u + 1..h.nodes.len()).filter(|&c| h.nodes[c].parent == Some(u)));
        k += 1;
    }
    members.iter().all(|&v| {
        // A leaf: no member hangs from it (its children are all members).
        (v != i && !members.iter().any(|&m| h.nodes[m].parent == Some(v)))
            || grid.near(samples[0][v]).any(|j| {
                !in_subtree[j]
                    && !ancestors.contains(&j)
                    && (v != i || depth[j] > depth[i])
                    && samples.iter().all(|s| s[j].distance(s[v]) <= tol)
            })
    })
}

/// The first sample's positions bucketed in cubes of side `cell`.
struct Grid {
    cell: f32,
    buckets: std::collections::HashMap<(i64, i64, i64), Vec<usize>>,
}

impl Grid {
    fn new(points: &[Vec3], cell: f32) -> Grid {
        let mut buckets: std::collections::HashMap<(i64, i64, i64), Vec<usize>> =
            Default::default();
        for (i, p) in points.iter().enumerate() {
            buckets.entry(Grid::key(*p, cell)).or_default().push(i);
        }
        Grid { cell, buckets }
    }

    fn key(p: Vec3, cell: f32) -> (i64, i64, i64) {
        let q = (p / cell).floor();
        (q.x as i64, q.y as i64, q.z as i64)
    }

    /// Nodes in the cubes around `p` (within `cell` of it, and more).
    fn near(&self, p: Vec3) -> impl Iterator<Item = usize> + '_ {
        let (x, y, z) = Grid::key(p, self.cell);
        (-1..=1)
            .flat_map(move |dx| {
                (-1..=1).flat_map(move |dy| (-1..=1).map(move |dz| (x + dx, y + dy, z + dz)))
            })
            .filter_map(|k| self.buckets.get(&k))
            .flatten()
            .copied()
    }
}

/// A small branch (at most [`BESIDE_MAX_NODES`] nodes) whose every node
/// stays within this share of a sibling bone's length of that bone (from
/// the shared parent to the sibling), away from the parent and short of the
/// sibling, in every sampled frame lies on the bone: a twist or helper bone beside it (Unreal's `upperarm_twist_01_l`),
/// left out of the body. Fingers and toes diverge from each other by far
/// more.
pub const BESIDE_TOLERANCE: f32 = 0.02;

/// See [`BESIDE_TOLERANCE`].
pub const BESIDE_MAX_NODES: usize = 3;

/// Whether the nodes of `i`'s subtree (`nodes`) lie on the bone from its
/// parent `p` to another child of `p` in every sample.
fn beside_a_bone(
    children: &[usize],
    i: usize,
    p: usize,
    nodes: &[usize],
    samples: &[Vec<Vec3>],
) -> bool {
    children.iter().filter(|&&x| x != i).any(|&x| {
        samples.iter().all(|s| {
            let (a, b) = (s[p], s[x]);
            let ab = b - a;
            let l2 = ab.length_squared();
            // A branch at the parent's place (a zero-length End Site) is
            // on the joint, not beside a bone.
            l2 > 0.0
                && nodes
                    .iter()
                    .any(|&v| s[v].distance(a) > BESIDE_TOLERANCE * l2.sqrt())
                && nodes.iter().all(|&v| {
                    // At the sibling's far end is on its joint, not beside
                    // the bone (a head where the clavicles start).
                    let raw = (s[v] - a).dot(ab) / l2;
                    let t = raw.max(0.0);
                    t < 1.0 - BESIDE_TOLERANCE
                        && s[v].distance(a + ab * t) <= BESIDE_TOLERANCE * l2.sqrt()
                })
        })
    })
}

/// The skeleton as an undirected tree weighted by bone length.
pub struct BoneTree {
    /// Median length of the bone from each node's parent to it (0 for a
    /// root).
    pub len: Vec<f32>,
    /// Neighbours with the length of the bone between.
    pub adj: Vec<Vec<(usize, f32)>>,
    /// Children of each node (file order).
    pub children: Vec<Vec<usize>>,
    /// Whether each node belongs to the body (not cut off, not ignored).
    pub in_body: Vec<bool>,
    /// The distances from each single node, computed when first asked
    /// ([`BoneTree::from`]): the choice of five limbs asks for the same few
    /// hundred times over. (The tree is not changed once built.)
    from: Vec<OnceCell<Paths>>,
}

/// Distances from a set of sources and the predecessor of each node on its
/// path back to them.
pub struct Paths {
    pub dist: Vec<f32>,
    pub pred: Vec<usize>,
    /// Bones on each node's path back to the sources (`usize::MAX` when
    /// unreachable).
    pub hops: Vec<usize>,
}

impl Paths {
    /// The nodes from a source to `to` (source first), or just `[to]` when
    /// `to` is unreachable or a source.
    pub fn path(&self, to: usize) -> Vec<usize> {
        let mut p = vec![to];
        let mut v = to;
        while self.pred[v] != v && self.pred[v] != usize::MAX {
            v = self.pred[v];
            p.push(v);
        }
        p.reverse();
        p
    }

    /// Sets `marks` on every node of [`Paths::path`]`(to)`, without
    /// building it.
    pub fn mark(&self, to: usize, marks: &mut [bool]) {
        let mut v = to;
        marks[v] = true;
        while self.pred[v] != v && self.pred[v] != usize::MAX {
            v = self.pred[v];
            marks[v] = true;
        }
    }
}

/// Each node's bone length (to its parent; 0 for a root): the median over
/// the samples, and its range.
fn bone_lengths(h: &Hierarchy, samples: &[Vec<Vec3>]) -> (Vec<f32>, Vec<f32>) {
    let n = h.nodes.len();
    let mut len = vec![0.0f32; n];
    let mut spread = vec![0.0f32; n];
    let mut lengths = Vec::with_capacity(samples.len());
    for (i, node) in h.nodes.iter().enumerate() {
        if let Some(p) = node.parent {
            lengths.clear();
            lengths.extend(samples.iter().map(|s| s[i].distance(s[p])));
            let (lo, hi) = lengths
                .iter()
                .fold((f32::INFINITY, 0.0f32), |(a, b), &x| (a.min(x), b.max(x)));
            len[i] = median(lengths.clone());
            spread[i] = hi - lo;
        }
    }
    (len, spread)
}

impl BoneTree {
    /// Measures every bone in the sampled frames. Nodes for which `cut` is
    /// true (with their subtrees) and moving helper bones
    /// ([`VIRTUAL_BONE_SPREAD`], [`COPY_MAX_NODES`]) and helpers beside a
    /// bone ([`BESIDE_TOLERANCE`]) are kept out of the body; the cut-off
    /// helpers are returned (their first node, and why).
    pub fn new(
        h: &Hierarchy,
        samples: &[Vec<Vec3>],
        cut: &[bool],
    ) -> (BoneTree, Vec<(usize, IgnoredKind)>) {
        let n = h.nodes.len();
        let (len, spread) = bone_lengths(h, samples);
        let children = h.children();
        let mut subtree = vec![1usize; n];
        for i in (0..n).rev() {
            if let Some(p) = h.nodes[i].parent {
                subtree[p] += subtree[i];
            }
        }
        let mut in_body = vec![true; n];
        let mut helpers = Vec::new();
        // The skeleton's extent in the first sample, for the shadow test.
        let (lo, hi) = samples[0].iter().fold(
            (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
            |(a, b), p| (a.min(*p), b.max(*p)),
        );
        let extent = (hi - lo).length().max(f32::MIN_POSITIVE);
        let tol = SHADOW_TOLERANCE * extent;
        let grid = Grid::new(&samples[0], tol.max(f32::MIN_POSITIVE));
        let mut depth = vec![0usize; n];
        for (i, node) in h.nodes.iter().enumerate() {
            if let Some(p) = node.parent {
                depth[i] = depth[p] + 1;
            }
        }
        for (i, node) in h.nodes.iter().enumerate() {
            let Some(p) = node.parent else { continue };
            if !in_body[p] {
                in_body[i] = false;
                continue;
            }
            let small = (subtree[i] as f32) <= VIRTUAL_MAX_SHARE * n as f32;
            let mut moving = small
                && spread[i] > VIRTUAL_BONE_SPREAD * len[i].max(1e-9)
                && spread[i] > VIRTUAL_MIN_TRAVEL * extent;
            if !moving && subtree[i] <= COPY_MAX_NODES && len[i] > 0.0 {
                let mut mark = vec![false; n];
                mark[i] = true;
                for k in i + 1..n {
                    if let Some(q) = h.nodes[k].parent {
                        mark[k] = mark[q];
                    }
                }
                moving = is_copy(h, i, &mark, samples, tol, &grid, &depth);
            }
            let beside =
                !moving && !cut[i] && subtree[i] <= BESIDE_MAX_NODES && children[p].len() >= 2 && {
                    let mut nodes = vec![i];
                    let mut k = 0;
                    while k < nodes.len() {
                        let v = nodes[k];
                        nodes.extend(children[v].iter().copied());
                        k += 1;
                    }
                    beside_a_bone(&children[p], i, p, &nodes, samples)
                };
            if cut[i] || moving || beside {
                in_body[i] = false;
                if moving && !cut[i] {
                    helpers.push((i, IgnoredKind::MovingBone));
                } else if beside {
                    helpers.push((i, IgnoredKind::BesideBone));
                }
            }
        }
        for (i, c) in cut.iter().enumerate() {
            if *c {
                in_body[i] = false;
            }
        }
        let mut adj: Vec<Vec<(usize, f32)>> = vec![Vec::new(); n];
        for (i, node) in h.nodes.iter().enumerate() {
            if let Some(p) = node.parent
                && in_body[i]
                && in_body[p]
            {
                adj[i].push((p, len[i]));
                adj[p].push((i, len[i]));
            }
        }
        (
            BoneTree {
                len,
                adj,
                children,
                in_body,
                from: (0..n).map(|_| OnceCell::new()).collect(),
            },
            helpers,
        )
    }

    /// Distances from `sources` to every node (one path each in a tree)
    /// and the predecessors on those paths.
    pub fn distances(&self, sources: &[usize]) -> Paths {
        let n = self.adj.len();
        let mut dist = vec![f32::INFINITY; n];
        let mut pred = vec![usize::MAX; n];
        let mut hops = vec![usize::MAX; n];
        let mut stack: Vec<usize> = Vec::new();
        for &s in sources {
            dist[s] = 0.0;
            pred[s] = s;
            hops[s] = 0;
            stack.push(s);
        }
        // Visited is `pred`, not a finite distance: a sum of huge lengths
        // can overflow to infinity.
        while let Some(u) = stack.pop() {
            for &(v, w) in &self.adj[u] {
                if pred[v] == usize::MAX {
                    dist[v] = dist[u] + w;
                    pred[v] = u;
                    hops[v] = hops[u] + 1;
                    stack.push(v);
                }
            }
        }
        Paths { dist, pred, hops }
    }

    /// The distances from one node, as [`BoneTree::distances`] gives
    /// them, computed once.
    pub fn from(&self, source: usize) -> &Paths {
        self.from[source].get_or_init(|| self.distances(&[source]))
    }

    /// The tree path from `from` to `to` (both included).
    pub fn path(&self, from: usize, to: usize) -> Vec<usize> {
        self.from(from).path(to)
    }

    /// Length of a path along the bones.
    pub fn path_length(&self, path: &[usize], parent: impl Fn(usize) -> Option<usize>) -> f32 {
        path.windows(2)
            .map(|w| {
                if parent(w[1]) == Some(w[0]) {
                    self.len[w[1]]
                } else {
                    self.len[w[0]]
                }
            })
            .sum()
    }

    /// Longest way down from each node to a leaf of its body subtree.
    pub fn reach(&self, h: &Hierarchy) -> Vec<f32> {
        let n = h.nodes.len();
        let mut reach = vec![0.0f32; n];
        for i in (0..n).rev() {
            if let Some(p) = h.nodes[i].parent
                && self.in_body[i]
            {
                reach[p] = reach[p].max(reach[i] + self.len[i]);
            }
        }
        reach
    }
}

/// Children of one joint whose heads are this close to each other (as a
/// share of their mean distance from the joint) share a head: the joint's
/// bone ends there, and that point is where they branch. RobotExpressive's
/// four palm bones start 1.37 past the elbow within 0.24 of each other
/// (17%); a real hand's fingers start spread across the palm, and an
/// ASF hand has two children (see [`SHARED_HEAD_MIN_CHILDREN`]).
pub const SHARED_HEAD_SPREAD: f32 = 0.25;

/// ... and only children this far from their parent (share of the
/// skeleton's extent) count: CMU's zero-length hip joints all start at the
/// hips and are connectors, not a bone ending past them.
pub const SHARED_HEAD_MIN_BONE: f32 = 0.02;

/// ... and only at least this many children: an ASF hand's two (fingers
/// and thumb) start at its end as every ASF child does, and the hand is
/// their hub.
pub const SHARED_HEAD_MIN_CHILDREN: usize = 3;

/// The hierarchy with children that share a head hung under the first of
/// them, so the shared head is the branch point, or `None` when no joint
/// has such children. Only when the shared bone is longer than anything
/// hanging past it (a forearm whose palm bones all start at the elbow
/// joint, so every finger would seem longer than the upper arm; an ASF
/// thorax, whose neck and clavicles start at its end, is shorter than the
/// arms) and no child is a leaf (it would stop being a tip).
/// [`SHARED_HEAD_SPREAD`], [`SHARED_HEAD_MIN_BONE`] and
/// [`SHARED_HEAD_MIN_CHILDREN`] say when heads are shared. Positions are
/// unchanged and the order stays parents first (the first child comes
/// before its siblings).
pub fn rejoin_shared_heads(h: &Hierarchy, samples: &[Vec<Vec3>]) -> Option<Hierarchy> {
    let first = samples.first()?;
    let (lo, hi) = first.iter().fold(
        (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY)),
        |(a, b), p| (a.min(*p), b.max(*p)),
    );
    let extent = (hi - lo).length();
    if !extent.is_finite() || extent <= 0.0 {
        return None;
    }
    let children = h.children();
    // Longest way down from each node, in the first sample.
    let mut reach = vec![0.0f32; h.nodes.len()];
    for i in (0..h.nodes.len()).rev() {
        if let Some(p) = h.nodes[i].parent {
            reach[p] = reach[p].max(reach[i] + first[i].distance(first[p]));
        }
    }
    let mut out: Option<Hierarchy> = None;
    for (p, kids) in children.iter().enumerate() {
        if kids.len() < SHARED_HEAD_MIN_CHILDREN || kids.iter().any(|&c| children[c].is_empty()) {
            continue;
        }
        let beyond = kids.iter().map(|&c| reach[c]).fold(0.0f32, f32::max);
        let shared = samples.iter().all(|s| {
            let mean = kids.iter().map(|&c| s[c].distance(s[p])).sum::<f32>() / kids.len() as f32;
            mean >= SHARED_HEAD_MIN_BONE * extent
                && mean > beyond
                && kids.iter().all(|&a| {
                    kids.iter()
                        .all(|&b| s[a].distance(s[b]) <= SHARED_HEAD_SPREAD * mean)
                })
        });
        if shared {
            let o = out.get_or_insert_with(|| h.clone());
            for &c in &kids[1..] {
                o.nodes[c].parent = Some(kids[0]);
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::format::bvh::Node;

    fn node(name: &str, parent: Option<usize>) -> Node {
        Node {
            name: name.into(),
            parent,
            offset: [0.0; 3],
            channels: Vec::new(),
            first_channel: 0,
            end_site: false,
            line: 0,
        }
    }

    #[test]
    fn children_sharing_a_head_hang_under_the_first_of_them() {
        // r - e (elbow) - {a, b, c}, each 1.0 past e within 0.1 of each
        // other and 0.3 long: a is the branch point; r's children (e and
        // f, far apart) stay.
        let mut nodes = vec![
            node("r", None),
            node("e", Some(0)),
            node("a", Some(1)),
            node("b", Some(1)),
            node("c", Some(1)),
            node("f", Some(0)),
        ];
        for k in 2..5 {
            nodes.push(node("tip", Some(k)));
        }
        let h = Hierarchy {
            nodes,
            channel_count: 0,
        };
        let at = |v: [f32; 3]| Vec3::from(v);
        let mut pose = vec![
            at([0.0, 0.0, 0.0]),
            at([1.0, 0.0, 0.0]),
            at([2.0, 0.0, 0.0]),
            at([2.0, 0.05, 0.0]),
            at([1.98, -0.05, 0.02]),
            at([-1.0, 0.0, 0.0]),
        ];
        for k in 2..5 {
            pose.push(pose[k] + at([0.3, 0.0, 0.0]));
        }
        let j = rejoin_shared_heads(&h, std::slice::from_ref(&pose)).expect("rejoined");
        let parents: Vec<_> = j.nodes.iter().map(|n| n.parent).collect();
        assert_eq!(
            parents,
            [
                None,
                Some(0),
                Some(1),
                Some(2),
                Some(2),
                Some(0),
                Some(2),
                Some(3),
                Some(4)
            ]
        );
        // Spread wider than the share: nothing moves.
        let mut wide = pose.clone();
        wide[4] = at([1.7, -0.5, 0.0]);
        wide[8] = wide[4] + at([0.3, 0.0, 0.0]);
        assert!(rejoin_shared_heads(&h, &[wide]).is_none());
        // What hangs past is longer than the shared bone (an ASF thorax's
        // neck and arms): nothing moves.
        let mut long = pose.clone();
        long[6] = long[2] + at([1.5, 0.0, 0.0]);
        assert!(rejoin_shared_heads(&h, &[long]).is_none());
        // Heads on the joint itself (zero-length connectors): nothing moves.
        let mut zero = pose.clone();
        for k in 2..5 {
            zero[k] = zero[1];
        }
        assert!(rejoin_shared_heads(&h, &[zero]).is_none());
        // A leaf among them: nothing moves.
        let mut leafy = h.clone();
        leafy.nodes.truncate(8);
        let mut p8 = pose;
        p8.truncate(8);
        assert!(rejoin_shared_heads(&leafy, &[p8]).is_none());
    }

    #[test]
    fn paths_walk_back_to_the_source_and_helpers_are_cut() {
        // r - a - b, r - c (c moves relative to r: a helper).
        let h = Hierarchy {
            nodes: vec![
                node("r", None),
                node("a", Some(0)),
                node("b", Some(1)),
                node("c", Some(0)),
            ],
            channel_count: 0,
        };
        let frame = |c: f32| {
            vec![
                Vec3::ZERO,
                Vec3::new(0.0, 1.0, 0.0),
                Vec3::new(0.0, 3.0, 0.0),
                Vec3::new(c, 0.0, 0.0),
            ]
        };
        let samples = vec![frame(1.0), frame(2.0), frame(4.0)];
        let (t, helpers) = BoneTree::new(&h, &samples, &[false; 4]);
        assert_eq!(helpers, vec![(3, IgnoredKind::MovingBone)]);
        assert!(!t.in_body[3] && t.in_body[2]);
        assert_eq!(t.path(2, 0), vec![2, 1, 0]);
        let mut marks = [false; 4];
        t.from(0).mark(1, &mut marks);
        assert_eq!(marks, [true, true, false, false]);
        assert_eq!(t.distances(&[0]).dist[2], 3.0);
        assert_eq!(t.distances(&[0]).hops, vec![0, 1, 2, usize::MAX]);
        // The cached distances are the computed ones.
        for s in 0..4 {
            let (a, b) = (t.from(s), t.distances(&[s]));
            assert_eq!((&a.dist, &a.pred, &a.hops), (&b.dist, &b.pred, &b.hops));
        }
        assert_eq!(t.reach(&h)[0], 3.0);
    }
}
