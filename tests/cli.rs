//! The command line, end to end, on the shipped fixtures.

mod common;
use common::{data, json, posedb, refused};

use serde_json::Value;

#[test]
fn skeleton_json_lists_every_joint_with_its_group() {
    let f = data("cmu_01_01_3dsmax.bvh");
    let v = json(&["skeleton", f.to_str().unwrap(), "--json"]);
    let joints = v["joints"].as_array().unwrap();
    assert_eq!(joints.len(), 31);
    assert_eq!(joints[0]["parent"], Value::Null);
    assert_eq!(joints[0]["name"], "Hips");
    assert_eq!(v["up_axis"], "+Y");
    let find = |n: &str| joints.iter().find(|j| j["name"] == n).unwrap()["group"].clone();
    assert_eq!(find("LeftKnee"), "left_leg");
    assert_eq!(find("RightElbow"), "right_arm");
    assert_eq!(find("Head"), "head");
    assert_eq!(find("Hips"), "spine");
    let groups = v["groups"].as_object().unwrap();
    let total: usize = groups.values().map(|g| g.as_array().unwrap().len()).sum();
    assert_eq!(total, 31);
    assert!(v["size"].as_f64().unwrap() > 20.0);
}

#[test]
fn a_missing_file_is_one_line_naming_it_with_the_cause_once() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nowhere.bvh");
    let err = common::refused(&["skeleton", missing.to_str().unwrap()]);
    let line = err.trim_end();
    assert!(!line.contains('\n'), "{err}");
    assert!(line.contains("nowhere.bvh: cannot read"), "{err}");
    // The OS's reason, said once (it was repeated as the error's source).
    assert_eq!(line.matches("(os error 2)").count(), 1, "{err}");
}

#[test]
fn skeleton_text_shows_the_tree() {
    let f = data("fair_dab_zup.bvh");
    let out = posedb()
        .args(["skeleton", f.to_str().unwrap()])
        .output()
        .unwrap();
    let s = String::from_utf8(out.stdout).unwrap();
    assert!(s.contains("up axis: +Z"), "{s}");
    assert!(
        s.lines()
            .any(|l| l.trim_start().starts_with("LeftUpLeg") && l.ends_with("left_leg")),
        "{s}"
    );
}

#[test]
fn skeleton_shows_the_landmarks_the_cue_and_the_ignored_branches() {
    let f = data("cmu_01_01_cgspeed.bvh");
    let v = json(&["skeleton", f.to_str().unwrap(), "--json"]);
    let l = &v["landmarks"];
    assert_eq!(l["left_leg"]["hip"], serde_json::json!(["LeftUpLeg"]));
    assert_eq!(l["left_leg"]["knee"], serde_json::json!(["LeftLeg"]));
    assert_eq!(l["right_arm"]["shoulder"], serde_json::json!(["RightArm"]));
    assert_eq!(l["right_arm"]["wrist"], serde_json::json!(["RightHand"]));
    assert_eq!(l["head"]["skull"], serde_json::json!(["Head"]));
    assert_eq!(v["side_cue"], "knees");
    assert_eq!(v["names_agree"], true);
    assert!(v["side_agreement"]["legs"].as_f64().unwrap() > 0.9);
    assert_eq!(v["ignored"], serde_json::json!([]));
    // Asked to leave the left fingers out: reported, and not in any group.
    let v = json(&[
        "skeleton",
        f.to_str().unwrap(),
        "--ignore-joints",
        "L*Fing*,LThumb",
        "--json",
    ]);
    let ignored = v["ignored"].as_array().unwrap();
    let names: Vec<&str> = ignored
        .iter()
        .map(|x| x["joint"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["LeftFingerBase", "LThumb"], "{ignored:?}");
    assert!(ignored.iter().all(|x| x["why"] == "ignored by request"));
    let left_arm: Vec<&str> = v["groups"]["left_arm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_str().unwrap())
        .collect();
    assert!(
        !left_arm.contains(&"LFingers") && left_arm.contains(&"LeftHand"),
        "{left_arm:?}"
    );
    assert_eq!(
        v["landmarks"]["left_arm"]["wrist"],
        serde_json::json!(["LeftHand"])
    );
    // The text says the same.
    let out = posedb()
        .args(["skeleton", f.to_str().unwrap(), "--ignore-joints", "LThumb"])
        .output()
        .unwrap();
    let s = String::from_utf8(out.stdout).unwrap();
    assert!(
        s.contains("left/right from: knees") && s.contains("the joint names agree"),
        "{s}"
    );
    assert!(
        s.contains("left_leg   hip LeftUpLeg; knee LeftLeg; ankle LeftFoot"),
        "{s}"
    );
    assert!(
        s.contains("LThumb (to LThumb End") && s.contains("ignored by request"),
        "{s}"
    );
}

#[test]
fn a_file_ingested_with_other_ignored_joints_is_analysed_again() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("p.redb");
    let (f, db) = (data("cmu_12_01_walk.bvh"), db.to_str().unwrap().to_owned());
    let ingest = |extra: &[&str]| {
        let mut args = vec!["ingest", f.to_str().unwrap(), "--db", &db, "--json"];
        args.extend_from_slice(extra);
        json(&args)
    };
    assert_eq!(ingest(&[])["added"], 1);
    assert_eq!(ingest(&[])["unchanged"], 1);
    assert_eq!(ingest(&["--ignore-joints", "*Thumb*"])["replaced"], 1);
    assert_eq!(ingest(&["--ignore-joints", "*Thumb*"])["unchanged"], 1);
    assert_eq!(ingest(&[])["replaced"], 1);
}

/// The summary line counts clips added and replaced but files found and
/// unchanged: it says which (a file of several takes adds several clips).
#[test]
fn the_ingest_summary_names_what_it_counts() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("p.redb");
    let src = dir.path().join("in");
    std::fs::create_dir(&src).unwrap();
    for f in ["cmu_12_01_walk.bvh", "fair_dab_zup.bvh"] {
        std::fs::copy(data(f), src.join(f)).unwrap();
    }
    std::fs::write(src.join("broken.bvh"), "HIERARCHY\nROOT Hips\n").unwrap();
    let summary = || {
        let out = posedb()
            .args([
                "ingest",
                src.to_str().unwrap(),
                "--db",
                db.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let text = String::from_utf8(out.stdout).unwrap();
        text.lines().next().unwrap_or_default().to_owned()
    };
    assert_eq!(
        summary(),
        "3 files: 2 clips added, 0 replaced, 0 files unchanged, 1 skipped"
    );
    assert_eq!(
        summary(),
        "3 files: 0 clips added, 0 replaced, 2 files unchanged, 1 skipped"
    );
}

#[test]
fn compare_one_pair_across_skeletons() {
    // The same capture (CMU 01_01) in two skeletons: cgspeed line k is
    // 3dsMax line k - 1.
    let (a, b) = (data("cmu_01_01_cgspeed.bvh"), data("cmu_01_01_3dsmax.bvh"));
    let v = json(&[
        "compare",
        a.to_str().unwrap(),
        b.to_str().unwrap(),
        "--frame-a",
        "200",
        "--frame-b",
        "199",
        "--json",
    ]);
    let d = v["distance"].as_f64().unwrap();
    let s = v["similarity"].as_f64().unwrap();
    // Closer than 1 in 10,000 random pairs of poses of different clips
    // (the similarity table's first quantiles, descriptor version 3).
    assert!(d < 0.04, "{d}");
    assert!(s > 0.9999 && s <= 1.0, "{s}");
    assert!(v["yaw_degrees"].is_number());
    let groups = v["groups"].as_object().unwrap();
    assert_eq!(groups.len(), 6);
    // Thigh, shank and foot.
    assert_eq!(groups["left_leg"]["points"], 3);
}

#[test]
fn compare_scan_ranks_the_true_frame_first() {
    let (a, b) = (data("cmu_01_01_cgspeed.bvh"), data("cmu_01_01_3dsmax.bvh"));
    for (fa, truth) in [(100, 99), (250, 249), (330, 329)] {
        let v = json(&[
            "compare",
            a.to_str().unwrap(),
            b.to_str().unwrap(),
            "--frame-a",
            &fa.to_string(),
            "--k",
            "3",
            "--json",
        ]);
        let m = v["matches"].as_array().unwrap();
        assert_eq!(m.len(), 3);
        let best = m[0]["frame"].as_i64().unwrap();
        assert!(
            (best - truth).abs() <= 1,
            "frame {fa}: best {best}, truth {truth}"
        );
        assert!(m[0]["distance"].as_f64().unwrap() <= m[1]["distance"].as_f64().unwrap());
    }
}

#[test]
fn options_are_validated() {
    let (a, b) = (data("cmu_01_01_cgspeed.bvh"), data("cmu_01_01_3dsmax.bvh"));
    let (a, b) = (a.to_str().unwrap(), b.to_str().unwrap());
    // A bad value is bad usage: exit 2, one line.
    let out = posedb()
        .args(["compare", a, b, "--weights", "tail=2"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("not a group") && err.lines().count() == 1,
        "{err}"
    );
    for (args, needle) in [
        (
            vec!["compare", a, b, "--frame-a", "100000"],
            "frame 100000 does not exist",
        ),
        (vec!["compare", a, b, "--k", "0"], "--k must be at least 1"),
    ] {
        let err = refused(&args);
        assert!(err.contains(needle), "{args:?}: {err}");
        assert_eq!(err.lines().count(), 1, "one line: {err}");
    }
    let out = posedb()
        .args(["compare", a, b, "--align", "sideways"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn bad_files_give_one_clear_line_and_exit_1() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("bad.bvh");
    std::fs::write(&bad, "HIERARCHY\nROOT a\n{\n OFFSET 0 0\n}\n").unwrap();
    let err = refused(&["skeleton", bad.to_str().unwrap()]);
    assert!(
        err.contains("bad.bvh:4:") && err.contains("3 numbers after OFFSET"),
        "{err}"
    );
    // Not a humanoid.
    let tiny = data("rotation_first_root.bvh");
    let err = refused(&["skeleton", tiny.to_str().unwrap()]);
    assert!(err.contains("cannot analyse as a humanoid"), "{err}");
    // Missing file.
    assert!(
        refused(&["skeleton", "/nonexistent/x.bvh"]).contains("/nonexistent/x.bvh: cannot read")
    );
}

#[test]
fn export_writes_the_frames_around_a_match_value_for_value() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("walk.bvh");
    std::fs::copy(data("cmu_12_01_walk.bvh"), &src).unwrap();
    let db = dir.path().join("s.redb");
    let dbs = db.to_str().unwrap();
    posedb()
        .args(["ingest", src.to_str().unwrap(), "--db", dbs])
        .assert()
        .success();
    let out = dir.path().join("cut.bvh");
    let v = json(&[
        "export",
        "walk.bvh",
        "--frame",
        "100",
        "--before",
        "0.25",
        "--after",
        "0.5",
        "-o",
        out.to_str().unwrap(),
        "--db",
        dbs,
        "--json",
    ]);
    // 120 fps: 30 frames before, 60 after.
    assert_eq!(v["first_frame"], 70);
    assert_eq!(v["frames"], 91);
    let original = posedb::format::bvh::read_file(&src).unwrap();
    let cut = posedb::format::bvh::read_file(&out).unwrap();
    assert_eq!(cut.hierarchy, original.hierarchy);
    assert_eq!(cut.motion.frame_time, original.motion.frame_time);
    for f in 0..91 {
        assert_eq!(
            cut.motion.frame(f),
            original.motion.frame(70 + f),
            "frame {f}"
        );
    }
    // Another reader takes it too.
    let other = bvh_anim::from_bytes(&std::fs::read(&out).unwrap()[..]).unwrap();
    assert_eq!(other.frames().len(), 91);
    // Near the ends the excerpt is cut short, not refused.
    let v = json(&[
        "export",
        "walk.bvh",
        "--frame",
        "2",
        "--before",
        "1",
        "-o",
        out.to_str().unwrap(),
        "--db",
        dbs,
        "--json",
    ]);
    assert_eq!(
        (v["first_frame"].as_u64(), v["frames"].as_u64()),
        (Some(0), Some(3))
    );
    // A source changed since ingest is refused, naming the file.
    let mut text = std::fs::read_to_string(&src).unwrap();
    text.push('\n');
    std::fs::write(&src, text).unwrap();
    let err = refused(&[
        "export",
        "walk.bvh",
        "-o",
        out.to_str().unwrap(),
        "--db",
        dbs,
    ]);
    assert!(err.contains("walk.bvh: the file changed since"), "{err}");
    // An unknown clip.
    let err = refused(&[
        "export",
        "nope.bvh",
        "-o",
        out.to_str().unwrap(),
        "--db",
        dbs,
    ]);
    assert!(err.contains("no clip named `nope.bvh`"), "{err}");
}

#[test]
fn completions_are_printed_for_each_shell() {
    for shell in ["bash", "zsh", "fish"] {
        let out = posedb().args(["completions", shell]).output().unwrap();
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains("posedb") && text.contains("ingest"),
            "{shell}"
        );
    }
}

#[test]
fn query_render_draws_the_query_beside_each_match() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.redb");
    let dbs = db.to_str().unwrap();
    for f in ["cmu_01_01_cgspeed.bvh", "cmu_01_01_3dsmax.bvh"] {
        posedb()
            .args(["ingest", data(f).to_str().unwrap(), "--db", dbs])
            .assert()
            .success();
    }
    let svg = dir.path().join("m.svg");
    posedb()
        .args([
            "query",
            data("cmu_01_01_cgspeed.bvh").to_str().unwrap(),
            "--frame",
            "200",
            "--k",
            "3",
            "--db",
            dbs,
            "--render",
        ])
        .arg(&svg)
        .assert()
        .success();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"));
    // Query plus 3 matches, six groups each.
    assert_eq!(text.matches("<polyline").count(), 4 * 6);
    assert!(text.contains("1. cmu_01_01_cgspeed.bvh") && text.contains("2. cmu_01_01_3dsmax.bvh"));
    assert!(text.contains("frame 199"));
    let single = dir.path().join("one.svg");
    posedb()
        .args([
            "render",
            data("fair_dab_zup.bvh").to_str().unwrap(),
            "--frame",
            "40",
            "-o",
        ])
        .arg(&single)
        .assert()
        .success();
    assert_eq!(
        std::fs::read_to_string(&single)
            .unwrap()
            .matches("<polyline")
            .count(),
        6
    );
}

#[test]
fn query_frames_searches_each_frame_against_one_open_store() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.redb");
    let dbs = db.to_str().unwrap();
    let file = data("cmu_01_01_3dsmax.bvh");
    let f = file.to_str().unwrap();
    posedb().args(["ingest", f, "--db", dbs]).assert().success();
    let v = json(&[
        "query",
        f,
        "--frames",
        "10..300:70",
        "--k",
        "3",
        "--db",
        dbs,
        "--json",
    ]);
    let qs = v["queries"].as_array().unwrap();
    let frames: Vec<u64> = qs.iter().map(|q| q["frame"].as_u64().unwrap()).collect();
    assert_eq!(frames, vec![10, 80, 150, 220, 290]);
    for q in qs {
        // Each stored frame finds itself first.
        assert_eq!(q["matches"][0]["frame"], q["frame"]);
        assert_eq!(q["matches"].as_array().unwrap().len(), 3);
    }
    let v = json(&[
        "query", f, "--frames", "5,7", "--k", "1", "--db", dbs, "--json",
    ]);
    assert_eq!(v["queries"].as_array().unwrap().len(), 2);
    // A range is clamped to the clip (360 frames): B excluded.
    let v = json(&[
        "query",
        f,
        "--frames",
        "350..9999:5",
        "--k",
        "1",
        "--db",
        dbs,
        "--json",
    ]);
    let frames: Vec<u64> = v["queries"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| q["frame"].as_u64().unwrap())
        .collect();
    assert_eq!(frames, [350, 355]);
    for (spec, want) in [
        ("10,9999", "frame 9999 does not exist"),
        ("0..10:0", "the step must be at least 1"),
        ("a..b", "`a` is not a frame number"),
    ] {
        assert!(
            refused(&["query", f, "--frames", spec, "--db", dbs]).contains(want),
            "{spec}"
        );
    }
}

#[test]
fn asf_amc_pairs_are_ingested_and_queried_like_bvh_files() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.redb");
    let dbs = db.to_str().unwrap();
    let v = json(&[
        "ingest",
        data("asfamc").to_str().unwrap(),
        "--db",
        dbs,
        "--json",
    ]);
    assert_eq!(v["added"], 1, "{v}");
    assert_eq!(v["frames"], 120);
    let amc = data("asfamc/01_01.amc");
    let s = json(&["skeleton", amc.to_str().unwrap(), "--json"]);
    assert_eq!(s["frames"], 120);
    assert_eq!(s["groups"]["left_leg"][1], "lfemur");
    // The AMC is queried as a file too, and the BVH of the same capture
    // (cgspeed export: AMC frame k is its line k + 1) finds the same frame.
    let q = json(&[
        "query",
        amc.to_str().unwrap(),
        "--frame",
        "60",
        "--k",
        "1",
        "--db",
        dbs,
        "--json",
    ]);
    assert_eq!(q["matches"][0]["clip"], "01_01.amc");
    assert_eq!(q["matches"][0]["frame"], 60);
    let q = json(&[
        "query",
        data("cmu_01_01_cgspeed.bvh").to_str().unwrap(),
        "--frame",
        "61",
        "--k",
        "1",
        "--db",
        dbs,
        "--json",
    ]);
    assert_eq!(q["matches"][0]["frame"], 60, "{q}");
    assert!(q["matches"][0]["distance"].as_f64().unwrap() < 0.04, "{q}");
    // Without its ASF, an AMC is a clear error.
    let lone = dir.path().join("lone");
    std::fs::create_dir(&lone).unwrap();
    std::fs::copy(&amc, lone.join("02_01.amc")).unwrap();
    assert!(
        refused(&["skeleton", lone.join("02_01.amc").to_str().unwrap()])
            .contains("cannot find its skeleton: expected `02.asf`")
    );
}

#[test]
fn quiet_and_verbose_change_only_the_talk() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.redb");
    let dbs = db.to_str().unwrap();
    let f = data("cmu_12_01_walk.bvh");
    let fs = f.to_str().unwrap();
    let out = posedb()
        .args(["ingest", fs, "--db", dbs, "--verbose"])
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("cmu_12_01_walk.bvh: added (240 frames)")
    );
    let quiet = posedb()
        .args(["query", fs, "--frame", "9", "--k", "2", "--db", dbs, "-q"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&quiet.stdout);
    assert_eq!(text.lines().count(), 3, "{text}");
    assert!(!text.contains(" ms"));
    let loud = posedb()
        .args(["query", fs, "--frame", "9", "--k", "2", "--db", dbs, "-v"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&loud.stdout);
    assert!(text.contains(" ms") && text.contains("scanned"), "{text}");
    let both = posedb()
        .args(["query", fs, "--db", dbs, "-q", "-v"])
        .output()
        .unwrap();
    assert_eq!(both.status.code(), Some(2));
}

#[test]
fn pictures_must_be_named_svg() {
    let dir = tempfile::tempdir().unwrap();
    let png = dir.path().join("x.png");
    let err = refused(&[
        "render",
        data("fair_dab_zup.bvh").to_str().unwrap(),
        "-o",
        png.to_str().unwrap(),
    ]);
    assert!(err.contains("pictures are written as SVG"));
    assert!(!png.exists());
}

#[test]
fn query_filters_keep_what_they_say() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.redb");
    let db = db.to_str().unwrap();
    let files: Vec<std::path::PathBuf> = [
        "cmu_01_01_3dsmax.bvh",
        "cmu_01_01_cgspeed.bvh",
        "cmu_12_01_walk.bvh",
        "fair_dab_zup.bvh",
        "asf_dance.bvh",
    ]
    .iter()
    .map(|n| data(n))
    .collect();
    common::ingest_quietly(db, &files.iter().map(|f| f.as_path()).collect::<Vec<_>>());
    let q = data("cmu_01_01_cgspeed.bvh");
    let q = q.to_str().unwrap();
    let matches = |extra: &[&str]| -> Vec<Value> {
        let mut a = vec![
            "query", q, "--frame", "200", "--k", "6", "--db", db, "--json",
        ];
        a.extend_from_slice(extra);
        json(&a)["matches"].as_array().unwrap().clone()
    };
    let clip = |m: &Value| m["clip"].as_str().unwrap().to_string();
    // Unfiltered, the query's own file comes first.
    assert_eq!(clip(&matches(&[])[0]), "cmu_01_01_cgspeed.bvh");
    let m = matches(&["--exclude-self"]);
    assert!(
        m.iter().all(|x| clip(x) != "cmu_01_01_cgspeed.bvh"),
        "{m:?}"
    );
    // Per-group distances of each match: six groups, the largest at least
    // the whole pose's distance (a weighted mean of them).
    let g = m[0]["groups"].as_object().unwrap();
    assert_eq!(g.len(), 6);
    let most = g.values().map(|v| v.as_f64().unwrap()).fold(0.0, f64::max);
    assert!(most >= m[0]["distance"].as_f64().unwrap() - 1e-6, "{g:?}");
    assert_eq!(
        (clip(&m[0]).as_str(), m[0]["frame"].as_u64()),
        ("cmu_01_01_3dsmax.bvh", Some(199))
    );
    let m = matches(&["--per-clip", "1"]);
    let mut names: Vec<String> = m.iter().map(clip).collect();
    names.sort();
    names.dedup();
    assert_eq!(names.len(), m.len(), "{m:?}");
    let m = matches(&["--clips", "cmu_12*", "--clips", "fair*"]);
    assert!(!m.is_empty());
    assert!(
        m.iter()
            .all(|x| clip(x) == "cmu_12_01_walk.bvh" || clip(x) == "fair_dab_zup.bvh"),
        "{m:?}"
    );
    let m = matches(&["--min-similarity", "0.95"]);
    assert!(!m.is_empty() && m.len() < 6, "{m:?}");
    assert!(m.iter().all(|x| x["similarity"].as_f64().unwrap() >= 0.95));
    // A stored frame as the query, without its file.
    let v = json(&[
        "query",
        "--clip",
        "cmu_01_01_3dsmax.bvh",
        "--frame",
        "199",
        "--exclude-self",
        "--db",
        db,
        "--json",
    ]);
    let first = &v["matches"][0];
    assert_eq!(
        (clip(first).as_str(), first["frame"].as_u64()),
        ("cmu_01_01_cgspeed.bvh", Some(200))
    );
    // Bad values are usage errors.
    let out = posedb()
        .args(["query", q, "--db", db, "--min-similarity", "1.5"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn identical_content_is_stored_once_and_gone_sources_are_pruned() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    std::fs::create_dir_all(lib.join("sub")).unwrap();
    std::fs::copy(data("cmu_12_01_walk.bvh"), lib.join("walk.bvh")).unwrap();
    std::fs::copy(data("cmu_12_01_walk.bvh"), lib.join("sub/walk_copy.bvh")).unwrap();
    std::fs::copy(data("fair_dab_zup.bvh"), lib.join("dab.bvh")).unwrap();
    let db = dir.path().join("s.redb");
    let db = db.to_str().unwrap();
    let out = posedb()
        .args(["ingest", lib.to_str().unwrap(), "--db", db, "--json"])
        .output()
        .unwrap();
    let v: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["added"], 2, "{v}");
    let reasons: Vec<&str> = v["skipped"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["reason"].as_str().unwrap())
        .collect();
    assert_eq!(reasons.len(), 1, "{reasons:?}");
    assert!(reasons[0].contains("same content as"), "{reasons:?}");
    // Remove by source path (the store is compacted: it does not grow).
    let size = || std::fs::metadata(dir.path().join("s.redb")).unwrap().len();
    let before = size();
    let dab = lib.join("dab.bvh");
    let v = json(&["remove", dab.to_str().unwrap(), "--db", db, "--json"]);
    assert_eq!(v["removed"], dab.to_str().unwrap());
    assert!(size() <= before, "{} > {before}", size());
    assert_eq!(
        json(&["list", "--db", db, "--json"])["clips"]
            .as_array()
            .unwrap()
            .len(),
        1
    );
    // A source changed, then gone (whichever copy of the walk was stored:
    // the files are read in parallel).
    let listed = json(&["list", "--db", db, "--json"]);
    let stored = &listed["clips"][0];
    let walk = std::path::PathBuf::from(stored["source"].as_str().unwrap());
    let walk_name = stored["clip"].as_str().unwrap().to_string();
    let mut text = std::fs::read_to_string(&walk).unwrap();
    text.push('\n');
    std::fs::write(&walk, &text).unwrap();
    let v = json(&["prune", "--db", db, "--json"]);
    assert_eq!(
        (
            v["removed"].as_array().unwrap().len(),
            v["changed"].as_array().unwrap().len()
        ),
        (0, 1),
        "{v}"
    );
    std::fs::remove_file(&walk).unwrap();
    let v = json(&["prune", "--db", db, "--json"]);
    assert_eq!(v["removed"], serde_json::json!([walk_name]), "{v}");
    assert!(
        json(&["list", "--db", db, "--json"])["clips"]
            .as_array()
            .unwrap()
            .is_empty()
    );
}

#[test]
fn ingest_of_a_folder_without_motion_files_fails_and_creates_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("nothing");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("notes.txt"), "not motion").unwrap();
    let db = dir.path().join("s.redb");
    let e = refused(&[
        "ingest",
        empty.to_str().unwrap(),
        "--db",
        db.to_str().unwrap(),
    ]);
    assert!(e.contains("no motion file"), "{e}");
    assert!(!db.exists());
}

#[test]
fn query_positions_takes_keypoints_from_a_json_file() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.redb");
    let db = db.to_str().unwrap();
    let max = data("cmu_01_01_3dsmax.bvh");
    let walk = data("cmu_12_01_walk.bvh");
    common::ingest_quietly(db, &[&max, &walk]);
    // Frame 120 of the 3dsMax file as keypoints: joints, parents, positions.
    let clip = posedb::clip::Clip::open(&max).unwrap();
    let h = &clip.bvh.hierarchy;
    let joints: Vec<usize> = h.joints().map(|(i, _)| i).collect();
    let p = clip.positions(120);
    let v = serde_json::json!({
        "joints": joints.iter().map(|&i| h.nodes[i].name.clone()).collect::<Vec<_>>(),
        "parents": joints.iter().map(|&i| h.nodes[i].parent.and_then(|q| joints.iter().position(|&j| j == q))).collect::<Vec<_>>(),
        "positions": joints.iter().map(|&i| p[i].to_array()).collect::<Vec<_>>(),
    });
    let file = dir.path().join("pose.json");
    std::fs::write(&file, v.to_string()).unwrap();
    let out = json(&[
        "query",
        "--positions",
        file.to_str().unwrap(),
        "--db",
        db,
        "--k",
        "3",
        "--json",
    ]);
    let first = &out["matches"][0];
    assert_eq!(
        (first["clip"].as_str(), first["frame"].as_u64()),
        (Some("cmu_01_01_3dsmax.bvh"), Some(120))
    );
    // A file that is not such JSON: one clear line.
    std::fs::write(&file, "{\"parents\": 3}").unwrap();
    let e = refused(&["query", "--positions", file.to_str().unwrap(), "--db", db]);
    assert!(e.contains("pose.json") && e.contains("expected"), "{e}");
}

#[test]
fn query_render_overlay_draws_the_query_in_grey_under_each_match() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.redb");
    let db = db.to_str().unwrap();
    let a = data("cmu_01_01_3dsmax.bvh");
    common::ingest_quietly(db, &[&a]);
    let q = data("cmu_01_01_cgspeed.bvh");
    let svg = dir.path().join("m.svg");
    let args = |overlay: bool| {
        let mut v = vec![
            "query".to_string(),
            q.to_str().unwrap().into(),
            "--frame".into(),
            "200".into(),
            "--k".into(),
            "7".into(),
            "--db".into(),
            db.into(),
            "--render".into(),
            svg.to_str().unwrap().into(),
        ];
        if overlay {
            v.push("--overlay".into());
        }
        v
    };
    assert!(posedb().args(args(true)).output().unwrap().status.success());
    let s = std::fs::read_to_string(&svg).unwrap();
    // 8 panels (query and 7 matches) in two rows of at most 5.
    assert_eq!(s.matches(r#"<g class="panel""#).count(), 8);
    assert!(s.contains(r#"height="686""#), "two rows");
    assert_eq!(
        s.matches("#c8c8c8").count(),
        7 * 6,
        "the query's 6 strokes under each match"
    );
    assert!(
        posedb()
            .args(args(false))
            .output()
            .unwrap()
            .status
            .success()
    );
    let s = std::fs::read_to_string(&svg).unwrap();
    assert!(!s.contains("#c8c8c8"));
    // --overlay without --render is bad usage.
    let out = posedb()
        .args(["query", q.to_str().unwrap(), "--db", db, "--overlay"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn motion_render_draws_each_stretch_moving() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("s.redb");
    let db = db.to_str().unwrap();
    let a = data("cmu_01_01_3dsmax.bvh");
    common::ingest_quietly(db, &[&a]);
    let q = data("cmu_01_01_cgspeed.bvh");
    let svg = dir.path().join("m.svg");
    let out = posedb()
        .args([
            "query",
            q.to_str().unwrap(),
            "--frames",
            "100..160",
            "--motion",
            "--k",
            "3",
            "--db",
            db,
            "--render",
            svg.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = std::fs::read_to_string(&svg).unwrap();
    let panels = s.matches(r#"<g class="panel""#).count();
    assert!(panels >= 2, "the query and at least one match");
    // Six strokes per panel, each animated, looping over the stretch.
    assert_eq!(s.matches("<animate ").count(), 6 * panels);
    assert!(s.contains(r#"repeatCount="indefinite""#));
    assert!(
        s.contains("frames 100..160"),
        "the query's stretch, B excluded"
    );
}
