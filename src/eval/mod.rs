//! The measuring kit of the evaluation (`cargo bench --bench eval`) and the
//! tests that share its definitions: grown libraries, composed exact
//! transforms with their known answers, what counts as a hit, and the
//! same-capture pairs of `../shared/data/bvh/INDEX.txt`.

pub mod candidates;
pub mod crossrig;

use crate::align::{CompareOptions, compare};
use crate::clip::Clip;
use crate::descriptor::{Cloud, Form};
use crate::format::bvh;
use crate::query::Match;
use crate::variants::{Rng, Transform, Variant, apply};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// Two poses closer than this (size units) are the same pose: a held pose,
/// or the same capture stored in another file. A hit may land on either.
pub const SAME_POSE: f32 = 0.02;

/// A match within this many frames of the truth is a hit.
pub const FRAME_TOLERANCE: i64 = 2;

/// Folders of `../shared/data/bvh` kept out of grown stores, so that queries
/// from them have a skeleton the store has never seen.
pub const HELD_OUT: [&str; 2] = ["cmu_daz_makehuman_rgbdacq", "perception_neuron_meifeng3"];

/// The `p`-quantile (0..=1, nearest rank) of `v` (sorted in place).
pub fn quantile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// A clip of the evaluation's folder with its stored name.
pub struct Source {
    /// Path relative to the folder (what `ingest` stores).
    pub name: String,
    pub clip: Clip,
    /// Whether the clip comes from a [`HELD_OUT`] folder.
    pub held_out: bool,
}

/// The sources by stored name, and the canonical cloud of a stored frame.
pub struct ByName<'a>(std::collections::HashMap<&'a str, &'a Source>);

impl<'a> ByName<'a> {
    pub fn new(srcs: &'a [Source]) -> Self {
        ByName(srcs.iter().map(|s| (s.name.as_str(), s)).collect())
    }

    pub fn clip(&self, name: &str) -> Option<&'a Clip> {
        self.0.get(name).map(|s| &s.clip)
    }

    pub fn cloud(&self, name: &str, f: usize) -> Option<Cloud> {
        let c = self.clip(name)?;
        (f < c.frame_count()).then(|| c.cloud(f, Form::Directions))
    }
}

/// One query of the speed and recall measurement: a frame of a source clip.
pub struct SpeedQuery<'a> {
    pub clip: &'a Clip,
    pub frame: usize,
    /// Whether its skeleton is one of the held-out ones (not in the store).
    pub held_out: bool,
}

/// Mixed into the evaluation's `--seed` (default 1) for the speed queries.
pub const SPEED_SEED: u64 = 0x5eed;

/// The speed queries: `n` random frames, every other one (odd indices) of
/// a held-out clip when there are any, the others of stored clips.
pub fn speed_queries(srcs: &[Source], n: usize, seed: u64) -> Vec<SpeedQuery<'_>> {
    let stored: Vec<&Clip> = srcs
        .iter()
        .filter(|s| !s.held_out)
        .map(|s| &s.clip)
        .collect();
    let held: Vec<&Clip> = srcs
        .iter()
        .filter(|s| s.held_out)
        .map(|s| &s.clip)
        .collect();
    let mut rng = Rng::new(seed);
    (0..n)
        .filter_map(|q| {
            let held_out = q % 2 == 1 && !held.is_empty();
            let pool = if held_out { &held } else { &stored };
            if pool.is_empty() {
                return None;
            }
            let clip = pool[(rng.next_u64() % pool.len() as u64) as usize];
            let frame = (rng.next_u64() % clip.frame_count() as u64) as usize;
            Some(SpeedQuery {
                clip,
                frame,
                held_out,
            })
        })
        .collect()
}

/// Every humanoid clip (at least 2 frames) below `dir`, sorted by name, and
/// the files that did not analyse (with the reason).
pub fn sources(dir: &Path) -> (Vec<Source>, Vec<String>) {
    let (found, skipped) = crate::ingest::walk(&[dir.to_path_buf()]);
    let mut out = Vec::new();
    let mut refused: Vec<String> = skipped.into_iter().map(|s| s.reason).collect();
    for f in found {
        match Clip::open(&f.path) {
            Ok(clip) if clip.frame_count() >= 2 => out.push(Source {
                held_out: HELD_OUT.iter().any(|h| f.name.contains(h)),
                name: f.name,
                clip,
            }),
            Ok(_) => refused.push(format!("{}: fewer than 2 frames", f.path.display())),
            Err(e) => refused.push(e.to_string()),
        }
    }
    out.sort_by(|a, b| a.name.cmp(&b.name));
    (out, refused)
}

/// The transform of one replica of the grown library: random heading and
/// floor position, size 0.5..2 and 1 degree rotation noise.
pub fn replica(clip: &Clip, copy: u64, index: usize) -> bvh::Bvh {
    let mut rng = Rng::new(copy.wrapping_mul(1_000_003).wrapping_add(index as u64));
    let up = clip.analysis.up.vec().as_dvec3();
    let steps = [
        Transform::Heading {
            degrees: rng.range(-180.0, 180.0),
            shift: [rng.range(-500.0, 500.0), rng.range(-500.0, 500.0)],
        },
        Transform::Scale(rng.range(0.5, 2.0)),
        Transform::Noise {
            degrees: 1.0,
            seed: copy * 10_000 + index as u64,
        },
    ];
    compose(&clip.bvh, up, &steps).bvh
}

/// Writes `copies` replicas of `clips` under `dir/copyNNNN/` (reused when a
/// copy folder is complete), and returns the copy folders.
pub fn grow_library(clips: &[&Clip], copies: u64, dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    let every: Vec<usize> = (0..clips.len()).collect();
    grow_library_of(clips, &every, copies, dir)
}

/// As [`grow_library`], of the clips at `picked` only: the same replicas
/// under the same names (`copyNNNN/iii.bvh`, `iii` the clip's index in
/// `clips`) as the whole library's.
pub fn grow_library_of(
    clips: &[&Clip],
    picked: &[usize],
    copies: u64,
    dir: &Path,
) -> std::io::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for c in 0..copies {
        let copy = dir.join(format!("copy{c:04}"));
        let done = copy.join(".complete");
        if !done.exists() {
            let _ = std::fs::remove_dir_all(&copy);
            std::fs::create_dir_all(&copy)?;
            picked.par_iter().try_for_each(|&i| {
                let text = bvh::write::to_string(&replica(clips[i], c, i));
                std::fs::write(copy.join(format!("{i:03}.bvh")), text)
            })?;
            std::fs::write(&done, b"")?;
        }
        out.push(copy);
    }
    Ok(out)
}

/// Applies transforms in turn; `source_frame` maps each frame of the result
/// to the frame of `b` it shows.
pub fn compose(b: &bvh::Bvh, up: glam::DVec3, steps: &[Transform]) -> Variant {
    let mut cur = Variant {
        bvh: b.clone(),
        source_frame: (0..b.motion.frame_count).collect(),
    };
    for t in steps {
        let next = apply(&cur.bvh, up, t);
        cur = Variant {
            source_frame: next
                .source_frame
                .iter()
                .map(|&f| cur.source_frame[f])
                .collect(),
            bvh: next.bvh,
        };
    }
    cur
}

/// A stress row of the invariance evaluation, reported without a target:
/// 2 degrees of noise on every rotation channel moves a pose as far as a
/// few frames of slow motion do, so "the source frame" stops being the one
/// answer.
pub const STRESS_NOISE: &str = "noise_2deg (stress)";

/// The single transforms of the invariance evaluation, with random
/// parameters (rotation noise: 1 degree on every rotation channel), a
/// stress row ([`STRESS_NOISE`]), and `all` the single ones at once.
pub fn invariance_transforms(rng: &mut Rng) -> Vec<(&'static str, Vec<Transform>)> {
    let heading = Transform::Heading {
        degrees: rng.range(-180.0, 180.0),
        shift: [rng.range(-300.0, 300.0), rng.range(-300.0, 300.0)],
    };
    // Log-uniform over 0.3..3.
    let scale = Transform::Scale((rng.range(0.3f64.ln(), 3f64.ln())).exp());
    let insert = Transform::InsertJoint(rng.next_u64() as usize % 1000);
    let remove = Transform::RemoveLeaf(rng.next_u64() as usize % 1000);
    let rate = Transform::FrameRate(2 + rng.next_u64() as usize % 3);
    let noise = Transform::Noise {
        degrees: 1.0,
        seed: rng.next_u64(),
    };
    let noise2 = Transform::Noise {
        degrees: 2.0,
        seed: rng.next_u64(),
    };
    let single = vec![
        ("rename", vec![Transform::Rename]),
        ("scale", vec![scale.clone()]),
        ("heading_floor", vec![heading.clone()]),
        ("euler_orders", vec![Transform::EulerOrders]),
        ("insert_joint", vec![insert.clone()]),
        ("remove_leaf", vec![remove.clone()]),
        ("frame_rate", vec![rate.clone()]),
        ("noise", vec![noise.clone()]),
        (STRESS_NOISE, vec![noise2]),
    ];
    let all = vec![
        Transform::Rename,
        scale,
        heading,
        Transform::EulerOrders,
        insert,
        remove,
        rate,
        noise,
    ];
    let mut v = single;
    v.push(("all", all));
    v
}

/// Whether `m` shows the truth: the source clip within
/// [`FRAME_TOLERANCE`] frames of the source frame, or a pose of any clip
/// within [`hit_tolerance`] of the source pose (`cloud_of` gives the clouds
/// of stored clips by name).
pub fn is_hit(
    m: &Match,
    source: &str,
    frame: usize,
    truth: &Cloud,
    tolerance: f32,
    cloud_of: &dyn Fn(&str, usize) -> Option<Cloud>,
) -> bool {
    if m.clip == source && (m.frame as i64 - frame as i64).abs() <= FRAME_TOLERANCE {
        return true;
    }
    cloud_of(&m.clip, m.frame as usize)
        .is_some_and(|c| compare(truth, &c, &CompareOptions::default()).distance <= tolerance)
}

/// How close to the source pose a match must be to count as the same pose:
/// [`SAME_POSE`], or the distance the transform itself put between the
/// query and its source (rotation noise), whichever is larger. A pose no
/// farther from the source than the query is cannot be told apart from it.
pub fn hit_tolerance(query: &Cloud, truth: &Cloud) -> f32 {
    SAME_POSE.max(compare(query, truth, &CompareOptions::default()).distance)
}

/// One same-capture pair of INDEX.txt: frames of `a` looked up in `b`.
pub struct Pair {
    pub name: &'static str,
    pub a: &'static str,
    pub b: &'static str,
    /// The frame of `b` that shows frame `f` of `a`.
    pub truth: fn(usize) -> i64,
}

/// The identity truth (frame `f` shows frame `f`).
pub fn same_frame(f: usize) -> i64 {
    f as i64
}

/// The same-capture pairs of `../shared/data/bvh/INDEX.txt`, both ways.
pub fn index_pairs() -> Vec<Pair> {
    vec![
        // 1: cgspeed line k == 3dsMax line k-1.
        Pair {
            name: "01_01 cgspeed -> 3dsMax",
            a: "cmu_asfamc_fairmotion/01_01.bvh",
            b: "animated_drawings/hist/cmu/01_01.bvh",
            truth: |f| f as i64 - 1,
        },
        Pair {
            name: "01_01 3dsMax -> cgspeed",
            a: "animated_drawings/hist/cmu/01_01.bvh",
            b: "cmu_asfamc_fairmotion/01_01.bvh",
            truth: |f| f as i64 + 1,
        },
        // 1 again: AMC frame k (1-based) == cgspeed line k (0-based).
        Pair {
            name: "01_01 ASF/AMC -> cgspeed BVH",
            a: "cmu_asfamc_fairmotion/01_01.amc",
            b: "cmu_asfamc_fairmotion/01_01.bvh",
            truth: |f| f as i64 + 1,
        },
        Pair {
            name: "01_01 cgspeed BVH -> ASF/AMC",
            a: "cmu_asfamc_fairmotion/01_01.bvh",
            b: "cmu_asfamc_fairmotion/01_01.amc",
            truth: |f| f as i64 - 1,
        },
        // 2: 43 vs 165 joints, same frames.
        Pair {
            name: "02_03 43 -> 165 joints",
            a: "cmu_daz_makehuman_rgbdacq/02_03_dazfriendly_2018.bvh",
            b: "cmu_daz_makehuman_rgbdacq/02_03_makehuman_hybrid.bvh",
            truth: |f| f as i64,
        },
        Pair {
            name: "02_03 165 -> 43 joints",
            a: "cmu_daz_makehuman_rgbdacq/02_03_makehuman_hybrid.bvh",
            b: "cmu_daz_makehuman_rgbdacq/02_03_dazfriendly_2018.bvh",
            truth: |f| f as i64,
        },
        // 3: metres vs CMU units.
        Pair {
            name: "131_02 metres -> CMU units",
            a: "cmu_3dsmax_bvh11/scaled_131_02.bvh",
            b: "cmu_3dsmax_bvh11/131_02.bvh",
            truth: |f| f as i64,
        },
        // 4: 30 fps == every 4th frame of 120 fps.
        Pair {
            name: "jumping jacks 30 -> 120 fps",
            a: "animated_drawings/head/cmu1/jumping_jacks.bvh",
            b: "animated_drawings/hist/cmu/jumpingjacks.bvh",
            truth: |f| 4 * f as i64,
        },
    ]
}

/// How a pair scored.
#[derive(Clone, Debug, PartialEq)]
pub struct PairScore {
    /// Share of queries whose best frame is within 2 frames of the truth.
    pub within2: f64,
    /// Share of queries whose best frame is within 2 frames of the truth or
    /// shows the truth's pose: no farther from it (in the scanned file)
    /// than max([`SAME_POSE`], the query's distance to the truth). A file
    /// that holds its motion twice (a looped walk) has two right answers.
    pub same_pose: f64,
    pub median_error: i64,
    pub queries: usize,
}

/// About 80 evenly spaced frames of `a`, each the best frame of a scan of
/// `b` under `form` and `opts`, against the truth.
pub fn score_pair(
    a: &Clip,
    b: &Clip,
    truth: &(dyn Fn(usize) -> i64 + Sync),
    form: Form,
    opts: &CompareOptions,
) -> PairScore {
    let (qa, tb) = (a.clouds(form), b.clouds(form));
    score_frames(
        qa.len(),
        tb.len(),
        truth,
        &|i, j| compare(&qa[i], &tb[j], opts).distance,
        &|j, k| compare(&tb[j], &tb[k], opts).distance,
    )
}

/// The pair scan behind [`score_pair`] for any description: about 80
/// evenly spaced query frames of `na`, each against all `nb` frames by
/// `dist(query, candidate)`, the best compared with the truth (in
/// parallel over query frames); `peer(j, k)` is the distance between two
/// frames of the scanned file.
pub fn score_frames(
    na: usize,
    nb: usize,
    truth: &(dyn Fn(usize) -> i64 + Sync),
    dist: &(dyn Fn(usize, usize) -> f32 + Sync),
    peer: &(dyn Fn(usize, usize) -> f32 + Sync),
) -> PairScore {
    let step = (na / 80).max(1);
    let queries: Vec<(usize, i64)> = (0..na)
        .step_by(step)
        .map(|f| (f, truth(f)))
        .filter(|&(_, t)| t >= 0 && (t as usize) < nb)
        .collect();
    let mut found: Vec<(i64, bool)> = queries
        .par_iter()
        .map(|&(f, t)| {
            let best = (0..nb)
                .map(|k| (dist(f, k), k))
                .min_by(|x, y| x.0.total_cmp(&y.0))
                .map_or(0, |x| x.1);
            let err = (best as i64 - t).abs();
            let same = err <= FRAME_TOLERANCE
                || peer(best, t as usize) <= SAME_POSE.max(dist(f, t as usize));
            (err, same)
        })
        .collect();
    let n = found.len().max(1) as f64;
    let within2 = found.iter().filter(|x| x.0 <= FRAME_TOLERANCE).count() as f64 / n;
    let same_pose = found.iter().filter(|x| x.1).count() as f64 / n;
    found.sort_unstable();
    PairScore {
        within2,
        same_pose,
        median_error: found.get(found.len() / 2).map_or(-1, |x| x.0),
        queries: found.len(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantile_is_nearest_rank() {
        let mut v = vec![5.0, 1.0, 3.0, 2.0, 4.0];
        assert_eq!(quantile(&mut v, 0.5), 3.0);
        assert_eq!(quantile(&mut v, 0.0), 1.0);
        assert_eq!(quantile(&mut v, 1.0), 5.0);
        assert!(quantile(&mut [], 0.5).is_nan());
    }

    #[test]
    fn composed_transforms_map_frames_to_the_source() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cmu_12_01_walk.bvh");
        let clip = Clip::open(&path).unwrap();
        let up = clip.analysis.up.vec().as_dvec3();
        let v = compose(
            &clip.bvh,
            up,
            &[Transform::FrameRate(2), Transform::FrameRate(3)],
        );
        assert_eq!(v.source_frame[0], 0);
        assert_eq!(v.source_frame[1], 6);
        assert_eq!(v.source_frame[2], 12);
        assert_eq!(v.bvh.motion.frame_count, v.source_frame.len());
        // The composed copy shows the source pose at each mapped frame.
        let copy = Clip::from_bvh(v.bvh.clone(), &path).unwrap();
        let opts = CompareOptions::default();
        for (f, &s) in v.source_frame.iter().enumerate().step_by(7) {
            let d = compare(
                &copy.cloud(f, Form::Directions),
                &clip.cloud(s, Form::Directions),
                &opts,
            )
            .distance;
            assert!(d < 1e-4, "frame {f} -> {s}: {d}");
        }
    }
}
