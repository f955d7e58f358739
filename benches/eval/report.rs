//! The targets (one table), BENCHMARKS.md and the plots.

use crate::Report;
use crate::plot::{self, Axis, Series};
use std::fmt::Write;
use std::path::Path;

/// How a measured value meets its target.
#[derive(Clone, Copy, Debug)]
pub enum Goal {
    AtLeast(f64),
    Below(f64),
}

impl Goal {
    fn met(self, x: f64) -> bool {
        match self {
            Goal::AtLeast(g) => x >= g,
            Goal::Below(g) => x < g,
        }
    }
}

impl std::fmt::Display for Goal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Goal::AtLeast(g) => write!(f, ">= {g}"),
            Goal::Below(g) => write!(f, "< {g}"),
        }
    }
}

/// One target: its values (one per row where a section has rows).
pub struct Target {
    pub name: &'static str,
    pub goal: Goal,
    /// Gates CI (`--check`).
    pub ci: bool,
    pub values: fn(&Report) -> Vec<(String, f64)>,
}

/// Whether an invariance row is one of the accessory re-rigs.
fn is_accessory(row: &str) -> bool {
    posedb::eval::crossrig::accessory_transforms()
        .iter()
        .any(|t| t.0 == row)
}

/// Every target of the evaluation.
pub const TARGETS: &[Target] = &[
    Target {
        name: "invariance top-1",
        goal: Goal::AtLeast(0.99),
        ci: true,
        values: |r| {
            r.invariance
                .rows
                .iter()
                .filter(|x| {
                    x.name != posedb::eval::STRESS_NOISE
                        && !x.name.ends_with("all")
                        && !x.name.ends_with("all at once")
                        && !is_accessory(&x.name)
                })
                .map(|x| (x.name.clone(), x.top1))
                .collect()
        },
    },
    Target {
        // Rigs the analysis was not designed for
        // (`eval::crossrig::accessory_transforms`): reported, not gating CI.
        name: "invariance top-1, accessories",
        goal: Goal::AtLeast(0.99),
        ci: false,
        values: |r| {
            r.invariance
                .rows
                .iter()
                .filter(|x| is_accessory(&x.name))
                .map(|x| (x.name.clone(), x.top1))
                .collect()
        },
    },
    Target {
        name: "invariance top-1, everything at once",
        goal: Goal::AtLeast(0.97),
        ci: true,
        values: |r| {
            r.invariance
                .rows
                .iter()
                .filter(|x| x.name == "all" || x.name.ends_with("all at once"))
                .map(|x| (x.name.clone(), x.top1))
                .collect()
        },
    },
    Target {
        name: "same-capture pair (INDEX.txt) within +-2",
        goal: Goal::AtLeast(0.95),
        ci: true,
        values: |r| {
            r.pairs
                .index
                .iter()
                .map(|x| (x.name.clone(), x.within2))
                .collect()
        },
    },
    Target {
        name: "cross-family pair within +-2 or the same pose, each way, worst",
        goal: Goal::AtLeast(0.95),
        ci: true,
        values: |r| {
            r.pairs
                .rig_summary
                .iter()
                .map(|s| (format!("{} pairs", s.split), s.min_same_pose))
                .collect()
        },
    },
    Target {
        name: "cross-family pair strictly within +-2, each way, worst",
        goal: Goal::AtLeast(0.95),
        ci: false,
        values: |r| {
            r.pairs
                .rig_summary
                .iter()
                .map(|s| (format!("{} pairs", s.split), s.min_within2))
                .collect()
        },
    },
    Target {
        name: "cross-family pairs not built",
        goal: Goal::Below(1.0),
        ci: true,
        values: |r| {
            r.pairs
                .rig_summary
                .iter()
                .map(|s| (format!("{} pairs", s.split), s.failed.len() as f64))
                .collect()
        },
    },
    Target {
        name: "rest T-poses of two families: share of other poses farther",
        goal: Goal::AtLeast(0.95),
        ci: false,
        values: |r| {
            r.pairs
                .t_poses
                .iter()
                .map(|x| (format!("{} / {}", x.a, x.b), x.share_farther))
                .collect()
        },
    },
    Target {
        name: "best other-clip match is the partner",
        goal: Goal::AtLeast(0.9),
        ci: true,
        values: |r| {
            vec![
                (
                    "from originals".into(),
                    r.signature.from_originals.partner_first,
                ),
                ("from copies".into(), r.signature.from_copies.partner_first),
            ]
        },
    },
    Target {
        name: "partner (same pose, other family) median similarity",
        goal: Goal::AtLeast(0.9),
        ci: true,
        values: |r| vec![(String::new(), r.similarity.partner_median)],
    },
    Target {
        name: "random pairs of frames of two clips, median similarity",
        goal: Goal::Below(0.6),
        ci: true,
        values: |r| vec![(String::new(), r.similarity.random_median)],
    },
    Target {
        name: "recall@10, largest store",
        goal: Goal::AtLeast(0.99),
        ci: true,
        values: |r| {
            r.speed
                .largest()
                .map(|x| vec![(String::new(), x.recall_at_10)])
                .unwrap_or_default()
        },
    },
    Target {
        name: "recall@10 of each half, largest store",
        goal: Goal::AtLeast(0.99),
        ci: false,
        values: |r| {
            r.speed
                .largest()
                .map(|x| {
                    let mut v = vec![("stored skeletons".into(), x.recall_at_10_stored_rigs)];
                    v.extend(
                        x.recall_at_10_held_out
                            .map(|h| ("skeletons not in the store".into(), h)),
                    );
                    v
                })
                .unwrap_or_default()
        },
    },
    Target {
        name: "recall@10 of stored motion on re-rigged skeletons, largest store",
        goal: Goal::AtLeast(0.99),
        ci: false,
        values: |r| {
            r.speed
                .largest()
                .and_then(|x| x.recall_at_10_rerigged)
                .map(|v| vec![(String::new(), v)])
                .unwrap_or_default()
        },
    },
    Target {
        name: "recall@10 of each half, store dense in near-copies of few motions",
        goal: Goal::AtLeast(0.99),
        ci: false,
        values: |r| {
            r.speed
                .dense
                .iter()
                .flat_map(|d| {
                    let from = d.first_clip;
                    [
                        (
                            format!("from clip {from}, near-copies stored"),
                            d.near_copies.recall_at_10,
                        ),
                        (
                            format!("from clip {from}, skeletons not in the store"),
                            d.held_out.recall_at_10,
                        ),
                    ]
                })
                .collect()
        },
    },
    Target {
        name: "median of skeletons not in the store over stored ones, at 1M frames (x)",
        goal: Goal::Below(1.5),
        ci: false,
        values: |r| {
            at_million(r)
                .and_then(|x| Some(x.indexed_ms_median_held_out? / x.indexed_ms_median_stored_rigs))
                .map(|v| vec![(String::new(), v)])
                .unwrap_or_default()
        },
    },
    Target {
        name: "indexed median growth, 1M to the largest store (x)",
        goal: Goal::Below(2.0),
        ci: false,
        values: |r| grown(r, |x| Some(x.indexed_ms_median)),
    },
    Target {
        name: "ingest rate at the largest store over 1M's",
        goal: Goal::AtLeast(0.8),
        ci: false,
        values: |r| grown(r, |x| x.ingest_frames_per_second),
    },
    Target {
        name: "indexed vs exact, largest store (x)",
        goal: Goal::AtLeast(50.0),
        ci: false,
        values: |r| {
            r.speed
                .largest()
                .map(|x| vec![(String::new(), x.speedup)])
                .unwrap_or_default()
        },
    },
    Target {
        name: "indexed median, largest store (ms)",
        goal: Goal::Below(5.0),
        ci: false,
        values: |r| {
            r.speed
                .largest()
                .map(|x| vec![(String::new(), x.indexed_ms_median)])
                .unwrap_or_default()
        },
    },
    Target {
        name: "bytes per frame, index included",
        goal: Goal::Below(200.0),
        ci: false,
        values: |r| {
            r.speed
                .largest()
                .and_then(|x| x.bytes_per_frame)
                .map(|b| vec![(String::new(), b)])
                .unwrap_or_default()
        },
    },
    Target {
        name: "ingest frames/s",
        goal: Goal::AtLeast(200_000.0),
        ci: false,
        values: |r| {
            r.speed
                .largest()
                .and_then(|x| x.ingest_frames_per_second)
                .map(|b| vec![(String::new(), b)])
                .unwrap_or_default()
        },
    },
    Target {
        name: "parse MB/s per core",
        goal: Goal::AtLeast(100.0),
        ci: false,
        values: |r| vec![(String::new(), r.speed.parse.posedb_mb_per_s)],
    },
    Target {
        name: "posedb query start to answer (ms)",
        goal: Goal::Below(200.0),
        ci: false,
        values: |r| {
            r.speed
                .cli_ms_median
                .map(|c| vec![(String::new(), c)])
                .unwrap_or_default()
        },
    },
];

/// The row of the size nearest 1,000,000 frames (within a factor 1.5).
fn at_million(r: &Report) -> Option<&crate::speed::Row> {
    r.speed
        .sizes
        .iter()
        .filter(|x| (x.frames as f64 / 1e6 - 1.0).abs() < 0.5)
        .min_by_key(|x| x.frames.abs_diff(1_000_000))
}

/// `f` of the largest store over `f` at 1M frames, when the largest is at
/// least 5 times bigger (none otherwise).
fn grown(r: &Report, f: fn(&crate::speed::Row) -> Option<f64>) -> Vec<(String, f64)> {
    let (Some(m), Some(l)) = (at_million(r), r.speed.largest()) else {
        return Vec::new();
    };
    if l.frames < 5 * m.frames {
        return Vec::new();
    }
    match (f(m), f(l)) {
        (Some(a), Some(b)) if a > 0.0 => vec![(format!("{} frames", l.frames), b / a)],
        _ => Vec::new(),
    }
}

/// A target's verdict on one value.
pub struct Verdict {
    pub name: String,
    pub goal: String,
    pub value: f64,
    pub met: bool,
    pub ci: bool,
}

/// Every target's verdicts.
pub fn check(r: &Report) -> Vec<Verdict> {
    let mut out = Vec::new();
    for t in TARGETS {
        for (row, x) in (t.values)(r) {
            out.push(Verdict {
                name: if row.is_empty() {
                    t.name.to_string()
                } else {
                    format!("{}, {row}", t.name)
                },
                goal: t.goal.to_string(),
                value: x,
                met: t.goal.met(x),
                ci: t.ci,
            });
        }
    }
    out
}

fn opt3(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.3}"))
}

fn opt1(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.1}"))
}

fn opt2(v: Option<f64>) -> String {
    v.map_or("-".into(), |x| format!("{x:.2}"))
}

/// BENCHMARKS.md.
pub fn markdown(r: &Report, plots: &[(String, String)], link_dir: &str) -> String {
    let mut s = String::new();
    let m = &r.machine;
    s += "# Benchmarks\n\nWritten by the evaluation, not by hand. Reproduce with:\n\n";
    let _ = write!(s, "```\n{}\n```\n\n", r.command);
    let _ = writeln!(
        s,
        "Run on {} ({} cores, {:.0} GiB, {} {}), {}, data `{}` ({} clips, {} frames), {:.0} s in all (invariance {:.0}, pairs {:.0}, signature {:.0}, similarity {:.0}, motion {:.0}, speed {:.0}). Medians of {} queries per size; ratios are measured in the same run.\n",
        m.cpu,
        m.cores,
        m.memory_gib,
        m.os,
        m.arch,
        r.date,
        r.data,
        r.source_clips,
        r.source_frames,
        r.seconds,
        r.phases.invariance,
        r.phases.pairs,
        r.phases.signature,
        r.phases.similarity,
        r.phases.motion,
        r.phases.speed,
        r.speed_queries
    );
    s += "## Targets\n\n| target | goal | measured | met | gates CI |\n|---|---|---|---|---|\n";
    for v in check(r) {
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} | {} | {} |",
            v.name,
            v.goal,
            v.value,
            if v.met { "yes" } else { "**no**" },
            if v.ci { "yes" } else { "" }
        );
    }
    s += "\n## Invariance (a transformed copy of a frame of a stored clip, searched in a store of the originals)\n\n";
    s += "Transforms of the file change names, scale, heading, channel orders, joints and frame rate; re-rig transforms (`variants::rerig`) put the same world pose on a skeleton built as another rig family builds it. A hit is the source clip within +-2 frames of the source frame, or a frame whose pose is no farther from the source pose than max(SAME_POSE, distance(query, source)).\n\n";
    s += "| transform | kind | top-1 | top-5 | queries | not analysed |\n|---|---|---|---|---|---|\n";
    for x in &r.invariance.rows {
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} | {:.3} | {} | {} |",
            x.name, x.kind, x.top1, x.top5, x.queries, x.not_analysed
        );
    }
    s += "\n## Same-capture pairs (INDEX.txt; each frame's best match in a scan of the other file)\n\n| pair | within +-2 | median error (frames) | queries |\n|---|---|---|---|\n";
    for x in &r.pairs.index {
        let _ = writeln!(
            s,
            "| {} | {:.3} | {} | {} |",
            x.name, x.within2, x.median_error, x.queries
        );
    }
    s += "\n## Cross-family pairs (a real file's motion retargeted by joint names onto a real skeleton of another family; `eval::crossrig`)\n\n";
    s += "The *design* pairs were looked at while the descriptor was designed; the *held-out* pairs were not, until it was fixed (then they were, and the retargeting and analysis bugs they showed were fixed); the *fresh* pairs were added after that and nothing was changed for them. A hit is strictly within +-2 frames of the truth, or (*same pose*) a frame no farther from the truth, in the scanned file, than max(SAME_POSE, the query's distance to the truth): a file that holds its motion twice has two right answers.\n\n| split | pairs | mean within +-2 | worst within +-2 | worst within +-2 or the same pose | not built |\n|---|---|---|---|---|---|\n";
    for x in &r.pairs.rig_summary {
        let _ = writeln!(
            s,
            "| {} | {} | {:.3} | {:.3} | {:.3} | {} |",
            x.split,
            x.pairs,
            x.mean_within2,
            x.min_within2,
            x.min_same_pose,
            x.failed.len()
        );
    }
    s += "\n| source | on the skeleton of | split | within +-2, source -> copy | copy -> source | or the same pose, source -> copy | copy -> source | same-frame distance |\n|---|---|---|---|---|---|---|---|\n";
    for x in &r.pairs.rig {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.4} |",
            x.source,
            x.target,
            x.split,
            x.within2_to_copy,
            x.within2_to_source,
            x.same_pose_to_copy,
            x.same_pose_to_source,
            x.same_frame_distance
        );
    }
    s += "\n## Rest T-poses of different families\n\n| rest pose | rest pose | distance | share of other clips' frames farther |\n|---|---|---|---|\n";
    for x in &r.pairs.t_poses {
        let _ = writeln!(
            s,
            "| {} | {} | {:.4} | {:.4} |",
            x.a, x.b, x.distance, x.share_farther
        );
    }
    let g = &r.signature;
    let _ = write!(
        s,
        "\n## Rig signature (a store of the data folder and every retargeted copy; the best match from another clip than the query's)\n\n| queries from | queries | the partner (same motion, same frame +-2, other rig) | a clip of the query's own rig | another clip |\n|---|---|---|---|---|\n| the originals | {} | {:.3} | {:.3} | {:.3} |\n| the copies | {} | {:.3} | {:.3} | {:.3} |\n| the copies, held-out pairs | {} | {:.3} | {:.3} | {:.3} |\n",
        g.from_originals.queries,
        g.from_originals.partner_first,
        g.from_originals.own_rig_first,
        g.from_originals.other_first,
        g.from_copies.queries,
        g.from_copies.partner_first,
        g.from_copies.own_rig_first,
        g.from_copies.other_first,
        g.from_copies_held_out.queries,
        g.from_copies_held_out.partner_first,
        g.from_copies_held_out.own_rig_first,
        g.from_copies_held_out.other_first,
    );
    let y = &r.similarity;
    let _ = write!(
        s,
        "\n## What a similarity means (the share of random pose pairs of different clips that are farther apart; schema.md section 4)\n\n| pairs | median similarity |\n|---|---|\n| the same frame on two rigs of different families (retargeted pairs) | {:.4} (10th percentile {:.4}) |\n| frames 1/30 s apart in one clip | {:.4} |\n| random frames of two different clips | {:.4} (90th percentile {:.4}) |\n",
        y.partner_median, y.partner_p10, y.consecutive_median, y.random_median, y.random_p90
    );
    s += "\n## Descriptor candidates, side by side (`eval::candidates`; within +-2 of a scan of the other file, mean over pairs; re-rig: scan of the original for re-rigged copies' frames)\n\n| candidate | cross-family, design | cross-family, held out | cross-family, fresh | INDEX.txt pairs | re-rigged copies | partner distance / median unrelated distance (lower is better) |\n|---|---|---|---|---|---|---|\n";
    for x in &r.pairs.candidates {
        let _ = writeln!(
            s,
            "| {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.5} |",
            x.candidate,
            x.rig_pairs_design,
            x.rig_pairs_held_out,
            x.rig_pairs_fresh,
            x.index_pairs,
            x.rerig_top1,
            x.partner_contrast
        );
    }
    let mo = &r.motion;
    let _ = write!(
        s,
        "\n## Motion search (`query --frames A..B --motion`; {:.0}-second stretches of the stored originals, transformed; a hit is the source clip within +-2 frames of the stretch's start, or a stretch no farther from the source stretch than the query is)\n\n| transform | motion top-1 | motion top-5 | pose of the middle frame, top-1 | queries |\n|---|---|---|---|---|\n",
        mo.seconds
    );
    for x in &mo.rows {
        let _ = writeln!(
            s,
            "| {} | {:.3} | {:.3} | {:.3} | {} |",
            x.transform, x.top1, x.top5, x.pose_top1, x.queries
        );
    }
    let _ = writeln!(
        s,
        "\nMotion query median {:.1} ms indexed, {:.1} ms exhaustive ({} frames); the indexed top-1 equals the exhaustive one in {:.3} of the queries.",
        mo.indexed_ms_median, mo.exact_ms_median, r.source_frames, mo.top1_agrees_with_exhaustive
    );
    s += "\n## Speed and index quality vs store size (default candidate budget)\n\nHalf the queries are frames of skeletons not in the store (`eval::HELD_OUT`).\n\n";
    s += "| frames | bytes/frame | ingest frames/s | exact median ms | indexed median ms | p95 | median, stored skeletons | median, skeletons not stored | speedup | recall@1 | recall@10 | recall@10 stored / not stored | frames scored | `posedb query` peak RSS MB |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    for x in &r.speed.sizes {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {:.1} | {:.2} | {:.2} | {:.2} | {} | {:.0}x | {:.3} | {:.3} | {:.3} / {} | {:.0} | {} |",
            x.frames,
            x.bytes_per_frame.map_or("-".into(), |b| format!("{b:.0}")),
            x.ingest_frames_per_second
                .map_or("-".into(), |b| format!("{b:.0}")),
            x.exact_ms_median,
            x.indexed_ms_median,
            x.indexed_ms_p95,
            x.indexed_ms_median_stored_rigs,
            opt2(x.indexed_ms_median_held_out),
            x.speedup,
            x.recall_at_1,
            x.recall_at_10,
            x.recall_at_10_stored_rigs,
            opt3(x.recall_at_10_held_out),
            x.candidates_median,
            x.query_peak_rss_bytes
                .map_or("-".into(), |b| format!("{:.0}", b as f64 / 1e6)),
        );
    }
    let _ = writeln!(
        s,
        "\nEach size's phases and each half's tail (the grown library was written or found in {:.0} s), and stored motion on re-rigged skeletons (one in {} speed queries, of the stored half, its clip re-rigged by the next re-rig row of the invariance table: its near-copies are in the store):\n\n| frames | queries | ingest s | index build s | files in the page cache before ingest | exact scans s | p95 ms, stored skeletons | p95 ms, not stored | re-rigged: queries | median / p95 ms | recall@10 |\n|---|---|---|---|---|---|---|---|---|---|---|",
        r.speed.library_seconds,
        crate::speed::RERIGGED_SHARE,
    );
    for x in &r.speed.sizes {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {:.2} | {} | {} | {} / {} | {} |",
            x.frames,
            x.queries,
            opt1(x.ingest_seconds),
            opt1(x.index_seconds),
            x.ingest_files_cached
                .map_or("-".into(), |c| format!("{:.0}%", 100.0 * c)),
            opt1(x.exact_scan_seconds),
            x.indexed_ms_p95_stored_rigs,
            opt2(x.indexed_ms_p95_held_out),
            x.rerigged_queries,
            opt2(x.indexed_ms_median_rerigged),
            opt2(x.indexed_ms_p95_rerigged),
            opt3(x.recall_at_10_rerigged),
        );
    }
    s += "\n## Candidate budget at the largest store\n\n| budget | indexed median ms | p95 | median / p95, stored skeletons | median / p95, not stored | speedup | recall@1 | recall@10 | recall@10 not stored | frames scored |\n|---|---|---|---|---|---|---|---|---|---|\n";
    for x in &r.speed.sweep {
        let _ = writeln!(
            s,
            "| {} | {:.2} | {:.2} | {:.2} / {:.2} | {} / {} | {:.0}x | {:.3} | {:.3} | {} | {:.0} |",
            x.candidates,
            x.indexed_ms_median,
            x.indexed_ms_p95,
            x.indexed_ms_median_stored_rigs,
            x.indexed_ms_p95_stored_rigs,
            opt2(x.indexed_ms_median_held_out),
            opt2(x.indexed_ms_p95_held_out),
            x.speedup,
            x.recall_at_1,
            x.recall_at_10,
            opt3(x.recall_at_10_held_out),
            x.candidates_median,
        );
    }
    if !r.speed.filters.is_empty() {
        s += "\n## Query filters at the largest store\n\nEach filtered query beside the same query unfiltered (default budget, same run), and the share of the exact scan's top 10 under the same filter that it returns. A clip filter keeping at most 5% of the frames is served by a scan of those clips (`query::FILTER_SCAN_SHARE`).\n\n| filter | frames kept | filtered median ms | unfiltered median ms | exact scan, same filter, ms | recall@10 vs exact | queries |\n|---|---|---|---|---|---|---|\n";
        for f in &r.speed.filters {
            let _ = writeln!(
                s,
                "| {} | {:.3} | {:.2} | {:.2} | {:.1} | {:.3} | {} |",
                f.filter,
                f.kept_share,
                f.filtered_ms_median,
                f.unfiltered_ms_median,
                f.exact_ms_median,
                f.recall_at_10,
                f.queries
            );
        }
    }
    for d in &r.speed.dense {
        let _ = writeln!(
            s,
            "\n## A store dense in near-copies of few motions, from stored clip {}\n\nEvery {}th stored clip from clip {} ({} clips) in {} replicas each, as many as a grown store of {} frames holds of each clip (`speed::dense`): {} frames, each pose with as many near-copies as at that size among a tenth of the motions. Replicas written or found in {:.0} s, ingest and index {:.1} s. Default budget. An answer no farther than the exact scan's 10th counts in \"within the exact 10th\" even where recall@10 misses it for a tie.\n\n| queries | count | exact median ms | indexed median / p95 ms | recall@10 | within the exact 10th | worst returned 10th / exact 10th | frames scored |\n|---|---|---|---|---|---|---|---|",
            d.first_clip,
            crate::speed::DENSE_CLIP_STEP,
            d.first_clip,
            d.clips,
            d.copies,
            crate::speed::DENSE_AS_IN,
            d.frames,
            d.write_seconds,
            d.ingest_seconds,
        );
        for (name, h) in [
            ("frames of its clips (near-copies stored)", &d.near_copies),
            ("skeletons not in the store", &d.held_out),
        ] {
            let _ = writeln!(
                s,
                "| {name} | {} | {:.0} | {:.2} / {:.2} | {:.3} | {:.3} | {:.4} | {:.0} |",
                h.queries,
                h.exact_ms_median,
                h.indexed_ms_median,
                h.indexed_ms_p95,
                h.recall_at_10,
                h.within_exact_10th,
                h.worst_10th_ratio,
                h.candidates_median,
            );
        }
    }
    s += "\n## Peers (same machine, same run)\n\n";
    let p = &r.speed.parse;
    let _ = writeln!(
        s,
        "- Parse, `{}` ({:.1} MB): posedb {:.0} MB/s, bvh_anim 0.4 {:.0} MB/s ({:.1}x). Every file of the folder ({} files), one core: {:.0} MB/s.",
        p.file,
        p.file_mb,
        p.posedb_mb_per_s,
        p.bvh_anim_mb_per_s,
        p.ratio,
        p.folder_files,
        p.folder_mb_per_s
    );
    let naive_row = |n: &crate::speed::Naive| r.speed.sizes.iter().find(|x| x.frames == n.frames);
    if let Some((n, l)) = r
        .speed
        .naive
        .as_ref()
        .and_then(|n| Some((n, naive_row(n)?)))
    {
        let _ = writeln!(
            s,
            "- Exhaustive search at {} frames (the largest store of at most `speed::NAIVE_MAX_FRAMES`): a plain loop of `posedb::compare` over decoded poses (one thread, what a script would do) {:.0} ms per query; posedb's exact scan (`--exact`) {:.0} ms; the index {:.2} ms.",
            n.frames, n.naive_ms_median, n.exact_ms_median, l.indexed_ms_median
        );
    }
    if let Some(c) = r.speed.cli_ms_median {
        let _ = writeln!(
            s,
            "- `posedb query` from start to printed answer on the largest store: median {c:.0} ms."
        );
    }
    let _ = writeln!(
        s,
        "- Invariance queries (indexed, store of the originals): median {:.2} ms.",
        r.invariance.query_ms_median
    );
    s += "\n## Plots\n\n";
    for (name, _) in plots {
        let _ = writeln!(s, "![{name}]({link_dir}/{name})\n");
    }
    s
}

/// The SVG plots.
pub fn write_plots(out: &Path, r: &Report) -> Vec<(String, String)> {
    let mut files = Vec::new();
    let sizes = &r.speed.sizes;
    let mut series = vec![
        Series {
            name: "exhaustive exact".into(),
            points: sizes
                .iter()
                .map(|x| (x.frames as f64, x.exact_ms_median))
                .collect(),
        },
        Series {
            name: "indexed".into(),
            points: sizes
                .iter()
                .map(|x| (x.frames as f64, x.indexed_ms_median))
                .collect(),
        },
    ];
    if let Some(n) = &r.speed.naive {
        series.push(Series {
            name: "naive compare loop".into(),
            points: vec![(n.frames as f64, n.naive_ms_median)],
        });
    }
    let log = |label: &str| Axis {
        label: label.into(),
        log: true,
        range: None,
    };
    files.push((
        "latency.svg".to_string(),
        plot::lines(
            "Query latency vs store size (median)",
            &log("stored frames"),
            &log("ms per query"),
            &series,
        ),
    ));
    let sweep = &r.speed.sweep;
    files.push((
        "recall.svg".to_string(),
        plot::lines(
            &format!(
                "Recall vs candidate budget ({} frames)",
                sizes.last().map_or(0, |x| x.frames)
            ),
            &log("candidate budget"),
            &Axis {
                label: "recall".into(),
                log: false,
                range: Some((0.8, 1.0)),
            },
            &[
                Series {
                    name: "recall@10".into(),
                    points: sweep
                        .iter()
                        .map(|x| (x.candidates as f64, x.recall_at_10))
                        .collect(),
                },
                Series {
                    name: "recall@1".into(),
                    points: sweep
                        .iter()
                        .map(|x| (x.candidates as f64, x.recall_at_1))
                        .collect(),
                },
                Series {
                    name: "recall@10 not stored".into(),
                    points: sweep
                        .iter()
                        .filter_map(|x| Some((x.candidates as f64, x.recall_at_10_held_out?)))
                        .collect(),
                },
            ],
        ),
    ));
    let rows = &r.invariance.rows;
    let cats: Vec<String> = rows.iter().map(|x| x.name.clone()).collect();
    files.push((
        "invariance.svg".to_string(),
        plot::bars(
            "Invariance: the source frame found, per transform",
            &cats,
            &Axis {
                label: "accuracy".into(),
                log: false,
                range: Some((0.0, 1.0)),
            },
            &[
                Series {
                    name: "top1".into(),
                    points: rows
                        .iter()
                        .enumerate()
                        .map(|(i, x)| (i as f64, x.top1))
                        .collect(),
                },
                Series {
                    name: "top5".into(),
                    points: rows
                        .iter()
                        .enumerate()
                        .map(|(i, x)| (i as f64, x.top5))
                        .collect(),
                },
            ],
        ),
    ));
    for (name, svg) in &files {
        std::fs::write(out.join(name), svg).expect("plot written");
    }
    files
}
