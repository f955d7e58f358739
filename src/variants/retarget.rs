//! Retargeting by joint names, for the evaluation only: the motion of one
//! real file played on the skeleton of another real file of another rig
//! family, the way animation tools move a capture onto a character (each
//! limb bone of the target turned to point where the matching bone of the
//! source points; hip and shoulder lines matched; connector, face, finger,
//! twist and helper bones carried rigidly by their parents). The result is
//! a cross-family pair whose answer is known: frame `f` of the retargeted
//! clip shows frame `f` of the source.
//!
//! The product never uses joint names to decide anything; this module does,
//! because building the test data is not the thing being tested. Bones that
//! no name maps (a spine of other curvature, collars at another height, a
//! hip connector that points up) keep the target rig's own geometry, which
//! is what makes the pair a test of the descriptor rather than of the
//! retargeting.

use crate::format::bvh::{Bvh, Channel, Hierarchy};
use crate::kinematics::locals::{Local, Locals, decode, encode, world};
use crate::skeleton::name_side;
use glam::{DMat3, DQuat, DVec3};

/// The joints of a rig found by their names (`[left, right]` pairs).
#[derive(Clone, Debug, PartialEq)]
pub struct RigMap {
    pub pelvis: usize,
    pub hips: [usize; 2],
    pub knees: [usize; 2],
    pub ankles: [usize; 2],
    pub shoulders: [usize; 2],
    pub elbows: [usize; 2],
    pub wrists: [usize; 2],
    /// Where the neck and the arms meet (their lowest common ancestor).
    pub chest: usize,
    /// The first neck joint (the skull joint when the rig has no neck).
    pub neck_base: usize,
    /// The joint named `head`.
    pub skull: usize,
}

/// A joint name without namespace, side marker, digits and case:
/// `mixamorig:LeftUpLeg` -> `upleg`, `upperleg01.L` -> `upperleg`,
/// `lShldr` -> `shldr`, `Shoulder_L` -> `shoulder`.
pub fn name_core(name: &str) -> String {
    let base = name.rsplit(':').next().unwrap_or(name);
    let mut s = base.trim_start_matches('_').to_ascii_lowercase();
    for suffix in ["_l", ".l", "-l", "_r", ".r", "-r"] {
        if let Some(t) = s.strip_suffix(suffix) {
            s = t.to_string();
        }
    }
    s = s.replace("left", "").replace("right", "");
    let first_two: Vec<char> = base.trim_start_matches('_').chars().take(2).collect();
    let side_prefix = matches!(first_two.as_slice(), [c, d] if (*c == 'l' || *c == 'r' || *c == 'L' || *c == 'R') && d.is_ascii_uppercase())
        || [
            "lhip",
            "rhip",
            "lknee",
            "rknee",
            "lfoot",
            "rfoot",
            "lhand",
            "rhand",
            "lshoulder",
            "rshoulder",
            "lelbow",
            "relbow",
            "lcollar",
            "rcollar",
            "lfemur",
            "rfemur",
            "ltibia",
            "rtibia",
            "lhumerus",
            "rhumerus",
            "lradius",
            "rradius",
            "lclavicle",
            "rclavicle",
            "lbuttock",
            "rbuttock",
            "lwrist",
            "rwrist",
            "ltoes",
            "rtoes",
            "lthumb",
            "rthumb",
            "lfingers",
            "rfingers",
        ]
        .iter()
        .any(|p| s.starts_with(p));
    if side_prefix && s.len() > 1 {
        s.remove(0);
    }
    s.trim_end_matches(|c: char| c.is_ascii_digit()).to_string()
}

fn depth(h: &Hierarchy, mut i: usize) -> usize {
    let mut d = 0;
    while let Some(p) = h.nodes[i].parent {
        d += 1;
        i = p;
    }
    d
}

fn is_ancestor(h: &Hierarchy, a: usize, mut b: usize) -> bool {
    loop {
        if a == b {
            return true;
        }
        match h.nodes[b].parent {
            Some(p) => b = p,
            None => return false,
        }
    }
}

fn lca(h: &Hierarchy, a: usize, b: usize) -> usize {
    let mut x = a;
    loop {
        if is_ancestor(h, x, b) {
            return x;
        }
        match h.nodes[x].parent {
            Some(p) => x = p,
            None => return x,
        }
    }
}

/// The nodes on the tree path from ancestor `a` down to `b` (both
/// included), or `None` when `a` is not an ancestor of `b`.
fn down_path(h: &Hierarchy, a: usize, b: usize) -> Option<Vec<usize>> {
    let mut path = vec![b];
    let mut v = b;
    while v != a {
        v = h.nodes[v].parent?;
        path.push(v);
    }
    path.reverse();
    Some(path)
}

impl RigMap {
    /// Finds the joints by name. Each role takes the joint nearest the root
    /// among those whose [`name_core`] is in its first category that has
    /// any (`upleg`/`thigh`/`upperleg`/`femur` before `hip`, for example),
    /// below the previous joint of its chain.
    pub fn by_names(h: &Hierarchy) -> Result<RigMap, String> {
        let joints: Vec<(usize, String, Option<bool>)> = h
            .nodes
            .iter()
            .enumerate()
            .filter(|(_, n)| !n.end_site)
            .map(|(i, n)| (i, name_core(&n.name), name_side(&n.name)))
            .collect();
        let find = |cats: &[&[&str]], left: Option<bool>, below: Option<usize>| -> Option<usize> {
            for cat in cats {
                let best = joints
                    .iter()
                    .filter(|(i, core, side)| {
                        *side == left
                            && cat.contains(&core.as_str())
                            && below.is_none_or(|b| is_ancestor(h, b, *i) && b != *i)
                    })
                    .min_by_key(|(i, _, _)| (depth(h, *i), *i));
                if let Some((i, _, _)) = best {
                    return Some(*i);
                }
            }
            None
        };
        let mut out = [[0usize; 2]; 6];
        for (s, left) in [(0, true), (1, false)] {
            let side = Some(left);
            let need = |v: Option<usize>, what: &str| {
                v.ok_or_else(|| {
                    format!(
                        "no {what} joint on the {} side",
                        if left { "left" } else { "right" }
                    )
                })
            };
            let hip = need(
                find(
                    &[&["upleg", "thigh", "upperleg", "femur"], &["hip"]],
                    side,
                    None,
                ),
                "hip",
            )?;
            let knee = need(
                find(
                    &[
                        &["knee", "shin", "lowerleg", "lowleg", "tibia", "calf"],
                        &["leg"],
                    ],
                    side,
                    Some(hip),
                ),
                "knee",
            )?;
            let ankle = need(find(&[&["ankle"], &["foot"]], side, Some(knee)), "ankle")?;
            let shoulder = need(
                find(
                    &[
                        &["upperarm", "uparm", "humerus", "shldr"],
                        &["arm"],
                        &["shoulder"],
                    ],
                    side,
                    None,
                ),
                "shoulder",
            )?;
            let elbow = need(
                find(
                    &[&["elbow", "forearm", "lowerarm", "lowarm", "radius"]],
                    side,
                    Some(shoulder),
                ),
                "elbow",
            )?;
            let wrist = need(find(&[&["wrist"], &["hand"]], side, Some(elbow)), "wrist")?;
            for (k, v) in [hip, knee, ankle, shoulder, elbow, wrist]
                .into_iter()
                .enumerate()
            {
                out[k][s] = v;
            }
        }
        // The joint named head, else the deepest neck joint.
        let skull = joints
            .iter()
            .filter(|(_, c, side)| side.is_none() && c == "head")
            .min_by_key(|(i, _, _)| depth(h, *i))
            .or_else(|| {
                joints
                    .iter()
                    .filter(|(_, c, side)| side.is_none() && c.contains("neck"))
                    .max_by_key(|(i, _, _)| depth(h, *i))
            })
            .map(|j| j.0)
            .ok_or("no joint named head or neck")?;
        let mut neck_base = joints
            .iter()
            .filter(|(i, c, side)| {
                side.is_none() && c.contains("neck") && is_ancestor(h, *i, skull)
            })
            .min_by_key(|(i, _, _)| depth(h, *i))
            .map_or(skull, |j| j.0);
        // A neck joint at its parent's place (a zero OFFSET) is not where
        // the neck starts: its child on the way to the skull is.
        while neck_base != skull && h.nodes[neck_base].offset.iter().all(|&x| x == 0.0) {
            match down_path(h, neck_base, skull).and_then(|p| p.get(1).copied()) {
                Some(next) => neck_base = next,
                None => break,
            }
        }
        let pelvis = lca(h, out[0][0], out[0][1]);
        let chest = lca(h, lca(h, out[3][0], out[3][1]), neck_base);
        if !is_ancestor(h, pelvis, chest) {
            return Err("the arms and neck do not hang above the legs' common joint".into());
        }
        Ok(RigMap {
            pelvis,
            hips: out[0],
            knees: out[1],
            ankles: out[2],
            shoulders: out[3],
            elbows: out[4],
            wrists: out[5],
            chest,
            neck_base,
            skull,
        })
    }
}

/// The rotation taking direction `from` onto direction `to` by the
/// smallest angle (identity for zero vectors).
pub fn swing(from: DVec3, to: DVec3) -> DQuat {
    match (from.try_normalize(), to.try_normalize()) {
        (Some(a), Some(b)) => DQuat::from_rotation_arc(a, b),
        _ => DQuat::IDENTITY,
    }
}

/// The rotation taking `a` onto `da` exactly and `b` as near `db` as
/// possible (two-vector frame match).
pub fn frame_match(a: DVec3, b: DVec3, da: DVec3, db: DVec3) -> DQuat {
    let frame = |p: DVec3, q: DVec3| -> Option<DMat3> {
        let x = p.try_normalize()?;
        let z = x.cross(q).try_normalize()?;
        Some(DMat3::from_cols(x, z.cross(x), z))
    };
    match (frame(a, b), frame(da, db)) {
        (Some(f), Some(g)) => DQuat::from_mat3(&(g * f.transpose())).normalize(),
        _ => swing(a, da),
    }
}

/// The left and right clavicles' starts: the first joints of the paths from
/// the chest to the shoulders that stand apart in `pos` (CMU rigs start
/// both clavicles at the chest's place, the ASF-named ones at the neck's),
/// else the shoulders.
fn collar_starts(h: &Hierarchy, m: &RigMap, pos: &[DVec3]) -> (usize, usize) {
    let path =
        |k: usize| down_path(h, m.chest, m.shoulders[k]).unwrap_or_else(|| vec![m.shoulders[k]]);
    let (l, r) = (path(0), path(1));
    let apart = 1e-6 * pos[m.shoulders[0]].distance(pos[m.shoulders[1]]);
    (1..l.len().min(r.len()))
        .map(|k| (l[k], r[k]))
        .find(|&(a, b)| pos[a].distance(pos[b]) > apart)
        .unwrap_or((m.shoulders[0], m.shoulders[1]))
}

/// A point at arc fraction `u` (0..=1) along a polyline.
fn along(points: &[DVec3], u: f64) -> DVec3 {
    let total: f64 = points.windows(2).map(|w| w[0].distance(w[1])).sum();
    if points.len() < 2 || total <= 0.0 {
        return points[0];
    }
    let target = u.clamp(0.0, 1.0) * total;
    let mut acc = 0.0;
    for w in points.windows(2) {
        let d = w[0].distance(w[1]);
        if acc + d >= target && d > 0.0 {
            return w[0].lerp(w[1], (target - acc) / d);
        }
        acc += d;
    }
    *points.last().expect("non-empty")
}

/// Arc fractions of each point of a polyline.
fn fractions(points: &[DVec3]) -> Vec<f64> {
    let mut acc = vec![0.0];
    for w in points.windows(2) {
        acc.push(acc.last().expect("non-empty") + w[0].distance(w[1]));
    }
    let total = *acc.last().expect("non-empty");
    acc.iter()
        .map(|a| if total > 0.0 { a / total } else { 0.0 })
        .collect()
}

/// The mean position of the descendants of `j` (the hand or foot end a
/// wrist or ankle is aimed at), or `None` without descendants.
fn distal_centroid(h: &Hierarchy, j: usize, pos: &[DVec3]) -> Option<DVec3> {
    let mut below = vec![false; h.nodes.len()];
    below[j] = true;
    let (mut sum, mut n) = (DVec3::ZERO, 0usize);
    for (i, node) in h.nodes.iter().enumerate() {
        if let Some(p) = node.parent
            && below[p]
        {
            below[i] = true;
            sum += pos[i];
            n += 1;
        }
    }
    (n > 0 && (sum / n as f64).distance(pos[j]) > 1e-9).then(|| sum / n as f64)
}

/// A direction of the source, in a frame.
#[derive(Clone, Debug)]
enum Want {
    /// From source joint `a` to source joint `b`.
    Joints(usize, usize),
    /// Along a chain of source joints, between two arc fractions.
    Curve(Vec<usize>, f64, f64),
    /// From a source joint to the mean of its descendants.
    Distal(usize),
}

impl Want {
    fn dir(&self, h: &Hierarchy, p: &[DVec3]) -> DVec3 {
        match self {
            Want::Joints(a, b) => p[*b] - p[*a],
            Want::Curve(chain, u0, u1) => {
                let pts: Vec<DVec3> = chain.iter().map(|&i| p[i]).collect();
                along(&pts, *u1) - along(&pts, *u0)
            }
            Want::Distal(j) => distal_centroid(h, *j, p).unwrap_or(p[*j]) - p[*j],
        }
    }
}

/// How one target joint is turned in every frame.
#[derive(Clone, Debug)]
enum Turn {
    /// So that the rest vector `rest` (from the joint to what it is aimed
    /// with) points along the wanted direction, by the smallest swing from
    /// its parent's orientation.
    Aim { rest: DVec3, want: Want },
    /// Rest vectors `a` and `b` onto the wanted directions (the hips' and
    /// chest's frame: up the spine and along the hip or shoulder line).
    Frame {
        a: DVec3,
        b: DVec3,
        want_a: Want,
        want_b: Want,
    },
}

/// The motion of `source` on the skeleton of `target` (its first frame is
/// taken as the rest of each bone's translation). `source_up` and
/// `target_up` are the rotations from each file's axes to +Y up (the
/// analysis's `to_canonical`).
pub fn retarget(
    source: &Bvh,
    source_map: &RigMap,
    source_up: DQuat,
    target: &Bvh,
    target_map: &RigMap,
    target_up: DQuat,
) -> Bvh {
    let src = decode(source);
    let tgt = decode(target);
    let (sh, th) = (&source.hierarchy, &target.hierarchy);
    let (s, t) = (source_map, target_map);
    // The target's rest: frame-0 translations, every rotation identity (its
    // local frames are then the world frame).
    let rest_locals: Vec<Local> = tgt.frames[0]
        .iter()
        .map(|l| Local {
            t: l.t,
            r: DQuat::IDENTITY,
        })
        .collect();
    let rest: Vec<DVec3> = world(&tgt.nodes, &rest_locals)
        .iter()
        .map(|w| w.1)
        .collect();
    let to_target = target_up.inverse() * source_up;
    let leg = |p: &[DVec3], m: &RigMap| {
        (0..2)
            .map(|k| p[m.hips[k]].distance(p[m.knees[k]]) + p[m.knees[k]].distance(p[m.ankles[k]]))
            .sum::<f64>()
    };
    let src0: Vec<DVec3> = world(&src.nodes, &src.frames[0])
        .iter()
        .map(|w| w.1)
        .collect();
    let scale = leg(&rest, t) / leg(&src0, s).max(1e-12);

    let chain =
        |h: &Hierarchy, a: usize, b: usize| down_path(h, a, b).unwrap_or_else(|| vec![a, b]);
    let mut turns: Vec<(usize, Turn)> = Vec::new();
    // Spine and neck: each target joint of the chain aimed along the
    // source curve between the same arc fractions; the hips and the chest
    // are frames (they carry the legs and the arms).
    let spine_s = chain(sh, s.pelvis, s.neck_base);
    let spine_t = chain(th, t.pelvis, t.neck_base);
    let neck_s = chain(sh, s.neck_base, s.skull);
    let neck_t = chain(th, t.neck_base, t.skull);
    for (ct, cs) in [(&spine_t, &spine_s), (&neck_t, &neck_s)] {
        let fr = fractions(&ct.iter().map(|&i| rest[i]).collect::<Vec<_>>());
        for k in 0..ct.len().saturating_sub(1) {
            let j = ct[k];
            if j == t.pelvis {
                continue;
            }
            let want = Want::Curve(cs.clone(), fr[k], fr[k + 1]);
            let turn = if j == t.chest {
                // Across the chest: the line between the arms' first joints
                // (fixed in the chest's frame, whatever the rest pose does
                // with the clavicles).
                let (tl, tr) = collar_starts(th, t, &rest);
                let (sl, sr) = collar_starts(sh, s, &src0);
                Turn::Frame {
                    a: rest[ct[k + 1]] - rest[j],
                    b: rest[tl] - rest[tr],
                    want_a: want,
                    want_b: Want::Joints(sr, sl),
                }
            } else {
                Turn::Aim {
                    rest: rest[ct[k + 1]] - rest[j],
                    want,
                }
            };
            turns.push((j, turn));
        }
    }
    let mid = |p: &[DVec3], a: [usize; 2]| 0.5 * (p[a[0]] + p[a[1]]);
    // The hips: up the first spine bone (its rest offset is anatomical even
    // in rigs whose rest pose lays the limbs along one axis) and along the
    // hip line.
    // (The first spine joint away from the hips: CMU rigs start the spine
    // with a joint at the hips' place.)
    let first_spine = {
        let fr = fractions(&spine_t.iter().map(|&i| rest[i]).collect::<Vec<_>>());
        let k = (1..spine_t.len())
            .find(|&k| rest[spine_t[k]].distance(rest[t.pelvis]) > 1e-9 * leg(&rest, t))
            .unwrap_or(spine_t.len() - 1);
        (spine_t[k], fr[k])
    };
    turns.push((
        t.pelvis,
        Turn::Frame {
            a: rest[first_spine.0] - rest[t.pelvis],
            b: rest[t.hips[0]] - rest[t.hips[1]],
            want_a: Want::Curve(spine_s.clone(), 0.0, first_spine.1),
            want_b: Want::Joints(s.hips[1], s.hips[0]),
        },
    ));
    for k in 0..2 {
        // A collar (the joints between the chest and the shoulder) aimed
        // like the source's (from its first collar joint, else the chest).
        let collar_t = chain(th, t.chest, t.shoulders[k]);
        if collar_t.len() > 2 {
            let collar_s = chain(sh, s.chest, s.shoulders[k]);
            let start = if collar_s.len() > 2 {
                collar_s[1]
            } else {
                s.chest
            };
            turns.push((
                collar_t[1],
                Turn::Aim {
                    rest: rest[t.shoulders[k]] - rest[collar_t[1]],
                    want: Want::Joints(start, s.shoulders[k]),
                },
            ));
        }
        for (tj, tn, sj, sn) in [
            (t.shoulders[k], t.elbows[k], s.shoulders[k], s.elbows[k]),
            (t.elbows[k], t.wrists[k], s.elbows[k], s.wrists[k]),
            (t.hips[k], t.knees[k], s.hips[k], s.knees[k]),
            (t.knees[k], t.ankles[k], s.knees[k], s.ankles[k]),
        ] {
            turns.push((
                tj,
                Turn::Aim {
                    rest: rest[tn] - rest[tj],
                    want: Want::Joints(sj, sn),
                },
            ));
        }
        for (tj, sj) in [(t.wrists[k], s.wrists[k]), (t.ankles[k], s.ankles[k])] {
            if let (Some(end), Some(_)) = (
                distal_centroid(th, tj, &rest),
                distal_centroid(sh, sj, &src0),
            ) {
                turns.push((
                    tj,
                    Turn::Aim {
                        rest: end - rest[tj],
                        want: Want::Distal(sj),
                    },
                ));
            }
        }
    }
    turns.sort_by_key(|x| x.0);
    turns.dedup_by_key(|x| x.0);

    let root = (0..tgt.nodes.len())
        .find(|&i| tgt.nodes[i].parent.is_none() && is_ancestor(th, i, t.pelvis))
        .unwrap_or(0);
    let hip_mid_rest = mid(&rest, t.hips);
    let mut frames = Vec::with_capacity(src.frames.len());
    for sf in &src.frames {
        let sw: Vec<DVec3> = world(&src.nodes, sf)
            .iter()
            .map(|w| to_target * w.1)
            .collect();
        let mut w = vec![DQuat::IDENTITY; tgt.nodes.len()];
        let mut frame: Vec<Local> = tgt.frames[0].clone();
        for i in 0..tgt.nodes.len() {
            let parent_w = tgt.nodes[i].parent.map_or(DQuat::IDENTITY, |p| w[p]);
            w[i] = match turns.binary_search_by_key(&i, |x| x.0) {
                Ok(k) => match &turns[k].1 {
                    Turn::Aim { rest, want } => {
                        swing(parent_w * *rest, want.dir(sh, &sw)) * parent_w
                    }
                    Turn::Frame {
                        a,
                        b,
                        want_a,
                        want_b,
                    } => frame_match(*a, *b, want_a.dir(sh, &sw), want_b.dir(sh, &sw)),
                },
                Err(_) => parent_w,
            };
            frame[i].r = parent_w.inverse() * w[i];
        }
        // The hips' midpoint at the source's, scaled; the pelvis'
        // ancestors keep identity rotations, so the root moves by the
        // pelvis' displacement.
        let pelvis_pos = scale * mid(&sw, s.hips) - w[t.pelvis] * (hip_mid_rest - rest[t.pelvis]);
        frame[root].t = tgt.frames[0][root].t + (pelvis_pos - rest[t.pelvis]);
        frames.push(frame);
    }
    let mut nodes = tgt.nodes.clone();
    let r = &mut nodes[root];
    if !r.channels.iter().any(|c| !c.is_rotation()) {
        r.channels.splice(
            0..0,
            [Channel::Xposition, Channel::Yposition, Channel::Zposition],
        );
    }
    encode(Locals {
        nodes,
        frames,
        frame_time: src.frame_time,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn name_cores() {
        for (n, want) in [
            ("mixamorig:LeftUpLeg", "upleg"),
            ("upperleg01.L", "upperleg"),
            ("lShldr", "shldr"),
            ("Shoulder_L", "shoulder"),
            ("LHipJoint", "hipjoint"),
            ("lhip", "hip"),
            ("RightHandIndex1", "handindex"),
            ("lfemur", "femur"),
            ("Hips", "hips"),
            ("LeftArm", "arm"),
        ] {
            assert_eq!(name_core(n), want, "{n}");
        }
    }

    #[test]
    fn frame_match_takes_both_vectors() {
        let q = DQuat::from_euler(glam::EulerRot::ZXY, 0.4, -1.1, 2.0);
        let (a, b) = (DVec3::new(0.2, 1.0, 0.1), DVec3::new(1.0, -0.1, 0.3));
        let r = frame_match(a, b, q * a, q * b);
        assert!(r.abs_diff_eq(q, 1e-9) || r.abs_diff_eq(-q, 1e-9));
    }
}
