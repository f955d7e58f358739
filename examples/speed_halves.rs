//! The evaluation's speed measurement on one existing store, by half:
//! queries of skeletons in the store and of skeletons not in it (the
//! evaluation's speed queries, its seed unless SEED is given), each
//! searched by the exact scan and through the index. Prints, per half, the
//! median and 95th percentile of both, recall@10 and frames scored, then
//! the indexed median of the same queries asked again in a row, the
//! order in which the evaluation asks them (after all its exact scans).
//! For stores the evaluation grew (`target/posedb-eval-work/store-N.redb`)
//! without its other phases:
//!
//! cargo run --release --example speed_halves -- STORE.redb [QUERIES [BUDGET [RERIGGED [SEED]]]]
//!
//! The queries run with this thread as a worker of its own pool, as in the
//! evaluation and `posedb` (`posedb::threads`); with
//! `SPEED_HALVES_GLOBAL_POOL` set, on rayon's global pool instead (this
//! thread waiting on each parallel part).
//!
//! With RERIGGED > 0, a third group: that many of the stored half's query
//! frames on their clip re-rigged, each by the next transform of the
//! evaluation's re-rig rows (`eval::crossrig::rerig_transforms`, all at
//! once among them): stored motion on skeletons not in the store.
//!
//! With `SPEED_HALVES_TRUTH=FILE`, the exact scans' answers and times are
//! read from FILE when it exists (written by an earlier run on the same
//! store, or a copy of it, with the same arguments: its first line holds
//! them and the store's frame count, and a file of others is refused),
//! else computed and written there: a 10M-frame store's 200 exact scans
//! take about 8 minutes, so indexes built another way on the same store
//! (a copy with its index rebuilt) can be compared on them.
use posedb::advanced::Internals;
use posedb::db::PoseDb;
use posedb::eval::quantile;
use posedb::query::{QueryPose, SearchOptions};
use std::path::Path;
use std::time::Instant;

/// A query frame: its clip, the frame, and the re-rig row it was made by
/// (empty for the evaluation's own speed queries).
type Asked<'a> = (&'a posedb::clip::Clip, usize, &'a str);

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if std::env::var_os("SPEED_HALVES_GLOBAL_POOL").is_none() {
        posedb::threads::work_on_calling_thread().expect("the query threads");
    }
    let store = args.get(1).expect("STORE.redb");
    let n: usize = args.get(2).map_or(200, |s| s.parse().expect("QUERIES"));
    let budget: usize = args.get(3).map_or(posedb::query::DEFAULT_CANDIDATES, |s| {
        s.parse().expect("BUDGET")
    });
    let db = PoseDb::open_read_only(Path::new(store)).expect("store");
    let snap = db.snapshot().expect("snapshot");
    let index = db.index_for(&snap).expect("index");
    let (srcs, _) = posedb::eval::sources(Path::new("../shared/data/bvh"));
    // Seed 1 gives the evaluation's own speed queries.
    let seed: u64 = args.get(5).map_or(1, |s| s.parse().expect("SEED"));
    let queries = posedb::eval::speed_queries(&srcs, n, seed ^ posedb::eval::SPEED_SEED);
    let rerigged_n: usize = args.get(4).map_or(0, |s| s.parse().expect("RERIGGED"));
    let rerigged = posedb::eval::crossrig::rerigged_queries(&queries, rerigged_n, seed);
    let mut groups: Vec<(&str, Vec<Asked>)> = [false, true]
        .into_iter()
        .map(|held| {
            let name = if held {
                "skeletons not in the store"
            } else {
                "stored skeletons"
            };
            let g = queries
                .iter()
                .filter(|q| q.held_out == held)
                .map(|q| (q.clip, q.frame, ""))
                .collect();
            (name, g)
        })
        .collect();
    if !rerigged.is_empty() {
        let g = rerigged.iter().map(|(c, f, r)| (c, *f, *r)).collect();
        groups.push(("stored clips re-rigged", g));
    }
    let exact = SearchOptions {
        exact: true,
        ..SearchOptions::default()
    };
    let opts = SearchOptions {
        candidates: budget,
        ..SearchOptions::default()
    };
    println!(
        "{store}: {} frames, {} queries, budget {budget}",
        snap.frame_count(),
        queries.len()
    );
    let mut truths = Truths::open(&format!(
        "{} {n} {budget} {rerigged_n} {seed}",
        snap.frame_count()
    ));
    for (name, half) in &groups {
        let (mut te, mut ti, mut scored) = (Vec::new(), Vec::new(), Vec::new());
        let (mut hits, mut total, mut first) = (0usize, 0usize, 0usize);
        for &(clip, frame, row) in half {
            let pose = QueryPose::of_frame(clip, frame);
            let (ms, truth) = truths.next(|| {
                let t = Instant::now();
                let r = posedb::query::search(&snap, None, &pose, &exact).expect("scan");
                let ms = t.elapsed().as_secs_f64() * 1e3;
                (ms, r.matches.iter().map(|m| (m.clip_id, m.frame)).collect())
            });
            te.push(ms);
            let t = Instant::now();
            let got =
                posedb::query::search(&snap, Some(index.as_ref()), &pose, &opts).expect("search");
            ti.push(t.elapsed().as_secs_f64() * 1e3);
            scored.push(got.candidates as f64);
            let key = |m: &posedb::query::Match| (m.clip_id, m.frame);
            let found = truth
                .iter()
                .filter(|&&t| got.matches.iter().any(|g| key(g) == t))
                .count();
            if found < truth.len() && !row.is_empty() {
                println!("  {row}: {found} of {}", truth.len());
            }
            hits += found;
            total += truth.len();
            first += usize::from(got.matches.first().map(key) == truth.first().copied());
        }
        println!(
            "{name}: {} queries; exact median {:.1} ms p95 {:.1}; indexed median {:.2} ms p95 {:.2} ({:.0}x); recall@10 {:.3}, recall@1 {:.3}; frames scored median {:.0}",
            half.len(),
            quantile(&mut te.clone(), 0.5),
            quantile(&mut te.clone(), 0.95),
            quantile(&mut ti.clone(), 0.5),
            quantile(&mut ti.clone(), 0.95),
            quantile(&mut te, 0.5) / quantile(&mut ti, 0.5),
            hits as f64 / total.max(1) as f64,
            first as f64 / half.len().max(1) as f64,
            quantile(&mut scored, 0.5),
        );
        // The evaluation asks its indexed queries one after another, after
        // all its exact scans: the same queries again in that order.
        let mut row_ms: Vec<f64> = half
            .iter()
            .map(|&(clip, frame, _)| {
                let pose = QueryPose::of_frame(clip, frame);
                let t = Instant::now();
                posedb::query::search(&snap, Some(index.as_ref()), &pose, &opts).expect("search");
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        println!(
            "{name}, indexed queries in a row (the evaluation's order): median {:.2} ms p95 {:.2}",
            quantile(&mut row_ms.clone(), 0.5),
            quantile(&mut row_ms, 0.95),
        );
    }
}

/// One exact scan's milliseconds and matches (clip id, frame).
type Truth = (f64, Vec<(u64, u32)>);

/// The exact scans' answers, from `SPEED_HALVES_TRUTH`'s file or computed
/// (and then written there): one line a query, its scan's milliseconds
/// then its matches as `clip:frame`.
struct Truths {
    read: Option<std::vec::IntoIter<Truth>>,
    write: Option<(std::path::PathBuf, String)>,
}

impl Truths {
    fn open(args: &str) -> Truths {
        let Some(path) = std::env::var_os("SPEED_HALVES_TRUTH").map(std::path::PathBuf::from)
        else {
            return Truths {
                read: None,
                write: None,
            };
        };
        let Ok(text) = std::fs::read_to_string(&path) else {
            return Truths {
                read: None,
                write: Some((path, format!("{args}\n"))),
            };
        };
        let mut lines = text.lines();
        let head = lines.next().unwrap_or_default();
        assert_eq!(
            head,
            args,
            "{} was written for other arguments",
            path.display()
        );
        let parsed: Vec<Truth> = lines
            .map(|l| {
                let mut w = l.split(' ');
                let ms = w.next().and_then(|t| t.parse().ok()).expect("milliseconds");
                let matches = w
                    .map(|m| {
                        let (c, f) = m.split_once(':').expect("clip:frame");
                        (c.parse().expect("clip"), f.parse().expect("frame"))
                    })
                    .collect();
                (ms, matches)
            })
            .collect();
        Truths {
            read: Some(parsed.into_iter()),
            write: None,
        }
    }

    fn next(&mut self, scan: impl FnOnce() -> Truth) -> Truth {
        if let Some(r) = &mut self.read {
            return r.next().expect("as many answers as queries");
        }
        let (ms, matches) = scan();
        if let Some((path, text)) = &mut self.write {
            text.push_str(&format!("{ms}"));
            for (c, f) in &matches {
                text.push_str(&format!(" {c}:{f}"));
            }
            text.push('\n');
            std::fs::write(path, text.as_bytes()).expect("the answers' file");
        }
        (ms, matches)
    }
}
