//! The rig signature: in a store of everything (the data folder and every
//! retargeted copy), how often a query's best match from another clip is a
//! frame of the same motion on another rig (its partner) and how often a
//! clip of the query's own rig instead. A descriptor that carries the rig
//! ranks its own rig first.

use crate::pairs::Retargeted;
use crate::{Settings, say};
use posedb::advanced::Internals;
use posedb::db::PoseDb;
use posedb::eval::crossrig::Split;
use posedb::eval::{FRAME_TOLERANCE, SAME_POSE};
use posedb::query::{QueryPose, SearchOptions};
use posedb::variants::Rng;
use serde::Serialize;
use std::collections::HashMap;

/// One direction of the measurement.
#[derive(Serialize, Clone, Debug, Default)]
pub struct Way {
    pub queries: usize,
    /// The best other-clip match shows the same motion at the same frame
    /// (+-2) on another rig.
    pub partner_first: f64,
    /// ... is a clip of the query's own rig (same skeleton).
    pub own_rig_first: f64,
    pub other_first: f64,
    /// The queries whose best other-clip match was not the partner (query
    /// clip and frame, the match, its distance and the best partner
    /// frame's distance), at most 20.
    pub misses: Vec<String>,
}

#[derive(Serialize, Clone, Debug, Default)]
pub struct Signature {
    /// Queries from the original files (partner: a retargeted copy).
    pub from_originals: Way,
    /// Queries from the retargeted copies (partner: the original, or
    /// another copy of it).
    pub from_copies: Way,
    /// As `from_copies`, held-out pairs only.
    pub from_copies_held_out: Way,
}

pub fn run(st: &Settings, copies: &[Retargeted]) -> Signature {
    // The store: the data folder and the copies written as BVH.
    let folder = st.work.join("signature");
    let _ = std::fs::remove_dir_all(&folder);
    let lib = folder.join("retargeted");
    std::fs::create_dir_all(&lib).expect("signature folder");
    for r in copies {
        let file = folder.join(&r.name);
        std::fs::write(&file, posedb::format::bvh::write::to_string(&r.copy.bvh))
            .expect("copy written");
    }
    let store = folder.join("everything.redb");
    let mut db = PoseDb::open(&store).expect("store");
    db.ingest(&[st.dir.clone(), lib.clone()]).expect("ingest");
    drop(db);
    let db = PoseDb::open_read_only(&store).expect("store");
    let snap = db.snapshot().expect("snapshot");
    let skeleton_of: HashMap<String, u64> = snap
        .clips()
        .iter()
        .map(|c| (c.record.name.clone(), c.record.skeleton))
        .collect();
    let first_gid: HashMap<String, u64> = snap
        .clips()
        .iter()
        .map(|c| (c.record.name.clone(), c.record.first_gid))
        .collect();
    let weights = posedb::align::direction_weights(&posedb::align::Weights::default());
    // A partner's frame away from the truth that shows the same pose as the
    // partner's frame at the truth (a clip that holds its motion twice).
    let same_pose = |clip: &str, got: usize, truth: usize| -> bool {
        let Some(&g) = first_gid.get(clip) else {
            return false;
        };
        let stored = |f: usize| db.stored_directions(g + f as u64).ok().flatten();
        match (stored(got), stored(truth)) {
            (Some(a), Some(b)) => posedb::align::distance(&a, &b, &weights) <= SAME_POSE,
            _ => false,
        }
    };
    // Clips showing each source's motion (frame for frame): the source and
    // its copies, by stored name.
    let copy_name = |r: &Retargeted| r.name.trim_start_matches("retargeted/").to_string();
    let mut family: HashMap<String, Vec<String>> = HashMap::new();
    for r in copies {
        family
            .entry(r.source.clone())
            .or_default()
            .push(copy_name(r));
    }
    // The same capture in another file of the folder (INDEX.txt's pairs
    // whose frames line up within the tolerance) is a partner too.
    for p in posedb::eval::index_pairs() {
        if ((p.truth)(100) - 100).abs() > FRAME_TOLERANCE {
            continue;
        }
        // Either file of the pair may be a retargeting source.
        for (x, y) in [(p.a, p.b), (p.b, p.a)] {
            if let Some(f) = family.get_mut(x) {
                f.push(y.to_string());
            }
        }
    }
    let opts = SearchOptions {
        k: 10,
        ..SearchOptions::default()
    };
    let per = if st.small { 4 } else { 10 };
    let mut rng = Rng::new(st.seed ^ 0x516);
    let classify =
        |way: &mut Way, query_name: &str, partners: &[String], pose: &QueryPose, frame: usize| {
            let Ok(r) = db.query(pose, &opts) else { return };
            let Some(m) = r.matches.iter().find(|m| m.clip != query_name) else {
                return;
            };
            way.queries += 1;
            let near = (m.frame as i64 - frame as i64).abs() <= FRAME_TOLERANCE;
            let partner = partners.iter().any(|p| p == &m.clip);
            if partner && (near || same_pose(&m.clip, m.frame as usize, frame)) {
                way.partner_first += 1.0;
                return;
            } else if skeleton_of.get(&m.clip) == skeleton_of.get(query_name) {
                way.own_rig_first += 1.0;
            } else {
                way.other_first += 1.0;
            }
            if way.misses.len() < 20 {
                let partner = r
                    .matches
                    .iter()
                    .find(|x| partners.iter().any(|p| p == &x.clip))
                    .map_or("no partner in the top 10".to_string(), |x| {
                        format!("partner {}:{} at {:.4}", x.clip, x.frame, x.distance)
                    });
                way.misses.push(format!(
                    "{query_name}:{frame} -> {}:{} at {:.4}; {partner}",
                    m.clip, m.frame, m.distance
                ));
            }
        };
    let mut sig = Signature::default();
    let mut sources_done: Vec<String> = Vec::new();
    for r in copies {
        let members = &family[&r.source];
        // From the copy: partners are the original and the other copies.
        let mut partners: Vec<String> = members
            .iter()
            .filter(|m| **m != copy_name(r))
            .cloned()
            .collect();
        partners.push(r.source.clone());
        for _ in 0..per {
            let f = (rng.next_u64() % r.copy.frame_count() as u64) as usize;
            let pose = QueryPose::of_frame(&r.copy, f);
            classify(&mut sig.from_copies, &copy_name(r), &partners, &pose, f);
            if r.split == Split::HeldOut {
                classify(
                    &mut sig.from_copies_held_out,
                    &copy_name(r),
                    &partners,
                    &pose,
                    f,
                );
            }
        }
        // From the original (once per source).
        if !sources_done.contains(&r.source) {
            sources_done.push(r.source.clone());
            let Ok(src) = posedb::clip::Clip::open(&st.dir.join(&r.source)) else {
                continue;
            };
            for _ in 0..per * 2 {
                let f = (rng.next_u64() % src.frame_count() as u64) as usize;
                let pose = QueryPose::of_frame(&src, f);
                classify(&mut sig.from_originals, &r.source, members, &pose, f);
            }
        }
    }
    for w in [
        &mut sig.from_originals,
        &mut sig.from_copies,
        &mut sig.from_copies_held_out,
    ] {
        let n = w.queries.max(1) as f64;
        w.partner_first /= n;
        w.own_rig_first /= n;
        w.other_first /= n;
    }
    say!(
        "signature: partner first {:.3} / {:.3}, own rig first {:.3} / {:.3}",
        sig.from_originals.partner_first,
        sig.from_copies.partner_first,
        sig.from_originals.own_rig_first,
        sig.from_copies.own_rig_first
    );
    sig
}
