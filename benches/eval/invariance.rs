//! Invariance: a transformed copy of a frame of a stored clip, queried
//! through a store of the originals; the source frame should come first.
//! Exact transforms of the file (rename, scale, heading, Euler orders,
//! inserted and removed joints, frame rate, noise) and re-rig transforms
//! (the same world pose on a skeleton built another way).

use crate::{Settings, say};
use posedb::clip::Clip;
use posedb::db::PoseDb;
use posedb::descriptor::Form;
use posedb::eval::crossrig::{accessory_transforms, rerig_transforms, rerigged};
use posedb::eval::{
    ByName, Source, compose, hit_tolerance, invariance_transforms, is_hit, quantile,
};
use posedb::query::{QueryPose, SearchOptions};
use posedb::variants::Rng;
use serde::Serialize;
use std::time::Instant;

/// One transform's row.
#[derive(Serialize, Clone, Debug, Default)]
pub struct Row {
    pub name: String,
    /// `transform` (of the file) or `rerig` (of the skeleton).
    pub kind: &'static str,
    pub top1: f64,
    pub top5: f64,
    pub queries: usize,
    /// Copies the analysis refused (counted as misses).
    pub not_analysed: usize,
}

#[derive(Serialize, Clone, Debug, Default)]
pub struct Invariance {
    pub rows: Vec<Row>,
    pub query_ms_median: f64,
}

/// The store of the originals, built once per run.
pub fn originals(st: &Settings) -> PoseDb {
    let store = st.work.join("originals.redb");
    let _ = std::fs::remove_file(&store);
    let _ = std::fs::remove_file(posedb::index::index_path(&store));
    let mut db = PoseDb::open(&store).expect("store opens");
    db.ingest(std::slice::from_ref(&st.dir)).expect("ingest");
    drop(db);
    PoseDb::open_read_only(&store).expect("store")
}

pub fn run(st: &Settings, srcs: &[Source]) -> Invariance {
    let db = originals(st);
    let by_name = ByName::new(srcs);
    let cloud_of = |name: &str, f: usize| by_name.cloud(name, f);
    let mut rng = Rng::new(st.seed);
    let file_rows: Vec<&'static str> = invariance_transforms(&mut rng.clone())
        .iter()
        .map(|t| t.0)
        .collect();
    let rerig_rows: Vec<&'static str> = rerig_transforms(st.seed)
        .iter()
        .chain(&accessory_transforms())
        .map(|t| t.0)
        .collect();
    let mut rows: Vec<Row> = file_rows
        .iter()
        .map(|n| Row {
            name: n.to_string(),
            kind: "transform",
            ..Row::default()
        })
        .chain(rerig_rows.iter().map(|n| Row {
            name: n.to_string(),
            kind: "rerig",
            ..Row::default()
        }))
        .collect();
    let opts = SearchOptions {
        k: 5,
        ..SearchOptions::default()
    };
    let t0 = Instant::now();
    let mut ms = Vec::new();
    let mut score = |row: &mut Row,
                     src: &Source,
                     copy: Result<Clip, String>,
                     map: &dyn Fn(usize) -> usize,
                     rng: &mut Rng| {
        row.queries += 1;
        let copy = match copy {
            Ok(c) if c.frame_count() > 0 => c,
            Ok(_) => {
                row.not_analysed += 1;
                return;
            }
            Err(e) => {
                say!(
                    "{}: the copy of {} does not analyse: {e}",
                    row.name,
                    src.name
                );
                row.not_analysed += 1;
                return;
            }
        };
        let vf = (rng.next_u64() % copy.frame_count() as u64) as usize;
        let truth_frame = map(vf);
        let truth = src.clip.cloud(truth_frame, Form::Directions);
        let pose = QueryPose::of_frame(&copy, vf);
        let t = Instant::now();
        let res = db.query(&pose, &opts).expect("query");
        ms.push(t.elapsed().as_secs_f64() * 1e3);
        let tolerance = hit_tolerance(&copy.cloud(vf, Form::Directions), &truth);
        let hit = |m| is_hit(m, &src.name, truth_frame, &truth, tolerance, &cloud_of);
        if res.matches.first().is_some_and(hit) {
            row.top1 += 1.0;
        } else if std::env::var_os("POSEDB_EVAL_VERBOSE").is_some() {
            let m = res.matches.first();
            say!(
                "miss {}: {}:{} -> {:?} (d {:?}); truth tolerance {tolerance:.5}",
                row.name,
                src.name,
                truth_frame,
                m.map(|m| (m.clip.clone(), m.frame)),
                m.map(|m| m.distance),
            );
        }
        if res.matches.iter().take(5).any(hit) {
            row.top5 += 1.0;
        }
    };
    for q in 0..st.queries {
        let per_query = invariance_transforms(&mut rng);
        for (ti, (_, steps)) in per_query.iter().enumerate() {
            let src = &srcs[(rng.next_u64() % srcs.len() as u64) as usize];
            let up = src.clip.analysis.up.vec().as_dvec3();
            let v = compose(&src.clip.bvh, up, steps);
            let map = |f: usize| v.source_frame[f];
            let copy = Clip::from_bvh(v.bvh.clone(), &src.clip.path).map_err(|e| e.to_string());
            score(&mut rows[ti], src, copy, &map, &mut rng);
        }
        let rerigs = rerig_transforms(st.seed ^ q as u64);
        for (ri, (_, steps)) in rerigs.iter().chain(&accessory_transforms()).enumerate() {
            let src = &srcs[(rng.next_u64() % srcs.len() as u64) as usize];
            let copy = rerigged(&src.clip, steps);
            score(&mut rows[file_rows.len() + ri], src, copy, &|f| f, &mut rng);
        }
        if (q + 1) % 10 == 0 {
            say!(
                "invariance: {}/{} rounds ({:.0} s)",
                q + 1,
                st.queries,
                t0.elapsed().as_secs_f64()
            );
        }
    }
    for r in &mut rows {
        let n = r.queries.max(1) as f64;
        r.top1 /= n;
        r.top5 /= n;
    }
    Invariance {
        rows,
        query_ms_median: quantile(&mut ms, 0.5),
    }
}
