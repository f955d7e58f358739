//! Pose features: per-group point clouds, in three forms. Pure functions of
//! an [`Analysis`] and a frame's global positions; no IO.
//!
//! Every form lives in the *canonical frame*: the file's up axis turned to
//! +Y (a proper rotation), the pelvis at the origin, lengths in units of the
//! skeleton's size measure. Heading and floor position are left as they are:
//! the alignment in [`crate::align`] removes them.
//!
//! * [`Form::Directions`] (the default): proportion-blind. Each group's chain
//!   is cut at its landmarks (hip, knee, ankle; shoulder, elbow, wrist) and
//!   each span is resampled by arc length into a fixed number of unit
//!   directions (38 in all, the same layout for every skeleton). The cloud
//!   is rebuilt from those directions with one canonical set of span
//!   lengths, so two skeletons with other proportions (a MakeHuman head far
//!   above its pelvis, short CMU hands) give the same cloud for the same
//!   pose.
//! * [`Form::Positions`]: the same 38 sample points, but at their real
//!   positions (root-relative, divided by the size measure): the paper's
//!   size-normalised cloud, with arc-length resampling for point matching.
//! * [`Form::Joints`]: the paper exactly: every node of a group (joints and
//!   End Sites, in hierarchy order), root-relative and size-normalised; two
//!   groups of different counts are matched by truncation at compare time.

use crate::format::bvh::Hierarchy;
use crate::skeleton::{Analysis, Group};
use glam::Vec3;

/// The three cloud forms.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Form {
    /// Landmark-span unit directions rebuilt with canonical lengths.
    #[default]
    Directions,
    /// Landmark-span sample points at their real (size-normalised) positions.
    Positions,
    /// Every joint of the group, truncated to the shorter group (the paper).
    Joints,
}

impl Form {
    pub fn name(self) -> &'static str {
        match self {
            Form::Directions => "directions",
            Form::Positions => "positions",
            Form::Joints => "joints",
        }
    }

    pub fn from_name(s: &str) -> Option<Form> {
        [Form::Directions, Form::Positions, Form::Joints]
            .into_iter()
            .find(|f| f.name() == s)
    }
}

/// Samples per landmark span, per group (indexed by `Group::index`): legs
/// (pelvis-hip, thigh, shank, foot), arms (clavicle, upper arm, forearm,
/// hand), spine (pelvis to neck base), head (neck base to head top).
///
/// The last span of a limb (foot, hand) is one direction: from the ankle or
/// wrist to the centroid of everything below it (toes, fingers), which is
/// the same for a CMU stub hand, a five-finger Mixamo hand and a hand whose
/// farthest leaf is the thumb.
pub const SPAN_SAMPLES: [&[usize]; 6] = [
    &[1, 3, 3, 1],
    &[1, 3, 3, 1],
    &[1, 3, 3, 1],
    &[1, 3, 3, 1],
    &[3],
    &[3],
];

/// Canonical span lengths as fractions of the size measure (mean leg, spine
/// and head length added): the medians over the 17 distinct rigs in shared/data/bvh
/// (`cargo run --release --example span_fractions -- FILES...`).
pub const CANONICAL_SPAN: [&[f32]; 6] = [
    &[0.05, 0.22, 0.22, 0.09],
    &[0.05, 0.22, 0.22, 0.09],
    &[0.11, 0.14, 0.13, 0.05],
    &[0.11, 0.14, 0.13, 0.05],
    &[0.17],
    &[0.22],
];

/// Number of points (and directions) per group in the resampled forms.
pub const fn group_points(g: usize) -> usize {
    let s = SPAN_SAMPLES[g];
    let mut n = 0;
    let mut i = 0;
    while i < s.len() {
        n += s[i];
        i += 1;
    }
    n
}

/// Total points in the resampled forms (38).
pub const POINTS: usize = group_points(0)
    + group_points(1)
    + group_points(2)
    + group_points(3)
    + group_points(4)
    + group_points(5);

/// Start of each group's points in the resampled layout, plus the end.
pub const fn layout_offsets() -> [usize; 7] {
    let mut o = [0usize; 7];
    let mut g = 0;
    while g < 6 {
        o[g + 1] = o[g] + group_points(g);
        g += 1;
    }
    o
}

/// A pose as per-group points.
#[derive(Clone, Debug, PartialEq)]
pub struct Cloud {
    pub points: Vec<Vec3>,
    /// Group `g` is `points[offsets[g]..offsets[g + 1]]`.
    pub offsets: [usize; 7],
}

impl Cloud {
    pub fn group(&self, g: Group) -> &[Vec3] {
        &self.points[self.offsets[g.index()]..self.offsets[g.index() + 1]]
    }
}

/// Precomputed sampling plan for one analysed skeleton.
#[derive(Clone, Debug)]
pub struct Describer {
    /// Per group, per span: the node path of the span.
    spans: [Vec<Vec<usize>>; 6],
    /// Per group: every node of the group, in hierarchy order (Joints form).
    members: [Vec<usize>; 6],
    /// Per limb group: the nodes below the wrist / ankle, whose centroid
    /// ends the hand / foot span (empty for the spine and head).
    distal: [Vec<usize>; 6],
    pelvis: usize,
    to_canonical: glam::Mat3,
    inv_size: f32,
}

/// Points at arc fractions `k / count`, `k = 0..=count`, along a node path.
fn resample(pos: &[Vec3], path: &[usize], count: usize, out: &mut Vec<Vec3>) {
    out.clear();
    let mut acc = Vec::with_capacity(path.len());
    let mut total = 0.0f32;
    acc.push(0.0);
    for w in path.windows(2) {
        total += pos[w[0]].distance(pos[w[1]]);
        acc.push(total);
    }
    let mut seg = 0usize;
    for k in 0..=count {
        let target = total * k as f32 / count as f32;
        while seg + 1 < acc.len() - 1 && acc[seg + 1] < target {
            seg += 1;
        }
        if path.len() < 2 || total <= 0.0 {
            out.push(pos[path[0]]);
            continue;
        }
        if k == count {
            // Exactly the last node: an interpolated end could be off by an
            // ulp and give the next span a spurious direction.
            out.push(pos[path[path.len() - 1]]);
            continue;
        }
        let (a, b) = (acc[seg], acc[seg + 1]);
        let t = if b > a {
            ((target - a) / (b - a)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push(pos[path[seg]].lerp(pos[path[seg + 1]], t));
    }
}

impl Describer {
    pub fn new(h: &Hierarchy, an: &Analysis) -> Self {
        let mut spans: [Vec<Vec<usize>>; 6] = Default::default();
        for g in Group::ALL {
            let gi = g.index();
            let chain = &an.chains[gi];
            let marks = &an.landmarks[gi];
            // Positions of the landmarks along the chain (in order).
            let mut idx = Vec::with_capacity(marks.len());
            for &m in marks {
                let from = idx.last().copied().unwrap_or(0);
                let p = chain[from..]
                    .iter()
                    .position(|&v| v == m)
                    .map(|p| p + from)
                    .unwrap_or(from);
                idx.push(p);
            }
            let want = SPAN_SAMPLES[gi].len();
            let mut s = Vec::with_capacity(want);
            for w in idx.windows(2) {
                s.push(chain[w[0]..=w[1]].to_vec());
            }
            // A landmark list of another length than the layout wants (it
            // cannot happen for an analysis made by `skeleton`): fall back to
            // equal arc spans of the whole chain.
            if s.len() != want {
                s = vec![chain.clone(); want];
            }
            // Arms and the head start at their own first joint, not at the
            // chest joint they hang from: rigs differ in where on the chest
            // bone they attach (CMU's ASF hangs them at the end of the
            // thorax bone, its BVH exports at its start).
            if matches!(g, Group::LeftArm | Group::RightArm | Group::Head) && s[0].len() > 2 {
                s[0].remove(0);
            }
            spans[gi] = s;
        }
        let mut members: [Vec<usize>; 6] = Default::default();
        for (i, g) in an.groups.iter().enumerate() {
            members[g.index()].push(i);
        }
        let mut distal: [Vec<usize>; 6] = Default::default();
        for g in [
            Group::LeftLeg,
            Group::RightLeg,
            Group::LeftArm,
            Group::RightArm,
        ] {
            let gi = g.index();
            let Some(&wrist) = spans[gi].last().and_then(|s| s.first()) else {
                continue;
            };
            // Nodes whose parent chain reaches the wrist (file order puts
            // parents first, so one pass suffices).
            let mut below = vec![false; h.nodes.len()];
            below[wrist] = true;
            for (i, node) in h.nodes.iter().enumerate() {
                if let Some(p) = node.parent
                    && below[p]
                    && an.groups[i] == g
                {
                    below[i] = true;
                    distal[gi].push(i);
                }
            }
        }
        Describer {
            spans,
            members,
            distal,
            pelvis: an.pelvis,
            to_canonical: an.to_canonical,
            inv_size: if an.size > 0.0 { 1.0 / an.size } else { 1.0 },
        }
    }

    /// The sample points of group `gi`, its attachment first: one more
    /// point than the group has directions.
    fn sample_group(&self, pos: &[Vec3], gi: usize, out: &mut Vec<Vec3>) {
        out.clear();
        let mut buf = Vec::new();
        let spans = &self.spans[gi];
        for (k, (span, &count)) in spans.iter().zip(SPAN_SAMPLES[gi]).enumerate() {
            let last = k + 1 == spans.len();
            if last && !self.distal[gi].is_empty() {
                let c = self.distal[gi].iter().map(|&i| pos[i]).sum::<Vec3>()
                    / self.distal[gi].len() as f32;
                let from = pos[span[0]];
                if out.is_empty() {
                    out.push(from);
                }
                for j in 1..=count {
                    out.push(from.lerp(c, j as f32 / count as f32));
                }
                continue;
            }
            resample(pos, span, count, &mut buf);
            let skip = usize::from(!out.is_empty());
            out.extend_from_slice(&buf[skip..]);
        }
    }

    /// Lengths of each group's spans in a frame, as fractions of the size
    /// measure (how [`CANONICAL_SPAN`] was measured).
    pub fn span_fractions(&self, pos: &[Vec3]) -> [Vec<f32>; 6] {
        let mut out: [Vec<f32>; 6] = Default::default();
        let mut buf = Vec::new();
        for gi in 0..6 {
            self.sample_group(pos, gi, &mut buf);
            let mut k = 0;
            for &count in SPAN_SAMPLES[gi] {
                let l: f32 = buf[k..=k + count]
                    .windows(2)
                    .map(|w| w[0].distance(w[1]))
                    .sum();
                out[gi].push(l * self.inv_size);
                k += count;
            }
        }
        out
    }

    /// The 38 unit directions of a frame, in the canonical frame, group by
    /// group. A span of zero length takes the nearest direction of its group
    /// (or zero if the whole group has no length).
    pub fn directions(&self, pos: &[Vec3]) -> Vec<Vec3> {
        let mut out = Vec::with_capacity(POINTS);
        let mut buf = Vec::new();
        for gi in 0..6 {
            let start = out.len();
            self.sample_group(pos, gi, &mut buf);
            for w in buf.windows(2) {
                let d = self.to_canonical * (w[1] - w[0]);
                // Rounding-level lengths are zero-length spans, not
                // directions; so are overflowed (non-finite) ones.
                let d = if d.is_finite() && d.length() * self.inv_size > 1e-6 {
                    d.normalize()
                } else {
                    Vec3::ZERO
                };
                out.push(d);
            }
            let group = &mut out[start..];
            for k in 0..group.len() {
                if group[k] == Vec3::ZERO {
                    let near = (1..group.len()).find_map(|d| {
                        [k.checked_add(d), k.checked_sub(d)]
                            .into_iter()
                            .flatten()
                            .filter(|&j| j < group.len())
                            .map(|j| group[j])
                            .find(|v| *v != Vec3::ZERO)
                    });
                    group[k] = near.unwrap_or(Vec3::ZERO);
                }
            }
        }
        out
    }

    /// The cloud of a frame in the given form.
    pub fn cloud(&self, pos: &[Vec3], form: Form) -> Cloud {
        match form {
            Form::Directions => rebuild(&self.directions(pos)),
            Form::Positions => {
                let mut points = Vec::with_capacity(POINTS);
                let mut buf = Vec::new();
                let origin = pos[self.pelvis];
                for gi in 0..6 {
                    self.sample_group(pos, gi, &mut buf);
                    for p in &buf[1..] {
                        points.push(self.to_canonical * (*p - origin) * self.inv_size);
                    }
                }
                Cloud {
                    points,
                    offsets: layout_offsets(),
                }
            }
            Form::Joints => {
                let origin = pos[self.pelvis];
                let mut points = Vec::new();
                let mut offsets = [0usize; 7];
                for gi in 0..6 {
                    for &m in &self.members[gi] {
                        points.push(self.to_canonical * (pos[m] - origin) * self.inv_size);
                    }
                    offsets[gi + 1] = points.len();
                }
                Cloud { points, offsets }
            }
        }
    }
}

/// Rebuilds the [`Form::Directions`] cloud from the 38 directions: the spine
/// from the pelvis (origin), the legs from the pelvis, the arms and the head
/// from the top of the spine, each span with its canonical length.
pub fn rebuild(dirs: &[Vec3]) -> Cloud {
    let mut points = Vec::with_capacity(POINTS);
    rebuild_into(dirs, &mut points);
    Cloud {
        points,
        offsets: layout_offsets(),
    }
}

/// As [`rebuild`], into a reused buffer.
pub fn rebuild_into(dirs: &[Vec3], points: &mut Vec<Vec3>) {
    debug_assert_eq!(dirs.len(), POINTS);
    points.clear();
    points.resize(POINTS, Vec3::ZERO);
    let off = layout_offsets();
    let walk = |g: usize, start: Vec3, points: &mut Vec<Vec3>| -> Vec3 {
        let mut p = start;
        let mut k = off[g];
        for (span, &count) in CANONICAL_SPAN[g].iter().zip(SPAN_SAMPLES[g]) {
            let step = span / count as f32;
            for _ in 0..count {
                p += dirs[k] * step;
                points[k] = p;
                k += 1;
            }
        }
        p
    };
    let chest = walk(Group::Spine.index(), Vec3::ZERO, points);
    walk(Group::LeftLeg.index(), Vec3::ZERO, points);
    walk(Group::RightLeg.index(), Vec3::ZERO, points);
    walk(Group::LeftArm.index(), chest, points);
    walk(Group::RightArm.index(), chest, points);
    walk(Group::Head.index(), chest, points);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_42_points() {
        assert_eq!(POINTS, 38);
        assert_eq!(layout_offsets()[6], 38);
        for g in 0..6 {
            assert_eq!(SPAN_SAMPLES[g].len(), CANONICAL_SPAN[g].len());
        }
    }

    #[test]
    fn resample_hits_exact_fractions() {
        let pos = vec![
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 3.0, 0.0),
        ];
        let mut out = Vec::new();
        resample(&pos, &[0, 1, 2], 4, &mut out);
        let want = [
            Vec3::ZERO,
            Vec3::new(1.0, 0.0, 0.0),
            Vec3::new(1.0, 1.0, 0.0),
            Vec3::new(1.0, 2.0, 0.0),
            Vec3::new(1.0, 3.0, 0.0),
        ];
        for (a, b) in out.iter().zip(want) {
            assert!(a.abs_diff_eq(b, 1e-6), "{a} vs {b}");
        }
    }

    #[test]
    fn rebuild_uses_canonical_lengths() {
        let dirs = vec![Vec3::Y; POINTS];
        let c = rebuild(&dirs);
        let spine_top: f32 = CANONICAL_SPAN[4].iter().sum();
        let last_spine = c.group(Group::Spine).last().unwrap();
        assert!((last_spine.y - spine_top).abs() < 1e-6);
        let head_top = c.group(Group::Head).last().unwrap();
        assert!((head_top.y - spine_top - CANONICAL_SPAN[5][0]).abs() < 1e-6);
    }
}
