//! Channel values <-> per-node local transforms, in `f64`: the other
//! direction of the convention in [`crate::kinematics`], for code that
//! writes frames (the ASF/AMC reader, the glTF and FBX readers, the exact
//! transforms of `variants`).
//!
//! A node's local transform is a translation `t` (its OFFSET, or its
//! position channels' values) and a rotation `r`; for rotation channels
//! listed `A B C`, `r = R_A(a) R_B(b) R_C(c)` (intrinsic, file order), as in
//! forward kinematics. [`encode`] writes a rotation back as the Euler angles
//! of each node's own channel order (`glam`'s `EulerRot::ABC`, which is the
//! same product), so `decode(encode(x))` gives back `x` up to rounding.

use crate::format::bvh::{Bvh, Channel, Hierarchy, Motion, Node};
use glam::{DQuat, DVec3, EulerRot};

/// One node's local transform in one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Local {
    pub t: DVec3,
    pub r: DQuat,
}

impl Local {
    pub const IDENTITY: Local = Local {
        t: DVec3::ZERO,
        r: DQuat::IDENTITY,
    };
}

/// A clip as nodes and per-frame local transforms.
#[derive(Clone, Debug)]
pub struct Locals {
    pub nodes: Vec<Node>,
    /// `frames[f][i]`: node `i` in frame `f`.
    pub frames: Vec<Vec<Local>>,
    pub frame_time: f64,
}

/// The unit vector of axis `i` (0 = X, 1 = Y, 2 = Z), in `f64`.
pub fn axis_dvec(i: usize) -> DVec3 {
    crate::kinematics::axis_vec(i).as_dvec3()
}

/// `R_A(a) R_B(b) ...` for `(axis, radians)` in file order (the BVH
/// convention, in `f64`).
pub fn euler_rotation_f64(axes_and_radians: impl IntoIterator<Item = (usize, f64)>) -> DQuat {
    axes_and_radians
        .into_iter()
        .fold(DQuat::IDENTITY, |q, (a, t)| {
            q * DQuat::from_axis_angle(axis_dvec(a), t)
        })
}

/// glam's intrinsic Euler order for rotation channels listed in `order`.
pub fn euler_of(order: [usize; 3]) -> EulerRot {
    match order {
        [0, 1, 2] => EulerRot::XYZ,
        [0, 2, 1] => EulerRot::XZY,
        [1, 0, 2] => EulerRot::YXZ,
        [1, 2, 0] => EulerRot::YZX,
        [2, 0, 1] => EulerRot::ZXY,
        _ => EulerRot::ZYX,
    }
}

/// The axes of a node's rotation channels, if it has exactly three.
pub fn rotation_order(n: &Node) -> Option<[usize; 3]> {
    let r: Vec<usize> = n
        .channels
        .iter()
        .filter(|c| c.is_rotation())
        .map(|c| c.axis())
        .collect();
    (r.len() == 3).then(|| [r[0], r[1], r[2]])
}

/// The rotation channel about axis `a`.
pub fn rot_channel(a: usize) -> Channel {
    [Channel::Xrotation, Channel::Yrotation, Channel::Zrotation][a]
}

/// Makes every node with any rotation channel carry three (`ZXY` when it
/// had fewer), so any rotation can be encoded.
pub fn full_rotations(nodes: &mut [Node]) {
    for n in nodes.iter_mut().filter(|n| !n.end_site) {
        if rotation_order(n).is_none() && n.channels.iter().any(|c| c.is_rotation()) {
            n.channels.retain(|c| !c.is_rotation());
            n.channels.extend([2, 0, 1].map(rot_channel));
        }
    }
}

/// Decodes every frame. Position channels that forward kinematics ignores
/// (world positions written by some exporters) are dropped, so a change of
/// the locals cannot turn them into something else; nodes with fewer than
/// three rotation channels get three ([`full_rotations`]).
pub fn decode(b: &Bvh) -> Locals {
    let m = &b.motion;
    let ignored = crate::kinematics::Kinematics::for_motion(&b.hierarchy, m)
        .ignored_position_channels()
        .to_vec();
    let frames = (0..m.frame_count)
        .map(|f| {
            let v = m.frame(f);
            b.hierarchy
                .nodes
                .iter()
                .enumerate()
                .map(|(i, n)| {
                    let mut t = DVec3::from_array(n.offset);
                    let mut rot = Vec::with_capacity(3);
                    for (k, c) in n.channels.iter().enumerate() {
                        let x = v[n.first_channel + k] as f64;
                        if c.is_rotation() {
                            rot.push((c.axis(), x.to_radians()));
                        } else if !ignored.contains(&i) {
                            t[c.axis()] = x;
                        }
                    }
                    Local {
                        t,
                        r: euler_rotation_f64(rot),
                    }
                })
                .collect()
        })
        .collect();
    let mut nodes = b.hierarchy.nodes.clone();
    for &i in &ignored {
        nodes[i].channels.retain(|c| c.is_rotation());
    }
    full_rotations(&mut nodes);
    Locals {
        nodes,
        frames,
        frame_time: m.frame_time,
    }
}

/// The nodes in depth-first order, parents first, children in list order
/// (the order of a BVH file); any parent order in `nodes` is accepted.
pub fn depth_first(nodes: &[Node]) -> Vec<usize> {
    let n = nodes.len();
    let mut children = vec![Vec::new(); n];
    for (i, node) in nodes.iter().enumerate() {
        if let Some(p) = node.parent {
            children[p].push(i);
        }
    }
    let mut order = Vec::with_capacity(n);
    let mut stack: Vec<usize> = (0..n)
        .filter(|&i| nodes[i].parent.is_none())
        .rev()
        .collect();
    while let Some(i) = stack.pop() {
        order.push(i);
        stack.extend(children[i].iter().rev());
    }
    order
}

/// A file from per-node local transforms: each node's position channels
/// get `t`, its rotation channels the Euler angles of `r` in its own order.
/// Nodes are written depth-first with parents first (the order a BVH file
/// has) and channel offsets recomputed. Nodes with rotation channels must
/// have three of them ([`full_rotations`]).
pub fn encode(t: Locals) -> Bvh {
    let n = t.nodes.len();
    let order = depth_first(&t.nodes);
    let mut new_index = vec![0usize; n];
    for (k, &i) in order.iter().enumerate() {
        new_index[i] = k;
    }
    let mut nodes: Vec<Node> = Vec::with_capacity(n);
    let mut channel_count = 0;
    for &i in &order {
        let mut node = t.nodes[i].clone();
        node.parent = node.parent.map(|p| new_index[p]);
        node.first_channel = channel_count;
        channel_count += node.channels.len();
        nodes.push(node);
    }
    let mut values = Vec::with_capacity(t.frames.len() * channel_count);
    for frame in &t.frames {
        for &i in &order {
            let node = &t.nodes[i];
            let l = frame[i];
            let angles = rotation_order(node).map(|o| {
                let (a, b, c) = l.r.to_euler(euler_of(o));
                [a, b, c]
            });
            let mut rot_k = 0;
            for c in &node.channels {
                if c.is_rotation() {
                    let v = angles.map_or(0.0, |a| a[rot_k].to_degrees());
                    rot_k += 1;
                    values.push(v as f32);
                } else {
                    values.push(l.t[c.axis()] as f32);
                }
            }
        }
    }
    Bvh {
        hierarchy: Hierarchy {
            nodes,
            channel_count,
        },
        motion: Motion {
            frame_count: t.frames.len(),
            frame_time: t.frame_time,
            stride: channel_count,
            values,
        },
    }
}

/// Global rotation and position of every node in one frame of `locals`
/// (forward kinematics in `f64`: `W = W_parent r`, `P = P_parent + W_parent t`).
pub fn world(nodes: &[Node], frame: &[Local]) -> Vec<(DQuat, DVec3)> {
    let mut out: Vec<(DQuat, DVec3)> = Vec::with_capacity(nodes.len());
    for (n, l) in nodes.iter().zip(frame) {
        out.push(match n.parent {
            None => (l.r, l.t),
            Some(p) => {
                let (wp, pp) = out[p];
                (wp * l.r, pp + wp * l.t)
            }
        });
    }
    out
}

/// The local transforms that give the world rotations and positions
/// `world` (indexed like `nodes`, parents first): the inverse of [`world`].
pub fn from_world(nodes: &[Node], world: &[(DQuat, DVec3)]) -> Vec<Local> {
    nodes
        .iter()
        .zip(world)
        .map(|(n, &(w, p))| match n.parent {
            None => Local { t: p, r: w },
            Some(par) => {
                let (wp, pp) = world[par];
                let inv = wp.inverse();
                Local {
                    t: inv * (p - pp),
                    r: inv * w,
                }
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn f64_convention_equals_the_f32_one() {
        for order in [[0, 1, 2], [2, 0, 1], [1, 2, 0], [2, 1, 0]] {
            let deg = [33.0f32, -71.0, 140.0];
            let q32 = crate::kinematics::euler_rotation(order.iter().copied().zip(deg));
            let q64 = euler_rotation_f64(
                order
                    .iter()
                    .copied()
                    .zip(deg.map(|d| (d as f64).to_radians())),
            );
            assert!(q64.as_quat().abs_diff_eq(q32, 1e-5) || q64.as_quat().abs_diff_eq(-q32, 1e-5));
            // And glam's intrinsic Euler of the same order writes it back.
            let (a, b, c) = q64.to_euler(euler_of(order));
            let back = euler_rotation_f64([(order[0], a), (order[1], b), (order[2], c)]);
            assert!(back.abs_diff_eq(q64, 1e-9) || back.abs_diff_eq(-q64, 1e-9));
        }
    }

    #[test]
    fn encode_then_decode_gives_the_same_positions() {
        let path =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cmu_12_01_walk.bvh");
        let b = crate::format::read_motion(&path).unwrap();
        let again = encode(decode(&b));
        let (k1, k2) = (
            crate::kinematics::Kinematics::new(&b.hierarchy),
            crate::kinematics::Kinematics::new(&again.hierarchy),
        );
        let (mut p1, mut p2) = (Vec::new(), Vec::new());
        for f in (0..b.motion.frame_count).step_by(37) {
            k1.positions(b.motion.frame(f), &mut p1);
            k2.positions(again.motion.frame(f), &mut p2);
            for (a, c) in p1.iter().zip(&p2) {
                assert!(a.distance(*c) < 1e-3, "frame {f}: {a} vs {c}");
            }
        }
    }
}
