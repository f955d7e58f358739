//! The search: "which stored frames look like this pose?", in two stages
//! (candidates from the index, exact rerank) or as the exhaustive exact
//! scan that is its oracle.
//!
//! The indexed search takes the [`SearchOptions::candidates`] nearest keys
//! of the kd-tree and reranks them by the aligned distance computed from
//! the index file's compact copy of each frame (its code, 8 bits per
//! coordinate; no store reads), in rounds of twice as many until two rounds
//! in a row leave the top k unchanged (at most 64 times the budget). A
//! query with no close match (typically a skeleton not in the store) takes
//! its candidates from the index's cells instead. It is known by a probe
//! before the tree is asked: no frame of the [`FAR_PROBE_CELLS`] cells
//! nearest it is within [`FAR_MATCH`] by the mean chord; failing that, by
//! a k-th match farther than [`FAR_MATCH`] after the tree's first round.
//! Its candidates are the frames of lowest mean chord at the hip turn (and
//! 15 degrees either side; the query turned first onto the centre it
//! comes nearest once turned, of the cells nearest it,
//! `ChordQuery::toward_nearest`, and at its own hip line too) among the
//! nearest [`FAR_SCAN_CELLS`] cells' frames
//! (`crate::index::cells`; the scan skips runs of frames that cannot be
//! among them by the triangle inequality), best first, the candidate
//! budget and then rounds of twice as many until two rounds in a row leave
//! the top k unchanged (at most [`FAR_MAX_CANDIDATES`], the first
//! [`FAR_FIRST_ROUNDS`] rounds' worth ranked first); if they leave its
//! k-th match within [`FAR_MATCH`] after all, the tree's rounds follow.
//! Then it reranks every frame within a moment of the best 2k moments and
//! around the best 3k the same way, scores the best 3k exactly from the
//! store, and then every frame whose compact distance is within
//! [`COMPACT_MARGIN`] of the k-th exact one, after the listed matches'
//! collapse windows have been reranked too (a frame that would suppress a
//! listed match is nearer than it, so within the margin): every distance
//! it reports is exact. Frames of clips stored after the index was built
//! are all scored exactly. The default candidate count was chosen from
//! `benches/eval` (recall@10 against the scan).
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

use crate::align::{Weights, direction_weights, distance, similarity};
use crate::descriptor::packing::quantise;
use crate::descriptor::{DIRECTIONS, Directions};
use crate::index::KeyIndex;
use crate::index::cells::{CellOrder, ChordQuery, Ranked, any_within, nearest_in};
use crate::store::{Snapshot, StoreError};
use rayon::prelude::*;
use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

/// The candidate rounds stop when this many rounds in a row left the top k
/// unchanged. Measured at 1M frames with 250 candidates: 2 rounds 4.9 ms
/// and recall@10 0.932, 3 rounds 7.4 ms and 0.948 (500 candidates: 7.1 ms
/// 0.957 against 10.1 ms 0.976).
pub const STABLE_ROUNDS: usize = 2;

/// A k-th match farther than this (mean chord) marks a query without close
/// matches, and so does no frame within it among the first cells'
/// ([`FAR_PROBE_CELLS`]). Its exact top 10 lies deep in key order, among
/// many near-ties, but shallow by the mean chord at the hip turn: its
/// candidates come from the index's cells ([`FAR_MAX_CANDIDATES`]). At 1M
/// frames (100 queries, `examples/miss_list.rs`) the 10th match of every
/// query of a stored skeleton was within 0.016 and of every query of a
/// skeleton not in the store beyond 0.125: this is between the two (a
/// reference pair is closer with odds of 3 in 100,000).
pub const FAR_MATCH: f32 = 0.05;

/// Cells whose frames every query scores first, nearest first by their
/// centre's mean chord to it (`Rerank::probe_is_far`): when none of them
/// is within [`FAR_MATCH`] by the mean chord, the query is far, and it
/// takes its candidates from the cells without the kd-tree's first round,
/// which costs such a query the most (at 10M frames 8.4 ms of its 21.7).
/// At 1M frames (40 queries of each half, `cargo run --release --example
/// far_probe -- STORE 40`) the lowest mean chord in the first 4 cells was
/// 0.006-0.011 for every query of a stored skeleton, 0.129-0.386 for every
/// query of a skeleton not in the store, and 0.007-0.018 for 39 of 40
/// stored frames on a re-rigged skeleton (0.057 for the other); 1 or 2
/// cells left a stored query at 0.071.
pub const FAR_PROBE_CELLS: usize = 4;

/// Cells a far query's cell scan scores (`KeyIndex::nearest_by_chords`),
/// nearest first, counted as this many times the index's mean cell size.
/// A fixed count scans a share of the frames that falls as the store
/// grows, as an inverted file's probe count is kept: 15% at 1M frames and,
/// with cells of about 1,000 frames beyond 1M (`cells::cell_count`), 1.5%
/// at 10M (4.7% with the square-root cells before). Measured with 60 queries of
/// skeletons not in the store for each of two query seeds other than the
/// evaluation's (`cargo run --release --example chord_cells -- STORE 60
/// 400 SEED`, seeds 7 and 8): at 1M the exact top 10 among the first 400
/// scanned 0.967 / 0.963 at 5% of the frames, 0.997 / 0.982 at 10%, 0.997
/// / 0.998 at 15% and 20% and over every frame, the scan's median 2.0-2.1
/// ms at 15%; at 10M (40 queries, seed 1) 0.985 alike at 1.5%, 3%, 4.7%
/// and 15% (the 400 candidates, not the cells, bound it there), the scan's
/// median 10.0 ms at 4.7% and 29.8 ms at 15%.
pub const FAR_SCAN_CELLS: usize = 150;

/// Frames a far query's cell scan scores at least (all of a smaller
/// index): 20,000 codes cost about 0.7 ms on the evaluation machine.
pub const FAR_MIN_SCAN: usize = 20_000;

/// Frames a far query's cell scan covers in `index`: [`FAR_SCAN_CELLS`]
/// times its mean cell size, at least [`FAR_MIN_SCAN`].
pub fn far_scan_frames(index: &dyn KeyIndex) -> usize {
    let cell_size = index.len() / index.cells().len().max(1);
    (FAR_SCAN_CELLS * cell_size).max(FAR_MIN_SCAN)
}

/// Frames a far query's cell scan ranks by the mean chord, best first,
/// for its rounds (`Rerank::cell_rounds`): they start at the query's
/// candidate budget ([`SearchOptions::candidates`], as the kd-tree's
/// rounds do) and double until two rounds in a row leave the top k
/// unchanged, at most this many. The answers of a far query lie deeper in
/// this ranking as the store grows: at 10M frames, where each pose has ten
/// times the near-copies of 1M, the first 400, 800, 2,000 and 4,000 held
/// 0.988, 0.992, 0.997 and 1.000 of the far half's exact top 10 (60
/// queries of skeletons not in the store, `cargo run --release --example
/// chord_cells -- STORE 60 400,800,1200,2000,4000 1`); the rounds go as
/// deep as the top k keeps changing.
///
/// The first round was 400 frames until the rounds were seen to find the
/// answers from the budget's 100 as well: at 1M frames, for 100 queries of
/// skeletons not in the store under each of three query seeds (1, the
/// evaluation's, and 2 and 3), recall@10 1.000 from 400, 200 and 100 alike,
/// the median 3.85-4.16 ms from 400, 3.13-3.50 from 200 and, for seeds 2
/// and 3, 2.95-2.99 from 100 (1,924-1,933, 1,147-1,155 and 754-769 frames
/// scored; `examples/speed_halves.rs`, with the first round set by hand;
/// seed 1 from 100 is the evaluation's own run). At 10M the rounds from 100
/// stop shallower and lose a few far answers: recall@10 of that half 0.995
/// in the evaluation (1.000 from 400) and 0.994 for 50 queries of seed 2;
/// a larger budget buys them back (0.999 from 200, 1.000 from 400, in the
/// evaluation's budget sweep; BENCHMARKS.md).
pub const FAR_MAX_CANDIDATES: usize = 6_400;

/// A far query's cell scan first ranks only the frames of this many
/// rounds past the first (the budget times 2^this, at most
/// [`FAR_MAX_CANDIDATES`]), and ranks all [`FAR_MAX_CANDIDATES`] only for
/// rounds that go further. The best `n` by the mean chord are the first
/// `n` of any longer such ranking, so the rounds take the same frames
/// either way: this sets the cost, not the answer. The scan keeps only
/// what can be among the frames it is asked for, and skips by a bar that
/// many fewer frames set lower.
pub const FAR_FIRST_ROUNDS: u32 = 4;

/// A bound on how far a distance from the index file's compact copy of a
/// frame (its code: 8 bits per Cartesian coordinate, chord error up to
/// 0.0069 per direction) can be from the exact one (12-bit octahedral, up
/// to 0.0010): measured at most 0.0037 over the 28,832 pairs of
/// `compact_distance_error_is_within_the_margin` (the shipped clips, which
/// asserts the bound; 0.00165 with the 10-bit octahedral copies of index
/// format 6). The distance is a mean of chords at the turn the closed form
/// picks, so the sum of the two per-direction errors bounds it only up to
/// that turn's own change; the margin is measured, with room. Without this
/// step 2 of 100 queries at 1M frames lost a true answer tied within
/// 0.0002 with the one listed (descriptor version 2).
pub const COMPACT_MARGIN: f32 = 0.006;

/// The candidate rounds stop at this many times the budget.
pub const MAX_ROUNDS_FACTOR: usize = 64;

/// Two matches of one clip closer than this (seconds) are one moment.
pub const MOMENT_SECONDS: f64 = 0.25;

/// [`MOMENT_SECONDS`] in frames of a clip (at least 1).
pub fn moment_frames(frame_time: f64) -> i64 {
    (MOMENT_SECONDS / frame_time).round().max(1.0) as i64
}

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
    /// Which clips may answer, how many moments each, how similar at
    /// least.
    pub filter: Filter,
}

/// Restrictions on what a query returns. Every one keeps the search exact:
/// the answer is the exhaustive scan's top k among the frames the filter
/// allows (tested against [`scan`] with the same filter).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Filter {
    /// Only clips whose stored name matches one of these patterns (`*`,
    /// `?`); none: every clip.
    pub clips: Vec<String>,
    /// Only clips of this skeleton (the id `list` shows).
    pub skeleton: Option<u64>,
    /// No clip with one of these content hashes (the query's own file).
    pub exclude_content: Vec<[u8; 32]>,
    /// No clip of these names.
    pub exclude_names: Vec<String>,
    /// At most this many moments per clip.
    pub per_clip: Option<usize>,
    /// No match below this similarity (fewer than k answers then).
    pub min_similarity: Option<f32>,
}

impl Filter {
    /// Whether the answers come from a subset of the clips or moments
    /// (not only without a few excluded clips).
    fn narrows(&self) -> bool {
        !self.clips.is_empty() || self.skeleton.is_some() || self.per_clip.is_some()
    }

    fn restricts_clips(&self) -> bool {
        !self.clips.is_empty()
            || self.skeleton.is_some()
            || !self.exclude_content.is_empty()
            || !self.exclude_names.is_empty()
    }

    /// Whether the filter keeps clip `c`, its `clips` patterns made ready
    /// as `clips`.
    fn allows(&self, clips: &crate::glob::Patterns, c: &crate::store::StoredClip) -> bool {
        let r = &c.record;
        (self.clips.is_empty() || clips.any(&r.name))
            && self.skeleton.is_none_or(|s| s == r.skeleton)
            && !self.exclude_content.contains(&r.content_hash)
            && !self.exclude_names.contains(&r.name)
    }
}

/// A filter resolved against a snapshot.
struct Active {
    /// The allowed clip ids (`None`: all).
    allowed: Option<HashSet<u64>>,
    per_clip: usize,
}

impl Active {
    fn new(snap: &Snapshot, f: &Filter) -> Active {
        Active {
            allowed: f.restricts_clips().then(|| {
                let clips = crate::glob::Patterns::new(&f.clips);
                snap.clips
                    .iter()
                    .filter(|c| f.allows(&clips, c))
                    .map(|c| c.id)
                    .collect()
            }),
            per_clip: f.per_clip.unwrap_or(usize::MAX).max(1),
        }
    }

    fn allows(&self, clip: u64) -> bool {
        self.allowed.as_ref().is_none_or(|a| a.contains(&clip))
    }
}

/// A clip filter that keeps at most this share of the stored frames is
/// served by an exact scan of the frames it keeps (read from the store by
/// chunk), not by the index: the kd-tree would walk past the other frames.
pub const FILTER_SCAN_SHARE: f64 = 0.05;

/// The default candidate count, from the evaluation's sweep at 1,012,410
/// frames (`cargo bench --bench eval -- ../shared/data/bvh --sizes 1000000
/// --sweep 50,100,200,400`, 100 queries, half of them of skeletons not in
/// the store): recall@10 0.989 with 50 at a 3.2-3.4 ms median, 0.999 with
/// 100 at 4.9-6.4 ms (two runs), 0.999 with 200 at 8.7-9.1 ms, 1.000 with
/// 400 at 14 ms; at 144,630 frames (CI's check) 0.997-1.000 with 100.
/// BENCHMARKS.md has the current figures.
pub const DEFAULT_CANDIDATES: usize = 100;

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            k: 10,
            weights: Weights::default(),
            collapse: true,
            exact: false,
            candidates: DEFAULT_CANDIDATES,
            filter: Filter::default(),
        }
    }
}

/// One answer (as `query --json` writes it, without the store's ids).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Match {
    /// The clip's name (path relative to the folder it was ingested from).
    pub clip: String,
    #[serde(skip)]
    pub clip_id: u64,
    /// Frame within the clip (0-based data line).
    pub frame: u32,
    /// `frame * frame_time`, seconds.
    pub time: f64,
    pub distance: f32,
    pub similarity: f32,
    /// Global frame id in the store.
    #[serde(skip)]
    pub gid: u64,
}

/// The answers and what it took.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchResult {
    pub matches: Vec<Match>,
    /// Frames scored: from the index's compact copies or exactly from the
    /// store (every frame for the exhaustive scan).
    pub candidates: usize,
    /// Frames not covered by the index, scanned exhaustively.
    pub unindexed: usize,
    /// Whether the kd-tree was used (false: exhaustive scan).
    pub indexed: bool,
}

/// The query pose as it will be compared: quantised like stored frames.
#[derive(Clone, Debug, PartialEq)]
pub struct QueryPose {
    dirs: Directions,
}

impl QueryPose {
    /// From a frame's directions (`Describer::directions`).
    pub fn new(dirs: &Directions) -> QueryPose {
        QueryPose {
            dirs: quantise(dirs),
        }
    }

    /// Frame `frame` (which must exist) of a clip.
    pub fn of_frame(clip: &crate::clip::Clip, frame: usize) -> QueryPose {
        QueryPose::new(&clip.directions(frame))
    }

    /// From directions already quantised (a stored frame's).
    pub fn from_stored(dirs: Directions) -> QueryPose {
        QueryPose { dirs }
    }

    /// The directions the search compares.
    pub fn directions(&self) -> &Directions {
        &self.dirs
    }
}

/// Exact distances of a batch of gids (read chunk by chunk from the
/// store, in parallel). Gids of removed clips are dropped.
fn eval_batch(
    snap: &Snapshot,
    query: &Directions,
    w: &[f32; DIRECTIONS],
    gids: &[u64],
) -> Result<Vec<(f32, u64)>, StoreError> {
    Ok(snap
        .frames(gids)?
        .into_iter()
        .map(|(g, d)| (distance(query, &d, w), g))
        .collect())
}

/// Greedy moment collapse over `(distance, gid)`, best first; returns the
/// kept ones, at most `k`.
fn collapse(
    snap: &Snapshot,
    scored: &mut [(f32, u64)],
    k: usize,
    on: bool,
    f: &Active,
) -> Vec<(f32, u64)> {
    let order = |a: &(f32, u64), b: &(f32, u64)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    // Only a prefix can matter: sort the best few hundred first, then the
    // best few thousand, and the rest only if they did not yield k
    // moments.
    for prefix in [(k * 64).max(512), (k * 512).max(4096)] {
        if scored.len() > prefix {
            scored.select_nth_unstable_by(prefix, order);
            scored[..prefix].sort_unstable_by(order);
            let kept = collapse_sorted(snap, &scored[..prefix], k, on, f);
            if kept.len() == k {
                return kept;
            }
        }
    }
    scored.sort_unstable_by(order);
    collapse_sorted(snap, scored, k, on, f)
}

fn collapse_sorted(
    snap: &Snapshot,
    scored: &[(f32, u64)],
    k: usize,
    on: bool,
    f: &Active,
) -> Vec<(f32, u64)> {
    let mut kept: Vec<(f32, u64)> = Vec::with_capacity(k);
    let mut by_clip: HashMap<u64, Vec<u32>> = HashMap::new();
    for &(d, gid) in scored.iter() {
        if kept.len() == k {
            break;
        }
        let Some((clip, frame)) = snap.locate(gid) else {
            continue;
        };
        if !f.allows(clip.id) {
            continue;
        }
        let frames = by_clip.entry(clip.id).or_default();
        if frames.len() >= f.per_clip {
            continue;
        }
        if on {
            let window = moment_frames(clip.record.frame_time);
            if frames
                .iter()
                .any(|&f| (f as i64 - frame as i64).abs() <= window)
            {
                continue;
            }
        }
        frames.push(frame);
        kept.push((d, gid));
    }
    kept
}

/// Drops the matches below the filter's similarity (the tail of a sorted
/// list: what remains is the exact top among those above it).
fn above(mut m: Vec<Match>, f: &Filter) -> Vec<Match> {
    if let Some(s) = f.min_similarity {
        m.retain(|x| x.similarity >= s);
    }
    m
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
    let (Some(index), false) = (index, opts.exact) else {
        return scan(snap, pose, opts);
    };
    let active = Active::new(snap, &opts.filter);
    if let Some(allowed) = &active.allowed {
        let kept: u64 = snap
            .clips
            .iter()
            .filter(|c| allowed.contains(&c.id))
            .map(|c| c.record.frame_count as u64)
            .sum();
        if (kept as f64) <= FILTER_SCAN_SHARE * snap.frame_count() as f64 {
            return scan_clips(snap, pose, opts, &active);
        }
    }
    let mut r = Rerank {
        snap,
        index,
        q: pose.directions(),
        w: direction_weights(&opts.weights),
        opts,
        active,
        approx: GidMap::default(),
        exact: GidMap::default(),
        chords: None,
    };
    let unindexed = r.score_unindexed()?;
    r.rounds();
    let kept = r.finish()?;
    let candidates = r.approx.len() + r.exact.keys().filter(|g| !r.approx.contains_key(g)).count();
    Ok(SearchResult {
        matches: above(to_matches(snap, &kept), &opts.filter),
        candidates,
        unindexed,
        indexed: true,
    })
}

/// Hashes the search's gids (u64) with one multiply (Fibonacci hashing,
/// as FxHash does for one word). The standard library's SipHash guards
/// maps against keys an adversary picks, which gids are not, and its
/// rounds were 2-3% of a query's profile (`perf record` of
/// `profile_query`). Whatever the hash, the answers are the same: every
/// use of these maps' order is sorted by (distance, gid) first.
#[derive(Clone, Copy, Default)]
struct GidHasher(u64);

/// Odd, the golden ratio's bits: a multiply by it spreads consecutive
/// gids over the high bits hashbrown's tags take.
const GID_HASH: u64 = 0x9E37_79B9_7F4A_7C15;

impl Hasher for GidHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(b as u64);
        }
    }
    fn write_u64(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(GID_HASH);
    }
}

/// A map keyed by gid.
type GidMap<V> = HashMap<u64, V, BuildHasherDefault<GidHasher>>;

/// The two-stage search of one query: rounds that rank the index's
/// compact copies (`approx`), then the exact scores from the store
/// (`exact`) of the frames that could be in the answer.
struct Rerank<'a> {
    snap: &'a Snapshot,
    index: &'a dyn KeyIndex,
    q: &'a Directions,
    w: [f32; DIRECTIONS],
    opts: &'a SearchOptions,
    active: Active,
    /// Approximate distances from the index file's compact copies (no
    /// store reads): the rounds rank by these.
    approx: GidMap<f32>,
    /// Exact distances, from the store.
    exact: GidMap<f32>,
    /// The query's mean chord scorer and the cells in the order of their
    /// centre's mean chord to it, once needed.
    chords: Option<(ChordQuery, CellOrder)>,
}

impl Rerank<'_> {
    /// Scores index items by their compact copies (once each).
    fn add_items(&mut self, items: Vec<u32>) {
        let (index, q, w) = (self.index, self.q, &self.w);
        let fresh: Vec<u32> = items
            .into_iter()
            .filter(|&it| !self.approx.contains_key(&index.gid(it)))
            .collect();
        let scored: Vec<(u64, f32)> = fresh
            .par_iter()
            .with_min_len(64)
            .map(|&it| (index.gid(it), distance(q, &index.directions(it), w)))
            .collect();
        for (g, d) in scored {
            // A removed clip's frames are still in an index built before.
            if self.snap.locate(g).is_some() {
                self.approx.insert(g, d);
            }
        }
    }

    /// Frames the index does not cover (clips stored after it was built):
    /// scored exactly from the store. Returns how many.
    fn score_unindexed(&mut self) -> Result<usize, StoreError> {
        let covers = self.index.covers_below();
        let late: Vec<u64> = self
            .snap
            .clips
            .iter()
            .filter(|c| c.record.first_gid >= covers)
            .flat_map(|c| c.gids())
            .collect();
        for (d, g) in eval_batch(self.snap, self.q, &self.w, &late)? {
            self.exact.insert(g, d);
            self.approx.insert(g, d);
        }
        Ok(late.len())
    }

    /// The first round's candidates, of the tree's rounds and of a far
    /// query's cell rounds alike: the query's budget, at least k.
    fn budget(&self) -> usize {
        self.opts.candidates.max(self.opts.k.max(1))
    }

    /// The best `n` of `pool`, collapsed to moments when asked.
    fn top(&self, pool: &GidMap<f32>, n: usize) -> Vec<(f32, u64)> {
        let mut v: Vec<(f32, u64)> = pool.iter().map(|(&g, &d)| (d, g)).collect();
        collapse(self.snap, &mut v, n, self.opts.collapse, &self.active)
    }

    /// The query's mean chord scorer and the cells' order for it.
    fn chords(&mut self) -> &mut (ChordQuery, CellOrder) {
        let (q, w, cells) = (self.q, &self.w, self.index.cells());
        self.chords
            .get_or_insert_with(|| ChordQuery::toward_nearest(q, w, cells))
    }

    /// Whether no frame of the [`FAR_PROBE_CELLS`] cells nearest the query
    /// is within [`FAR_MATCH`] of it by the mean chord.
    fn probe_is_far(&mut self) -> bool {
        let index = self.index;
        let (cq, order) = self.chords();
        !any_within(
            cq,
            index.cells(),
            index.codes(),
            order.first(FAR_PROBE_CELLS),
            FAR_MATCH,
        )
    }

    /// Whether the k-th of the top k by the compact copies is farther than
    /// [`FAR_MATCH`] (a query with no close match).
    fn kth_is_far(&self, ranked: &[(f32, u64)]) -> bool {
        matches!(ranked.last(), Some(&(d, _)) if ranked.len() == self.opts.k.max(1) && d > FAR_MATCH)
    }

    /// A query the probe finds far takes the cells' candidates first
    /// ([`Rerank::cell_rounds`]), and stops there when they leave it far
    /// and no filter narrows the answer; otherwise (and for every other
    /// query) rounds of twice as many of the kd-tree's nearest keys until
    /// two rounds in a row leave the top k unchanged (at most 64 times the
    /// budget).
    fn rounds(&mut self) {
        let k = self.opts.k.max(1);
        let mut cells_taken = false;
        if self.probe_is_far() {
            cells_taken = true;
            self.cell_rounds();
            let ranked = self.top(&self.approx, k);
            if self.kth_is_far(&ranked) && !self.opts.filter.narrows() {
                return;
            }
        }
        self.tree_rounds(cells_taken);
    }

    /// Rounds of twice as many of the kd-tree's nearest keys until two
    /// rounds in a row leave the top k unchanged (at most 64 times the
    /// budget); a far query turns to the cells once, unless `cells_taken`.
    fn tree_rounds(&mut self, mut cells_taken: bool) {
        let (k, index) = (self.opts.k.max(1), self.index);
        let qkey = index.key_of(self.q);
        let budget = self.budget();
        let mut n = budget.min(index.len().max(1));
        let mut last: Vec<u64> = Vec::new();
        let mut stable = 0;
        // Nearest keys, fetched ahead: the first m of the n nearest are the
        // m nearest, so one tree query serves this round and the next ones.
        let mut fetched: Vec<u32> = Vec::new();
        let cap = (MAX_ROUNDS_FACTOR * budget).min(index.len());
        loop {
            if n > fetched.len() && fetched.len() < cap {
                fetched = index
                    .nearest(&qkey, (4 * n).min(cap).max(n))
                    .into_iter()
                    .map(|(_, it)| it)
                    .collect();
            }
            self.add_items(fetched[..n.min(fetched.len())].to_vec());
            let ranked = self.top(&self.approx, k);
            // A query with no close match: its k-th match is farther than
            // FAR_MATCH (the k-th only gets nearer in later rounds).
            let far = self.kth_is_far(&ranked);
            let now: Vec<u64> = ranked.into_iter().map(|(_, g)| g).collect();
            stable = if now.len() == k && now == last {
                stable + 1
            } else {
                0
            };
            if stable >= STABLE_ROUNDS || n >= index.len() || n >= MAX_ROUNDS_FACTOR * budget {
                break;
            }
            last = now;
            n = (n * 2).min(index.len());
            if far && !cells_taken {
                // A query with no close match: its exact answers lie deep
                // in key order but shallow by the mean chord at the hip
                // turn. The cells give those, and the rounds stop, unless
                // the filter keeps a subset of the clips or moments: the
                // cells' best may then be few of the allowed ones, and
                // the rounds go on until stable.
                cells_taken = true;
                self.cell_rounds();
                if !self.opts.filter.narrows() {
                    break;
                }
                stable = 0;
                last.clear();
            }
        }
    }

    /// A far query's candidates from the index's cells: the cell scan
    /// ranks up to [`FAR_MAX_CANDIDATES`] frames by mean chord (the first
    /// [`FAR_FIRST_ROUNDS`] rounds' worth first), and they are taken best
    /// first, the candidate budget and then rounds of twice as many, until
    /// [`STABLE_ROUNDS`] rounds in a row leave the top k unchanged (the
    /// tree's rule).
    fn cell_rounds(&mut self) {
        let k = self.opts.k.max(1);
        let first = self.budget().saturating_mul(1 << FAR_FIRST_ROUNDS);
        let shallow = first.min(FAR_MAX_CANDIDATES);
        let mut ranked = self.cell_ranking(shallow);
        // A scan that held fewer than it was asked for has no more to give.
        let mut deep = shallow >= FAR_MAX_CANDIDATES || ranked.len() < shallow;
        let (mut taken, mut m) = (0, self.budget().min(ranked.len()));
        let (mut last, mut stable) = (Vec::new(), 0);
        loop {
            self.add_items(
                ranked
                    .range(taken, m)
                    .into_iter()
                    .map(|(_, it)| it)
                    .collect(),
            );
            taken = m;
            let now: Vec<u64> = self
                .top(&self.approx, k)
                .into_iter()
                .map(|(_, g)| g)
                .collect();
            stable = if now.len() == k && now == last {
                stable + 1
            } else {
                0
            };
            if stable >= STABLE_ROUNDS {
                break;
            }
            // Past the shallow ranking: the deep one, whose first items are
            // the shallow one's, before the next round is cut to a length.
            if 2 * m > ranked.len() && !deep {
                ranked = self.cell_ranking(FAR_MAX_CANDIDATES);
                deep = true;
            }
            if m >= ranked.len() {
                break;
            }
            last = now;
            m = (2 * m).min(ranked.len());
        }
    }

    /// The best `n` frames of a far query's cell scan by the mean chord
    /// ([`FAR_SCAN_CELLS`]), put in order as far as asked.
    fn cell_ranking(&mut self, n: usize) -> Ranked {
        let index = self.index;
        let scan = far_scan_frames(index);
        let (cq, order) = self.chords();
        nearest_in(
            cq,
            index.cells(),
            index.codes(),
            index.radii(),
            order,
            scan,
            n,
        )
    }

    /// The gids of `g`'s clip within `radius` frames of it.
    fn near(&self, g: u64, radius: u64) -> std::ops::Range<u64> {
        match self.snap.locate(g) {
            Some((clip, _)) => {
                let gids = clip.gids();
                g.saturating_sub(radius).max(gids.start)..(g + radius + 1).min(gids.end)
            }
            None => 0..0,
        }
    }

    /// A whole collapse window around `g` (two buckets either side).
    fn window(&self, g: u64) -> std::ops::Range<u64> {
        let bucket = |clip: &crate::store::StoredClip| -> u64 {
            if self.opts.collapse {
                ((MOMENT_SECONDS / clip.record.frame_time) / 2.0)
                    .round()
                    .max(1.0) as u64
            } else {
                1
            }
        };
        self.near(g, 2 * self.snap.locate(g).map_or(1, |(c, _)| bucket(c)))
    }

    /// Scores `gids` exactly from the store.
    fn score_exactly(&mut self, mut gids: Vec<u64>) -> Result<(), StoreError> {
        gids.sort_unstable();
        gids.dedup();
        for (d, g) in eval_batch(self.snap, self.q, &self.w, &gids)? {
            self.exact.insert(g, d);
        }
        Ok(())
    }

    /// Every frame within a moment of the best 2k moments by the compact
    /// copies, and the frames around the best 3k, scored from the compact
    /// copies; the best 3k exactly (from the store). Then rounds: every
    /// frame of a listed match's collapse window is scored from its compact
    /// copy, and every frame whose compact distance could still beat the
    /// k-th exact one ([`COMPACT_MARGIN`]) exactly, until no frame is
    /// added. The answer and its distances are exact. Returns the top k.
    fn finish(&mut self) -> Result<Vec<(f32, u64)>, StoreError> {
        let k = self.opts.k.max(1);
        let around: Vec<u64> = self
            .top(&self.approx, 2 * k)
            .into_iter()
            .flat_map(|(_, g)| self.window(g))
            .collect();
        self.add_compact(around);
        let best = self.top(&self.approx, 3 * k);
        // The compact copy can move a moment's best frame by a frame or
        // two.
        let near: Vec<u64> = best.iter().flat_map(|&(_, g)| self.near(g, 3)).collect();
        self.add_compact(near);
        self.score_exactly(best.into_iter().map(|(_, g)| g).collect())?;
        // The moment collapse must see every frame that could suppress a
        // listed one, and every frame that could beat the k-th: the frames
        // whose compact distance is within COMPACT_MARGIN of the k-th
        // exact one (a frame that suppresses a listed one is nearer than
        // it). The listed matches' windows are scored from the compact
        // copies so that none of those is missed. Until no new frame is
        // needed (usually once).
        let mut kept = self.top(&self.exact, k);
        for _ in 0..4 {
            let windows: Vec<u64> = kept.iter().flat_map(|&(_, g)| self.window(g)).collect();
            self.add_compact(windows);
            let bar = match kept.last() {
                Some(&(d, _)) if kept.len() == k => d + COMPACT_MARGIN,
                _ => f32::INFINITY,
            };
            let need: Vec<u64> = self
                .approx
                .iter()
                .filter(|&(g, &a)| a <= bar && !self.exact.contains_key(g))
                .map(|(&g, _)| g)
                .collect();
            if need.is_empty() {
                break;
            }
            self.score_exactly(need)?;
            kept = self.top(&self.exact, k);
        }
        Ok(kept)
    }

    /// Scores the frames of `gids` not yet scored either way from their
    /// compact copies; frames the index does not cover (stored after it
    /// was built) are scored exactly from the start.
    fn add_compact(&mut self, gids: Vec<u64>) {
        let items: Vec<u32> = gids
            .into_iter()
            .filter(|g| !self.approx.contains_key(g) && !self.exact.contains_key(g))
            .filter_map(|g| self.index.item_of(g))
            .collect();
        self.add_items(items);
    }
}

/// The exact scan of the clips a filter allows, each clip's chunks read
/// as one key range (a filter that keeps few frames).
fn scan_clips(
    snap: &Snapshot,
    pose: &QueryPose,
    opts: &SearchOptions,
    active: &Active,
) -> Result<SearchResult, StoreError> {
    let ids: Vec<u64> = snap
        .clips
        .iter()
        .filter(|c| active.allows(c.id))
        .map(|c| c.id)
        .collect();
    let mut scored = scan_scored(snap, pose, opts, |f| snap.for_each_chunk_of(&ids, f))?;
    let candidates = scored.len();
    let kept = collapse(snap, &mut scored, opts.k.max(1), opts.collapse, active);
    Ok(SearchResult {
        matches: above(to_matches(snap, &kept), &opts.filter),
        candidates,
        unindexed: 0,
        indexed: false,
    })
}

/// Exact distances of the frames `chunks` visits: the packed frames copied
/// out of the store (a fast sequential read), then decoded and scored in
/// parallel.
fn scan_scored(
    snap: &Snapshot,
    pose: &QueryPose,
    opts: &SearchOptions,
    chunks: impl FnOnce(
        &mut dyn FnMut(&crate::store::StoredClip, u32, crate::store::PackedFrames<'_>),
    ) -> Result<(), StoreError>,
) -> Result<Vec<(f32, u64)>, StoreError> {
    let mut packed: Vec<u8> = Vec::new();
    let mut gids: Vec<u64> = Vec::with_capacity(snap.frame_count() as usize);
    chunks(&mut |clip, first, chunk| {
        packed.extend_from_slice(chunk.bytes());
        gids.extend((0..chunk.len() as u64).map(|k| clip.record.first_gid + first as u64 + k));
    })?;
    let w = direction_weights(&opts.weights);
    let q = pose.directions();
    let frame_bytes = crate::descriptor::packing::FRAME_BYTES;
    Ok(packed
        .par_chunks_exact(frame_bytes)
        .zip(gids.par_iter())
        .map(|(f, &gid)| {
            (
                distance(q, &crate::descriptor::packing::decode_frame(f), &w),
                gid,
            )
        })
        .collect())
}

/// The exhaustive exact scan: every stored frame, the exact distance.
pub fn scan(
    snap: &Snapshot,
    pose: &QueryPose,
    opts: &SearchOptions,
) -> Result<SearchResult, StoreError> {
    let mut scored = scan_scored(snap, pose, opts, |f| snap.for_each_chunk(f))?;
    let candidates = scored.len();
    let active = Active::new(snap, &opts.filter);
    let kept = collapse(snap, &mut scored, opts.k.max(1), opts.collapse, &active);
    Ok(SearchResult {
        matches: above(to_matches(snap, &kept), &opts.filter),
        candidates,
        unindexed: 0,
        indexed: false,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clip::Clip;
    use crate::index::cells::{decode_code, encode_code};

    /// The search ranks by distances to the index file's codes and
    /// scores exactly what could beat the k-th within COMPACT_MARGIN: the
    /// copies must stay that close to the stored frames' distances.
    #[test]
    fn compact_distance_error_is_within_the_margin() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        let clips: Vec<Clip> = [
            "cmu_01_01_cgspeed.bvh",
            "cmu_12_01_walk.bvh",
            "fair_dab_zup.bvh",
            "pybvh_test3_fingers.bvh",
        ]
        .iter()
        .map(|f| Clip::open(&dir.join(f)).expect("fixture"))
        .collect();
        let w = direction_weights(&Weights::default());
        let (mut worst, mut pairs) = (0.0f32, 0usize);
        let mut queries = Vec::new();
        for c in &clips {
            for f in (0..c.frame_count()).step_by(c.frame_count().div_ceil(8)) {
                queries.push(QueryPose::of_frame(c, f));
            }
        }
        for c in &clips {
            for f in 0..c.frame_count() {
                let dirs = c.directions(f);
                let exact = quantise(&dirs);
                let compact = decode_code(&encode_code(&dirs));
                for q in &queries {
                    let a = distance(q.directions(), &exact, &w);
                    let b = distance(q.directions(), &compact, &w);
                    worst = worst.max((a - b).abs());
                    pairs += 1;
                }
            }
        }
        assert!(pairs > 10_000, "{pairs} pairs");
        assert!(
            worst < COMPACT_MARGIN,
            "compact copies move a distance by {worst} (margin {COMPACT_MARGIN}) over {pairs} pairs"
        );
        eprintln!("largest compact error {worst:.5} over {pairs} pairs");
    }
}
