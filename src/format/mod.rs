//! Motion files in, one in-memory model out: every reader turns its format
//! into a [`Bvh`] (a joint hierarchy with channels, and frames of channel
//! values), so nothing downstream knows which format a clip came from.
//!
//! - [`bvh`]: BVH text, and BVH written back ([`bvh::write`]).
//! - [`asf`]: CMU's ASF skeleton with AMC motion.
//!
//! The readers own every syntax rule, limit and parse error; they know no
//! geometry beyond what a format needs to be expressed as BVH channels
//! ([`crate::kinematics::locals`] writes those).

pub mod asf;
pub mod bvh;

pub use bvh::{Bvh, ReadError};

use std::path::{Path, PathBuf};

/// Whether ingest takes a path as a motion file (by extension, any case).
pub fn is_motion_file(p: &Path) -> bool {
    p.extension().is_some_and(|e| e.eq_ignore_ascii_case("bvh")) || asf::is_amc(p)
}

/// A motion file's bytes as ingest hashes them: a BVH's own bytes, or an
/// AMC's ASF ([`asf::skeleton_of`]) followed by the AMC, so that a changed
/// skeleton changes the hash too.
pub struct MotionBytes {
    path: PathBuf,
    /// For an AMC: its ASF and the ASF's length (the start of `bytes`).
    asf: Option<(PathBuf, usize)>,
    pub bytes: Vec<u8>,
}

impl MotionBytes {
    pub fn read(path: &Path) -> Result<MotionBytes, ReadError> {
        if !asf::is_amc(path) {
            return Ok(MotionBytes {
                path: path.to_path_buf(),
                asf: None,
                bytes: bvh::read_bytes(path)?,
            });
        }
        let asf = asf::skeleton_of(path)?;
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
                let skeleton = asf::parse_asf(&self.bytes[..*len], asf_path)?;
                asf::parse_amc(&self.bytes[*len..], &self.path, &skeleton)?
            }
        })
    }
}

/// Reads a motion file: BVH, or AMC (with the ASF beside it).
pub fn read_motion(path: &Path) -> Result<Bvh, ReadError> {
    MotionBytes::read(path)?.parse()
}
