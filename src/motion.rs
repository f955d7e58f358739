//! Motion search (the paper's future work): stored stretches of motion like
//! a query stretch, by pose and velocity, so that a walk cycle matches walk
//! cycles and not a standing pose held still.
//!
//! A stretch of duration `T` is [`SAMPLES`] poses at evenly spaced times
//! (each clip sampled at its own frame rate, nearest frame). Two stretches
//! are aligned once, as a whole (the closed-form yaw and floor shift over
//! every point of every sample, Kovar's alignment extended in time), and
//! their distance is
//!
//! ```text
//! d = mean_j |q_j - T x_j|  +  VELOCITY_WEIGHT * mean_j |dq_j - R dx_j| * (SAMPLES - 1)
//! ```
//!
//! where `|.|` is the mean point distance of a pose (size units) and `dq_j =
//! q_{j+1} - q_j` the change between samples; the second term is the
//! difference of velocities over the stretch, so a stretch held still and a
//! moving one differ by how far the moving one travels even when their
//! middle poses are the same.
//!
//! The indexed search takes the [`ANCHORS`] best moments of each of three
//! query samples (start, middle, end) by the pose search, turns each into
//! the start of a candidate stretch (give or take [`START_SLACK`] frames),
//! and scores the candidates exactly; the exhaustive search scores every
//! start frame of every clip (the oracle).
//! Matches of one clip closer than `MOMENT_SECONDS` are one moment.

use crate::align::AlignSums;
use crate::descriptor::POINTS;
use crate::index::{KeyIndex, frame_cloud};
use crate::query::{QueryPose, SearchOptions};
use crate::store::codec::{CHUNK_FRAMES, FRAME_BYTES};
use crate::store::{Snapshot, StoreError, StoredClip};
use glam::Vec3;
use rayon::prelude::*;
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
pub struct Stretch {
    pub poses: Vec<Vec<Vec3>>,
    pub seconds: f64,
}

impl Stretch {
    /// From the sampled poses (`SAMPLES` of them) over `seconds`.
    pub fn new(poses: Vec<QueryPose>, seconds: f64) -> Stretch {
        Stretch {
            poses: poses.into_iter().map(|p| p.cloud().to_vec()).collect(),
            seconds,
        }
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

/// The distance of two stretches of `SAMPLES` canonical clouds each.
pub fn distance<A: AsRef<[Vec3]>, B: AsRef<[Vec3]>>(q: &[A], x: &[B]) -> f32 {
    let mut sums = AlignSums::default();
    for (a, b) in q.iter().zip(x) {
        for (pa, pb) in a.as_ref().iter().zip(b.as_ref()) {
            sums.add(*pa, *pb, 1.0);
        }
    }
    let t = sums.solve();
    let n = POINTS as f32;
    let mut pose = 0.0f32;
    for (a, b) in q.iter().zip(x) {
        pose += a
            .as_ref()
            .iter()
            .zip(b.as_ref())
            .map(|(pa, pb)| pa.distance(t.apply(*pb)))
            .sum::<f32>()
            / n;
    }
    let mut vel = 0.0f32;
    for j in 0..q.len().saturating_sub(1) {
        let (q0, q1) = (q[j].as_ref(), q[j + 1].as_ref());
        let (x0, x1) = (x[j].as_ref(), x[j + 1].as_ref());
        vel += (0..POINTS)
            .map(|k| (q1[k] - q0[k]).distance(t.rotate(x1[k] - x0[k])))
            .sum::<f32>()
            / n;
    }
    let m = q.len().max(1) as f32;
    pose / m + VELOCITY_WEIGHT * vel / m
}

/// A scored candidate: (distance, clip id, start frame).
type Scored = (f32, u64, u32);

/// One motion match: the stretch of `clip` starting at `frame`.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionMatch {
    pub clip: String,
    pub clip_id: u64,
    pub frame: u32,
    pub time: f64,
    pub distance: f32,
}

/// The canonical clouds of chunk `chunk` of `clip`, from the store.
fn chunk_clouds(
    snap: &Snapshot,
    clip: &StoredClip,
    chunk: usize,
) -> Result<Vec<Vec<Vec3>>, StoreError> {
    let (mut dirs, mut cloud) = (Vec::with_capacity(POINTS), Vec::with_capacity(POINTS));
    snap.with_chunk(clip.id, chunk as u32, |b| {
        b.chunks_exact(FRAME_BYTES)
            .map(|f| {
                frame_cloud(f, &mut dirs, &mut cloud);
                cloud.clone()
            })
            .collect()
    })
}

/// Every frame of a clip decoded once (for the exhaustive search).
fn all_clouds(snap: &Snapshot, clip: &StoredClip) -> Result<Vec<Vec<Vec3>>, StoreError> {
    let n = clip.record.frame_count as usize;
    let mut out = Vec::with_capacity(n);
    for chunk in 0..n.div_ceil(CHUNK_FRAMES) {
        out.extend(chunk_clouds(snap, clip, chunk)?);
    }
    Ok(out)
}

/// Best first, then one match per moment, at most `k`.
fn collapse(
    by_id: &HashMap<u64, &StoredClip>,
    mut scored: Vec<Scored>,
    k: usize,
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
            time: f as f64 * ft,
            distance: d,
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
                let pose = QueryPose::from_cloud(q.poses[j].clone());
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
                    let mut chunks: Vec<usize> = plans
                        .iter()
                        .flat_map(|(_, fr)| fr.iter().map(|f| f / CHUNK_FRAMES))
                        .collect();
                    chunks.sort_unstable();
                    chunks.dedup();
                    let mut decoded: HashMap<usize, Vec<Vec<Vec3>>> = HashMap::new();
                    for c in chunks {
                        decoded.insert(c, chunk_clouds(snap, clip, c)?);
                    }
                    Ok(plans
                        .into_iter()
                        .map(|(s, fr)| {
                            let x: Vec<&[Vec3]> = fr
                                .iter()
                                .map(|&f| decoded[&(f / CHUNK_FRAMES)][f % CHUNK_FRAMES].as_slice())
                                .collect();
                            (distance(&q.poses, &x), *id, s)
                        })
                        .collect())
                })
                .collect();
            scored?.into_iter().flatten().collect()
        }
        _ => {
            let mut out = Vec::new();
            for clip in &snap.clips {
                let all = all_clouds(snap, clip)?;
                let n = all.len();
                let part: Vec<Scored> = (0..n)
                    .into_par_iter()
                    .filter_map(|s| {
                        let frames = sample_frames(s, q.seconds, clip.record.frame_time, n)?;
                        let x: Vec<&[Vec3]> = frames.iter().map(|&f| all[f].as_slice()).collect();
                        Some((distance(&q.poses, &x), clip.id, s as u32))
                    })
                    .collect();
                out.extend(part);
            }
            out
        }
    };
    Ok(collapse(&by_id, scored, k))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(shift: f32) -> Vec<Vec3> {
        (0..POINTS)
            .map(|i| Vec3::new(i as f32 * 0.01 + shift, (i as f32 * 0.3).sin(), 0.1))
            .collect()
    }

    #[test]
    fn a_moving_stretch_differs_from_its_middle_pose_held_still() {
        let moving: Vec<Vec<Vec3>> = (0..SAMPLES).map(|j| cloud(j as f32 * 0.05)).collect();
        let held: Vec<Vec<Vec3>> = (0..SAMPLES).map(|_| cloud(0.175)).collect();
        assert!(distance(&moving, &moving) < 1e-6);
        // Whole-stretch alignment may shift the held one to the middle, but
        // not give it velocity.
        let d = distance(&moving, &held);
        // The velocity term alone: 7 steps of 0.05 over 8 samples.
        assert!(d > 0.35 / 8.0 + 0.01, "{d}");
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
