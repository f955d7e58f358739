//! Sampled world transforms of a node tree (what the glTF and FBX readers
//! produce) turned into the [`Bvh`] the rest of posedb reads.
//!
//! Each joint's OFFSET is its rest-pose position relative to its parent, in
//! world axes, and its rotation channels hold its world rotation relative
//! to the rest pose (`W' = W R_rest^-1`), the way DCC tools export BVH: all
//! channels zero is the rest pose, and forward kinematics puts every joint
//! where the source's own evaluation put it. A joint whose translation
//! relative to its parent changes (animated translation or scale) gets
//! position channels, so positions stay exact whatever the scale does;
//! rotations are taken from each world matrix with its scale removed.

use super::bvh::{Bvh, Channel, Node};
use crate::kinematics::locals::{Local, Locals, encode, from_world};
use glam::{DMat4, DQuat, DVec3};
use std::collections::HashSet;

/// A node tree and its world transforms: at rest and in each frame.
pub struct Sampled {
    pub names: Vec<String>,
    /// Parents come before their children.
    pub parents: Vec<Option<usize>>,
    /// End Sites: leaves that only say where their parent's bone ends
    /// (no channels).
    pub tips: Vec<bool>,
    pub rest: Vec<DMat4>,
    /// `frames[f][j]`: joint `j`'s world matrix in frame `f`.
    pub frames: Vec<Vec<DMat4>>,
    pub frame_time: f64,
}

/// A translation that moves by less than this share of the skeleton's
/// extent over the frames is constant (float noise of the source's own
/// matrix products is ~1e-7).
const CONSTANT_TRANSLATION: f64 = 1e-5;

fn rotation_and_position(m: &DMat4) -> (DQuat, DVec3) {
    let (_, r, t) = m.to_scale_rotation_translation();
    let r = if r.is_finite() && r.length_squared() > 0.0 {
        r.normalize()
    } else {
        DQuat::IDENTITY
    };
    (r, t)
}

/// Joint names as BVH can hold them: no whitespace (it separates tokens),
/// no braces, not empty, unique.
pub fn bvh_names(names: &[String]) -> Vec<String> {
    let mut seen: HashSet<String> = HashSet::new();
    names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let mut s: String = n
                .chars()
                .filter(|c| *c != '{' && *c != '}' && !c.is_control())
                .map(|c| if c.is_whitespace() { '_' } else { c })
                .collect();
            if s.is_empty() {
                s = format!("joint{i}");
            }
            let mut end = s.len().min(super::bvh::MAX_NAME_LEN - 8);
            while !s.is_char_boundary(end) {
                end -= 1;
            }
            s.truncate(end);
            let mut name = s.clone();
            let mut k = 2;
            while !seen.insert(name.clone()) {
                name = format!("{s}_{k}");
                k += 1;
            }
            name
        })
        .collect()
}

/// The clip as a BVH (see the module doc).
pub fn to_bvh(s: &Sampled) -> Bvh {
    let n = s.names.len();
    let names = bvh_names(&s.names);
    let rest: Vec<(DQuat, DVec3)> = s.rest.iter().map(rotation_and_position).collect();
    let offsets: Vec<DVec3> = (0..n)
        .map(|j| match s.parents[j] {
            None => rest[j].1,
            Some(p) => rest[j].1 - rest[p].1,
        })
        .collect();
    // World rotations relative to the rest pose, and positions.
    let world: Vec<Vec<(DQuat, DVec3)>> = s
        .frames
        .iter()
        .map(|f| {
            f.iter()
                .zip(&rest)
                .map(|(m, (rr, _))| {
                    let (r, t) = rotation_and_position(m);
                    ((r * rr.inverse()).normalize(), t)
                })
                .collect()
        })
        .collect();
    let extent = rest
        .iter()
        .map(|(_, p)| (p - rest[0].1).length())
        .fold(0.0f64, f64::max)
        .max(f64::MIN_POSITIVE);
    let mut nodes: Vec<Node> = (0..n)
        .map(|j| Node {
            name: names[j].clone(),
            parent: s.parents[j],
            offset: offsets[j].to_array(),
            channels: if s.tips[j] {
                Vec::new()
            } else {
                vec![Channel::Zrotation, Channel::Yrotation, Channel::Xrotation]
            },
            first_channel: 0,
            end_site: s.tips[j],
            line: 0,
        })
        .collect();
    let mut frames: Vec<Vec<Local>> = Vec::with_capacity(world.len());
    let mut moves = vec![false; n];
    moves[0] = true;
    for w in &world {
        let placeholder: Vec<Node> = nodes.clone();
        let locals = from_world(&placeholder, w);
        for j in 1..n {
            if (locals[j].t - offsets[j]).length() > CONSTANT_TRANSLATION * extent {
                moves[j] = true;
            }
        }
        frames.push(locals);
    }
    for (j, node) in nodes.iter_mut().enumerate() {
        if moves[j] && !node.end_site {
            node.channels = vec![
                Channel::Xposition,
                Channel::Yposition,
                Channel::Zposition,
                Channel::Zrotation,
                Channel::Yrotation,
                Channel::Xrotation,
            ];
        } else {
            // Constant: the OFFSET carries it.
            for f in frames.iter_mut() {
                f[j].t = offsets[j];
            }
        }
    }
    encode(Locals {
        nodes,
        frames,
        frame_time: s.frame_time,
    })
}

/// The joints of a node tree, parents first, each with its parent's
/// position among them (its nearest ancestor that is a joint). Several
/// tops are joined under their lowest common ancestor node (made a joint),
/// or, with none, the largest tree is kept. `parent_of` is over all nodes;
/// it must be a forest (no cycles).
pub fn joint_tree(
    parent_of: &[Option<usize>],
    is_joint: &mut [bool],
) -> Vec<(usize, Option<usize>)> {
    let n = parent_of.len();
    let ancestors = |mut i: usize| {
        let mut v = vec![i];
        while let Some(p) = parent_of[i] {
            if v.len() > n {
                break;
            }
            v.push(p);
            i = p;
        }
        v
    };
    let joint_parent =
        |is_joint: &[bool], i: usize| ancestors(i).into_iter().skip(1).find(|&a| is_joint[a]);
    let tops: Vec<usize> = (0..n)
        .filter(|&i| is_joint[i] && joint_parent(is_joint, i).is_none())
        .collect();
    if tops.len() > 1 {
        let first = ancestors(tops[0]);
        let common = first
            .iter()
            .copied()
            .find(|a| tops[1..].iter().all(|&t| ancestors(t).contains(a)));
        match common {
            Some(c) => is_joint[c] = true,
            None => {
                let size = |t: usize| {
                    (0..n)
                        .filter(|&i| is_joint[i] && ancestors(i).contains(&t))
                        .count()
                };
                let keep = *tops.iter().max_by_key(|&&t| size(t)).expect("two tops");
                for (i, j) in is_joint.iter_mut().enumerate() {
                    if *j && !ancestors(i).contains(&keep) {
                        *j = false;
                    }
                }
            }
        }
    }
    let parent: Vec<Option<usize>> = (0..n)
        .map(|i| {
            if is_joint[i] {
                joint_parent(is_joint, i)
            } else {
                None
            }
        })
        .collect();
    let mut children = vec![Vec::new(); n];
    for (i, p) in parent.iter().enumerate() {
        if let Some(p) = *p {
            children[p].push(i);
        }
    }
    let mut order = Vec::new();
    let mut stack: Vec<usize> = (0..n)
        .filter(|&i| is_joint[i] && parent[i].is_none())
        .collect();
    while let Some(i) = stack.pop() {
        order.push(i);
        stack.extend(children[i].iter().rev());
    }
    let mut pos = vec![usize::MAX; n];
    for (k, &i) in order.iter().enumerate() {
        pos[i] = k;
    }
    order
        .iter()
        .map(|&i| (i, parent[i].map(|p| pos[p])))
        .collect()
}

/// Sample times for keys between `start` and `end` seconds at `fps`.
pub fn sample_times(start: f64, end: f64, fps: f64) -> Vec<f64> {
    let frames = ((end - start) * fps + 1e-6).floor().max(0.0) as usize + 1;
    (0..frames).map(|k| start + k as f64 / fps).collect()
}

/// The key rate of a set of key times, when regular: every interval within
/// 1% of the median one, and 10 to 1000 per second; else `None`.
pub fn regular_rate(times: &[Vec<f64>]) -> Option<f64> {
    let mut steps: Vec<f64> = times
        .iter()
        .flat_map(|t| t.windows(2).map(|w| w[1] - w[0]))
        .filter(|d| *d > 1e-9)
        .collect();
    if steps.is_empty() {
        return None;
    }
    steps.sort_by(f64::total_cmp);
    let median = steps[steps.len() / 2];
    let regular = steps.iter().all(|d| (d - median).abs() <= 0.01 * median)
        // Every channel's keys on the same grid (a channel with two keys
        // spanning the clip is regular with itself, not with the others).
        && times.iter().all(|t| {
            t.first().is_none_or(|&t0| {
                let k = (t0 - times[0][0]) / median;
                (k - k.round()).abs() < 0.01
            })
        });
    // Keys sparser than 10 per second are a curve's control points, not a
    // frame rate: sampled at the fallback rate instead.
    (regular && (1e-3..=0.1).contains(&median)).then(|| {
        // Rates are whole or near it (29.97): rounded to 1/1000.
        (1.0 / median * 1000.0).round() / 1000.0
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Kinematics;

    #[test]
    fn forward_kinematics_of_the_bvh_gives_the_world_positions() {
        // Three joints; the middle one scaled by 2 (its child's position
        // doubles), rotated, translated in frame 1.
        let tr = |t: [f64; 3], r: DQuat, s: f64| {
            DMat4::from_scale_rotation_translation(DVec3::splat(s), r, DVec3::from(t))
        };
        let local = |f: usize| {
            let a = tr([0.0, 1.0, 0.0], DQuat::from_rotation_y(0.3 * f as f64), 1.0);
            let b = tr(
                [0.0, 1.0 + f as f64, 0.0],
                DQuat::from_rotation_x(0.5) * DQuat::from_rotation_z(0.2 * f as f64),
                2.0,
            );
            let c = tr([0.0, 0.5, 0.0], DQuat::from_rotation_z(0.7), 1.0);
            let wa = a;
            let wb = wa * b;
            let wc = wb * c;
            vec![wa, wb, wc]
        };
        let s = Sampled {
            names: vec!["a".into(), "b b".into(), "{c}".into()],
            parents: vec![None, Some(0), Some(1)],
            tips: vec![false; 3],
            rest: local(0),
            frames: vec![local(0), local(1), local(2)],
            frame_time: 1.0 / 30.0,
        };
        let bvh = to_bvh(&s);
        assert_eq!(
            bvh.hierarchy
                .nodes
                .iter()
                .map(|n| n.name.as_str())
                .collect::<Vec<_>>(),
            ["a", "b_b", "c"]
        );
        let kin = Kinematics::new(&bvh.hierarchy);
        let mut p = Vec::new();
        for (f, frame) in s.frames.iter().enumerate() {
            kin.positions(bvh.motion.frame(f), &mut p);
            for (j, m) in frame.iter().enumerate() {
                let want = m.w_axis.truncate();
                assert!(
                    (p[j].as_dvec3() - want).length() < 1e-4,
                    "frame {f} joint {j}: {:?} vs {want:?}",
                    p[j]
                );
            }
        }
        // The moving translation of `b` needs position channels; `c`'s is
        // constant (its parent's scale is constant).
        assert_eq!(bvh.hierarchy.nodes[1].channels.len(), 6);
        assert_eq!(bvh.hierarchy.nodes[2].channels.len(), 3);
    }

    #[test]
    fn key_rates_are_found_only_when_regular() {
        let grid = |n: usize, dt: f64| (0..n).map(|k| k as f64 * dt).collect::<Vec<_>>();
        assert_eq!(regular_rate(&[grid(10, 1.0 / 24.0)]), Some(24.0));
        assert_eq!(regular_rate(&[vec![0.0, 0.1, 0.5]]), None);
        assert_eq!(
            regular_rate(&[grid(10, 1.0 / 30.0), vec![0.0, 0.3]]),
            None,
            "a sparse channel is not the key rate"
        );
        assert_eq!(sample_times(0.0, 1.0, 30.0).len(), 31);
    }
}
