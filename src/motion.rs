//! Motion search (the paper's future work): stored stretches of motion like
//! a query stretch, by pose and velocity, so that a walk cycle matches walk
//! cycles and not a standing pose held still.
//!
//! A stretch of duration `T` is [`SAMPLES`] poses at evenly spaced times
//! (each clip sampled at its own frame rate, nearest frame). Two stretches
//! are turned once, as a whole (the closed-form turn about the up axis over
//! every direction of every sample: the pose search's alignment extended in
//! time), and their distance is
//!
//! ```text
//! d = (1 / S) sum_j |q_j - R x_j|  +  VELOCITY_WEIGHT (1 / S) sum_j |dq_j - R dx_j|
//! ```
//!
//! with `S` = [`SAMPLES`], `|.|` the pose distance (the weighted mean chord
//! of the directions, `crate::align::distance`) and `dq_j = q_{j+1} - q_j`
//! the change of each direction between samples (`S - 1` of them, summed
//! and divided by `S` like the pose term); the second term is the difference
//! of velocities over the stretch, so a stretch held still and a moving one
//! differ by how far the moving one turns even when their middle poses are
//! the same.
//!
//! The indexed search takes the [`ANCHORS`] best moments of each of three
//! query samples (start, middle, end) by the pose search, turns each into
//! the start of a candidate stretch (give or take [`START_SLACK`] frames),
//! and scores the candidates exactly; the exhaustive search scores every
//! start frame of every clip (the oracle).
//! Matches of one clip closer than `MOMENT_SECONDS` are one moment.

use crate::align::{AlignSums, YawTransform, direction_weights, pair_weight};
use crate::descriptor::{DIRECTIONS, Directions};
use crate::index::KeyIndex;
use crate::query::{QueryPose, SearchOptions};
use crate::store::{Snapshot, StoreError, StoredClip};
use rayon::prelude::*;
use std::borrow::Borrow;
use std::collections::{BTreeSet, HashMap};

/// Poses per stretch.
pub const SAMPLES: usize = 8;

/// Moments the pose search gives per query sample (indexed search).
pub const ANCHORS: usize = 30;

/// Starts tried either side of each anchor's implied start.
pub const START_SLACK: i64 = 3;

/// Weight of the velocity term.
pub const VELOCITY_WEIGHT: f32 = 1.0;

/// A query stretch: its sampled poses and its duration.
#[derive(Clone, Debug, PartialEq)]
pub struct Stretch {
    pub poses: Vec<Directions>,
    pub seconds: f64,
}

impl Stretch {
    /// From the sampled poses (`SAMPLES` of them) over `seconds`.
    pub fn new(poses: Vec<QueryPose>, seconds: f64) -> Stretch {
        Stretch {
            poses: poses.into_iter().map(|p| *p.directions()).collect(),
            seconds,
        }
    }

    /// The stretch of `clip` from frame `a` to frame `b` (`b > a`): its
    /// duration `(b - a)` frames, sampled at [`SAMPLES`] evenly spaced
    /// times. `None` if `b <= a` or the stretch runs past the clip's end.
    pub fn of_clip(clip: &crate::clip::Clip, a: usize, b: usize) -> Option<Stretch> {
        if b <= a {
            return None;
        }
        let ft = clip.bvh.motion.frame_time;
        let seconds = (b - a) as f64 * ft;
        let frames = sample_frames(a, seconds, ft, clip.frame_count())?;
        let poses = frames
            .iter()
            .map(|&f| QueryPose::of_frame(clip, f))
            .collect();
        Some(Stretch::new(poses, seconds))
    }
}

/// The frames (of a clip of `frames` frames at `frame_time`) a stretch
/// starting at frame `start` samples, or `None` if it runs past the end.
pub fn sample_frames(
    start: usize,
    seconds: f64,
    frame_time: f64,
    frames: usize,
) -> Option<Vec<usize>> {
    (0..SAMPLES)
        .map(|j| {
            let t = seconds * j as f64 / (SAMPLES - 1) as f64;
            let f = start + (t / frame_time).round() as usize;
            (f < frames).then_some(f)
        })
        .collect()
}

/// The distance of two stretches of `SAMPLES` poses each (default
/// weights).
pub fn distance<A: Borrow<Directions>, B: Borrow<Directions>>(q: &[A], x: &[B]) -> f32 {
    let w = direction_weights(&crate::align::Weights::default());
    // A direction missing on either side (a bone the rig lacks) does not
    // count, as in `align::distance`.
    let pw = |a: &Directions, b: &Directions| -> [f32; DIRECTIONS] {
        std::array::from_fn(|k| pair_weight(a[k], b[k], w[k]))
    };
    let mut sums = AlignSums::default();
    for (a, b) in q.iter().zip(x) {
        let (a, b) = (a.borrow(), b.borrow());
        for ((&p, &r), &wk) in a.iter().zip(b).zip(&pw(a, b)) {
            sums.add(p, r, wk);
        }
    }
    let t = YawTransform {
        theta: sums.solve_rotation(),
        x0: 0.0,
        z0: 0.0,
    };
    let mean = |terms: &mut dyn Iterator<Item = (f32, f32)>| -> f32 {
        let (num, den) = terms.fold((0.0f32, 0.0f32), |(n, d), (wk, c)| (n + wk * c, d + wk));
        if den > 0.0 { num / den } else { 0.0 }
    };
    let mut pose = 0.0f32;
    for (a, b) in q.iter().zip(x) {
        let (a, b) = (a.borrow(), b.borrow());
        let w = pw(a, b);
        pose += mean(&mut (0..DIRECTIONS).map(|k| (w[k], a[k].distance(t.rotate(b[k])))));
    }
    let mut vel = 0.0f32;
    for j in 0..q.len().saturating_sub(1) {
        let (q0, q1) = (q[j].borrow(), q[j + 1].borrow());
        let (x0, x1) = (x[j].borrow(), x[j + 1].borrow());
        let (wa, wb) = (pw(q0, x0), pw(q1, x1));
        vel += mean(&mut (0..DIRECTIONS).map(|k| {
            (
                wa[k].min(wb[k]),
                (q1[k] - q0[k]).distance(t.rotate(x1[k] - x0[k])),
            )
        }));
    }
    let m = q.len().max(1) as f32;
    pose / m + VELOCITY_WEIGHT * vel / m
}

/// A scored candidate: (distance, clip id, start frame).
type Scored = (f32, u64, u32);

/// One motion match: the stretch of `clip` starting at `frame` (as
/// `query --motion --json` writes it, without the store's id).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct MotionMatch {
    pub clip: String,
    #[serde(skip)]
    pub clip_id: u64,
    /// The stretch's first frame.
    pub frame: u32,
    /// Its last frame (the query's length in this clip's frames).
    pub end_frame: u32,
    pub time: f64,
    pub distance: f32,
    /// The distance read as pose similarities are (a stretch's distance
    /// is the mean of its sampled poses' distances plus a velocity term).
    pub similarity: f32,
}

/// Best first, then one match per moment, at most `k`.
fn collapse(
    by_id: &HashMap<u64, &StoredClip>,
    mut scored: Vec<Scored>,
    k: usize,
    seconds: f64,
) -> Vec<MotionMatch> {
    scored.sort_by(|a, b| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2))));
    let mut kept: Vec<MotionMatch> = Vec::new();
    for (d, id, f) in scored {
        if kept.len() == k {
            break;
        }
        let Some(clip) = by_id.get(&id) else { continue };
        let ft = clip.record.frame_time;
        let window = crate::query::moment_frames(ft);
        if kept
            .iter()
            .any(|m| m.clip_id == id && (m.frame as i64 - f as i64).abs() <= window)
        {
            continue;
        }
        kept.push(MotionMatch {
            clip: clip.record.name.clone(),
            clip_id: id,
            frame: f,
            end_frame: (f as f64 + (seconds / ft).round()).min(u32::MAX as f64) as u32,
            time: f as f64 * ft,
            distance: d,
            similarity: crate::align::similarity(d),
        });
    }
    kept
}

/// The stored stretches most like `q`: indexed when `index` is given and
/// `opts.exact` is off, else every start frame of every clip.
pub fn search(
    snap: &Snapshot,
    index: Option<&dyn KeyIndex>,
    q: &Stretch,
    opts: &SearchOptions,
) -> Result<Vec<MotionMatch>, StoreError> {
    let k = opts.k.max(1);
    let by_id: HashMap<u64, &StoredClip> = snap.clips.iter().map(|c| (c.id, c)).collect();
    let scored: Vec<Scored> = match (index, opts.exact) {
        (Some(index), false) => {
            // Candidate starts per clip: the best moments of each of three
            // query samples by the pose search, each turned into the start
            // it implies, give or take `START_SLACK` frames.
            let mut starts: HashMap<u64, BTreeSet<u32>> = HashMap::new();
            let pose_opts = SearchOptions {
                k: ANCHORS.max(k),
                collapse: true,
                exact: false,
                ..opts.clone()
            };
            for &j in &[0, SAMPLES / 2, SAMPLES - 1] {
                let offset = q.seconds * j as f64 / (SAMPLES - 1) as f64;
                let pose = QueryPose::from_stored(q.poses[j]);
                let r = crate::query::search(snap, Some(index), &pose, &pose_opts)?;
                for m in r.matches {
                    let Some(clip) = by_id.get(&m.clip_id) else {
                        continue;
                    };
                    let back = (offset / clip.record.frame_time).round() as i64;
                    let first = m.frame as i64 - back;
                    starts.entry(clip.id).or_default().extend(
                        (first - START_SLACK..=first + START_SLACK)
                            .filter(|&s| s >= 0)
                            .map(|s| s as u32),
                    );
                }
            }
            // Per clip: the chunks its starts read, decoded once, then every
            // start scored.
            let groups: Vec<(u64, BTreeSet<u32>)> = starts.into_iter().collect();
            let scored: Result<Vec<Vec<Scored>>, StoreError> = groups
                .par_iter()
                .map(|(id, starts)| {
                    let Some(clip) = by_id.get(id) else {
                        return Ok(Vec::new());
                    };
                    let n = clip.record.frame_count as usize;
                    let ft = clip.record.frame_time;
                    let plans: Vec<(u32, Vec<usize>)> = starts
                        .iter()
                        .filter_map(|&s| Some((s, sample_frames(s as usize, q.seconds, ft, n)?)))
                        .collect();
                    let mut needed: Vec<u64> = plans
                        .iter()
                        .flat_map(|(_, fr)| fr.iter().map(|&f| clip.record.first_gid + f as u64))
                        .collect();
                    needed.sort_unstable();
                    needed.dedup();
                    let frames: HashMap<u64, Directions> =
                        snap.frames(&needed)?.into_iter().collect();
                    Ok(plans
                        .into_iter()
                        .filter_map(|(s, fr)| {
                            let x: Vec<&Directions> = fr
                                .iter()
                                .map(|&f| frames.get(&(clip.record.first_gid + f as u64)))
                                .collect::<Option<_>>()?;
                            Some((distance(&q.poses, &x), *id, s))
                        })
                        .collect())
                })
                .collect();
            scored?.into_iter().flatten().collect()
        }
        _ => {
            let mut out = Vec::new();
            for clip in snap.clips.iter() {
                let all = snap.clip_frames(clip)?;
                let n = all.len();
                let part: Vec<Scored> = (0..n)
                    .into_par_iter()
                    .filter_map(|s| {
                        let frames = sample_frames(s, q.seconds, clip.record.frame_time, n)?;
                        let x: Vec<&Directions> = frames.iter().map(|&f| &all[f]).collect();
                        Some((distance(&q.poses, &x), clip.id, s as u32))
                    })
                    .collect();
                out.extend(part);
            }
            out
        }
    };
    Ok(collapse(&by_id, scored, k, q.seconds))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(turn: f32) -> Directions {
        std::array::from_fn(|i| {
            let a = i as f32 * 0.4 + turn;
            glam::Vec3::new(a.cos(), (i as f32 * 0.3).sin(), a.sin()).normalize()
        })
    }

    #[test]
    fn a_moving_stretch_differs_from_its_middle_pose_held_still() {
        // The limbs turn by 0.05 rad per sample about a tilted axis (not
        // the up axis, which the whole-stretch turn would absorb).
        let moving: Vec<Directions> = (0..SAMPLES)
            .map(|j| {
                let r = glam::Mat3::from_axis_angle(
                    glam::Vec3::new(1.0, 0.3, 0.2).normalize(),
                    j as f32 * 0.05,
                );
                pose(0.0).map(|d| r * d)
            })
            .collect();
        let held: Vec<Directions> = (0..SAMPLES).map(|_| moving[SAMPLES / 2]).collect();
        assert!(distance(&moving, &moving) < 1e-6);
        let d = distance(&moving, &held);
        // The velocity term alone: 7 steps of about 0.05 over 8 samples.
        assert!(d > 0.5 * 7.0 * 0.05 / 8.0, "{d}");
    }

    #[test]
    fn sampling_follows_each_clip_rate() {
        assert_eq!(
            sample_frames(10, 0.7, 0.1, 100).unwrap(),
            vec![10, 11, 12, 13, 14, 15, 16, 17]
        );
        assert_eq!(sample_frames(0, 0.7, 0.05, 100).unwrap().last(), Some(&14));
        assert_eq!(sample_frames(95, 0.7, 0.1, 100), None);
    }
}
