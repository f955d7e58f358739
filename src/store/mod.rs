//! The store: one redb file, the ground truth. The only module that touches
//! redb; its tables mirror `schema.md`.
//!
//! Every change is one write transaction (a clip added, replaced or
//! removed), so a crash or a kill loses at most the transaction in flight
//! and never leaves half a clip. The kd-tree (`crate::index`) is derived
//! state kept beside the store and rebuilt from it.
//!
//! Processes: the store is opened in redb's `SingleWriter` mode, so one
//! process may write (ingest, remove) while any number of read-only
//! processes query it and see each commit as it lands. A second writer is
//! refused with [`StoreError::Busy`].

pub mod codec;

use crate::descriptor::packing::{FRAME_BYTES, decode_frame};
use crate::descriptor::{DESCRIPTOR_VERSION, Directions};
pub use codec::CHUNK_FRAMES;
use codec::{ClipRecord, CodecError, SkeletonRecord};
use redb::{
    ConcurrencyMode, Database, DatabaseError, ReadTransaction, ReadableDatabase, ReadableTable,
    ReadableTableMetadata, TableDefinition,
};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Format version of the store (tables and encodings). A store of another
/// version is refused with both versions named.
pub const SCHEMA_VERSION: u32 = 3;

const META: TableDefinition<&str, &[u8]> = TableDefinition::new("meta");
const SKELETONS: TableDefinition<u64, &[u8]> = TableDefinition::new("skeletons");
const SKELETON_BY_FINGERPRINT: TableDefinition<&[u8], u64> =
    TableDefinition::new("skeleton_by_fingerprint");
const SKELETON_REFS: TableDefinition<u64, u64> = TableDefinition::new("skeleton_refs");
const CLIPS: TableDefinition<u64, &[u8]> = TableDefinition::new("clips");
const CLIP_BY_NAME: TableDefinition<&str, u64> = TableDefinition::new("clip_by_name");
const DESCRIPTORS: TableDefinition<(u64, u32), &[u8]> = TableDefinition::new("descriptors");

const K_SCHEMA: &str = "schema_version";
const K_DESCRIPTOR: &str = "descriptor_version";
const K_NEXT_CLIP: &str = "next_clip_id";
const K_NEXT_GID: &str = "next_gid";
const K_GENERATION: &str = "generation";
const K_NEXT_SKELETON: &str = "next_skeleton_id";

/// Opening, reading or writing the store failed.
#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("{}: no store there; `posedb ingest FOLDER --db {}` creates one", path.display(), path.display())]
    NotFound { path: PathBuf },
    #[error("{}: the store is busy: another posedb process is writing to it (an ingest or a remove); try again when it has finished", path.display())]
    Busy { path: PathBuf },
    #[error("{}: not a posedb store ({detail})", path.display())]
    NotAStore { path: PathBuf, detail: String },
    /// The file or its folder is not writable by this user.
    #[error("cannot write {}: permission denied", path.display())]
    PermissionDenied { path: PathBuf },
    #[error("{}: the store has schema version {found}; this posedb reads version {supported} (re-ingest into a new store, or use the posedb that wrote it)", path.display())]
    Version {
        path: PathBuf,
        found: u32,
        supported: u32,
    },
    #[error("{}: the store holds descriptors of version {found}; this posedb computes version {supported} (re-ingest the folders into a new store)", path.display())]
    DescriptorVersion {
        path: PathBuf,
        found: u32,
        supported: u32,
    },
    #[error("{}: the store is damaged: {detail}", path.display())]
    Damaged { path: PathBuf, detail: String },
    #[error("{}: a clip of {frames} frames is too large for one store (frame ids past 2^32)", path.display())]
    Full { path: PathBuf, frames: u64 },
    /// A write through a handle opened read-only (`Store::open_read_only`).
    #[error("{}: the store was opened read-only; it cannot be written through this handle", path.display())]
    ReadOnly { path: PathBuf },
}

enum Handle {
    Write(Database),
    Read(redb::ReadOnlyDatabase),
}

/// An open store.
pub struct Store {
    path: PathBuf,
    db: Handle,
    /// The clip records of the last snapshot and the generation they were
    /// read at ([`Store::snapshot`]).
    clips: ClipCache,
}

/// The clip records a snapshot read, kept with the store's generation at
/// that read: every commit that changes the clips table raises the
/// generation in the same transaction (`Store::put_in`,
/// `Store::remove_clip`), by any process, so a snapshot at the same
/// generation has the same clips and takes them without reading and
/// decoding the table again. At 10M frames (27,872 clips) that read was
/// most of a library query's time (`examples/query_cost.rs`).
type ClipCache = std::sync::Mutex<Option<(u64, Arc<Vec<StoredClip>>)>>;

/// A clip as stored, with its id.
#[derive(Clone, Debug, PartialEq)]
pub struct StoredClip {
    pub id: u64,
    pub record: ClipRecord,
}

impl StoredClip {
    pub fn gids(&self) -> std::ops::Range<u64> {
        self.record.first_gid..self.record.first_gid + self.record.frame_count as u64
    }
}

/// A clip to store: its record (ids and `first_gid` are assigned here), its
/// skeleton and its frames' descriptor bytes (`frame_count * FRAME_BYTES`).
pub struct NewClip {
    pub record: ClipRecord,
    pub skeleton: SkeletonRecord,
    pub frames: Vec<u8>,
}

/// What `put_clip` did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PutOutcome {
    Added,
    Replaced,
}

/// Removes the half-made stores (`FILE.creating-PID`) that processes
/// killed while creating `path` left beside it; only on Linux, where a
/// process that is gone has no `/proc/PID` (elsewhere they stay, harmless).
fn remove_stale_creations(path: &Path) {
    let (Some(dir), Some(name)) = (path.parent(), path.file_name()) else {
        return;
    };
    let dir = if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    };
    let prefix = format!("{}.creating-", name.to_string_lossy());
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let file = e.file_name();
        let Some(pid) = file.to_str().and_then(|f| f.strip_prefix(&prefix)) else {
            continue;
        };
        let gone = cfg!(target_os = "linux")
            && pid.parse::<u32>().is_ok()
            && !Path::new("/proc").join(pid).exists();
        if gone {
            let _ = std::fs::remove_file(e.path());
        }
    }
}

fn builder() -> redb::Builder {
    let mut b = redb::Builder::new();
    b.set_concurrency_mode(ConcurrencyMode::SingleWriter);
    b
}

impl Store {
    fn err_damaged(&self, e: impl std::fmt::Display) -> StoreError {
        damaged(&self.path, e)
    }

    /// Opens the store for writing, creating it if missing. A new store is
    /// created whole or not at all: written beside its path, its tables
    /// committed, then linked into place, so a process killed while
    /// creating it leaves no half-made store at its path (the half-made
    /// file beside it is removed by the next creation).
    pub fn open(path: &Path) -> Result<Store, StoreError> {
        if !path.exists() {
            let mut tmp = path.as_os_str().to_owned();
            tmp.push(format!(".creating-{}", std::process::id()));
            let tmp = PathBuf::from(tmp);
            let db = builder().create(&tmp).map_err(|e| open_error(path, e))?;
            let fresh = Store {
                path: path.to_path_buf(),
                db: Handle::Write(db),
                clips: ClipCache::default(),
            };
            let made = fresh.init_or_check(true);
            drop(fresh);
            // A link, not a rename: a store another process made meanwhile
            // is kept, and this one dropped.
            let linked = made.and_then(|()| match std::fs::hard_link(&tmp, path) {
                Ok(()) => Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(()),
                Err(e) if e.kind() == std::io::ErrorKind::PermissionDenied => {
                    Err(StoreError::PermissionDenied {
                        path: path.to_path_buf(),
                    })
                }
                // A file system without hard links: rename.
                Err(_) => std::fs::rename(&tmp, path)
                    .map_err(|e| damaged(path, format!("creating the store: {e}"))),
            });
            let _ = std::fs::remove_file(&tmp);
            linked?;
            remove_stale_creations(path);
        }
        let db = builder().open(path).map_err(|e| open_error(path, e))?;
        let store = Store {
            path: path.to_path_buf(),
            db: Handle::Write(db),
            clips: ClipCache::default(),
        };
        store.init_or_check(false)?;
        Ok(store)
    }

    /// Opens an existing store read-only (it may be written by another
    /// process at the same time).
    pub fn open_read_only(path: &Path) -> Result<Store, StoreError> {
        if !path.exists() {
            return Err(StoreError::NotFound {
                path: path.to_path_buf(),
            });
        }
        if path.is_dir() {
            return Err(StoreError::NotAStore {
                path: path.to_path_buf(),
                detail: "it is a directory".into(),
            });
        }
        let db = match builder().open_read_only(path) {
            Ok(db) => db,
            // A store left by a killed writer needs redb's repair, which a
            // read-only handle may not do: let a writer handle repair it.
            Err(DatabaseError::RepairAborted) => {
                drop(builder().open(path).map_err(|e| open_error(path, e))?);
                builder()
                    .open_read_only(path)
                    .map_err(|e| open_error(path, e))?
            }
            Err(e) => return Err(open_error(path, e)),
        };
        let store = Store {
            path: path.to_path_buf(),
            db: Handle::Read(db),
            clips: ClipCache::default(),
        };
        store.init_or_check(false)?;
        Ok(store)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn begin_read(&self) -> Result<ReadTransaction, StoreError> {
        match &self.db {
            Handle::Write(d) => d.begin_read(),
            Handle::Read(d) => d.begin_read(),
        }
        .map_err(|e| self.err_damaged(e))
    }

    fn writer(&self) -> Result<&Database, StoreError> {
        match &self.db {
            Handle::Write(d) => Ok(d),
            Handle::Read(_) => Err(StoreError::ReadOnly {
                path: self.path.clone(),
            }),
        }
    }

    fn init_or_check(&self, fresh: bool) -> Result<(), StoreError> {
        if fresh {
            let db = self.writer()?;
            let tx = db.begin_write().map_err(|e| self.err_damaged(e))?;
            {
                let mut meta = tx.open_table(META).map_err(|e| self.err_damaged(e))?;
                for (k, v) in [
                    (K_SCHEMA, SCHEMA_VERSION.to_le_bytes().to_vec()),
                    (K_DESCRIPTOR, DESCRIPTOR_VERSION.to_le_bytes().to_vec()),
                    (K_NEXT_CLIP, codec::u64_bytes(1).to_vec()),
                    (K_NEXT_GID, codec::u64_bytes(0).to_vec()),
                    (K_NEXT_SKELETON, codec::u64_bytes(1).to_vec()),
                    (K_GENERATION, codec::u64_bytes(0).to_vec()),
                ] {
                    meta.insert(k, v.as_slice())
                        .map_err(|e| self.err_damaged(e))?;
                }
                // Create every table, so readers find them.
                tx.open_table(SKELETONS).map_err(|e| self.err_damaged(e))?;
                tx.open_table(SKELETON_BY_FINGERPRINT)
                    .map_err(|e| self.err_damaged(e))?;
                tx.open_table(SKELETON_REFS)
                    .map_err(|e| self.err_damaged(e))?;
                tx.open_table(CLIPS).map_err(|e| self.err_damaged(e))?;
                tx.open_table(CLIP_BY_NAME)
                    .map_err(|e| self.err_damaged(e))?;
                tx.open_table(DESCRIPTORS)
                    .map_err(|e| self.err_damaged(e))?;
            }
            tx.commit().map_err(|e| self.err_damaged(e))?;
        }
        let tx = self.begin_read()?;
        let meta = tx.open_table(META).map_err(|e| StoreError::NotAStore {
            path: self.path.clone(),
            detail: format!("no meta table: {e}"),
        })?;
        let version = match meta.get(K_SCHEMA).map_err(|e| self.err_damaged(e))? {
            Some(v) => {
                codec::read_u32(v.value(), "schema version").map_err(|e| self.err_damaged(e))?
            }
            None => {
                return Err(StoreError::NotAStore {
                    path: self.path.clone(),
                    detail: "no schema version".into(),
                });
            }
        };
        if version != SCHEMA_VERSION {
            return Err(StoreError::Version {
                path: self.path.clone(),
                found: version,
                supported: SCHEMA_VERSION,
            });
        }
        let descriptor = match meta.get(K_DESCRIPTOR).map_err(|e| self.err_damaged(e))? {
            Some(v) => {
                codec::read_u32(v.value(), "descriptor version").map_err(|e| self.err_damaged(e))?
            }
            None => {
                return Err(self.err_damaged("no descriptor version"));
            }
        };
        if descriptor != DESCRIPTOR_VERSION {
            return Err(StoreError::DescriptorVersion {
                path: self.path.clone(),
                found: descriptor,
                supported: DESCRIPTOR_VERSION,
            });
        }
        Ok(())
    }

    /// The clips table as `txn` sees it, by first gid.
    fn read_clips(&self, txn: &ReadTransaction) -> Result<Vec<StoredClip>, StoreError> {
        let d = |e: redb::Error| damaged(&self.path, e);
        let mut clips = Vec::new();
        let t = txn.open_table(CLIPS).map_err(|e| d(e.into()))?;
        for row in t.iter().map_err(|e| d(e.into()))? {
            let (k, v) = row.map_err(|e| d(e.into()))?;
            let record: ClipRecord =
                codec::decode(v.value(), "clip").map_err(|e: CodecError| self.err_damaged(e))?;
            clips.push(StoredClip {
                id: k.value(),
                record,
            });
        }
        clips.sort_by_key(|c| c.record.first_gid);
        Ok(clips)
    }

    /// A consistent read view of everything stored. The clip records are
    /// read once a generation ([`ClipCache`]).
    pub fn snapshot(&self) -> Result<Snapshot, StoreError> {
        let txn = self.begin_read()?;
        let d = |e: redb::Error| damaged(&self.path, e);
        let meta_u64 = |k: &str| -> Result<u64, StoreError> {
            let meta = txn.open_table(META).map_err(|e| d(e.into()))?;
            let v = meta.get(k).map_err(|e| d(e.into()))?;
            match v {
                Some(v) => codec::read_u64(v.value(), "meta").map_err(|e| self.err_damaged(e)),
                None => Err(self.err_damaged(format!("meta `{k}` missing"))),
            }
        };
        let generation = meta_u64(K_GENERATION)?;
        let next_gid = meta_u64(K_NEXT_GID)?;
        let cached = match &*self.clips.lock().unwrap_or_else(|p| p.into_inner()) {
            Some((g, clips)) if *g == generation => Some(Arc::clone(clips)),
            _ => None,
        };
        let clips = match cached {
            Some(clips) => clips,
            None => {
                let clips = Arc::new(self.read_clips(&txn)?);
                *self.clips.lock().unwrap_or_else(|p| p.into_inner()) =
                    Some((generation, Arc::clone(&clips)));
                clips
            }
        };
        // The skeletons are read when asked for (`Snapshot::skeletons`): a
        // query needs none, and a library of many rigs has many (27,872
        // in the 10M-frame evaluation store, whose decoding was half of
        // `posedb query`'s start).
        let skeletons = txn.open_table(SKELETONS).map_err(|e| d(e.into()))?;
        let descriptors = txn.open_table(DESCRIPTORS).map_err(|e| d(e.into()))?;
        Ok(Snapshot {
            path: self.path.clone(),
            descriptors,
            clips,
            skeletons,
            generation,
            next_gid,
        })
    }

    /// Stores one clip in one transaction, replacing a clip of the same name.
    pub fn put_clip(&self, clip: NewClip) -> Result<PutOutcome, StoreError> {
        let mut outcomes = self.put_clips(vec![clip])?;
        Ok(outcomes.pop().expect("one clip, one outcome"))
    }

    /// Stores clips in one transaction (all or none of them), each
    /// replacing a clip of the same name, in order. One commit (one fsync)
    /// for the lot: what a batch ingest uses to group the small files.
    pub fn put_clips(&self, clips: Vec<NewClip>) -> Result<Vec<PutOutcome>, StoreError> {
        let db = self.writer()?;
        let d = |e: redb::Error| damaged(&self.path, e);
        let tx = db.begin_write().map_err(|e| d(e.into()))?;
        let outcomes = clips
            .into_iter()
            .map(|clip| self.put_in(&tx, clip))
            .collect::<Result<Vec<_>, _>>()?;
        tx.commit().map_err(|e| d(e.into()))?;
        Ok(outcomes)
    }

    /// One clip's rows, in a write transaction.
    fn put_in(&self, tx: &redb::WriteTransaction, clip: NewClip) -> Result<PutOutcome, StoreError> {
        let d = |e: redb::Error| damaged(&self.path, e);
        let outcome;
        {
            let mut meta = tx.open_table(META).map_err(|e| d(e.into()))?;
            let get = |meta: &redb::Table<&str, &[u8]>, k: &str| -> Result<u64, StoreError> {
                let v = meta.get(k).map_err(|e| d(e.into()))?;
                let v = v.ok_or_else(|| self.err_damaged(format!("meta `{k}` missing")))?;
                codec::read_u64(v.value(), "meta").map_err(|e| self.err_damaged(e))
            };
            let clip_id = get(&meta, K_NEXT_CLIP)?;
            let first_gid = get(&meta, K_NEXT_GID)?;
            let generation = get(&meta, K_GENERATION)?;
            let frames = clip.record.frame_count as u64;
            if first_gid + frames > u32::MAX as u64 {
                return Err(StoreError::Full {
                    path: self.path.clone(),
                    frames,
                });
            }
            outcome = if self.delete_clip_in(tx, &clip.record.name)? {
                PutOutcome::Replaced
            } else {
                PutOutcome::Added
            };
            // The skeleton, deduplicated by fingerprint.
            let skeleton_id = {
                let mut by_fp = tx
                    .open_table(SKELETON_BY_FINGERPRINT)
                    .map_err(|e| d(e.into()))?;
                let existing = by_fp
                    .get(clip.skeleton.fingerprint.as_slice())
                    .map_err(|e| d(e.into()))?
                    .map(|v| v.value());
                match existing {
                    Some(id) => id,
                    None => {
                        let id = get(&meta, K_NEXT_SKELETON)?;
                        meta.insert(K_NEXT_SKELETON, codec::u64_bytes(id + 1).as_slice())
                            .map_err(|e| d(e.into()))?;
                        by_fp
                            .insert(clip.skeleton.fingerprint.as_slice(), id)
                            .map_err(|e| d(e.into()))?;
                        let mut sk = tx.open_table(SKELETONS).map_err(|e| d(e.into()))?;
                        sk.insert(id, codec::encode(&clip.skeleton).as_slice())
                            .map_err(|e| d(e.into()))?;
                        id
                    }
                }
            };
            {
                let mut refs = tx.open_table(SKELETON_REFS).map_err(|e| d(e.into()))?;
                let n = refs
                    .get(skeleton_id)
                    .map_err(|e| d(e.into()))?
                    .map(|v| v.value())
                    .unwrap_or(0);
                refs.insert(skeleton_id, n + 1).map_err(|e| d(e.into()))?;
            }
            let mut record = clip.record;
            record.skeleton = skeleton_id;
            record.first_gid = first_gid;
            {
                let mut clips = tx.open_table(CLIPS).map_err(|e| d(e.into()))?;
                clips
                    .insert(clip_id, codec::encode(&record).as_slice())
                    .map_err(|e| d(e.into()))?;
                let mut names = tx.open_table(CLIP_BY_NAME).map_err(|e| d(e.into()))?;
                names
                    .insert(record.name.as_str(), clip_id)
                    .map_err(|e| d(e.into()))?;
                let mut desc = tx.open_table(DESCRIPTORS).map_err(|e| d(e.into()))?;
                for (c, chunk) in clip.frames.chunks(CHUNK_FRAMES * FRAME_BYTES).enumerate() {
                    desc.insert((clip_id, c as u32), chunk)
                        .map_err(|e| d(e.into()))?;
                }
            }
            meta.insert(K_NEXT_CLIP, codec::u64_bytes(clip_id + 1).as_slice())
                .map_err(|e| d(e.into()))?;
            meta.insert(K_NEXT_GID, codec::u64_bytes(first_gid + frames).as_slice())
                .map_err(|e| d(e.into()))?;
            meta.insert(K_GENERATION, codec::u64_bytes(generation + 1).as_slice())
                .map_err(|e| d(e.into()))?;
        }
        Ok(outcome)
    }

    /// Compacts the file (redb releases pages freed by earlier
    /// transactions). Returns `false` when another handle is reading and
    /// compaction was skipped; the store is intact either way.
    pub fn compact(&mut self) -> Result<bool, StoreError> {
        let path = self.path.clone();
        match &mut self.db {
            Handle::Write(db) => match db.compact(redb::CompactionMode::default()) {
                Ok(done) => Ok(done),
                Err(redb::CompactionError::TransactionInProgress)
                | Err(redb::CompactionError::PersistentSavepointExists)
                | Err(redb::CompactionError::EphemeralSavepointExists) => Ok(false),
                Err(e) => Err(damaged(&path, e)),
            },
            Handle::Read(_) => Ok(false),
        }
    }

    /// Removes a clip (and its descriptors) by name; `false` if absent.
    pub fn remove_clip(&self, name: &str) -> Result<bool, StoreError> {
        let db = self.writer()?;
        let d = |e: redb::Error| damaged(&self.path, e);
        let tx = db.begin_write().map_err(|e| d(e.into()))?;
        let removed = self.delete_clip_in(&tx, name)?;
        if removed {
            let mut meta = tx.open_table(META).map_err(|e| d(e.into()))?;
            let g = meta
                .get(K_GENERATION)
                .map_err(|e| d(e.into()))?
                .map(|v| codec::read_u64(v.value(), "meta"))
                .transpose()
                .map_err(|e| self.err_damaged(e))?
                .unwrap_or(0);
            meta.insert(K_GENERATION, codec::u64_bytes(g + 1).as_slice())
                .map_err(|e| d(e.into()))?;
        }
        tx.commit().map_err(|e| d(e.into()))?;
        Ok(removed)
    }

    fn delete_clip_in(&self, tx: &redb::WriteTransaction, name: &str) -> Result<bool, StoreError> {
        let d = |e: redb::Error| damaged(&self.path, e);
        let mut names = tx.open_table(CLIP_BY_NAME).map_err(|e| d(e.into()))?;
        let Some(id) = names
            .remove(name)
            .map_err(|e| d(e.into()))?
            .map(|v| v.value())
        else {
            return Ok(false);
        };
        let mut clips = tx.open_table(CLIPS).map_err(|e| d(e.into()))?;
        let record: Option<ClipRecord> = clips
            .remove(id)
            .map_err(|e| d(e.into()))?
            .map(|v| codec::decode(v.value(), "clip"))
            .transpose()
            .map_err(|e| self.err_damaged(e))?;
        let mut desc = tx.open_table(DESCRIPTORS).map_err(|e| d(e.into()))?;
        desc.retain_in((id, 0)..=(id, u32::MAX), |_, _| false)
            .map_err(|e| d(e.into()))?;
        if let Some(r) = record {
            let mut refs = tx.open_table(SKELETON_REFS).map_err(|e| d(e.into()))?;
            let n = refs
                .get(r.skeleton)
                .map_err(|e| d(e.into()))?
                .map(|v| v.value())
                .unwrap_or(1);
            if n <= 1 {
                refs.remove(r.skeleton).map_err(|e| d(e.into()))?;
                let mut sk = tx.open_table(SKELETONS).map_err(|e| d(e.into()))?;
                let old = sk.remove(r.skeleton).map_err(|e| d(e.into()))?;
                if let Some(old) = old {
                    let s: SkeletonRecord =
                        codec::decode(old.value(), "skeleton").map_err(|e| self.err_damaged(e))?;
                    drop(old);
                    let mut by_fp = tx
                        .open_table(SKELETON_BY_FINGERPRINT)
                        .map_err(|e| d(e.into()))?;
                    by_fp
                        .remove(s.fingerprint.as_slice())
                        .map_err(|e| d(e.into()))?;
                }
            } else {
                refs.insert(r.skeleton, n - 1).map_err(|e| d(e.into()))?;
            }
        }
        Ok(true)
    }
}

fn damaged(path: &Path, e: impl std::fmt::Display) -> StoreError {
    StoreError::Damaged {
        path: path.to_path_buf(),
        detail: e.to_string(),
    }
}

fn open_error(path: &Path, e: DatabaseError) -> StoreError {
    match e {
        DatabaseError::DatabaseAlreadyOpen | DatabaseError::LockProtocolMismatch => {
            StoreError::Busy {
                path: path.to_path_buf(),
            }
        }
        DatabaseError::UpgradeRequired(v) => StoreError::NotAStore {
            path: path.to_path_buf(),
            detail: format!("a redb file of old format {v}"),
        },
        DatabaseError::Storage(redb::StorageError::Io(io))
            if io.kind() == std::io::ErrorKind::NotFound =>
        {
            StoreError::NotFound {
                path: path.to_path_buf(),
            }
        }
        DatabaseError::Storage(redb::StorageError::Io(io))
            if io.kind() == std::io::ErrorKind::PermissionDenied =>
        {
            StoreError::PermissionDenied {
                path: path.to_path_buf(),
            }
        }
        other => StoreError::NotAStore {
            path: path.to_path_buf(),
            detail: other.to_string(),
        },
    }
}

/// A chunk's stored frames, packed (schema.md section 5), decoded on
/// demand.
#[derive(Clone, Copy)]
pub struct PackedFrames<'a> {
    bytes: &'a [u8],
}

impl<'a> PackedFrames<'a> {
    pub fn len(&self) -> usize {
        self.bytes.len() / FRAME_BYTES
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The directions of frame `k` of the chunk.
    pub fn get(&self, k: usize) -> Directions {
        decode_frame(self.packed(k))
    }

    /// The packed bytes of frame `k`.
    pub fn packed(&self, k: usize) -> &'a [u8] {
        &self.bytes[k * FRAME_BYTES..(k + 1) * FRAME_BYTES]
    }

    /// Every frame, decoded.
    pub fn iter(&self) -> impl Iterator<Item = Directions> + '_ {
        (0..self.len()).map(|k| self.get(k))
    }

    /// The chunk's bytes.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }
}

/// The chunk of a clip holding its frame `frame`, and the frame's place in
/// it.
pub fn chunk_position(frame: u32) -> (u32, usize) {
    (
        frame / CHUNK_FRAMES as u32,
        (frame % CHUNK_FRAMES as u32) as usize,
    )
}

/// A consistent read view: the live clips (sorted by first frame id), the
/// skeletons, and access to the descriptors.
pub struct Snapshot {
    path: PathBuf,
    descriptors: redb::ReadOnlyTable<(u64, u32), &'static [u8]>,
    pub(crate) clips: Arc<Vec<StoredClip>>,
    skeletons: redb::ReadOnlyTable<u64, &'static [u8]>,
    pub(crate) generation: u64,
    pub(crate) next_gid: u64,
}

impl Snapshot {
    /// The stored clips, in id order.
    pub fn clips(&self) -> &[StoredClip] {
        &self.clips
    }

    /// The stored skeletons by id, read from the store now.
    pub fn skeletons(&self) -> Result<HashMap<u64, SkeletonRecord>, StoreError> {
        let mut out = HashMap::new();
        for row in self.skeletons.iter().map_err(|e| damaged(&self.path, e))? {
            let (k, v) = row.map_err(|e| damaged(&self.path, e))?;
            let s: SkeletonRecord = codec::decode(v.value(), "skeleton")
                .map_err(|e: CodecError| damaged(&self.path, e))?;
            out.insert(k.value(), s);
        }
        Ok(out)
    }

    /// How many skeletons are stored.
    pub fn skeleton_count(&self) -> Result<u64, StoreError> {
        self.skeletons.len().map_err(|e| damaged(&self.path, e))
    }

    /// The store's write generation when the snapshot was taken (each
    /// commit that changes it counts one).
    pub fn generation(&self) -> u64 {
        self.generation
    }

    /// The global frame id the next stored frame gets.
    pub fn next_gid(&self) -> u64 {
        self.next_gid
    }

    pub fn frame_count(&self) -> u64 {
        self.clips.iter().map(|c| c.record.frame_count as u64).sum()
    }

    /// The clip holding global frame `gid` and the frame's index in it.
    pub fn locate(&self, gid: u64) -> Option<(&StoredClip, u32)> {
        let i = self.clips.partition_point(|c| c.record.first_gid <= gid);
        let c = self.clips.get(i.checked_sub(1)?)?;
        c.gids()
            .contains(&gid)
            .then(|| (c, (gid - c.record.first_gid) as u32))
    }

    /// Calls `f(frames)` with the stored frames of chunk `chunk` of clip
    /// `clip_id`, without copying them.
    pub fn with_chunk<R>(
        &self,
        clip_id: u64,
        chunk: u32,
        f: impl FnOnce(PackedFrames<'_>) -> R,
    ) -> Result<R, StoreError> {
        let v = self
            .descriptors
            .get((clip_id, chunk))
            .map_err(|e| damaged(&self.path, e))?
            .ok_or_else(|| {
                damaged(
                    &self.path,
                    format!("descriptor chunk {chunk} of clip {clip_id} missing"),
                )
            })?;
        Ok(f(PackedFrames { bytes: v.value() }))
    }

    /// Calls `f(clip, first_frame, frames)` for every descriptor chunk of
    /// the live clips, in key order.
    pub fn for_each_chunk(
        &self,
        f: impl FnMut(&StoredClip, u32, PackedFrames<'_>),
    ) -> Result<(), StoreError> {
        self.for_each_chunk_in(0..self.clips.len(), f)
    }

    /// The clips split into at most `parts` runs of consecutive clips (in
    /// id order) of about equal frame counts: ranges of [`Snapshot::clips`]
    /// that cover it in order, none empty.
    pub fn clip_runs(&self, parts: usize) -> Vec<std::ops::Range<usize>> {
        let total = self.frame_count();
        let parts = parts.max(1) as u64;
        let mut runs = Vec::new();
        let (mut start, mut seen) = (0usize, 0u64);
        for (i, c) in self.clips.iter().enumerate() {
            seen += c.record.frame_count as u64;
            // Close the run once it holds its share of the frames.
            if seen * parts >= (runs.len() as u64 + 1) * total {
                runs.push(start..i + 1);
                start = i + 1;
            }
        }
        if start < self.clips.len() {
            runs.push(start..self.clips.len());
        }
        runs
    }

    /// As [`Snapshot::for_each_chunk`], for the chunks of the clips
    /// `self.clips()[run]`: the rows from the run's first clip up to the
    /// next run's, so that runs covering the clips in order read every row
    /// once (the first from the table's start, the last to its end), and a
    /// row of an unknown clip among them is damage as there. Runs may be
    /// read at once from several threads. `run` is within the clips.
    pub fn for_each_chunk_in(
        &self,
        run: std::ops::Range<usize>,
        mut f: impl FnMut(&StoredClip, u32, PackedFrames<'_>),
    ) -> Result<(), StoreError> {
        use std::ops::Bound;
        let from = match run.start {
            0 => Bound::Unbounded,
            i => Bound::Included((self.clips[i].id, 0u32)),
        };
        let to = match self.clips.get(run.end) {
            None => Bound::Unbounded,
            Some(c) => Bound::Excluded((c.id, 0u32)),
        };
        let rows = self
            .descriptors
            .range((from, to))
            .map_err(|e| damaged(&self.path, e))?;
        for row in rows {
            let (k, v) = row.map_err(|e| damaged(&self.path, e))?;
            let (clip, chunk) = k.value();
            let Ok(i) = self.clips.binary_search_by_key(&clip, |c| c.id) else {
                return Err(damaged(
                    &self.path,
                    format!("descriptors of unknown clip {clip}"),
                ));
            };
            let c = &self.clips[i];
            let bytes = self.checked_chunk(c, chunk, v.value())?;
            f(c, chunk * CHUNK_FRAMES as u32, PackedFrames { bytes });
        }
        Ok(())
    }

    /// A store damaged as `detail` says.
    pub(crate) fn damaged(&self, detail: impl std::fmt::Display) -> StoreError {
        damaged(&self.path, detail)
    }

    /// A chunk's bytes, if it has the size its clip's frame count implies.
    fn checked_chunk<'b>(
        &self,
        c: &StoredClip,
        chunk: u32,
        bytes: &'b [u8],
    ) -> Result<&'b [u8], StoreError> {
        let expect = (c.record.frame_count as usize)
            .saturating_sub(chunk as usize * CHUNK_FRAMES)
            .min(CHUNK_FRAMES)
            * FRAME_BYTES;
        if bytes.len() != expect {
            return Err(damaged(
                &self.path,
                format!(
                    "chunk {chunk} of clip {} has {} bytes, expected {expect}",
                    c.id,
                    bytes.len()
                ),
            ));
        }
        Ok(bytes)
    }

    /// As [`Snapshot::for_each_chunk`], for the clips of `ids` only: each
    /// clip's chunks read as one key range (a sequential read), the other
    /// clips never touched.
    pub fn for_each_chunk_of(
        &self,
        ids: &[u64],
        mut f: impl FnMut(&StoredClip, u32, PackedFrames<'_>),
    ) -> Result<(), StoreError> {
        let by_id: HashMap<u64, &StoredClip> = self.clips.iter().map(|c| (c.id, c)).collect();
        for &id in ids {
            let Some(c) = by_id.get(&id) else { continue };
            let rows = self
                .descriptors
                .range((id, 0u32)..=(id, u32::MAX))
                .map_err(|e| damaged(&self.path, e))?;
            for row in rows {
                let (k, v) = row.map_err(|e| damaged(&self.path, e))?;
                let (_, chunk) = k.value();
                let bytes = self.checked_chunk(c, chunk, v.value())?;
                f(c, chunk * CHUNK_FRAMES as u32, PackedFrames { bytes });
            }
        }
        Ok(())
    }

    /// The directions of stored frames, by global frame id, read chunk by
    /// chunk (each chunk once) in parallel; ids of removed clips are
    /// dropped. The order of the result is not that of `gids`.
    pub fn frames(&self, gids: &[u64]) -> Result<Vec<(u64, Directions)>, StoreError> {
        use rayon::prelude::*;
        let mut located: Vec<(u64, u32, usize, u64)> = gids
            .iter()
            .filter_map(|&g| {
                self.locate(g).map(|(c, f)| {
                    let (chunk, k) = chunk_position(f);
                    (c.id, chunk, k, g)
                })
            })
            .collect();
        located.sort_unstable();
        let groups: Vec<&[(u64, u32, usize, u64)]> =
            located.chunk_by(|a, b| (a.0, a.1) == (b.0, b.1)).collect();
        let per: Vec<Result<Vec<(u64, Directions)>, StoreError>> = groups
            .par_iter()
            .map(|group| {
                self.with_chunk(group[0].0, group[0].1, |frames| {
                    group
                        .iter()
                        .filter(|x| x.2 < frames.len())
                        .map(|&(_, _, k, gid)| (gid, frames.get(k)))
                        .collect()
                })
            })
            .collect();
        let mut out = Vec::with_capacity(gids.len());
        for p in per {
            out.extend(p?);
        }
        Ok(out)
    }

    /// Every stored frame of a clip, decoded.
    pub fn clip_frames(&self, clip: &StoredClip) -> Result<Vec<Directions>, StoreError> {
        let n = clip.record.frame_count as usize;
        let mut out = Vec::with_capacity(n);
        for chunk in 0..n.div_ceil(CHUNK_FRAMES) {
            self.with_chunk(clip.id, chunk as u32, |f| out.extend(f.iter()))?;
        }
        Ok(out)
    }

    /// Number of stored descriptor chunks (for consistency checks).
    pub fn chunk_count(&self) -> Result<u64, StoreError> {
        self.descriptors.len().map_err(|e| damaged(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_new_store_appears_whole_and_leaves_nothing_beside_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.redb");
        // What a creation killed before its link leaves, from a process
        // that is gone (no PID reaches 999999999 on Linux).
        let dead = dir.path().join("s.redb.creating-999999999");
        std::fs::write(&dead, b"half").unwrap();
        drop(Store::open(&path).unwrap());
        let mut names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        names.sort();
        if cfg!(target_os = "linux") {
            assert_eq!(names, ["s.redb"]);
        } else {
            assert_eq!(names, ["s.redb", "s.redb.creating-999999999"]);
        }
        // It is a store: it opens read-only with its tables.
        let s = Store::open_read_only(&path).unwrap();
        assert!(s.snapshot().unwrap().clips.is_empty());
        // A half-made file from a killed creation (redb's, no tables) is
        // never at the store's path; such a file there is not a store.
        let half = dir.path().join("half.redb");
        drop(redb::Database::create(&half).unwrap());
        assert!(matches!(
            Store::open(&half),
            Err(StoreError::NotAStore { .. })
        ));
    }

    #[test]
    fn open_errors_name_what_went_wrong() {
        // As root (CI's container) a read-only file opens anyway, so the
        // mapping is tested on the errors redb gives.
        let io = |kind| DatabaseError::Storage(redb::StorageError::Io(std::io::Error::from(kind)));
        let p = Path::new("/x/s.redb");
        let denied = open_error(p, io(std::io::ErrorKind::PermissionDenied));
        assert!(matches!(denied, StoreError::PermissionDenied { .. }));
        assert_eq!(
            denied.to_string(),
            "cannot write /x/s.redb: permission denied"
        );
        assert!(matches!(
            open_error(p, io(std::io::ErrorKind::NotFound)),
            StoreError::NotFound { .. }
        ));
        assert!(matches!(
            open_error(p, DatabaseError::DatabaseAlreadyOpen),
            StoreError::Busy { .. }
        ));
        assert!(matches!(
            open_error(p, io(std::io::ErrorKind::InvalidData)),
            StoreError::NotAStore { .. }
        ));
    }

    /// A store whose descriptor chunks disagree with its clips' records (a
    /// chunk gone) is damage to the index build's read of it, said so,
    /// rather than an index without those frames.
    #[test]
    fn a_missing_chunk_is_damage_to_the_index_builds_read() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("s.redb");
        let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        let mut db = crate::db::PoseDb::open(&path).unwrap();
        db.ingest(&[
            data.join("cmu_12_01_walk.bvh"),
            data.join("fair_dab_zup.bvh"),
        ])
        .unwrap();
        drop(db);
        let rdb = redb::Database::open(&path).unwrap();
        let tx = rdb.begin_write().unwrap();
        {
            let mut t = tx.open_table(DESCRIPTORS).unwrap();
            let first = t.first().unwrap().unwrap().0.value();
            t.remove(first).unwrap();
        }
        tx.commit().unwrap();
        drop(rdb);
        let store = Store::open_read_only(&path).unwrap();
        let snap = store.snapshot().unwrap();
        let proj = crate::index::fit_projection(&snap).unwrap();
        for parts in [1, 2, 8] {
            let e = crate::index::collect_keys_in(&snap, &proj, parts)
                .err()
                .expect("a missing chunk");
            assert!(
                matches!(e, StoreError::Damaged { .. })
                    && e.to_string().contains("where the clips' records count"),
                "{e}"
            );
        }
    }

    /// A write through a read-only handle is that, not damage.
    #[test]
    fn writing_through_a_read_only_handle_is_refused_as_such() {
        let dir = tempfile::tempdir().expect("temporary folder");
        let path = dir.path().join("s.redb");
        drop(Store::open(&path).expect("a new store"));
        let ro = Store::open_read_only(&path).expect("read-only");
        let e = ro.remove_clip("x").expect_err("read-only");
        assert!(matches!(e, StoreError::ReadOnly { .. }), "{e}");
        assert!(e.to_string().contains("opened read-only"), "{e}");
    }
}
