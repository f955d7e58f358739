//! The command line: arguments in, text or JSON out. Glue only: every
//! decision lives in the library; clap types never leave this module.

use crate::align::{Align, CompareOptions, Weights, compare};
use crate::clip::Clip;
use crate::descriptor::Form;
use crate::skeleton::{Group, SideCue};
use anyhow::{Context, Result, bail};
use clap::{Parser, Subcommand};
use serde_json::{Value, json};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Exit codes (documented in README.md).
pub mod exit {
    /// Success.
    pub const OK: i32 = 0;
    /// An error: bad input, unreadable file, a store that cannot be opened.
    pub const ERROR: i32 = 1;
    /// Bad command-line usage.
    pub const USAGE: i32 = 2;
}

#[derive(Parser, Debug)]
#[command(
    name = "posedb",
    version,
    about = "Find the same pose across motion-capture files with different skeletons",
    after_help = "Examples:\n  posedb skeleton tests/data/cmu_walk.bvh\n  posedb compare tests/data/cmu_walk.bvh tests/data/mixamo_walk.bvh --frame-a 40 --k 5"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Show a file's hierarchy with the group of each joint, the up axis,
    /// the facing direction and the size measure.
    #[command(after_help = "Example:\n  posedb skeleton tests/data/cmu_walk.bvh --json")]
    Skeleton {
        file: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Compare frame N of A with frame M of B, or (without --frame-b) with
    /// every frame of B, listing B's best K frames.
    #[command(
        after_help = "Examples:\n  posedb compare a.bvh b.bvh --frame-a 10 --frame-b 12\n  posedb compare a.bvh b.bvh --frame-a 10 --k 5 --weights left_leg=2,right_leg=2"
    )]
    Compare {
        a: PathBuf,
        b: PathBuf,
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
        #[arg(long, default_value = "global", value_parser = ["global", "per-group"])]
        align: String,
        /// Cloud form: directions (proportion-blind, default), positions
        /// (size-normalised, resampled) or joints (the paper: truncation).
        #[arg(long, default_value = "directions", value_parser = ["directions", "positions", "joints"])]
        form: String,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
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
    let mut out = std::io::stdout().lock();
    match run(cli, &mut out) {
        Ok(code) => code,
        Err(e) => {
            if is_broken_pipe(&e) {
                return exit::OK;
            }
            eprintln!("posedb: {e:#}");
            exit::ERROR
        }
    }
}

fn is_broken_pipe(e: &anyhow::Error) -> bool {
    e.chain().any(|c| {
        c.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

fn run(cli: Cli, out: &mut impl Write) -> Result<i32> {
    match cli.command {
        Command::Skeleton { file, json } => skeleton(&file, json, out),
        Command::Compare {
            a,
            b,
            frame_a,
            frame_b,
            k,
            weights,
            align,
            form,
            json,
        } => {
            let weights = match weights {
                Some(w) => Weights::parse(&w).map_err(|e| anyhow::anyhow!("--weights: {e}"))?,
                None => Weights::default(),
            };
            let opts = CompareOptions {
                align: Align::from_name(&align).context("--align")?,
                weights,
            };
            let form = Form::from_name(&form).context("--form")?;
            if k == 0 {
                bail!("--k must be at least 1");
            }
            compare_cmd(&a, &b, frame_a, frame_b, k, opts, form, json, out)
        }
    }
}

fn side_cue_name(c: SideCue) -> &'static str {
    match c {
        SideCue::Knees => "knees",
        SideCue::Feet => "feet",
        SideCue::Names => "names",
        SideCue::Guess => "guess",
    }
}

fn skeleton(file: &Path, json: bool, out: &mut impl Write) -> Result<i32> {
    let clip = Clip::open(file)?;
    let h = &clip.bvh.hierarchy;
    let an = &clip.analysis;
    let facing = crate::skeleton::Axis::nearest(an.facing);
    if json {
        let joints: Vec<Value> = h
            .joints()
            .map(|(i, n)| {
                json!({
                    "name": n.name,
                    "parent": n.parent.map(|p| h.nodes[p].name.clone()),
                    "group": an.groups[i].name(),
                })
            })
            .collect();
        let mut groups = serde_json::Map::new();
        for g in Group::ALL {
            let names: Vec<&str> = h
                .joints()
                .filter(|(i, _)| an.groups[*i] == g)
                .map(|(_, n)| n.name.as_str())
                .collect();
            groups.insert(g.name().into(), json!(names));
        }
        let v = json!({
            "joints": joints,
            "groups": groups,
            "up_axis": an.up.to_string(),
            "facing": facing.to_string(),
            "facing_vector": [an.facing.x, an.facing.y, an.facing.z],
            "size": an.size,
            "side_cue": side_cue_name(an.side_cue),
            "frames": clip.frame_count(),
            "fps": clip.bvh.motion.fps(),
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&v)?)?;
        return Ok(exit::OK);
    }
    writeln!(out, "file: {}", file.display())?;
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
        "left/right from: {} (agreement legs {:.2}, arms {:.2})",
        side_cue_name(an.side_cue),
        an.side_confidence[0],
        an.side_confidence[1]
    )?;
    let mut depth = vec![0usize; h.nodes.len()];
    for (i, n) in h.nodes.iter().enumerate() {
        if let Some(p) = n.parent {
            depth[i] = depth[p] + 1;
        }
        if n.end_site {
            continue;
        }
        let name = format!("{}{}", "  ".repeat(depth[i]), n.name);
        writeln!(out, "{name:<40} {}", an.groups[i].name())?;
    }
    Ok(exit::OK)
}

#[allow(clippy::too_many_arguments)]
fn compare_cmd(
    a: &Path,
    b: &Path,
    frame_a: usize,
    frame_b: Option<usize>,
    k: usize,
    opts: CompareOptions,
    form: Form,
    json: bool,
    out: &mut impl Write,
) -> Result<i32> {
    let ca = Clip::open(a)?;
    let cb = Clip::open(b)?;
    ca.check_frame(frame_a)?;
    let qa = ca.cloud(frame_a, form);
    if let Some(fb) = frame_b {
        cb.check_frame(fb)?;
        let c = compare(&qa, &cb.cloud(fb, form), &opts);
        if json {
            let mut groups = serde_json::Map::new();
            for g in Group::ALL {
                let s = c.groups[g.index()];
                groups.insert(
                    g.name().into(),
                    json!({"distance": s.distance, "points": s.points}),
                );
            }
            let v = json!({
                "distance": c.distance,
                "similarity": c.similarity,
                "yaw_degrees": c.yaw_degrees(),
                "groups": groups,
            });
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
        return Ok(exit::OK);
    }
    let clouds = cb.clouds(form);
    let mut scored: Vec<(usize, f32)> = clouds
        .iter()
        .enumerate()
        .map(|(f, c)| (f, compare(&qa, c, &opts).distance))
        .collect();
    scored.sort_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
    scored.truncate(k);
    let ft = cb.bvh.motion.frame_time;
    if json {
        let matches: Vec<Value> = scored
            .iter()
            .map(|&(f, d)| {
                json!({"frame": f, "time": f as f64 * ft, "distance": d, "similarity": crate::align::similarity(d)})
            })
            .collect();
        writeln!(
            out,
            "{}",
            serde_json::to_string_pretty(&json!({ "matches": matches }))?
        )?;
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
