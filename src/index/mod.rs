//! The index: a kd-tree over a 12-number key per frame, kept in a file
//! beside the store (`<store>.kdtree`), memory-mapped and read zero-copy.
//! Derived state: rebuilt from the store, never the only copy of anything.
//!
//! # The key
//!
//! A frame's directions (`descriptor`) are turned about the up axis so that
//! its hip line points along +X: heading is gone, and the 48 coordinates,
//! each direction scaled by its weight (so that the key's Euclidean
//! distance at that turn is at most the weighted chord sum), have the same
//! layout for every skeleton. The key is the projection of those 48
//! numbers onto their 12 principal components, fitted on a sample of stored
//! frames when the index is built and kept in the index file. Euclidean
//! distance between keys tracks the aligned pose distance closely for
//! similar poses; the search (`crate::query`) takes the nearest keys as
//! candidates and reranks them by the aligned distance. The turn, the
//! weights and the candidate count were chosen by measurement against the
//! exhaustive scan (`benches/eval`, `examples/miss_list.rs`; ARCHITECTURE.md
//! "The index key").

pub mod cells;

use crate::descriptor::{DIRECTIONS, Directions, base_weights, filled};
use crate::store::{Snapshot, StoreError};
use cells::{CENTRE, CODE_BYTES, Cells, ChordQuery, decode_code, encode_code};
use kiddo::kd_tree::{ArchivedKdTree, KdTree};
use kiddo::leaf_strategy::VecOfArenas;
use kiddo::{Eytzinger, SquaredEuclidean};
use rayon::prelude::*;
use std::num::NonZero;
use std::path::{Path, PathBuf};

/// Dimensions of the key. Measured with descriptor version 3 at 1M frames,
/// 100 candidates, 100 queries (`cargo run --release --example miss_list
/// -- STORE 100` with this constant changed): 8 dimensions recall@10 0.884
/// at a 3.9 ms median, 12: 0.990 at 7.5 ms, 16: 0.980 at 9.3 ms (the
/// kd-tree's leaf scans dominate above 12; version 2 measured the same
/// order).
pub const KEY_DIMS: usize = 12;
pub type Key = [f32; KEY_DIMS];
/// Coordinates of a turned, weighted pose.
pub const FLAT: usize = 3 * DIRECTIONS;
pub type Flat = [f32; FLAT];
/// Partial sums of [`dot`].
const DOT_LANES: usize = 8;

/// `a . b` in [`DOT_LANES`] partial sums, so that the loop vectorises (one
/// running sum is a chain of 48 dependent additions): a key's row times
/// the centred pose, a point times a cell centre.
#[inline(always)]
pub(crate) fn dot(a: &Flat, b: &Flat) -> f32 {
    let mut acc = [0.0f32; DOT_LANES];
    for h in 0..FLAT / DOT_LANES {
        for (l, s) in acc.iter_mut().enumerate() {
            *s += a[h * DOT_LANES + l] * b[h * DOT_LANES + l];
        }
    }
    acc.iter().sum()
}

/// Frames sampled (evenly) to fit the projection.
const FIT_SAMPLES: usize = 100_000;

type Tree = KdTree<f32, u32, Eytzinger, VecOfArenas<f32, u32, KEY_DIMS, 32>, KEY_DIMS, 32>;
type ArchivedTree =
    ArchivedKdTree<f32, u32, Eytzinger, VecOfArenas<f32, u32, KEY_DIMS, 32>, KEY_DIMS, 32>;

/// Each direction's scale in the key: the square root of its weight, so
/// that squared key distances weigh each bone's squared chord by the
/// bone's weight, as the distance weighs its chord.
fn key_scales() -> [f32; DIRECTIONS] {
    base_weights()
}

/// A pose's directions turned about +Y by `theta` (glam's
/// `from_rotation_y`), each scaled by [`key_scales`], flattened.
pub fn turned_flat(d: &Directions, theta: f32) -> Flat {
    let w = key_scales();
    let mut f = [0.0f32; FLAT];
    for (i, p) in cells::turned(&filled(d), theta).iter().enumerate() {
        f[3 * i] = w[i] * p.x;
        f[3 * i + 1] = w[i] * p.y;
        f[3 * i + 2] = w[i] * p.z;
    }
    f
}

/// A pose turned so that its hip line points along +X.
pub fn hip_flat(d: &Directions) -> Flat {
    turned_flat(d, cells::hip_turn(d))
}

/// The linear map from a turned pose to its key: subtract the mean,
/// project on the principal axes.
#[derive(Clone, Debug, PartialEq)]
pub struct Projection {
    pub mean: Vec<f32>,
    /// `KEY_DIMS` rows of `FLAT`, orthonormal, by decreasing variance.
    pub basis: Vec<f32>,
}

impl Projection {
    /// The key of a turned pose: each row's [`dot`] with the centred pose
    /// (a single running sum was about half of the index build's "keys and
    /// codes" phase).
    pub fn key(&self, flat: &Flat) -> Key {
        let mean: &Flat = self.mean[..FLAT].try_into().expect("the mean");
        let centred: Flat = std::array::from_fn(|i| flat[i] - mean[i]);
        std::array::from_fn(|j| {
            let row: &Flat = self.basis[j * FLAT..(j + 1) * FLAT]
                .try_into()
                .expect("a row");
            dot(row, &centred)
        })
    }

    pub fn key_of(&self, d: &Directions) -> Key {
        self.key(&hip_flat(d))
    }

    /// Fits the principal axes on sample poses (each turned by
    /// [`hip_flat`]).
    pub fn fit_poses(poses: &[Directions]) -> Projection {
        let flats: Vec<Flat> = poses.iter().map(hip_flat).collect();
        Projection::fit(&flats)
    }

    /// Principal components of `flats` (Jacobi eigen-decomposition of the
    /// covariance, in f64).
    pub fn fit(flats: &[Flat]) -> Projection {
        Projection::fit_rows(flats, KEY_DIMS)
    }

    /// Like [`Projection::fit`] with `rows` principal axes.
    pub fn fit_rows(flats: &[Flat], rows: usize) -> Projection {
        let n = flats.len().max(1) as f64;
        let mut mean = vec![0.0f64; FLAT];
        for f in flats {
            for (m, x) in mean.iter_mut().zip(f) {
                *m += *x as f64;
            }
        }
        for m in mean.iter_mut() {
            *m /= n;
        }
        let mut cov = vec![0.0f64; FLAT * FLAT];
        let mut d = [0.0f64; FLAT];
        for f in flats {
            for i in 0..FLAT {
                d[i] = f[i] as f64 - mean[i];
            }
            for i in 0..FLAT {
                let di = d[i];
                let row = &mut cov[i * FLAT..(i + 1) * FLAT];
                for j in i..FLAT {
                    row[j] += di * d[j];
                }
            }
        }
        for i in 0..FLAT {
            for j in i..FLAT {
                let v = cov[i * FLAT + j] / n;
                cov[i * FLAT + j] = v;
                cov[j * FLAT + i] = v;
            }
        }
        let (values, vectors) = jacobi_eigen(cov, FLAT);
        let mut order: Vec<usize> = (0..FLAT).collect();
        order.sort_by(|&a, &b| values[b].total_cmp(&values[a]));
        let mut basis = Vec::with_capacity(rows * FLAT);
        for &c in order.iter().take(rows) {
            for r in 0..FLAT {
                basis.push(vectors[r * FLAT + c] as f32);
            }
        }
        let mean: Vec<f32> = mean.into_iter().map(|m| m as f32).collect();
        Projection { mean, basis }
    }
}

/// Eigenvalues and eigenvectors (columns of the returned row-major matrix)
/// of a symmetric `n x n` matrix, by cyclic Jacobi rotations.
fn jacobi_eigen(mut a: Vec<f64>, n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut v = vec![0.0f64; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _sweep in 0..60 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * n + j] * a[i * n + j])
            .sum();
        let diag: f64 = (0..n).map(|i| a[i * n + i] * a[i * n + i]).sum();
        if off <= 1e-22 * diag.max(1e-300) {
            break;
        }
        for p in 0..n {
            for q in (p + 1)..n {
                let apq = a[p * n + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let app = a[p * n + p];
                let aqq = a[q * n + q];
                let theta = (aqq - app) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let akp = a[k * n + p];
                    let akq = a[k * n + q];
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let apk = a[p * n + k];
                    let aqk = a[q * n + k];
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let vkp = v[k * n + p];
                    let vkq = v[k * n + q];
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ((0..n).map(|i| a[i * n + i]).collect(), v)
}

/// Squared Euclidean distance of two keys (what the tree ranks by).
pub fn key_distance(a: &Key, b: &Key) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum()
}

/// Reading or writing the index file failed.
#[derive(Debug, thiserror::Error)]
pub enum IndexError {
    #[error("{}: {error}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        error: std::io::Error,
    },
    /// The kd-tree could not be built or serialised.
    #[error("the index's kd-tree: {detail}")]
    Tree { detail: String },
    #[error("{}: not a usable index file ({detail}); it is rebuilt from the store", path.display())]
    Invalid { path: PathBuf, detail: String },
    #[error(transparent)]
    Store(#[from] StoreError),
}

const MAGIC: &[u8; 8] = b"POSEDBKD";
const FORMAT: u32 = 9;
const KIDDO: &str = "kiddo-6.3";
const HEADER: usize = 96;
/// Projection floats after the header: mean, then the basis rows.
const PROJ_FLOATS: usize = FLAT + KEY_DIMS * FLAT;
const TREE_ALIGN: usize = 4096;

/// The index file of a store.
pub fn index_path(store: &Path) -> PathBuf {
    let mut s = store.as_os_str().to_owned();
    s.push(".kdtree");
    PathBuf::from(s)
}

/// What the search needs from an index. Items are stored cell by cell
/// ([`Cells`]); within a cell by pattern, radius and gid
/// ([`cells::arrange`]).
pub trait KeyIndex: Sync {
    /// The key of a pose.
    fn key_of(&self, d: &Directions) -> Key;
    /// The `n` keys nearest `q`: (squared key distance, item), nearest
    /// first.
    fn nearest(&self, q: &Key, n: usize) -> Vec<(f32, u32)>;
    /// The global frame id of an item.
    fn gid(&self, item: u32) -> u64;
    /// The item of a global frame id, if the index holds it.
    fn item_of(&self, gid: u64) -> Option<u32>;
    /// The compact copy of an item's frame: its code
    /// ([`cells::CODE_BYTES`]).
    fn frame(&self, item: u32) -> &[u8] {
        let o = item as usize * CODE_BYTES;
        &self.codes()[o..o + CODE_BYTES]
    }
    /// Every item's code, in item order.
    fn codes(&self) -> &[u8];
    /// Every item's radius byte about its cell's centre, in item order
    /// ([`cells::radius_byte`]).
    fn radii(&self) -> &[u8];
    /// The cells the items are stored by.
    fn cells(&self) -> &Cells;
    /// The compact copy of an item's frame, decoded (turned to its hip
    /// line: the distance does not depend on that turn).
    fn directions(&self, item: u32) -> Directions {
        decode_code(self.frame(item))
    }
    /// The `n` items of lowest mean chord to `d` turned as the far search
    /// turns it (`ChordQuery::toward_nearest`), scanning the nearest cells
    /// until at least `scan` items were scored: (mean chord, item), best
    /// first.
    fn nearest_by_chords(
        &self,
        d: &Directions,
        weights: &[f32; DIRECTIONS],
        scan: usize,
        n: usize,
    ) -> Vec<(f32, u32)> {
        let (q, mut order) = ChordQuery::toward_nearest(d, weights, self.cells());
        cells::nearest_in(
            &q,
            self.cells(),
            self.codes(),
            self.radii(),
            &mut order,
            scan,
            n,
        )
        .into_sorted()
    }
    /// Items in the index.
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// `next_gid` of the store when the index was built: frames with a gid
    /// at or past it are not in the index.
    fn covers_below(&self) -> u64;
}

/// An index built in memory.
pub struct OwnedIndex {
    tree: Tree,
    /// Each item's gid (items are in cell order).
    gids: Vec<u32>,
    /// The items by ascending gid.
    by_gid: Vec<u32>,
    /// `CODE_BYTES` per item.
    codes: Vec<u8>,
    /// A radius byte per item.
    radii: Vec<u8>,
    cells: Cells,
    next_gid: u64,
    projection: Projection,
}

/// The index file, memory-mapped.
pub struct MappedIndex {
    map: memmap2::Mmap,
    n: usize,
    gids_off: usize,
    by_gid_off: usize,
    codes_off: usize,
    radii_off: usize,
    tree_off: usize,
    tree_len: usize,
    generation: u64,
    next_gid: u64,
    projection: Projection,
    cells: Cells,
}

fn nonzero(n: usize) -> NonZero<usize> {
    NonZero::new(n.max(1)).expect("n >= 1")
}

/// The item of `gid` by binary search over the items sorted by gid
/// (`None` also for an out-of-range entry of a damaged file), among the
/// places it can have: the `n` gids are distinct and below `next_gid`,
/// so the one at place `r` is at least `r` and at most `r` plus the
/// `next_gid - n` gids no item holds (removed clips). A store without
/// removed clips has its item at place `gid`: two reads, not two a step
/// of a search over all (at 1M frames, 20 steps of reads far apart).
fn find_item(
    n: usize,
    next_gid: u64,
    gid: u64,
    by_gid: impl Fn(usize) -> u32,
    gid_of: impl Fn(u32) -> Option<u32>,
) -> Option<u32> {
    let g = u32::try_from(gid).ok()?;
    let gaps = next_gid.saturating_sub(n as u64);
    let mut hi = usize::try_from(gid).map_or(n, |i| i.saturating_add(1).min(n));
    let mut lo = usize::try_from(gid.saturating_sub(gaps)).map_or(hi, |i| i.min(hi));
    while lo < hi {
        let mid = (lo + hi) / 2;
        let item = by_gid(mid);
        match gid_of(item)?.cmp(&g) {
            std::cmp::Ordering::Less => lo = mid + 1,
            std::cmp::Ordering::Greater => hi = mid,
            std::cmp::Ordering::Equal => return Some(item),
        }
    }
    None
}

impl KeyIndex for OwnedIndex {
    fn key_of(&self, d: &Directions) -> Key {
        self.projection.key_of(d)
    }
    fn nearest(&self, q: &Key, n: usize) -> Vec<(f32, u32)> {
        if self.gids.is_empty() {
            return Vec::new();
        }
        self.tree
            .query(q)
            .nearest_n::<SquaredEuclidean<f32>>(nonzero(n))
            .execute()
            .into_iter()
            .map(|r| (r.distance, r.item))
            .collect()
    }
    fn gid(&self, item: u32) -> u64 {
        self.gids[item as usize] as u64
    }
    fn item_of(&self, gid: u64) -> Option<u32> {
        find_item(
            self.gids.len(),
            self.next_gid,
            gid,
            |i| self.by_gid[i],
            |it| self.gids.get(it as usize).copied(),
        )
    }
    fn codes(&self) -> &[u8] {
        &self.codes
    }
    fn radii(&self) -> &[u8] {
        &self.radii
    }
    fn cells(&self) -> &Cells {
        &self.cells
    }
    fn len(&self) -> usize {
        self.gids.len()
    }
    fn covers_below(&self) -> u64 {
        self.next_gid
    }
}

impl MappedIndex {
    fn u32_at(&self, o: usize) -> u32 {
        u32::from_le_bytes(self.map[o..o + 4].try_into().expect("4 bytes"))
    }

    fn tree(&self) -> &ArchivedTree {
        let bytes = &self.map[self.tree_off..self.tree_off + self.tree_len];
        // SAFETY: `load` ran `rkyv::access` (the checked, validating access)
        // on exactly these bytes of this read-only mapping, which the
        // process never changes and which no writer truncates (index files
        // are replaced by rename, never rewritten in place).
        unsafe { rkyv::access_unchecked::<ArchivedTree>(bytes) }
    }

    /// The map from clouds to keys.
    pub fn projection(&self) -> &Projection {
        &self.projection
    }

    /// The store generation the index was built at.
    pub fn generation(&self) -> u64 {
        self.generation
    }
}

impl KeyIndex for MappedIndex {
    fn key_of(&self, d: &Directions) -> Key {
        self.projection.key_of(d)
    }
    fn nearest(&self, q: &Key, n: usize) -> Vec<(f32, u32)> {
        if self.n == 0 {
            return Vec::new();
        }
        self.tree()
            .query(q)
            .nearest_n::<SquaredEuclidean<f32>>(nonzero(n))
            .execute()
            .into_iter()
            .map(|r| (r.distance, r.item))
            .collect()
    }
    fn gid(&self, item: u32) -> u64 {
        self.u32_at(self.gids_off + 4 * item as usize) as u64
    }
    fn item_of(&self, gid: u64) -> Option<u32> {
        find_item(
            self.n,
            self.next_gid,
            gid,
            |i| self.u32_at(self.by_gid_off + 4 * i),
            |it| ((it as usize) < self.n).then(|| self.u32_at(self.gids_off + 4 * it as usize)),
        )
    }
    fn codes(&self) -> &[u8] {
        &self.map[self.codes_off..self.codes_off + self.n * CODE_BYTES]
    }
    fn radii(&self) -> &[u8] {
        &self.map[self.radii_off..self.radii_off + self.n]
    }
    fn cells(&self) -> &Cells {
        &self.cells
    }
    fn len(&self) -> usize {
        self.n
    }
    fn covers_below(&self) -> u64 {
        self.next_gid
    }
}

/// Fits the projection on an even sample of the live frames.
pub fn fit_projection(snap: &Snapshot) -> Result<Projection, StoreError> {
    fit_projection_in(snap, read_runs(), FIT_SAMPLES)
}

/// Runs of clips the index build reads at once (see
/// [`Snapshot::clip_runs`]): a few a thread, so that one slow run does not
/// leave a core idle.
fn read_runs() -> usize {
    4 * rayon::current_num_threads()
}

/// Each run of `snap.clip_runs(parts)` and the number of frames before it.
fn runs_at(snap: &Snapshot, parts: usize) -> Vec<(std::ops::Range<usize>, usize)> {
    let mut at = 0usize;
    snap.clip_runs(parts)
        .into_iter()
        .map(|r| {
            let before = at;
            at += snap.clips()[r.clone()]
                .iter()
                .map(|c| c.record.frame_count as usize)
                .sum::<usize>();
            (r, before)
        })
        .collect()
}

/// [`fit_projection`] on about `samples` frames, with the store read in
/// `parts` runs at once: whatever the runs, the sample is every `step`-th
/// frame in store order, so the fit is the same.
pub fn fit_projection_in(
    snap: &Snapshot,
    parts: usize,
    samples: usize,
) -> Result<Projection, StoreError> {
    let n = snap.frame_count() as usize;
    let step = n.div_ceil(samples.max(1)).max(1);
    let sampled: Vec<Vec<Directions>> = runs_at(snap, parts)
        .into_par_iter()
        .map(|(run, before)| {
            let mut poses = Vec::new();
            let mut k = before;
            snap.for_each_chunk_in(run, |_, _, frames| {
                // The first of the chunk's frames on the step.
                let first = k.next_multiple_of(step) - k;
                for f in (first..frames.len()).step_by(step) {
                    poses.push(frames.get(f));
                }
                k += frames.len();
            })?;
            Ok(poses)
        })
        .collect::<Result<_, StoreError>>()?;
    Ok(Projection::fit_poses(&sampled.concat()))
}

/// Keys, gids (ascending) and codes of every live frame.
pub struct Collected {
    pub keys: Vec<Key>,
    pub gids: Vec<u32>,
    /// `CODE_BYTES` per frame.
    pub codes: Vec<u8>,
}

/// Collects the keys of every live frame (see [`Collected`]): the store
/// is read in runs of clips at once ([`Snapshot::clip_runs`]), each run's
/// frames decoded, keyed and coded where they land in the lists. Before,
/// one thread read the whole store while the others waited for each
/// batch: at 10M frames about 1.5 of the 2 cores were busy.
pub fn collect_keys(snap: &Snapshot, proj: &Projection) -> Result<Collected, StoreError> {
    collect_keys_in(snap, proj, read_runs())
}

/// [`collect_keys`] with the store read in `parts` runs at once, each
/// keyed and coded into its own part of the lists: the same lists.
pub fn collect_keys_in(
    snap: &Snapshot,
    proj: &Projection,
    parts: usize,
) -> Result<Collected, StoreError> {
    let n = snap.frame_count() as usize;
    let mut out = Collected {
        keys: vec![[0.0; KEY_DIMS]; n],
        gids: vec![0; n],
        codes: vec![0; n * CODE_BYTES],
    };
    let runs = runs_at(snap, parts);
    // Each run's own part of the three lists.
    let mut pieces = Vec::with_capacity(runs.len());
    let (mut keys, mut gids, mut codes) =
        (&mut out.keys[..], &mut out.gids[..], &mut out.codes[..]);
    for (i, (run, before)) in runs.iter().enumerate() {
        let len = runs.get(i + 1).map_or(n, |r| r.1) - before;
        let (k, rest_k) = std::mem::take(&mut keys).split_at_mut(len);
        let (g, rest_g) = std::mem::take(&mut gids).split_at_mut(len);
        let (c, rest_c) = std::mem::take(&mut codes).split_at_mut(len * CODE_BYTES);
        (keys, gids, codes) = (rest_k, rest_g, rest_c);
        pieces.push((run.clone(), k, g, c));
    }
    pieces
        .into_par_iter()
        .try_for_each(|(run, keys, gids, codes)| {
            let mut at = 0usize;
            snap.for_each_chunk_in(run, |clip, first, chunk| {
                let base = clip.record.first_gid + first as u64;
                for f in 0..chunk.len() {
                    // Past its frames only in a store whose chunks and
                    // records disagree: counted, reported below.
                    if at < keys.len() {
                        let d = chunk.get(f);
                        keys[at] = proj.key_of(&d);
                        codes[at * CODE_BYTES..][..CODE_BYTES].copy_from_slice(&encode_code(&d));
                        gids[at] = (base + f as u64) as u32;
                    }
                    at += 1;
                }
            })?;
            if at != keys.len() {
                return Err(snap.damaged(format!(
                    "the descriptor chunks hold {at} frames where the clips' records count {}",
                    keys.len()
                )));
            }
            Ok(())
        })?;
    // Runs come in clip id order and chunks in (clip id, chunk) order;
    // clip ids and first gids grow together, so gids ascend.
    debug_assert!(out.gids.windows(2).all(|w| w[0] < w[1]));
    Ok(out)
}

/// Builds the index of a snapshot in memory.
pub fn build(snap: &Snapshot) -> Result<OwnedIndex, IndexError> {
    read_for_build(snap)?.build()
}

/// What an index build reads of a snapshot: the rest of the build needs
/// the store no more (ingest compacts it meanwhile).
pub struct ReadForBuild {
    projection: Projection,
    collected: Collected,
    next_gid: u64,
}

/// The projection fitted on `snap` and its frames' keys and codes.
pub fn read_for_build(snap: &Snapshot) -> Result<ReadForBuild, StoreError> {
    let projection = fit_projection(snap)?;
    let collected = collect_keys(snap, &projection)?;
    Ok(ReadForBuild {
        projection,
        collected,
        next_gid: snap.next_gid,
    })
}

impl ReadForBuild {
    /// The index ([`build_from`]).
    pub fn build(self) -> Result<OwnedIndex, IndexError> {
        build_from(self.collected, self.next_gid, self.projection)
    }

    /// The index with `cells` cells ([`build_from_cells`]).
    pub fn build_with_cells(self, cells: usize) -> Result<OwnedIndex, IndexError> {
        build_from_cells(self.collected, self.next_gid, self.projection, cells)
    }
}

/// Items whose codes one parallel step of [`build_from`] gathers.
const GATHER_BLOCK: usize = 4096;

/// Builds an index from collected frames (gids ascending): fits the cells,
/// stores the items cell by cell, builds the tree over their keys.
pub fn build_from(
    collected: Collected,
    next_gid: u64,
    projection: Projection,
) -> Result<OwnedIndex, IndexError> {
    let cells = cells::cell_count(collected.gids.len());
    build_from_cells(collected, next_gid, projection, cells)
}

/// [`build_from`] with `cells` cells ([`cells::fit_and_assign_cells`])
/// instead of [`cells::cell_count`]'s.
pub fn build_from_cells(
    collected: Collected,
    next_gid: u64,
    projection: Projection,
    cells: usize,
) -> Result<OwnedIndex, IndexError> {
    let Collected { keys, gids, codes } = collected;
    let n = gids.len();
    let (centres, of) = cells::fit_and_assign_cells(&codes, &base_weights(), cells);
    // Each item's row among the collected frames, by cell, pattern and
    // radius ([`cells::arrange`]); and each row's item.
    let cells::Arranged {
        cells,
        rows: row_of,
        radii,
    } = cells::arrange(&codes, centres, &of);
    drop(of);
    let mut by_gid = vec![0u32; n];
    for (it, &r) in row_of.iter().enumerate() {
        by_gid[r as usize] = it as u32;
    }
    // One list at a time, each dropped once gathered: at 10M frames the
    // keys and the codes are 481 MB each, and holding both lists twice
    // was the build's peak.
    let new_gids: Vec<u32> = row_of.par_iter().map(|&r| gids[r as usize]).collect();
    drop(gids);
    let mut new_codes = vec![0u8; n * CODE_BYTES];
    new_codes
        .par_chunks_mut(GATHER_BLOCK * CODE_BYTES)
        .zip(row_of.par_chunks(GATHER_BLOCK))
        .for_each(|(out, rows)| {
            for (o, &r) in out.chunks_exact_mut(CODE_BYTES).zip(rows) {
                o.copy_from_slice(&codes[r as usize * CODE_BYTES..][..CODE_BYTES]);
            }
        });
    drop(codes);
    let new_keys: Vec<Key> = row_of.par_iter().map(|&r| keys[r as usize]).collect();
    drop((keys, row_of));
    let src: &[Key] = if new_keys.is_empty() {
        &[[0.0; KEY_DIMS]]
    } else {
        &new_keys
    };
    let tree = Tree::new_from_slice(src).map_err(|e| IndexError::Tree {
        detail: format!("construction: {e}"),
    })?;
    Ok(OwnedIndex {
        tree,
        gids: new_gids,
        by_gid,
        codes: new_codes,
        radii,
        cells,
        next_gid,
        projection,
    })
}

/// Byte offsets of the sections after the header (schema.md section 6).
struct Layout {
    offsets: usize,
    gids: usize,
    by_gid: usize,
    codes: usize,
    radii: usize,
    tree: usize,
}

impl Layout {
    fn of(n: usize, cells: usize, runs: usize) -> Layout {
        let offsets = HEADER + 4 * PROJ_FLOATS + 4 * CENTRE * cells;
        // Offsets and first runs (cells + 1 each), run starts (runs + 1)
        // and patterns (runs).
        let gids = offsets + 4 * (2 * (cells + 1) + 2 * runs + 1);
        let by_gid = gids + 4 * n;
        let codes = by_gid + 4 * n;
        let radii = codes + CODE_BYTES * n;
        let tree = (radii + n).div_ceil(TREE_ALIGN) * TREE_ALIGN;
        Layout {
            offsets,
            gids,
            by_gid,
            codes,
            radii,
            tree,
        }
    }
}

/// Writes the index file atomically (temporary file, fsync, rename). The
/// layout is in schema.md.
pub fn write(path: &Path, index: &OwnedIndex, generation: u64) -> Result<(), IndexError> {
    let io = |error: std::io::Error| IndexError::Io {
        path: path.to_path_buf(),
        error,
    };
    let n = index.gids.len();
    let cells = index.cells.len();
    let runs = index.cells.patterns.len();
    let at = Layout::of(n, cells, runs);
    // The header and the float sections are small and assembled here; the
    // per-frame sections (tens of MB a million frames) and the tree are
    // written from where they are, not copied into one buffer first.
    let mut head = Vec::with_capacity(at.gids);
    head.extend_from_slice(MAGIC);
    head.extend_from_slice(&FORMAT.to_le_bytes());
    head.extend_from_slice(&(KEY_DIMS as u32).to_le_bytes());
    head.extend_from_slice(&generation.to_le_bytes());
    head.extend_from_slice(&index.next_gid.to_le_bytes());
    head.extend_from_slice(&(n as u64).to_le_bytes());
    // The tree's length, known once it is serialised (written last).
    let tree_len_at = head.len();
    head.extend_from_slice(&0u64.to_le_bytes());
    let mut kid = [0u8; 16];
    kid[..KIDDO.len()].copy_from_slice(KIDDO.as_bytes());
    head.extend_from_slice(&kid);
    head.extend_from_slice(&(cells as u32).to_le_bytes());
    head.extend_from_slice(&(runs as u32).to_le_bytes());
    head.resize(HEADER, 0);
    let p = &index.projection;
    for v in p.mean.iter().chain(&p.basis).chain(&index.cells.centres) {
        head.extend_from_slice(&v.to_le_bytes());
    }
    debug_assert_eq!(head.len(), at.offsets);
    let tmp = {
        let mut s = path.as_os_str().to_owned();
        s.push(format!(".tmp{}", std::process::id()));
        PathBuf::from(s)
    };
    use std::io::{Seek, Write};
    let file = std::fs::File::create(&tmp).map_err(io)?;
    // The tree is serialised straight into its place in the file, through
    // a second handle, while the other sections are written before it: its
    // bytes are never held in memory (at 10M frames 520 MB: held, they put
    // the write's peak above the build's).
    let (tree_len, sections) = rayon::join(
        || -> Result<usize, IndexError> {
            let mut t = std::fs::OpenOptions::new()
                .write(true)
                .open(&tmp)
                .map_err(io)?;
            t.seek(std::io::SeekFrom::Start(at.tree as u64))
                .map_err(io)?;
            let mut out = TreeOut::new(t);
            let serialised =
                rkyv::api::high::to_bytes_in::<_, rkyv::rancor::Error>(&index.tree, &mut out);
            if let Err(e) = serialised {
                return Err(match out.error.take() {
                    Some(error) => io(error),
                    None => IndexError::Tree {
                        detail: format!("serialising: {e}"),
                    },
                });
            }
            let len = out.pos;
            out.finish().map_err(io)?;
            Ok(len)
        },
        || -> Result<_, IndexError> {
            let mut f = std::io::BufWriter::with_capacity(1 << 20, file);
            let mut scratch = Vec::new();
            f.write_all(&head).map_err(io)?;
            for table in [
                &index.cells.offsets,
                &index.cells.first_run,
                &index.cells.run_starts,
                &index.cells.patterns,
            ] {
                f.write_all(le_bytes(table, &mut scratch)).map_err(io)?;
            }
            f.write_all(le_bytes(&index.gids, &mut scratch))
                .map_err(io)?;
            f.write_all(le_bytes(&index.by_gid, &mut scratch))
                .map_err(io)?;
            f.write_all(&index.codes).map_err(io)?;
            f.write_all(&index.radii).map_err(io)?;
            let padding = at.tree - (at.radii + index.radii.len());
            f.write_all(&vec![0u8; padding]).map_err(io)?;
            f.into_inner().map_err(|e| io(e.into_error()))
        },
    );
    let (tree_len, mut f) = (tree_len?, sections?);
    f.seek(std::io::SeekFrom::Start(tree_len_at as u64))
        .map_err(io)?;
    f.write_all(&(tree_len as u64).to_le_bytes()).map_err(io)?;
    f.sync_all().map_err(io)?;
    drop(f);
    std::fs::rename(&tmp, path).map_err(io)?;
    Ok(())
}

/// The tree's bytes on their way into the index file. rkyv hands them
/// over a few bytes at a time (each coordinate of each point), so they are
/// gathered here and written in large pieces: through rkyv's `IoWriter`
/// over a `BufWriter` the calls alone took 0.5 s for the 55 MB tree of 1M
/// frames. The first I/O error is kept, so that a failed write names it
/// (rkyv's error only wraps it).
struct TreeOut {
    file: std::fs::File,
    buf: Vec<u8>,
    pos: usize,
    error: Option<std::io::Error>,
}

/// Bytes [`TreeOut`] gathers before a write.
const TREE_BUFFER: usize = 1 << 20;

impl TreeOut {
    fn new(file: std::fs::File) -> TreeOut {
        TreeOut {
            file,
            buf: Vec::with_capacity(TREE_BUFFER),
            pos: 0,
            error: None,
        }
    }

    /// `bytes` written to the file after those gathered.
    #[cold]
    fn write_through(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        use std::io::Write;
        self.file.write_all(&self.buf)?;
        self.buf.clear();
        if bytes.len() >= TREE_BUFFER {
            self.file.write_all(bytes)
        } else {
            self.buf.extend_from_slice(bytes);
            Ok(())
        }
    }

    /// Writes what is gathered; returns the file.
    fn finish(mut self) -> std::io::Result<std::fs::File> {
        self.write_through(&[])?;
        Ok(self.file)
    }
}

impl rkyv::ser::Positional for TreeOut {
    fn pos(&self) -> usize {
        self.pos
    }
}

impl<E: rkyv::rancor::Source> rkyv::ser::Writer<E> for TreeOut {
    #[inline]
    fn write(&mut self, bytes: &[u8]) -> Result<(), E> {
        if self.buf.len() + bytes.len() <= TREE_BUFFER {
            self.buf.extend_from_slice(bytes);
        } else {
            // rkyv's error gets the kind; the error itself is kept.
            self.write_through(bytes).map_err(|e| {
                let kind = e.kind();
                self.error.get_or_insert(e);
                E::new(std::io::Error::from(kind))
            })?;
        }
        self.pos += bytes.len();
        Ok(())
    }
}

/// `values` as little-endian bytes: the values' own memory on a
/// little-endian machine, else converted into `scratch`.
fn le_bytes<'a>(values: &'a [u32], scratch: &'a mut Vec<u8>) -> &'a [u8] {
    if cfg!(target_endian = "little") {
        bytemuck::cast_slice(values)
    } else {
        scratch.clear();
        scratch.extend(values.iter().flat_map(|v| v.to_le_bytes()));
        scratch
    }
}

/// Loads the index file: `Ok(None)` if there is none.
pub fn load(path: &Path) -> Result<Option<MappedIndex>, IndexError> {
    let invalid = |detail: String| IndexError::Invalid {
        path: path.to_path_buf(),
        detail,
    };
    let file = match std::fs::File::open(path) {
        Ok(f) => f,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => {
            return Err(IndexError::Io {
                path: path.to_path_buf(),
                error: e,
            });
        }
    };
    // SAFETY: the mapping is read-only; index files are only ever replaced
    // by rename, so the mapped inode is never truncated or rewritten.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|error| IndexError::Io {
        path: path.to_path_buf(),
        error,
    })?;
    if map.len() < HEADER + 4 * PROJ_FLOATS || &map[..8] != MAGIC {
        return Err(invalid("bad magic or too short".into()));
    }
    let u32_at = |o: usize| u32::from_le_bytes(map[o..o + 4].try_into().expect("4"));
    let u64_at = |o: usize| u64::from_le_bytes(map[o..o + 8].try_into().expect("8"));
    if u32_at(8) != FORMAT || u32_at(12) != KEY_DIMS as u32 {
        return Err(invalid(format!(
            "format {} with {} dimensions",
            u32_at(8),
            u32_at(12)
        )));
    }
    if &map[48..48 + KIDDO.len()] != KIDDO.as_bytes() {
        return Err(invalid("written by another kiddo version".into()));
    }
    let generation = u64_at(16);
    let next_gid = u64_at(24);
    let n = u64_at(32) as usize;
    let tree_len = u64_at(40) as usize;
    let cell_count = u32_at(64) as usize;
    let runs = u32_at(68) as usize;
    if n > u32::MAX as usize
        || cell_count == 0
        || cell_count > cells::MAX_CELLS
        || runs > n + cell_count
    {
        return Err(invalid(format!(
            "{n} items in {cell_count} cells of {runs} runs"
        )));
    }
    let at = Layout::of(n, cell_count, runs);
    if at.tree.checked_add(tree_len) != Some(map.len()) {
        return Err(invalid(format!(
            "length {} does not match its header ({} items, {tree_len} tree bytes)",
            map.len(),
            n
        )));
    }
    let floats_end = HEADER + 4 * PROJ_FLOATS + 4 * CENTRE * cell_count;
    let floats: Vec<f32> = map[HEADER..floats_end]
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().expect("4")))
        .collect();
    if floats.iter().any(|f| !f.is_finite()) {
        return Err(invalid("non-finite projection or cell centres".into()));
    }
    debug_assert_eq!(floats_end, at.offsets);
    let table = |from: usize, len: usize| -> Vec<u32> {
        map[from..from + 4 * len]
            .chunks_exact(4)
            .map(|b| u32::from_le_bytes(b.try_into().expect("4")))
            .collect()
    };
    let offsets = table(at.offsets, cell_count + 1);
    let first_run = table(at.offsets + 4 * (cell_count + 1), cell_count + 1);
    let run_starts = table(at.offsets + 8 * (cell_count + 1), runs + 1);
    let patterns = table(at.offsets + 8 * (cell_count + 1) + 4 * (runs + 1), runs);
    if offsets.first() != Some(&0)
        || offsets.last().map(|&o| o as usize) != Some(n)
        || offsets.windows(2).any(|w| w[0] > w[1])
    {
        return Err(invalid("cell offsets out of order".into()));
    }
    let projection = Projection {
        mean: floats[..FLAT].to_vec(),
        basis: floats[FLAT..PROJ_FLOATS].to_vec(),
    };
    let cells = Cells {
        centres: floats[PROJ_FLOATS..].to_vec(),
        offsets,
        first_run,
        run_starts,
        patterns,
    };
    if !cells.runs_tile_the_cells() {
        return Err(invalid("cell runs do not tile the cells".into()));
    }
    rkyv::access::<ArchivedTree, rkyv::rancor::Error>(&map[at.tree..at.tree + tree_len])
        .map_err(|e| invalid(format!("kd-tree bytes: {e}")))?;
    Ok(Some(MappedIndex {
        map,
        n,
        gids_off: at.gids,
        by_gid_off: at.by_gid,
        codes_off: at.codes,
        radii_off: at.radii,
        tree_off: at.tree,
        tree_len,
        generation,
        next_gid,
        projection,
        cells,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::descriptor::HIP_LINE;

    #[test]
    fn key_ignores_heading() {
        use glam::Vec3;
        let d: Directions = std::array::from_fn(|i| {
            Vec3::new((i as f32).sin(), (i as f32 * 0.7).cos(), 0.3).normalize()
        });
        let hf = hip_flat(&d);
        assert!(hf[3 * HIP_LINE + 2].abs() < 1e-6 && hf[3 * HIP_LINE] > 0.0);
        for angle in [0.3f32, 1.1, 2.9, -2.0] {
            let r = glam::Mat3::from_rotation_y(angle);
            let turned: Directions = std::array::from_fn(|i| r * d[i]);
            let diff: f32 = hf
                .iter()
                .zip(&hip_flat(&turned))
                .map(|(a, b)| (a - b).abs())
                .sum();
            assert!(diff < 1e-4, "{angle}: {diff}");
        }
    }

    #[test]
    fn key_is_each_row_times_the_centred_pose() {
        // The partial sums against a plain sum in f64, on a fitted
        // projection and random poses.
        let mut rng = crate::variants::Rng::new(5);
        let mut flat = || -> Flat { std::array::from_fn(|_| rng.range(-1.0, 1.0) as f32) };
        let flats: Vec<Flat> = (0..500).map(|_| flat()).collect();
        let p = Projection::fit(&flats);
        for _ in 0..200 {
            let f = flat();
            let got = p.key(&f);
            for (j, &g) in got.iter().enumerate() {
                let want: f64 = (0..FLAT)
                    .map(|i| p.basis[j * FLAT + i] as f64 * (f[i] as f64 - p.mean[i] as f64))
                    .sum();
                assert!((g as f64 - want).abs() < 1e-5, "{j}: {g} {want}");
            }
        }
    }

    #[test]
    fn projection_finds_the_principal_axes() {
        // Points spread mostly along coordinate 5, then 17: the first two
        // components are those axes (up to sign) and orthonormal.
        let mut rng = crate::variants::Rng::new(3);
        let flats: Vec<Flat> = (0..2000)
            .map(|_| {
                let mut f = [0.0f32; FLAT];
                for v in f.iter_mut() {
                    *v = rng.range(-0.01, 0.01) as f32;
                }
                f[5] += rng.range(-3.0, 3.0) as f32;
                f[17] += rng.range(-1.0, 1.0) as f32;
                f
            })
            .collect();
        let p = Projection::fit(&flats);
        let row = |j: usize| &p.basis[j * FLAT..(j + 1) * FLAT];
        assert!(row(0)[5].abs() > 0.999, "{}", row(0)[5]);
        assert!(row(1)[17].abs() > 0.999, "{}", row(1)[17]);
        for a in 0..KEY_DIMS {
            for b in 0..KEY_DIMS {
                let dot: f32 = row(a).iter().zip(row(b)).map(|(x, y)| x * y).sum();
                let want = if a == b { 1.0 } else { 0.0 };
                assert!((dot - want).abs() < 1e-4, "{a} {b} {dot}");
            }
        }
    }

    #[test]
    fn tree_nearest_equals_a_scan_of_the_keys() {
        // The kiddo oracle: nearest_n against a brute-force scan, seeded.
        let mut rng = crate::variants::Rng::new(7);
        let keys: Vec<Key> = (0..5000)
            .map(|i| {
                let mut k = [0.0f32; KEY_DIMS];
                for v in k.iter_mut() {
                    *v = rng.range(-1.0, 1.0) as f32;
                }
                // Held poses: many identical keys.
                if i % 7 == 0 { [0.25; KEY_DIMS] } else { k }
            })
            .collect();
        let tree = Tree::new_from_slice(&keys).unwrap();
        let projection = Projection {
            mean: vec![0.0; FLAT],
            basis: vec![0.0; KEY_DIMS * FLAT],
        };
        let index = OwnedIndex {
            tree,
            gids: (0..5000).collect(),
            by_gid: (0..5000).collect(),
            codes: vec![0; 5000 * CODE_BYTES],
            radii: vec![0; 5000],
            cells: Cells::unarranged(vec![0.0; CENTRE], vec![0, 5000]),
            next_gid: 5000,
            projection,
        };
        for _ in 0..50 {
            let mut q = [0.0f32; KEY_DIMS];
            for v in q.iter_mut() {
                *v = rng.range(-1.0, 1.0) as f32;
            }
            let got: Vec<f32> = index.nearest(&q, 25).iter().map(|x| x.0).collect();
            assert!(
                index
                    .nearest(&q, 25)
                    .iter()
                    .all(|&(_, it)| index.item_of(index.gid(it)) == Some(it))
            );
            let mut want: Vec<f32> = keys.iter().map(|k| key_distance(k, &q)).collect();
            want.sort_by(f32::total_cmp);
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() <= 1e-4 * w.max(1.0), "{g} vs {w}");
            }
        }
    }

    /// An index over random poses with gaps in its gids (removed clips).
    fn random_index(n: usize, seed: u64) -> OwnedIndex {
        let gids = (0..n as u32).map(|i| 3 * i + i % 2).collect();
        index_of_gids(seed, gids, 3 * n as u64)
    }

    /// An index over random poses, one for each of `gids` (ascending,
    /// below `next_gid`).
    fn index_of_gids(seed: u64, gids: Vec<u32>, next_gid: u64) -> OwnedIndex {
        let n = gids.len();
        let mut rng = crate::variants::Rng::new(seed);
        let poses: Vec<Directions> = (0..n)
            .map(|_| {
                std::array::from_fn(|_| {
                    glam::Vec3::new(
                        rng.range(-1.0, 1.0) as f32,
                        rng.range(-1.0, 1.0) as f32,
                        rng.range(-1.0, 1.0) as f32,
                    )
                    .normalize_or_zero()
                })
            })
            .collect();
        let projection = Projection::fit_poses(&poses);
        let collected = Collected {
            keys: poses.iter().map(|d| projection.key_of(d)).collect(),
            gids,
            codes: poses.iter().flat_map(encode_code).collect(),
        };
        build_from(collected, next_gid, projection).unwrap()
    }

    /// `item_of` narrows its search to the places a gid can have: against
    /// a scan of every item, for every gid up to past the last, with no
    /// gaps, a few, many, and gaps at the start and the end.
    #[test]
    fn item_of_is_a_scan_of_the_items() {
        let mut rng = crate::variants::Rng::new(8);
        let cases: Vec<(Vec<u32>, u64)> = vec![
            ((0..700).collect(), 700),
            ((0..700).filter(|g| !(100..140).contains(g)).collect(), 700),
            (
                (0..700)
                    .filter(|_| !rng.next_u64().is_multiple_of(3))
                    .collect(),
                700,
            ),
            ((50..650).collect(), 700),
            ((0..600).collect(), 700),
            (vec![], 9),
        ];
        let dir = tempfile::tempdir().unwrap();
        for (case, (gids, next_gid)) in cases.into_iter().enumerate() {
            let index = index_of_gids(3, gids.clone(), next_gid);
            let path = dir.path().join(format!("{case}.kdtree"));
            write(&path, &index, 1).unwrap();
            let mapped = load(&path).unwrap().unwrap();
            for g in (0..next_gid + 5).chain([u32::MAX as u64, u64::MAX]) {
                let want = (0..index.len() as u32).find(|&it| index.gid(it) == g);
                assert_eq!(index.item_of(g), want, "gid {g}, {} items", gids.len());
                assert_eq!(
                    mapped.item_of(g),
                    want,
                    "mapped: gid {g}, {} items",
                    gids.len()
                );
            }
        }
    }

    #[test]
    fn items_are_stored_cell_by_cell_and_found_by_gid() {
        let n = 4000;
        let index = random_index(n, 21);
        let cells = index.cells();
        assert_eq!(cells.len(), cells::cell_count(n));
        let mut seen = vec![false; n];
        assert!(cells.runs_tile_the_cells());
        for c in 0..cells.len() {
            // Within a cell: runs of one pattern, ascending; within a run,
            // radius then gid order; each radius byte at least twice the
            // item's radius about its centre.
            let runs = cells.runs(c);
            assert!(
                runs.clone()
                    .zip(runs.clone().skip(1))
                    .all(|(a, b)| cells.patterns[a] < cells.patterns[b])
            );
            for run in runs {
                let r = cells.run_items(run);
                assert!(!r.is_empty());
                let key = |it: usize| (index.radii()[it], index.gid(it as u32));
                assert!(
                    r.clone()
                        .zip(r.clone().skip(1))
                        .all(|(a, b)| key(a) < key(b))
                );
                for it in r {
                    let code = index.frame(it as u32);
                    assert_eq!(cells::pattern_of(code), cells.patterns[run]);
                    let radius = cells::radius(code, cells.centre(c));
                    assert!(index.radii()[it] as f32 >= 2.0 * radius, "{it}");
                    seen[it] = true;
                }
            }
        }
        assert!(seen.iter().all(|&s| s));
        for it in 0..n as u32 {
            assert_eq!(index.item_of(index.gid(it)), Some(it));
        }
        // Gids the index does not hold.
        for g in [1u64, 3 * n as u64 + 5, u64::MAX] {
            assert_eq!(index.item_of(g), None, "{g}");
        }
        // Each item's code is its own frame's: the key stored with it is
        // the key of the decoded code, up to the code's rounding.
        for it in (0..n as u32).step_by(97) {
            let tree_key = index
                .nearest(&index.key_of(&index.directions(it)), 1)
                .first()
                .map(|&(d, _)| d)
                .unwrap();
            assert!(tree_key < 1e-3, "{it}: {tree_key}");
        }
    }

    #[test]
    fn the_index_file_reads_back_what_was_written() {
        let n = 3000;
        let index = random_index(n, 4);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.redb.kdtree");
        write(&path, &index, 9).unwrap();
        let m = load(&path).unwrap().unwrap();
        assert_eq!(m.generation(), 9);
        assert_eq!(m.len(), n);
        assert_eq!(m.covers_below(), index.covers_below());
        assert_eq!(m.cells(), index.cells());
        assert_eq!(m.codes(), index.codes());
        assert_eq!(m.radii(), index.radii());
        assert_eq!(m.projection(), &index.projection);
        for it in 0..n as u32 {
            assert_eq!(m.gid(it), index.gid(it));
            assert_eq!(m.item_of(m.gid(it)), Some(it));
        }
        let w = base_weights();
        for it in (0..n as u32).step_by(301) {
            let d = index.directions(it);
            assert_eq!(
                m.nearest(&m.key_of(&d), 7),
                index.nearest(&index.key_of(&d), 7)
            );
            let a = m.nearest_by_chords(&d, &w, n / 20, 20);
            assert_eq!(a, index.nearest_by_chords(&d, &w, n / 20, 20));
            // A frame is its own best match by the mean chord.
            assert_eq!(a[0].1, it);
        }
        // The tree is the file's last section, as rkyv writes it alone
        // (its length is written after the other sections).
        let mut bytes = std::fs::read(&path).unwrap();
        let tree = rkyv::to_bytes::<rkyv::rancor::Error>(&index.tree).unwrap();
        assert_eq!(&bytes[bytes.len() - tree.len()..], &tree[..]);
        // A damaged cell table is refused, not read; so is a run table
        // whose runs do not tile the cells.
        let k = index.cells().len();
        let at = HEADER + 4 * PROJ_FLOATS + 4 * CENTRE * k + 4;
        let runs = at - 4 + 8 * (k + 1) + 4;
        for at in [at, runs] {
            let mut bad = bytes.clone();
            bad[at..at + 4].copy_from_slice(&1u32.to_le_bytes());
            std::fs::write(&path, &bad).unwrap();
            assert!(
                matches!(load(&path), Err(IndexError::Invalid { .. })),
                "{at}"
            );
        }
        bytes[at..at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
        std::fs::write(&path, &bytes).unwrap();
        assert!(matches!(load(&path), Err(IndexError::Invalid { .. })));
    }

    /// The tree goes to the file through [`TreeOut`] as rkyv serialises it
    /// into memory, over more than one buffer's worth (30,000 items, about
    /// 1.6 MB); pieces of every size land in order, one larger than the
    /// buffer among them.
    #[test]
    fn tree_out_writes_what_rkyv_serialises() {
        use rkyv::ser::Writer;
        let index = random_index(30_000, 8);
        let want = rkyv::to_bytes::<rkyv::rancor::Error>(&index.tree).unwrap();
        assert!(want.len() > TREE_BUFFER, "{}", want.len());
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tree");
        let mut out = TreeOut::new(std::fs::File::create(&path).unwrap());
        rkyv::api::high::to_bytes_in::<_, rkyv::rancor::Error>(&index.tree, &mut out).unwrap();
        assert_eq!(out.pos, want.len());
        out.finish().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), &want[..]);

        let mut out = TreeOut::new(std::fs::File::create(&path).unwrap());
        let mut rng = crate::variants::Rng::new(3);
        let mut all = Vec::new();
        for size in [
            1,
            7,
            TREE_BUFFER - 8,
            8,
            1,
            TREE_BUFFER + 5,
            0,
            3,
            TREE_BUFFER,
        ] {
            let piece: Vec<u8> = (0..size).map(|_| rng.range(0.0, 256.0) as u8).collect();
            Writer::<rkyv::rancor::Error>::write(&mut out, &piece).unwrap();
            all.extend_from_slice(&piece);
            assert_eq!(out.pos, all.len());
        }
        out.finish().unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), all);
    }

    /// A file that cannot take the bytes: the error is the file's own,
    /// kept for the report, and the write fails.
    #[cfg(target_os = "linux")]
    #[test]
    fn tree_out_keeps_the_files_error() {
        use rkyv::ser::Writer;
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let mut out = TreeOut::new(full);
        let piece = vec![1u8; TREE_BUFFER / 2 + 1];
        Writer::<rkyv::rancor::Error>::write(&mut out, &piece).unwrap();
        assert!(Writer::<rkyv::rancor::Error>::write(&mut out, &piece).is_err());
        let kept = out.error.take().expect("the error kept");
        assert_eq!(kept.raw_os_error(), Some(28), "{kept}");
        // The last piece's error, at the finish, is the file's own too.
        let full = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/full")
            .unwrap();
        let mut out = TreeOut::new(full);
        Writer::<rkyv::rancor::Error>::write(&mut out, &[1, 2, 3]).unwrap();
        let last = out.finish().expect_err("a full device");
        assert_eq!(last.raw_os_error(), Some(28), "{last}");
    }
}
