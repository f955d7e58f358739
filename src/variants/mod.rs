//! Exact transforms of a clip whose answer is known: the same poses under
//! renamed joints, another scale, heading and floor position, other Euler
//! orders, an inserted mid-bone joint, a removed leaf, another frame rate.
//! The tests and the evaluation use them to check invariance.
//!
//! A transform decodes every frame into per-node local transforms (`f64`),
//! changes the skeleton or the transforms, and encodes the frames again
//! with each node's (possibly new) channel list.

pub mod rerig;
pub mod retarget;

use crate::format::bvh::{Bvh, Channel, Node};
use crate::kinematics::locals::{Local, Locals, decode, encode, rot_channel, rotation_order};
use glam::{DQuat, DVec3};

/// One transform.
#[derive(Clone, Debug, PartialEq)]
pub enum Transform {
    /// Every joint gets a meaningless new name.
    Rename,
    /// Lengths times this factor.
    Scale(f64),
    /// Rotation about the file's up axis (degrees) and a floor shift.
    Heading { degrees: f64, shift: [f64; 2] },
    /// Every joint's rotation order changed (XYZ -> ZXY -> YZX ...).
    EulerOrders,
    /// A joint with zero rotation inserted half-way along the bone to the
    /// `k`-th non-root joint (mod their count).
    InsertJoint(usize),
    /// The `k`-th side leaf (mod their count) removed, with its channels: a
    /// leaf whose parent keeps another child (an End Site beside a finger, a
    /// thumb, an eye, a twist bone). Without side leaves, the last joint of
    /// a chain (a toe, a head top); without those, any leaf.
    RemoveLeaf(usize),
    /// Every `n`-th frame kept (frame time times `n`).
    FrameRate(usize),
    /// Every rotation perturbed by up to this many degrees (seeded).
    Noise { degrees: f64, seed: u64 },
}

impl Transform {
    pub fn name(&self) -> &'static str {
        match self {
            Transform::Rename => "rename",
            Transform::Scale(_) => "scale",
            Transform::Heading { .. } => "heading",
            Transform::EulerOrders => "euler_orders",
            Transform::InsertJoint(_) => "insert_joint",
            Transform::RemoveLeaf(_) => "remove_leaf",
            Transform::FrameRate(_) => "frame_rate",
            Transform::Noise { .. } => "noise",
        }
    }
}

/// Removes node `gone` (a leaf) and its channels.
fn remove_node(t: &mut Locals, gone: usize) {
    let n = t.nodes.len();
    let keep: Vec<usize> = (0..n).filter(|&i| i != gone).collect();
    let mut remap = vec![usize::MAX; n];
    for (ni, &i) in keep.iter().enumerate() {
        remap[i] = ni;
    }
    t.nodes = keep
        .iter()
        .map(|&i| {
            let mut node = t.nodes[i].clone();
            node.parent = node.parent.map(|p| remap[p]);
            node
        })
        .collect();
    for f in &mut t.frames {
        *f = keep.iter().map(|&i| f[i]).collect();
    }
}

/// A small seeded generator (SplitMix64), so variants are reproducible.
#[derive(Clone, Debug)]
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Rng {
        Rng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// The result of a transform: the new clip and, for each frame of the new
/// clip, the frame of the original it shows.
pub struct Variant {
    pub bvh: Bvh,
    pub source_frame: Vec<usize>,
}

/// Applies one transform. `up` is the file's up axis (for `Heading`).
pub fn apply(b: &Bvh, up: DVec3, tr: &Transform) -> Variant {
    let mut t = decode(b);
    let mut source_frame: Vec<usize> = (0..t.frames.len()).collect();
    match tr {
        Transform::Rename => rename(&mut t),
        Transform::Scale(s) => scale(&mut t, *s),
        Transform::Heading { degrees, shift } => heading(&mut t, up, *degrees, *shift),
        Transform::EulerOrders => euler_orders(&mut t),
        Transform::InsertJoint(k) => insert_joint(&mut t, *k),
        Transform::RemoveLeaf(k) => remove_leaf(&mut t, *k),
        Transform::FrameRate(step) => source_frame = frame_rate(&mut t, *step),
        Transform::Noise { degrees, seed } => noise(&mut t, *degrees, *seed),
    }
    Variant {
        bvh: encode(t),
        source_frame,
    }
}

/// New names that say nothing.
fn rename(t: &mut Locals) {
    for (i, n) in t.nodes.iter_mut().enumerate() {
        if !n.end_site {
            n.name = format!(
                "bone{:03}_{:x}",
                i,
                (i as u64).wrapping_mul(2654435761) % 4096
            );
        }
    }
}

/// Every length times `s`.
fn scale(t: &mut Locals, s: f64) {
    for n in &mut t.nodes {
        n.offset = (DVec3::from_array(n.offset) * s).to_array();
    }
    for f in &mut t.frames {
        for l in f.iter_mut() {
            l.t *= s;
        }
    }
}

/// The whole motion turned about `up` and shifted on the floor.
fn heading(t: &mut Locals, up: DVec3, degrees: f64, shift: [f64; 2]) {
    let q = DQuat::from_axis_angle(up, degrees.to_radians());
    // Two floor directions perpendicular to up.
    let e1 = if up.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let e1 = (e1 - up * e1.dot(up)).normalize();
    let e2 = up.cross(e1);
    let d = e1 * shift[0] + e2 * shift[1];
    let roots: Vec<usize> = (0..t.nodes.len())
        .filter(|&i| t.nodes[i].parent.is_none())
        .collect();
    for &r in &roots {
        let n = &mut t.nodes[r];
        if !n.channels.iter().any(|c| !c.is_rotation()) {
            n.channels.splice(
                0..0,
                [Channel::Xposition, Channel::Yposition, Channel::Zposition],
            );
        }
        if rotation_order(n).is_none() {
            n.channels.retain(|c| !c.is_rotation());
            n.channels.extend([2, 0, 1].map(rot_channel));
        }
    }
    for f in &mut t.frames {
        for &r in &roots {
            f[r].r = q * f[r].r;
            f[r].t = q * f[r].t + d;
        }
    }
}

/// Every joint's rotation channels in another Euler order.
fn euler_orders(t: &mut Locals) {
    for n in t.nodes.iter_mut().filter(|n| !n.end_site) {
        if let Some(o) = rotation_order(n) {
            // A cyclic shift and a swap: every order maps to another.
            let new = [o[2], o[1], o[0]];
            let new = if new == o { [o[1], o[2], o[0]] } else { new };
            let mut k = 0;
            for c in n.channels.iter_mut() {
                if c.is_rotation() {
                    *c = rot_channel(new[k]);
                    k += 1;
                }
            }
        }
    }
}

/// A joint inserted half way along the `k`-th bone.
fn insert_joint(t: &mut Locals, k: usize) {
    let targets: Vec<usize> = (0..t.nodes.len())
        .filter(|&i| t.nodes[i].parent.is_some() && !t.nodes[i].end_site)
        .collect();
    if !targets.is_empty() {
        let j = targets[k % targets.len()];
        let parent = t.nodes[j].parent;
        let half = DVec3::from_array(t.nodes[j].offset) * 0.5;
        let new = t.nodes.len();
        t.nodes.push(Node {
            name: format!("{}_mid", t.nodes[j].name),
            parent,
            offset: half.to_array(),
            channels: vec![Channel::Zrotation, Channel::Xrotation, Channel::Yrotation],
            first_channel: 0,
            end_site: false,
            line: 0,
        });
        t.nodes[j].parent = Some(new);
        t.nodes[j].offset = half.to_array();
        let has_pos = t.nodes[j].channels.iter().any(|c| !c.is_rotation());
        for f in &mut t.frames {
            let tj = f[j].t;
            f.push(Local {
                t: if has_pos { tj * 0.5 } else { half },
                r: DQuat::IDENTITY,
            });
            f[j].t = if has_pos { tj * 0.5 } else { half };
        }
    }
}

/// A leaf joint removed (side leaves first; the first whose removal
/// leaves an analysable humanoid).
fn remove_leaf(t: &mut Locals, k: usize) {
    let n = t.nodes.len();
    let mut child_count = vec![0usize; n];
    for node in &t.nodes {
        if let Some(p) = node.parent {
            child_count[p] += 1;
        }
    }
    let leaf = |i: usize| child_count[i] == 0 && t.nodes[i].parent.is_some();
    let side: Vec<usize> = (0..n)
        .filter(|&i| leaf(i) && t.nodes[i].parent.is_some_and(|p| child_count[p] >= 2))
        .collect();
    // A chain's last joint (the chain gets shorter but stays).
    let chain_ends: Vec<usize> = (0..n)
        .filter(|&i| {
            leaf(i)
                && t.nodes[i]
                    .parent
                    .is_some_and(|p| child_count[p] == 1 && t.nodes[p].parent.is_some())
        })
        .collect();
    // Side leaves first, then chain ends, then any leaf; each class
    // from its k-th member on.
    let mut leaves: Vec<usize> = Vec::new();
    let any: Vec<usize> = (0..n).filter(|&i| leaf(i)).collect();
    for class in [side, chain_ends, any] {
        for r in 0..class.len() {
            let c = class[(k + r) % class.len()];
            if !leaves.contains(&c) {
                leaves.push(c);
            }
        }
    }
    // The first candidate whose removal leaves an analysable
    // humanoid (a head that is a single leaf joint is a side leaf
    // of the chest, but removing it removes the head).
    for (r, &gone) in leaves.iter().enumerate() {
        let mut trial = t.clone();
        remove_node(&mut trial, gone);
        let ok =
            crate::clip::Clip::from_bvh(encode(trial.clone()), std::path::Path::new("")).is_ok();
        if ok || r + 1 == leaves.len() {
            *t = trial;
            break;
        }
    }
}

/// Every `step`-th frame; returns the frames kept.
fn frame_rate(t: &mut Locals, step: usize) -> Vec<usize> {
    let step = step.max(1);
    let kept: Vec<usize> = (0..t.frames.len()).step_by(step).collect();
    t.frames = kept.iter().map(|&i| t.frames[i].clone()).collect();
    t.frame_time *= step as f64;
    kept
}

/// Every rotation turned by up to `degrees` about a random axis.
fn noise(t: &mut Locals, degrees: f64, seed: u64) {
    let mut rng = Rng::new(seed);
    let has_rot: Vec<bool> = t
        .nodes
        .iter()
        .map(|n| n.channels.iter().any(|c| c.is_rotation()))
        .collect();
    for f in &mut t.frames {
        for (i, l) in f.iter_mut().enumerate() {
            if !has_rot[i] {
                continue;
            }
            let ax = DVec3::new(
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
                rng.range(-1.0, 1.0),
            )
            .normalize_or(DVec3::X);
            let ang = rng.range(-degrees, degrees).to_radians();
            l.r *= DQuat::from_axis_angle(ax, ang);
        }
    }
}
