//! Pairs of files that show the same motion on different skeletons: the
//! same-capture pairs of INDEX.txt, real files retargeted onto rigs of other
//! families (the pairs designed on, and those held out), and rest T-poses of
//! different families; each scored by a scan of the other file. The
//! descriptor candidates are scored side by side on the same pairs.

use crate::{Settings, say};
use posedb::align::{Align, CompareOptions, Weights, compare};
use posedb::clip::Clip;
use posedb::descriptor::Form;
use posedb::eval::candidates::{Candidate, score as candidate_score};
use posedb::eval::crossrig::{
    Split, T_POSES, rerig_transforms, rerigged, rest_directions, retargeted, rig_pairs,
};
use posedb::eval::{Source, index_pairs, quantile, same_frame, score_pair};
use posedb::variants::Rng;
use rayon::prelude::*;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A same-capture pair of INDEX.txt.
#[derive(Serialize, Clone, Debug)]
pub struct IndexRow {
    pub name: String,
    pub within2: f64,
    /// Within +-2 or the same pose (`eval::PairScore::same_pose`).
    pub same_pose: f64,
    pub median_error: i64,
    pub queries: usize,
}

/// A retargeted pair, scored both ways.
#[derive(Serialize, Clone, Debug)]
pub struct RigRow {
    pub source: String,
    pub target: String,
    pub split: &'static str,
    /// Frames of the source found in the copy within +-2 frames.
    pub within2_to_copy: f64,
    /// Frames of the copy found in the source.
    pub within2_to_source: f64,
    /// As the two above, within +-2 or the same pose
    /// (`eval::PairScore::same_pose`).
    pub same_pose_to_copy: f64,
    pub same_pose_to_source: f64,
    /// Median distance of a frame to the same frame of the other.
    pub same_frame_distance: f64,
    pub queries: usize,
}

/// A split's summary.
#[derive(Serialize, Clone, Debug)]
pub struct SplitRow {
    pub split: &'static str,
    pub pairs: usize,
    pub mean_within2: f64,
    pub min_within2: f64,
    /// The worst pair, way and hit rule within +-2 or the same pose.
    pub min_same_pose: f64,
    /// Pairs that could not be built (a file missing or not analysed).
    pub failed: Vec<String>,
}

/// Rest T-poses of two families.
#[derive(Serialize, Clone, Debug)]
pub struct TPoseRow {
    pub a: String,
    pub b: String,
    pub distance: f64,
    /// Share of the frames of every other clip farther from `a` than `b`.
    pub share_farther: f64,
}

/// A candidate descriptor's scores.
#[derive(Serialize, Clone, Debug)]
pub struct CandidateRow {
    pub candidate: String,
    pub rig_pairs_design: f64,
    pub rig_pairs_held_out: f64,
    pub rig_pairs_fresh: f64,
    pub index_pairs: f64,
    /// Top-1 of a scan of the original for re-rigged copies' frames.
    pub rerig_top1: f64,
    /// Median over retargeted frames of the distance to the frame it was
    /// made from divided by the median distance to frames of unrelated
    /// clips (lower is better: the same pose stands out from other poses).
    pub partner_contrast: f64,
}

/// A retargeted copy, kept for the other sections.
pub struct Retargeted {
    /// The stored name the copy gets in the signature's store.
    pub name: String,
    /// The source's stored name.
    pub source: String,
    pub split: Split,
    pub copy: Clip,
}

#[derive(Serialize)]
pub struct Pairs {
    pub index: Vec<IndexRow>,
    pub rig: Vec<RigRow>,
    pub rig_summary: Vec<SplitRow>,
    pub t_poses: Vec<TPoseRow>,
    pub candidates: Vec<CandidateRow>,
    #[serde(skip)]
    pub retargeted: Vec<Retargeted>,
}

fn open(dir: &Path, rel: &str) -> Option<Clip> {
    Clip::open(&dir.join(rel)).ok()
}

fn file_name(rel: &str) -> String {
    rel.rsplit('/').next().unwrap_or(rel).to_string()
}

pub fn run(st: &Settings, srcs: &[Source]) -> Pairs {
    let dir = &st.dir;
    let opts = CompareOptions::default();
    // INDEX.txt.
    let mut index = Vec::new();
    let mut index_clips = Vec::new();
    for p in index_pairs() {
        let (Some(a), Some(b)) = (open(dir, p.a), open(dir, p.b)) else {
            continue;
        };
        let s = score_pair(&a, &b, &p.truth, Form::Directions, &opts);
        index.push(IndexRow {
            name: p.name.to_string(),
            within2: s.within2,
            same_pose: s.same_pose,
            median_error: s.median_error,
            queries: s.queries,
        });
        index_clips.push((a, b, p.truth));
    }
    // Retargeted pairs.
    let mut rig = Vec::new();
    let mut retargeted_out = Vec::new();
    let mut failed: Vec<(Split, String)> = Vec::new();
    let pairs = rig_pairs();
    let built: Vec<_> = pairs
        .par_iter()
        .map(|p| {
            let (Some(s), Some(t)) = (open(dir, p.source), open(dir, p.target)) else {
                return Err(format!("{} -> {}: a file is missing", p.source, p.target));
            };
            let name = format!(
                "retargeted/{}-on-{}",
                file_name(p.source).trim_end_matches(".bvh"),
                file_name(p.target)
            );
            let copy = retargeted(&s, &t, &PathBuf::from(&name))?;
            let a = score_pair(&s, &copy, &same_frame, Form::Directions, &opts);
            let b = score_pair(&copy, &s, &same_frame, Form::Directions, &opts);
            let mut d: Vec<f64> = (0..s.frame_count())
                .step_by(s.frame_count().div_ceil(60).max(1))
                .map(|f| {
                    compare(
                        &s.cloud(f, Form::Directions),
                        &copy.cloud(f, Form::Directions),
                        &opts,
                    )
                    .distance as f64
                })
                .collect();
            Ok((
                RigRow {
                    source: file_name(p.source),
                    target: file_name(p.target),
                    split: p.split.name(),
                    within2_to_copy: a.within2,
                    within2_to_source: b.within2,
                    same_pose_to_copy: a.same_pose,
                    same_pose_to_source: b.same_pose,
                    same_frame_distance: quantile(&mut d, 0.5),
                    queries: a.queries + b.queries,
                },
                Retargeted {
                    name,
                    source: p.source.to_string(),
                    split: p.split,
                    copy,
                },
                s,
            ))
        })
        .collect();
    let mut rig_sources: Vec<(Clip, Clip, Split)> = Vec::new();
    for (p, b) in pairs.iter().zip(built) {
        match b {
            Ok((row, r, s)) => {
                rig.push(row);
                rig_sources.push((s, r.copy.clone(), r.split));
                retargeted_out.push(r);
            }
            Err(e) => {
                say!("rig pair not built: {e}");
                failed.push((p.split, e));
            }
        }
    }
    let rig_summary = [Split::Design, Split::HeldOut, Split::Fresh]
        .iter()
        .map(|&split| {
            let w: Vec<f64> = rig
                .iter()
                .filter(|r| r.split == split.name())
                .flat_map(|r| [r.within2_to_copy, r.within2_to_source])
                .collect();
            SplitRow {
                split: split.name(),
                pairs: w.len() / 2,
                mean_within2: w.iter().sum::<f64>() / w.len().max(1) as f64,
                min_within2: w.iter().copied().fold(f64::INFINITY, f64::min),
                min_same_pose: rig
                    .iter()
                    .filter(|r| r.split == split.name())
                    .flat_map(|r| [r.same_pose_to_copy, r.same_pose_to_source])
                    .fold(f64::INFINITY, f64::min),
                failed: failed
                    .iter()
                    .filter(|f| f.0 == split)
                    .map(|f| f.1.clone())
                    .collect(),
            }
        })
        .collect();
    say!(
        "pairs: {} index pairs, {} retargeted pairs",
        index.len(),
        rig.len()
    );
    let t_poses = t_poses(dir, srcs);
    let candidates = candidates(st, srcs, &index_clips, &rig_sources);
    Pairs {
        index,
        rig,
        rig_summary,
        t_poses,
        candidates,
        retargeted: retargeted_out,
    }
}

/// Rest T-poses of different families: how far apart, and how many frames
/// of other clips are farther.
fn t_poses(dir: &Path, srcs: &[Source]) -> Vec<TPoseRow> {
    let opts = CompareOptions::default();
    let rests: Vec<(String, String, posedb::descriptor::Directions)> = T_POSES
        .iter()
        .filter_map(|&(fam, rel)| {
            Some((
                fam.to_string(),
                rel.to_string(),
                rest_directions(&open(dir, rel)?),
            ))
        })
        .collect();
    // Every 10th frame of every clip, for the share farther.
    let others: Vec<(String, posedb::descriptor::Cloud)> = srcs
        .iter()
        .flat_map(|s| {
            (0..s.clip.frame_count())
                .step_by(10)
                .map(move |f| (s.name.clone(), s.clip.cloud(f, Form::Directions)))
        })
        .collect();
    let cloud = posedb::descriptor::Cloud::of_directions;
    let mut rows = Vec::new();
    for (i, (fa, ra, da)) in rests.iter().enumerate() {
        for (fb, rb, db) in rests.iter().skip(i + 1) {
            if fa == fb {
                continue;
            }
            let d = compare(&cloud(da), &cloud(db), &opts).distance;
            let mine = |name: &str| name == ra.as_str() || name == rb.as_str();
            let considered: Vec<f32> = others
                .par_iter()
                .filter(|(n, _)| !mine(n))
                .map(|(_, c)| compare(&cloud(da), c, &opts).distance)
                .collect();
            let farther = considered.iter().filter(|&&x| x > d).count();
            rows.push(TPoseRow {
                a: file_name(ra),
                b: file_name(rb),
                distance: d as f64,
                share_farther: farther as f64 / considered.len().max(1) as f64,
            });
        }
    }
    rows
}

/// An INDEX.txt pair read: both clips and the frame of the second showing
/// each frame of the first.
type IndexPair = (Clip, Clip, fn(usize) -> i64);

/// A candidate that is the product's comparison with some options.
type ProductForm = (Form, CompareOptions);

/// Every candidate on the INDEX pairs, the retargeted pairs of each split,
/// and scans of originals for re-rigged frames.
fn candidates(
    st: &Settings,
    srcs: &[Source],
    index: &[IndexPair],
    rig: &[(Clip, Clip, Split)],
) -> Vec<CandidateRow> {
    // The re-rig queries: a few clips, each transform (all at once too).
    let mut rng = Rng::new(st.seed ^ 0xCA4D);
    let n = if st.small { 6 } else { 20 };
    let mut rerig: Vec<(usize, Clip)> = Vec::new();
    for _ in 0..n {
        let si = (rng.next_u64() % srcs.len() as u64) as usize;
        for (_, steps) in rerig_transforms(rng.next_u64()) {
            if let Ok(c) = rerigged(&srcs[si].clip, &steps) {
                rerig.push((si, c));
            }
        }
    }
    // Discrimination: queries from the retargeted copies, each with its
    // partner frame in the source, against frames of unrelated clips (not
    // the source, nor a file of the same capture).
    let related: Vec<(String, String)> = posedb::eval::index_pairs()
        .into_iter()
        .flat_map(|p| {
            [
                (p.a.to_string(), p.b.to_string()),
                (p.b.to_string(), p.a.to_string()),
            ]
        })
        .collect();
    let per_pair = if st.small { 3 } else { 8 };
    let mut probes: Vec<(usize, usize)> = Vec::new(); // (rig pair, frame)
    for (k, (src, _, _)) in rig.iter().enumerate() {
        for _ in 0..per_pair {
            probes.push((k, (rng.next_u64() % src.frame_count() as u64) as usize));
        }
    }
    let others: Vec<Vec<(usize, usize)>> = rig
        .iter()
        .map(|(src, _, _)| {
            let name = src
                .path
                .strip_prefix(&st.dir)
                .unwrap_or(&src.path)
                .to_string_lossy()
                .into_owned();
            let pool: Vec<usize> = (0..srcs.len())
                .filter(|&i| {
                    srcs[i].name != name
                        && !related
                            .iter()
                            .any(|(a, b)| *a == name && *b == srcs[i].name)
                })
                .collect();
            let mut r = Rng::new(st.seed ^ name.len() as u64);
            (0..if st.small { 300 } else { 1000 })
                .map(|_| {
                    let i = pool[(r.next_u64() % pool.len() as u64) as usize];
                    (
                        i,
                        (r.next_u64() % srcs[i].clip.frame_count() as u64) as usize,
                    )
                })
                .collect()
        })
        .collect();
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let mut rows = Vec::new();
    let named: Vec<(String, Option<Candidate>, Option<ProductForm>)> = Candidate::ALL
        .iter()
        .map(|&c| (c.name().to_string(), Some(c), None))
        .chain([
            (
                "v3, per-group alignment".to_string(),
                None,
                Some((
                    Form::Directions,
                    CompareOptions {
                        align: Align::PerGroup,
                        weights: Weights::default(),
                    },
                )),
            ),
            (
                "v3, legs weighted 2".to_string(),
                None,
                Some((
                    Form::Directions,
                    CompareOptions {
                        align: Align::Global,
                        weights: Weights::parse("left_leg=2,right_leg=2").expect("weights"),
                    },
                )),
            ),
            (
                "landmark positions (paper's cloud)".to_string(),
                None,
                Some((Form::Positions, CompareOptions::default())),
            ),
            (
                "joint truncation (the paper)".to_string(),
                None,
                Some((Form::Joints, CompareOptions::default())),
            ),
            (
                "joint truncation, per-group alignment (the paper exactly)".to_string(),
                None,
                Some((
                    Form::Joints,
                    CompareOptions {
                        align: Align::PerGroup,
                        weights: Weights::default(),
                    },
                )),
            ),
        ])
        .collect();
    for (name, cand, form) in named {
        let score = |a: &Clip, b: &Clip, truth: &(dyn Fn(usize) -> i64 + Sync)| match (cand, form) {
            (Some(c), _) => candidate_score(c, a, b, truth).within2,
            (None, Some((f, o))) => score_pair(a, b, truth, f, &o).within2,
            _ => f64::NAN,
        };
        let split = |s: Split| -> f64 {
            let v: Vec<f64> = rig
                .iter()
                .filter(|r| r.2 == s)
                .flat_map(|(a, b, _)| [score(a, b, &same_frame), score(b, a, &same_frame)])
                .collect();
            mean(&v)
        };
        let idx: Vec<f64> = index.iter().map(|(a, b, t)| score(a, b, t)).collect();
        // A re-rigged frame scanned against its original (within +-2).
        let rr: Vec<f64> = rerig
            .iter()
            .map(|(si, c)| score(c, &srcs[*si].clip, &same_frame))
            .collect();
        // The partner frame's distance as a share of the median distance to
        // unrelated frames: how far apart the measure keeps the same pose
        // on two rigs and two different poses (a measure blind to some
        // difference between poses brings unrelated poses closer).
        let closer: Vec<f64> = probes
            .par_iter()
            .map(|&(k, f)| {
                let (src, copy, _) = &rig[k];
                let d = |a: &Clip, fa: usize, b: &Clip, fb: usize| -> f32 {
                    match (cand, form) {
                        (Some(c), _) => c.distance(
                            &c.describe(a, &a.positions(fa)),
                            &c.describe(b, &b.positions(fb)),
                        ),
                        (None, Some((fm, o))) => {
                            compare(&a.cloud(fa, fm), &b.cloud(fb, fm), &o).distance
                        }
                        _ => f32::NAN,
                    }
                };
                let partner = d(copy, f, src, f) as f64;
                let mut o: Vec<f64> = others[k]
                    .iter()
                    .map(|&(i, g)| d(copy, f, &srcs[i].clip, g) as f64)
                    .collect();
                let typical = quantile(&mut o, 0.5);
                if typical > 0.0 {
                    partner / typical
                } else {
                    0.0
                }
            })
            .collect();
        let mut closer = closer;
        say!("candidate {name}: done");
        rows.push(CandidateRow {
            partner_contrast: quantile(&mut closer, 0.5),
            candidate: name,
            rig_pairs_design: split(Split::Design),
            rig_pairs_held_out: split(Split::HeldOut),
            rig_pairs_fresh: split(Split::Fresh),
            index_pairs: mean(&idx),
            rerig_top1: mean(&rr),
        });
    }
    rows
}
