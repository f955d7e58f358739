//! The library's front door: a pose database on disk (the redb store plus
//! its index file), with ingest, query, listing and removal.

use crate::clip::{Clip, ClipError};
use crate::index::{self, IndexError, KeyIndex};
use crate::ingest::{self, IngestReport, Progress};
use crate::query::{self, QueryPose, SearchOptions, SearchResult};
use crate::skeleton::AnalysisOptions;
use crate::store::{Snapshot, Store, StoreError};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Any failure of the database API.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error(transparent)]
    Store(#[from] StoreError),
    #[error(transparent)]
    Clip(#[from] ClipError),
    #[error(transparent)]
    Index(#[from] IndexError),
    #[error(transparent)]
    Read(#[from] crate::format::bvh::ReadError),
    /// No stored clip has this name.
    #[error("no clip named `{name}` in the store; `posedb list` shows the names")]
    UnknownClip { name: String },
    /// The clip has fewer frames.
    #[error("`{clip}` has {frames} frames (0..{}); frame {frame} does not exist", frames.saturating_sub(1))]
    NoSuchFrame {
        clip: String,
        frame: u32,
        frames: u32,
    },
    /// An export window that is not a pair of non-negative seconds.
    #[error("--before and --after are seconds >= 0; got {before} and {after}")]
    BadWindow { before: f64, after: f64 },
    /// The clip's source file no longer holds what was ingested.
    #[error("{}: the file changed since `{clip}` was ingested from it; ingest it again to export from it", file.display())]
    SourceChanged { clip: String, file: PathBuf },
}

/// What [`PoseDb::prune`] did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct PruneReport {
    /// Clips whose source file is gone: removed.
    pub removed: Vec<String>,
    /// Clips whose source file changed since it was ingested (kept; ingest
    /// the file again to update them).
    pub changed: Vec<String>,
}

/// Frames cut from a stored clip's source (see [`PoseDb::export`]).
#[derive(Clone, Debug, PartialEq)]
pub struct Excerpt {
    pub bvh: crate::format::bvh::Bvh,
    /// The source frame the excerpt's frame 0 is.
    pub first_frame: usize,
    pub source: PathBuf,
}

/// One stored clip, as `list` shows it (and `list --json` writes it).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ClipSummary {
    #[serde(rename = "clip")]
    pub name: String,
    pub frames: u32,
    pub fps: f64,
    pub skeleton: u64,
    /// The skeleton as a person tells it apart: joint count, root and the
    /// first joints (`31 joints: Hips, LHipJoint, LeftUpLeg, ...`).
    pub rig: String,
    pub joints: usize,
    pub source: String,
}

/// What `info` reports (and `info --json` writes).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Info {
    pub clips: usize,
    pub frames: u64,
    pub skeletons: usize,
    /// Store file plus index file, bytes.
    pub bytes: u64,
    pub store_bytes: u64,
    pub index_bytes: u64,
    pub schema_version: u32,
    /// Whether the index file covers every stored clip.
    pub index_current: bool,
}

/// Frames not covered by the index file above which a query rebuilds the
/// index in memory instead of scanning them.
const MAX_UNINDEXED: u64 = 50_000;

/// A pose database.
pub struct PoseDb {
    store: Store,
    writable: bool,
}

impl PoseDb {
    /// Opens (or creates) a database for reading and writing. Only one
    /// process may write at a time; others get [`StoreError::Busy`].
    pub fn open(path: impl AsRef<Path>) -> Result<PoseDb, Error> {
        Ok(PoseDb {
            store: Store::open(path.as_ref())?,
            writable: true,
        })
    }

    /// Opens an existing database for queries; another process may be
    /// ingesting into it meanwhile.
    pub fn open_read_only(path: impl AsRef<Path>) -> Result<PoseDb, Error> {
        Ok(PoseDb {
            store: Store::open_read_only(path.as_ref())?,
            writable: false,
        })
    }

    pub fn path(&self) -> &Path {
        self.store.path()
    }

    pub fn index_path(&self) -> PathBuf {
        index::index_path(self.store.path())
    }

    /// Ingests files and folders, then brings the index up to date and
    /// compacts the store file if anything changed.
    pub fn ingest(&mut self, roots: &[PathBuf]) -> Result<IngestReport, Error> {
        self.ingest_with(roots, &AnalysisOptions::default(), &mut |_| {})
    }

    /// As [`PoseDb::ingest`], analysing each file with `opts` (joints to
    /// leave out) and telling `progress` of each file. A stored file
    /// analysed with other options counts as changed.
    pub fn ingest_with(
        &mut self,
        roots: &[PathBuf],
        opts: &AnalysisOptions,
        progress: &mut dyn FnMut(Progress<'_>),
    ) -> Result<IngestReport, Error> {
        let start = Instant::now();
        let mut report = ingest::ingest(&self.store, roots, opts, progress)?;
        let snap = self.store.snapshot()?;
        let current = match index::load(&self.index_path()) {
            Ok(Some(m)) => m.generation() == snap.generation,
            _ => false,
        };
        // Pages freed by the per-file transactions go back: the store is
        // compacted (skipped, not an error, while another process reads).
        let compact = report.changed();
        if compact || !current {
            progress(Progress::Indexing {
                frames: snap.frame_count(),
            });
            let t = Instant::now();
            // What the index needs of the store is read first. The rest of
            // the build and the file's write then run beside the
            // compaction, which wants no reader open (at 10M frames it took
            // 1.1 s after the index's 15-17 s; beside it, ingests of 10M
            // frames took 1.8-2.0 s less).
            let read = index::read_for_build(&snap)?;
            let generation = snap.generation;
            drop(snap);
            let path = self.index_path();
            let store = &mut self.store;
            let (written, compacted) = std::thread::scope(|s| {
                let compaction = compact.then(|| s.spawn(|| store.compact()));
                let written = read
                    .build()
                    .and_then(|built| index::write(&path, &built, generation));
                report.index_seconds = t.elapsed().as_secs_f64();
                let compacted = compaction.map(|h| {
                    h.join()
                        .unwrap_or_else(|panic| std::panic::resume_unwind(panic))
                });
                (written, compacted)
            });
            written?;
            compacted.transpose()?;
        }
        report.seconds = start.elapsed().as_secs_f64();
        Ok(report)
    }

    fn write_index(&self, snap: &Snapshot) -> Result<(), Error> {
        let built = index::build(snap)?;
        index::write(&self.index_path(), &built, snap.generation)?;
        Ok(())
    }

    /// Compacts the store file (see [`Store::compact`]).
    pub fn compact(&mut self) -> Result<bool, Error> {
        Ok(self.store.compact()?)
    }

    /// Rebuilds the index file from the store.
    pub fn rebuild_index(&self) -> Result<(), Error> {
        let snap = self.store.snapshot()?;
        self.write_index(&snap)
    }

    /// A consistent view of the store, for several queries in a row.
    pub(crate) fn snapshot_now(&self) -> Result<Snapshot, Error> {
        Ok(self.store.snapshot()?)
    }

    /// The index to search `snap` with: the index file when it covers
    /// (nearly) everything, else one built in memory.
    pub(crate) fn index_of(&self, snap: &Snapshot) -> Result<Box<dyn KeyIndex>, Error> {
        if let Ok(Some(m)) = index::load(&self.index_path()) {
            let unindexed: u64 = snap
                .clips
                .iter()
                .filter(|c| c.record.first_gid >= m.covers_below())
                .map(|c| c.record.frame_count as u64)
                .sum();
            if unindexed <= MAX_UNINDEXED.max(snap.frame_count() / 10) {
                return Ok(Box::new(m));
            }
        }
        let built = index::build(snap)?;
        if self.writable {
            // A cache: failing to write it only costs the next query time.
            let _ = index::write(&self.index_path(), &built, snap.generation);
        }
        Ok(Box::new(built))
    }

    /// A snapshot and, unless the search is exhaustive, its index: what
    /// every query reads.
    fn view(&self, exact: bool) -> Result<(Snapshot, Option<Box<dyn KeyIndex>>), Error> {
        let snap = self.store.snapshot()?;
        let index = if exact {
            None
        } else {
            Some(self.index_of(&snap)?)
        };
        Ok((snap, index))
    }

    /// Finds the stored frames most like a stored clip's frame (its stored
    /// descriptor: no source file needed). With `opts.filter`'s
    /// `exclude_names` holding `clip`, the clip itself is left out.
    pub fn query_stored(
        &self,
        clip: &str,
        frame: u32,
        opts: &SearchOptions,
    ) -> Result<SearchResult, Error> {
        let snap = self.store.snapshot()?;
        let c = snap
            .clips
            .iter()
            .find(|c| c.record.name == clip)
            .ok_or_else(|| Error::UnknownClip {
                name: clip.to_string(),
            })?;
        if frame >= c.record.frame_count {
            return Err(Error::NoSuchFrame {
                clip: clip.to_string(),
                frame,
                frames: c.record.frame_count,
            });
        }
        let gid = c.record.first_gid + frame as u64;
        let dirs = snap
            .frames(&[gid])?
            .into_iter()
            .next()
            .map(|(_, d)| d)
            .ok_or_else(|| Error::UnknownClip {
                name: clip.to_string(),
            })?;
        drop(snap);
        self.query(&QueryPose::from_stored(dirs), opts)
    }

    /// Finds the stored frames most like a pose given as joint positions
    /// and a tree (see [`Clip::from_positions`]).
    pub fn query_positions(
        &self,
        positions: &[[f32; 3]],
        parents: &[Option<usize>],
        names: Option<&[String]>,
        rest: Option<&[[f32; 3]]>,
        opts: &SearchOptions,
    ) -> Result<SearchResult, Error> {
        let clip = Clip::from_positions(positions, parents, names, rest)?;
        self.query(&QueryPose::of_frame(&clip, 0), opts)
    }

    /// Finds the stored frames most like `pose`.
    pub fn query(&self, pose: &QueryPose, opts: &SearchOptions) -> Result<SearchResult, Error> {
        let (snap, index) = self.view(opts.exact)?;
        Ok(query::search(&snap, index.as_deref(), pose, opts)?)
    }

    /// [`PoseDb::query`] for several poses against one snapshot and one
    /// loaded index.
    pub fn query_many(
        &self,
        poses: &[QueryPose],
        opts: &SearchOptions,
    ) -> Result<Vec<SearchResult>, Error> {
        let (snap, index) = self.view(opts.exact)?;
        poses
            .iter()
            .map(|p| Ok(query::search(&snap, index.as_deref(), p, opts)?))
            .collect()
    }

    /// The stored stretches of motion most like `q` (see `crate::motion`).
    pub fn query_motion(
        &self,
        q: &crate::motion::Stretch,
        opts: &SearchOptions,
    ) -> Result<Vec<crate::motion::MotionMatch>, Error> {
        let (snap, index) = self.view(opts.exact)?;
        Ok(crate::motion::search(&snap, index.as_deref(), q, opts)?)
    }

    /// Finds the stored frames most like frame `frame` of a file (any
    /// skeleton).
    pub fn query_file(
        &self,
        file: &Path,
        frame: usize,
        opts: &SearchOptions,
    ) -> Result<SearchResult, Error> {
        let pose = pose_of_file(file, frame)?;
        self.query(&pose, opts)
    }

    /// Every stored clip, by name.
    pub fn clips(&self) -> Result<Vec<ClipSummary>, Error> {
        let snap = self.store.snapshot()?;
        let skeletons = snap.skeletons()?;
        let mut out: Vec<ClipSummary> = snap
            .clips
            .iter()
            .map(|c| ClipSummary {
                name: c.record.name.clone(),
                frames: c.record.frame_count,
                fps: 1.0 / c.record.frame_time,
                skeleton: c.record.skeleton,
                joints: skeletons
                    .get(&c.record.skeleton)
                    .map_or(0, |s| s.joints.len()),
                rig: skeletons
                    .get(&c.record.skeleton)
                    .map_or_else(String::new, |s| {
                        let first: Vec<&str> =
                            s.joints.iter().take(3).map(String::as_str).collect();
                        format!("{} joints: {}, ...", s.joints.len(), first.join(", "))
                    }),
                source: c.record.source.clone(),
            })
            .collect();
        out.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(out)
    }

    /// The frames of stored clip `name` from `before` seconds before frame
    /// `frame` to `after` seconds after it, as a BVH file of the same
    /// skeleton and channels. The store keeps descriptors, not channel
    /// values: the frames are read back from the file the clip was ingested
    /// from, after checking that its content hash is still the one stored.
    pub fn export(
        &self,
        name: &str,
        frame: u32,
        before: f64,
        after: f64,
    ) -> Result<Excerpt, Error> {
        let resolved = self.resolve(name)?;
        let name = resolved.as_deref().unwrap_or(name);
        let snap = self.store.snapshot()?;
        let clip = snap
            .clips
            .iter()
            .find(|c| c.record.name == name)
            .ok_or_else(|| Error::UnknownClip {
                name: name.to_string(),
            })?;
        let r = &clip.record;
        if frame >= r.frame_count {
            return Err(Error::NoSuchFrame {
                clip: name.to_string(),
                frame,
                frames: r.frame_count,
            });
        }
        if !(before.is_finite() && after.is_finite() && before >= 0.0 && after >= 0.0) {
            return Err(Error::BadWindow { before, after });
        }
        let source = PathBuf::from(&r.source);
        let bytes = crate::format::MotionBytes::read(&source)?;
        if bytes.hash() != r.content_hash {
            return Err(Error::SourceChanged {
                clip: name.to_string(),
                file: source,
            });
        }
        let full = bytes.parse()?;
        let m = &full.motion;
        let steps = |s: f64| (s / m.frame_time).round().min(u32::MAX as f64) as usize;
        let first = (frame as usize).saturating_sub(steps(before));
        let last = (frame as usize)
            .saturating_add(steps(after))
            .min(m.frame_count.saturating_sub(1));
        let values = m.values[first * m.stride..(last + 1) * m.stride].to_vec();
        Ok(Excerpt {
            bvh: crate::format::bvh::Bvh {
                hierarchy: full.hierarchy,
                motion: crate::format::bvh::Motion {
                    frame_count: last + 1 - first,
                    frame_time: m.frame_time,
                    stride: m.stride,
                    values,
                },
            },
            first_frame: first,
            source,
        })
    }

    /// The stored directions of a frame (by global frame id); `None` for a
    /// frame no longer stored.
    pub(crate) fn directions_of(
        &self,
        gid: u64,
    ) -> Result<Option<crate::descriptor::Directions>, Error> {
        let snap = self.store.snapshot()?;
        Ok(snap.frames(&[gid])?.into_iter().next().map(|(_, d)| d))
    }

    /// The stored poses of each motion match's stretch (`seconds` long,
    /// as the query's), sampled as the search sampled them, from one
    /// snapshot; `None` for a match whose clip is no longer stored or whose
    /// stretch runs past its end.
    pub fn stretches_of(
        &self,
        found: &[crate::motion::MotionMatch],
        seconds: f64,
    ) -> Result<Vec<Option<Vec<crate::descriptor::Directions>>>, Error> {
        let snap = self.store.snapshot()?;
        found
            .iter()
            .map(|m| {
                let Some(c) = snap.clips.iter().find(|c| c.id == m.clip_id) else {
                    return Ok(None);
                };
                let r = &c.record;
                let Some(frames) = crate::motion::sample_frames(
                    m.frame as usize,
                    seconds,
                    r.frame_time,
                    r.frame_count as usize,
                ) else {
                    return Ok(None);
                };
                let gids: Vec<u64> = frames.iter().map(|&f| r.first_gid + f as u64).collect();
                let poses: Vec<_> = snap.frames(&gids)?.into_iter().map(|(_, d)| d).collect();
                Ok((poses.len() == gids.len()).then_some(poses))
            })
            .collect()
    }

    /// Removes a clip (by the name `clips` shows, or its source path),
    /// updates the index and compacts the store file (which a removal
    /// would otherwise leave at its old size until the next ingest).
    pub fn remove(&mut self, name_or_source: &str) -> Result<bool, Error> {
        let Some(name) = self.resolve(name_or_source)? else {
            return Ok(false);
        };
        let removed = self.store.remove_clip(&name)?;
        if removed {
            self.rebuild_index()?;
            self.store.compact()?;
        }
        Ok(removed)
    }

    /// The stored name of a clip given by its name or by its source file
    /// (as given, or canonical; `FILE#ANIMATION` for one animation).
    pub fn resolve(&self, name_or_source: &str) -> Result<Option<String>, Error> {
        let snap = self.store.snapshot()?;
        if snap.clips.iter().any(|c| c.record.name == name_or_source) {
            return Ok(Some(name_or_source.to_string()));
        }
        let (file, take) = crate::format::split_take(Path::new(name_or_source));
        let Ok(canon) = std::fs::canonicalize(&file) else {
            return Ok(None);
        };
        let want = match take {
            Some(t) => format!("{}#{t}", canon.display()),
            None => canon.display().to_string(),
        };
        Ok(snap
            .clips
            .iter()
            .find(|c| c.record.source == want)
            .map(|c| c.record.name.clone()))
    }

    /// Removes every clip whose source file is gone; reports (and keeps)
    /// those whose source changed since it was ingested.
    pub fn prune(&mut self) -> Result<PruneReport, Error> {
        let snap = self.store.snapshot()?;
        let mut report = PruneReport::default();
        let mut hashes: std::collections::HashMap<PathBuf, Option<[u8; 32]>> = Default::default();
        for c in snap.clips.iter() {
            let (file, _) = crate::format::split_take(Path::new(&c.record.source));
            if !file.exists() {
                report.removed.push(c.record.name.clone());
                continue;
            }
            let h = hashes.entry(file.clone()).or_insert_with(|| {
                crate::format::MotionBytes::read(&file)
                    .ok()
                    .map(|m| m.hash())
            });
            if *h != Some(c.record.content_hash) {
                report.changed.push(c.record.name.clone());
            }
        }
        drop(snap);
        for name in &report.removed {
            self.store.remove_clip(name)?;
        }
        if !report.removed.is_empty() {
            self.rebuild_index()?;
            self.store.compact()?;
        }
        Ok(report)
    }

    /// Counts and sizes.
    pub fn info(&self) -> Result<Info, Error> {
        let snap = self.store.snapshot()?;
        let size = |p: &Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
        let store_bytes = size(self.store.path());
        let index_bytes = size(&self.index_path());
        let index_current = matches!(
            index::load(&self.index_path()),
            Ok(Some(m)) if m.generation() == snap.generation
        );
        Ok(Info {
            clips: snap.clips.len(),
            frames: snap.frame_count(),
            skeletons: snap.skeleton_count()? as usize,
            bytes: store_bytes + index_bytes,
            store_bytes,
            index_bytes,
            schema_version: crate::store::SCHEMA_VERSION,
            index_current,
        })
    }
}

/// The query pose of frame `frame` of a file.
pub fn pose_of_file(file: &Path, frame: usize) -> Result<QueryPose, Error> {
    pose_of_file_with(file, frame, &AnalysisOptions::default())
}

/// As [`pose_of_file`], the file analysed with `opts`.
pub fn pose_of_file_with(
    file: &Path,
    frame: usize,
    opts: &AnalysisOptions,
) -> Result<QueryPose, Error> {
    let clip = Clip::open_with(file, opts)?;
    clip.check_frame(frame)?;
    Ok(QueryPose::of_frame(&clip, frame))
}

/// Past the facade: the store's snapshot, the index a query would use and a
/// stored frame's directions, for tools that look inside (the evaluation,
/// the profiling examples). Not needed to ingest or query; bring it in
/// with `use posedb::advanced::Internals`.
pub mod advanced {
    use super::{Error, PoseDb};
    pub use crate::descriptor::Directions;
    pub use crate::index::KeyIndex;
    pub use crate::store::Snapshot;

    pub trait Internals {
        /// A consistent view of the store, for several queries in a row.
        fn snapshot(&self) -> Result<Snapshot, Error>;
        /// The index to search `snap` with: the index file when it covers
        /// (nearly) everything, else one built in memory.
        fn index_for(&self, snap: &Snapshot) -> Result<Box<dyn KeyIndex>, Error>;
        /// The stored directions of a frame (by global frame id); `None`
        /// for a frame no longer stored.
        fn stored_directions(&self, gid: u64) -> Result<Option<Directions>, Error>;
    }

    impl Internals for PoseDb {
        fn snapshot(&self) -> Result<Snapshot, Error> {
            self.snapshot_now()
        }
        fn index_for(&self, snap: &Snapshot) -> Result<Box<dyn KeyIndex>, Error> {
            self.index_of(snap)
        }
        fn stored_directions(&self, gid: u64) -> Result<Option<Directions>, Error> {
            self.directions_of(gid)
        }
    }
}
