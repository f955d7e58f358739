//! Stage 8: left and right. Three cues, in order of trust:
//!
//! * knees: a knee bends one way only, so for either leg
//!   `(knee - hip) x (ankle - knee)` points to the body's left whenever the
//!   knee is flexed, whatever the pose or heading (sprinting, lying, upside
//!   down); trusted when the mean flexion is above [`KNEE_FLEXION`];
//! * feet, for straight legs (T-pose frames): the toe tip is ahead of the
//!   shin, giving `forward`, and `left = up x forward`;
//! * names, when neither geometric cue is sure ([`SURE`]) and the names of
//!   the two limbs are unanimous and say otherwise, or when geometry cannot
//!   decide at all.
//!
//! The legs' side points are the hip joints (the end of the first bone of
//! each leg chain with a length: hip bones are lateral in every rig). The
//! arms are sided against that hip line: the shoulder line stays within 90
//! degrees of the hip line in human poses.

use super::{SideCue, point_at};
use glam::{Mat3, Vec3};

/// The knee cue decides when the mean flexion (sine of the knee angle,
/// averaged over both legs and the sampled frames) is above this and the
/// frames agree ([`AGREES`]). With it, the side decided for each of the
/// 146 humanoid clips of `shared/data/bvh` agrees with the clip's joint
/// names (`cargo run --release --example side_cues -- $(find
/// ../shared/data/bvh -name '*.bvh')`: 131 by the knees, 12 by the feet,
/// at flexions 0.0 to 0.146, 2 single-frame rest poses by the names); the
/// knee cue was wrong in no clip above 0.08 and the foot cue in 20 running
/// and crouching clips with descriptor version 2's landmarks (ARCHITECTURE.md,
/// "Left/right").
pub const KNEE_FLEXION: f32 = 0.15;

/// A cue decides when |sum of per-frame votes| / sum of their weights is
/// above this.
pub const AGREES: f32 = 0.3;

/// The arm cue's threshold (the shoulder line against the hip line).
pub const ARMS_AGREE: f32 = 0.15;

/// A geometric cue at least this consistent over the frames is sure: names
/// do not overrule it.
pub const SURE: f32 = 0.6;

/// Votes of one cue over the sampled frames.
#[derive(Default)]
struct Vote {
    sum: f32,
    abs: f32,
}

impl Vote {
    fn add(&mut self, v: f32, weight: f32) {
        let v = v.clamp(-weight, weight);
        self.sum += v;
        self.abs += weight;
    }

    fn confidence(&self) -> f32 {
        if self.abs > 0.0 {
            self.sum.abs() / self.abs
        } else {
            0.0
        }
    }

    fn agrees(&self, min: f32) -> bool {
        self.abs > 0.0 && self.confidence() > min
    }
}

fn horizontal(v: Vec3) -> Vec3 {
    Vec3::new(v.x, 0.0, v.z)
}

/// What the sides stage needs of the two legs and the two arms.
pub struct SideInput<'a> {
    pub leg_paths: [&'a [usize]; 2],
    pub arm_paths: [&'a [usize]; 2],
    /// Hip, knee, ankle of each leg.
    pub knees: [[usize; 3]; 2],
    /// What the names of each pair say: `Some(true)` when the first of the
    /// pair is left (see `names::names_side_pair`).
    pub leg_names: Option<bool>,
    pub arm_names: Option<bool>,
}

/// The decision.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SideDecision {
    pub leg0_left: bool,
    pub arm0_left: bool,
    pub cue: SideCue,
    /// Consistency of the deciding geometric cue for the legs (best of
    /// knees and feet) and the arms: 1 = every frame agrees.
    pub confidence: [f32; 2],
    /// Whether the names agree with what was decided: `None` when they do
    /// not say.
    pub names_agree: Option<bool>,
    /// Facing in the first sample (canonical frame, horizontal).
    pub facing: Vec3,
}

/// A leg path's hip: its first node past a zero-length bone.
fn hip_point(c: &[Vec3], path: &[usize]) -> Vec3 {
    let first = path
        .windows(2)
        .find(|w| c[w[0]].distance(c[w[1]]) > super::hinge::ZERO_BONE)
        .map(|w| w[1])
        .unwrap_or(path[0]);
    c[first]
}

/// The geometric cues over the samples: knee hinges, feet and arms each
/// voting for legs\[0\] (arms\[0\]) on the left, the mean knee flexion,
/// and the first sample's facing.
struct Votes {
    knee: Vote,
    foot: Vote,
    arm: Vote,
    flexion: f32,
    facing0: Vec3,
}

fn votes(inp: &SideInput, samples: &[Vec<Vec3>], to_can: Mat3) -> Votes {
    let arm_point = |c: &[Vec3], path: &[usize]| -> Vec3 {
        (point_at(c, path, 0.25) + point_at(c, path, 0.35) + point_at(c, path, 0.5)) / 3.0
    };
    let mut knee = Vote::default();
    let mut foot = Vote::default();
    let mut arm = Vote::default();
    let mut flexion = 0.0f32;
    let mut facing0 = Vec3::ZERO;
    for (si, s) in samples.iter().enumerate() {
        let c: Vec<Vec3> = s.iter().map(|&p| to_can * p).collect();
        let ll = hip_point(&c, inp.leg_paths[0]) - hip_point(&c, inp.leg_paths[1]);
        let mut hinge = Vec3::ZERO;
        let mut fwd = Vec3::ZERO;
        for k in 0..2 {
            let path = inp.leg_paths[k];
            let [hip, kn, ankle] = inp.knees[k];
            let (t, sh) = (c[kn] - c[hip], c[ankle] - c[kn]);
            let denom = t.length() * sh.length();
            if denom > 0.0 {
                let hcr = t.cross(sh) / denom;
                hinge += hcr;
                flexion += 0.5 * hcr.length();
            }
            let tip = c[*path.last().expect("path")];
            let shin = point_at(&c, path, 0.7);
            fwd += horizontal(tip - shin).normalize_or_zero();
        }
        let lln = ll.normalize_or_zero();
        knee.add(hinge.dot(lln), hinge.length());
        let left_dir = Vec3::Y.cross(fwd);
        foot.add(left_dir.dot(horizontal(lln)), left_dir.length());
        let la = horizontal(arm_point(&c, inp.arm_paths[0]) - arm_point(&c, inp.arm_paths[1]));
        // Positive when arms[0] is on the side of legs[0].
        arm.add(horizontal(lln).normalize_or_zero().dot(la), la.length());
        if si == 0 {
            facing0 = if hinge.length() > 0.1 {
                hinge.cross(Vec3::Y) * ll.dot(hinge).signum()
            } else {
                fwd
            };
        }
    }
    Votes {
        knee,
        foot,
        arm,
        flexion: flexion / samples.len() as f32,
        facing0,
    }
}

/// Decides left and right of the legs and arms.
pub fn decide(inp: &SideInput, samples: &[Vec<Vec3>], to_can: Mat3) -> SideDecision {
    let Votes {
        knee,
        foot,
        arm,
        flexion,
        facing0,
    } = votes(inp, samples, to_can);
    // The geometric verdict for the legs: knees, else feet, else weak knees.
    let geometric = if flexion > KNEE_FLEXION && knee.agrees(AGREES) {
        Some((SideCue::Knees, knee.sum > 0.0, knee.confidence()))
    } else if foot.agrees(AGREES) {
        Some((SideCue::Feet, foot.sum > 0.0, foot.confidence()))
    } else if knee.agrees(AGREES) {
        Some((SideCue::Knees, knee.sum > 0.0, knee.confidence()))
    } else {
        None
    };
    let (mut cue, leg0_left) = match (geometric, inp.leg_names) {
        (Some((_, left, conf)), Some(names)) if conf < SURE && names != left => {
            (SideCue::Names, names)
        }
        (Some((c, left, _)), _) => (c, left),
        (None, Some(names)) => (SideCue::Names, names),
        (None, None) => (SideCue::Guess, knee.sum + foot.sum >= 0.0),
    };
    let arm_geo = arm
        .agrees(ARMS_AGREE)
        .then_some((arm.sum > 0.0) == leg0_left);
    let arm0_left = match (arm_geo, inp.arm_names) {
        (Some(left), Some(names)) if arm.confidence() < SURE && names != left => {
            if cue != SideCue::Guess {
                cue = SideCue::Names;
            }
            names
        }
        (Some(left), _) => left,
        (None, Some(names)) => {
            if cue != SideCue::Guess {
                cue = SideCue::Names;
            }
            names
        }
        (None, None) => {
            cue = SideCue::Guess;
            (arm.sum >= 0.0) == leg0_left
        }
    };
    let names_agree = match (inp.leg_names, inp.arm_names) {
        (None, None) => None,
        (l, a) => Some(l.is_none_or(|l| l == leg0_left) && a.is_none_or(|a| a == arm0_left)),
    };
    // Facing from the hip line once the left leg is known.
    let facing = {
        let c: Vec<Vec3> = samples[0].iter().map(|&p| to_can * p).collect();
        let (l, r) = if leg0_left { (0, 1) } else { (1, 0) };
        let lat = horizontal(hip_point(&c, inp.leg_paths[l]) - hip_point(&c, inp.leg_paths[r]));
        let f = lat.cross(Vec3::Y);
        if f.length() > 0.0 { f } else { facing0 }
    };
    SideDecision {
        leg0_left,
        arm0_left,
        cue,
        confidence: [knee.confidence().max(foot.confidence()), arm.confidence()],
        names_agree,
        facing: facing.normalize_or_zero(),
    }
}
