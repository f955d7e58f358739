//! The index: a kd-tree over a 16-number key per frame, kept in a file
//! beside the store (`<store>.kdtree`), memory-mapped and read zero-copy.
//! Derived state: rebuilt from the store, never the only copy of anything.
//!
//! # The key, and why the search is exact
//!
//! The key of a pose (its canonical cloud, 38 points, `descriptor`) is
//!
//! * the heights (y) of 8 points: knees, feet, hands, head top, neck base;
//! * the horizontal distances of 8 disjoint point pairs: hand-hand,
//!   foot-foot, knee-knee, elbow-elbow, each wrist to its hip, head top to
//!   the left ankle, neck base to the right ankle;
//!
//! all divided by sqrt(2). Heights and horizontal distances do not change
//! under a rotation about the up axis or a floor translation, so the key is
//! heading- and position-free and has the same layout for every skeleton.
//!
//! For any such transform `T`, with `e_i = |a_i - T b_i|`:
//! `e_i >= (|dy_i| + |dxz_i|) / sqrt(2)`, and for a pair,
//! `|h_ij(a) - h_ij(b)| <= |dxz_i| + |dxz_j|` (triangle inequality; pairs
//! are disjoint). Hence `L1(key(a) - key(b)) <= sum_i e_i`, and, since the
//! distance is a weighted mean of the `e_i` under the alignment,
//! `distance(a, b) >= L1(key(a) - key(b)) * W_min / sum_k W_k n_k` (the
//! *bound*, [`bound_scale`]). The search (`crate::query`) therefore reranks
//! every frame whose key lies within `d_k / scale` of the query's (L1), where
//! `d_k` is the k-th best exact distance found so far: what it returns is
//! what the exhaustive scan returns. kiddo answers those L1 radius queries.

use crate::align::Weights;
use crate::descriptor::{POINTS, layout_offsets, rebuild_into};
use crate::store::codec::{FRAME_BYTES, decode_frame};
use crate::store::{Snapshot, StoreError};
use glam::Vec3;
use kiddo::kd_tree::{ArchivedKdTree, KdTree};
use kiddo::leaf_strategy::VecOfArenas;
use kiddo::{Eytzinger, Manhattan};
use std::num::NonZero;
use std::path::{Path, PathBuf};

/// Dimensions of the key.
pub const KEY_DIMS: usize = 16;
pub type Key = [f32; KEY_DIMS];

/// Points whose height is in the key (indices into the 38-point cloud).
pub const HEIGHT_POINTS: [usize; 8] = [3, 11, 7, 15, 23, 31, 37, 34];
/// Disjoint point pairs whose horizontal distance is in the key.
pub const PAIRS: [(usize, usize); 8] = [
    (23, 31),
    (7, 15),
    (3, 11),
    (19, 27),
    (22, 0),
    (30, 8),
    (37, 6),
    (34, 14),
];

type Tree = KdTree<f32, u32, Eytzinger, VecOfArenas<f32, u32, KEY_DIMS, 32>, KEY_DIMS, 32>;
type ArchivedTree =
    ArchivedKdTree<f32, u32, Eytzinger, VecOfArenas<f32, u32, KEY_DIMS, 32>, KEY_DIMS, 32>;

/// The key of a canonical cloud.
pub fn key_of(cloud: &[Vec3]) -> Key {
    let s = std::f32::consts::FRAC_1_SQRT_2;
    let mut k = [0.0f32; KEY_DIMS];
    for (j, &p) in HEIGHT_POINTS.iter().enumerate() {
        k[j] = cloud[p].y * s;
    }
    for (j, &(a, b)) in PAIRS.iter().enumerate() {
        let d = cloud[a] - cloud[b];
        k[8 + j] = (d.x * d.x + d.z * d.z).sqrt() * s;
    }
    k
}

/// `L1` distance of two keys.
pub fn key_distance(a: &Key, b: &Key) -> f32 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum()
}

/// The factor turning a key distance into a lower bound of the pose
/// distance (global alignment): `W_min / sum_k W_k n_k`. `None` when some
/// group has weight 0 (no bound: the search scans).
pub fn bound_scale(weights: &Weights) -> Option<f32> {
    let off = layout_offsets();
    let wmin = weights.0.iter().copied().fold(f32::INFINITY, f32::min);
    let wn: f32 = (0..6)
        .map(|g| weights.0[g] * (off[g + 1] - off[g]) as f32)
        .sum();
    (wmin > 0.0 && wn > 0.0).then(|| wmin / wn)
}

/// Decodes a stored frame into its canonical cloud and key.
pub fn frame_key(bytes: &[u8], dirs: &mut Vec<Vec3>, cloud: &mut Vec<Vec3>) -> Key {
    decode_frame(bytes, dirs);
    rebuild_into(dirs, cloud);
    key_of(cloud)
}

/// Reading or writing the index file failed.
#[derive(Debug, thiserror::Error)]
pub enum IndexError {
    #[error("{}: {detail}", path.display())]
    Io { path: PathBuf, detail: String },
    #[error("{}: not a usable index file ({detail}); it is rebuilt from the store", path.display())]
    Invalid { path: PathBuf, detail: String },
    #[error(transparent)]
    Store(#[from] StoreError),
}

const MAGIC: &[u8; 8] = b"POSEDBKD";
const FORMAT: u32 = 1;
const KIDDO: &str = "kiddo-6.3";
const HEADER: usize = 96;
const TREE_ALIGN: usize = 4096;

/// The index file of a store.
pub fn index_path(store: &Path) -> PathBuf {
    let mut s = store.as_os_str().to_owned();
    s.push(".kdtree");
    PathBuf::from(s)
}

/// An index answering the two queries the search needs.
pub trait KeyIndex {
    /// The `n` keys nearest `q` (L1): (key distance, gid).
    fn nearest(&self, q: &Key, n: usize) -> Vec<(f32, u32)>;
    /// Every key within `r` of `q` (L1), unsorted.
    fn within(&self, q: &Key, r: f32) -> Vec<(f32, u32)>;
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
    gids: Vec<u32>,
    next_gid: u64,
}

/// The index file, memory-mapped.
pub struct MappedIndex {
    map: memmap2::Mmap,
    n: usize,
    tree_off: usize,
    tree_len: usize,
    generation: u64,
    next_gid: u64,
}

fn nonzero(n: usize) -> NonZero<usize> {
    NonZero::new(n.max(1)).expect("n >= 1")
}

impl KeyIndex for OwnedIndex {
    fn nearest(&self, q: &Key, n: usize) -> Vec<(f32, u32)> {
        if self.gids.is_empty() {
            return Vec::new();
        }
        self.tree
            .query(q)
            .nearest_n::<Manhattan<f32>>(nonzero(n))
            .execute()
            .into_iter()
            .map(|r| (r.distance, self.gids[r.item as usize]))
            .collect()
    }
    fn within(&self, q: &Key, r: f32) -> Vec<(f32, u32)> {
        if self.gids.is_empty() {
            return Vec::new();
        }
        self.tree
            .query(q)
            .within::<Manhattan<f32>>(r)
            .unsorted()
            .execute()
            .into_iter()
            .map(|x| (x.distance, self.gids[x.item as usize]))
            .collect()
    }
    fn len(&self) -> usize {
        self.gids.len()
    }
    fn covers_below(&self) -> u64 {
        self.next_gid
    }
}

impl MappedIndex {
    fn gid(&self, item: u32) -> u32 {
        let o = HEADER + 4 * item as usize;
        u32::from_le_bytes(self.map[o..o + 4].try_into().expect("4 bytes"))
    }

    fn tree(&self) -> &ArchivedTree {
        // Validated by `load` (rkyv's checked access) before this is used.
        let bytes = &self.map[self.tree_off..self.tree_off + self.tree_len];
        // SAFETY: `load` ran `rkyv::access` (the checked, validating access)
        // on exactly these bytes of this read-only mapping, which the
        // process never changes and which no writer truncates (index files
        // are replaced by rename, never rewritten in place).
        unsafe { rkyv::access_unchecked::<ArchivedTree>(bytes) }
    }

    /// The store generation the index was built at.
    pub fn generation(&self) -> u64 {
        self.generation
    }
}

impl KeyIndex for MappedIndex {
    fn nearest(&self, q: &Key, n: usize) -> Vec<(f32, u32)> {
        if self.n == 0 {
            return Vec::new();
        }
        self.tree()
            .query(q)
            .nearest_n::<Manhattan<f32>>(nonzero(n))
            .execute()
            .into_iter()
            .map(|r| (r.distance, self.gid(r.item)))
            .collect()
    }
    fn within(&self, q: &Key, r: f32) -> Vec<(f32, u32)> {
        if self.n == 0 {
            return Vec::new();
        }
        self.tree()
            .query(q)
            .within::<Manhattan<f32>>(r)
            .unsorted()
            .execute()
            .into_iter()
            .map(|x| (x.distance, self.gid(x.item)))
            .collect()
    }
    fn len(&self) -> usize {
        self.n
    }
    fn covers_below(&self) -> u64 {
        self.next_gid
    }
}

/// Keys and gids of every live frame of a snapshot.
pub fn collect_keys(snap: &Snapshot) -> Result<(Vec<Key>, Vec<u32>), StoreError> {
    let n = snap.frame_count() as usize;
    let mut keys = Vec::with_capacity(n);
    let mut gids = Vec::with_capacity(n);
    let mut dirs = Vec::with_capacity(POINTS);
    let mut cloud = Vec::with_capacity(POINTS);
    snap.for_each_chunk(|clip, first, bytes| {
        for (k, frame) in bytes.chunks_exact(FRAME_BYTES).enumerate() {
            keys.push(frame_key(frame, &mut dirs, &mut cloud));
            gids.push((clip.record.first_gid + first as u64 + k as u64) as u32);
        }
    })?;
    Ok((keys, gids))
}

/// Builds the index of a snapshot in memory.
pub fn build(snap: &Snapshot) -> Result<OwnedIndex, IndexError> {
    let (keys, gids) = collect_keys(snap)?;
    let tree = if keys.is_empty() {
        Tree::new_from_slice(&[[0.0; KEY_DIMS]]).map_err(|e| IndexError::Io {
            path: PathBuf::new(),
            detail: e.to_string(),
        })?
    } else {
        Tree::new_from_slice(&keys).map_err(|e| IndexError::Io {
            path: PathBuf::new(),
            detail: format!("kd-tree construction: {e}"),
        })?
    };
    Ok(OwnedIndex {
        tree,
        gids,
        next_gid: snap.next_gid,
    })
}

/// Writes the index file atomically (temporary file, fsync, rename).
pub fn write(path: &Path, index: &OwnedIndex, generation: u64) -> Result<(), IndexError> {
    let io = |e: std::io::Error| IndexError::Io {
        path: path.to_path_buf(),
        detail: e.to_string(),
    };
    let tree_bytes = rkyv::to_bytes::<rkyv::rancor::Error>(&index.tree).map_err(|e| IndexError::Io {
        path: path.to_path_buf(),
        detail: format!("serialising the kd-tree: {e}"),
    })?;
    let n = index.gids.len();
    let gids_end = HEADER + 4 * n;
    // Page-aligned: the archived tree wants its own alignment (up to a
    // cache line) relative to an aligned start.
    let tree_off = gids_end.div_ceil(TREE_ALIGN) * TREE_ALIGN;
    let mut buf = Vec::with_capacity(tree_off + tree_bytes.len());
    buf.extend_from_slice(MAGIC);
    buf.extend_from_slice(&FORMAT.to_le_bytes());
    buf.extend_from_slice(&(KEY_DIMS as u32).to_le_bytes());
    buf.extend_from_slice(&generation.to_le_bytes());
    buf.extend_from_slice(&index.next_gid.to_le_bytes());
    buf.extend_from_slice(&(n as u64).to_le_bytes());
    buf.extend_from_slice(&(tree_bytes.len() as u64).to_le_bytes());
    let mut kid = [0u8; 16];
    kid[..KIDDO.len()].copy_from_slice(KIDDO.as_bytes());
    buf.extend_from_slice(&kid);
    buf.resize(HEADER, 0);
    for g in &index.gids {
        buf.extend_from_slice(&g.to_le_bytes());
    }
    buf.resize(tree_off, 0);
    buf.extend_from_slice(&tree_bytes);
    let tmp = {
        let mut s = path.as_os_str().to_owned();
        s.push(format!(".tmp{}", std::process::id()));
        PathBuf::from(s)
    };
    {
        use std::io::Write;
        let mut f = std::fs::File::create(&tmp).map_err(io)?;
        f.write_all(&buf).map_err(io)?;
        f.sync_all().map_err(io)?;
    }
    std::fs::rename(&tmp, path).map_err(io)?;
    Ok(())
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
                detail: e.to_string(),
            });
        }
    };
    // SAFETY: the mapping is read-only; index files are only ever replaced
    // by rename, so the mapped inode is never truncated or rewritten.
    let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| IndexError::Io {
        path: path.to_path_buf(),
        detail: e.to_string(),
    })?;
    if map.len() < HEADER || &map[..8] != MAGIC {
        return Err(invalid("bad magic".into()));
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
    let tree_off = (HEADER + 4 * n).div_ceil(TREE_ALIGN) * TREE_ALIGN;
    if tree_off.checked_add(tree_len) != Some(map.len()) {
        return Err(invalid(format!(
            "length {} does not match its header ({} items, {tree_len} tree bytes)",
            map.len(),
            n
        )));
    }
    rkyv::access::<ArchivedTree, rkyv::rancor::Error>(&map[tree_off..tree_off + tree_len])
        .map_err(|e| invalid(format!("kd-tree bytes: {e}")))?;
    Ok(Some(MappedIndex {
        map,
        n,
        tree_off,
        tree_len,
        generation,
        next_gid,
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::align::{Weights, distance_global};
    use crate::descriptor::{POINTS, rebuild};
    use proptest::prelude::*;

    fn arb_dirs() -> impl Strategy<Value = Vec<Vec3>> {
        proptest::collection::vec(
            (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0)
                .prop_map(|(x, y, z)| Vec3::new(x, y, z).normalize_or(Vec3::Y)),
            POINTS,
        )
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(500))]
        /// The oracle for the pruning: the key bound never exceeds the exact
        /// distance, whatever the poses and the (positive) weights.
        #[test]
        fn key_distance_bounds_the_exact_distance(
            a in arb_dirs(),
            b in arb_dirs(),
            w in proptest::collection::vec(0.05f32..4.0, 6),
        ) {
            let (ca, cb) = (rebuild(&a), rebuild(&b));
            let weights = Weights([w[0], w[1], w[2], w[3], w[4], w[5]]);
            let d = distance_global(&ca.points, &cb.points, &layout_offsets(), &weights);
            let lb = key_distance(&key_of(&ca.points), &key_of(&cb.points)) * bound_scale(&weights).unwrap();
            prop_assert!(lb <= d * (1.0 + 1e-5) + 1e-6, "bound {} > distance {}", lb, d);
        }
    }

    #[test]
    fn zero_weight_has_no_bound() {
        assert!(bound_scale(&Weights([1.0, 1.0, 0.0, 1.0, 1.0, 1.0])).is_none());
        assert!((bound_scale(&Weights::default()).unwrap() - 1.0 / 38.0).abs() < 1e-7);
    }

    #[test]
    fn key_ignores_heading_and_floor_position() {
        let dirs: Vec<Vec3> = (0..POINTS)
            .map(|i| Vec3::new((i as f32).sin(), (i as f32 * 0.7).cos(), 0.3).normalize())
            .collect();
        let c = rebuild(&dirs);
        let r = glam::Mat3::from_rotation_y(1.1);
        let moved: Vec<Vec3> = c.points.iter().map(|p| r * *p + Vec3::new(3.0, 0.0, -2.0)).collect();
        let (k1, k2) = (key_of(&c.points), key_of(&moved));
        assert!(key_distance(&k1, &k2) < 1e-4);
    }
}
