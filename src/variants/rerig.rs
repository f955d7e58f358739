//! Re-rig transforms: the same world pose on a skeleton built the way
//! another rig family builds it (hip connectors up or down, collars higher
//! or lower, another spine or neck, face bones, twist bones, other End Site
//! lengths, an A-pose rest, a prop, IK helpers, a tail, hip joints placed by
//! another solver). The frames show the same pose as the original's, frame
//! for frame, so the answer of a query is known.
//!
//! Each transform lists the new rig's nodes with how their world rotation
//! and position follow the original's ([`Rot`], [`Pos`]); every frame's
//! world transforms of the new rig are computed from the original's and
//! turned back into channels ([`crate::kinematics::locals::from_world`]).
//! A node whose translation from its parent moves (a spine joint on a new
//! curve) gets position channels, as 6-channel rigs have; every other
//! node's OFFSET is its translation.
//!
//! Every original joint that the new rig keeps is turned as it was (the
//! A-pose rest aside, whose arm frames turn by a constant) and, but for
//! [`Rerig::Collars`] and [`Rerig::HipLine`], where it was: the world pose
//! is exact. Collars are rigid, so the arm below a moved clavicle start
//! moves with the clavicle's end by what the clavicle turns in the frame (a
//! few millimetres); the arm's bones keep their directions. The hip line's
//! turn moves each leg with its thigh's start; the leg's bones keep their
//! directions, and the hip line is the one direction of the pose that
//! changes.

use crate::clip::Clip;
use crate::format::bvh::{Bvh, Channel, Node};
use crate::kinematics::locals::{Local, Locals, decode, encode, from_world, world};
use crate::skeleton::Group;
use glam::{DQuat, DVec3};

/// One re-rig transform.
#[derive(Clone, Debug, PartialEq)]
pub enum Rerig {
    /// A connector joint between the pelvis and each leg, above (`up`, as
    /// MakeHuman and Daz rigs have) or below the pelvis (as CMU's).
    HipConnectors { up: bool },
    /// The clavicles start higher or lower on the chest.
    Collars { higher: bool },
    /// The joints between pelvis and chest replaced by `count` (1 to 5) on
    /// a curve bent forward by `bend` (a share of the spine's length).
    SpineJoints { count: usize, bend: f64 },
    /// The joints between chest and skull replaced by `count` (1 to 3).
    NeckJoints { count: usize },
    /// A jaw, two eyes and four face bones under the skull.
    FaceBones,
    /// Twist joints half-way along the upper arms, forearms, thighs and
    /// shanks, carrying half the roll of the bone below: inside the chain
    /// (`in_chain`) or as leaves beside it (Unreal's style).
    TwistBones { in_chain: bool },
    /// Every End Site's offset scaled: the limbs' by one factor, the others'
    /// by another, each in 0.3..3 (seeded; rigs are symmetric).
    EndSites { seed: u64 },
    /// The arms' rest turned 45 degrees (T-pose to A-pose, or the other way
    /// for rigs whose rest arms hang down); rotations compensate.
    APose,
    /// A rigid prop (two joints and an End Site) under a wrist (`side` 0
    /// left, 1 right), `length` times the body size, held across the hand.
    Prop { side: usize, length: f64 },
    /// IK helper bones from the root to the wrists and ankles, moving with
    /// them (position channels, as game rigs export).
    IkTargets,
    /// A tail of four joints from the pelvis, 0.4 times the body size.
    Tail,
    /// A loincloth: two chains of two joints and an End Site hanging from
    /// the pelvis, one in front and one behind, each `length` times the
    /// body size (the Blender barbarian's are about 0.25: as long as its
    /// stubby arms, half its legs), rigid with the pelvis; with `swings`,
    /// each piece's lower joints move with a thigh instead (front with the
    /// left, back with the right), as cloth that follows the legs.
    Loincloth { length: f64, swings: bool },
    /// The thighs' starts placed by another solver: the line between them
    /// turned about the up axis through their midpoint, by `degrees` in
    /// every frame, plus `stride` degrees times how far the left knee is
    /// ahead of the right (a fifth of the body size or more counting as
    /// one; the pelvis turns with the stride, and solvers tell that turn
    /// apart from the thighs' swing differently). The legs' bones keep
    /// their world rotations and move with their starts. Two rigs of one
    /// capture put the same pose's hip lines 10 to 30 degrees apart (the
    /// far queries' misses in issue 16); nothing else of the pose changes.
    HipLine { degrees: f64, stride: f64 },
}

impl Rerig {
    pub fn name(&self) -> &'static str {
        match self {
            Rerig::HipConnectors { up: true } => "hip_connectors_up",
            Rerig::HipConnectors { up: false } => "hip_connectors_down",
            Rerig::Collars { higher: true } => "collars_higher",
            Rerig::Collars { higher: false } => "collars_lower",
            Rerig::SpineJoints { .. } => "spine_joints",
            Rerig::NeckJoints { .. } => "neck_joints",
            Rerig::FaceBones => "face_bones",
            Rerig::TwistBones { in_chain: true } => "twist_bones_in_chain",
            Rerig::TwistBones { in_chain: false } => "twist_bones_beside",
            Rerig::EndSites { .. } => "end_site_lengths",
            Rerig::APose => "a_pose_rest",
            Rerig::Prop { .. } => "prop_under_wrist",
            Rerig::IkTargets => "ik_targets",
            Rerig::Tail => "tail",
            Rerig::Loincloth { .. } => "loincloth",
            Rerig::HipLine { stride, .. } if *stride == 0.0 => "hip_line_turned",
            Rerig::HipLine { .. } => "hip_line_with_stride",
        }
    }
}

/// How a new node's world rotation follows the original's.
#[derive(Clone, Debug)]
enum Rot {
    /// A constant world rotation.
    Fixed(DQuat),
    /// `W' = W_orig q` (q constant).
    Of(usize, DQuat),
    /// `W' = W_orig twist`, the twist about `axis` (in `orig`'s frame) by
    /// `share` of the roll of `child`'s local rotation about that axis.
    Twist {
        orig: usize,
        axis: DVec3,
        child: usize,
        share: f64,
    },
    /// Turned from its new parent's orientation by the smallest swing that
    /// points it at the new node `next` (its first-frame direction fixing
    /// the rest).
    AimAt { next: usize },
}

/// How a new node's world position follows the original's.
#[derive(Clone, Debug)]
enum Pos {
    /// An original node's position.
    Orig(usize),
    /// `P_orig + W_orig v`: rigid with an original node.
    Rigid(usize, DVec3),
    /// An original node's position dropped onto the floor (the plane of
    /// the file's up axis through the origin): a root that follows the
    /// character (root motion).
    Floor(usize, DVec3),
    /// `length` from the new node `from` toward original node `toward`.
    Reach {
        from: usize,
        toward: usize,
        length: f64,
    },
    /// An original node's position moved with a new node `anchor` (by the
    /// anchor's displacement from original node `anchor_orig`).
    Follow {
        orig: usize,
        anchor: usize,
        anchor_orig: usize,
    },
    /// At arc fraction `u` of the polyline through original nodes `chain`,
    /// plus `W_host v`.
    Along {
        chain: Vec<usize>,
        u: f64,
        host: usize,
        v: DVec3,
    },
    /// An original node's position turned about `axis` through the
    /// midpoint of original nodes `about` by `angles[frame]` (radians).
    TurnedAbout {
        orig: usize,
        about: [usize; 2],
        axis: DVec3,
        angles: Vec<f64>,
    },
}

struct Spec {
    node: Node,
    rot: Rot,
    pos: Pos,
}

fn new_node(name: String, parent: usize, end_site: bool) -> Node {
    Node {
        name,
        parent: Some(parent),
        offset: [0.0; 3],
        channels: if end_site {
            Vec::new()
        } else {
            vec![Channel::Zrotation, Channel::Xrotation, Channel::Yrotation]
        },
        first_channel: 0,
        end_site,
        line: 0,
    }
}

/// The re-rigging of one clip: the original's locals and world frames, and
/// the new rig being specified (starting as the original).
struct Builder<'a> {
    clip: &'a Clip,
    orig: Locals,
    world: Vec<Vec<(DQuat, DVec3)>>,
    specs: Vec<Spec>,
}

/// Swing-twist: the angle of `q`'s twist about unit `axis`.
fn twist_angle(q: DQuat, axis: DVec3) -> f64 {
    let v = DVec3::new(q.x, q.y, q.z);
    let p = axis * v.dot(axis);
    2.0 * p.dot(axis).atan2(q.w)
}

/// A point at arc fraction `u` of a polyline.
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
    *points.last().expect("points")
}

impl<'a> Builder<'a> {
    fn new(clip: &'a Clip) -> Builder<'a> {
        let orig = decode(&clip.bvh);
        let world = orig.frames.iter().map(|f| world(&orig.nodes, f)).collect();
        let specs = orig
            .nodes
            .iter()
            .enumerate()
            .map(|(i, n)| Spec {
                node: n.clone(),
                rot: Rot::Of(i, DQuat::IDENTITY),
                pos: Pos::Orig(i),
            })
            .collect();
        Builder {
            clip,
            orig,
            world,
            specs,
        }
    }

    fn size(&self) -> f64 {
        self.clip.analysis.size as f64
    }

    /// A file-axis vector in node `i`'s frame in the first frame.
    fn local_dir(&self, i: usize, v: DVec3) -> DVec3 {
        self.world[0][i].0.inverse() * v
    }

    /// The file's up axis.
    fn up(&self) -> DVec3 {
        self.clip.analysis.up.vec().as_dvec3()
    }

    /// The facing direction in the first frame (file axes).
    fn forward(&self) -> DVec3 {
        self.clip.analysis.facing.as_dvec3().normalize_or(DVec3::Z)
    }

    fn push(&mut self, node: Node, rot: Rot, pos: Pos) -> usize {
        self.specs.push(Spec { node, rot, pos });
        self.specs.len() - 1
    }

    /// The children of a spec node.
    fn children(&self, p: usize) -> Vec<usize> {
        (0..self.specs.len())
            .filter(|&i| self.specs[i].node.parent == Some(p))
            .collect()
    }

    /// The original tree path between two nodes (`from` an ancestor).
    fn down_path(&self, from: usize, to: usize) -> Vec<usize> {
        let mut p = vec![to];
        let mut v = to;
        while v != from {
            match self.orig.nodes[v].parent {
                Some(q) => {
                    v = q;
                    p.push(v);
                }
                None => break,
            }
        }
        p.reverse();
        p
    }

    /// Replaces the original joints strictly between `a` and `b` (a an
    /// ancestor of b) by `count` joints on the curve through the originals,
    /// bent by `bend` times the chain's length along `bulge` (file axes,
    /// taken in `a`'s frame at the first frame). What hung from a removed
    /// joint hangs from the new joint nearest it along the chain, in place.
    fn rechain(&mut self, a: usize, b: usize, count: usize, bend: f64, bulge: DVec3, name: &str) {
        let path = self.down_path(a, b);
        if path.len() < 2 || path[0] != a {
            return;
        }
        let inner: Vec<usize> = path[1..path.len() - 1].to_vec();
        let pts: Vec<DVec3> = path.iter().map(|&i| self.world[0][i].1).collect();
        let mut arc = vec![0.0];
        for w in pts.windows(2) {
            arc.push(arc.last().expect("arc") + w[0].distance(w[1]));
        }
        let length = *arc.last().expect("arc");
        let bulge_local = self.local_dir(a, bulge).normalize_or_zero();
        let mut parent = a;
        let mut made = Vec::new();
        for k in 1..=count {
            let u = k as f64 / (count + 1) as f64;
            let v = bulge_local * bend * length * (std::f64::consts::PI * u).sin();
            let id = self.push(
                new_node(format!("{name}{k}"), parent, false),
                Rot::Of(a, DQuat::IDENTITY),
                Pos::Along {
                    chain: path.clone(),
                    u,
                    host: a,
                    v,
                },
            );
            made.push((id, u));
            parent = id;
        }
        // Each new joint points at the next (the last at `b`).
        for k in 0..made.len() {
            let next = made.get(k + 1).map_or(b, |m| m.0);
            self.specs[made[k].0].rot = Rot::AimAt { next };
        }
        self.specs[b].node.parent = Some(parent);
        // Side branches of the removed joints move to the nearest new one.
        for (j, &x) in inner.iter().enumerate() {
            let ux = if length > 0.0 {
                arc[j + 1] / length
            } else {
                0.5
            };
            let host = made
                .iter()
                .min_by(|p, q| (p.1 - ux).abs().total_cmp(&(q.1 - ux).abs()))
                .map_or(a, |m| m.0);
            for c in self.children(x) {
                self.specs[c].node.parent = Some(host);
            }
        }
        for &x in &inner {
            self.specs[x].node.parent = Some(usize::MAX);
        }
    }

    fn apply(&mut self, t: &Rerig) {
        let an = &self.clip.analysis;
        let size = self.size();
        let up = self.up();
        let fwd = self.forward();
        let left = up.cross(fwd).normalize_or_zero();
        match t {
            Rerig::HipConnectors { up: upward } => {
                let pelvis = an.pelvis;
                for g in [Group::LeftLeg, Group::RightLeg] {
                    let c1 = an.chains[g.index()][1];
                    let hip = an.landmarks.hips[g.index()];
                    let lat = self.world[0][hip].1 - self.world[0][pelvis].1;
                    let lat = lat - up * lat.dot(up);
                    let v = 0.8 * lat + up * (if *upward { 0.05 } else { -0.05 }) * size;
                    let name = format!("{}_connector", self.specs[c1].node.name);
                    let v_local = self.local_dir(pelvis, v);
                    let id = self.push(
                        new_node(name, pelvis, false),
                        Rot::Of(pelvis, DQuat::IDENTITY),
                        Pos::Rigid(pelvis, v_local),
                    );
                    self.specs[c1].node.parent = Some(id);
                }
            }
            Rerig::Collars { higher } => {
                let chest = an.chest;
                for g in [Group::LeftArm, Group::RightArm] {
                    let chain = &an.chains[g.index()];
                    let c1 = chain[1];
                    let shoulder = an.landmarks.shoulders[g.index() - 2];
                    let to_shoulder = self.down_path(c1, shoulder);
                    if c1 == shoulder || to_shoulder[0] != c1 {
                        continue; // no clavicle
                    }
                    // The clavicle starts higher or lower on the chest and
                    // points at the shoulder; being rigid, it keeps its first
                    // frame's length, so the arm below moves with its end by
                    // what the clavicle turns (a few millimetres): every
                    // bone of the arm keeps its direction.
                    let shift =
                        self.local_dir(chest, up * if *higher { 0.04 } else { -0.04 } * size);
                    let w0 = self.world[0][chest];
                    let start = w0.0.inverse() * (self.world[0][c1].1 - w0.1) + shift;
                    self.specs[c1].pos = Pos::Rigid(chest, start);
                    let next = to_shoulder.get(1).copied().unwrap_or(shoulder);
                    self.specs[c1].rot = Rot::AimAt { next };
                    let length = (w0.1 + w0.0 * start).distance(self.world[0][next].1);
                    self.specs[next].pos = Pos::Reach {
                        from: c1,
                        toward: next,
                        length,
                    };
                    self.follow_below(next);
                }
            }
            Rerig::SpineJoints { count, bend } => {
                self.rechain(an.pelvis, an.chest, *count, *bend, fwd, "spine_re");
            }
            Rerig::NeckJoints { count } => {
                let neck_base = an.chains[Group::Head.index()][1];
                let skull = an.landmarks.skull;
                if neck_base != skull {
                    self.rechain(an.chest, skull, *count, 0.05, fwd, "neck_re");
                }
            }
            Rerig::FaceBones => {
                let skull = an.landmarks.skull;
                let h = 0.05 * size;
                let inv = self.world[0][skull].0.inverse();
                let l = move |v: DVec3| inv * v;
                let jaw = self.push(
                    new_node("jaw".into(), skull, false),
                    Rot::Of(skull, DQuat::IDENTITY),
                    Pos::Rigid(skull, l(fwd * 0.2 * h - up * 0.3 * h)),
                );
                self.push(
                    new_node("chin".into(), jaw, true),
                    Rot::Of(skull, DQuat::IDENTITY),
                    Pos::Rigid(skull, l(fwd * 1.0 * h - up * 0.9 * h)),
                );
                for (name, v) in [
                    ("eye_l", fwd * 0.8 * h + up * 0.6 * h + left * 0.3 * h),
                    ("eye_r", fwd * 0.8 * h + up * 0.6 * h - left * 0.3 * h),
                    ("brow_l", fwd * 0.9 * h + up * 0.9 * h + left * 0.35 * h),
                    ("brow_r", fwd * 0.9 * h + up * 0.9 * h - left * 0.35 * h),
                    ("cheek_l", fwd * 0.8 * h + up * 0.2 * h + left * 0.45 * h),
                    ("cheek_r", fwd * 0.8 * h + up * 0.2 * h - left * 0.45 * h),
                ] {
                    let j = self.push(
                        new_node(name.into(), skull, false),
                        Rot::Of(skull, DQuat::IDENTITY),
                        Pos::Rigid(skull, l(v)),
                    );
                    self.push(
                        new_node(format!("{name} End"), j, true),
                        Rot::Of(skull, DQuat::IDENTITY),
                        Pos::Rigid(skull, l(v * 1.15)),
                    );
                }
            }
            Rerig::TwistBones { in_chain } => {
                let l = &an.landmarks;
                let bones: Vec<(usize, usize)> = (0..2)
                    .flat_map(|k| {
                        [
                            (l.shoulders[k], l.elbows[k]),
                            (l.elbows[k], l.wrists[k]),
                            (l.hips[k], l.knees[k]),
                            (l.knees[k], l.ankles[k]),
                        ]
                    })
                    .collect();
                for (a, b) in bones {
                    let path = self.down_path(a, b);
                    if path.len() < 2 {
                        continue;
                    }
                    // The joint just before b on the chain carries b.
                    let before = path[path.len() - 2];
                    let (wb, pb) = self.world[0][before];
                    let v = wb.inverse() * (self.world[0][b].1 - pb);
                    let axis = v.normalize_or(DVec3::X);
                    let name = format!("{}_twist", self.specs[before].node.name);
                    // Half-way along the bone in every frame (the bone's
                    // translation may move: Perception Neuron writes one).
                    let id = self.push(
                        new_node(name.clone(), before, false),
                        Rot::Twist {
                            orig: before,
                            axis,
                            child: b,
                            share: 0.5,
                        },
                        Pos::Along {
                            chain: vec![before, b],
                            u: 0.5,
                            host: before,
                            v: DVec3::ZERO,
                        },
                    );
                    if *in_chain {
                        self.specs[b].node.parent = Some(id);
                    } else {
                        self.push(
                            new_node(format!("{name} End"), id, true),
                            Rot::Of(before, DQuat::IDENTITY),
                            Pos::Along {
                                chain: vec![before, b],
                                u: 0.55,
                                host: before,
                                v: DVec3::ZERO,
                            },
                        );
                    }
                }
            }
            Rerig::EndSites { seed } => {
                // Rigs are symmetric: one factor for every End Site of the
                // limbs, one for the rest (head, tail), each in 0.3..3.
                let mut rng = super::Rng::new(*seed);
                let mut factor = || rng.range(0.3f64.ln(), 3f64.ln()).exp();
                let (limbs, rest) = (factor(), factor());
                for i in 0..self.orig.nodes.len() {
                    if !self.orig.nodes[i].end_site {
                        continue;
                    }
                    let Some(p) = self.orig.nodes[i].parent else {
                        continue;
                    };
                    let f = match an.groups[i] {
                        Group::Spine | Group::Head => rest,
                        _ => limbs,
                    };
                    let t = self.orig.frames[0][i].t;
                    self.specs[i].pos = Pos::Rigid(p, t * f);
                }
            }
            Rerig::APose => {
                for k in 0..2 {
                    let sh = an.landmarks.shoulders[k];
                    let el = an.landmarks.elbows[k];
                    // The rest pose: every rotation identity, local = world.
                    let rest = self.rest();
                    let dir = (rest[el] - rest[sh]).normalize_or(DVec3::X);
                    let down = -up;
                    let axis = dir.cross(down).normalize_or(fwd);
                    // Toward down when the rest arm is within 45 degrees of
                    // horizontal, else toward it.
                    let angle = if dir.dot(down) < 45f64.to_radians().cos() {
                        45f64.to_radians()
                    } else {
                        -45f64.to_radians()
                    };
                    let q = DQuat::from_axis_angle(axis, angle).inverse();
                    let subtree = self.subtree(sh);
                    for i in subtree {
                        if let Rot::Of(o, _) = self.specs[i].rot {
                            self.specs[i].rot = Rot::Of(o, q);
                        }
                    }
                }
            }
            Rerig::Prop { side, length } => {
                let wrist = an.landmarks.wrists[(*side).min(1)];
                let hand = an.landmarks.hands[(*side).min(1)].first().copied();
                let (ww, pw) = self.world[0][wrist];
                let axis = hand.map_or(DVec3::X, |h| {
                    (ww.inverse() * (self.world[0][h].1 - pw)).normalize_or(DVec3::X)
                });
                let across = axis.any_orthonormal_vector();
                let len = length * size;
                // Gripped in the palm: past the wrist and off the hand's
                // axis (a weapon bone in game rigs), not on the hand's bone.
                let grip = axis * 0.03 * size + axis.cross(across) * 0.015 * size;
                let p1 = self.push(
                    new_node("Prop1".into(), wrist, false),
                    Rot::Of(wrist, DQuat::IDENTITY),
                    Pos::Rigid(wrist, grip),
                );
                let p2 = self.push(
                    new_node("Prop2".into(), p1, false),
                    Rot::Of(wrist, DQuat::IDENTITY),
                    Pos::Rigid(wrist, grip + across * 0.5 * len),
                );
                self.push(
                    new_node("Prop2 End".into(), p2, true),
                    Rot::Of(wrist, DQuat::IDENTITY),
                    Pos::Rigid(wrist, grip + across * len),
                );
            }
            Rerig::IkTargets => {
                // A root on the floor under the old one, following it (root
                // motion), carrying IK targets at the wrists and ankles.
                let old_root = (0..self.orig.nodes.len())
                    .find(|&i| self.orig.nodes[i].parent.is_none())
                    .unwrap_or(0);
                let mut root = new_node("root".into(), 0, false);
                root.parent = None;
                root.channels.splice(
                    0..0,
                    [Channel::Xposition, Channel::Yposition, Channel::Zposition],
                );
                let root = self.push(root, Rot::Fixed(DQuat::IDENTITY), Pos::Floor(old_root, up));
                self.specs[old_root].node.parent = Some(root);
                let l = &an.landmarks;
                for (name, j) in [
                    ("ik_hand_l", l.wrists[0]),
                    ("ik_hand_r", l.wrists[1]),
                    ("ik_foot_l", l.ankles[0]),
                    ("ik_foot_r", l.ankles[1]),
                ] {
                    let id = self.push(
                        new_node(name.into(), root, false),
                        Rot::Of(j, DQuat::IDENTITY),
                        Pos::Orig(j),
                    );
                    self.push(
                        new_node(format!("{name} End"), id, true),
                        Rot::Of(j, DQuat::IDENTITY),
                        Pos::Rigid(j, DVec3::ZERO),
                    );
                }
            }
            Rerig::HipLine { degrees, stride } => {
                let hips = an.landmarks.hips;
                let knees = an.landmarks.knees;
                let pelvis = an.pelvis;
                // The pelvis's forward in each frame, flat on the floor.
                let fwd_local = self.local_dir(pelvis, fwd);
                let angles: Vec<f64> = self
                    .world
                    .iter()
                    .map(|w| {
                        let f = w[pelvis].0 * fwd_local;
                        let f = (f - up * f.dot(up)).normalize_or(fwd);
                        let ahead = (w[knees[0]].1 - w[knees[1]].1).dot(f) / (0.2 * size);
                        (degrees + stride * ahead.clamp(-1.0, 1.0)).to_radians()
                    })
                    .collect();
                for k in 0..2 {
                    let hip = hips[k];
                    self.specs[hip].pos = Pos::TurnedAbout {
                        orig: hip,
                        about: hips,
                        axis: up,
                        angles: angles.clone(),
                    };
                    self.follow_below(hip);
                }
            }
            Rerig::Loincloth { length, swings } => {
                let pelvis = an.pelvis;
                let p0 = self.world[0][pelvis].1;
                for (thigh, (name, side)) in [("cloth_front", fwd), ("cloth_back", -fwd)]
                    .into_iter()
                    .enumerate()
                {
                    // Hanging down from the pelvis's front or back, a little
                    // away from the body.
                    let start = side * 0.05 * size;
                    let step = (-up + side * 0.15).normalize() * 0.5 * length * size;
                    // Where the piece's node `k` is (its first on the
                    // pelvis), rigid with the pelvis or the thigh.
                    let place = |r: &Self, k: usize| {
                        let a = if *swings && k > 0 {
                            an.landmarks.hips[thigh]
                        } else {
                            pelvis
                        };
                        let at = p0 + start + step * k as f64 - r.world[0][a].1;
                        (
                            Rot::Of(a, DQuat::IDENTITY),
                            Pos::Rigid(a, r.local_dir(a, at)),
                        )
                    };
                    let mut parent = pelvis;
                    for k in 0..2 {
                        let (rot, pos) = place(self, k);
                        parent = self.push(
                            new_node(format!("{name}{}", k + 1), parent, false),
                            rot,
                            pos,
                        );
                    }
                    let (rot, pos) = place(self, 2);
                    self.push(new_node(format!("{name} End"), parent, true), rot, pos);
                }
            }
            Rerig::Tail => {
                let pelvis = an.pelvis;
                let dir = (-fwd - 0.5 * up).normalize_or(-fwd);
                let step = self.local_dir(pelvis, dir * 0.1 * size);
                let mut parent = pelvis;
                for k in 1..=4 {
                    parent = self.push(
                        new_node(format!("tail{k}"), parent, false),
                        Rot::Of(pelvis, DQuat::IDENTITY),
                        Pos::Rigid(pelvis, step * (k as f64 - 1.0) + step * 0.3),
                    );
                }
                self.push(
                    new_node("tail End".into(), parent, true),
                    Rot::Of(pelvis, DQuat::IDENTITY),
                    Pos::Rigid(pelvis, step * 4.3),
                );
            }
        }
    }

    /// Positions with every rotation identity (the original's rest).
    fn rest(&self) -> Vec<DVec3> {
        let frame: Vec<Local> = self.orig.frames[0]
            .iter()
            .map(|l| Local {
                t: l.t,
                r: DQuat::IDENTITY,
            })
            .collect();
        world(&self.orig.nodes, &frame)
            .into_iter()
            .map(|w| w.1)
            .collect()
    }

    /// Every node below `anchor` that sits where its original does moves
    /// with `anchor` instead (by the anchor's displacement).
    fn follow_below(&mut self, anchor: usize) {
        for d in self.subtree(anchor).into_iter().skip(1) {
            if let Pos::Orig(o) = self.specs[d].pos {
                self.specs[d].pos = Pos::Follow {
                    orig: o,
                    anchor,
                    anchor_orig: anchor,
                };
            }
        }
    }

    /// Spec nodes below (and including) `root`.
    fn subtree(&self, root: usize) -> Vec<usize> {
        let mut out = vec![root];
        let mut k = 0;
        while k < out.len() {
            let v = out[k];
            out.extend(self.children(v));
            k += 1;
        }
        out
    }

    /// The live specs (not removed) in parents-first order, children in
    /// their order.
    fn live_order(&self) -> Vec<usize> {
        let alive = |i: usize| self.specs[i].node.parent != Some(usize::MAX);
        let mut order = Vec::new();
        let mut stack: Vec<usize> = (0..self.specs.len())
            .filter(|&i| alive(i) && self.specs[i].node.parent.is_none())
            .rev()
            .collect();
        while let Some(i) = stack.pop() {
            order.push(i);
            let mut ch: Vec<usize> = (0..self.specs.len())
                .filter(|&c| alive(c) && self.specs[c].node.parent == Some(i))
                .collect();
            ch.reverse();
            stack.extend(ch);
        }
        order
    }

    /// The new rig's file.
    fn build(self) -> Bvh {
        let live = self.live_order();
        let mut index = vec![usize::MAX; self.specs.len()];
        for (k, &i) in live.iter().enumerate() {
            index[i] = k;
        }
        let mut nodes: Vec<Node> = live
            .iter()
            .map(|&i| {
                let mut n = self.specs[i].node.clone();
                n.parent = n.parent.map(|p| index[p]);
                n
            })
            .collect();
        let n = nodes.len();
        // Aimed nodes' rest directions, fixed by the first frame.
        let mut aim_rest: Vec<Option<DVec3>> = vec![None; n];
        let mut per_frame: Vec<Vec<(DQuat, DVec3)>> = Vec::with_capacity(self.world.len());
        for (f, w) in self.world.iter().enumerate() {
            let mut pos: Vec<DVec3> = vec![DVec3::ZERO; n];
            for (k, &i) in live.iter().enumerate() {
                pos[k] = match &self.specs[i].pos {
                    Pos::Orig(o) => w[*o].1,
                    Pos::Rigid(o, v) => w[*o].1 + w[*o].0 * *v,
                    Pos::Floor(o, up) => w[*o].1 - *up * w[*o].1.dot(*up),
                    Pos::Reach {
                        from,
                        toward,
                        length,
                    } => {
                        let start = pos[index[*from]];
                        start + (w[*toward].1 - start).normalize_or(DVec3::Y) * *length
                    }
                    Pos::Follow {
                        orig,
                        anchor,
                        anchor_orig,
                    } => w[*orig].1 + (pos[index[*anchor]] - w[*anchor_orig].1),
                    Pos::Along { chain, u, host, v } => {
                        let pts: Vec<DVec3> = chain.iter().map(|&c| w[c].1).collect();
                        along(&pts, *u) + w[*host].0 * *v
                    }
                    Pos::TurnedAbout {
                        orig,
                        about,
                        axis,
                        angles,
                    } => {
                        let m = 0.5 * (w[about[0]].1 + w[about[1]].1);
                        m + DQuat::from_axis_angle(*axis, angles[f]) * (w[*orig].1 - m)
                    }
                };
            }
            let mut rot = vec![DQuat::IDENTITY; n];
            for (k, &i) in live.iter().enumerate() {
                rot[k] = match &self.specs[i].rot {
                    Rot::Fixed(q) => *q,
                    Rot::Of(o, q) => w[*o].0 * *q,
                    Rot::Twist {
                        orig,
                        axis,
                        child,
                        share,
                    } => {
                        let local = self.orig.frames[f][*child].r;
                        let a = share * twist_angle(local, *axis);
                        w[*orig].0 * DQuat::from_axis_angle(*axis, a)
                    }
                    Rot::AimAt { next } => {
                        let parent_w = nodes[k].parent.map_or(DQuat::IDENTITY, |p| rot[p]);
                        let d = pos[index[*next]] - pos[k];
                        let rest = *aim_rest[k]
                            .get_or_insert_with(|| (parent_w.inverse() * d).normalize_or(DVec3::Y));
                        DQuat::from_rotation_arc(
                            (parent_w * rest).normalize_or(DVec3::Y),
                            d.normalize_or(DVec3::Y),
                        ) * parent_w
                    }
                };
            }
            per_frame.push(rot.into_iter().zip(pos).collect());
        }
        let frames: Vec<Vec<Local>> = per_frame.iter().map(|w| from_world(&nodes, w)).collect();
        // Position channels where a translation moves; OFFSETs elsewhere.
        let tol = 1e-6 * self.size().max(1e-9);
        for k in 0..n {
            let t0 = frames[0][k].t;
            nodes[k].offset = t0.to_array();
            let moves = frames.iter().any(|f| f[k].t.distance(t0) > tol);
            let has_pos = nodes[k].channels.iter().any(|c| !c.is_rotation());
            if moves && !has_pos && !nodes[k].end_site {
                nodes[k].channels.splice(
                    0..0,
                    [Channel::Xposition, Channel::Yposition, Channel::Zposition],
                );
            }
        }
        encode(Locals {
            nodes,
            frames,
            frame_time: self.orig.frame_time,
        })
    }
}

/// The clip's poses on the re-rigged skeleton.
pub fn apply(clip: &Clip, t: &Rerig) -> Bvh {
    let mut b = Builder::new(clip);
    b.apply(t);
    b.build()
}
