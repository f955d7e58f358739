//! Motion search (`query --frames A..B --motion`) on transformed copies of
//! 1-second stretches of the stored originals: top-1 and top-5 of the
//! motion search (indexed, and its agreement with the exhaustive oracle),
//! against the pose search of the stretch's middle frame on the same
//! queries.

use crate::{Settings, say};
use posedb::clip::Clip;
use posedb::db::PoseDb;
use posedb::descriptor::{Directions, Form};
use posedb::eval::{
    ByName, FRAME_TOLERANCE, SAME_POSE, Source, compose, hit_tolerance, invariance_transforms,
    is_hit, quantile,
};
use posedb::motion::{MotionMatch, SAMPLES, Stretch, sample_frames};
use posedb::query::{QueryPose, SearchOptions};
use posedb::variants::Rng;
use serde::Serialize;
use std::time::Instant;

#[derive(Serialize, Clone, Debug)]
pub struct Row {
    pub transform: String,
    pub top1: f64,
    pub top5: f64,
    /// The pose search of the stretch's middle frame, top-1.
    pub pose_top1: f64,
    pub queries: usize,
}

#[derive(Serialize, Clone, Debug, Default)]
pub struct Motion {
    pub seconds: f64,
    pub rows: Vec<Row>,
    pub indexed_ms_median: f64,
    pub exact_ms_median: f64,
    pub top1_agrees_with_exhaustive: f64,
}

pub fn run(st: &Settings, srcs: &[Source]) -> Motion {
    let db = PoseDb::open_read_only(st.work.join("originals.redb")).expect("originals store");
    let seconds = 1.0;
    let by_name = ByName::new(srcs);
    let cloud_of = |name: &str, f: usize| by_name.cloud(name, f);
    let long: Vec<&Source> = srcs
        .iter()
        .filter(|s| s.clip.frame_count() as f64 * s.clip.bvh.motion.frame_time > seconds + 0.5)
        .collect();
    let mut rng = Rng::new(st.seed ^ 0x0a11);
    let opts = SearchOptions {
        k: 5,
        ..SearchOptions::default()
    };
    let exact = SearchOptions {
        exact: true,
        ..opts.clone()
    };
    let n = st.queries.min(40);
    let mut rows = Vec::new();
    let (mut t_idx, mut t_exact) = (Vec::new(), Vec::new());
    let mut agree = (0usize, 0usize);
    let stretch_of = |clip: &Clip, start: usize| -> Option<Vec<Directions>> {
        let fr = sample_frames(
            start,
            seconds,
            clip.bvh.motion.frame_time,
            clip.frame_count(),
        )?;
        Some(
            fr.iter()
                .map(|&f| *QueryPose::of_frame(clip, f).directions())
                .collect(),
        )
    };
    for name in [
        "rename",
        "scale",
        "heading_floor",
        "frame_rate",
        "noise",
        "all",
    ] {
        let (mut m1, mut m5, mut p1, mut total) = (0usize, 0usize, 0usize, 0usize);
        for _ in 0..n {
            let per = invariance_transforms(&mut rng);
            let steps = &per.iter().find(|t| t.0 == name).expect("a transform").1;
            let src = long[(rng.next_u64() % long.len() as u64) as usize];
            let c = &src.clip;
            let span = (seconds / c.bvh.motion.frame_time).round() as usize;
            let start = (rng.next_u64() % (c.frame_count() - span) as u64) as usize;
            let v = compose(&c.bvh, c.analysis.up.vec().as_dvec3(), steps);
            let Ok(copy) = Clip::from_bvh(v.bvh, &c.path) else {
                continue;
            };
            // The copy's frame showing the source start (or the first after).
            let Some(vs) = v.source_frame.iter().position(|&f| f >= start) else {
                continue;
            };
            let truth_start = v.source_frame[vs];
            let Some(frames) =
                sample_frames(vs, seconds, copy.bvh.motion.frame_time, copy.frame_count())
            else {
                continue;
            };
            let poses: Vec<QueryPose> = frames
                .iter()
                .map(|&f| QueryPose::of_frame(&copy, f))
                .collect();
            let mid = poses[SAMPLES / 2].clone();
            let q = Stretch::new(poses, seconds);
            total += 1;
            let t = Instant::now();
            let got = db.query_motion(&q, &opts).expect("motion search");
            t_idx.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let oracle = db.query_motion(&q, &exact).expect("motion scan");
            t_exact.push(t.elapsed().as_secs_f64() * 1e3);
            agree.1 += 1;
            agree.0 += usize::from(
                got.first().map(|m| (&m.clip, m.frame))
                    == oracle.first().map(|m| (&m.clip, m.frame)),
            );
            // A hit: the source within +-2 frames of the start, or a stretch
            // no farther from the source stretch than the query is (the same
            // capture in another file, a repeated cycle).
            let truth = stretch_of(c, truth_start);
            let tol = truth.as_ref().map_or(SAME_POSE, |t| {
                SAME_POSE.max(posedb::motion::distance(&q.poses, t))
            });
            let same = |m: &MotionMatch| {
                (m.clip == src.name
                    && (m.frame as i64 - truth_start as i64).abs() <= FRAME_TOLERANCE)
                    || (|| {
                        let other = by_name.clip(&m.clip)?;
                        let x = stretch_of(other, m.frame as usize)?;
                        Some(posedb::motion::distance(truth.as_ref()?, &x) <= tol)
                    })()
                    .unwrap_or(false)
            };
            m1 += usize::from(got.first().is_some_and(same));
            m5 += usize::from(got.iter().take(5).any(same));
            let truth_mid = v.source_frame[frames[SAMPLES / 2]];
            let r = db.query(&mid, &opts).expect("pose search");
            let truth_cloud = c.cloud(truth_mid, Form::Directions);
            let ptol = hit_tolerance(
                &copy.cloud(frames[SAMPLES / 2], Form::Directions),
                &truth_cloud,
            );
            p1 +=
                usize::from(r.matches.first().is_some_and(|m| {
                    is_hit(m, &src.name, truth_mid, &truth_cloud, ptol, &cloud_of)
                }));
        }
        let d = total.max(1) as f64;
        rows.push(Row {
            transform: name.to_string(),
            top1: m1 as f64 / d,
            top5: m5 as f64 / d,
            pose_top1: p1 as f64 / d,
            queries: total,
        });
    }
    say!("motion: {} queries", agree.1);
    Motion {
        seconds,
        rows,
        indexed_ms_median: quantile(&mut t_idx, 0.5),
        exact_ms_median: quantile(&mut t_exact, 0.5),
        top1_agrees_with_exhaustive: agree.0 as f64 / agree.1.max(1) as f64,
    }
}
