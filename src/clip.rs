//! A motion file read and analysed: the unit every command works on.
//! Holds only [`Clip`]; reading is [`crate::format`], analysis
//! [`crate::skeleton`], description [`crate::descriptor`].

use crate::descriptor::{Cloud, Describer, Directions, Form};
use crate::format::{Bvh, MotionBytes, ReadError};
use crate::kinematics::Kinematics;
use crate::skeleton::{self, Analysis, AnalysisError, AnalysisOptions};
use glam::Vec3;
use std::path::{Path, PathBuf};

/// Reading or analysing a file failed.
#[derive(Debug, thiserror::Error)]
pub enum ClipError {
    #[error(transparent)]
    Read(#[from] ReadError),
    #[error("{}: {error}", file.display())]
    Analysis { file: PathBuf, error: AnalysisError },
    #[error("{}: frame {frame} does not exist; the file has {count} frames (0 to {})", file.display(), count.saturating_sub(1))]
    NoSuchFrame {
        file: PathBuf,
        frame: usize,
        count: usize,
    },
}

/// A parsed and analysed clip.
#[derive(Clone, Debug)]
pub struct Clip {
    pub path: PathBuf,
    /// For a glTF or FBX file: the animation read (its name) and how it
    /// was sampled.
    pub take: Option<(String, String)>,
    pub bvh: Bvh,
    pub kinematics: Kinematics,
    pub analysis: Analysis,
    pub describer: Describer,
}

impl Clip {
    /// Reads and analyses a BVH file, or an AMC file with its ASF skeleton
    /// (`crate::format::asf`).
    pub fn open(path: &Path) -> Result<Clip, ClipError> {
        Clip::open_with(path, &AnalysisOptions::default())
    }

    /// As [`Clip::open`], with analysis options (joints to ignore). A glTF
    /// or FBX file gives the animation `FILE#ANIMATION` names, else its
    /// first usable one ([`Clip::take`] says which).
    pub fn open_with(path: &Path, opts: &AnalysisOptions) -> Result<Clip, ClipError> {
        let m = MotionBytes::read(path)?;
        if !m.kind().has_takes() {
            let take = m.parse_take()?;
            drop(m);
            return Clip::from_bvh_with(take.bvh, path, opts);
        }
        let all = m.takes()?;
        // The take's analysis is its rig's, from all the file's takes
        // (`analyse_takes`).
        let names: Vec<String> = all.takes.iter().map(|t| t.name.clone()).collect();
        let mut analysed: Vec<(Kinematics, Result<Analysis, AnalysisError>)> =
            if all.takes.len() > 1 {
                let bvhs: Vec<&Bvh> = all.takes.iter().map(|t| &t.bvh).collect();
                let kins = kinematics_of(&bvhs);
                let analyses = analyse_takes(&bvhs, &kins, opts);
                kins.into_iter().zip(analyses).collect()
            } else {
                Vec::new()
            };
        let take = crate::format::pick_take(all, m.wanted_take(), path)?;
        drop(m);
        let mut c = match names.iter().position(|n| *n == take.name) {
            Some(i) if i < analysed.len() => {
                let (kin, analysis) = analysed.swap_remove(i);
                Clip::with_analysis(take.bvh, path, kin, analysis)?
            }
            // One take, or the rest pose of a file without usable
            // animation.
            _ => Clip::from_bvh_with(take.bvh, path, opts)?,
        };
        c.take = Some((take.name, take.rate));
        Ok(c)
    }

    /// Analyses an already parsed file; `path` names it in errors.
    pub fn from_bvh(bvh: Bvh, path: &Path) -> Result<Clip, ClipError> {
        Clip::from_bvh_with(bvh, path, &AnalysisOptions::default())
    }

    /// As [`Clip::from_bvh`], with analysis options.
    pub fn from_bvh_with(bvh: Bvh, path: &Path, opts: &AnalysisOptions) -> Result<Clip, ClipError> {
        let kinematics = Kinematics::for_motion(&bvh.hierarchy, &bvh.motion);
        let analysis = skeleton::analyse_with_options(&bvh, &kinematics, opts);
        Clip::with_analysis(bvh, path, kinematics, analysis)
    }

    /// A parsed take with its forward kinematics
    /// (`Kinematics::for_motion` of it) and its analysis (or the
    /// analysis's error, which `path` names).
    pub fn with_analysis(
        bvh: Bvh,
        path: &Path,
        kinematics: Kinematics,
        analysis: Result<Analysis, AnalysisError>,
    ) -> Result<Clip, ClipError> {
        let analysis = analysis.map_err(|error| ClipError::Analysis {
            file: path.to_path_buf(),
            error,
        })?;
        let describer = Describer::new(&analysis);
        Ok(Clip {
            path: path.to_path_buf(),
            take: None,
            bvh,
            kinematics,
            analysis,
            describer,
        })
    }

    /// A pose without a file: joint positions (`positions[j]`, any units)
    /// and the tree (`parents[j]`, `None` for the root; parents may come in
    /// any order), e.g. 3D keypoints of a pose estimator. The skeleton is
    /// analysed from that one pose, or from `rest` (positions of the same
    /// joints in a rest pose) and the pose. Names are optional (`joint0`,
    /// ...); they decide nothing but left and right when the geometry is
    /// silent.
    pub fn from_positions(
        positions: &[[f32; 3]],
        parents: &[Option<usize>],
        names: Option<&[String]>,
        rest: Option<&[[f32; 3]]>,
    ) -> Result<Clip, ClipError> {
        let file = Path::new("<positions>");
        let bad = |detail: String| {
            ClipError::Read(ReadError::Format {
                file: file.to_path_buf(),
                detail,
            })
        };
        let n = positions.len();
        if parents.len() != n
            || names.is_some_and(|v| v.len() != n)
            || rest.is_some_and(|r| r.len() != n)
        {
            return Err(bad(format!(
                "{n} positions, {} parents{}{}: one of each per joint",
                parents.len(),
                names.map_or(String::new(), |v| format!(", {} names", v.len())),
                rest.map_or(String::new(), |r| format!(", {} rest positions", r.len()))
            )));
        }
        if positions
            .iter()
            .chain(rest.unwrap_or(&[]))
            .flatten()
            .any(|v| !v.is_finite())
        {
            return Err(bad("a position that is not a finite number".into()));
        }
        // Parents first, one root, no cycle.
        if let Some(j) = parents.iter().position(|p| p.is_some_and(|p| p >= n)) {
            return Err(bad(format!(
                "joint {j}'s parent {} is not a joint",
                parents[j].unwrap_or(0)
            )));
        }
        let roots: Vec<usize> = (0..n).filter(|&j| parents[j].is_none()).collect();
        if roots.len() != 1 {
            return Err(bad(format!(
                "{} roots (joints without a parent); one is needed",
                roots.len()
            )));
        }
        let mut children = vec![Vec::new(); n];
        for (j, p) in parents.iter().enumerate() {
            if let Some(p) = *p {
                children[p].push(j);
            }
        }
        let mut order = Vec::with_capacity(n);
        let mut stack = vec![roots[0]];
        while let Some(j) = stack.pop() {
            order.push(j);
            stack.extend(children[j].iter().rev());
        }
        if order.len() != n {
            return Err(bad("the parents do not form a tree (a cycle)".into()));
        }
        let mut pos_of = vec![0usize; n];
        for (k, &j) in order.iter().enumerate() {
            pos_of[j] = k;
        }
        let mat = |p: &[[f32; 3]]| -> Vec<glam::DMat4> {
            order
                .iter()
                .map(|&j| glam::DMat4::from_translation(glam::Vec3::from(p[j]).as_dvec3()))
                .collect()
        };
        let sampled = crate::format::scene::Sampled {
            names: order
                .iter()
                .map(|&j| names.map_or_else(|| format!("joint{j}"), |v| v[j].clone()))
                .collect(),
            parents: order
                .iter()
                .map(|&j| parents[j].map(|p| pos_of[p]))
                .collect(),
            tips: vec![false; order.len()],
            rest: mat(rest.unwrap_or(positions)),
            frames: vec![mat(positions)],
            frame_time: 1.0 / 30.0,
        };
        Clip::from_bvh(crate::format::scene::to_bvh(&sampled), file)
    }

    pub fn frame_count(&self) -> usize {
        self.bvh.motion.frame_count
    }

    pub fn check_frame(&self, frame: usize) -> Result<(), ClipError> {
        if frame < self.frame_count() {
            Ok(())
        } else {
            Err(ClipError::NoSuchFrame {
                file: self.path.clone(),
                frame,
                count: self.frame_count(),
            })
        }
    }

    /// Global positions of every node in `frame` (which must exist).
    pub fn positions(&self, frame: usize) -> Vec<Vec3> {
        let mut p = Vec::new();
        self.kinematics
            .positions(self.bvh.motion.frame(frame), &mut p);
        p
    }

    /// The directions of `frame` (which must exist).
    pub fn directions(&self, frame: usize) -> Directions {
        self.describer.directions(&self.positions(frame))
    }

    /// The cloud of `frame` (which must exist).
    pub fn cloud(&self, frame: usize, form: Form) -> Cloud {
        self.describer.cloud(&self.positions(frame), form)
    }

    /// The clouds of every frame.
    pub fn clouds(&self, form: Form) -> Vec<Cloud> {
        let mut pos = Vec::new();
        let mut rots = Vec::new();
        (0..self.frame_count())
            .map(|f| {
                self.kinematics
                    .positions_with(self.bvh.motion.frame(f), &mut pos, &mut rots);
                self.describer.cloud(&pos, form)
            })
            .collect()
    }
}

/// The analyses of a file's takes (glTF animations, FBX stacks) as one
/// rig's. Each take is analysed on its own frames. One rig has one
/// anatomy, but one take's motion can hide it: in RobotExpressive's Death
/// the head flies off (a bone of moving length), and its pole targets are
/// then taken for legs. So when more than half of the takes with the
/// first take's hierarchy (the same joint names and parents) agree on the
/// landmarks, every take with that hierarchy gets the analysis of the
/// first take with those landmarks, its facing taken again from its own
/// first frame; a take whose own analysis failed gets it too. Without
/// such a majority, and for takes of another hierarchy, each take keeps
/// its own analysis.
/// `kins` are the takes' forward kinematics ([`kinematics_of`]).
pub fn analyse_takes(
    bvhs: &[&Bvh],
    kins: &[Kinematics],
    opts: &AnalysisOptions,
) -> Vec<Result<Analysis, AnalysisError>> {
    let mut own: Vec<Result<Analysis, AnalysisError>> = bvhs
        .iter()
        .zip(kins)
        .map(|(b, k)| skeleton::analyse_with_options(b, k, opts))
        .collect();
    let Some(first) = bvhs.first() else {
        return own;
    };
    let joints = |b: &Bvh| -> Vec<(String, Option<usize>)> {
        b.hierarchy
            .nodes
            .iter()
            .map(|n| (n.name.clone(), n.parent))
            .collect()
    };
    let rig = joints(first);
    let same: Vec<bool> = bvhs.iter().map(|b| joints(b) == rig).collect();
    let votes = |a: &Analysis| {
        own.iter()
            .zip(&same)
            .filter(|(o, s)| **s && o.as_ref().is_ok_and(|o| o.landmarks == a.landmarks))
            .count()
    };
    let rig_takes = same.iter().filter(|&&s| s).count();
    let donor = own
        .iter()
        .zip(&same)
        .enumerate()
        .filter_map(|(i, (o, s))| o.as_ref().ok().filter(|_| *s).map(|a| (i, votes(a))))
        .filter(|&(_, n)| 2 * n > rig_takes)
        .map(|(i, _)| i)
        .next();
    let Some(d) = donor else {
        return own;
    };
    let Ok(model) = own[d].clone() else {
        return own;
    };
    for (i, o) in own.iter_mut().enumerate() {
        let agrees = o.as_ref().is_ok_and(|a| a.landmarks == model.landmarks);
        if same[i] && !agrees {
            let mut a = model.clone();
            a.facing = facing_at_first_frame(&a, bvhs[i], &kins[i]).unwrap_or(a.facing);
            *o = Ok(a);
        }
    }
    own
}

/// Each take's forward kinematics, for [`analyse_takes`] and then its clip
/// ([`Clip::with_analysis`]).
pub fn kinematics_of(bvhs: &[&Bvh]) -> Vec<Kinematics> {
    bvhs.iter()
        .map(|b| Kinematics::for_motion(&b.hierarchy, &b.motion))
        .collect()
}

/// The facing of a take's first frame under an analysis (file axes, unit,
/// horizontal): the up axis crossed with the line from the right hip to the
/// left, as the analysis takes it for its own first frame; `None` when the
/// take has no frames or the hip line is vertical.
fn facing_at_first_frame(a: &Analysis, bvh: &Bvh, kin: &Kinematics) -> Option<glam::Vec3> {
    if bvh.motion.frame_count == 0 {
        return None;
    }
    let mut p = Vec::new();
    kin.positions(bvh.motion.frame(0), &mut p);
    let [l, r] = a.landmarks.hips;
    let mut lat = a.to_canonical * (*p.get(l)? - *p.get(r)?);
    lat.y = 0.0;
    let f = lat.cross(glam::Vec3::Y);
    (f.length() > 1e-12).then(|| (a.to_canonical.transpose() * f).normalize())
}
