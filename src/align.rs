//! Kovar alignment and the pose distance. Pure functions, no IO.
//!
//! # Alignment (Kovar, Gleicher, Pighin 2002, corrected)
//!
//! The transform applied to cloud `b` is a rotation by `theta` about +Y and
//! a floor translation `(x0, z0)`:
//!
//! ```text
//! x -> x cos(theta) + z sin(theta) + x0
//! z -> -x sin(theta) + z cos(theta) + z0
//! ```
//!
//! (glam's `Mat3::from_rotation_y(theta)`). With weights `w_i`,
//! `W = sum w_i` and the unnormalised sums `xbar = sum w_i x_i` etc., the
//! weighted least-squares optimum is
//!
//! ```text
//! theta = atan2(sum w (x z' - x' z) - (xbar z'bar - x'bar zbar) / W,
//!               sum w (x x' + z z') - (xbar x'bar + zbar z'bar) / W)
//! x0 = (xbar - x'bar cos(theta) - z'bar sin(theta)) / W
//! z0 = (zbar + x'bar sin(theta) - z'bar cos(theta)) / W
//! ```
//!
//! where unprimed is `a` and primed `b`. `atan2`, not `atan`: `atan` can
//! return the angle of the worst alignment (tested against a dense search).
//!
//! Directions (the default descriptor) are turned, never shifted: a floor
//! translation does not move a direction, so their optimum is the same
//! closed form with the mean terms dropped,
//! `theta = atan2(sum w (x z' - x' z), sum w (x x' + z z'))`, and
//! `x0 = z0 = 0` (tested against a dense search too).
//!
//! # Distance
//!
//! Per group `k`, `s_k = sum_i w_i ||a_i - T b_i||` over its matched elements
//! (truncated to the shorter group when counts differ), with `w_i` the
//! element's weight (a direction's canonical bone length, 1 for a point).
//! The pose distance is the weighted mean
//!
//! ```text
//! d = sum_k W_k s_k / sum_k W_k sum_i w_i
//! ```
//!
//! with `W_k` the group weights: for directions the mean chord between
//! corresponding bone directions (0 to 2), for points the mean point
//! distance in size units. The similarity is the share of a reference set
//! of unrelated pose pairs that are farther apart
//! ([`crate::descriptor::similarity`]).

use crate::descriptor::{Cloud, CloudKind, DIRECTIONS, Directions, Form, LAYOUT};
use crate::skeleton::Group;
use glam::Vec3;

pub use crate::descriptor::similarity::similarity;

/// One alignment for the whole pose, or one per group (the paper).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
pub enum Align {
    #[default]
    Global,
    PerGroup,
}

impl Align {
    pub fn name(self) -> &'static str {
        match self {
            Align::Global => "global",
            Align::PerGroup => "per-group",
        }
    }

    pub fn from_name(s: &str) -> Option<Align> {
        [Align::Global, Align::PerGroup]
            .into_iter()
            .find(|a| a.name() == s)
    }
}

/// Group weights, indexed by `Group::index`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Weights(pub [f32; 6]);

impl Default for Weights {
    fn default() -> Self {
        Weights([1.0; 6])
    }
}

impl Weights {
    /// Parses `left_leg=2,right_leg=2`: listed groups get the value, the
    /// others keep 1.
    pub fn parse(s: &str) -> Result<Weights, String> {
        let mut w = Weights::default();
        for part in s.split(',').map(str::trim).filter(|p| !p.is_empty()) {
            let (name, value) = part
                .split_once('=')
                .ok_or_else(|| format!("`{part}`: expected GROUP=WEIGHT"))?;
            let g = Group::from_name(name.trim()).ok_or_else(|| {
                format!(
                    "`{name}` is not a group; expected one of left_leg, right_leg, left_arm, right_arm, spine, head"
                )
            })?;
            let v: f32 = value
                .trim()
                .parse()
                .map_err(|_| format!("`{value}`: expected a number"))?;
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("`{value}`: a weight must be a finite number >= 0"));
            }
            w.0[g.index()] = v;
        }
        if w.0.iter().all(|&v| v == 0.0) {
            return Err("every weight is zero".into());
        }
        Ok(w)
    }
}

/// Options of a comparison.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CompareOptions {
    pub align: Align,
    pub weights: Weights,
}

/// A rigid motion about the up axis.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct YawTransform {
    pub theta: f32,
    pub x0: f32,
    pub z0: f32,
}

impl YawTransform {
    pub const IDENTITY: YawTransform = YawTransform {
        theta: 0.0,
        x0: 0.0,
        z0: 0.0,
    };

    pub fn apply(&self, p: Vec3) -> Vec3 {
        self.rotate(p) + Vec3::new(self.x0, 0.0, self.z0)
    }

    /// The rotation part alone (for differences of points: velocities).
    pub fn rotate(&self, p: Vec3) -> Vec3 {
        let (s, c) = self.theta.sin_cos();
        Vec3::new(p.x * c + p.z * s, p.y, -p.x * s + p.z * c)
    }
}

/// Weighted sums needed by the closed form, accumulated over point pairs.
#[derive(Clone, Copy, Debug, Default)]
pub struct AlignSums {
    w: f32,
    xa: f32,
    za: f32,
    xb: f32,
    zb: f32,
    cross: f32,
    dot: f32,
}

impl AlignSums {
    pub fn add(&mut self, a: Vec3, b: Vec3, w: f32) {
        self.w += w;
        self.xa += w * a.x;
        self.za += w * a.z;
        self.xb += w * b.x;
        self.zb += w * b.z;
        self.cross += w * (a.x * b.z - b.x * a.z);
        self.dot += w * (a.x * b.x + a.z * b.z);
    }

    /// The optimal rotation alone (no floor shift) of `b` onto `a`: for
    /// directions, which a translation does not move. The same closed form
    /// with the mean terms dropped.
    pub fn solve_rotation(&self) -> f32 {
        if self.cross == 0.0 && self.dot == 0.0 {
            0.0
        } else {
            self.cross.atan2(self.dot)
        }
    }

    /// The optimal transform of `b` onto `a` (identity for no weight).
    pub fn solve(&self) -> YawTransform {
        if self.w <= 0.0 {
            return YawTransform::IDENTITY;
        }
        let num = self.cross - (self.xa * self.zb - self.xb * self.za) / self.w;
        let den = self.dot - (self.xa * self.xb + self.za * self.zb) / self.w;
        let theta = if num == 0.0 && den == 0.0 {
            0.0
        } else {
            num.atan2(den)
        };
        let (s, c) = theta.sin_cos();
        YawTransform {
            theta,
            x0: (self.xa - self.xb * c - self.zb * s) / self.w,
            z0: (self.za + self.xb * s - self.zb * c) / self.w,
        }
    }
}

/// The closed-form optimal yaw + floor translation taking `b` onto `a`.
pub fn align(a: &[Vec3], b: &[Vec3], w: &[f32]) -> YawTransform {
    let mut s = AlignSums::default();
    for ((pa, pb), &wi) in a.iter().zip(b).zip(w) {
        s.add(*pa, *pb, wi);
    }
    s.solve()
}

/// The weighted sum of squared distances after applying `t` to `b`.
pub fn squared_error(a: &[Vec3], b: &[Vec3], w: &[f32], t: &YawTransform) -> f32 {
    a.iter()
        .zip(b)
        .zip(w)
        .map(|((pa, pb), wi)| wi * pa.distance_squared(t.apply(*pb)))
        .sum()
}

/// Per-group part of a comparison.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroupScore {
    /// Weighted mean distance of the group's elements.
    pub distance: f32,
    /// Elements matched.
    pub points: usize,
    /// The alignment used for this group.
    pub transform: YawTransform,
}

/// The result of comparing two clouds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Comparison {
    pub distance: f32,
    pub similarity: f32,
    /// The whole-pose alignment of `b` onto `a` (also in per-group mode, for
    /// reporting and drawing).
    pub transform: YawTransform,
    pub groups: [GroupScore; 6],
}

impl Comparison {
    pub fn yaw_degrees(&self) -> f32 {
        self.transform.theta.to_degrees()
    }
}

/// Matched element count of group `g` (truncation to the shorter group).
fn matched(a: &Cloud, b: &Cloud, g: Group) -> usize {
    a.group(g).len().min(b.group(g).len())
}

/// The optimum of accumulated sums for a cloud kind: turn and shift for
/// points, turn only for directions.
fn solve(sums: &AlignSums, kind: CloudKind) -> YawTransform {
    match kind {
        CloudKind::Points => sums.solve(),
        CloudKind::Directions => YawTransform {
            theta: sums.solve_rotation(),
            x0: 0.0,
            z0: 0.0,
        },
    }
}

/// An element's weight in a comparison: directions skip missing bones
/// ([`pair_weight`]).
fn element_weight(kind: CloudKind, a: Vec3, b: Vec3, w: f32) -> f32 {
    match kind {
        CloudKind::Directions => pair_weight(a, b, w),
        CloudKind::Points => w,
    }
}

/// The `k` frames of `frames` nearest `query` (each compared as
/// [`compare`] does): (frame, distance), nearest first, ties by frame.
pub fn best_frames(
    query: &Cloud,
    frames: &[Cloud],
    opts: &CompareOptions,
    k: usize,
) -> Vec<(usize, f32)> {
    let mut scored: Vec<(usize, f32)> = frames
        .iter()
        .enumerate()
        .map(|(f, c)| (f, compare(query, c, opts).distance))
        .collect();
    scored.sort_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
    scored.truncate(k);
    scored
}

/// Compares two clouds (of one kind): aligns `b` onto `a` and scores.
pub fn compare(a: &Cloud, b: &Cloud, opts: &CompareOptions) -> Comparison {
    let w = &opts.weights.0;
    let kind = a.kind;
    let mut global = AlignSums::default();
    let mut per = [AlignSums::default(); 6];
    for g in Group::ALL {
        let n = matched(a, b, g);
        let o = a.offsets[g.index()];
        for k in 0..n {
            let (pa, pb) = (a.group(g)[k], b.group(g)[k]);
            let wk = element_weight(kind, pa, pb, a.weights[o + k]);
            global.add(pa, pb, w[g.index()] * wk);
            per[g.index()].add(pa, pb, wk);
        }
    }
    let t_global = solve(&global, kind);
    let mut groups = [GroupScore {
        distance: 0.0,
        points: 0,
        transform: t_global,
    }; 6];
    let (mut num, mut den) = (0.0f32, 0.0f32);
    for g in Group::ALL {
        let gi = g.index();
        let n = matched(a, b, g);
        let o = a.offsets[gi];
        let t = match opts.align {
            Align::Global => t_global,
            Align::PerGroup => solve(&per[gi], kind),
        };
        let (mut s, mut ws) = (0.0f32, 0.0f32);
        for k in 0..n {
            let (pa, pb) = (a.group(g)[k], b.group(g)[k]);
            let wk = element_weight(kind, pa, pb, a.weights[o + k]);
            s += wk * pa.distance(t.apply(pb));
            ws += wk;
        }
        groups[gi] = GroupScore {
            distance: if ws > 0.0 { s / ws } else { 0.0 },
            points: n,
            transform: t,
        };
        num += w[gi] * s;
        den += w[gi] * ws;
    }
    let distance = if den > 0.0 { num / den } else { 0.0 };
    let form = match kind {
        CloudKind::Directions => Form::Directions,
        CloudKind::Points => Form::Positions,
    };
    Comparison {
        distance,
        similarity: crate::descriptor::similarity::similarity_of(form, distance),
        transform: t_global,
        groups,
    }
}

/// The weight of each direction: its canonical length times its group's
/// weight.
pub fn direction_weights(weights: &Weights) -> [f32; DIRECTIONS] {
    std::array::from_fn(|k| LAYOUT[k].weight * weights.0[LAYOUT[k].group.index()])
}

/// The weight of element `k` of a pair: 0 when either side is a zero
/// vector (a bone the rig does not have, such as a hand with nothing below
/// the wrist), else `w`. A missing bone is unknown, not different: it must
/// not pull one rig family's poses ahead of another's.
#[inline]
pub fn pair_weight(a: Vec3, b: Vec3, w: f32) -> f32 {
    if a == Vec3::ZERO || b == Vec3::ZERO {
        0.0
    } else {
        w
    }
}

/// The best turn about +Y of directions `b` onto `a` (closed form).
pub fn yaw(a: &Directions, b: &Directions, w: &[f32; DIRECTIONS]) -> f32 {
    let mut sums = AlignSums::default();
    for k in 0..DIRECTIONS {
        sums.add(a[k], b[k], pair_weight(a[k], b[k], w[k]));
    }
    sums.solve_rotation()
}

/// Distance only, for scans: the weighted mean chord after the best turn.
/// Equals `compare(a, b, opts).distance` for `Align::Global` on the
/// directions form (tested).
pub fn distance(a: &Directions, b: &Directions, w: &[f32; DIRECTIONS]) -> f32 {
    let t = YawTransform {
        theta: yaw(a, b, w),
        x0: 0.0,
        z0: 0.0,
    };
    let (mut num, mut den) = (0.0f32, 0.0f32);
    for k in 0..DIRECTIONS {
        let wk = pair_weight(a[k], b[k], w[k]);
        num += wk * a[k].distance(t.rotate(b[k]));
        den += wk;
    }
    if den > 0.0 { num / den } else { 0.0 }
}

/// Per group, the weighted mean chord of its directions after the pose's
/// one best turn (the turn [`distance`] uses), indexed by `Group::index`;
/// 0 for a group with no direction on both sides.
pub fn group_distances(a: &Directions, b: &Directions, w: &[f32; DIRECTIONS]) -> [f32; 6] {
    let t = YawTransform {
        theta: yaw(a, b, w),
        x0: 0.0,
        z0: 0.0,
    };
    let (mut num, mut den) = ([0.0f32; 6], [0.0f32; 6]);
    for k in 0..DIRECTIONS {
        let g = crate::descriptor::LAYOUT[k].group.index();
        let wk = pair_weight(a[k], b[k], w[k]);
        num[g] += wk * a[k].distance(t.rotate(b[k]));
        den[g] += wk;
    }
    std::array::from_fn(|g| if den[g] > 0.0 { num[g] / den[g] } else { 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Mat3;
    use proptest::prelude::*;

    #[test]
    fn one_turn_for_the_whole_pose_tells_arms_forward_from_arms_out() {
        // Standing, arms held forward, against the same with the arms out
        // to the sides: one turn per group (the paper) turns each arm onto
        // the other and calls them one pose; one turn for the whole pose
        // does not.
        use crate::descriptor::{Bone, slot_of};
        let pose = |arms_forward: bool| -> Directions {
            let mut d = [Vec3::NEG_Y; DIRECTIONS];
            for (bone, g) in [(Bone::Torso, Group::Spine), (Bone::Neck, Group::Head)] {
                d[slot_of(bone, g)] = Vec3::Y;
            }
            d[slot_of(Bone::HipLine, Group::Spine)] = Vec3::X;
            d[slot_of(Bone::ShoulderLine, Group::Spine)] = Vec3::X;
            for (g, out) in [(Group::LeftArm, Vec3::X), (Group::RightArm, Vec3::NEG_X)] {
                for bone in [Bone::UpperArm, Bone::Forearm, Bone::Hand] {
                    d[slot_of(bone, g)] = if arms_forward { Vec3::Z } else { out };
                }
            }
            d
        };
        let (a, b) = (
            Cloud::of_directions(&pose(true)),
            Cloud::of_directions(&pose(false)),
        );
        let global = compare(&a, &b, &CompareOptions::default()).distance;
        let per_group = compare(
            &a,
            &b,
            &CompareOptions {
                align: Align::PerGroup,
                weights: Weights::default(),
            },
        )
        .distance;
        assert!(per_group < 1e-5, "per group: {per_group}");
        assert!(global > 0.3, "global: {global}");
    }

    fn arb_cloud(n: usize) -> impl Strategy<Value = Vec<Vec3>> {
        proptest::collection::vec(
            (-2.0f32..2.0, -2.0f32..2.0, -2.0f32..2.0).prop_map(|(x, y, z)| Vec3::new(x, y, z)),
            n,
        )
    }

    /// The oracle: the best theta over a dense grid, translation solved in
    /// closed form for each theta (it is linear once theta is fixed).
    fn dense_search(a: &[Vec3], b: &[Vec3], w: &[f32]) -> (f32, f32) {
        let wsum: f32 = w.iter().sum();
        let mut best = (f32::INFINITY, 0.0);
        let steps = 36_000;
        for k in 0..steps {
            let theta = -std::f32::consts::PI + k as f32 * std::f32::consts::TAU / steps as f32;
            let r = Mat3::from_rotation_y(theta);
            let mut t = Vec3::ZERO;
            for ((pa, pb), wi) in a.iter().zip(b).zip(w) {
                t += *wi * (*pa - r * *pb);
            }
            t /= wsum;
            let tr = YawTransform {
                theta,
                x0: t.x,
                z0: t.z,
            };
            let e = squared_error(a, b, w, &tr);
            if e < best.0 {
                best = (e, theta);
            }
        }
        best
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn closed_form_equals_dense_search(
            a in arb_cloud(12),
            noise in arb_cloud(12),
            theta in -std::f32::consts::PI..std::f32::consts::PI,
            tx in -5.0f32..5.0,
            tz in -5.0f32..5.0,
            w in proptest::collection::vec(0.1f32..3.0, 12),
            noise_scale in 0.0f32..1.0,
        ) {
            // b = R^-1 (a - t) + noise, so the answer is near (theta, t).
            let r = Mat3::from_rotation_y(theta);
            let b: Vec<Vec3> = a.iter().zip(&noise)
                .map(|(p, n)| r.transpose() * (*p - Vec3::new(tx, 0.0, tz)) + *n * noise_scale)
                .collect();
            let t = align(&a, &b, &w);
            let closed = squared_error(&a, &b, &w, &t);
            let (dense, _) = dense_search(&a, &b, &w);
            // Never worse than the dense grid (whose step is 0.01 degrees).
            prop_assert!(closed <= dense * (1.0 + 1e-4) + 1e-4, "closed {} dense {}", closed, dense);
            if noise_scale == 0.0 {
                let d = (t.theta - theta + std::f32::consts::PI).rem_euclid(std::f32::consts::TAU) - std::f32::consts::PI;
                prop_assert!(d.abs() < 1e-3);
            }
        }
    }

    #[test]
    fn atan_would_pick_the_worst_angle() {
        // b is a rotated by 180 degrees: atan(num/den) returns ~0 here (the
        // worst alignment); atan2 returns pi.
        let a = vec![
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(-1.0, 0.0, 0.5),
            Vec3::new(0.0, 1.0, -1.0),
        ];
        let r = Mat3::from_rotation_y(std::f32::consts::PI);
        let b: Vec<Vec3> = a.iter().map(|p| r.transpose() * *p).collect();
        let w = vec![1.0; 3];
        let t = align(&a, &b, &w);
        assert!(squared_error(&a, &b, &w, &t) < 1e-8);
        assert!((t.theta.abs() - std::f32::consts::PI).abs() < 1e-4);
        let bad = YawTransform { theta: 0.0, ..t };
        assert!(squared_error(&a, &b, &w, &bad) > 1.0);
    }

    #[test]
    fn weights_parse() {
        let w = Weights::parse("left_leg=2, right_leg=2.5").unwrap();
        assert_eq!(w.0, [2.0, 2.5, 1.0, 1.0, 1.0, 1.0]);
        assert!(Weights::parse("tail=1").is_err());
        assert!(Weights::parse("head").is_err());
        assert!(Weights::parse("head=-1").is_err());
        assert!(
            Weights::parse("left_leg=0,right_leg=0,left_arm=0,right_arm=0,spine=0,head=0").is_err()
        );
    }

    /// The oracle for directions: the best theta over a dense grid, no shift.
    fn dense_turn(a: &[Vec3], b: &[Vec3], w: &[f32]) -> f32 {
        let steps = 36_000;
        (0..steps)
            .map(|k| {
                let theta = -std::f32::consts::PI + k as f32 * std::f32::consts::TAU / steps as f32;
                let t = YawTransform {
                    theta,
                    x0: 0.0,
                    z0: 0.0,
                };
                squared_error(a, b, w, &t)
            })
            .fold(f32::INFINITY, f32::min)
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(64))]
        #[test]
        fn turn_alone_equals_dense_search(
            a in arb_cloud(17),
            noise in arb_cloud(17),
            theta in -std::f32::consts::PI..std::f32::consts::PI,
            w in proptest::collection::vec(0.05f32..0.3, 17),
            noise_scale in 0.0f32..0.5,
        ) {
            let a: Vec<Vec3> = a.iter().map(|p| p.normalize_or(Vec3::X)).collect();
            let r = Mat3::from_rotation_y(theta);
            let b: Vec<Vec3> = a.iter().zip(&noise)
                .map(|(p, n)| (r.transpose() * *p + *n * noise_scale).normalize_or(Vec3::Y))
                .collect();
            let mut sums = AlignSums::default();
            for ((p, q), wi) in a.iter().zip(&b).zip(&w) {
                sums.add(*p, *q, *wi);
            }
            let t = YawTransform { theta: sums.solve_rotation(), x0: 0.0, z0: 0.0 };
            let closed = squared_error(&a, &b, &w, &t);
            let dense = dense_turn(&a, &b, &w);
            prop_assert!(closed <= dense * (1.0 + 1e-4) + 1e-5, "closed {} dense {}", closed, dense);
        }
    }

    #[test]
    fn fast_distance_equals_compare() {
        use crate::descriptor::{Cloud, DIRECTIONS, Directions};
        let a: Directions = std::array::from_fn(|i| {
            Vec3::new((i as f32).sin(), (i as f32 * 0.3).cos(), i as f32 * 0.01).normalize()
        });
        let r = Mat3::from_rotation_y(0.7);
        let b: Directions =
            std::array::from_fn(|i| (r * a[i] + Vec3::splat((i % 3) as f32 * 0.05)).normalize());
        let w = Weights([2.0, 2.0, 1.0, 1.0, 0.5, 1.0]);
        let opts = CompareOptions {
            align: Align::Global,
            weights: w,
        };
        let c = compare(&Cloud::of_directions(&a), &Cloud::of_directions(&b), &opts);
        let d2 = distance(&a, &b, &direction_weights(&w));
        assert!((c.distance - d2).abs() < 1e-6, "{} {d2}", c.distance);
        assert_eq!(a.len(), DIRECTIONS);
        // And per group, as `compare` reports it.
        let g = group_distances(&a, &b, &direction_weights(&w));
        for (k, s) in c.groups.iter().enumerate() {
            assert!(
                (s.distance - g[k]).abs() < 1e-5,
                "group {k}: {} {}",
                s.distance,
                g[k]
            );
        }
        assert!(g.iter().any(|&d| d > 0.01));
    }
}
