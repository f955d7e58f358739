//! The search: "which stored frames look like this pose?", in two stages
//! (kd-tree candidates, exact rerank) or as the exhaustive exact scan that
//! is its oracle.
//!
//! # Near-duplicates
//!
//! Neighbouring frames of one clip are the same moment. By default a match
//! is dropped when a better match of the same clip lies within
//! [`MOMENT_SECONDS`] of it (greedy, best first), so the top k are k
//! different moments. `collapse: false` keeps every frame. The exact scan
//! applies the same rule, and the rule commutes with the pruning: a match is
//! only ever dropped for a better one, so the frames farther than the k-th
//! kept distance cannot change the answer.

use crate::align::{Weights, distance_global, similarity};
use crate::descriptor::{POINTS, layout_offsets, rebuild, rebuild_into};
use crate::index::{KeyIndex, bound_scale, key_of};
use crate::store::codec::{CHUNK_FRAMES, FRAME_BYTES, decode_frame, quantise};
use crate::store::{Snapshot, StoreError};
use glam::Vec3;
use rayon::prelude::*;
use std::collections::HashMap;

/// Two matches of one clip closer than this (seconds) are one moment.
pub const MOMENT_SECONDS: f64 = 0.25;

/// Options of a search.
#[derive(Clone, Debug)]
pub struct SearchOptions {
    /// How many matches.
    pub k: usize,
    pub weights: Weights,
    /// Collapse neighbouring frames of a clip into one moment.
    pub collapse: bool,
    /// Scan every stored frame with the exact distance (the oracle).
    pub exact: bool,
}

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            k: 10,
            weights: Weights::default(),
            collapse: true,
            exact: false,
        }
    }
}

/// One answer.
#[derive(Clone, Debug, PartialEq)]
pub struct Match {
    /// The clip's name (path relative to the folder it was ingested from).
    pub clip: String,
    pub clip_id: u64,
    /// Frame within the clip (0-based data line).
    pub frame: u32,
    /// `frame * frame_time`, seconds.
    pub time: f64,
    pub distance: f32,
    pub similarity: f32,
    /// Global frame id in the store.
    pub gid: u64,
}

/// The answers and what it took.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchResult {
    pub matches: Vec<Match>,
    /// Frames whose exact distance was computed.
    pub candidates: usize,
    /// Frames not covered by the index, scanned exhaustively.
    pub unindexed: usize,
    /// Whether the kd-tree bound was used (false: exhaustive scan).
    pub indexed: bool,
}

/// The query pose as it will be compared: quantised like stored frames.
pub struct QueryPose {
    cloud: Vec<Vec3>,
}

impl QueryPose {
    /// From the 38 directions of a frame (`Describer::directions`).
    pub fn new(dirs: &[Vec3]) -> QueryPose {
        QueryPose {
            cloud: rebuild(&quantise(dirs)).points,
        }
    }
}

struct Evaluator<'a> {
    snap: &'a Snapshot,
    weights: Weights,
    query: &'a [Vec3],
    cache: HashMap<(u64, u32), Vec<u8>>,
    dirs: Vec<Vec3>,
    cloud: Vec<Vec3>,
}

impl Evaluator<'_> {
    /// Exact distance of a live gid, `None` for a removed clip's gid.
    fn eval(&mut self, gid: u64) -> Result<Option<f32>, StoreError> {
        let Some((clip, frame)) = self.snap.locate(gid) else {
            return Ok(None);
        };
        let chunk = frame / CHUNK_FRAMES as u32;
        let key = (clip.id, chunk);
        if !self.cache.contains_key(&key) {
            let bytes = self.snap.chunk(clip.id, chunk)?;
            self.cache.insert(key, bytes);
        }
        let bytes = &self.cache[&key];
        let o = (frame as usize % CHUNK_FRAMES) * FRAME_BYTES;
        let Some(frame_bytes) = bytes.get(o..o + FRAME_BYTES) else {
            return Err(StoreError::Damaged {
                path: Default::default(),
                detail: format!("frame {frame} of clip {} missing from its chunk", clip.record.name),
            });
        };
        decode_frame(frame_bytes, &mut self.dirs);
        rebuild_into(&self.dirs, &mut self.cloud);
        Ok(Some(distance_global(
            self.query,
            &self.cloud,
            &layout_offsets(),
            &self.weights,
        )))
    }
}

/// Greedy moment collapse over `(distance, gid)`, best first; returns the
/// kept ones, at most `k`.
fn collapse(snap: &Snapshot, scored: &mut [(f32, u64)], k: usize, on: bool) -> Vec<(f32, u64)> {
    scored.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut kept: Vec<(f32, u64)> = Vec::with_capacity(k);
    let mut by_clip: HashMap<u64, Vec<u32>> = HashMap::new();
    for &(d, gid) in scored.iter() {
        if kept.len() == k {
            break;
        }
        let Some((clip, frame)) = snap.locate(gid) else {
            continue;
        };
        if on {
            let window = (MOMENT_SECONDS / clip.record.frame_time).round().max(1.0) as i64;
            let frames = by_clip.entry(clip.id).or_default();
            if frames
                .iter()
                .any(|&f| (f as i64 - frame as i64).abs() <= window)
            {
                continue;
            }
            frames.push(frame);
        }
        kept.push((d, gid));
    }
    kept
}

fn to_matches(snap: &Snapshot, kept: &[(f32, u64)]) -> Vec<Match> {
    kept.iter()
        .filter_map(|&(d, gid)| {
            let (clip, frame) = snap.locate(gid)?;
            Some(Match {
                clip: clip.record.name.clone(),
                clip_id: clip.id,
                frame,
                time: frame as f64 * clip.record.frame_time,
                distance: d,
                similarity: similarity(d),
                gid,
            })
        })
        .collect()
}

/// Searches a snapshot. With an index and positive weights the two-stage
/// exact search runs; otherwise (or with `exact`) every frame is scanned.
pub fn search(
    snap: &Snapshot,
    index: Option<&dyn KeyIndex>,
    pose: &QueryPose,
    opts: &SearchOptions,
) -> Result<SearchResult, StoreError> {
    let k = opts.k.max(1);
    let scale = bound_scale(&opts.weights);
    let (Some(index), Some(scale), false) = (index, scale, opts.exact) else {
        return scan(snap, pose, opts);
    };
    let mut ev = Evaluator {
        snap,
        weights: opts.weights,
        query: &pose.cloud,
        cache: HashMap::new(),
        dirs: Vec::with_capacity(POINTS),
        cloud: Vec::with_capacity(POINTS),
    };
    let mut pool: HashMap<u64, f32> = HashMap::new();
    // Frames the index does not cover (clips stored after it was built).
    let mut unindexed = 0;
    for clip in snap
        .clips
        .iter()
        .filter(|c| c.record.first_gid >= index.covers_below())
    {
        for gid in clip.gids() {
            if let Some(d) = ev.eval(gid)? {
                pool.insert(gid, d);
                unindexed += 1;
            }
        }
    }
    let qkey = key_of(&pose.cloud);
    let kth = |pool: &HashMap<u64, f32>| -> f32 {
        let mut v: Vec<(f32, u64)> = pool.iter().map(|(&g, &d)| (d, g)).collect();
        let kept = collapse(snap, &mut v, k, opts.collapse);
        if kept.len() == k {
            kept[k - 1].0
        } else {
            f32::INFINITY
        }
    };
    // Stage 1: nearest keys until k moments are found.
    let mut n = (16 * k).max(64);
    let mut dk;
    loop {
        for (_, gid) in index.nearest(&qkey, n) {
            let gid = gid as u64;
            if let std::collections::hash_map::Entry::Vacant(e) = pool.entry(gid)
                && let Some(d) = ev.eval(gid)?
            {
                e.insert(d);
            }
        }
        dk = kth(&pool);
        if dk.is_finite() || n >= index.len() {
            break;
        }
        n = (n * 4).min(index.len());
    }
    // Stage 2: every frame whose bound does not exclude it.
    if dk.is_finite() {
        let margin = 1e-4;
        let r = dk / scale * (1.0 + margin) + 1e-6;
        for (_, gid) in index.within(&qkey, r) {
            let gid = gid as u64;
            if pool.contains_key(&gid) {
                continue;
            }
            if let Some(d) = ev.eval(gid)? {
                pool.insert(gid, d);
            }
        }
    }
    let candidates = pool.len();
    let mut v: Vec<(f32, u64)> = pool.into_iter().map(|(g, d)| (d, g)).collect();
    let kept = collapse(snap, &mut v, k, opts.collapse);
    Ok(SearchResult {
        matches: to_matches(snap, &kept),
        candidates,
        unindexed,
        indexed: true,
    })
}

/// The exhaustive exact scan: every stored frame, the exact distance.
pub fn scan(
    snap: &Snapshot,
    pose: &QueryPose,
    opts: &SearchOptions,
) -> Result<SearchResult, StoreError> {
    let mut bytes: Vec<u8> = Vec::with_capacity(snap.frame_count() as usize * FRAME_BYTES);
    let mut gids: Vec<u64> = Vec::with_capacity(snap.frame_count() as usize);
    snap.for_each_chunk(|clip, first, chunk| {
        bytes.extend_from_slice(chunk);
        let n = chunk.len() / FRAME_BYTES;
        gids.extend((0..n as u64).map(|k| clip.record.first_gid + first as u64 + k));
    })?;
    let off = layout_offsets();
    let weights = opts.weights;
    let mut scored: Vec<(f32, u64)> = bytes
        .par_chunks_exact(FRAME_BYTES)
        .zip(gids.par_iter())
        .map_init(
            || (Vec::with_capacity(POINTS), Vec::with_capacity(POINTS)),
            |(dirs, cloud), (frame, &gid)| {
                decode_frame(frame, dirs);
                rebuild_into(dirs, cloud);
                (distance_global(&pose.cloud, cloud, &off, &weights), gid)
            },
        )
        .collect();
    let candidates = scored.len();
    let kept = collapse(snap, &mut scored, opts.k.max(1), opts.collapse);
    Ok(SearchResult {
        matches: to_matches(snap, &kept),
        candidates,
        unindexed: 0,
        indexed: false,
    })
}
