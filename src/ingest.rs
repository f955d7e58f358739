//! Ingest: folders and files -> stored clips. Files are found, read, hashed,
//! parsed, analysed and described in parallel (one worker per core); one
//! thread commits them, a group of files per transaction, in the walk's
//! order, so the same folder ingested into the same store gives the same
//! clips, gids and index whatever the timing.
//!
//! Incremental: a file whose content hash equals the stored clip of the same
//! name is not parsed again; a changed file replaces its clip; a bad file is
//! reported and skipped while the rest goes in.

use crate::clip::{Clip, ClipError};
use crate::descriptor::Describer;
use crate::descriptor::packing::{FRAME_BYTES, encode_frame};
use crate::format::bvh::{self, Hierarchy, stream::Streamed};
use crate::kinematics::Kinematics;
use crate::skeleton::{Analysis, AnalysisOptions};
use crate::store::codec::{ClipRecord, SkeletonRecord};
use crate::store::{NewClip, PutOutcome, Store, StoreError};
use rayon::prelude::*;
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A file found by the walk, with the name it is stored under.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Found {
    pub path: PathBuf,
    /// Path relative to the folder it was found in (`/`-separated), or the
    /// file name for a file given directly.
    pub name: String,
}

/// Files and folders that were not stored; `reason` names the path.
#[derive(Clone, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Skipped {
    /// Written lossily as UTF-8 (a non-UTF-8 name is reported, not an
    /// error of the report).
    #[serde(serialize_with = "lossy_path")]
    pub path: PathBuf,
    pub reason: String,
}

fn lossy_path<S: serde::Serializer>(p: &Path, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&p.to_string_lossy())
}

/// A motion file: `.bvh`, or `.amc` (read with its `.asf`), any case.
/// Walks the given paths: folders recursively (following symbolic links,
/// each real folder once, so link loops end), files as they are.
pub fn walk(roots: &[PathBuf]) -> (Vec<Found>, Vec<Skipped>) {
    let mut found = Vec::new();
    let mut skipped = Vec::new();
    let mut seen: HashSet<PathBuf> = HashSet::new();
    for root in roots {
        let meta = match std::fs::metadata(root) {
            Ok(m) => m,
            Err(e) => {
                skipped.push(Skipped {
                    path: root.clone(),
                    reason: format!("{}: cannot read: {e}", root.display()),
                });
                continue;
            }
        };
        if meta.is_file() {
            let name = root
                .file_name()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| root.to_string_lossy().into_owned());
            found.push(Found {
                path: root.clone(),
                name,
            });
            continue;
        }
        let mut stack: Vec<(PathBuf, String)> = vec![(root.clone(), String::new())];
        while let Some((dir, prefix)) = stack.pop() {
            match std::fs::canonicalize(&dir) {
                Ok(c) => {
                    if seen.contains(&c) {
                        // A symlink loop, or a second link to one folder.
                        skipped.push(Skipped {
                            reason: format!(
                                "{}: a link to a folder already walked ({}); not walked twice",
                                dir.display(),
                                c.display()
                            ),
                            path: dir.clone(),
                        });
                        continue;
                    }
                    seen.insert(c);
                }
                Err(e) => {
                    skipped.push(Skipped {
                        path: dir.clone(),
                        reason: format!("{}: cannot resolve: {e}", dir.display()),
                    });
                    continue;
                }
            }
            let entries = match std::fs::read_dir(&dir) {
                Ok(e) => e,
                Err(e) => {
                    skipped.push(Skipped {
                        path: dir.clone(),
                        reason: format!("{}: cannot read the folder: {e}", dir.display()),
                    });
                    continue;
                }
            };
            let mut items: Vec<PathBuf> =
                entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
            items.sort();
            for p in items.into_iter().rev() {
                let fname = p
                    .file_name()
                    .map(|n| n.to_string_lossy().into_owned())
                    .unwrap_or_default();
                let name = if prefix.is_empty() {
                    fname
                } else {
                    format!("{prefix}/{fname}")
                };
                match std::fs::metadata(&p) {
                    Ok(m) if m.is_dir() => stack.push((p, name)),
                    Ok(_) if crate::format::is_motion_file(&p) => {
                        found.push(Found { path: p, name })
                    }
                    Ok(_) => {}
                    Err(e) if crate::format::is_motion_file(&p) => skipped.push(Skipped {
                        reason: format!("{}: cannot read: {e}", p.display()),
                        path: p,
                    }),
                    Err(_) => {}
                }
            }
        }
    }
    (found, skipped)
}

/// What happened to one file.
#[derive(Clone, Debug, PartialEq)]
pub enum FileOutcome {
    Added { frames: u32 },
    Replaced { frames: u32 },
    Unchanged,
    Skipped { reason: String },
}

/// Progress events, for a bar or a log.
#[derive(Clone, Debug)]
pub enum Progress<'a> {
    /// The walk is done.
    Found { files: usize },
    /// One file is done.
    File {
        found: &'a Found,
        outcome: &'a FileOutcome,
    },
    /// The index is being rebuilt.
    Indexing { frames: u64 },
}

/// The summary of an ingest (`ingest --json` writes it, with the store's
/// counts and rates beside it).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct IngestReport {
    /// Motion files found.
    pub files: usize,
    /// Clips stored under a new name (a file with several takes adds one
    /// clip a take).
    pub added: usize,
    /// Clips stored over a clip of the same name whose file changed.
    pub replaced: usize,
    /// Files whose content was already stored under their name.
    pub unchanged: usize,
    /// Files, or takes of a file, not stored, each with its reason.
    pub skipped: Vec<Skipped>,
    /// Frames of the clips added or replaced.
    pub frames_added: u64,
    /// Bytes of the files read.
    pub bytes_read: u64,
    pub seconds: f64,
    /// Time spent rebuilding the index (included in `seconds`).
    pub index_seconds: f64,
}

impl IngestReport {
    pub fn changed(&self) -> bool {
        self.added + self.replaced > 0
    }
}

/// The skeleton's deduplication key: its structure, not its name or file.
pub fn fingerprint(h: &bvh::Hierarchy, opts: &AnalysisOptions) -> [u8; 32] {
    let mut hasher = blake3::Hasher::new();
    for n in &h.nodes {
        hasher.update(&(n.name.len() as u64).to_le_bytes());
        hasher.update(n.name.as_bytes());
        hasher.update(&n.parent.map_or(u64::MAX, |p| p as u64).to_le_bytes());
        for o in n.offset {
            hasher.update(&o.to_le_bytes());
        }
        hasher.update(&[n.end_site as u8, n.channels.len() as u8]);
        for c in &n.channels {
            hasher.update(&[*c as u8]);
        }
    }
    // The same hierarchy analysed without some joints is another skeleton.
    for g in &opts.ignore_joints {
        hasher.update(&(g.len() as u64).to_le_bytes());
        hasher.update(g.as_bytes());
    }
    *hasher.finalize().as_bytes()
}

/// Describes every frame of a clip: `frame_count * FRAME_BYTES` bytes.
pub fn describe_frames(clip: &Clip) -> Vec<u8> {
    describe_frames_with(clip, true)
}

/// [`describe_frames`], in parallel or on this thread.
fn describe_frames_with(clip: &Clip, parallel: bool) -> Vec<u8> {
    let m = &clip.bvh.motion;
    let mut out = vec![0u8; m.frame_count * FRAME_BYTES];
    describe_into(
        &clip.kinematics,
        &clip.describer,
        &m.values,
        m.stride,
        &mut out,
        parallel,
    );
    out
}

/// Describes the frames in `values` (`stride` each) into `out`
/// (`FRAME_BYTES` each): in parallel on rayon's pool, or on this thread
/// (an ingest worker while the other workers have files of their own:
/// [`Parallel::now`]).
fn describe_into(
    kin: &Kinematics,
    describer: &Describer,
    values: &[f32],
    stride: usize,
    out: &mut [u8],
    parallel: bool,
) {
    // Only the nodes the directions read are placed.
    let kin = kin.subset(&describer.direction_nodes());
    let scratch = || (Vec::new(), Vec::new(), Vec::with_capacity(FRAME_BYTES));
    let one = |(pos, rots, bytes): &mut (Vec<_>, Vec<_>, Vec<u8>), slot: &mut [u8], frame| {
        kin.positions_with(frame, pos, rots);
        bytes.clear();
        encode_frame(&describer.directions(pos), bytes);
        slot.copy_from_slice(bytes);
    };
    if parallel {
        out.par_chunks_mut(FRAME_BYTES)
            .zip(values.par_chunks(stride))
            .with_min_len(256)
            .for_each_init(scratch, |s, (slot, frame)| one(s, slot, frame));
    } else {
        let mut s = scratch();
        for (slot, frame) in out.chunks_mut(FRAME_BYTES).zip(values.chunks(stride)) {
            one(&mut s, slot, frame);
        }
    }
}

/// Whether an ingest worker describes its file's frames in parallel on
/// rayon's pool ([`describe_into`]), asked as it starts (and, for a
/// streamed file, before each block). A worker is not a thread of the
/// pool: it hands its parallel part to the pool's threads and sleeps
/// until they are done. With every file described so, a 10M-frame ingest
/// kept its workers busy 71% and 72% of the time and the pool's threads
/// 14% and 16%: 181% of the two cores, against about 193% now. So a
/// worker describes on its own thread while files are left for the other
/// workers, and in parallel only when they are not (the last files, or
/// one file alone).
struct Parallel<'a> {
    next_file: &'a std::sync::atomic::AtomicUsize,
    files: usize,
    workers: usize,
}

impl Parallel<'_> {
    /// Whether fewer files are left to take than the other workers.
    fn now(&self) -> bool {
        let taken = self.next_file.load(std::sync::atomic::Ordering::Relaxed);
        self.files.saturating_sub(taken) + 1 < self.workers
    }
}

/// The stored form of a clip analysed with `opts`.
pub fn prepare(
    clip: &Clip,
    opts: &AnalysisOptions,
    name: &str,
    content_hash: [u8; 32],
    file_bytes: u64,
) -> NewClip {
    prepare_with(clip, opts, name, content_hash, file_bytes, true)
}

/// [`prepare`], its frames described in parallel or on this thread.
fn prepare_with(
    clip: &Clip,
    opts: &AnalysisOptions,
    name: &str,
    content_hash: [u8; 32],
    file_bytes: u64,
    parallel: bool,
) -> NewClip {
    let described = Described {
        hierarchy: &clip.bvh.hierarchy,
        analysis: &clip.analysis,
        path: &clip.path,
        frame_time: clip.bvh.motion.frame_time,
        frame_count: clip.frame_count(),
    };
    let frames = describe_frames_with(clip, parallel);
    described.into_clip(opts, name, content_hash, file_bytes, frames)
}

/// What a stored clip is made of besides its frames.
struct Described<'a> {
    hierarchy: &'a Hierarchy,
    analysis: &'a Analysis,
    path: &'a Path,
    frame_time: f64,
    frame_count: usize,
}

impl Described<'_> {
    fn into_clip(
        self,
        opts: &AnalysisOptions,
        name: &str,
        content_hash: [u8; 32],
        file_bytes: u64,
        frames: Vec<u8>,
    ) -> NewClip {
        let h = self.hierarchy;
        let joints: Vec<usize> = h.joints().map(|(i, _)| i).collect();
        let mut joint_index = vec![u32::MAX; h.nodes.len()];
        for (k, &i) in joints.iter().enumerate() {
            joint_index[i] = k as u32;
        }
        let an = self.analysis;
        let skeleton = SkeletonRecord {
            fingerprint: fingerprint(h, opts),
            joints: joints.iter().map(|&i| h.nodes[i].name.clone()).collect(),
            parents: joints
                .iter()
                .map(|&i| h.nodes[i].parent.map_or(u32::MAX, |p| joint_index[p]))
                .collect(),
            groups: joints.iter().map(|&i| an.groups[i] as u8).collect(),
            up_axis: (an.up.index * 2 + usize::from(!an.up.positive)) as u8,
            size: an.size,
        };
        let source = std::fs::canonicalize(self.path)
            .unwrap_or_else(|_| self.path.to_path_buf())
            .to_string_lossy()
            .into_owned();
        let record = ClipRecord {
            name: name.to_string(),
            source,
            content_hash,
            frame_time: self.frame_time,
            frame_count: self.frame_count as u32,
            skeleton: 0,
            first_gid: 0,
            file_bytes,
            ingested_unix: std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map(|d| d.as_secs())
                .unwrap_or(0),
            ignore_joints: opts.ignore_joints.clone(),
        };
        NewClip {
            record,
            skeleton,
            frames,
        }
    }
}

/// BVH files over this many bytes are ingested streamed
/// ([`prepare_streamed`]): read twice (a sample for the analysis, then
/// every frame described as it is read) in bounded memory, rather than
/// held whole with their values (about 1.5 times the file).
pub const STREAM_BYTES: u64 = 64 << 20;

/// A BVH file read a block at a time: its analysis from the frames
/// [`crate::skeleton::analysis_frames`] names (the frames an analysis of
/// the whole file reads, so both give the same clip), then each block of
/// frames described as it is read. Memory: two blocks and the described
/// frames (`FRAME_BYTES` each), whatever the file's size.
pub fn prepare_streamed(
    path: &Path,
    name: &str,
    stored_hash: Option<&[u8; 32]>,
    opts: &AnalysisOptions,
) -> Result<Option<NewClip>, ClipError> {
    let s = Streamed::open(path)?;
    prepare_streamed_with(s, path, name, stored_hash, opts, &|| true)
}

/// [`prepare_streamed`] of the file `s` opened, each block described in
/// parallel when `parallel()` says so as it starts.
fn prepare_streamed_with(
    s: Streamed,
    path: &Path,
    name: &str,
    stored_hash: Option<&[u8; 32]>,
    opts: &AnalysisOptions,
    parallel: &dyn Fn() -> bool,
) -> Result<Option<NewClip>, ClipError> {
    let wanted = crate::skeleton::analysis_frames(s.declared_frames());
    let (sample, hash) = s.sample(&wanted)?;
    if stored_hash == Some(&hash) {
        return Ok(None);
    }
    if sample.count != s.declared_frames() {
        // The error the parser gives (a bad line before the end, or the
        // count), not an analysis of the wrong frames.
        let e = s.scan(None, |_, _| {}).err();
        return Err(e.unwrap_or_else(|| s.count_error(sample.count)).into());
    }
    let kin = Kinematics::for_frames(&s.hierarchy, &sample);
    let analysis =
        crate::skeleton::analyse_frames(&s.hierarchy, &kin, &sample, opts).map_err(|error| {
            ClipError::Analysis {
                file: path.to_path_buf(),
                error,
            }
        })?;
    let describer = Describer::new(&analysis);
    let stride = s.stride();
    let mut frames: Vec<u8> = Vec::with_capacity(s.declared_frames().min(1 << 24) * FRAME_BYTES);
    let count = s.scan(None, |_, values| {
        let start = frames.len();
        frames.resize(start + values.len() / stride * FRAME_BYTES, 0);
        let here = &mut frames[start..];
        describe_into(&kin, &describer, values, stride, here, parallel());
    })?;
    let file_bytes = s.file_bytes();
    let described = Described {
        hierarchy: &s.hierarchy,
        analysis: &analysis,
        path,
        frame_time: s.frame_time(),
        frame_count: count,
    };
    Ok(Some(
        described.into_clip(opts, name, hash, file_bytes, frames),
    ))
}

enum Prepared {
    /// The clips of a file (one, or one per animation of a glTF or FBX
    /// file) and the animations skipped, with the reason.
    Clips(Vec<NewClip>, Vec<String>, u64),
    Unchanged(u64),
    Bad(String, u64),
}

/// Ingests `roots` into `store`, analysing each file with `opts`. Errors
/// are store errors only; bad files are reported in the summary.
pub fn ingest(
    store: &Store,
    roots: &[PathBuf],
    opts: &AnalysisOptions,
    progress: &mut dyn FnMut(Progress<'_>),
) -> Result<IngestReport, StoreError> {
    let start = Instant::now();
    let (found, walk_skipped) = walk(roots);
    progress(Progress::Found { files: found.len() });
    let existing: Known = store
        .snapshot()?
        .clips
        .iter()
        .map(|c| {
            let r = &c.record;
            (
                r.name.clone(),
                (r.content_hash, r.source.clone(), r.ignore_joints.clone()),
            )
        })
        .collect();
    let mut by_hash: HashMap<[u8; 32], String> = existing
        .iter()
        .map(|(name, (hash, _, _))| (*hash, name.clone()))
        .collect();
    let mut report = IngestReport {
        files: found.len(),
        skipped: walk_skipped,
        ..Default::default()
    };
    for s in &report.skipped {
        let f = Found {
            path: s.path.clone(),
            name: s.path.to_string_lossy().into_owned(),
        };
        progress(Progress::File {
            found: &f,
            outcome: &FileOutcome::Skipped {
                reason: s.reason.clone(),
            },
        });
    }
    // Parallel preparation, one committing thread (this one), in the walk's
    // order. Workers take the files in order and run ahead of the next one
    // to commit only as far as `Released::wait_below` lets them, so
    // prepared clips cannot pile up in memory (the channel holds no more).
    let (tx, rx) = std::sync::mpsc::channel::<(usize, Prepared)>();
    let released = Released::default();
    let mut first_error: Option<StoreError> = None;
    let conflict = name_conflicts(&found, &existing);
    let next_file = std::sync::atomic::AtomicUsize::new(0);
    let workers = rayon::current_num_threads().max(1);
    let parallel = Parallel {
        next_file: &next_file,
        files: found.len(),
        workers,
    };
    std::thread::scope(|scope| {
        for _ in 0..workers {
            let tx = tx.clone();
            let (found, existing, conflict) = (&found, &existing, &conflict);
            let (next_file, released, parallel) = (&next_file, &released, &parallel);
            scope.spawn(move || {
                loop {
                    let i = next_file.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    if i >= found.len() {
                        break;
                    }
                    released.wait_below(i);
                    if let Some(ahead) = found.get(i + READ_AHEAD) {
                        will_need(&ahead.path);
                    }
                    let prepare = || match &conflict[i] {
                        Some(reason) => Prepared::Bad(reason.clone(), 0),
                        None => {
                            // Unchanged: the same bytes analysed the same way.
                            let same = stored_hash(existing, &found[i], opts);
                            prepare_file(&found[i], same, opts, &|| parallel.now())
                        }
                    };
                    // A panic (a bug) skips the file: the files after it
                    // wait for its turn, so it must still arrive.
                    let p = std::panic::catch_unwind(std::panic::AssertUnwindSafe(prepare))
                        .unwrap_or_else(|_| {
                            Prepared::Bad(
                                format!(
                                    "{}: internal error while preparing the file (a bug: please report it)",
                                    found[i].path.display()
                                ),
                                0,
                            )
                        });
                    released.prepared(group_frames(&p));
                    if tx.send((i, p)).is_err() {
                        break;
                    }
                }
            });
        }
        drop(tx);
        let mut prepared = InOrder {
            rx,
            pending: std::collections::BTreeMap::new(),
            next: 0,
            released: &released,
        };
        // The files prepared by now, committed together (one transaction).
        while let Some(group) = next_group(&mut prepared) {
            if first_error.is_some() {
                continue;
            }
            let mut batch = Batch::default();
            for (i, prepared) in group {
                batch.take(i, &found[i], prepared, &mut by_hash, &mut report);
            }
            match batch.commit(store, &mut report) {
                Ok(done) => {
                    for (i, outcome) in done {
                        progress(Progress::File {
                            found: &found[i],
                            outcome: &outcome,
                        });
                    }
                }
                Err(e) => first_error = Some(e),
            }
        }
    });
    if let Some(e) = first_error {
        return Err(e);
    }
    report.seconds = start.elapsed().as_secs_f64();
    Ok(report)
}

/// What ingest knows of each stored clip: content hash, source, ignored
/// joints.
type Known = HashMap<String, ([u8; 32], String, Vec<String>)>;

/// Why each found file cannot be stored under its name, if it cannot:
/// names are unique, the first file of a name wins in one run, and a
/// stored clip of another source is not replaced.
fn name_conflicts(found: &[Found], existing: &Known) -> Vec<Option<String>> {
    let mut first_of: HashMap<&str, usize> = HashMap::new();
    found
        .iter()
        .enumerate()
        .map(|(i, f)| {
            if let Some(&j) = first_of.get(f.name.as_str()) {
                return Some(format!(
                    "{}: another file of this ingest, {}, has the same clip name `{}`; ingest them from different folders",
                    f.path.display(),
                    found[j].path.display(),
                    f.name
                ));
            }
            first_of.insert(&f.name, i);
            let (_, source, _) = existing.get(&f.name)?;
            let here = std::fs::canonicalize(&f.path).ok()?;
            (Path::new(source) != here).then(|| {
                format!(
                    "{}: a clip named `{}` from another file ({source}) is already stored; `posedb remove {}` first to replace it",
                    f.path.display(),
                    f.name,
                    f.name
                )
            })
        })
        .collect()
}

/// The stored content hash of a found file's clip (for a glTF or FBX file
/// of several animations, of any of its `NAME#ANIMATION` clips), when it
/// was analysed with the same options.
fn stored_hash<'a>(existing: &'a Known, f: &Found, opts: &AnalysisOptions) -> Option<&'a [u8; 32]> {
    existing
        .get(&f.name)
        .or_else(|| {
            crate::format::Kind::of(&f.path)
                .is_some_and(|k| k.has_takes())
                .then_some(())?;
            let prefix = format!("{}#", f.name);
            existing
                .iter()
                .find(|(k, _)| k.starts_with(&prefix))
                .map(|(_, v)| v)
        })
        .filter(|(_, _, ignore)| *ignore == opts.ignore_joints)
        .map(|(h, _, _)| h)
}

/// Files ahead of the one a worker takes whose reading it asks the system
/// to start ([`will_need`]), so that the next files are being read from
/// disk while this one is parsed.
const READ_AHEAD: usize = 16;

/// Asks the system to start reading `path` into its page cache, without
/// waiting (`posix_fadvise(WILLNEED)`); a hint, so errors are ignored and
/// other systems do nothing. When a library is not in the page cache, the
/// workers otherwise wait on each read in turn. Opened without blocking,
/// so that a named pipe with a motion file's name does not hold the
/// worker here.
fn will_need(path: &Path) {
    #[cfg(target_os = "linux")]
    if let Ok(f) = {
        use std::os::unix::fs::OpenOptionsExt;
        std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(libc::O_NONBLOCK)
            .open(path)
    } {
        use std::os::fd::AsRawFd;
        // SAFETY: the descriptor is open (owned by `f`) for the call; the
        // call reads no memory of ours.
        unsafe { libc::posix_fadvise(f.as_raw_fd(), 0, 0, libc::POSIX_FADV_WILLNEED) };
    }
    #[cfg(not(target_os = "linux"))]
    let _ = path;
}

/// Files the workers may always run ahead of the next one to commit.
const QUEUED_FILES: usize = 8;

/// Further ahead, the workers go on while the files prepared and not yet
/// taken hold fewer frames than this (a group's: 14 MB of descriptors),
/// up to [`MOST_QUEUED_FILES`]. So a commit's fsync does not stop them: at
/// 10M frames the committing thread took 314-329 transactions, 8 s in
/// all, and eight files of the evaluation's (about 2,900 frames) are 11 ms
/// of both workers' parsing.
const QUEUED_FRAMES: u64 = GROUP_FRAMES;

/// Files the workers run ahead of the next one to commit, at most.
const MOST_QUEUED_FILES: usize = 1024;

/// The committing thread takes every file prepared by the time it is free,
/// and those prepared within [`GROUP_WINDOW`] of the first, up to this many
/// frames (14 MB of descriptors), into one transaction: one fsync per
/// group rather than per clip, and the preparing threads wait less on a
/// full queue. On the evaluation's 337,470-frame folder of 938 files
/// (`posedb ingest`, 2 cores, noisy): one transaction per clip 129-134k
/// frames/s, grouped 137-161k (the same build otherwise). A kill loses at
/// most the group being committed; nothing stored before.
const GROUP_FRAMES: u64 = 200_000;

/// How long the committing thread waits for more prepared files before it
/// commits a group. Without a wait it took the one or two files ready
/// each time: 2,211 fdatasync calls for the 2,814 files of the 1M-frame
/// evaluation folder (`strace -f -c`). A kill loses at most this much
/// more work.
const GROUP_WINDOW: std::time::Duration = std::time::Duration::from_millis(100);

/// The next prepared file in order and every one ready after it or
/// within [`GROUP_WINDOW`] of it, up to [`GROUP_FRAMES`]; `None` when
/// preparation is over.
fn next_group(prepared: &mut InOrder<'_>) -> Option<Vec<(usize, Prepared)>> {
    let first = prepared.next(None)?;
    let deadline = Instant::now() + GROUP_WINDOW;
    let mut frames = group_frames(&first.1);
    let mut group = vec![first];
    while frames < GROUP_FRAMES {
        match prepared.next(Some(deadline)) {
            Some(next) => {
                frames += group_frames(&next.1);
                group.push(next);
            }
            // The window is over, or preparation is.
            None => break,
        }
    }
    Some(group)
}

/// How many files (in the walk's order) the committing thread has taken,
/// and the frames of those prepared after them; workers wait on it
/// ([`Released::wait_below`]).
#[derive(Default)]
struct Released {
    ahead: std::sync::Mutex<Ahead>,
    moved: std::sync::Condvar,
}

#[derive(Default)]
struct Ahead {
    /// Files taken by the committing thread.
    taken: usize,
    /// Frames of the files prepared and not yet taken.
    frames: u64,
}

impl Ahead {
    /// Whether file `i` must wait before it is prepared: it is at least
    /// [`QUEUED_FILES`] past the next one to commit, and the files waiting
    /// hold [`QUEUED_FRAMES`] or it is [`MOST_QUEUED_FILES`] past. The next
    /// file to commit never waits, so the committing thread always gets
    /// it.
    fn holds(&self, i: usize) -> bool {
        i >= self.taken + QUEUED_FILES
            && (self.frames >= QUEUED_FRAMES || i >= self.taken + MOST_QUEUED_FILES)
    }
}

impl Released {
    /// Waits while file `i` must ([`Ahead::holds`]).
    fn wait_below(&self, i: usize) {
        let mut ahead = self.ahead.lock().unwrap_or_else(|e| e.into_inner());
        while ahead.holds(i) {
            ahead = self.moved.wait(ahead).unwrap_or_else(|e| e.into_inner());
        }
    }

    /// A worker prepared a file of `frames` frames.
    fn prepared(&self, frames: u64) {
        self.ahead.lock().unwrap_or_else(|e| e.into_inner()).frames += frames;
    }

    /// The committing thread took the files before `taken`, the last of
    /// `frames` frames.
    fn took(&self, taken: usize, frames: u64) {
        let mut ahead = self.ahead.lock().unwrap_or_else(|e| e.into_inner());
        ahead.taken = taken;
        ahead.frames = ahead.frames.saturating_sub(frames);
        drop(ahead);
        self.moved.notify_all();
    }
}

/// The prepared files as they arrive, handed on in the walk's order.
struct InOrder<'a> {
    rx: std::sync::mpsc::Receiver<(usize, Prepared)>,
    /// Arrived before their turn ([`Released::wait_below`] bounds them).
    pending: std::collections::BTreeMap<usize, Prepared>,
    next: usize,
    released: &'a Released,
}

impl InOrder<'_> {
    /// The next file in order; waits for it until `deadline` (`None`: as
    /// long as it takes). `None` when it does not come in time, or
    /// preparation is over.
    fn next(&mut self, deadline: Option<Instant>) -> Option<(usize, Prepared)> {
        loop {
            if let Some(p) = self.pending.remove(&self.next) {
                let i = self.next;
                self.next += 1;
                self.released.took(self.next, group_frames(&p));
                return Some((i, p));
            }
            let (i, p) = match deadline {
                None => self.rx.recv().ok()?,
                Some(d) => self
                    .rx
                    .recv_timeout(d.saturating_duration_since(Instant::now()))
                    .ok()?,
            };
            self.pending.insert(i, p);
        }
    }
}

fn group_frames(p: &Prepared) -> u64 {
    match p {
        Prepared::Clips(clips, _, _) => clips.iter().map(|c| c.record.frame_count as u64).sum(),
        _ => 0,
    }
}

/// One transaction's worth of files: their clips, and each file's outcome.
#[derive(Default)]
struct Batch {
    clips: Vec<NewClip>,
    /// Per file with clips in `clips`: its index, how many clips, frames.
    owners: Vec<(usize, usize, u32)>,
    /// Files decided without a write (unchanged, bad, a duplicate).
    done: Vec<(usize, FileOutcome)>,
}

impl Batch {
    /// Takes one prepared file: its outcome, or its clips to store.
    fn take(
        &mut self,
        i: usize,
        f: &Found,
        prepared: Prepared,
        by_hash: &mut HashMap<[u8; 32], String>,
        report: &mut IngestReport,
    ) {
        match prepared {
            Prepared::Unchanged(bytes) => {
                report.bytes_read += bytes;
                report.unchanged += 1;
                self.done.push((i, FileOutcome::Unchanged));
            }
            Prepared::Bad(reason, bytes) => {
                report.bytes_read += bytes;
                report.skipped.push(Skipped {
                    path: f.path.clone(),
                    reason: reason.clone(),
                });
                self.done.push((i, FileOutcome::Skipped { reason }));
            }
            Prepared::Clips(clips, notes, bytes) => {
                report.bytes_read += bytes;
                self.admit(i, f, clips, notes, by_hash, report);
            }
        }
    }

    /// Takes the clips of one file, unless its content is already stored
    /// under another name (then it is reported, not added).
    fn admit(
        &mut self,
        i: usize,
        f: &Found,
        clips: Vec<NewClip>,
        notes: Vec<String>,
        by_hash: &mut HashMap<[u8; 32], String>,
        report: &mut IngestReport,
    ) {
        let hash = clips[0].record.content_hash;
        let family = format!("{}#", f.name);
        if let Some(other) = by_hash.get(&hash)
            && *other != f.name
            && !other.starts_with(&family)
        {
            let reason = format!(
                "{}: same content as `{other}`, already stored; not added again",
                f.path.display()
            );
            report.skipped.push(Skipped {
                path: f.path.clone(),
                reason: reason.clone(),
            });
            self.done.push((i, FileOutcome::Skipped { reason }));
            return;
        }
        by_hash.insert(hash, clips[0].record.name.clone());
        for reason in notes {
            report.skipped.push(Skipped {
                path: f.path.clone(),
                reason,
            });
        }
        let frames = clips
            .iter()
            .fold(0u32, |n, c| n.saturating_add(c.record.frame_count));
        self.owners.push((i, clips.len(), frames));
        self.clips.extend(clips);
    }

    /// Stores the clips in one transaction; returns every file's outcome,
    /// in the order the files came.
    fn commit(
        self,
        store: &Store,
        report: &mut IngestReport,
    ) -> Result<Vec<(usize, FileOutcome)>, StoreError> {
        let Batch {
            clips,
            owners,
            mut done,
        } = self;
        let frames: Vec<u32> = clips.iter().map(|c| c.record.frame_count).collect();
        let outcomes = if clips.is_empty() {
            Vec::new()
        } else {
            store.put_clips(clips)?
        };
        let mut at = 0;
        for (i, n, file_frames) in owners {
            let mut added = false;
            for (o, &f) in outcomes[at..at + n].iter().zip(&frames[at..at + n]) {
                match o {
                    PutOutcome::Added => {
                        added = true;
                        report.added += 1;
                    }
                    PutOutcome::Replaced => report.replaced += 1,
                }
                report.frames_added += f as u64;
            }
            at += n;
            let frames = file_frames;
            done.push((
                i,
                if added {
                    FileOutcome::Added { frames }
                } else {
                    FileOutcome::Replaced { frames }
                },
            ));
        }
        done.sort_by_key(|&(i, _)| i);
        Ok(done)
    }
}

fn prepare_file(
    f: &Found,
    stored_hash: Option<&[u8; 32]>,
    opts: &AnalysisOptions,
    parallel: &dyn Fn() -> bool,
) -> Prepared {
    let bytes = std::fs::metadata(&f.path).map_or(0, |m| m.len());
    if bytes > STREAM_BYTES && crate::format::Kind::of(&f.path) == Some(crate::format::Kind::Bvh) {
        let streamed = Streamed::open(&f.path)
            .map_err(ClipError::from)
            .and_then(|s| prepare_streamed_with(s, &f.path, &f.name, stored_hash, opts, parallel));
        return match streamed {
            Ok(Some(clip)) if clip.record.frame_count == 0 => Prepared::Bad(
                format!("{}: the file has no frames", f.path.display()),
                bytes,
            ),
            Ok(Some(clip)) => Prepared::Clips(vec![clip], Vec::new(), bytes),
            Ok(None) => Prepared::Unchanged(bytes),
            Err(e) => Prepared::Bad(e.to_string(), bytes),
        };
    }
    let m = match crate::format::MotionBytes::read(&f.path) {
        Ok(m) => m,
        Err(e) => return Prepared::Bad(e.to_string(), 0),
    };
    let n = m.bytes.len() as u64;
    let hash = m.hash();
    if stored_hash == Some(&hash) {
        return Prepared::Unchanged(n);
    }
    let multi = m.kind().has_takes();
    let all = match m.takes() {
        Ok(t) => t,
        Err(e) => return Prepared::Bad(e.to_string(), n),
    };
    // The text is not needed past parsing (memory: one file's text and
    // values at once, not its text, values and clip).
    drop(m);
    let crate::format::Takes { takes, skipped, .. } = all;
    // A file of one animation keeps its plain name; several are
    // `NAME#ANIMATION`, their source `PATH#ANIMATION` (what `export` reads).
    let plain = !multi || takes.len() + skipped.len() == 1;
    let mut notes: Vec<String> = skipped
        .iter()
        .map(|(t, r)| format!("{}#{t}: skipped: {r}", f.path.display()))
        .collect();
    if takes.is_empty() {
        return Prepared::Bad(
            if notes.is_empty() {
                format!("{}: no animation in the file", f.path.display())
            } else {
                notes.join("; ")
            },
            n,
        );
    }
    let mut clips = Vec::with_capacity(takes.len());
    // Several takes: one rig, one analysis (`clip::analyse_takes`).
    let analyses: Vec<Option<_>> = if takes.len() > 1 {
        let bvhs: Vec<&crate::format::Bvh> = takes.iter().map(|t| &t.bvh).collect();
        let kins = crate::clip::kinematics_of(&bvhs);
        let analyses = crate::clip::analyse_takes(&bvhs, &kins, opts);
        kins.into_iter().zip(analyses).map(Some).collect()
    } else {
        (0..takes.len()).map(|_| None).collect()
    };
    for (take, analysis) in takes.into_iter().zip(analyses) {
        let label = if plain {
            f.path.display().to_string()
        } else {
            format!("{}#{}", f.path.display(), take.name)
        };
        let made = match analysis {
            Some((kin, a)) => Clip::with_analysis(take.bvh, &f.path, kin, a),
            None => Clip::from_bvh_with(take.bvh, &f.path, opts),
        };
        let clip = match made {
            Ok(c) => c,
            Err(e) if plain => return Prepared::Bad(e.to_string(), n),
            Err(e) => {
                notes.push(format!("{label}: {e}"));
                continue;
            }
        };
        if clip.frame_count() == 0 {
            if plain {
                return Prepared::Bad(format!("{label}: the file has no frames"), n);
            }
            notes.push(format!("{label}: no frames"));
            continue;
        }
        let name = if plain {
            f.name.clone()
        } else {
            format!("{}#{}", f.name, take.name)
        };
        let mut c = prepare_with(&clip, opts, &name, hash, n, parallel());
        if !plain {
            c.record.source = format!("{}#{}", c.record.source, take.name);
        }
        clips.push(c);
    }
    if clips.is_empty() {
        return Prepared::Bad(notes.join("; "), n);
    }
    Prepared::Clips(clips, notes, n)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The streamed path stores what the whole-file path stores, for every
    /// shipped humanoid BVH (and refuses what it refuses, with the same
    /// message).
    #[test]
    fn streamed_clips_equal_whole_file_clips() {
        let files = bvh::fixture_files();
        let opts = AnalysisOptions::default();
        let (mut same, mut refused) = (0, 0);
        for path in &files {
            let whole = bvh::read_file(path)
                .map_err(ClipError::from)
                .and_then(|b| Clip::from_bvh_with(b, path, &opts));
            let streamed = prepare_streamed(path, "x", None, &opts);
            match (whole, streamed) {
                (Ok(clip), Ok(Some(s))) => {
                    let bytes = std::fs::read(path).expect("fixture");
                    let hash = *blake3::hash(&bytes).as_bytes();
                    let w = prepare(&clip, &opts, "x", hash, bytes.len() as u64);
                    let strip = |mut r: ClipRecord| {
                        r.ingested_unix = 0;
                        r
                    };
                    assert_eq!(strip(s.record), strip(w.record), "{}", path.display());
                    assert_eq!(s.skeleton, w.skeleton, "{}", path.display());
                    assert!(s.frames == w.frames, "{}: frames differ", path.display());
                    same += 1;
                }
                (Err(a), Err(b)) => {
                    assert_eq!(a.to_string(), b.to_string());
                    refused += 1;
                }
                (a, b) => panic!(
                    "{}: whole {:?}, streamed {:?}",
                    path.display(),
                    a.err(),
                    b.err()
                ),
            }
        }
        assert!(same >= 8 && refused >= 15, "same {same}, refused {refused}");
    }

    /// A worker's frames described on its own thread are the pool's, byte
    /// for byte, whole or streamed (each block's way asked afresh).
    #[test]
    fn frames_described_on_one_thread_equal_the_parallel_ones() {
        let opts = AnalysisOptions::default();
        let mut compared = 0;
        for path in bvh::fixture_files() {
            let Ok(clip) = bvh::read_file(&path)
                .map_err(ClipError::from)
                .and_then(|b| Clip::from_bvh_with(b, &path, &opts))
            else {
                continue;
            };
            let parallel = describe_frames_with(&clip, true);
            assert_eq!(parallel.len(), clip.frame_count() * FRAME_BYTES);
            assert!(
                parallel == describe_frames_with(&clip, false),
                "{}",
                path.display()
            );
            // Streamed in blocks of 4 kB: every block one way, and the
            // ways alternating.
            let flip = std::cell::Cell::new(false);
            let ways: [&dyn Fn() -> bool; 3] = [&|| false, &|| true, &|| flip.replace(!flip.get())];
            for ask in ways {
                let s = Streamed::open_with_block(&path, 4096).expect("streamed");
                let s = prepare_streamed_with(s, &path, "x", None, &opts, ask)
                    .expect("streamed")
                    .expect("a clip");
                assert!(
                    s.frames == parallel,
                    "{}: streamed frames differ",
                    path.display()
                );
            }
            compared += 1;
        }
        assert!(compared >= 8, "{compared} clips compared");
    }

    /// The next file to commit never waits; a file further ahead waits
    /// only past QUEUED_FILES with a full queue of frames, or past
    /// MOST_QUEUED_FILES.
    #[test]
    fn the_workers_wait_only_for_a_full_queue() {
        let at = |taken, frames| Ahead { taken, frames };
        for frames in [0, QUEUED_FRAMES, u64::MAX] {
            assert!(!at(5, frames).holds(5));
            assert!(!at(5, frames).holds(5 + QUEUED_FILES - 1));
        }
        assert!(at(5, QUEUED_FRAMES).holds(5 + QUEUED_FILES));
        assert!(!at(5, QUEUED_FRAMES - 1).holds(5 + QUEUED_FILES));
        assert!(!at(5, 0).holds(5 + MOST_QUEUED_FILES - 1));
        assert!(at(5, 0).holds(5 + MOST_QUEUED_FILES));
        // Taking files moves the window and frees their frames.
        let r = Released::default();
        r.prepared(QUEUED_FRAMES + 10);
        assert!(r.ahead.lock().unwrap().holds(QUEUED_FILES));
        r.took(3, 20);
        let a = r.ahead.lock().unwrap();
        assert_eq!((a.taken, a.frames), (3, QUEUED_FRAMES - 10));
        assert!(!a.holds(QUEUED_FILES));
    }

    #[test]
    fn a_stored_hash_makes_the_streamed_file_unchanged() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/cmu_12_01_walk.bvh");
        let hash = *blake3::hash(&std::fs::read(&path).expect("fixture")).as_bytes();
        let opts = AnalysisOptions::default();
        assert!(matches!(
            prepare_streamed(&path, "x", Some(&hash), &opts),
            Ok(None)
        ));
    }
}
