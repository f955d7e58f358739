//! Channel values -> local transforms -> global positions. The only place
//! the rotation convention lives.
//!
//! # Convention
//!
//! A joint whose rotation channels are listed `A B C` (for example
//! `Zrotation Xrotation Yrotation`) has the local rotation
//!
//! ```text
//! R = R_A(a) * R_B(b) * R_C(c)
//! ```
//!
//! with `R_X`, `R_Y`, `R_Z` the right-handed rotations about the joint's
//! local axes by the channel values in degrees, applied to column vectors.
//! This is `glam`'s intrinsic `EulerRot::ABC` with the angles in file order.
//! Fewer than three rotation channels multiply the ones present.
//!
//! The local transform is `T(t) * R`, where `t` is the joint's OFFSET, or,
//! for a joint with position channels, the channel values (each missing
//! position channel falls back to that OFFSET component). Position channels
//! *replace* the OFFSET: that is what real files mean by them (Mixamo,
//! Bandai and Perception Neuron files write each joint's OFFSET again in its
//! position channels), and what Blender and MotionBuilder do.
//!
//! A node's global transform is its parent's global transform times its local
//! transform; an End Site is a point at its OFFSET in its parent's frame.

use crate::format::bvh::{Frames, Hierarchy, spaced};

pub mod locals;
use glam::{Quat, Vec3};

/// Per-node channel layout, precomputed once per hierarchy.
#[derive(Clone, Debug)]
struct NodePlan {
    parent: Option<usize>,
    offset: Vec3,
    /// (frame index, axis) of each rotation channel, in file order.
    rotations: Vec<(usize, usize)>,
    /// Frame index for each of X, Y, Z position, if present.
    positions: [Option<usize>; 3],
}

/// Position channels are world positions when they sit this much closer to
/// the joint's world position than to its OFFSET (medians): Animated
/// Drawings' `cmu_new2` files, which write world positions, are at 0.011 to
/// 0.061; an IK target parented to a root on the floor that follows the
/// hips (a local translation that happens to be near the world position)
/// at 0.49 (`variants::rerig`'s IK targets on `tests/data/fair_dab_zup.bvh`).
pub const WORLD_CHANNELS: f32 = 0.25;

/// Frames (evenly spaced) the world-position channel test reads.
pub const WORLD_TEST_FRAMES: usize = 16;

/// Forward kinematics for one hierarchy.
#[derive(Clone, Debug)]
pub struct Kinematics {
    plan: Vec<NodePlan>,
    ignored: Vec<usize>,
}

/// The unit vector of axis `i` (0 = X, 1 = Y, 2 = Z).
pub fn axis_vec(i: usize) -> Vec3 {
    match i {
        0 => Vec3::X,
        1 => Vec3::Y,
        _ => Vec3::Z,
    }
}

/// `R_A(a) * R_B(b) * ...` for the rotation channels in file order; angles in
/// degrees.
pub fn euler_rotation(axes_and_degrees: impl IntoIterator<Item = (usize, f32)>) -> Quat {
    let mut q = Quat::IDENTITY;
    for (axis, deg) in axes_and_degrees {
        q *= Quat::from_axis_angle(axis_vec(axis), deg.to_radians());
    }
    q
}

impl Kinematics {
    /// Forward kinematics that reads every position channel as a local
    /// translation.
    pub fn new(h: &Hierarchy) -> Self {
        let plan = h
            .nodes
            .iter()
            .map(|n| {
                let mut rotations = Vec::new();
                let mut positions = [None; 3];
                for (k, c) in n.channels.iter().enumerate() {
                    let idx = n.first_channel + k;
                    if c.is_rotation() {
                        rotations.push((idx, c.axis()));
                    } else {
                        positions[c.axis()] = Some(idx);
                    }
                }
                NodePlan {
                    parent: n.parent,
                    offset: Vec3::new(n.offset[0] as f32, n.offset[1] as f32, n.offset[2] as f32),
                    rotations,
                    positions,
                }
            })
            .collect();
        Kinematics {
            plan,
            ignored: Vec::new(),
        }
    }

    /// Forward kinematics for a file: non-root position channels whose values
    /// are the joint's world position rather than a local translation are
    /// ignored. The test, per joint over up to [`WORLD_TEST_FRAMES`] evenly
    /// spaced frames: the median distance of the values to the joint's
    /// world position (computed from OFFSETs) is below [`WORLD_CHANNELS`]
    /// times their median distance to the OFFSET.
    pub fn for_motion(h: &Hierarchy, m: &crate::format::bvh::Motion) -> Self {
        Kinematics::for_frames(h, m)
    }

    /// As [`Kinematics::for_motion`], reading only its evenly spaced test
    /// frames (`spaced(count, WORLD_TEST_FRAMES)`).
    pub fn for_frames(h: &Hierarchy, m: &dyn Frames) -> Self {
        let mut k = Kinematics::new(h);
        let suspects: Vec<usize> = (0..k.plan.len())
            .filter(|&i| {
                k.plan[i].parent.is_some() && k.plan[i].positions.iter().any(Option::is_some)
            })
            .collect();
        if suspects.is_empty() || m.count() == 0 {
            return k;
        }
        let mut with_offsets = k.clone();
        for &i in &suspects {
            with_offsets.plan[i].positions = [None; 3];
        }
        let mut d_local = vec![Vec::new(); k.plan.len()];
        let mut d_world = vec![Vec::new(); k.plan.len()];
        let mut pos = Vec::new();
        for f in spaced(m.count(), WORLD_TEST_FRAMES) {
            let frame = m.frame(f);
            with_offsets.positions(frame, &mut pos);
            for &i in &suspects {
                let p = &k.plan[i];
                let mut t = p.offset;
                for (axis, idx) in p.positions.iter().enumerate() {
                    if let Some(c) = idx {
                        t[axis] = frame[*c];
                    }
                }
                d_local[i].push(t.distance(p.offset));
                d_world[i].push(t.distance(pos[i]));
            }
        }
        let med = |v: &mut Vec<f32>| {
            v.sort_by(f32::total_cmp);
            v[v.len() / 2]
        };
        for &i in &suspects {
            if med(&mut d_world[i]) < WORLD_CHANNELS * med(&mut d_local[i]) {
                k.plan[i].positions = [None; 3];
                k.ignored.push(i);
            }
        }
        k
    }

    /// Nodes whose position channels are ignored (see
    /// [`Kinematics::for_motion`]).
    pub fn ignored_position_channels(&self) -> &[usize] {
        &self.ignored
    }

    /// Global positions of every node (joints and End Sites) for one frame
    /// line, written into `out` (resized to the node count).
    pub fn positions(&self, frame: &[f32], out: &mut Vec<Vec3>) {
        let mut rots = Vec::with_capacity(self.plan.len());
        self.positions_with(frame, out, &mut rots);
    }

    /// As [`Kinematics::positions`], reusing a rotation buffer.
    pub fn positions_with(&self, frame: &[f32], out: &mut Vec<Vec3>, rots: &mut Vec<Quat>) {
        out.clear();
        rots.clear();
        for p in &self.plan {
            let mut t = p.offset;
            for (axis, idx) in p.positions.iter().enumerate() {
                if let Some(i) = idx {
                    t[axis] = frame[*i];
                }
            }
            let local = euler_rotation(p.rotations.iter().map(|&(i, a)| (a, frame[i])));
            match p.parent {
                None => {
                    out.push(t);
                    rots.push(local);
                }
                Some(par) => {
                    let pr = rots[par];
                    out.push(out[par] + pr * t);
                    rots.push(pr * local);
                }
            }
        }
    }

    /// Forward kinematics of the nodes in `wanted` alone: their positions
    /// are what [`Kinematics::positions`] gives, bit for bit (the same
    /// products in the same order), and the nodes that lead to none of
    /// them are skipped. Ingest describes a frame by a few landmark nodes,
    /// while rigs carry fingers, toes, twist bones and props.
    pub fn subset(&self, wanted: &[usize]) -> Subset<'_> {
        let n = self.plan.len();
        // A node is placed when it is wanted or an ancestor of one, and
        // rotated when a placed node hangs below it.
        let mut placed = vec![false; n];
        let mut rotated = vec![false; n];
        for &w in wanted.iter().filter(|&&w| w < n) {
            placed[w] = true;
            let mut at = self.plan[w].parent;
            // A rotated node's ancestors are all placed and rotated.
            while let Some(i) = at.filter(|&i| !rotated[i]) {
                placed[i] = true;
                rotated[i] = true;
                at = self.plan[i].parent;
            }
        }
        Subset {
            steps: (0..n)
                .filter(|&i| placed[i])
                .map(|i| (i, rotated[i]))
                .collect(),
            kin: self,
        }
    }

    /// Positions with every rotation at identity and every joint at its
    /// OFFSET: the skeleton as the hierarchy draws it (the "base pose").
    pub fn rest_positions(&self) -> Vec<Vec3> {
        let mut out: Vec<Vec3> = Vec::with_capacity(self.plan.len());
        for p in &self.plan {
            match p.parent {
                None => out.push(p.offset),
                Some(par) => {
                    let v = out[par] + p.offset;
                    out.push(v)
                }
            }
        }
        out
    }
}

/// Forward kinematics of some nodes (see [`Kinematics::subset`]).
#[derive(Clone, Debug)]
pub struct Subset<'a> {
    /// The nodes placed, in hierarchy order, and whether each one's global
    /// rotation is needed (a placed node hangs below it).
    steps: Vec<(usize, bool)>,
    kin: &'a Kinematics,
}

impl Subset<'_> {
    /// Global positions for one frame line in `out`, indexed by node (sized
    /// to the node count); nodes outside the subset hold zero or an earlier
    /// frame's value. `rots` is scratch.
    pub fn positions_with(&self, frame: &[f32], out: &mut Vec<Vec3>, rots: &mut Vec<Quat>) {
        let n = self.kin.plan.len();
        out.resize(n, Vec3::ZERO);
        rots.resize(n, Quat::IDENTITY);
        for &(i, rotated) in &self.steps {
            let p = &self.kin.plan[i];
            let mut t = p.offset;
            for (axis, idx) in p.positions.iter().enumerate() {
                if let Some(c) = idx {
                    t[axis] = frame[*c];
                }
            }
            let (at, parent_rot) = match p.parent {
                None => (t, None),
                Some(par) => (out[par] + rots[par] * t, Some(rots[par])),
            };
            out[i] = at;
            if rotated {
                let local = euler_rotation(p.rotations.iter().map(|&(c, a)| (a, frame[c])));
                rots[i] = match parent_rot {
                    None => local,
                    Some(pr) => pr * local,
                };
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{EulerRot, Mat3};

    /// Hand-built rotation matrices, column-vector convention.
    fn rx(d: f32) -> Mat3 {
        let (s, c) = d.to_radians().sin_cos();
        Mat3::from_cols_array(&[1.0, 0.0, 0.0, 0.0, c, s, 0.0, -s, c])
    }
    fn ry(d: f32) -> Mat3 {
        let (s, c) = d.to_radians().sin_cos();
        Mat3::from_cols_array(&[c, 0.0, -s, 0.0, 1.0, 0.0, s, 0.0, c])
    }
    fn rz(d: f32) -> Mat3 {
        let (s, c) = d.to_radians().sin_cos();
        Mat3::from_cols_array(&[c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0])
    }
    fn r(axis: usize, d: f32) -> Mat3 {
        [rx, ry, rz][axis](d)
    }

    const TOL: f32 = 2e-5;

    fn max_diff(a: Mat3, b: Mat3) -> f32 {
        (a - b)
            .to_cols_array()
            .iter()
            .fold(0.0f32, |m, x| m.max(x.abs()))
    }

    const ORDERS: [[usize; 3]; 6] = [
        [0, 1, 2],
        [0, 2, 1],
        [1, 0, 2],
        [1, 2, 0],
        [2, 0, 1],
        [2, 1, 0],
    ];

    /// Angles over the full range, with the gimbal-lock angles +-90 included.
    fn sweep() -> Vec<f32> {
        let mut v: Vec<f32> = (-12..=12).map(|k| k as f32 * 15.0).collect();
        v.extend([-90.0, 90.0, 0.5, -179.9, 179.9, 270.0, -360.0]);
        v
    }

    #[test]
    fn all_six_orders_match_hand_built_matrix_products() {
        let angles = sweep();
        for order in ORDERS {
            for &a in &angles {
                for &b in &angles {
                    for &c in angles.iter().step_by(3) {
                        let q = euler_rotation([(order[0], a), (order[1], b), (order[2], c)]);
                        let want = r(order[0], a) * r(order[1], b) * r(order[2], c);
                        let d = max_diff(Mat3::from_quat(q), want);
                        assert!(d < TOL, "order {order:?} angles {a} {b} {c}: diff {d}");
                    }
                }
            }
        }
    }

    #[test]
    fn convention_is_glam_intrinsic_euler_in_file_order() {
        // The fact CRATES.md records: "Zrotation Xrotation Yrotation" is
        // EulerRot::ZXY with the angles in file order.
        let (z, x, y) = (30.0f32, -50.0f32, 100.0f32);
        let ours = euler_rotation([(2, z), (0, x), (1, y)]);
        let glam = Quat::from_euler(
            EulerRot::ZXY,
            z.to_radians(),
            x.to_radians(),
            y.to_radians(),
        );
        assert!(ours.abs_diff_eq(glam, 1e-6) || ours.abs_diff_eq(-glam, 1e-6));
    }

    #[test]
    fn chain_positions_match_matrix_products() {
        // ROOT (6ch, Xpos Ypos Zpos Zrot Xrot Yrot) -> J1 (3ch ZYX) -> J2 (3ch YXZ,
        // plus positions) -> End Site.
        let bvh = crate::format::bvh::parse(
            b"HIERARCHY\nROOT r\n{\n OFFSET 1 2 3\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n JOINT a\n {\n  OFFSET 0 5 0\n  CHANNELS 3 Zrotation Yrotation Xrotation\n  JOINT b\n  {\n   OFFSET 4 0 0\n   CHANNELS 6 Yrotation Xrotation Zrotation Xposition Yposition Zposition\n   End Site\n   {\n    OFFSET 0 0 2\n   }\n  }\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.1\n10 20 30 15 -40 70 25 35 -45 80 -10 5 7 8 9\n",
            std::path::Path::new("t.bvh"),
        )
        .unwrap();
        let k = Kinematics::new(&bvh.hierarchy);
        let mut pos = Vec::new();
        k.positions(bvh.motion.frame(0), &mut pos);
        let r0 = rz(15.0) * rx(-40.0) * ry(70.0);
        let r1 = rz(25.0) * ry(35.0) * rx(-45.0);
        let r2 = ry(80.0) * rx(-10.0) * rz(5.0);
        let p0 = Vec3::new(10.0, 20.0, 30.0);
        let p1 = p0 + r0 * Vec3::new(0.0, 5.0, 0.0);
        let p2 = p1 + (r0 * r1) * Vec3::new(7.0, 8.0, 9.0);
        let p3 = p2 + (r0 * r1 * r2) * Vec3::new(0.0, 0.0, 2.0);
        for (got, want) in pos.iter().zip([p0, p1, p2, p3]) {
            assert!(got.abs_diff_eq(want, 1e-4), "{got} vs {want}");
        }
        let rest = k.rest_positions();
        assert_eq!(rest[3], Vec3::new(5.0, 7.0, 5.0));
    }

    /// A subset's positions are the full pass's at the nodes asked for, bit
    /// for bit, on every shipped BVH fixture, for the landmark nodes ingest
    /// asks for and for random sets (leaves, inner joints, the root, none).
    #[test]
    fn a_subset_places_its_nodes_as_the_full_pass_does() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        let mut rng = crate::variants::Rng::new(3);
        let mut files = 0;
        for entry in std::fs::read_dir(dir).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_none_or(|e| e != "bvh") {
                continue;
            }
            let Ok(bvh) = crate::format::bvh::read_file(&path) else {
                continue;
            };
            files += 1;
            let k = Kinematics::for_motion(&bvh.hierarchy, &bvh.motion);
            let n = bvh.hierarchy.nodes.len();
            let mut sets: Vec<Vec<usize>> = vec![vec![], vec![0], (0..n).collect(), vec![n - 1]];
            let landmarks = crate::clip::Clip::open(&path)
                .ok()
                .map(|clip| clip.describer.direction_nodes());
            sets.extend(landmarks.clone());
            for _ in 0..6 {
                sets.push((0..n).filter(|_| rng.range(0.0, 1.0) < 0.2).collect());
            }
            let (mut full, mut part, mut rots) = (Vec::new(), Vec::new(), Vec::new());
            for wanted in &sets {
                let sub = k.subset(wanted);
                for f in spaced(bvh.motion.frame_count, 12) {
                    let frame = bvh.motion.frame(f);
                    k.positions(frame, &mut full);
                    sub.positions_with(frame, &mut part, &mut rots);
                    assert_eq!(part.len(), n);
                    for &w in wanted {
                        assert_eq!(
                            part[w].to_array().map(f32::to_bits),
                            full[w].to_array().map(f32::to_bits),
                            "{} node {w} frame {f}",
                            path.display()
                        );
                    }
                }
            }
            // Fewer nodes placed than the rig has, where the landmarks
            // leave some out (what makes the subset worth having).
            if n > 40 {
                let landmarks = landmarks.expect("a rig of over 40 nodes analyses");
                assert!(k.subset(&landmarks).steps.len() < n, "{}", path.display());
            }
        }
        assert!(files >= 5, "{files} fixtures read");
    }
}
