//! Stage 5: the hinge of a limb (hip, knee, ankle; shoulder, elbow,
//! wrist), found from where the chain bends in the motion, so inserted
//! mid-bone and twist joints do not split a bone.

use super::median;
use glam::Vec3;

/// Bones whose angle changes by less than this over the sampled frames are
/// one segment (an inserted or twist joint does not bend the limb).
pub const COLLINEAR_DEGREES: f32 = 3.0;

/// In a limb that moves, a bend over this in some frame is a joint even
/// when it holds still (a hand on a rail while the shoulder turns). Twist
/// and helper joints set at a fixed angle stay below it: MakeHuman's, the
/// largest seen, reach 22 degrees. (A limb that holds still as a whole,
/// like a rider's arms on the handlebars, which vary by under 2 degrees
/// over a clip, takes every bend as a joint.)
pub const HELD_BEND_DEGREES: f32 = 30.0;

/// Upper and lower limb are within this factor of each other in length
/// (thigh and shank, upper arm and forearm, in every rig of the working set;
/// a clavicle can be as long as a forearm, so it is not a limb segment).
pub const SEGMENT_RATIO: f32 = 2.0;

/// Each of upper and lower limb is at least this share of the chain (knees
/// and elbows sit at 45-65% of the arc in every rig seen).
pub const MIN_SEGMENT_SHARE: f32 = 0.18;

/// A pair's middle joint lies within this share of the chain of the knee's
/// or elbow's place (45-65% of the arc in every rig seen): a clavicle and
/// the bone before it are not upper and lower arm.
pub const MAX_OFF_CENTRE: f32 = 0.25;

/// The segment ending at the distal hub, over this share of the way to it,
/// is upper and lower limb merged (a one-frame straight T-pose): the shares
/// place the hinge in it.
pub const MERGED_SHARE: f32 = 0.6;

/// Where a straight limb's hinge joints sit, as shares of the chain's arc
/// from its attachment: the version-2 descriptor's canonical span lengths
/// (the medians over the working set's 17 rigs: pelvis-hip 0.05, thigh
/// 0.22, shank 0.22, foot 0.09; clavicle 0.11, upper arm 0.14, forearm
/// 0.13, hand 0.05) accumulated. Used only for a limb that never bends (a
/// one-frame T-pose), whose hinge the motion cannot show.
pub const LEG_FRACTIONS: [f32; 3] = [0.086, 0.466, 0.845];
/// See [`LEG_FRACTIONS`].
pub const ARM_FRACTIONS: [f32; 3] = [0.256, 0.581, 0.884];

/// A knee or elbow is nearly straight in the rest pose (T-pose, A-pose:
/// under 20 degrees in the working set), the bend from a hip or collar
/// connector into the limb is not (near 90 degrees): a pair of segments
/// bent past this at its middle joint at rest is taken only when no
/// straight one qualifies (RobotExpressive's footless legs, whose hip
/// connector is as long as the thigh).
pub const REST_BENT_DEGREES: f32 = 45.0;

/// A bone shorter than this (file units) is a zero-length bone.
pub const ZERO_BONE: f32 = 1e-6;

/// The three joints of a limb's hinge: hip, knee and ankle, or shoulder,
/// elbow and wrist, as positions in `path` (attachment first, tip last).
///
/// In a limb that moves, bones whose angle stays within 3 degrees of
/// constant over the sampled frames, and below [`HELD_BEND_DEGREES`], are
/// merged into one *segment*, so inserted mid-bone joints and twist joints (collinear, or
/// set at a fixed angle) do not split a bone. When the limb has a distal
/// hub (a hand with fingers, a foot with toes: `distal_hub`, a position in
/// `path`), that hub is the wrist or ankle and the two segments before it
/// are the upper and lower limb. Otherwise the upper and lower limb are the
/// consecutive pair of segments, each at least 18% of the chain and within
/// a factor 2 of each other, whose middle joint is nearest the knee's or
/// elbow's share of the chain (`straight[1]`; a clavicle can be as long as
/// a forearm), a pair ending at an End Site tip (`tip_is_end_site`: a hand
/// End Site can be 60% of the forearm) only when no other qualifies. When
/// the limb is straight in every frame (a one-frame T-pose), or upper and
/// lower limb form one segment (over 60% of the way to the hub, or the
/// longest when no pair qualifies), its nodes nearest `straight` (shares
/// of the arc, [`LEG_FRACTIONS`] or [`ARM_FRACTIONS`]) are taken, the
/// distal one being the hub if there is one; a merged segment ending at a
/// bend before the tip is split at its arc midpoint instead (its end is the
/// ankle or wrist).
pub fn hinge_joints(
    path: &[usize],
    rest: &[Vec3],
    samples: &[Vec<Vec3>],
    distal_hub: Option<usize>,
    straight: [f32; 3],
    tip_is_end_site: bool,
) -> [usize; 3] {
    let [a, b, c] = hinge_choice(path, rest, samples, distal_hub, straight, tip_is_end_site);
    // An End Site has no rotation: it cannot be the wrist or ankle. A joint
    // between the middle joint and it is (the limb's last bone is the hand
    // or foot, in line with the forearm or shank: the Biovision example's),
    // the one nearest the wrist's or ankle's share of the chain.
    // A leaf joint past a zero-length End Site (a finger joint of a
    // rigid hand, Xia's `RightHandIndex1`) competes with the joints before
    // it on the same share.
    let len = |k: usize| span(path, samples, k - 1, k);
    let last = path.len() - 1;
    let zero_tip = tip_is_end_site && last >= 1 && len(last) <= ZERO_BONE;
    let end_site_wrist = tip_is_end_site && c == last;
    let leaf_wrist = zero_tip && c + 1 == last;
    if (end_site_wrist || leaf_wrist) && c > b + 1 {
        let mut arc = vec![0.0f32; path.len()];
        for k in 1..path.len() {
            arc[k] = arc[k - 1] + len(k);
        }
        let total = arc[last].max(f32::MIN_POSITIVE);
        let upto = if leaf_wrist { c + 1 } else { c };
        // A joint inside a bone (a twist joint: the bones before and after
        // it in line in every frame) is not a hinge; it competes only when
        // every candidate is one.
        let candidates: Vec<usize> = (b + 1..upto).filter(|&k| len(k) > ZERO_BONE).collect();
        let hinges: Vec<usize> = candidates
            .iter()
            .copied()
            .filter(|&k| !inside_a_bone(path, samples, k))
            .collect();
        let pool = if hinges.is_empty() {
            candidates
        } else {
            hinges
        };
        if let Some(w) = pool.into_iter().min_by(|&x, &y| {
            (arc[x] / total - straight[2])
                .abs()
                .total_cmp(&(arc[y] / total - straight[2]).abs())
        }) {
            return [a, b, w];
        }
    }
    [a, b, c]
}

/// Whether path position `k` lies inside a bone: the bones before and
/// after it (of non-zero length) stay in line, within
/// [`COLLINEAR_DEGREES`], in every sampled frame (an inserted or twist
/// joint; a wrist that never bends is one too).
fn inside_a_bone(path: &[usize], samples: &[Vec<Vec3>], k: usize) -> bool {
    if k == 0 || k + 1 >= path.len() {
        return false;
    }
    let limit = COLLINEAR_DEGREES.to_radians().cos();
    samples.iter().all(|s| {
        let a = s[path[k]] - s[path[k - 1]];
        let b = s[path[k + 1]] - s[path[k]];
        a.length() > ZERO_BONE
            && b.length() > ZERO_BONE
            && a.normalize().dot(b.normalize()) >= limit
    })
}

/// The least and greatest angle (radians) between the two directions
/// `dirs` gives in each sample (a zero direction counts as at right
/// angles).
pub fn angle_range(samples: &[Vec<Vec3>], dirs: impl Fn(&[Vec3]) -> (Vec3, Vec3)) -> (f32, f32) {
    // `acos` does not increase (every f32 in [-1, 1] checked on glibc's),
    // so the least angle is that of the greatest cosine and the greatest
    // that of the least: two `acos` in all, not one a sample.
    let (lo, hi) = samples
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), s| {
            let (a, b) = dirs(s);
            let c = a
                .normalize_or_zero()
                .dot(b.normalize_or_zero())
                .clamp(-1.0, 1.0);
            (lo.min(c), hi.max(c))
        });
    if hi < lo {
        // No samples.
        return (f32::INFINITY, 0.0);
    }
    (hi.acos(), lo.acos())
}

/// The median distance, over the samples, between path positions `a` and
/// `b`.
fn span(path: &[usize], samples: &[Vec<Vec3>], a: usize, b: usize) -> f32 {
    median(
        samples
            .iter()
            .map(|s| s[path[a]].distance(s[path[b]]))
            .collect(),
    )
}

/// The articulations of a limb among `nodes` (path positions with a bone
/// before them): its first and last node and the bends between them.
fn articulations(
    path: &[usize],
    samples: &[Vec<Vec3>],
    nodes: &[usize],
    distal_hub: Option<usize>,
) -> Vec<usize> {
    // In a limb that moves (some angle of it changes by
    // more than COLLINEAR_DEGREES over three or more frames): where the
    // angle changes, or is bent past HELD_BEND_DEGREES (a held elbow); a
    // small bend that never changes (a twist joint set at an angle, as
    // MakeHuman's are) is not a joint of the limb. In a limb that holds
    // still, or with fewer than three frames, the frames cannot tell: any
    // bend is. The hub is one either way.
    let limit = COLLINEAR_DEGREES.to_radians();
    let ranges: Vec<(f32, f32)> = nodes
        .windows(3)
        .map(|w| {
            angle_range(samples, |s| {
                (s[path[w[1]]] - s[path[w[0]]], s[path[w[2]]] - s[path[w[1]]])
            })
        })
        .collect();
    let moving = samples.len() >= 3 && ranges.iter().any(|&(lo, hi)| hi - lo > limit);
    let mut joints = vec![nodes[0]];
    for (w, &(lo, hi)) in nodes.windows(3).zip(&ranges) {
        let bends = if moving {
            hi - lo > limit || hi > HELD_BEND_DEGREES.to_radians()
        } else {
            hi > limit
        };
        if bends || Some(w[1]) == distal_hub {
            joints.push(w[1]);
        }
    }
    joints.push(*nodes.last().expect("non-empty"));
    joints
}

/// The nodes nearest the anatomical shares of the arc (the distal one the
/// hub, when given): for a limb whose bends do not show its hinge.
fn by_shares(
    path: &[usize],
    samples: &[Vec<Vec3>],
    nodes: &[usize],
    straight: [f32; 3],
    hub: Option<usize>,
) -> Option<[usize; 3]> {
    let seg_len = |a: usize, b: usize| span(path, samples, a, b);
    let mut arc = vec![0.0f32; nodes.len()];
    for k in 1..nodes.len() {
        arc[k] = arc[k - 1] + seg_len(nodes[k - 1], nodes[k]);
    }
    let span = match hub {
        Some(hb) => arc[nodes.iter().position(|&n| n == hb)?] / straight[2],
        None => arc[nodes.len() - 1],
    };
    let mut picked = [0usize; 3];
    let mut from = 1;
    for (i, f) in straight.iter().enumerate() {
        if i == 2
            && let Some(hb) = hub
        {
            picked[2] = hb;
            break;
        }
        let upto = (nodes.len() - (2 - i)).max(from + 1).min(nodes.len());
        let k = (from..upto).min_by(|&x, &y| {
            (arc[x] - f * span)
                .abs()
                .total_cmp(&(arc[y] - f * span).abs())
        })?;
        picked[i] = nodes[k];
        from = k + 1;
    }
    (picked[0] < picked[1] && picked[1] < picked[2]).then_some(picked)
}

/// Path positions `a`, the node nearest the arc midpoint between `a` and
/// `b`, and `b`.
fn split(path: &[usize], samples: &[Vec<Vec3>], nodes: &[usize], a: usize, b: usize) -> [usize; 3] {
    let seg_len = |x: usize, y: usize| span(path, samples, x, y);
    let half = 0.5 * seg_len(a, b);
    let mut best = (f32::INFINITY, a);
    let mut acc = 0.0;
    for w in nodes.windows(2).filter(|w| w[0] >= a && w[1] <= b) {
        acc += seg_len(w[0], w[1]);
        let d = (acc - half).abs();
        if w[1] < b && d < best.0 {
            best = (d, w[1]);
        }
    }
    if best.1 == a {
        [a, (a + b) / 2, b]
    } else {
        [a, best.1, b]
    }
}

fn hinge_choice(
    path: &[usize],
    rest: &[Vec3],
    samples: &[Vec<Vec3>],
    distal_hub: Option<usize>,
    straight: [f32; 3],
    tip_is_end_site: bool,
) -> [usize; 3] {
    let seg_len = |a: usize, b: usize| span(path, samples, a, b);
    let last = path.len() - 1;
    let fallback = [0, last / 2, last];
    // Path positions with a bone of non-zero length before them.
    let mut nodes = vec![0usize];
    for k in 1..path.len() {
        let prev = *nodes.last().expect("non-empty");
        if samples
            .iter()
            .any(|s| s[path[k]].distance(s[path[prev]]) > ZERO_BONE)
        {
            nodes.push(k);
        }
    }
    if nodes.len() < 3 {
        return fallback;
    }
    let joints = articulations(path, samples, &nodes, distal_hub);
    let total: f32 = joints.windows(2).map(|w| seg_len(w[0], w[1])).sum();
    let by_shares = |hub: Option<usize>| by_shares(path, samples, &nodes, straight, hub);
    let hub_at = distal_hub.and_then(|h| joints.iter().position(|&j| j == h));
    if joints.len() == 2 + usize::from(hub_at.is_some())
        && let Some(p) = by_shares(hub_at.map(|h| joints[h]))
    {
        // Straight in every frame.
        return p;
    }
    let split = |a: usize, b: usize| split(path, samples, &nodes, a, b);
    if let Some(hub) = distal_hub
        && let Some(h) = joints.iter().position(|&j| j == hub)
    {
        if h >= 2 {
            let (l1, l2) = (
                seg_len(joints[h - 2], joints[h - 1]),
                seg_len(joints[h - 1], hub),
            );
            if l1.max(l2) < SEGMENT_RATIO * l1.min(l2) {
                return [joints[h - 2], joints[h - 1], hub];
            }
        }
        let to_hub: f32 = joints[..=h].windows(2).map(|w| seg_len(w[0], w[1])).sum();
        if h >= 1 && seg_len(joints[h - 1], hub) > MERGED_SHARE * to_hub {
            return by_shares(Some(hub)).unwrap_or_else(|| split(joints[h - 1], hub));
        }
    }
    // The pair whose middle joint is nearest the knee's or elbow's place
    // on the chain (`straight[1]`: 0.47 of a leg, 0.58 of an arm); a pair
    // whose distal joint is the chain's tip when that is an End Site past
    // the wrist (the hand itself, however long) only when no other pair
    // qualifies. A tip that is a joint (a leaf wrist) or an End Site on a
    // zero-length bone (Bandai's hands) is a wrist like any other.
    let last_joint = if tip_is_end_site {
        path.len() - 1
    } else {
        usize::MAX
    };
    // A wrist or ankle is never past the hub its fingers or toes branch
    // from.
    let last_pair = hub_at.map_or(joints.len(), |h| h + 1);
    let rest_bend = |a: usize, b: usize, c: usize| -> f32 {
        let u = (rest[path[b]] - rest[path[a]]).normalize_or_zero();
        let v = (rest[path[c]] - rest[path[b]]).normalize_or_zero();
        u.dot(v).clamp(-1.0, 1.0).acos().to_degrees()
    };
    let mut best: Option<(bool, bool, usize, f32)> = None;
    let mut arc = 0.0;
    for k in 2..last_pair {
        let (l1, l2) = (
            seg_len(joints[k - 2], joints[k - 1]),
            seg_len(joints[k - 1], joints[k]),
        );
        arc += l1;
        let off_centre = (arc / total - straight[1]).abs();
        let to_tip = joints[k] == last_joint;
        let bent = rest_bend(joints[k - 2], joints[k - 1], joints[k]) > REST_BENT_DEGREES;
        if l1 >= MIN_SEGMENT_SHARE * total
            && l2 >= MIN_SEGMENT_SHARE * total
            && l1.max(l2) < SEGMENT_RATIO * l1.min(l2)
            && off_centre <= MAX_OFF_CENTRE
            && best.is_none_or(|(b, t, _, o)| (bent, to_tip, off_centre) < (b, t, o))
        {
            best = Some((bent, to_tip, k, off_centre));
        }
    }
    if let Some((_, _, k, _)) = best {
        return [joints[k - 2], joints[k - 1], joints[k]];
    }
    // A hub and no pair before it within a factor 2 (a robot's forearm
    // twice its upper arm): the shares place shoulder and elbow, the hub
    // is the wrist.
    if let Some(p) = hub_at.and_then(|h| by_shares(Some(joints[h]))) {
        return p;
    }
    // No pair qualifies: upper and lower limb are merged in the longest
    // segment. When it starts at a bend, the hip or shoulder is that bend
    // or the segment's node nearest its share of the chain, and the knee
    // or elbow and the ankle or wrist are the nodes after it nearest their
    // anatomical shares of the rest (a straight arm held
    // still, whose hand may have no length); from the limb's attachment,
    // the shares of the whole chain place all three.
    let k = (1..joints.len())
        .max_by(|&x, &y| {
            seg_len(joints[x - 1], joints[x]).total_cmp(&seg_len(joints[y - 1], joints[y]))
        })
        .expect("two joints");
    let (start, end) = (joints[k - 1], joints[k]);
    if start != nodes[0]
        && let Some(p) = merged_segment(path, samples, &nodes, (start, end), straight)
    {
        return p;
    }
    by_shares(None).unwrap_or_else(|| split(start, end))
}

/// Hip, knee and ankle (shoulder, elbow, wrist) when upper and lower limb
/// are merged in the segment `start..end` (path positions) that starts at
/// a bend: the hip or shoulder is that bend or the segment's node nearest
/// its share of the chain (a clavicle in line with the arm), the others
/// the nodes after it nearest their anatomical shares of the rest.
/// `nodes` are the path positions with a bone before them.
fn merged_segment(
    path: &[usize],
    samples: &[Vec<Vec3>],
    nodes: &[usize],
    (start, end): (usize, usize),
    straight: [f32; 3],
) -> Option<[usize; 3]> {
    let seg_len = |a: usize, b: usize| span(path, samples, a, b);
    // The hip or shoulder: the segment's start, or a node of it nearer
    // its share of the whole chain (a clavicle in line with the arm).
    let mut chain_arc = vec![0.0f32; nodes.len()];
    for i in 1..nodes.len() {
        chain_arc[i] = chain_arc[i - 1] + seg_len(nodes[i - 1], nodes[i]);
    }
    let whole = chain_arc[nodes.len() - 1].max(f32::MIN_POSITIVE);
    let at = |v: usize| chain_arc[nodes.iter().position(|&n| n == v).expect("a node")] / whole;
    let in_segment: Vec<usize> = nodes
        .iter()
        .copied()
        .filter(|&v| v >= start && v <= end)
        .collect();
    let root = in_segment[..in_segment.len().saturating_sub(2).max(1)]
        .iter()
        .copied()
        .min_by(|&x, &y| {
            (at(x) - straight[0])
                .abs()
                .total_cmp(&(at(y) - straight[0]).abs())
        })
        .unwrap_or(start);
    let inside: Vec<usize> = nodes
        .iter()
        .copied()
        .filter(|&v| v > root && v <= end)
        .collect();
    let mut arc = Vec::with_capacity(inside.len());
    let mut prev = root;
    let mut acc = 0.0f32;
    for &v in &inside {
        acc += seg_len(prev, v);
        arc.push(acc);
        prev = v;
    }
    let span = acc.max(f32::MIN_POSITIVE);
    // A segment ending at a bend before the tip ends at the ankle or
    // wrist (the foot or hand bends off it); one ending at the tip
    // holds the foot or hand too.
    let ends_at_bend = end != *nodes.last().expect("non-empty");
    let share = |i: usize| {
        let to = if ends_at_bend { straight[2] } else { 1.0 };
        (straight[i] - straight[0]) / (to - straight[0])
    };
    let nearest = |range: std::ops::Range<usize>, f: f32| {
        range.min_by(|&x, &y| {
            (arc[x] / span - f)
                .abs()
                .total_cmp(&(arc[y] / span - f).abs())
        })
    };
    if ends_at_bend
        && inside.len() >= 2
        && let Some(m) = nearest(0..inside.len() - 1, share(1))
    {
        return Some([root, inside[m], end]);
    }
    if inside.len() >= 2
        && let Some(m) = nearest(0..inside.len() - 1, share(1))
        && let Some(w) = nearest(m + 1..inside.len(), share(2))
    {
        return Some([root, inside[m], inside[w]]);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The range as the angles themselves give it, one `acos` a sample.
    fn angle_range_by_angles(samples: &[Vec<Vec3>]) -> (f32, f32) {
        samples.iter().fold((f32::INFINITY, 0.0f32), |(lo, hi), s| {
            let x = s[0]
                .normalize_or_zero()
                .dot(s[1].normalize_or_zero())
                .clamp(-1.0, 1.0)
                .acos();
            (lo.min(x), hi.max(x))
        })
    }

    fn vec3() -> impl Strategy<Value = Vec3> {
        // Zero vectors and exact opposites included.
        prop_oneof![
            Just(Vec3::ZERO),
            Just(Vec3::X),
            Just(-Vec3::X),
            (-10.0f32..10.0, -10.0f32..10.0, -10.0f32..10.0)
                .prop_map(|(x, y, z)| Vec3::new(x, y, z)),
        ]
    }

    proptest! {
        #[test]
        fn angle_range_is_the_least_and_greatest_angle(
            samples in proptest::collection::vec((vec3(), vec3()).prop_map(|(a, b)| vec![a, b]), 0..40)
        ) {
            let got = angle_range(&samples, |s| (s[0], s[1]));
            prop_assert_eq!(got, angle_range_by_angles(&samples));
        }
    }
}
