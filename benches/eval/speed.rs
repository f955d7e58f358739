//! Speed and index quality at growing store sizes: ingest, bytes per frame,
//! the exhaustive exact scan against the indexed search (latency, recall,
//! frames scored; each half of the queries apart: skeletons in the store
//! and skeletons not in it; and stored motion on re-rigged skeletons), a
//! sweep of the candidate budget at the largest size, and the peers
//! (bvh_anim's parser, a plain loop of `compare`, the command line from
//! start to answer).

use crate::{Settings, say};
use posedb::advanced::Internals;
use posedb::align::{CompareOptions, compare};
use posedb::clip::Clip;
use posedb::db::PoseDb;
use posedb::descriptor::Cloud;
use posedb::eval::{Source, grow_library, quantile};
use posedb::query::{Match, QueryPose, SearchOptions};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;

/// One store size at one candidate budget.
#[derive(Serialize, Clone, Debug, Default)]
pub struct Row {
    pub frames: u64,
    pub clips: usize,
    pub candidates: usize,
    pub exact_ms_median: f64,
    pub exact_ms_p95: f64,
    pub indexed_ms_median: f64,
    pub indexed_ms_p95: f64,
    pub indexed_ms_median_stored_rigs: f64,
    pub indexed_ms_p95_stored_rigs: f64,
    pub indexed_ms_median_held_out: Option<f64>,
    pub indexed_ms_p95_held_out: Option<f64>,
    pub speedup: f64,
    pub recall_at_1: f64,
    pub recall_at_10: f64,
    pub recall_at_10_stored_rigs: f64,
    pub recall_at_10_held_out: Option<f64>,
    pub candidates_median: f64,
    pub queries: usize,
    pub ingest_frames_per_second: Option<f64>,
    pub ingest_mb_per_second: Option<f64>,
    pub ingest_seconds: Option<f64>,
    pub index_seconds: Option<f64>,
    /// The share of the ingested files' bytes in the system's page cache
    /// just before the ingest (Linux); the rest was read from the disk,
    /// which costs the ingest CPU time of its own.
    pub ingest_files_cached: Option<f64>,
    pub bytes_per_frame: Option<f64>,
    pub store_bytes: Option<u64>,
    pub index_bytes: Option<u64>,
    pub query_peak_rss_bytes: Option<u64>,
    /// The exact scans that give the true answers of every query (this
    /// size's phase time beside ingest and index).
    pub exact_scan_seconds: Option<f64>,
    /// Queries of stored motion on re-rigged skeletons (see
    /// [`RERIGGED_SHARE`]), at the default budget.
    pub rerigged_queries: usize,
    pub indexed_ms_median_rerigged: Option<f64>,
    pub indexed_ms_p95_rerigged: Option<f64>,
    pub recall_at_10_rerigged: Option<f64>,
}

/// Parse throughput, posedb against bvh_anim.
#[derive(Serialize, Clone, Debug, Default)]
pub struct Parse {
    pub file: String,
    pub file_mb: f64,
    pub posedb_mb_per_s: f64,
    pub bvh_anim_mb_per_s: f64,
    pub ratio: f64,
    pub folder_mb_per_s: f64,
    pub folder_files: usize,
}

/// A plain loop of `compare` over decoded poses, one thread.
#[derive(Serialize, Clone, Debug, Default)]
pub struct Naive {
    /// The store it ran on (the largest at most [`NAIVE_MAX_FRAMES`]).
    pub frames: u64,
    pub naive_ms_median: f64,
    pub queries: usize,
    pub exact_ms_median: f64,
    pub naive_over_exact: f64,
}

#[derive(Serialize, Clone, Debug, Default)]
pub struct Speed {
    /// Every size at the default budget.
    pub sizes: Vec<Row>,
    /// The budget sweep at the largest size.
    pub sweep: Vec<Row>,
    pub parse: Parse,
    pub naive: Option<Naive>,
    /// `posedb query` from start to printed answer, largest store.
    pub cli_ms_median: Option<f64>,
    /// Writing (or finding) the grown library.
    pub library_seconds: f64,
    /// Query filters at the largest store: cost beside the unfiltered
    /// query, and agreement with the exact scan under the same filter.
    pub filters: Vec<FilterRow>,
    /// The stores dense in near-copies of few motions, one per
    /// [`DENSE_FIRST_CLIPS`] (none with `--small`).
    pub dense: Vec<Dense>,
}

/// One query filter at the largest store (default budget).
#[derive(Serialize, Clone, Debug, Default)]
pub struct FilterRow {
    pub filter: String,
    /// Share of the stored frames the filter's clips hold.
    pub kept_share: f64,
    pub filtered_ms_median: f64,
    pub unfiltered_ms_median: f64,
    /// The exact scan with the same filter.
    pub exact_ms_median: f64,
    /// Of the exact scan's top 10 (same filter), the share found.
    pub recall_at_10: f64,
    pub queries: usize,
}

impl Speed {
    /// The largest size's row.
    pub fn largest(&self) -> Option<&Row> {
        self.sizes.last()
    }
}

fn parse_peers(srcs: &[Source]) -> Parse {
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
        return Parse::default();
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
    let all: Vec<Vec<u8>> = srcs
        .iter()
        .filter_map(|s| std::fs::read(&s.clip.path).ok())
        .collect();
    let total: usize = all.iter().map(Vec::len).sum();
    let t = Instant::now();
    for b in &all {
        std::hint::black_box(posedb::format::bvh::parse(b, Path::new("x")).ok());
    }
    Parse {
        file: path
            .file_name()
            .map(|f| f.to_string_lossy().to_string())
            .unwrap_or_default(),
        file_mb: mb,
        posedb_mb_per_s: ours,
        bvh_anim_mb_per_s: peer,
        ratio: ours / peer,
        folder_mb_per_s: total as f64 / 1e6 / t.elapsed().as_secs_f64(),
        folder_files: all.len(),
    }
}

struct Query {
    pose: QueryPose,
    held_out: bool,
}

/// The naive peer decodes every stored frame into memory (about 0.5 KB a
/// frame) and loops over them on one thread: it runs on the largest store
/// of at most this many frames.
pub const NAIVE_MAX_FRAMES: u64 = 2_000_000;

/// Queries of each filter row (the first ones, alternately of each half):
/// every filter's exact scan at 10M frames costs about 1.5 s a query.
pub const FILTER_QUERIES: usize = 60;

/// One in this many speed queries is also asked on its clip re-rigged:
/// the first of the stored half's frames, each clip re-rigged by the next
/// row of the invariance table's re-rig transforms (all at once among
/// them; `eval::crossrig::rerig_transforms`). Stored motion on skeletons
/// not in the store, whose near-copies are in it: the hip line turned is
/// among them, the case the far queries' cells missed at first.
pub const RERIGGED_SHARE: usize = 4;

pub fn run(st: &Settings, srcs: &[Source]) -> Speed {
    let parse = parse_peers(srcs);
    let stored: Vec<&Clip> = srcs
        .iter()
        .filter(|s| !s.held_out)
        .map(|s| &s.clip)
        .collect();
    let base: u64 = stored.iter().map(|c| c.frame_count() as u64).sum();
    let max_copies = st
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
    let lib = st.work.join(format!("library-{}", &key.to_hex()[..12]));
    let t = Instant::now();
    let copies = grow_library(&stored, max_copies, &lib).expect("library written");
    let library_seconds = t.elapsed().as_secs_f64();
    say!(
        "library: {} copies of {} clips ({} frames each) ready in {:.0} s",
        max_copies,
        stored.len(),
        base,
        t.elapsed().as_secs_f64()
    );
    let queries: Vec<Query> =
        posedb::eval::speed_queries(srcs, st.speed_queries, st.seed ^ posedb::eval::SPEED_SEED)
            .into_iter()
            .map(|q| Query {
                pose: QueryPose::of_frame(q.clip, q.frame),
                held_out: q.held_out,
            })
            .collect();
    let rerigged: Vec<Query> = posedb::eval::crossrig::rerigged_queries(
        &posedb::eval::speed_queries(srcs, st.speed_queries, st.seed ^ posedb::eval::SPEED_SEED),
        st.speed_queries / RERIGGED_SHARE,
        st.seed,
    )
    .into_iter()
    .map(|(copy, frame, _)| Query {
        pose: QueryPose::of_frame(&copy, frame),
        held_out: true,
    })
    .collect();
    let mut out = Speed {
        parse,
        library_seconds,
        ..Speed::default()
    };
    let largest = *st.sizes.iter().max().unwrap_or(&0);
    let naive_at = st
        .sizes
        .iter()
        .copied()
        .filter(|&n| n <= NAIVE_MAX_FRAMES)
        .max();
    for &target in &st.sizes {
        let n = target.div_ceil(base.max(1)) as usize;
        // A folder of links to the first n copies (clip names copyNNNN/...).
        let view = st.work.join(format!("view-{n}"));
        let _ = std::fs::remove_dir_all(&view);
        std::fs::create_dir_all(&view).expect("view folder");
        for c in &copies[..n] {
            std::os::unix::fs::symlink(c, view.join(c.file_name().expect("copy folder name")))
                .expect("symlink");
        }
        let store = st.work.join(format!("store-{n}.redb"));
        let files_cached = page_cache_share(&copies[..n]);
        let (db, rep) = fresh_store(&store, &view);
        let info = db.info().expect("info");
        let snap = db.snapshot().expect("snapshot");
        let index = db.index_for(&snap).expect("index");
        let exact_opts = SearchOptions {
            exact: true,
            ..SearchOptions::default()
        };
        let key = |m: &Match| (m.clip_id, m.frame);
        let scans = Instant::now();
        let (exact, mut t_exact) = exact_scans(&snap, queries.iter().map(|q| &q.pose));
        let truths: Vec<Vec<_>> = exact
            .iter()
            .map(|r| r.matches.iter().map(key).collect())
            .collect();
        let rerig_truths: Vec<Vec<_>> = rerigged
            .iter()
            .map(|q| {
                let r = posedb::query::search(&snap, None, &q.pose, &exact_opts).expect("scan");
                r.matches.iter().map(key).collect()
            })
            .collect();
        let exact_scan_seconds = scans.elapsed().as_secs_f64();
        let exact_med = quantile(&mut t_exact, 0.5);
        let exact_p95 = quantile(&mut t_exact, 0.95);
        let budgets: Vec<usize> = if target == largest {
            let mut c = st.sweep.clone();
            if !c.contains(&posedb::query::DEFAULT_CANDIDATES) {
                c.push(posedb::query::DEFAULT_CANDIDATES);
                c.sort_unstable();
            }
            c
        } else {
            vec![posedb::query::DEFAULT_CANDIDATES]
        };
        for &cands in &budgets {
            let opts = SearchOptions {
                candidates: cands,
                ..SearchOptions::default()
            };
            let (mut all_ms, mut examined) = (Vec::new(), Vec::new());
            let (mut t_stored, mut t_held) = (Vec::new(), Vec::new());
            let (mut h1, mut hs, mut ts, mut hh, mut th) = (0usize, 0usize, 0usize, 0usize, 0usize);
            for (q, truth) in queries.iter().zip(&truths) {
                let t = Instant::now();
                let r = posedb::query::search(&snap, Some(index.as_ref()), &q.pose, &opts)
                    .expect("search");
                let ms = t.elapsed().as_secs_f64() * 1e3;
                all_ms.push(ms);
                examined.push(r.candidates as f64);
                h1 += usize::from(r.matches.first().map(key) == truth.first().copied());
                let h = r.matches.iter().filter(|m| truth.contains(&key(m))).count();
                if q.held_out {
                    t_held.push(ms);
                    hh += h;
                    th += truth.len();
                } else {
                    t_stored.push(ms);
                    hs += h;
                    ts += truth.len();
                }
            }
            let med = quantile(&mut all_ms, 0.5);
            let opt = |v: &mut Vec<f64>, p: f64| (!v.is_empty()).then(|| quantile(v, p));
            let mut row = Row {
                frames: info.frames,
                clips: info.clips,
                candidates: cands,
                exact_ms_median: exact_med,
                exact_ms_p95: exact_p95,
                indexed_ms_median: med,
                indexed_ms_p95: quantile(&mut all_ms, 0.95),
                indexed_ms_median_stored_rigs: quantile(&mut t_stored, 0.5),
                indexed_ms_p95_stored_rigs: quantile(&mut t_stored, 0.95),
                indexed_ms_median_held_out: opt(&mut t_held, 0.5),
                indexed_ms_p95_held_out: opt(&mut t_held, 0.95),
                speedup: exact_med / med,
                recall_at_1: h1 as f64 / queries.len().max(1) as f64,
                recall_at_10: (hs + hh) as f64 / (ts + th).max(1) as f64,
                recall_at_10_stored_rigs: hs as f64 / ts.max(1) as f64,
                recall_at_10_held_out: (th > 0).then(|| hh as f64 / th as f64),
                candidates_median: quantile(&mut examined, 0.5),
                queries: queries.len(),
                ..Row::default()
            };
            say!(
                "{} frames, {} candidates: exact {:.1} ms, indexed {:.2} ms ({:.0}x), recall@10 {:.3}",
                info.frames,
                cands,
                exact_med,
                med,
                exact_med / med,
                row.recall_at_10
            );
            if target == largest {
                out.sweep.push(row.clone());
            }
            if cands == posedb::query::DEFAULT_CANDIDATES {
                let (mut ms, mut hits, mut total) = (Vec::new(), 0usize, 0usize);
                for (q, truth) in rerigged.iter().zip(&rerig_truths) {
                    let t = Instant::now();
                    let r = posedb::query::search(&snap, Some(index.as_ref()), &q.pose, &opts)
                        .expect("search");
                    ms.push(t.elapsed().as_secs_f64() * 1e3);
                    hits += r.matches.iter().filter(|m| truth.contains(&key(m))).count();
                    total += truth.len();
                }
                row.rerigged_queries = rerigged.len();
                row.indexed_ms_median_rerigged = opt(&mut ms, 0.5);
                row.indexed_ms_p95_rerigged = opt(&mut ms, 0.95);
                row.recall_at_10_rerigged = (total > 0).then(|| hits as f64 / total as f64);
                row.ingest_frames_per_second = Some(rep.frames_added as f64 / rep.seconds);
                row.ingest_mb_per_second = Some(rep.bytes_read as f64 / 1e6 / rep.seconds);
                row.ingest_seconds = Some(rep.seconds);
                row.index_seconds = Some(rep.index_seconds);
                row.ingest_files_cached = files_cached;
                row.bytes_per_frame = Some(info.bytes as f64 / info.frames.max(1) as f64);
                row.store_bytes = Some(info.store_bytes);
                row.index_bytes = Some(info.index_bytes);
                row.query_peak_rss_bytes = cli_peak_rss(&store, &srcs[0]);
                row.exact_scan_seconds = Some(exact_scan_seconds);
                out.sizes.push(row);
            }
        }
        if naive_at == Some(target) {
            out.naive = Some(naive_peer(&snap, &queries, exact_med));
        }
        if target == largest {
            let few = &queries[..queries.len().min(FILTER_QUERIES)];
            out.filters = filter_rows(&snap, index.as_ref(), few);
            out.cli_ms_median = cli_latency(&store, &srcs[0]);
        }
    }
    if !st.small {
        out.dense = DENSE_FIRST_CLIPS
            .iter()
            .map(|&first| dense(st, srcs, first))
            .collect();
    }
    out
}

/// A new store at `path` (any old one and its index removed) of the motion
/// files below `folder`, reopened read-only, and the ingest's report.
fn fresh_store(path: &Path, folder: &Path) -> (PoseDb, posedb::IngestReport) {
    let _ = std::fs::remove_file(path);
    let _ = std::fs::remove_file(posedb::index::index_path(path));
    let mut db = PoseDb::open(path).expect("store");
    let rep = db.ingest(&[folder.to_path_buf()]).expect("ingest");
    drop(db);
    (PoseDb::open_read_only(path).expect("store"), rep)
}

/// Filtered queries beside unfiltered ones on one store: a clip filter
/// keeping one copy of the library (1/21 of the frames at 1M: served by a
/// scan of those clips), one keeping a third of the copies (the index), at
/// most one moment per clip, and a similarity floor.
fn filter_rows(
    snap: &posedb::store::Snapshot,
    index: &dyn posedb::index::KeyIndex,
    queries: &[Query],
) -> Vec<FilterRow> {
    use posedb::query::Filter;
    let copies = snap
        .clips()
        .iter()
        .filter_map(|c| c.record.name.split_once('/').map(|(d, _)| d))
        .collect::<std::collections::HashSet<_>>()
        .len();
    let third: Vec<String> = (0..copies.div_ceil(3))
        .map(|c| format!("copy{c:04}/*"))
        .collect();
    let third_name = format!("--clips for {} of {copies} copies", third.len());
    let filters = [
        (
            "--clips 'copy0000/*' (one copy)",
            Filter {
                clips: vec!["copy0000/*".into()],
                ..Default::default()
            },
        ),
        (
            third_name.as_str(),
            Filter {
                clips: third,
                ..Default::default()
            },
        ),
        (
            "--per-clip 1",
            Filter {
                per_clip: Some(1),
                ..Default::default()
            },
        ),
        (
            "--min-similarity 0.99",
            Filter {
                min_similarity: Some(0.99),
                ..Default::default()
            },
        ),
    ];
    let total = snap.frame_count().max(1) as f64;
    let key = |m: &Match| (m.clip_id, m.frame);
    let mut rows = Vec::new();
    for (name, f) in filters {
        let kept: u64 = snap
            .clips()
            .iter()
            .filter(|c| f.clips.is_empty() || posedb::glob::any(&f.clips, &c.record.name))
            .map(|c| c.record.frame_count as u64)
            .sum();
        let opts = |exact| SearchOptions {
            exact,
            filter: f.clone(),
            ..SearchOptions::default()
        };
        let plain = SearchOptions::default();
        let (mut tf, mut tu, mut te) = (Vec::new(), Vec::new(), Vec::new());
        let (mut hit, mut all) = (0usize, 0usize);
        for q in queries {
            let t = Instant::now();
            let exact = posedb::query::search(snap, None, &q.pose, &opts(true)).expect("scan");
            te.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            let r =
                posedb::query::search(snap, Some(index), &q.pose, &opts(false)).expect("search");
            tf.push(t.elapsed().as_secs_f64() * 1e3);
            let t = Instant::now();
            std::hint::black_box(
                posedb::query::search(snap, Some(index), &q.pose, &plain).expect("search"),
            );
            tu.push(t.elapsed().as_secs_f64() * 1e3);
            let truth: Vec<_> = exact.matches.iter().map(key).collect();
            hit += r.matches.iter().filter(|m| truth.contains(&key(m))).count();
            all += truth.len();
        }
        let row = FilterRow {
            filter: name.to_string(),
            kept_share: kept as f64 / total,
            filtered_ms_median: quantile(&mut tf, 0.5),
            unfiltered_ms_median: quantile(&mut tu, 0.5),
            exact_ms_median: quantile(&mut te, 0.5),
            recall_at_10: if all == 0 {
                1.0
            } else {
                hit as f64 / all as f64
            },
            queries: queries.len(),
        };
        say!(
            "filter {}: {:.2} ms filtered vs {:.2} ms unfiltered (exact {:.1} ms), recall@10 {:.3}",
            row.filter,
            row.filtered_ms_median,
            row.unfiltered_ms_median,
            row.exact_ms_median,
            row.recall_at_10
        );
        rows.push(row);
    }
    rows
}

/// What a user writing a script would do: decode every stored frame once,
/// then loop `compare` over them (one thread) and sort.
fn naive_peer(snap: &posedb::store::Snapshot, queries: &[Query], exact_med: f64) -> Naive {
    let mut clouds: Vec<Cloud> = Vec::with_capacity(snap.frame_count() as usize);
    snap.for_each_chunk(|_, _, frames| {
        clouds.extend(frames.iter().map(|d| Cloud::of_directions(&d)))
    })
    .expect("frames");
    let opts = CompareOptions::default();
    let mut ms = Vec::new();
    for q in queries.iter().take(5) {
        let query = Cloud::of_directions(q.pose.directions());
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
    Naive {
        frames: snap.frame_count(),
        naive_ms_median: med,
        queries: ms.len(),
        exact_ms_median: exact_med,
        naive_over_exact: med / exact_med,
    }
}

fn binary() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("target/release/posedb")
}

/// The share of the bytes of the files in `dirs` (one level) that are in
/// the page cache: each file mapped and asked with `mincore`, which reads
/// nothing. `None` off Linux, or when a file cannot be asked.
fn page_cache_share(dirs: &[std::path::PathBuf]) -> Option<f64> {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: sysconf reads no memory of ours.
        let page = usize::try_from(unsafe { libc::sysconf(libc::_SC_PAGESIZE) }).ok()?;
        let (mut cached, mut total) = (0u64, 0u64);
        let mut pages = Vec::new();
        for d in dirs {
            for e in std::fs::read_dir(d).ok()? {
                let f = std::fs::File::open(e.ok()?.path()).ok()?;
                let len = f.metadata().ok()?.len() as usize;
                if len == 0 {
                    continue;
                }
                // SAFETY: the map is only passed to mincore, never read; a
                // file changed meanwhile cannot fault it.
                let map = unsafe { memmap2::Mmap::map(&f) }.ok()?;
                pages.clear();
                pages.resize(len.div_ceil(page), 0u8);
                // SAFETY: the range is the mapping's; `pages` holds a byte
                // for each of its pages.
                let r = unsafe { libc::mincore(map.as_ptr() as *mut _, len, pages.as_mut_ptr()) };
                if r != 0 {
                    return None;
                }
                let resident = pages.iter().filter(|&&p| p & 1 == 1).count();
                cached += (resident * page).min(len) as u64;
                total += len as u64;
            }
        }
        (total > 0).then(|| cached as f64 / total as f64)
    }
    #[cfg(not(target_os = "linux"))]
    {
        let _ = dirs;
        None
    }
}

/// The peak resident memory of one `posedb query --json` on `store`.
fn cli_peak_rss(store: &Path, src: &Source) -> Option<u64> {
    let out = std::process::Command::new(binary())
        .arg("query")
        .arg(&src.clip.path)
        .args(["--json", "--db"])
        .arg(store)
        .output()
        .ok()?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    v["peak_rss_bytes"].as_u64()
}

/// `posedb query` from start to printed answer (needs the release binary).
fn cli_latency(store: &Path, src: &Source) -> Option<f64> {
    if !binary().exists() {
        say!("(build target/release/posedb to time the command line)");
        return None;
    }
    let mut wall = Vec::new();
    for f in 0..15 {
        let frame = (f * 37) % src.clip.frame_count();
        let t = Instant::now();
        let out = std::process::Command::new(binary())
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

/// A dense store takes every this-many-th stored clip from its first
/// (`000`, `010`, ... from the first stored clip).
pub const DENSE_CLIP_STEP: usize = 10;

/// The first stored clip of each dense store: two stores of other motions.
/// The far search was designed on the first (its far recall@10 0.86-0.90
/// before `ChordQuery::toward_nearest`); the second showed that turn alone
/// losing recall (docs/benchmarks-extra.md).
pub const DENSE_FIRST_CLIPS: [usize; 2] = [0, 5];

/// The dense store holds as many copies of each of its clips as a grown
/// store of this many frames does.
pub const DENSE_AS_IN: u64 = 10_000_000;

/// Queries of each half of the dense store.
pub const DENSE_QUERIES: usize = 200;

/// One half of the dense store's queries.
#[derive(Serialize, Clone, Debug, Default)]
pub struct DenseHalf {
    pub queries: usize,
    pub exact_ms_median: f64,
    pub indexed_ms_median: f64,
    pub indexed_ms_p95: f64,
    pub recall_at_10: f64,
    /// Of the answers returned, the share no farther than the exact scan's
    /// 10th (an answer tied with the 10th counts): what recall@10 misses
    /// only by ties among near-copies.
    pub within_exact_10th: f64,
    /// Over the queries, the worst of the returned 10th answer's distance
    /// over the exact scan's 10th.
    pub worst_10th_ratio: f64,
    pub candidates_median: f64,
}

/// A store dense in near-copies of few motions: every
/// [`DENSE_CLIP_STEP`]-th stored clip from its first in as many replicas
/// as a grown store of [`DENSE_AS_IN`] frames holds of each clip (the
/// grown library's own replicas, `eval::replica`), so each of its poses
/// has as many near-copies as in that store, among far fewer motions. One half of its queries are
/// frames of those clips (their near-copies are in the store), the other
/// the evaluation's queries of skeletons not in the store.
#[derive(Serialize, Clone, Debug, Default)]
pub struct Dense {
    /// The first stored clip it takes ([`DENSE_FIRST_CLIPS`]).
    pub first_clip: usize,
    pub clips: usize,
    pub copies: u64,
    pub frames: u64,
    pub write_seconds: f64,
    pub ingest_seconds: f64,
    pub near_copies: DenseHalf,
    pub held_out: DenseHalf,
}

/// Builds the dense store from stored clip `first` under `st.work` (its
/// replicas written once and reused) and measures both halves at the
/// default budget.
pub fn dense(st: &Settings, srcs: &[Source], first: usize) -> Dense {
    let stored: Vec<&Clip> = srcs
        .iter()
        .filter(|s| !s.held_out)
        .map(|s| &s.clip)
        .collect();
    let base: u64 = stored.iter().map(|c| c.frame_count() as u64).sum();
    let copies = DENSE_AS_IN.div_ceil(base.max(1));
    let picked: Vec<usize> = (first..stored.len()).step_by(DENSE_CLIP_STEP).collect();
    let key = blake3::hash(
        picked
            .iter()
            .map(|&i| format!("{}:{}\n", stored[i].path.display(), stored[i].frame_count()))
            .chain(std::iter::once(format!("copies {copies}")))
            .collect::<String>()
            .as_bytes(),
    );
    let lib = st.work.join(format!("dense-{}", &key.to_hex()[..12]));
    let t = Instant::now();
    posedb::eval::grow_library_of(&stored, &picked, copies, &lib).expect("dense library written");
    let write_seconds = t.elapsed().as_secs_f64();
    let (db, rep) = fresh_store(&st.work.join(format!("store-dense-{first}.redb")), &lib);
    let info = db.info().expect("info");
    let snap = db.snapshot().expect("snapshot");
    let index = db.index_for(&snap).expect("index");
    say!(
        "dense store from clip {first}: {} clips x {} copies, {} frames (replicas {:.0} s, ingest {:.1} s)",
        picked.len(),
        copies,
        info.frames,
        write_seconds,
        rep.seconds
    );
    let seed = st.seed ^ posedb::eval::SPEED_SEED;
    let far: Vec<QueryPose> = posedb::eval::speed_queries(srcs, 2 * DENSE_QUERIES, seed)
        .into_iter()
        .filter(|q| q.held_out)
        .map(|q| QueryPose::of_frame(q.clip, q.frame))
        .collect();
    let mut rng = posedb::variants::Rng::new(seed ^ 0xde75e);
    let near: Vec<QueryPose> = (0..DENSE_QUERIES)
        .map(|_| {
            let clip = stored[picked[(rng.next_u64() % picked.len() as u64) as usize]];
            let frame = (rng.next_u64() % clip.frame_count() as u64) as usize;
            QueryPose::of_frame(clip, frame)
        })
        .collect();
    let half = |qs: &[QueryPose]| dense_half(&snap, index.as_ref(), qs);
    let out = Dense {
        first_clip: first,
        clips: picked.len(),
        copies,
        frames: info.frames,
        write_seconds,
        ingest_seconds: rep.seconds + rep.index_seconds,
        near_copies: half(&near),
        held_out: half(&far),
    };
    for (name, h) in [
        ("near copies", &out.near_copies),
        ("not stored", &out.held_out),
    ] {
        say!(
            "dense store from clip {first}, {name}: indexed {:.2} ms (exact {:.0} ms), recall@10 {:.3}, within the exact 10th {:.3}, worst 10th ratio {:.4}",
            h.indexed_ms_median,
            h.exact_ms_median,
            h.recall_at_10,
            h.within_exact_10th,
            h.worst_10th_ratio
        );
    }
    out
}

/// The exact scan of each query (default options), and each scan's time
/// in ms.
fn exact_scans<'q>(
    snap: &posedb::store::Snapshot,
    queries: impl Iterator<Item = &'q QueryPose>,
) -> (Vec<posedb::query::SearchResult>, Vec<f64>) {
    let exact_opts = SearchOptions {
        exact: true,
        ..SearchOptions::default()
    };
    queries
        .map(|q| {
            let t = Instant::now();
            let r = posedb::query::search(snap, None, q, &exact_opts).expect("scan");
            (r, t.elapsed().as_secs_f64() * 1e3)
        })
        .unzip()
}

/// The exact scan, then the indexed search at the default budget, of each
/// query.
fn dense_half(
    snap: &posedb::store::Snapshot,
    index: &dyn posedb::index::KeyIndex,
    queries: &[QueryPose],
) -> DenseHalf {
    let key = |m: &Match| (m.clip_id, m.frame);
    let (truths, mut t_exact) = exact_scans(snap, queries.iter());
    let opts = SearchOptions::default();
    let (mut ms, mut scored) = (Vec::new(), Vec::new());
    let (mut hits, mut within, mut total, mut worst) = (0usize, 0usize, 0usize, 1f64);
    for (q, truth) in queries.iter().zip(&truths) {
        let t = Instant::now();
        let r = posedb::query::search(snap, Some(index), q, &opts).expect("search");
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        scored.push(r.candidates as f64);
        let truth_keys: Vec<_> = truth.matches.iter().map(key).collect();
        hits += r
            .matches
            .iter()
            .filter(|m| truth_keys.contains(&key(m)))
            .count();
        total += truth_keys.len();
        if let (Some(t10), Some(r10)) = (truth.matches.last(), r.matches.last()) {
            let bar = t10.distance;
            within += r.matches.iter().filter(|m| m.distance <= bar).count();
            worst = worst.max(f64::from(r10.distance) / f64::from(bar.max(f32::MIN_POSITIVE)));
        }
    }
    let share = |n: usize| {
        if total == 0 {
            1.0
        } else {
            n as f64 / total as f64
        }
    };
    DenseHalf {
        queries: queries.len(),
        exact_ms_median: quantile(&mut t_exact, 0.5),
        indexed_ms_median: quantile(&mut ms, 0.5),
        indexed_ms_p95: quantile(&mut ms, 0.95),
        recall_at_10: share(hits),
        within_exact_10th: share(within),
        worst_10th_ratio: worst,
        candidates_median: quantile(&mut scored, 0.5),
    }
}
