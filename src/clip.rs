//! A motion file read and analysed: the unit every command works on.

use crate::bvh::{self, Bvh, ReadError};
use crate::descriptor::{Cloud, Describer, Form};
use crate::kinematics::Kinematics;
use crate::skeleton::{self, Analysis, AnalysisError};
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

/// A motion file's bytes as ingest hashes them: a BVH's own bytes, or an
/// AMC's ASF (`crate::asf::skeleton_of`) followed by the AMC, so that a
/// changed skeleton changes the hash too.
pub struct MotionBytes {
    path: PathBuf,
    /// For an AMC: its ASF and the ASF's length (the start of `bytes`).
    asf: Option<(PathBuf, usize)>,
    pub bytes: Vec<u8>,
}

impl MotionBytes {
    pub fn read(path: &Path) -> Result<MotionBytes, ReadError> {
        if !crate::asf::is_amc(path) {
            return Ok(MotionBytes {
                path: path.to_path_buf(),
                asf: None,
                bytes: bvh::read_bytes(path)?,
            });
        }
        let asf = crate::asf::skeleton_of(path)?;
        let mut bytes = bvh::read_bytes(&asf)?;
        let len = bytes.len();
        bytes.extend_from_slice(&bvh::read_bytes(path)?);
        Ok(MotionBytes {
            path: path.to_path_buf(),
            asf: Some((asf, len)),
            bytes,
        })
    }

    /// blake3 of the bytes (the stored content hash).
    pub fn hash(&self) -> [u8; 32] {
        *blake3::hash(&self.bytes).as_bytes()
    }

    /// The motion, as a BVH.
    pub fn parse(&self) -> Result<Bvh, ReadError> {
        Ok(match &self.asf {
            None => bvh::parse(&self.bytes, &self.path)?,
            Some((asf_path, len)) => {
                let asf = crate::asf::parse_asf(&self.bytes[..*len], asf_path)?;
                crate::asf::parse_amc(&self.bytes[*len..], &self.path, &asf)?
            }
        })
    }
}

/// Reads a motion file: BVH, or AMC (with the ASF beside it).
pub fn read_motion(path: &Path) -> Result<Bvh, ReadError> {
    MotionBytes::read(path)?.parse()
}

/// A parsed and analysed clip.
#[derive(Clone, Debug)]
pub struct Clip {
    pub path: PathBuf,
    pub bvh: Bvh,
    pub kinematics: Kinematics,
    pub analysis: Analysis,
    pub describer: Describer,
}

impl Clip {
    /// Reads and analyses a BVH file, or an AMC file with its ASF skeleton
    /// (`crate::asf`).
    pub fn open(path: &Path) -> Result<Clip, ClipError> {
        let bvh = read_motion(path)?;
        Clip::from_bvh(bvh, path)
    }

    /// Analyses an already parsed file; `path` names it in errors.
    pub fn from_bvh(bvh: Bvh, path: &Path) -> Result<Clip, ClipError> {
        let kinematics = Kinematics::for_motion(&bvh.hierarchy, &bvh.motion);
        let analysis =
            skeleton::analyse_with(&bvh, &kinematics).map_err(|error| ClipError::Analysis {
                file: path.to_path_buf(),
                error,
            })?;
        let describer = Describer::new(&bvh.hierarchy, &analysis);
        Ok(Clip {
            path: path.to_path_buf(),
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
