//! Stage 7: the up axis of the file, one of +-X, +-Y, +-Z: the axis of
//! head-minus-feet, from the OFFSET rest pose when that pose is anatomical
//! (spine and legs opposite), from the mean over the sampled frames
//! otherwise or when the frames clearly disagree (Bandai and Rokoko rest
//! poses point every bone along +X; the motion stands the body up). Also
//! the humanoid check that needs it: legs hang opposite the spine.

use super::{AnalysisError, Axis};
use glam::Vec3;

/// The legs must hang opposite the spine: the mean cosine of the angle
/// between pelvis->head and pelvis->feet below this (a humanoid standing
/// has about -1, a quadruped about 0, a lone hand about +1). Measured over
/// every frame (`cargo run --release --example side_cues -- $(find
/// ../shared/data/bvh -name '*.bvh')`): the 146 humanoid clips of the
/// working set are all at -0.454 or below (a crouching, bending mocapbank
/// clip; 14 clips above -0.8, all bending or jumping), MakeHuman's lone
/// hand files at +0.98, the test hand at +1.0.
pub const OPPOSITE_LEGS_COS: f32 = -0.35;

/// The rest pose is anatomical when the same cosine is below this in it.
pub const ANATOMICAL_REST_COS: f32 = -0.85;

/// The frames overrule an anatomical rest pose when their mean up vector's
/// dominant component is above this (they agree among themselves).
pub const FRAMES_OVERRULE: f32 = 0.6;

/// The up axis, given the head's tip, the legs' tips and the pelvis.
pub fn up_axis(
    rest: &[Vec3],
    samples: &[Vec<Vec3>],
    pelvis: usize,
    head_tip: usize,
    leg_tips: [usize; 2],
) -> Result<Axis, AnalysisError> {
    let up_vec = |p: &[Vec3]| -> Vec3 { p[head_tip] - 0.5 * (p[leg_tips[0]] + p[leg_tips[1]]) };
    let anatomical = |p: &[Vec3]| -> f32 {
        let s = (p[head_tip] - p[pelvis]).normalize_or_zero();
        let l = (0.5 * (p[leg_tips[0]] + p[leg_tips[1]]) - p[pelvis]).normalize_or_zero();
        s.dot(l)
    };
    let mut mean_up = Vec3::ZERO;
    let mut mean_cos = 0.0;
    for s in samples {
        mean_up += up_vec(s).normalize_or_zero();
        mean_cos += anatomical(s);
    }
    mean_up /= samples.len() as f32;
    mean_cos /= samples.len() as f32;
    if mean_cos > OPPOSITE_LEGS_COS {
        return Err(AnalysisError::LegsNotOpposite {
            degrees: mean_cos.clamp(-1.0, 1.0).acos().to_degrees(),
        });
    }
    let frames_up = Axis::nearest(mean_up);
    let strength = mean_up[frames_up.index].abs();
    let rest_ok = anatomical(rest) < ANATOMICAL_REST_COS && up_vec(rest).length() > 0.0;
    Ok(if rest_ok {
        let rest_up = Axis::nearest(up_vec(rest));
        if rest_up != frames_up && strength > FRAMES_OVERRULE {
            frames_up
        } else {
            rest_up
        }
    } else {
        frames_up
    })
}

/// The arms' tips reach this close to the floor the feet stand on (as a
/// share of the leg's length) on a quadruped's front legs; a standing
/// humanoid's hands hang at least half a leg above its feet, in a T-pose or
/// an A-pose rest.
pub const FRONT_FEET_HEIGHT: f32 = 0.25;

/// A spine (pelvis to head tip) this close to level (the sine of its
/// elevation) lies along the floor.
pub const LEVEL_SPINE: f32 = 0.5;

/// On four legs the pelvis stands at least this share of a leg above the
/// feet.
pub const PELVIS_ABOVE_FEET: f32 = 0.5;

/// Whether the skeleton stands on four legs: for some axis (taken as up,
/// whatever [`up_axis`] chose: a level spine can fool it), in the rest
/// pose, the pelvis stands above the feet, the arms' tips are within
/// [`FRONT_FEET_HEIGHT`] leg lengths of the feet's height, and the spine
/// lies level. The rest pose decides, not the frames: a crawling humanoid
/// is on all fours in its frames, and a running fox has its paws in the
/// air in most of them (glTF's Fox, `Run`); a humanoid's rest (a T- or
/// A-pose, standing or lying) has its pelvis level with its feet or its
/// hands away from them, on every axis.
pub fn stands_on_four(
    rest: &[Vec3],
    pelvis: usize,
    head_tip: usize,
    leg_tips: [usize; 2],
    arm_tips: [usize; 2],
    leg_len: f32,
) -> bool {
    let four = |p: &[Vec3], u: Vec3| -> bool {
        let feet = 0.5 * (p[leg_tips[0]] + p[leg_tips[1]]).dot(u);
        let hands = 0.5 * (p[arm_tips[0]] + p[arm_tips[1]]).dot(u);
        let spine = (p[head_tip] - p[pelvis]).normalize_or_zero();
        p[pelvis].dot(u) - feet > PELVIS_ABOVE_FEET * leg_len
            && (hands - feet).abs() < FRONT_FEET_HEIGHT * leg_len
            && spine.dot(u).abs() < LEVEL_SPINE
    };
    [
        Vec3::X,
        Vec3::NEG_X,
        Vec3::Y,
        Vec3::NEG_Y,
        Vec3::Z,
        Vec3::NEG_Z,
    ]
    .into_iter()
    .any(|u| four(rest, u))
}
