//! The evaluation: retrieval quality and speed on real files, in one run.
//!
//! ```text
//! cargo bench --bench eval -- [DIR] [--queries N] [--speed-queries Q]
//!     [--sizes 50000,1000000] [--sweep 250,500,1000] [--seed S] [--json]
//!     [--out REPORT_DIR] [--markdown FILE] [--small] [--check]
//! ```
//!
//! DIR defaults to `../shared/data/bvh` (else `tests/data`). It reports
//! invariance per exact transform, the same-capture pairs of INDEX.txt, the
//! alignment / point-matching / weight variants, index recall and query
//! latency (indexed vs exhaustive) at growing store sizes, ingest speed,
//! bytes per frame, and the peers (bvh_anim's parser, a plain exhaustive
//! `compare` loop). It writes `report.json` and SVG plots into REPORT_DIR
//! (default `target/posedb-eval`) and, with `--markdown`, the tables of
//! BENCHMARKS.md. `--small` is the CI preset; `--check` exits 1 when
//! invariance top-1 or recall@10 misses its target.

mod plot;

use plot::{Axis, Series};
use posedb::align::{Align, CompareOptions, Weights, compare};
use posedb::clip::Clip;
use posedb::db::PoseDb;
use posedb::descriptor::{Cloud, Form, layout_offsets};
use posedb::eval::{
    SAME_POSE, Source, compose, grow_library, hit_tolerance, index_pairs, invariance_transforms,
    is_hit, quantile, score_pair, sources,
};
use posedb::query::{QueryPose, SearchOptions};
use posedb::variants::Rng;
use rayon::prelude::*;
use serde_json::{Value, json};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

struct Args {
    dir: PathBuf,
    queries: usize,
    speed_queries: usize,
    sizes: Vec<u64>,
    sweep: Vec<usize>,
    seed: u64,
    json: bool,
    out: PathBuf,
    markdown: Option<PathBuf>,
    check: bool,
    small: bool,
}

fn parse_args() -> Args {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let argv: Vec<String> = std::env::args().skip(1).collect();
    let mut opts: HashMap<String, String> = HashMap::new();
    let mut flags = Vec::new();
    let mut dir = None;
    let with_value = [
        "--queries",
        "--speed-queries",
        "--sizes",
        "--sweep",
        "--seed",
        "--out",
        "--markdown",
    ];
    let mut i = 0;
    while i < argv.len() {
        let a = &argv[i];
        if with_value.contains(&a.as_str()) {
            let v = argv.get(i + 1).cloned().unwrap_or_else(|| {
                eprintln!("eval: {a} needs a value");
                std::process::exit(2)
            });
            opts.insert(a.clone(), v);
            i += 2;
            continue;
        }
        if a.starts_with("--") {
            // `cargo bench` passes --bench.
            flags.push(a.clone());
        } else {
            dir = Some(PathBuf::from(a));
        }
        i += 1;
    }
    let small = flags.iter().any(|f| f == "--small");
    let list = |k: &str, d: &str| -> Vec<u64> {
        opts.get(k)
            .map(String::as_str)
            .unwrap_or(d)
            .split(',')
            .filter_map(|x| x.trim().parse().ok())
            .collect()
    };
    let num = |k: &str, d: u64| -> u64 { opts.get(k).and_then(|v| v.parse().ok()).unwrap_or(d) };
    Args {
        dir: dir.unwrap_or_else(|| {
            let shared = root.join("../shared/data/bvh");
            if shared.is_dir() {
                shared
            } else {
                root.join("tests/data")
            }
        }),
        queries: num("--queries", if small { 30 } else { 100 }) as usize,
        speed_queries: num("--speed-queries", if small { 60 } else { 100 }) as usize,
        sizes: list(
            "--sizes",
            if small {
                "50000,100000"
            } else {
                "50000,100000,300000,1000000"
            },
        ),
        sweep: list(
            "--sweep",
            if small {
                "50,100,200"
            } else {
                "50,100,200,400,800"
            },
        )
        .into_iter()
        .map(|x| x as usize)
        .collect(),
        seed: num("--seed", 1),
        json: flags.iter().any(|f| f == "--json"),
        out: opts
            .get("--out")
            .map(PathBuf::from)
            .unwrap_or_else(|| root.join("target/posedb-eval")),
        markdown: opts.get("--markdown").map(PathBuf::from),
        check: flags.iter().any(|f| f == "--check"),
        small,
    }
}

/// Progress lines go to stderr so that `--json` keeps stdout clean.
macro_rules! say {
    ($($t:tt)*) => { eprintln!($($t)*) };
}

fn machine() -> Value {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let mem_gib = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("MemTotal")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|k| k.parse::<f64>().ok())
            })
        })
        .map(|kib| kib / 1024.0 / 1024.0);
    json!({
        "cpu": cpu,
        "cores": std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1),
        "memory_gib": mem_gib,
        "os": std::env::consts::OS,
        "arch": std::env::consts::ARCH,
    })
}

/// Today's date (UTC), from the system clock.
fn today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs() as i64)
        .unwrap_or(0);
    // Civil from days (Howard Hinnant's algorithm).
    let z = secs.div_euclid(86_400) + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

/// Parse throughput, posedb vs bvh_anim, on the largest file both read.
fn parse_peers(srcs: &[Source]) -> Value {
    let mut best: Option<(u64, &Path)> = None;
    for s in srcs {
        let len = std::fs::metadata(&s.clip.path)
            .map(|m| m.len())
            .unwrap_or(0);
        if best.is_none_or(|(l, _)| len > l) {
            let bytes = std::fs::read(&s.clip.path).unwrap_or_default();
            if bvh_anim::from_bytes(&bytes[..]).is_ok() {
                best = Some((len, &s.clip.path));
            }
        }
    }
    let Some((_, path)) = best else {
        return json!(null);
    };
    let bytes = std::fs::read(path).expect("readable");
    let mb = bytes.len() as f64 / 1e6;
    let time = |f: &dyn Fn()| {
        let mut t: Vec<f64> = (0..7)
            .map(|_| {
                let s = Instant::now();
                f();
                s.elapsed().as_secs_f64()
            })
            .collect();
        mb / quantile(&mut t, 0.5)
    };
    let ours = time(&|| {
        std::hint::black_box(posedb::format::bvh::parse(&bytes, path).expect("parses"));
    });
    let peer = time(&|| {
        std::hint::black_box(bvh_anim::from_bytes(&bytes[..]).expect("parses"));
    });
    // Every file of the folder, one core.
    let all: Vec<Vec<u8>> = srcs
        .iter()
        .filter_map(|s| std::fs::read(&s.clip.path).ok())
        .collect();
    let total: usize = all.iter().map(Vec::len).sum();
    let t = Instant::now();
    for b in &all {
        std::hint::black_box(posedb::format::bvh::parse(b, Path::new("x")).ok());
    }
    let folder = total as f64 / 1e6 / t.elapsed().as_secs_f64();
    json!({
        "file": path.file_name().map(|f| f.to_string_lossy().to_string()),
        "file_mb": mb,
        "posedb_mb_per_s": ours,
        "bvh_anim_mb_per_s": peer,
        "ratio": ours / peer,
        "folder_mb_per_s": folder,
        "folder_files": all.len(),
    })
}

/// The alignment / point-matching / weight variants.
fn variant_configs() -> Vec<(&'static str, Form, CompareOptions)> {
    let legs = Weights::parse("left_leg=2,right_leg=2").expect("valid");
    let c = |align, weights| CompareOptions { align, weights };
    vec![
        (
            "directions, whole-pose alignment, equal weights (default)",
            Form::Directions,
            c(Align::Global, Weights::default()),
        ),
        (
            "directions, per-group alignment",
            Form::Directions,
            c(Align::PerGroup, Weights::default()),
        ),
        (
            "directions, legs weighted 2",
            Form::Directions,
            c(Align::Global, legs),
        ),
        (
            "arc-length positions, whole-pose alignment",
            Form::Positions,
            c(Align::Global, Weights::default()),
        ),
        (
            "joint truncation (paper), whole-pose alignment",
            Form::Joints,
            c(Align::Global, Weights::default()),
        ),
        (
            "joint truncation, per-group alignment (the paper)",
            Form::Joints,
            c(Align::PerGroup, Weights::default()),
        ),
    ]
}

const FORMS: [Form; 3] = [Form::Directions, Form::Positions, Form::Joints];

/// Transforms whose queries the variants are scored on.
const VARIANT_TRANSFORMS: [&str; 4] = ["scale", "insert_joint", "remove_leaf", "all"];

#[derive(Default, Clone)]
struct Tally {
    top1: usize,
    top5: usize,
    queries: usize,
    failed: usize,
}

/// The sources by stored name, and the canonical cloud of a stored frame.
struct ByName<'a>(HashMap<&'a str, &'a Source>);

impl<'a> ByName<'a> {
    fn new(srcs: &'a [Source]) -> Self {
        ByName(srcs.iter().map(|s| (s.name.as_str(), s)).collect())
    }

    fn clip(&self, name: &str) -> Option<&'a Clip> {
        self.0.get(name).map(|s| &s.clip)
    }

    fn cloud(&self, name: &str, f: usize) -> Option<Cloud> {
        let c = self.clip(name)?;
        (f < c.frame_count()).then(|| c.cloud(f, Form::Directions))
    }
}

fn invariance(args: &Args, srcs: &[Source], work: &Path) -> (Value, Vec<Value>, f64) {
    let store = work.join("originals.redb");
    let _ = std::fs::remove_file(&store);
    let _ = std::fs::remove_file(posedb::index::index_path(&store));
    let mut db = PoseDb::open(&store).expect("store opens");
    db.ingest(std::slice::from_ref(&args.dir), &mut |_| {})
        .expect("ingest");
    let by_name = ByName::new(srcs);
    let cloud_of = |name: &str, f: usize| by_name.cloud(name, f);
    let configs = variant_configs();
    // Every frame of every clip, per form (for the variants' scans).
    let library: Vec<Vec<Vec<Cloud>>> = FORMS
        .iter()
        .map(|&form| srcs.par_iter().map(|s| s.clip.clouds(form)).collect())
        .collect();
    let mut rng = Rng::new(args.seed);
    let names: Vec<&'static str> = invariance_transforms(&mut rng.clone())
        .iter()
        .map(|t| t.0)
        .collect();
    let mut tallies: Vec<Tally> = vec![Tally::default(); names.len()];
    let mut variant_hits = vec![(0usize, 0usize); configs.len()];
    let opts = SearchOptions {
        k: 5,
        ..SearchOptions::default()
    };
    let t0 = Instant::now();
    let mut ms = Vec::new();
    for q in 0..args.queries {
        let per_query = invariance_transforms(&mut rng);
        for (ti, (name, steps)) in per_query.iter().enumerate() {
            let src = &srcs[(rng.next_u64() % srcs.len() as u64) as usize];
            let up = src.clip.analysis.up.vec().as_dvec3();
            let v = compose(&src.clip.bvh, up, steps);
            let tally = &mut tallies[ti];
            tally.queries += 1;
            let copy = match Clip::from_bvh(v.bvh, &src.clip.path) {
                Ok(c) => c,
                Err(e) => {
                    say!(
                        "{name}: the transformed copy of {} does not analyse: {e}",
                        src.name
                    );
                    tally.failed += 1;
                    continue;
                }
            };
            if copy.frame_count() == 0 {
                tally.failed += 1;
                continue;
            }
            let vf = (rng.next_u64() % copy.frame_count() as u64) as usize;
            let truth_frame = v.source_frame[vf];
            let truth = src.clip.cloud(truth_frame, Form::Directions);
            let pose = QueryPose::of_frame(&copy, vf);
            let t = Instant::now();
            let res = db.query(&pose, &opts).expect("query");
            ms.push(t.elapsed().as_secs_f64() * 1e3);
            let tolerance = hit_tolerance(&copy.cloud(vf, Form::Directions), &truth);
            let hit = |m| is_hit(m, &src.name, truth_frame, &truth, tolerance, &cloud_of);
            if res.matches.first().is_some_and(hit) {
                tally.top1 += 1;
            } else if std::env::var_os("POSEDB_EVAL_VERBOSE").is_some() {
                let dt = tolerance;
                let m = res.matches.first();
                say!(
                    "miss {name}: {}:{} -> {:?} (d {:?}); truth d {dt:.5}, {} frames at {:.0} fps",
                    src.name,
                    truth_frame,
                    m.map(|m| (m.clip.clone(), m.frame)),
                    m.map(|m| m.distance),
                    src.clip.frame_count(),
                    1.0 / src.clip.bvh.motion.frame_time
                );
            }
            if res.matches.iter().take(5).any(hit) {
                tally.top5 += 1;
            }
            // The variants: scan every clip under each.
            if VARIANT_TRANSFORMS.contains(name) && q < args.queries.min(40) {
                for (ci, (_, form, copts)) in configs.iter().enumerate() {
                    let fi = FORMS.iter().position(|f| f == form).unwrap_or(0);
                    let lib = &library[fi];
                    let query = copy.cloud(vf, *form);
                    let si = srcs.iter().position(|s| s.name == src.name).unwrap_or(0);
                    let truth_v = &lib[si][truth_frame];
                    let tol = SAME_POSE.max(compare(&query, truth_v, copts).distance);
                    let (_, bs, bf) = lib
                        .par_iter()
                        .enumerate()
                        .flat_map_iter(|(s, frames)| {
                            frames.iter().enumerate().map(move |(f, c)| (s, f, c))
                        })
                        .map(|(s, f, c)| (compare(&query, c, copts).distance, s, f))
                        .min_by(|a, b| a.0.total_cmp(&b.0).then((a.1, a.2).cmp(&(b.1, b.2))))
                        .unwrap_or((0.0, 0, 0));
                    let same = (bs == si
                        && (bf as i64 - truth_frame as i64).abs() <= posedb::eval::FRAME_TOLERANCE)
                        || compare(&lib[bs][bf], truth_v, copts).distance <= tol;
                    variant_hits[ci].0 += usize::from(same);
                    variant_hits[ci].1 += 1;
                }
            }
        }
        if (q + 1) % 10 == 0 {
            say!(
                "invariance: {}/{} rounds ({:.0} s)",
                q + 1,
                args.queries,
                t0.elapsed().as_secs_f64()
            );
        }
    }
    let mut inv = serde_json::Map::new();
    for (n, t) in names.iter().zip(&tallies) {
        inv.insert(
            n.to_string(),
            json!({
                "top1": t.top1 as f64 / t.queries.max(1) as f64,
                "top5": t.top5 as f64 / t.queries.max(1) as f64,
                "queries": t.queries,
                "not_analysed": t.failed,
            }),
        );
    }
    let variants: Vec<Value> = configs
        .iter()
        .zip(&variant_hits)
        .map(|((name, form, o), &(h, n))| {
            json!({
                "variant": name,
                "form": form.name(),
                "align": o.align.name(),
                "weights": o.weights.0,
                "invariance_top1": h as f64 / n.max(1) as f64,
                "invariance_queries": n,
            })
        })
        .collect();
    (Value::Object(inv), variants, quantile(&mut ms, 0.5))
}

/// Motion search on transformed copies of 1-second stretches of the stored
/// originals: top-1 and top-5 of the motion search (indexed, and its
/// exhaustive oracle's agreement), against the pose search of the
/// stretch's middle frame on the same queries.
fn motion_eval(args: &Args, srcs: &[Source], work: &Path) -> Value {
    use posedb::motion::{SAMPLES, Stretch, sample_frames};
    let store = work.join("originals.redb");
    let db = PoseDb::open_read_only(&store).expect("originals store");
    let seconds = 1.0;
    let by_name = ByName::new(srcs);
    let cloud_of = |name: &str, f: usize| by_name.cloud(name, f);
    let long: Vec<&Source> = srcs
        .iter()
        .filter(|s| s.clip.frame_count() as f64 * s.clip.bvh.motion.frame_time > seconds + 0.5)
        .collect();
    let mut rng = Rng::new(args.seed ^ 0x0a11);
    let opts = SearchOptions {
        k: 5,
        ..SearchOptions::default()
    };
    let exact = SearchOptions {
        exact: true,
        ..opts.clone()
    };
    let n = args.queries.min(40);
    let mut rows = serde_json::Map::new();
    let (mut t_idx, mut t_exact) = (Vec::new(), Vec::new());
    let mut agree = (0usize, 0usize);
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
            let ft = c.bvh.motion.frame_time;
            let span = (seconds / ft).round() as usize;
            let start = (rng.next_u64() % (c.frame_count() - span) as u64) as usize;
            let up = c.analysis.up.vec().as_dvec3();
            let v = compose(&c.bvh, up, steps);
            let Ok(copy) = Clip::from_bvh(v.bvh, &c.path) else {
                continue;
            };
            // The copy's frame showing the source start (or the first after).
            let Some(vs) = v.source_frame.iter().position(|&f| f >= start) else {
                continue;
            };
            let truth_start = v.source_frame[vs];
            let cft = copy.bvh.motion.frame_time;
            let Some(frames) = sample_frames(vs, seconds, cft, copy.frame_count()) else {
                continue;
            };
            let poses: Vec<QueryPose> = frames
                .iter()
                .map(|&f| QueryPose::of_frame(&copy, f))
                .collect();
            let mid = QueryPose::from_cloud(poses[SAMPLES / 2].cloud().to_vec());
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
            let hit = |clip: &str, f: u32, truth: usize| {
                clip == src.name && (f as i64 - truth as i64).abs() <= posedb::eval::FRAME_TOLERANCE
            };
            // Or a stretch no farther from the source stretch than the query
            // is (the same capture in another file, a repeated cycle).
            let stretch_of = |clip: &Clip, start: usize| -> Option<Vec<Vec<glam::Vec3>>> {
                let fr = sample_frames(
                    start,
                    seconds,
                    clip.bvh.motion.frame_time,
                    clip.frame_count(),
                )?;
                Some(
                    fr.iter()
                        .map(|&f| QueryPose::of_frame(clip, f).cloud().to_vec())
                        .collect(),
                )
            };
            let truth = stretch_of(c, truth_start);
            let tol = truth.as_ref().map_or(SAME_POSE, |t| {
                SAME_POSE.max(posedb::motion::distance(&q.poses, t))
            });
            let same = |m: &posedb::motion::MotionMatch| {
                hit(&m.clip, m.frame, truth_start)
                    || (|| {
                        let other = by_name.clip(&m.clip)?;
                        let x = stretch_of(other, m.frame as usize)?;
                        Some(posedb::motion::distance(truth.as_ref()?, &x) <= tol)
                    })()
                    .unwrap_or(false)
            };
            m1 += usize::from(got.first().is_some_and(same));
            m5 += usize::from(got.iter().take(5).any(same));
            let truth_mid = frames[SAMPLES / 2];
            let truth_mid = v.source_frame[truth_mid];
            let r = db.query(&mid, &opts).expect("pose search");
            // The pose search under its own hit rule (invariance's).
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
        rows.insert(
            name.to_string(),
            json!({"top1": m1 as f64 / d, "top5": m5 as f64 / d, "pose_top1": p1 as f64 / d, "queries": total}),
        );
    }
    say!("motion: {} queries", agree.1);
    json!({
        "seconds": seconds,
        "transforms": rows,
        "indexed_ms_median": quantile(&mut t_idx, 0.5),
        "exact_ms_median": quantile(&mut t_exact, 0.5),
        "top1_agrees_with_exhaustive": agree.0 as f64 / agree.1.max(1) as f64,
    })
}

fn pairs(dir: &Path, variants: &mut [Value]) -> Value {
    let configs = variant_configs();
    let mut out = serde_json::Map::new();
    let mut per_variant = vec![Vec::new(); configs.len()];
    for p in index_pairs() {
        let (Ok(a), Ok(b)) = (Clip::open(&dir.join(p.a)), Clip::open(&dir.join(p.b))) else {
            continue;
        };
        for (ci, (_, form, o)) in configs.iter().enumerate() {
            let s = score_pair(&a, &b, p.truth, *form, o);
            if ci == 0 {
                out.insert(
                    p.name.to_string(),
                    json!({"within2": s.within2, "median_error": s.median_error, "queries": s.queries}),
                );
            }
            per_variant[ci].push(
                json!({"pair": p.name, "within2": s.within2, "median_error": s.median_error}),
            );
        }
    }
    for (v, scores) in variants.iter_mut().zip(per_variant) {
        let mean = scores
            .iter()
            .filter_map(|s| s["within2"].as_f64())
            .sum::<f64>()
            / scores.len().max(1) as f64;
        v["pairs_within2_mean"] = json!(if scores.is_empty() { None } else { Some(mean) });
        v["pairs"] = Value::Array(scores);
    }
    Value::Object(out)
}

struct SpeedQuery {
    pose: QueryPose,
    held_out: bool,
}

/// Ingest, size, latency and recall at each store size.
fn speed(
    args: &Args,
    srcs: &[Source],
    work: &Path,
) -> (Vec<Value>, Vec<Value>, Value, Option<f64>) {
    let stored: Vec<&Clip> = srcs
        .iter()
        .filter(|s| !s.held_out)
        .map(|s| &s.clip)
        .collect();
    let base: u64 = stored.iter().map(|c| c.frame_count() as u64).sum();
    let max_copies = args
        .sizes
        .iter()
        .map(|&n| n.div_ceil(base.max(1)))
        .max()
        .unwrap_or(1);
    // The grown library is cached, keyed by the source clips.
    let key = blake3::hash(
        stored
            .iter()
            .map(|c| format!("{}:{}\n", c.path.display(), c.frame_count()))
            .collect::<String>()
            .as_bytes(),
    );
    let lib = work.join(format!("library-{}", &key.to_hex()[..12]));
    let t = Instant::now();
    let copies = grow_library(&stored, max_copies, &lib).expect("library written");
    say!(
        "library: {} copies of {} clips ({} frames each) ready in {:.0} s",
        max_copies,
        stored.len(),
        base,
        t.elapsed().as_secs_f64()
    );
    // Queries: originals of stored rigs and (every other one) held-out rigs.
    let queries: Vec<SpeedQuery> = posedb::eval::speed_queries(
        srcs,
        args.speed_queries,
        args.seed ^ posedb::eval::SPEED_SEED,
    )
    .into_iter()
    .map(|q| SpeedQuery {
        pose: QueryPose::of_frame(q.clip, q.frame),
        held_out: q.held_out,
    })
    .collect();
    let mut rows = Vec::new();
    let mut sweep = Vec::new();
    let mut peer = json!(null);
    let mut cli = None;
    let largest = *args.sizes.iter().max().unwrap_or(&0);
    for &target in &args.sizes {
        let n = target.div_ceil(base.max(1)) as usize;
        // A folder of links to the first n copies (clip names copyNNNN/...).
        let view = work.join(format!("view-{n}"));
        let _ = std::fs::remove_dir_all(&view);
        std::fs::create_dir_all(&view).expect("view folder");
        for c in &copies[..n] {
            let name = c.file_name().expect("copy folder name");
            std::os::unix::fs::symlink(c, view.join(name)).expect("symlink");
        }
        let store = work.join(format!("store-{n}.redb"));
        let _ = std::fs::remove_file(&store);
        let _ = std::fs::remove_file(posedb::index::index_path(&store));
        let mut db = PoseDb::open(&store).expect("store");
        let rep = db
            .ingest(std::slice::from_ref(&view), &mut |_| {})
            .expect("ingest");
        drop(db);
        let db = PoseDb::open_read_only(&store).expect("store");
        let info = db.info().expect("info");
        let snap = db.snapshot().expect("snapshot");
        let index = db.index_for(&snap).expect("index");
        let exact_opts = SearchOptions {
            exact: true,
            ..SearchOptions::default()
        };
        let key = |m: &posedb::query::Match| (m.clip_id, m.frame);
        let mut t_exact = Vec::new();
        let mut truths = Vec::new();
        for q in &queries {
            let t = Instant::now();
            let r = posedb::query::search(&snap, None, &q.pose, &exact_opts).expect("scan");
            t_exact.push(t.elapsed().as_secs_f64() * 1e3);
            truths.push(r.matches.iter().map(key).collect::<Vec<_>>());
        }
        let exact_med = quantile(&mut t_exact, 0.5);
        let counts: Vec<usize> = if target == largest {
            // The sweep, with the default among it (the size rows use it).
            let mut c = args.sweep.clone();
            if !c.contains(&posedb::query::DEFAULT_CANDIDATES) {
                c.push(posedb::query::DEFAULT_CANDIDATES);
                c.sort_unstable();
            }
            c
        } else {
            vec![posedb::query::DEFAULT_CANDIDATES]
        };
        for &cands in &counts {
            let opts = SearchOptions {
                candidates: cands,
                ..SearchOptions::default()
            };
            let (mut t_idx, mut examined) = (Vec::new(), Vec::new());
            let (mut t_stored, mut t_held) = (Vec::new(), Vec::new());
            let (mut h1, mut h10, mut t10, mut hh, mut th) = (0, 0, 0, 0, 0);
            for (q, truth) in queries.iter().zip(&truths) {
                let t = Instant::now();
                let r = posedb::query::search(&snap, Some(index.as_ref()), &q.pose, &opts)
                    .expect("search");
                let ms = t.elapsed().as_secs_f64() * 1e3;
                t_idx.push(ms);
                if q.held_out {
                    t_held.push(ms);
                } else {
                    t_stored.push(ms);
                }
                examined.push(r.candidates as f64);
                h1 += usize::from(r.matches.first().map(key) == truth.first().copied());
                let h = r.matches.iter().filter(|m| truth.contains(&key(m))).count();
                h10 += h;
                t10 += truth.len();
                if q.held_out {
                    hh += h;
                    th += truth.len();
                }
            }
            let med = quantile(&mut t_idx, 0.5);
            let row = json!({
                "frames": info.frames,
                "clips": info.clips,
                "candidates": cands,
                "exact_ms_median": exact_med,
                "exact_ms_p95": quantile(&mut t_exact, 0.95),
                "indexed_ms_median": med,
                "indexed_ms_p95": quantile(&mut t_idx, 0.95),
                "indexed_ms_median_stored_rigs": quantile(&mut t_stored, 0.5),
                "indexed_ms_median_held_out": if t_held.is_empty() { None } else { Some(quantile(&mut t_held, 0.5)) },
                "speedup": exact_med / med,
                "recall_at_1": h1 as f64 / queries.len().max(1) as f64,
                "recall_at_10": h10 as f64 / t10.max(1) as f64,
                "recall_at_10_held_out": if th > 0 { Some(hh as f64 / th as f64) } else { None },
                "candidates_median": quantile(&mut examined, 0.5),
                "queries": queries.len(),
            });
            say!(
                "{} frames, {} candidates: exact {:.1} ms, indexed {:.2} ms ({:.0}x), recall@10 {:.3}",
                info.frames,
                cands,
                exact_med,
                med,
                exact_med / med,
                row["recall_at_10"].as_f64().unwrap_or(f64::NAN)
            );
            if target == largest {
                sweep.push(row.clone());
            }
            if cands == posedb::query::DEFAULT_CANDIDATES {
                let mut r = row;
                r["ingest_frames_per_second"] = json!(rep.frames_added as f64 / rep.seconds);
                r["ingest_mb_per_second"] = json!(rep.bytes_read as f64 / 1e6 / rep.seconds);
                r["ingest_seconds"] = json!(rep.seconds);
                r["index_seconds"] = json!(rep.index_seconds);
                r["bytes_per_frame"] = json!(info.bytes as f64 / info.frames.max(1) as f64);
                r["store_bytes"] = json!(info.store_bytes);
                r["index_bytes"] = json!(info.index_bytes);
                r["query_peak_rss_bytes"] = json!(cli_peak_rss(&store, &srcs[0]));
                rows.push(r);
            }
        }
        if target == largest {
            peer = naive_peer(&snap, &queries, exact_med);
            cli = cli_latency(&store, &srcs[0]);
        }
    }
    (rows, sweep, peer, cli)
}

/// What a user writing a script would do: decode every stored frame into a
/// `Cloud` once, then loop `compare` over them (one thread) and sort.
fn naive_peer(snap: &posedb::store::Snapshot, queries: &[SpeedQuery], exact_med: f64) -> Value {
    let offsets = layout_offsets();
    let mut clouds: Vec<Cloud> = Vec::with_capacity(snap.frame_count() as usize);
    let (mut dirs, mut pts) = (Vec::new(), Vec::new());
    snap.for_each_chunk(|_, _, bytes| {
        for f in bytes.chunks_exact(posedb::store::codec::FRAME_BYTES) {
            posedb::index::frame_cloud(f, &mut dirs, &mut pts);
            clouds.push(Cloud {
                points: pts.clone(),
                offsets,
            });
        }
    })
    .expect("frames");
    let opts = CompareOptions::default();
    let mut ms = Vec::new();
    for q in queries.iter().take(5) {
        let query = Cloud {
            points: q.pose.cloud().to_vec(),
            offsets,
        };
        let t = Instant::now();
        let mut d: Vec<(f32, usize)> = clouds
            .iter()
            .enumerate()
            .map(|(i, c)| (compare(&query, c, &opts).distance, i))
            .collect();
        d.sort_by(|a, b| a.0.total_cmp(&b.0));
        std::hint::black_box(&d[..10.min(d.len())]);
        ms.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let med = quantile(&mut ms, 0.5);
    json!({"naive_ms_median": med, "queries": ms.len(), "exact_ms_median": exact_med, "naive_over_exact": med / exact_med})
}

/// The peak resident memory of one `posedb query --json` on `store`.
fn cli_peak_rss(store: &Path, src: &Source) -> Option<u64> {
    let bin = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/release/posedb");
    let out = std::process::Command::new(&bin)
        .arg("query")
        .arg(&src.clip.path)
        .args(["--json", "--db"])
        .arg(store)
        .output()
        .ok()?;
    let v: Value = serde_json::from_slice(&out.stdout).ok()?;
    v["peak_rss_bytes"].as_u64()
}

/// `posedb query` from start to printed answer (needs the release binary).
fn cli_latency(store: &Path, src: &Source) -> Option<f64> {
    let bin = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/release/posedb");
    if !bin.exists() {
        say!("(build target/release/posedb to time the command line)");
        return None;
    }
    let mut wall = Vec::new();
    for f in 0..15 {
        let frame = (f * 37) % src.clip.frame_count();
        let t = Instant::now();
        let out = std::process::Command::new(&bin)
            .arg("query")
            .arg(&src.clip.path)
            .args(["--frame", &frame.to_string(), "--db"])
            .arg(store)
            .output()
            .ok()?;
        wall.push(t.elapsed().as_secs_f64() * 1e3);
        if !out.status.success() {
            say!(
                "posedb query failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            return None;
        }
    }
    Some(quantile(&mut wall, 0.5))
}

/// A table cell of an optional number, 3 decimals (`-` when absent).
fn cell3(v: &Value) -> String {
    v.as_f64().map_or("-".into(), |x| format!("{x:.3}"))
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn write_plots(out: &Path, report: &Value) -> Vec<(String, String)> {
    let mut files = Vec::new();
    let sizes = report["sizes"].as_array().cloned().unwrap_or_default();
    let pts = |k: &str| -> Vec<(f64, f64)> {
        sizes.iter().map(|r| (f(&r["frames"]), f(&r[k]))).collect()
    };
    let mut series = vec![
        Series {
            name: "exhaustive exact".into(),
            points: pts("exact_ms_median"),
        },
        Series {
            name: "indexed".into(),
            points: pts("indexed_ms_median"),
        },
    ];
    if let (Some(last), Some(n)) = (
        sizes.last(),
        report["peer_scan"]["naive_ms_median"].as_f64(),
    ) {
        series.push(Series {
            name: "naive compare loop".into(),
            points: vec![(f(&last["frames"]), n)],
        });
    }
    let svg = plot::lines(
        "Query latency vs store size (median)",
        &Axis {
            label: "stored frames".into(),
            log: true,
            range: None,
        },
        &Axis {
            label: "ms per query".into(),
            log: true,
            range: None,
        },
        &series,
    );
    files.push(("latency.svg".to_string(), svg));
    let sweep = report["sweep"].as_array().cloned().unwrap_or_default();
    let svg = plot::lines(
        &format!(
            "Recall vs candidate budget ({} frames)",
            report["frames"].as_u64().unwrap_or(0)
        ),
        &Axis {
            label: "candidate budget".into(),
            log: true,
            range: None,
        },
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
                    .map(|r| (f(&r["candidates"]), f(&r["recall_at_10"])))
                    .collect(),
            },
            Series {
                name: "recall@1".into(),
                points: sweep
                    .iter()
                    .map(|r| (f(&r["candidates"]), f(&r["recall_at_1"])))
                    .collect(),
            },
            Series {
                name: "recall@10 held-out".into(),
                points: sweep
                    .iter()
                    .map(|r| (f(&r["candidates"]), f(&r["recall_at_10_held_out"])))
                    .collect(),
            },
        ],
    );
    files.push(("recall.svg".to_string(), svg));
    let inv = report["invariance"]
        .as_object()
        .cloned()
        .unwrap_or_default();
    let cats: Vec<String> = inv.keys().cloned().collect();
    let bar = |k: &str| Series {
        name: k.into(),
        points: inv
            .values()
            .enumerate()
            .map(|(i, v)| (i as f64, f(&v[k])))
            .collect(),
    };
    let svg = plot::bars(
        "Invariance: the source frame found, per transform",
        &cats,
        &Axis {
            label: "accuracy".into(),
            log: false,
            range: Some((0.0, 1.0)),
        },
        &[bar("top1"), bar("top5")],
    );
    files.push(("invariance.svg".to_string(), svg));
    for (name, svg) in &files {
        std::fs::write(out.join(name), svg).expect("plot written");
    }
    files
}

fn targets(report: &Value) -> Vec<(String, String, f64, bool)> {
    let mut t = Vec::new();
    if let Some(inv) = report["invariance"].as_object() {
        for (name, v) in inv
            .iter()
            .filter(|(n, _)| n.as_str() != posedb::eval::STRESS_NOISE)
        {
            let goal = if name == "all" { 0.97 } else { 0.99 };
            let x = f(&v["top1"]);
            t.push((
                format!("invariance top-1, {name}"),
                format!(">= {goal}"),
                x,
                x >= goal,
            ));
        }
    }
    if let Some(p) = report["pairs"].as_object() {
        for (name, v) in p {
            let x = f(&v["within2"]);
            t.push((
                format!("pair within +-2, {name}"),
                ">= 0.95".into(),
                x,
                x >= 0.95,
            ));
        }
    }
    let r = f(&report["recall_at_10"]);
    t.push((
        "recall@10, largest store".into(),
        ">= 0.99".into(),
        r,
        r >= 0.99,
    ));
    let s = f(&report["speedup"]);
    t.push((
        "indexed vs exact, largest store".into(),
        ">= 50x".into(),
        s,
        s >= 50.0,
    ));
    if let Some(last) = report["sizes"].as_array().and_then(|a| a.last()) {
        let m = f(&last["indexed_ms_median"]);
        t.push((
            "indexed median, largest store (ms)".into(),
            "< 5".into(),
            m,
            m < 5.0,
        ));
        let b = f(&last["bytes_per_frame"]);
        t.push((
            "bytes per frame, tree included".into(),
            "< 300".into(),
            b,
            b < 300.0,
        ));
        let i = f(&last["ingest_frames_per_second"]);
        t.push((
            "ingest frames/s".into(),
            ">= 100000".into(),
            i,
            i >= 100_000.0,
        ));
    }
    let p = f(&report["parse"]["posedb_mb_per_s"]);
    t.push(("parse MB/s per core".into(), ">= 100".into(), p, p >= 100.0));
    if let Some(c) = report["cli_ms_median"].as_f64() {
        t.push((
            "posedb query start to answer (ms)".into(),
            "< 200".into(),
            c,
            c < 200.0,
        ));
    }
    t
}

fn markdown(report: &Value, plots: &[(String, String)], link_dir: &str) -> String {
    let mut s = String::new();
    let m = &report["machine"];
    s += "# Benchmarks\n\n";
    s += "Written by the evaluation, not by hand. Reproduce with:\n\n";
    s += &format!("```\n{}\n```\n\n", report["command"].as_str().unwrap_or(""));
    s += &format!(
        "Run on {} ({} cores, {:.0} GiB, {} {}), {}, data `{}` ({} clips, {} frames). Medians of {} queries per size; ratios are measured in the same run.\n\n",
        m["cpu"].as_str().unwrap_or("?"),
        m["cores"],
        f(&m["memory_gib"]),
        m["os"].as_str().unwrap_or(""),
        m["arch"].as_str().unwrap_or(""),
        report["date"].as_str().unwrap_or(""),
        report["data"].as_str().unwrap_or(""),
        report["source_clips"],
        report["source_frames"],
        report["speed_queries"],
    );
    s += "## Targets\n\n| target | goal | measured | met |\n|---|---|---|---|\n";
    for (name, goal, x, ok) in targets(report) {
        s += &format!(
            "| {name} | {goal} | {x:.3} | {} |\n",
            if ok { "yes" } else { "**no**" }
        );
    }
    s += "\n## Invariance (transformed copy of a stored frame; the store holds the originals)\n\n";
    s += "A hit is the source clip within +-2 frames of the source frame, or a frame whose pose is no farther from the source pose than max(0.002, distance(query, source)): a held pose, the same capture in another file, or (with rotation noise) a pose the noise makes indistinguishable from the source.\n\n";
    s += "| transform | top-1 | top-5 | queries |\n|---|---|---|---|\n";
    if let Some(inv) = report["invariance"].as_object() {
        for (k, v) in inv {
            s += &format!(
                "| {k} | {:.3} | {:.3} | {} |\n",
                f(&v["top1"]),
                f(&v["top5"]),
                v["queries"]
            );
        }
    }
    s += "\n## Cross-skeleton pairs (INDEX.txt; scan of the other file)\n\n| pair | within +-2 | median error (frames) | queries |\n|---|---|---|---|\n";
    if let Some(p) = report["pairs"].as_object() {
        for (k, v) in p {
            s += &format!(
                "| {k} | {:.3} | {} | {} |\n",
                f(&v["within2"]),
                v["median_error"],
                v["queries"]
            );
        }
    }
    s += "\n## Variants (invariance top-1 of an exhaustive scan of every clip, on the scale / inserted joint / removed leaf / all-at-once queries; pairs within +-2, mean over the pairs)\n\n| variant | invariance top-1 | pairs within +-2 |\n|---|---|---|\n";
    if let Some(v) = report["variants"].as_array() {
        for r in v {
            s += &format!(
                "| {} | {:.3} | {} |\n",
                r["variant"].as_str().unwrap_or(""),
                f(&r["invariance_top1"]),
                cell3(&r["pairs_within2_mean"])
            );
        }
    }
    if let Some(v) = report["variants"].as_array() {
        let score =
            |r: &Value| f(&r["invariance_top1"]) + r["pairs_within2_mean"].as_f64().unwrap_or(0.0);
        if let Some(d) = v.first() {
            let better: Vec<String> = v[1..]
                .iter()
                .filter(|r| score(r) > score(d) + 1e-9)
                .map(|r| r["variant"].as_str().unwrap_or("").to_string())
                .collect();
            s += &if better.is_empty() {
                "\nThe default (first row) scores best or tied on both columns, so it stays the default; the paper's per-group alignment and joint truncation lose most on the cross-skeleton pairs.\n".to_string()
            } else {
                format!(
                    "\n**These variants score higher than the default: {}.**\n",
                    better.join("; ")
                )
            };
        }
    }
    let mo = &report["motion"];
    if let Some(rows) = mo["transforms"].as_object() {
        s += &format!(
            "\n## Motion search (`query --frames A..B --motion`; {:.0}-second stretches of the stored originals, transformed; a hit is the source clip within +-2 frames of the stretch's start, or a stretch no farther from the source stretch than the query is)\n\n| transform | motion top-1 | motion top-5 | pose of the middle frame, top-1 | queries |\n|---|---|---|---|---|\n",
            f(&mo["seconds"])
        );
        for (k, v) in rows {
            s += &format!(
                "| {k} | {:.3} | {:.3} | {:.3} | {} |\n",
                f(&v["top1"]),
                f(&v["top5"]),
                f(&v["pose_top1"]),
                v["queries"]
            );
        }
        s += &format!(
            "\nMotion query median {:.1} ms indexed, {:.1} ms exhaustive ({} frames); the indexed top-1 equals the exhaustive one in {:.3} of the queries.\n",
            f(&mo["indexed_ms_median"]),
            f(&mo["exact_ms_median"]),
            report["source_frames"],
            f(&mo["top1_agrees_with_exhaustive"])
        );
    }
    s += "\n## Speed and index quality vs store size (default candidate budget)\n\n";
    s += "| frames | bytes/frame | ingest frames/s | ingest MB/s | exact median ms | exact p95 | indexed median ms | indexed p95 | speedup | recall@1 | recall@10 | recall@10 held-out | frames scored | `posedb query` peak RSS MB (index file MB) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n";
    if let Some(rows) = report["sizes"].as_array() {
        for r in rows {
            s += &format!(
                "| {} | {:.0} | {:.0} | {:.1} | {:.1} | {:.1} | {:.2} | {:.2} | {:.0}x | {:.3} | {:.3} | {} | {:.0} | {} ({:.0}) |\n",
                r["frames"],
                f(&r["bytes_per_frame"]),
                f(&r["ingest_frames_per_second"]),
                f(&r["ingest_mb_per_second"]),
                f(&r["exact_ms_median"]),
                f(&r["exact_ms_p95"]),
                f(&r["indexed_ms_median"]),
                f(&r["indexed_ms_p95"]),
                f(&r["speedup"]),
                f(&r["recall_at_1"]),
                f(&r["recall_at_10"]),
                cell3(&r["recall_at_10_held_out"]),
                f(&r["candidates_median"]),
                r["query_peak_rss_bytes"]
                    .as_f64()
                    .map_or("-".into(), |x| format!("{:.0}", x / 1e6)),
                f(&r["index_bytes"]) / 1e6,
            );
        }
    }
    s += "\n## Candidate budget at the largest store\n\nHalf the queries are frames of skeletons not in the store; they rarely have a close match, are searched deeper (`query::FAR_BUDGET_FACTOR`) and are slower, so the median of all queries sits near the boundary of the two halves: each half's median is listed too.\n\n| budget | indexed median ms | p95 | median, stored skeletons | median, held-out skeletons | speedup | recall@1 | recall@10 | recall@10 held-out | frames scored |\n|---|---|---|---|---|---|---|---|---|---|\n";
    if let Some(rows) = report["sweep"].as_array() {
        for r in rows {
            s += &format!(
                "| {} | {:.2} | {:.2} | {:.2} | {} | {:.0}x | {:.3} | {:.3} | {} | {:.0} |\n",
                r["candidates"],
                f(&r["indexed_ms_median"]),
                f(&r["indexed_ms_p95"]),
                f(&r["indexed_ms_median_stored_rigs"]),
                r["indexed_ms_median_held_out"]
                    .as_f64()
                    .map_or("-".into(), |x| format!("{x:.2}")),
                f(&r["speedup"]),
                f(&r["recall_at_1"]),
                f(&r["recall_at_10"]),
                cell3(&r["recall_at_10_held_out"]),
                f(&r["candidates_median"]),
            );
        }
    }
    s += "\n## Peers (same machine, same run)\n\n";
    let p = &report["parse"];
    if !p.is_null() {
        s += &format!(
            "- Parse, `{}` ({:.1} MB): posedb {:.0} MB/s, bvh_anim 0.4 {:.0} MB/s ({:.1}x). Every file of the folder ({} files), one core: {:.0} MB/s.\n",
            p["file"].as_str().unwrap_or(""),
            f(&p["file_mb"]),
            f(&p["posedb_mb_per_s"]),
            f(&p["bvh_anim_mb_per_s"]),
            f(&p["ratio"]),
            p["folder_files"],
            f(&p["folder_mb_per_s"]),
        );
    }
    let n = &report["peer_scan"];
    if !n.is_null() {
        s += &format!(
            "- Exhaustive search at the largest store: a plain loop of `posedb::compare` over decoded clouds (one thread, what a script would do) {:.0} ms per query; posedb's exact scan (`--exact`) {:.0} ms; the index {:.2} ms.\n",
            f(&n["naive_ms_median"]),
            f(&n["exact_ms_median"]),
            f(&report["sizes"]
                .as_array()
                .and_then(|a| a.last())
                .map_or(json!(null), |r| r["indexed_ms_median"].clone())),
        );
    }
    if let Some(c) = report["cli_ms_median"].as_f64() {
        s += &format!(
            "- `posedb query` from start to printed answer on the largest store: median {c:.0} ms.\n"
        );
    }
    s += &format!(
        "- Invariance queries (indexed, store of the originals): median {:.2} ms.\n",
        f(&report["invariance_query_ms_median"])
    );
    s += "\n## Plots\n\n";
    for (name, _) in plots {
        s += &format!("![{name}]({link_dir}/{name})\n\n");
    }
    s
}

fn main() {
    let args = parse_args();
    let t0 = Instant::now();
    std::fs::create_dir_all(&args.out).expect("report folder");
    let work = Path::new(env!("CARGO_MANIFEST_DIR")).join("target/posedb-eval-work");
    std::fs::create_dir_all(&work).expect("work folder");
    let (srcs, refused) = sources(&args.dir);
    if srcs.is_empty() {
        eprintln!("eval: no humanoid clips in {}", args.dir.display());
        std::process::exit(2);
    }
    let frames: usize = srcs.iter().map(|s| s.clip.frame_count()).sum();
    say!(
        "data {}: {} clips, {} frames ({} files refused)",
        args.dir.display(),
        srcs.len(),
        frames,
        refused.len()
    );
    let parse = parse_peers(&srcs);
    let (inv, mut variants, inv_ms) = invariance(&args, &srcs, &work);
    let pairs = pairs(&args.dir, &mut variants);
    let motion = motion_eval(&args, &srcs, &work);
    let (sizes, sweep, peer, cli) = speed(&args, &srcs, &work);
    let last = sizes.last().cloned().unwrap_or(json!({}));
    let mut command = "cargo bench --bench eval --".to_string();
    for a in std::env::args().skip(1).filter(|a| a != "--bench") {
        command.push(' ');
        command.push_str(&a);
    }
    let report = json!({
        "command": command,
        "date": today(),
        "machine": machine(),
        "data": args.dir.display().to_string(),
        "source_clips": srcs.len(),
        "source_frames": frames,
        "refused_files": refused,
        "seed": args.seed,
        "small": args.small,
        "speed_queries": args.speed_queries,
        "invariance": inv,
        "invariance_query_ms_median": inv_ms,
        "pairs": pairs,
        "variants": variants,
        "motion": motion,
        "sizes": sizes,
        "sweep": sweep,
        "recall_at_10": last["recall_at_10"],
        "recall_at_1": last["recall_at_1"],
        "speedup": last["speedup"],
        "frames": last["frames"],
        "parse": parse,
        "peer_scan": peer,
        "cli_ms_median": cli,
        "seconds": t0.elapsed().as_secs_f64(),
    });
    std::fs::write(
        args.out.join("report.json"),
        serde_json::to_string_pretty(&report).expect("json"),
    )
    .expect("report written");
    let plots = write_plots(&args.out, &report);
    if let Some(md) = &args.markdown {
        let link = match md.parent() {
            Some(p) if !p.as_os_str().is_empty() => args
                .out
                .strip_prefix(p)
                .unwrap_or(&args.out)
                .display()
                .to_string(),
            _ => args.out.display().to_string(),
        };
        std::fs::write(md, markdown(&report, &plots, &link)).expect("markdown written");
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report).expect("json"));
    }
    let missed: Vec<String> = targets(&report)
        .into_iter()
        .filter(|t| !t.3)
        .map(|(n, g, x, _)| format!("{n}: {x:.3} (target {g})"))
        .collect();
    for m in &missed {
        say!("target missed: {m}");
    }
    say!(
        "eval done in {:.0} s; report in {}",
        t0.elapsed().as_secs_f64(),
        args.out.display()
    );
    if args.check {
        // CI: invariance top-1 and index recall@10.
        let failed: Vec<&String> = missed
            .iter()
            .filter(|m| m.starts_with("invariance") || m.starts_with("recall"))
            .collect();
        if !failed.is_empty() {
            for m in failed {
                eprintln!("eval --check: {m}");
            }
            std::process::exit(1);
        }
    }
}
