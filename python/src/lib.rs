//! posedb for Python: a thin pyo3 layer over the Rust library (the same
//! code the command line runs). Errors become `posedb.Error` subclasses
//! with the command line's messages; the GIL is released while files are
//! read, analysed, ingested and searched.

use numpy::ndarray::Array3;
use numpy::{IntoPyArray, PyArray3};
use posedb_core::descriptor::Form;
use posedb_core::query::Filter;
use posedb_core::skeleton::Group;
use posedb_core::{Clip, ClipError, PoseDb, SearchOptions};
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyDict;
use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::Arc;

create_exception!(posedb, Error, PyException, "Every posedb error.");
create_exception!(
    posedb,
    ReadError,
    Error,
    "A file that cannot be read or parsed (names the file and line)."
);
create_exception!(
    posedb,
    AnalysisError,
    Error,
    "A skeleton that cannot be analysed as a humanoid."
);
create_exception!(
    posedb,
    StoreError,
    Error,
    "A store that cannot be opened, read or written."
);
create_exception!(
    posedb,
    RequestError,
    Error,
    "A request the store cannot answer: unknown clip, frame out of range, bad argument."
);

fn clip_err(e: ClipError) -> PyErr {
    let msg = e.to_string();
    match e {
        ClipError::Read(_) => ReadError::new_err(msg),
        ClipError::Analysis { .. } => AnalysisError::new_err(msg),
        ClipError::NoSuchFrame { .. } => RequestError::new_err(msg),
    }
}

/// Runs `f` with the GIL released and the calling thread as worker 0 of
/// posedb's own pool (`posedb::threads`), as the command line runs its
/// searches, scans and index builds: the parallel parts start at once on
/// this thread instead of waiting for a sleeping worker to wake. The
/// first Python thread to get here joins that pool for good; others use
/// rayon's global pool, as before.
fn released<T: Send>(py: Python<'_>, f: impl FnOnce() -> T + Send) -> T {
    py.allow_threads(|| {
        // Without the pool the work still runs, on the global one.
        let _ = posedb_core::threads::work_on_calling_thread();
        f()
    })
}

fn db_err(e: posedb_core::Error) -> PyErr {
    use posedb_core::Error as E;
    let msg = e.to_string();
    match e {
        E::Clip(c) => clip_err(c),
        E::Read(_) => ReadError::new_err(msg),
        E::Store(_) | E::Index(_) => StoreError::new_err(msg),
        _ => RequestError::new_err(msg),
    }
}

/// A motion file read and analysed.
#[pyclass(name = "Clip", module = "posedb", frozen)]
struct PyClip {
    inner: Arc<Clip>,
    /// Node indices of the joints (End Sites left out), in file order.
    joints: Vec<usize>,
}

impl PyClip {
    fn new(c: Clip) -> PyClip {
        let joints = c.bvh.hierarchy.joints().map(|(i, _)| i).collect();
        PyClip {
            inner: Arc::new(c),
            joints,
        }
    }
}

#[pymethods]
impl PyClip {
    /// The file it was read from.
    #[getter]
    fn path(&self) -> PathBuf {
        self.inner.path.clone()
    }

    /// For a glTF or FBX file: the animation read.
    #[getter]
    fn animation(&self) -> Option<String> {
        self.inner.take.as_ref().map(|(n, _)| n.clone())
    }

    /// Joint names (End Sites left out), in file order.
    #[getter]
    fn joint_names(&self) -> Vec<String> {
        let h = &self.inner.bvh.hierarchy;
        self.joints
            .iter()
            .map(|&i| h.nodes[i].name.clone())
            .collect()
    }

    /// Each joint's parent (an index into `joint_names`), -1 for the root.
    #[getter]
    fn parents(&self) -> Vec<i64> {
        let h = &self.inner.bvh.hierarchy;
        self.joints
            .iter()
            .map(|&i| {
                h.nodes[i]
                    .parent
                    .and_then(|p| self.joints.iter().position(|&j| j == p))
                    .map_or(-1, |k| k as i64)
            })
            .collect()
    }

    #[getter]
    fn fps(&self) -> f64 {
        self.inner.bvh.motion.fps()
    }

    #[getter]
    fn frame_count(&self) -> usize {
        self.inner.frame_count()
    }

    /// Group name -> the joint names in it (left_leg, right_leg, left_arm,
    /// right_arm, spine, head); joints in no group are left out.
    #[getter]
    fn groups(&self) -> HashMap<String, Vec<String>> {
        let h = &self.inner.bvh.hierarchy;
        let g = &self.inner.analysis.groups;
        let mut out: HashMap<String, Vec<String>> = Group::ALL
            .iter()
            .map(|g| (g.name().to_string(), Vec::new()))
            .collect();
        for &i in &self.joints {
            if let Some(v) = out.get_mut(g[i].name()) {
                v.push(h.nodes[i].name.clone());
            }
        }
        out
    }

    /// The up axis found, e.g. "+Y".
    #[getter]
    fn up_axis(&self) -> String {
        self.inner.analysis.up.to_string()
    }

    /// Global joint positions in file units, float32, shape (frames,
    /// joints, 3), in `joint_names` order.
    fn positions<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f32>> {
        let c = Arc::clone(&self.inner);
        let joints = self.joints.clone();
        let a = py.allow_threads(move || {
            let n = c.frame_count();
            let mut a = Array3::<f32>::zeros((n, joints.len(), 3));
            let mut p = Vec::new();
            for f in 0..n {
                c.kinematics.positions(c.bvh.motion.frame(f), &mut p);
                for (k, &j) in joints.iter().enumerate() {
                    for d in 0..3 {
                        a[[f, k, d]] = p[j][d];
                    }
                }
            }
            a
        });
        a.into_pyarray(py)
    }

    /// The descriptor of every frame: 16 unit bone directions, float32,
    /// shape (frames, 16, 3), in the canonical frame (schema.md section 2).
    fn clouds<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f32>> {
        let c = Arc::clone(&self.inner);
        let a = py.allow_threads(move || {
            let n = c.frame_count();
            let mut a = Array3::<f32>::zeros((n, posedb_core::descriptor::DIRECTIONS, 3));
            for f in 0..n {
                for (k, d) in c.directions(f).iter().enumerate() {
                    for x in 0..3 {
                        a[[f, k, x]] = d[x];
                    }
                }
            }
            a
        });
        a.into_pyarray(py)
    }

    fn __repr__(&self) -> String {
        format!(
            "Clip({:?}, {} joints, {} frames at {:.3} fps)",
            self.inner.path.display().to_string(),
            self.joints.len(),
            self.inner.frame_count(),
            self.inner.bvh.motion.fps()
        )
    }
}

/// A path or an already read clip.
#[derive(FromPyObject)]
enum ClipArg {
    Clip(Py<PyClip>),
    Path(PathBuf),
}

impl ClipArg {
    fn get(self, py: Python<'_>) -> PyResult<Arc<Clip>> {
        Ok(match self {
            ClipArg::Clip(c) => Arc::clone(&c.get().inner),
            ClipArg::Path(p) => Arc::new(py.allow_threads(|| Clip::open(&p)).map_err(clip_err)?),
        })
    }
}

/// Reads and analyses a motion file (BVH, AMC with its ASF, glTF/GLB, FBX;
/// `FILE#ANIMATION` for one animation).
#[pyfunction]
fn read(py: Python<'_>, path: PathBuf) -> PyResult<PyClip> {
    let c = py.allow_threads(|| Clip::open(&path)).map_err(clip_err)?;
    Ok(PyClip::new(c))
}

/// The result of comparing two poses.
#[pyclass(name = "Comparison", module = "posedb", frozen, get_all)]
struct PyComparison {
    distance: f32,
    similarity: f32,
    /// Group name -> that group's distance.
    groups: HashMap<String, f32>,
    yaw_degrees: f32,
}

#[pymethods]
impl PyComparison {
    fn __repr__(&self) -> String {
        format!(
            "Comparison(distance={:.5}, similarity={:.4})",
            self.distance, self.similarity
        )
    }
}

/// One frame of a scanned clip.
#[pyclass(name = "FrameMatch", module = "posedb", frozen, get_all)]
struct PyFrameMatch {
    frame: usize,
    time: f64,
    distance: f32,
    similarity: f32,
}

#[pymethods]
impl PyFrameMatch {
    fn __repr__(&self) -> String {
        format!(
            "FrameMatch(frame={}, distance={:.5}, similarity={:.4})",
            self.frame, self.distance, self.similarity
        )
    }
}

/// Compares frame `frame_a` of `a` with frame `frame_b` of `b` (paths or
/// Clips), as `posedb compare` does: a Comparison. Without `frame_b`, the
/// `k` frames of `b` most like it, best first (a list of FrameMatch).
#[pyfunction]
#[pyo3(signature = (a, b, frame_a=0, frame_b=None, k=10))]
fn compare(
    py: Python<'_>,
    a: ClipArg,
    b: ClipArg,
    frame_a: usize,
    frame_b: Option<usize>,
    k: usize,
) -> PyResult<PyObject> {
    let (ca, cb) = (a.get(py)?, b.get(py)?);
    ca.check_frame(frame_a).map_err(clip_err)?;
    if let Some(fb) = frame_b {
        cb.check_frame(fb).map_err(clip_err)?;
    }
    let opts = posedb_core::CompareOptions::default();
    let form = Form::Directions;
    let qa = ca.cloud(frame_a, form);
    if let Some(fb) = frame_b {
        let c = py.allow_threads(|| posedb_core::compare(&qa, &cb.cloud(fb, form), &opts));
        let groups = Group::ALL
            .iter()
            .map(|g| (g.name().to_string(), c.groups[g.index()].distance))
            .collect();
        let r = PyComparison {
            distance: c.distance,
            similarity: c.similarity,
            groups,
            yaw_degrees: c.yaw_degrees(),
        };
        return Ok(Py::new(py, r)?.into_any());
    }
    let scored = py.allow_threads(|| {
        let mut s: Vec<(usize, f32)> = cb
            .clouds(form)
            .iter()
            .enumerate()
            .map(|(f, c)| (f, posedb_core::compare(&qa, c, &opts).distance))
            .collect();
        s.sort_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)));
        s.truncate(k.max(1));
        s
    });
    let ft = cb.bvh.motion.frame_time;
    let list: Vec<PyFrameMatch> = scored
        .into_iter()
        .map(|(frame, distance)| PyFrameMatch {
            frame,
            time: frame as f64 * ft,
            distance,
            similarity: posedb_core::align::similarity(distance),
        })
        .collect();
    Ok(list.into_pyobject(py)?.into_any().unbind())
}

/// One answer of a query.
#[pyclass(name = "Match", module = "posedb", frozen, get_all)]
struct PyMatch {
    clip: String,
    frame: u32,
    time: f64,
    distance: f32,
    similarity: f32,
}

#[pymethods]
impl PyMatch {
    fn __repr__(&self) -> String {
        format!(
            "Match(clip={:?}, frame={}, distance={:.5}, similarity={:.4})",
            self.clip, self.frame, self.distance, self.similarity
        )
    }
}

fn matches(r: posedb_core::SearchResult) -> Vec<PyMatch> {
    r.matches
        .into_iter()
        .map(|m| PyMatch {
            clip: m.clip,
            frame: m.frame,
            time: m.time,
            distance: m.distance,
            similarity: m.similarity,
        })
        .collect()
}

/// A posedb store.
#[pyclass(name = "Db", module = "posedb")]
struct PyDb {
    inner: PoseDb,
}

#[allow(clippy::too_many_arguments)]
fn search_options(
    k: usize,
    exact: bool,
    all_frames: bool,
    per_clip: Option<usize>,
    clips: Option<Vec<String>>,
    skeleton: Option<u64>,
    min_similarity: Option<f32>,
) -> PyResult<SearchOptions> {
    if k == 0 {
        return Err(RequestError::new_err("k must be at least 1"));
    }
    if per_clip == Some(0) {
        return Err(RequestError::new_err("per_clip must be at least 1"));
    }
    if let Some(s) = min_similarity
        && !(0.0..=1.0).contains(&s)
    {
        return Err(RequestError::new_err(format!(
            "min_similarity is between 0 and 1; got {s}"
        )));
    }
    Ok(SearchOptions {
        k,
        exact,
        collapse: !all_frames,
        filter: Filter {
            clips: clips.unwrap_or_default(),
            skeleton,
            per_clip,
            min_similarity,
            ..Default::default()
        },
        ..Default::default()
    })
}

#[pymethods]
impl PyDb {
    /// Ingests files and folders (recursively); returns the report as a
    /// dict (added, replaced, unchanged, skipped: [(path, reason)], frames,
    /// seconds).
    fn ingest<'py>(
        &mut self,
        py: Python<'py>,
        paths: Vec<PathBuf>,
    ) -> PyResult<Bound<'py, PyDict>> {
        let db = &mut self.inner;
        let r = released(py, || db.ingest(&paths)).map_err(db_err)?;
        let d = PyDict::new(py);
        d.set_item("files", r.files)?;
        d.set_item("added", r.added)?;
        d.set_item("replaced", r.replaced)?;
        d.set_item("unchanged", r.unchanged)?;
        let skipped: Vec<(String, String)> = r
            .skipped
            .iter()
            .map(|s| (s.path.display().to_string(), s.reason.clone()))
            .collect();
        d.set_item("skipped", skipped)?;
        d.set_item("frames", r.frames_added)?;
        d.set_item("seconds", r.seconds)?;
        Ok(d)
    }

    /// The stored frames most like frame `frame` of the file at `path`
    /// (any format, any skeleton), best first: a list of Match. The
    /// filters are the command line's.
    #[pyo3(signature = (path, frame=0, k=10, exact=false, all_frames=false, exclude_self=false, per_clip=None, clips=None, skeleton=None, min_similarity=None))]
    #[allow(clippy::too_many_arguments)]
    fn query(
        &self,
        py: Python<'_>,
        path: PathBuf,
        frame: usize,
        k: usize,
        exact: bool,
        all_frames: bool,
        exclude_self: bool,
        per_clip: Option<usize>,
        clips: Option<Vec<String>>,
        skeleton: Option<u64>,
        min_similarity: Option<f32>,
    ) -> PyResult<Vec<PyMatch>> {
        let mut opts = search_options(
            k,
            exact,
            all_frames,
            per_clip,
            clips,
            skeleton,
            min_similarity,
        )?;
        let db = &self.inner;
        let r = released(
            py,
            || -> Result<posedb_core::SearchResult, posedb_core::Error> {
                if exclude_self {
                    opts.filter
                        .exclude_content
                        .push(posedb_core::format::MotionBytes::read(&path)?.hash());
                }
                db.query_file(&path, frame, &opts)
            },
        );
        Ok(matches(r.map_err(db_err)?))
    }

    /// As `query`, with a stored clip's frame as the query (no file needed).
    #[pyo3(signature = (clip, frame=0, k=10, exact=false, exclude_self=false, per_clip=None, clips=None, skeleton=None, min_similarity=None))]
    #[allow(clippy::too_many_arguments)]
    fn query_stored(
        &self,
        py: Python<'_>,
        clip: String,
        frame: u32,
        k: usize,
        exact: bool,
        exclude_self: bool,
        per_clip: Option<usize>,
        clips: Option<Vec<String>>,
        skeleton: Option<u64>,
        min_similarity: Option<f32>,
    ) -> PyResult<Vec<PyMatch>> {
        let mut opts = search_options(k, exact, false, per_clip, clips, skeleton, min_similarity)?;
        if exclude_self {
            opts.filter.exclude_names.push(clip.clone());
        }
        let db = &self.inner;
        let r = released(py, || db.query_stored(&clip, frame, &opts));
        Ok(matches(r.map_err(db_err)?))
    }

    /// A pose without a file: `positions`, a (joints, 3) array or list (e.g. 3D
    /// keypoints of a pose estimator), and `parents` (-1 for the root);
    /// the skeleton is analysed from that pose (and `rest`, optional rest
    /// positions of the same joints).
    #[pyo3(signature = (positions, parents, names=None, k=10, rest=None, exact=false, per_clip=None, clips=None, skeleton=None, min_similarity=None))]
    #[allow(clippy::too_many_arguments)]
    fn query_positions(
        &self,
        py: Python<'_>,
        positions: Vec<[f64; 3]>,
        parents: Vec<i64>,
        names: Option<Vec<String>>,
        k: usize,
        rest: Option<Vec<[f64; 3]>>,
        exact: bool,
        per_clip: Option<usize>,
        clips: Option<Vec<String>>,
        skeleton: Option<u64>,
        min_similarity: Option<f32>,
    ) -> PyResult<Vec<PyMatch>> {
        let opts = search_options(k, exact, false, per_clip, clips, skeleton, min_similarity)?;
        let rows =
            |a: &[[f64; 3]]| -> Vec<[f32; 3]> { a.iter().map(|r| r.map(|v| v as f32)).collect() };
        let pos = rows(&positions);
        let rest = rest.as_deref().map(rows);
        let parents: Vec<Option<usize>> =
            parents.iter().map(|&p| usize::try_from(p).ok()).collect();
        let db = &self.inner;
        let r = released(py, || {
            db.query_positions(&pos, &parents, names.as_deref(), rest.as_deref(), &opts)
        });
        Ok(matches(r.map_err(db_err)?))
    }

    /// Counts and sizes, as a dict.
    fn info<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let i = self.inner.info().map_err(db_err)?;
        let d = PyDict::new(py);
        d.set_item("clips", i.clips)?;
        d.set_item("frames", i.frames)?;
        d.set_item("skeletons", i.skeletons)?;
        d.set_item("bytes", i.bytes)?;
        d.set_item("schema_version", i.schema_version)?;
        Ok(d)
    }

    /// The stored clips: a list of dicts (clip, frames, fps, skeleton,
    /// joints, source).
    fn list<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let clips = self.inner.clips().map_err(db_err)?;
        clips
            .into_iter()
            .map(|c| {
                let d = PyDict::new(py);
                d.set_item("clip", c.name)?;
                d.set_item("frames", c.frames)?;
                d.set_item("fps", c.fps)?;
                d.set_item("skeleton", c.skeleton)?;
                d.set_item("joints", c.joints)?;
                d.set_item("source", c.source)?;
                Ok(d)
            })
            .collect()
    }

    /// Removes a clip (by its stored name or its source path); whether one
    /// was removed.
    fn remove(&mut self, py: Python<'_>, name: String) -> PyResult<bool> {
        let db = &mut self.inner;
        released(py, || db.remove(&name)).map_err(db_err)
    }

    /// Writes the frames of a stored clip around `frame` (seconds `before`
    /// and `after`) as a BVH file at `out`; returns the source frame the
    /// file's frame 0 is.
    #[pyo3(signature = (clip, out, frame=0, before=0.0, after=0.0))]
    fn export(
        &self,
        py: Python<'_>,
        clip: String,
        out: PathBuf,
        frame: u32,
        before: f64,
        after: f64,
    ) -> PyResult<usize> {
        let db = &self.inner;
        let ex = py
            .allow_threads(|| db.export(&clip, frame, before, after))
            .map_err(db_err)?;
        std::fs::write(&out, posedb_core::format::bvh::write::to_string(&ex.bvh))
            .map_err(|e| StoreError::new_err(format!("{}: cannot write: {e}", out.display())))?;
        Ok(ex.first_frame)
    }

    fn __repr__(&self) -> String {
        format!("Db({:?})", self.inner.path().display().to_string())
    }
}

/// Opens (or creates) a store.
#[pyfunction]
#[pyo3(signature = (path, read_only=false))]
fn open(py: Python<'_>, path: PathBuf, read_only: bool) -> PyResult<PyDb> {
    let db = py
        .allow_threads(|| {
            if read_only {
                PoseDb::open_read_only(&path)
            } else {
                PoseDb::open(&path)
            }
        })
        .map_err(db_err)?;
    Ok(PyDb { inner: db })
}

#[pymodule]
fn posedb(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add("Error", py.get_type::<Error>())?;
    m.add("ReadError", py.get_type::<ReadError>())?;
    m.add("AnalysisError", py.get_type::<AnalysisError>())?;
    m.add("StoreError", py.get_type::<StoreError>())?;
    m.add("RequestError", py.get_type::<RequestError>())?;
    m.add_class::<PyClip>()?;
    m.add_class::<PyComparison>()?;
    m.add_class::<PyFrameMatch>()?;
    m.add_class::<PyMatch>()?;
    m.add_class::<PyDb>()?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(compare, m)?)?;
    m.add_function(wrap_pyfunction!(open, m)?)?;
    Ok(())
}
