//! The command line: arguments in, text or JSON out. Glue only: every
//! decision lives in the library; clap types never leave this module.

use crate::align::{Align, CompareOptions, Weights, compare};
use crate::clip::Clip;
use crate::db::{PoseDb, pose_of_file};
use crate::descriptor::Form;
use crate::ingest::{FileOutcome, Progress};
use crate::query::SearchOptions;
use crate::skeleton::{AnalysisOptions, Group};
use anyhow::{Context, Result, anyhow, bail};
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Exit codes (documented in README.md).
pub mod exit {
    /// Success.
    pub const OK: i32 = 0;
    /// An error: bad input, unreadable file, a store that cannot be opened.
    pub const ERROR: i32 = 1;
    /// Bad command-line usage.
    pub const USAGE: i32 = 2;
    /// `ingest` stored what it could but skipped some files.
    pub const SKIPPED: i32 = 3;
}

/// The store path, `--db`, shared by the commands that open a store.
#[derive(clap::Args, Debug, Clone)]
struct StoreFlag {
    /// The store (default: $POSEDB_DB, else ./posedb.redb).
    #[arg(long)]
    db: Option<PathBuf>,
}

impl StoreFlag {
    /// `--db`, else $POSEDB_DB, else ./posedb.redb.
    fn path(&self) -> PathBuf {
        self.db
            .clone()
            .or_else(|| std::env::var_os("POSEDB_DB").map(PathBuf::from))
            .unwrap_or_else(|| PathBuf::from("posedb.redb"))
    }
}

/// `--json`, shared by the commands that print a result.
#[derive(clap::Args, Debug, Clone, Copy)]
struct JsonFlag {
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// `--ignore-joints`, shared by the commands that analyse a file.
#[derive(clap::Args, Debug, Clone)]
struct IgnoreFlag {
    /// Leave these joints (and everything below them) out of the
    /// analysis: name patterns with `*` and `?`, comma-separated
    /// (e.g. `Prop*,*_ik`), for a rig whose extra branches the
    /// analysis cannot tell from limbs.
    #[arg(long, value_name = "GLOB[,GLOB]", value_delimiter = ',')]
    ignore_joints: Vec<String>,
}

impl IgnoreFlag {
    /// The analysis options it asks for (blank patterns dropped).
    fn options(self) -> AnalysisOptions {
        let ignore_joints: Vec<String> = self
            .ignore_joints
            .into_iter()
            .map(|g| g.trim().to_string())
            .filter(|g| !g.is_empty())
            .collect();
        AnalysisOptions { ignore_joints }
    }
}

#[derive(Parser, Debug)]
#[command(
    name = "posedb",
    version,
    about = "Find the same pose across motion-capture files with different skeletons",
    after_help = "Examples:\n  posedb ingest tests/data/*.bvh tests/data/asfamc --db poses.redb\n  posedb query tests/data/fair_dab_zup.bvh --frame 40 --k 10 --db poses.redb\n  posedb compare tests/data/cmu_01_01_cgspeed.bvh tests/data/cmu_01_01_3dsmax.bvh --frame-a 200"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
    /// Print only the answer: no progress bar, no per-file lines, no
    /// timing line.
    #[arg(long, short, global = true, conflicts_with = "verbose")]
    quiet: bool,
    /// Also print what happened to each file (ingest) and how the search
    /// went (query).
    #[arg(long, short, global = true)]
    verbose: bool,
}

/// How much the commands say besides their answer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Talk {
    Quiet,
    Normal,
    Verbose,
}

/// The arguments of `posedb query`.
#[derive(clap::Args, Debug)]
struct QueryCmd {
    /// The file holding the query pose (`FILE#ANIMATION` for one
    /// animation of a glTF or FBX file); or use --clip.
    #[arg(required_unless_present_any = ["clip", "positions"], conflicts_with_all = ["clip", "positions"])]
    file: Option<PathBuf>,
    /// Query with a pose given as joint positions: a JSON file
    /// `{"joints": [names], "parents": [index or null], "positions":
    /// [[x, y, z]...], "rest": [[x, y, z]...] (optional)}`, e.g. 3D
    /// keypoints of a pose estimator.
    #[arg(long, value_name = "FILE.json", conflicts_with_all = ["clip", "frames", "motion"])]
    positions: Option<PathBuf>,
    /// Query with a stored clip's frame (its stored descriptor; no
    /// source file needed) instead of FILE.
    #[arg(long, value_name = "NAME", conflicts_with_all = ["frames", "motion"])]
    clip: Option<String>,
    /// Frame of FILE (0-based data line of its MOTION section).
    #[arg(long, default_value_t = 0, conflicts_with = "frames")]
    frame: usize,
    /// Several frames of FILE, searched one by one against one open
    /// store: `A..B` (B excluded), `A..B:STEP`, or a list `3,17,40`.
    #[arg(long, value_name = "A..B[:STEP]")]
    frames: Option<String>,
    /// How many matches.
    #[arg(long, default_value_t = 10)]
    k: usize,
    #[command(flatten)]
    store: StoreFlag,
    /// Group weights, e.g. left_leg=2,right_leg=2 (others stay 1).
    #[arg(long)]
    weights: Option<String>,
    /// Scan every stored frame with the exact distance (the oracle).
    #[arg(long)]
    exact: bool,
    /// Candidates the indexed search reranks by the exact distance.
    #[arg(long, default_value_t = crate::query::DEFAULT_CANDIDATES)]
    candidates: usize,
    /// Keep neighbouring frames of one clip (by default matches closer
    /// than 0.25 s in one clip count as one moment).
    #[arg(long)]
    all_frames: bool,
    /// Search stretches of motion like frames A..B of FILE (pose and
    /// velocity; needs --frames A..B).
    #[arg(long, requires = "frames")]
    motion: bool,
    /// No match from a stored clip whose content is FILE's (or from the
    /// clip --clip names).
    #[arg(long)]
    exclude_self: bool,
    /// At most N moments per clip.
    #[arg(long, value_name = "N")]
    per_clip: Option<usize>,
    /// Only clips whose stored name matches (`*`, `?`; repeatable,
    /// e.g. --clips 'bandai/*').
    #[arg(long, value_name = "GLOB")]
    clips: Vec<String>,
    /// Only clips of this skeleton (the id `list` shows).
    #[arg(long, value_name = "ID")]
    skeleton: Option<u64>,
    /// No match below this similarity (0..1; fewer than k answers then).
    #[arg(long, value_name = "S")]
    min_similarity: Option<f32>,
    /// Also draw the query beside its matches (SVG stick figures, a
    /// grid of at most 5 a row, the query first).
    #[arg(long, value_name = "OUT.svg")]
    render: Option<PathBuf>,
    /// With --render: draw each match over the query in grey.
    #[arg(long, requires = "render")]
    overlay: bool,
    #[command(flatten)]
    ignore: IgnoreFlag,
    #[command(flatten)]
    output: JsonFlag,
}

/// The arguments of `posedb export`.
#[derive(clap::Args, Debug)]
struct ExportCmd {
    /// The clip's name, as `list` and `query` show it.
    clip: String,
    /// The frame to cut around (0-based).
    #[arg(long, default_value_t = 0)]
    frame: u32,
    /// Seconds of motion before the frame.
    #[arg(long, default_value_t = 0.0)]
    before: f64,
    /// Seconds of motion after the frame.
    #[arg(long, default_value_t = 0.0)]
    after: f64,
    /// The BVH file to write.
    #[arg(long, short)]
    out: PathBuf,
    #[command(flatten)]
    store: StoreFlag,
    #[command(flatten)]
    output: JsonFlag,
}

/// The arguments of `posedb ingest`.
#[derive(clap::Args, Debug)]
struct IngestCmd {
    /// Files and folders (walked recursively): .bvh, .amc (with its
    /// .asf), .glb, .gltf, .fbx.
    #[arg(required = true)]
    paths: Vec<PathBuf>,
    #[command(flatten)]
    store: StoreFlag,
    #[command(flatten)]
    ignore: IgnoreFlag,
    #[command(flatten)]
    output: JsonFlag,
}

/// The arguments of `posedb render`.
#[derive(clap::Args, Debug)]
struct RenderCmd {
    /// The motion file (`FILE#ANIMATION` for one animation).
    file: PathBuf,
    /// The frame to draw (0-based).
    #[arg(long, default_value_t = 0)]
    frame: usize,
    /// The SVG file to write.
    #[arg(long, short)]
    out: PathBuf,
}

/// The arguments of `posedb compare`.
#[derive(clap::Args, Debug)]
struct CompareCmd {
    /// The file of the query pose.
    a: PathBuf,
    /// The file compared with it (every frame, without --frame-b).
    b: PathBuf,
    #[command(flatten)]
    ignore: IgnoreFlag,
    /// Frame of A (0-based data line of its MOTION section).
    #[arg(long, default_value_t = 0)]
    frame_a: usize,
    /// Frame of B; without it every frame of B is scanned.
    #[arg(long)]
    frame_b: Option<usize>,
    /// How many of B's frames to list in a scan.
    #[arg(long, default_value_t = 10)]
    k: usize,
    /// Group weights, e.g. left_leg=2,right_leg=2 (others stay 1).
    #[arg(long)]
    weights: Option<String>,
    /// One alignment for the whole pose, or one per group (the paper).
    #[arg(long, value_enum, default_value_t = Align::Global)]
    align: Align,
    /// Cloud form: directions (proportion-blind, default), positions
    /// (size-normalised, resampled) or joints (the paper: truncation).
    #[arg(long, value_enum, default_value_t = Form::Directions)]
    form: Form,
    #[command(flatten)]
    output: JsonFlag,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Store every motion file (.bvh, .amc with its .asf, .glb, .gltf,
    /// .fbx) of the given folders (recursively) and files. Unchanged files
    /// and copies of stored content are skipped; changed files replace
    /// their clip; bad files are reported and skipped (exit code 3).
    #[command(after_help = "Example:\n  posedb ingest ../shared/data/bvh --db poses.redb")]
    Ingest(IngestCmd),
    /// Find the stored frames most like frame N of FILE (any skeleton).
    #[command(
        after_help = "Examples:\n  posedb query tests/data/fair_dab_zup.bvh --frame 40 --k 10 --db poses.redb\n  posedb query tests/data/fair_dab_zup.bvh --frames 0..200:20 --db poses.redb\n  posedb query tests/data/cmu_12_01_walk.bvh --frames 60..180 --motion --db poses.redb\n  posedb query tests/data/fair_dab_zup.bvh --frame 40 --render matches.svg --db poses.redb"
    )]
    Query(QueryCmd),
    /// Draw frame N of FILE as the stick figure the score compares (SVG).
    #[command(
        after_help = "Example:\n  posedb render tests/data/fair_dab_zup.bvh --frame 40 -o dab.svg"
    )]
    Render(RenderCmd),
    /// Counts and sizes of a store.
    #[command(after_help = "Example:\n  posedb info --db poses.redb --json")]
    Info {
        #[command(flatten)]
        store: StoreFlag,
        #[command(flatten)]
        output: JsonFlag,
    },
    /// The stored clips.
    #[command(after_help = "Example:\n  posedb list --db poses.redb")]
    List {
        #[command(flatten)]
        store: StoreFlag,
        #[command(flatten)]
        output: JsonFlag,
    },
    /// Remove a clip (by the name `list` shows, or its source file), from
    /// the store and the index; the store file is compacted.
    #[command(after_help = "Example:\n  posedb remove cmu_01_01_3dsmax.bvh --db poses.redb")]
    Remove {
        /// The clip's stored name, or the path of the file it came from.
        clip: String,
        #[command(flatten)]
        store: StoreFlag,
        #[command(flatten)]
        output: JsonFlag,
    },
    /// Remove the clips whose source file is gone; list those whose source
    /// changed since it was ingested (kept: ingest them again).
    #[command(after_help = "Example:\n  posedb prune --db poses.redb")]
    Prune {
        #[command(flatten)]
        store: StoreFlag,
        #[command(flatten)]
        output: JsonFlag,
    },
    /// Write the frames of a stored clip around a frame as a BVH file (same
    /// skeleton, same channels), read back from the file it was ingested
    /// from (which must not have changed since).
    #[command(
        after_help = "Example:\n  posedb export cmu_01_01_3dsmax.bvh --frame 199 --before 1 --after 2 -o match.bvh --db samples.redb"
    )]
    Export(ExportCmd),
    /// Print a shell completion script.
    #[command(
        after_help = "Example:\n  posedb completions bash > ~/.local/share/bash-completion/completions/posedb"
    )]
    Completions { shell: clap_complete::Shell },
    /// Show a file's hierarchy with the group of each joint, the up axis,
    /// the facing direction and the size measure.
    #[command(after_help = "Example:\n  posedb skeleton tests/data/cmu_12_01_walk.bvh --json")]
    Skeleton {
        /// The motion file (`FILE#ANIMATION` for one animation).
        file: PathBuf,
        #[command(flatten)]
        ignore: IgnoreFlag,
        #[command(flatten)]
        output: JsonFlag,
    },
    /// Compare frame N of A with frame M of B, or (without --frame-b) with
    /// every frame of B, listing B's best K frames.
    #[command(
        after_help = "Examples:\n  posedb compare a.bvh b.bvh --frame-a 10 --frame-b 12\n  posedb compare a.bvh b.bvh --frame-a 10 --k 5 --weights left_leg=2,right_leg=2"
    )]
    Compare(CompareCmd),
}

impl Command {
    /// Whether the command starts rayon work on the main thread: a search,
    /// a frame scan or an index build. The others do not need the main
    /// thread's pool, nor the threads it starts.
    fn starts_parallel_work(&self) -> bool {
        matches!(
            self,
            Command::Ingest(_)
                | Command::Query(_)
                | Command::Compare(_)
                | Command::Remove { .. }
                | Command::Prune { .. }
        )
    }
}

/// Runs the command line; returns the exit code.
pub fn main() -> i32 {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() {
                exit::USAGE
            } else {
                exit::OK
            };
            let _ = e.print();
            return code;
        }
    };
    if cli.command.starts_parallel_work() {
        // This thread starts the command's queries, scans or index build:
        // it works on them itself (`threads`). Without that pool they
        // still run, on the global one.
        let _ = crate::threads::work_on_calling_thread();
    }
    let mut out = std::io::stdout().lock();
    match run(cli, &mut out) {
        Ok(code) => code,
        Err(e) => {
            if is_broken_pipe(&e) {
                return exit::OK;
            }
            eprintln!("posedb: {}", error_line(&e));
            if e.downcast_ref::<Usage>().is_some() {
                return exit::USAGE;
            }
            exit::ERROR
        }
    }
}

/// A bad value clap could not check: exit code 2, as for clap's own.
#[derive(Debug)]
struct Usage(String);

impl std::fmt::Display for Usage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Usage {}

fn usage(msg: String) -> anyhow::Error {
    anyhow::Error::new(Usage(msg))
}

/// The error and its causes on one line, each cause once: a typed error
/// whose message already quotes its source (`cannot read: No such file`)
/// does not repeat it.
fn error_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for c in e.chain() {
        let text = c.to_string();
        if line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

fn run(cli: Cli, out: &mut impl Write) -> Result<i32> {
    let talk = if cli.quiet {
        Talk::Quiet
    } else if cli.verbose {
        Talk::Verbose
    } else {
        Talk::Normal
    };
    match cli.command {
        Command::Ingest(IngestCmd {
            paths,
            store,
            ignore,
            output,
        }) => ingest_cmd(
            &paths,
            &store.path(),
            &ignore.options(),
            output.json,
            talk,
            out,
        ),
        Command::Query(q) => query_command(q, talk, out),
        Command::Render(RenderCmd {
            file,
            frame,
            out: svg,
        }) => render_cmd(&file, frame, &svg, talk, out),
        Command::Info { store, output } => info_cmd(&store.path(), output.json, out),
        Command::List { store, output } => list_cmd(&store.path(), output.json, out),
        Command::Remove {
            clip,
            store,
            output,
        } => remove_cmd(&clip, &store.path(), output.json, out),
        Command::Prune { store, output } => prune_cmd(&store.path(), output.json, out),
        Command::Skeleton {
            file,
            ignore,
            output,
        } => skeleton(&file, &ignore.options(), output.json, out),
        Command::Export(e) => export_cmd(&e, talk, out),
        Command::Completions { shell } => {
            use clap::CommandFactory;
            clap_complete::generate(shell, &mut Cli::command(), "posedb", out);
            Ok(exit::OK)
        }
        Command::Compare(CompareCmd {
            a,
            b,
            frame_a,
            frame_b,
            k,
            weights,
            align,
            form,
            ignore,
            output,
        }) => {
            let json = output.json;
            let c = CompareArgs {
                a: &a,
                b: &b,
                frame_a,
                frame_b,
                k,
                opts: CompareOptions {
                    align,
                    weights: parse_weights(weights)?,
                },
                form,
                analysis: ignore.options(),
                json,
            };
            if k == 0 {
                bail!("--k must be at least 1");
            }
            compare_cmd(&c, out)
        }
    }
}

/// `posedb render`.
fn render_cmd(
    file: &Path,
    frame: usize,
    svg: &Path,
    talk: Talk,
    out: &mut impl Write,
) -> Result<i32> {
    check_svg(svg)?;
    let pose = pose_of_file(file, frame)?;
    let fig = crate::render::Figure {
        under: None,
        pose: *pose.directions(),
        label: vec![format!("{}", file.display()), format!("frame {frame}")],
    };
    write_atomically(svg, crate::render::svg(&[fig]).as_bytes())?;
    if talk != Talk::Quiet {
        writeln!(out, "{}", svg.display())?;
    }
    Ok(exit::OK)
}

/// `posedb prune`.
fn prune_cmd(db: &Path, json: bool, out: &mut impl Write) -> Result<i32> {
    let mut pdb = PoseDb::open(db)?;
    let r = pdb.prune()?;
    if json {
        writeln!(out, "{}", serde_json::to_string_pretty(&r)?)?;
    } else {
        for n in &r.removed {
            writeln!(out, "removed {n} (its source file is gone)")?;
        }
        for n in &r.changed {
            writeln!(
                out,
                "changed {n} (its source file changed; `posedb ingest` it again)"
            )?;
        }
        writeln!(
            out,
            "{} removed, {} changed, store {}",
            r.removed.len(),
            r.changed.len(),
            db.display()
        )?;
    }
    Ok(exit::OK)
}

/// `posedb query`: checks the arguments, then the query of its kind.
fn query_command(q: QueryCmd, talk: Talk, out: &mut impl Write) -> Result<i32> {
    let QueryCmd {
        file,
        positions,
        clip,
        frame,
        frames,
        k,
        store,
        weights,
        exact,
        candidates,
        all_frames,
        motion,
        render,
        overlay,
        ignore,
        output,
        exclude_self,
        per_clip,
        clips,
        skeleton,
        min_similarity,
    } = q;
    let json = output.json;
    let analysis = ignore.options();
    if let Some(s) = min_similarity
        && !(0.0..=1.0).contains(&s)
    {
        return Err(usage(format!(
            "--min-similarity is between 0 and 1; got {s}"
        )));
    }
    if per_clip == Some(0) {
        return Err(usage("--per-clip must be at least 1".into()));
    }
    let mut filter = crate::query::Filter {
        clips,
        skeleton,
        per_clip,
        min_similarity,
        ..Default::default()
    };
    if frames.is_some() && render.is_some() && !motion {
        bail!(
            "--render draws one query: use --frame, not --frames (or --motion, which draws each stretch moving)"
        );
    }
    if let Some(svg) = &render {
        check_svg(svg)?;
    }
    if k == 0 {
        bail!("--k must be at least 1");
    }
    let db = store.path();
    if exclude_self {
        match (&file, &clip) {
            (Some(f), _) => filter
                .exclude_content
                .push(crate::format::MotionBytes::read(f)?.hash()),
            (None, Some(c)) => filter.exclude_names.push(c.clone()),
            _ => {}
        }
    }
    let opts = SearchOptions {
        k,
        weights: parse_weights(weights)?,
        collapse: !all_frames,
        exact,
        candidates,
        filter,
    };
    let how = Asked {
        db: &db,
        opts: &opts,
        json,
        talk,
    };
    if let Some(name) = &clip {
        return stored_query_cmd(name, frame, &how, out);
    }
    if let Some(p) = &positions {
        return positions_query_cmd(p, &how, out);
    }
    let file = file.expect("clap: FILE or --clip");
    let q = QueryArgs {
        overlay,
        talk,
        file: &file,
        frame,
        frames: frames.as_deref(),
        db: &db,
        render: render.as_deref(),
        analysis: &analysis,
        json,
    };
    if motion {
        return motion_cmd(&q, &opts, out);
    }
    query_cmd(&q, &opts, out)
}

/// `posedb export`.
fn export_cmd(e: &ExportCmd, talk: Talk, out: &mut impl Write) -> Result<i32> {
    let (clip, frame, before, after, json) =
        (e.clip.as_str(), e.frame, e.before, e.after, e.output.json);
    let (file, db) = (e.out.as_path(), &e.store.path());
    if !(before.is_finite() && after.is_finite() && before >= 0.0 && after >= 0.0) {
        return Err(usage(format!(
            "--before and --after are seconds >= 0; got {before} and {after}"
        )));
    }
    let pdb = PoseDb::open_read_only(db)?;
    let ex = pdb.export(clip, frame, before, after)?;
    write_atomically(
        file,
        crate::format::bvh::write::to_string(&ex.bvh).as_bytes(),
    )?;
    let frames = ex.bvh.motion.frame_count;
    if json {
        /// `export --json`.
        #[derive(serde::Serialize)]
        struct ExportJson<'a> {
            clip: &'a str,
            source: std::borrow::Cow<'a, str>,
            first_frame: usize,
            frames: usize,
            frame_time: f64,
            out: std::borrow::Cow<'a, str>,
        }
        let v = ExportJson {
            clip,
            source: ex.source.to_string_lossy(),
            first_frame: ex.first_frame,
            frames,
            frame_time: ex.bvh.motion.frame_time,
            out: file.to_string_lossy(),
        };
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
    } else if talk != Talk::Quiet {
        writeln!(
            out,
            "{}: frames {}..{} of {clip} ({frames} frames, from {})",
            file.display(),
            ex.first_frame,
            ex.first_frame + frames,
            ex.source.display()
        )?;
    }
    Ok(exit::OK)
}

fn parse_weights(w: Option<String>) -> Result<Weights> {
    match w {
        Some(w) => Weights::parse(&w).map_err(|e| usage(format!("--weights: {e}"))),
        None => Ok(Weights::default()),
    }
}

fn ingest_cmd(
    paths: &[PathBuf],
    db: &Path,
    analysis: &AnalysisOptions,
    json: bool,
    talk: Talk,
    out: &mut impl Write,
) -> Result<i32> {
    // Nothing to read: say so, and create no store.
    let (found, unreadable) = crate::ingest::walk(paths);
    if found.is_empty() && unreadable.is_empty() {
        let under: Vec<String> = paths.iter().map(|p| p.display().to_string()).collect();
        bail!(
            "no motion file (.bvh, .amc, .glb, .gltf, .fbx) found under {}",
            under.join(", ")
        );
    }
    let mut pdb = PoseDb::open(db)?;
    let bar = files_bar(talk);
    let mut frames = 0u64;
    let report = pdb.ingest_with(paths, analysis, &mut |p| match p {
        Progress::Found { files } => bar.set_length(files as u64),
        Progress::File { found, outcome } => {
            if talk == Talk::Verbose {
                let what = match outcome {
                    FileOutcome::Added { frames } => format!("added ({frames} frames)"),
                    FileOutcome::Replaced { frames } => format!("replaced ({frames} frames)"),
                    FileOutcome::Unchanged => "unchanged".into(),
                    FileOutcome::Skipped { reason } => format!("skipped: {reason}"),
                };
                bar.suspend(|| eprintln!("{}: {what}", found.name));
            }
            match outcome {
                // Skipped files are listed in the summary.
                FileOutcome::Skipped { .. } => {
                    if found.path.is_file() {
                        bar.inc(1);
                    }
                }
                FileOutcome::Added { frames: f } | FileOutcome::Replaced { frames: f } => {
                    frames += *f as u64;
                    bar.inc(1);
                    bar.set_message(format!("{frames} frames"));
                }
                FileOutcome::Unchanged => bar.inc(1),
            }
        }
        Progress::Indexing { frames } => bar.set_message(format!("indexing {frames} frames")),
    })?;
    bar.finish_and_clear();
    print_ingest(&report, &pdb.info()?, db, json, out)?;
    Ok(if report.skipped.is_empty() {
        exit::OK
    } else {
        exit::SKIPPED
    })
}

/// The progress bar of a batch of files (hidden when quiet).
fn files_bar(talk: Talk) -> ProgressBar {
    if talk == Talk::Quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::with_draw_target(None, ProgressDrawTarget::stderr());
    b.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:40} {pos}/{len} files {msg}",
        )
        .expect("a valid template"),
    );
    b
}

/// An ingest's summary, as text or JSON.
fn print_ingest(
    report: &crate::ingest::IngestReport,
    info: &crate::db::Info,
    db: &Path,
    json: bool,
    out: &mut impl Write,
) -> Result<()> {
    let fps = report.frames_added as f64 / report.seconds.max(1e-9);
    let mbps = report.bytes_read as f64 / 1e6 / report.seconds.max(1e-9);
    if json {
        /// `ingest --json`: the report, its rates, the store's counts.
        #[derive(serde::Serialize)]
        struct IngestJson<'a> {
            #[serde(flatten)]
            report: &'a crate::ingest::IngestReport,
            frames_per_second: f64,
            mb_per_second: f64,
            clips: usize,
            frames: u64,
            skeletons: usize,
            bytes: u64,
            peak_rss_bytes: Option<u64>,
        }
        let v = IngestJson {
            report,
            frames_per_second: fps,
            mb_per_second: mbps,
            clips: info.clips,
            frames: info.frames,
            skeletons: info.skeletons,
            bytes: info.bytes,
            peak_rss_bytes: peak_rss_bytes(),
        };
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        writeln!(
            out,
            "{} files: {} clips added, {} replaced, {} files unchanged, {} skipped",
            report.files,
            report.added,
            report.replaced,
            report.unchanged,
            report.skipped.len()
        )?;
        for s in &report.skipped {
            writeln!(out, "  skipped: {}", s.reason)?;
        }
        writeln!(
            out,
            "{} frames added in {:.2} s ({:.0} frames/s, {:.1} MB/s; index {:.2} s)",
            report.frames_added, report.seconds, fps, mbps, report.index_seconds
        )?;
        writeln!(
            out,
            "store {}: {} clips, {} frames, {} skeletons, {} bytes ({:.0} bytes/frame)",
            db.display(),
            info.clips,
            info.frames,
            info.skeletons,
            info.bytes,
            info.bytes as f64 / (info.frames.max(1)) as f64
        )?;
    }
    Ok(())
}

/// The process's peak resident memory (Linux `VmHWM`), if known.
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Pictures are SVG; a name that promises another format is refused.
fn check_svg(file: &Path) -> Result<()> {
    if !file
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("svg"))
    {
        bail!(
            "{}: pictures are written as SVG; give a name ending in .svg (no PNG rasteriser is built in)",
            file.display()
        );
    }
    Ok(())
}

/// Writes beside the target, then renames: never a half-written file.
fn write_atomically(file: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = file.as_os_str().to_owned();
    tmp.push(".partial");
    let tmp = PathBuf::from(tmp);
    std::fs::write(&tmp, bytes).with_context(|| format!("{}: cannot write", tmp.display()))?;
    std::fs::rename(&tmp, file).with_context(|| format!("{}: cannot write", file.display()))?;
    Ok(())
}

/// The query beside its matches, each aligned onto it as the score did.
fn render_matches(
    pdb: &PoseDb,
    file: &Path,
    frame: usize,
    pose: &crate::query::QueryPose,
    r: &crate::query::SearchResult,
    weights: &Weights,
    (svg, overlay): (&Path, bool),
) -> Result<()> {
    let mut figs = vec![crate::render::Figure {
        under: None,
        pose: *pose.directions(),
        label: vec![
            "query".into(),
            file.file_name().map_or_else(
                || file.display().to_string(),
                |n| n.to_string_lossy().into_owned(),
            ),
            format!("frame {frame}"),
        ],
    }];
    for (i, m) in r.matches.iter().enumerate() {
        let Some(stored) = pdb.directions_of(m.gid)? else {
            continue;
        };
        figs.push(crate::render::Figure {
            under: overlay.then_some(*pose.directions()),
            pose: crate::render::aligned_onto(pose.directions(), &stored, weights),
            label: vec![
                format!("{}. {}", i + 1, m.clip),
                format!("frame {} ({:.2} s)", m.frame, m.time),
                format!("similarity {:.3}", m.similarity),
            ],
        });
    }
    write_atomically(svg, crate::render::svg(&figs).as_bytes())
}

/// `--motion --render`: the query's stretch and each match's, as animated
/// figures (each match turned onto the query by the turn of its first
/// pose, the same for the whole stretch).
fn render_stretches(
    pdb: &PoseDb,
    q: &crate::motion::Stretch,
    found: &[crate::motion::MotionMatch],
    weights: &Weights,
    (file, a, b): (&Path, usize, usize),
    svg: &Path,
) -> Result<()> {
    let name = file.file_name().map_or_else(
        || file.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    );
    let mut figs = vec![crate::render::Animated {
        poses: q.poses.clone(),
        label: vec!["query".into(), name, format!("frames {a}..{}", b + 1)],
    }];
    let stretches = pdb.stretches_of(found, q.seconds)?;
    for (i, (m, stored)) in found.iter().zip(stretches).enumerate() {
        let Some(stored) = stored else {
            continue;
        };
        figs.push(crate::render::Animated {
            poses: crate::render::stretch_onto(&q.poses, &stored, weights),
            label: vec![
                format!("{}. {}", i + 1, m.clip),
                format!("frames {}..{} ({:.2} s)", m.frame, m.end_frame + 1, m.time),
                format!("similarity {:.3}", m.similarity),
            ],
        });
    }
    write_atomically(
        svg,
        crate::render::animated_svg(&figs, q.seconds).as_bytes(),
    )
}

/// The frames of a `--frames` spec, each checked against `count`.
pub fn parse_frames(spec: &str, count: usize) -> Result<Vec<usize>> {
    let num = |t: &str| -> Result<usize> {
        t.trim()
            .parse()
            .map_err(|_| anyhow::anyhow!("--frames `{spec}`: `{t}` is not a frame number"))
    };
    let frames: Vec<usize> = if let Some((a, rest)) = spec.split_once("..") {
        let (b, step) = match rest.split_once(':') {
            Some((b, st)) => (b, num(st)?),
            None => (rest, 1),
        };
        if step == 0 {
            bail!("--frames `{spec}`: the step must be at least 1");
        }
        // A range is clamped to the clip (`0..:5` is every fifth frame to
        // the end); B is excluded.
        let (a, b) = (
            num(a)?,
            if b.trim().is_empty() {
                count
            } else {
                num(b)?.min(count)
            },
        );
        (a..b).step_by(step).collect()
    } else {
        spec.split(',').map(num).collect::<Result<_>>()?
    };
    if frames.is_empty() {
        bail!("--frames `{spec}` names no frame");
    }
    if let Some(&f) = frames.iter().find(|&&f| f >= count) {
        bail!(
            "--frames `{spec}`: frame {f} does not exist (the file has {count} frames, 0..{})",
            count.saturating_sub(1)
        );
    }
    Ok(frames)
}

/// `query --motion`: stretches like frames A..B of the file (`--frames`).
fn motion_cmd(q: &QueryArgs, opts: &SearchOptions, out: &mut impl Write) -> Result<i32> {
    let (file, analysis, db, json, talk) = (q.file, q.analysis, q.db, q.json, q.talk);
    let (spec, picture) = (q.frames.unwrap_or_default(), q.render);
    let start = Instant::now();
    let clip = Clip::open_with(file, analysis)?;
    if !spec.contains("..") {
        bail!("--motion takes a stretch: --frames A..B");
    }
    let frames = parse_frames(spec, clip.frame_count())?;
    let (a, b) = (frames[0], *frames.last().expect("non-empty"));
    if b <= a {
        bail!("--frames `{spec}`: a stretch needs at least two frames");
    }
    let q = crate::motion::Stretch::of_clip(&clip, a, b)
        .context("the stretch runs past the end of the file")?;
    let seconds = q.seconds;
    let pdb = PoseDb::open_read_only(db)?;
    let found = pdb.query_motion(&q, opts)?;
    let elapsed = start.elapsed().as_secs_f64() * 1e3;
    if let Some(svg) = picture {
        render_stretches(&pdb, &q, &found, &opts.weights, (file, a, b), svg)?;
    }
    if json {
        /// `query --motion --json`.
        #[derive(serde::Serialize)]
        struct MotionJson<'a> {
            matches: Vec<Ranked<'a, crate::motion::MotionMatch>>,
            seconds: f64,
            elapsed_ms: f64,
        }
        let v = MotionJson {
            matches: ranked(&found),
            seconds,
            elapsed_ms: elapsed,
        };
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        let w = found.iter().map(|m| m.clip.len()).max().unwrap_or(4).max(4);
        writeln!(
            out,
            "stretches like frames {a}..{} of {} ({seconds:.2} s):",
            b + 1,
            file.display()
        )?;
        writeln!(
            out,
            "{:>4}  {:<w$}  {:>13}  {:>8}  {:>10}  {:>9}",
            "rank", "clip", "frames", "time_s", "similarity", "distance"
        )?;
        for (i, m) in found.iter().enumerate() {
            writeln!(
                out,
                "{:>4}  {:<w$}  {:>13}  {:>8.3}  {:>10.4}  {:>9.5}",
                i + 1,
                m.clip,
                format!("{}..{}", m.frame, m.end_frame + 1),
                m.time,
                m.similarity,
                m.distance
            )?;
        }
        if talk != Talk::Quiet {
            writeln!(out, "{:.1} ms", elapsed)?;
        }
    }
    Ok(exit::OK)
}

struct QueryArgs<'a> {
    overlay: bool,
    talk: Talk,
    file: &'a Path,
    frame: usize,
    frames: Option<&'a str>,
    db: &'a Path,
    render: Option<&'a Path>,
    analysis: &'a AnalysisOptions,
    json: bool,
}

/// One listed match in `--json` output: its rank, the match, and (for a
/// file's frame) its per-group distances after the pose's one turn.
#[derive(serde::Serialize)]
struct Ranked<'a, M> {
    rank: usize,
    #[serde(flatten)]
    m: &'a M,
    #[serde(skip_serializing_if = "Option::is_none")]
    groups: Option<std::collections::BTreeMap<&'static str, f32>>,
}

/// Matches ranked from 1.
fn ranked<M>(matches: &[M]) -> Vec<Ranked<'_, M>> {
    matches
        .iter()
        .enumerate()
        .map(|(i, m)| Ranked {
            rank: i + 1,
            m,
            groups: None,
        })
        .collect()
}

/// `ranked` with each match's per-group distances (`{"left_leg": d,
/// ...}`, after the pose's one turn, as the distance is computed).
fn ranked_with_groups<'a>(
    pdb: &PoseDb,
    pose: &crate::query::QueryPose,
    weights: &crate::align::Weights,
    r: &'a crate::query::SearchResult,
) -> Result<Vec<Ranked<'a, crate::query::Match>>> {
    let w = crate::align::direction_weights(weights);
    let mut v = ranked(&r.matches);
    for j in &mut v {
        if let Some(stored) = pdb.directions_of(j.m.gid)? {
            let g = crate::align::group_distances(pose.directions(), &stored, &w);
            j.groups = Some(
                Group::ALL
                    .iter()
                    .map(|grp| (grp.name(), g[grp.index()]))
                    .collect(),
            );
        }
    }
    Ok(v)
}

/// `query --json`: one query's answer.
#[derive(serde::Serialize)]
struct AnswerJson<'a> {
    matches: Vec<Ranked<'a, crate::query::Match>>,
    candidates: usize,
    indexed: bool,
    elapsed_ms: f64,
    /// The stored frame asked for (`query --clip`).
    #[serde(skip_serializing_if = "Option::is_none")]
    query: Option<StoredFrame<'a>>,
    peak_rss_bytes: Option<u64>,
}

/// A stored frame, by clip name and frame.
#[derive(serde::Serialize)]
struct StoredFrame<'a> {
    clip: &'a str,
    frame: u32,
}

fn print_table(r: &crate::query::SearchResult, out: &mut impl Write) -> Result<()> {
    let w = r
        .matches
        .iter()
        .map(|m| m.clip.len())
        .max()
        .unwrap_or(4)
        .max(4);
    writeln!(
        out,
        "{:>4}  {:<w$}  {:>6}  {:>8}  {:>10}  {:>9}",
        "rank", "clip", "frame", "time_s", "similarity", "distance"
    )?;
    for (i, m) in r.matches.iter().enumerate() {
        writeln!(
            out,
            "{:>4}  {:<w$}  {:>6}  {:>8.3}  {:>10.4}  {:>9.5}",
            i + 1,
            m.clip,
            m.frame,
            m.time,
            m.similarity,
            m.distance
        )?;
    }
    Ok(())
}

/// How a query without a file of motion is answered: the store, the
/// search's options, the output.
struct Asked<'a> {
    db: &'a Path,
    opts: &'a SearchOptions,
    json: bool,
    talk: Talk,
}

/// `query --positions FILE.json`: joint positions and a tree as the query.
fn positions_query_cmd(file: &Path, how: &Asked<'_>, out: &mut impl Write) -> Result<i32> {
    let Asked {
        db,
        opts,
        json,
        talk,
    } = *how;
    #[derive(serde::Deserialize)]
    struct Pose {
        joints: Option<Vec<String>>,
        parents: Vec<Option<usize>>,
        positions: Vec<[f32; 3]>,
        rest: Option<Vec<[f32; 3]>>,
    }
    let start = Instant::now();
    let text = std::fs::read(file).with_context(|| format!("{}: cannot read", file.display()))?;
    let pose: Pose = serde_json::from_slice(&text).map_err(|e| {
        anyhow!(
            "{}: expected {{\"joints\": [...], \"parents\": [...], \"positions\": [[x, y, z]...]}}: {e}",
            file.display()
        )
    })?;
    let pdb = PoseDb::open_read_only(db)?;
    let r = pdb
        .query_positions(
            &pose.positions,
            &pose.parents,
            pose.joints.as_deref(),
            pose.rest.as_deref(),
            opts,
        )
        .with_context(|| format!("{}", file.display()))?;
    let elapsed = start.elapsed().as_secs_f64() * 1e3;
    print_result(&r, None, json, talk, elapsed, out)
}

/// One query's answer: the table (and the search's cost unless quiet), or
/// JSON (with `query` describing what was asked, when given).
fn print_result(
    r: &crate::query::SearchResult,
    query: Option<StoredFrame<'_>>,
    json: bool,
    talk: Talk,
    elapsed: f64,
    out: &mut impl Write,
) -> Result<i32> {
    if json {
        let v = AnswerJson {
            matches: ranked(&r.matches),
            candidates: r.candidates,
            indexed: r.indexed,
            elapsed_ms: elapsed,
            query,
            peak_rss_bytes: peak_rss_bytes(),
        };
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        print_table(r, out)?;
        if talk != Talk::Quiet {
            let how = if r.indexed {
                "kd-tree"
            } else {
                "exhaustive scan"
            };
            writeln!(out, "{} candidates ({how}), {elapsed:.1} ms", r.candidates)?;
        }
    }
    Ok(exit::OK)
}

/// `query --clip NAME --frame N`: a stored frame as the query.
fn stored_query_cmd(
    name: &str,
    frame: usize,
    how: &Asked<'_>,
    out: &mut impl Write,
) -> Result<i32> {
    let Asked {
        db,
        opts,
        json,
        talk,
    } = *how;
    let start = Instant::now();
    let pdb = PoseDb::open_read_only(db)?;
    let frame = u32::try_from(frame).unwrap_or(u32::MAX);
    let r = pdb.query_stored(name, frame, opts)?;
    let elapsed = start.elapsed().as_secs_f64() * 1e3;
    let query = StoredFrame { clip: name, frame };
    print_result(&r, Some(query), json, talk, elapsed, out)
}

fn query_cmd(q: &QueryArgs<'_>, opts: &SearchOptions, out: &mut impl Write) -> Result<i32> {
    let start = Instant::now();
    let clip = Clip::open_with(q.file, q.analysis)?;
    let frames = match q.frames {
        Some(spec) => parse_frames(spec, clip.frame_count())?,
        None => {
            clip.check_frame(q.frame)?;
            vec![q.frame]
        }
    };
    let poses: Vec<crate::query::QueryPose> = frames
        .iter()
        .map(|&f| crate::query::QueryPose::of_frame(&clip, f))
        .collect();
    let pdb = PoseDb::open_read_only(q.db)?;
    let results = pdb.query_many(&poses, opts)?;
    let elapsed = start.elapsed().as_secs_f64() * 1e3;
    if let Some(svg) = q.render {
        render_matches(
            &pdb,
            q.file,
            frames[0],
            &poses[0],
            &results[0],
            &opts.weights,
            (svg, q.overlay),
        )?;
    }
    if q.frames.is_none() {
        print_one_answer(
            q,
            &pdb,
            &poses[0],
            &results[0],
            (&opts.weights, elapsed),
            out,
        )
    } else {
        print_frame_answers(q, &frames, &results, elapsed, out)
    }
}

/// `query --frame`: one pose's answer, as a table or `--json` (with each
/// match's per-group distances).
fn print_one_answer(
    q: &QueryArgs<'_>,
    pdb: &PoseDb,
    pose: &crate::query::QueryPose,
    r: &crate::query::SearchResult,
    (weights, elapsed): (&Weights, f64),
    out: &mut impl Write,
) -> Result<i32> {
    if q.json {
        let v = AnswerJson {
            matches: ranked_with_groups(pdb, pose, weights, r)?,
            candidates: r.candidates,
            indexed: r.indexed,
            elapsed_ms: elapsed,
            query: None,
            peak_rss_bytes: peak_rss_bytes(),
        };
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        return Ok(exit::OK);
    }
    print_table(r, out)?;
    if q.talk != Talk::Quiet {
        let how = if r.indexed {
            "kd-tree"
        } else {
            "exhaustive scan"
        };
        writeln!(out, "{} candidates ({how}), {elapsed:.1} ms", r.candidates)?;
    }
    if q.talk == Talk::Verbose {
        writeln!(
            out,
            "store {}: frames scored from the index's copies or the store: {}; frames stored after the index was built (scanned): {}",
            q.db.display(),
            r.candidates,
            r.unindexed
        )?;
    }
    Ok(exit::OK)
}

/// `query --frames`: one answer per frame, as tables or `--json`.
fn print_frame_answers(
    q: &QueryArgs<'_>,
    frames: &[usize],
    results: &[crate::query::SearchResult],
    elapsed: f64,
    out: &mut impl Write,
) -> Result<i32> {
    if q.json {
        /// One frame's answer of `query --frames --json`.
        #[derive(serde::Serialize)]
        struct FrameAnswer<'a> {
            frame: usize,
            matches: Vec<Ranked<'a, crate::query::Match>>,
            candidates: usize,
        }
        /// `query --frames --json`.
        #[derive(serde::Serialize)]
        struct FramesJson<'a> {
            queries: Vec<FrameAnswer<'a>>,
            elapsed_ms: f64,
            peak_rss_bytes: Option<u64>,
        }
        let v = FramesJson {
            queries: frames
                .iter()
                .zip(results)
                .map(|(&frame, r)| FrameAnswer {
                    frame,
                    matches: ranked(&r.matches),
                    candidates: r.candidates,
                })
                .collect(),
            elapsed_ms: elapsed,
            peak_rss_bytes: peak_rss_bytes(),
        };
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        for (f, r) in frames.iter().zip(results) {
            writeln!(out, "frame {f} of {}:", q.file.display())?;
            print_table(r, out)?;
            writeln!(out)?;
        }
        if q.talk != Talk::Quiet {
            writeln!(out, "{} queries in {:.1} ms", frames.len(), elapsed)?;
        }
    }
    Ok(exit::OK)
}

fn info_cmd(db: &Path, json: bool, out: &mut impl Write) -> Result<i32> {
    let pdb = PoseDb::open_read_only(db)?;
    let i = pdb.info()?;
    if json {
        writeln!(out, "{}", serde_json::to_string_pretty(&i)?)?;
    } else {
        writeln!(out, "store: {}", db.display())?;
        writeln!(
            out,
            "{} clips, {} frames, {} skeletons",
            i.clips, i.frames, i.skeletons
        )?;
        writeln!(
            out,
            "{} bytes ({} store + {} index), {:.0} bytes/frame; schema version {}; index {}",
            i.bytes,
            i.store_bytes,
            i.index_bytes,
            i.bytes as f64 / i.frames.max(1) as f64,
            i.schema_version,
            if i.index_current {
                "current"
            } else {
                "stale (queries scan the rest)"
            }
        )?;
    }
    Ok(exit::OK)
}

fn list_cmd(db: &Path, json: bool, out: &mut impl Write) -> Result<i32> {
    let pdb = PoseDb::open_read_only(db)?;
    let clips = pdb.clips()?;
    if json {
        /// `list --json`.
        #[derive(serde::Serialize)]
        struct ListJson<'a> {
            clips: &'a [crate::db::ClipSummary],
        }
        writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(&ListJson { clips: &clips })?
        )?;
    } else {
        let w = clips.iter().map(|c| c.name.len()).max().unwrap_or(4).max(4);
        writeln!(
            out,
            "{:<w$}  {:>7}  {:>8}  {:>8}  {:>6}  rig",
            "clip", "frames", "fps", "skeleton", "joints"
        )?;
        for c in &clips {
            writeln!(
                out,
                "{:<w$}  {:>7}  {:>8.3}  {:>8}  {:>6}  {}",
                c.name, c.frames, c.fps, c.skeleton, c.joints, c.rig
            )?;
        }
    }
    Ok(exit::OK)
}

fn remove_cmd(clip: &str, db: &Path, json: bool, out: &mut impl Write) -> Result<i32> {
    let mut pdb = PoseDb::open(db)?;
    if !pdb.remove(clip)? {
        bail!(
            "{}: no clip named `{clip}`; `posedb list --db {}` shows the names",
            db.display(),
            db.display()
        );
    }
    if json {
        /// `remove --json`.
        #[derive(serde::Serialize)]
        struct RemovedJson<'a> {
            removed: &'a str,
        }
        writeln!(
            out,
            "{}",
            serde_json::to_string(&RemovedJson { removed: clip })?
        )?;
    } else {
        writeln!(out, "removed {clip}")?;
    }
    Ok(exit::OK)
}

/// Per group, the joints the score measures, as (role, joints).
type Roles<'a> = Vec<(&'static str, Vec<&'a str>)>;

fn landmark_roles<'a>(
    h: &'a crate::format::bvh::Hierarchy,
    an: &crate::skeleton::Analysis,
) -> Vec<(Group, Roles<'a>)> {
    let name = |i: usize| h.nodes[i].name.as_str();
    let names = |v: &[usize]| -> Vec<&str> { v.iter().map(|&i| name(i)).collect() };
    let l = &an.landmarks;
    Group::ALL
        .iter()
        .map(|&g| {
            let roles: Roles = match g {
                Group::LeftLeg | Group::RightLeg => {
                    let s = g.index();
                    vec![
                        ("hip", vec![name(l.hips[s])]),
                        ("knee", vec![name(l.knees[s])]),
                        ("ankle", vec![name(l.ankles[s])]),
                        ("foot end (mean of)", names(&l.feet[s])),
                    ]
                }
                Group::LeftArm | Group::RightArm => {
                    let s = g.index() - 2;
                    vec![
                        ("shoulder", vec![name(l.shoulders[s])]),
                        ("elbow", vec![name(l.elbows[s])]),
                        ("wrist", vec![name(l.wrists[s])]),
                        ("hand end (mean of)", names(&l.hands[s])),
                    ]
                }
                Group::Spine => vec![
                    ("pelvis", vec![name(an.pelvis)]),
                    ("chest", vec![name(an.chest)]),
                ],
                Group::Head => vec![
                    ("neck base", vec![name(l.neck_base)]),
                    ("skull", vec![name(l.skull)]),
                ],
            };
            (g, roles)
        })
        .collect()
}

/// Per node: inside a branch the analysis left out (each ignored branch's
/// subtree; hierarchy order, so a parent is marked before its children).
fn left_out_nodes(h: &crate::format::bvh::Hierarchy, an: &crate::skeleton::Analysis) -> Vec<bool> {
    let mut left_out = vec![false; h.nodes.len()];
    for x in &an.ignored {
        left_out[x.node] = true;
    }
    for i in 0..h.nodes.len() {
        if let Some(p) = h.nodes[i].parent
            && left_out[p]
        {
            left_out[i] = true;
        }
    }
    left_out
}

/// One joint in `skeleton --json`.
#[derive(serde::Serialize)]
struct JointJson<'a> {
    name: &'a str,
    parent: Option<&'a str>,
    group: &'static str,
    ignored: bool,
}

/// A branch the analysis left out, in `skeleton --json`.
#[derive(serde::Serialize)]
struct LeftOutJson<'a> {
    joint: &'a str,
    tip: &'a str,
    why: &'static str,
    length: f32,
}

/// Left and right agreement of the legs and the arms.
#[derive(serde::Serialize)]
struct SidesJson {
    legs: f32,
    arms: f32,
}

/// What `skeleton --json` prints.
#[derive(serde::Serialize)]
struct SkeletonJson<'a> {
    joints: Vec<JointJson<'a>>,
    /// The groups the score uses: without the ignored branches.
    groups: std::collections::BTreeMap<&'static str, Vec<&'a str>>,
    landmarks:
        std::collections::BTreeMap<&'static str, std::collections::BTreeMap<String, Vec<&'a str>>>,
    ignored: Vec<LeftOutJson<'a>>,
    ignore_joints: &'a [String],
    up_axis: String,
    facing: String,
    facing_vector: [f32; 3],
    size: f32,
    side_cue: &'static str,
    side_agreement: SidesJson,
    names_agree: Option<bool>,
    frames: usize,
    fps: f64,
    animation: Option<&'a str>,
    sampled: Option<&'a str>,
}

/// What `skeleton --json` prints.
fn skeleton_json<'a>(
    clip: &'a Clip,
    opts: &'a AnalysisOptions,
    landmarks: &[(Group, Roles<'a>)],
    left_out: &[bool],
) -> SkeletonJson<'a> {
    let h = &clip.bvh.hierarchy;
    let an = &clip.analysis;
    let name = |i: usize| h.nodes[i].name.as_str();
    let joints = h
        .joints()
        .map(|(i, n)| JointJson {
            name: &n.name,
            parent: n.parent.map(name),
            group: an.groups[i].name(),
            ignored: left_out[i],
        })
        .collect();
    let groups = Group::ALL
        .iter()
        .map(|&g| {
            let names = h
                .joints()
                .filter(|(i, _)| an.groups[*i] == g && !left_out[*i])
                .map(|(_, n)| n.name.as_str())
                .collect();
            (g.name(), names)
        })
        .collect();
    let landmarks = landmarks
        .iter()
        .map(|(g, roles)| {
            let m = roles
                .iter()
                .map(|(role, j)| {
                    let key = role.split(' ').take(2).collect::<Vec<_>>().join("_");
                    (key, j.clone())
                })
                .collect();
            (g.name(), m)
        })
        .collect();
    let ignored = an
        .ignored
        .iter()
        .map(|x| LeftOutJson {
            joint: name(x.node),
            tip: name(x.tip),
            why: x.kind.name(),
            length: x.length,
        })
        .collect();
    let sides = &an.sides;
    SkeletonJson {
        joints,
        groups,
        landmarks,
        ignored,
        ignore_joints: &opts.ignore_joints,
        up_axis: an.up.to_string(),
        facing: crate::skeleton::Axis::nearest(an.facing).to_string(),
        facing_vector: an.facing.to_array(),
        size: an.size,
        side_cue: sides.cue.name(),
        side_agreement: SidesJson {
            legs: sides.confidence[0],
            arms: sides.confidence[1],
        },
        names_agree: sides.names_agree,
        frames: clip.frame_count(),
        fps: clip.bvh.motion.fps(),
        animation: clip.take.as_ref().map(|(name, _)| name.as_str()),
        sampled: clip.take.as_ref().map(|(_, rate)| rate.as_str()),
    }
}

fn skeleton(file: &Path, opts: &AnalysisOptions, json: bool, out: &mut impl Write) -> Result<i32> {
    let clip = Clip::open_with(file, opts)?;
    let h = &clip.bvh.hierarchy;
    let an = &clip.analysis;
    let facing = crate::skeleton::Axis::nearest(an.facing);
    let name = |i: usize| h.nodes[i].name.as_str();
    let landmarks = landmark_roles(h, an);
    let sides = &an.sides;
    let names_say = match (sides.cue, sides.names_agree) {
        (crate::skeleton::SideCue::Names, _) => {
            "the geometry was unsure and the joint names decided"
        }
        (_, Some(true)) => "the joint names agree",
        (_, Some(false)) => "the joint names disagree (the geometry was sure and decided)",
        (_, None) => "the joint names do not say",
    };
    let left_out = left_out_nodes(h, an);
    if json {
        let v = skeleton_json(&clip, opts, &landmarks, &left_out);
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        return Ok(exit::OK);
    }
    writeln!(out, "file: {}", file.display())?;
    if let Some((name, rate)) = &clip.take {
        writeln!(out, "animation: {name} ({rate})")?;
    }
    writeln!(
        out,
        "joints: {}  end sites: {}  frames: {}  fps: {:.3}",
        h.joint_count(),
        h.nodes.len() - h.joint_count(),
        clip.frame_count(),
        clip.bvh.motion.fps()
    )?;
    writeln!(
        out,
        "up axis: {}  facing (frame 0): {} ({:.2}, {:.2}, {:.2})  size: {:.4} file units",
        an.up, facing, an.facing.x, an.facing.y, an.facing.z, an.size
    )?;
    writeln!(
        out,
        "left/right from: {} (agreement legs {:.2}, arms {:.2}; 1 = every frame agrees); {names_say}",
        sides.cue.name(),
        sides.confidence[0],
        sides.confidence[1]
    )?;
    writeln!(out, "landmarks (the joints the score measures):")?;
    for (g, roles) in &landmarks {
        let parts: Vec<String> = roles
            .iter()
            .map(|(role, j)| match j.as_slice() {
                [] => format!("{role} none"),
                [one] => format!("{role} {one}"),
                many if many.len() <= 4 => format!("{role} {}", many.join(", ")),
                many => format!("{role} {} nodes from {}", many.len(), many[0]),
            })
            .collect();
        writeln!(out, "  {:<10} {}", g.name(), parts.join("; "))?;
    }
    if an.ignored.is_empty() {
        writeln!(out, "ignored branches: none")?;
    } else {
        writeln!(out, "ignored branches (not used by the score):")?;
        for x in &an.ignored {
            writeln!(
                out,
                "  {} (to {}, {:.4} file units): {}",
                name(x.node),
                name(x.tip),
                x.length,
                x.kind.name()
            )?;
        }
    }
    let mut depth = vec![0usize; h.nodes.len()];
    for (i, n) in h.nodes.iter().enumerate() {
        if let Some(p) = n.parent {
            depth[i] = depth[p] + 1;
        }
        if n.end_site {
            continue;
        }
        let name = format!("{}{}", "  ".repeat(depth[i]), n.name);
        let mark = if left_out[i] { " (ignored)" } else { "" };
        writeln!(out, "{name:<40} {}{mark}", an.groups[i].name())?;
    }
    Ok(exit::OK)
}

/// What `compare` was asked.
struct CompareArgs<'a> {
    a: &'a Path,
    b: &'a Path,
    frame_a: usize,
    frame_b: Option<usize>,
    k: usize,
    opts: CompareOptions,
    form: Form,
    analysis: AnalysisOptions,
    json: bool,
}

fn compare_cmd(c: &CompareArgs<'_>, out: &mut impl Write) -> Result<i32> {
    let CompareArgs {
        a,
        b,
        frame_a,
        frame_b,
        k,
        opts,
        form,
        json,
        ..
    } = *c;
    let opts = &opts;
    let ca = Clip::open_with(a, &c.analysis)?;
    let cb = Clip::open_with(b, &c.analysis)?;
    ca.check_frame(frame_a)?;
    let qa = ca.cloud(frame_a, form);
    if let Some(fb) = frame_b {
        cb.check_frame(fb)?;
        let c = compare(&qa, &cb.cloud(fb, form), opts);
        print_comparison(&c, json, out)?;
        return Ok(exit::OK);
    }
    let scored = crate::align::best_frames(&qa, &cb.clouds(form), opts, k);
    let ft = cb.bvh.motion.frame_time;
    if json {
        /// One frame of B in `compare --json`.
        #[derive(serde::Serialize)]
        struct FrameJson {
            frame: usize,
            time: f64,
            distance: f32,
            similarity: f32,
        }
        /// `compare --json` (every frame of B).
        #[derive(serde::Serialize)]
        struct ScanJson {
            matches: Vec<FrameJson>,
        }
        let v = ScanJson {
            matches: scored
                .iter()
                .map(|&(frame, distance)| FrameJson {
                    frame,
                    time: frame as f64 * ft,
                    distance,
                    similarity: crate::align::similarity(distance),
                })
                .collect(),
        };
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        writeln!(
            out,
            "frame {} of {} against {} frames of {}:",
            frame_a,
            a.display(),
            cb.frame_count(),
            b.display()
        )?;
        writeln!(
            out,
            "{:>4} {:>7} {:>9} {:>10} {:>10}",
            "rank", "frame", "time_s", "distance", "similarity"
        )?;
        for (r, &(f, d)) in scored.iter().enumerate() {
            writeln!(
                out,
                "{:>4} {:>7} {:>9.3} {:>10.5} {:>10.4}",
                r + 1,
                f,
                f as f64 * ft,
                d,
                crate::align::similarity(d)
            )?;
        }
    }
    Ok(exit::OK)
}

/// `compare --frame-b`: one pose against another, as a table or `--json`.
fn print_comparison(c: &crate::align::Comparison, json: bool, out: &mut impl Write) -> Result<()> {
    if json {
        /// One group's part of `compare --json`.
        #[derive(serde::Serialize)]
        struct GroupJson {
            distance: f32,
            points: usize,
        }
        /// `compare --frame-b --json`.
        #[derive(serde::Serialize)]
        struct CompareJson {
            distance: f32,
            similarity: f32,
            yaw_degrees: f32,
            groups: std::collections::BTreeMap<&'static str, GroupJson>,
        }
        let v = CompareJson {
            distance: c.distance,
            similarity: c.similarity,
            yaw_degrees: c.yaw_degrees(),
            groups: Group::ALL
                .iter()
                .map(|g| {
                    let s = c.groups[g.index()];
                    let (distance, points) = (s.distance, s.points);
                    (g.name(), GroupJson { distance, points })
                })
                .collect(),
        };
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
    } else {
        writeln!(
            out,
            "distance {:.5}  similarity {:.4}  yaw {:.1} deg",
            c.distance,
            c.similarity,
            c.yaw_degrees()
        )?;
        writeln!(out, "{:<10} {:>10} {:>7}", "group", "distance", "points")?;
        for g in Group::ALL {
            let s = c.groups[g.index()];
            writeln!(out, "{:<10} {:>10.5} {:>7}", g.name(), s.distance, s.points)?;
        }
    }
    Ok(())
}
