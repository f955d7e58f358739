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
