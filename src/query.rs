//! The search: "which stored frames look like this pose?", in two stages
//! (kd-tree candidates, exact rerank) or as the exhaustive exact scan that
//! is its oracle.
//!
//! The indexed search takes the [`SearchOptions::candidates`] nearest keys
//! and reranks them by the exact aligned distance, in rounds of twice as
//! many until two rounds in a row leave the top k unchanged (at most 64
//! times the budget); then it reranks every frame within a moment
//! of the best 2k moments (so each moment's reported frame is its exact
//! best), and keeps the best k moments.
//! Frames of clips stored after the index was built are all reranked. The
//! default candidate count was chosen from `benches/store.rs` (recall@10
//! against the scan).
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
use crate::index::KeyIndex;
use crate::store::codec::{CHUNK_FRAMES, FRAME_BYTES, decode_frame, quantise};
use crate::store::{Snapshot, StoreError};
use glam::Vec3;
use rayon::prelude::*;
use std::collections::HashMap;

/// The candidate rounds stop at this many times the budget.
pub const MAX_ROUNDS_FACTOR: usize = 64;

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
    /// Candidates the indexed search reranks (at least).
    pub candidates: usize,
}

/// The default candidate count (see `benches/store.rs`).
pub const DEFAULT_CANDIDATES: usize = 250;

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            k: 10,
            weights: Weights::default(),
            collapse: true,
            exact: false,
            candidates: DEFAULT_CANDIDATES,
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
    /// Whether the kd-tree was used (false: exhaustive scan).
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

/// Exact distances of a batch of gids, grouped by descriptor chunk (one
/// store read per chunk, no copy) and computed in parallel. Gids of removed
/// clips are dropped.
fn eval_batch(
    snap: &Snapshot,
    query: &[Vec3],
    weights: &Weights,
    gids: &[u64],
) -> Result<Vec<(f32, u64)>, StoreError> {
    let mut located: Vec<(u64, u32, u32, u64)> = gids
        .iter()
        .filter_map(|&g| {
            snap.locate(g)
                .map(|(c, f)| (c.id, f / CHUNK_FRAMES as u32, f % CHUNK_FRAMES as u32, g))
        })
        .collect();
    located.sort_unstable();
    let groups: Vec<&[(u64, u32, u32, u64)]> =
        located.chunk_by(|a, b| (a.0, a.1) == (b.0, b.1)).collect();
    let off = layout_offsets();
    let per: Vec<Result<Vec<(f32, u64)>, StoreError>> = groups
        .par_iter()
        .map_init(
            || (Vec::with_capacity(POINTS), Vec::with_capacity(POINTS)),
            |(dirs, cloud), group| {
                let (clip, chunk) = (group[0].0, group[0].1);
                snap.with_chunk(clip, chunk, |bytes| {
                    group
                        .iter()
                        .filter_map(|&(_, _, f, gid)| {
                            let o = f as usize * FRAME_BYTES;
                            let frame = bytes.get(o..o + FRAME_BYTES)?;
                            decode_frame(frame, dirs);
                            rebuild_into(dirs, cloud);
                            Some((distance_global(query, cloud, &off, weights), gid))
                        })
                        .collect()
                })
            },
        )
        .collect();
    let mut out = Vec::with_capacity(gids.len());
    for p in per {
        out.extend(p?);
    }
    Ok(out)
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

/// Searches a snapshot: with an index the two-stage search, without one
/// (or with `exact`) the exhaustive scan.
pub fn search(
    snap: &Snapshot,
    index: Option<&dyn KeyIndex>,
    pose: &QueryPose,
    opts: &SearchOptions,
) -> Result<SearchResult, StoreError> {
    let k = opts.k.max(1);
    let (Some(index), false) = (index, opts.exact) else {
        return scan(snap, pose, opts);
    };
    let mut pool: HashMap<u64, f32> = HashMap::new();
    let add = |pool: &mut HashMap<u64, f32>, gids: Vec<u64>| -> Result<(), StoreError> {
        let fresh: Vec<u64> = gids.into_iter().filter(|g| !pool.contains_key(g)).collect();
        for (d, g) in eval_batch(snap, &pose.cloud, &opts.weights, &fresh)? {
            pool.insert(g, d);
        }
        Ok(())
    };
    // Frames the index does not cover (clips stored after it was built).
    let late: Vec<u64> = snap
        .clips
        .iter()
        .filter(|c| c.record.first_gid >= index.covers_below())
        .flat_map(|c| c.gids())
        .collect();
    let unindexed = late.len();
    add(&mut pool, late)?;
    let qkey = index.key_of(&pose.cloud);
    let bucket = |clip: &crate::store::StoredClip| -> u32 {
        if opts.collapse {
            ((MOMENT_SECONDS / clip.record.frame_time) / 2.0)
                .round()
                .max(1.0) as u32
        } else {
            1
        }
    };
    // Rounds of twice as many candidates (at most 64 times the budget).
    let top = |pool: &HashMap<u64, f32>| -> Vec<u64> {
        let mut v: Vec<(f32, u64)> = pool.iter().map(|(&g, &d)| (d, g)).collect();
        collapse(snap, &mut v, k, opts.collapse)
            .into_iter()
            .map(|(_, g)| g)
            .collect()
    };
    let budget = opts.candidates.max(k);
    let mut n = budget.min(index.len().max(1));
    let mut last: Vec<u64> = Vec::new();
    // The rounds end when two rounds in a row leave the top k unchanged.
    // (A looser rule, "unchanged once and the unseen frames look farther by
    // the key-to-pose envelope of the evaluated ones", was 1.6x faster at a
    // million frames but lost recall: 0.908 against 0.938 at 250
    // candidates.)
    let mut stable = 0;
    loop {
        let gids: Vec<u64> = index
            .nearest(&qkey, n)
            .into_iter()
            .map(|(_, g)| g as u64)
            .collect();
        add(&mut pool, gids)?;
        let now = top(&pool);
        stable = if now.len() == k && now == last {
            stable + 1
        } else {
            0
        };
        if stable >= 2 || n >= index.len() || n >= MAX_ROUNDS_FACTOR * budget {
            break;
        }
        last = now;
        n = (n * 2).min(index.len());
    }
    // Rerank every frame of the best 2k moments (a moment reaches a whole
    // collapse window, two buckets, either side).
    let mut v: Vec<(f32, u64)> = pool.iter().map(|(&g, &d)| (d, g)).collect();
    let best = collapse(snap, &mut v, 2 * k, opts.collapse);
    let mut around = Vec::new();
    for &(_, g) in &best {
        if let Some((clip, _)) = snap.locate(g) {
            let b = 2 * bucket(clip) as u64;
            let lo = g.saturating_sub(b).max(clip.record.first_gid);
            let hi = (g + b).min(clip.gids().end - 1);
            around.extend(lo..=hi);
        }
    }
    add(&mut pool, around)?;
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
