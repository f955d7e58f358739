//! Descriptor candidates measured side by side (issue 11): each turns a
//! frame of an analysed clip into points or directions and compares two
//! of them; the evaluation scores every candidate on the same pairs and
//! transforms and the numbers choose the product's descriptor.

use crate::align::{AlignSums, YawTransform};
use crate::clip::Clip;
use crate::descriptor::{Bone, DIRECTIONS, LAYOUT, base_weights, stick_figure};
use crate::skeleton::Group;
use glam::Vec3;

/// How a candidate compares two of its descriptions.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Metric {
    /// Points: Kovar's yaw and floor shift, mean point distance.
    Points,
    /// Unit directions: the best yaw alone, mean chord distance (missing
    /// bones skipped, as the product does).
    Directions,
}

/// One candidate descriptor.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Candidate {
    /// The 38 landmark-span directions rebuilt with canonical lengths
    /// (descriptor version 2).
    Spans38,
    /// Unit directions of each group's chain resampled by arc length
    /// (limbs 8, spine 4, head 4): the independent reference.
    ChainResampled,
    /// The product's landmark bone directions, every bone weighted alike.
    LandmarksEqual,
    /// The product's landmark bone directions weighted by canonical length
    /// (descriptor version 3, the default).
    Landmarks,
    /// As `Landmarks` with the head's direction added (skull to the
    /// head's highest leaf), weighted 0.09.
    LandmarksWithHeadTop,
    /// As `Landmarks` without the hands and feet.
    LandmarksCore,
    /// As `Landmarks` with hand and foot ending at the first node of the
    /// tip's path a quarter of the way to the tip (knuckles, the ball of
    /// the foot) instead of the mean of the hand's or foot's nodes.
    LandmarksPalm,
    /// As `Landmarks` with hand and foot ending at the limb's tip.
    LandmarksTip,
    /// The `Landmarks` directions walked with canonical lengths into a
    /// point cloud (the product's stick figure), compared as points.
    LandmarkCloud,
    /// As `Landmarks` with the neck measured from the shoulders' midpoint
    /// to the skull (not from the neck's first joint).
    LandmarksNeckFromShoulders,
}

impl Candidate {
    pub const ALL: [Candidate; 10] = [
        Candidate::Spans38,
        Candidate::ChainResampled,
        Candidate::LandmarksEqual,
        Candidate::Landmarks,
        Candidate::LandmarksWithHeadTop,
        Candidate::LandmarksCore,
        Candidate::LandmarksPalm,
        Candidate::LandmarksTip,
        Candidate::LandmarkCloud,
        Candidate::LandmarksNeckFromShoulders,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Candidate::Spans38 => "spans as a canonical cloud (v2)",
            Candidate::ChainResampled => "chains resampled by arc length (reference)",
            Candidate::LandmarksEqual => "landmark directions, equal weights",
            Candidate::Landmarks => "landmark directions by bone length (v3)",
            Candidate::LandmarksWithHeadTop => "v3 with the head top",
            Candidate::LandmarksCore => "v3 without hands and feet",
            Candidate::LandmarksPalm => "v3, hand and foot to knuckles and ball",
            Candidate::LandmarksTip => "v3, hand and foot to the tip",
            Candidate::LandmarkCloud => "v3 directions as a canonical cloud",
            Candidate::LandmarksNeckFromShoulders => "v3, neck from the shoulders",
        }
    }

    pub fn metric(self) -> Metric {
        match self {
            Candidate::Spans38 | Candidate::LandmarkCloud => Metric::Points,
            _ => Metric::Directions,
        }
    }

    /// The description of every frame of a clip.
    pub fn describe_all(self, clip: &Clip) -> Vec<Vec<Vec3>> {
        let v2 = (self == Candidate::Spans38).then(|| SpansV2::new(clip));
        (0..clip.frame_count())
            .map(|f| match &v2 {
                Some(v2) => v2.cloud(&clip.positions(f)),
                None => self.describe(clip, &clip.positions(f)),
            })
            .collect()
    }

    /// The description of one frame's global positions.
    pub fn describe(self, clip: &Clip, pos: &[Vec3]) -> Vec<Vec3> {
        let an = &clip.analysis;
        let c = an.to_canonical;
        let unit = |v: Vec3| (c * v).normalize_or_zero();
        match self {
            Candidate::Spans38 => SpansV2::new(clip).cloud(pos),
            Candidate::ChainResampled => {
                let mut out = Vec::new();
                for g in Group::ALL {
                    let n = match g {
                        Group::Spine | Group::Head => 4,
                        _ => 8,
                    };
                    let chain = &an.chains[g.index()];
                    let mut prev = crate::skeleton::point_at(pos, chain, 0.0);
                    for k in 1..=n {
                        let p = crate::skeleton::point_at(pos, chain, k as f32 / n as f32);
                        out.push(unit(p - prev));
                        prev = p;
                    }
                }
                out
            }
            Candidate::LandmarkCloud => {
                let d = clip.describer.directions(pos);
                stick_figure(&d).concat()
            }
            Candidate::LandmarksWithHeadTop => {
                let mut d = clip.describer.directions(pos).to_vec();
                let l = &an.landmarks;
                let v = c * (pos[l.head_top] - pos[l.skull]);
                d.push(if v.length() > 1e-6 * an.size {
                    v.normalize()
                } else {
                    Vec3::ZERO
                });
                d
            }
            Candidate::LandmarksNeckFromShoulders => {
                let mut d = clip.describer.directions(pos).to_vec();
                let l = &an.landmarks;
                let from = 0.5 * (pos[l.shoulders[0]] + pos[l.shoulders[1]]);
                let v = c * (pos[l.skull] - from);
                d[crate::descriptor::slot_of(Bone::Neck, Group::Head)] =
                    if v.length() > 1e-6 * an.size {
                        v.normalize()
                    } else {
                        Vec3::ZERO
                    };
                d
            }
            Candidate::LandmarksPalm | Candidate::LandmarksTip => {
                let mut d = clip.describer.directions(pos).to_vec();
                let l = &an.landmarks;
                for (k, s) in LAYOUT.iter().enumerate() {
                    let (g, start) = match s.bone {
                        Bone::Hand => (s.group, l.wrists[s.group.index() - 2]),
                        Bone::Foot => (s.group, l.ankles[s.group.index()]),
                        _ => continue,
                    };
                    let chain = &an.chains[g.index()];
                    let Some(at) = chain.iter().position(|&v| v == start) else {
                        continue;
                    };
                    let tip = *chain.last().expect("chain");
                    let reach = pos[tip].distance(pos[start]);
                    let end = if self == Candidate::LandmarksTip {
                        tip
                    } else {
                        chain[at..]
                            .iter()
                            .copied()
                            .find(|&v| pos[v].distance(pos[start]) >= 0.25 * reach)
                            .unwrap_or(tip)
                    };
                    let v = c * (pos[end] - pos[start]);
                    d[k] = if v.length() > 1e-6 * an.size {
                        v.normalize()
                    } else {
                        Vec3::ZERO
                    };
                }
                d
            }
            _ => clip.describer.directions(pos).to_vec(),
        }
    }

    /// Per-element weights.
    pub fn weights(self, n: usize) -> Vec<f32> {
        let mut w = base_weights();
        match self {
            Candidate::LandmarksEqual => w = [1.0; DIRECTIONS],
            Candidate::LandmarksWithHeadTop => {
                let mut v = w.to_vec();
                v.push(0.09);
                return v;
            }
            Candidate::LandmarksCore => {
                for (k, s) in LAYOUT.iter().enumerate() {
                    if matches!(s.bone, Bone::Hand | Bone::Foot) {
                        w[k] = 0.0;
                    }
                }
            }
            Candidate::Landmarks
            | Candidate::LandmarksPalm
            | Candidate::LandmarksTip
            | Candidate::LandmarksNeckFromShoulders => {}
            _ => return vec![1.0; n],
        }
        w.to_vec()
    }

    /// The distance of two descriptions.
    pub fn distance(self, a: &[Vec3], b: &[Vec3]) -> f32 {
        let w = self.weights(a.len());
        let mut sums = AlignSums::default();
        let pw = |p: Vec3, q: Vec3, wi: f32| match self.metric() {
            Metric::Directions => crate::align::pair_weight(p, q, wi),
            Metric::Points => wi,
        };
        for ((p, q), &wi) in a.iter().zip(b).zip(&w) {
            sums.add(*p, *q, pw(*p, *q, wi));
        }
        let t = match self.metric() {
            Metric::Points => sums.solve(),
            Metric::Directions => YawTransform {
                theta: sums.solve_rotation(),
                x0: 0.0,
                z0: 0.0,
            },
        };
        let (mut s, mut ws) = (0.0f32, 0.0f32);
        for ((p, q), &wi) in a.iter().zip(b).zip(&w) {
            let wi = pw(*p, *q, wi);
            s += wi * p.distance(t.apply(*q));
            ws += wi;
        }
        if ws > 0.0 { s / ws } else { 0.0 }
    }
}

/// Samples per landmark span of the version-2 descriptor, per group.
const SPAN_SAMPLES: [&[usize]; 6] = [
    &[1, 3, 3, 1],
    &[1, 3, 3, 1],
    &[1, 3, 3, 1],
    &[1, 3, 3, 1],
    &[3],
    &[3],
];

/// Canonical span lengths of the version-2 descriptor.
const CANONICAL_SPAN: [&[f32]; 6] = [
    &[0.05, 0.22, 0.22, 0.09],
    &[0.05, 0.22, 0.22, 0.09],
    &[0.11, 0.14, 0.13, 0.05],
    &[0.11, 0.14, 0.13, 0.05],
    &[0.17],
    &[0.22],
];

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

/// The version-2 descriptor (38 span directions rebuilt with canonical
/// lengths), computed from a version-3 analysis: what the product used
/// before, kept to measure against.
pub struct SpansV2 {
    spans: [Vec<Vec<usize>>; 6],
    distal: [Vec<usize>; 6],
    to_canonical: glam::Mat3,
    inv_size: f32,
}

impl SpansV2 {
    pub fn new(clip: &Clip) -> SpansV2 {
        let an = &clip.analysis;
        let l = &an.landmarks;
        let mut spans: [Vec<Vec<usize>>; 6] = Default::default();
        for g in Group::ALL {
            let gi = g.index();
            let chain = &an.chains[gi];
            let tip = *chain.last().expect("chain");
            let side = usize::from(matches!(g, Group::RightLeg | Group::RightArm));
            let marks: Vec<usize> = match g {
                Group::LeftLeg | Group::RightLeg => {
                    vec![chain[0], l.hips[side], l.knees[side], l.ankles[side], tip]
                }
                Group::LeftArm | Group::RightArm => {
                    vec![
                        chain[0],
                        l.shoulders[side],
                        l.elbows[side],
                        l.wrists[side],
                        tip,
                    ]
                }
                Group::Spine | Group::Head => vec![chain[0], tip],
            };
            let mut idx = Vec::with_capacity(marks.len());
            for &m in &marks {
                let from = idx.last().copied().unwrap_or(0);
                let p = chain[from..]
                    .iter()
                    .position(|&v| v == m)
                    .map(|p| p + from)
                    .unwrap_or(from);
                idx.push(p);
            }
            let want = SPAN_SAMPLES[gi].len();
            let mut s: Vec<Vec<usize>> = idx
                .windows(2)
                .map(|w| chain[w[0]..=w[1]].to_vec())
                .collect();
            if s.len() != want {
                s = vec![chain.clone(); want];
            }
            if matches!(g, Group::LeftArm | Group::RightArm | Group::Head) && s[0].len() > 2 {
                s[0].remove(0);
            }
            spans[gi] = s;
        }
        let mut distal: [Vec<usize>; 6] = Default::default();
        distal[0] = l.feet[0].clone();
        distal[1] = l.feet[1].clone();
        distal[2] = l.hands[0].clone();
        distal[3] = l.hands[1].clone();
        SpansV2 {
            spans,
            distal,
            to_canonical: an.to_canonical,
            inv_size: if an.size > 0.0 { 1.0 / an.size } else { 1.0 },
        }
    }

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

    /// The 38 points of a frame: span directions walked with canonical
    /// lengths (spine and legs from the pelvis, arms and head from the top
    /// of the spine).
    pub fn cloud(&self, pos: &[Vec3]) -> Vec<Vec3> {
        let mut dirs = Vec::with_capacity(38);
        let mut buf = Vec::new();
        for gi in 0..6 {
            self.sample_group(pos, gi, &mut buf);
            for w in buf.windows(2) {
                let d = self.to_canonical * (w[1] - w[0]);
                dirs.push(if d.is_finite() && d.length() * self.inv_size > 1e-6 {
                    d.normalize()
                } else {
                    Vec3::ZERO
                });
            }
        }
        let mut points = vec![Vec3::ZERO; dirs.len()];
        let mut off = [0usize; 7];
        for g in 0..6 {
            off[g + 1] = off[g] + SPAN_SAMPLES[g].iter().sum::<usize>();
        }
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
        let chest = walk(4, Vec3::ZERO, &mut points);
        walk(0, Vec3::ZERO, &mut points);
        walk(1, Vec3::ZERO, &mut points);
        walk(2, chest, &mut points);
        walk(3, chest, &mut points);
        walk(5, chest, &mut points);
        points
    }
}

/// A candidate's pair score (see [`super::score_frames`]).
pub fn score(
    c: Candidate,
    a: &Clip,
    b: &Clip,
    truth: &(dyn Fn(usize) -> i64 + Sync),
) -> super::PairScore {
    let (qa, tb) = (c.describe_all(a), c.describe_all(b));
    super::score_frames(
        qa.len(),
        tb.len(),
        truth,
        &|i, j| c.distance(&qa[i], &tb[j]),
        &|j, k| c.distance(&tb[j], &tb[k]),
    )
}
