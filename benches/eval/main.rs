//! The evaluation: retrieval quality and speed on real files, in one run.
//!
//! ```text
//! cargo bench --bench eval -- [DIR] [--queries N] [--speed-queries Q]
//!     [--sizes 50000,1000000] [--sweep 50,100,200] [--seed S] [--json]
//!     [--out REPORT_DIR] [--markdown FILE] [--small] [--check]
//! ```
//!
//! DIR defaults to `../shared/data/bvh` (else `tests/data`). Sections (one
//! module each): invariance per exact transform and per re-rig transform
//! (`invariance`); the same-capture pairs of INDEX.txt, cross-family
//! retargeted pairs (designed on, and held out), rest T-poses of different
//! families and the descriptor candidates side by side (`pairs`); how often
//! a query's best other-clip match is its own rig's instead of its
//! partner's (`signature`); what similarities mean (`similarity`); motion
//! search (`motion`); index recall and latency at growing store sizes,
//! ingest speed, bytes per frame, two stores dense in near-copies of few
//! motions (not with `--small`) and the peers (`speed`). It writes
//! `report.json` and SVG plots into REPORT_DIR (default
//! `target/posedb-eval`) and, with `--markdown`, BENCHMARKS.md (`report`).
//! `--small` is the CI preset; `--check` exits 1 when a target marked for
//! CI misses.

mod invariance;
mod motion;
mod pairs;
mod plot;
mod report;
mod signature;
mod similarity;
mod speed;

use clap::Parser;
use posedb::eval::{Source, sources};
use serde::Serialize;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Command-line arguments (`cargo bench` adds `--bench`).
#[derive(Parser, Debug)]
#[command(name = "eval", about = "posedb's evaluation on real files")]
pub struct Args {
    /// The data folder (default ../shared/data/bvh, else tests/data).
    pub dir: Option<PathBuf>,
    /// Queries per invariance transform (default 100, --small 30).
    #[arg(long)]
    pub queries: Option<usize>,
    /// Speed and recall queries, alternately of each half (default 100, or
    /// 400 when a size reaches 5,000,000 frames, to pin a recall of 0.99
    /// in each half; --small 60).
    #[arg(long)]
    pub speed_queries: Option<usize>,
    /// Store sizes in frames, comma-separated (default
    /// 50000,100000,300000,1000000; --small 50000,100000).
    #[arg(long, value_delimiter = ',')]
    pub sizes: Option<Vec<u64>>,
    /// Candidate budgets swept at the largest size (default
    /// 50,100,200,400,800; --small 50,100,200).
    #[arg(long, value_delimiter = ',')]
    pub sweep: Option<Vec<usize>>,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print the report as JSON on stdout.
    #[arg(long)]
    pub json: bool,
    /// Where report.json and the plots go (default target/posedb-eval).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Write the tables of BENCHMARKS.md to this file.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// The CI preset (fewer queries, smaller stores).
    #[arg(long)]
    pub small: bool,
    /// Exit 1 when a target marked for CI misses.
    #[arg(long)]
    pub check: bool,
    /// Passed by `cargo bench`; ignored.
    #[arg(long, hide = true)]
    pub bench: bool,
}

/// A store of at least this many frames raises the default speed queries
/// to [`BIG_STORE_QUERIES`].
pub const BIG_STORE_FRAMES: u64 = 5_000_000;

/// Speed queries by default when a size reaches [`BIG_STORE_FRAMES`]: 200
/// of each half, so that a recall of 0.99 is 20 misses of 2,000 answers
/// per half, not 5 of 500.
pub const BIG_STORE_QUERIES: usize = 400;

/// The settings a run uses, presets applied.
pub struct Settings {
    pub dir: PathBuf,
    pub queries: usize,
    pub speed_queries: usize,
    pub sizes: Vec<u64>,
    pub sweep: Vec<usize>,
    pub seed: u64,
    pub small: bool,
    pub work: PathBuf,
}

impl Settings {
    fn of(a: &Args) -> Settings {
        let root = Path::new(env!("CARGO_MANIFEST_DIR"));
        let dir = a.dir.clone().unwrap_or_else(|| {
            let shared = root.join("../shared/data/bvh");
            if shared.is_dir() {
                shared
            } else {
                root.join("tests/data")
            }
        });
        let (q, sq, sizes, sweep): (usize, usize, &[u64], &[usize]) = if a.small {
            (30, 60, &[50_000, 100_000], &[50, 100, 200])
        } else {
            (
                100,
                100,
                &[50_000, 100_000, 300_000, 1_000_000],
                &[50, 100, 200, 400, 800],
            )
        };
        Settings {
            dir,
            queries: a.queries.unwrap_or(q),
            speed_queries: a.speed_queries.unwrap_or_else(|| {
                let big = a
                    .sizes
                    .as_ref()
                    .is_some_and(|v| v.iter().any(|&n| n >= BIG_STORE_FRAMES));
                if big { BIG_STORE_QUERIES } else { sq }
            }),
            sizes: a.sizes.clone().unwrap_or_else(|| sizes.to_vec()),
            sweep: a.sweep.clone().unwrap_or_else(|| sweep.to_vec()),
            seed: a.seed,
            small: a.small,
            work: root.join("target/posedb-eval-work"),
        }
    }
}

/// Progress lines go to stderr so that `--json` keeps stdout clean.
#[macro_export]
macro_rules! say {
    ($($t:tt)*) => { eprintln!($($t)*) };
}

/// The machine a run was measured on.
#[derive(Serialize, Clone, Debug)]
pub struct Machine {
    pub cpu: String,
    pub cores: usize,
    pub memory_gib: f64,
    pub os: String,
    pub arch: String,
}

fn machine() -> Machine {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split_once(':'))
                .map(|(_, v)| v.trim().to_string())
        })
        .unwrap_or_else(|| "unknown".into());
    let memory_gib = std::fs::read_to_string("/proc/meminfo")
        .ok()
        .and_then(|s| {
            s.lines().find(|l| l.starts_with("MemTotal")).and_then(|l| {
                l.split_whitespace()
                    .nth(1)
                    .and_then(|k| k.parse::<f64>().ok())
            })
        })
        .map_or(f64::NAN, |kib| kib / 1024.0 / 1024.0);
    Machine {
        cpu,
        cores: std::thread::available_parallelism().map_or(1, |n| n.get()),
        memory_gib,
        os: std::env::consts::OS.into(),
        arch: std::env::consts::ARCH.into(),
    }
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

/// Seconds each section took.
#[derive(Serialize, Clone, Debug, Default)]
pub struct Phases {
    pub invariance: f64,
    pub pairs: f64,
    pub signature: f64,
    pub similarity: f64,
    pub motion: f64,
    pub speed: f64,
}

/// Everything a run measured.
#[derive(Serialize)]
pub struct Report {
    pub command: String,
    pub date: String,
    pub machine: Machine,
    pub data: String,
    pub source_clips: usize,
    pub source_frames: usize,
    pub refused_files: Vec<String>,
    pub seed: u64,
    pub small: bool,
    pub speed_queries: usize,
    pub invariance: invariance::Invariance,
    pub pairs: pairs::Pairs,
    pub signature: signature::Signature,
    pub similarity: similarity::Similarity,
    pub motion: motion::Motion,
    pub speed: speed::Speed,
    pub phases: Phases,
    pub seconds: f64,
}

fn main() {
    // Queries and scans are started by this thread, as `posedb` starts
    // them: it works on them itself (`posedb::threads`).
    posedb::threads::work_on_calling_thread().expect("the query threads");
    let args = Args::parse();
    let st = Settings::of(&args);
    let t0 = Instant::now();
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("target/posedb-eval"));
    std::fs::create_dir_all(&out).expect("report folder");
    std::fs::create_dir_all(&st.work).expect("work folder");
    let (srcs, refused): (Vec<Source>, Vec<String>) = sources(&st.dir);
    if srcs.is_empty() {
        eprintln!("eval: no humanoid clips in {}", st.dir.display());
        std::process::exit(2);
    }
    let frames: usize = srcs.iter().map(|s| s.clip.frame_count()).sum();
    say!(
        "data {}: {} clips, {} frames ({} files refused)",
        st.dir.display(),
        srcs.len(),
        frames,
        refused.len()
    );
    let mut phases = Phases::default();
    let timed = |slot: &mut f64, t: Instant| *slot = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let inv = invariance::run(&st, &srcs);
    timed(&mut phases.invariance, t);
    let t = Instant::now();
    let pairs = pairs::run(&st, &srcs);
    timed(&mut phases.pairs, t);
    let t = Instant::now();
    let sig = signature::run(&st, &pairs.retargeted);
    timed(&mut phases.signature, t);
    let t = Instant::now();
    let sim = similarity::run(&st, &srcs, &pairs.retargeted);
    timed(&mut phases.similarity, t);
    let t = Instant::now();
    let mot = motion::run(&st, &srcs);
    timed(&mut phases.motion, t);
    let t = Instant::now();
    let spd = speed::run(&st, &srcs);
    timed(&mut phases.speed, t);
    let mut command = "cargo bench --bench eval --".to_string();
    for a in std::env::args().skip(1).filter(|a| a != "--bench") {
        command.push(' ');
        command.push_str(&a);
    }
    let report = Report {
        command,
        date: today(),
        machine: machine(),
        data: st.dir.display().to_string(),
        source_clips: srcs.len(),
        source_frames: frames,
        refused_files: refused,
        seed: st.seed,
        small: st.small,
        speed_queries: st.speed_queries,
        invariance: inv,
        pairs,
        signature: sig,
        similarity: sim,
        motion: mot,
        speed: spd,
        phases,
        seconds: t0.elapsed().as_secs_f64(),
    };
    std::fs::write(
        out.join("report.json"),
        serde_json::to_string_pretty(&report).expect("json"),
    )
    .expect("report written");
    let plots = report::write_plots(&out, &report);
    if let Some(md) = &args.markdown {
        let link = match md.parent() {
            Some(p) if !p.as_os_str().is_empty() => {
                out.strip_prefix(p).unwrap_or(&out).display().to_string()
            }
            _ => out.display().to_string(),
        };
        // The plots beside the markdown file: linked by their names alone.
        let link = if link.is_empty() {
            ".".to_string()
        } else {
            link
        };
        let mut text = report::markdown(&report, &plots, &link);
        // Figures measured outside this evaluation (the Python package's
        // query cost, read speeds of other formats), each with the command
        // that measured it: kept in their own file, appended here.
        let extra = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/benchmarks-extra.md");
        if let Ok(more) = std::fs::read_to_string(&extra) {
            text.push('\n');
            text.push_str(&more);
        }
        std::fs::write(md, text).expect("markdown written");
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report).expect("json"));
    }
    let results = report::check(&report);
    for r in results.iter().filter(|r| !r.met) {
        say!(
            "target missed: {}: {:.3} (target {})",
            r.name,
            r.value,
            r.goal
        );
    }
    say!(
        "eval done in {:.0} s; report in {}",
        t0.elapsed().as_secs_f64(),
        out.display()
    );
    if args.check {
        let failed: Vec<_> = results.iter().filter(|r| !r.met && r.ci).collect();
        if !failed.is_empty() {
            for r in failed {
                eprintln!(
                    "eval --check: {}: {:.3} (target {})",
                    r.name, r.value, r.goal
                );
            }
            std::process::exit(1);
        }
    }
}
