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
        let multi = m.kind().has_takes();
        let take = m.parse_take()?;
        drop(m);
        let mut c = Clip::from_bvh_with(take.bvh, path, opts)?;
        if multi {
            c.take = Some((take.name, take.rate));
        }
        Ok(c)
    }

    /// Analyses an already parsed file; `path` names it in errors.
    pub fn from_bvh(bvh: Bvh, path: &Path) -> Result<Clip, ClipError> {
        Clip::from_bvh_with(bvh, path, &AnalysisOptions::default())
    }

    /// As [`Clip::from_bvh`], with analysis options.
    pub fn from_bvh_with(bvh: Bvh, path: &Path, opts: &AnalysisOptions) -> Result<Clip, ClipError> {
        let kinematics = Kinematics::for_motion(&bvh.hierarchy, &bvh.motion);
        let analysis =
            skeleton::analyse_with_options(&bvh, &kinematics, opts).map_err(|error| {
                ClipError::Analysis {
                    file: path.to_path_buf(),
                    error,
                }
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
