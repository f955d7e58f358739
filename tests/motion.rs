//! Motion search: a stretch of a walk finds the walk, not a clip holding the
//! walk's middle pose still (which the pose search alone cannot tell from
//! it), across a renamed, rescaled and turned copy; the indexed motion
//! search returns what the exhaustive one does.

mod common;
use common::{data, json};

use posedb::format::bvh;
use posedb::variants::{Transform, apply};

#[test]
fn a_walk_stretch_finds_the_walk_not_its_middle_pose_held_still() {
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    std::fs::create_dir(&lib).unwrap();
    let walk = bvh::read_file(&data("cmu_12_01_walk.bvh")).unwrap();
    std::fs::copy(data("cmu_12_01_walk.bvh"), lib.join("walk.bvh")).unwrap();
    // The walk's frame 120 held for 200 frames.
    let mut frozen = walk.clone();
    let f = walk.motion.frame(120).to_vec();
    frozen.motion.values = f.iter().copied().cycle().take(f.len() * 200).collect();
    frozen.motion.frame_count = 200;
    std::fs::write(lib.join("held.bvh"), bvh::write::to_string(&frozen)).unwrap();
    let db = dir.path().join("s.redb");
    let dbs = db.to_str().unwrap();
    json(&["ingest", lib.to_str().unwrap(), "--db", dbs, "--json"]);
    // The query: a renamed, rescaled, turned copy of the walk.
    let clip = posedb::Clip::open(&data("cmu_12_01_walk.bvh")).unwrap();
    let up = clip.analysis.up.vec().as_dvec3();
    let mut b = apply(&walk, up, &Transform::Rename).bvh;
    b = apply(&b, up, &Transform::Scale(2.3)).bvh;
    b = apply(
        &b,
        up,
        &Transform::Heading {
            degrees: 70.0,
            shift: [40.0, -10.0],
        },
    )
    .bvh;
    let q = dir.path().join("query.bvh");
    std::fs::write(&q, bvh::write::to_string(&b)).unwrap();
    let qs = q.to_str().unwrap();
    // The pose alone: the held clip (every one of its moments) is as good a
    // match as the walk.
    let pose = json(&[
        "query", qs, "--frame", "120", "--k", "10", "--db", dbs, "--json",
    ]);
    let distance_of = |clip: &str| {
        pose["matches"]
            .as_array()
            .unwrap()
            .iter()
            .find(|m| m["clip"] == clip)
            .unwrap()["distance"]
            .as_f64()
            .unwrap()
    };
    let (d_walk, d_held) = (distance_of("walk.bvh"), distance_of("held.bvh"));
    assert!((d_walk - d_held).abs() < 1e-3, "{pose}");
    // The stretch: the walk first, at the right frame; the held clip far.
    let mut answers = Vec::new();
    for exact in [false, true] {
        let mut args = vec![
            "query", qs, "--frames", "100..141", "--motion", "--k", "3", "--db", dbs, "--json",
        ];
        if exact {
            args.push("--exact");
        }
        let m = json(&args);
        let ms = m["matches"].as_array().unwrap().clone();
        assert_eq!(ms[0]["clip"], "walk.bvh", "{m}");
        assert!((ms[0]["frame"].as_i64().unwrap() - 100).abs() <= 2, "{m}");
        let best = ms[0]["distance"].as_f64().unwrap();
        if let Some(h) = ms.iter().find(|x| x["clip"] == "held.bvh") {
            assert!(h["distance"].as_f64().unwrap() > best + 0.02, "{m}");
        }
        answers.push(ms);
    }
    // Indexed and exhaustive agree.
    assert_eq!(answers[0], answers[1]);
}

/// The library's side of `--motion`: a stretch of a clip sampled by
/// `Stretch::of_clip`, searched, and each match's stored stretch read back
/// by `PoseDb::stretches_of` gives the match's own distance.
#[test]
fn a_match_stretch_read_back_scores_its_reported_distance() {
    use posedb::motion::{Stretch, distance};
    let dir = tempfile::tempdir().unwrap();
    let lib = dir.path().join("lib");
    std::fs::create_dir(&lib).unwrap();
    std::fs::copy(data("cmu_12_01_walk.bvh"), lib.join("walk.bvh")).unwrap();
    let mut db = posedb::PoseDb::open(dir.path().join("s.redb")).unwrap();
    db.ingest(&[lib]).unwrap();
    let clip = posedb::Clip::open(&data("cmu_12_01_walk.bvh")).unwrap();
    assert!(Stretch::of_clip(&clip, 100, 100).is_none());
    assert!(Stretch::of_clip(&clip, 100, clip.frame_count() + 5).is_none());
    let q = Stretch::of_clip(&clip, 100, 141).unwrap();
    assert_eq!(q.poses.len(), posedb::motion::SAMPLES);
    assert!((q.seconds - 41.0 * clip.bvh.motion.frame_time).abs() < 1e-9);
    let opts = posedb::SearchOptions {
        k: 3,
        exact: true,
        ..Default::default()
    };
    let found = db.query_motion(&q, &opts).unwrap();
    assert!(!found.is_empty());
    let stretches = db.stretches_of(&found, q.seconds).unwrap();
    assert_eq!(stretches.len(), found.len());
    for (m, stored) in found.iter().zip(stretches) {
        let stored = stored.expect("stored");
        assert_eq!(stored.len(), q.poses.len());
        let d = distance(&q.poses, &stored);
        assert!((d - m.distance).abs() < 1e-4, "{d} vs {}", m.distance);
    }
}
