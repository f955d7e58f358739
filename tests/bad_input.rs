//! Bad input, command by command: every file of `tests/data/bad/` (and the
//! inputs too large to commit, made here) makes `skeleton`, `compare` and
//! `query` exit 1 with one line that names the file, the line where there
//! is one, and what was wrong; `ingest` of a folder holding all of them
//! stores the good file, names each bad one and exits 3. No input makes a
//! command panic or hang (each run has a time limit).

mod common;
use common::{data, posedb};

use std::path::{Path, PathBuf};

/// Each bad file and what its one error line must say (after the file
/// name; `:N:` is the line).
const EXPECTED: &[(&str, &str)] = &[
    ("empty.bvh", ": the file is empty"),
    ("truncated_hierarchy.bvh", ":74: the file ends too early"),
    (
        "truncated_mid_frame.bvh",
        ":192: a frame line has 49 values",
    ),
    (
        "too_few_values.bvh",
        ":190: a frame line has 93 values; the hierarchy's channels expect 96",
    ),
    ("too_many_values.bvh", ":190: a frame line has 99 values"),
    (
        "frames_larger_than_data.bvh",
        ":186: `Frames:` declares 50 frames but the file has 5",
    ),
    (
        "frames_smaller_than_data.bvh",
        ":186: `Frames:` declares 2 frames but the file has 5",
    ),
    (
        "frames_negative.bvh",
        ":186: expected a frame count (a whole number >= 0)",
    ),
    ("frames_absurd.bvh", ":186: expected a frame count"),
    ("frame_time_zero.bvh", ":187: `Frame Time:` is 0e0"),
    (
        "frame_time_negative.bvh",
        ":187: `Frame Time:` is -8.3333e-3",
    ),
    ("frame_time_absurd.bvh", ":187: `Frame Time:` is 1e300"),
    ("nan_value.bvh", ":189: `nan` is not a finite number"),
    ("inf_value.bvh", ":189: `inf` is not a finite number"),
    ("huge_value.bvh", ":189: `1e400` is not a finite number"),
    ("unknown_channel.bvh", ":9: unknown channel `Wrotation`"),
    (
        "unbalanced_braces_open.bvh",
        ":185: expected `}` to close `Hips` (opened on line 2)",
    ),
    ("unbalanced_braces_close.bvh", ":185: unbalanced braces"),
    ("nine_channels.bvh", ":9: a joint has 9 channels; at most 6"),
    (
        "duplicate_joint_names.bvh",
        ":39: joint name `LeftUpLeg` is already used on line 10",
    ),
    (
        "binary_garbage.bvh",
        ":1: the text is not valid UTF-8 (it holds NUL bytes",
    ),
    (
        "utf16.bvh",
        ":1: the text is not valid UTF-8 (it looks like UTF-16",
    ),
    (
        "latin1_name.bvh",
        ":10: the text is not valid UTF-8 (Latin-1",
    ),
    (
        "no_motion_section.bvh",
        ":184: the file ends too early (truncated?): expected ROOT or MOTION",
    ),
    (
        "nonhuman_quadruped.bvh",
        ": cannot analyse as a humanoid: more than five limb-like branches",
    ),
    (
        "nonhuman_hand_only.bvh",
        ": cannot analyse as a humanoid: the limbs taken for legs do not hang opposite the spine",
    ),
    (
        "nonhuman_head_only.bvh",
        ": cannot analyse as a humanoid: the skeleton has 4 end point(s)",
    ),
    (
        "nonhuman_single_chain.bvh",
        ": cannot analyse as a humanoid: the skeleton has 1 end point(s)",
    ),
    (
        "nonhuman_no_hub.bvh",
        ": cannot analyse as a humanoid: the skeleton has 2 end point(s)",
    ),
    (
        "odd_all_zero_offsets.bvh",
        ": cannot analyse as a humanoid: every bone has zero length",
    ),
];

/// Inputs too large to commit, and the file-system oddities, made in `dir`.
fn made_here(dir: &Path) -> Vec<(PathBuf, String)> {
    let mut v = Vec::new();
    // 10,000-deep nesting.
    let mut s = String::from(
        "HIERARCHY\nROOT r\n{\nOFFSET 0 0 0\nCHANNELS 3 Xrotation Yrotation Zrotation\n",
    );
    for i in 0..10_000 {
        s += &format!("JOINT j{i}\n{{\nOFFSET 0 1 0\n");
    }
    s += &"}\n".repeat(10_000);
    s += "}\nMOTION\nFrames: 0\nFrame Time: 0.01\n";
    let deep = dir.join("deep_nesting.bvh");
    std::fs::write(&deep, s).unwrap();
    v.push((
        deep,
        ":3004: the hierarchy is nested deeper than 1000 levels".to_string(),
    ));
    // A 1 MB joint name.
    let name = "n".repeat(1 << 20);
    let long = dir.join("long_name.bvh");
    std::fs::write(
        &long,
        format!(
            "HIERARCHY\nROOT {name}\n{{\nOFFSET 0 0 0\n}}\nMOTION\nFrames: 0\nFrame Time: 0.01\n"
        ),
    )
    .unwrap();
    v.push((
        long,
        ":2: a joint name is 1048576 bytes long; at most 1024".to_string(),
    ));
    // A folder named like a BVH file.
    let folder = dir.join("folder.bvh");
    std::fs::create_dir(&folder).unwrap();
    v.push((
        folder,
        ": cannot read: it is a directory, not a BVH file".to_string(),
    ));
    // A file that cannot be read (a link to nothing).
    let dangling = dir.join("dangling.bvh");
    std::os::unix::fs::symlink(dir.join("nothing-here"), &dangling).unwrap();
    v.push((
        dangling,
        ": cannot read: No such file or directory".to_string(),
    ));
    v
}

fn all_cases(dir: &Path) -> Vec<(PathBuf, String)> {
    let mut v: Vec<(PathBuf, String)> = EXPECTED
        .iter()
        .map(|(f, e)| (data("bad").join(f), e.to_string()))
        .collect();
    v.extend(made_here(dir));
    v
}

/// One error line on stderr naming `file`, with `want` after the name.
fn check_one_line(
    what: &str,
    file: &Path,
    want: &str,
    out: &std::process::Output,
) -> Result<(), String> {
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| !l.trim().is_empty()).collect();
    let name = file.display().to_string();
    let ok = out.status.code() == Some(1)
        && lines.len() == 1
        && lines[0].contains(&format!("{name}{want}"))
        && !err.contains("panicked");
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{what} {}: exit {:?}, stderr:\n{}\n(want one line with `{name}{want}`)",
            file.display(),
            out.status.code(),
            err.chars().take(600).collect::<String>()
        ))
    }
}

#[test]
fn every_bad_file_gives_one_clear_line_from_every_command() {
    let dir = tempfile::tempdir().unwrap();
    let good = data("cmu_12_01_walk.bvh");
    let store = dir.path().join("store.redb");
    posedb()
        .args(["ingest", good.to_str().unwrap(), "--db"])
        .arg(&store)
        .assert()
        .success();
    let mut failures = Vec::new();
    for (file, want) in all_cases(dir.path()) {
        let f = file.to_str().unwrap();
        let runs: [(&str, Vec<&str>); 4] = [
            ("skeleton", vec!["skeleton", f]),
            (
                "compare (first)",
                vec!["compare", f, good.to_str().unwrap()],
            ),
            (
                "compare (second)",
                vec!["compare", good.to_str().unwrap(), f],
            ),
            ("query", vec!["query", f, "--db", store.to_str().unwrap()]),
        ];
        for (what, args) in runs {
            let out = posedb().args(&args).output().unwrap();
            if let Err(e) = check_one_line(what, &file, &want, &out) {
                failures.push(e);
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n\n"));
}

#[test]
fn ingest_stores_the_good_file_names_each_bad_one_and_exits_3() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    std::fs::create_dir(&lib).unwrap();
    for (f, _) in EXPECTED {
        std::fs::copy(data("bad").join(f), lib.join(f)).unwrap();
    }
    std::fs::copy(data("bad/good_walk_5_frames.bvh"), lib.join("good.bvh")).unwrap();
    let made = made_here(&lib);
    // A symlink loop inside the folder.
    std::os::unix::fs::symlink(&lib, lib.join("loop")).unwrap();
    let store = dir.path().join("store.redb");
    let out = posedb()
        .args(["ingest", lib.to_str().unwrap(), "--json", "--db"])
        .arg(&store)
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let skipped: Vec<String> = report["skipped"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["reason"].as_str().unwrap().to_string())
        .collect();
    let mut missing = Vec::new();
    for (f, want) in EXPECTED {
        if !skipped.iter().any(|r| r.contains(f) && r.contains(want)) {
            missing.push(format!("{f}: {want}"));
        }
    }
    // A folder named `folder.bvh` is walked like any folder, not a file.
    for (p, want) in made.iter().filter(|(p, _)| !p.ends_with("folder.bvh")) {
        let f = p.file_name().unwrap().to_string_lossy();
        if !skipped
            .iter()
            .any(|r| r.contains(&*f) && r.contains(want.as_str()))
        {
            missing.push(format!("{f}: {want}"));
        }
    }
    assert!(
        skipped
            .iter()
            .any(|r| r.contains("lib/loop: a link to a folder already walked")),
        "the symlink loop is not reported: {skipped:#?}"
    );
    assert!(
        missing.is_empty(),
        "not reported as skipped:\n{}\nskipped:\n{}",
        missing.join("\n"),
        skipped.join("\n")
    );
    // The good file is stored, whole.
    let list = posedb()
        .args(["list", "--json", "--db"])
        .arg(&store)
        .output()
        .unwrap();
    let list: serde_json::Value = serde_json::from_slice(&list.stdout).unwrap();
    let clips = list["clips"].as_array().unwrap();
    assert_eq!(clips.len(), 1, "{list}");
    assert_eq!(clips[0]["clip"], "good.bvh");
    assert_eq!(clips[0]["frames"], 5);
}
