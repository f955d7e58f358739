//! The database at scale: a store grown to >= 1,000,000 frames from the real
//! clips (random heading, floor position, size and 1 degree rotation noise),
//! then, in one run: ingest throughput, store bytes per frame, indexed vs
//! exhaustive query latency (median, p95, ratio), recall@1 and recall@10 of
//! the index against the exhaustive exact scan, candidates per query, and
//! the wall time of `posedb query` from start to printed answer.
//!
//! cargo bench --bench store -- [--frames N] [--queries Q] [--data DIR]
//!
//! DIR defaults to ../shared/data/bvh (else tests/data). Clips of the
//! folders `cmu_daz_makehuman_rgbdacq` and `perception_neuron_meifeng3` are
//! kept out of the store, so half the queries have a skeleton the store has
//! never seen. The grown library is written once under
//! target/posedb-bench/ and reused; the report goes to
//! target/posedb-bench/report.json.

use posedb::bvh;
use posedb::clip::Clip;
use posedb::db::PoseDb;
use posedb::query::{QueryPose, SearchOptions};
use posedb::variants::{Rng, Transform, apply};
use std::path::{Path, PathBuf};
use std::time::Instant;

const HELD_OUT: [&str; 2] = ["cmu_daz_makehuman_rgbdacq", "perception_neuron_meifeng3"];

fn arg(name: &str) -> Option<String> {
    let a: Vec<String> = std::env::args().collect();
    a.iter()
        .position(|x| x == name)
        .and_then(|i| a.get(i + 1).cloned())
}

/// Every `.bvh` file below `dir`, sorted: the walk `ingest` uses.
fn bvh_files(dir: &Path) -> Vec<PathBuf> {
    let (found, _) = posedb::ingest::walk(&[dir.to_path_buf()]);
    let mut out: Vec<PathBuf> = found.into_iter().map(|f| f.path).collect();
    out.sort();
    out
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let data = arg("--data").map(PathBuf::from).unwrap_or_else(|| {
        let shared = root.join("../shared/data/bvh");
        if shared.is_dir() {
            shared
        } else {
            root.join("tests/data")
        }
    });
    let target: u64 = arg("--frames")
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let queries: usize = arg("--queries").and_then(|s| s.parse().ok()).unwrap_or(100);
    let work = root.join("target/posedb-bench");
    std::fs::create_dir_all(&work).unwrap();

    // Source clips: every humanoid file that analyses.
    let mut stored_src = Vec::new();
    let mut held_src = Vec::new();
    for f in bvh_files(&data) {
        let Ok(c) = Clip::open(&f) else { continue };
        if c.frame_count() < 2 {
            continue;
        }
        if HELD_OUT.iter().any(|h| f.to_string_lossy().contains(h)) {
            held_src.push(c);
        } else {
            stored_src.push(c);
        }
    }
    let base_frames: u64 = stored_src.iter().map(|c| c.frame_count() as u64).sum();
    let copies = target.div_ceil(base_frames.max(1));
    println!(
        "data {}: {} stored clips ({} frames), {} held-out clips; {} copies for >= {} frames",
        data.display(),
        stored_src.len(),
        base_frames,
        held_src.len(),
        copies,
        target
    );

    // The grown library on disk (reused when complete).
    let lib = work.join(format!("lib-{target}"));
    let done = lib.join(".complete");
    if !done.exists() {
        let t = Instant::now();
        let _ = std::fs::remove_dir_all(&lib);
        for c in 0..copies {
            let dir = lib.join(format!("copy{c:04}"));
            std::fs::create_dir_all(&dir).unwrap();
            let mut rng = Rng::new(c);
            for (i, clip) in stored_src.iter().enumerate() {
                let up = clip.analysis.up.vec().as_dvec3();
                let mut b = apply(
                    &clip.bvh,
                    up,
                    &Transform::Heading {
                        degrees: rng.range(-180.0, 180.0),
                        shift: [rng.range(-500.0, 500.0), rng.range(-500.0, 500.0)],
                    },
                )
                .bvh;
                b = apply(&b, up, &Transform::Scale(rng.range(0.5, 2.0))).bvh;
                b = apply(
                    &b,
                    up,
                    &Transform::Noise {
                        degrees: 1.0,
                        seed: c * 10_000 + i as u64,
                    },
                )
                .bvh;
                std::fs::write(dir.join(format!("{i:03}.bvh")), bvh::write::to_string(&b)).unwrap();
            }
        }
        std::fs::write(&done, b"").unwrap();
        println!("wrote the library in {:.1} s", t.elapsed().as_secs_f64());
    }

    // Ingest (timed), into a fresh store.
    let db_path = work.join(format!("store-{target}.redb"));
    let _ = std::fs::remove_file(&db_path);
    let _ = std::fs::remove_file(posedb::index::index_path(&db_path));
    let mut db = PoseDb::open(&db_path).unwrap();
    let report = db.ingest(std::slice::from_ref(&lib), &mut |_| {}).unwrap();
    drop(db);
    // Sizes once the writer has closed (redb trims its file on close).
    let info = PoseDb::open_read_only(&db_path).unwrap().info().unwrap();
    let db = PoseDb::open(&db_path).unwrap();
    let ingest_fps = report.frames_added as f64 / report.seconds;
    let ingest_mbps = report.bytes_read as f64 / 1e6 / report.seconds;
    println!(
        "ingest: {} files, {} frames in {:.1} s: {:.0} frames/s, {:.1} MB/s (index build {:.1} s)",
        report.files,
        report.frames_added,
        report.seconds,
        ingest_fps,
        ingest_mbps,
        report.index_seconds
    );
    println!(
        "store: {} frames, {} bytes = {:.1} bytes/frame ({} store + {} index)",
        info.frames,
        info.bytes,
        info.bytes as f64 / info.frames as f64,
        info.store_bytes,
        info.index_bytes
    );
    drop(db);

    // Queries: frames of stored-rig originals and of held-out rigs.
    let mut rng = Rng::new(12345);
    let mut qs: Vec<(PathBuf, usize, bool)> = Vec::new();
    for q in 0..queries {
        let held = q % 2 == 1 && !held_src.is_empty();
        let pool = if held { &held_src } else { &stored_src };
        let c = &pool[(rng.next_u64() % pool.len() as u64) as usize];
        let f = (rng.next_u64() % c.frame_count() as u64) as usize;
        qs.push((c.path.clone(), f, held));
    }
    let db = PoseDb::open_read_only(&db_path).unwrap();
    let snap = db.snapshot().unwrap();
    let index = db.index_for(&snap).unwrap();
    let exact_opts = SearchOptions {
        exact: true,
        ..SearchOptions::default()
    };
    // The exact answers once; then the indexed search at several candidate
    // counts (the sweep that chose the default).
    let key = |m: &posedb::query::Match| (m.clip_id, m.frame);
    let mut poses = Vec::new();
    let mut truths = Vec::new();
    let mut t_exact = Vec::new();
    for (path, f, _) in &qs {
        let clip = Clip::open(path).unwrap();
        let pose = QueryPose::new(&clip.describer.directions(&clip.positions(*f)));
        let t = Instant::now();
        let slow = posedb::query::search(&snap, None, &pose, &exact_opts).unwrap();
        t_exact.push(t.elapsed().as_secs_f64() * 1e3);
        truths.push(slow.matches.iter().map(key).collect::<Vec<_>>());
        poses.push(pose);
    }
    let med_exact = pct(&mut t_exact.clone(), 0.5);
    println!(
        "exhaustive scan ({} queries, {} frames): median {:.1} ms, p95 {:.1} ms",
        qs.len(),
        info.frames,
        med_exact,
        pct(&mut t_exact.clone(), 0.95)
    );
    let mut sweep = Vec::new();
    let sweep_counts: Vec<usize> = arg("--sweep")
        .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect())
        .unwrap_or_else(|| vec![250, 500, 1000, 2000, 4000, 8000]);
    let mut chosen = None;
    for &c in &sweep_counts {
        let opts = SearchOptions {
            candidates: c,
            ..SearchOptions::default()
        };
        let (mut t_idx, mut cands) = (Vec::new(), Vec::new());
        let (mut hit1, mut hit10, mut total10, mut held_hit10, mut held_total10) = (0, 0, 0, 0, 0);
        for (q, pose) in poses.iter().enumerate() {
            let t = Instant::now();
            let fast = posedb::query::search(&snap, Some(index.as_ref()), pose, &opts).unwrap();
            t_idx.push(t.elapsed().as_secs_f64() * 1e3);
            cands.push(fast.candidates as f64);
            let truth = &truths[q];
            if fast.matches.first().map(key) == truth.first().copied() {
                hit1 += 1;
            } else if std::env::var_os("POSEDB_BENCH_VERBOSE").is_some() {
                eprintln!(
                    "top-1 miss at {c} candidates: {}:{}",
                    qs[q].0.display(),
                    qs[q].1
                );
            }
            let h = fast
                .matches
                .iter()
                .filter(|m| truth.contains(&key(m)))
                .count();
            hit10 += h;
            total10 += truth.len();
            if qs[q].2 {
                held_hit10 += h;
                held_total10 += truth.len();
            }
        }
        let med = pct(&mut t_idx.clone(), 0.5);
        let row = serde_json::json!({
            "candidates": c,
            "indexed_ms_median": med,
            "indexed_ms_p95": pct(&mut t_idx.clone(), 0.95),
            "speedup": med_exact / med,
            "recall_at_1": hit1 as f64 / qs.len() as f64,
            "recall_at_10": hit10 as f64 / total10.max(1) as f64,
            "recall_at_10_held_out": held_hit10 as f64 / held_total10.max(1) as f64,
            "reranked_median": pct(&mut cands.clone(), 0.5),
        });
        println!(
            "candidates {c:>6}: indexed median {:.3} ms p95 {:.3} ms, {:.0}x faster; recall@1 {:.3} recall@10 {:.3} (held-out skeletons {:.3})",
            med,
            pct(&mut t_idx.clone(), 0.95),
            med_exact / med,
            row["recall_at_1"].as_f64().unwrap(),
            row["recall_at_10"].as_f64().unwrap(),
            row["recall_at_10_held_out"].as_f64().unwrap()
        );
        if c == posedb::query::DEFAULT_CANDIDATES {
            chosen = Some(row.clone());
        }
        sweep.push(row);
    }

    // The command line, from start to printed answer.
    let bin = root.join("target/release/posedb");
    let mut wall = Vec::new();
    if bin.exists() {
        for (path, f, _) in qs.iter().take(20) {
            let t = Instant::now();
            let out = std::process::Command::new(&bin)
                .args([
                    "query",
                    path.to_str().unwrap(),
                    "--frame",
                    &f.to_string(),
                    "--db",
                ])
                .arg(&db_path)
                .output()
                .unwrap();
            wall.push(t.elapsed().as_secs_f64() * 1e3);
            assert!(
                out.status.success(),
                "{}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        println!(
            "posedb query, start to printed answer: median {:.0} ms, max {:.0} ms ({} runs)",
            pct(&mut wall.clone(), 0.5),
            pct(&mut wall.clone(), 1.0),
            wall.len()
        );
    } else {
        println!("(build target/release/posedb to time the command line)");
    }
    let v = serde_json::json!({
        "frames": info.frames,
        "clips": info.clips,
        "bytes_per_frame": info.bytes as f64 / info.frames as f64,
        "store_bytes": info.store_bytes,
        "index_bytes": info.index_bytes,
        "ingest_frames_per_second": ingest_fps,
        "ingest_mb_per_second": ingest_mbps,
        "ingest_seconds": report.seconds,
        "index_seconds": report.index_seconds,
        "queries": qs.len(),
        "exact_ms_median": med_exact,
        "exact_ms_p95": pct(&mut t_exact.clone(), 0.95),
        "default_candidates": posedb::query::DEFAULT_CANDIDATES,
        "at_default": chosen,
        "sweep": sweep,
        "cli_ms_median": if wall.is_empty() { None } else { Some(pct(&mut wall.clone(), 0.5)) },
        "threads": rayon::current_num_threads(),
    });
    std::fs::write(
        work.join("report.json"),
        serde_json::to_string_pretty(&v).unwrap(),
    )
    .unwrap();
}
